"""`python -m benchmarks.executor_perf`: the executors' overhead measured.

The documented command, kept as an entry point; the code is benchmarks.perf.executors.
"""

import sys

from benchmarks.perf.executors import main

if __name__ == "__main__":
    sys.exit(main())
