"""The corpus tests/data/real_shapes/: files in the shapes real apps and loggers write.

Each file's expected `init` draft is what the generator (make_shapes.py) put in it: the
columns, units, reading options and the notes that a guess must carry; then `check` must read
every file with that draft unchanged. The corpus runs in CI against the newest pandas, numpy
and DuckDB that pip resolves.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from pipeline.checks import check_data_folder
from pipeline.cli import app
from pipeline.manifest import read_manifest

CORPUS = Path(__file__).resolve().parent / "data" / "real_shapes"
LIN = ",".join(f"Linear Acceleration {a} (m/s^2)" for a in "xyz")

#: recording_id -> expected draft (columns of recordings.csv) and words its notes must contain
EXPECTED = {
    "event_style": ({"delimiter": "semicolon", "time_column": "time", "time_unit": "ms",
                     "acc_columns": "m_accG_x,m_accG_y,m_accG_z", "acc_unit": "m/s^2",
                     "gyro_columns": "m_rotTate_beta,m_rotTate_gamma,m_rotTate_alpha", "gyro_unit": "deg/s"},
                    ["event-style", "without gravity in m_acc_x"]),
    "phyphox_acc": ({"delimiter": "comma", "time_column": "Time (s)", "time_unit": "s",
                     "acc_columns": ",".join(f"Acceleration {a} (m/s^2)" for a in "xyz"), "acc_unit": "m/s^2"},
                    []),
    "phyphox_linear": ({"time_column": "Time (s)", "time_unit": "s", "acc_columns": LIN, "acc_unit": "m/s^2"},
                       ["without gravity", "gravity-free"]),
    "phyphox_linear_standing": ({"acc_columns": LIN, "acc_unit": "m/s^2"}, ["gravity-free"]),
    "android_ns": ({"delimiter": "comma", "has_header": "no", "time_column": "0", "time_unit": "ns",
                    "acc_columns": "2,3,4", "acc_unit": "m/s^2"}, ["by magnitude only"]),
    "xsens_synthetic": ({"delimiter": "tab", "skip_rows": "1", "has_header": "yes", "time_column": "PacketCounter",
                  "time_unit": "samples", "sample_rate_hz": "100.0", "acc_columns": "Acc_X,Acc_Y,Acc_Z",
                  "acc_unit": "m/s^2", "gyro_columns": "Gyr_X,Gyr_Y,Gyr_Z", "gyro_unit": "rad/s"},
                 ["from the preamble", "rad/s is a guess"]),
    "decimal_comma": ({"delimiter": "semicolon", "decimal": ",", "time_column": "Zeit", "time_unit": "s",
                       "acc_columns": "acc_x,acc_y,acc_z", "acc_unit": "g", "gyro_columns": "gyro_x,gyro_y,gyro_z",
                       "gyro_unit": "deg/s"}, ["decimal comma"]),
    "bom": ({"time_column": "timestamp_s", "time_unit": "s", "acc_columns": "ax,ay,az", "acc_unit": "m/s^2",
             "gyro_columns": "gx,gy,gz", "gyro_unit": "rad/s"}, []),
    "latin1": ({"delimiter": "semicolon", "encoding": "latin-1", "time_column": "Zeit (s)", "time_unit": "s",
                "acc_columns": ",".join(f"Beschleunigung {a} (m/s²)" for a in "xyz"), "acc_unit": "m/s^2",
                "gyro_columns": ",".join(f"Drehrate {a} (°/s)" for a in "xyz"), "gyro_unit": "deg/s"},
               ["latin-1 is a guess", "by magnitude only"]),
    "utf16": ({"delimiter": "tab", "encoding": "utf-16", "time_column": "time_ms", "time_unit": "ms",
               "acc_columns": "acc_x,acc_y,acc_z", "acc_unit": "m/s^2", "gyro_columns": "gyr_x,gyr_y,gyr_z",
               "gyro_unit": "rad/s"}, []),
}

#: recording_id -> words the `check` line must contain (every file reads with the draft as written)
CHECK_WORDS = {
    "event_style": ["event-style", "interpolated onto the accelerometer", "dropped"],
    "phyphox_linear": ["without gravity", "gravity_free"],
    "phyphox_linear_standing": ["without gravity"],
    "xsens_synthetic": ["unwrapped 1 wrap-around(s) of a 16-bit time counter", "1 gap in the time stamps"],
}


@pytest.fixture(scope="module")
def drafted(tmp_path_factory):
    folder = tmp_path_factory.mktemp("shapes")
    shutil.copytree(CORPUS / "files", folder, dirs_exist_ok=True)
    result = CliRunner().invoke(app, ["init", str(folder)])
    assert result.exit_code == 0, result.output
    draft = pd.read_csv(folder / "recordings.csv", dtype=str, keep_default_na=False).set_index("recording_id")
    return folder, draft


@pytest.mark.parametrize("rid", sorted(EXPECTED))
def test_init_drafts_each_shape(drafted, rid):
    _, draft = drafted
    expected, notes = EXPECTED[rid]
    row = draft.loc[rid]
    for column, value in expected.items():
        assert row[column] == value, f"{rid}.{column}: {row[column]!r} != {value!r} (notes: {row['notes']})"
    for word in notes:
        assert word in row["notes"], f"{rid}: {word!r} missing from notes {row['notes']!r}"
    for column in ("decimal", "encoding", "gyro_columns"):  # nothing invented where the file has none
        if column not in expected:
            assert row[column] == "", f"{rid}.{column} = {row[column]!r}"


def test_check_reads_every_shape_with_the_draft_unchanged(drafted):
    folder, draft = drafted
    lines, n_errors = check_data_folder(folder)
    text = "\n".join(lines)
    assert n_errors == 0, text
    assert lines[-1] == f"{len(EXPECTED)} recordings: {len(EXPECTED)} ok, 0 with errors"
    for rid, words in CHECK_WORDS.items():
        line = next(ln for ln in lines if ln.startswith(f"ok     {rid}:"))
        for word in words:
            assert word in line, f"{rid}: {word!r} not in {line!r}"
    clean = set(EXPECTED) - set(CHECK_WORDS)
    for rid in clean:  # files without a fault get no warning at all
        line = next(ln for ln in lines if ln.startswith(f"ok     {rid}:"))
        assert "warnings" not in line or rid == "latin1", line


@pytest.mark.slow  # an end-to-end run of its own (3-4 s)
def test_gravity_free_flag_reaches_the_recordings_table(drafted, tmp_path):
    folder, _ = drafted
    sub = tmp_path / "lin"
    sub.mkdir()
    for name in ("phyphox_linear_standing.csv", "bom.csv"):
        shutil.copy(folder / name, sub / name)
    draft = pd.read_csv(folder / "recordings.csv", dtype=str, keep_default_na=False)
    draft[draft["recording_id"].isin(["phyphox_linear_standing", "bom"])].to_csv(sub / "recordings.csv", index=False)
    result = CliRunner().invoke(app, ["run", str(sub), "--out", str(tmp_path / "out"), "--quiet"])
    assert result.exit_code == 0, result.output
    import duckdb

    with duckdb.connect(str(tmp_path / "out" / "results.duckdb"), read_only=True) as con:
        rows = dict(con.execute("select recording_id, gravity_free from recordings where status = 'ok'").fetchall())
    assert rows == {"phyphox_linear_standing": True, "bom": False}


@pytest.mark.parametrize("kind", ["excel_csv", "excel_xlsx"])
def test_excel_saved_manifests_read_like_the_csv(tmp_path, kind):
    folder = tmp_path / kind
    shutil.copytree(CORPUS / kind, folder)
    shutil.copytree(CORPUS / "files", folder / "files")
    manifest = read_manifest(folder)
    assert [s.recording_id for s in manifest.recordings] == ["bom", "utf16"]
    assert all(s.ok for s in manifest.recordings), [s.errors for s in manifest.recordings]
    bom = manifest.recordings[0]
    assert bom.true_steps == 20 and bom.acc_columns == ("ax", "ay", "az") and bom.row == 2
    assert manifest.recordings[1].acc_unit == "m/s^2" and manifest.recordings[1].true_steps is None
    lines, n_errors = check_data_folder(folder)
    assert n_errors == 0 and lines[-1] == "2 recordings: 2 ok, 0 with errors", lines
