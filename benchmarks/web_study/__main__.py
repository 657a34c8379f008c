import sys

from benchmarks.web_study.cli import main

if __name__ == "__main__":
    sys.exit(main())
