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
