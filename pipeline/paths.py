"""Where pdr-batch reads and writes: the names of the manifest, configuration and output files,
the default OUT and configuration, and the package's SQL folder.

Standard library only: the quick no-op check (:mod:`pipeline.quick`) uses them before pandas,
NumPy or DuckDB are imported.
"""
from __future__ import annotations

from pathlib import Path

from pipeline.files import path_state

#: The manifest: recordings.csv (required), segments.csv and events.csv (optional), each or its .xlsx twin.
RECORDINGS = "recordings.csv"
SEGMENTS = "segments.csv"
EVENTS = "events.csv"
#: The configuration a data folder may hold.
CONFIG_FILE = "pdr-batch.toml"

#: In OUT: the results database, the run lock, and the marker of a pdr-batch output folder.
DB_NAME = "results.duckdb"
LOCK_NAME = ".pdr-batch.lock"
MARKER_NAME = ".pdr-batch"


def default_out_dir(data_dir: Path) -> Path:
    """``reports/<name of DATA_DIR>`` below the current folder (DESIGN §3)."""
    return Path("reports") / Path(data_dir).resolve().name


def default_config_path(data_dir: Path) -> Path | None:
    """``DATA_DIR/pdr-batch.toml`` when something is there (a FIFO too: reading it then says why not)."""
    path = Path(data_dir) / CONFIG_FILE
    return None if path_state(path) == "missing" else path


def sql_dir() -> Path:
    """The folder of the SQL files: ``sql/`` of the source tree, or its installed copy ``pipeline/sql``."""
    source = Path(__file__).resolve().parents[1] / "sql"
    if source.is_dir():
        return source
    from importlib import resources  # 10 ms to import: only for an installed copy

    return Path(str(resources.files("pipeline.sql")))
