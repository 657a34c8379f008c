"""`python -m benchmarks.compare`: two protocol runs compared.

The documented command, kept as an entry point; the code is benchmarks.protocol_suite.compare.
"""

import sys

from benchmarks.protocol_suite.compare import main

if __name__ == "__main__":
    sys.exit(main())
