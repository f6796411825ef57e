"""`pdr-batch init`: look at the files in a data folder and guess a recordings.csv row for each.

The guesses are written for a person to correct in a spreadsheet: delimiter, header and skipped
lines come from DuckDB's CSV sniffer; the time column is the first column that increases
monotonically; the accelerometer columns are the three whose vector norm is near gravity in some
unit; gyro columns are found by name (gyr, gyro, rate, omega); units follow from magnitudes.
"""
from __future__ import annotations

import re
from pathlib import Path

import duckdb
import numpy as np

from pipeline.ingest import _lit
from pipeline.manifest import EVENTS, FILE_SUFFIXES, RECORDINGS, SEGMENTS, relative_posix

G0 = 9.80665
_GYRO_NAME = re.compile(r"gyr|gyro|rate|omega|angvel|rot", re.I)
_ACC_NAME = re.compile(r"acc|^a[_-]?[xyz]$|^[xyz]$", re.I)
_TIME_NAME = re.compile(r"time|^t$|^t[_-]|stamp|^ts|packet|counter|sample", re.I)


def find_data_files(data_dir: Path) -> list[Path]:
    skip = {RECORDINGS, SEGMENTS, EVENTS}
    files = []
    for path in sorted(Path(data_dir).rglob("*")):
        if path.is_file() and path.name not in skip and path.name.lower().endswith(FILE_SUFFIXES):
            if any(part.startswith(".") for part in path.relative_to(data_dir).parts):
                continue
            files.append(path)
    return files


def sniff_file(path: Path, data_dir: Path, n_rows: int = 5000) -> dict[str, object]:
    """A best-guess recordings.csv row for one file, with a `notes` entry saying what is unsure."""
    rel = relative_posix(path, data_dir)
    stem = rel.rsplit(".", 2 if rel.lower().endswith(".gz") else 1)[0].replace("/", "_")
    row: dict[str, object] = {"recording_id": stem, "path": rel}
    notes: list[str] = []
    con = duckdb.connect()
    try:
        if path.name.lower().endswith(".parquet"):
            rel_sql = f"read_parquet({_lit(str(path))})"
        else:
            sniff = con.execute(f"select Delimiter, HasHeader, SkipRows from sniff_csv({_lit(str(path))})").fetchone()
            if sniff is None:
                row["notes"] = "could not be read as a table: DuckDB found no CSV dialect"
                return row
            delim, header, skip = sniff
            row["delimiter"] = {",": "comma", "\t": "tab", ";": "semicolon", " ": "space", "|": "|"}.get(delim, delim)
            row["has_header"] = "yes" if header else "no"
            row["skip_rows"] = int(skip)
            rel_sql = f"read_csv({_lit(str(path))})"
        df = con.execute(f"select * from {rel_sql} limit {n_rows}").fetchdf()
    except duckdb.Error as exc:
        row["notes"] = f"could not be read as a table: {str(exc).splitlines()[0]}"
        return row
    finally:
        con.close()
    numeric = [c for c in df.columns if np.issubdtype(df[c].dtype, np.number)]
    names_are_generic = all(re.fullmatch(r"column\d+", str(c)) for c in df.columns)
    ref = (lambda c: str(list(df.columns).index(c))) if names_are_generic else (lambda c: str(c))

    time_col = None
    for c in numeric:
        v = df[c].to_numpy(dtype=float)
        d = np.diff(v)
        if len(v) > 10 and np.all(d >= 0) and np.mean(d > 0) > 0.9:
            if time_col is None or (_TIME_NAME.search(str(c)) and not _TIME_NAME.search(str(time_col))):
                time_col = c
            if _TIME_NAME.search(str(c)) or names_are_generic:
                break
    candidates = [c for c in numeric if c != time_col]
    acc_cols, acc_unit = _guess_acc(df, candidates)
    if acc_cols:
        row["acc_columns"] = ",".join(ref(c) for c in acc_cols)
        row["acc_unit"] = acc_unit
    else:
        notes.append("no three columns with a norm near gravity: fill acc_columns and acc_unit")
    rest = [c for c in candidates if c not in (acc_cols or [])]
    gyro = [c for c in rest if _GYRO_NAME.search(str(c))][:3]
    if len(gyro) == 3:
        row["gyro_columns"] = ",".join(ref(c) for c in gyro)
        g = np.linalg.norm(df[gyro].to_numpy(dtype=float), axis=1)
        unit = "deg/s" if ("deg" in " ".join(map(str, gyro)).lower() or "dps" in " ".join(map(str, gyro)).lower()
                           or np.nanpercentile(g, 99) > 20) else "rad/s"
        row["gyro_unit"] = unit
    if time_col is not None:
        row["time_column"] = ref(time_col)
        v = df[time_col].to_numpy(dtype=float)
        d = np.median(np.diff(v)[np.diff(v) > 0])
        unit, note = _guess_time_unit(d, v)
        row["time_unit"] = unit
        if note:
            notes.append(note)
    else:
        notes.append("no time column found: fill sample_rate_hz")
    m = re.search(r"(\d+(?:\.\d+)?)\s*hz", path.name, re.I)
    if m and (time_col is None or row.get("time_unit") == "samples"):
        row["sample_rate_hz"] = float(m.group(1))
        notes.append(f"sample_rate_hz {m.group(1)} taken from the file name")
    elif time_col is None or row.get("time_unit") == "samples":
        notes.append("fill sample_rate_hz")
    row["notes"] = "; ".join(notes)
    return row


def _guess_acc(df, candidates) -> tuple[list | None, str | None]:
    named = [c for c in candidates if _ACC_NAME.search(str(c))]
    orders = [named[:3]] if len(named) >= 3 else []
    orders += [candidates[i:i + 3] for i in range(len(candidates) - 2)]
    for cols in orders:
        norm = np.nanmedian(np.linalg.norm(df[cols].to_numpy(dtype=float), axis=1))
        for unit, factor in (("m/s^2", 1.0), ("g", G0), ("mg", G0 * 1e-3)):
            if 0.7 * G0 <= norm * factor <= 1.4 * G0:
                return list(cols), unit
    return None, None


def _guess_time_unit(median_dt: float, values: np.ndarray) -> tuple[str, str | None]:
    """Unit of a time column from its median step: which unit gives a rate of 1–2000 Hz."""
    if np.allclose(values, np.round(values)) and median_dt == 1:
        return "samples", "time column counts samples: check sample_rate_hz"
    for unit, factor in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9)):
        fs = 1.0 / (median_dt * factor)
        if 1.0 <= fs <= 5000.0:
            return unit, None
    return "s", f"time step {median_dt:g} fits no unit well: check time_unit"
