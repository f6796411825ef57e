"""The "motion outside the trained classes" warning counts the applied model's windows only."""
from __future__ import annotations

import duckdb

from pipeline.report.common import applied_model, outside_classes_frame


def _db():
    con = duckdb.connect()
    con.execute("create table recording_labels (recording_id varchar, has_labels boolean)")
    con.execute("insert into recording_labels values ('u', false), ('l', true)")
    con.execute("create table window_features (recording_id varchar, label varchar)")
    con.execute("insert into window_features values ('l', 'walking'), ('l', 'stationary')")
    con.execute("create table window_predictions (recording_id varchar, model varchar, scheme varchar, "
                "window_start_s double, window_end_s double, predicted_label varchar, rejected boolean, "
                "outside_classes boolean)")
    rows = []
    for k in range(10):
        t = 5.0 * k
        rows.append(("u", "gauss_bayes", "applied", t, t + 5, "walking", False, k == 3))  # outside, kept
        rows.append(("u", "random_forest", "applied", t, t + 5, None, k < 4, k < 4))  # 4 dropped by RF
    con.executemany("insert into window_predictions values (?, ?, ?, ?, ?, ?, ?, ?)", rows)
    con.execute("create table motion_intervals (recording_id varchar, model varchar)")
    con.execute("insert into motion_intervals values ('u', 'gauss_bayes')")
    return con


def test_only_the_applied_models_rejections_drop_steps():
    con = _db()
    assert applied_model(con, ["gauss_bayes", "random_forest"]) == "gauss_bayes"
    df = outside_classes_frame(con)
    assert df["recording_id"].tolist() == ["u"]
    assert int(df["n_windows"].iloc[0]) == 10  # windows of one model, not both
    assert int(df["n_outside"].iloc[0]) == 1
    assert int(df["n_dropped"].iloc[0]) == 0  # random_forest's four rejections dropped nothing


def test_the_model_that_built_the_motion_intervals_is_the_applied_one():
    con = _db()
    con.execute("update motion_intervals set model = 'random_forest'")
    df = outside_classes_frame(con)
    assert int(df["n_dropped"].iloc[0]) == 4 and float(df["dropped_s"].iloc[0]) == 20.0


def test_unlabelled_recordings_of_a_placement_the_model_hardly_saw_are_warned_about():
    """N12: adding 92 wrist recordings halved the walking found in two unlabelled lower-back ones,
    silently. The page says which recordings a model of mostly other placements classified."""
    from pipeline.report.classify import _placement_lines

    con = duckdb.connect()
    con.execute("create table recordings (recording_id varchar, placement varchar)")
    con.execute("insert into recordings values ('w1', 'wrist'), ('w2', 'wrist'), ('b1', 'lower_back'), "
                "('u_back', 'lower_back'), ('u_wrist', 'wrist'), ('u_none', null)")
    con.execute("create table window_features (recording_id varchar, label varchar)")
    con.executemany("insert into window_features values (?, ?)",
                    [("w1", "walking")] * 5 + [("w2", "stationary")] * 4 + [("b1", "walking")] * 3 + [("u_back", None)])
    (line, blank) = _placement_lines(con, ["u_back", "u_wrist", "u_none"])
    assert line.startswith("**Warning:** classified by a model trained mostly on windows of other placements "
                           "(training windows: wrist 9, lower_back 3 of 12): u_back (lower_back).") and blank == ""
    # one training placement only (newuser5 N24: a wrist-only model called a lower back's U-turn
    # stationary, 7 of 39 steps left PDR, and this warning was not given): all the more reason
    con.execute("delete from window_features where recording_id = 'b1'")
    (line, _) = _placement_lines(con, ["u_back", "u_wrist"])
    assert "(training windows: wrist 9 of 9): u_back (lower_back)." in line and "u_wrist" not in line
    con.execute("update recordings set placement = null")  # no placement known: nothing to compare
    assert _placement_lines(con, ["u_back"]) == []
