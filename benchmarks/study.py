"""The study suite: every condition on every object, in one or both engines, and its report.

For each engine, the shared pretrained network is built (or read from the cache) once; then each
(object, condition, seed) runs through benchmarks.train_suite.run_train_suite (Algorithm 1, early
stopping, the test protocol). The conditions are self-trained, the learned adversary, the random
adversary, human-model:<object>, and replay:<session> for each of the object's five public
sessions ("User 1..5", in session order). Writes under `out/`:

- conditions/: one folder per run with its episodes and checkpoints, and conditions/results.json
  (run_train_suite's entries; what --resume reads back);
- results.json: conditions.<condition>.<object>.<backend>.{before, after} (rate, ci95, n, pooled
  over seeds), the per-seed rates and their spread, per-episode test outcomes, training curves
  and the pushes of each training session; the statistics of benchmarks.study_stats;
- results.md, with the figures of benchmarks.study_figures (PNG) linked from it.

Sizes (STUDY_PRESETS) were chosen from measured run times; see the presets' comments.
"""

from __future__ import annotations

import concurrent.futures
import json
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from tqdm import tqdm

from adversaries.log_reader import read_human_logs, resolve_logs_dir
from backends import BACKEND_NAMES, BackendError
from benchmarks.presets import StudyPreset, study_preset, train_settings
from benchmarks.pretrain import Pretrained, ensure_pretrained
from benchmarks.records import read_episodes
from benchmarks.stats import rate
from benchmarks.study_figures import write_study_figures
from benchmarks.study_stats import analyse_study, statistics_markdown
from benchmarks.train_suite import TrainSuiteError, condition_key, run_train_suite
from objects.catalog import OBJECT_NAMES
from objects.errors import HagbenchError
from objects.files import write_atomic, write_json
from objects.processes import worker_pool

USERS = 5
"""Public sessions per object: the "User 1..5" rows."""

BASE_CONDITIONS: tuple[str, ...] = ("self-trained", "learned", "random", "human-model")
"""The rows that are not replays, in table order; each runs with every seed of the preset."""

CONDITIONS: tuple[str, ...] = BASE_CONDITIONS + tuple(f"user-{k}" for k in range(1, USERS + 1))
"""Every row of the table; "user-k" replays the object's k-th public session (by session id)."""

REFERENCE = "self-trained"
"""The condition every adversarial condition is compared against."""


class StudyError(HagbenchError, ValueError):
    """A study option that cannot be used: the message says what was wrong and what is allowed."""


@dataclass(frozen=True)
class Task:
    """One run of the study: a condition on an object in an engine with a seed."""

    backend: str
    object_name: str
    condition: str
    adversary: str
    seed: int
    session: int | None

    @property
    def key(self) -> str:
        return condition_key(self.backend, self.object_name, self.adversary, self.seed, False)


def object_sessions(human_logs: Path | None) -> dict[str, list[int]]:
    """The public session ids of each object, in id order (User k replays the k-th)."""
    logs = read_human_logs(resolve_logs_dir(None if human_logs is None else str(human_logs)))
    sessions = {}
    for name in OBJECT_NAMES:
        ids = sorted(session.session_id for session in logs.sessions_of(name))
        if len(ids) < USERS:
            raise StudyError(f"object {name!r} has {len(ids)} public sessions in the logs; the study needs {USERS}")
        sessions[name] = ids[:USERS]
    return sessions


def study_tasks(backends: tuple[str, ...], preset: StudyPreset, seed: int,
                sessions: dict[str, list[int]]) -> list[Task]:
    """Every run of the study, engine by engine, object by object, row by row."""
    adversary_of = {"self-trained": "none", "learned": "learned", "random": "random"}
    tasks = []
    for backend in backends:
        for name in OBJECT_NAMES:
            for condition in CONDITIONS:
                if condition.startswith("user-"):
                    session = sessions[name][int(condition.split("-")[1]) - 1]
                    tasks.append(Task(backend, name, condition, f"replay:{session}", seed, session))
                    continue
                adversary = adversary_of.get(condition, f"human-model:{name}")
                tasks.extend(Task(backend, name, condition, adversary, seed + k, None) for k in range(preset.seeds))
    return tasks


def _settings_args(preset: StudyPreset) -> dict:
    return {"preset": preset.train_preset, "batches": preset.batches, "episodes_per_batch": preset.episodes_per_batch,
            "validation_episodes": preset.validation_episodes, "test_episodes": preset.test_episodes}


def _summarise_run(entry: dict, runs_dir: Path) -> dict:
    """What the study keeps of one run: per-episode test outcomes, curve, pushes, times."""
    episodes = read_episodes(runs_dir / entry["run_dir"])
    test = sorted((r for r in episodes if r.get("phase") == "test"), key=lambda r: r["episode"])
    pushes = [{"episode": r["episode"], "push": r["push"], "held": r["held"]}
              for r in episodes if r.get("phase") == "train" and r.get("push")]
    return {
        "before": [bool(r["lifted"]) for r in test],
        "after": [bool(r["lifted"] and r.get("held")) for r in test],
        "chosen_batch": entry["chosen_batch"],
        "training_curve": [{"batch": row["batch"], "grasp_success": row["grasp_success"]["rate"],
                            "mean_target": row["mean_target"], "pushes": row["pushes"], "snatches": row["snatches"],
                            "validation_after": row.get("validation", {}).get("after", {}).get("rate")}
                           for row in entry["training_curve"]],
        "pushes": pushes,
        "wall_s": entry["wall_s"]["total"],
        "run_dir": entry["run_dir"],
    }


PINNED_FILE = "pretrained.json"
"""The study's record of the pretrained network each engine's runs start from."""


def _run_task(task: Task, preset: StudyPreset, runs_dir: Path, human_logs: Path | None,
              pretrained: Pretrained) -> tuple[str, dict]:
    """Run one task (in this process or a worker) from the pinned pretrained network."""
    entry = run_train_suite(task.backend, task.object_name, task.adversary, seed=task.seed, out=runs_dir,
                            logs_dir=human_logs, pretrained=pretrained, **_settings_args(preset))
    return task.key, _summarise_run(entry, runs_dir)


def _pin_pretrained(out: Path, backends: tuple[str, ...], pretrain, pretrain_dir: Path | None, resume: bool,
                    echo: Callable[[str], None] | None, workers: int) -> dict[str, Pretrained]:
    """The pretrained network of each engine: the recorded one when resuming, else the cache's."""
    path = out / PINNED_FILE
    recorded = {}
    if resume and path.exists():
        try:
            recorded = json.loads(path.read_text())
        except ValueError:
            recorded = {}
    pinned = {}
    for backend in backends:
        weights = Path(recorded.get(backend, {}).get("checkpoint", "/nonexistent"))
        summary = weights.parent / "pretrain.json"
        if weights.exists() and summary.exists():
            pinned[backend] = Pretrained(weights, json.loads(summary.read_text()), from_cache=True)
        else:
            pinned[backend] = ensure_pretrained(backend, "baxter", pretrain, pretrain_dir, echo, workers)
    recorded.update({b: {"checkpoint": str(p.path)} for b, p in pinned.items()})
    write_json(path, recorded)
    return pinned


def _recorded_runs(runs_dir: Path, preset: StudyPreset, pinned: dict[str, Pretrained]) -> dict[str, dict]:
    """Runs already in conditions/results.json with this preset's settings and pretrained start."""
    path = runs_dir / "results.json"
    if not path.exists():
        return {}
    try:
        entries = json.loads(path.read_text()).get("conditions", {})
    except ValueError:
        return {}
    wanted = asdict(train_settings(**_settings_args(preset)))
    done = {}
    for key, entry in entries.items():
        start = pinned.get(entry.get("backend"))
        if (entry.get("settings") == wanted and start is not None
                and entry.get("pretrained", {}).get("checkpoint") == str(start.path)
                and (runs_dir / entry.get("run_dir", "?")).is_dir()):
            done[key] = _summarise_run(entry, runs_dir)
    return done


def run_study(
    backends: tuple[str, ...],
    preset: str,
    out: Path,
    seed: int = 0,
    human_logs: Path | None = None,
    resume: bool = False,
    progress: bool = True,
    workers: int = 1,
    pretrain_dir: Path | None = None,
    echo: Callable[[str], None] | None = None,
    report_only: bool = False,
) -> dict:
    """Run the study: every condition on every object in each engine; write results and figures.

    Args:
        backends: Engines, e.g. ("mujoco",) or ("mujoco", "pybullet").
        preset: "smoke", "standard" or "paper" (STUDY_PRESETS).
        out: Run folder.
        seed: First seed; the non-replay rows run seeds seed .. seed + preset.seeds - 1.
        human_logs: Folder holding the study's logs/; None reads HAGBENCH_HUMAN_LOGS or the default.
        resume: Keep the runs already recorded under out/conditions with the same settings.
        progress: Show a progress bar.
        workers: Worker processes over runs (spawned); 1 runs everything in this process.
        pretrain_dir: Cache folder of pretrained networks; default the project cache.
        echo: Receives progress lines.
        report_only: Run nothing: write the report from the runs already recorded (as resume
            would keep them); cells of missing runs read n/a and results.json lists the runs.

    Returns:
        The results written to out/results.json.

    Raises:
        StudyError, TrainSuiteError, BackendError, HumanLogsError: For bad input, before any run.
    """
    started = time.perf_counter()
    settings = study_preset(preset)
    for backend in backends:
        if backend not in BACKEND_NAMES:
            raise BackendError(f"unknown backend {backend!r}; choose from {', '.join(BACKEND_NAMES)}")
    if workers < 1:
        raise StudyError(f"--workers must be at least 1, got {workers}")
    if seed < 0:
        raise TrainSuiteError(f"--seed must be a whole number >= 0, got {seed}")
    say = echo or (lambda line: None)
    sessions = object_sessions(human_logs)
    out = Path(out)
    runs_dir = out / "conditions"
    runs_dir.mkdir(parents=True, exist_ok=True)
    resume = resume or report_only
    if not resume:
        (runs_dir / "results.json").unlink(missing_ok=True)
    tasks = study_tasks(backends, settings, seed, sessions)
    say(f"pretraining (or reading the cached or recorded network) for {', '.join(backends)}")
    tick = time.perf_counter()
    pretrained = _pin_pretrained(out, backends, train_settings(**_settings_args(settings)).pretrain,
                                 pretrain_dir, resume, echo, workers)
    pretrain_s = round(time.perf_counter() - tick, 2)
    done = _recorded_runs(runs_dir, settings, pretrained) if resume else {}
    pending = [] if report_only else [task for task in tasks if task.key not in done]
    say(f"study ({preset}): {len(tasks)} runs, {len(done)} already recorded")

    bar = tqdm(total=len(tasks), initial=len(tasks) - len(pending), desc=f"study {preset}", unit="run",
               disable=not progress, dynamic_ncols=True)
    try:
        if workers == 1:
            for task in pending:
                bar.set_postfix_str(task.key)
                key, summary = _run_task(task, settings, runs_dir, human_logs, pretrained[task.backend])
                done[key] = summary
                bar.update()
        else:
            with worker_pool(workers) as pool:
                futures = [pool.submit(_run_task, task, settings, runs_dir, human_logs, pretrained[task.backend])
                           for task in pending]
                for future in concurrent.futures.as_completed(futures):
                    key, summary = future.result()
                    done[key] = summary
                    bar.set_postfix_str(key)
                    bar.update()
    finally:
        bar.close()

    results = build_study_results(tasks, done, settings, preset, backends, seed, sessions)
    results["pretrained"] = {b: {"checkpoint": str(p.path), "from_cache": p.from_cache,
                                 "pretrain_wall_s": p.summary.get("wall_s")}
                             for b, p in pretrained.items()}
    results["pretrain_check_s"] = pretrain_s
    results["statistics"] = analyse_study(results)
    results["figures"] = write_study_figures(results, out)
    results["wall_s"] = {"total": round(time.perf_counter() - started, 2), "report_only": report_only,
                         "runs_summed": {b: round(sum(done[t.key]["wall_s"] for t in tasks
                                                           if t.backend == b and t.key in done), 2)
                                         for b in backends}}
    write_json(out / "results.json", results)
    write_atomic(out / "results.md", study_markdown(results))
    say(f"wrote {out / 'results.json'} and {out / 'results.md'}")
    return results


def build_study_results(tasks: list[Task], done: dict[str, dict], preset: StudyPreset, preset_name: str,
                        backends: tuple[str, ...], seed: int, sessions: dict[str, list[int]]) -> dict:
    """Pool each (condition, object, engine) over its seeds into the results.json layout."""
    conditions: dict[str, dict] = {c: {o: {} for o in OBJECT_NAMES} for c in CONDITIONS}
    missing = [task.key for task in tasks if task.key not in done]
    for task in tasks:
        if task.key not in done:
            continue
        cell = conditions[task.condition][task.object_name].setdefault(task.backend, {"runs": {}})
        cell["runs"][str(task.seed)] = done[task.key]
        if task.session is not None:
            cell["session"] = task.session
    for by_object in conditions.values():
        for by_backend in by_object.values():
            for cell in by_backend.values():
                runs = list(cell["runs"].values())
                before = [o for run in runs for o in run["before"]]
                after = [o for run in runs for o in run["after"]]
                cell["before"], cell["after"] = rate(before), rate(after)
                per_seed = {s: {"before": rate(r["before"])["rate"], "after": rate(r["after"])["rate"]}
                            for s, r in cell["runs"].items()}
                cell["per_seed"] = per_seed
                if len(runs) > 1:
                    cell["spread"] = {phase: {"mean": statistics.mean(v[phase] for v in per_seed.values()),
                                              "sd": statistics.stdev(v[phase] for v in per_seed.values()),
                                              "min": min(v[phase] for v in per_seed.values()),
                                              "max": max(v[phase] for v in per_seed.values())}
                                      for phase in ("before", "after")}
    return {
        "suite": "study",
        "preset": preset_name,
        "settings": asdict(preset),
        "backends": list(backends),
        "objects": list(OBJECT_NAMES),
        "seed": seed,
        "seeds": {c: (1 if c.startswith("user-") else preset.seeds) for c in CONDITIONS},
        "rows": {**{c: c for c in BASE_CONDITIONS},
                 **{f"user-{k}": {o: f"replay:{sessions[o][k - 1]}" for o in OBJECT_NAMES}
                    for k in range(1, USERS + 1)}},
        "conditions": conditions,
        "complete": not missing,
        "missing_runs": missing,
    }


# -- the report -----------------------------------------------------------------------------


def _row_label(condition: str, results: dict) -> str:
    if condition.startswith("user-"):
        ids = "/".join(str(results["rows"][condition][o]).split(":")[1] for o in results["objects"])
        return f"User {condition.split('-')[1]} (replay {ids})"
    return condition


def _cell(cell: dict | None) -> str:
    if not cell or cell["before"]["rate"] is None:
        return "n/a"
    return f"{cell['before']['rate']:.0%} / {cell['after']['rate']:.0%}"


def _table(results: dict, backend: str) -> list[str]:
    objects = results["objects"]
    lines = ["| condition | " + " | ".join(objects) + " |", "| --- |" + " --- |" * len(objects)]
    for condition in CONDITIONS:
        cells = [_cell(results["conditions"][condition][o].get(backend)) for o in objects]
        lines.append(f"| {_row_label(condition, results)} | " + " | ".join(cells) + " |")
    return lines


def _difference_table(results: dict, first: str, second: str) -> list[str]:
    objects = results["objects"]
    lines = ["| condition | " + " | ".join(objects) + " |", "| --- |" + " --- |" * len(objects)]
    for condition in CONDITIONS:
        cells = []
        for name in objects:
            a = results["conditions"][condition][name].get(first)
            b = results["conditions"][condition][name].get(second)
            if not a or not b or a["before"]["rate"] is None or b["before"]["rate"] is None:
                cells.append("n/a")
                continue
            cells.append(f"{(a['before']['rate'] - b['before']['rate']) * 100:+.0f} / "
                         f"{(a['after']['rate'] - b['after']['rate']) * 100:+.0f}")
        lines.append(f"| {_row_label(condition, results)} | " + " | ".join(cells) + " |")
    return lines


def study_markdown(results: dict) -> str:
    """results.md: one table per engine, the engines' difference, seed spread, statistics, figures."""
    s = results["settings"]
    n_test = s["test_episodes"]
    lines = [f"# Study ({results['preset']})", "",
             f"Algorithm 1 with B = {s['batches']}, M = {s['episodes_per_batch']} at each object's study alpha, "
             f"early stopping on {s['validation_episodes']} validation episodes per checkpoint, then "
             f"{n_test} test episodes with one uniformly random push each. Each cell: success before the push / "
             f"after it. Non-replay rows pool {s['seeds']} seed(s) ({s['seeds'] * n_test} test episodes); "
             f"the User rows replay the session named in the row (one per object, in object order) with one "
             "seed. Pretrained start: " + ", ".join(f"{b} `{p['checkpoint']}`"
                                                   for b, p in results.get("pretrained", {}).items()) + ".", ""]
    if not results.get("complete", True):
        lines += [f"**Partial:** {len(results['missing_runs'])} runs are not recorded yet; their cells read n/a "
                  "(or pool fewer seeds), and the statistics use the recorded runs only.", ""]
    for backend in results["backends"]:
        lines += [f"## {backend}", "", *_table(results, backend), ""]
    if len(results["backends"]) == 2:
        first, second = results["backends"]
        lines += [f"## Difference, {first} minus {second} (percentage points, before / after)", "",
                  *_difference_table(results, first, second), ""]
    if s["seeds"] > 1:
        lines += ["## Spread over seeds (after the push: mean, sd, min-max of the per-seed rates)", ""]
        for backend in results["backends"]:
            lines += [f"### {backend}", "", "| condition | " + " | ".join(results["objects"]) + " |",
                      "| --- |" + " --- |" * len(results["objects"])]
            for condition in BASE_CONDITIONS:
                cells = []
                for name in results["objects"]:
                    spread = results["conditions"][condition][name].get(backend, {}).get("spread", {}).get("after")
                    cells.append("n/a" if not spread else
                                 f"{spread['mean']:.0%} ± {spread['sd']:.0%} ({spread['min']:.0%}-{spread['max']:.0%})")
                lines.append(f"| {condition} | " + " | ".join(cells) + " |")
            lines.append("")
    if "statistics" in results:
        lines += statistics_markdown(results["statistics"])
    if results.get("figures"):
        lines += ["## Figures", ""] + [f"- [{title}]({name})" for title, name in results["figures"].items()] + [""]
    if "wall_s" in results:
        what = "Report rebuilt from the recorded runs" if results["wall_s"].get("report_only") else "Whole run"
        lines += ["## Time", "", f"{what}: {results['wall_s']['total']:.0f} s wall clock; runs summed per engine: "
                  + ", ".join(f"{b} {t:.0f} s" for b, t in results["wall_s"]["runs_summed"].items()) + ".", ""]
    return "\n".join(lines)
