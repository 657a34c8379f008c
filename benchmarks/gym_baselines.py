"""`python -m benchmarks.gym_baselines`: baseline agents in the Gymnasium environment.

The documented command, kept as an entry point; the code is benchmarks.gym.baselines.
"""

import sys

from benchmarks.gym.baselines import main

if __name__ == "__main__":
    sys.exit(main())
