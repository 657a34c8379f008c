"""`python -m benchmarks.perf`: engine speed measured (the code is benchmarks.perf.engines)."""

import sys

from benchmarks.perf.engines import main

if __name__ == "__main__":
    sys.exit(main())
