"""Report pages whose tables did not change are not drawn again.

A page is a function of the code and the tables it reads. While a page renders, its connection
records every table its queries name (:class:`ReadLog`); the page's key is the code version and a
digest of each of those tables' rows, stored in ``OUT/warehouse/pages/<page>.json`` with the
files the page wrote (figures, Kalibr files) and their digests. The next run renders the page
again only when that key changed or one of its files is missing or altered; otherwise the page
and its files stay as they are (their bytes are what rendering would write again).

The digests a run took are kept in ``OUT/warehouse/page_digests.json`` under its run id: a run
that reuses that database (pipeline.stages, set inputs unchanged) takes them for the tables it did
not write again instead of reading those tables.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path
from typing import Any

import duckdb

from pipeline.schema import PER_RUN_COLUMNS
from pipeline.stages import sql_inputs

_DESCRIBE = re.compile(r"\bdescribe\s+\"?([a-z_][a-z0-9_]*)\"?", re.I)


class ReadLog:
    """A connection that records the tables its queries name (``from``/``join``, ``describe``, and
    the names asked about in ``information_schema``); everything else is the connection's."""

    def __init__(self, con: duckdb.DuckDBPyConnection):
        self._con = con
        self.tables: set[str] = set()

    def execute(self, sql: str, params: Any = None):
        names = set(sql_inputs(sql)) | {m.group(1).lower() for m in _DESCRIBE.finditer(sql)}
        if "information_schema" in sql.lower() and params:
            values = params.values() if isinstance(params, dict) else params
            names |= {v for v in values if isinstance(v, str)}
        self.tables |= names - {"information_schema"}
        return self._con.execute(sql, params) if params is not None else self._con.execute(sql)

    def __getattr__(self, name: str):
        return getattr(self._con, name)


def table_digest(con: duckdb.DuckDBPyConnection, name: str) -> str:
    """A digest of a table's rows (order-free: the row count and the sum of the rows' hashes), or
    ``missing``; the columns of ``schema.PER_RUN_COLUMNS`` are left out."""
    exists = con.execute("select count(*) from information_schema.tables where table_name = ?", [name]).fetchall()
    if not exists[0][0]:
        return "missing"
    per_run = PER_RUN_COLUMNS.get(name)
    rows = f'(select * exclude ({", ".join(per_run)}) from "{name}")' if per_run else f'"{name}"'
    n, h = con.execute(f"select count(*), sum(hash(t))::varchar from {rows} t").fetchall()[0]
    return f"{n}:{h}"


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _record_path(out_dir: Path, page: str) -> Path:
    return Path(out_dir) / "warehouse" / "pages" / f"{page}.json"


def _key(con: duckdb.DuckDBPyConnection, page: str, tables: list[str], memo: dict[str, str] | None = None) -> str:
    """The page's key: the code version, the page and its tables' digests (``memo``: digests
    already taken of this database, shared by the pages)."""
    from pipeline import code_version

    memo = {} if memo is None else memo
    for t in tables:
        if t not in memo:
            memo[t] = table_digest(con, t)
    parts = [code_version(), page] + [f"{t}={memo[t]}" for t in sorted(tables)]
    return hashlib.sha256(json.dumps(parts).encode()).hexdigest()


def unchanged(con: duckdb.DuckDBPyConnection, out_dir: Path, page: str, memo: dict[str, str] | None = None) -> bool:
    """Whether OUT/<page> and its files are what rendering it from ``con`` would write."""
    out_dir = Path(out_dir)
    try:
        record = json.loads(_record_path(out_dir, page).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    files = {page: record.get("page", ""), **record.get("files", {})}
    for rel, digest in files.items():
        path = out_dir / rel
        if not path.is_file() or _file_digest(path) != digest:
            return False
    return record.get("key") == _key(con, page, record.get("tables", []), memo)


def snapshot(out_dir: Path) -> dict[str, int]:
    """mtime_ns of every file in OUT/figures and OUT/kalibr (to see what a page writes)."""
    out = {}
    for folder in ("figures", "kalibr"):
        d = Path(out_dir) / folder
        if d.is_dir():
            for p in d.iterdir():
                if p.is_file():
                    out[f"{folder}/{p.name}"] = p.stat().st_mtime_ns
    return out


def remember(con: duckdb.DuckDBPyConnection, out_dir: Path, page: str, tables: set[str],
             before: dict[str, int], memo: dict[str, str] | None = None, written: list[str] | None = None) -> None:
    """Store the key of a page just rendered: the tables it read and the files it wrote (those new
    or rewritten since ``before``; or ``written``, paths relative to OUT, for a page rendered
    beside others, whose files a snapshot cannot tell apart)."""
    out_dir = Path(out_dir)
    if written is None:
        after = snapshot(out_dir)
        written = sorted(rel for rel, mtime in after.items() if before.get(rel) != mtime)
    record = {"key": _key(con, page, sorted(tables), memo), "tables": sorted(tables),
              "page": _file_digest(out_dir / page),
              "files": {rel: _file_digest(out_dir / rel) for rel in written}}
    path = _record_path(out_dir, page)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")  # a leftover is removed by the next run
    tmp.write_text(json.dumps(record, indent=1), encoding="utf-8")
    os.replace(tmp, path)


def forget(out_dir: Path, page: str) -> None:
    _record_path(Path(out_dir), page).unlink(missing_ok=True)


def _digests_path(out_dir: Path) -> Path:
    return Path(out_dir) / "warehouse" / "page_digests.json"  # beside the page records, not one of them


def save_digests(out_dir: Path, run_id: str, digests: dict[str, str]) -> None:
    """Keep the table digests taken of run ``run_id``'s database (for :func:`known_digests`)."""
    path = _digests_path(out_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"run_id": run_id, "digests": digests}, indent=1, sort_keys=True), encoding="utf-8")
    os.replace(tmp, path)


def known_digests(out_dir: Path, run_id: str | None, rewritten: tuple[str, ...]) -> dict[str, str]:
    """The digests kept by run ``run_id`` (:func:`save_digests`) but those of the ``rewritten``
    tables, for a database that is that run's with only those tables written again; {} when
    the digests kept are another run's."""
    try:
        kept = json.loads(_digests_path(out_dir).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if run_id is None or kept.get("run_id") != run_id:
        return {}
    return {t: d for t, d in kept.get("digests", {}).items() if t not in rewritten}


def _ledger_path(out_dir: Path) -> Path:
    return Path(out_dir) / "warehouse" / "page_files.json"  # beside the page records, not one of them


def _recorded_files(out_dir: Path, pages: list[str]) -> dict[str, set[str]]:
    """The files each page's record lists ({page: {path relative to OUT}}); a page without a
    readable record is left out."""
    out: dict[str, set[str]] = {}
    for page in pages:
        try:
            record = json.loads(_record_path(Path(out_dir), page).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        out[page] = set(record.get("files", {}))
    return out


def files_written(out_dir: Path, pages: list[str]) -> set[str]:
    """Every file the pages of OUT are known to have written (paths relative to OUT): those the
    page records list now and those kept from earlier runs in ``OUT/warehouse/page_files.json``.
    Taken before the pages are rendered again (rendering a page forgets its record)."""
    try:
        kept = set(json.loads(_ledger_path(out_dir).read_text(encoding="utf-8")).get("files", []))
    except (OSError, ValueError, AttributeError):
        kept = set()
    for files in _recorded_files(out_dir, pages).values():
        kept |= files
    return kept


#: the folders of OUT whose files the pages write (figures, Kalibr files): the only ones pruned
PAGE_FILE_FOLDERS = ("figures", "kalibr")


def prune_page_files(out_dir: Path, pages: list[str], before: set[str]) -> list[str]:
    """Remove the files the pages wrote in an earlier run (``before``, :func:`files_written`) that
    no page's record lists any more (a removed recording's figures and Kalibr file), and keep the
    listed ones as the known files; returns the removed paths (relative to OUT). Only files the
    pages are known to have written are removed, so a file of the user's in OUT/figures stays; and
    nothing is removed when a page has no record (it failed: its files are not known)."""
    out_dir = Path(out_dir)
    recorded = _recorded_files(out_dir, pages)
    if set(recorded) != set(pages):
        return []
    listed = set().union(*recorded.values()) if recorded else set()
    removed = []
    for rel in sorted(before - listed):
        parts = Path(rel).parts
        if len(parts) != 2 or parts[0] not in PAGE_FILE_FOLDERS or parts[1] in ("", ".", ".."):
            continue
        path = out_dir / rel
        if path.is_file() and not path.is_symlink():
            try:
                path.unlink()
            except OSError:
                continue
            removed.append(rel)
    ledger = _ledger_path(out_dir)
    ledger.parent.mkdir(parents=True, exist_ok=True)
    tmp = ledger.with_name(f".{ledger.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"files": sorted(listed)}, indent=1), encoding="utf-8")
    os.replace(tmp, ledger)
    return removed
