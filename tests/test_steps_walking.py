"""The detector on the walking people actually do (synthetic walks with known step starts)."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.signal.preprocess import preprocess
from pipeline.signal.steps import StepParams, bout_links, detect_steps, match_events
from pipeline.synthetic import synthetic_walk

#: the slow-walking rules switched on: slow bouts link by rhythm, a slow step may stay above the
#: level for most of its interval, 3-step bouts count
SLOW = StepParams(bout_gap_s=3.0, above_rel=0.6, min_bout_steps=3)


def _score(w, params=None):
    st = detect_steps(preprocess(w["t_s"], w["acc"], w["gyro"]), params)
    return len(st), match_events(st["t_start_s"], w["step_starts_s"], 0.25)


def test_bout_links_hand_worked():
    # fast steps, a stop with two slowing intervals, a slow walk of 4 intervals at ~1.6 s
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.7, 4.1, 9.0, 10.6, 12.1, 13.8, 15.4])
    iv_links = bout_links(t, 1.0, 3.0, 2.5)
    assert iv_links.tolist() == [True, True, True, False, False, False, True, True, True, True]
    assert bout_links(t, 1.0).tolist() == (np.diff(t) <= 1.0).tolist()  # the rule off


@pytest.mark.parametrize("cadence", [0.4, 0.5, 0.7])
def test_slow_cadence(cadence):
    w = synthetic_walk(n_steps=12, step_freq_hz=cadence, step_lengths_m=0.5, fs_hz=100.0)
    n, m = _score(w, SLOW)
    assert n == 12 and m["recall"] >= 11 / 12


def test_three_step_bouts():
    w = synthetic_walk(n_steps=3, step_freq_hz=1.5, step_lengths_m=0.6, fs_hz=100.0)
    n, m = _score(w, SLOW)
    assert n == 3 and m["recall"] == 1.0


def test_quiet_stretch_inside_a_loud_walk():
    # the middle 15 steps have a tenth of the amplitude of the others: thresholds follow the local amplitude
    lengths = np.r_[np.full(15, 0.8), np.full(15, 0.45), np.full(15, 0.8)]
    w = synthetic_walk(n_steps=45, step_freq_hz=1.8, step_lengths_m=lengths, fs_hz=100.0)
    assert w["step_amplitudes_mps2"][20] < 0.11 * w["step_amplitudes_mps2"][0]
    n, m = _score(w)
    assert n == 45 and m["recall"] == 1.0


def test_a_200_degree_turn_inside_a_bout():
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, step_lengths_m=0.7, fs_hz=100.0, turn_deg=200.0,
                       turn_duration_s=3.0, tilt_rad=(0.2, -0.1))
    n, m = _score(w)
    assert n == 40 and m["recall"] == 1.0


@pytest.mark.parametrize("fs", [10.0, 400.0])
def test_input_rates_from_10_to_400_hz(fs):
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, step_lengths_m=0.7, fs_hz=fs)
    n, m = _score(w)
    assert n == 40 and m["recall"] == 1.0


def test_fast_cadence():
    w = synthetic_walk(n_steps=40, step_freq_hz=3.5, step_lengths_m=0.7, fs_hz=100.0)
    n, m = _score(w)
    assert n == 40 and m["recall"] == 1.0


# ----------------------------------------------------------------- real data (skipped when absent)

#: the slow-walking and stride rules with a median crossing level (bench/eval_generalise.py scores
#: every such choice out of sample)
WALKING = StepParams(bout_gap_s=2.5, level_mode="running_median", peak_height_rel=0.1)


def _trundle():
    import pandas as pd
    from conftest import shared_set

    d = pd.read_csv(shared_set("trundlewheel") / "fast_speed_2_conditioned_2.csv", sep=";")
    t = d["time"].to_numpy(float) * 1e-3
    keep = np.concatenate([[True], np.diff(t) > 0])
    acc = d[["m_accG_x", "m_accG_y", "m_accG_z"]].to_numpy(float)[keep]
    return preprocess(t[keep], acc), float(d["steps"].iloc[-1] - d["steps"].iloc[0])


@pytest.mark.realdata
def test_trundlewheel_against_the_phone_pedometer():
    from pipeline.signal.cadence import cadence_track, expected_steps

    pre, pedometer = _trundle()  # 1068 steps by the phone's own pedometer (not ground truth)
    n = len(detect_steps(pre, WALKING))
    assert abs(n - pedometer) / pedometer < 0.05, (n, pedometer)
    # the independent cadence estimate agrees with the pedometer too
    implied, _, cad = expected_steps(cadence_track(pre.t_s, pre.norm, pre.fs_hz, pre.piece), pre.t_s[0], pre.t_s[-1])
    assert abs(implied - pedometer) / pedometer < 0.05 and 1.7 < cad < 2.0


@pytest.mark.realdata
def test_mobgap_lab_daily_life_bouts():
    import pandas as pd
    from conftest import shared_set

    from pipeline.signal.cadence import cadence_track, check_counts

    root = shared_set("mobgap-lab")
    segs = pd.read_csv(root / "segments.csv")
    errs, flags_missing = [], []
    for rid in ("HA001_Test11_Trial1", "HA002_Test11_Trial1"):
        d = pd.read_csv(root / "raw" / f"{rid}.csv")
        pre = preprocess(d["t_s"].to_numpy(float), d[["acc_x_g", "acc_y_g", "acc_z_g"]].to_numpy(float) * 9.80665)
        track = cadence_track(pre.t_s, pre.norm, pre.fs_hz, pre.piece)
        for params in (WALKING, StepParams()):
            st = detect_steps(pre, params)
            mid = ((st["t_start_s"] + st["t_end_s"]) / 2).to_numpy()
            for s in segs[segs.recording_id == rid].itertuples():
                n = int(np.sum((mid >= s.start_s) & (mid < s.end_s)))
                if params is WALKING:
                    errs.append(abs(n - s.true_steps) / s.true_steps)
                    assert n > 0 or s.true_steps < 5, (rid, s.segment_id)  # no walked bout at 0
                elif abs(n - s.true_steps) / s.true_steps > 0.10:
                    chk = check_counts(track, st["t_start_s"].to_numpy(), [("segment", s.segment_id, s.start_s,
                                                                           s.end_s, n)])
                    if not chk.flagged.iloc[0]:
                        flags_missing.append((rid, s.segment_id))
    assert np.mean(errs) < 0.15, errs  # bench/eval_generalise.py, these parameters with a gyro: 12.2 %; defaults 16.4 %
    assert not flags_missing  # every bout the default detector gets wrong by > 10 % is flagged
