"""`init` on real-world layouts (new-user findings F5, F8, F12): alpha/beta/gamma gyro columns in
the W3C DeviceMotion order (as data/manifests/make_manifests.py maps trundlewheel), symlinked
folders followed, phyphox Linear Accelerometer named gravity-free."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from helpers import walk_signal, write_csv

from pipeline.sniff import sniff_folder


def _trundle_like(path: Path) -> None:
    t, acc, gyro = walk_signal(20.0, 50.0, 0)
    head = ["time", "m_accG_x", "m_accG_y", "m_accG_z", "m_rotTate_alpha", "m_rotTate_beta", "m_rotTate_gamma"]
    rows = np.column_stack([t * 1000, acc, np.degrees(gyro[:, [2, 0, 1]])])  # alpha = about z
    write_csv(path, head, [[f"{v:.5f}" for v in r] for r in rows], delimiter=";")


def test_alpha_beta_gamma_gyro_is_ordered_like_make_manifests(tmp_path):
    _trundle_like(tmp_path / "walk.csv")
    [row] = sniff_folder(tmp_path)
    make_manifests = Path(__file__).parents[1] / "data" / "manifests" / "make_manifests.py"
    ordered = "m_rotTate_beta,m_rotTate_gamma,m_rotTate_alpha"
    assert row["gyro_columns"] == ordered and f'"gyro_columns": "{ordered}"' in make_manifests.read_text()
    assert "W3C DeviceMotion order (beta = rate about x, gamma about y, alpha about z)" in str(row["notes"])


def test_init_follows_a_symlinked_folder_with_a_loop_guard(tmp_path):
    raw = tmp_path / "elsewhere" / "walks" / "w1"
    _trundle_like(raw / "walk.csv")
    (raw / "back").symlink_to(tmp_path / "elsewhere", target_is_directory=True)  # a loop
    data = tmp_path / "mine"
    data.mkdir()
    (data / "raw").symlink_to(tmp_path / "elsewhere" / "walks", target_is_directory=True)
    rows = sniff_folder(data)
    assert [r["path"] for r in rows] == ["raw/w1/walk.csv"]
    assert re.fullmatch(r"m_accG_x,m_accG_y,m_accG_z", str(rows[0]["acc_columns"]))


def test_phyphox_linear_accelerometer_is_named_gravity_free_not_g(tmp_path):
    rng = np.random.default_rng(3)
    t = np.arange(0, 20, 0.01)
    lin = np.column_stack([0.6 * np.sin(2 * np.pi * t), 0.7 * np.cos(2 * np.pi * t), 0.3 + rng.normal(0, 0.2, t.size)])
    head = ["Time (s)", "Linear Acceleration x (m/s^2)", "Linear Acceleration y (m/s^2)", "Linear Acceleration z (m/s^2)"]
    write_csv(tmp_path / "walk1" / "Linear Accelerometer.csv", head, np.column_stack([t, lin + 0.5]).tolist())
    [row] = sniff_folder(tmp_path)
    assert "look like g" not in str(row["notes"])
    assert "hold acceleration without gravity" in str(row["notes"]) and row["acc_unit"] == "m/s^2"


def _phyphox_folder(folder: Path, seconds: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """A phyphox-style export (one CSV per sensor, "Time (s)"): a walk that turns left at 0.5 rad/s
    for 6 s; returns the gyro's own stamps and rates."""
    t, acc, gyro = walk_signal(seconds, 100.0, 4)
    gyro[(t > 10) & (t < 16), 2] += 0.5
    write_csv(folder / "Accelerometer.csv", ["Time (s)", "Acceleration x (m/s^2)", "Acceleration y (m/s^2)",
                                             "Acceleration z (m/s^2)"], np.column_stack([t, acc]).tolist())
    tg = t[::2] + 0.003  # its own stamps, on the same clock
    write_csv(folder / "Gyroscope.csv", ["Time (s)", "Gyroscope x (rad/s)", "Gyroscope y (rad/s)",
                                         "Gyroscope z (rad/s)"], np.column_stack([tg, gyro[::2]]).tolist())
    lin = acc - acc.mean(axis=0)
    write_csv(folder / "Linear Accelerometer.csv", ["Time (s)", "Linear Acceleration x (m/s^2)",
              "Linear Acceleration y (m/s^2)", "Linear Acceleration z (m/s^2)"], np.column_stack([t, lin]).tolist())
    return tg, gyro[::2]


def test_init_drafts_one_recording_per_phyphox_folder_with_gyro_path(tmp_path):
    from pipeline.checks import check_data_folder
    from pipeline.config import IngestParams
    from pipeline.ingest import ingest_recording, read_arrays
    from pipeline.manifest import read_manifest, write_recordings_csv

    tg, g = _phyphox_folder(tmp_path / "walk1")
    rows = sniff_folder(tmp_path)
    assert len(rows) == 1
    [row] = rows
    assert row["recording_id"] == "walk1" and row["path"] == "walk1/Accelerometer.csv"
    assert row["gyro_path"] == "walk1/Gyroscope.csv" and row["gyro_unit"] == "rad/s"
    assert row["gyro_columns"] == "Gyroscope x (rad/s),Gyroscope y (rad/s),Gyroscope z (rad/s)"
    assert "phyphox export: gyro from Gyroscope.csv (gyro_path)" in str(row["notes"])
    write_recordings_csv(tmp_path / "recordings.csv", rows)
    lines, n_err = check_data_folder(tmp_path)
    assert n_err == 0 and any(ln.startswith("ok     walk1:") and "gyro yes" in ln for ln in lines)
    [spec] = read_manifest(tmp_path).recordings
    info = ingest_recording(spec, tmp_path, tmp_path / "o" / "x.parquet", IngestParams())
    t, _, gyro = read_arrays(tmp_path / "o" / "x.parquet")
    assert info.has_gyro and any("gyro read from walk1/Gyroscope.csv (1500 rows)" in w for w in info.warnings)
    np.testing.assert_allclose(gyro[:, 2], np.interp(t, tg, g[:, 2]), atol=1e-6)
    assert np.trapezoid(gyro[:, 2], t) == pytest.approx(np.trapezoid(g[:, 2], tg), abs=0.05)  # the 3 rad turn


def test_gyro_path_on_another_clock_fails_naming_both_spans(tmp_path):
    from pipeline.checks import check_data_folder
    from pipeline.manifest import write_recordings_csv

    _phyphox_folder(tmp_path / "w")
    [row] = sniff_folder(tmp_path)
    row["time_unit"] = "s"
    g = (tmp_path / "w" / "Gyroscope.csv").read_text().splitlines()
    shifted = [g[0]] + [",".join([str(float(ln.split(",")[0]) + 1000)] + ln.split(",")[1:]) for ln in g[1:]]
    (tmp_path / "w" / "Gyroscope.csv").write_text("\n".join(shifted) + "\n")
    write_recordings_csv(tmp_path / "recordings.csv", [row])
    lines, n_err = check_data_folder(tmp_path)
    assert n_err == 1
    assert any("Gyroscope.csv: the gyro file's clock runs 1000.003–1029.983 s, the accelerometer's 0.000–29.990 s: "
               "gyro_path must be on the same clock" in ln for ln in lines)


def test_a_changed_gyro_file_changes_the_fingerprint(tmp_path):
    from pipeline.state import fingerprint

    (tmp_path / "a.csv").write_text("t,x\n0,1\n")
    (tmp_path / "g.csv").write_text("t,x\n0,1\n")
    fp1 = fingerprint(tmp_path / "a.csv", "m", "c", "v", None, also=(tmp_path / "g.csv",))
    prev = {"fingerprint": {"file_size": fp1.file_size, "file_mtime_ns": fp1.file_mtime_ns,
                            "content_hash": fp1.content_hash}}
    (tmp_path / "g.csv").write_text("t,x\n0,2\n")
    fp2 = fingerprint(tmp_path / "a.csv", "m", "c", "v", prev, also=(tmp_path / "g.csv",))
    assert fp1.content_hash != fp2.content_hash


def test_init_drafts_an_event_style_log_with_its_sensor_column_and_check_reads_it(tmp_path):
    """An Android-logger layout (``timestamp_ns,type,x,y,z``, ACC and GYRO rows interleaved):
    before, init left it out ("no three columns with a norm near gravity") and a hand-written row
    read the gyro's rows as acceleration."""
    from pipeline.checks import check_data_folder
    from pipeline.manifest import write_recordings_csv

    t, acc, gyro = walk_signal(20.0, 100.0, 2)
    lines = ["timestamp_ns,type,x,y,z"]
    for i in range(t.size):
        lines.append(f"{int(t[i] * 1e9) + 36_000_000_000_000},ACC," + ",".join(f"{v:.5f}" for v in acc[i]))
        lines.append(f"{int((t[i] + 0.004) * 1e9) + 36_000_000_000_000},GYRO," + ",".join(f"{v:.5f}" for v in gyro[i]))
    (tmp_path / "log.csv").write_text("\n".join(lines) + "\n")
    [row] = sniff_folder(tmp_path)
    assert row["sensor_column"] == "type" and row["acc_columns"] == "x,y,z" and row["gyro_columns"] == "x,y,z"
    assert row["time_unit"] == "ns" and row["acc_unit"] == "m/s^2" and row["gyro_unit"] == "rad/s"
    assert "column 'type' says which sensor each row is from (accelerometer rows 'ACC', gyro rows 'GYRO')" \
        in str(row["notes"])
    write_recordings_csv(tmp_path / "recordings.csv", [row])
    lines, n_err = check_data_folder(tmp_path)
    assert n_err == 0 and any(ln.startswith("ok     log:") and "2000 samples" in ln and "gyro yes" in ln
                              for ln in lines)


def test_init_drafts_one_recording_per_sensor_logger_folder(tmp_path):
    """Sensor Logger writes every sensor with one header (time,seconds_elapsed,z,y,x): pooled by
    header, the gyro and the gravity-free acceleration hid the total acceleration's gravity and init
    found no sensor file at all."""
    head = ["time", "seconds_elapsed", "z", "y", "x"]
    for k in range(2):
        t, acc, gyro = walk_signal(20.0, 100.0, k)
        ns = (1_765_800_000 + 100 * k + t) * 1e9
        folder = tmp_path / f"walk{k}"
        write_csv(folder / "TotalAcceleration.csv", head, np.column_stack([ns, t, acc[:, ::-1]]).tolist())
        write_csv(folder / "Accelerometer.csv", head,
                  np.column_stack([ns, t, (acc - acc.mean(axis=0))[:, ::-1]]).tolist())
        write_csv(folder / "Gyroscope.csv", head, np.column_stack([ns + 3e6, t, gyro[:, ::-1]]).tolist())
    rows = sorted(sniff_folder(tmp_path), key=lambda r: str(r["recording_id"]))
    assert [r["recording_id"] for r in rows] == ["walk0", "walk1"]
    for k, row in enumerate(rows):
        assert row["path"] == f"walk{k}/TotalAcceleration.csv" and row["gyro_path"] == f"walk{k}/Gyroscope.csv"
        assert row["acc_columns"] == "x,y,z" and row["gyro_columns"] == "x,y,z" and row["time_unit"] == "ns"
        assert "Sensor Logger export" in str(row["notes"]) and "Accelerometer.csv not drafted" in str(row["notes"])


def test_a_gyro_file_shorter_than_the_accelerometer_leaves_the_heading_unknown_there(tmp_path):
    """newuser4 N16: a Gyroscope.csv cut to its first 80 % had its last rate held for the missing
    5.7 s (a U-turn read 168°, closure 7.8 %, closure.reason empty). Now the steps after the gyro's
    end carry heading_gap_s, which sql/080 turns into no closure with the reason."""
    from pipeline.config import IngestParams, load_config
    from pipeline.ingest import ingest_samples
    from pipeline.manifest import read_manifest, write_recordings_csv
    from pipeline.recording import process_recording

    _phyphox_folder(tmp_path / "w")
    g = (tmp_path / "w" / "Gyroscope.csv").read_text().splitlines()
    (tmp_path / "w" / "Gyroscope.csv").write_text("\n".join(g[: int(0.8 * len(g))]) + "\n")
    [row] = sniff_folder(tmp_path)
    write_recordings_csv(tmp_path / "recordings.csv", [row])
    [spec] = read_manifest(tmp_path).recordings
    info, smp = ingest_samples(spec, tmp_path, tmp_path / "o" / "x.parquet", IngestParams())
    [(g1, missing)] = info.gyro_missing_s
    assert g1 == pytest.approx(23.98, abs=0.03) and missing == pytest.approx(6.0, abs=0.05)
    assert any("the heading there is unknown" in w for w in info.warnings)
    tables, _ = process_recording(smp.t_s, smp.acc, smp.gyro, info.fs_hz, spec, load_config(), ingest=info)
    steps = tables["steps"]
    marked = steps[steps["heading_gap_s"].notna()]
    assert len(marked) == 1 and marked["t_start_s"].iloc[0] > g1
    assert (steps.loc[steps["t_start_s"] < g1, "heading_gap_s"].isna()).all()


def test_init_reads_unit_suffixed_names_iso_stamps_and_a_headerless_gyro(tmp_path):
    """newuser4 N7/N8: `ax_g` columns were left out ('not a sensor file?'), ISO stamps gave 'no time
    column found', and a headerless board log's gyro columns were dropped without a note."""
    import datetime as dt

    t, acc, gyro = walk_signal(20.0, 50.0, 1)
    t0 = dt.datetime(2026, 12, 1, 10, tzinfo=dt.UTC)
    iso = [(t0 + dt.timedelta(seconds=float(x))).strftime("%Y-%m-%dT%H:%M:%S.%fZ") for x in t]
    lines = ["time,ax_g,ay_g,az_g"] + [f"{s}," + ",".join(f"{v / 9.80665:.5f}" for v in a) for s, a in zip(iso, acc, strict=True)]
    (tmp_path / "a" / "w.csv").parent.mkdir()
    (tmp_path / "a" / "w.csv").write_text("\n".join(lines) + "\n")
    write_csv(tmp_path / "b" / "board.csv", None,
              [[f"{x:.0f}"] + [f"{v * 1000 / 9.80665:.3f}" for v in a] + [f"{np.degrees(v):.3f}" for v in g]
               for x, a, g in zip(t * 1e9, acc, gyro, strict=True)])
    [row] = sniff_folder(tmp_path / "a")
    assert (row["time_column"], row["time_unit"], row["acc_columns"], row["acc_unit"]) == \
        ("time", "iso", "ax_g,ay_g,az_g", "g")
    [row] = sniff_folder(tmp_path / "b")
    assert (row["acc_columns"], row["acc_unit"], row["gyro_columns"]) == ("1,2,3", "mg", "4,5,6")
    assert "gyro_columns 4,5,6 chosen by position only" in str(row["notes"])


def test_a_phyphox_folder_of_linear_acceleration_and_gyro_is_one_recording(tmp_path):
    _phyphox_folder(tmp_path / "w")
    (tmp_path / "w" / "Accelerometer.csv").unlink()
    [row] = sniff_folder(tmp_path)
    assert row["recording_id"] == "w" and row["path"] == "w/Linear Accelerometer.csv"
    assert row["gyro_path"] == "w/Gyroscope.csv" and "without gravity" in str(row["notes"])


def test_files_of_one_header_whose_gyro_is_in_another_unit_are_named_one_by_one(tmp_path):
    """newuser5 N12: one app's export header, two devices: some files in rad/s, some in deg/s; init
    drafted every file deg/s and said nothing about the gyro (the acc unit had a per-file note).
    Each file's own rows are checked against the turning of gravity, as ingest checks them."""
    import pandas as pd
    from conftest import shared_set

    src = shared_set("ipol-gait") / "GaitData"
    for trial, deg in (("1-4", False), ("1-5", True), ("2-1", True)):
        df = pd.read_csv(src / f"{trial}_lb.txt", sep="\t", skiprows=1)
        gyro = df[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy() * (180 / np.pi if deg else 1.0)
        rows = np.column_stack([df["PacketCounter"].to_numpy() / 100.0, df[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy(), gyro])
        write_csv(tmp_path / f"w{trial}.csv", ["t_s", "ax", "ay", "az", "gx", "gy", "gz"],
                  [[f"{v:.6f}" for v in r] for r in rows])
    rows = {r["path"]: r for r in sniff_folder(tmp_path)}
    assert {r["gyro_unit"] for r in rows.values()} == {"deg/s"}  # one unit per header, as before
    note = str(rows["w1-4.csv"]["notes"])
    assert re.search(r"this file's gyro looks like rad/s: with gyro_unit deg/s it turns 0\.0\d+ times as fast as "
                     r"the accelerometer sees gravity turn .*the 3 files with this header are drafted deg/s: set "
                     r"gyro_unit = rad/s on this file's row", note), note
    assert "gyro looks like" not in str(rows["w1-5.csv"]["notes"]) + str(rows["w2-1.csv"]["notes"])
