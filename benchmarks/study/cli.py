"""The study suites' command line: `python -m benchmarks.run --suite study|multi-object ...`.

    python -m benchmarks.run --suite study --backend all --preset standard
    python -m benchmarks.run --suite multi-object --backend mujoco --preset smoke
    python -m benchmarks.run --suite study --merge runs/mujoco-paper runs/pybullet-paper --out runs/both-paper
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime, timezone
from pathlib import Path

from adversaries.human_logs.log_reader import resolve_logs_dir
from backends import parse_backends
from benchmarks.plumbing.cli import (
    OneLineParser,
    UsageError,
    add_run_options,
    capped_workers,
    executor_choice,
    given_options,
    parse_object_names,
    run_main,
)
from benchmarks.plumbing.presets import PRESET_NAMES
from benchmarks.plumbing.records import RUN_FILE
from benchmarks.plumbing.run_folder import Differences, read_run_options, refuse_a_started_run, run_folder_lock
from benchmarks.protocol_suite.calibrate import PUSH_MAGNITUDE_CHOICES
from benchmarks.study.options import OPTIONS_FILE, check_study_options, study_objects
from objects.support.files import write_json

SUITES = ("study", "multi-object")

PROG = "python -m benchmarks.run --suite study|multi-object"


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROG,
                     description="Reproduce the study in one or more engines (MuJoCo, PyBullet, PhysX).")
    parser.add_argument("--suite", required=True, help=" or ".join(SUITES))
    add_run_options(parser, out_default="runs/<suite>-<UTC time>/", preset_help=", ".join(PRESET_NAMES),
                    workers_help="worker processes over the runs and the pretraining")
    parser.add_argument("--human-logs", default=None, metavar="DIR",
                        help="folder holding the study's logs/ (default $HAGBENCH_HUMAN_LOGS)")
    parser.add_argument("--push-magnitudes", default="calibrated", choices=PUSH_MAGNITUDE_CHOICES,
                        help="study only: calibrated (benchmarks.protocol_suite.calibrate, cached; the default) or "
                             "study (the "
                             "logged magnitudes)")
    parser.add_argument("--objects", default=None, metavar="NAMES",
                        help="study only: the study objects whose rows run, comma-separated (default all five); "
                             "the table and its statistics then cover these")
    parser.add_argument("--merge", nargs="+", default=None, metavar="DIR",
                        help="study only: put the runs of these study folders (each of other engines, the same "
                             "preset, seed and push magnitudes) into the new folder --out and write their joint "
                             "report, running nothing")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    executor = executor_choice(args)
    if args.suite not in SUITES:
        raise UsageError(f"unknown suite {args.suite!r}; choose from {', '.join(SUITES)}")
    if args.merge is not None:
        return _merge(args, given_options(build_parser, argv), executor)
    out = Path(args.resume or args.out or Path("runs") / (
        f"{args.suite}-" + datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")))
    given = given_options(build_parser, argv)
    options = _run_options(args, out, given)
    backends = tuple(options["backends"])
    # Every study suite has human-derived conditions: find the logs before anything runs.
    logs = resolve_logs_dir(args.human_logs)
    # Checked before the run folder is written to.
    check_study_options(backends, options["preset"], args.workers, options["seed"])
    workers = capped_workers(args)
    # One writer at a time: a second run or resume of this folder stops here, in one line.
    with run_folder_lock(out):
        # Read again under the lock: another run may have started in the folder meanwhile.
        options = _run_options(args, out, given)
        write_json(out / OPTIONS_FILE, options)
        # The runner needs torch and the statistics: imported once the options are checked, so that
        # a bad one is refused at once.
        from benchmarks.study.multi_object import run_multi_object
        from benchmarks.study.runner import StudyRequest, run_study

        echo = lambda line: print(line, file=sys.stderr)  # noqa: E731
        request = StudyRequest(backends, options["preset"], out, seed=options["seed"], human_logs=logs,
                               resume=args.resume is not None, workers=workers, echo=echo, executor=executor,
                               objects=study_objects(options))
        try:
            if args.suite == "study":
                run_study(request, push_magnitudes=options["push_magnitudes"])
            else:
                run_multi_object(request)
                print(f"wrote {out / 'results.json'} and {out / 'results.md'}", file=sys.stderr)  # run_study says it
        except KeyboardInterrupt:
            print(f"\ninterrupted: the finished runs are in {out}; continue with --resume {out}", file=sys.stderr)
            return 130
    return 0


MERGE_TAKES_FROM_FOLDERS = {"backend": "--backend", "preset": "--preset", "seed": "--seed",
                            "push_magnitudes": "--push-magnitudes", "objects": "--objects", "resume": "--resume"}
"""Options a merge takes from the folders it merges, so that the command line may not give them."""


def _merge(args: argparse.Namespace, given: dict, executor) -> int:
    """--merge: the folders' runs into the new folder --out, and their joint report."""
    if args.suite != "study":
        raise UsageError("--merge applies to --suite study only")
    if args.out is None:
        raise UsageError("--merge needs --out, the new folder to put the runs in")
    clashing = [flag for key, flag in MERGE_TAKES_FROM_FOLDERS.items() if key in given]
    if clashing:
        raise UsageError(f"--merge takes {', '.join(clashing)} from the folders it merges; drop them")
    from benchmarks.study.merge import plan_merge, write_merge
    from benchmarks.study.runner import StudyRequest, run_study

    out = Path(args.out)
    plan = plan_merge([Path(f) for f in args.merge], out)
    logs = resolve_logs_dir(args.human_logs)  # checked, like the folders, before anything is written
    options = plan.options
    backends = tuple(options["backends"])
    check_study_options(backends, options["preset"], args.workers, options["seed"])
    write_merge(plan)
    run_study(StudyRequest(backends, options["preset"], out, seed=options["seed"], human_logs=logs,
                           workers=capped_workers(args), echo=lambda line: print(line, file=sys.stderr),
                           executor=executor,
                           objects=study_objects(options)),
              report_only=True, push_magnitudes=options.get("push_magnitudes", "calibrated"))
    return 0


def _run_options(args: argparse.Namespace, out: Path, given: dict) -> dict:
    """The run's options: the command line's for a new run, the folder's own for --resume.

    A resumed run keeps the options it was started with; one given again must be equal. A run
    folder from before OPTIONS_FILE existed takes the command line's, as it did then.
    """
    options = {"suite": args.suite, "backends": list(parse_backends(args.backend)), "preset": args.preset,
               "seed": args.seed}
    if args.suite == "study":
        options["push_magnitudes"] = args.push_magnitudes
        options["objects"] = list(parse_object_names(args.objects))
    elif args.objects is not None:
        raise UsageError("--objects applies to --suite study only: the multi-object experiment trains on all five")
    path = out / OPTIONS_FILE
    # What a run writes once its options are checked: the study its conditions/, multi-object its results.
    started = (out / "conditions").is_dir() or (out / "results.json").exists()
    if args.resume is None:
        refuse_a_started_run(out, started, f"a {args.suite} run", own=(OPTIONS_FILE,))
        return options
    if (out / RUN_FILE).exists():
        raise UsageError(f"--resume {out} holds a protocol run ({RUN_FILE}), not a {args.suite} run; "
                         f"finish it with python -m benchmarks.run --resume {out}")
    if not started:
        raise UsageError(f"--resume {out} is not a study or multi-object run folder (no runs recorded)")
    if not path.exists():
        return options
    stored = read_run_options(path, ("backends", "preset", "seed"),
                              f"--resume {out}: its {OPTIONS_FILE} is not readable")
    flags = {"suite": "--suite", "backends": "--backend", "preset": "--preset", "seed": "--seed",
             "push_magnitudes": "--push-magnitudes", "objects": "--objects"}
    given = {("backends" if key == "backend" else key) for key in given}
    if args.suite == "study":
        stored = {**stored, "objects": list(study_objects(stored))}  # a folder from before --objects ran all
    differences = Differences()
    for key, flag in flags.items():
        if key in given and options.get(key) != stored.get(key):
            differences.add(f"{flag} {_shown(options.get(key))} (the run has {_shown(stored.get(key))})")
    differences.refuse(out)
    return stored


def _shown(value) -> str:
    return ",".join(value) if isinstance(value, list) else str(value)


if __name__ == "__main__":
    sys.exit(main())
