"""python -m benchmarks.analytic_checks (benchmarks/analytic_checks/cli.py)."""

import sys

from benchmarks.analytic_checks.cli import main

if __name__ == "__main__":
    sys.exit(main())
