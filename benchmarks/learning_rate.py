"""`python -m benchmarks.learning_rate`: the learning-rate rule.

The documented command, kept as an entry point; the code is benchmarks.learning.learning_rate.
"""

import sys

from benchmarks.learning.learning_rate import main

if __name__ == "__main__":
    sys.exit(main())
