"""`python -m benchmarks.calibrate`: the push-magnitude calibration.

The documented command, kept as an entry point; the code is benchmarks.protocol_suite.calibrate.
"""

import sys

from benchmarks.protocol_suite.calibrate import main

if __name__ == "__main__":
    sys.exit(main())
