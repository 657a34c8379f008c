"""The study suites' command line: `python -m benchmarks.run --suite study|multi-object ...`.

    python -m benchmarks.run --suite study --backend all --preset standard
    python -m benchmarks.run --suite multi-object --backend mujoco --preset smoke
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime, timezone
from pathlib import Path

from adversaries.log_reader import resolve_logs_dir
from backends import parse_backends
from benchmarks.cli import OneLineParser, UsageError, add_run_options, executor_choice, run_main
from benchmarks.multi_object import run_multi_object
from benchmarks.presets import PRESET_NAMES
from benchmarks.study import PUSH_MAGNITUDE_CHOICES, run_study

SUITES = ("study", "multi-object")

PROG = "python -m benchmarks.run --suite study|multi-object"


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROG,
                     description="Reproduce the study in one or both engines.")
    parser.add_argument("--suite", required=True, help=" or ".join(SUITES))
    add_run_options(parser, out_default="runs/<suite>-<UTC time>/", preset_help=", ".join(PRESET_NAMES),
                    workers_help="worker processes over the runs and the pretraining")
    parser.add_argument("--human-logs", default=None, metavar="DIR",
                        help="folder holding the study's logs/ (default $HAGBENCH_HUMAN_LOGS)")
    parser.add_argument("--push-magnitudes", default="calibrated", choices=PUSH_MAGNITUDE_CHOICES,
                        help="study only: calibrated (benchmarks.calibrate, cached; the default) or study (the "
                             "logged magnitudes)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    executor = executor_choice(args)
    if args.suite not in SUITES:
        raise UsageError(f"unknown suite {args.suite!r}; choose from {', '.join(SUITES)}")
    backends = parse_backends(args.backend)
    out = Path(args.resume or args.out or Path("runs") / (
        f"{args.suite}-" + datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")))
    # Every study suite has human-derived conditions: find the logs before anything runs.
    logs = resolve_logs_dir(args.human_logs)
    echo = lambda line: print(line, file=sys.stderr)  # noqa: E731
    if args.suite == "study":
        run_study(backends, args.preset, out, seed=args.seed, human_logs=logs, resume=args.resume is not None,
                  workers=args.workers, echo=echo, push_magnitudes=args.push_magnitudes, executor=executor)
    else:
        run_multi_object(backends, args.preset, out, seed=args.seed, human_logs=logs,
                         resume=args.resume is not None, workers=args.workers, echo=echo, executor=executor)
    print(f"wrote {out / 'results.json'} and {out / 'results.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
