"""A run folder's own options, in one place: a new run refuses a folder that holds one, and
`--resume` keeps the options the run was started with.

Every suite that can be resumed (the protocol suite's run.json, the study's and the multi-object
suite's options file) goes through these: the same messages, the same rule. An option given
again with --resume must equal the run's own; one that differs stops the command in one line
that names each difference.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from benchmarks.plumbing.cli import UsageError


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
        others = sorted(entry.name for entry in out.iterdir() if entry.name not in set(own))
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
