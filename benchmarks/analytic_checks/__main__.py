import sys

from benchmarks.analytic_checks.cli import main

sys.exit(main())
