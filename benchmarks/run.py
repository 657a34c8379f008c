"""`python -m benchmarks.run`: every suite from one command; --suite picks the wing that runs it.

The protocol suite (the default) is benchmarks.protocol_suite.cli, the train suite
benchmarks.learning.cli, the study and the multi-object experiment benchmarks.study.cli. Each
parses its own options; `--suite NAME --help` lists them.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

SUITE_MODULES = {"protocol": "benchmarks.protocol_suite.cli", "train": "benchmarks.learning.cli",
                 "study": "benchmarks.study.cli", "multi-object": "benchmarks.study.cli"}
"""The command line of each suite (benchmarks.plumbing.cli.SUITE_NAMES)."""

SUITE_FLAG_SUITES = ("study", "multi-object")
"""Suites whose command line serves two of them and is told which by --suite."""


def main(argv: Sequence[str] | None = None) -> int:
    """Hand the command line to its suite's; returns the exit code (2 for a user's mistake)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    probe = argparse.ArgumentParser(add_help=False)
    probe.add_argument("--suite", default="protocol")
    known, rest = probe.parse_known_args(argv)
    if known.suite == "protocol" or known.suite not in SUITE_MODULES:
        # The protocol suite's own parser refuses an unknown suite, in one line.
        return importlib.import_module(SUITE_MODULES["protocol"]).main(argv)
    cli = importlib.import_module(SUITE_MODULES[known.suite])
    if "-h" in rest or "--help" in rest:
        return cli.main(["--help"])
    return cli.main([*rest, "--suite", known.suite] if known.suite in SUITE_FLAG_SUITES else rest)


if __name__ == "__main__":
    sys.exit(main())
