"""A run folder's own options, in one place: a new run refuses a folder that holds one,
`--resume` keeps the options the run was started with, and one process at a time writes to it.

Every suite that can be resumed (the protocol suite's run.json, the study's and the multi-object
suite's options file) goes through these: the same messages, the same rule. An option given
again with --resume must equal the run's own; one that differs stops the command in one line
that names each difference.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from benchmarks.plumbing.cli import UsageError

LOCK_FILE = ".lock"
"""In a run folder: the file whose lock its writer holds (and which names that writer)."""


@contextmanager
def run_folder_lock(out: Path) -> Iterator[None]:
    """Hold the run folder's lock for as long as this process writes to the run.

    The lock is the operating system's (flock on LOCK_FILE): it is released when the holder ends,
    by kill -9 too, so a lock left by a process that is gone is free and the next run takes it
    (the file still names the old holder until then). A second writer, a `--resume` of the same
    folder or a new run into it, stops at once. The folder is made if it is missing: take the
    lock only once the options are checked, and check the folder's own state again under it.
    (flock is local to one machine: two machines that share the folder over NFS are not kept
    apart by it.)

    Raises:
        UsageError: If another process holds the lock, naming it.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    handle = open(out / LOCK_FILE, "a+", encoding="utf-8")  # noqa: SIM115 - closed below
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise UsageError(f"{out} is in use by {holder}, which is writing to it; wait for it to end, "
                             "or give another --out") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"process {os.getpid()} on {socket.gethostname()}\n")
        handle.flush()
        try:
            yield
        finally:
            handle.seek(0)
            handle.truncate()
            fcntl.flock(handle, fcntl.LOCK_UN)
    finally:
        handle.close()


def refuse_a_started_run(out: Path, started: bool, what: str = "a run", own: Iterable[str] = ()) -> None:
    """A new run may not write into a folder that already holds one, nor among a user's files.

    Args:
        out: The run's folder.
        started: Whether it already holds a run of this suite.
        what: That run, for the message.
        own: Names this suite writes before `started` holds (a start that failed left them): a
            folder holding only these is still the suite's.

    Raises:
        UsageError: If `started`, naming --resume and --out; if `out` holds anything else.
    """
    if started:
        raise UsageError(f"{out} already holds {what}; use --resume {out} or another --out")
    if out.is_dir():
        others = sorted(entry.name for entry in out.iterdir() if entry.name not in {LOCK_FILE, *own})
        if others:
            shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
            raise UsageError(f"{out} holds files that are not a run's ({shown}); give a new or empty folder as --out")


def read_run_options(path: Path, keys: Iterable[str], unreadable: str) -> dict:
    """The options file of a run being resumed, with `keys` present.

    Raises:
        UsageError: `unreadable`, if the file is missing, not JSON, or lacks a key.
    """
    try:
        stored = json.loads(path.read_text())
        for key in keys:
            stored[key]  # noqa: B018 - shape check
    except (OSError, ValueError, KeyError, TypeError):
        raise UsageError(unreadable) from None
    return stored


class Differences:
    """The options of a --resume command line that differ from the run's own."""

    def __init__(self) -> None:
        self.items: list[str] = []

    def compare(self, flag: str, value, theirs, shown=None) -> None:
        """Note `flag` if the command line's `value` is not the run's `theirs` (`shown` as typed)."""
        if value != theirs:
            self.add(f"{flag} {value if shown is None else shown} (the run has {theirs})")

    def add(self, text: str) -> None:
        self.items.append(text)

    def refuse(self, directory: str | Path) -> None:
        """Stop the command if any option differs.

        Raises:
            UsageError: One line naming every difference.
        """
        if self.items:
            raise UsageError(f"--resume {directory} keeps the run's own options, and these differ from them: "
                             + "; ".join(self.items) + ". Drop them, or start a new run with another --out")
