"""Raw recording files -> normalised SI samples in the Parquet warehouse (the only raw-format reader).

DuckDB's readers parse the text or Parquet file, map the manifest's columns (by name or 0-based
index), convert units to SI once (s, m/s², rad/s), and write the result to Parquet. Before that,
the first 64 KiB of a text file are probed (:func:`probe_text`): encoding (UTF-8, UTF-16, latin-1),
decimal comma, rows shorter than the header (event-style logs, read with null padding), empty
archives. A second pass over the Parquet computes the checks of DESIGN §6 in numpy: time order
(a wrapping counter is unwrapped, a few swapped stamps are sorted, a clock that steps back
fails), units and gravity, flat lines, the input rate. Recordings that can be repaired without
guessing are rewritten with a warning that says what was done; the others raise
:class:`~pipeline.errors.DataError`.
"""
from __future__ import annotations

import gzip
import math
import os
import re
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import duckdb
import numpy as np

from pipeline.columns import find_triples, names_sensors, row_sensor_values
from pipeline.config import IngestParams
from pipeline.errors import DataError
from pipeline.files import describe_os_error, open_regular
from pipeline.manifest import TIME_UNITS, RecordingSpec, file_problem
from pipeline.signal.gyro_check import rate_ratio, unit_refused, unit_warning
from pipeline.text import plural
from pipeline.units import G0
from pipeline.warehouse import SAMPLE_COLUMNS, SAMPLE_DTYPE

PROBE_BYTES = 1 << 16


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
    #: the acceleration has no gravity in it (a "linear acceleration" export): norm ≈ 0 at rest
    gravity_free: bool = False
    #: stretches (start_s, end_s) where an axis is exactly constant longer than [ingest] flatline_s
    flat_intervals_s: list[tuple[float, float]] = field(default_factory=list)
    #: where a gyro file (gyro_path) ends before / starts after the accelerometer: (time [s] from
    #: which the heading is known again or no longer, length [s]); the heading there is unknown
    gyro_missing_s: list[tuple[float, float]] = field(default_factory=list)


@dataclass(frozen=True)
class TextProbe:
    """What the first bytes of a text file say about how to read it."""

    encoding: str  # "utf-8", "utf-16" or "latin-1"
    bom: bool
    lines: tuple[str, ...]  # the first complete lines, decoded
    complete: bool  # the whole file was read
    delimiter: str | None  # the separator that splits the data lines most consistently
    decimal_comma: bool  # numbers are written 9,81
    ragged: bool  # data lines have fewer fields than the header (event-style / ragged log)
    example: str | None = None  # a line that shows the decimal comma or the short rows


#: below this input rate steps cannot be resolved (a warning: counts, step lengths and turns not
#: usable); 10 Hz IPOL walks still counted within 2 steps of the truth, 5 Hz ones 12–32 of 32–39
MIN_STEP_RATE_HZ = 8.0

#: rows with a missing, NaN or infinite value up to this share of the rows are dropped (dropped
#: samples, with a warning); more fail the recording
MAX_BAD_ROW_FRACTION = 0.01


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
    con.execute("set TimeZone = 'UTC'")  # ISO 8601 stamps without an offset are UTC, whatever the machine says
    if threads:
        con.execute(f"set threads = {int(threads)}")
    return con


def _open_bytes(path: Path, n: int) -> bytes:
    """The first ``n`` (decompressed) bytes of a file; DataError for a broken archive."""
    try:
        if path.name.lower().endswith(".gz"):
            with gzip.open(path, "rb") as fh:
                return fh.read(n)
        with open(path, "rb") as fh:
            return fh.read(n)
    except (gzip.BadGzipFile, EOFError, zlib.error) as exc:
        raise DataError(f"{path.name}: not a readable gzip archive ({exc}); re-compress it or give the plain file") from None
    except OSError as exc:
        raise DataError(f"{path.name}: cannot be read: {exc.strerror or exc}") from None


_NUM_COMMA = re.compile(r"^[+-]?\d+,\d+(?:[eE][+-]?\d+)?$")
_CANDIDATE_DELIMS = (";", "\t", "|", ",", " ")


def probe_text(path: Path) -> TextProbe:
    """Encoding, separator, decimal comma and short rows of a text file, from its first 64 KiB.

    Raises DataError for what no reading option can fix: an empty archive, binary content.
    """
    raw = _open_bytes(path, PROBE_BYTES + 1)
    complete = len(raw) <= PROBE_BYTES
    raw = raw[:PROBE_BYTES]
    if not raw:
        what = "the .gz archive holds no data (0 bytes after decompression)" if path.name.lower().endswith(".gz") \
            else "the file is empty (0 bytes)"
        raise DataError(f"{path.name}: {what}")
    bom = False
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        encoding, bom = "utf-16", True
    elif raw.count(b"\x00") > len(raw) // 4:
        encoding = "utf-16"
    else:
        encoding = "utf-8"
        if raw[:3] == b"\xef\xbb\xbf":
            bom, raw = True, raw[3:]
        body = raw if complete else raw[: raw.rfind(b"\n") + 1] or raw
        try:
            body.decode("utf-8")
        except UnicodeDecodeError:
            encoding = "latin-1"
    if encoding == "utf-16":
        text = raw.decode("utf-16" if bom else "utf-16-le", errors="replace")
    else:
        text = raw.decode(encoding, errors="replace").lstrip("\ufeff")
    control = sum(1 for ch in text[:4096] if ord(ch) < 32 and ch not in "\t\r\n") + text[:4096].count("\ufffd")
    if control > 0.02 * min(len(text), 4096):
        raise DataError(f"{path.name}: does not look like a text table (binary content in the first bytes); "
                        "give a CSV/TXT export or a Parquet file")
    lines = text.splitlines()
    if not complete and lines:
        lines = lines[:-1]
    lines = [ln for ln in lines[:400]]
    data = [ln for ln in lines[-200:] if ln.strip()]
    delim, counts = None, []
    best = -1.0
    for d in _CANDIDATE_DELIMS:
        c = [ln.count(d) for ln in data[-100:]]
        if not c or max(c) == 0:
            continue
        share = float(np.mean(np.array(c) > 0))
        if share > best + 0.05:  # earlier candidates win ties (; before , so that 9,81;1,2 is ;)
            best, delim, counts = share, d, c
    decimal_comma, example, ragged = False, None, False
    if delim is not None and delim != ",":
        fields = [f.strip() for ln in data[-100:] for f in ln.split(delim)]
        commas = [f for f in fields if _NUM_COMMA.match(f)]
        if commas and len(commas) >= 0.2 * len(fields):
            decimal_comma = True
            example = next(ln for ln in data[-100:] if any(_NUM_COMMA.match(f.strip()) for f in ln.split(delim)))
    if delim is not None and counts:
        header_fields = max(ln.count(delim) for ln in lines[:50] if ln.strip()) if lines else 0
        short = [ln for ln, c in zip(data[-100:], counts, strict=False) if c < header_fields]
        ragged = delim != " " and len(set(counts)) > 1 and len(short) > 0 and not any('"' in ln for ln in data)
        if ragged:
            example = short[0]
    return TextProbe(encoding, bom, tuple(lines), complete, delim, decimal_comma, ragged, example)


_RATE_TEXT = re.compile(r"(\d+(?:\.\d+)?)\s*hz", re.I)


def preamble_rate_hz(lines) -> tuple[float, str] | None:
    """(rate in Hz, the text it was read from) from the first of ``lines`` (a file's preamble, or
    its name) that names a rate such as "Acquisition frequency: 100 Hz", or None."""
    for text in lines:
        m = _RATE_TEXT.search(text)
        if m and float(m.group(1)) > 0:
            return float(m.group(1)), text
    return None


def reading_options(spec: RecordingSpec, probe: TextProbe | None, params: IngestParams,
                    path: Path) -> tuple[dict[str, str], list[str]]:
    """DuckDB read_csv options for a text file and the warnings they imply.

    Raises DataError when the file needs a manifest option the row does not give (decimal comma).
    """
    opts: dict[str, str] = {}
    warnings: list[str] = []
    decimal = spec.decimal or params.decimal
    delim = spec.delimiter
    if probe is not None:
        if probe.decimal_comma and decimal != ",":
            raise DataError(f"{path.name}: numbers are written with a decimal comma (e.g. line {probe.example!r}); "
                            'set decimal = "," in recordings.csv (column decimal) or [ingest] decimal = "," '
                            "in pdr-batch.toml")
        if delim is None and (decimal == "," or probe.ragged) and probe.delimiter:
            delim = probe.delimiter  # DuckDB's sniffer cannot find it for these files
        encoding = spec.encoding or probe.encoding
        if spec.encoding is None and probe.encoding == "latin-1":
            warnings.append("the file is not UTF-8: read it as latin-1 (set encoding = latin-1 to say so)")
        if encoding != "utf-8":
            opts["encoding"] = _lit(encoding)
        if probe.ragged:
            opts["null_padding"] = "true"
    elif spec.encoding and spec.encoding != "utf-8":
        opts["encoding"] = _lit(spec.encoding)
    if delim is not None:
        opts["delim"] = _lit(delim)
    if decimal == ",":
        opts["decimal_separator"] = _lit(",")
    if spec.has_header is not None:
        opts["header"] = "true" if spec.has_header else "false"
    if spec.skip_rows is not None:
        opts["skip"] = str(int(spec.skip_rows))
    return opts, warnings


def source_sql(spec: RecordingSpec, path: Path, opts: dict[str, str] | None = None) -> str:
    """The DuckDB table function that reads the raw file with the manifest's reading options."""
    if path.name.lower().endswith(".parquet"):
        return f"read_parquet({_lit(str(path))})"
    if opts is None:
        opts, _ = reading_options(spec, None, IngestParams(), path)
    return f"read_csv({_lit(str(path))}{''.join(f', {k} = {v}' for k, v in opts.items())})"


def duckdb_message(exc: BaseException) -> str:
    """The lines of a DuckDB error that matter: the error and its cause, its own solutions.

    Dropped: the echo of the SQL, the caret line, the dump of the parser options and the list of
    search candidates (our advice replaces them).
    """
    keep: list[str] = []
    skipping = False
    for ln in str(exc).splitlines():
        s = ln.strip()
        if not s:
            skipping = False
            continue
        if s.startswith(("LINE ", "^")) or set(s) <= {"^", " "}:
            continue
        if s.startswith(("The search space used was", "Parser options", "file =")) or re.match(r"^\w+ = ", s):
            skipping = True
            continue
        if s.startswith("Possible fixes"):
            skipping = True
            continue
        if skipping and not s.startswith("Possible Solution"):
            continue
        keep.append(s)
    return " ".join(keep) if keep else str(exc).strip()


def _count_lines(path: Path) -> int:
    n = 0
    opener = gzip.open if path.name.lower().endswith(".gz") else open
    with opener(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            n += block.count(b"\n")
    return n


def reader_error(exc: BaseException, spec: RecordingSpec, path: Path, probe: TextProbe | None) -> DataError:
    """A DataError that keeps DuckDB's own words and adds advice that fits the cause."""
    msg = duckdb_message(exc)
    low = msg.lower()
    if "utf-8" in low or "unicode" in low or "encoding" in low and "invalid" in low:
        enc = probe.encoding if probe and probe.encoding != "utf-8" else "latin-1"
        advice = f"the file is not UTF-8 encoded: set encoding = {enc} in recordings.csv (column encoding)"
    elif "expected number of columns" in low or "too many columns" in low or "null_padding" in low and "line" in low:
        advice = ("rows have different numbers of fields (an event-style log writes each sensor's row only as "
                  "long as its fields): check delimiter; short rows are padded with empty cells automatically")
    elif spec.skip_rows and "sniffing" in low and spec.skip_rows >= _count_lines(path):
        advice = f"skip_rows = {spec.skip_rows} is past the end of the file (it has {_count_lines(path)} lines)"
    elif "no files found" in low or "could not open" in low:
        advice = file_problem(path) or "the file cannot be opened"
    else:
        advice = "check delimiter, skip_rows, has_header, decimal and encoding"
    return DataError(f"{path.name}: cannot be read as a table: {advice} (DuckDB: {msg})")


def _describe(con: duckdb.DuckDBPyConnection, src: str, path: Path, spec: RecordingSpec,
              probe: TextProbe | None) -> list[tuple[str, str]]:
    try:
        rows = con.execute(f"describe select * from {src}").fetchall()
    except duckdb.Error as exc:
        raise reader_error(exc, spec, path, probe) from None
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
                     con: duckdb.DuckDBPyConnection | None = None,
                     processing_rate_hz: float | None = None) -> IngestResult:
    """Read one raw file into ``out_path`` (Parquet, columns of the warehouse) and check it.

    ``processing_rate_hz`` (Hz, the preprocess target rate) adds a warning when the input is
    slower, i.e. would be resampled up.

    Raises
    ------
    DataError
        When the recording cannot be trusted; the message names the file/column and the fix.
    """
    return ingest_samples(spec, data_dir, out_path, params, con, processing_rate_hz)[0]


def ingest_samples(spec: RecordingSpec, data_dir: Path, out_path: Path, params: IngestParams,
                   con: duckdb.DuckDBPyConnection | None = None, processing_rate_hz: float | None = None,
                   max_samples: int | None = None) -> tuple[IngestResult, Samples]:
    """:func:`ingest_recording` that also returns the checked samples as written (no re-read).

    A file with more than ``max_samples`` rows is not read further: TooLongError (a DataError),
    so that a recording too long for the memory a worker may use fails alone, before the memory
    is used.
    """
    path = Path(data_dir) / spec.path
    problem = file_problem(path)
    if problem:
        raise DataError(problem)
    try:
        with open_regular(path) as fh:
            size = os.fstat(fh.fileno()).st_size
    except FileNotFoundError:
        raise DataError(f"file {spec.path!r} does not exist") from None
    except OSError as exc:
        raise DataError(f"file {spec.path!r} cannot be read: {describe_os_error(exc)}") from None
    if size == 0:
        raise DataError(f"file {spec.path!r} is empty (0 bytes)")
    own = con is None
    con = con or connect()
    gyro_file = None
    if spec.gyro_path:
        gyro_file = Path(data_dir) / spec.gyro_path
        problem = file_problem(gyro_file, spec.gyro_path)
        if problem:
            raise DataError(f"gyro_path: {problem}")
    try:
        return _ingest(con, spec, path, Path(out_path), params, processing_rate_hz, max_samples, gyro_file)
    finally:
        if own:
            con.close()


_NUMERIC = ("DOUBLE", "FLOAT", "BIGINT", "INTEGER", "SMALLINT", "TINYINT", "HUGEINT", "UBIGINT",
            "UINTEGER", "USMALLINT", "UTINYINT", "DECIMAL")


def _open_table(con, spec: RecordingSpec, path: Path, params: IngestParams, warnings: list[str]):
    """(DuckDB source, [(column, type)], probe) of a text or Parquet file read with the row's options."""
    probe = None
    if path.name.lower().endswith(".parquet"):
        src = source_sql(spec, path)
    else:
        probe = probe_text(path)
        opts, more = reading_options(spec, probe, params, path)
        warnings += more
        src = source_sql(spec, path, opts)
    # DuckDB's sniffer gives up on some files (a last line cut off mid-row: no dialect, or one
    # column): then the separator the probe found in the lines is meant
    own_delim = probe is not None and probe.delimiter and spec.delimiter is None and "delim =" not in src \
        and any(probe.delimiter in ln for ln in probe.lines[:50])
    try:
        described = _describe(con, src, path, spec, probe)
    except DataError:
        if probe is None or "null_padding" in src:
            raise
        src = src[:-1] + ", null_padding = true)"  # short rows that the probe did not see
        try:
            described = _describe(con, src, path, spec, probe)
        except DataError:
            if not own_delim:
                raise
            own_delim, src = False, src[:-1] + f", delim = {_lit(str(probe.delimiter))})"
            described = _describe(con, src, path, spec, probe)
    if len(described) == 1 and own_delim:
        assert probe is not None and probe.delimiter is not None
        pad = "" if "null_padding" in src else ", null_padding = true"
        src = src[:-1] + f", delim = {_lit(probe.delimiter)}{pad})"
        described = _describe(con, src, path, spec, probe)
    return src, described, probe


#: DuckDB types of a column it read as date-times (ISO 8601 stamps)
_DATETIME = ("TIMESTAMP", "DATE")


def _is_iso_time(spec: RecordingSpec, column_type: str) -> bool:
    """Whether the time column holds ISO 8601 date-times: time_unit = iso, or a column DuckDB reads as a timestamp."""
    return spec.time_unit == "iso" or column_type.upper().startswith(_DATETIME)


def _is_time_of_day(column_type: str) -> bool:
    """Whether DuckDB read the time column as a time of day (``TIME``, no date)."""
    u = column_type.upper()
    return u.startswith("TIME") and not u.startswith("TIMESTAMP")


def past_midnight(t_s: np.ndarray) -> np.ndarray:
    """Seconds since midnight (s, in file order) continued across midnight: every step back of more
    than 12 h adds a day (86 400 s) to the rest."""
    t = np.asarray(t_s, dtype=np.float64)
    if t.size < 2:
        return t
    back = np.diff(t) < -43_200.0
    if not back.any():
        return t
    return t + np.concatenate([[0.0], 86_400.0 * np.cumsum(back)])


def _clock_sql(column: str, iso: bool, spec: RecordingSpec) -> str:
    """SQL of the time column in s on the recording's clock: date-times as seconds since
    1970-01-01 UTC (an offset is honoured, none means UTC), a counter / sample_rate_hz, else × unit."""
    q = f"try_cast({_q(column)} as double)"
    if iso:
        return f"epoch_us(try_cast({_q(column)} as timestamptz)) * 1e-6"  # µs -> s
    if spec.time_unit == "samples":
        assert spec.sample_rate_hz is not None  # the manifest requires it for a counter
        return f"{q} / {float(spec.sample_rate_hz)!r}"
    assert spec.time_unit is not None
    return f"{q} * {TIME_UNITS[spec.time_unit]!r}"  # unit -> s


def _gyro_from_file(con, spec: RecordingSpec, gyro_file: Path, params: IngestParams, t_acc: np.ndarray,
                    warnings: list[str]) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """The gyro of a second file on the same clock (``gyro_path``), interpolated linearly onto the
    accelerometer's stamps ``t_acc`` (s): (n, 3) rad/s as SAMPLE_DTYPE, and the stretches the gyro
    does not cover (:attr:`IngestResult.gyro_missing_s`; the first / last rate is held there).
    DataError when the two files' clocks do not overlap (another clock, another unit)."""
    src, described, probe = _open_table(con, spec, gyro_file, params, [])
    columns = [c for c, _ in described]
    if not spec.time_column:
        raise DataError(f"{gyro_file.name}: gyro_path needs a time_column in both files (the gyro is put on the "
                        "accelerometer's time stamps)")
    tcol = resolve_column(spec.time_column, columns, "time", gyro_file)
    gcols = [resolve_column(c, columns, "gyro", gyro_file) for c in spec.gyro_columns]
    t_expr = _clock_sql(tcol, _is_iso_time(spec, dict(described)[tcol]), spec)
    sel = ", ".join(f"try_cast({_q(c)} as double) * {spec.gyro_factor!r}" for c in gcols)  # -> rad/s
    try:
        rows = con.execute(f"select {t_expr}, {sel} from {src}").fetchnumpy()
    except duckdb.Error as exc:
        raise reader_error(exc, spec, gyro_file, probe) from None
    arr = np.column_stack([np.asarray(v, dtype=float) for v in rows.values()])
    arr = arr[np.isfinite(arr).all(axis=1)]
    if arr.shape[0] < 2:
        raise DataError(f"{gyro_file.name}: the gyro file (gyro_path) holds fewer than 2 complete rows of "
                        f"{spec.time_column}, {', '.join(gcols)}")
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    tg = arr[:, 0]
    a0, a1 = float(np.nanmin(t_acc)), float(np.nanmax(t_acc))
    g0, g1 = float(tg[0]), float(tg[-1])
    overlap = min(a1, g1) - max(a0, g0)
    if overlap < 0.5 * (a1 - a0):
        raise DataError(f"{gyro_file.name}: the gyro file's clock runs {g0:.3f}–{g1:.3f} s, the accelerometer's "
                        f"{a0:.3f}–{a1:.3f} s: gyro_path must be on the same clock (the same time column and unit)")
    out = np.empty((t_acc.size, 3), dtype=SAMPLE_DTYPE)
    for j in range(3):
        out[:, j] = np.interp(t_acc, tg, arr[:, j + 1])
    warnings.append(f"gyro read from {spec.gyro_path} ({tg.size} rows) and interpolated onto the accelerometer's "
                    "time stamps")
    outside = max(0.0, g0 - a0) + max(0.0, a1 - g1)
    missing = [(g0, g0 - a0)] if g0 - a0 > 0.5 else []
    missing += [(g1, a1 - g1)] if a1 - g1 > 0.5 else []
    if outside > 1.0:
        warnings.append(f"the gyro file covers {g0:.3f}–{g1:.3f} s, {outside:.1f} s less than the accelerometer: "
                        "the heading there is unknown, so a walk that reaches into it gets no closure or turn")
    return out, missing


def _ingest(con, spec: RecordingSpec, path: Path, out_path: Path, params: IngestParams,
            processing_rate_hz: float | None, max_samples: int | None,
            gyro_file: Path | None = None) -> tuple[IngestResult, Samples]:
    warnings: list[str] = []
    src, described, probe = _open_table(con, spec, path, params, warnings)
    columns = [c for c, _ in described]
    types = dict(described)
    if probe is not None and probe.ragged:
        warnings.append(PADDED_WARNING)
    if probe is not None and spec.sample_rate_hz and (spec.time_column is None or spec.time_unit == "samples"):
        # The rate is all the time there is: a preamble that says otherwise (XSens "Acquisition
        # frequency: 100 Hz") would put every time-based result off by the ratio, silently.
        said = preamble_rate_hz(probe.lines[: spec.skip_rows or 0])
        if said is not None and abs(said[0] - spec.sample_rate_hz) > 0.02 * said[0]:
            raise DataError(f"{path.name}: sample_rate_hz is {spec.sample_rate_hz:g} but the file's preamble says "
                            f"{said[1].strip()!r}; set sample_rate_hz = {said[0]:g} (the time of every sample, "
                            "step and turn depends on it)")

    acc_cols = [resolve_column(c, columns, "acc", path) for c in spec.acc_columns]
    gyro_cols = [] if gyro_file else [resolve_column(c, columns, "gyro", path) for c in spec.gyro_columns]
    time_col = resolve_column(spec.time_column, columns, "time", path) if spec.time_column else None
    if len(columns) == 1 and len(acc_cols) == 3 and len(set(acc_cols)) == 1:
        raise DataError(f"{path.name}: only one column was found; the delimiter is probably wrong (set `delimiter`)")
    acc_when = gyro_when = None  # SQL conditions of an event-style log's accelerometer / gyro rows
    if spec.sensor_column:
        sensor_col = resolve_column(spec.sensor_column, columns, "sensor", path)
        acc_when, gyro_when = _row_sensor_conditions(con, src, sensor_col, spec, path, probe, warnings)
        if gyro_when is not None and not gyro_cols:
            gyro_cols = list(acc_cols)  # one x, y, z triple: the row's sensor says what it holds
    else:
        used = set(acc_cols) | set(gyro_cols) | ({time_col} if time_col else set())
        _refuse_undeclared_sensor_column(con, src, described, used, spec, path, probe)

    tod_time = bool(time_col) and _is_time_of_day(types[time_col] if time_col else "")
    if tod_time:
        # hh:mm:ss(.fff) without a date (RTC loggers, SD-card boards): seconds since midnight, the
        # clock continued across midnight below
        if spec.time_unit != "s":
            spec = replace(spec, time_unit="s")
        warnings.append(f"time column {time_col!r} holds times of day without a date: read as seconds since midnight "
                        "(past midnight the clock goes on: 00:00:01 after 23:59:59 is 86401 s); segment and event "
                        "times are on that clock")
    iso_time = not tod_time and bool(time_col) and _is_iso_time(spec, types[time_col] if time_col else "")
    if iso_time and spec.time_unit != "iso":
        spec = replace(spec, time_unit="iso")
        warnings.append(f"time column {time_col!r} holds date-times ({types[time_col]}): read as ISO 8601, in s since "
                        "1970-01-01 UTC (time_unit = iso); segment and event times are on that clock")
    if iso_time and time_col:
        bad_time = con.execute(f"select {_q(time_col)} from {src} where {_q(time_col)} is not null and "
                               f"try_cast({_q(time_col)} as timestamptz) is null limit 1").fetchone()
        if bad_time is not None:
            raise DataError(f"{path.name}: time column {time_col!r} (time_unit = iso) holds {str(bad_time[0])!r}, "
                            "which is not an ISO 8601 date-time such as 2026-12-01T10:00:00.020Z")
    text_row = _text_row(con, src, ([time_col] if time_col and not (iso_time or tod_time) else []) + acc_cols + gyro_cols,
                         types, warnings)
    # Columns that DuckDB did not type as numbers: find the first offending value for the message.
    for role, cols in (("time", [time_col] if time_col and not (iso_time or tod_time) else []), ("acc", acc_cols),
                       ("gyro", gyro_cols)):
        for c in cols:
            if text_row is None and not types[c].upper().startswith(_NUMERIC):
                try:
                    bad = con.execute(
                        f"select {_q(c)} from {src} where {_q(c)} is not null and trim({_q(c)}::varchar) <> '' "
                        f"and try_cast({_q(c)} as double) is null limit 1").fetchone()
                except duckdb.Error as exc:
                    raise reader_error(exc, spec, path, probe) from None
                if bad is not None:
                    hint = ' (a decimal comma? set decimal = ",")' if re.match(r"^[+-]?\d+,\d+$", str(bad[0])) else ""
                    raise DataError(f"{path.name}: {role} column {c!r} is not numeric (e.g. value {bad[0]!r}){hint}; "
                                    "check the column mapping, delimiter and header row")

    def num(c: str) -> str:
        return f"try_cast({_q(c)} as double)"

    acc_f = spec.acc_factor
    gyro_f = spec.gyro_factor if gyro_cols else 1.0
    sel = []
    # Unit conversion to SI happens here, once: acc × factor -> m/s², gyro × factor -> rad/s.
    # Stored as float32 (SAMPLE_DTYPE): the product is taken in double and rounded once.
    def on_rows(expr: str, when: str | None) -> str:
        return f"case when {when} then {expr} end" if when else expr  # other sensors' rows -> NULL

    for out, c in zip(("ax", "ay", "az"), acc_cols, strict=True):
        sel.append(f"cast({on_rows(f'{num(c)} * {acc_f!r}', acc_when)} as float) as {out}")
    for out, c in zip(("gx", "gy", "gz")[:len(gyro_cols)], gyro_cols, strict=True):
        sel.append(f"cast({on_rows(f'{num(c)} * {gyro_f!r}', gyro_when)} as float) as {out}")

    # The manifest guarantees a rate for counters and for files without a time column, and a
    # time unit for a time column.
    if time_col and tod_time:
        t_expr = f"epoch(try_cast({_q(time_col)} as time))"  # time of day -> s since midnight
    elif time_col:
        t_expr = _clock_sql(time_col, iso_time, spec)
    else:
        assert spec.sample_rate_hz is not None
        rate = float(spec.sample_rate_hz)
        index = num(time_col) if time_col else "(row_number() over () - 1)"
        t_expr = f"{index} / {rate!r}"  # counter or row index / rate -> s

    out_path.parent.mkdir(parents=True, exist_ok=True)
    base = f"select {t_expr} as t_s, {', '.join(sel)} from {src}" + (f" where {text_row}" if text_row else "")
    try:
        # One parse of the raw file, in file order (row i = data row i + 1), straight into arrays.
        samples = _fetch_samples(con, base, bool(gyro_cols), max_samples, path)
    except _ReadFailed as exc:
        short_rows = "null_padding" in str(exc) or "expected number of columns" in str(exc).lower()
        if probe is None or "null_padding" in src or not short_rows:
            raise reader_error(exc, spec, path, probe) from None
        # rows shorter than the header further down than the probe looked: pad them
        padded = src[:-1] + ", null_padding = true)"
        try:
            samples = _fetch_samples(con, base.replace(src, padded), bool(gyro_cols), max_samples, path)
        except _ReadFailed as exc2:
            raise reader_error(exc2, spec, path, probe) from None
        warnings.append(PADDED_WARNING)
    if tod_time:
        samples.t_s = past_midnight(samples.t_s)
    missing: list[tuple[float, float]] = []
    if gyro_file is not None:
        samples.gyro, missing = _gyro_from_file(con, spec, gyro_file, params, samples.t_s, warnings)
    info, samples = _check_and_finish(samples, out_path, spec, path, params, warnings, columns,
                                      acc_cols, processing_rate_hz, con, src)
    info.gyro_missing_s = missing
    return info, samples


def _text_row(con, src: str, used: list[str], types: dict[str, str], warnings: list[str]) -> str | None:
    """The SQL condition that leaves out the one row of text among the numbers of the used columns
    (a units row under the header, ``s, m/s^2, …``, as board loggers and Excel exports write, or a
    header repeated where two logs were joined), with a warning; None when there is no such row
    (and a column that is text elsewhere fails as before)."""
    if not used or any(types[c].upper().startswith(_NUMERIC) for c in used):
        return None  # a column DuckDB typed as numbers holds no text row

    def text(c: str) -> str:
        return f"({_q(c)} is not null and trim({_q(c)}::varchar) <> '' and try_cast({_q(c)} as double) is null)"

    every, some = " and ".join(map(text, used)), " or ".join(map(text, used))
    n_every, n_some = con.execute(f"select count(*) filter (where {every}), count(*) filter (where {some}) "
                                  f"from {src}").fetchall()[0]
    if not (n_every == 1 and n_some == 1):
        return None
    row = con.execute(f"select {', '.join(_q(c) for c in used)} from {src} where {every} limit 1").fetchall()[0]
    shown = ", ".join(f"{c}: {str(v).strip()!r}" for c, v in zip(used, row, strict=True))
    warnings.append(f"left out one row of text among the numbers ({shown}): a row of units under the header, or a "
                    "header repeated inside the file; check that acc_unit and gyro_unit say the same")
    return f"not ({every})"


def _sensor_counts(con, src: str, column: str, spec: RecordingSpec, path: Path, probe: TextProbe | None,
                   limit: int = 50) -> list[tuple[str, int]]:
    """(value, rows) of a column, most frequent first (at most ``limit`` distinct values)."""
    try:
        rows = con.execute(f"select trim({_q(column)}::varchar) as v, count(*) as n from {src} "
                           f"where {_q(column)} is not null group by 1 order by n desc, v limit {limit}").fetchall()
    except duckdb.Error as exc:
        raise reader_error(exc, spec, path, probe) from None
    return [(str(v), int(n)) for v, n in rows if v not in (None, "")]


def _row_sensor_conditions(con, src: str, column: str, spec: RecordingSpec, path: Path, probe: TextProbe | None,
                           warnings: list[str]) -> tuple[str, str | None]:
    """SQL conditions selecting an event-style log's accelerometer rows and gyro rows (None: no gyro rows).

    The values are ``acc_sensor`` / ``gyro_sensor`` when given, else recognised from the names
    (:func:`pipeline.columns.row_sensor`); DataError when no value names an accelerometer or a
    given value does not occur.
    """
    counts = _sensor_counts(con, src, column, spec, path, probe)
    listed = ", ".join(f"{v!r} ({n} rows)" for v, n in counts[:12]) or "none"
    named = row_sensor_values(counts)

    def pick(kind: str, given: str | None) -> str | None:
        if given is None:
            return named.get(kind)
        same = [v for v, _ in counts if v.lower() == given.strip().lower()]
        if not same:
            raise DataError(f"{path.name}: no row has {column} = {given!r} ({kind}_sensor); its values are {listed}")
        return same[0]

    acc_v = pick("acc", spec.acc_sensor)
    if acc_v is None:
        raise DataError(f"{path.name}: no value of the sensor column {column!r} names an accelerometer (with "
                        f"gravity); its values are {listed}: set acc_sensor to the value of the accelerometer's rows")
    gyro_v = pick("gyro", spec.gyro_sensor)
    if gyro_v is None and spec.gyro_columns:
        raise DataError(f"{path.name}: gyro_columns are given but no value of {column!r} names a gyro; its values are "
                        f"{listed}: set gyro_sensor to the value of the gyro's rows")
    n_of = dict(counts)
    other = [f"{v!r} ({n})" for v, n in counts if v not in (acc_v, gyro_v)]
    warnings.append(f"event-style log: accelerometer rows {column} = {acc_v!r} ({n_of[acc_v]})"
                    + (f", gyro rows {gyro_v!r} ({n_of[gyro_v]})" if gyro_v is not None else ", no gyro rows")
                    + (f"; ignored: {', '.join(other)}" if other else ""))

    def cond(v: str) -> str:
        return f"trim({_q(column)}::varchar) = {_lit(v)}"

    return cond(acc_v), cond(gyro_v) if gyro_v is not None else None


def _refuse_undeclared_sensor_column(con, src: str, described: list[tuple[str, str]], used: set[str],
                                     spec: RecordingSpec, path: Path, probe: TextProbe | None) -> None:
    """DataError when a text column the manifest does not use names each row's sensor (an
    event-style log read without ``sensor_column`` would take the gyro's rows for acceleration)."""
    for column, typ in described:
        if column in used or typ.upper().startswith(_NUMERIC):
            continue
        counts = _sensor_counts(con, src, column, spec, path, probe, limit=21)
        if 2 <= len(counts) <= 20 and names_sensors([v for v, _ in counts]):
            listed = ", ".join(f"{v!r} ({n} rows)" for v, n in counts[:8])
            raise DataError(f"{path.name}: column {column!r} says which sensor each row is from ({listed}): an "
                            f"event-style log, whose other rows are not acceleration; set sensor_column = {column} "
                            "(acc_columns then name the x, y, z columns; acc_sensor / gyro_sensor the values of "
                            "the accelerometer's and gyro's rows if they are not recognised)")


#: The warning of a file whose short rows the reader padded (removed again when only a cut-off last line was short).
PADDED_WARNING = "rows shorter than the header (an event-style or ragged log) were padded with empty cells"

#: Rows per batch streamed from DuckDB, and per block of the chunked checks and of the Parquet writer.
BLOCK_ROWS = 1 << 20


class _ReadFailed(Exception):
    """DuckDB could not read the file (its message); raised while the rows stream in."""


class TooLongError(DataError):
    """The recording has more samples than the memory budget allows (it is not read further)."""

    def __init__(self, n_samples: int, max_samples: int, path: Path):
        self.n_samples = n_samples
        super().__init__(f"{path.name}: more than {max_samples} samples (stopped reading at {n_samples})")


@dataclass
class Samples:
    """A recording's samples in memory: t_s (n,) float64 s; acc (n, 3) m/s² and gyro (n, 3) rad/s
    (None without a gyro) as ``SAMPLE_DTYPE`` (float32, see :data:`pipeline.warehouse.SAMPLE_DTYPE`)."""

    t_s: np.ndarray
    acc: np.ndarray
    gyro: np.ndarray | None


def _fetch_samples(con, query: str, has_gyro: bool, max_samples: int | None, path: Path) -> Samples:
    """Stream the rows of ``query`` (t_s, ax, ay, az[, gx, gy, gz]) into arrays, a batch at a time.

    Peak memory is the final arrays plus one batch (the batches of one channel are joined, then
    freed, before the next). More than ``max_samples`` rows stop the read (TooLongError).
    """
    names = ["t_s", "ax", "ay", "az"] + (["gx", "gy", "gz"] if has_gyro else [])
    parts: dict[str, list[np.ndarray]] = {c: [] for c in names}
    n = 0
    try:
        reader = con.sql(query).to_arrow_reader(BLOCK_ROWS)
        for batch in reader:
            n += batch.num_rows
            if max_samples is not None and n > max_samples:
                raise TooLongError(n, max_samples, path)
            for j, c in enumerate(names):
                parts[c].append(batch.column(j).to_numpy(zero_copy_only=False))
    except (duckdb.Error, OSError) as exc:  # pyarrow re-raises DuckDB's errors as OSError
        raise _ReadFailed(str(exc)) from None
    t = np.concatenate(parts.pop("t_s")).astype(float, copy=False) if n else np.zeros(0)

    def triple(cols: list[str]) -> np.ndarray:
        out = np.empty((n, 3), dtype=SAMPLE_DTYPE)
        for j, c in enumerate(cols):
            i = 0
            for part in parts.pop(c):
                out[i:i + part.size, j] = part
                i += part.size
        return out

    acc = triple(["ax", "ay", "az"])
    gyro = triple(["gx", "gy", "gz"]) if has_gyro else None
    return Samples(t, acc, gyro)


def _blocks(n: int, size: int = BLOCK_ROWS):
    """Slices of [0, n) of at most ``size`` rows."""
    for i in range(0, n, size):
        yield slice(i, min(n, i + size))


def row_norm(x: np.ndarray) -> np.ndarray:
    """|x| of every row of ``x`` (n, 3), in blocks (no (n, 3) temporaries), in x's dtype; unit of x."""
    out = np.empty(x.shape[0], dtype=x.dtype)
    for b in _blocks(x.shape[0]):
        out[b] = np.sqrt(np.einsum("ij,ij->i", x[b], x[b]))
    return out


def _merge_other_rows(smp: Samples, warnings: list[str], path: Path) -> np.ndarray:
    """Row mask of the accelerometer rows; gyro values of other rows interpolated onto them.

    An event-style log writes each sensor on its own rows: rows without any accelerometer value
    are dropped; when the gyro sits on rows of its own, it is linearly interpolated in time onto
    the accelerometer rows (one clock).
    """
    acc, gyro = smp.acc, smp.gyro
    acc_ok = ~(np.isnan(acc[:, 0]) & np.isnan(acc[:, 1]) & np.isnan(acc[:, 2]))
    n_total = acc_ok.size
    if n_total == 0:
        raise DataError(f"{path.name}: the file has a header but no data rows")
    if not acc_ok.any():
        raise DataError(f"{path.name}: the acc columns hold no numbers")
    if gyro is not None:
        g_ok = ~(np.isnan(gyro[:, 0]) | np.isnan(gyro[:, 1]) | np.isnan(gyro[:, 2]))
        on_acc = g_ok & acc_ok
        if on_acc.sum() < 0.5 * acc_ok.sum() and (g_ok & ~acc_ok).sum() >= 2:
            t = smp.t_s
            src = g_ok & np.isfinite(t)
            order = np.argsort(t[src], kind="stable")
            tg = t[src][order]
            for j in range(3):
                gyro[:, j] = np.where(acc_ok, np.interp(t, tg, gyro[src, j][order]), gyro[:, j])
            warnings.append(f"the gyro is logged on rows of its own ({int((g_ok & ~acc_ok).sum())} rows): "
                            "interpolated onto the accelerometer's time stamps")
    n_empty = int((~acc_ok).sum())
    if n_empty:
        warnings.append(f"dropped {n_empty} of {n_total} rows without accelerometer values "
                        "(an event-style log interleaves other sensors' rows)")
    return acc_ok


def _refuse_interleaved(acc: np.ndarray, path: Path) -> None:
    """DataError when the rows alternate between |a| near g and near 0: another sensor's rows
    (a gyro, a gravity-free acceleration) are interleaved with the accelerometer's.

    ``acc`` (n, 3) m/s², in file order (before duplicate stamps are dropped). A with-gravity accelerometer stays above 0.3 g but in free fall (a run's
    flight, a jump), which lasts a few samples: at 25 Hz a running trunk switches on at most about
    a fifth of consecutive rows. Rows that switch on more than 40 % of them (a second sensor at a
    third of the accelerometer's rate or more: strict alternation switches on every row) are not
    one sensor.
    """
    n = acc.shape[0]
    if n < 100:
        return
    low_rows, switches, carry = 0, 0, None
    for b in _blocks(n):
        low = row_norm(acc[b]) < 0.3 * G0
        low_rows += int(low.sum())
        switches += int(np.count_nonzero(low[1:] != low[:-1])) + (int(carry != low[0]) if carry is not None else 0)
        carry = bool(low[-1])
    if 0.2 * n <= low_rows <= 0.8 * n and switches > 0.4 * n:
        raise DataError(f"{path.name}: the acceleration switches between near 0 and near g on {switches} of {n} "
                        "consecutive rows: another sensor's rows are interleaved with the accelerometer's (an "
                        "event-style log); name the column that says which sensor each row is from in sensor_column")


def _coarse_clock_message(t: np.ndarray, n_differ: int, n: int, spec: RecordingSpec, path: Path) -> str:
    """Why many rows share a stamp (``t`` sorted, s): the stamps are rounded coarser than the rows come."""
    d = np.diff(t)
    per_stamp = n / max(1, n - int(np.count_nonzero(d == 0)))  # rows per distinct stamp
    tick = float(np.median(d[d > 0])) if (d > 0).any() else 0.0
    rate = f" ({per_stamp / tick:.0f} Hz would fit)" if tick > 0 else ""
    return (f"{path.name}: {n_differ} rows share their time stamp with the row before but not its values "
            f"({100 * n_differ / n:.1f}% of rows; {per_stamp:.1f} rows per distinct stamp, "
            f"{tick * 1e3:.3g} ms apart): the time column {spec.time_column!r} is rounded coarser than the samples "
            f"come. If the rows are evenly spaced, leave time_column empty and set sample_rate_hz{rate}; otherwise "
            "export the stamps with more digits")


def _drop_cut_last_row(smp: Samples, path: Path, warnings: list[str]) -> Samples:
    """Without the file's last data row when it is incomplete (a log cut off while it was being
    written: fields missing, or the line ends without a newline and is shorter than each of the
    20 lines before it, so its last number may be cut). Only the last row: a bad row elsewhere still fails."""
    n = smp.t_s.size
    if n < 3:
        return smp
    last = [smp.t_s[-1:], smp.acc[-1]] + ([smp.gyro[-1]] if smp.gyro is not None else [])
    missing = not all(np.isfinite(x).all() for x in last)
    if missing and all(np.isfinite(x[-2]).all() for x in (smp.acc, *([smp.gyro] if smp.gyro is not None else []))):
        why = "incomplete (fields missing)"
    elif not missing and _last_line_cut(path):
        why = "cut off (no line end, shorter than the lines before)"
    else:
        return smp
    if missing:  # the reader padded the short last line: not an event-style log's rows
        others = np.isnan(smp.acc[:-1]).any() or (smp.gyro is not None and np.isnan(smp.gyro[:-1]).any())
        if PADDED_WARNING in warnings and not others:
            warnings.remove(PADDED_WARNING)
    warnings.append(f"dropped the last data row ({n}): {why}, as when a log is cut off while it is written")
    return Samples(smp.t_s[:-1], smp.acc[:-1], smp.gyro[:-1] if smp.gyro is not None else None)


def _last_line_cut(path: Path) -> bool:
    """A text file that ends without a newline, its last line shorter than each of the 20 before it."""
    if path.name.lower().endswith((".parquet", ".gz")):
        return False
    try:
        with open_regular(path) as fh:
            size = fh.seek(0, os.SEEK_END)
            fh.seek(max(0, size - 4096))
            tail = fh.read()
    except OSError:
        return False
    if not tail or tail.endswith(b"\n") or b"\x00" in tail:  # (UTF-16: not judged)
        return False
    lines = [ln.rstrip(b"\r") for ln in tail.split(b"\n")[1:]]  # (the first may be a part line)
    before = [len(ln) for ln in lines[-21:-1] if ln]
    return len(before) >= 5 and len(lines[-1]) < min(before)


#: Most samples a counter wrap may lose and still be unwrapped (more: a clock that stepped back).
WRAP_MAX_DROPPED = 100


def _unwrap_counter(t: np.ndarray, unit_s: float, warnings: list[str]) -> np.ndarray:
    """Undo the wrap-around of a fixed-width counter: a jump of about −2^k raw units (k ≥ 8).

    ``t`` in s, ``unit_s`` the seconds per raw unit (1/rate for a counter). A jump counts as a
    wrap when 2^k + raw jump lies in (0, :data:`WRAP_MAX_DROPPED` median steps] (a few dropped
    packets at the wrap allowed) and every raw value up to it lies in [0, 2^k) (what a k-bit
    counter can hold). Otherwise it is a clock that stepped back or restarted (a logger restarted
    after a first log shorter than 2^16 ms is not a 16-bit wrap 4 s later).
    """
    if t.size < 3:
        return t
    raw = t / unit_s if unit_s != 1.0 else t
    d = np.diff(raw)
    back = np.flatnonzero(d < 0)
    if not back.size:  # nothing goes back: no wrap (and no temporaries for the median)
        return t
    pos = d[d > 0]
    if not pos.size:
        return t
    med = float(np.median(pos))
    del pos
    add = np.zeros_like(raw)
    wraps = []
    high, low, done = -np.inf, np.inf, 0  # the range of the raw values up to the jump, without temporaries
    for i in back:
        high, low, done = max(high, float(raw[done:i + 1].max())), min(low, float(raw[done:i + 1].min())), int(i) + 1
        k = int(np.ceil(np.log2(-d[i])))
        for kk in (k, k + 1):
            rest = 2.0 ** kk + d[i]
            fits = low >= 0 and high < 2.0 ** kk and raw[i + 1] >= 0
            if kk >= 8 and 0 < rest <= WRAP_MAX_DROPPED * med and fits:
                add[i + 1] += 2.0 ** kk
                wraps.append((i, kk))
                break
    if not wraps:
        return t
    bits = sorted({kk for _, kk in wraps})
    warnings.append(f"unwrapped {len(wraps)} wrap-around(s) of a {'/'.join(map(str, bits))}-bit time counter "
                    f"(first at data row {wraps[0][0] + 2})")
    return (raw + np.cumsum(add)) * unit_s


def _window_dc(t: np.ndarray, acc: np.ndarray, window_s: float = 1.0) -> np.ndarray:
    """|mean acceleration vector| of each ``window_s``-s window holding samples, m/s² (acc (n, 3) in m/s², t in s
    sorted).

    Summed in float64 over the windows that hold samples only (memory follows the samples, not the
    duration: a few samples years apart do not allocate a window per second)."""
    idx = np.floor((t - t[0]) / window_s).astype(np.int64)
    starts = np.r_[0, np.flatnonzero(np.diff(idx)) + 1]
    del idx
    cnt = np.diff(np.r_[starts, t.size]).astype(float)
    sums = np.column_stack([np.add.reduceat(acc[:, j], starts, dtype=np.float64) for j in range(3)])
    return np.linalg.norm(sums / cnt[:, None], axis=1)


def _flat_intervals(t: np.ndarray, acc: np.ndarray, min_s: float) -> list[tuple[float, float, str]]:
    """Stretches longer than ``min_s`` s where one accelerometer axis is exactly constant (acc (n, 3)).

    The values compared are the stored float32 ones: two readings that differ by less than
    float32's resolution (6e-8 relative, 1e-6 m/s² at 9.8 m/s²; about the 6th decimal of a CSV)
    count as equal; a flat line needs ``min_s`` seconds of them."""
    out = []
    for j, name in enumerate("xyz"):
        same = np.r_[False, np.diff(acc[:, j]) == 0]
        # runs of consecutive equal samples
        edges = np.flatnonzero(np.diff(np.r_[0, same.astype(np.int8), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=False):
            start, end = float(t[a - 1]), float(t[b - 1])
            if end - start >= min_s:
                out.append((start, end, name))
    return out


def _includes_gravity(raw_dc: float) -> str | None:
    """The unit in which a raw DC norm is about 1 g (0.6–1.6 g), if any."""
    for unit, factor in (("m/s^2", 1.0), ("g", G0), ("mg", G0 * 1e-3)):
        if 0.6 * G0 <= raw_dc * factor <= 1.6 * G0:
            return unit
    return None


def _gravity_columns(con, src: str, columns: list[str], acc_cols: list[str]) -> list[str] | None:
    """Another acceleration triple of the file whose mean vector is about 1 g in some unit."""
    for tr in find_triples(columns):
        if tr.kind != "acc" or set(tr.columns) == set(acc_cols):
            continue
        q = ", ".join(f"avg(try_cast({_q(c)} as double))" for c in tr.columns)
        try:
            means = con.execute(f"select {q} from (select * from {src} limit 20000)").fetchone()
        except duckdb.Error:
            continue
        if means and all(m is not None for m in means) and _includes_gravity(math.sqrt(sum(m * m for m in means))):
            return list(tr.columns)
    return None


def _check_and_finish(smp: Samples, out_path: Path, spec: RecordingSpec, path: Path,
                      params: IngestParams, warnings: list[str], columns: list[str],
                      acc_cols: list[str], processing_rate_hz: float | None, con,
                      src: str) -> tuple[IngestResult, Samples]:
    """The checks of DESIGN §6 on the streamed samples, the repairs, and the warehouse file.

    Large temporaries are taken a block at a time (:data:`BLOCK_ROWS` rows), so the peak stays
    near the samples themselves: t_s float64, acc/gyro float32.
    """
    has_gyro = smp.gyro is not None
    smp = _drop_cut_last_row(smp, path, warnings)
    keep = _merge_other_rows(smp, warnings, path)
    chans = [("time", smp.t_s)] + [("a" + "xyz"[j], smp.acc[:, j]) for j in range(3)]
    if smp.gyro is not None:
        chans += [("g" + "xyz"[j], smp.gyro[:, j]) for j in range(3)]
    # A few rows with an empty, NaN or infinite value (a logger writing a late sensor's cell empty)
    # are dropped samples; more fail the recording, every column named in one message.
    bad_rows = np.zeros(keep.size, bool)
    found = []
    for what, x in chans:
        bad = keep & ~np.isfinite(x)
        if bad.any():
            found.append(f"{what} {int(bad.sum())} (first at data row {int(np.argmax(bad)) + 1})")
            bad_rows |= bad
        del bad
    if found:
        n_bad = int(bad_rows.sum())
        if n_bad > MAX_BAD_ROW_FRACTION * int(keep.sum()):
            raise DataError(f"{path.name}: {n_bad} rows with missing, NaN or infinite values ({'; '.join(found)}), "
                            f"more than {100 * MAX_BAD_ROW_FRACTION:g} % of the rows; fix or remove those rows")
        keep &= ~bad_rows
        warnings.append(f"dropped {n_bad} row(s) with missing, NaN or infinite values ({'; '.join(found)}): "
                        "they count as dropped samples")
    del bad_rows
    every = bool(keep.all())
    rows = None if every else np.flatnonzero(keep)  # file data row index (0-based) of every kept sample
    n = int(keep.sum())
    if n < params.min_samples:
        raise DataError(f"{path.name}: only {n} samples; at least {params.min_samples} are needed")
    for j in range(3):
        x = smp.acc[:, j] if every else smp.acc[keep, j]
        raw = float(x[0]) / spec.acc_factor
        if float(x.min()) == float(x.max()) and abs(raw) <= 10 and abs(raw - round(raw)) < 1e-6:
            raise DataError(f"{path.name}: acc {'xyz'[j]} (column {spec.acc_columns[j]!r}) is {round(raw)} in every row: is it an "
                            "acceleration column? (an accuracy flag or a sensor id is constant like this); "
                            "check acc_columns")
    if not every:
        smp = Samples(smp.t_s[keep], smp.acc[keep], smp.gyro[keep] if smp.gyro is not None else None)
    del keep
    _refuse_interleaved(smp.acc, path)

    t, order, _ = _time_order(smp.t_s, rows, spec, path, params, warnings)
    del rows
    if order is not None:
        smp = Samples(t, smp.acc[order], smp.gyro[order] if smp.gyro is not None else None)
    else:
        smp.t_s = t
    # duplicate stamps (after sorting they are adjacent): keep the first. A row that repeats the
    # row before, values and all (a logger writing one event twice), is dropped however many there
    # are; rows that share a stamp with different values are a clock coarser than the samples.
    dup = np.r_[False, np.diff(t) == 0]
    n_dup = int(dup.sum())
    if n_dup:
        i = np.flatnonzero(dup)
        same = (smp.acc[i] == smp.acc[i - 1]).all(axis=1)
        if smp.gyro is not None:
            same &= (smp.gyro[i] == smp.gyro[i - 1]).all(axis=1)
        n_same = int(same.sum())
        n_differ = n_dup - n_same
        del i, same
        if n_differ > params.max_duplicate_fraction * n:
            raise DataError(_coarse_clock_message(t, n_differ, n, spec, path))
        said = [f"{n_same} repeated rows (the same stamp and values)"] if n_same else []
        said += [f"{n_differ} rows with the stamp of the row before but other values (kept the first)"] \
            if n_differ else []
        warnings.append(f"dropped {' and '.join(said)}")
        smp = Samples(t[~dup], smp.acc[~dup], smp.gyro[~dup] if smp.gyro is not None else None)
        t = smp.t_s
    del dup
    acc, gyro = smp.acc, smp.gyro
    dt = np.diff(t)
    duration = float(t[-1] - t[0])
    if duration <= 0 or not dt.size:
        raise DataError(f"{path.name}: all time stamps are equal; check time_column and time_unit")
    med_dt = float(np.median(dt))
    fs = 1.0 / med_dt
    nominal = spec.sample_rate_hz
    if spec.time_column:
        problem = None if spec.time_unit == "iso" else \
            time_unit_problem(med_dt, duration, int(t.size), spec.time_unit or "s", nominal)  # (date-times are s)
        if problem:
            raise DataError(f"{path.name}: {problem}")
    if duration < params.min_duration_s:
        raise DataError(f"{path.name}: only {duration:.2f} s long; at least {params.min_duration_s:g} s are needed")
    if nominal and spec.time_column and spec.time_unit != "samples" and abs(fs - nominal) > 0.1 * nominal:
        warnings.append(f"time stamps give {fs:.1f} Hz but sample_rate_hz says {nominal:g} Hz; using the stamps")
    if fs < MIN_STEP_RATE_HZ and spec.purpose != "static":
        warnings.append(f"the input rate {fs:.1f} Hz is below {MIN_STEP_RATE_HZ:g} Hz, too slow to resolve steps "
                        "(walking at 2 steps/s shows 2–3 samples a step): its step counts, step lengths and "
                        "turns are not usable (6 IPOL walks at 5 Hz counted 12–32 of 32–39 steps and turned "
                        "−97° to +16° off); record at 20 Hz or more")
    elif processing_rate_hz and fs < processing_rate_hz * 0.98:
        warnings.append(f"the input rate {fs:.1f} Hz is below the processing rate {processing_rate_hz:g} Hz: "
                        "the samples are interpolated up, which adds no information (step timing and the "
                        "step patterns are only as fine as the input)")

    gap = dt > 1.5 * med_dt
    n_gaps, gap_s = int(gap.sum()), float(np.sum(dt[gap] - med_dt))
    # stamps as regular as a counter's (9 in 10 intervals within 5 % of the median: a logger's float
    # seconds, not a phone's jittered clock): a long interval is a dropped sample, as with a counter
    # (newuser5 N16: the same IPOL samples warned with PacketCounter stamps and not with t_s seconds)
    regular = bool(n_gaps) and bool((~gap).any()) and float(np.percentile(np.abs(dt[~gap] - med_dt), 90)) <= 0.05 * med_dt
    del dt, gap
    # The time the rows do not fill at the median interval: jittered stamps (long intervals that
    # short ones make up for: a phone's ±3 ms on 10 ms read as 313 gaps, 7.8 % "missing") lose
    # nothing; dropped samples (or a clock jump) lose their span. Never more than the long
    # intervals' excess (two interleaved intervals can put the median below the mean).
    lost_s = min(gap_s, max(0.0, duration - (t.size - 1) * med_dt))
    missing = lost_s / duration if duration > 0 else 0.0
    # (a late stamp that the next, early one makes up for is no gap: regular stamps warn when the
    # rows lose at least half of the long intervals' excess)
    if n_gaps and (spec.time_unit == "samples" or (regular and lost_s >= 0.5 * gap_s) or missing > 0.005):
        warnings.append(f"{plural(n_gaps, 'gap')} in the time stamps (intervals > 1.5 × the median "
                        f"{1e3 * med_dt:.3g} ms: dropped samples, or the clock jumped) leaving {lost_s:.2f} s "
                        f"without samples ({100 * missing:.1f}% of the recording)")

    med_norm = float(np.median(row_norm(acc)))
    dc = _window_dc(t, acc)
    dc_med = float(np.median(dc))
    raw_dc = dc_med / spec.acc_factor
    lo, hi = params.acc_norm_range_ms2
    gravity_free = False
    if _includes_gravity(raw_dc) is None and dc_med < 0.3 * G0 and float(np.percentile(dc, 90)) < 0.5 * G0:
        # Never near g at rest or on average: acceleration with gravity removed ("linear acceleration").
        other = _gravity_columns(con, src, columns, acc_cols)
        if other:
            raise DataError(f"{path.name}: the acc columns {', '.join(acc_cols)} hold acceleration without gravity "
                            f"(mean vector {dc_med:.3g} m/s², never near g); the file also has "
                            f"{', '.join(other)}, which include gravity: set acc_columns = {','.join(other)}")
        gravity_free = True
        warnings.append(f"the acc columns {', '.join(acc_cols)} hold acceleration without gravity (mean vector "
                        f"{dc_med:.3g} m/s², never near g): accepted as gravity-free (recordings.gravity_free); "
                        "the unit cannot be checked against g")
    elif not lo <= med_norm <= hi:
        guess = _includes_gravity(raw_dc)
        if guess and guess != spec.acc_unit:
            hint = f"; the values look like {guess} (mean vector {raw_dc:.4g} in the file's unit): set acc_unit = {guess}"
        else:
            hint = ("; no unit of m/s^2, g, mg puts it near 1 g: check acc_columns (they may not be the "
                    "accelerometer) or convert the values")
        raise DataError(f"{path.name}: median acceleration norm is {med_norm:.4g} m/s² with acc_unit "
                        f"{spec.acc_unit!r}, expected about 9.8 (gravity){hint}")
    if has_gyro:
        assert gyro is not None
        p99 = float(np.percentile(row_norm(gyro), 99))
        if p99 > params.max_gyro_rad_s:
            raw = p99 / spec.gyro_factor
            if spec.gyro_unit != "deg/s" and raw * math.pi / 180 <= params.max_gyro_rad_s:
                hint = "the values look like deg/s: set gyro_unit = deg/s"
            else:
                hint = (f"no unit fits (as deg/s it would still be {raw * math.pi / 180:.3g} rad/s): the columns may "
                        "not be a gyro, or the values are scaled (e.g. ×1e6 or raw counts); check gyro_columns or "
                        "convert the values to rad/s or deg/s")
            raise DataError(f"{path.name}: gyro magnitude reaches {p99:.3g} rad/s (99th percentile) with gyro_unit "
                            f"{spec.gyro_unit!r}, more than a body can turn; {hint}")

    if has_gyro and not gravity_free:
        assert gyro is not None
        fit = rate_ratio(t, acc, gyro)
        if fit is not None:
            unit_note = unit_warning(fit[0], fit[1], spec.gyro_unit)
            if unit_note and unit_refused(fit[0], fit[1], spec.gyro_unit):
                raise DataError(f"{path.name}: {unit_note}")
            if unit_note:
                warnings.append(unit_note)

    flats = _flat_intervals(t, acc, params.flatline_s)
    flat_iv: list[tuple[float, float]] = []
    if flats:
        longest = max(flats, key=lambda f: f[1] - f[0])
        total = sum(b - a for a, b, _ in flats)
        warnings.append(f"flat line: the acc {longest[2]} axis is exactly constant for {longest[1] - longest[0]:.1f} s "
                        f"from {longest[0]:.1f} s ({len(flats)} stretch(es) over {params.flatline_s:g} s, {total:.1f} s "
                        "in all; a stuck or disconnected sensor): those windows get no label, so they do not "
                        "train or score the classifier")
        flat_iv = [(a, b) for a, b, _ in flats]

    write_samples(out_path, smp)
    return IngestResult(
        n_samples=int(t.size), duration_s=duration, t_first_s=float(t[0]), fs_hz=fs,
        fs_nominal_hz=float(nominal) if nominal else None, has_gyro=has_gyro,
        median_norm_ms2=med_norm, n_gaps=n_gaps, missing_fraction=missing, warnings=warnings,
        gravity_free=gravity_free, flat_intervals_s=flat_iv,
    ), smp


#: Sampling rates (Hz) a recording of body motion plausibly has: outside them the time unit is
#: taken to be wrong (a 0.0 Hz phone log, a 100 kHz "walk") and another unit is suggested.
PLAUSIBLE_RATE_HZ = (1.0, 2000.0)
#: Beyond these (Hz) the declared unit fails even when no other unit fits better.
ABSURD_RATE_HZ = (0.2, 20000.0)


def _span_text(seconds: float) -> str:
    """A duration (s) as a person reads it: 151.5 s, 2.3 h, 4.8 years."""
    if seconds < 2 * 3600:
        return f"{seconds:.3g} s" if seconds < 100 else f"{seconds:.1f} s"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.1f} h"
    if seconds < 2 * 365.25 * 86400:
        return f"{seconds / 86400:.1f} days"
    return f"{seconds / (365.25 * 86400):.1f} years"


def time_unit_problem(median_dt_s: float, duration_s: float, n_samples: int, time_unit: str,
                      sample_rate_hz: float | None) -> str | None:
    """Why the declared time unit cannot be right, with the unit that fits, or None.

    ``median_dt_s`` (s) and ``duration_s`` (s) are the stamps converted with the declared
    ``time_unit``; ``sample_rate_hz`` (Hz) is the manifest's nominal rate, if any. The declared unit
    is wrong when the rate it gives is outside :data:`PLAUSIBLE_RATE_HZ` and another unit of
    TIME_UNITS gives a plausible one, or outside :data:`ABSURD_RATE_HZ` anyway, or when
    sample_rate_hz contradicts the stamps by a power of ten (the ratio of two units). The unit
    suggested is the one that agrees with sample_rate_hz (±10 %), else the plausible rate
    nearest to 100 Hz (in log).
    """
    if median_dt_s <= 0 or not math.isfinite(median_dt_s):
        return None
    fs = 1.0 / median_dt_s
    if time_unit == "samples":
        assert sample_rate_hz is not None
        declared_s = 1.0 / float(sample_rate_hz)
    else:
        declared_s = float(TIME_UNITS[time_unit] or 1.0)
    raw_dt = median_dt_s / declared_s  # median step in the file's own unit
    cands: list[tuple[str, float]] = []  # (unit, seconds per raw unit)
    cands += [(u, float(f)) for u, f in TIME_UNITS.items() if f is not None and u != time_unit]
    if sample_rate_hz and time_unit != "samples":
        cands.append(("samples", 1.0 / float(sample_rate_hz)))
    lo, hi = PLAUSIBLE_RATE_HZ
    fits = [(u, f, 1.0 / (raw_dt * f)) for u, f in cands if lo <= 1.0 / (raw_dt * f) <= hi]
    contradicts = False
    if sample_rate_hz and time_unit != "samples":
        k = math.log10(float(sample_rate_hz) / fs)
        contradicts = abs(k) > 0.5 and abs(k - round(k)) < math.log10(1.1)
        agree = [c for c in fits if abs(c[2] - sample_rate_hz) <= 0.1 * sample_rate_hz]
        if contradicts and not agree:
            return (f"time stamps in {time_unit} give {fs:.3g} Hz, but sample_rate_hz says {sample_rate_hz:g} Hz "
                    f"(a factor {sample_rate_hz / fs:.3g}) and no time unit makes them agree: correct "
                    "sample_rate_hz or time_unit")
        fits = agree or [c for c in fits if c[0] != "samples"]
    plausible = lo <= fs <= hi
    absurd = not ABSURD_RATE_HZ[0] <= fs <= ABSURD_RATE_HZ[1]
    if plausible and not contradicts:
        return None
    if not fits and not absurd and not contradicts:
        return None
    said = (f"time stamps in {time_unit} give {fs:.3g} Hz and {_span_text(duration_s)} for {n_samples} samples"
            if time_unit != "samples" else
            f"a sample counter at sample_rate_hz {sample_rate_hz:g} gives {fs:.3g} Hz and {_span_text(duration_s)} "
            f"for {n_samples} samples")
    if contradicts:
        said += f", but sample_rate_hz says {sample_rate_hz:g} Hz"
    if not fits:
        return (f"{said}; no time unit ({', '.join(TIME_UNITS)}) gives a plausible rate "
                f"({lo:g}–{hi:g} Hz): check time_column (is it a clock?) and time_unit")
    unit, f, rate = min(fits, key=lambda c: abs(math.log10(c[2]) - 2.0))
    dur = duration_s / declared_s * f
    how = f" (at sample_rate_hz {sample_rate_hz:g})" if unit == "samples" else ""
    return (f"{said}; with time_unit = {unit}{how} they give {rate:.4g} Hz and {_span_text(dur)}: "
            f"set time_unit = {unit}")


def _time_order(t: np.ndarray, rows: np.ndarray | None, spec: RecordingSpec, path: Path, params: IngestParams,
                warnings: list[str]) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """The time stamps in order: unwrap a counter, sort a few swapped stamps, refuse a clock that steps back.

    ``rows``: the file's data row (0-based) of every stamp, None when they are all the rows.
    Returns the (possibly unwrapped and sorted) stamps, s, the sorting order (None = file order)
    and whether a counter was unwrapped.
    """
    unwrapped = False
    if spec.time_column:
        if spec.time_unit == "samples":
            assert spec.sample_rate_hz is not None  # the manifest requires it for a counter
            unit_s = 1.0 / float(spec.sample_rate_hz)
        else:
            assert spec.time_unit is not None
            unit_s = float(TIME_UNITS[spec.time_unit] or 1.0)
        t2 = _unwrap_counter(t, unit_s, warnings)
        unwrapped, t = t2 is not t, t2
    if not (np.diff(t) < 0).any():  # in order: no temporaries for the running maximum
        return t, None, unwrapped
    # a sample is "behind" when it is earlier than a sample before it
    behind = t[1:] < np.maximum.accumulate(t)[:-1]
    if not behind.any():
        return t, None, unwrapped
    n = t.size
    n_back = int(np.count_nonzero(np.diff(t) < 0))
    if n_back > params.max_out_of_order_fraction * n:
        raise DataError(f"{path.name}: {n_back} time stamps go backwards ({100 * n_back / n:.1f}% of rows); "
                        f"the time column {spec.time_column!r} is not a clock, or the file is several logs "
                        "concatenated; split it or choose another time column")
    # runs of consecutive samples behind: a few (swapped or stray stamps) are sorted; a long run
    # means the clock stepped back and went on from there, overlapping its own past
    edges = np.flatnonzero(np.diff(np.r_[0, behind.astype(np.int8), 0]))
    starts, ends = edges[::2], edges[1::2]
    longest = int(np.argmax(ends - starts))
    run = int(ends[longest] - starts[longest])
    if run > params.max_swap_intervals:
        i = int(starts[longest])  # t[i + 1] is the first sample behind
        before = float(np.max(t[: i + 1]))
        pos = np.diff(t)[np.diff(t) > 0]
        med = float(np.median(pos)) if pos.size else 0.0
        step = before + med - float(t[i + 1])  # where the clock should have been, minus where it is
        tol = params.max_swap_intervals * med
        row = (int(rows[i + 1]) if rows is not None else i + 1) + 1
        reset = " (reset to its start)" if abs(t[i + 1] - t[0]) <= tol else ""
        raise DataError(f"{path.name}: clock stepped back {step:.3f} s at data row {row}{reset}, from {before:.3f} s "
                        f"to {t[i + 1]:.3f} s, and {run} samples overlap the past: the file holds several logs or the "
                        "clock was reset; split it into one file per log (sorting would interleave them)")
    order = np.argsort(t, kind="stable")
    warnings.append(f"sorted {int(behind.sum())} out-of-order time stamps (runs of at most {run} sample(s))")
    return t[order], order, unwrapped


def write_samples(out_path: Path, smp: Samples) -> None:
    """The warehouse Parquet file (columns of SAMPLE_COLUMNS, SI; t_s double, the others float32),
    written a row group of :data:`BLOCK_ROWS` rows at a time, then moved into place."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([("t_s", pa.float64())] + [(c, pa.float32()) for c in SAMPLE_COLUMNS[1:]])
    tmp = out_path.with_name(out_path.name + ".w")
    n = smp.t_s.size
    with pq.ParquetWriter(tmp, schema, compression="snappy") as writer:
        for b in _blocks(n):
            m = b.stop - b.start
            nan = np.full(m, np.nan, dtype=SAMPLE_DTYPE)
            cols = [smp.t_s[b]] + [np.ascontiguousarray(smp.acc[b, j]) for j in range(3)]
            cols += [np.ascontiguousarray(smp.gyro[b, j]) if smp.gyro is not None else nan for j in range(3)]
            writer.write_batch(pa.record_batch(cols, schema=schema), row_group_size=BLOCK_ROWS)
    os.replace(tmp, out_path)


def read_arrays(out_path: Path):
    """Load a warehouse Parquet file as numpy arrays: t_s (n,) float64 s, acc (n, 3) m/s² and gyro
    (n, 3) rad/s (or None) as float32 (``SAMPLE_DTYPE``)."""
    import numpy as np
    import pyarrow.parquet as pq

    # One column at a time into the final arrays: the peak is the arrays plus one column, not
    # the whole Arrow table plus its copy.
    f = pq.ParquetFile(out_path)
    n = f.metadata.num_rows

    def column(name: str) -> np.ndarray:
        return f.read(columns=[name]).column(0).to_numpy()

    t = column("t_s").astype(float, copy=False)
    acc = np.empty((n, 3), dtype=SAMPLE_DTYPE)
    for j, c in enumerate(("ax", "ay", "az")):
        acc[:, j] = column(c)
    first = column("gx")
    if n == 0 or np.isnan(first[: min(n, 1000)]).all():
        return t, acc, None
    gyro = np.empty((n, 3), dtype=SAMPLE_DTYPE)
    gyro[:, 0] = first
    del first
    for j, c in enumerate(("gy", "gz"), start=1):
        gyro[:, j] = column(c)
    return t, acc, gyro
