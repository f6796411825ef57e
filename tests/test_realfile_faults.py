"""Faults of a new user's real files. Wrong time_unit (findings F7): stamps that give an absurd rate or duration fail in `check` and
`run` with the unit that fits; a sample_rate_hz that contradicts the stamps by a power of ten fails
instead of "using the stamps"; the memory estimate counts the resampled length. A constant acc
axis (F9) and duplicate recording ids (F20)."""
from __future__ import annotations

import numpy as np
import pytest
from helpers import recording_row, walk_signal, write_csv, write_manifest

from pipeline.checks import check_data_folder
from pipeline.ingest import time_unit_problem
from pipeline.run import run_pipeline

HEAD = ["t", "ax", "ay", "az", "gx", "gy", "gz"]


def _walk(path, stamps, fs=100.0):
    _, acc, gyro = walk_signal(len(stamps) / fs + 1, fs, 0)
    n = len(stamps)
    write_csv(path, HEAD, np.column_stack([stamps, acc[:n], gyro[:n]]).tolist())


def _row(rid, path, **kw):
    return recording_row(rid, path, time_column="t", acc_columns="ax,ay,az", gyro_columns="gx,gy,gz", **kw)


def _check_line(data, rid):
    lines, _ = check_data_folder(data)
    return next(ln for ln in lines if f" {rid}:" in ln)


def test_phone_ns_stamps_declared_ms_fail_in_check_and_run_naming_ns(tmp_path):
    data = tmp_path / "d"
    t_ns = 5_840_818_572_890 + np.arange(3000) * 2_469_136  # Android ns since boot at 405 Hz
    _walk(data / "phone.csv", t_ns, fs=405.0)
    write_manifest(data, [_row("phone", "phone.csv", time_unit="ms")])
    line = _check_line(data, "phone")
    assert line.startswith("FAILED")
    assert "time stamps in ms give 0.000405 Hz and 85.7 days for 3000 samples" in line
    assert "with time_unit = ns they give 405 Hz and 7.4 s: set time_unit = ns" in line
    summary = run_pipeline(data, tmp_path / "out", jobs=1, progress=False)
    [(rid, error)] = summary.failures
    assert rid == "phone" and "set time_unit = ns" in error


def test_seconds_declared_ms_suggests_s_not_only_too_short(tmp_path):
    data = tmp_path / "d"
    _walk(data / "w.csv", np.arange(1245) / 100.0)
    write_manifest(data, [_row("w", "w.csv", time_unit="ms")])
    line = _check_line(data, "w")
    assert "give 1e+05 Hz and 0.0124 s" in line and "with time_unit = s they give 100 Hz" in line
    assert "set time_unit = s" in line and "at least 2 s" not in line


def test_sample_counter_declared_s_with_rate_100_fails_and_suggests_samples(tmp_path):
    data = tmp_path / "d"
    _walk(data / "c.csv", np.arange(1245))
    write_manifest(data, [_row("c", "c.csv", time_unit="s", sample_rate_hz=100)])
    line = _check_line(data, "c")
    assert line.startswith("FAILED") and "using the stamps" not in line
    assert "time stamps in s give 1 Hz and 1244.0 s for 1245 samples, but sample_rate_hz says 100 Hz" in line
    assert "with time_unit = samples (at sample_rate_hz 100) they give 100 Hz and 12.4 s: set time_unit = samples" in line


@pytest.mark.parametrize("dt, unit, nominal, expect", [
    (0.01, "s", None, None),  # a 100 Hz recording in s
    (0.01, "s", 120.0, None),  # disagrees, but not by a unit ratio: a warning elsewhere, no failure
    (0.002, "s", 500.0, None),
    (1 / 1500, "s", None, None),  # a fast evaluation board
    (0.01, "s", 10.0, "correct sample_rate_hz or time_unit"),  # ×10 and no unit gives 10 Hz
    (2.0, "s", None, "set time_unit = ms"),  # 0.5 Hz in s; as ms 500 Hz
    (1e-7, "s", None, "no time unit"),  # 10 MHz: no unit fits, check time_column
])
def test_time_unit_problem_rules(dt, unit, nominal, expect):
    msg = time_unit_problem(dt, dt * 1000, 1001, unit, nominal)
    if expect is None:
        assert msg is None
    else:
        assert msg is not None and expect in msg


def test_memory_estimate_counts_the_resampled_length(tmp_path):
    """A few samples spread over days fail alone on memory (duration × processing rate), clearly."""
    data = tmp_path / "d"
    t = np.r_[np.arange(2000) / 100.0, 5 * 86400.0 + np.arange(2000) / 100.0]  # two bursts 5 days apart
    _walk(data / "gap.csv", t)
    _walk(data / "ok.csv", np.arange(2000) / 100.0)
    write_manifest(data, [_row("gap", "gap.csv", time_unit="s"), _row("ok", "ok.csv", time_unit="s")])
    (data / "pdr-batch.toml").write_text("[run]\nmemory_per_worker_mb = 1500\n")
    summary = run_pipeline(data, tmp_path / "out", jobs=1, progress=False)
    assert (summary.n_ok, summary.n_failed) == (1, 1)
    [(rid, error)] = summary.failures
    assert rid == "gap" and "too long to process in memory: 4000 samples over 120.0 h" in error
    assert "1.08e+07 samples at the processing rate 25 Hz" in error and "check time_unit" in error


def test_an_acc_axis_constant_at_a_small_integer_is_questioned_as_a_column(tmp_path):
    """F9: Android accuracy column (3 in every row) chosen as acc x: not a "stuck sensor"."""
    data = tmp_path / "d"
    t, acc, _ = walk_signal(20.0, 100.0, 0)
    write_csv(data / "a.csv", ["t", "accuracy", "ay", "az"], np.column_stack([t, np.full(t.size, 3), acc[:, 1:]]).tolist())
    write_manifest(data, [recording_row("a", "a.csv", time_column="t", acc_columns="accuracy,ay,az", gyro_columns="",
                                        gyro_unit="")])
    line = _check_line(data, "a")
    assert line.startswith("FAILED") and "flat line" not in line
    assert "acc x (column 'accuracy') is 3 in every row: is it an acceleration column?" in line


def test_a_duplicate_recording_id_is_one_failure_and_breaks_no_table_key(tmp_path):
    data = tmp_path / "d"
    _walk(data / "w.csv", np.arange(2000) / 100.0)
    write_manifest(data, [_row("a", "w.csv", time_unit="s"), _row("a", "w.csv", time_unit="s"),
                          _row("b", "w.csv", time_unit="s")])
    summary = run_pipeline(data, tmp_path / "out", jobs=1, progress=False)
    assert (summary.n_ok, summary.n_failed) == (1, 1) and not summary.broken_checks
    [(rid, error)] = summary.failures
    assert rid == "a" and "duplicate recording_id 'a' (rows 2, 3)" in error
