"""bench/eval_distance.py's decomposition of the distance error (synthetic walks with known truth)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import eval_distance as ed  # noqa: E402


def _ref(n: int = 12, dt: float = 0.5, uturn=(2.5, 3.5)) -> dict:
    ts = np.arange(n) * dt
    return {"t_start_s": ts, "t_end_s": ts + dt, "uturn_s": np.array(uturn), "duration_s": n * dt}


def test_regions_of_reference_steps():
    r = _ref()
    reg = ed.step_regions(r["t_start_s"], r["t_end_s"], r)
    # mids 0.25 … 5.75: the first two and last two steps are start / end, mids 2.75 and 3.25 the U-turn
    assert reg.tolist() == ["start"] * 2 + ["straight"] * 3 + ["turn"] * 2 + ["straight"] * 3 + ["end"] * 2


def test_count_by_region_finds_a_missed_first_step_and_an_extra_turn_step_behind_a_lag():
    r = _ref()
    lag = 0.08  # the detector's steps end 80 ms after the heel strikes
    ts, te = list(r["t_start_s"][1:] + lag), list(r["t_end_s"][1:] + lag)  # the first step is missed
    ts.insert(5, 3.0 + lag)  # the turn's step at 2.5–3.5 s counted as two
    te.insert(5, 3.25 + lag)
    te[4] = 3.0 + lag
    steps = pd.DataFrame({"recording_id": "w", "t_start_s": ts, "t_end_s": te}).sort_values("t_start_s")
    assert ed.step_offset(steps["t_end_s"].to_numpy(), r["t_end_s"]) == pytest.approx(lag)
    cb = ed.count_by_region(steps, {"w": r}).loc["w"]
    assert (cb["d_start"], cb["d_turn"], cb["d_straight"], cb["d_end"]) == (-1, 1, 0, 0)
    assert cb["count_error"] == 0 and cb["n_true"] == 12


def test_fixed_form_loo_by_hand():
    # one subject, three 20 m walks with Σ p^q 10, 10, 12: walk 3 by K = 40 / 20 = 2 → 24 m (+20 %),
    # walk 1 by K = 40 / 22 → 18.18 m (−9.09 %)
    w = pd.DataFrame({"recording_id": ["a", "b", "c"], "subject": "S", "pattern": "p4", "q": 1 / 3,
                      "walked_distance_m": 20.0, "sum_pq": [10.0, 10.0, 12.0]})
    e = ed.fixed_form_loo(w)["p4^0.33"]
    assert e["c"] == pytest.approx(0.2)
    assert e["a"] == pytest.approx(40 / 22 * 10 / 20 - 1)
    assert ed.per_subject(e, w.set_index("recording_id")["subject"]) == pytest.approx(np.mean(np.abs(e)))


def test_speed_fit_loo_is_exact_when_step_length_follows_speed():
    rng = np.random.default_rng(0)
    rows = []
    for s, a in (("S1", 0.1), ("S2", -0.2), ("S3", 0.0)):
        for i in range(4):
            lv = rng.normal(0, 0.1)
            rows.append({"recording_id": f"{s}-{i}", "subject": s, "log_v": lv, "log_l": a + 0.6 * lv})
    walk = pd.DataFrame(rows).set_index("recording_id")
    assert np.abs(ed.speed_fit_loo(walk)).max() < 1e-12
    walk.loc["S1-0", "log_l"] += np.log(1.05)  # one walk 5 % longer steps than its speed says
    assert ed.speed_fit_loo(walk)["S1-0"] == pytest.approx(1 / 1.05 - 1, abs=0.02)


def test_region_variance_puts_a_varying_walk_back_where_it_varies():
    r = _ref()
    steps, walks = [], []
    back = {"a": 1.0, "b": 1.3, "c": 0.8, "d": 1.1}  # only the steps of the walk back differ between walks
    for rid, x in back.items():
        p = np.ones(12)
        p[7:10] = x
        steps.append(pd.DataFrame({"recording_id": rid, "t_start_s": r["t_start_s"], "t_end_s": r["t_end_s"], "p6": p}))
        walks.append({"recording_id": rid, "subject": "S", "pattern": "p6", "q": 1.0, "walked_distance_m": 12.0})
    rv = ed.region_variance(pd.concat(steps), pd.DataFrame(walks), dict.fromkeys(back, r), "p6", 1.0)
    assert list(rv.index) == ["start", "out", "turn", "back", "end"]
    assert rv["variance_share"].sum() == pytest.approx(1.0)
    assert rv["variance_share"].idxmax() == "back"
    assert rv.loc["start", "metres"] == pytest.approx(rv.loc["end", "metres"])
