"""``python -m redqp``: the same command line as ``redqp``."""

import sys

from redqp.cli import main

if __name__ == "__main__":
    sys.exit(main())
