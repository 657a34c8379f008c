"""`python -m benchmarks.human_logs`: the human logs summarised, replayed and checked.

The documented command, kept as an entry point; the code is benchmarks.human.logs_cli.
"""

import sys

from benchmarks.human.logs_cli import main

if __name__ == "__main__":
    sys.exit(main())
