"""Ingest faults of real files: time (wrapping counters, a clock stepping back or reset, swapped
stamps), reader errors with DuckDB's own hint and advice per cause, gravity-free acceleration,
flat lines, up-sampling, and segments/events against the recording's span (check = run)."""
from __future__ import annotations

import gzip
import os

import numpy as np
import pandas as pd
import pytest
from helpers import G0, recording_row, walk_signal, write_csv, write_manifest, write_walk

from pipeline.checks import check_data_folder
from pipeline.config import IngestParams
from pipeline.errors import DataError
from pipeline.ingest import ingest_recording, read_arrays
from pipeline.manifest import RecordingSpec
from pipeline.sniff import sniff_folder

P = IngestParams()
HEADER = ["t", "ax", "ay", "az", "gx", "gy", "gz"]


def spec(path: str, **kw) -> RecordingSpec:
    base = dict(recording_id="r", path=path, row=2, time_column="t", time_unit="s",
                acc_columns=("ax", "ay", "az"), gyro_columns=("gx", "gy", "gz"))
    base.update(kw)
    return RecordingSpec(**base)


def ingest(tmp_path, s, **kw):
    out = tmp_path / "out" / "x.parquet"
    info = ingest_recording(s, tmp_path, out, P, **kw)
    return info, read_arrays(out)


def rows_with_time(t, seed=0):
    _, acc, gyro = walk_signal(len(t) / 100.0, 100.0, seed)
    return np.column_stack([t, acc[: len(t)], gyro[: len(t)]])


# --- time (item 6) ---------------------------------------------------------------------------

@pytest.mark.parametrize("bits, start", [(16, 65536 - 1500), (12, 4096 - 700), (32, 2**32 - 900)])
def test_wrapping_counter_of_any_width_is_unwrapped(tmp_path, bits, start):
    n = 3000
    counter = (start + np.arange(n)) % 2**bits
    write_csv(tmp_path / "c.csv", HEADER, rows_with_time(counter).tolist())
    info, (t, _, _) = ingest(tmp_path, spec("c.csv", time_unit="samples", sample_rate_hz=100.0))
    np.testing.assert_allclose(t, (start + np.arange(n)) / 100.0)  # in file order, not sorted halves
    assert info.duration_s == pytest.approx((n - 1) / 100.0) and info.n_gaps == 0
    assert any(f"{bits}-bit time counter" in w for w in info.warnings)


def test_wrap_of_a_millisecond_clock_with_dropped_packets(tmp_path):
    raw = 2**32 - 1000 + 10 * np.arange(600)
    raw = np.delete(raw, [99, 100, 101])  # packets lost right at the wrap
    write_csv(tmp_path / "m.csv", HEADER, rows_with_time(raw % 2**32).tolist())
    info, (t, _, _) = ingest(tmp_path, spec("m.csv", time_unit="ms"))
    np.testing.assert_allclose(t, raw * 1e-3)
    assert info.duration_s == pytest.approx((raw[-1] - raw[0]) * 1e-3)


@pytest.mark.parametrize("first_log_ms, back_ms", [(28_480, None), (57_000, None), (14_000, 500)])
def test_a_restart_or_step_back_of_a_ms_clock_is_not_taken_for_a_counter_wrap(tmp_path, first_log_ms, back_ms):
    """A logger restarted after a first log shorter than 2^15 / 2^16 ms (before: 'unwrapped 1
    wrap-around of a 15-bit time counter', the logs glued with an invented 4.3 s gap), and a 0.5 s
    step back of a clock at 14 000 ms (before: 'a 9-bit counter', which cannot hold 14 000)."""
    first = np.arange(0, first_log_ms + 1, 10.0)
    second = np.arange(0, 20_000, 10.0) if back_ms is None else np.arange(first_log_ms - back_ms, 30_000, 10.0)
    write_csv(tmp_path / "r.csv", HEADER, rows_with_time(np.r_[first, second]).tolist())
    with pytest.raises(DataError, match=r"clock stepped back") as err:
        ingest(tmp_path, spec("r.csv", time_unit="ms"))
    assert ("reset to its start" in str(err.value)) == (back_ms is None)


def test_clock_stepping_back_fails_with_size_and_row(tmp_path):
    t = np.r_[np.arange(0, 20, 0.01), np.arange(14.997, 30, 0.01)]  # steps back 5.003 s at data row 2001
    write_csv(tmp_path / "b.csv", HEADER, rows_with_time(t).tolist())
    with pytest.raises(DataError, match=r"clock stepped back 5\.003 s at data row 2001"):
        ingest(tmp_path, spec("b.csv"))


def test_clock_reset_to_zero_does_not_blame_time_unit(tmp_path):
    t = np.r_[np.arange(0, 15, 0.01), np.arange(0, 15, 0.01)]
    write_csv(tmp_path / "z.csv", HEADER, rows_with_time(t).tolist())
    with pytest.raises(DataError) as err:
        ingest(tmp_path, spec("z.csv"))
    assert "reset to its start" in str(err.value) and "data row 1501" in str(err.value)
    assert "time_unit" not in str(err.value)


def test_a_few_swapped_stamps_are_sorted_with_a_warning(tmp_path):
    rows = rows_with_time(np.arange(0, 20, 0.01))
    rows[[500, 501]] = rows[[501, 500]]
    rows[[900, 902]] = rows[[902, 900]]
    write_csv(tmp_path / "s.csv", HEADER, rows.tolist())
    info, (t, acc, _) = ingest(tmp_path, spec("s.csv"))
    assert np.all(np.diff(t) > 0)
    assert acc[500, 2] == pytest.approx(rows[501, 3])  # the sample moved with its stamp
    assert any("sorted" in w and "out-of-order" in w for w in info.warnings)


# --- reader errors (item 2) ---------------------------------------------------------------------

def _walk_text(sep=",", dec="."):
    t, acc, gyro = walk_signal(10.0, 50.0, 0)
    lines = [sep.join(HEADER)]
    for i in range(t.size):
        lines.append(sep.join(f"{v:.5f}".replace(".", dec) for v in (t[i], *acc[i], *gyro[i])))
    return "\n".join(lines) + "\n"


def test_decimal_comma_says_to_set_decimal_and_then_reads(tmp_path):
    (tmp_path / "d.csv").write_text(_walk_text(";", ","))
    with pytest.raises(DataError, match=r'decimal comma.*set decimal = ","'):
        ingest(tmp_path, spec("d.csv"))
    info, (_, acc, _) = ingest(tmp_path, spec("d.csv", decimal=","))
    assert info.n_samples == 500 and abs(np.median(np.linalg.norm(acc, axis=1)) - G0) < 1


def test_decimal_comma_from_the_config(tmp_path):
    (tmp_path / "d.csv").write_text(_walk_text(";", ","))
    info = ingest_recording(spec("d.csv"), tmp_path, tmp_path / "o.parquet", IngestParams(decimal=","))
    assert info.n_samples == 500


def test_declared_utf8_on_a_latin1_file_keeps_duckdbs_words_and_advises(tmp_path):
    (tmp_path / "l.csv").write_bytes(_walk_text().replace("ax", "ax_°", 1).encode("latin-1"))
    with pytest.raises(DataError) as err:
        ingest(tmp_path, spec("l.csv", encoding="utf-8", acc_columns=("ax_°", "ay", "az")))
    msg = str(err.value)
    assert "encoding = latin-1" in msg and "not utf-8 encoded" in msg.lower()  # DuckDB's second line kept
    info, _ = ingest(tmp_path, spec("l.csv", acc_columns=("ax_°", "ay", "az")))  # undeclared: read as latin-1
    assert any("latin-1" in w for w in info.warnings)


def test_utf16_is_read(tmp_path):
    (tmp_path / "u.csv").write_bytes(_walk_text("\t").encode("utf-16"))
    info, _ = ingest(tmp_path, spec("u.csv"))
    assert info.n_samples == 500


@pytest.mark.parametrize("case, words", [
    ("empty_gz", "archive holds no data"),
    ("random_bytes", "does not look like a text table"),
    ("skip_past_end", "skip_rows = 900 is past the end of the file (it has 501 lines)"),
    ("loop", "symbolic link loop"),
    ("dangling", "symbolic link to 'gone.csv', which does not exist"),
    ("gyro_1e6", "no unit fits"),
])
def test_reader_and_unit_errors_name_the_cause(tmp_path, case, words):
    s = spec("x.csv")
    path = tmp_path / "x.csv"
    if case == "empty_gz":
        with gzip.open(tmp_path / "x.csv.gz", "wb"):
            pass
        s = spec("x.csv.gz")
    elif case == "random_bytes":
        path.write_bytes(np.random.default_rng(0).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    elif case == "skip_past_end":
        path.write_text(_walk_text())
        s = spec("x.csv", skip_rows=900)
    elif case == "loop":
        os.symlink("y.csv", tmp_path / "x.csv")
        os.symlink("x.csv", tmp_path / "y.csv")
    elif case == "dangling":
        os.symlink("gone.csv", path)
    elif case == "gyro_1e6":
        t, acc, gyro = walk_signal(10.0, 50.0, 0)
        gyro = gyro * 1e6 + 5e5
        write_csv(path, HEADER, np.column_stack([t, acc, gyro]).tolist())
    with pytest.raises(DataError, match=None) as err:
        ingest(tmp_path, s)
    assert words in str(err.value), str(err.value)
    assert "Traceback" not in str(err.value) and "LINE 1" not in str(err.value)


# --- gravity (item 4), flat lines and rates (item 5) -----------------------------------------

def _gravity_free(t, acc):
    return acc - np.array([0.0, 0.0, G0])


def test_gravity_free_with_gravity_columns_in_the_file_names_them(tmp_path):
    t, acc, gyro = walk_signal(10.0, 50.0, 0)
    df = pd.DataFrame({"t": t, "lin_x": acc[:, 0], "lin_y": acc[:, 1], "lin_z": acc[:, 2] - G0,
                       "accG_x": acc[:, 0], "accG_y": acc[:, 1], "accG_z": acc[:, 2]})
    df.to_csv(tmp_path / "g.csv", index=False)
    s = spec("g.csv", acc_columns=("lin_x", "lin_y", "lin_z"), gyro_columns=())
    with pytest.raises(DataError, match=r"without gravity.*accG_x, accG_y, accG_z.*set acc_columns = accG_x,accG_y,accG_z"):
        ingest(tmp_path, s)


@pytest.mark.parametrize("standing", [False, True])
def test_gravity_free_alone_is_accepted_and_flagged(tmp_path, standing):
    t, acc, _ = walk_signal(10.0, 50.0, 0)
    if standing:
        acc = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, G0)])
        acc += np.random.default_rng(1).normal(0, 0.02, acc.shape)
    df = pd.DataFrame({"t": t, "x": acc[:, 0], "y": acc[:, 1], "z": acc[:, 2] - G0})
    df.to_csv(tmp_path / "l.csv", index=False)
    info, _ = ingest(tmp_path, spec("l.csv", acc_columns=("x", "y", "z"), gyro_columns=()))
    assert info.gravity_free
    assert any("without gravity" in w for w in info.warnings)


def test_standing_file_in_g_wrongly_declared_gets_the_right_advice(tmp_path):
    t = np.arange(0, 10, 0.02)
    acc = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.ones_like(t)])
    acc += np.random.default_rng(0).normal(0, 0.002, acc.shape)
    write_csv(tmp_path / "s.csv", ["t", "ax", "ay", "az"], np.column_stack([t, acc]).tolist())
    info, _ = ingest(tmp_path, spec("s.csv", gyro_columns=(), acc_unit="g"))  # already g: accepted
    assert not info.gravity_free
    with pytest.raises(DataError, match="set acc_unit = g"):
        ingest(tmp_path, spec("s.csv", gyro_columns=(), acc_unit="m/s^2"))
    with pytest.raises(DataError) as err:
        ingest(tmp_path, spec("s.csv", gyro_columns=(), acc_unit="mg"))
    assert "look like g" in str(err.value)


def test_flatline_is_flagged_and_its_windows_lose_their_label(tmp_path):
    from pipeline.config import load_config
    from pipeline.recording import process_recording

    t, acc, gyro = walk_signal(30.0, 50.0, 0)
    acc[500:1000] = [0.0, 0.0, 9.81]  # 10 s of a stuck sensor
    write_csv(tmp_path / "f.csv", HEADER, np.column_stack([t, acc, gyro]).tolist())
    info, (t2, acc2, gyro2) = ingest(tmp_path, spec("f.csv"))
    assert info.flat_intervals_s and info.flat_intervals_s[0][1] - info.flat_intervals_s[0][0] >= 9.9
    assert any("flat line" in w for w in info.warnings)
    s = spec("f.csv", activity="walking")
    tables, _ = process_recording(t2, acc2, gyro2, info.fs_hz, s, load_config(None), ingest=info)
    wf = tables["window_features"]
    inside = (wf["window_start_s"] < 20.0) & (wf["window_end_s"] > 10.0)
    assert wf.loc[inside, "label"].isna().all() and (wf.loc[~inside, "label"] == "walking").any()


def test_input_slower_than_the_processing_rate_is_warned(tmp_path):
    t, acc, gyro = walk_signal(20.0, 10.0, 0)
    write_csv(tmp_path / "r.csv", HEADER, np.column_stack([t, acc, gyro]).tolist())
    info, _ = ingest(tmp_path, spec("r.csv"), processing_rate_hz=25.0)
    assert any("10.0 Hz is below the processing rate 25 Hz" in w for w in info.warnings)
    info, _ = ingest(tmp_path, spec("r.csv"))
    assert not any("processing rate" in w for w in info.warnings)


def test_input_too_slow_for_steps_says_their_results_are_not_usable(tmp_path):
    """newuser5 N15: 5 Hz walks counted 12–32 of 32–39 steps and turned 97° off; the only word was
    that interpolating up 'adds no information'. A static log at that rate (Allan) is fine."""
    t, acc, gyro = walk_signal(30.0, 5.0, 0)
    write_csv(tmp_path / "r.csv", HEADER, np.column_stack([t, acc, gyro]).tolist())
    info, _ = ingest(tmp_path, spec("r.csv"), processing_rate_hz=25.0)
    assert any("5.0 Hz is below 8 Hz, too slow to resolve steps" in w and "not usable" in w for w in info.warnings)
    info, _ = ingest(tmp_path, spec("r.csv", purpose="static"), processing_rate_hz=25.0)
    assert not any("too slow to resolve steps" in w for w in info.warnings)


# --- event-style logs (item 1) ------------------------------------------------------------------

def test_event_style_rows_shorter_than_the_header_are_read(tmp_path):
    t, acc, gyro = walk_signal(10.0, 50.0, 0)
    lines = ["time;ax;ay;az;gx;gy;gz;steps;distance"]
    for i in range(t.size):
        lines.append(";".join([f"{1000 * t[i]:.0f}"] + [f"{v:.4f}" for v in acc[i]]))  # 4 of 9 fields
        lines.append(";".join([f"{1000 * t[i] + 5:.0f}", "", "", ""] + [f"{v:.4f}" for v in gyro[i]]))  # 7
    (tmp_path / "e.csv").write_text("\n".join(lines) + "\n")
    info, (t2, acc2, gyro2) = ingest(tmp_path, spec("e.csv", time_column="time", time_unit="ms"))
    assert info.n_samples == t.size
    np.testing.assert_allclose(acc2, acc, atol=1e-4)
    np.testing.assert_allclose(gyro2[1:-1], gyro[1:-1], atol=0.02)  # interpolated 5 ms later
    assert any("padded with empty cells" in w for w in info.warnings)
    assert any("interpolated onto the accelerometer" in w for w in info.warnings)


# --- init never raises (item 3) ---------------------------------------------------------------

def test_init_notes_unreadable_files_and_drafts_the_others(tmp_path):
    write_walk(tmp_path / "good.csv")
    (tmp_path / "binary.csv").write_bytes(bytes(range(256)) * 20)
    with gzip.open(tmp_path / "empty.csv.gz", "wb"):
        pass
    (tmp_path / "header_only.csv").write_text("t_s,ax,ay,az\n")
    os.symlink("loop_b.csv", tmp_path / "loop_a.csv")
    os.symlink("loop_a.csv", tmp_path / "loop_b.csv")
    rows = {r["recording_id"]: r for r in sniff_folder(tmp_path)}
    assert rows["good"]["acc_columns"] == "ax,ay,az" and rows["good"]["gyro_columns"] == "gx,gy,gz"
    for rid in ("binary", "empty", "header_only", "loop_a", "loop_b"):
        assert rows[rid]["notes"].startswith("could not be"), rows[rid]
    assert "symbolic link loop" in rows["loop_a"]["notes"]


def test_init_never_mixes_sensors_and_pools_units_over_files(tmp_path):
    t, acc, gyro = walk_signal(10.0, 50.0, 0)
    lin = acc - [0, 0, G0]
    for i, (name, scale) in enumerate([("walk", 1.0), ("stand", 0.0)]):
        a = np.where(scale, acc.T, np.array([[0], [0], [G0]]) + 0 * acc.T).T
        g = np.degrees(gyro) * 40 * scale  # a walk turns fast; the standing file barely moves
        df = pd.DataFrame({"time": t * 1000, "m_acc_x": lin[:, 0] * scale, "m_acc_y": lin[:, 1] * scale,
                           "m_acc_z": lin[:, 2] * scale, "m_accG_x": a[:, 0], "m_accG_y": a[:, 1],
                           "m_accG_z": a[:, 2], "m_rotTate_alpha": g[:, 0], "m_rotTate_beta": g[:, 1],
                           "m_rotTate_gamma": g[:, 2] + 0.01 * i})
        df.to_csv(tmp_path / f"{name}.csv", sep=";", index=False)
    rows = {r["recording_id"]: r for r in sniff_folder(tmp_path)}
    for rid in ("walk", "stand"):
        assert rows[rid]["acc_columns"] == "m_accG_x,m_accG_y,m_accG_z"
        assert rows[rid]["gyro_columns"] == "m_rotTate_beta,m_rotTate_gamma,m_rotTate_alpha"  # W3C order
        assert rows[rid]["gyro_unit"] == "deg/s"  # the standing file alone cannot tell
        assert rows[rid]["time_unit"] == "ms"


def test_init_skips_a_constant_column_next_to_the_axes(tmp_path):
    """An Android log `t_ns, accuracy, ax, ay, az` held tilted: (accuracy, ax, ay) = (3, 3.9, 9.0) also
    has a norm near g (Oxford FrontPocket walk); the constant accuracy column is no axis."""
    t, acc, _ = walk_signal(10.0, 100.0, 0)
    tilt = np.array([[1, 0, 0], [0, 0.41, -0.91], [0, 0.91, 0.41]])  # gravity mostly on y
    a = acc @ tilt.T
    rows = [f"{int(1e12 + s * 1e9)},3,{x:.5f},{y:.5f},{z:.5f}" for s, (x, y, z) in zip(t, a, strict=True)]
    (tmp_path / "phone.csv").write_text("\n".join(rows) + "\n")
    assert 9.0 < np.linalg.norm([3.0, a[:, 0].mean(), a[:, 1].mean()]) < 10.6  # the wrong triple looks like g
    row = sniff_folder(tmp_path)[0]
    assert row["acc_columns"] == "2,3,4", row
    assert row["time_column"] == "0" and row["time_unit"] == "ns"


# --- segments and events against the span (item 7) ----------------------------------------------

@pytest.mark.slow  # an end-to-end run of its own (3-4 s)
def test_segments_and_events_are_checked_against_the_span_the_same_in_check_and_run(tmp_path):
    from typer.testing import CliRunner

    from pipeline.cli import app

    write_walk(tmp_path / "a.csv", duration_s=32.0)
    write_walk(tmp_path / "b.csv", duration_s=32.0, seed=1)
    write_manifest(tmp_path, [recording_row("a", "a.csv"), recording_row("b", "b.csv")])
    (tmp_path / "segments.csv").write_text("recording_id,segment_id,start_s,end_s,label\n"
                                           "a,w,1000,1030,walking\nb,w,5,40,walking\n")
    (tmp_path / "events.csv").write_text("recording_id,t_s,kind\nb,6.0,step\nb,90.0,step\nzz,1.0,step\n")
    lines, n_errors = check_data_folder(tmp_path)
    text = "\n".join(lines)
    assert n_errors == 1 and "FAILED a:" in text and "lies outside the recording" in text
    assert "ok     b:" in text and "runs past the recording" in text and "1 of 2 events" in text
    assert "warning: events.csv, row 4" in text and "row ignored" in text
    result = CliRunner().invoke(app, ["run", str(tmp_path), "--out", str(tmp_path / "out"), "--quiet"])
    assert result.exit_code == 1
    import duckdb

    with duckdb.connect(str(tmp_path / "out" / "results.duckdb"), read_only=True) as con:
        got = dict(con.execute("select recording_id, status from recordings").fetchall())
        err = con.execute("select error from recordings where recording_id = 'a'").fetchone()[0]
        warn = con.execute("select warnings from recordings where recording_id = 'b'").fetchone()[0]
    assert got == {"a": "failed", "b": "ok"}
    assert "lies outside the recording" in err and "runs past the recording" in warn
    assert "events.csv, row 4" in result.output


def test_short_rows_beyond_the_probe_are_padded_too(tmp_path):
    t, acc, gyro = walk_signal(60.0, 100.0, 0)
    lines = [",".join(HEADER)]
    for i in range(t.size):
        vals = [f"{v:.6f}" for v in (t[i], *acc[i], *gyro[i])]
        lines.append(",".join(vals if i < 4000 or i % 2 else vals[:4]))  # short rows after ~250 KiB
    (tmp_path / "late.csv").write_text("\n".join(lines) + "\n")
    info = ingest_recording(spec("late.csv", gyro_columns=()), tmp_path, tmp_path / "o.parquet", P)
    assert info.n_samples == t.size  # the accelerometer is in every row
    with pytest.raises(DataError, match=r"gyro values? .*missing|missing, NaN or infinite values \(gx \d+ \(first at data row 4001\)"):
        ingest_recording(spec("late.csv"), tmp_path, tmp_path / "o.parquet", P)


def test_init_leaves_out_a_pdr_batch_output_folder_inside_the_data_folder(tmp_path):
    """`cd my_data && pdr-batch run .` puts reports/ inside the data folder: its Parquet and CSV
    results must not be drafted as recordings by a later `pdr-batch init`."""
    from pipeline.db import MARKER_NAME

    write_walk(tmp_path / "walk.csv")
    out = tmp_path / "reports" / "out"  # marked as pdr-batch marks a run's OUT
    (out / "warehouse" / "samples").mkdir(parents=True)
    (out / MARKER_NAME).write_text("written by pdr-batch\n")
    write_walk(out / "warehouse" / "samples" / "walk.csv")  # a readable table, in an output folder
    (tmp_path / "old").mkdir()  # an output folder of an older version: results.duckdb beside warehouse/
    (tmp_path / "old" / "results.duckdb").write_bytes(b"")
    (tmp_path / "old" / "warehouse").mkdir()
    (tmp_path / "old" / "warehouse" / "x.parquet").write_bytes(b"")
    rows = sniff_folder(tmp_path)
    assert [r["recording_id"] for r in rows] == ["walk"]


def test_check_shows_a_rows_file_problem_beside_its_segment_problem(tmp_path):
    """N4: a row with a bad segment and a wrong acc_unit showed one problem per `check` round."""
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv", acc_unit="mg")])
    (tmp_path / "segments.csv").write_text("recording_id,segment_id,start_s,end_s,walked_distance_m\na,w,1,10,20 m\n")
    lines, n_errors = check_data_folder(tmp_path)
    (failed,) = [ln for ln in lines if ln.startswith("FAILED a:")]
    assert n_errors == 1
    assert "'20 m' is not a number" in failed and "the file: a.csv: median acceleration norm" in failed
    assert "set acc_unit = m/s^2" in failed


def test_repeated_rows_are_dropped_however_many(tmp_path):
    """Every 10th row written twice, stamp and values (a logger repeating an event): before, 9 %
    duplicate stamps failed with 'check time_unit'."""
    rows = rows_with_time(np.arange(0, 20, 0.01))
    rows = np.insert(rows, np.arange(0, len(rows), 10), rows[::10], axis=0)
    write_csv(tmp_path / "d.csv", HEADER, rows.tolist())
    info, (t, _, _) = ingest(tmp_path, spec("d.csv"))
    assert info.n_samples == 2000 and np.all(np.diff(t) > 0)
    assert any("dropped 200 repeated rows (the same stamp and values)" in w for w in info.warnings)


def test_stamps_coarser_than_the_rows_say_so_not_time_unit(tmp_path):
    t = np.floor(np.arange(0, 20, 0.01) / 0.02 + 1e-9) * 0.02  # 100 Hz stamped in 20 ms ticks
    write_csv(tmp_path / "q.csv", HEADER, rows_with_time(t).tolist())
    with pytest.raises(DataError) as err:
        ingest(tmp_path, spec("q.csv"))
    msg = str(err.value)
    assert "rounded coarser than the samples come" in msg and "2.0 rows per distinct stamp, 20 ms apart" in msg
    assert "sample_rate_hz (100 Hz would fit)" in msg and "time_unit" not in msg


@pytest.mark.parametrize("cut", [25, 3])
def test_a_cut_off_last_line_is_dropped_with_a_warning(tmp_path, cut):
    """A log killed while writing: its last line loses fields (cut 25 characters) or the end of its
    last number (cut 3; '1.234' read as '1.'): before, the first failed the whole recording."""
    rows = rows_with_time(np.arange(0, 20, 0.01))
    write_csv(tmp_path / "c.csv", HEADER, [[f"{v:.6f}" for v in r] for r in rows])
    text = (tmp_path / "c.csv").read_text().rstrip("\n")
    (tmp_path / "c.csv").write_text(text[:-cut])
    info, (t, _, _) = ingest(tmp_path, spec("c.csv"))
    assert info.n_samples == 1999 and t[-1] == pytest.approx(19.98)
    assert any("dropped the last data row (2000)" in w for w in info.warnings)
    assert not any("event-style" in w for w in info.warnings)


def test_a_few_empty_cells_are_dropped_samples_and_many_fail_naming_every_column(tmp_path):
    """newuser5 N2: one empty cell failed the recording, and only the first bad column was named, so
    a file with bad acc and gyro cells took one edit–check round per column."""
    rows = rows_with_time(np.arange(0, 20, 0.01))
    rows[1000, 2] = np.nan  # ay
    rows[700, 5], rows[1300, 5] = np.nan, np.inf  # gy
    write_csv(tmp_path / "n.csv", HEADER, rows.tolist())
    info, (t, _, _) = ingest(tmp_path, spec("n.csv"))
    assert info.n_samples == 1997 and 10.0 not in t
    assert any("dropped 3 row(s) with missing, NaN or infinite values (ay 1 (first at data row 1001); gy 2 (first at "
               "data row 701))" in w for w in info.warnings)
    rows[::50, 1] = np.nan  # 2 % of the rows: not a few
    write_csv(tmp_path / "m.csv", HEADER, rows.tolist())
    with pytest.raises(DataError, match=r"40 rows with missing, NaN or infinite values \(ax 40 \(first at data row 1\); "
                                        r"ay 1 .*; gy 2 .*\), more than 1 % of the rows"):
        ingest(tmp_path, spec("m.csv"))


@pytest.mark.parametrize("fmt, unit", [("%Y-%m-%dT%H:%M:%S.%fZ", "s"), ("%Y-%m-%d %H:%M:%S.%f", "iso"),
                                       ("%Y-%m-%dT%H:%M:%S.%f+02:00", "iso")])
def test_iso_8601_time_stamps_are_seconds_since_1970_utc(tmp_path, fmt, unit):
    """ISO 8601 stamps (newuser4 N7: 'time column is not numeric (e.g. value datetime.datetime(…))')."""
    import datetime as dt

    t0 = dt.datetime(2026, 12, 1, 10, 0, 0, tzinfo=dt.UTC)
    rows = rows_with_time(np.arange(0, 20, 0.02))
    stamps = [(t0 + dt.timedelta(seconds=float(x))).strftime(fmt) for x in rows[:, 0]]
    lines = [",".join(HEADER)] + [",".join([s] + [f"{v:.6f}" for v in r[1:]]) for s, r in zip(stamps, rows, strict=True)]
    (tmp_path / "iso.csv").write_text("\n".join(lines) + "\n")
    info, (t, _, _) = ingest(tmp_path, spec("iso.csv", time_unit=unit))
    offset = 2 * 3600 if "+02:00" in fmt else 0  # 10:00+02:00 is 08:00 UTC
    np.testing.assert_allclose(t, t0.timestamp() - offset + rows[:, 0], atol=2e-6)
    assert info.fs_hz == pytest.approx(50, rel=1e-6)
    assert any("read as ISO 8601" in w for w in info.warnings) == (unit != "iso")


def test_iso_time_unit_on_a_column_that_is_not_a_date_says_so(tmp_path):
    write_csv(tmp_path / "n.csv", HEADER, rows_with_time(np.arange(0, 20, 0.01)).tolist())
    with pytest.raises(DataError, match="time_unit = iso\\) holds '0.0', which is not an ISO 8601 date-time"):
        ingest(tmp_path, spec("n.csv", time_unit="iso"))


def test_jittered_stamps_are_not_missing_samples_but_a_dropped_second_is(tmp_path):
    """newuser5 N8: phone-like stamps ±3 ms on 10 ms, nothing dropped, read '313 gaps … dropped
    samples? … 7.8 % of the recording' and that into recordings.missing_fraction."""
    t, acc, gyro = walk_signal(30.0, 100.0, 0)
    rng = np.random.default_rng(3)
    tj = np.sort(t + rng.normal(0, 0.003, t.size))
    write_csv(tmp_path / "j.csv", HEADER, np.column_stack([tj, acc, gyro]).tolist())
    info, _ = ingest(tmp_path, spec("j.csv"))
    assert info.missing_fraction < 0.01 and not any("gap" in w for w in info.warnings)  # was 0.08
    keep = (t < 10.0) | (t >= 11.0)  # one second lost, and the jitter
    write_csv(tmp_path / "d.csv", HEADER, np.column_stack([tj, acc, gyro])[keep].tolist())
    info, _ = ingest(tmp_path, spec("d.csv"))
    assert info.missing_fraction == pytest.approx(1.0 / 30.0, abs=0.004)
    assert any("without samples" in w and "dropped samples, or the clock jumped" in w for w in info.warnings)


def test_a_dropped_sample_in_regular_float_second_stamps_is_warned_as_with_a_counter(tmp_path):
    """newuser5 N16: the same IPOL samples warned of their 1–4 dropped samples with PacketCounter
    stamps (time_unit samples) and not with the stamps written as float seconds (0.1 % missing,
    under the 0.5 % that jittered phone clocks need). Regular stamps are a counter's."""
    t, acc, gyro = walk_signal(30.0, 100.0, 0)
    keep = np.ones(t.size, bool)
    keep[[700, 1500, 1501]] = False  # one sample, then two, lost
    write_csv(tmp_path / "s.csv", HEADER, np.column_stack([t, acc, gyro])[keep].tolist())
    info, _ = ingest(tmp_path, spec("s.csv"))
    assert info.n_gaps == 2 and info.missing_fraction < 0.005
    assert any(w.startswith("2 gaps in the time stamps") and "dropped samples" in w for w in info.warnings)
    counter = np.column_stack([np.round(t * 100), acc, gyro])[keep]
    write_csv(tmp_path / "c.csv", HEADER, counter.tolist())
    info_c, _ = ingest(tmp_path, spec("c.csv", time_unit="samples", sample_rate_hz=100.0))
    assert [w for w in info_c.warnings if "gap" in w] == [w for w in info.warnings if "gap" in w]


def test_a_units_row_under_the_header_is_left_out_with_a_warning(tmp_path):
    """newuser5 N1: `t_s,ax,…` then `s,m/s^2,…,rad/s` (board loggers, Excel exports): every file was
    refused ("time column 't_s' is not numeric (e.g. value 's')"). A second row of text fails as before."""
    t, acc, gyro = walk_signal(20.0, 100.0, 0)
    body = [",".join(f"{v:.6f}" for v in (t[i], *acc[i], *gyro[i])) for i in range(t.size)]
    units = "s,m/s^2,m/s^2,m/s^2,rad/s,rad/s,rad/s"
    (tmp_path / "u.csv").write_text("\n".join([",".join(HEADER), units] + body) + "\n")
    info, (t2, acc2, _) = ingest(tmp_path, spec("u.csv"))
    assert info.n_samples == t.size and t2[0] == pytest.approx(t[0])
    np.testing.assert_allclose(acc2, acc, atol=1e-5)
    assert any("left out one row of text among the numbers (t: 's', ax: 'm/s^2'" in w for w in info.warnings)
    info, (t3, _, _) = ingest(tmp_path, spec("u.csv", time_column=None, sample_rate_hz=100.0))
    assert info.n_samples == t.size and t3[1] == pytest.approx(0.01)  # the index clock skips it too
    (tmp_path / "v.csv").write_text("\n".join([",".join(HEADER), units] + body[:1000] + [units] + body[1000:]) + "\n")
    with pytest.raises(DataError, match="is not numeric"):
        ingest(tmp_path, spec("v.csv"))


def test_times_of_day_without_a_date_are_seconds_since_midnight_across_midnight(tmp_path):
    """newuser5 N23: `23:59:50.000` stamps (RTC loggers, SD-card boards) were refused with a Python
    repr ('not numeric (e.g. value datetime.time(10, 0))')."""
    t, acc, gyro = walk_signal(20.0, 100.0, 0)
    start = 23 * 3600 + 59 * 60 + 50.0  # 23:59:50, ten seconds before midnight
    stamps = [(start + x) % 86_400 for x in t]
    hms = [f"{int(x // 3600):02d}:{int(x % 3600 // 60):02d}:{x % 60:06.3f}" for x in stamps]
    lines = [",".join(HEADER)] + [",".join([hms[i]] + [f"{v:.6f}" for v in (*acc[i], *gyro[i])]) for i in range(t.size)]
    (tmp_path / "tod.csv").write_text("\n".join(lines) + "\n")
    info, (t2, _, _) = ingest(tmp_path, spec("tod.csv"))
    np.testing.assert_allclose(t2, start + t, atol=1e-6)
    assert info.n_gaps == 0 and any("times of day without a date" in w for w in info.warnings)
