"""What every command line of the project shares: a user's mistake is one line and exit code 2.

`run_main` runs a command's body and turns any `HagbenchError` (the one base of the project's
user-facing errors, objects.errors) into `<prog>: error: <message>` on stderr and exit code 2; anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn, TypeVar

from objects.errors import HagbenchError

Args = TypeVar("Args")


class UsageError(HagbenchError):
    """A bad option or input: reported in one line with exit code 2, without a traceback."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise UsageError instead of printing usage and exiting."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def run_main(prog: str, body: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None) -> int:
    """Run a command's body; returns its exit code (0 if it returned None), or 2 after printing
    a user's mistake as `<prog>: error: <message>` in one line on stderr."""
    try:
        code = body(argv)
    except HagbenchError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
    return 0 if code is None else int(code)
