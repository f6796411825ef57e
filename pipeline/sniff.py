"""`pdr-batch init`: look at the files in a data folder and draft a recordings.csv row for each.

The drafts are written for a person to correct in a spreadsheet, and every guess that is not
sure says so in ``notes``:

- reading options (delimiter, header, skipped lines) come from DuckDB's CSV sniffer after the
  same probe ingest uses (encoding, decimal comma, short rows of an event-style log);
- sensor columns are taken as whole triples of one name stem (``m_accG_x/y/z``; never
  ``m_acc_y, m_acc_z, m_accG_x``), by sensor kind (acc / gyro / other); of two acceleration
  triples the one that includes gravity is preferred;
- units follow from the names when they say so, otherwise from magnitudes, pooled over all files
  with the same header (a standing file alone cannot tell rad/s from deg/s);
- files with the same header get the same columns and units.

A file that cannot be read gets a row whose ``notes`` say why; the other files are drafted.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd

from pipeline.columns import (
    ACC_UNIT_WORDS,
    ANGLE_AXES,
    GYRO_UNIT_WORDS,
    TIME_NAME,
    TIME_UNIT_WORDS,
    Triple,
    find_triples,
    names_sensors,
    row_sensor_values,
    sensor_kind,
    split_name,
    unit_from_words,
)
from pipeline.config import IngestParams
from pipeline.db import MARKER_NAME
from pipeline.errors import PdrError
from pipeline.ingest import _includes_gravity, _lit, duckdb_message, preamble_rate_hz, probe_text, reading_options
from pipeline.manifest import EVENTS, FILE_SUFFIXES, RECORDINGS, SEGMENTS, RecordingSpec, relative_posix
from pipeline.paths import CONFIG_FILE

_DELIM_WORDS = {",": "comma", "\t": "tab", ";": "semicolon", " ": "space", "|": "|"}


def walk_files(data_dir: Path) -> list[Path]:
    """Every file under ``data_dir``, following symbolically linked folders (as `check` and `run`
    follow a linked path), each real folder entered once (a link back up is not a loop), sorted."""
    seen: set[str] = set()
    out: list[Path] = []
    for root, dirs, files in os.walk(data_dir, followlinks=True):
        real = os.path.realpath(root)
        if real in seen:
            dirs[:] = []
            continue
        seen.add(real)
        dirs.sort()
        out.extend(Path(root) / f for f in files)
    return sorted(out)


def output_folders(data_dir: Path, files: list[Path] | None = None) -> list[Path]:
    """Folders under ``data_dir`` that pdr-batch wrote (a run's OUT: the ``.pdr-batch`` marker, or
    an older version's results.duckdb beside warehouse/): their Parquet and CSV files are results,
    not recordings."""
    files = walk_files(data_dir) if files is None else files
    found = {p.parent for p in files if p.name == MARKER_NAME}
    found |= {p.parent for p in files if p.name == "results.duckdb" and (p.parent / "warehouse").is_dir()}
    return sorted(found)


def find_data_files(data_dir: Path) -> list[Path]:
    """The recording files under ``data_dir`` (symlinked folders followed): known suffixes, not the
    manifest, nothing hidden and nothing inside a pdr-batch output folder (:func:`output_folders`)."""
    skip = {RECORDINGS, SEGMENTS, EVENTS}
    every = walk_files(data_dir)
    outputs = output_folders(data_dir, every)
    files = []
    for path in every:
        if path.name in skip or not path.name.lower().endswith(FILE_SUFFIXES):
            continue
        if any(part.startswith(".") for part in path.relative_to(data_dir).parts):
            continue
        if any(out in path.parents for out in outputs):
            continue
        if path.is_file() or path.is_symlink():  # a broken link is listed: its row says why
            files.append(path)
    return files


@dataclass
class FileEvidence:
    """What one file shows: its reading options, columns and the magnitudes of its candidates."""

    path: Path
    row: dict[str, object]
    notes: list[str] = field(default_factory=list)
    columns: list[str] = field(default_factory=list)
    generic: bool = False
    time_col: str | None = None
    time_step: float | None = None  # median positive step of the time column, its own unit
    triples: list[Triple] = field(default_factory=list)
    dc: dict[tuple, float] = field(default_factory=dict)  # triple columns -> median |window mean|, raw unit
    p99: dict[tuple, float] = field(default_factory=dict)  # triple columns -> 99th pct of the norm, raw unit
    constant: set[str] = field(default_factory=set)  # numeric columns with one value in every row read
    failed: bool = False
    #: an event-style log's column naming each row's sensor, and its accelerometer / gyro values
    sensor_col: str | None = None
    sensor_values: dict[str, str] = field(default_factory=dict)
    #: columns DuckDB read as date-times (ISO 8601 stamps; their values here are s since 1970 UTC)
    iso_cols: set[str] = field(default_factory=set)
    #: the rows read, raw unit: the time column's values and each triple's (n, 3) values (for the
    #: per-file gyro unit check of :func:`_gyro_unit_notes`)
    time_values: np.ndarray | None = None
    samples: dict[tuple, np.ndarray] = field(default_factory=dict)

    @property
    def name_key(self) -> str:
        """The file name when it names a sensor (``TotalAcceleration.csv``, ``Gyroscope.csv``), digits
        folded, else "": files of one header are pooled only with files named for the same sensor."""
        stem = self.path.name.lower().split(".")[0]
        return re.sub(r"\d+", "#", self.path.name.lower()) if sensor_kind(stem) != "unknown" else ""

    @property
    def named_gyro(self) -> bool:
        """The file's name says it holds a gyro (Sensor Logger / phyphox: ``Gyroscope.csv``)."""
        return sensor_kind(self.path.name.lower().split(".")[0]) == "gyro"


#: The link to the data folder inside a manifest folder that `init --out` writes.
DATA_LINK = "data"


def link_data_folder(data_dir: Path, folder: Path) -> Path:
    """Make ``folder`` a data folder of its own for ``data_dir`` (one that cannot or should not be
    written): ``folder/data`` links to ``data_dir``, so a manifest in ``folder`` names the files as
    ``data/<path>``. ``folder`` may be new, or hold that link and manifest files already.

    Raises
    ------
    PdrError
        ``folder`` is ``data_dir`` or inside it, holds other files, or its ``data`` is something else.
    """
    data_dir, folder = Path(data_dir), Path(folder)
    real_data, real_folder = data_dir.resolve(), folder.resolve()
    if real_folder == real_data or real_data in real_folder.parents:
        raise PdrError(f"--out {folder} is inside the data folder {data_dir}; leave --out away to write the manifest there")
    link = folder / DATA_LINK
    allowed = {DATA_LINK, RECORDINGS, SEGMENTS, EVENTS, CONFIG_FILE}
    try:
        folder.mkdir(parents=True, exist_ok=True)
        other = sorted(p.name for p in folder.iterdir() if p.name not in allowed)
        if other:
            raise PdrError(f"--out {folder} holds other files ({', '.join(other[:3])}); give a new folder")
        if link.is_symlink() or link.exists():
            if not (link.is_symlink() and link.resolve() == real_data):
                raise PdrError(f"{link} exists and is not a link to {real_data}; give a new folder with --out")
        else:
            link.symlink_to(real_data, target_is_directory=True)
    except OSError as exc:
        raise PdrError(f"--out {folder} cannot be written: {exc.strerror or exc}") from None
    return link


def sniff_folder(data_dir: Path) -> list[dict[str, object]]:
    """A draft recordings.csv row for every data file of the folder; never raises for a file."""
    data_dir = Path(data_dir)
    evidence = [_evidence_or_note(f, data_dir) for f in find_data_files(data_dir)]
    groups: dict[tuple, list[FileEvidence]] = {}
    for ev in evidence:
        if not ev.failed:
            groups.setdefault((tuple(ev.columns), ev.row.get("delimiter"), ev.generic, ev.name_key), []).append(ev)
    for members in groups.values():
        _decide_group(members)
    dropped = _merge_exports(evidence, data_dir)
    rows = []
    for ev in evidence:
        if ev.path in dropped:
            continue
        ev.row["notes"] = "; ".join(dict.fromkeys(ev.notes))
        rows.append(ev.row)
    return rows


def draft_manifest(data_dir: Path) -> tuple[list[dict[str, object]], list[tuple[str, str]]]:
    """(draft rows of the files that hold an accelerometer, (path, why) of the files left out).

    A file in which no three columns look like an accelerometer (a README, a table of results,
    a step-counter's ground truth, a weather log) is left out of the draft and listed instead:
    as a row it would only fail `check` with advice to run init.
    """
    rows, left_out = [], []
    for row in sniff_folder(data_dir):
        if row.get("acc_columns"):
            rows.append(row)
        else:
            why = str(row.get("notes") or "").split("; ")[0].split(": fill ")[0] or "no accelerometer columns found"
            left_out.append((str(row.get("path")), why))
    return rows, left_out


#: Phone apps that export one CSV per sensor into a folder, names as they write them: phyphox
#: ("Export → CSV": Accelerometer.csv with gravity, Linear Accelerometer.csv without) and Sensor
#: Logger (TotalAcceleration.csv with gravity, Accelerometer.csv without), both with Gyroscope.csv.
EXPORT_ACC = ("totalacceleration.csv", "accelerometer.csv", "linear accelerometer.csv")  # first present wins
EXPORT_GYRO = "gyroscope.csv"
EXPORT_LINEAR = ("linear accelerometer.csv", "accelerometer.csv")


def _merge_exports(evidence: list[FileEvidence], data_dir: Path) -> set[Path]:
    """One recording per phone-app export folder (phyphox, Sensor Logger): the acceleration with
    gravity, with the gyro of Gyroscope.csv (``gyro_path``, the same clock); the gyro's row and
    the gravity-free acceleration's are folded into it (a note says so). Returns the files whose
    rows are dropped."""
    by_folder: dict[Path, dict[str, FileEvidence]] = {}
    for ev in evidence:
        by_folder.setdefault(ev.path.parent, {})[ev.path.name.lower()] = ev
    dropped: set[Path] = set()
    for folder, files in by_folder.items():
        acc = next((files[n] for n in EXPORT_ACC if n in files and files[n].row.get("acc_columns")), None)
        gyr = files.get(EXPORT_GYRO)
        if acc is None or gyr is None or acc.failed or gyr.failed:
            continue
        if not gyr.row.get("gyro_columns") or acc.row.get("time_column") != gyr.row.get("time_column") \
                or acc.row.get("time_unit") != gyr.row.get("time_unit"):
            continue
        app = "Sensor Logger" if acc.path.name.lower() == EXPORT_ACC[0] else "phyphox"
        acc.row["gyro_columns"] = gyr.row["gyro_columns"]
        acc.row["gyro_unit"] = gyr.row.get("gyro_unit")
        acc.row["gyro_path"] = gyr.row["path"]
        if folder != data_dir:
            acc.row["recording_id"] = relative_posix(folder, data_dir).replace("/", "_")
        acc.notes.append(f"{app} export: gyro from {gyr.path.name} (gyro_path), on the same "
                         f"{acc.row['time_column']!r} clock, interpolated onto the accelerometer's stamps")
        dropped.add(gyr.path)
        for name in EXPORT_LINEAR:
            lin = files.get(name)
            if lin is not None and lin is not acc and EXPORT_ACC.index(lin.path.name.lower()) > \
                    EXPORT_ACC.index(acc.path.name.lower()):
                dropped.add(lin.path)
                acc.notes.append(f"{lin.path.name} not drafted: the same walk without gravity (the acceleration "
                                 f"with gravity, {acc.path.name}, is used)")
    return dropped


def sniff_file(path: Path, data_dir: Path) -> dict[str, object]:
    """The draft row of one file on its own (no pooling with other files)."""
    ev = _evidence_or_note(Path(path), Path(data_dir))
    if not ev.failed:
        _decide_group([ev])
    ev.row["notes"] = "; ".join(dict.fromkeys(ev.notes))
    return ev.row


def _evidence_or_note(path: Path, data_dir: Path) -> FileEvidence:
    rel = relative_posix(path, data_dir)
    stem = rel.rsplit(".", 2 if rel.lower().endswith(".gz") else 1)[0].replace("/", "_")
    ev = FileEvidence(path, {"recording_id": stem, "path": rel})
    try:
        _read_evidence(ev)
    except PdrError as exc:
        ev.failed = True
        ev.notes = [f"could not be read: {exc}"]
    except duckdb.Error as exc:
        ev.failed = True
        ev.notes = [f"could not be read as a table: {duckdb_message(exc)}"]
    except Exception as exc:  # init never raises for one file: say what happened and go on
        ev.failed = True
        ev.notes = [f"could not be drafted ({type(exc).__name__}: {exc}); fill this row by hand"]
    return ev


def _read_evidence(ev: FileEvidence, n_rows: int = 20000) -> None:
    path, row = ev.path, ev.row
    if not path.exists():
        from pipeline.manifest import file_problem

        raise PdrError(file_problem(path) or "cannot be opened")
    con = duckdb.connect()
    try:
        if path.name.lower().endswith(".parquet"):
            src = f"read_parquet({_lit(str(path))})"
            preamble: tuple[str, ...] = ()
        else:
            probe = probe_text(path)
            spec = RecordingSpec(recording_id="x", path=path.name, row=0,
                                 decimal="," if probe.decimal_comma else None,
                                 encoding=probe.encoding if probe.encoding != "utf-8" else None)
            opts, _ = reading_options(spec, probe, IngestParams(), path)
            if probe.decimal_comma:
                row["decimal"] = ","
                ev.notes.append("decimal comma detected (decimal = \",\")")
            if probe.encoding != "utf-8":
                row["encoding"] = probe.encoding
                if probe.encoding == "latin-1":
                    ev.notes.append("not UTF-8: encoding latin-1 is a guess (check names with accents)")
            sniff_opts = "".join(f", {k} = {v}" for k, v in opts.items())
            try:
                sniffed = con.execute(f"select Delimiter, HasHeader, SkipRows from sniff_csv({_lit(str(path))}"
                                      f"{sniff_opts})").fetchone()
            except duckdb.Error:
                if "null_padding" in opts:
                    raise
                opts["null_padding"] = "true"
                sniff_opts = "".join(f", {k} = {v}" for k, v in opts.items())
                sniffed = con.execute(f"select Delimiter, HasHeader, SkipRows from sniff_csv({_lit(str(path))}"
                                      f"{sniff_opts})").fetchone()
            if sniffed is None:
                raise PdrError("DuckDB found no CSV dialect")
            delim, header, skip = sniffed
            row["delimiter"] = _DELIM_WORDS.get(delim, delim)
            row["has_header"] = "yes" if header else "no"
            row["skip_rows"] = int(skip)
            if "null_padding" in opts:
                ev.notes.append("rows shorter than the header (event-style log): other sensors' rows are dropped "
                                "or merged at ingest")
            opts.update(delim=_lit(delim), header="true" if header else "false", skip=str(int(skip)))
            src = f"read_csv({_lit(str(path))}{''.join(f', {k} = {v}' for k, v in opts.items())})"
            preamble = probe.lines[: int(skip)]
        df = con.execute(f"select * from {src} limit {int(n_rows)}").fetchdf()
    finally:
        con.close()
    if df.empty:
        raise PdrError("the file has no data rows")
    ev.columns = [str(c) for c in df.columns]
    ev.generic = all(re.fullmatch(r"column\d+", c) for c in ev.columns)
    values = {}
    for c in df.columns:
        col = df[c]
        if pd.api.types.is_datetime64_any_dtype(col.dtype):  # ISO 8601 stamps, as DuckDB reads them
            ev.iso_cols.add(str(c))
            stamps = pd.to_datetime(col, utc=True)
            values[str(c)] = (stamps - pd.Timestamp(0, tz="UTC")).dt.total_seconds().to_numpy(dtype=float,
                                                                                                 na_value=np.nan)
            continue
        if not pd.api.types.is_numeric_dtype(col.dtype) or pd.api.types.is_bool_dtype(col.dtype):
            col = pd.to_numeric(col.astype("string").str.strip(), errors="coerce")
        arr = col.to_numpy(dtype=float, na_value=np.nan)
        if np.isfinite(arr).sum() >= 3:
            values[str(c)] = arr
    # sample rate written in a preamble line or the file name
    said = preamble_rate_hz(list(preamble) + [path.name])
    if said is not None:
        row["sample_rate_hz"] = said[0]
        ev.notes.append(f"sample_rate_hz {said[0]:g} read from {'the file name' if said[1] == path.name else 'the preamble'}")
    _time_evidence(ev, values)
    masks = _sensor_rows(ev, df)
    ev.constant = {c for c, arr in values.items() if np.nanmin(arr) == np.nanmax(arr)}
    numeric = [c for c in ev.columns if c in values and c not in (ev.time_col, ev.sensor_col)]
    if ev.generic:
        ev.triples = [Triple("", (numeric[i], numeric[i + 1], numeric[i + 2]), "unknown", ())
                      for i in range(len(numeric) - 2)]
    else:
        ev.triples = [tr for tr in find_triples(ev.columns) if tr.kind != "other" and all(c in values for c in tr.columns)]
    if ev.time_col is not None and ev.sensor_col is None:
        ev.time_values = values[ev.time_col]
    for tr in ev.triples:
        full = np.column_stack([values[c] for c in tr.columns])
        if ev.sensor_col is None:
            ev.samples[tr.columns] = full
        # an event-style log: the accelerometer's rows show gravity, the gyro's rows the rates
        block = full if "acc" not in masks else full[masks["acc"]]
        block = block[np.isfinite(block).all(axis=1)]
        rates = full if "acc" not in masks else full[masks.get("gyro", np.zeros(len(full), dtype=bool))]
        rates = rates[np.isfinite(rates).all(axis=1)]
        if len(block) >= 3:
            n_w = max(1, len(block) // 50)  # windows of ~50 rows: the mean vector is gravity, if any
            means = np.array([w.mean(axis=0) for w in np.array_split(block, n_w)])
            ev.dc[tr.columns] = float(np.median(np.linalg.norm(means, axis=1)))
        if len(rates) >= 3:
            ev.p99[tr.columns] = float(np.percentile(np.linalg.norm(rates, axis=1), 99))


#: a numeric column that may hold Android sensor type codes (1 accelerometer, 4 gyroscope, …)
_SENSOR_COLUMN_NAME = re.compile(r"type|sensor|source|kind", re.I)


def _sensor_rows(ev: FileEvidence, df: pd.DataFrame) -> dict[str, np.ndarray]:
    """Row masks of an event-style log's accelerometer and gyro rows ({} when the file has no
    column naming each row's sensor); sets ``ev.sensor_col`` and ``ev.sensor_values``."""
    for c in df.columns:
        col = df[c]
        if pd.api.types.is_numeric_dtype(col.dtype) and not (
                _SENSOR_COLUMN_NAME.search(str(c)) and pd.api.types.is_integer_dtype(col.dtype)):
            continue
        text = col.astype("string").str.strip()
        present = text.dropna()
        counts = [(str(v), int(n)) for v, n in present[present != ""].value_counts().head(21).items()]
        if not 2 <= len(counts) <= 20 or not names_sensors([v for v, _ in counts]):
            continue
        found = row_sensor_values(counts)
        if "acc" not in found:
            continue
        ev.sensor_col = str(c)
        ev.sensor_values = found
        return {k: (text == v).to_numpy(dtype=bool, na_value=False) for k, v in ev.sensor_values.items()}
    return {}


_CLOCK_NAME = re.compile(r"time|^t$|^t[_\- (]|stamp|^ts", re.I)


def _time_evidence(ev: FileEvidence, values: dict[str, np.ndarray]) -> None:
    """The time column: one that mostly increases (a wrapping counter allowed), a clock by name
    (time, t_s, timestamp) before a counter by name (sample, packet) before an unnamed one."""
    best = None
    for c in ev.columns:
        if c not in values:
            continue
        v = values[c][np.isfinite(values[c])]
        if len(v) < 10:
            continue
        d = np.diff(v)
        if np.mean(d > 0) < 0.9 or np.mean(d < 0) > 0.01:
            continue
        score = 0 if ev.generic else 2 if _CLOCK_NAME.search(c) else 1 if TIME_NAME.search(c) else 0
        if best is None or score > best[1]:
            best = (c, score, float(np.median(d[d > 0])))
        if ev.generic:
            break
    if best is None:
        return
    ev.time_col, _, ev.time_step = best


def _guess_time_unit(median_dt: float, values_are_integer: bool, name: str) -> tuple[str, str | None]:
    """Unit of a time column from its name or median step; a note when unsure."""
    m = re.search(r"[\(\[_\s]([µu]?s|ms|ns|sec|msec|usec|nsec)[\)\]]?$", name, re.I)
    if m and m.group(1).lower() in TIME_UNIT_WORDS:
        return TIME_UNIT_WORDS[m.group(1).lower()], None
    if values_are_integer and median_dt == 1:
        return "samples", "time column counts samples: check sample_rate_hz"
    fits = [(u, f) for u, f in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9))
            if 1.0 <= 1.0 / (median_dt * f) <= 5000.0]
    if not fits:
        return "s", f"time step {median_dt:g} fits no unit well: check time_unit"
    unit, factor = min(fits, key=lambda uf: abs(np.log10(1.0 / (median_dt * uf[1])) - 2.0))
    note = None
    if len(fits) > 1:
        note = (f"time_unit {unit} gives {1.0 / (median_dt * factor):.3g} Hz; "
                f"{' or '.join(u for u, _ in fits if u != unit)} would also give a plausible rate: check")
    return unit, note


def _gyro_unit_note(ev: FileEvidence, acc_cols: tuple, gyro_cols: tuple, acc_unit: str | None,
                    gyro_unit: str, time_col: str | None, time_unit: str | None, n_files: int) -> str | None:
    """A note when this file's own rows say that its gyro is in the other unit than the one drafted
    for its header (newuser5 N12: two devices of one app, one header, rad/s and deg/s files, all
    drafted deg/s): the ratio of the gyro's rate to the turning of gravity that ingest checks
    (:func:`pipeline.signal.gyro_check.unit_warning`), on the rows init read. None when it fits,
    when the file does not move enough to tell, or without a clock to put the rows on."""
    from pipeline.manifest import ACC_UNITS, GYRO_UNITS
    from pipeline.signal.gyro_check import rate_ratio, unit_warning

    acc, gyro = ev.samples.get(acc_cols), ev.samples.get(gyro_cols)
    if acc is None or gyro is None:
        return None
    per_s = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "iso": 1.0}
    rate = ev.row.get("sample_rate_hz")
    if time_col is not None and ev.time_values is not None and time_unit in per_s:
        t = ev.time_values * per_s[str(time_unit)]
    elif rate:
        t = np.arange(len(acc)) / float(rate)  # type: ignore[arg-type]
    else:
        return None
    ok = np.isfinite(t) & np.isfinite(acc).all(axis=1) & np.isfinite(gyro).all(axis=1)
    t, acc, gyro = t[ok], acc[ok], gyro[ok]
    if len(t) < 10 or not (np.diff(t) > 0).all():
        return None
    own_acc = _includes_gravity(float(np.median(np.linalg.norm(acc, axis=1)))) or acc_unit
    if own_acc not in ACC_UNITS:
        return None
    fit = rate_ratio(t, acc * ACC_UNITS[own_acc], gyro * GYRO_UNITS[gyro_unit])
    if fit is None:
        return None
    warning = unit_warning(fit[0], fit[1], gyro_unit)
    if warning is None:
        return None
    other = "rad/s" if gyro_unit == "deg/s" else "deg/s"
    said = f"the {n_files} files with this header are drafted {gyro_unit}" if n_files > 1 else \
        f"drafted {gyro_unit} from the values' size"
    return (f"this file's gyro looks like {other}: with gyro_unit {gyro_unit} it turns {fit[0]:.3g} times as fast "
            f"as the accelerometer sees gravity turn (a gyro in its unit gives about 1 or more); {said}: set "
            f"gyro_unit = {other} on this file's row")


def _decide_group(members: list[FileEvidence]) -> None:
    """Columns and units for files with the same header, from the evidence of all of them."""
    first = members[0]
    generic = first.generic
    ref = (lambda c: str(first.columns.index(c))) if generic else (lambda c: c)
    n = len(members)
    pooled = f" (pooled over the {n} files with this header)" if n > 1 else ""

    def pool(attr: str, cols: tuple, how=np.median) -> float | None:
        vals = [getattr(ev, attr)[cols] for ev in members if cols in getattr(ev, attr)]
        return float(how(vals)) if vals else None

    # acceleration: whole triples; prefer the one that includes gravity (in some unit)
    acc_cands = [c for c in first.triples if c.kind in ("acc", "unknown")]
    with_g: list[tuple[Triple, str | None, float]] = []
    without_g: list[tuple[Triple, str | None, float]] = []
    for cand in acc_cands:
        cand_dc = pool("dc", cand.columns)
        if cand_dc is None:
            continue
        cand_unit = _includes_gravity(cand_dc)
        named = unit_from_words(cand.unit_words, ACC_UNIT_WORDS)
        if cand_unit and named and named != cand_unit and cand.linear_by_name:
            # "Linear Acceleration x (m/s^2)" near 1 is not gravity in g: gravity is removed (phyphox)
            cand_unit = None
        (with_g if cand_unit else without_g).append((cand, cand_unit, cand_dc))
    acc_notes: list[str] = []
    named_acc_with_g = [x for x in with_g if x[0].kind == "acc"]
    # a column with one value in every row (an Android accuracy flag, a sensor id) is no axis: a triple
    # holding one comes after those that do not (a stuck axis of a real triple still ranks it first
    # when nothing else has a norm near g)
    ranked = sorted(named_acc_with_g or with_g,
                    key=lambda x: sum(any(c in ev.constant for c in x[0].columns) for ev in members))
    choice = ranked[0] if ranked else None
    tr: Triple | None = None
    unit: str | None = None
    if choice is not None:
        tr, unit, dc = choice
        named_unit = unit_from_words(tr.unit_words, ACC_UNIT_WORDS)
        if named_unit and named_unit != unit:
            acc_notes.append(f"acc_unit {named_unit} from the column names, but the values look like {unit}: check")
            unit = named_unit
        if tr.kind != "acc":
            acc_notes.append(f"acc_columns chosen by magnitude only (norm near g as {unit}){pooled}: check")
        others = [x[0] for x in without_g if x[0].kind == "acc"]
        if others:
            acc_notes.append(f"acceleration without gravity in {', '.join(others[0].columns)} not used "
                             "(the columns with gravity are preferred)")
        for ev in members:
            own = _includes_gravity(ev.dc.get(tr.columns, dc))
            if n > 1 and own and own != unit:
                ev.notes.append(f"this file alone would suggest acc_unit {own}; the {n} files with this header "
                                f"say {unit}")
    else:
        lin = [x for x in without_g if x[0].kind == "acc"]
        if lin:
            tr, _, dc = lin[0]
            unit = unit_from_words(tr.unit_words, ACC_UNIT_WORDS) or "m/s^2"
            acc_notes.append(f"{', '.join(tr.columns)} hold acceleration without gravity (mean vector {dc:.3g}, "
                             f"never near g): accepted as gravity-free at ingest; acc_unit {unit} is "
                             f"{'from the names' if unit_from_words(tr.unit_words, ACC_UNIT_WORDS) else 'a guess'}: check")
        else:
            acc_notes.append("no three columns with a norm near gravity: fill acc_columns and acc_unit")

    # gyro: the first triple named like a rate sensor; in an event-style log the acc triple's gyro
    # rows; in a file named for a gyro (Sensor Logger's Gyroscope.csv: x, y, z) its one triple
    gyro_tr = next((g for g in first.triples if g.kind == "gyro" and (tr is None or g.columns != tr.columns)), None)
    if first.sensor_col is not None and tr is not None and "gyro" in first.sensor_values:
        gyro_tr = tr
    elif gyro_tr is None and tr is not None and generic:
        # a headerless log: the first triple of columns after the accelerometer's, if its rates look
        # like a gyro's (they are checked against gravity's turning at ingest)
        after = [g for g in first.triples if int(ref(g.columns[0])) > int(ref(tr.columns[-1])) and
                 pool("p99", g.columns) is not None]
        if after:
            gyro_tr = after[0]
            acc_notes.append(f"gyro_columns {','.join(ref(c) for c in gyro_tr.columns)} chosen by position only (the "
                             "three columns after the accelerometer's): check")
    elif gyro_tr is None and tr is None and first.named_gyro:
        gyro_tr = next((g for g in first.triples if g.kind == "unknown"), None)
        if gyro_tr is not None:
            acc_notes[:] = [f"a gyro file ({first.path.name}) without an accelerometer: it is the gyro_path of the "
                            "accelerometer file beside it"]
    gyro_unit, gyro_note = None, None
    gyro_axes_note = None
    if gyro_tr is not None and any((split_name(c) or ("", "", ()))[1] in ANGLE_AXES for c in gyro_tr.columns):
        gyro_axes_note = ("gyro_columns in the W3C DeviceMotion order (beta = rate about x, gamma about y, "
                          "alpha about z); if the logger uses another convention, reorder them")
    if gyro_tr is not None:
        gyro_unit = unit_from_words(gyro_tr.unit_words, GYRO_UNIT_WORDS)
        if gyro_unit is None:
            p99 = pool("p99", gyro_tr.columns, np.max)
            if p99 is None:
                gyro_tr = None
            elif p99 > 20:
                gyro_unit = "deg/s"
                if p99 < 50:
                    gyro_note = f"gyro_unit deg/s from magnitude (99th percentile {p99:.3g}){pooled}: check"
            else:
                gyro_unit = "rad/s"
                if p99 > 10 or p99 < 1:
                    gyro_note = (f"gyro_unit rad/s is a guess: the rates are small (99th percentile {p99:.3g}"
                                 f"{pooled}; standing still?), deg/s is possible: check")

    # time: the median step over the files decides the unit
    time_col = first.time_col if all(ev.time_col == first.time_col for ev in members) else None
    time_unit, time_note = None, None
    if time_col is not None:
        steps = [ev.time_step for ev in members if ev.time_step]
        med = float(np.median(steps))
        time_unit, time_note = ("iso", None) if time_col in first.iso_cols else \
            _guess_time_unit(med, float(med).is_integer(), time_col)

    sensor_note = None
    if first.sensor_col is not None and tr is not None:
        vals = first.sensor_values
        sensor_note = (f"event-style log: column {first.sensor_col!r} says which sensor each row is from "
                       f"(accelerometer rows {vals['acc']!r}" + (f", gyro rows {vals['gyro']!r}" if "gyro" in vals
                                                                 else ", no gyro rows") + ")")
    for ev in members:
        row = ev.row
        if tr is not None:
            row["acc_columns"] = ",".join(ref(c) for c in tr.columns)
            row["acc_unit"] = unit
        if sensor_note is not None and ev.sensor_col is not None:
            row["sensor_column"] = ref(ev.sensor_col)
            ev.notes.append(sensor_note)
        ev.notes.extend(acc_notes)
        if gyro_tr is not None:
            row["gyro_columns"] = ",".join(ref(c) for c in gyro_tr.columns)
            row["gyro_unit"] = gyro_unit
            if gyro_note:
                ev.notes.append(gyro_note)
            if tr is not None and gyro_unit is not None:
                own = _gyro_unit_note(ev, tr.columns, gyro_tr.columns, unit, gyro_unit,
                                      time_col, time_unit, n)
                if own:
                    ev.notes.append(own)
            if gyro_axes_note:
                ev.notes.append(gyro_axes_note)
        if time_col is not None:
            row["time_column"] = ref(time_col)
            row["time_unit"] = time_unit
            if time_note:
                ev.notes.append(time_note)
            if time_unit == "samples" and "sample_rate_hz" not in row:
                ev.notes.append("fill sample_rate_hz")
        else:
            if any(e.time_col for e in members):
                ev.notes.append("the files with this header disagree on the time column: check time_column")
            if "sample_rate_hz" not in row:
                ev.notes.append("no time column found: fill sample_rate_hz")
