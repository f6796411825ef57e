"""The results database: connections, the sql/ stage files, atomic replacement and the run lock."""
from __future__ import annotations

import errno
import fcntl
import os
import re
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import Iterator

import duckdb
import pandas as pd

from pipeline.errors import PdrError

DB_NAME = "results.duckdb"
LOCK_NAME = ".pdr-batch.lock"
_STAGE_RE = re.compile(r"^(\d{3})_([a-z0-9_]+)\.sql$")


def sql_dir() -> Path:
    """The folder of the SQL files: ``sql/`` of the source tree, or its installed copy ``pipeline/sql``."""
    source = Path(__file__).resolve().parents[1] / "sql"
    if source.is_dir():
        return source
    return Path(str(resources.files("pipeline.sql")))


def stage_files(folder: Path | None = None) -> list[tuple[str, Path]]:
    """The set-based stages in order: (table name, file) for every ``NNN_name.sql``."""
    folder = folder or sql_dir()
    out = []
    for path in sorted(folder.glob("*.sql")):
        m = _STAGE_RE.match(path.name)
        if m:
            out.append((m.group(2), path))
    return out


def read_sql(path: Path) -> str:
    """The text of one SQL file without a trailing semicolon (so it can be wrapped)."""
    return path.read_text(encoding="utf-8").strip().rstrip(";")


def scalar(con: duckdb.DuckDBPyConnection, sql: str, params: list | dict | None = None):
    """The single value of a query that returns one row (count(*), max(...))."""
    row = con.execute(sql, params).fetchone()
    if row is None:
        raise RuntimeError(f"query returned no row: {sql}")
    return row[0]


def run_stage(con: duckdb.DuckDBPyConnection, table: str, path: Path, params: dict | None = None) -> int:
    """Materialise one SQL stage file (a single select) as a table; returns its row count."""
    sql = read_sql(path)
    con.execute(f'create or replace table "{table}" as {sql}', params or None).fetchall()
    return scalar(con, f'select count(*) from "{table}"')


def table_names(con: duckdb.DuckDBPyConnection) -> set[str]:
    return {r[0] for r in con.execute("select table_name from information_schema.tables").fetchall()}


def create_from_frame(con: duckdb.DuckDBPyConnection, table: str, df: pd.DataFrame) -> None:
    """Create (or replace) a table from a DataFrame; a public table gets the contract's columns and types."""
    from pipeline import schema

    # A cursor of its own: registering a frame is refused while the connection holds a partly
    # fetched result (DuckDB >= 2), which callers need not know about.
    cur = con.cursor()
    try:
        cur.register("_frame", df)
        cur.execute(f'create or replace table "{table}" as select * from _frame').fetchall()
        cur.unregister("_frame")
    finally:
        cur.close()
    if table in schema.BY_NAME:
        schema.conform(con, table)


@contextmanager
def run_lock(out_dir: Path) -> Iterator[Path]:
    """Hold an exclusive lock on OUT for the duration of a run (another run on OUT fails at once)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / LOCK_NAME
    fh = open(path, "a+")
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        fh.seek(0)
        holder = fh.read().strip() or "unknown"
        fh.close()
        if exc.errno in (errno.EAGAIN, errno.EACCES):
            raise PdrError(f"another pdr-batch run is writing {out_dir} (lock {path}, pid {holder}); "
                           "wait for it to finish") from None
        raise
    try:
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        yield path
    finally:
        fh.seek(0)
        fh.truncate()
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        fh.close()


def new_database_path(out_dir: Path) -> Path:
    """Where a run builds its database before the atomic swap."""
    path = out_dir / f".{DB_NAME}.building-{os.getpid()}"
    for stale in (path, Path(str(path) + ".wal")):
        stale.unlink(missing_ok=True)
    return path


def swap_into_place(building: Path, out_dir: Path) -> Path:
    """Atomically replace OUT/results.duckdb by the freshly built database."""
    final = out_dir / DB_NAME
    os.replace(building, final)
    Path(str(building) + ".wal").unlink(missing_ok=True)
    return final


def open_results(out_dir: Path, read_only: bool = True) -> duckdb.DuckDBPyConnection:
    """Open OUT/results.duckdb (read-only by default), with a clear error when it is absent."""
    path = Path(out_dir) / DB_NAME
    if not path.exists():
        raise PdrError(f"{path} does not exist; run `pdr-batch run DATA_DIR --out {out_dir}` first")
    try:
        return duckdb.connect(str(path), read_only=read_only)
    except duckdb.Error as exc:
        raise PdrError(f"{path}: cannot be opened: {str(exc).splitlines()[0]}") from None
