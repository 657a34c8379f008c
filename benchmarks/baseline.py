"""`python -m benchmarks.baseline`: the regression sweep and its baseline.

The documented command, kept as an entry point; the code is benchmarks.protocol_suite.baseline.
"""

import sys

from benchmarks.protocol_suite.baseline import main

if __name__ == "__main__":
    sys.exit(main())
