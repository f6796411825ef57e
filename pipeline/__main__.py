"""`python -m pipeline` is the `pdr-batch` command line."""
from pipeline.cli import app

if __name__ == "__main__":
    app(prog_name="pdr-batch")
