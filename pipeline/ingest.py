"""Raw recording files -> normalised SI samples in the Parquet warehouse (the only raw-format reader).

DuckDB's readers parse the text or Parquet file, map the manifest's columns (by name or 0-based
index), convert units to SI once (s, m/s², rad/s), and stream the result to Parquet, so memory
stays bounded whatever the file size. A second pass over the Parquet computes the checks of
DESIGN §6; recordings that can be repaired without guessing are rewritten sorted and de-duplicated
with a warning that says what was done; the others raise :class:`~pipeline.errors.DataError`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import duckdb

from pipeline.config import IngestParams
from pipeline.errors import DataError
from pipeline.manifest import TIME_UNITS, RecordingSpec
from pipeline.warehouse import SAMPLE_COLUMNS

G0 = 9.80665  # m/s², standard gravity (unit conversions only)


@dataclass
class IngestResult:
    """What ingest learnt about a recording (all SI)."""

    n_samples: int
    duration_s: float
    t_first_s: float
    fs_hz: float
    fs_nominal_hz: float | None
    has_gyro: bool
    median_norm_ms2: float
    n_gaps: int
    missing_fraction: float
    warnings: list[str] = field(default_factory=list)


def _q(name: str) -> str:
    """Quote an SQL identifier."""
    return '"' + name.replace('"', '""') + '"'


def _lit(text: str) -> str:
    """Quote an SQL string literal."""
    return "'" + text.replace("'", "''") + "'"


def connect(threads: int | None = None, memory_limit: str = "2GB") -> duckdb.DuckDBPyConnection:
    """An in-memory DuckDB connection for ingest work, with bounded memory."""
    con = duckdb.connect()
    con.execute(f"set memory_limit = {_lit(memory_limit)}")
    con.execute("set preserve_insertion_order = true")
    if threads:
        con.execute(f"set threads = {int(threads)}")
    return con


def source_sql(spec: RecordingSpec, path: Path) -> str:
    """The DuckDB table function that reads the raw file with the manifest's reading options."""
    if path.name.lower().endswith(".parquet"):
        return f"read_parquet({_lit(str(path))})"
    opts = []
    if spec.delimiter is not None:
        opts.append(f"delim = {_lit(spec.delimiter)}")
    if spec.has_header is not None:
        opts.append(f"header = {'true' if spec.has_header else 'false'}")
    if spec.skip_rows is not None:
        opts.append(f"skip = {int(spec.skip_rows)}")
    return f"read_csv({_lit(str(path))}{''.join(', ' + o for o in opts)})"


def _describe(con: duckdb.DuckDBPyConnection, src: str, path: Path) -> list[tuple[str, str]]:
    try:
        rows = con.execute(f"describe select * from {src}").fetchall()
    except duckdb.Error as exc:
        msg = str(exc).splitlines()[0]
        raise DataError(f"{path.name}: cannot be parsed as a table ({msg}); check delimiter, skip_rows and has_header") from None
    return [(r[0], r[1]) for r in rows]


def resolve_column(name: str, columns: list[str], role: str, path: Path) -> str:
    """Map a manifest column reference (name, case-insensitive, or 0-based index) to a file column."""
    if name in columns:
        return name
    lowered = {c.lower(): c for c in columns}
    if name.lower() in lowered:
        return lowered[name.lower()]
    if name.isdigit():
        idx = int(name)
        if idx < len(columns):
            return columns[idx]
        raise DataError(f"{path.name}: {role} column index {idx} is out of range; the file has {len(columns)} "
                        f"columns (0-based indices 0–{len(columns) - 1}: {', '.join(columns)})")
    raise DataError(f"{path.name}: {role} column {name!r} not found; the file's columns are: {', '.join(columns)} "
                    f"(wrong delimiter or header row? indices 0–{len(columns) - 1} work too)")


def ingest_recording(spec: RecordingSpec, data_dir: Path, out_path: Path, params: IngestParams,
                     con: duckdb.DuckDBPyConnection | None = None) -> IngestResult:
    """Read one raw file into ``out_path`` (Parquet, columns of the warehouse) and check it.

    Raises
    ------
    DataError
        When the recording cannot be trusted; the message names the file/column and the fix.
    """
    path = Path(data_dir) / spec.path
    if not path.exists():
        raise DataError(f"file {spec.path!r} does not exist")
    try:
        size = path.stat().st_size
        with open(path, "rb"):
            pass
    except OSError as exc:
        raise DataError(f"file {spec.path!r} cannot be read: {exc.strerror}") from None
    if size == 0:
        raise DataError(f"file {spec.path!r} is empty (0 bytes)")
    own = con is None
    con = con or connect()
    try:
        return _ingest(con, spec, path, Path(out_path), params)
    finally:
        if own:
            con.close()


def _ingest(con, spec: RecordingSpec, path: Path, out_path: Path, params: IngestParams) -> IngestResult:
    src = source_sql(spec, path)
    described = _describe(con, src, path)
    columns = [c for c, _ in described]
    types = dict(described)
    warnings: list[str] = []

    acc_cols = [resolve_column(c, columns, "acc", path) for c in spec.acc_columns]
    gyro_cols = [resolve_column(c, columns, "gyro", path) for c in spec.gyro_columns]
    time_col = resolve_column(spec.time_column, columns, "time", path) if spec.time_column else None
    if len(columns) == 1 and len(acc_cols) == 3 and len(set(acc_cols)) == 1:
        raise DataError(f"{path.name}: only one column was found; the delimiter is probably wrong (set `delimiter`)")

    # Columns that DuckDB did not type as numbers: find the first offending value for the message.
    numeric = ("DOUBLE", "FLOAT", "BIGINT", "INTEGER", "SMALLINT", "TINYINT", "HUGEINT", "UBIGINT",
               "UINTEGER", "USMALLINT", "UTINYINT", "DECIMAL")
    for role, cols in (("time", [time_col] if time_col else []), ("acc", acc_cols), ("gyro", gyro_cols)):
        for c in cols:
            if not types[c].upper().startswith(numeric):
                bad = con.execute(
                    f"select {_q(c)} from {src} where {_q(c)} is not null and trim({_q(c)}::varchar) <> '' "
                    f"and try_cast({_q(c)} as double) is null limit 1").fetchone()
                if bad is not None:
                    raise DataError(f"{path.name}: {role} column {c!r} is not numeric (e.g. value {bad[0]!r}); "
                                    "check the column mapping, delimiter and header row")

    def num(c: str) -> str:
        return f"try_cast({_q(c)} as double)"

    acc_f = spec.acc_factor
    gyro_f = spec.gyro_factor if gyro_cols else 1.0
    sel = []
    # Unit conversion to SI happens here, once: acc × factor -> m/s², gyro × factor -> rad/s.
    for out, c in zip(("ax", "ay", "az"), acc_cols, strict=True):
        sel.append(f"{num(c)} * {acc_f!r} as {out}")
    if gyro_cols:
        for out, c in zip(("gx", "gy", "gz"), gyro_cols, strict=True):
            sel.append(f"{num(c)} * {gyro_f!r} as {out}")
    else:
        sel.extend(f"cast('NaN' as double) as {g}" for g in ("gx", "gy", "gz"))

    # The manifest guarantees a rate for counters and for files without a time column, and a
    # time unit for a time column.
    if time_col and spec.time_unit != "samples":
        assert spec.time_unit is not None
        t_expr = f"{num(time_col)} * {TIME_UNITS[spec.time_unit]!r}"  # unit -> s
    else:
        assert spec.sample_rate_hz is not None
        rate = float(spec.sample_rate_hz)
        index = num(time_col) if time_col else "(row_number() over () - 1)"
        t_expr = f"{index} / {rate!r}"  # counter or row index / rate -> s

    tmp = out_path.with_name(out_path.name + ".tmp")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    base = f"select {t_expr} as t_s, {', '.join(sel)} from {src}"
    try:
        # One parse of the raw file: everything goes to Parquet as it is; rows without any
        # accelerometer value (other sensors' rows of an event-style log) are counted and
        # dropped afterwards from the Parquet file, which is cheap to re-read.
        con.execute(f"copy ({base}) to {_lit(str(tmp))} (format parquet)").fetchall()
        pq = f"read_parquet({_lit(str(tmp))})"
        n_total, n_empty = con.execute(
            f"select count(*), count(*) filter (where ax is null and ay is null and az is null) from {pq}").fetchall()[0]
        if n_total == 0:
            raise DataError(f"{path.name}: the file has a header but no data rows")
        if n_empty == n_total:
            raise DataError(f"{path.name}: the acc columns {', '.join(acc_cols)} hold no numbers")
        if n_empty:
            kept = out_path.with_name(out_path.name + ".kept")
            con.execute(f"copy (select * from {pq} where not (ax is null and ay is null and az is null)) "
                        f"to {_lit(str(kept))} (format parquet)").fetchall()
            os.replace(kept, tmp)
    except duckdb.Error as exc:
        tmp.unlink(missing_ok=True)
        msg = str(exc).splitlines()[0]
        raise DataError(f"{path.name}: reading failed: {msg}") from None
    if n_empty:
        warnings.append(f"dropped {n_empty} of {n_total} rows without accelerometer values "
                        "(an event-style log interleaves other sensors' rows)")
    try:
        result = _check_and_finish(con, tmp, out_path, spec, path, params, warnings, bool(gyro_cols))
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return result


def _check_and_finish(con, tmp: Path, out_path: Path, spec: RecordingSpec, path: Path,
                      params: IngestParams, warnings: list[str], has_gyro: bool) -> IngestResult:
    pq = f"read_parquet({_lit(str(tmp))})"
    chans = ["t_s", "ax", "ay", "az"] + (["gx", "gy", "gz"] if has_gyro else [])
    bad_counts = ", ".join(f"count(*) filter (where {c} is null or isnan({c}) or isinf({c}))" for c in chans)
    gyro_q = "quantile_cont(sqrt(gx*gx + gy*gy + gz*gz), 0.99)" if has_gyro else "null"
    # one pass over the Parquet file: bad values per channel and the magnitudes for the unit checks
    row = con.execute(f"select count(*), median(sqrt(ax*ax + ay*ay + az*az)), {gyro_q}, {bad_counts} "
                      f"from {pq}").fetchall()[0]
    n, med_norm, p99_gyro = row[0], row[1], row[2]
    for c, nbad in zip(chans, row[3:], strict=True):
        if nbad:
            first = con.execute(
                f"select rn from (select row_number() over () as rn, {c} as v from {pq}) "
                f"where v is null or isnan(v) or isinf(v) limit 1").fetchall()[0][0]
            what = {"t_s": "time"}.get(c, c)
            raise DataError(f"{path.name}: {nbad} missing, NaN or infinite {what} value(s) "
                            f"(first at data row {first}); fix or remove those rows")
    if n < params.min_samples:
        raise DataError(f"{path.name}: only {n} samples; at least {params.min_samples} are needed")

    # time stamps in file order: steps backwards, repeated stamps, the typical step
    t_min, t_max, n_back, n_dup, med_dt = con.execute(f"""
        with d as (select t_s, t_s - lag(t_s) over () as dt from {pq})
        select min(t_s), max(t_s), count(*) filter (where dt < 0), count(*) filter (where dt = 0),
               median(dt) filter (where dt > 0)
        from d""").fetchall()[0]
    if n_back:  # after sorting, a repeated stamp need not be adjacent in the file
        n_dup = con.execute(f"select count(*) - count(distinct t_s) from {pq}").fetchall()[0][0]
    duration = float(t_max - t_min)
    if n_back > params.max_out_of_order_fraction * n:
        raise DataError(f"{path.name}: {n_back} time stamps go backwards ({100 * n_back / n:.1f}% of rows); "
                        f"the time column {spec.time_column!r} is not a clock, or the file is several logs "
                        "concatenated; split it or choose another time column")
    if med_dt is None or duration <= 0:
        raise DataError(f"{path.name}: all time stamps are equal; check time_column and time_unit")
    if n_dup > params.max_duplicate_fraction * n:
        raise DataError(f"{path.name}: {n_dup} duplicate time stamps ({100 * n_dup / n:.1f}% of rows); "
                        f"check time_unit ({spec.time_unit!r}: too coarse a unit makes stamps collide)")
    repair = n_back > 0 or n_dup > 0
    if n_back:
        warnings.append(f"sorted {n_back} out-of-order time stamps")
    if n_dup:
        warnings.append(f"dropped {n_dup} rows with a duplicate time stamp (kept the first)")

    fs = 1.0 / float(med_dt)
    if duration < params.min_duration_s:
        raise DataError(f"{path.name}: only {duration:.2f} s long; at least {params.min_duration_s:g} s are needed")
    nominal = spec.sample_rate_hz
    if nominal and spec.time_column and spec.time_unit != "samples" and abs(fs - nominal) > 0.1 * nominal:
        warnings.append(f"time stamps give {fs:.1f} Hz but sample_rate_hz says {nominal:g} Hz; using the stamps")

    order = "order by t_s" if n_back else ""
    gaps = con.execute(f"""
        with d as (select t_s - lag(t_s) over ({order}) as dt from {pq})
        select count(*) filter (where dt > {1.5 * float(med_dt)!r}),
               coalesce(sum(dt - {float(med_dt)!r}) filter (where dt > {1.5 * float(med_dt)!r}), 0)
        from d""").fetchall()[0]
    n_gaps, gap_s = int(gaps[0]), float(gaps[1])
    missing = gap_s / duration if duration > 0 else 0.0
    if n_gaps and (spec.time_unit == "samples" or missing > 0.005):
        warnings.append(f"{n_gaps} gap(s) in the time stamps (dropped samples?) totalling {gap_s:.2f} s "
                        f"({100 * missing:.1f}% of the recording)")

    med_norm = float(med_norm)
    lo, hi = params.acc_norm_range_ms2
    if not lo <= med_norm <= hi:
        raw = med_norm / spec.acc_factor
        guess = _suggest_acc_unit(raw)
        hint = f"; the values look like {guess} (median norm {raw:.4g} in the file's unit)" if guess else ""
        raise DataError(f"{path.name}: median acceleration norm is {med_norm:.4g} m/s² with acc_unit "
                        f"{spec.acc_unit!r}, expected about 9.8 (gravity){hint}; set acc_unit accordingly")
    if has_gyro and p99_gyro is not None and p99_gyro > params.max_gyro_rad_s:
        raise DataError(f"{path.name}: gyro magnitude reaches {p99_gyro:.3g} rad/s (99th percentile) with gyro_unit "
                        f"{spec.gyro_unit!r}, more than a body can turn; the values look like deg/s: set gyro_unit = deg/s")

    if repair:
        con.execute(f"""copy (select * from {pq} qualify row_number() over (partition by t_s) = 1 order by t_s)
                        to {_lit(str(out_path))} (format parquet)""")
        tmp.unlink()
        n = con.execute(f"select count(*) from read_parquet({_lit(str(out_path))})").fetchone()[0]
    else:
        os.replace(tmp, out_path)
    return IngestResult(
        n_samples=int(n), duration_s=duration, t_first_s=float(t_min), fs_hz=fs,
        fs_nominal_hz=float(nominal) if nominal else None, has_gyro=has_gyro,
        median_norm_ms2=med_norm, n_gaps=n_gaps, missing_fraction=missing, warnings=warnings,
    )


def _suggest_acc_unit(raw_median_norm: float) -> str | None:
    """Which declared unit would put a raw median norm near 1 g."""
    for unit, factor in (("m/s^2", 1.0), ("g", G0), ("mg", G0 * 1e-3)):
        if 0.6 * G0 <= raw_median_norm * factor <= 1.6 * G0:
            return unit
    return None


def read_arrays(out_path: Path):
    """Load a warehouse Parquet file as numpy arrays: t_s (s), acc (n,3) m/s², gyro (n,3) rad/s or None."""
    import numpy as np
    import pyarrow.parquet as pq

    table = pq.read_table(out_path, columns=list(SAMPLE_COLUMNS))
    t = table.column("t_s").to_numpy()
    acc = np.column_stack([table.column(c).to_numpy() for c in ("ax", "ay", "az")])
    gyro = np.column_stack([table.column(c).to_numpy() for c in ("gx", "gy", "gz")])
    if np.isnan(gyro[: min(len(gyro), 1000)]).all():
        return t, acc, None
    return t, acc, gyro
