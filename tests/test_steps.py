"""Tests of pipeline.signal.steps: patterns (eq. 7-12), detection (3.1), scoring, eq. 14-16."""
from __future__ import annotations

import glob
import json
import os

import numpy as np
import pandas as pd
import pytest
from conftest import shared_set

from pipeline.db import create_from_frame
from pipeline.signal.preprocess import preprocess
from pipeline.signal.steps import (
    StepParams,
    bout_mask,
    detect_steps,
    estimate_offset,
    gap_overlap,
    lost_steps,
    match_events,
    periodicity,
    step_patterns,
)
from pipeline.synthetic import synthetic_walk

# ----------------------------------------------------------------- patterns, worked by hand


def test_patterns_hand_worked():
    norm = np.array([10.0, 12.0, 9.0, 11.0])  # m/s², 4 samples at 4 Hz
    vert = np.array([9.0, 9.0, 8.0, 12.0])
    p = step_patterns(norm, vert, fs_hz=4.0, i0=0, i1=4, t_start_s=0.0, t_end_s=0.8, g_ms2=10.0)
    p1, p2, p3, p4, p5, p6 = p
    assert p1 == pytest.approx(1 / 0.8)  # eq. 7
    assert p2 == pytest.approx(1.25)  # eq. 8: mean 10.5, (0.25+2.25+2.25+0.25)/4
    assert p3 == pytest.approx(2.25)  # eq. 9: mean 9.5, (0.25+0.25+2.25+6.25)/4
    assert p4 == pytest.approx(1.0)  # eq. 10: (0+2+1+1) × 0.25 s
    assert p5 == pytest.approx(3.0)  # eq. 11: 12 − 9
    assert p6 == pytest.approx(4.0)  # eq. 12: 12 − 8


# ----------------------------------------------------------------- scoring


def test_match_events_counts_and_offset():
    ref = np.arange(10) * 0.5
    det = np.concatenate([ref[:8] + 0.1, [10.0]])  # 8 hits lagging 0.1 s, 1 false, 2 missed
    m = match_events(det, ref, tolerance_s=0.2)
    assert m["n_matched"] == 8
    assert m["precision"] == pytest.approx(8 / 9)
    assert m["recall"] == pytest.approx(8 / 10)
    assert m["mean_abs_timing_error_s"] == pytest.approx(0.1)
    m2 = match_events(det, ref, tolerance_s=0.2, offset_s=0.1)
    assert m2["mean_abs_timing_error_s"] == pytest.approx(0.0, abs=1e-12)
    assert m2["median_offset_s"] == pytest.approx(0.1)
    assert estimate_offset(det, ref) == pytest.approx(0.1)
    # one detection cannot match two references
    assert match_events([1.0], [0.95, 1.05], 0.1)["n_matched"] == 1
    with pytest.raises(ValueError):
        match_events(det, ref, 0.0)


def test_bout_mask_drops_isolated_crossings():
    t = np.array([0.0, 3.0, 3.5, 4.0, 4.5, 5.0, 9.0, 9.5])
    assert bout_mask(t, 1.0, 4).tolist() == [False, True, True, True, True, True, False, False]
    assert bout_mask(t, 1.0, 1).all()


# ----------------------------------------------------------------- detection on synthetic walks


@pytest.mark.parametrize("freq,length", [(1.3, 0.55), (1.8, 0.7), (2.3, 0.85)])
def test_detects_every_synthetic_step_exactly(freq, length):
    w = synthetic_walk(n_steps=40, step_freq_hz=freq, step_lengths_m=length, fs_hz=100.0,
                       tilt_rad=(0.2, -0.1), turn_deg=180.0, forward_ratio=0.25)
    st = detect_steps(preprocess(w["t_s"], w["acc"], w["gyro"]))
    assert len(st) == 40
    # the zero-phase filter's pre-ringing moves the first crossing of a walk by up to ~0.07 s
    m = match_events(st["t_start_s"], w["step_starts_s"], tolerance_s=0.1)
    assert m["precision"] == 1.0 and m["recall"] == 1.0
    assert np.median(np.abs(st["t_start_s"].to_numpy() - w["step_starts_s"])) < 0.01
    # step end = next start (3.1 step 4) except the last
    assert np.allclose(st["t_end_s"].to_numpy()[:-1], st["t_start_s"].to_numpy()[1:])
    assert np.all(st["t_end_s"] - st["t_start_s"] <= StepParams().max_step_duration_s + 1e-9)
    assert st["step_index"].tolist() == list(range(40))


def test_standing_gives_no_steps(rng):
    t = np.arange(3000) / 100.0
    acc = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, 9.81)])
    acc = acc + rng.normal(0, 0.03, acc.shape)
    assert len(detect_steps(preprocess(t, acc))) == 0


def test_level_calibration_handles_scale_error():
    # a sensor reading 8 % high, with small steps: a fixed 9.81 level sits below the waveform
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, step_lengths_m=0.55, fs_hz=100.0, acc_scale=1.08)
    pre = preprocess(w["t_s"], w["acc"], w["gyro"])
    assert len(detect_steps(pre, StepParams(level_mode="running_mean"))) == 40
    assert len(detect_steps(pre, StepParams(level_mode="stationary"))) == 40
    assert len(detect_steps(pre, StepParams(level_mode="fixed"))) < 30


def test_steps_never_span_pieces():
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, step_lengths_m=0.7, fs_hz=100.0)
    keep = (w["t_s"] < 12.0) | (w["t_s"] > 13.0)  # a 1 s hole in the walk: two pieces
    pre = preprocess(w["t_s"][keep], w["acc"][keep], w["gyro"][keep])
    assert pre.n_pieces == 2
    for bridge in (False, True):
        st = detect_steps(pre, StepParams(bridge_lost_steps=bridge))
        detected = st[~st["inferred"]]
        for _, row in detected.iterrows():
            assert not (row.t_start_s < 12.0 < row.t_end_s)
        assert 34 <= len(detected) <= 39
    # the steps lost in the hole are inferred there, and the count is whole again
    assert st["inferred"].sum() >= 1 and abs(len(st) - 40) <= 1
    assert st.loc[st["inferred"], "t_start_s"].between(11.0, 14.0).all()
    # every step, inferred or not, ends after it starts (an inferred step is not given the end of
    # the step it was copied from), and its piece is a piece or -1 (in the hole)
    assert (st["t_end_s"] > st["t_start_s"]).all()
    assert st["piece"].between(-1, pre.n_pieces - 1).all()


# ----------------------------------------------------------------- steps the norm cannot show


def test_lost_steps_hand_worked():
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.5, 4.0, 4.5, 5.0])  # T = 0.5 s, one interval of 3 T
    iv = np.diff(t)
    none, gap = np.zeros(iv.size), np.where(iv > 1, 0.4, 0.0)
    kw = dict(max_step_s=1.0, ratio=1.5, min_gap_fraction=0.25, min_turn_rad=np.pi / 4, max_bridge_s=4.0,
              window_s=10.0)
    assert np.allclose(lost_steps(t, gap, none, **kw), [2.5, 3.0])          # dropped packets
    assert np.allclose(lost_steps(t, none, np.where(iv > 1, np.pi, 0), **kw), [2.5, 3.0])  # a U-turn
    assert lost_steps(t, none, none, **kw).size == 0                         # a pause: nothing lost
    assert lost_steps(t, np.where(iv > 1, 0.1, 0.0), none, **kw).size == 0   # a gap too short to hide a step
    assert lost_steps(t, gap, none, **{**kw, "max_bridge_s": 1.2}).size == 0  # too long to bridge
    assert np.allclose(gap_overlap(np.array([0.0, 2.0]), np.array([1.0, 3.0]), np.array([[0.5, 2.5]])), [0.5, 0.5])
    # activity: an active 1.5 s interval holds lost steps, a still one is a pause; an active
    # interval shorter than max_step_s is a step, never filled
    act = np.ones(iv.size)
    assert np.allclose(lost_steps(t, none, none, **kw, activity=act, min_activity_rel=0.5), [2.5, 3.0])
    assert lost_steps(t, none, none, **kw, activity=np.where(iv > 1, 0.1, 1.0), min_activity_rel=0.5).size == 0
    t2 = np.array([0.0, 0.5, 1.0, 1.5, 2.4, 2.9, 3.4, 3.9])  # a 0.9 s interval, T = 0.5 s
    assert lost_steps(t2, np.zeros(7), np.zeros(7), **kw, activity=np.ones(7), min_activity_rel=0.5).size == 0


def _drop(w, t0, t1):
    keep = (w["t_s"] < t0) | (w["t_s"] > t1)
    return w["t_s"][keep], w["acc"][keep], w["gyro"][keep]


def test_dropped_packets_inside_a_walk_are_bridged():
    """A 0.45 s hole (interpolated: shorter than max_gap_s) flattens a step the detector then misses."""
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, step_lengths_m=0.7, fs_hz=100.0, forward_ratio=0.25)
    k = 20
    t0 = w["step_starts_s"][k] - 0.05
    pre = preprocess(*_drop(w, t0, t0 + 0.45))
    plain = detect_steps(pre, StepParams(bridge_lost_steps=False, stride_fill_max_sps=0.0))
    st = detect_steps(pre)
    assert len(plain) < 40 and len(st) == 40
    # the local cadence alone fills the hole too (periodic walking on both sides of it)
    assert len(detect_steps(pre, StepParams(bridge_lost_steps=False))) == 40
    assert st["inferred"].sum() == 40 - len(plain)
    m = match_events(st["t_start_s"], w["step_starts_s"], tolerance_s=0.15)
    assert m["recall"] == 1.0
    # a step that lost its samples takes its neighbours' patterns, not the flattened ones
    assert st["patterns_imputed"].any()
    assert st["p5"].min() > 0.5 * np.median(st["p5"])


def test_steps_in_a_turn_on_the_spot_are_inferred_only_with_a_gyro():
    """At a U-turn a trunk sensor's norm hardly moves: steps with (almost) no amplitude, 180° turn."""
    lengths = np.full(40, 0.7)
    lengths[18:22] = 0.12  # amplitude (0.12 / K)^(1/q) ≈ 0.003 m/s²: invisible to the detector
    freq = np.full(40, 1.8)
    w = synthetic_walk(n_steps=40, step_freq_hz=freq, step_lengths_m=lengths, fs_hz=100.0, turn_deg=180.0,
                       turn_duration_s=4 / 1.8, forward_ratio=0.25)
    with_gyro = detect_steps(preprocess(w["t_s"], w["acc"], w["gyro"]))
    no_gyro = detect_steps(preprocess(w["t_s"], w["acc"], None))
    assert len(no_gyro) <= 37 and not no_gyro["inferred"].any()
    assert abs(len(with_gyro) - 40) <= 1 and with_gyro["inferred"].sum() >= 3
    # a pause with the same silent stretch and no turn is a pause: nothing inferred
    still = synthetic_walk(n_steps=40, step_freq_hz=freq, step_lengths_m=lengths, fs_hz=100.0, forward_ratio=0.25)
    assert not detect_steps(preprocess(still["t_s"], still["acc"], still["gyro"]))["inferred"].any()


@pytest.mark.parametrize("kwargs", [dict(level_mode="peak"), dict(min_step_interval_s=0.0),
                                    dict(max_step_duration_s=0.2), dict(cadence_fraction=1.0),
                                    dict(min_bout_steps=0), dict(peak_height_rel=-1.0),
                                    dict(min_periodicity=1.0), dict(periodicity_window_s=0.0),
                                    dict(periodicity_min_lag_s=2.5), dict(bridge_ratio=1.0),
                                    dict(bridge_min_gap_fraction=0.0), dict(bridge_turn_deg=0.0),
                                    dict(bridge_max_s=0.0), dict(bridge_activity_rel=-1.0),
                                    dict(max_missing_calibration=1.5)])
def test_bad_step_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        StepParams(**kwargs)


def test_periodicity_separates_walking_from_aperiodic_handling(rng):
    fs = 25.0
    t = np.arange(int(20 * fs)) / fs
    walk = 2.0 * np.sin(2 * np.pi * 1.8 * t)  # one step per period
    idx = np.arange(50, 450, 25)
    assert periodicity(walk, fs, idx, 3.0, 0.5, 2.0).min() > 0.95
    # a limp: alternate steps differ, the stride lag (2 steps) still repeats exactly
    limp = np.where(np.sin(np.pi * 1.8 * t) > 0, 1.0, 0.5) * walk
    assert periodicity(limp, fs, idx, 3.0, 0.5, 2.0).min() > 0.95
    # low-passed white noise at the same band: no lag in 0.5-2 s repeats it
    from scipy.signal import butter, sosfiltfilt
    noise = sosfiltfilt(butter(4, 3.0, fs=fs, output="sos"), rng.normal(0, 1, t.size))
    assert np.median(periodicity(noise, fs, idx, 3.0, 0.5, 2.0)) < 0.5
    assert periodicity(np.zeros(t.size), fs, idx, 3.0, 0.5, 2.0).max() == 0.0


def test_handling_before_a_walk_gives_no_steps(rng):
    # 6 s of handling (smooth random motion of ~1 m/s² on every axis) before a clean walk
    from scipy.signal import butter, sosfiltfilt
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, step_lengths_m=0.7, fs_hz=100.0, standing_s=6.0)
    sos = butter(4, 2.5, fs=100.0, output="sos")
    handling = (w["t_s"] > 0.5) & (w["t_s"] < 5.5)
    jiggle = sosfiltfilt(sos, rng.normal(0, 3.0, (w["t_s"].size, 3)), axis=0)
    acc = w["acc"] + jiggle * handling[:, None]
    pre = preprocess(w["t_s"], acc, w["gyro"])
    plain = detect_steps(pre, StepParams(min_periodicity=0.0, min_bout_steps=1))
    gated = detect_steps(pre, StepParams())
    assert (plain["t_start_s"] < 5.5).sum() >= 2 and len(plain) > 40  # the handling makes crossings...
    assert len(gated) == 40  # ...which the periodicity rule rejects; every step is kept
    assert match_events(gated["t_start_s"], w["step_starts_s"], 0.1)["recall"] == 1.0


def test_patterns_use_the_wider_band_signal():
    w = synthetic_walk(n_steps=30, step_freq_hz=1.8, step_lengths_m=0.7, fs_hz=100.0)
    t = w["t_s"]
    acc = w["acc"].copy()
    acc[:, 2] += 0.8 * np.sin(2 * np.pi * 4.5 * t) * ((t > w["walk_start_s"]) & (t < w["walk_end_s"]))
    from pipeline.signal.preprocess import PreprocessParams
    narrow = detect_steps(preprocess(t, acc, None, PreprocessParams(pattern_cutoff_hz=3.0)))
    wide = detect_steps(preprocess(t, acc, None, PreprocessParams(pattern_cutoff_hz=8.0)))
    # detection runs on the same 3 Hz signal either way
    assert np.allclose(narrow["t_start_s"], wide["t_start_s"])
    # the 4.5 Hz impact ripple is visible in the range of the norm only on the wide band
    assert (wide["p5"] - narrow["p5"]).median() > 0.8


# ----------------------------------------------------------------- real data (small)


@pytest.mark.realdata
def test_oxford_walks_step_count():
    root = shared_set("oxford-step-counter")
    walks = sorted(glob.glob(str(root / "walks" / "*_InHand_1")))[:2] + sorted(glob.glob(str(root / "walks" / "*_NeckPouch_1")))[:1]
    assert walks
    errs = []
    for w in walks:
        a = pd.read_csv(os.path.join(w, "accelerometer.csv.gz"), header=None).to_numpy(float)
        t = a[:, 0] * 1e-9
        keep = np.concatenate([[True], np.diff(t) > 0])
        sc = pd.read_csv(os.path.join(w, "stepcounter.csv"), header=None).to_numpy(int)
        true = sum(int(np.sum((sc[1:, c] == 1) & (sc[:-1, c] == 0))) for c in (1, 2))
        st = detect_steps(preprocess(t[keep], a[keep, 2:5]))
        errs.append(abs(len(st) - true) / true)
    assert np.mean(errs) < 0.05, errs


@pytest.mark.realdata
def test_ipol_trials_step_count_and_events():
    root = shared_set("ipol-gait")
    errs, recalls = [], []
    for name in ("1-4", "5-3", "10-1"):
        d = pd.read_csv(root / "GaitData" / f"{name}_lb.txt", sep="\t", skiprows=1)
        meta = json.loads((root / "GaitData" / f"{name}.json").read_text())
        t = d["PacketCounter"].to_numpy(float) / 100.0
        keep = np.concatenate([[True], np.diff(t) > 0])
        pre = preprocess(t[keep], d[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy()[keep],
                         d[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy()[keep])
        st = detect_steps(pre)
        tb0, tb1 = (x / 100.0 for x in meta["TrialBoundaries"])
        ev = np.array([e[0] for e in meta["LeftFootEvents"] + meta["RightFootEvents"]]) / 100.0
        ev = ev[(ev >= tb0) & (ev <= tb1)]
        ts = st["t_start_s"].to_numpy()
        off = estimate_offset(ts, ev)
        assert -0.4 < off < 0.1  # the g-crossing precedes the foot-event start by ~0.2 s
        ts = ts[(ts - off >= tb0 - 0.25) & (ts - off <= tb1)]
        errs.append(abs(ts.size - ev.size) / ev.size)
        recalls.append(match_events(ts, ev, 0.25, off)["recall"])
    assert np.mean(errs) < 0.08, errs
    assert np.mean(recalls) > 0.9, recalls


# ----------------------------------------------------------------- report page


def test_report_renders_with_and_without_data(tmp_path):
    import duckdb
    from step_length_oracle import rank_models

    from pipeline.recording import norm_series
    from pipeline.report.steps import render

    con = duckdb.connect()
    text = render(con, tmp_path)
    assert "No data" in text  # empty database: sentences, no crash

    w = synthetic_walk(n_steps=30, fs_hz=100.0)
    rid = "walk|1"  # a name with markdown punctuation
    pre = preprocess(w["t_s"], w["acc"], w["gyro"])
    st = detect_steps(pre)
    norm = norm_series(pre, st, labelled=True)
    st.insert(0, "recording_id", rid)
    norm.insert(0, "recording_id", rid)
    events = pd.DataFrame({"recording_id": rid, "t_s": w["step_starts_s"], "kind": "step"})
    sce = pd.DataFrame({"recording_id": [rid], "segment_id": ["all"], "true_steps": [30],
                        "detected_steps": [len(st)], "rel_error": [(len(st) - 30) / 30]})
    models = rank_models({"a": st, "b": st.iloc[:20]}, {"a": 21.0, "b": 14.0})
    for name, df in (("steps", st), ("events", events), ("step_count_errors", sce), ("step_length_models", models),
                     ("norm_series", norm)):
        create_from_frame(con, name, df)
    text = render(con, tmp_path)
    assert "30 steps detected in 1 recording" in text
    assert "walk\\|1" in text
    figs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert any(f.startswith("steps_walk") for f in figs) and "step_models_all.png" in figs
    assert "(figures/" in text


def test_irregular_but_active_stretch_inside_a_walk_is_bridged(rng):
    """Three steps whose norm is replaced by aperiodic motion of walking size: the periodicity
    rule rejects their crossings, the activity case of lost_steps puts the steps back."""
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, step_lengths_m=0.7, fs_hz=100.0, forward_ratio=0.25)
    a, b = w["step_starts_s"][20], w["step_starts_s"][23]
    acc = w["acc"].copy()
    m = (w["t_s"] >= a) & (w["t_s"] < b)
    # smooth random motion with the walk's spread, but no period
    noise = np.cumsum(rng.normal(0, 1, (m.sum(), 3)), axis=0)
    noise -= noise.mean(axis=0)
    acc[m] = acc[m].mean(axis=0) + noise / noise.std() * acc[:, 2].std() * 0.8
    pre = preprocess(w["t_s"], acc, None)
    off = detect_steps(pre, StepParams(bridge_activity_rel=0.0, stride_fill_max_sps=0.0))
    on = detect_steps(pre, StepParams(stride_fill_max_sps=0.0))
    assert abs(len(detect_steps(pre)) - 40) <= 1  # the local cadence fills it as well
    assert len(off) < len(on) and abs(len(on) - 40) <= 1
    assert on.loc[on["inferred"], "t_start_s"].between(a - 0.6, b + 0.6).all()
