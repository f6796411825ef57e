"""`pdr-batch check`: validate a data folder without changing anything in it or in any OUT."""
from __future__ import annotations

import tempfile
from pathlib import Path

from pipeline.config import load_config
from pipeline.errors import DataError, PdrError
from pipeline.ingest import IngestResult, connect, ingest_recording
from pipeline.manifest import RecordingSpec, pdr_mode_problems, read_manifest, span_problems
from pipeline.paths import default_config_path
from pipeline.text import plural

#: problems of these manifest files leave the recording's own row, and so its file, readable
SIDE_FILES = tuple(f"{stem}.{ext}" for stem in ("segments", "events") for ext in ("csv", "xlsx"))


def check_span(spec: RecordingSpec, info: IngestResult) -> None:
    """Segments and events against the recording's clock: DataError for what fails the recording,
    warnings appended to ``info.warnings`` (the same in `check` and `run`)."""
    errors, warnings = span_problems(spec, info.t_first_s, info.t_first_s + info.duration_s)
    if errors:
        raise DataError("; ".join(errors))
    info.warnings.extend(warnings)


def check_data_folder(data_dir: Path) -> tuple[list[str], int]:
    """Every problem of the manifest, the configuration and the files, as printable lines.

    Each file is read through the real ingest into a temporary folder that is removed afterwards.

    Returns
    -------
    lines : the report, one problem or recording a line
    n_errors : how many recordings would fail (plus manifest-level errors)
    """
    data_dir = Path(data_dir)
    config = load_config(default_config_path(data_dir))
    manifest = read_manifest(data_dir)
    lines: list[str] = [f"configuration: {config.source} (hash {config.hash})"]
    n_errors = 0
    general = [p for p in manifest.problems if p.recording_id is None] + pdr_mode_problems(
        manifest, config.classify.pdr_modes)
    for p in general:
        lines.append(f"{p.severity}: {p}")
        n_errors += p.severity == "error"
    con = connect(threads=2)

    def read(spec: RecordingSpec, tmp: str) -> IngestResult:
        """The real ingest of one file into a scratch Parquet file that is removed at once."""
        try:
            return ingest_recording(spec, data_dir, Path(tmp) / "x.parquet", config.ingest, con=con,
                                    processing_rate_hz=config.preprocess.target_rate_hz)
        finally:
            (Path(tmp) / "x.parquet").unlink(missing_ok=True)

    try:
        with tempfile.TemporaryDirectory(prefix="pdr-batch-check-") as tmp:
            for spec in manifest.recordings:
                if not spec.ok:
                    n_errors += 1
                    problems = list(spec.errors)
                    if all(e.startswith(SIDE_FILES) for e in problems):
                        # only its segments/events rows are wrong: the file itself can still be read, so
                        # its own problems show in this round too, not in the next one
                        try:
                            read(spec, tmp)
                        except PdrError as exc:
                            problems.append(f"the file: {exc}")
                    lines.append(f"FAILED {spec.recording_id}: " + "; ".join(problems))
                    continue
                try:
                    info = read(spec, tmp)
                    check_span(spec, info)
                except PdrError as exc:
                    n_errors += 1
                    lines.append(f"FAILED {spec.recording_id}: {exc}")
                    continue
                warn = list(spec.warnings) + info.warnings
                lines.append(f"ok     {spec.recording_id}: {info.n_samples} samples, {info.fs_hz:.1f} Hz, "
                             f"{info.duration_s:.1f} s, gyro {'yes' if info.has_gyro else 'no'}"
                             + (f"; warnings: {'; '.join(warn)}" if warn else ""))
    finally:
        con.close()
    n_ok = sum(1 for line in lines if line.startswith("ok "))
    lines.append(f"{plural(len(manifest.recordings), 'recording')}: {n_ok} ok, {n_errors} with errors")
    return lines, n_errors
