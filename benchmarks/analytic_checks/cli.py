"""python -m benchmarks.analytic_checks: the seven analytic checks in every engine, with a verdict each.

    python -m benchmarks.analytic_checks --backend all --out runs/checks

runs the slip, squeeze-out, lifted squeeze-out, twist-out, pivot and landing checks (docs/analytic-checks.md) at
both frictions and at each fraction of the analytic threshold in --fractions, and the walk check
at its own fractions of its reach, and writes to the
--out folder: trials.jsonl (each trial as it finishes), results.json and results.md (the
thresholds, every trial, and each engine's verdict per check), results.png (each engine's measure
against the load), and recording.rrd (every trial but the slip's at 0.8, 1 and 1.2 of the
threshold, and every walk trial, every engine side by side). It exits 0 whatever the
verdicts: they are findings, written down, not failures of the command.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from backends import engine_settings, parse_backends
from backends.world.scene import make_scene
from benchmarks.analytic_checks.trials import (
    ABOVE,
    BELOW,
    CHECKS,
    FRICTIONS,
    UNITS,
    Trial,
    fractions_for,
    run_trial,
    threshold,
    verdict,
)
from benchmarks.plumbing.cli import OneLineParser, UsageError, engine_overrides, run_main
from objects.support.files import write_atomic, write_json

DEFAULT_FRACTIONS = (0.6, 0.8, 1.0, 1.2, 1.4)
RECORDED_FRACTIONS = (BELOW, 1.0, ABOVE)


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="python -m benchmarks.analytic_checks", description=__doc__.split("\n\n")[0])
    parser.add_argument("--backend", default="all", help="an engine, or all (default)")
    parser.add_argument("--checks", default=",".join(CHECKS),
                        help=f"comma-separated, of {', '.join(CHECKS)} (default: all)")
    parser.add_argument("--fractions", default=",".join(f"{f:g}" for f in DEFAULT_FRACTIONS),
                        help="the loads, as fractions of the analytic threshold, comma-separated, each in (0, 5] "
                             f"(default {','.join(f'{f:g}' for f in DEFAULT_FRACTIONS)}; the verdict reads those "
                             f"<= {BELOW:g} and >= {ABOVE:g})")
    parser.add_argument("--set", action="append", default=[], metavar="ENGINE.KEY=VALUE",
                        help="override an engine setting, e.g. --set physx.solver=PGS (repeatable)")
    parser.add_argument("--out", required=True, help="a new or empty folder for the results")
    parser.add_argument("--no-rrd", action="store_true", help="do not write recording.rrd")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("python -m benchmarks.analytic_checks", _main, argv)


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    engines = parse_backends(args.backend)
    checks = _checks(args.checks)
    fractions = _fractions(args.fractions)
    overrides = engine_overrides(args.set, engines)
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UsageError(f"--out {out} is not a new or empty folder")
    out.mkdir(parents=True, exist_ok=True)
    recorder = None
    if not args.no_rrd:
        from benchmarks.analytic_checks.recording import ChecksRecorder

        recorder = ChecksRecorder(out / "recording.rrd", engines, make_scene("gripper", _any_object()))
    started = time.monotonic()
    trials: list[Trial] = []
    recorded = 0
    try:
        with open(out / "trials.jsonl", "a", encoding="utf-8") as log:
            for check in checks:
                for friction in FRICTIONS:
                    for fraction in fractions_for(check, fractions, friction):
                        # The slip steps the engine itself and has no frames; the others are
                        # recorded at the margins and the threshold (the walk at each of its
                        # fractions), one trial index for every engine.
                        traced = (recorder is not None and check != "slip"
                                  and (check == "walk" or any(math.isclose(fraction, f) for f in RECORDED_FRACTIONS)))
                        for engine in engines:
                            trial, result, scene = run_trial(check, engine, friction, fraction, overrides[engine],
                                                             trace=traced)
                            trials.append(trial)
                            log.write(json.dumps(trial.to_json()) + "\n")
                            log.flush()
                            if traced:
                                recorder.add(recorded, trial, scene, result)
                            print(_line(trial), flush=True)
                        recorded += int(traced)
    finally:
        if recorder is not None:
            recorder.close()
    results = summarise(trials, engines, checks, overrides, time.monotonic() - started)
    write_json(out / "results.json", results)
    write_atomic(out / "results.md", report(results))
    from benchmarks.analytic_checks.figure import write_figure

    write_figure(out / "results.png", trials)
    written = "results.json, results.md, results.png" + ("" if recorder is None else " and recording.rrd")
    print(f"wrote {written} to {out}")
    return 0


def _checks(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in CHECKS]
    if not names or unknown:
        raise UsageError(f"--checks takes {', '.join(CHECKS)}; got {text!r}")
    return names


def _fractions(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--fractions takes comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) and 0.0 < v <= 5.0 for v in values):
        raise UsageError(f"--fractions must each lie in (0, 5], got {text!r}")
    return tuple(sorted(set(values)))


def _any_object():
    from benchmarks.analytic_checks.trials import squeeze_cylinder

    return squeeze_cylinder(FRICTIONS[0])


def _line(trial: Trial) -> str:
    unit, scale = UNITS[trial.check]
    if trial.check == "walk":
        return (f"walk {trial.engine} mu {trial.friction:g} at {trial.fraction:g} x reach "
                f"({trial.load * scale:.3g} {unit} along): {trial.outcome} {trial.measure * scale:.2f} {unit} "
                f"(least {trial.detail['front_rim_mm']:.2f})")
    return (f"{trial.check} {trial.engine} mu {trial.friction:g} at {trial.fraction:g} x threshold "
            f"({trial.load * scale:.3g} {unit}): {trial.outcome}")


def summarise(trials: list[Trial], engines, checks, overrides: dict, wall_s: float) -> dict:
    """results.json: the thresholds, the trials, and each engine's verdict per check."""
    return {
        "thresholds": {c: {f"{mu:g}": threshold(c, mu) for mu in FRICTIONS} for c in checks},
        "verdicts": {c: {e: verdict([t for t in trials if t.check == c and t.engine == e]) for e in engines}
                     for c in checks},
        "trials": [t.to_json() for t in trials],
        "settings": {e: engine_settings(e, overrides[e]) for e in engines},
        "wall_s": round(wall_s, 1),
    }


def report(results: dict) -> str:
    """results.md: per check, the threshold, each engine's outcome at every fraction, and its verdict."""
    lines = ["# Analytic checks", "",
             "Each engine against a threshold derived from the shared contact model before any engine ran "
             "(docs/analytic-checks.md). An engine passes a check if it holds the object at every load up to "
             f"{BELOW:g} of the threshold and loses it at every load from {ABOVE:g}, at both frictions (the "
             f"landing: lands up to {BELOW:g}, clears from {ABOVE:g}); the walk if the cylinder walked at least "
             f"{BELOW:g} of the least walk a rigid base gives, at every offset.", ""]
    trials = [Trial(**t) for t in results["trials"]]
    for check, thresholds in results["thresholds"].items():
        unit, scale = UNITS[check]
        shown = ", ".join(f"mu {mu}: {value * scale:.4g} {unit}" for mu, value in thresholds.items())
        ours = [t for t in trials if t.check == check]
        if check == "walk":
            lines += _walk_report(ours, results["verdicts"][check], shown)
            continue
        lines += [f"## {check.replace('_', '-')}", "", f"Threshold: {shown}.", ""]
        fractions = sorted({t.fraction for t in ours})
        lines += ["| engine | mu | " + " | ".join(f"{f:g}" for f in fractions) + " | verdict |",
                  "|---|---|" + "---|" * len(fractions) + "---|"]
        for engine, judged in results["verdicts"][check].items():
            for mu in FRICTIONS:
                cells = {t.fraction: t.outcome for t in ours if t.engine == engine and t.friction == mu}
                say = "passes" if judged["passes"] else "fails: " + "; ".join(judged["failures"])
                lines.append(f"| {engine} | {mu:g} | " + " | ".join(cells.get(f, "") for f in fractions)
                             + f" | {say if mu == FRICTIONS[0] else ''} |")
        lines.append("")
    lines.append(f"Wall time {results['wall_s']:.0f} s.")
    return "\n".join(lines) + "\n"


def _walk_report(trials: list[Trial], verdicts: dict, reach: str) -> list[str]:
    """The walk's section of results.md: each engine's walk beside the analytic ones, per trial."""
    lines = ["## walk", "", f"Reach (the offset along the closing axis that the open finger clears): {reach}. "
             "Walk of the cylinder's axis across the pads by the time the other finger met it, mm; the least "
             "walk a rigid base gives (its front rim), the base bearing opposite the contact, a base spinning "
             "freely.", "",
             "| engine | mu | along (mm) | walk | least | opposite rim | spinning freely | outcome |",
             "|---|---|---|---|---|---|---|---|"]
    for trial in sorted(trials, key=lambda t: (t.engine, t.friction, t.fraction)):
        d = trial.detail
        lines.append(f"| {trial.engine} | {trial.friction:g} | {trial.load * 1000.0:.2f} | {d['walk_mm']:.2f} | "
                     f"{d['front_rim_mm']:.2f} | {d['opposite_rim_mm']:.2f} | {d['centre_mm']:.2f} | {trial.outcome} |")
    lines.append("")
    for engine, judged in verdicts.items():
        say = "passes" if judged["passes"] else "fails: " + "; ".join(judged["failures"])
        lines.append(f"- {engine}: {say}")
    return lines + [""]


if __name__ == "__main__":
    sys.exit(main())
