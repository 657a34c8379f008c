"""python -m benchmarks.study.pilot: the pilot that sizes the paper preset, and the rule it feeds.

The pilot runs the self-trained row only, on K seeds (each its own pretraining), every object,
at the preset's sizes, with a second self-trained network per seed whose fine-tuning draws from
streams of its own (TrainRequest.replicate: an A/A pair, two networks of one seed that differ by
chance alone). It measures how much the networks vary and how far apart a seed's two networks
land, never a condition's effect. The rule, stated in docs/study-design.md#sizing-the-paper-preset
before the pilot ran:

- the spread of a pooled paired difference at m test episodes per network is modelled as
  sd(m)^2 = tau^2 + v / m: v from the pilot's paired test episodes (the same world states in both
  networks of a pair), tau^2 the rest of the A/A pairs' variance at the pilot's m;
- the design is the seeds S in 6..30 and the test episodes m in {20, 30, 50, 100} whose one-sample
  t test over seeds (statsmodels' TTestPower) detects a pooled difference of 10 points at
  alpha = 0.05 / 9 with 80% power, at the least simulated episodes
  S x (pretraining + rows x objects x (training + validation + 2 m test)).

Writes out/pilot.json and out/pilot.md; out/conditions/ holds the runs (resumable with --resume).
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from backends import parse_backends
from benchmarks.plumbing.cli import OneLineParser, UsageError, positive_int, run_main
from benchmarks.plumbing.presets import StudyPreset
from benchmarks.protocol_suite.calibrate import CalibrationSettings, calibrate, resolve_push_magnitudes
from benchmarks.study.options import check_study_options
from benchmarks.study.runner import (
    CONDITIONS,
    Task,
    pin_pretrained,
    recorded_runs,
    run_pending,
    study_seeds,
)
from benchmarks.study.statistics import intraclass_correlation
from objects.catalog import OBJECT_NAMES, get_spec
from objects.support.executors import LOCAL
from objects.support.files import write_atomic, write_json

PROG = "python -m benchmarks.study.pilot"

PILOT_SEEDS = 6
"""Seeds of the pilot (docs/study-design.md#sizing-the-paper-preset)."""

DETECT = 0.10
"""The pooled paired difference the design must detect."""

FAMILY = 9
"""Comparisons against self-trained in the study's pooled family: Holm's strictest step is alpha / 9."""

SEED_CHOICES = range(6, 31)
TEST_CHOICES = (20, 30, 50, 100)


def pilot_tasks(backends: tuple[str, ...], preset: StudyPreset, seed: int, objects: tuple[str, ...],
                forces: dict) -> list[Task]:
    """The self-trained run and its A/A replicate for every engine, object and seed."""
    return [Task(b, o, "self-trained", "none", s, None, forces.get((o, b)), replicate=r)
            for b in backends for o in objects for s in study_seeds(seed, preset) for r in (0, 1)]


def pilot_figures(outcomes: dict[tuple[str, int, int], list[bool]], objects: tuple[str, ...]) -> dict:
    """What the pilot measured, from (object, seed, replicate) -> test outcomes after the push."""
    seeds = sorted({s for _, s, _ in outcomes})
    paired = [s for s in seeds if all((o, s, r) in outcomes for o in objects for r in (0, 1))]
    per_seed = [float(np.mean([np.mean(outcomes[(o, s, 1)]) - np.mean(outcomes[(o, s, 0)]) for o in objects]))
                for s in paired]
    m = int(np.mean([len(v) for v in outcomes.values()]))
    # v: the per-episode variance of a paired difference (episode e of both networks met the same
    # world state), averaged over the pairs, then scaled to the pooled mean over the objects.
    per_object_v = {o: float(np.mean([np.var(np.subtract(outcomes[(o, s, 1)], outcomes[(o, s, 0)], dtype=float),
                                             ddof=1) for s in paired])) for o in objects}
    v = sum(per_object_v.values()) / len(objects) ** 2
    sd_pairs = float(np.std(per_seed, ddof=1)) if len(per_seed) > 1 else None
    tau2 = None if sd_pairs is None else max(0.0, sd_pairs ** 2 - v / m)
    between = {o: intraclass_correlation([outcomes[(o, s, 0)] for s in seeds if (o, s, 0) in outcomes])
               for o in objects}
    rates = {o: [float(np.mean(outcomes[(o, s, 0)])) for s in seeds if (o, s, 0) in outcomes] for o in objects}
    return {"seeds": len(paired), "test_episodes": m, "aa_pooled_differences": per_seed,
            "aa_sd": sd_pairs, "v_per_episode": v, "v_per_object": per_object_v, "tau2": tau2,
            "self_trained": {o: {"rates": rates[o], "sd_between_networks": float(np.std(rates[o], ddof=1))
                                 if len(rates[o]) > 1 else None, **between[o]} for o in objects}}


def choose_design(figures: dict, preset: StudyPreset, pretrain_episodes: int, rows: int = len(CONDITIONS),
                  objects: int = len(OBJECT_NAMES)) -> dict:
    """The rule: the cheapest (seeds, test episodes) with 80% power for DETECT at alpha / FAMILY."""
    from statsmodels.stats.power import TTestPower  # noqa: PLC0415 - only the rule needs it

    power = TTestPower()
    alpha = 0.05 / FAMILY
    run_episodes = preset.batches * preset.episodes_per_batch + preset.validation_episodes * (preset.batches + 1)
    candidates = []
    for m in TEST_CHOICES:
        sd = float(np.sqrt(figures["tau2"] + figures["v_per_episode"] / m))
        for seeds in SEED_CHOICES:
            achieved = float(power.power(effect_size=DETECT / sd, nobs=seeds, alpha=alpha, alternative="two-sided"))
            cost = seeds * (pretrain_episodes + rows * objects * (run_episodes + 2 * m))
            candidates.append({"seeds": seeds, "test_episodes": m, "sd": sd, "power": achieved, "episodes": cost})
    feasible = [c for c in candidates if c["power"] >= 0.8]
    chosen = min(feasible, key=lambda c: (c["episodes"], c["seeds"])) if feasible else None
    return {"alpha": alpha, "detect": DETECT, "power_goal": 0.8, "chosen": chosen,
            "cheapest_per_m": {str(m): min((c for c in feasible if c["test_episodes"] == m),
                                           key=lambda c: c["episodes"], default=None) for m in TEST_CHOICES}}


def pilot_markdown(result: dict) -> str:
    """pilot.md: the pilot's figures and the rule's choice."""
    lines = [f"# Pilot ({result['preset']}, {', '.join(result['backends'])})", "",
             f"Self-trained networks on {result['pilot_seeds']} seeds, each with an A/A replicate (the same seed, "
             "pretrained start, world states and test episodes; its own fine-tuning draws). Rule: "
             "docs/study-design.md#sizing-the-paper-preset.", ""]
    for backend, entry in result["per_backend"].items():
        f, d = entry["figures"], entry["design"]
        lines += [f"## {backend}", "", f"- paired seeds: {f['seeds']}, test episodes per network: {f['test_episodes']}",
                  "- A/A pooled differences per seed (points): "
                  + ", ".join(f"{x * 100:+.1f}" for x in f["aa_pooled_differences"]),
                  f"- their sd: {f['aa_sd'] * 100:.2f} points; v per episode {f['v_per_episode']:.4f}; "
                  f"tau^2 {f['tau2']:.5f}", "", "| object | self-trained rates over seeds | sd | ICC | DE |",
                  "| --- | --- | --- | --- | --- |"]
        for name, o in f["self_trained"].items():
            icc = "n/a" if o["icc"] is None else f"{o['icc']:.2f}"
            effect = "n/a" if o["design_effect"] is None else f"{o['design_effect']:.1f}"
            sd = "n/a" if o["sd_between_networks"] is None else f"{o['sd_between_networks']:.2f}"
            lines.append(f"| {name} | {', '.join(f'{r:.2f}' for r in o['rates'])} | {sd} | {icc} | {effect} |")
        chosen = d["chosen"]
        lines += ["", "The cheapest design per number of test episodes (power at alpha = "
                  f"{d['alpha']:.4f} for {d['detect'] * 100:.0f} points):", "",
                  "| test episodes | seeds | sd of a pooled difference | power | episodes simulated |",
                  "| --- | --- | --- | --- | --- |"]
        for m, c in d["cheapest_per_m"].items():
            lines.append(f"| {m} | " + ("none up to 30 seeds | | | |" if c is None else
                                        f"{c['seeds']} | {c['sd'] * 100:.2f} | {c['power']:.2f} | {c['episodes']:,} |"))
        lines += ["", "Chosen: " + ("no design within the bounds reaches the goal" if chosen is None else
                                    f"{chosen['seeds']} seeds, {chosen['test_episodes']} test episodes per network"),
                  ""]
    lines += [f"Wall time: {result['wall_s']:.0f} s.", ""]
    return "\n".join(lines)


def run_pilot(backends: tuple[str, ...], preset_name: str, out: Path, seeds: int = PILOT_SEEDS, seed: int = 0,
              workers: int = 1, resume: bool = False, echo=None) -> dict:
    """Run the pilot (or finish it, with resume) and apply the rule; writes pilot.json and pilot.md."""
    started = time.perf_counter()
    preset = replace(check_study_options(backends, preset_name, workers, seed), seeds=seeds)
    runs_dir = out / "conditions"
    runs_dir.mkdir(parents=True, exist_ok=True)
    calibration = calibrate(backends, OBJECT_NAMES, CalibrationSettings(preset.calibration_lifts, seed), workers,
                            None, echo)
    forces = {(o, b): resolve_push_magnitudes("calibrated", get_spec(o), b, calibration)
              for o in OBJECT_NAMES for b in backends}
    tasks = pilot_tasks(backends, preset, seed, OBJECT_NAMES, forces)
    pretrained = pin_pretrained(out, backends, study_seeds(seed, preset), preset.train_settings().pretrain, None,
                                 resume, echo, workers)
    done = recorded_runs(runs_dir, preset, pretrained, tasks) if resume else {}
    pending = [t for t in tasks if t.key not in done]
    failed: dict[str, str] = {}
    with tqdm(total=len(tasks), initial=len(tasks) - len(pending), desc="pilot", unit="run") as bar:
        run_pending(pending, preset, runs_dir, None, pretrained, LOCAL, workers, done, failed, bar)
    result = {"preset": preset_name, "backends": list(backends), "pilot_seeds": seeds, "seed": seed,
              "failed_runs": failed, "per_backend": {}}
    for backend in backends:
        outcomes = {(t.object_name, t.seed, t.replicate): done[t.key]["after"] for t in tasks
                    if t.backend == backend and t.key in done}
        figures = pilot_figures(outcomes, OBJECT_NAMES)
        result["per_backend"][backend] = {
            "figures": figures,
            "design": choose_design(figures, preset, preset.train_settings().pretrain.episodes)
            if figures["tau2"] is not None else None}
    result["wall_s"] = round(time.perf_counter() - started, 1)
    write_json(out / "pilot.json", result)
    write_atomic(out / "pilot.md", pilot_markdown(result))
    return result


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="mujoco", help="mujoco, pybullet, physx or all (default mujoco)")
    parser.add_argument("--preset", default="paper", help="the sizes of the runs (default paper)")
    parser.add_argument("--seeds", type=positive_int, default=PILOT_SEEDS, help=f"pilot seeds (default {PILOT_SEEDS})")
    parser.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
    parser.add_argument("--workers", type=positive_int, default=1, help="worker processes (default 1)")
    parser.add_argument("--out", required=True, metavar="DIR", help="the pilot's folder")
    parser.add_argument("--resume", action="store_true", help="keep the runs already recorded in --out")
    args = parser.parse_args(argv)
    if args.seeds < 2:
        raise UsageError("--seeds must be at least 2: the A/A pairs' spread needs two seeds")
    out = Path(args.out)
    run_pilot(parse_backends(args.backend), args.preset, out, args.seeds, args.seed, args.workers, args.resume,
              lambda line: print(line, file=sys.stderr))
    print(f"wrote {out / 'pilot.json'} and {out / 'pilot.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
