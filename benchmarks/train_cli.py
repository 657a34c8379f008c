"""`python -m benchmarks.train_cli`: the train suite's command line.

The documented command, kept as an entry point; the code is benchmarks.learning.cli.
"""

import sys

from benchmarks.learning.cli import main

if __name__ == "__main__":
    sys.exit(main())
