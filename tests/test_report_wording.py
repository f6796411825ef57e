"""Report wording that must say what its numbers are (new-user findings N11, N13): pages rendered
from small hand-made tables in an in-memory DuckDB."""
from __future__ import annotations

import re
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import pytest

from pipeline.report import pdr


def _con(**tables: pd.DataFrame) -> duckdb.DuckDBPyConnection:
    con = duckdb.connect()
    for name, df in tables.items():
        con.register(f"_{name}", df)
        con.execute(f"create table {name} as select * from _{name}")
    return con


def test_pdr_headline_turn_error_is_the_median_distance_from_180():
    """U-turns read 170°, −190° and 185°: median |turn| is 185° (looks fine), the turn error
    median ||turn| − 180°| is 10° (N11 b)."""
    cl = pd.DataFrame({"recording_id": ["a", "b", "c"], "segment_id": ["w", "w", "w"], "n_steps": [30, 30, 30],
                       "walked_distance_m": [20.0] * 3, "pdr_distance_m": [20.0] * 3, "closure_m": [1.0, 1.0, 1.0],
                       "closure_rel": [0.05] * 3, "turn_deg": [170.0, -190.0, 185.0], "returns_to_start": [True] * 3,
                       "reason": [None] * 3})
    text = pdr._closure_section(_con(closure=cl))
    assert "median ||turn| − 180°| **10.0°**" in text
    assert "(|turn| 170.0–190.0°)" in text


def test_doubtful_caption_says_which_part_of_the_recording_it_covers():
    """A recording whose trial count is exact but whose whole-recording count is doubtful: the
    figure's caption names the recording scope and span, not just 'doubtful count' (N11 e)."""
    from pipeline.report import steps

    st = pd.DataFrame({"recording_id": ["r1", "r2"], "step_index": [0, 0], "t_start_s": [1.0, 1.0],
                       "t_end_s": [1.5, 1.5]})
    cad = pd.DataFrame({"recording_id": ["r1", "r1", "r2"], "scope": ["recording", "segment", "segment"],
                        "segment_id": ["all", "trial", "walk"], "start_s": [0.0, 4.5, 2.0],
                        "end_s": [40.0, 24.0, 30.0], "detected_steps": [41, 30, 20], "cadence_steps": [47.0, 30.0, 28.0],
                        "cadence_disagreement": [-0.13, 0.0, -0.29], "flagged": [True, False, True]})
    why = dict(steps._figure_recordings(_con(steps=st, step_cadence=cad)))
    assert why["r1"] == "doubtful count of the whole recording, 0.0–40.0 s (cadence check: 41 detected, about 47 from the cadence)"
    assert why["r2"].startswith("doubtful count of segment walk, 2.0–30.0 s")


def _md_tables(text: str) -> list[pd.DataFrame]:
    """The markdown tables of a page, as frames of strings."""
    out, rows = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            rows.append([cell.strip() for cell in line.strip("|").split("|")])
        elif rows:
            out.append(pd.DataFrame(rows[2:], columns=rows[0]))
            rows = []
    return out


def test_confusion_matrices_give_the_headline_balanced_accuracy_and_say_what_was_rejected():
    """With windows rejected, the matrices count every window (rows equal across models) and a
    `rejected` column; the mean of each matrix's row recalls is the evaluation table's
    balanced_accuracy (N13: they counted accepted windows only and gave balanced_accuracy_accepted)."""
    from pathlib import Path

    from test_classify import _synthetic_windows

    from pipeline.classify import ClassifyParams, evaluate
    from pipeline.config import load_config
    from pipeline.db import create_from_frame
    from pipeline.report.classify import _confusion_section
    from pipeline.stages import run_stages

    df = _synthetic_windows()
    rng = np.random.default_rng(3)  # classes that overlap: errors and rejections
    df["acc_std_ms2"] *= np.exp(rng.normal(0, 2.5, len(df)))
    df["peak_freq_hz"] += rng.normal(0, 0.8, len(df))
    res = evaluate(df, ClassifyParams(models=("gauss_bayes", "lda"), schemes=("loso",),
                                                        reject_threshold=0.9))
    con = duckdb.connect()
    create_from_frame(con, "window_predictions", res["window_predictions"])
    run_stages(con, load_config(), Path("."), only=("confusion",))
    ev = res["classifier_evaluation"].set_index("model")
    assert (ev["coverage"] < 1).all() and (ev["balanced_accuracy"] < 1).all()  # rejections and errors
    assert (ev["balanced_accuracy"] != ev["balanced_accuracy_accepted"]).all()
    text = _confusion_section(con)
    tables = _md_tables(text)
    assert len(tables) == 2
    for model, m in zip(("gauss_bayes", "lda"), tables, strict=True):
        assert f"**{model} — loso**" in text
        labels = list(m.iloc[:, 0])
        cells = m[labels].astype(int)
        recall = [cells.loc[i, lab] / cells.loc[i].sum() for i, lab in enumerate(labels)]
        assert sum(recall) / len(recall) == pytest.approx(ev.loc[model, "balanced_accuracy"], abs=1e-12)
        n_windows = int(ev.loc[model, "n_windows"])
        assert int(cells.to_numpy().sum()) == n_windows
        assert int(m["of which rejected"].astype(int).sum()) == round((1 - ev.loc[model, "coverage"]) * n_windows)


def test_figure_names_of_ids_that_differ_only_in_other_characters_differ():
    """newuser5 N19: `IMU ü` and `IMU ö` shared allan_IMU__gyro.png and IMU__imu.yaml (the second
    sensor's noise model under the first's name); ASCII ids keep their plain names."""
    from pipeline.report.common import safe_name

    ids = ["IMU ü", "IMU ö", "walk 1", "walk_1", "walk/1", "Müller walk", "Möller walk", "Ä" * 130, "Ä" * 131]
    names = [safe_name(i) for i in ids]
    assert len(set(names)) == len(ids)
    assert all(re.fullmatch(r"[A-Za-z0-9._-]+", n) for n in names)
    assert safe_name("walk_1") == "walk_1" and safe_name("oxford_Nexus_Jamie_Hard_InHand_1.x") == "oxford_Nexus_Jamie_Hard_InHand_1.x"
    assert safe_name("walk 1").startswith("walk_1-") and safe_name("").startswith("unnamed-")


def test_unlabelled_recordings_with_nothing_to_train_on_are_said_so():
    """newuser5 N16: a folder without labels read 'No recording without labels to classify.' while
    steps.md listed its 3 recordings as unlabelled."""
    from pipeline import schema
    from pipeline.report.classify import _timeline_section

    con = duckdb.connect()
    con.execute(schema.empty_table_sql("window_predictions"))
    con.execute("create table recording_labels (recording_id varchar, has_labels boolean)")
    con.execute("insert into recording_labels values ('a', false), ('b', false), ('c', true)")
    text = _timeline_section(con, Path("."))
    assert "2 recording(s) without labels, but no classifier could be trained" in text
    con.execute("update recording_labels set has_labels = true")
    assert "No recording without labels to classify." in _timeline_section(con, Path("."))


def test_one_groups_models_are_drawn_once_not_again_as_pooled(tmp_path):
    """newuser5 N16: with one calibration group of 9 walks, steps.md drew "15 best models, group
    (pooled)" beside the identical "group all"."""
    from pipeline.report.steps import _fig5

    rows = [{"calibration_group": g, "pattern": p, "q": 1.0, "rank": i + 1, "rel_error_in_sample": 0.01 * (i + 1),
             "rel_error_loo": 0.02 * (i + 1), "n_walks": n}
            for g, n in (("all", 9), ("(pooled)", 9)) for i, p in enumerate(("p1", "p2", "p3"))]
    con = duckdb.connect()
    con.register("m", pd.DataFrame(rows))
    con.execute("create table step_length_models as select * from m")
    figs = tmp_path / "figures"
    figs.mkdir()
    lines = _fig5(con, figs)
    assert [p.name for p in figs.iterdir()] == ["step_models_all.png"]
    assert lines[0] == "Group `(pooled)` holds the same walks as group all: the same models, drawn once.\n"
    # two groups: the pooled models are other models, drawn
    more = rows + [dict(r, calibration_group="B", n_walks=4) for r in rows[:3]]
    con.register("m2", pd.DataFrame(more))
    con.execute("create or replace table step_length_models as select * from m2")
    for p in figs.iterdir():
        p.unlink()
    _fig5(con, figs)
    assert len(list(figs.iterdir())) == 3


def test_a_motion_label_has_one_colour_in_every_figure():
    """newuser5 N16: classify.md's timeline drew stationary blue / walking orange, its feature figures
    running blue / stationary orange / walking green (colours by position in each figure's labels)."""
    from pipeline.report.common import mode_colors

    three = mode_colors(["running", "stationary", "walking"])
    two = mode_colors(["walking", "stationary"])
    assert {k: three[k] for k in two} == two
    assert mode_colors(["walking", "stairs", "cycling"])["walking"] == three["walking"]
    other = mode_colors(["walking", "stairs", "cycling"])
    assert len(set(other.values())) == 3 and not set(other.values()) - {"tab:green"} & set(three.values())


def test_every_model_of_the_reject_curve_shows_when_their_points_coincide(tmp_path, monkeypatch):
    """newuser5 N16: lda was in the legend of classify_reject_curve.png but hidden under
    random_forest's identical points."""
    from pipeline.report import classify as page

    drawn = {}

    def keep(fig, fig_dir, name, alt, **kw):
        drawn[name] = [(ln.get_marker(), ln.get_linestyle(), ln.get_markersize()) for ln in fig.axes[0].get_lines()]
        return f"![{alt}](figures/{name})"

    monkeypatch.setattr(page, "save_figure", keep)
    rc = pd.DataFrame([{"scheme": "loso", "model": m, "threshold": t, "coverage": 1 - t / 2, "accuracy_accepted": 0.9}
                       for m in ("lda", "random_forest", "gauss_bayes") for t in (0.5, 0.9)])
    page._reject_section(_con(reject_curve=rc), tmp_path)
    lines = drawn["classify_reject_curve.png"]
    assert len(lines) == 3 and len({(m, s) for m, s, _ in lines}) == 3
    assert [z for _, _, z in lines] == sorted((z for _, _, z in lines), reverse=True)  # each drawn smaller, on top
