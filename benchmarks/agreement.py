"""`python -m benchmarks.agreement`: the engines' agreement over several runs, and what the analytic checks explain.

The documented command, kept as an entry point; the code is benchmarks.analytic_checks.agreement.
"""

import sys

from benchmarks.analytic_checks.agreement import main

if __name__ == "__main__":
    sys.exit(main())
