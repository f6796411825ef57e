"""The manifest: ``recordings.csv`` (required), ``segments.csv`` and ``events.csv`` (optional).

Reading is strict and specific: every problem names the file, the row (as a spreadsheet shows
it: the header is row 1, the first data row is row 2) and the column. A problem in one row makes
that recording fail alone; a problem that makes the whole file unusable (missing, unreadable,
no ``recording_id``/``path`` column) raises :class:`~pipeline.errors.ManifestError`.
"""
from __future__ import annotations

import csv
import difflib
import errno
import hashlib
import io
import json
import math
import os
import posixpath
import re
import stat
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path, PurePosixPath

import pandas as pd

from pipeline.errors import ManifestError
from pipeline.files import describe_os_error, kind_of, path_state, read_bytes
from pipeline.paths import EVENTS, RECORDINGS, SEGMENTS
from pipeline.units import G0

#: recordings.csv columns, in the order `init` writes them.
RECORDING_COLUMNS = (
    "recording_id", "path", "delimiter", "skip_rows", "has_header", "decimal", "encoding", "time_column", "time_unit",
    "sample_rate_hz", "acc_columns", "acc_unit", "gyro_columns", "gyro_unit", "gyro_path", "sensor_column",
    "acc_sensor", "gyro_sensor", "subject", "placement", "activity", "walked_distance_m", "true_steps", "calibration_group", "split",
    "purpose", "x0_m", "y0_m", "psi0_rad", "returns_to_start", "notes",
)
REQUIRED_RECORDING_COLUMNS = ("recording_id", "path")
SEGMENT_COLUMNS = ("recording_id", "segment_id", "start_s", "end_s", "label", "walked_distance_m", "true_steps",
                   "returns_to_start")
EVENT_COLUMNS = ("recording_id", "t_s", "kind")

#: recordings.csv's number columns and what each must be (:func:`_number`'s options)
RECORDING_NUMBERS: dict[str, dict[str, bool]] = {
    "skip_rows": {"integer": True, "nonneg": True}, "sample_rate_hz": {"positive": True},
    "walked_distance_m": {"positive": True}, "true_steps": {"integer": True, "nonneg": True},
    "x0_m": {}, "y0_m": {}, "psi0_rad": {},
}
#: manifest columns that hold numbers (read with a decimal comma from a ;-separated table)
NUMBER_COLUMNS = frozenset(RECORDING_NUMBERS) | {"start_s", "end_s", "t_s"}

FILE_SUFFIXES = (".csv", ".csv.gz", ".txt", ".txt.gz", ".tsv", ".tsv.gz", ".parquet")
#: seconds per unit; ``samples`` a counter at sample_rate_hz, ``iso`` ISO 8601 date-times
#: (2026-12-01T10:00:00.020Z) read as seconds since 1970-01-01 UTC
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "samples": None, "iso": None}
ACC_UNITS = {"m/s^2": 1.0, "g": G0, "mg": G0 * 1e-3}
GYRO_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180.0}
SPLITS = ("train", "test")
DECIMALS = {".": ".", ",": ",", "comma": ",", "point": ".", "dot": "."}
ENCODINGS = {"utf-8": "utf-8", "utf8": "utf-8", "utf-8-sig": "utf-8", "utf-16": "utf-16", "utf16": "utf-16",
             "latin-1": "latin-1", "latin1": "latin-1", "iso-8859-1": "latin-1", "cp1252": "latin-1",
             "windows-1252": "latin-1"}
PURPOSES = ("walk", "static")
DELIMITERS = {"comma": ",", ",": ",", "tab": "\t", "\\t": "\t", "\t": "\t", "semicolon": ";", ";": ";",
              "space": " ", " ": " ", "whitespace": " ", "|": "|", "pipe": "|"}
_UNIT_ALIASES = {
    "m/s2": "m/s^2", "m/s²": "m/s^2", "ms-2": "m/s^2", "mps2": "m/s^2", "m s-2": "m/s^2",
    "rad/sec": "rad/s", "dps": "deg/s", "deg/sec": "deg/s", "°/s": "deg/s",
    "sec": "s", "second": "s", "seconds": "s", "µs": "us", "sample": "samples", "counter": "samples",
    "iso8601": "iso", "iso 8601": "iso", "iso-8601": "iso", "datetime": "iso", "date-time": "iso",
}


@dataclass(frozen=True)
class Problem:
    """One problem found in the manifest."""

    file: str
    row: int | None
    column: str | None
    message: str
    recording_id: str | None = None
    severity: str = "error"  # "error" makes the recording fail; "warning" is reported only

    def __str__(self) -> str:
        where = self.file
        if self.row is not None:
            where += f", row {self.row}"
        if self.column:
            where += f", column {self.column}"
        return f"{where}: {self.message}"


@dataclass(frozen=True)
class Segment:
    segment_id: str
    start_s: float
    end_s: float
    label: str | None
    walked_distance_m: float | None
    true_steps: int | None
    #: the walk ends where it started (an out-and-back or a loop): its PDR closure is an error;
    #: None = the manifest does not say (the recording's value applies)
    returns_to_start: bool | None = None


@dataclass(frozen=True)
class RecordingSpec:
    """One validated row of recordings.csv (columns as DESIGN §2; units converted to factors)."""

    recording_id: str
    path: str
    row: int
    delimiter: str | None = None
    skip_rows: int | None = None
    has_header: bool | None = None
    decimal: str | None = None
    encoding: str | None = None
    time_column: str | None = None
    time_unit: str | None = None
    sample_rate_hz: float | None = None
    acc_columns: tuple[str, ...] = ()
    acc_unit: str = "m/s^2"
    gyro_columns: tuple[str, ...] = ()
    gyro_unit: str = "rad/s"
    #: a second file holding the gyro on the same clock (phyphox: Gyroscope.csv), relative path
    gyro_path: str | None = None
    #: an event-style log's column naming each row's sensor (Android loggers: ``type``), and the
    #: values of its accelerometer and gyro rows (None: recognised from the names)
    sensor_column: str | None = None
    acc_sensor: str | None = None
    gyro_sensor: str | None = None
    subject: str | None = None
    placement: str | None = None
    activity: str | None = None
    walked_distance_m: float | None = None
    true_steps: int | None = None
    calibration_group: str | None = None
    split: str | None = None
    purpose: str | None = None
    x0_m: float = 0.0
    y0_m: float = 0.0
    psi0_rad: float = 0.0
    returns_to_start: bool | None = None
    segments: tuple[Segment, ...] = ()
    events_t_s: tuple[float, ...] = ()
    errors: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    raw_row: tuple[tuple[str, str], ...] = ()

    @property
    def ok(self) -> bool:
        return not self.errors

    @property
    def acc_factor(self) -> float:
        """Multiply raw accelerometer values by this to get m/s²."""
        return ACC_UNITS[self.acc_unit]

    @property
    def gyro_factor(self) -> float:
        """Multiply raw gyro values by this to get rad/s."""
        return GYRO_UNITS[self.gyro_unit]

    def manifest_hash(self) -> str:
        """Hash of everything in the manifest that concerns this recording (row, segments, events)."""
        payload = json.dumps(
            {"row": list(self.raw_row), "segments": [asdict(s) for s in self.segments],
             "events": list(self.events_t_s)},
            sort_keys=True, default=str,
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:16]


@dataclass
class Manifest:
    """The whole manifest of a data folder."""

    data_dir: Path
    recordings: list[RecordingSpec] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    has_segments: bool = False
    has_events: bool = False

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]


def _blank(value: object) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value)) or str(value).strip() == ""


def _text(value: object) -> str | None:
    return None if _blank(value) else str(value).strip()


def _label(value: object) -> str | None:
    """A motion-mode label (activity, segment label) in lower case: "Walking" from a spreadsheet
    is the mode `walking` of [classify] pdr_modes, not a class of its own."""
    text = _text(value)
    return text.lower() if text is not None else None


def _excel_cell(value: object) -> tuple[str, str | None]:
    """A cell of an .xlsx sheet as text, and what the sheet shows when that differs. A cell
    formatted as a time (``00:01:23.5``, which openpyxl reads as a time of day, or as a duration
    for ``[h]:mm:ss``) is its seconds (83.5): a segment's time typed into Excel as a time
    (newuser5 N16); a date-time cell stays as shown, and is refused where a number is meant."""
    import datetime as dt

    if value is None:
        return "", None
    if isinstance(value, float) and value.is_integer():
        return str(int(value)), None
    if isinstance(value, dt.time):
        return repr(value.hour * 3600 + value.minute * 60 + value.second + value.microsecond / 1e6), value.isoformat()
    if isinstance(value, dt.timedelta):
        return repr(value.total_seconds()), str(value)
    return str(value), None


#: a time written as text (a CSV saved from a sheet whose cells were formatted as times, or typed so)
_CLOCK_TEXT = re.compile(r"'(?:\d+:)?\d{1,2}:\d{2}(?:[.,]\d+)?'")


def _time_hint(message: str, column: str) -> str:
    """``message`` with what to write instead when the value looks like a clock time (mm:ss, hh:mm:ss)."""
    if column in ("start_s", "end_s", "t_s") and _CLOCK_TEXT.match(message):
        return (f"{message}: {column} is in seconds on the recording's clock (write 83.5 for 00:01:23.5; in a "
                "spreadsheet, format the column as numbers)")
    return message


def time_cell_problems(df: pd.DataFrame, name: str, columns: tuple[str, ...]) -> list[Problem]:
    """One warning per column of ``columns`` whose .xlsx cells were formatted as times and are
    read as seconds (``df.attrs["time_cells"]``, from :func:`_read_table`)."""
    cells = df.attrs.get("time_cells", {})
    out = []
    for col in columns:
        if col in cells:
            rows = cells[col]
            row, shown, seconds = rows[0]
            out.append(Problem(name, None, col, f"{len(rows)} cell(s) formatted as times are read as seconds (row "
                               f"{row}: {shown} is {float(seconds):g} s), as on the recording's clock in seconds; "
                               "format the column as numbers to silence this", severity="warning"))
    return out


def _read_xlsx(path: Path) -> pd.DataFrame:
    """The sheet of an .xlsx manifest named as the file (``recordings`` in recordings.xlsx), else its
    first sheet, as text cells (numbers as Excel shows them); ``attrs["sheet"]`` and
    ``attrs["sheets"]`` name it and all sheets."""
    try:
        import openpyxl
    except ImportError:
        raise ManifestError(f"{path.name}: reading .xlsx needs openpyxl (pip install openpyxl), or save it as CSV") from None
    try:
        book = openpyxl.load_workbook(io.BytesIO(read_bytes(path)), read_only=True, data_only=True)
    except Exception as exc:  # openpyxl raises many kinds for a damaged file
        raise ManifestError(f"{path.name}: not a readable .xlsx workbook ({type(exc).__name__}: {exc})") from None
    try:
        names = [ws.title for ws in book.worksheets]
        sheet = next((ws for ws in book.worksheets if ws.title.strip().lower() == path.stem.lower()), book.worksheets[0])
        cells = [[_excel_cell(v) for v in row] for row in sheet.iter_rows(values_only=True)]
        title = sheet.title
    finally:
        book.close()
    rows = [[text for text, _ in row] for row in cells]
    # cells formatted as times: (sheet row index, column position) -> (as shown, seconds)
    timed = {(i, j): (shown, text) for i, row in enumerate(cells) for j, (text, shown) in enumerate(row)
             if shown is not None}
    first = next((i for i, r in enumerate(rows) if any(c.strip() for c in r)), None)
    if first is None:
        empty = pd.DataFrame()
        empty.attrs.update(sheet=title, sheets=names)
        return empty
    rows = rows[first:]
    width = max(len(r) for r in rows)
    rows = [r + [""] * (width - len(r)) for r in rows]
    # An empty header cell is named as pandas' CSV reader names it, so that two of them stay two
    # columns (and one with values in it is reported, not lost).
    header = [str(c).strip() or f"Unnamed: {i}" for i, c in enumerate(rows[0])]
    # blank rows stay (dropped by _read_table, which keeps the index): row k of the frame is the
    # sheet's row first + k + 2, as the spreadsheet numbers it
    df = pd.DataFrame(rows[1:], columns=header)
    df.index = df.index + first
    df.attrs.update(sheet=title, sheets=names,
                    time_cells={(i - 1, j): v for (i, j), v in timed.items() if i > first})
    return df


def manifest_file(data_dir: Path, name: str) -> Path:
    """``name`` (a .csv) in the data folder, or its .xlsx twin when only that exists."""
    path = Path(data_dir) / name
    xlsx = path.with_suffix(".xlsx")
    return xlsx if path_state(path) == "missing" and path_state(xlsx) != "missing" else path


def _extra_cells(text: str, sep: str, path: Path, offset: int = 0) -> None:
    """Raise ManifestError when a row holds values beyond the header's columns (a stray separator);
    empty cells there (``…,walk,,`` pasted from a spreadsheet) are fine."""
    reader = csv.reader(io.StringIO(text), delimiter=sep, skipinitialspace=True)
    header = next(reader, None)
    if header is None:
        return
    width = len(header)
    bad = [(reader.line_num + offset, len(row)) for row in reader
           if len(row) > width and any(c.strip() for c in row[width:])]
    if bad:
        rows = ", ".join(f"row {n} has {k}" for n, k in bad[:3]) + (f" (and {len(bad) - 3} more)" if len(bad) > 3 else "")
        raise ManifestError(f"{path.name}: {rows} cells with values beyond the header's {width} columns; remove the "
                            "stray separator(s), or add a header cell for that column")


def _known_case(df: pd.DataFrame, known: tuple[str, ...]) -> pd.DataFrame:
    """Header cells that are a known column in another case or with spaces (``Recording_ID``,
    ``Acc Unit``) renamed to it, unless that column is there too."""
    rename: dict[str, str] = {}
    for c in df.columns:
        name = "_".join(str(c).lower().split())
        if c not in known and name in known and name not in df.columns and name not in rename.values():
            rename[c] = name
    return df.rename(columns=rename) if rename else df


def _manifest_text(raw: bytes) -> str:
    """A manifest CSV's text: UTF-8 (with or without a BOM), or UTF-16 as Excel's "Unicode text"
    saves it (with a BOM; or without one, told by the NUL bytes of its ASCII characters);
    raises UnicodeDecodeError otherwise."""
    import codecs

    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return raw.decode("utf-16")
    head = raw[:4096]
    if len(head) >= 4 and head.count(0) >= len(head) // 4:
        odd_nul = head[1::2].count(0) > head[0::2].count(0)
        return raw.decode("utf-16-le" if odd_nul else "utf-16-be")
    return raw.decode("utf-8-sig")


def _read_table(path: Path, required: tuple[str, ...], known: tuple[str, ...] = ()) -> pd.DataFrame:
    """Read one manifest table (CSV, or the first sheet of an .xlsx) as text; raise ManifestError when unusable.

    What a spreadsheet leaves behind is ignored: completely empty rows (``;;;;``, or empty
    lines), columns with an empty header and no values, spaces around cells, empty cells past
    the header's last column. A header cell that is one of ``known`` (or ``required``) in
    another case counts as it. ``attrs["row_numbers"]`` holds each row's number as a
    spreadsheet shows it (header = 1, blank rows counted).
    """
    state = path_state(path)
    if state != "file":
        raise ManifestError(f"{path.name}: {'does not exist' if state == 'missing' else 'is ' + state}; "
                            "it must be a regular file")
    offset = 0
    where = ""
    if path.suffix.lower() == ".xlsx":
        df = _read_xlsx(path)  # its index counts the sheet's rows already
        sep = "xlsx"
        sheets = df.attrs.get("sheets", [])
        where = (f"sheet {df.attrs.get('sheet')!r}" + (f" of {', '.join(map(repr, sheets))}; the sheet named "
                 f"{path.stem!r} is read, else the first" if len(sheets) > 1 else ""))
        if df.empty and not len(df.columns):
            raise ManifestError(f"{path.name}: {where} is empty; it needs a header row with at least "
                                f"{', '.join(required)}")
    else:
        try:  # only a regular file is read: a FIFO or device is refused, never waited on
            text = _manifest_text(read_bytes(path))
        except UnicodeDecodeError:
            raise ManifestError(f"{path.name}: neither UTF-8 nor UTF-16 text; save it as CSV (UTF-8)") from None
        except OSError as exc:
            raise ManifestError(f"{path.name}: cannot be read: {describe_os_error(exc)}") from None
        blank_lead = re.match(r"(?:[ \t]*\r?\n)*", text)
        offset = blank_lead.group().count("\n") if blank_lead else 0  # empty lines above the header
        text = text[blank_lead.end():] if blank_lead else text
        sample = text[:4096]
        if not sample.strip():
            raise ManifestError(f"{path.name}: the file is empty; it needs a header row with at least {', '.join(required)}")
        try:
            dialect = csv.Sniffer().sniff(sample.splitlines()[0], delimiters=",;	")
            sep = dialect.delimiter
        except csv.Error:
            sep = ","
        _extra_cells(text, sep, path, offset)
        try:
            with warnings.catch_warnings():  # empty cells past the header (checked above) are dropped
                warnings.simplefilter("ignore", pd.errors.ParserWarning)
                df = pd.read_csv(io.StringIO(text), sep=sep, dtype=str, keep_default_na=False,
                                 skipinitialspace=True, skip_blank_lines=False, index_col=False)
        except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
            raise ManifestError(f"{path.name}: not a readable CSV table: {exc}") from None
    df.columns = [str(c).strip() for c in df.columns]
    df = _known_case(df, tuple(known) + tuple(c for c in required if c not in known))
    positions = list(df.columns)  # the column of each position, as renamed (time cells are by position)
    df = df.fillna("").astype(str)
    if sep == ";":  # a European spreadsheet's CSV: numbers come with a decimal comma (5,36)
        for c in NUMBER_COLUMNS.intersection(df.columns):
            df[c] = df[c].str.replace(r"^\s*([+-]?\d+),(\d+)\s*$", r"\1.\2", regex=True)
    empty_header = [c for c in df.columns if c == "" or c.startswith("Unnamed: ")]
    unnamed_with_values = [c for c in empty_header if df[c].str.strip().ne("").any()]
    df = df.drop(columns=[c for c in empty_header if c not in unnamed_with_values])
    if len(df.columns):
        blank = df.apply(lambda col: col.str.strip().eq("")).all(axis=1)
        df = df[~blank]
    df.attrs["row_numbers"] = [int(i) + 2 + offset for i in df.index]  # spreadsheet rows: header = 1
    timed: dict[str, list[tuple[int, str, str]]] = {}
    for (i, j), (shown, seconds) in sorted(df.attrs.pop("time_cells", {}).items()):
        if i in df.index and j < len(positions) and positions[j] in df.columns:
            timed.setdefault(str(positions[j]), []).append((int(i) + 2, shown, seconds))
    df.attrs["time_cells"] = timed
    df = df.reset_index(drop=True)
    missing = [c for c in required if c not in df.columns]
    if missing:
        found = ", ".join(c for c in df.columns if not c.startswith("Unnamed: ")) or "none"
        how = (f"{where}; the header must be its first non-empty row" if sep == "xlsx"
               else f"separator used: {sep!r}")
        raise ManifestError(f"{path.name}: missing required column(s) {', '.join(missing)} (found: {found}; {how})")
    return df


def file_problem(path: Path, shown: str | None = None) -> str | None:
    """Why a recording's file cannot be opened (missing, a symbolic-link loop, a dangling link,
    a folder, a FIFO, socket or device, a folder on its path that may not be entered), or None.
    ``shown`` is the name used in the message (default: the file name)."""
    path = Path(path)
    name = shown or path.name
    try:
        st = os.stat(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return (f"file {name!r} is a symbolic link loop (following it leads back to itself); "
                    "point the link at the real file")
        if exc.errno in (errno.EACCES, errno.EPERM):
            return (f"file {name!r} is not accessible (permission denied): a folder on its path or the "
                    "file itself may not be read")
        state = path_state(path)
        if state.startswith("a broken symbolic link"):
            return f"file {name!r} is a symbolic link to {os.readlink(path)!r}, which does not exist"
        if exc.errno in (errno.ENOENT, errno.ENOTDIR):
            return f"file {name!r} does not exist in {path.parent}"
        return f"file {name!r} cannot be read: {exc.strerror}"
    if not stat.S_ISREG(st.st_mode):
        return f"{name!r} is {kind_of(st.st_mode)}; only a regular file can be read"
    return None


def _number(value: object, *, integer: bool = False, positive: bool = False,
            nonneg: bool = False) -> float | int | None:
    """Parse an optional number; raise ValueError with a reason when it is not acceptable."""
    if _blank(value):
        return None
    text = str(value).strip()
    try:
        number = float(text)
    except ValueError:
        comma = " (a decimal comma? write it with a point)" if re.fullmatch(r"[+-]?\d+,\d+", text.strip()) else ""
        raise ValueError(f"{text!r} is not a number{comma}") from None
    if not math.isfinite(number):
        raise ValueError(f"{text!r} is not a finite number")
    if integer:
        if number != int(number):
            raise ValueError(f"{text!r} is not a whole number")
        number = int(number)
    if positive and number <= 0:
        raise ValueError(f"{text!r} must be greater than 0")
    if nonneg and number < 0:
        raise ValueError(f"{text!r} must not be negative")
    return number


def _bool(value: object) -> bool | None:
    if _blank(value):
        return None
    text = str(value).strip().lower()
    if text in ("1", "true", "yes", "y", "t"):
        return True
    if text in ("0", "false", "no", "n", "f"):
        return False
    raise ValueError(f"{value!r} is not yes/no (true/false, 1/0)")


def _unit(value: object, allowed: dict) -> str | None:
    if _blank(value):
        return None
    text = str(value).strip()
    text = _UNIT_ALIASES.get(text.lower(), _UNIT_ALIASES.get(text, text))
    if text not in allowed:
        lowered = {k.lower(): k for k in allowed}
        if text.lower() in lowered:
            return lowered[text.lower()]
        raise ValueError(f"unknown unit {value!r}; expected one of {', '.join(allowed)}")
    return text


def _columns(value: object) -> tuple[str, ...]:
    if _blank(value):
        return ()
    text = str(value).replace(";", ",").replace("|", ",")
    parts = [p.strip() for p in text.split(",")] if "," in text else text.split()
    return tuple(p for p in parts if p)


def check_relative_path(path_text: str) -> str:
    """Normalise a manifest path (forward slashes) and refuse one that leaves the data folder.

    The check is lexical: an absolute path or one whose ``..`` parts climb above the data folder
    is refused. A symbolic link that the user placed inside the data folder is followed: that is
    how a manifest folder can describe read-only raw data kept elsewhere.
    """
    text = path_text.strip().replace("\\", "/")
    if text.startswith("/") or (len(text) > 1 and text[1] == ":"):
        raise ValueError(f"{path_text!r} is an absolute path; give it relative to the data folder")
    norm = posixpath.normpath(text)
    if norm == ".." or norm.startswith("../"):
        raise ValueError(f"{path_text!r} points outside the data folder")
    return norm


def _parse_recording_row(data_dir: Path, row_no: int, row: dict) -> tuple[dict, list[Problem]]:
    """Parse one recordings.csv row into RecordingSpec keyword arguments and its problems."""
    problems: list[Problem] = []
    rid = _text(row.get("recording_id"))
    kwargs: dict = {"row": row_no, "raw_row": tuple(sorted((k, str(v)) for k, v in row.items()))}

    def bad(column: str, message: str, severity: str = "error") -> None:
        problems.append(Problem(RECORDINGS, row_no, column, message, rid, severity))

    if rid is None:
        bad("recording_id", "empty; every recording needs a unique name")
        rid = f"<row {row_no}>"
    kwargs["recording_id"] = rid
    path_text = _text(row.get("path"))
    if path_text is None:
        bad("path", "empty; give the file path relative to the data folder")
        kwargs["path"] = ""
    else:
        try:
            kwargs["path"] = check_relative_path(path_text)
        except ValueError as exc:
            bad("path", str(exc))
            kwargs["path"] = path_text
        else:
            lowered = kwargs["path"].lower()
            if not lowered.endswith(FILE_SUFFIXES):
                bad("path", f"{path_text!r}: unsupported file type; expected {', '.join(FILE_SUFFIXES)}")
            problem = file_problem(data_dir / kwargs["path"], kwargs["path"])
            if problem:
                bad("path", problem)

    delim = _text(row.get("delimiter"))
    if delim is not None:
        raw_delim = str(row.get("delimiter"))
        key = raw_delim if raw_delim in DELIMITERS else delim.lower()
        if key not in DELIMITERS:
            bad("delimiter", f"{delim!r} is not a known delimiter; use comma, tab, semicolon, space or |")
        else:
            kwargs["delimiter"] = DELIMITERS[key]

    for column, table, what in (("decimal", DECIMALS, '"." or ","'),
                                ("encoding", ENCODINGS, "utf-8, utf-16 or latin-1")):
        text = _text(row.get(column))
        if text is not None:
            if text.lower() not in table:
                bad(column, f"{text!r} is not known; use {what}")
            else:
                kwargs[column] = table[text.lower()]

    for column, opts in RECORDING_NUMBERS.items():
        try:
            value = _number(row.get(column), **opts)
        except ValueError as exc:
            bad(column, str(exc))
            continue
        if value is not None:
            kwargs[column] = value
    for column in ("has_header", "returns_to_start"):
        try:
            value = _bool(row.get(column))
            if value is not None:
                kwargs[column] = value
        except ValueError as exc:
            bad(column, str(exc))

    for column, allowed in (("time_unit", TIME_UNITS), ("acc_unit", ACC_UNITS), ("gyro_unit", GYRO_UNITS)):
        try:
            unit = _unit(row.get(column), allowed)
        except ValueError as exc:
            bad(column, str(exc))
            continue
        if unit is not None:
            kwargs[column] = unit

    kwargs["time_column"] = _text(row.get("time_column"))
    acc = _columns(row.get("acc_columns"))
    gyro = _columns(row.get("gyro_columns"))
    if acc and len(acc) != 3:
        bad("acc_columns", f"needs exactly three column names or 0-based indices, got {len(acc)}: {', '.join(acc)}")
    if gyro and len(gyro) != 3:
        bad("gyro_columns", f"needs exactly three column names or 0-based indices, got {len(gyro)}: {', '.join(gyro)}")
    if not acc:
        bad("acc_columns", "empty; name the three accelerometer columns (names or 0-based indices), "
                           "or run `pdr-batch init` to sniff them")
    kwargs["acc_columns"] = acc
    kwargs["gyro_columns"] = gyro
    gyro_path = _text(row.get("gyro_path"))
    if gyro_path is not None:
        try:
            kwargs["gyro_path"] = check_relative_path(gyro_path)
        except ValueError as exc:
            bad("gyro_path", str(exc))
        else:
            if not kwargs["gyro_path"].lower().endswith(FILE_SUFFIXES):
                bad("gyro_path", f"{gyro_path!r}: unsupported file type; expected {', '.join(FILE_SUFFIXES)}")
            problem = file_problem(data_dir / kwargs["gyro_path"], kwargs["gyro_path"])
            if problem:
                bad("gyro_path", problem)
        if not gyro:
            bad("gyro_columns", "empty, but gyro_path is given: name the three gyro columns of that file")
    kwargs["sensor_column"] = _text(row.get("sensor_column"))
    for column in ("acc_sensor", "gyro_sensor"):
        kwargs[column] = _text(row.get(column))
        if kwargs[column] is not None and kwargs["sensor_column"] is None:
            bad(column, f"{kwargs[column]!r} given but sensor_column is empty: name the column that says "
                        "which sensor each row is from")
    if kwargs["sensor_column"] is not None and kwargs["time_column"] is None:
        bad("time_column", "required with sensor_column: each sensor's rows are put on one clock by their stamps")
    if kwargs["sensor_column"] is not None and gyro_path is not None:
        bad("sensor_column", "a log with one sensor column holds its gyro rows itself: leave gyro_path empty")
    if kwargs.get("time_unit") == "samples" and kwargs.get("sample_rate_hz") is None:
        bad("sample_rate_hz", "required when time_unit is 'samples' (a sample/packet counter)")
    if kwargs["time_column"] is None and kwargs.get("sample_rate_hz") is None:
        bad("sample_rate_hz", "required when there is no time_column")
    if kwargs["time_column"] is not None and kwargs.get("time_unit") is None:
        bad("time_unit", f"empty; say the unit of time column {kwargs['time_column']!r} "
                         f"({', '.join(TIME_UNITS)})")

    for column in ("subject", "placement", "calibration_group"):
        kwargs[column] = _text(row.get(column))
    kwargs["activity"] = _label(row.get("activity"))
    split = _text(row.get("split"))
    if split is not None and split.lower() not in SPLITS:
        bad("split", f"{split!r}: expected train, test or empty")
    kwargs["split"] = split.lower() if split else None
    purpose = _text(row.get("purpose"))
    if purpose is not None and purpose.lower() not in PURPOSES:
        bad("purpose", f"{purpose!r}: expected walk, static or empty (auto)")
    kwargs["purpose"] = purpose.lower() if purpose else None
    return kwargs, problems


def misspelt_columns(unknown: list[str], present, cutoff: float = 0.8) -> list[tuple[str, str]]:
    """(column, the recordings.csv column it is close to) for unknown header names that look
    like a misspelling (difflib ratio ≥ ``cutoff``, or the same name in another case) of a column
    the header does not already have."""
    out = []
    have = set(present)
    free = [c for c in RECORDING_COLUMNS if c not in have]
    for c in unknown:
        same_case = [k for k in free if k.lower() == c.strip().lower()]
        close = same_case or difflib.get_close_matches(c.strip().lower(), free, n=1, cutoff=cutoff)
        if close:
            out.append((c, close[0]))
    return out


def read_manifest(data_dir: Path) -> Manifest:
    """Read and validate the manifest of a data folder.

    Raises
    ------
    ManifestError
        When recordings.csv is missing or unusable as a whole.
    """
    data_dir = Path(data_dir)
    state = path_state(data_dir)
    if state != "a folder":
        what = "does not exist" if state == "missing" else f"is {state}" if state != "file" else "is a file"
        raise ManifestError(f"data folder {data_dir} {what}; give the folder that holds {RECORDINGS}")
    rec_path = manifest_file(data_dir, RECORDINGS)
    if path_state(rec_path) == "missing":
        raise ManifestError(
            f"{data_dir} has no {RECORDINGS}; run `pdr-batch init {data_dir}` to write a template from the files found"
        )
    df = _read_table(rec_path, REQUIRED_RECORDING_COLUMNS, RECORDING_COLUMNS)
    manifest = Manifest(data_dir=data_dir)
    unknown = [c for c in df.columns if c not in RECORDING_COLUMNS]
    misspelt = misspelt_columns(unknown, df.columns)
    if misspelt:
        raise ManifestError(f"{rec_path.name}: " + "; ".join(
            f"unknown column {c!r} (did you mean {m}?)" for c, m in misspelt)
            + ": rename the header cell(s); a misspelt column would be ignored and its default used")
    if unknown:
        maybe = dict(misspelt_columns(unknown, df.columns, cutoff=0.6))
        named = [f"{c} (did you mean {maybe[c]}?)" if c in maybe else c for c in unknown]
        manifest.problems.append(Problem(RECORDINGS, 1, None, f"column(s) not used by pdr-batch (ignored): {', '.join(named)}",
                                         severity="warning"))
    if df.empty:
        raise ManifestError(f"{RECORDINGS}: has a header but no recordings")
    twin = rec_path.with_suffix(".xlsx")
    if rec_path.suffix == ".csv" and path_state(twin) != "missing":
        manifest.problems.append(Problem(RECORDINGS, None, None, f"{twin.name} is ignored: {rec_path.name} is read "
                                         "when both are there (remove or rename the one you do not use)",
                                         severity="warning"))

    parsed: list[tuple[dict, list[Problem]]] = []
    for row_no, row in zip(df.attrs["row_numbers"], df.to_dict("records"), strict=False):
        parsed.append(_parse_recording_row(data_dir, row_no, row))

    counts: dict[str, list[int]] = {}
    for kwargs, _ in parsed:
        counts.setdefault(kwargs["recording_id"], []).append(kwargs["row"])
    # A duplicated id is one recording that fails, reported once (at its first row): the tables
    # keyed by recording_id never hold it twice.
    first_rows: list[tuple[dict, list[Problem]]] = []
    for kwargs, problems in parsed:
        rows = counts[kwargs["recording_id"]]
        if len(rows) > 1:
            if kwargs["row"] != rows[0]:
                continue
            problems.append(Problem(RECORDINGS, kwargs["row"], "recording_id",
                                    f"duplicate recording_id {kwargs['recording_id']!r} (rows {', '.join(map(str, rows))}); "
                                    "ids must be unique, rename one", kwargs["recording_id"]))
        first_rows.append((kwargs, problems))
    parsed = first_rows
    manifest.problems.extend(_unify_case([kwargs for kwargs, _ in parsed]))
    manifest.problems.extend(_same_file_twice([kwargs for kwargs, _ in parsed]))
    if rec_path.name != RECORDINGS:  # recordings.xlsx: problems name the file the user edits
        def in_xlsx(p: Problem) -> Problem:
            return replace(p, file=rec_path.name) if p.file == RECORDINGS else p
        manifest.problems = [in_xlsx(p) for p in manifest.problems]
        parsed = [(kwargs, [in_xlsx(p) for p in problems]) for kwargs, problems in parsed]

    ids = {kwargs["recording_id"] for kwargs, _ in parsed}
    segments, seg_problems = _read_segments(data_dir, ids)
    events, ev_problems = _read_events(data_dir, ids)
    seg_problems += _lonely_labels([kwargs for kwargs, _ in parsed], segments, manifest_file(data_dir, SEGMENTS).name)
    manifest.has_segments = path_state(manifest_file(data_dir, SEGMENTS)) != "missing"
    manifest.has_events = path_state(manifest_file(data_dir, EVENTS)) != "missing"

    for kwargs, problems in parsed:
        rid = kwargs["recording_id"]
        problems.extend(_recording_truth_unused(kwargs, segments.get(rid, []), manifest_file(data_dir, SEGMENTS).name,
                                                rec_path.name))
        own = problems + [p for p in seg_problems + ev_problems if p.recording_id == rid]
        errors = tuple(str(p) for p in own if p.severity == "error")
        warnings = tuple(str(p) for p in own if p.severity == "warning")
        spec = RecordingSpec(**kwargs, segments=tuple(segments.get(rid, ())),
                             events_t_s=tuple(events.get(rid, ())), errors=errors, warnings=warnings)
        manifest.recordings.append(spec)
        manifest.problems.extend(problems)
    manifest.problems.extend(seg_problems + ev_problems)
    return manifest


def _recording_truth_unused(kwargs: dict, segs: list[Segment], seg_file: str, rec_file: str) -> list[Problem]:
    """A warning when the recording row carries truth (walked_distance_m, true_steps) that no
    table scores: a recording with segments is scored per segment, from the segment rows' truth
    (sql/010–030), so its recording-level values were ignored without a word (newuser5 N22).
    Values equal to the sum over the segments (the total written twice, as data/sample's
    manifest does) lose nothing and are not warned about."""
    if not segs:
        return []
    sums = {"walked_distance_m": sum(s.walked_distance_m or 0.0 for s in segs),
            "true_steps": sum(s.true_steps or 0 for s in segs)}
    given = {col: kwargs[col] for col in sums if kwargs.get(col) is not None}
    differ = [col for col, v in given.items() if abs(float(v) - sums[col]) > 1e-6 * max(1.0, abs(float(v)))]
    if not differ:
        return []
    with_truth = [s.segment_id for s in segs if (s.walked_distance_m or 0) > 0 or (s.true_steps or 0) > 0]
    shown = ", ".join(repr(s) for s in with_truth[:4]) + (", …" if len(with_truth) > 4 else "")
    values = " and ".join(f"{col} {given[col]:g}" for col in differ)
    if with_truth:
        total = " and ".join(f"{sums[col]:g}" for col in differ)
        why = (f"its segments in {seg_file} are scored instead, from their own truth ({shown}; in sum {total}); "
               "remove the values from the recording row, or correct the segment rows if they are the right ones")
    else:
        why = (f"the recording has segments in {seg_file}, none of which carries truth, so no walk of it is "
               "scored; put the values on the row of the segment they were measured over")
    return [Problem(rec_file, kwargs["row"], None, f"{values} on the recording row {'is' if len(differ) == 1 else 'are'} not used: {why}",
                    kwargs["recording_id"], "warning")]


def _unify_case(rows: list[dict]) -> list[Problem]:
    """Spellings of one subject, placement or calibration group that differ only in case
    ("BackPocket" and "Backpocket") become the most frequent spelling, with a warning: tables
    grouped by them would otherwise split one group in two. Changes ``rows`` in place."""
    problems: list[Problem] = []
    for column in ("subject", "placement", "calibration_group"):
        spellings: dict[str, dict[str, list[int]]] = {}
        for kwargs in rows:
            value = kwargs.get(column)
            if value is not None:
                spellings.setdefault(value.casefold(), {}).setdefault(value, []).append(kwargs["row"])
        for variants in spellings.values():
            if len(variants) < 2:
                continue
            keep = max(variants, key=lambda v: len(variants[v]))  # ties: the first seen
            others = [v for v in variants if v != keep]
            for kwargs in rows:
                if kwargs.get(column) in others:
                    kwargs[column] = keep
            shown = "; ".join(f"{v!r} ({'rows' if len(variants[v]) > 1 else 'row'} {', '.join(map(str, variants[v][:5]))}"
                              f"{', …' if len(variants[v]) > 5 else ''})"
                              for v in others)
            problems.append(Problem(RECORDINGS, None, column,
                                    f"{shown} taken as {keep!r} ({len(variants[keep])} rows): spellings that differ "
                                    "only in case are one group; write them the same way to silence this",
                                    severity="warning"))
    return problems


def _same_file_twice(rows: list[dict]) -> list[Problem]:
    """A warning for rows that read the same samples (the same file, columns and sensor filter)
    under two recording ids: its walks would calibrate K twice and its windows could land in the
    training and the test folds of one cross-validation (an optimistic accuracy)."""
    keys = ("path", "gyro_path", "acc_columns", "gyro_columns", "sensor_column", "acc_sensor", "gyro_sensor")
    seen: dict[tuple, list[dict]] = {}
    for kwargs in rows:
        seen.setdefault(tuple(str(kwargs.get(k)) for k in keys), []).append(kwargs)
    return [Problem(RECORDINGS, None, "path",
                    f"rows {', '.join(str(k['row']) for k in same)} ({', '.join(repr(k['recording_id']) for k in same)}) "
                    f"read the same samples of {same[0]['path']!r}: each is processed, so its walks calibrate K "
                    "twice and its windows can fall in the training and the test folds of one cross-validation; "
                    "keep one row", severity="warning")
            for same in seen.values() if len(same) > 1]


#: labels most folders use: a lone label close to one of them is probably it, misspelt
COMMON_LABELS = ("walking", "running", "stationary", "standing", "sitting", "stairs", "cycling")


def pdr_mode_problems(manifest: Manifest, pdr_modes: tuple[str, ...]) -> list[Problem]:
    """A warning when the folder has motion-mode labels and none of them is a ``[classify]
    pdr_modes`` mode: no labelled step then counts, calibrates or walks a track, and the
    classifier can predict no PDR mode for the unlabelled recordings (``walk`` for ``walking``
    gave two walks 0 PDR steps and a −100 % step-count error each, with no word). The labels of
    ``purpose = static`` recordings do not count: a folder of static logs walks nowhere (newuser6 M14)."""
    labels = sorted({x for spec in manifest.recordings if (spec.purpose or "").lower() != "static"
                     for x in [spec.activity, *(seg.label for seg in spec.segments)] if x is not None})
    if not labels or set(labels) & set(pdr_modes):
        return []
    return [Problem(RECORDINGS, None, None,
                    f"no motion-mode label of this folder ({', '.join(labels)}) is a PDR mode ([classify] pdr_modes = "
                    f"{', '.join(pdr_modes)}): no step of a labelled recording or segment feeds step counts, step "
                    "length or tracks; label the walking ones walking, or name your label in [classify] pdr_modes",
                    severity="warning")]


def _lonely_labels(rows: list[dict], segments: dict[str, list[Segment]], seg_file: str) -> list[Problem]:
    """Warnings for a motion label used once in the folder that is close to a label used more
    (or to a common one): "walkng" beside "walking". Every distinct label is a class of the
    classifier, so a misspelling makes a class of one recording or segment."""
    uses: dict[str, list[tuple[str, str | None]]] = {}
    for kwargs in rows:
        if kwargs.get("activity"):
            uses.setdefault(kwargs["activity"], []).append((kwargs["recording_id"], None))
    for rid, segs in segments.items():
        for seg in segs:
            if seg.label:
                uses.setdefault(seg.label, []).append((rid, seg.segment_id))
    problems = []
    for label, where in uses.items():
        if len(where) != 1:
            continue
        others = [lab for lab in uses if lab != label and len(uses[lab]) > 1]
        others += [lab for lab in COMMON_LABELS if lab != label and lab not in others]
        close = difflib.get_close_matches(label, others, n=1, cutoff=0.8)
        if not close:
            continue
        rid, sid = where[0]
        used = f"used {len(uses[close[0]])} times" if close[0] in uses else "a common label"
        problems.append(Problem(seg_file if sid else RECORDINGS, None, "label" if sid else "activity",
                                f"label {label!r} ({'segment ' + repr(sid) + ' of ' if sid else ''}{rid!r}) is used "
                                f"nowhere else and is close to {close[0]!r} ({used}): every label is a motion class "
                                f"of its own, so correct it if {close[0]!r} is meant", rid, "warning"))
    return problems


def _read_segments(data_dir: Path, ids: set[str]) -> tuple[dict[str, list[Segment]], list[Problem]]:
    path = manifest_file(data_dir, SEGMENTS)
    out: dict[str, list[Segment]] = {}
    problems: list[Problem] = []
    if path_state(path) == "missing":
        return out, problems
    df = _read_table(path, ("recording_id", "start_s", "end_s"), SEGMENT_COLUMNS)
    name = path.name  # the file actually read: .csv or .xlsx
    problems += time_cell_problems(df, name, ("start_s", "end_s"))
    seen: set[tuple[str, str]] = set()
    for row_no, row in zip(df.attrs["row_numbers"], df.to_dict("records"), strict=False):
        rid = _text(row.get("recording_id"))
        if rid is None or rid not in ids:
            problems.append(Problem(name, row_no, "recording_id",
                                    f"{rid!r} is not a recording_id of {RECORDINGS}; row ignored", None, "warning"))
            continue
        values: dict[str, float | int | None] = {}
        bad = False
        for col, rule in (("start_s", {}), ("end_s", {}), ("walked_distance_m", {"positive": True}),
                          ("true_steps", {"integer": True, "nonneg": True})):
            try:
                values[col] = _number(row.get(col), **rule)
            except ValueError as exc:
                problems.append(Problem(name, row_no, col, _time_hint(str(exc), col), rid))
                bad = True
        if bad:
            continue
        start, end, dist, steps = values["start_s"], values["end_s"], values["walked_distance_m"], values["true_steps"]
        try:
            returns = _bool(row.get("returns_to_start"))
        except ValueError as exc:
            problems.append(Problem(name, row_no, "returns_to_start", str(exc), rid))
            continue
        if start is None or end is None:
            problems.append(Problem(name, row_no, "start_s" if start is None else "end_s", "empty; a segment needs start_s and end_s", rid))
            continue
        if end <= start:
            problems.append(Problem(name, row_no, "end_s", f"end_s {end} is not after start_s {start}", rid))
            continue
        sid = _text(row.get("segment_id")) or f"seg{row_no - 1}"
        if (rid, sid) in seen:
            problems.append(Problem(name, row_no, "segment_id", f"duplicate segment_id {sid!r} for recording {rid!r}", rid))
            continue
        seen.add((rid, sid))
        out.setdefault(rid, []).append(Segment(sid, float(start), float(end), _label(row.get("label")), dist,
                                          None if steps is None else int(steps), returns))
    return out, problems


def _read_events(data_dir: Path, ids: set[str]) -> tuple[dict[str, list[float]], list[Problem]]:
    path = manifest_file(data_dir, EVENTS)
    out: dict[str, list[float]] = {}
    problems: list[Problem] = []
    if path_state(path) == "missing":
        return out, problems
    df = _read_table(path, ("recording_id", "t_s"), EVENT_COLUMNS)
    name = path.name  # the file actually read: .csv or .xlsx
    other_kinds: dict[tuple[str, str], list[int]] = {}  # (recording, kind) -> rows: one warning each, not per row
    problems += time_cell_problems(df, name, ("t_s",))
    for row_no, row in zip(df.attrs["row_numbers"], df.to_dict("records"), strict=False):
        rid = _text(row.get("recording_id"))
        if rid is None or rid not in ids:
            problems.append(Problem(name, row_no, "recording_id",
                                    f"{rid!r} is not a recording_id of {RECORDINGS}; row ignored", None, "warning"))
            continue
        kind = (_text(row.get("kind")) or "step").lower()
        if kind != "step":
            other_kinds.setdefault((rid, kind), []).append(row_no)
            continue
        try:
            t = _number(row.get("t_s"))
        except ValueError as exc:
            problems.append(Problem(name, row_no, "t_s", _time_hint(str(exc), "t_s"), rid))
            continue
        if t is None:
            problems.append(Problem(name, row_no, "t_s", "empty", rid))
            continue
        out.setdefault(rid, []).append(float(t))
    for (rid, kind), rows in other_kinds.items():
        where = f"row {rows[0]}" if len(rows) == 1 else f"{len(rows)} rows, {rows[0]}–{rows[-1]}"
        problems.append(Problem(name, None, "kind", f"{kind!r} is not a known event kind (only 'step'); {where} of "
                                f"{rid!r} ignored", rid, "warning"))
    for rid in out:
        out[rid].sort()
    return out, problems


def write_recordings_csv(path: Path, rows: list[dict[str, object]]) -> None:
    """Write a recordings.csv with the columns in the documented order (blank where unknown)."""
    df = pd.DataFrame(rows)
    for col in RECORDING_COLUMNS:
        if col not in df.columns:
            df[col] = ""
    df = df[list(RECORDING_COLUMNS) + [c for c in df.columns if c not in RECORDING_COLUMNS]]
    df.to_csv(path, index=False)


def relative_posix(path: Path, root: Path) -> str:
    return PurePosixPath(Path(path).relative_to(root)).as_posix()


def span_problems(spec: RecordingSpec, t_first_s: float, t_last_s: float,
                  tolerance_s: float = 1.0) -> tuple[list[str], list[str]]:
    """Segments and events of a recording checked against its clock's span [t_first_s, t_last_s] (s).

    The same rule serves `check` and `run`. Returns (errors, warnings): a segment wholly outside
    the recording, or events of which none lies inside, are errors (the recording fails: the
    times are on another clock or shifted); a segment that runs more than ``tolerance_s`` past
    an end, or some events outside, are warnings.
    """
    errors: list[str] = []
    warnings: list[str] = []
    span = f"the recording's clock runs {t_first_s:.3f}–{t_last_s:.3f} s"
    clock = ("times in segments/events are on the recording's own clock: its time column in seconds, "
             "not shifted to 0")
    for s in spec.segments:
        if s.end_s <= t_first_s or s.start_s >= t_last_s:
            errors.append(f"segment {s.segment_id!r} ({s.start_s:g}–{s.end_s:g} s) lies outside the recording: "
                          f"{span}; {clock}")
        elif s.start_s < t_first_s - tolerance_s or s.end_s > t_last_s + tolerance_s:
            warnings.append(f"segment {s.segment_id!r} ({s.start_s:g}–{s.end_s:g} s) runs past the recording "
                            f"({span}); only the part inside is used")
    starts = [s.start_s for s in spec.segments]
    if starts and t_first_s >= 0.5 and abs(min(starts)) < 0.01:
        # a first segment at 0 on a clock that starts later: the times were read off "time from the
        # file's start" (a plot), and every segment sits t_first_s early, cutting its walk's start
        warnings.append(f"segment times look measured from the file's start (the first segment starts at 0 s, "
                        f"{span}): add {t_first_s:.3f} s to them if so; {clock}")
    ev = spec.events_t_s
    if ev:
        outside = [t for t in ev if t < t_first_s - tolerance_s or t > t_last_s + tolerance_s]
        if len(outside) == len(ev):
            units = [unit for f, unit in ((1e-3, "milliseconds"), (1e-6, "microseconds"), (1e-9, "nanoseconds"))
                     if t_first_s - tolerance_s <= min(ev) * f and max(ev) * f <= t_last_s + tolerance_s]
            hint = f"; they look like {units[0]}: give them in seconds" if units else ""
            errors.append(f"none of the {len(ev)} events lies inside the recording ({span}, events "
                          f"{min(ev):.3f}–{max(ev):.3f} s){hint}; {clock}")
        elif outside:
            warnings.append(f"{len(outside)} of {len(ev)} events lie outside the recording ({span}); they "
                            "count as missed by the step detector")
    return errors, warnings
