"""The set-based SQL stages (sql/0*.sql) against the numpy oracles and hand-worked values:
step ↔ segment assignment, step-count errors, the K fit (eq. 14), distances (eq. 15), errors
(eq. 16) in-sample and leave-one-walk-out, the calibration exclusion of walks with dropped
packets, and the PDR track (eq. 19)."""
from __future__ import annotations

from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import pytest
from step_length_oracle import rank_models, selection_honest

from pipeline import schema
from pipeline.config import load_config
from pipeline.db import create_from_frame
from pipeline.signal.steps import PATTERNS
from pipeline.stages import run_stages

STAGES = ("recording_labels", "walk_edges", "pdr_steps", "step_segments", "step_count_errors", "step_length_walks",
          "step_length_models", "step_length_honest", "step_length_groups", "distance_estimates", "trajectory_steps", "trajectory")


def _walk_steps(rng, n, t0=0.0, length=0.7):
    t = t0 + np.arange(n) * 0.55
    df = pd.DataFrame({"step_index": np.arange(n), "t_start_s": t, "t_end_s": t + 0.55,
                       "heading_rad": np.where(np.arange(n) < n // 2, 0.0, np.pi)})
    for j, p in enumerate(PATTERNS):
        df[p] = length * (1 + j) * rng.uniform(0.8, 1.2, n)
    return df


def _db(walks: dict, missing: dict | None = None, groups: dict | None = None, returns: dict | None = None,
        starts: dict | None = None, labels: dict | None = None, longest_gap: dict | None = None,
        true_steps: dict | None = None):
    """walks: {recording_id: (steps, walked_distance_m)}; one segment 'trial' per recording
    (returns: {recording_id: returns_to_start}, default NULL; starts: {recording_id: the segment's
    start_s}, default 0.1 s before the first step; true_steps: {recording_id: the segment's true
    count or None}, default one more than its steps)."""
    con = duckdb.connect()
    recs, segs, steps, qual = [], [], [], []
    for rid, (st, dist) in walks.items():
        recs.append({"recording_id": rid, "status": "ok", "activity": (labels or {}).get(rid, "walking"),
                     "calibration_group": (groups or {}).get(rid), "x0_m": None, "y0_m": None})
        segs.append({"recording_id": rid, "segment_id": "trial",
                     "start_s": (starts or {}).get(rid, float(st.t_start_s.min()) - 0.1),
                     "end_s": float(st.t_end_s.max()) + 0.1, "label": (labels or {}).get(rid, "walking"),
                     "walked_distance_m": dist,
                     "true_steps": (true_steps or {}).get(rid, len(st) + 1), "returns_to_start": (returns or {}).get(rid)})
        steps.append(st.assign(recording_id=rid))
        qual.append({"recording_id": rid, "segment_id": "trial", "n_samples": 0, "expected_samples": 0.0,
                     "missing_fraction": (missing or {}).get(rid, 0.0),
                     "longest_gap_s": (longest_gap or {}).get(rid, 0.0)})
    create_from_frame(con, "recordings", pd.DataFrame(recs).astype({"calibration_group": object, "x0_m": float, "y0_m": float}))
    create_from_frame(con, "segments", pd.DataFrame(segs).astype({"returns_to_start": "boolean"}))
    create_from_frame(con, "steps", pd.concat(steps, ignore_index=True))
    create_from_frame(con, "segment_quality", pd.DataFrame(qual))
    con.execute(schema.empty_table_sql("window_predictions"))
    con.execute(schema.empty_table_sql("motion_intervals"))
    con.execute(schema.empty_table_sql("step_cadence"))  # the cadence check is per recording, not needed here
    return con


def test_step_length_stages_match_the_numpy_oracle(rng):
    walks = {f"w{i}": (_walk_steps(rng, n), d) for i, (n, d) in enumerate([(30, 20.0), (36, 25.0), (28, 19.0), (40, 27.5)])}
    groups = {"w0": "A", "w1": "A", "w2": "B", "w3": "B"}
    con = _db(walks, groups=groups)
    run_stages(con, load_config(), Path("."), only=STAGES)
    sql = con.execute("select calibration_group, pattern, q, K, rel_error_in_sample, rel_error_loo, rank "
                      "from step_length_models where calibration_group <> '(pooled)' order by calibration_group, pattern, q").fetchdf()
    oracle = rank_models({w: s for w, (s, _) in walks.items()}, {w: d for w, (_, d) in walks.items()}, groups)
    oracle = oracle.sort_values(["calibration_group", "pattern", "q"]).reset_index(drop=True)
    assert len(sql) == len(oracle) == 2 * 6 * 4
    for col in ("K", "rel_error_in_sample", "rel_error_loo"):
        np.testing.assert_allclose(sql[col].to_numpy(float), oracle[col].to_numpy(float), rtol=1e-10)
    # the SQL ranking uses the same leave-one-out order (ties broken by in-sample error)
    best_sql = sql[sql["rank"] == 1].set_index("calibration_group")
    best_or = oracle[oracle["rank"] == 1].set_index("calibration_group")
    for g in ("A", "B"):
        assert best_sql.loc[g, "rel_error_loo"] == pytest.approx(best_or.loc[g, "rel_error_loo"])
    # step counts: every step's midpoint lies in its segment; true_steps was set one higher
    e = con.execute("select recording_id, detected_steps, true_steps, rel_error from step_count_errors").fetchall()
    for rid, det, true, rel in e:
        assert det == len(walks[rid][0]) and rel == pytest.approx((det - true) / true)


def test_hand_worked_K_and_leave_one_out():
    # three walks of one group, pattern p1 with q = 1: Σp = 10, 20, 30 for 10, 22, 27 m
    walks = {}
    for rid, (n, dist) in {"a": (10, 10.0), "b": (20, 22.0), "c": (30, 27.0)}.items():
        st = _walk_steps(np.random.default_rng(0), n)
        st["p1"] = 1.0
        walks[rid] = (st, dist)
    con = _db(walks)
    run_stages(con, load_config(), Path("."), only=STAGES)
    K, ins, loo = con.execute("select K, rel_error_in_sample, rel_error_loo from step_length_models "
                              "where pattern = 'p1' and q = 1").fetchall()[0]
    assert K == pytest.approx(59 / 60)                                          # eq. 14: Σs / Σp
    assert ins == pytest.approx((abs(59 / 6 - 10) + abs(59 / 3 - 22) + abs(29.5 - 27)) / 59)  # eq. 16
    loo_est = {"a": 49 / 50 * 10, "b": 37 / 40 * 20, "c": 32 / 30 * 30}
    assert loo == pytest.approx((abs(loo_est["a"] - 10) + abs(loo_est["b"] - 22) + abs(loo_est["c"] - 27)) / 59)
    got = dict(con.execute("select recording_id, estimated_m_loo from distance_estimates "
                           "where pattern = 'p1' and q = 1").fetchall())
    assert got == pytest.approx(loo_est)


def test_walks_with_dropped_packets_do_not_calibrate():
    walks = {}
    for rid, (n, dist) in {"a": (10, 10.0), "b": (20, 22.0), "c": (30, 27.0)}.items():
        st = _walk_steps(np.random.default_rng(0), n)
        st["p1"] = 1.0
        walks[rid] = (st, dist)
    con = _db(walks, missing={"c": 0.2})  # above the default max_missing_calibration = 0.10
    run_stages(con, load_config(), Path("."), only=STAGES)
    K, n, n_x = con.execute("select K, n_walks, n_walks_excluded from step_length_models "
                            "where pattern = 'p1' and q = 1").fetchall()[0]
    assert (K, n, n_x) == (pytest.approx(32 / 30), 2, 1)                       # a and b only
    est = dict(con.execute("select recording_id, estimated_m_loo from distance_estimates "
                           "where pattern = 'p1' and q = 1").fetchall())
    assert est["c"] == pytest.approx(32 / 30 * 30)  # predicted out of sample by K of a and b
    assert est["a"] == pytest.approx(22 / 20 * 10)  # leave-one-out among the calibration walks
    # max_missing_calibration = 1 keeps every walk
    run_stages(con, load_config(overrides={"steps": {"max_missing_calibration": 1.0}}), Path("."), only=STAGES)
    assert con.execute("select K from step_length_models where pattern = 'p1' and q = 1").fetchall()[0][0] == \
        pytest.approx(59 / 60)


def test_a_clock_jump_inside_a_walk_is_named_a_clock_jump_not_dropped_packets():
    """newuser5 N22: a clock that jumps 60 s forward inside a walk (no row lost) was refused for
    calibration as 'raw samples missing for 74.6 % of the walk (dropped packets)'."""
    walks = {}
    for rid, (n, dist) in {"a": (10, 10.0), "b": (20, 22.0), "jump": (30, 27.0), "drops": (30, 27.0)}.items():
        st = _walk_steps(np.random.default_rng(0), n)
        walks[rid] = (st, dist)
    span = {rid: float(st.t_end_s.max() - st.t_start_s.min()) + 0.2 for rid, (st, _) in walks.items()}
    con = _db(walks, missing={"jump": 0.746, "drops": 0.2},
              longest_gap={"jump": 0.746 * span["jump"], "drops": 0.05})
    run_stages(con, load_config(), Path("."), only=STAGES)
    reason = dict(con.execute("select recording_id, any_value(reason) from step_length_walks group by 1").fetchall())
    assert reason["jump"] == (f"the time stamps jump {round(0.746 * span['jump'], 1)} s forward inside the walk "
                              "(a clock jump, a pause, or a stretch of samples lost): 74.6 % of its span has no samples, above "
                              "[steps] max_missing_calibration = 10.0 %: estimated, not calibrating")
    assert reason["drops"].startswith("raw samples missing for 20.0 % of the walk (dropped packets)")
    assert reason["a"] is None


def test_segment_quality_tells_one_long_hole_from_many_short_ones():
    from pipeline.manifest import RecordingSpec, Segment
    from pipeline.recording import segment_quality

    t = np.arange(0, 20, 0.01)
    jump = np.where(t >= 9.0, t + 60.0, t)                     # the clock jumps 60 s at 9 s, no row lost
    drops = np.delete(t, np.arange(500, 1500, 10))             # every 10th sample of 5-15 s lost
    segs = (Segment("walk", 5.0, 15.0 + 60.0, "walking", 20.0, None),)
    spec = RecordingSpec(recording_id="r", path="x", row=2, segments=segs)
    q = segment_quality(jump, 100.0, spec).iloc[0]
    assert q["longest_gap_s"] == pytest.approx(60.0, abs=0.02)
    assert q["longest_gap_s"] >= 0.5 * q["missing_fraction"] * 70.0
    q = segment_quality(drops, 100.0, RecordingSpec(recording_id="r", path="x", row=2,
                                                      segments=(Segment("walk", 5.0, 15.0, "walking", 20.0, None),)))
    q = q.iloc[0]
    assert q["longest_gap_s"] == pytest.approx(0.01, abs=1e-6) and q["missing_fraction"] == pytest.approx(0.1, abs=1e-3)


def _four_p1_walks() -> dict:
    """Walks a-d of 10, 20, 30 and 12 steps over 10, 22, 27 and 13 m, every p1 = 1 (so K = m per step)."""
    walks = {}
    for rid, (n, dist) in {"a": (10, 10.0), "b": (20, 22.0), "c": (30, 27.0), "d": (12, 13.0)}.items():
        st = _walk_steps(np.random.default_rng(0), n)
        st["p1"] = 1.0
        walks[rid] = (st, dist)
    return walks


def _assert_k_from_a_b_d(con) -> None:
    """Run the stages; K of p1^1 is fitted on walks a, b and d only (45 m over 42 steps, eq. 14)."""
    run_stages(con, load_config(), Path("."), only=STAGES)
    K, n, n_x = con.execute("select K, n_walks, n_walks_excluded from step_length_models "
                            "where pattern = 'p1' and q = 1 and calibration_group = 'all'").fetchall()[0]
    assert (K, n, n_x) == (pytest.approx(45 / 42), 3, 1)


def test_a_walk_whose_count_the_cadence_check_doubts_does_not_calibrate():
    """newuser5 N17: three walks of one group declared at half their sample rate counted 8–20 of
    32–39 steps, flagged doubtful, and still fitted K: the group's right walks then read 46–68 % off.
    A doubt beyond what the estimate resolves keeps the walk out of K (estimated, with the reason); a
    count the estimate only cannot confirm (within its resolution) still calibrates."""
    walks = _four_p1_walks()
    con = _db(walks, true_steps={"c": None, "d": None})  # no true count: the cadence check's doubt decides
    con.execute("insert into step_cadence (recording_id, scope, segment_id, start_s, end_s, detected_steps, "
                "cadence_steps, count_resolution_steps, silent_periodic_s, flagged, reason) values "
                "('c', 'segment', 'trial', 0, 20, 30, 60, 4, 0, true, '30 steps detected, the cadence implies 60'), "
                "('d', 'segment', 'trial', 0, 8, 12, 14, 3, 0, true, 'within the ±3 steps: the count is not confirmed')")
    _assert_k_from_a_b_d(con)
    cal, why = con.execute("select calibration, reason from step_length_walks where recording_id = 'c' "
                           "and pattern = 'p1' and q = 1").fetchall()[0]
    assert not cal and why == ("doubtful step count (step_cadence: 30 steps detected, the cadence implies 60): "
                               "estimated, not calibrating")


def test_a_walks_true_count_decides_whether_it_calibrates_not_the_cadence_doubt():
    """newuser6: a mobgap bout counted 13 of its 17 true steps fitted K (the cadence check did not
    doubt it), one counted exactly (5 of 5) did not (the cadence check did). Where the true count is
    known, a count off by more than [steps] max_count_error_calibration keeps the walk out of K and
    a right one calibrates, doubted or not."""
    walks = _four_p1_walks()
    con = _db(walks, true_steps={"a": 10, "b": 21, "c": 36, "d": 12})  # c: 30 of 36 (-16.7 %)
    con.execute("insert into step_cadence (recording_id, scope, segment_id, start_s, end_s, detected_steps, "
                "cadence_steps, count_resolution_steps, silent_periodic_s, flagged, reason) values "
                "('d', 'segment', 'trial', 0, 8, 12, 24, 3, 0, true, '12 steps detected, the cadence implies 24')")
    _assert_k_from_a_b_d(con)
    cal = dict(con.execute("select recording_id, calibration from step_length_walks where pattern = 'p1' and q = 1").fetchall())
    assert cal == {"a": True, "b": True, "c": False, "d": True}
    why = con.execute("select reason from step_length_walks where recording_id = 'c' and pattern = 'p1' and q = 1").fetchall()[0][0]
    assert why == ("30 steps detected of 36 true (-16.7 %), off by more than [steps] max_count_error_calibration = 10 %: "
                   "estimated, not calibrating")


def test_a_segment_whose_steps_lie_outside_the_pdr_modes_says_so(rng):
    """newuser5 N20: two walks labelled `walk` (pdr_modes = walking) read 'no step detected in the
    segment' with 269 and 294 steps in the steps table."""
    walks = {"w": (_walk_steps(rng, 20), 14.0), "ok": (_walk_steps(rng, 20), 14.0)}
    con = _db(walks, labels={"w": None})  # unlabelled: the classifier (trained on `walk`) says walk
    model = load_config().classify.mode_model
    con.execute("insert into window_predictions (recording_id, window_start_s, window_end_s, model, scheme, fold, "
                f"predicted_label, posterior, rejected) values ('w', 0, 5, '{model}', 'applied', 0, 'walk', 0.99, false)")
    con.execute("insert into motion_intervals (recording_id, start_s, end_s, label) values ('w', 0, 20, 'walk')")
    run_stages(con, load_config(), Path("."), only=STAGES)
    why = dict(con.execute("select recording_id, reason from step_count_errors").fetchall())
    assert why["ok"] is None
    assert why["w"] == "20 steps detected in the segment, none in a PDR mode ([classify] pdr_modes; see motion_intervals)"


def test_trajectory_is_the_cumulative_sum_of_eq19(rng):
    walks = {"w0": (_walk_steps(rng, 20), 14.0), "w1": (_walk_steps(rng, 24), 17.0), "w2": (_walk_steps(rng, 22), 16.0)}
    con = _db(walks)
    run_stages(con, load_config(overrides={"step_length": {"model_average": 1}}), Path("."), only=STAGES)
    pat, q, K = con.execute("select pattern, q, K from step_length_models where rank = 1 "
                            "and calibration_group = 'all'").fetchall()[0]
    tr = con.execute("select step_index, step_length_m, x_m, y_m from trajectory where recording_id = 'w0' "
                     "order by step_index").fetchdf()
    st = walks["w0"][0]
    length = K * st[pat].to_numpy() ** q                                         # eq. 13
    np.testing.assert_allclose(tr["step_length_m"], length, rtol=1e-12)
    np.testing.assert_allclose(tr["x_m"], np.cumsum(length * np.cos(st["heading_rad"])), atol=1e-9)  # eq. 19
    np.testing.assert_allclose(tr["y_m"], np.cumsum(length * np.sin(st["heading_rad"])), atol=1e-9)


def test_closure_only_for_walks_that_return_to_their_start(rng):
    # the same out-and-back steps (heading 0 then π); only the walk declared to return is scored
    walks = {w: (_walk_steps(rng, 20), 14.0) for w in ("back", "away", "unsaid")}
    con = _db(walks, returns={"back": True, "away": False})
    run_stages(con, load_config(), Path("."), only=STAGES + ("closure",))
    cl = con.execute("select * from closure order by recording_id").fetchdf().set_index("recording_id")
    tr = con.execute("select step_length_m, x_m, y_m from trajectory where recording_id = 'back' "
                     "order by step_index").fetchdf()
    x0 = tr["x_m"].iloc[0] - tr["step_length_m"].iloc[0]                   # before the first step (heading 0)
    closure = np.hypot(tr["x_m"].iloc[-1] - x0, tr["y_m"].iloc[-1] - tr["y_m"].iloc[0])
    assert cl.loc["back", "closure_m"] == pytest.approx(closure, rel=1e-9)
    assert cl.loc["back", "closure_rel"] == pytest.approx(closure / 14.0, rel=1e-9)
    assert cl.loc["back", "turn_deg"] == pytest.approx(180.0)
    assert pd.isna(cl.loc["back", "reason"])
    steps = con.execute("select min(step_index), max(step_index) from trajectory where recording_id = 'back'").fetchall()[0]
    assert (cl.loc["back", "first_step_index"], cl.loc["back", "last_step_index"]) == steps  # what pdr.md marks
    for rid, why in (("away", "does not return"), ("unsaid", "does not say")):
        assert cl.loc[rid, ["closure_m", "closure_rel", "turn_deg"]].isna().all()
        assert why in cl.loc[rid, "reason"] and cl.loc[rid, "n_steps"] == 20   # the row stays, with its reason


def test_a_walk_with_an_unknown_heading_gap_gets_no_closure_but_keeps_its_row(rng):
    """A gap of dropped samples across which the heading is unknown (steps.heading_gap_s) before
    any but the walk's first step: closure and turn NULL with the reason (newuser4 N3: a lost U-turn
    read 336°, closure 83 %, unflagged). One before the first step does not matter."""
    walks = {w: (_walk_steps(rng, 20), 14.0) for w in ("gap", "gap_before", "clean")}
    walks["gap"][0]["heading_gap_s"] = np.where(np.arange(20) == 10, 3.01, np.nan)
    walks["gap_before"][0]["heading_gap_s"] = np.where(np.arange(20) == 0, 5.0, np.nan)
    walks["clean"][0]["heading_gap_s"] = np.nan
    con = _db(walks, returns=dict.fromkeys(walks, True))
    run_stages(con, load_config(), Path("."), only=STAGES + ("closure",))
    cl = con.execute("select * from closure order by recording_id").fetchdf().set_index("recording_id")
    assert cl.loc["gap", ["closure_m", "closure_rel", "turn_deg"]].isna().all() and cl.loc["gap", "n_steps"] == 20
    t10 = walks["gap"][0]["t_start_s"].iloc[10]
    assert cl.loc["gap", "reason"] == (f"the heading is unknown for 3.01 s before the step at t = {t10:.2f} s "
                                       "(dropped samples inside a turn or longer than [heading] unknown_gap_s, or no "
                                       "gyro there): no closure or turn")
    for rid in ("gap_before", "clean"):
        assert cl.loc[rid, "turn_deg"] == pytest.approx(180.0) and pd.isna(cl.loc[rid, "reason"])


def test_a_hole_after_a_walks_labelled_start_voids_its_closure(rng):
    """newuser5 N13: 5 s lost 1.6 s after the walk's labelled start (5.36 s) took its first steps with
    it; the step after the hole became the walk's first, so its gap 'did not matter' and a 40 %
    closure that was data loss was scored. More than 1 s of the first step's gap inside the segment
    voids the closure; a gap that ends just after the labelled start does not."""
    walks = {w: (_walk_steps(rng, 20, t0=12.56), 14.0) for w in ("hole", "edge")}
    walks["hole"][0]["heading_gap_s"] = np.where(np.arange(20) == 0, 5.01, np.nan)
    walks["edge"][0]["heading_gap_s"] = np.where(np.arange(20) == 0, 5.01, np.nan)
    con = _db(walks, returns=dict.fromkeys(walks, True), starts={"hole": 5.36, "edge": 12.0})
    run_stages(con, load_config(), Path("."), only=STAGES + ("closure",))
    cl = con.execute("select * from closure order by recording_id").fetchdf().set_index("recording_id")
    assert cl.loc["hole", ["closure_m", "closure_rel", "turn_deg"]].isna().all()
    assert cl.loc["hole", "reason"].startswith("the heading is unknown for 5.01 s before the step at t = 12.56 s")
    assert cl.loc["edge", "turn_deg"] == pytest.approx(180.0) and pd.isna(cl.loc["edge", "reason"])


def test_every_sql_stage_runs_on_empty_tables():
    con = duckdb.connect()
    for t in schema.TABLES:
        con.execute(schema.empty_table_sql(t.name))
    done = run_stages(con, load_config(), Path("."), only=STAGES + ("motion_intervals", "confusion", "closure"))
    assert {name for name, _ in done} == set(STAGES) | {"motion_intervals", "confusion", "closure"}
    assert all(rows == 0 for _, rows in done)


def test_segment_quality_counts_the_missing_samples():
    from pipeline.manifest import RecordingSpec, Segment
    from pipeline.recording import segment_quality

    t = np.arange(0, 20, 0.01)                        # 100 Hz, 20 s
    t = t[(t < 12.0) | (t >= 13.0)]                    # 1 s of dropped packets
    segs = (Segment("stand", 0.0, 5.0, "stationary", None, None), Segment("walk", 5.0, 15.0, "walking", 20.0, None))
    q = segment_quality(t, 100.0, RecordingSpec(recording_id="r", path="x", row=2, segments=segs))
    got = dict(zip(q["segment_id"], q["missing_fraction"], strict=True))
    assert got["stand"] == 0.0 and got["walk"] == pytest.approx(0.1, abs=1e-3)  # exactly 0 (newuser6 M15)
    odd = segment_quality(np.arange(1234, 4234) / 100.0, 100.0, RecordingSpec(  # 2.2e-16 before: rounding of the span
        recording_id="r", path="x", row=2, segments=(Segment("s", 12.84, 32.84, "walking", 20.0, None),)))
    assert odd["missing_fraction"].iloc[0] == 0.0
    whole = segment_quality(t, 100.0, RecordingSpec(recording_id="r", path="x", row=2))
    assert whole["segment_id"].tolist() == ["all"] and whole["missing_fraction"].iloc[0] == pytest.approx(0.05, abs=1e-3)


def _three_groups(rng):
    """Groups A (5 walks), B (4 walks), C (2 walks: below min_group_walks, pooled)."""
    sizes = {"A": [(30, 20.0), (36, 25.0), (28, 19.0), (40, 27.5), (33, 23.0)],
             "B": [(31, 20.0), (35, 21.5), (29, 18.0), (38, 24.0)], "C": [(30, 22.0), (34, 24.5)]}
    walks, groups = {}, {}
    for g, rows in sizes.items():
        for i, (n, d) in enumerate(rows):
            walks[f"{g}{i}"] = (_walk_steps(rng, n), d)
            groups[f"{g}{i}"] = g
    return walks, groups


@pytest.mark.parametrize("model_average,model_scope", [(1, "group"), (3, "group"), (1, "shared"), (8, "shared")])
def test_selection_honest_matches_the_nested_oracle(rng, model_average, model_scope):
    walks, groups = _three_groups(rng)
    con = _db(walks, groups=groups)
    cfg = load_config(overrides={"step_length": {"model_average": model_average, "model_scope": model_scope}})
    run_stages(con, cfg, Path("."), only=STAGES)
    got = {r: (g, e) for r, g, e in con.execute(
        "select recording_id, model_group, estimated_m_selection_honest from step_length_honest").fetchall()}
    oracle = selection_honest({w: s for w, (s, _) in walks.items()}, {w: d for w, (_, d) in walks.items()}, groups,
                              model_average=model_average, model_scope=model_scope)
    assert set(got) == set(oracle)
    for w, (g, e) in oracle.items():
        assert got[w][0] == g
        assert got[w][1] == pytest.approx(e, rel=1e-10)
    # the group summary: Σ|ŝ − s| / Σ s of the nested estimates (eq. 16)
    honest = dict(con.execute("select calibration_group, rel_error_selection_honest from step_length_groups").fetchall())
    for g in ("A", "B", "C"):
        ws = [w for w in walks if groups[w] == g]
        want = sum(abs(oracle[w][1] - walks[w][1]) for w in ws) / sum(walks[w][1] for w in ws)
        assert honest[g] == pytest.approx(want, rel=1e-10)


def test_small_group_borrows_the_model_choice_not_k_and_is_flagged(rng):
    walks, groups = _three_groups(rng)
    con = _db(walks, groups=groups)
    run_stages(con, load_config(), Path("."), only=STAGES)
    rows = {g: (mg, few, warn) for g, mg, few, warn in con.execute(
        "select calibration_group, model_group, few_walks, warning from step_length_groups").fetchall()}
    assert rows["C"][:2] == ("(pooled)", True) and "only 2 calibration walks in group" in rows["C"][2]
    assert rows["A"] == ("A", False, None) and rows["B"] == ("B", False, None)
    # C's track uses the forms that the pooled model selects, with C's own K (eq. 14 on C's walks)
    sel = con.execute("select pattern, q from step_length_models where calibration_group = '(pooled)' "
                      "and selected order by pattern, q").fetchall()
    assert len(sel) == load_config().step_length.model_average
    own = con.execute("select pattern, q, K from step_length_models where calibration_group = 'C' "
                      "and selected order by pattern, q").fetchall()
    assert [(p, q) for p, q, _ in own] == sel
    st_c = [walks[w][0] for w in ("C0", "C1")]
    for p, q, K in own:
        assert K == pytest.approx((22.0 + 24.5) / sum((s_[p].to_numpy() ** q).sum() for s_ in st_c), rel=1e-12)
    st = walks["C0"][0]
    want = np.mean([K * st[p].to_numpy() ** q for p, q, K in own], axis=0)
    got = con.execute("select step_length_m from trajectory where recording_id = 'C0' order by step_index").fetchdf()
    np.testing.assert_allclose(got["step_length_m"], want, rtol=1e-12)
    # a larger minimum pools B as well
    run_stages(con, load_config(overrides={"step_length": {"min_group_walks": 5}}), Path("."), only=STAGES)
    mg = dict(con.execute("select calibration_group, model_group from step_length_groups").fetchall())
    assert mg == {"A": "A", "B": "(pooled)", "C": "(pooled)"}


def test_selection_honest_is_zero_for_an_exact_model_and_the_loo_flatters_noise(rng):
    # every walk's distance is exactly 0.45·Σ p5^0.25: the nested estimate recovers it
    walks = {}
    for i in range(5):
        st = _walk_steps(rng, 30 + i)
        walks[f"w{i}"] = (st, float(np.sum(0.45 * st["p5"].to_numpy() ** 0.25)))
    con = _db(walks)
    run_stages(con, load_config(overrides={"step_length": {"model_average": 1}}), Path("."), only=STAGES)
    err = con.execute("select max(abs(rel_error_selection_honest)) from step_length_honest").fetchall()[0][0]
    assert err == pytest.approx(0.0, abs=1e-12)
    # distances unrelated to the patterns: choosing the best of 24 on the same walks reads lower
    # than the honest error
    for i, (st, _) in list(walks.items()):
        walks[i] = (st, float(rng.uniform(15, 30)))
    con = _db(walks)
    run_stages(con, load_config(overrides={"step_length": {"model_average": 1}}), Path("."), only=STAGES)
    honest, best = con.execute("select rel_error_selection_honest, rel_error_loo_best from step_length_groups").fetchall()[0]
    assert honest > best


def test_a_walk_with_no_detected_step_stays_with_a_reason_and_no_estimate():
    # walks a, b, c calibrate; d is a walk of known length in which the detector found no step
    walks = {}
    for rid, (n, dist) in {"a": (10, 10.0), "b": (20, 22.0), "c": (30, 27.0), "d": (5, 12.0)}.items():
        st = _walk_steps(np.random.default_rng(0), n)
        st["p1"] = 1.0
        walks[rid] = (st, dist)
    con = _db(walks)
    con.execute("update segments set start_s = 100.0, end_s = 110.0 where recording_id = 'd'")  # no step in it
    run_stages(con, load_config(), Path("."), only=STAGES)
    det, rel, reason = con.execute("select detected_steps, rel_error, reason from step_count_errors "
                                   "where recording_id = 'd'").fetchone()
    assert (det, rel) == (0, -1.0) and reason == "no step detected in the segment"
    rows = con.execute("select sum_pq, n_steps, calibration, reason from step_length_walks where recording_id = 'd'").fetchall()
    assert len(rows) == 24 and all(r == (None, 0, False, "no step detected in the walk") for r in rows)
    # K, ranks and errors as without d; d counts as excluded
    K, n, n_x = con.execute("select K, n_walks, n_walks_excluded from step_length_models "
                            "where calibration_group = 'all' and pattern = 'p1' and q = 1").fetchone()
    assert (K, n, n_x) == (pytest.approx(59 / 60), 3, 1)
    est = con.execute("select estimated_m, estimated_m_loo, reason from distance_estimates "
                      "where recording_id = 'd'").fetchall()
    assert len(est) == 24 and all(r == (None, None, "no step detected in the walk") for r in est)
    h = con.execute("select estimated_m_selection_honest, note from step_length_honest where recording_id = 'd'").fetchone()
    assert h == (None, "no step detected in the walk")
    g = con.execute("select n_walks, n_walks_excluded, rel_error_selection_honest from step_length_groups "
                    "where calibration_group = 'all'").fetchone()
    assert g[:2] == (3, 1) and g[2] is not None
    # the row rules of the contract hold with the NULL rows
    for t in ("step_count_errors", "step_length_walks", "step_length_models", "step_length_honest",
              "step_length_groups", "distance_estimates"):
        for name, sql in schema.row_checks(schema.table(t)):
            assert con.execute(f"select count(*) from ({sql})").fetchone()[0] == 0, name
