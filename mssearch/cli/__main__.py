"""``python -m mssearch.cli``: the command line (what the ``mssearch`` script runs)."""

from mssearch.cli import console

if __name__ == "__main__":
    console()
