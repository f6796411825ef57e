"""`python -m pipeline` and the `pdr-batch` console script: the command line.

A `pdr-batch run` that would find nothing changed, and `--version`, are answered first with the
standard library alone (pipeline/quick.py); everything else goes to the typer app in pipeline/cli.py.
"""
from __future__ import annotations

import sys


def main() -> None:
    from pipeline import quick

    code = quick.answer(sys.argv[1:])
    if code is not None:
        raise SystemExit(code)
    from pipeline.cli import app

    app(prog_name="pdr-batch")


if __name__ == "__main__":
    main()
