"""recordings.csv / segments.csv / events.csv validation: every problem names file, row, column."""
from __future__ import annotations

import pandas as pd
import pytest
from helpers import recording_row, write_manifest, write_walk

from pipeline.errors import ManifestError
from pipeline.manifest import check_relative_path, read_manifest


def test_valid_manifest(tmp_path):
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv", walked_distance_m="20", true_steps="30")])
    m = read_manifest(tmp_path)
    (spec,) = m.recordings
    assert spec.ok and spec.walked_distance_m == 20 and spec.true_steps == 30
    assert spec.acc_columns == ("ax", "ay", "az") and spec.acc_factor == 1.0


def test_missing_recordings_csv_points_to_init(tmp_path):
    with pytest.raises(ManifestError, match="pdr-batch init"):
        read_manifest(tmp_path)


def test_missing_required_column(tmp_path):
    (tmp_path / "recordings.csv").write_text("name,file\na,a.csv\n")
    with pytest.raises(ManifestError, match="missing required column"):
        read_manifest(tmp_path)


def test_duplicate_ids_fail_once_with_every_row(tmp_path):
    """F20: one failed recording per duplicated id (the tables keyed by recording_id stay unique)."""
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv"), recording_row("a", "a.csv"), recording_row("b", "a.csv")])
    m = read_manifest(tmp_path)
    errs = {(s.recording_id, s.row): s.errors for s in m.recordings}
    assert list(errs) == [("a", 2), ("b", 4)]
    assert errs[("a", 2)] == ("recordings.csv, row 2, column recording_id: duplicate recording_id 'a' (rows 2, 3); "
                              "ids must be unique, rename one",)
    assert not errs[("b", 4)]


@pytest.mark.parametrize("path", ["../outside.csv", "/etc/passwd", "sub/../../x.csv"])
def test_path_outside_data_folder_is_refused(tmp_path, path):
    write_manifest(tmp_path, [recording_row("a", path)])
    (spec,) = read_manifest(tmp_path).recordings
    assert not spec.ok
    assert "column path" in spec.errors[0] and ("outside" in spec.errors[0] or "absolute" in spec.errors[0])


def test_symlink_inside_data_folder_is_followed(tmp_path):
    raw = tmp_path / "elsewhere"
    write_walk(raw / "a.csv")
    data = tmp_path / "data"
    data.mkdir()
    (data / "raw").symlink_to(raw)
    write_manifest(data, [recording_row("a", "raw/a.csv")])
    assert read_manifest(data).recordings[0].ok
    assert check_relative_path("raw/./a.csv") == "raw/a.csv"


def test_row_problems_name_row_and_column(tmp_path):
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [
        recording_row("a", "a.csv", acc_unit="furlongs"),
        recording_row("b", "a.csv", acc_columns="ax,ay"),
        recording_row("c", "missing.csv"),
        recording_row("d", "a.csv", time_column="", sample_rate_hz=""),
        recording_row("e", "a.csv", walked_distance_m="twenty"),
        recording_row("f", "a.csv", split="validation"),
    ])
    errs = {s.recording_id: " ".join(s.errors) for s in read_manifest(tmp_path).recordings}
    assert "row 2, column acc_unit" in errs["a"] and "m/s^2" in errs["a"]
    assert "row 3, column acc_columns" in errs["b"] and "exactly three" in errs["b"]
    assert "row 4, column path" in errs["c"] and "does not exist" in errs["c"]
    assert "row 5, column sample_rate_hz" in errs["d"]
    assert "row 6, column walked_distance_m" in errs["e"] and "not a number" in errs["e"]
    assert "row 7, column split" in errs["f"]


def test_segments_and_events(tmp_path):
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv")])
    (tmp_path / "segments.csv").write_text(
        "recording_id,segment_id,start_s,end_s,label,walked_distance_m,true_steps\n"
        "a,walk,1,10,walking,12.5,18\n"
        "a,bad,5,2,walking,,\n"
        "zz,x,0,1,,,\n")
    (tmp_path / "events.csv").write_text("recording_id,t_s,kind\na,1.5,step\na,1.0,step\na,abc,step\n")
    m = read_manifest(tmp_path)
    (spec,) = m.recordings
    assert [s.segment_id for s in spec.segments] == ["walk"]
    assert spec.events_t_s == (1.0, 1.5)
    text = " ".join(spec.errors)
    assert "segments.csv, row 3, column end_s" in text and "events.csv, row 4, column t_s" in text
    assert any("segments.csv, row 4" in str(p) and "not a recording_id" in str(p) for p in m.problems)


def test_manifest_hash_changes_with_row_and_segments(tmp_path):
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv")])
    h1 = read_manifest(tmp_path).recordings[0].manifest_hash()
    write_manifest(tmp_path, [recording_row("a", "a.csv", subject="S1")])
    h2 = read_manifest(tmp_path).recordings[0].manifest_hash()
    (tmp_path / "segments.csv").write_text("recording_id,segment_id,start_s,end_s\na,s,0,5\n")
    h3 = read_manifest(tmp_path).recordings[0].manifest_hash()
    assert len({h1, h2, h3}) == 3


def test_motion_mode_labels_are_read_in_lower_case(tmp_path):
    """"Walking" typed in a spreadsheet is the mode walking ([classify] pdr_modes), not a class of its own."""
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [{**recording_row("a", "a.csv"), "activity": " Walking "}])
    (tmp_path / "segments.csv").write_text(
        "recording_id,segment_id,start_s,end_s,label,walked_distance_m,true_steps\na,w,1,10,STATIONARY,,\n")
    (spec,) = read_manifest(tmp_path).recordings
    assert spec.activity == "walking"
    assert [s.label for s in spec.segments] == ["stationary"]


def test_group_spellings_that_differ_in_case_become_one_group(tmp_path):
    """Oxford's folder names spell one placement "BackPocket" and "Backpocket": a query grouped by
    placement would split it. The most frequent spelling is kept, with a warning; distinct
    placements are untouched."""
    write_walk(tmp_path / "a.csv")
    rows = [{**recording_row(f"r{i}", "a.csv"), "placement": p, "subject": "Ann"}
            for i, p in enumerate(["BackPocket", "BackPocket", "Backpocket", "InHand"])]
    rows[3]["subject"] = "ann"
    write_manifest(tmp_path, rows)
    m = read_manifest(tmp_path)
    assert [s.placement for s in m.recordings] == ["BackPocket", "BackPocket", "BackPocket", "InHand"]
    assert {s.subject for s in m.recordings} == {"Ann"}
    notes = [str(p) for p in m.problems if p.severity == "warning" and "read the same samples" not in p.message]
    assert notes == [
        "recordings.csv, column subject: 'ann' (row 5) taken as 'Ann' (3 rows): spellings that differ only in case "
        "are one group; write them the same way to silence this",
        "recordings.csv, column placement: 'Backpocket' (row 4) taken as 'BackPocket' (2 rows): spellings that differ "
        "only in case are one group; write them the same way to silence this",
    ]
    assert all(s.ok for s in m.recordings)


def test_misspelt_column_names_fail_with_did_you_mean(tmp_path):
    """F13/F14: gyr_unit, acc_cols were ignored and the defaults used; now they stop the manifest."""
    from pipeline.errors import ManifestError
    from pipeline.manifest import read_manifest

    (tmp_path / "w.csv").write_text("t,ax,ay,az\n")
    (tmp_path / "recordings.csv").write_text(
        "recording_id,path,time_column,time_unit,acc_cols,acc_unit,gyr_unit\nr,w.csv,t,s,\"ax,ay,az\",g,deg/s\n")
    with pytest.raises(ManifestError) as err:
        read_manifest(tmp_path)
    msg = str(err.value)
    assert "unknown column 'acc_cols' (did you mean acc_columns?)" in msg
    assert "unknown column 'gyr_unit' (did you mean gyro_unit?)" in msg and "rename the header" in msg


def test_own_columns_are_noted_with_a_guess_when_somewhat_close(tmp_path):
    from pipeline.manifest import read_manifest

    (tmp_path / "w.csv").write_text("t,ax,ay,az\n")
    (tmp_path / "recordings.csv").write_text(
        "recording_id,path,time_column,time_unit,acc_columns,distance_m,operator\nr,w.csv,t,s,\"ax,ay,az\",10,me\n")
    m = read_manifest(tmp_path)
    [p] = [p for p in m.problems if p.recording_id is None]
    assert p.severity == "warning"
    assert "not used by pdr-batch (ignored): distance_m (did you mean walked_distance_m?), operator" in p.message


def test_returns_to_start_of_recording_and_segments(tmp_path):
    """returns_to_start (yes/no) says whether a walk's PDR closure is an error; a segment's own value
    wins over its recording's, a blank one takes the recording's (segments table), a typo is an error."""
    import pandas as pd

    from pipeline.run import segments_frame

    write_walk(tmp_path / "a.csv")
    cols = "recording_id,path,time_column,time_unit,acc_columns,acc_unit,activity,returns_to_start"
    (tmp_path / "recordings.csv").write_text(f"{cols}\na,a.csv,t_s,s,\"ax,ay,az\",m/s^2,walking,yes\n"
                                             "b,a.csv,t_s,s,\"ax,ay,az\",m/s^2,walking,maybe\n")
    (tmp_path / "segments.csv").write_text(
        "recording_id,segment_id,start_s,end_s,label,walked_distance_m,true_steps,returns_to_start\n"
        "a,out_and_back,1,10,walking,12.5,18,\n"
        "a,one_way,10,15,walking,6,8,no\n"
        "a,loop,15,19,walking,5,7,Yes\n"
        "a,typo,19,20,walking,1,1,sometimes\n")
    m = read_manifest(tmp_path)
    a, b = m.recordings
    assert a.returns_to_start is True
    assert [(s.segment_id, s.returns_to_start) for s in a.segments] == [("out_and_back", None), ("one_way", False),
                                                                         ("loop", True)]
    assert any("segments.csv, row 5, column returns_to_start" in e and "yes/no" in e for e in a.errors)
    assert any("column returns_to_start" in e and "'maybe'" in e for e in b.errors)
    segs = segments_frame(m, pd.DataFrame({"recording_id": [], "t_first_s": [], "duration_s": []}))
    segs = segs[segs["recording_id"] == "a"].set_index("segment_id")["returns_to_start"]
    assert segs.to_dict() == {"out_and_back": True, "one_way": False, "loop": True}


def _xlsx(path, rows):
    openpyxl = pytest.importorskip("openpyxl")
    book = openpyxl.Workbook()
    for row in rows:
        book.active.append(row)
    book.save(path)


def test_xlsx_with_several_empty_header_cells_reads_like_the_csv(tmp_path):
    """N7: two empty header cells (one with a note under it) crashed check with a traceback; they are
    named as pandas names them in a CSV, so the note column is reported and the blank one dropped."""
    write_walk(tmp_path / "a.csv")
    header = ["recording_id", "path", "sample_rate_hz", "acc_columns", "acc_unit", None, None]
    _xlsx(tmp_path / "recordings.xlsx", [header, ["a", "a.csv", 100, "ax,ay,az", "m/s^2", None, "a note"]])
    m = read_manifest(tmp_path)
    assert [s.recording_id for s in m.recordings] == ["a"] and m.recordings[0].ok
    assert [str(p) for p in m.problems] == ["recordings.xlsx, row 1: column(s) not used by pdr-batch (ignored): Unnamed: 6"]


def test_xlsx_with_a_title_row_says_which_columns_it_found(tmp_path):
    _xlsx(tmp_path / "recordings.xlsx", [["My IMU recordings (Dec 2026)"], ["recording_id", "path"], ["a", "a.csv"]])
    with pytest.raises(ManifestError, match=r"missing required column\(s\) recording_id, path \(found: My IMU recordings"):
        read_manifest(tmp_path)



def test_csv_beside_an_xlsx_manifest_says_which_one_is_read(tmp_path):
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv")])
    _xlsx(tmp_path / "recordings.xlsx", [["recording_id", "path"], ["b", "a.csv"]])
    m = read_manifest(tmp_path)
    assert [s.recording_id for s in m.recordings] == ["a"]
    assert [str(p) for p in m.problems] == ["recordings.csv: recordings.xlsx is ignored: recordings.csv is read when "
                                            "both are there (remove or rename the one you do not use)"]


def test_a_label_used_once_and_close_to_another_is_said_to_be_misspelt(tmp_path):
    """N3: a segment label 'walkng' became a class of its own in the classifier, silently."""
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv"), recording_row("b", "a.csv"),
                              {**recording_row("c", "a.csv"), "activity": "runing"}])
    (tmp_path / "segments.csv").write_text(
        "recording_id,segment_id,start_s,end_s,label\na,w1,1,4,walking\na,w2,4,8,walkng\nb,s,1,8,stair climbing\n")
    m = read_manifest(tmp_path)
    warned = {s.recording_id: s.warnings for s in m.recordings}
    assert warned["a"] == ("segments.csv, column label: label 'walkng' (segment 'w2' of 'a') is used nowhere else and "
                           "is close to 'walking' (used 3 times): every label is a motion class of its own, so correct "
                           "it if 'walking' is meant",)
    assert warned["c"] == ("recordings.csv, column activity: label 'runing' ('c') is used nowhere else and is close to "
                           "'running' (a common label): every label is a motion class of its own, so correct it if "
                           "'running' is meant",)
    assert warned["b"] == ()  # 'stair climbing' is used once but close to nothing
    assert all(s.ok for s in m.recordings)


def test_events_of_another_kind_are_one_warning_and_a_decimal_comma_is_named(tmp_path):
    """N14: 33 'heel_strike' rows gave 33 near-identical warnings; '4,59' gave no hint."""
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv")])
    (tmp_path / "events.csv").write_text("recording_id,t_s,kind\n" + "".join(f"a,{1 + i},heel_strike\n" for i in range(3))
                                         + "a,5,step\n")
    (tmp_path / "segments.csv").write_text("recording_id,segment_id,start_s,end_s\na,w,\"4,59\",8\n")
    (spec,) = read_manifest(tmp_path).recordings
    assert spec.events_t_s == (5.0,)
    assert [w for w in spec.warnings if "event kind" in w] == [
        "events.csv, column kind: 'heel_strike' is not a known event kind (only 'step'); 3 rows, 2–4 of 'a' ignored"]
    assert any("'4,59' is not a number (a decimal comma? write it with a point)" in e for e in spec.errors)


def test_sensor_columns_are_read_and_checked(tmp_path):
    write_walk(tmp_path / "a.csv")
    write_walk(tmp_path / "g.csv")
    rows = [
        recording_row("ok", "a.csv", sensor_column="type", acc_sensor="ACC"),
        recording_row("no_column", "a.csv", acc_sensor="ACC"),
        recording_row("no_time", "a.csv", sensor_column="type", time_column="", sample_rate_hz="100"),
        recording_row("with_gyro_path", "a.csv", sensor_column="type", gyro_path="g.csv"),
    ]
    pd.DataFrame(rows).to_csv(tmp_path / "recordings.csv", index=False)
    specs = {s.recording_id: s for s in read_manifest(tmp_path).recordings}
    assert specs["ok"].ok and specs["ok"].sensor_column == "type" and specs["ok"].acc_sensor == "ACC"
    assert specs["ok"].gyro_sensor is None
    assert "column acc_sensor" in " ".join(specs["no_column"].errors)
    assert "sensor_column is empty" in " ".join(specs["no_column"].errors)
    assert "column time_column" in " ".join(specs["no_time"].errors)
    assert "leave gyro_path empty" in " ".join(specs["with_gyro_path"].errors)


def test_a_semicolon_manifest_reads_decimal_commas(tmp_path):
    """German Excel saves CSV with ';' and decimal commas: '5,36' was refused (newuser4 N10)."""
    write_walk(tmp_path / "a.csv")
    (tmp_path / "recordings.csv").write_text(
        "\ufeffrecording_id;path;time_column;time_unit;acc_columns;acc_unit;walked_distance_m\r\n"
        "a;a.csv;t_s;s;ax,ay,az;m/s^2;20,5\r\n", encoding="utf-8")
    (tmp_path / "segments.csv").write_text(
        "recording_id;segment_id;start_s;end_s;label;walked_distance_m\r\na;trial;0,5;9,75;walking;20,5\r\n")
    m = read_manifest(tmp_path)
    (spec,) = m.recordings
    assert spec.ok and spec.walked_distance_m == 20.5 and spec.acc_columns == ("ax", "ay", "az")
    (seg,) = spec.segments
    assert (seg.start_s, seg.end_s, seg.walked_distance_m) == (0.5, 9.75, 20.5)


def test_a_value_past_the_headers_last_column_is_refused_with_its_row(tmp_path):
    """newuser5 N9: a stray comma in the first data row made pandas take the row's first cells as an
    index, and check and run ended in a traceback (exit 1)."""
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv"), recording_row("b", "a.csv")])
    lines = (tmp_path / "recordings.csv").read_text().splitlines()
    (tmp_path / "recordings.csv").write_text("\n".join([lines[0], lines[1] + ",oops", lines[2]]) + "\n")
    with pytest.raises(ManifestError, match=r"recordings.csv: row 2 has \d+ cells with values beyond the header's"):
        read_manifest(tmp_path)
    # empty cells past the last column (a spreadsheet's trailing separators) are nothing
    (tmp_path / "recordings.csv").write_text("\n".join([lines[0], lines[1] + ",,", lines[2] + ","]) + "\n")
    m = read_manifest(tmp_path)
    assert [s.recording_id for s in m.recordings] == ["a", "b"] and all(s.ok for s in m.recordings)


def test_column_names_in_another_case_count_as_the_column(tmp_path):
    """newuser5 N4: `Recording_ID`, `Path`, `Acc Unit` were refused, one error per column."""
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv", walked_distance_m="20")])
    lines = (tmp_path / "recordings.csv").read_text().splitlines()
    header = [{"recording_id": "Recording_ID", "path": "Path", "acc_unit": "Acc Unit",
               "walked_distance_m": "WALKED_DISTANCE_M"}.get(c, c) for c in lines[0].split(",")]
    (tmp_path / "recordings.csv").write_text("\n".join([",".join(header)] + lines[1:]) + "\n")
    m = read_manifest(tmp_path)
    (spec,) = m.recordings
    assert spec.ok and spec.recording_id == "a" and spec.walked_distance_m == 20
    assert not [p for p in m.problems if "not used" in p.message]


def test_row_numbers_count_blank_rows_as_the_spreadsheet_does(tmp_path):
    """newuser5 N3: blank rows were skipped before numbering, so a message named the wrong row."""
    write_walk(tmp_path / "a.csv")
    header = ["recording_id", "path", "sample_rate_hz", "acc_columns", "acc_unit"]
    good = ["a", "a.csv", 100, "ax,ay,az", "m/s^2"]
    _xlsx(tmp_path / "recordings.xlsx", [header, good, [None] * 5, [None] * 5, ["b", "/abs/b.csv", 100, "ax,ay,az", "m/s^2"]])
    m = read_manifest(tmp_path)
    assert {s.recording_id: s.row for s in m.recordings} == {"a": 2, "b": 5}
    assert "recordings.xlsx, row 5, column path" in m.recordings[1].errors[0]
    (tmp_path / "recordings.xlsx").unlink()
    (tmp_path / "recordings.csv").write_text(
        "\n" + ",".join(header) + "\n" + ",".join(map(str, good)).replace("ax,ay,az", '"ax,ay,az"') + "\n\n\n"
        + "b,/abs/b.csv,100,\"ax,ay,az\",m/s^2\n")
    m = read_manifest(tmp_path)
    assert {s.recording_id: s.row for s in m.recordings} == {"a": 3, "b": 6}  # an empty line above the header too


def test_xlsx_reads_the_sheet_named_as_the_file_and_names_the_sheets(tmp_path):
    """newuser5 N6: an instructions sheet first and the table on sheet 'recordings'."""
    openpyxl = pytest.importorskip("openpyxl")
    write_walk(tmp_path / "a.csv")
    book = openpyxl.Workbook()
    book.active.title = "README"
    book.active.append(["This workbook lists the recordings of study X"])
    ws = book.create_sheet("Recordings")
    ws.append(["recording_id", "path", "sample_rate_hz", "acc_columns", "acc_unit"])
    ws.append(["a", "a.csv", 100, "ax,ay,az", "m/s^2"])
    book.save(tmp_path / "recordings.xlsx")
    m = read_manifest(tmp_path)
    assert [s.recording_id for s in m.recordings] == ["a"] and m.recordings[0].ok
    book.remove(ws)
    book.create_sheet("table").append(["recording_id", "path"])
    book.save(tmp_path / "recordings.xlsx")
    with pytest.raises(ManifestError, match=r"sheet 'README' of 'README', 'table'; the sheet named 'recordings' is read"):
        read_manifest(tmp_path)


def test_labels_none_of_which_is_a_pdr_mode_are_a_warning(tmp_path):
    """newuser5 N20: `walk` for `walking` left every labelled walk without PDR steps, unsaid."""
    from pipeline.manifest import pdr_mode_problems

    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv", activity="walk"), recording_row("b", "a.csv", activity="running")])
    m = read_manifest(tmp_path)
    [p] = pdr_mode_problems(m, ("walking",))
    assert p.severity == "warning" and "no motion-mode label of this folder (running, walk) is a PDR mode" in p.message
    assert pdr_mode_problems(m, ("walking", "walk")) == []
    write_manifest(tmp_path, [recording_row("a", "a.csv")])
    assert pdr_mode_problems(read_manifest(tmp_path), ("walking",)) == []  # no labels: nothing to say
    write_manifest(tmp_path, [recording_row("a", "a.csv", activity="stationary", purpose="static")])
    assert pdr_mode_problems(read_manifest(tmp_path), ("walking",)) == []  # static logs walk nowhere (newuser6 M14)


def test_segments_from_the_files_start_and_events_in_ms_are_named():
    """newuser5 N18, N22: segment times read off 'time from the file's start' on a clock that starts
    at 3 s cut every walk's start, unflagged; events written in ms failed the recording with the
    range printed as one number twice and no word of the factor 1000."""
    from pipeline.manifest import RecordingSpec, Segment, span_problems

    segs = (Segment("stand_before", 0.0, 5.36, "stationary", None, None), Segment("trial", 5.36, 25.8, "walking", 20.0, 35))
    spec = RecordingSpec(recording_id="r", path="r.csv", row=2, segments=segs)
    errors, warnings = span_problems(spec, 3.0, 31.48)
    assert not errors
    assert any("segment times look measured from the file's start" in w and "add 3.000 s" in w for w in warnings)
    assert not any("file's start" in w for w in span_problems(spec, 0.0, 28.48)[1])  # a clock from 0
    ev = RecordingSpec(recording_id="r", path="r.csv", row=2, events_t_s=(1797321600500.0, 1797321700250.0))
    (err,), _ = span_problems(ev, 1797321600.0, 1797321743.94)
    assert "events 1797321600500.000–1797321700250.000 s); they look like milliseconds: give them in seconds" in err


def test_one_file_under_two_ids_is_a_warning(tmp_path):
    """newuser5 N22: the same file listed twice calibrated K twice, unsaid; two devices' columns of
    one file are two recordings, and fine."""
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv"), recording_row("b", "a.csv", gyro_columns=""),
                              recording_row("a_again", "a.csv")])
    m = read_manifest(tmp_path)
    [p] = [p for p in m.problems if "read the same samples" in p.message]
    assert p.severity == "warning" and p.message.startswith("rows 2, 4 ('a', 'a_again') read the same samples of 'a.csv'")
    assert all(s.ok for s in m.recordings)


def test_recording_level_truth_beside_segments_with_their_own_truth_is_said_to_be_unused(tmp_path):
    """newuser5 N22: walked_distance_m / true_steps on the recording row were ignored without a word
    when the recording has segments (only the segments' truth is scored). The same total written
    twice (as data/sample does) loses nothing and is not warned about."""
    for rid in ("same", "other", "bare"):
        write_walk(tmp_path / f"{rid}.csv")
    write_manifest(tmp_path, [recording_row("same", "same.csv", walked_distance_m=20, true_steps=35),
                              recording_row("other", "other.csv", walked_distance_m=30, true_steps=35),
                              recording_row("bare", "bare.csv", true_steps=35)])
    (tmp_path / "segments.csv").write_text(
        "recording_id,segment_id,start_s,end_s,label,walked_distance_m,true_steps\n"
        "same,stand,0,2,stationary,,0\nsame,trial,2,10,walking,20,35\n"
        "other,stand,0,2,stationary,,0\nother,trial,2,10,walking,20,35\n"
        "bare,trial,2,10,walking,,\n")
    m = read_manifest(tmp_path)
    warned = {s.recording_id: " ".join(s.warnings) for s in m.recordings}
    assert warned["same"] == ""
    assert ("recordings.csv, row 3: walked_distance_m 30 on the recording row is not used: its segments in "
            "segments.csv are scored instead, from their own truth ('trial'; in sum 20)") in warned["other"]
    assert "true_steps" not in warned["other"]  # equal to the segments' sum: nothing lost
    assert "true_steps 35 on the recording row is not used: the recording has segments in segments.csv, none " \
           "of which carries truth, so no walk of it is scored" in warned["bare"]
    assert all(s.ok for s in m.recordings)


def test_xlsx_segment_times_formatted_as_times_read_as_seconds_with_a_warning(tmp_path):
    """newuser5 N16: segments.xlsx with its times typed as Excel times (mm:ss.00) failed every row
    with "'00:00:05.360000' is not a number", no column named, no hint."""
    import datetime as dt

    openpyxl = pytest.importorskip("openpyxl")
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv")])
    book = openpyxl.Workbook()
    sheet = book.active
    sheet.title = "segments"
    sheet.append(["recording_id", "segment_id", "start_s", "end_s", "label"])
    sheet.append(["a", "stand", dt.time(0, 0, 0), dt.time(0, 0, 5, 360000), "stationary"])
    sheet.append(["a", "walk", dt.time(0, 0, 5, 360000), dt.timedelta(seconds=83.5), "walking"])
    for row in sheet.iter_rows(min_row=2, min_col=3, max_col=4):
        for cell in row:
            cell.number_format = "mm:ss.00"
    book.save(tmp_path / "segments.xlsx")
    m = read_manifest(tmp_path)
    (spec,) = m.recordings
    assert spec.ok, spec.errors
    assert [(s.segment_id, s.start_s, s.end_s) for s in spec.segments] == [("stand", 0.0, 5.36), ("walk", 5.36, 83.5)]
    warned = [str(p) for p in m.problems if "formatted as times" in p.message]
    assert warned == ["segments.xlsx, column start_s: 2 cell(s) formatted as times are read as seconds (row 2: "
                      "00:00:00 is 0 s), as on the recording's clock in seconds; format the column as numbers to "
                      "silence this",
                      "segments.xlsx, column end_s: 2 cell(s) formatted as times are read as seconds (row 2: "
                      "00:00:05.360000 is 5.36 s), as on the recording's clock in seconds; format the column as "
                      "numbers to silence this"]


def test_a_segment_time_written_as_a_clock_is_refused_naming_the_column_and_what_to_write(tmp_path):
    write_walk(tmp_path / "a.csv")
    write_manifest(tmp_path, [recording_row("a", "a.csv")])
    (tmp_path / "segments.csv").write_text("recording_id,segment_id,start_s,end_s,label\na,walk,00:01:23.5,01:40,walking\n")
    (spec,) = read_manifest(tmp_path).recordings
    assert not spec.ok
    assert spec.errors == (
        "segments.csv, row 2, column start_s: '00:01:23.5' is not a number: start_s is in seconds on the recording's "
        "clock (write 83.5 for 00:01:23.5; in a spreadsheet, format the column as numbers)",
        "segments.csv, row 2, column end_s: '01:40' is not a number: end_s is in seconds on the recording's clock "
        "(write 83.5 for 00:01:23.5; in a spreadsheet, format the column as numbers)")


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be"])
def test_a_utf16_manifest_as_excel_saves_unicode_text_is_read(tmp_path, encoding):
    """newuser5 N16: Excel's "Unicode text" (UTF-16, tab-separated) was refused; data files in
    UTF-16 were read."""
    write_walk(tmp_path / "Müller.csv")
    write_manifest(tmp_path, [recording_row("Müller", "Müller.csv")])
    text = (tmp_path / "recordings.csv").read_text(encoding="utf-8").replace(",", "\t").replace('"ax\tay\taz"', "ax,ay,az")
    text = text.replace('"gx\tgy\tgz"', "gx,gy,gz")
    (tmp_path / "recordings.csv").write_bytes(text.encode(encoding))
    (spec,) = read_manifest(tmp_path).recordings
    assert spec.ok, spec.errors
    assert spec.recording_id == "Müller" and spec.acc_columns == ("ax", "ay", "az")
    (tmp_path / "recordings.csv").write_bytes("recording_id,path\nM\xfcller,a.csv\n".encode("latin-1") + b"\x81\xff")
    with pytest.raises(ManifestError, match="neither UTF-8 nor UTF-16 text; save it as CSV"):
        read_manifest(tmp_path)
