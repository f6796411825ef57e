"""Gaussian Bayes (eq. 20-22), evaluation schemes and the reject option (chapter 4)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import shared_set
from sklearn.discriminant_analysis import QuadraticDiscriminantAnalysis

from pipeline.classify import ClassifyParams, GaussianBayes, _folds, evaluate, lda_projection, lda_projection_frame, reject_table
from pipeline.db import create_from_frame
from pipeline.signal.features import window_features


def _normal_pdf(z, mu, var):
    return math.exp(-((z - mu) ** 2) / (2 * var)) / math.sqrt(2 * math.pi * var)


def test_posteriors_equal_a_hand_computation_for_two_classes_in_1d():
    X = np.array([[0.0], [1.0], [2.0], [4.0], [6.0]])
    y = np.array(["a", "a", "a", "b", "b"])
    gb = GaussianBayes(shrinkage=0.0, var_floor=0.0).fit(X, y)
    # class a: mean 1, variance 1; class b: mean 5, variance 2 (ddof = 1)
    np.testing.assert_allclose(gb.means_.ravel(), [1.0, 5.0])
    np.testing.assert_allclose(gb.covariances_.ravel(), [1.0, 2.0])
    for z in (-1.0, 2.5, 3.2, 8.0):
        pa, pb = _normal_pdf(z, 1.0, 1.0), _normal_pdf(z, 5.0, 2.0)
        expected = pa * 0.5 / (pa * 0.5 + pb * 0.5)  # eq. 21-22, equal priors
        post = gb.predict_proba([[z]])[0]
        assert post[0] == pytest.approx(expected, rel=1e-10)
        assert post.sum() == pytest.approx(1.0)
        assert gb.predict([[z]])[0] == ("a" if expected > 0.5 else "b")


def test_equal_priors_are_honoured_with_unbalanced_training():
    rng = np.random.default_rng(1)
    X = np.r_[rng.normal(0, 1, (500, 2)), rng.normal(2, 1, (10, 2))]
    y = np.r_[np.zeros(500, int), np.ones(10, int)]
    gb = GaussianBayes(shrinkage=0.0, var_floor=0.0).fit(X, y)
    Z = rng.normal(1, 2, (50, 2))
    dens = gb.class_log_density(Z)
    logpost = gb.predict_log_proba(Z)
    # with equal priors the posterior log-odds equal the density log-ratio: class counts play no part
    np.testing.assert_allclose(logpost[:, 1] - logpost[:, 0], dens[:, 1] - dens[:, 0], rtol=1e-10, atol=1e-10)
    emp = GaussianBayes(shrinkage=0.0, var_floor=0.0, priors="empirical").fit(X, y)
    lp = emp.predict_log_proba(Z)
    np.testing.assert_allclose(lp[:, 1] - lp[:, 0], dens[:, 1] - dens[:, 0] + math.log(10 / 500), atol=1e-9)


def test_matches_sklearn_qda_with_equal_priors_without_regularisation():
    rng = np.random.default_rng(2)
    X = np.r_[rng.normal(0, 1, (60, 3)), rng.normal(1, 2, (25, 3)) @ np.diag([1, 0.5, 2]),
              rng.normal(-1, 0.7, (40, 3))]
    y = np.repeat(["x", "y", "z"], [60, 25, 40])
    qda = QuadraticDiscriminantAnalysis(priors=np.full(3, 1 / 3), reg_param=0.0, store_covariance=True).fit(X, y)
    # scikit-learn changed its covariance normalisation between versions (n - 1 before 1.8, n since):
    # follow whichever the installed QDA uses
    ddof = 1 if np.allclose(qda.covariance_[0], np.cov(X[:60].T, ddof=1)) else 0
    assert np.allclose(qda.covariance_[0], np.cov(X[:60].T, ddof=ddof))
    gb = GaussianBayes(shrinkage=0.0, var_floor=0.0, ddof=ddof).fit(X, y)
    Z = rng.normal(0, 2, (100, 3))
    np.testing.assert_allclose(gb.predict_proba(Z), qda.predict_proba(Z), rtol=1e-7, atol=1e-10)
    assert (gb.predict(Z) == qda.predict(Z)).all()


def test_log_space_posteriors_are_stable_far_from_the_classes():
    X = np.array([[0.0], [0.1], [0.2], [10.0], [10.1], [10.2]])
    y = np.array([0, 0, 0, 1, 1, 1])
    gb = GaussianBayes(shrinkage=0.0, var_floor=0.0).fit(X, y)
    p = gb.predict_proba([[1e4]])  # both densities underflow to 0 in linear space
    assert np.all(np.isfinite(p)) and p.sum() == pytest.approx(1.0)


def test_shrinkage_makes_a_tiny_training_set_usable():
    rng = np.random.default_rng(3)
    X = np.r_[rng.normal(0, 1, (4, 8)), rng.normal(3, 1, (4, 8))]  # fewer windows than features
    y = np.repeat([0, 1], 4)
    with pytest.raises(ValueError, match="singular"):
        GaussianBayes(shrinkage=0.0, var_floor=0.0).fit(X, y)
    gb = GaussianBayes(shrinkage=0.2, shrinkage_target="diag", var_floor=1e-3).fit(X, y)
    assert (gb.predict(X) == y).all()
    with pytest.raises(ValueError):
        GaussianBayes(shrinkage=1.5).fit(X, y)


def _synthetic_windows(n_subjects=4, n_rec=3, per_rec=6, seed=0):
    """Windows whose std and peak frequency depend on the class, with a per-subject offset."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n_subjects):
        off = rng.normal(0, 0.1)
        for r in range(n_rec):
            for lab, (std, f) in {"stationary": (0.02, 3.0), "walking": (1.5, 1.9)}.items():
                for k in range(per_rec):
                    rows.append({"recording_id": f"s{s}-r{r}", "subject": f"s{s}", "split": "train" if s < 3 else "test",
                                 "window_start_s": 5.0 * k + (0 if lab == "stationary" else 100), "label": lab,
                                 "acc_std_ms2": std * math.exp(rng.normal(off, 0.3)),
                                 "peak_freq_hz": f + rng.normal(0, 0.5 if lab == "stationary" else 0.1)})
    df = pd.DataFrame(rows)
    df["window_end_s"] = df["window_start_s"] + 5.0
    return df


def test_loso_never_trains_on_the_test_subject():
    df = _synthetic_windows()
    lab = df[df["label"].notna()].reset_index(drop=True)
    folds = list(_folds("loso", lab, ClassifyParams()))
    assert len(folds) == 4
    seen = []
    for _, tr, te in folds:
        assert set(lab["subject"].iloc[tr]).isdisjoint(set(lab["subject"].iloc[te]))
        seen.extend(te)
    assert sorted(seen) == list(range(len(lab)))
    for scheme in ("recording_cv", "per_subject"):
        for _, tr, te in _folds(scheme, lab, ClassifyParams(n_folds=3)):
            assert set(lab["recording_id"].iloc[tr]).isdisjoint(set(lab["recording_id"].iloc[te]))
    for _, tr, te in _folds("per_subject", lab, ClassifyParams(n_folds=3)):
        assert len(set(lab["subject"].iloc[np.r_[tr, te]])) == 1


def test_per_subject_leaves_out_subjects_with_one_class():
    """newuser4 N13: subjects of one activity each (ST HAR pieces) scored balanced accuracy 1.000
    for every model under per_subject: a model trained on one class can only say that class."""
    df = _synthetic_windows()
    lab = df[df["label"].notna()].reset_index(drop=True)
    one = lab[~((lab["subject"] == "s0") & (lab["label"] == "walking"))].reset_index(drop=True)
    tested = {s for _, tr, te in _folds("per_subject", one, ClassifyParams(n_folds=3)) for s in one["subject"].iloc[te]}
    assert "s0" not in tested and {"s1", "s2", "s3"} <= tested
    only_one = lab[lab["label"] == "walking"].reset_index(drop=True)
    assert list(_folds("per_subject", only_one, ClassifyParams(n_folds=3))) == []


def test_evaluate_tables_and_applied_predictions():
    df = _synthetic_windows()
    unl = df.iloc[:5].copy()
    unl["recording_id"], unl["label"] = "unlabelled", None
    res = evaluate(pd.concat([df, unl], ignore_index=True),
                   ClassifyParams(models=("gauss_bayes", "lda", "random_forest"), n_trees=20))
    ev = res["classifier_evaluation"]
    assert set(ev["scheme"]) == {"loso", "holdout", "recording_cv", "per_subject", "in_sample"}
    gb_loso = ev[(ev["model"] == "gauss_bayes") & (ev["scheme"] == "loso")].iloc[0]
    assert gb_loso["balanced_accuracy"] > 0.95 and gb_loso["n_windows"] == len(df)
    hold = ev[(ev["model"] == "gauss_bayes") & (ev["scheme"] == "holdout")].iloc[0]
    assert hold["n_windows"] == (df["split"] == "test").sum()
    pred = res["window_predictions"]
    app = pred[pred["scheme"] == "applied"]
    assert len(app) == 5 * 3 and (app["recording_id"] == "unlabelled").all() and app["true_label"].isna().all()
    assert set(app["predicted_label"]) <= {"stationary", "walking"}
    loso = pred[(pred["scheme"] == "loso") & (pred["model"] == "gauss_bayes")]
    assert (loso["rejected"] == (loso["posterior"] < 0.9)).all()
    assert {"model", "scheme", "threshold", "coverage", "accuracy_accepted"} <= set(res["reject_curve"].columns)


def test_reject_option_coverage_is_monotone_and_raises_accuracy():
    rng = np.random.default_rng(5)
    n = 400
    post = rng.uniform(0.5, 1.0, n)
    correct = rng.random(n) < post  # calibrated posteriors: confident windows are right more often
    true = rng.choice(["a", "b"], n)
    pred = np.where(correct, true, np.where(true == "a", "b", "a"))
    df = pd.DataFrame({"model": "m", "scheme": "s", "true_label": true, "predicted_label": pred, "posterior": post})
    th = np.linspace(0, 1, 21)
    tab = reject_table(df, th)
    assert (np.diff(tab["coverage"].to_numpy()) <= 0).all()
    assert tab["coverage"].iloc[0] == 1.0
    acc = tab.set_index("threshold")["accuracy_accepted"]
    assert acc.loc[0.9] > acc.loc[0.0] + 0.1


def test_lda_projection_shape():
    df = _synthetic_windows()
    X = df[["acc_std_ms2", "peak_freq_hz"]].to_numpy()
    z = lda_projection(X, df["label"].to_numpy(), ["acc_std_ms2", "peak_freq_hz"])
    assert z.shape == (len(df), 1)


def test_bad_parameters_raise():
    for bad in (dict(models=("svm",)), dict(shrinkage=-0.1), dict(reject_threshold=1.2), dict(n_folds=1),
                dict(shrinkage_target="identity"), dict(schemes=("kfold",))):
        with pytest.raises(ValueError):
            ClassifyParams(**bad)


@pytest.mark.realdata
def test_st_har_subset_recording_grouped_cv():
    from scipy.signal import resample_poly

    root = shared_set("st-har") / "dataset"
    frames = []
    for cls in ("stationary", "walking", "running"):
        for f in sorted((root / cls).glob("*.csv"))[:6]:
            raw = pd.read_csv(f, header=None, skipinitialspace=True).to_numpy(float)[:, :3] * 9.80665e-3  # mg
            acc = resample_poly(raw, 25, 26, axis=0)
            wf = window_features(np.arange(acc.shape[0]) / 25.0, np.linalg.norm(acc, axis=1), 25.0)
            wf["recording_id"], wf["label"] = f.stem, cls
            frames.append(wf)
    feats = pd.concat(frames, ignore_index=True)
    res = evaluate(feats, ClassifyParams(models=("gauss_bayes",), schemes=("recording_cv",), n_folds=3))
    ev = res["classifier_evaluation"].iloc[0]
    assert ev["n_recordings"] == 18
    assert ev["balanced_accuracy"] > 0.8


def _stage_db(predictions: pd.DataFrame, steps: pd.DataFrame, activity: dict, labelled_segments=()):
    import duckdb

    con = duckdb.connect()
    rec = pd.DataFrame({"recording_id": list(activity), "status": "ok", "activity": list(activity.values())})
    for name, df in (("recordings", rec), ("window_predictions", predictions), ("steps", steps)):
        create_from_frame(con, name, df)
    con.execute("create table segments (recording_id varchar, segment_id varchar, start_s double, end_s double, "
                "label varchar)")
    for r in labelled_segments:
        con.execute("insert into segments values (?, 's', 0, 100, 'walking')", [r])
    return con


def _applied(rid, labels, rejected=None, model="gauss_bayes"):
    n = len(labels)
    return pd.DataFrame({"recording_id": rid, "model": model, "scheme": "applied",
                         "window_start_s": 5.0 * np.arange(n), "window_end_s": 5.0 * np.arange(1, n + 1),
                         "predicted_label": labels, "posterior": 0.99,
                         "rejected": rejected if rejected is not None else [False] * n})


def test_motion_intervals_merge_runs_and_rejected_windows_break_them():
    from pipeline.config import load_config
    from pipeline.stages import run_stages

    p = pd.concat([
        _applied("u", ["walking", "walking", "stationary", "walking", "walking", "walking"],
                 [False, False, False, False, True, False]),
        _applied("u", ["running"] * 6, model="lda"),             # another model: ignored
        _applied("labelled", ["walking"] * 6),                   # has an activity: no intervals
    ], ignore_index=True)
    steps = pd.DataFrame({"recording_id": "u", "step_index": np.arange(3), "t_start_s": [1.0, 12.0, 21.0],
                          "t_end_s": [1.5, 12.5, 21.5]})
    con = _stage_db(p, steps, {"u": None, "labelled": "walking"})
    run_stages(con, load_config(), Path("."), only=("recording_labels", "motion_intervals"))
    iv = con.execute("select label, start_s, end_s, n_windows from motion_intervals order by start_s").fetchall()
    assert iv == [("walking", 0.0, 10.0, 2), ("stationary", 10.0, 15.0, 1), ("walking", 15.0, 20.0, 1),
                  ("walking", 25.0, 30.0, 1)]
    cfg = load_config(overrides={"classify": {"applied_model": "lda"}})
    run_stages(con, cfg, Path("."), only=("recording_labels", "motion_intervals"))
    assert con.execute("select label, start_s, end_s from motion_intervals").fetchall() == [("running", 0.0, 30.0)]


PDR_STAGES = ("recording_labels", "motion_intervals", "walk_edges", "pdr_steps", "walk_edge_warnings")


def test_pdr_steps_keep_walking_steps_of_unlabelled_recordings_only():
    from pipeline.config import load_config
    from pipeline.stages import run_stages

    p = pd.concat([_applied("u", ["stationary", "walking", "running", "walking"]),
                   _applied("seg", ["stationary"] * 4), _applied("act", ["stationary"] * 4)], ignore_index=True)
    mids = np.arange(0.5, 20.0, 1.0)  # one step a second over 20 s in every recording
    steps = pd.concat([pd.DataFrame({"recording_id": r, "step_index": np.arange(mids.size),
                                     "t_start_s": mids - 0.25, "t_end_s": mids + 0.25})
                       for r in ("u", "seg", "act", "none")], ignore_index=True)
    con = _stage_db(p, steps, {"u": None, "seg": None, "act": "walking", "none": None}, labelled_segments=("seg",))
    con.execute("delete from window_predictions where recording_id = 'none'")
    run_stages(con, load_config(), Path("."), only=PDR_STAGES)
    got = dict(con.execute("select recording_id, count(*) from pdr_steps group by all").fetchall())
    # u: walking in [5, 10) and [15, 20): 10 steps; the others keep all 20
    assert got == {"u": 10, "seg": 20, "act": 20, "none": 20}
    src = dict(con.execute("select recording_id, any_value(mode_source) from pdr_steps group by all").fetchall())
    assert src == {"u": "classifier", "seg": "labels", "act": "labels", "none": "unclassified"}
    kept = con.execute("select (t_start_s + t_end_s) / 2 from pdr_steps where recording_id = 'u'").fetchall()
    assert all(5 <= m < 10 or 15 <= m < 20 for (m,) in kept)
    run_stages(con, load_config(overrides={"classify": {"pdr_modes": ["walking", "running"]}}), Path("."),
               only=PDR_STAGES)
    assert con.execute("select count(*) from pdr_steps where recording_id = 'u'").fetchall()[0][0] == 15


def _walk_then(rid, labels, last_step_s, period_s=0.5, first_step_s=6.0, end_s=None):
    """A walk with one step every period_s from first_step_s to last_step_s (starts, s; each step a
    period long), classified window by window as labels (5 s windows from 0 s)."""
    starts = np.arange(first_step_s, last_step_s + 1e-9, period_s)
    steps = pd.DataFrame({"recording_id": rid, "step_index": np.arange(starts.size),
                          "t_start_s": starts, "t_end_s": starts + period_s})
    return _applied(rid, labels), steps


def _edges_db(cases):
    preds, steps = zip(*cases, strict=True)
    con = _stage_db(pd.concat(preds, ignore_index=True), pd.concat(steps, ignore_index=True),
                    {c[1]["recording_id"].iloc[0]: None for c in cases})
    from pipeline.config import load_config
    from pipeline.stages import run_stages

    run_stages(con, load_config(), Path("."), only=PDR_STAGES)
    return con


def test_steps_that_walk_on_past_a_walking_interval_into_standing_are_kept_up_to_the_stop():
    # walking classified 5-20 s, the walk goes on (a step every 0.5 s) until a step starting at
    # 22.5 s, then standing to 30 s (newuser4 N12: the last window is mostly standing)
    con = _edges_db([_walk_then("stop", ["stationary", "walking", "walking", "walking", "stationary", "stationary"],
                                22.5),
                     # the same, but the steps go on for the whole recording: no stop within a window
                     _walk_then("on", ["stationary", "walking", "walking", "walking", "stationary", "stationary"],
                                29.0),
                     # walking turns into running at a similar cadence: another mode, not continued
                     _walk_then("run", ["stationary", "walking", "walking", "walking", "running", "stationary"],
                                22.5)])
    got = dict(con.execute("select recording_id, count(*) from pdr_steps group by all").fetchall())
    n_true = {"stop": 34, "on": 47, "run": 34}                      # steps starting 6.0 ... 22.5 / 29.0
    # in the walking interval [5, 20): midpoints 6.25 ... 19.75, 28 steps; 'stop' keeps its last 6
    assert got == {"stop": n_true["stop"], "on": 28, "run": 28}
    edges = con.execute("""select recording_id, side, n_steps, kept, reason, stretch_labels from walk_edges
                           order by 1, 2""").fetchall()
    assert edges == [("on", "end", 10, False, "no stop within a window", "stationary"),   # 20.25 ... 24.75
                     ("run", "end", 6, False, "another motion mode", "running"),
                     ("stop", "end", 6, True, None, "stationary")]
    warned = dict(con.execute("select recording_id, warnings from recordings").fetchall())
    assert warned["stop"] is None and warned["run"] is None
    assert "10 detected step(s) after the walking interval ending at 20.0 s continue its rhythm" in warned["on"]
    assert "left out of PDR" in warned["on"]
    # a run that reuses the database writes `recordings` afresh and the warning again, once
    from pipeline.config import load_config
    from pipeline.stages import Build, run_stages

    con.execute("update recordings set warnings = null")
    build = Build(con, load_config(), Path("."), reused=True)
    assert [s for s, _ in run_stages(con, build.config, Path("."), build=build, only=PDR_STAGES)] == ["walk_edge_warnings"]
    again = con.execute("select warnings from recordings where recording_id = 'on'").fetchone()[0]
    assert again == warned["on"]


def test_a_walk_that_starts_inside_a_standing_window_keeps_its_first_steps():
    # standing until 3.0 s, then steps every 0.6 s; the first window (0-5 s) is classified standing
    con = _edges_db([_walk_then("late", ["stationary", "walking", "walking", "stationary"], 14.4, period_s=0.6,
                                first_step_s=3.0)])
    first = con.execute("select min(t_start_s), count(*) from pdr_steps").fetchone()
    assert first[0] == pytest.approx(3.0)
    edge = con.execute("select side, n_steps, kept, quiet_s from walk_edges where side = 'start'").fetchone()
    assert edge[:3] == ("start", 3, True) and edge[3] == pytest.approx(3.0)  # 3.0, 3.6, 4.2 s; still from 0 s


def test_report_renders_tables_figures_and_no_data(tmp_path):
    import duckdb

    from pipeline.report.classify import render

    df = _synthetic_windows()
    unl = df.iloc[:4].copy()
    unl["recording_id"], unl["label"] = "new_walk", None
    feats = pd.concat([df, unl], ignore_index=True)
    res = evaluate(feats, ClassifyParams(models=("gauss_bayes", "lda"), schemes=("loso", "in_sample")))
    con = duckdb.connect()
    create_from_frame(con, "window_features", feats.drop(columns=["subject", "split"]))
    for name, table in res.items():
        create_from_frame(con, name, table)
    create_from_frame(con, "lda_projection", lda_projection_frame(feats, ClassifyParams()))
    con.execute("""create table confusion as select model, scheme, true_label, predicted_label, count(*) as n
                   from window_predictions where true_label is not null and not rejected group by all""")
    con.execute("""create table recordings as select distinct recording_id,
                   case when recording_id = 'new_walk' then null else 'walking' end as activity from window_features""")
    con.execute("create table segments (recording_id varchar, label varchar)")
    con.execute("create table recording_labels as select recording_id, activity is not null as has_labels "
                "from recordings")
    md = render(con, tmp_path)
    for text in ("## Evaluation", "Which model wins where", "gauss_bayes — loso", "figures/classify_fig12_lda.png",
                 "new_walk"):
        assert text in md
    for png in ("classify_reject_curve.png", "classify_fig11_std_peak.png", "classify_fig12_lda.png",
                "classify_timeline.png"):
        assert (tmp_path / "figures" / png).stat().st_size > 1000
    empty = render(duckdb.connect(), tmp_path / "empty")
    assert "No data" in empty and "table `confusion` is missing" in empty


@pytest.mark.filterwarnings("ignore:y_pred contains classes not in y_true")
def test_metrics_match_scikit_learn(rng):
    from sklearn.metrics import accuracy_score, balanced_accuracy_score

    from pipeline.classify import _metrics

    for _ in range(20):
        t = rng.choice(["a", "b", "c"], size=50, p=[0.6, 0.3, 0.1])
        p = np.where(rng.random(50) < 0.7, t, rng.choice(["a", "b", "c", "d"], size=50))
        acc, bal = _metrics(t, p)
        assert acc == pytest.approx(accuracy_score(t, p))
        assert bal == pytest.approx(balanced_accuracy_score(t, p))
    assert _metrics(np.array(["a", "a"]), np.array(["a", "b"])) == (0.5, 0.5)  # one class: no warning, no error


def _gaussian_classes(rng, n, centres):
    X = np.vstack([rng.normal(c, 1.0, (n, len(c))) for c in centres])
    y = np.repeat([f"c{i}" for i in range(len(centres))], n)
    return X, y


def test_outside_trained_classes_flags_an_unseen_mode_and_spares_the_trained_ones():
    from pipeline.classify import outside_trained_classes

    rng = np.random.default_rng(3)
    names = ["f1", "f2", "f3", "f4"]  # not scale features: no log
    centres = [np.zeros(4), np.full(4, 6.0)]
    X, y = _gaussian_classes(rng, 300, centres)
    fresh, _ = _gaussian_classes(rng, 500, centres)  # new windows of the trained classes
    unseen = rng.normal(-8.0, 1.0, (500, 4))          # a mode nobody labelled
    params = ClassifyParams(features=tuple(names))
    assert outside_trained_classes(X, y, fresh, names, params).mean() < 0.01
    assert outside_trained_classes(X, y, unseen, names, params).mean() > 0.99
    # halfway between the two classes is far from both
    assert outside_trained_classes(X, y, np.full((1, 4), 3.0), names, params).all()
    assert not outside_trained_classes(X, y, unseen, names, ClassifyParams(novelty_level=1.0)).any()
    with pytest.raises(ValueError, match="novelty_level"):
        ClassifyParams(novelty_level=0.0)


def _walk_run_still() -> pd.DataFrame:
    """Labelled walking and running windows, and an unlabelled stationary recording ('still'): the
    classifier is trained on walking and running only."""
    df = _synthetic_windows()
    walk = df[df["label"] == "walking"].copy()
    run = walk.copy()
    run["recording_id"], run["label"] = run["recording_id"] + "-run", "running"
    run["acc_std_ms2"] *= 4.0
    run["peak_freq_hz"] += 0.9
    still = df[df["label"] == "stationary"].iloc[:6].copy()
    still["recording_id"], still["label"] = "still", None
    return pd.concat([walk, run, still], ignore_index=True)


def test_applied_windows_of_an_unseen_mode_are_rejected_not_labelled():
    feats = _walk_run_still()
    res = evaluate(feats, ClassifyParams(models=("gauss_bayes",), schemes=("in_sample",)))
    wp = res["window_predictions"]
    applied = wp[wp["scheme"] == "applied"]
    assert len(applied) == 6 and applied["outside_classes"].all() and applied["rejected"].all()
    assert wp.loc[wp["scheme"] == "in_sample", "outside_classes"].isna().all()
    # the same windows are labelled normally once stationary is a trained class
    feats2 = pd.concat([_synthetic_windows(), feats[feats["recording_id"] == "still"]], ignore_index=True)
    wp2 = evaluate(feats2, ClassifyParams(models=("gauss_bayes",), schemes=("in_sample",)))["window_predictions"]
    applied2 = wp2[wp2["scheme"] == "applied"]
    assert not applied2["outside_classes"].any()
    assert (applied2["predicted_label"] == "stationary").all()


def test_timeline_gives_each_recording_its_own_time_axis():
    import matplotlib.pyplot as plt

    from pipeline.report.classify import _timeline_figure

    rows = [("short", 5.0 * k, "walking") for k in range(8)] + [("long", 5.0 * k, "stationary") for k in range(2000)]
    wp = pd.DataFrame(rows, columns=["recording_id", "window_start_s", "mode"])
    wp["window_end_s"] = wp["window_start_s"] + 5.0
    colors = {"walking": "g", "stationary": "b"}
    fig = _timeline_figure(wp, ["long", "short"], ["stationary", "walking"], colors, "gauss_bayes")
    try:
        axes = fig.get_axes()
        assert len(axes) == 2
        assert axes[0].get_xlim()[1] == pytest.approx(10000.0)
        assert axes[1].get_xlim()[1] == pytest.approx(40.0)  # not squeezed onto the 10000 s axis
    finally:
        plt.close(fig)


def test_pages_warn_about_motion_outside_the_trained_classes():
    import duckdb

    from pipeline.report.common import outside_classes_lines

    feats = _walk_run_still()
    res = evaluate(feats, ClassifyParams(models=("gauss_bayes",), schemes=("in_sample",)))
    con = duckdb.connect()
    create_from_frame(con, "window_features", feats.drop(columns=["subject", "split"]))
    create_from_frame(con, "window_predictions", res["window_predictions"])
    con.execute("create table recording_labels as select distinct recording_id, label is not null as has_labels "
                "from window_features")
    lines = outside_classes_lines(con, isolated=False)
    assert len(lines) == 1 and lines[0].startswith("- **still**: 6 of 6 windows (30 s)")
    assert "(running, walking)" in lines[0]


def test_short_runs_of_outside_windows_are_transitions_and_keep_their_mode():
    from pipeline.classify import SUSTAINED_OUTSIDE_WINDOWS, sustained_outside

    assert SUSTAINED_OUTSIDE_WINDOWS == 3
    rec = np.array(["a"] * 10 + ["b"] * 2)
    starts = np.r_[np.arange(10) * 5.0, 0.0, 5.0]
    outside = np.array([0, 1, 0, 1, 1, 0, 1, 1, 1, 0, 1, 1], dtype=bool)
    got = sustained_outside(outside, rec, starts)
    # a: single and double runs are transitions; the run of three is sustained; b: outside throughout
    np.testing.assert_array_equal(got, [0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 1, 1])
    # the order of the rows does not matter, the window starts do
    perm = np.random.default_rng(0).permutation(rec.size)
    np.testing.assert_array_equal(sustained_outside(outside[perm], rec[perm], starts[perm]), got[perm])


def test_forest_fits_on_threads_leave_the_warning_filters_as_they_were():
    """The forest's threads reset and restore the process-wide warning filters, which is not
    thread-safe: a fit that left them empty made every later fit warn once per tree (thousands of
    lines on stderr). Ten threaded fits: the filters are unchanged and nothing warned."""
    import warnings

    from pipeline.classify import _fit
    from pipeline.classify_params import ClassifyParams

    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 3))
    y = np.where(X[:, 0] > 0, "walking", "running")
    params = ClassifyParams(n_trees=64)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        before = list(warnings.filters)
        for _ in range(10):
            _fit("random_forest", ["a", "b", "c"], params, X, y, n_jobs=2)
            assert warnings.filters == before
    assert not [w for w in caught if "should be used with" in str(w.message)]


def _classify_build(con, out_dir, feats: pd.DataFrame, jobs: int = 1):
    """A set-stage Build whose database holds ``feats`` as window_features (and its recordings)."""
    from pipeline.config import load_config
    from pipeline.stages import Build

    con.execute("drop table if exists window_features")
    con.execute("drop table if exists recordings")
    create_from_frame(con, "window_features", feats.drop(columns=["subject", "split"]))
    create_from_frame(con, "recordings", feats[["recording_id", "subject", "split"]].drop_duplicates())
    config = load_config(None, {"classify": {"models": ["gauss_bayes", "random_forest"], "n_trees": 10}})
    return Build(con, config, Path(out_dir), run={"jobs": jobs})


def _with_unlabelled(df: pd.DataFrame, n: int) -> pd.DataFrame:
    unl = df.iloc[:n].copy()
    unl["recording_id"], unl["label"], unl["subject"] = "unlabelled", None, "s9"
    return pd.concat([df, unl], ignore_index=True)


def test_an_unchanged_labelled_set_reuses_its_cross_validation_and_a_changed_label_does_not(tmp_path):
    """newuser4 N14: one unlabelled file added to 276 redid the whole cross-validation (70 of 87 s).
    The cross-validation is kept under a key of the labelled windows: an unlabelled recording added
    reads it (seen here by a value written into the kept table), and gives the tables a fresh
    computation gives; a changed label computes it again."""
    import duckdb

    from pipeline.set_stages import classify_cv_root, classify_tables

    df = _synthetic_windows()
    con = duckdb.connect()
    out = tmp_path / "out"
    first = classify_tables(_classify_build(con, out, _with_unlabelled(df, 4)))
    kept = list(classify_cv_root(out).iterdir())
    assert len(kept) == 1 and (kept[0] / "classifier_evaluation.parquet").is_file()
    assert (first["window_predictions"]["scheme"] == "applied").any()
    more = _with_unlabelled(df, 9)  # the unlabelled recording grew; the labelled windows did not change
    fresh = classify_tables(_classify_build(duckdb.connect(), tmp_path / "fresh", more))
    again = classify_tables(_classify_build(con, out, more))
    assert list(classify_cv_root(out).iterdir()) == kept
    for name in ("window_predictions", "classifier_evaluation", "reject_curve", "lda_projection"):
        pd.testing.assert_frame_equal(again[name].reset_index(drop=True), fresh[name].reset_index(drop=True),
                                      check_dtype=False, check_exact=True, obj=name)
    ev = pd.read_parquet(kept[0] / "classifier_evaluation.parquet")
    ev["accuracy"] = -1.0  # what only a reused cross-validation can answer
    ev.to_parquet(kept[0] / "classifier_evaluation.parquet", index=False)
    assert (classify_tables(_classify_build(con, out, more))["classifier_evaluation"]["accuracy"] == -1.0).all()
    relabelled = more.copy()
    relabelled.loc[relabelled.index[0], "label"] = "walking"  # one labelled window changes its label
    (classify_cv_root(out) / "mine.txt").write_text("a user's note")  # not the pipeline's: stays
    changed = classify_tables(_classify_build(con, out, relabelled))
    assert (changed["classifier_evaluation"]["accuracy"] >= 0).all()
    # the old key's cross-validation is no longer read: removed (the 3 newest keys were kept)
    left = sorted(p.name for p in classify_cv_root(out).iterdir())
    assert len(left) == 2 and "mine.txt" in left and kept[0].name not in left


def test_fits_spread_over_a_pool_give_the_tables_of_one_process():
    from pipeline.parallel import worker_pool

    feats = _with_unlabelled(_synthetic_windows(), 6)
    params = ClassifyParams(models=("gauss_bayes", "lda", "random_forest"), n_trees=20)
    here = evaluate(feats, params)
    pool = worker_pool(2)
    try:
        apart = evaluate(feats, params, n_jobs=2, pool=pool)
    finally:
        pool.shutdown()
    assert here.keys() == apart.keys()
    for name in here:
        pd.testing.assert_frame_equal(here[name], apart[name], check_exact=True, obj=name)


def test_a_model_whose_fit_fails_in_a_fold_is_reported_not_fatal(monkeypatch):
    """newuser5 N21: a shortened segment left a fold 3 training windows and the LDA's eigen solver
    raised LinAlgError; the whole run ended in a traceback. The model is left out of that scheme
    with the reason (classifier_evaluation.reason, classify.md), the others are evaluated, and its
    applied windows stay unclassified when its full fit fails too. (Fault injected in one model's
    fits: which real windows make scipy fail is not portable.)"""
    import pipeline.classify as cl

    real = cl._fit

    def failing(name, *args, **kw):
        if name == "lda":
            raise np.linalg.LinAlgError("The leading minor of order 2 of B is not positive definite.")
        return real(name, *args, **kw)

    monkeypatch.setattr(cl, "_fit", failing)
    df = _synthetic_windows()
    df.loc[df.index[:6], "label"] = None  # an unlabelled stretch to apply the models to
    out = evaluate(df, ClassifyParams())
    ev = out["classifier_evaluation"].set_index(["model", "scheme"])
    lda = ev.xs("lda", level="model")
    assert lda["balanced_accuracy"].isna().all() and lda["reason"].str.contains("LinAlgError").all()
    others = ev.drop(index="lda", level="model")
    assert others["balanced_accuracy"].notna().all() and others["reason"].isna().all()
    pred = out["window_predictions"]
    assert not (pred["model"].eq("lda") & pred["scheme"].ne("applied")).any()
    applied = pred[pred["model"].eq("lda") & pred["scheme"].eq("applied")]
    assert len(applied) == 6 and applied["predicted_label"].isna().all() and applied["rejected"].all()


def test_a_stationary_stretch_inside_a_walk_whose_steps_keep_the_rhythm_is_one_warning_with_its_span():
    # newuser5 N24: a U-turn window in the middle of a walk classified stationary (15-20 s) between
    # two walking intervals; the steps go on at 0.6 s through it and are left out of PDR
    labels = ["stationary", "walking", "walking", "stationary", "walking", "walking", "stationary"]
    con = _edges_db([_walk_then("turn", labels, 29.0, period_s=0.6)])
    starts = np.arange(6.0, 29.0 + 1e-9, 0.6)
    inside = int(np.count_nonzero((starts + 0.3 >= 15.0) & (starts + 0.3 < 20.0)))
    warned = con.execute("select warnings from recordings where recording_id = 'turn'").fetchone()[0]
    assert f"{inside} detected step(s) from 15.0 to 20.0 s, a stretch classified stationary between two " \
           "walking intervals, keep the walk's rhythm (0.60 s per step)" in warned
    assert "left out of PDR" in warned
    assert "continue its rhythm" not in warned  # not also as two edge warnings counting the same steps twice
    dropped = con.execute("""select count(*) from steps s where not exists (select 1 from pdr_steps p
                             where p.recording_id = s.recording_id and p.step_index = s.step_index)""").fetchone()[0]
    assert dropped == inside
    # a stretch whose steps stop inside it (a real pause between two walks) is not this warning
    paused = np.concatenate([np.arange(6.0, 15.5, 0.6), np.arange(20.5, 29.0, 0.6)])
    steps = pd.DataFrame({"recording_id": "pause", "step_index": np.arange(paused.size),
                          "t_start_s": paused, "t_end_s": paused + 0.6})
    con = _edges_db([(_applied("pause", labels), steps)])
    warned = con.execute("select warnings from recordings where recording_id = 'pause'").fetchone()[0]
    assert warned is None or "between two walking intervals" not in warned


def test_a_slow_bout_wholly_inside_a_stretch_classified_stationary_is_a_warning():
    """newuser6 M3: a mobgap daily-life bout of 17 slow steps (0.25 m/s) was classified stationary
    at posterior 1.000 by a model trained on IPOL; its 13 detected steps left PDR with no word. A
    bout of at least min_bout_steps steps wholly inside a still stretch is a warning with its span;
    three steps (a fidget) are not."""
    labels = ["walking", "walking", "stationary", "stationary", "stationary", "stationary", "stationary"]
    walk = np.arange(0.5, 9.6, 0.5)
    slow = 20.0 + 1.1 * np.arange(10)
    fidget = np.array([33.0, 33.6, 34.2])
    starts = np.concatenate([walk, slow])
    steps = pd.DataFrame({"recording_id": "slow", "step_index": np.arange(starts.size),
                          "t_start_s": starts, "t_end_s": starts + np.r_[np.full(walk.size, 0.5), np.full(10, 1.0)]})
    f = np.concatenate([walk, fidget])
    steps2 = pd.DataFrame({"recording_id": "fidget", "step_index": np.arange(f.size), "t_start_s": f, "t_end_s": f + 0.5})
    con = _edges_db([(_applied("slow", labels), steps), (_applied("fidget", labels), steps2)])
    warned = dict(con.execute("select recording_id, warnings from recordings").fetchall())
    assert ("10 detected steps from 20.5 to 30.4 s, 0.91 steps/s lie in a stretch classified stationary: left out of "
            "PDR") in warned["slow"]
    assert warned["fidget"] is None or "lie in a stretch classified" not in warned["fidget"]
    assert con.execute("select count(*) from pdr_steps where recording_id = 'slow'").fetchone()[0] == walk.size
