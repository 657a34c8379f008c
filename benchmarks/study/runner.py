"""The study suite: every condition on every object, in one or more engines, and its report.

For each engine, the shared pretrained network is built (or read from the cache) once; then each
(object, condition, seed) runs through benchmarks.learning.train_suite.run_train_suite (Algorithm 1, early
stopping, the test protocol). The conditions are self-trained, the learned adversary, the random
adversary, human-model:<object>, and replay:<session> for each of the object's five public
sessions ("User 1..5", in session order). Writes under `out/`:

- conditions/: one folder per run with its episodes and checkpoints, and conditions/results.json
  (run_train_suite's entries; what --resume reads back);
- results.json: conditions.<condition>.<object>.<backend>.{before, after} (rate, ci95, n, pooled
  over seeds), the per-seed rates and their spread, per-episode test outcomes, training curves
  and the pushes of each training session; the statistics of benchmarks.study.statistics; the grasp
  angles each row chose and how each holds (benchmarks.study.grasp_choices);
- results.md, with the figures of benchmarks.study.figures (PNG) linked from it.

Sizes (STUDY_PRESETS) were chosen from measured run times; see the presets' comments.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from tqdm import tqdm

from adversaries.human_logs.log_reader import read_human_logs, resolve_logs_dir
from backends.protocol.pushes import DIRECTION_NAMES
from benchmarks.learning.pretrain import Pretrained, ensure_pretrained
from benchmarks.learning.train_suite import (
    PRETRAINED,
    TrainRequest,
    condition_key,
    merge_results,
    run_pretrained_test,
    run_train_suite,
)
from benchmarks.plumbing.cli import long_run_warning
from benchmarks.plumbing.outcome_store import OUTCOMES_FOLDER
from benchmarks.plumbing.presets import StudyPreset
from benchmarks.plumbing.records import read_episodes
from benchmarks.plumbing.shipping import Shipped, pack, unpack
from benchmarks.plumbing.stats import mean_rate, rate
from benchmarks.plumbing.tasks import Call, TaskRunner, run_call
from benchmarks.protocol_suite.calibrate import (
    PUSH_MAGNITUDE_CHOICES,
    CalibrationSettings,
    calibrate,
    calibration_markdown,
    resolve_push_magnitudes,
)
from benchmarks.study.grasp_choices import grasp_choices, grasp_choices_markdown
from benchmarks.study.options import PINNED_FILE, StudyError, check_study_options
from grasp_net.numerics import numerics_record
from objects.catalog import OBJECT_NAMES, PushMagnitudes, get_spec
from objects.support.executors import LOCAL, ExecutorChoice
from objects.support.files import cache_dir, write_atomic, write_json

USERS = 5
"""Public sessions per object: the "User 1..5" rows."""

BASE_CONDITIONS: tuple[str, ...] = ("self-trained", "learned", "random", "human-model")
"""The trained rows that are not replays, in table order."""

SEEDED_CONDITIONS: tuple[str, ...] = (PRETRAINED, *BASE_CONDITIONS)
"""The rows that are not replays: the pretrained network untrained, and the trained non-replay rows.
(Every row, the replays too, runs with every seed of the preset.)"""

CONDITIONS: tuple[str, ...] = SEEDED_CONDITIONS + tuple(f"user-{k}" for k in range(1, USERS + 1))
"""Every row of the table; "user-k" replays the object's k-th public session (by session id)."""

HUMAN_DERIVED = ("human-model", *(f"user-{k}" for k in range(1, USERS + 1)))
"""The rows whose adversary comes from the public sessions, compared with them for their snatch rates."""


@dataclass(frozen=True)
class Task:
    """One run of the study: a condition on an object in an engine with a seed."""

    backend: str
    object_name: str
    condition: str
    adversary: str
    seed: int
    session: int | None
    magnitudes: PushMagnitudes | None = None
    replicate: int = 0

    @property
    def key(self) -> str:
        return condition_key(self.backend, self.object_name, self.adversary, self.seed, False, self.replicate)

    @property
    def start(self) -> tuple[str, int]:
        """The pretrained network the run starts from: its engine's, of its seed."""
        return self.backend, self.seed


def object_sessions(human_logs: Path | None, objects: tuple[str, ...] = OBJECT_NAMES) -> dict[str, list[int]]:
    """The public session ids of each object, in id order (User k replays the k-th)."""
    logs = read_human_logs(resolve_logs_dir(None if human_logs is None else str(human_logs)))
    sessions = {}
    for name in objects:
        ids = sorted(session.session_id for session in logs.sessions_of(name))
        if len(ids) < USERS:
            raise StudyError(f"object {name!r} has {len(ids)} public sessions in the logs; the study needs {USERS}")
        sessions[name] = ids[:USERS]
    return sessions


def study_tasks(backends: tuple[str, ...], preset: StudyPreset, seed: int, sessions: dict[str, list[int]],
                magnitudes: dict[tuple[str, str], PushMagnitudes] | None = None) -> list[Task]:
    """Every run of the study, engine by engine, object by object (those `sessions` names), row by row.

    magnitudes: (object, backend) -> the pushes' forces; None (or a missing pair) pushes with the
    object's study magnitudes.
    """
    adversary_of = {"self-trained": "none", "learned": "learned", "random": "random", PRETRAINED: PRETRAINED}
    tasks = []
    for backend in backends:
        for name in sessions:
            forces = (magnitudes or {}).get((name, backend))
            for condition in CONDITIONS:
                session = sessions[name][int(condition.split("-")[1]) - 1] if condition.startswith("user-") else None
                adversary = (f"replay:{session}" if session is not None
                             else adversary_of.get(condition, f"human-model:{name}"))
                tasks.extend(Task(backend, name, condition, adversary, s, session, forces)
                             for s in study_seeds(seed, preset))
    return tasks


def study_seeds(seed: int, preset: StudyPreset) -> range:
    """The seeds of every row: seed .. seed + preset.seeds - 1; each pretrains its own network."""
    return range(seed, seed + preset.seeds)


def _train_request(task: Task, preset: StudyPreset, out: Path, human_logs: Path | None) -> TrainRequest:
    """The train suite's request for one of the study's runs: the preset's counts, the task's pushes."""
    return TrainRequest(task.backend, task.object_name, task.adversary, seed=task.seed, preset=preset.train_preset,
                        out=out, batches=preset.batches, episodes_per_batch=preset.episodes_per_batch,
                        validation_episodes=preset.validation_episodes, test_episodes=preset.test_episodes,
                        logs_dir=human_logs, push_magnitudes=task.magnitudes, replicate=task.replicate)


def _test_outcomes(episodes: list[dict], checkpoint: int) -> dict[str, list]:
    """One checkpoint's test episodes: before, after (one random push), after_expected (six pushes),
    and the angle bin of each episode's grasp."""
    test = sorted((r for r in episodes if r.get("phase") == "test" and r.get("checkpoint", checkpoint) == checkpoint),
                  key=lambda r: r["episode"])
    return {"before": [bool(r["lifted"]) for r in test],
            "after": [bool(r["lifted"] and r.get("held")) for r in test],
            "after_expected": [float(r.get("held_expected", 0.0)) if r["lifted"] else 0.0 for r in test],
            "angle_bin": [int(r["angle_bin"]) for r in test]}


def _summarise_run(entry: dict, runs_dir: Path) -> dict:
    """What the study keeps of one run: per-episode test outcomes (chosen and final checkpoint),
    curve, training pushes and snatches, times."""
    episodes = read_episodes(runs_dir / entry["run_dir"])
    pushes = [{"episode": r["episode"], "push": r["push"], "held": r["held"]}
              for r in episodes if r.get("phase") == "train" and r.get("push")]
    chosen, final = entry["chosen_batch"], entry.get("final_batch", entry["chosen_batch"])
    return {
        **_test_outcomes(episodes, chosen),
        "final": _test_outcomes(episodes, final),
        "chosen_batch": chosen,
        "final_batch": final,
        "training_curve": [{"batch": row["batch"], "grasp_success": row["grasp_success"]["rate"],
                            "mean_target": row["mean_target"], "pushes": row["pushes"], "snatches": row["snatches"],
                            "validation_after": row.get("validation", {}).get("after", {}).get("rate")}
                           for row in entry["training_curve"]],
        "training": entry["training"],
        "pushes": pushes,
        "push_magnitudes": entry.get("push_magnitudes"),
        "weights_sha256": entry.get("weights_sha256"),
        "wall_s": entry["wall_s"]["total"],
        "run_dir": entry["run_dir"],
    }


def _run_task(task: Task, preset: StudyPreset, runs_dir: Path, human_logs: Path | None,
              pretrained: Pretrained) -> tuple[str, dict]:
    """Run one task (in this process or a worker) from the pinned pretrained network."""
    request = _train_request(task, preset, runs_dir, human_logs)
    if task.adversary == PRETRAINED:
        entry = run_pretrained_test(request, pretrained=pretrained)
    else:
        entry = run_train_suite(request, pretrained=pretrained)
    return task.key, _summarise_run(entry, runs_dir)


def _run_shipped(task: Task, preset: StudyPreset, start: Shipped, start_file: str, start_summary: dict,
                 logs: Shipped | None, store: str) -> tuple[str, dict, dict[str, bytes]]:
    """Run one task on a worker that may be on another machine: from the shipped pretrained
    network and human logs, in a temporary folder, with the outcome store of this machine's
    cache; returns the run's entry and its files, for the driver to write."""
    pretrained = Pretrained(start.land() / start_file, start_summary, from_cache=True)
    logs_dir = None if logs is None else logs.land()
    with tempfile.TemporaryDirectory(prefix="hagbench-run-") as folder:
        runs = Path(folder)
        request = replace(_train_request(task, preset, runs, logs_dir),
                          store_outcomes=cache_dir() / OUTCOMES_FOLDER / store)
        if task.adversary == PRETRAINED:
            entry = run_pretrained_test(request, pretrained=pretrained)
        else:
            entry = run_train_suite(request, pretrained=pretrained)
        return task.key, entry, pack(runs / entry["run_dir"])


def _land_run(runs_dir: Path, entry: dict, files: dict[str, bytes], start: Pretrained) -> dict:
    """The driver's side of a shipped run: write its files and its entry (with the driver's own
    path of the pretrained network, as a local run records it)."""
    run_dir = runs_dir / entry["run_dir"]
    if run_dir.exists():
        shutil.rmtree(run_dir)
    unpack(files, run_dir)
    entry["pretrained"]["checkpoint"] = str(start.path)
    merge_results(runs_dir, entry["condition"], entry)
    return _summarise_run(entry, runs_dir)


def run_pending(pending: list[Task], settings: StudyPreset, runs_dir: Path, human_logs: Path | None,
                 pretrained: dict[str, Pretrained], executor: ExecutorChoice, workers: int, done: dict,
                 failed: dict, bar) -> None:
    """The pending runs, here, on a local pool or on a dask cluster; each is recorded as it finishes.

    A run that fails is recorded in `failed` and the others go on (benchmarks.plumbing.tasks'
    fault policy). On dask a run ships its files back, and they are written here.
    """
    def progressed(key: str) -> None:
        bar.set_postfix_str(key)
        bar.update()

    def fail(task: Task, exc: BaseException) -> None:
        failed[task.key] = f"{type(exc).__name__}: {exc}"
        bar.update()

    runner = TaskRunner(executor, workers, inline=True, resume_folder=runs_dir.parent,
                        kept=lambda: f"the finished runs are in {runs_dir}")
    if executor.is_dask:
        starts = {key: Shipped.of(p.path.parent) for key, p in pretrained.items()}
        logs = Shipped.of(resolve_logs_dir(None if human_logs is None else str(human_logs)))
        store = hashlib.sha256(str(runs_dir.resolve()).encode()).hexdigest()[:16]
        calls = [Call(task, _run_shipped, (task, settings, starts[task.start], pretrained[task.start].path.name,
                                           pretrained[task.start].summary, logs, store)) for task in pending]

        def landed(call: Call, shipped: tuple[str, dict, dict[str, bytes]]) -> None:
            key, entry, files = shipped
            done[key] = _land_run(runs_dir, entry, files, pretrained[call.key.start])
            progressed(key)
    else:
        calls = [Call(task, _run_task, (task, settings, runs_dir, human_logs, pretrained[task.start]))
                 for task in pending]

        def landed(call: Call, outcome: tuple[str, dict]) -> None:
            key, summary = outcome
            done[key] = summary
            progressed(key)

    with runner:
        runner.run(run_call, calls, on_result=landed, on_failure=lambda call, exc: fail(call.key, exc))


def pin_pretrained(out: Path, backends: tuple[str, ...], seeds: range, pretrain, pretrain_dir: Path | None,
                    resume: bool, echo: Callable[[str], None] | None, workers: int,
                    executor: ExecutorChoice = LOCAL) -> dict[tuple[str, int], Pretrained]:
    """The pretrained network of each engine and seed (each seed pretrains its own, from its own
    seed: the pretraining draw is part of the replicate): the recorded one when resuming, else
    the cache's."""
    path = out / PINNED_FILE
    recorded = {}
    if resume and path.exists():
        try:
            recorded = json.loads(path.read_text())
        except ValueError:
            recorded = {}
    pinned = {}
    for backend in backends:
        for seed in seeds:
            entry = recorded.get(backend, {}).get(str(seed), {})
            weights = Path(entry.get("checkpoint", "/nonexistent")) if isinstance(entry, dict) else Path("/nonexistent")
            summary = weights.parent / "pretrain.json"
            if weights.exists() and summary.exists():
                pinned[(backend, seed)] = Pretrained(weights, json.loads(summary.read_text()), from_cache=True)
            else:
                pinned[(backend, seed)] = ensure_pretrained(backend, "baxter", replace(pretrain, seed=seed),
                                                            pretrain_dir, echo, workers, executor)
    for (backend, seed), start in pinned.items():
        recorded.setdefault(backend, {})
        if not isinstance(recorded[backend], dict) or "checkpoint" in recorded[backend]:
            recorded[backend] = {}  # a folder from before each seed pretrained its own network
        recorded[backend][str(seed)] = {"checkpoint": str(start.path)}
    write_json(path, recorded)
    return pinned


def recorded_runs(runs_dir: Path, preset: StudyPreset, pinned: dict[str, Pretrained],
                   tasks: list[Task]) -> dict[str, dict]:
    """Runs already in conditions/results.json with this preset's settings, pretrained start and
    push magnitudes."""
    forces = {task.key: task.magnitudes for task in tasks}
    path = runs_dir / "results.json"
    if not path.exists():
        return {}
    try:
        entries = json.loads(path.read_text()).get("conditions", {})
    except ValueError:
        return {}
    wanted = asdict(preset.train_settings())
    done = {}
    for key, entry in entries.items():
        start = pinned.get((entry.get("backend"), entry.get("seed")))
        if (entry.get("settings") == wanted and start is not None and key in forces
                and entry.get("pretrained", {}).get("checkpoint") == str(start.path)
                and forces[key] is not None and entry.get("push_magnitudes") == forces[key].to_json()
                and (runs_dir / entry.get("run_dir", "?")).is_dir()):
            done[key] = _summarise_run(entry, runs_dir)
    return done


@dataclass(frozen=True)
class StudyRequest:
    """What the study's suites (the study and the multi-object experiment) run, and how.

    Attributes:
        backends: Engines, e.g. ("mujoco",) or ("mujoco", "pybullet").
        preset: "smoke", "standard" or "paper" (STUDY_PRESETS).
        out: Run folder.
        seed: First seed; the study's non-replay rows run seeds seed .. seed + preset.seeds - 1.
        human_logs: Folder holding the study's logs/; None reads HAGBENCH_HUMAN_LOGS.
        resume: Keep the runs already recorded in the run folder with the same settings.
        progress: Show a progress bar.
        workers: Worker processes over runs (spawned); 1 runs everything in this process.
        pretrain_dir: Cache folder of pretrained networks; default the project cache.
        echo: Receives progress lines.
        executor: The local pool (default) or a dask cluster for the runs, the calibration and
            the pretraining. On dask each run takes the pretrained network and the human logs
            with it and returns its files, which this process writes (only it writes out/).
        objects: The study objects whose rows run (the study only; default all five): the table
            and its statistics then cover these.
    """

    backends: tuple[str, ...]
    preset: str
    out: Path
    seed: int = 0
    human_logs: Path | None = None
    resume: bool = False
    progress: bool = True
    workers: int = 1
    pretrain_dir: Path | None = None
    echo: Callable[[str], None] | None = None
    executor: ExecutorChoice = LOCAL
    objects: tuple[str, ...] = OBJECT_NAMES


RUN_SECONDS = {
    "paper": {"mujoco": 39.3, "pybullet": 76.0, "physx": 62.2},
    "standard": {"mujoco": 7.8, "pybullet": 19.7, "physx": 22.1},
}
"""One core's seconds per study run, by preset and engine: the runs' work summed over the measured
studies on the project's 2-core VM, over their 150 (paper) or 50 (standard) runs
(docs/results/2026-12-23-paper-preset-mujoco.md, 2026-12-20-preset-timings.md); MuJoCo's paper
figure is the pilot's 60 runs on the fixed numerical path, at 50 test episodes (an upper bound for
the preset's 20). The others were measured before that path, which adds about a quarter, and do not
count the pretraining of each seed. For the estimate of a long run only; smoke runs take about a
second."""


def _run_seconds(preset: str, backend: str) -> float:
    by_engine = RUN_SECONDS.get(preset, {})
    return by_engine.get(backend, max(by_engine.values(), default=1.0))


def run_study(
    request: StudyRequest,
    *,
    report_only: bool = False,
    push_magnitudes: str = "calibrated",
    calibration_cache: Path | None = None,
) -> dict:
    """Run the study: every condition on every object in each engine; write results and figures.

    Args:
        request: The engines, preset, folder, seed and how to run; a run that fails every time
            is listed in results.json's failed_runs.
        report_only: Run nothing: write the report from the runs already recorded (as resume
            would keep them); cells of missing runs read n/a and results.json lists the runs.
        push_magnitudes: "calibrated": calibrate every object's pushes in each engine first
            (benchmarks.protocol_suite.calibrate, cached) and push with those; "study": the study's magnitudes.
        calibration_cache: Cache folder of calibrations; default the project cache.

    Returns:
        The results written to out/results.json.

    Raises:
        StudyError, TrainSuiteError, BackendError, HumanLogsError: For bad input, before any run.
    """
    started = time.perf_counter()
    backends, preset, out, seed, human_logs = (request.backends, request.preset, request.out, request.seed,
                                               request.human_logs)
    resume, progress, workers, pretrain_dir = request.resume, request.progress, request.workers, request.pretrain_dir
    echo, executor = request.echo, request.executor
    settings = check_study_options(backends, preset, workers, seed)
    if push_magnitudes not in PUSH_MAGNITUDE_CHOICES:
        raise StudyError(f"--push-magnitudes must be one of {', '.join(PUSH_MAGNITUDE_CHOICES)}, "
                         f"got {push_magnitudes!r}")
    say = echo or (lambda line: None)
    objects = request.objects
    sessions = object_sessions(human_logs, objects)
    out = Path(out)
    runs_dir = out / "conditions"
    runs_dir.mkdir(parents=True, exist_ok=True)
    resume = resume or report_only
    if not resume:
        (runs_dir / "results.json").unlink(missing_ok=True)
    calibration = None
    if push_magnitudes == "calibrated":
        say(f"calibrating the pushes (or reading the cached calibration) for {', '.join(backends)}")
        calibration = calibrate(backends, objects, CalibrationSettings(settings.calibration_lifts, seed),
                                workers, calibration_cache, echo, executor)
    forces = {(o, b): resolve_push_magnitudes(push_magnitudes, get_spec(o), b, calibration)
              for o in objects for b in backends}
    tasks = study_tasks(backends, settings, seed, sessions, forces)
    say(f"pretraining (or reading the cached or recorded network) for {', '.join(backends)}")
    tick = time.perf_counter()
    pretrained = pin_pretrained(out, backends, study_seeds(seed, settings), settings.train_settings().pretrain,
                                 pretrain_dir, resume, echo, workers, executor)
    pretrain_s = round(time.perf_counter() - tick, 2)
    done = recorded_runs(runs_dir, settings, pretrained, tasks) if resume else {}
    pending = [] if report_only else [task for task in tasks if task.key not in done]
    long_run = long_run_warning(sum(_run_seconds(preset, task.backend) for task in pending), workers,
                                f"{len(pending)} runs", "run")
    if long_run is not None:
        say(long_run)
    say(f"study ({preset}): {len(tasks)} runs, {len(done)} already recorded")

    bar = tqdm(total=len(tasks), initial=len(tasks) - len(pending), desc=f"study {preset}", unit="run",
               disable=not progress, dynamic_ncols=True)
    failed: dict[str, str] = {}
    try:
        run_pending(pending, settings, runs_dir, human_logs, pretrained, executor, workers, done, failed, bar)
    finally:
        bar.close()

    results = build_study_results(tasks, done, settings, preset, backends, seed, sessions)
    results["failed_runs"] = failed
    results["push_magnitudes"] = push_magnitudes
    results["calibration"] = calibration
    results["snatch_rates"] = snatch_rates(results, read_human_logs(resolve_logs_dir(
        None if human_logs is None else str(human_logs))))
    results["pretrained"] = {b: {str(s): {"checkpoint": str(p.path), "from_cache": p.from_cache,
                                          "pretrain_wall_s": p.summary.get("wall_s"),
                                          "weights_sha256": p.summary.get("weights_sha256"),
                                          "greedy_success_after": p.summary.get("greedy_success_after")}
                                 for (backend, s), p in pretrained.items() if backend == b}
                             for b in backends}
    results["numerics"] = numerics_record()
    results["pretrain_check_s"] = pretrain_s
    # The report's statistics and figures are imported here, not with the module: a worker
    # process imports this module for its tasks alone, and statsmodels and matplotlib cost it
    # about a second of its start.
    from benchmarks.study.figures import write_study_figures
    from benchmarks.study.statistics import analyse_study

    results["statistics"] = analyse_study(results, HUMAN_DERIVED)
    results["grasp_choices"] = grasp_choices(results)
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
    conditions: dict[str, dict] = {c: {o: {} for o in sessions} for c in CONDITIONS}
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
                _pool_cell(cell)
    return {
        "suite": "study",
        "preset": preset_name,
        "settings": asdict(preset),
        "backends": list(backends),
        "objects": list(sessions),
        "seed": seed,
        "seeds": {c: preset.seeds for c in CONDITIONS},
        "rows": {**{c: c for c in SEEDED_CONDITIONS},
                 **{f"user-{k}": {o: f"replay:{sessions[o][k - 1]}" for o in sessions}
                    for k in range(1, USERS + 1)}},
        "conditions": conditions,
        "complete": not missing,
        "missing_runs": missing,
    }


PHASES = ("before", "after", "after_expected")
"""A cell's test figures: success before the push, after one random push, and the mean over all six."""


def _pooled(outcomes: dict[str, list]) -> dict:
    return {"before": rate(outcomes["before"]), "after": rate(outcomes["after"]),
            "after_expected": mean_rate(outcomes["after_expected"])}


def _pool_cell(cell: dict) -> None:
    """A cell's figures pooled over its seeds (in place): the chosen and the final checkpoint's test,
    the per-seed rates and their spread, and the training's pushes and snatches."""
    runs = list(cell["runs"].values())
    chosen = {phase: [o for run in runs for o in run[phase]] for phase in PHASES}
    final = {phase: [o for run in runs for o in run["final"][phase]] for phase in PHASES}
    cell.update(_pooled(chosen))
    cell["final"] = _pooled(final)
    per_seed = {s: {phase: _pooled(r)[phase]["rate"] for phase in PHASES} for s, r in cell["runs"].items()}
    cell["per_seed"] = per_seed
    if len(runs) > 1:
        cell["spread"] = {phase: {"mean": statistics.mean(v[phase] for v in per_seed.values()),
                                  "sd": statistics.stdev(v[phase] for v in per_seed.values()),
                                  "min": min(v[phase] for v in per_seed.values()),
                                  "max": max(v[phase] for v in per_seed.values())}
                          for phase in PHASES if all(v[phase] is not None for v in per_seed.values())}
    training = [run["training"] for run in runs]
    pushes, snatches = sum(t["pushes"] for t in training), sum(t["snatches"] for t in training)
    cell["training"] = {"pushes": pushes, "snatches": snatches, "snatch_rate": snatches / pushes if pushes else None,
                        "distinct_grasps": {s: r["training"]["distinct_grasps"] for s, r in cell["runs"].items()},
                        "zero_snatch_seeds": [s for s, r in cell["runs"].items()
                                              if r["training"]["episodes"] and r["training"]["snatches"] == 0]}


def snatch_rates(results: dict, logs) -> dict:
    """Training snatch rates of the human-derived rows next to the public sessions', per object.

    Each entry: {pushes, snatches, rate, by_direction: {direction: {pushes, snatches, rate}}}; "logs"
    counts the object's public sessions (a logged push snatched when the robot did not keep it);
    "replay" pools the object's User rows in an engine, "human-model" its human-model row.
    """
    def tally(pairs: list[tuple[str, bool]]) -> dict:
        def one(items: list[bool]) -> dict:
            return {"pushes": len(items), "snatches": sum(items), "rate": sum(items) / len(items) if items else None}
        return {**one([snatched for _, snatched in pairs]),
                "by_direction": {d: one([snatched for name, snatched in pairs if name == d]) for d in DIRECTION_NAMES}}

    rates = {}
    for name in results["objects"]:
        logged = [(p.direction.name, not p.robot_kept) for session in logs.sessions_of(name) for p in session.pushes]
        rates[name] = {"logs": tally(logged)}
        for backend in results["backends"]:
            def pushes_of(conditions: tuple[str, ...], name=name, backend=backend) -> list[tuple[str, bool]]:
                cells = [results["conditions"][c][name].get(backend) for c in conditions]
                return [(p["push"], not p["held"]) for cell in cells if cell
                        for run in cell["runs"].values() for p in run["pushes"]]
            rates[name][backend] = {"replay": tally(pushes_of(HUMAN_DERIVED[1:])),
                                    "human-model": tally(pushes_of(HUMAN_DERIVED[:1]))}
    return rates


# -- the report -----------------------------------------------------------------------------


def _row_label(condition: str, results: dict) -> str:
    if condition.startswith("user-"):
        ids = "/".join(str(results["rows"][condition][o]).split(":")[1] for o in results["objects"])
        return f"User {condition.split('-')[1]} (replay {ids})"
    return condition


SAME_AS_SELF_TRAINED = "‡"
"""The mark of a cell with a training run whose adversary never snatched: with the conditions'
shared random streams, such a run is the self-trained run, bit for bit."""


def _cell(cell: dict | None, condition: str = "", final: bool = False) -> str:
    if not cell or cell["before"]["rate"] is None:
        return "n/a"
    figures = cell["final"] if final else cell
    text = " / ".join(f"{figures[phase]['rate']:.0%}" for phase in PHASES)
    zero = cell.get("training", {}).get("zero_snatch_seeds", [])
    if zero and condition not in (PRETRAINED, "self-trained"):
        text += f" {SAME_AS_SELF_TRAINED}{len(zero)}"
    return text


def _table(results: dict, backend: str, final: bool = False) -> list[str]:
    objects = results["objects"]
    lines = ["| condition | " + " | ".join(objects) + " |", "| --- |" + " --- |" * len(objects)]
    for condition in CONDITIONS:
        cells = [_cell(results["conditions"][condition][o].get(backend), condition, final) for o in objects]
        lines.append(f"| {_row_label(condition, results)} | " + " | ".join(cells) + " |")
    return lines


def _training_table(results: dict, backend: str) -> list[str]:
    """Per cell: the training's snatches / pushes, and the distinct grasps of each seed's run."""
    objects = results["objects"]
    lines = ["| condition | " + " | ".join(objects) + " |", "| --- |" + " --- |" * len(objects)]
    for condition in CONDITIONS:
        if condition == PRETRAINED:
            continue
        cells = []
        for name in objects:
            cell = results["conditions"][condition][name].get(backend)
            if not cell:
                cells.append("n/a")
                continue
            t = cell["training"]
            grasps = ", ".join(str(g) for g in t["distinct_grasps"].values())
            cells.append(f"{t['snatches']}/{t['pushes']} (grasps {grasps})")
        lines.append(f"| {_row_label(condition, results)} | " + " | ".join(cells) + " |")
    return lines


def _snatch_lines(results: dict) -> list[str]:
    """The human-derived rows' training snatch rates next to the public sessions'."""
    rates = results.get("snatch_rates")
    if not rates:
        return []

    def fmt(entry: dict) -> str:
        return "n/a" if entry["rate"] is None else f"{entry['rate']:.0%} ({entry['snatches']}/{entry['pushes']})"

    lines = ["## Snatch rates: the human-derived adversaries against the public sessions", "",
             "The share of pushes that snatched a lifted grasp: in the study's logs (the person's pushes), and "
             "during training in each engine (the User rows' replays pooled, and the human-model row), overall "
             "and by direction.", "",
             "| object | source | overall | " + " | ".join(DIRECTION_NAMES) + " |",
             "|" + " --- |" * (3 + len(DIRECTION_NAMES))]
    for name, entry in rates.items():
        rows = [("public logs", entry["logs"])]
        for backend in results["backends"]:
            rows += [(f"{backend} replays", entry[backend]["replay"]),
                     (f"{backend} human-model", entry[backend]["human-model"])]
        for label, tally in rows:
            lines.append(f"| {name} | {label} | {fmt(tally)} | "
                         + " | ".join(fmt(tally["by_direction"][d]) for d in DIRECTION_NAMES) + " |")
    return lines + [""]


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


def _pipeline_check_lines(results: dict) -> list[str]:
    """The header's warning when the table cannot be read as a result: a smoke preset, or cells
    whose training had no signal (statistics.no_signal_cells)."""
    excluded = sorted({key for result in results.get("statistics", {}).get("per_backend", {}).values()
                       for key in result.get("excluded", {})})
    if results["preset"] != "smoke" and not excluded:
        return []
    why = (["the smoke preset's episode counts are far too small for any figure to mean anything"]
           if results["preset"] == "smoke" else [])
    if excluded:
        why.append(f"{len(excluded)} cell(s) had no training signal (the network never lifted the object in "
                   f"training, or the adversary never snatched): {', '.join(excluded)}; they read as "
                   "self-training by construction, and the tests leave them out")
    return [f"**A pipeline check, not a study:** {'; and '.join(why)}.", ""]


def study_markdown(results: dict) -> str:
    """results.md: one table per engine, the engines' difference, seed spread, statistics, figures."""
    s = results["settings"]
    n_test = s["test_episodes"]
    forces = ("calibrated push magnitudes (below)" if results.get("push_magnitudes", "study") == "calibrated"
              else "the study's push magnitudes")
    lines = [f"# Study ({results['preset']})", "",
             f"Algorithm 1 with B = {s['batches']}, M = {s['episodes_per_batch']} at each object's study alpha and "
             f"{forces}, early stopping on {s['validation_episodes']} validation episodes per checkpoint (each "
             f"lifted grasp pushed in all six directions), then {n_test} test episodes. Each cell: success before "
             "the push / after the episode's one uniformly random push (the study's measure) / after_expected, "
             "the mean over all six pushes of each lifted grasp, each from its saved post-lift state. The "
             f"pretrained row tests the starting network with no fine-tuning. Every row pools {s['seeds']} "
             f"seed(s) ({s['seeds'] * n_test} test episodes), each seed from its own pretrained network; the User "
             "rows replay the session named in the row (one per object, in object order). "
             f"{SAME_AS_SELF_TRAINED}k: k seeds' training never snatched, so with the shared random streams those "
             "runs are the self-trained ones by construction. Pretrained starts (seed: weights sha256): "
             + "; ".join(f"{b} " + ", ".join(f"{seed}: {(p.get('weights_sha256') or '?')[:12]}"
                                             for seed, p in by_seed.items())
                         for b, by_seed in results.get("pretrained", {}).items()) + ".", ""]
    lines += _pipeline_check_lines(results)
    if results.get("calibration"):
        lines += ["## Push calibration", "", *calibration_markdown(results["calibration"]), ""]
    if not results.get("complete", True):
        lines += [f"**Partial:** {len(results['missing_runs'])} runs are not recorded yet; their cells read n/a "
                  "(or pool fewer seeds), and the statistics use the recorded runs only.", ""]
        lines += [f"- failed: {key}: {why}" for key, why in results.get("failed_runs", {}).items()]
        lines += [""] if results.get("failed_runs") else []
    for backend in results["backends"]:
        lines += [f"## {backend}", "", *_table(results, backend), "",
                  f"The final checkpoint (batch {s['batches']}) instead of the selected one:", "",
                  *_table(results, backend, final=True), "",
                  "Training: snatches / pushes (distinct grasps executed, per seed):", "",
                  *_training_table(results, backend), ""]
    lines += _snatch_lines(results)
    if len(results["backends"]) == 2:
        first, second = results["backends"]
        lines += [f"## Difference, {first} minus {second} (percentage points, before / after)", "",
                  *_difference_table(results, first, second), ""]
    if s["seeds"] > 1:
        lines += ["## Spread over seeds (after the random push; after_expected: mean ± sd, min-max of the "
                  "per-seed rates)", ""]
        for backend in results["backends"]:
            lines += [f"### {backend}", "", "| condition | " + " | ".join(results["objects"]) + " |",
                      "| --- |" + " --- |" * len(results["objects"])]
            for condition in CONDITIONS:
                cells = []
                for name in results["objects"]:
                    spread = results["conditions"][condition][name].get(backend, {}).get("spread", {})
                    cells.append("; ".join(f"{e['mean']:.0%} ± {e['sd']:.0%} ({e['min']:.0%}-{e['max']:.0%})"
                                           for e in (spread.get("after"), spread.get("after_expected")) if e)
                                 or "n/a")
                lines.append(f"| {_row_label(condition, results)} | " + " | ".join(cells) + " |")
            lines.append("")
    if "statistics" in results:
        from benchmarks.study.statistics import statistics_markdown  # the report's alone, as in run_study

        lines += statistics_markdown(results["statistics"])
    if results.get("grasp_choices"):
        lines += grasp_choices_markdown(results["grasp_choices"], {c: _row_label(c, results) for c in CONDITIONS})
    if results.get("figures"):
        lines += ["## Figures", ""] + [f"- [{title}]({name})" for title, name in results["figures"].items()] + [""]
    if "wall_s" in results:
        what = "Report rebuilt from the recorded runs" if results["wall_s"].get("report_only") else "Whole run"
        lines += ["## Time", "", f"{what}: {results['wall_s']['total']:.0f} s wall clock; runs summed per engine: "
                  + ", ".join(f"{b} {t:.0f} s" for b, t in results["wall_s"]["runs_summed"].items()) + ".", ""]
    return "\n".join(lines)
