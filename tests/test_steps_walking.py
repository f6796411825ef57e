"""The detector on the walking people actually do (synthetic walks with known step starts)."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.signal.preprocess import preprocess
from pipeline.signal.steps import (
    StepParams,
    bout_links,
    cadence_fill,
    detect_step_starts,
    detect_steps,
    interval_period,
    local_step_period,
    lost_steps,
    match_events,
    turn_steps,
)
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


def test_turn_steps_and_their_links_hand_worked():
    # starts 0…5; 2…5 in a turn; heading 0, 0, 10°, 30°, 100°, 110°
    turning = np.array([False, False, True, True, True, True])
    psi = np.deg2rad([0.0, 0.0, 10.0, 30.0, 100.0, 110.0])
    step = turn_steps(turning, psi, np.deg2rad(45.0))
    assert step.tolist() == [False, False, True, False, True]  # 30° → 100° turns 70°: not one step
    t = np.array([0.0, 0.5, 1.0, 3.2, 5.0, 7.4])
    assert bout_links(t, 1.0).tolist() == [True, True, False, False, False]
    # one step of a turn links up to turn_gap_s without the rhythm rule: 1.0 → 3.2 (2.2 s); 5.0 → 7.4 (2.4 s)
    assert bout_links(t, 1.0, turn_step=step, turn_gap_s=2.5).tolist() == [True, True, True, False, True]
    assert bout_links(t, 1.0, turn_step=step, turn_gap_s=2.3).tolist() == [True, True, True, False, False]


def test_lost_steps_in_and_around_a_turn_hand_worked():
    # straight walking at T = 0.5 s, then a slow turn: steps 1.5–2 s apart, each one seen
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 4.0, 6.0, 7.5, 8.0, 8.5, 9.0, 9.5])
    iv = np.diff(t)
    zero = np.zeros(iv.size)
    kw = dict(max_step_s=1.0, ratio=1.5, min_gap_fraction=0.25, min_turn_rad=np.pi / 4, max_bridge_s=4.0,
              window_s=10.0, activity=np.ones(iv.size), min_activity_rel=0.5)
    # the turn moves the norm as much as walking: read as hidden steps, 2 + 3 + 2
    assert lost_steps(t, zero, zero, **kw).size == 7
    # the slow steps of the turn (each interval turns < 45°) are seen: nothing hidden
    seen = iv > 1.0
    assert lost_steps(t, zero, zero, **kw, seen=seen).size == 0
    # a U-turn inside one interval still hides steps; T is the straight walking's, not the turn's
    # walking at 0.6 s, a shuffle of 0.4 s steps into the turn, then a 1.8 s interval turning 180°
    sh = np.array([0.0, 0.6, 1.2, 1.8, 2.2, 2.6, 3.0, 3.4, 3.8, 4.2, 6.0, 6.6, 7.2])
    ivs = np.diff(sh)
    turn = np.where(ivs > 1.0, np.pi, 0.0)
    in_turn = (sh[:-1] >= 1.8) & (sh[:-1] <= 4.2)
    kw2 = {**kw, "activity": None, "min_activity_rel": 0.0}
    assert np.allclose(lost_steps(sh, np.zeros(ivs.size), turn, **kw2), [4.65, 5.1, 5.55])  # T = 0.4 s
    assert np.allclose(lost_steps(sh, np.zeros(ivs.size), turn, **kw2, in_turn=in_turn), [4.8, 5.4])  # T = 0.6 s


def test_lost_steps_of_a_turn_beside_a_gap_take_the_norms_cadence():
    # walking at 0.5 s into a turn that shuffles on (every interval has a start in the turn), and a
    # 1.5 s interval with 0.8 s of dropped packets in it: with the turn's intervals left out, fewer
    # than 3 straight ones remain to give T, so the two steps the gap hid were not inferred
    # (ipol_7-3 with turn_gap_s); the norm's autocorrelation cadence (0.5 s) gives T instead
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.5, 4.0, 4.5, 5.0])
    iv = np.diff(t)
    missing = np.where(iv > 1.0, 0.8, 0.0)
    in_turn = np.array([False, False, True, True, True, True, True, True])
    kw = dict(max_step_s=1.0, ratio=1.5, min_gap_fraction=0.25, min_turn_rad=np.pi / 4, max_bridge_s=4.0,
              window_s=10.0, in_turn=in_turn)
    assert lost_steps(t, missing, np.zeros(iv.size), **kw).size == 0
    period = np.full(iv.size, 0.5)
    assert np.allclose(lost_steps(t, missing, np.zeros(iv.size), **kw, cadence_period_s=period), [2.5, 3.0])
    # where the norm is not periodic either, nothing is guessed
    none = np.full(iv.size, np.nan)
    assert lost_steps(t, missing, np.zeros(iv.size), **kw, cadence_period_s=none).size == 0
    # an active 1.5 s interval in the turn (no gap, no turn inside it) holds hidden steps too: A is
    # then the activity of the nearby step-long intervals, turn or not
    act = np.ones(iv.size)
    kw_act = {**kw, "activity": act, "min_activity_rel": 0.5}
    assert lost_steps(t, np.zeros(iv.size), np.zeros(iv.size), **kw_act).size == 0
    assert np.allclose(lost_steps(t, np.zeros(iv.size), np.zeros(iv.size), **kw_act, cadence_period_s=period), [2.5, 3.0])
    quiet = np.where(iv > 1.0, 0.2, 1.0)  # a pause: far below the walking's activity
    assert lost_steps(t, np.zeros(iv.size), np.zeros(iv.size), **{**kw_act, "activity": quiet},
                      cadence_period_s=period).size == 0
    # with 3 straight intervals nearby, T is theirs (0.5 s), not the cadence's (here 0.7 s)
    kw_straight = {**kw, "in_turn": np.zeros(iv.size, bool)}
    assert np.allclose(lost_steps(t, missing, np.zeros(iv.size), **kw_straight, cadence_period_s=np.full(iv.size, 0.7)),
                       [2.5, 3.0])


def test_interval_period_reads_the_norms_step_period():
    fs = 100.0
    t = np.arange(0, 20, 1 / fs)
    acc = np.zeros((t.size, 3))
    acc[:, 2] = 9.81 + 2.0 * np.sin(2 * np.pi * 1.8 * t)  # 1.8 steps/s
    still = t >= 12.0
    acc[still, 2] = 9.81
    pre = preprocess(t, acc, None)
    T = interval_period(pre, np.array([4.0, 6.0, 8.0, 14.0, 18.0]), 4.0, 2.2)
    assert np.allclose(T[:2], 1 / 1.8, rtol=0.03)
    assert np.isnan(T[-1])  # standing: not periodic, no period


def test_slow_steps_round_a_turn_keep_their_bout():
    """Pivoting round slowly: a step every 1.1–2.3 s, irregular, each turning the body 20°."""
    fs = 50.0
    rng = np.random.default_rng(3)
    iv = rng.uniform(1.1, 2.3, 10)
    starts = 3 + np.concatenate([[0], np.cumsum(iv)[:-1]])
    t = np.arange(0, starts[-1] + 4, 1 / fs)
    x = np.full(t.size, 9.81)
    psi = np.zeros(t.size)
    for s in starts:
        m = (t >= s) & (t < s + 0.6)
        ph = (t[m] - s) / 0.6
        x[m] += 1.2 * np.sin(2 * np.pi * ph) * np.exp(-2 * ph)  # one impact, then still until the next step
        psi += np.deg2rad(20.0) * np.clip((t - s) / 0.6, 0, 1)
    turning = np.ones(t.size, bool)  # the gyro sees the turn all through
    # (the stride fill off: two near-equal slow intervals read as strides, a placement that shows
    # the stride looks just like this, test_a_placement_that_shows_the_stride)
    p = StepParams(stride_fill_max_sps=0.0, turn_gap_s=2.5)
    plain = detect_step_starts(x, fs, p, turning)["t_offset_s"]
    with_turn = detect_step_starts(x, fs, p, turning, psi)["t_offset_s"]
    assert plain.size <= 3  # intervals above max_step_duration_s with no rhythm: the bout breaks
    assert with_turn.size == 10
    assert match_events(with_turn, starts, 0.25)["recall"] == 1.0
    off = StepParams(stride_fill_max_sps=0.0, turn_gap_s=0.0)
    assert detect_step_starts(x, fs, off, turning, psi)["t_offset_s"].size == plain.size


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
    assert w["step_amplitudes_ms2"][20] < 0.11 * w["step_amplitudes_ms2"][0]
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


def test_a_placement_that_shows_the_stride():
    # every other step has a tenth of the amplitude: one crossing per stride (a phone in the pocket
    # of the strong leg, or a hand pushing a wheel); the local cadence reads the stride as two steps
    lengths = np.tile([0.8, 0.3], 20)
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, step_lengths_m=lengths, fs_hz=100.0)
    pre = preprocess(w["t_s"], w["acc"], w["gyro"])
    plain = detect_steps(pre, StepParams(stride_fill_max_sps=0.0))
    st = detect_steps(pre)
    assert len(plain) < 25 and abs(len(st) - 40) <= 1
    assert match_events(st["t_start_s"], w["step_starts_s"], 0.25)["recall"] >= 0.95
    assert st["inferred"].sum() >= 15


def test_local_step_period_reads_stride_and_step():
    fs = 25.0
    t = np.arange(0, 30, 1 / fs)
    # a step every 0.55 s (1.8 steps/s): big-small alternation over a 1.1 s stride, and every step equal
    stride = 9.81 + 1.0 * np.sin(2 * np.pi * t / 1.1) + 2.0 * np.sin(2 * np.pi * t / 0.55)
    steps = 9.81 + 2.0 * np.sin(2 * np.pi * t / 0.55)
    for x in (stride, steps):
        T = local_step_period(x, fs, 2.2)
        assert np.nanmedian(T) == pytest.approx(0.55, abs=0.04)
    # a 0.75 s period with a second hump (a phone in the hand at 1.33 steps/s; r(L/2) = −0.28) is a step:
    # as a stride it would be 2.7 steps/s, faster than walking
    hand = 9.81 + 2.0 * np.sin(2 * np.pi * t / 0.75) + 1.5 * np.sin(2 * np.pi * t / 0.375)
    assert np.nanmedian(local_step_period(hand, fs, 2.2)) == pytest.approx(0.75, abs=0.04)
    assert np.nanmedian(local_step_period(hand, fs, 3.5)) == pytest.approx(0.375, abs=0.04)  # no limit


def test_cadence_fill_hand_worked():
    T = np.full(1000, 0.5)  # 0.5 s steps everywhere (fs 100 Hz, 10 s)
    starts = np.array([1.0, 1.5, 2.5, 3.0, 4.6, 5.1])  # holes of 1.0 s (2 T) and 1.6 s (3.2 T)
    assert cadence_fill(starts, T, 100.0, 4.0).tolist() == pytest.approx([2.0, 3.533333, 4.066667], abs=1e-5)
    T[300:350] = np.nan  # not periodic inside the second hole: left alone
    assert cadence_fill(starts, T, 100.0, 4.0).tolist() == pytest.approx([2.0])
    assert cadence_fill(starts, T, 100.0, 0.9).size == 0  # holes longer than max_bridge_s


def test_steps_in_a_turn_need_not_be_periodic():
    """Shuffling round on the spot: irregular intervals and step shapes fail the periodicity rule."""
    fs = 25.0
    err_plain = err_turn = 0
    for seed in range(8):
        rng = np.random.default_rng(seed)
        iv = rng.uniform(0.55, 1.0, 24)
        starts = 3 + np.concatenate([[0], np.cumsum(iv)[:-1]])
        t = np.arange(0, starts[-1] + 4, 1 / fs)
        x = np.full(t.size, 9.81)
        for s, d in zip(starts, iv, strict=True):
            m = (t >= s) & (t < s + d)
            ph = (t[m] - s) / d
            x[m] += (rng.uniform(0.6, 1.5) * np.sin(2 * np.pi * ph) * np.exp(-rng.uniform(0, 3) * ph)
                     + rng.normal(0, 0.15) * np.sin(6 * np.pi * ph))
        err_plain += abs(len(detect_step_starts(x, fs)["t_offset_s"]) - 24)
        err_turn += abs(len(detect_step_starts(x, fs, turning=np.ones(x.size, bool))["t_offset_s"]) - 24)
    # measured: 32 steps wrong over the 8 shuffles without the exemption, 10 with it (of 192)
    assert err_turn <= 12 and err_plain >= 24


# ----------------------------------------------------------------- real data (skipped when absent)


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
    # after about 450 m the phone shows the stride: one crossing per stride, filled from the cadence
    assert len(detect_steps(pre, StepParams(stride_fill_max_sps=0.0))) < 0.7 * pedometer
    n = len(detect_steps(pre))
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
        pre = preprocess(d["t_s"].to_numpy(float), d[["acc_x_g", "acc_y_g", "acc_z_g"]].to_numpy(float) * 9.80665,
                         np.deg2rad(d[["gyr_x_dps", "gyr_y_dps", "gyr_z_dps"]].to_numpy(float)))
        track = cadence_track(pre.t_s, pre.norm, pre.fs_hz, pre.piece)
        st = detect_steps(pre)
        mid = ((st["t_start_s"] + st["t_end_s"]) / 2).to_numpy()
        for s in segs[segs.recording_id == rid].itertuples():
            n = int(np.sum((mid >= s.start_s) & (mid < s.end_s)))
            errs.append(abs(n - s.true_steps) / s.true_steps)
            assert n > 0 or s.true_steps < 5, (rid, s.segment_id)  # no walked bout at 0
            # the cadence check cannot resolve a step or two at the ends of a bout
            # (step_cadence.count_resolution_steps): a 7-step bout one step off is not flagged
            if errs[-1] > 0.10 and abs(n - s.true_steps) > 2:
                chk = check_counts(track, st["t_start_s"].to_numpy(), [("segment", s.segment_id, s.start_s, s.end_s, n)])
                if not chk.flagged.iloc[0]:
                    flags_missing.append((rid, s.segment_id))
    # bench/eval_generalise.py, defaults (in sample): 7.8 %; without a gyro the turn exemption is off
    assert np.mean(errs) < 0.10, errs
    assert not flags_missing  # every bout the default detector gets wrong by > 10 % and > 2 steps is flagged


def test_a_file_cut_from_a_walk_counts_the_steps_at_its_edges():
    """newuser4 N15: a file cut out of a continuous walk starts inside one step's rise and ends
    after another step's peak, before the norm falls back: both heel strikes are in the file. The
    first step's crossing came before the file's first sample and the last one's norm never returned
    below the level, so both were dropped (10 s pieces of Oxford walks: −3.4 % in all);
    ``edge_steps`` counts them."""
    w = synthetic_walk(n_steps=30, step_freq_hz=1.8, step_lengths_m=0.7, fs_hz=100.0, standing_s=3.0)
    s = w["step_starts_s"]
    T = 1 / 1.8
    edges = StepParams(edge_steps=True)

    def count(a, b, p=edges):
        m = (w["t_s"] >= a) & (w["t_s"] < b)
        return len(detect_steps(preprocess(w["t_s"][m], w["acc"][m], None), p))

    assert count(s[5] - 0.2 * T, s[25] - 0.2 * T) == 20  # cut between steps: steps 5…24
    assert count(s[5] + 0.05 * T, s[25] + 0.45 * T) == 21  # inside step 5's rise, after step 25's peak
    assert count(s[5] + 0.05 * T, s[25] + 0.1 * T) == 20  # step 25 still rising when the file ends: not counted
    assert count(s[5] + 0.05 * T, s[25] + 0.45 * T, StepParams()) == 19  # the default (off): both edge steps lost
