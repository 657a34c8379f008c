"""`python -m benchmarks.human`: a person as the adversary (the code is benchmarks.human.session)."""

import sys

from benchmarks.human.session import main

if __name__ == "__main__":
    sys.exit(main())
