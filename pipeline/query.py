"""`pdr-batch query`: read-only SQL on the results database, formatted for people or programs."""
from __future__ import annotations

import json
from pathlib import Path

import duckdb

from pipeline import db as dbm
from pipeline.errors import PdrError
from pipeline.report.common import md_table

FORMATS = ("table", "csv", "json", "markdown")


def run_query(out_dir: Path, sql: str, fmt: str = "table") -> str:
    """Run `sql` on OUT/results.duckdb opened read-only, in a sandbox, and format the result.

    The connection is read-only and cannot reach the file system (DuckDB's
    ``enable_external_access = false``: no COPY, EXPORT, ATTACH, read_csv, INSTALL or LOAD) and
    its settings are locked (``lock_configuration``), so a query can only read the tables.

    Raises
    ------
    PdrError
        Unknown format, a write statement, or an SQL error (with DuckDB's message).
    """
    if fmt not in FORMATS:
        raise PdrError(f"unknown --format {fmt!r}; use one of {', '.join(FORMATS)}")
    con = dbm.open_results(out_dir, read_only=True, sandbox=True)
    try:
        try:
            n_statements = len(con.extract_statements(sql))
            if n_statements > 1:  # DuckDB would run them all and show only the last result
                raise PdrError(f"query takes one SQL statement, this text has {n_statements}; run pdr-batch query "
                               "once for each (or join them into one select)")
            df = con.execute(sql).fetchdf()
        except duckdb.PermissionException as exc:
            msg = str(exc).splitlines()[0]
            raise PdrError(f"query cannot read or write files, attach databases or load extensions; "
                           f"it only reads the tables of results.duckdb ({msg})") from None
        except duckdb.Error as exc:
            msg = str(exc).splitlines()[0]
            if "read-only" in msg.lower() or "read only" in msg.lower():
                raise PdrError(f"query is read-only: the results database cannot be changed ({msg})") from None
            if "configuration has been locked" in msg:
                raise PdrError(f"query cannot change DuckDB's settings ({msg})") from None
            # DuckDB's whole message: its later lines say "Did you mean ...?" or list the candidates
            raise PdrError(f"SQL error: {str(exc).strip()}") from None
    finally:
        con.close()
    if fmt == "csv":
        return df.to_csv(index=False)
    if fmt == "json":
        return json.dumps(json.loads(df.to_json(orient="records", date_format="iso")), indent=2) + "\n"
    if fmt == "markdown":
        return md_table(df, digits=6)
    import pandas as pd

    with pd.option_context("display.max_rows", 200, "display.max_columns", 50, "display.width", 200):
        return df.to_string(index=False) + "\n" if not df.empty else "(no rows)\n"
