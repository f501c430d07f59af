"""``python -m redqp``: the same command line as ``redqp``."""

from redqp.cli import entry

if __name__ == "__main__":
    entry()
