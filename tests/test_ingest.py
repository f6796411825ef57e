"""Ingest: formats, column mapping, units to SI, and every bad-input case of DESIGN §6."""
from __future__ import annotations

import gzip

import numpy as np
import pandas as pd
import pytest
from helpers import G0, walk_signal, write_csv
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.config import IngestParams
from pipeline.errors import DataError
from pipeline.ingest import ingest_recording, read_arrays
from pipeline.manifest import RecordingSpec
from pipeline.warehouse import SAMPLE_DTYPE

P = IngestParams()
#: acc and gyro are stored as float32: one rounding of the SI value, half an ulp relative
F32_RTOL = float(np.finfo(SAMPLE_DTYPE).eps) / 2 + 1e-12


def spec(path: str, **kw) -> RecordingSpec:
    base = dict(recording_id="r", path=path, row=2, time_column="t_s", time_unit="s",
                acc_columns=("ax", "ay", "az"), gyro_columns=("gx", "gy", "gz"))
    base.update(kw)
    return RecordingSpec(**base)


def ingest(tmp_path, s: RecordingSpec):
    out = tmp_path / "out" / "x.parquet"
    info = ingest_recording(s, tmp_path, out, P)
    return info, read_arrays(out)


def walk_rows(duration=10.0, fs=50.0, seed=0):
    t, acc, gyro = walk_signal(duration, fs, seed)
    return t, acc, gyro, np.column_stack([t, acc, gyro])


def test_csv_by_name_round_trip(tmp_path):
    t, acc, gyro, rows = walk_rows()
    write_csv(tmp_path / "a.csv", ["t_s", "ax", "ay", "az", "gx", "gy", "gz"], rows.tolist())
    info, (t2, acc2, gyro2) = ingest(tmp_path, spec("a.csv"))
    assert info.n_samples == len(t) and info.fs_hz == pytest.approx(50, rel=1e-6)
    np.testing.assert_allclose(acc2, acc, rtol=F32_RTOL)
    np.testing.assert_allclose(gyro2, gyro, rtol=F32_RTOL)
    assert t2.dtype == np.float64 and acc2.dtype == gyro2.dtype == SAMPLE_DTYPE
    assert info.warnings == []


def test_samples_returned_equal_the_warehouse_file_and_blocks_do_not_matter(tmp_path, monkeypatch):
    """ingest_samples hands the samples it wrote to the caller (no re-read); streaming the file in
    small batches and writing small row groups gives the same samples."""
    import pipeline.ingest as ing

    t, acc, gyro, rows = walk_rows(duration=30.0)
    write_csv(tmp_path / "a.csv", ["t_s", "ax", "ay", "az", "gx", "gy", "gz"], rows.tolist())
    out = tmp_path / "out" / "x.parquet"
    _, smp = ing.ingest_samples(spec("a.csv"), tmp_path, out, P)
    t2, acc2, gyro2 = read_arrays(out)
    assert np.array_equal(smp.t_s, t2) and np.array_equal(smp.acc, acc2) and np.array_equal(smp.gyro, gyro2)
    monkeypatch.setattr(ing, "BLOCK_ROWS", 256)
    _, small = ing.ingest_samples(spec("a.csv"), tmp_path, tmp_path / "out" / "y.parquet", P)
    assert np.array_equal(small.acc, smp.acc) and np.array_equal(small.gyro, smp.gyro)
    assert np.array_equal(read_arrays(tmp_path / "out" / "y.parquet")[1], acc2)


def test_a_file_longer_than_max_samples_is_not_read_further(tmp_path, monkeypatch):
    """Bounded memory: ingest stops once more than max_samples rows have streamed in."""
    import pipeline.ingest as ing

    t, acc, gyro, rows = walk_rows(duration=60.0)  # 3000 rows
    write_csv(tmp_path / "a.csv", ["t_s", "ax", "ay", "az", "gx", "gy", "gz"], rows.tolist())
    monkeypatch.setattr(ing, "BLOCK_ROWS", 256)
    with pytest.raises(ing.TooLongError, match="more than 1000 samples") as err:
        ing.ingest_samples(spec("a.csv"), tmp_path, tmp_path / "out" / "x.parquet", P, max_samples=1000)
    assert 1000 < err.value.n_samples <= 1000 + 256
    assert not (tmp_path / "out" / "x.parquet").exists()


def test_tsv_gz_by_index_units_and_preamble(tmp_path):
    t, acc, gyro, _ = walk_rows()
    lines = ["Acquisition frequency: 50 Hz", "\t".join(["counter", "a1", "a2", "a3", "w1", "w2", "w3"])]
    for i in range(len(t)):
        vals = [i] + list(acc[i] / G0) + list(np.degrees(gyro[i]))
        lines.append("\t".join(f"{v:.9g}" for v in vals))
    with gzip.open(tmp_path / "b.txt.gz", "wt") as fh:
        fh.write("\n".join(lines) + "\n")
    s = spec("b.txt.gz", delimiter="\t", skip_rows=1, has_header=True, time_column="0", time_unit="samples",
             sample_rate_hz=50.0, acc_columns=("1", "2", "3"), acc_unit="g", gyro_columns=("w1", "W2", "w3"),
             gyro_unit="deg/s")
    info, (t2, acc2, gyro2) = ingest(tmp_path, s)
    np.testing.assert_allclose(t2, np.arange(len(t)) / 50.0)
    np.testing.assert_allclose(acc2, acc, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(gyro2, gyro, rtol=1e-7, atol=1e-8)


def test_sample_rate_that_contradicts_the_preamble_fails_with_the_fix(tmp_path):
    """N8: sample_rate_hz 25 for a counter file whose preamble says 50 Hz put every time 2x off, silently."""
    t, acc, gyro, _ = walk_rows()
    lines = ["Acquisition frequency: 50 Hz", "counter\tax\tay\taz"]
    lines += ["\t".join(f"{v:.9g}" for v in [i, *acc[i]]) for i in range(len(t))]
    (tmp_path / "b.txt").write_text("\n".join(lines) + "\n")
    kw = dict(delimiter="\t", skip_rows=1, has_header=True, time_column="counter", time_unit="samples",
              gyro_columns=())
    with pytest.raises(DataError, match="sample_rate_hz is 25 but the file's preamble says 'Acquisition frequency: "
                                        "50 Hz'; set sample_rate_hz = 50"):
        ingest(tmp_path, spec("b.txt", sample_rate_hz=25.0, **kw))
    info, (t2, _, _) = ingest(tmp_path, spec("b.txt", sample_rate_hz=50.0, **kw))
    assert t2[-1] == pytest.approx((len(t) - 1) / 50.0)


def test_parquet_and_ns_stamps_keep_the_recording_clock(tmp_path):
    t, acc, _, _ = walk_rows()
    t_ns = (263239144953734 + t * 1e9).astype(np.int64)
    pd.DataFrame({"ts": t_ns, "x": acc[:, 0], "y": acc[:, 1], "z": acc[:, 2]}).to_parquet(tmp_path / "c.parquet")
    s = spec("c.parquet", time_column="ts", time_unit="ns", acc_columns=("x", "y", "z"), gyro_columns=())
    info, (t2, _, gyro2) = ingest(tmp_path, s)
    assert gyro2 is None and not info.has_gyro
    assert t2[0] == pytest.approx(263239.144953734, abs=1e-6)  # not shifted to 0 (DESIGN §2)


def test_no_time_column_uses_index_over_rate(tmp_path):
    _, acc, _, _ = walk_rows()
    write_csv(tmp_path / "d.csv", None, (acc / 9.80665e-3).round(1).tolist())
    s = spec("d.csv", time_column=None, time_unit=None, sample_rate_hz=26.0, acc_columns=("0", "1", "2"),
             acc_unit="mg", gyro_columns=())
    info, (t2, acc2, _) = ingest(tmp_path, s)
    assert t2[1] == pytest.approx(1 / 26) and info.fs_hz == pytest.approx(26)
    np.testing.assert_allclose(acc2, acc, atol=1e-3)


def test_event_style_log_drops_empty_rows_with_warning(tmp_path):
    _, _, _, rows = walk_rows()
    text = ["t_s,ax,ay,az,gx,gy,gz"]
    for i, r in enumerate(rows):
        text.append(",".join(f"{v:.6f}" for v in r))
        if i % 3 == 0:
            text.append(f"{r[0] + 0.001:.6f},,,,,,")
    (tmp_path / "e.csv").write_text("\n".join(text) + "\n")
    info, _ = ingest(tmp_path, spec("e.csv"))
    assert info.n_samples == len(rows)
    assert any("rows without accelerometer values" in w for w in info.warnings)


def _sensor_event_log(tmp_path, acc_name="ACC", gyro_name="GYRO", extra=None):
    """An Android-logger layout: ``timestamp_ns,type,x,y,z``, one row per sensor event, the gyro's
    rows 2.5 ms after the accelerometer's (and other sensors' rows, ``extra``, 5 ms after)."""
    t, acc, gyro, _ = walk_rows()
    lines = ["timestamp_ns,type,x,y,z"]
    for i in range(len(t)):
        lines.append(f"{int(round(t[i] * 1e9))},{acc_name}," + ",".join(f"{v:.6f}" for v in acc[i]))
        lines.append(f"{int(round((t[i] + 0.0025) * 1e9))},{gyro_name}," + ",".join(f"{v:.6f}" for v in gyro[i]))
        if extra:
            lines.append(f"{int(round((t[i] + 0.005) * 1e9))},{extra},30.1,-12.0,40.2")
    (tmp_path / "ev.csv").write_text("\n".join(lines) + "\n")
    return t, acc, gyro


def _event_spec(**kw):
    return spec("ev.csv", time_column="timestamp_ns", time_unit="ns", acc_columns=("x", "y", "z"),
                gyro_columns=(), **kw)


@pytest.mark.parametrize("names", [("ACC", "GYRO", None), ("android.sensor.accelerometer", "android.sensor.gyroscope",
                                                           "android.sensor.magnetic_field"), ("1", "4", "2")])
def test_sensor_column_reads_the_accelerometer_rows_and_the_gyro_rows(tmp_path, names):
    """An event-style log with a sensor column: acc from its rows, the gyro from its own rows
    interpolated onto the accelerometer's stamps, other sensors ignored; all said in warnings."""
    t, acc, gyro = _sensor_event_log(tmp_path, *names)
    info, (t2, acc2, gyro2) = ingest(tmp_path, _event_spec(sensor_column="type"))
    assert info.n_samples == len(t)
    np.testing.assert_allclose(t2, t, atol=1e-9)
    np.testing.assert_allclose(acc2, acc, rtol=1e-5, atol=1e-5)
    assert gyro2 is not None
    # the gyro is interpolated 2.5 ms back: within the walk signal's change over 2.5 ms
    np.testing.assert_allclose(gyro2[1:], gyro[1:], atol=0.05)
    assert any("event-style log: accelerometer rows type" in w and repr(names[0]) in w for w in info.warnings)
    if names[2]:
        assert any(f"ignored: {names[2]!r}" in w for w in info.warnings)


def test_sensor_values_can_be_named_and_a_wrong_one_lists_the_values(tmp_path):
    _sensor_event_log(tmp_path, "S1", "S2")
    with pytest.raises(DataError, match="names an accelerometer.*'S1'.*set acc_sensor"):
        ingest(tmp_path, _event_spec(sensor_column="type"))
    info, (_, _, gyro2) = ingest(tmp_path, _event_spec(sensor_column="type", acc_sensor="s1", gyro_sensor="S2"))
    assert gyro2 is not None and info.n_samples == 500
    with pytest.raises(DataError, match="no row has type = 'S3'.*'S1' \\(500 rows\\)"):
        ingest(tmp_path, _event_spec(sensor_column="type", acc_sensor="S3"))


def test_an_undeclared_sensor_column_fails_instead_of_reading_gyro_rows_as_acceleration(tmp_path):
    """Before: the gyro's rows became accelerometer samples (median norm half of g, 'gaps'), silently."""
    _sensor_event_log(tmp_path)
    with pytest.raises(DataError, match="column 'type' says which sensor each row is from.*set sensor_column = type"):
        ingest(tmp_path, _event_spec())


def test_interleaved_rows_without_a_sensor_column_fail(tmp_path):
    """Rows that alternate between |a| near g and near 0 are two sensors, whatever the columns say."""
    t, acc, gyro, _ = walk_rows()
    rows = []
    for i in range(len(t)):
        rows.append([t[i], *acc[i]])
        rows.append([t[i] + 0.0025, *gyro[i]])
    write_csv(tmp_path / "mix.csv", ["t_s", "ax", "ay", "az"], rows)
    with pytest.raises(DataError, match="interleaved with the accelerometer's.*sensor_column"):
        ingest(tmp_path, spec("mix.csv", gyro_columns=()))


def test_free_fall_of_a_run_at_25_hz_is_not_taken_for_interleaved_rows(tmp_path):
    """A running trunk at 25 Hz: |a| near 0 in each flight (2 of every 9 samples), 22 % of rows switch."""
    t = np.arange(0, 20, 0.04)
    flight = (np.arange(t.size) % 9) < 2
    acc = np.column_stack([0.3 * np.sin(t), 0.2 * np.cos(t), np.where(flight, 0.5, 2.2 * G0)])
    write_csv(tmp_path / "run.csv", ["t_s", "ax", "ay", "az"], np.column_stack([t, acc]).tolist())
    info, _ = ingest(tmp_path, spec("run.csv", gyro_columns=()))
    assert info.n_samples == t.size


def test_a_text_label_column_is_not_taken_for_a_sensor_column(tmp_path):
    t, acc, gyro, _ = walk_rows()
    lines = ["t_s,label,ax,ay,az"] + [f"{t[i]:.4f},{'walking' if i % 2 else 'standing'}," +
                                       ",".join(f"{v:.6f}" for v in acc[i]) for i in range(len(t))]
    (tmp_path / "lab.csv").write_text("\n".join(lines) + "\n")
    info, _ = ingest(tmp_path, spec("lab.csv", gyro_columns=()))
    assert info.n_samples == len(t)


def test_few_out_of_order_and_duplicate_stamps_are_repaired_with_warning(tmp_path):
    _, _, _, rows = walk_rows(duration=40)
    rows = rows.copy()
    rows[[100, 101]] = rows[[101, 100]]
    rows = np.vstack([rows, rows[200:201]])
    write_csv(tmp_path / "f.csv", ["t_s", "ax", "ay", "az", "gx", "gy", "gz"], rows.tolist())
    info, (t2, _, _) = ingest(tmp_path, spec("f.csv"))
    assert np.all(np.diff(t2) > 0) and info.n_samples == len(rows) - 1
    assert any("out-of-order time stamps" in w for w in info.warnings)
    assert any("dropped 1 repeated rows (the same stamp and values)" in w for w in info.warnings)


def test_gaps_are_reported(tmp_path):
    _, _, _, rows = walk_rows(duration=20)
    rows = np.delete(rows, np.s_[300:350], axis=0)
    write_csv(tmp_path / "g.csv", ["t_s", "ax", "ay", "az", "gx", "gy", "gz"], rows.tolist())
    info, _ = ingest(tmp_path, spec("g.csv"))
    assert info.n_gaps == 1 and any("gap" in w for w in info.warnings)


@pytest.mark.parametrize("case, match", [
    ("empty", "is empty"),
    ("header_only", "no data rows"),
    ("missing_file", "does not exist"),
    ("corrupt_gz", "not a readable gzip archive|reading failed|cannot be read"),
    ("wrong_delimiter", "not found|delimiter"),
    ("missing_column", "acc column 'az' not found"),
    ("index_out_of_range", "index 9 is out of range"),
    ("non_numeric", "not numeric"),
    ("nan", "NaN"),
    ("inf", "infinite"),
    ("backwards", "go backwards"),
    ("all_duplicates", "share their time stamp with the row before.*rounded coarser than the samples"),
    ("norm_near_1", "look like g"),
    ("mg_as_g", "look like mg"),
    ("gyro_deg_as_rad", "deg/s"),
    ("too_short", "long; at least"),
    ("constant_time", "all time stamps are equal|share their time stamp"),
])
def test_bad_input_fails_with_a_specific_message(tmp_path, case, match):
    _, _, _, rows = walk_rows()
    header = ["t_s", "ax", "ay", "az", "gx", "gy", "gz"]
    s = spec("bad.csv")
    path = tmp_path / "bad.csv"
    if case == "empty":
        path.write_text("")
    elif case == "header_only":
        path.write_text(",".join(header) + "\n")
    elif case == "missing_file":
        s = spec("nothere.csv")
    elif case == "corrupt_gz":
        (tmp_path / "bad.csv.gz").write_bytes(b"\x1f\x8b\x08\x00garbage-not-gzip" * 10)
        s = spec("bad.csv.gz")
    elif case == "wrong_delimiter":
        write_csv(path, header, rows.tolist(), delimiter=";")
        s = spec("bad.csv", delimiter=",")
    elif case == "missing_column":
        write_csv(path, header[:3] + ["zz"] + header[4:], rows.tolist())
    elif case == "index_out_of_range":
        write_csv(path, header, rows.tolist())
        s = spec("bad.csv", acc_columns=("1", "2", "9"))
    elif case == "non_numeric":
        r = rows.astype(object)
        r[5, 2] = "n/a?"
        write_csv(path, header, r.tolist())
    elif case in ("nan", "inf"):
        r = rows.copy()
        r[7::20, 1] = np.nan if case == "nan" else np.inf  # 5 % of the rows (a few are dropped samples)
        write_csv(path, header, [["nan" if np.isnan(v) else ("inf" if np.isinf(v) else v) for v in x] for x in r])
    elif case == "backwards":
        write_csv(path, header, rows[::-1].tolist())
    elif case == "all_duplicates":
        r = rows.copy()
        r[:, 0] = np.floor(r[:, 0])
        write_csv(path, header, r.tolist())
    elif case == "norm_near_1":
        r = rows.copy()
        r[:, 1:4] /= G0
        write_csv(path, header, r.tolist())
    elif case == "mg_as_g":
        r = rows.copy()
        r[:, 1:4] /= 9.80665e-3
        write_csv(path, header, r.tolist())
        s = spec("bad.csv", acc_unit="g")
    elif case == "gyro_deg_as_rad":
        r = rows.copy()
        r[:, 4:7] = 200 * np.sin(r[:, :1])
        write_csv(path, header, r.tolist())
    elif case == "too_short":
        write_csv(path, header, rows[:60].tolist())
    elif case == "constant_time":
        r = rows.copy()
        r[:, 0] = 5.0
        write_csv(path, header, r.tolist())
    with pytest.raises(DataError, match=match):
        ingest(tmp_path, s)


def test_nan_message_names_row(tmp_path):
    _, _, _, rows = walk_rows()
    r = rows.astype(object)
    r[7::20, 1] = "nan"
    write_csv(tmp_path / "n.csv", ["t_s", "ax", "ay", "az", "gx", "gy", "gz"], r.tolist())
    with pytest.raises(DataError, match=r"\(ax \d+ \(first at data row 8\)\)"):
        ingest(tmp_path, spec("n.csv"))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    unit=st.sampled_from([("m/s^2", 1.0), ("g", G0), ("mg", G0 * 1e-3)]),
    time_unit=st.sampled_from([("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9)]),
    fs=st.floats(min_value=20, max_value=400),
    delimiter=st.sampled_from([",", ";", "\t"]),
    seed=st.integers(0, 2**16),
)
def test_round_trip_any_units(tmp_path_factory, unit, time_unit, fs, delimiter, seed):
    """Whatever the units and delimiter, ingest gives back the SI values written."""
    tmp = tmp_path_factory.mktemp("rt")
    t, acc, gyro = walk_signal(5.0, fs, seed)
    acc_unit, acc_f = unit
    t_unit, t_f = time_unit
    stamps = np.round(t / t_f * 1e3) / 1e3 + 1000  # distinct at any rate and unit
    rows = np.column_stack([stamps, acc / acc_f, gyro])
    write_csv(tmp / "r.csv", ["t", "ax", "ay", "az", "gx", "gy", "gz"], [[repr(float(v)) for v in r] for r in rows],
              delimiter=delimiter)
    s = spec("r.csv", time_column="t", time_unit=t_unit, acc_unit=acc_unit, delimiter=delimiter)
    info, (t2, acc2, gyro2) = ingest(tmp, s)
    np.testing.assert_allclose(acc2, acc, rtol=F32_RTOL, atol=1e-12)
    np.testing.assert_allclose(t2, stamps * t_f, rtol=1e-12)
    assert info.n_samples == len(t)
