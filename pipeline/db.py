"""The results database: connections, the sql/ stage files, atomic replacement and the run lock."""
from __future__ import annotations

import errno
import fcntl
import logging
import os
import re
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import duckdb
import pandas as pd

from pipeline import quick
from pipeline.errors import DiskFullError, PdrError
from pipeline.files import path_state
from pipeline.paths import DB_NAME, LOCK_NAME, MARKER_NAME, sql_dir
from pipeline.procs import pid_alive

log = logging.getLogger("pdr-batch")
STAGE_RE = re.compile(r"^(\d{3})_([a-z0-9_]+)\.sql$")


def stage_files(folder: Path | None = None) -> list[tuple[str, Path]]:
    """The set-based stages in order: (table name, file) for every ``NNN_name.sql``."""
    folder = folder or sql_dir()
    out = []
    for path in sorted(folder.glob("*.sql")):
        m = STAGE_RE.match(path.name)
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


#: The text of the file (MARKER_NAME) that marks a folder as a pdr-batch output folder (written by the first run on it).
MARKER_TEXT = ("This folder is written by pdr-batch (results.duckdb, *.md, figures/, warehouse/).\n"
               "pdr-batch replaces what it wrote here on every run; keep your own files elsewhere.\n")
BUILDING_GLOB = f".{DB_NAME}.building-*"

#: Locks this process holds (POSIX locks do not exclude the process holding them).
_HELD: set[str] = set()
_HELD_GUARD = threading.Lock()


def _out_error(out_dir: Path, exc: OSError) -> PdrError:
    """A user's message for an output folder that cannot be created or written."""
    state = path_state(out_dir)
    if isinstance(exc, (FileExistsError, NotADirectoryError)) or state == "file":
        return PdrError(f"output folder {out_dir} is a file, not a folder; give a folder with --out")
    if isinstance(exc, PermissionError):
        return PdrError(f"output folder {out_dir} cannot be written (permission denied); "
                        "give a folder you may write with --out")
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return PdrError(f"the disk holding {out_dir} is full ({exc.strerror}); free some space and run again")
    return PdrError(f"output folder {out_dir} cannot be written: {exc.strerror or exc}")


def lock_is_free(out_dir: Path) -> bool:
    """Whether a run could take OUT's lock now: probed with a non-blocking POSIX lock, released at once.

    For tools that watch a run from outside (the kill bench, the fault tests); True when there is
    no lock file yet.
    """
    probe = quick.lock_probe(out_dir)
    return probe is None or probe[0]


@contextmanager
def run_lock(out_dir: Path, wait_s: float = 0.0) -> Iterator[Path]:
    """Hold the exclusive write lock of OUT for the duration of a run, ``simulate`` or ``report``.

    The lock is a POSIX record lock (``fcntl.lockf``) on ``OUT/.pdr-batch.lock``: it belongs to
    this process alone — forked worker processes do not hold it — and the kernel releases it when
    the process dies, however it dies. The file holds the holder's pid; finding a pid there when
    the lock is free means a previous run was killed: that is said in a warning, and the dead
    run's leftover build files are removed (:func:`remove_leftovers`).

    Parameters
    ----------
    wait_s : how long (s) to wait for another holder to finish before giving up; 0 = fail at once.

    Raises
    ------
    PdrError
        Another process holds the lock, or OUT cannot be created or written.
    """
    out_dir = Path(out_dir)
    path = out_dir / LOCK_NAME
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _out_error(out_dir, exc) from None
    key = str(path.resolve())
    deadline = time.monotonic() + max(wait_s, 0.0)
    while True:
        # A POSIX lock is dropped when its process closes *any* descriptor of the file: so the
        # file is opened only when this process does not hold the lock already.
        with _HELD_GUARD:
            if key in _HELD:
                holder = "this process"
            else:
                try:
                    fh = os.fdopen(os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644), "r+")
                except OSError as exc:
                    raise _out_error(out_dir, exc) from None
                try:
                    fcntl.lockf(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                    _HELD.add(key)
                    quick.forget(out_dir)  # before anything in OUT changes: no quick answer until a run records one
                    break
                except OSError as exc:
                    fh.seek(0)
                    holder = "pid " + (fh.read().strip() or "unknown")
                    fh.close()
                    if exc.errno not in (errno.EAGAIN, errno.EACCES):
                        raise _out_error(out_dir, exc) from None
        if time.monotonic() >= deadline:
            raise PdrError(f"another pdr-batch run is writing {out_dir} (lock {path}, {holder}); "
                           "wait for it to finish")
        time.sleep(0.2)
    try:
        fh.seek(0)
        previous = fh.read().strip()
        if previous and previous != str(os.getpid()):
            alive = previous.isdigit() and pid_alive(int(previous))
            log.warning("a previous pdr-batch run on %s (pid %s) did not finish (%s); its lock is taken over "
                        "and its leftover files removed; the results of the last finished run are kept",
                        out_dir, previous, "killed?" if not alive else "it no longer holds the lock")
        removed = remove_leftovers(out_dir)
        if removed:
            log.info("removed %d leftover build file(s) of an interrupted run in %s", len(removed), out_dir)
        try:
            fh.seek(0)
            fh.truncate()
            fh.write(str(os.getpid()))
            fh.flush()
        except OSError as exc:
            raise _out_error(out_dir, exc) from None
        yield path
    finally:
        try:
            fh.seek(0)
            fh.truncate()
            fh.flush()
        except OSError:
            pass
        with _HELD_GUARD:
            _HELD.discard(key)
            fh.close()  # closing the descriptor releases the POSIX lock


def remove_leftovers(out_dir: Path) -> list[Path]:
    """Remove the build files of runs that were killed (call only while holding the lock).

    Those are ``.results.duckdb.building-<pid>`` and its ``.wal``, page files being written
    (``.*.md.tmp-*``) and the warehouse's half-written ``*.tmp`` files: while the lock is held no
    other run is writing them.
    """
    out_dir = Path(out_dir)
    found = list(out_dir.glob(BUILDING_GLOB)) + list(out_dir.glob(".*.tmp-*"))
    warehouse = out_dir / "warehouse"
    if warehouse.is_dir():
        found += [p for p in warehouse.rglob("*.tmp") if p.is_file()]
    removed = []
    for p in found:
        try:
            p.unlink()
            removed.append(p)
        except FileNotFoundError:
            pass
        except OSError as exc:
            log.warning("cannot remove the leftover file %s: %s", p, exc.strerror)
    return removed


def is_output_folder(out_dir: Path) -> bool:
    """Whether OUT is a pdr-batch output folder, or empty but for a lock file.

    A pdr-batch output folder has the marker file ``OUT/.pdr-batch``, or (written before the
    marker existed) both the lock file and ``warehouse/state``. A folder holding only a
    results.duckdb (a copied database, for `pdr-batch report`) is one too.
    """
    out_dir = Path(out_dir)
    if (out_dir / MARKER_NAME).is_file():
        return True
    if (out_dir / LOCK_NAME).is_file() and (out_dir / "warehouse" / "state").is_dir():
        return True
    return all(p.name in (LOCK_NAME, MARKER_NAME, DB_NAME) for p in out_dir.iterdir())


def claim_output_folder(out_dir: Path, force: bool = False) -> None:
    """Refuse an OUT that holds files which are not pdr-batch's own, unless ``force``.

    Raises
    ------
    PdrError
        OUT is a file, cannot be read, or is a non-empty folder without the pdr-batch marker.
    """
    out_dir = Path(out_dir)
    state = path_state(out_dir)
    if state == "missing":
        return
    if state != "a folder":
        if state == "file" or not state.startswith("not accessible"):
            raise PdrError(f"output folder {out_dir} is {'a file' if state == 'file' else state}, not a folder; "
                           "give a folder with --out")
        raise PdrError(f"output folder {out_dir} is {state}; give a folder you may write with --out")
    try:
        ours = is_output_folder(out_dir)
        some = [] if ours else sorted(p.name for p in out_dir.iterdir())[:5]
    except OSError as exc:
        raise _out_error(out_dir, exc) from None
    if not ours and not force:
        raise PdrError(f"output folder {out_dir} is not empty and was not written by pdr-batch "
                       f"(it holds {', '.join(some)}{', ...' if len(some) == 5 else ''}; no {MARKER_NAME} marker); "
                       "give an empty or new folder with --out, or add --force to let pdr-batch replace "
                       "its own files (results.duckdb, *.md, figures/, warehouse/) there")


def write_marker(out_dir: Path) -> None:
    """Mark OUT as a pdr-batch output folder (idempotent)."""
    path = Path(out_dir) / MARKER_NAME
    if not path.is_file():
        try:
            path.write_text(MARKER_TEXT, encoding="utf-8")
        except OSError as exc:
            raise _out_error(Path(out_dir), exc) from None


@contextmanager
def building_database(out_dir: Path) -> Iterator[Path]:
    """The path where a new results database is built; removed (with its WAL) when the build fails.

    A full disk becomes :class:`DiskFullError` (the previous database is untouched), another
    DuckDB I/O error a :class:`PdrError`.
    """
    building = new_database_path(out_dir)
    try:
        yield building
    except BaseException as exc:
        remove_building(building)
        if isinstance(exc, (OSError, duckdb.Error)) and is_disk_full(exc):
            raise disk_full(out_dir, exc) from None
        if isinstance(exc, duckdb.IOException):
            raise PdrError(f"cannot build the new results database in {out_dir}: {str(exc).splitlines()[0]} "
                           "(the previous results are kept)") from None
        raise


def new_database_path(out_dir: Path) -> Path:
    """Where a run builds its database before the atomic swap."""
    path = out_dir / f".{DB_NAME}.building-{os.getpid()}"
    for stale in (path, Path(str(path) + ".wal")):
        stale.unlink(missing_ok=True)
    return path


def remove_building(building: Path) -> None:
    """Remove a build database and its WAL (after a failed or interrupted build)."""
    for p in (Path(building), Path(str(building) + ".wal")):
        try:
            p.unlink(missing_ok=True)
        except OSError:
            pass


def is_disk_full(exc: BaseException) -> bool:
    """Whether a DuckDB or OS error says the disk (or quota) is full."""
    if isinstance(exc, OSError):
        return exc.errno in (errno.ENOSPC, errno.EDQUOT)
    text = str(exc).lower()
    return "no space left" in text or "disk quota" in text or "disk is full" in text


def disk_full(out_dir: Path | str, exc: BaseException) -> DiskFullError:
    """The user's message for a full disk (not the recordings' fault; nothing is lost)."""
    reason = getattr(exc, "strerror", None) or str(exc).splitlines()[0]
    return DiskFullError(f"the disk holding {out_dir} is full ({reason}); free some space and run again "
                         "(the previous results are kept; recordings already processed are not redone)")


def swap_into_place(building: Path, out_dir: Path) -> Path:
    """Atomically replace OUT/results.duckdb by the freshly built database."""
    final = out_dir / DB_NAME
    os.replace(building, final)
    Path(str(building) + ".wal").unlink(missing_ok=True)
    return final


#: DuckDB settings of a sandboxed connection: no file system, no extensions, settings locked.
#: The connection that builds results.duckdb runs on one thread: DuckDB's parallel aggregates add
#: floating-point numbers in an order that varies from run to run, so equal inputs would give
#: tables that differ in the last bits (sums of eq. 14 over walks). The set stages are small.
BUILD_CONFIG: dict[str, str | bool | int | float | list[str]] = {"threads": 1}

SANDBOX_CONFIG = {
    "enable_external_access": False,
    "autoinstall_known_extensions": False,
    "autoload_known_extensions": False,
    "allow_community_extensions": False,
    "lock_configuration": True,
}


def held_advice(exc: BaseException) -> str:
    """What to do when DuckDB could not lock a database file because another process holds it
    (a user's `duckdb` shell or a notebook with the file open for writing): '' for other errors."""
    text = str(exc)
    if "Could not set lock" not in text and "Conflicting lock" not in text:
        return ""
    import re

    pid = re.search(r"\(PID (\d+)\)", text)
    who = f"process {pid.group(1)}" if pid else "another program"
    return (f"; {who} has it open for writing (a duckdb shell, a notebook?): close it there, or open it "
            "read-only (`duckdb -readonly`), and run again")


def open_results(out_dir: Path, read_only: bool = True, sandbox: bool = False) -> duckdb.DuckDBPyConnection:
    """Open OUT/results.duckdb (read-only by default), with a clear error when it is absent.

    With ``sandbox`` the connection cannot touch any other file nor change its own settings
    (:data:`SANDBOX_CONFIG`): what ``pdr-batch query`` runs a user's SQL on.
    """
    path = Path(out_dir) / DB_NAME
    if not path.is_file():
        raise PdrError(f"{path} does not exist; run `pdr-batch run DATA_DIR --out {out_dir}` first")
    try:
        return duckdb.connect(str(path), read_only=read_only, config=dict(SANDBOX_CONFIG) if sandbox else {})
    except duckdb.Error as exc:
        raise PdrError(f"{path}: cannot be opened: {str(exc).splitlines()[0]}{held_advice(exc)}") from None
