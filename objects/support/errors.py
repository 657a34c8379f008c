"""The project's user-facing errors: one base, and the objects package's own.

Every mistake a user can make (a bad option, a missing file, a name that is not one of the
choices) raises a subclass of `HagbenchError` whose message says what was wrong and what is
allowed. The command lines turn any of them into one line on stderr and exit code 2
(benchmarks.plumbing.cli.run_main); anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class HagbenchError(Exception):
    """A user's mistake, reported in one line: what was wrong, and what would be right."""


class ObjectError(HagbenchError, ValueError):
    """An object name, mesh file or physical parameter that cannot be used, with why."""
