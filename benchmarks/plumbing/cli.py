"""What every command line of the project shares: a user's mistake is one line and exit code 2.

`run_main` runs a command's body and turns any `HagbenchError` (the one base of the project's
user-facing errors, objects.support.errors) into `<prog>: error: <message>` on stderr and exit code 2;
a file that cannot be written or read (a full disk, a permission, a path that is a folder) is one
line too, exit code 1, with its traceback in ERROR_LOG beside that file; anything else is a bug and
keeps its traceback. `positive_int` and `non_negative_int` are the argparse types of
the options every command counts with (--workers, --seed, ...), so each is checked where it is parsed.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from backends import BACKEND_NAMES, engine_settings, parse_setting
from objects.catalog import OBJECT_NAMES, get_spec
from objects.support.errors import HagbenchError
from objects.support.executors import ExecutorChoice

SUITE_NAMES: tuple[str, ...] = ("protocol", "train", "study", "multi-object")
"""What `python -m benchmarks.run --suite NAME` runs: the protocol suite (the default), the train
suite, the study and the multi-object experiment."""


class UsageError(HagbenchError):
    """A bad option or input: reported in one line with exit code 2, without a traceback."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise UsageError instead of printing usage and exiting."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def positive_int(text: str) -> int:
    """An argparse type: a whole number of at least 1 (--workers, counts of episodes or repeats).

    Its refusal is argparse's one line, e.g. `argument --workers: must be at least 1, got 0`.
    """
    value = _whole_number(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """An argparse type: a whole number of at least 0 (--seed).

    Its refusal is argparse's one line, e.g. `argument --seed: must be a whole number >= 0, got -1`.
    """
    value = _whole_number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {value}")
    return value


def _whole_number(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        # The words argparse itself uses for type=int.
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None


def parse_object_names(text: str | None) -> tuple[str, ...]:
    """An --objects value: comma-separated study objects, each once, in the order given; None is all.

    Raises:
        UsageError: If it names no object; ObjectError: if it names an unknown one.
    """
    names = list(OBJECT_NAMES) if text is None else [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UsageError(f"--objects names no object; choose from {', '.join(OBJECT_NAMES)}")
    for name in names:
        get_spec(name)
    return tuple(dict.fromkeys(names))


ERROR_LOG = "hagbench-error.log"
"""Beside a file that could not be written: the traceback of that failure (appended)."""


def run_main(prog: str, body: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None) -> int:
    """Run a command's body; returns its exit code (0 if it returned None), or 2 after printing
    a user's mistake as `<prog>: error: <message>` in one line on stderr, or 1 after one line for
    a file the machine would not let it write or read (the traceback goes to ERROR_LOG)."""
    try:
        code = body(argv)
    except HagbenchError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        path = error.filename2 or error.filename
        if path is None:
            raise
        print(f"{prog}: error: cannot write or read {path}: {error.strerror or error}. What finished is kept: "
              f"fix this, then continue a run with --resume ({_keep_traceback(error, Path(path))})", file=sys.stderr)
        return 1
    return 0 if code is None else int(code)


def _keep_traceback(error: OSError, path: Path) -> str:
    """Append the traceback to ERROR_LOG beside `path` (or in the temporary folder); says where."""
    text = "".join(traceback.format_exception(error))
    for folder in (path.parent, Path(tempfile.gettempdir())):
        try:
            with open(folder / ERROR_LOG, "a", encoding="utf-8") as log:
                log.write(text)
            return f"the traceback is in {folder / ERROR_LOG}"
        except OSError:
            continue
    return "no room was left for the traceback"


def add_run_options(
    parser: argparse.ArgumentParser,
    *,
    out_default: str,
    preset_help: str,
    resumable: bool = True,
    recording: str | None = None,
    workers_help: str = "worker processes",
) -> None:
    """The options every suite shares, with one name and one meaning in all of them.

    Args:
        parser: The suite's parser.
        out_default: What --out defaults to, for its help.
        preset_help: What the presets are, for --preset's help.
        resumable: Whether the suite can finish an interrupted run (--resume).
        recording: What the suite records in Rerun, for --no-rrd's help; None if it records
            nothing, and then --no-rrd is accepted (one command line serves every suite) and says so.
        workers_help: What the worker processes run.
    """
    parser.add_argument("--backend", default="all", help=f"engine: {', '.join(BACKEND_NAMES)} or all (default all)")
    parser.add_argument("--preset", default="standard", help=f"{preset_help} (default standard)")
    parser.add_argument("--out", default=None, help=f"run directory (default {out_default})")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the run (default 0)")
    parser.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1,
                        help=f"{workers_help} (default: the number of cores, {os.cpu_count() or 1} here; more than "
                             "the cores of this machine runs as many as there are cores, unless --force-workers)")
    parser.add_argument("--force-workers", action="store_true",
                        help="start every --workers process even where that is more than this machine's cores")
    parser.add_argument("--executor", default="local", help="where the parallel work runs: local (this machine's "
                        "process pool, default) or dask (a dask.distributed cluster: docs/distributed.md)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="with --executor dask: the cluster's scheduler (tcp://host:8786); without it the run "
                             "starts a LocalCluster of --workers processes")
    if resumable:
        parser.add_argument("--resume", default=None, metavar="DIR",
                            help="finish an interrupted run in DIR (the run's own options are kept)")
    parser.add_argument("--no-rrd", action="store_true",
                        help=f"do not write {recording}" if recording is not None
                        else "accepted for every suite; this one writes no Rerun recording")


def given_options(build_parser: Callable[[], argparse.ArgumentParser], argv: Sequence[str]) -> dict:
    """The options the command line itself gives (no defaults), by destination."""
    parser = build_parser()
    for action in parser._actions:
        action.default = argparse.SUPPRESS
    return vars(parser.parse_args(list(argv)))


def check_output_file(path: Path, flag: str = "--out") -> Path:
    """Refuse, before any work, an output file that could not be written at the end: a folder, or
    a path under something that is not a writable folder (a missing folder is made when the file is
    written, so the nearest one that exists decides). Nothing is created here.

    Raises:
        UsageError: Naming the path and what is wrong with it.
    """
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{flag} {path} is a folder; give the file to write")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise UsageError(f"cannot write {flag} {path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write {flag} {path}: the folder {folder} is not writable")
    return path


LONG_RUN_S = 3600.0
"""A run estimated to take longer than this says so before it starts."""


def long_run_warning(work_s: float, workers: int, what: str, unit: str) -> str | None:
    """The line that opens a run whose estimated work, `work_s` seconds of one core spread over
    `workers`, is more than LONG_RUN_S: how long, and how to stop it; None for a shorter run.
    `what` says what runs ("2250 episodes"), `unit` what the speeds are of ("episode", "run")."""
    seconds = work_s / max(1, workers)
    if seconds <= LONG_RUN_S:
        return None
    plural = "s" if workers != 1 else ""
    return (f"hagbench: a long run: about {seconds / 3600:.1f} hours for {what} on {workers} worker{plural} (at "
            f"the {unit} speeds measured on a 2-core machine); Ctrl-C stops it and --resume continues")


def capped_workers(args: argparse.Namespace) -> int:
    """--workers, at most this machine's cores where the workers run here (the local pool, or an
    embedded dask cluster) unless --force-workers; a line on stderr says when it is capped. A
    cluster at --scheduler runs on its own machines, and is not capped."""
    cores = os.cpu_count() or 1
    if args.workers <= cores or args.force_workers or args.scheduler is not None:
        return args.workers
    print(f"hagbench: --workers {args.workers} is more than this machine's {cores} cores; starting {cores} "
          "(--force-workers starts them all)", file=sys.stderr)
    return cores


def executor_choice(args: argparse.Namespace) -> ExecutorChoice:
    """The run's executor (--executor, --scheduler), checked: a scheduler's address is parsed and
    reached (ExecutorChoice.check_scheduler) before anything runs.

    Raises:
        ExecutorError: An unknown executor, --scheduler without dask, an address that is not one,
            or a scheduler that cannot be reached or is not a dask scheduler.
    """
    choice = ExecutorChoice(args.executor, args.scheduler)
    choice.check_scheduler()  # a few seconds at most, before any run folder is made
    return choice


def engine_overrides(texts: list[str], backends: tuple[str, ...]) -> dict[str, dict]:
    """The --set overrides per backend, each checked for name, type and range and kept as its checked value."""
    overrides: dict[str, dict] = {b: {} for b in backends}
    for text in texts:
        engine, key, value = parse_setting(text)
        if engine not in overrides:
            raise UsageError(f"--set {text}: {engine} is not among the backends of this run")
        overrides[engine][key] = engine_settings(engine, {key: value})[key]
    return overrides
