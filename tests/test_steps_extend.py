"""Bout extension by the bout's own steps (synthetic walks with known step starts)."""
from __future__ import annotations

import numpy as np

from pipeline.signal.steps import StepParams, candidate_crossings, detect_step_starts, match_events, miss_reasons
from pipeline.signal.steps.detect import step_similarity

FS = 50.0
G = 9.81


def _step(t: np.ndarray, s: float, amp: float, dur: float = 0.5) -> np.ndarray:
    """One heel strike starting at s: a damped cycle of ``dur`` s (an upward crossing at s), m/s²."""
    ph = (t - s) / dur
    m = (ph >= 0) & (ph < 1)
    out = np.zeros(t.size)
    out[m] = amp * np.sin(2 * np.pi * ph[m]) * np.exp(-1.5 * ph[m])
    return out


def _walk(starts, amps, t_end):
    t = np.arange(0, t_end, 1 / FS)
    x = np.full(t.size, G)
    for s, a in zip(starts, amps, strict=True):
        x += _step(t, s, a)
    x += np.random.default_rng(0).normal(0, 0.01, t.size)
    return t, x


def test_step_similarity_hand_worked():
    t = np.arange(0, 10, 1 / FS)
    x = _step(t, 1.0, 1.0) + _step(t, 1.55, 1.0) + _step(t, 2.1, 1.0)  # three identical cycles
    x += _step(t, 4.0, 0.3)  # the same cycle, 0.3 × as loud
    x[int(6.0 * FS):int(6.5 * FS)] += 0.4 * np.sin(np.pi * np.linspace(0, 1, int(0.5 * FS)))  # a bump, no cycle
    members = (np.array([1.0, 1.55, 2.1]) * FS).astype(int)
    cands = (np.array([4.0, 6.0]) * FS).astype(int)
    r = step_similarity(x, FS, members, cands, 0.55)
    assert r[0] > 0.95  # amplitude does not matter, the shape does (the members carry their neighbours)
    assert r[1] < 0.5
    # a cycle that runs off the signal is 0, not an error
    assert step_similarity(x, FS, members, np.array([2, x.size - 3]), 0.55).tolist() == [0.0, 0.0]


def test_slow_first_and_last_steps_join_their_bout():
    """A walk at 0.55 s a step, its first step 1.6 s before the rest and its last 1.8 s after."""
    walk = 3.0 + 0.55 * np.arange(10)
    starts = np.r_[walk[0] - 1.6, walk, walk[-1] + 1.8]
    t, x = _walk(starts, np.full(starts.size, 1.5), starts[-1] + 3)
    off = StepParams(stride_fill_max_sps=0.0)
    on = StepParams(stride_fill_max_sps=0.0, extend_max_gap_s=2.5)
    plain = detect_step_starts(x, FS, off)["t_offset_s"]
    grown = detect_step_starts(x, FS, on)["t_offset_s"]
    assert match_events(plain, starts, 0.1)["n_matched"] == 10  # the slow first and last steps dropped
    m = match_events(grown, starts, 0.1)
    assert m["n_matched"] == 12 and m["n_detected"] == 12


def test_extension_ignores_what_is_not_a_step():
    """After the walk, the norm settles with a slow bump and the device is handled: neither is a step."""
    walk = 3.0 + 0.55 * np.arange(10)
    t, x = _walk(walk, np.full(walk.size, 1.5), 14.0)
    e = walk[-1] + 1.2
    m = (t >= e) & (t < e + 0.7)
    x[m] += 0.8 * np.sin(np.pi * (t[m] - e) / 0.7)  # a slow bump (one upward crossing, no step cycle)
    h = walk[0] - 1.5
    m = (t >= h) & (t < h + 0.6)
    x[m] += 0.15 * np.sign(np.sin(2 * np.pi * 5 * (t[m] - h)))  # a weak, sharp rattle before the walk
    on = StepParams(stride_fill_max_sps=0.0, extend_max_gap_s=2.5)
    found = detect_step_starts(x, FS, on)["t_offset_s"]
    assert match_events(found, walk, 0.1)["n_matched"] == 10
    assert found.size == 10


def test_extension_test_can_fail():
    """The rules of the extension are what keeps the bump out: with any cycle accepted, it is added."""
    walk = 3.0 + 0.55 * np.arange(10)
    t, x = _walk(walk, np.full(walk.size, 1.5), 14.0)
    e = walk[-1] + 1.2
    m = (t >= e) & (t < e + 0.7)
    x[m] += 0.8 * np.sin(np.pi * (t[m] - e) / 0.7)
    loose = StepParams(stride_fill_max_sps=0.0, extend_max_gap_s=2.5, extend_min_similarity=-0.99)
    assert detect_step_starts(x, FS, loose)["t_offset_s"].size == 11


def test_miss_reasons_hand_worked():
    # events every 0.5 s; detections: matched, 0.35 s late, missing (three kinds)
    ev = np.array([1.0, 1.5, 2.0, 2.5, 3.0])
    det = np.array([1.02, 1.85])  # 1.5 ← 1.85 is 0.35 late: timing (2.0 is 0.15 from it, so it takes 2.0)
    cross = np.array([1.02, 1.85, 2.45, 3.1])
    ok = np.array([True, True, True, False])
    why = miss_reasons(det, ev, 0.25, cross, ok)
    # 1.0 matched; 1.85 pairs with 2.0 (0.15): matched; 1.5 has no free detection: a crossing? 1.85 is
    # 0.35 away (outside 0.25): none; 2.5: ok crossing at 2.45 dropped; 3.0: crossing 3.1 failed: weak
    assert why.tolist() == ["matched", "none", "matched", "dropped", "weak"]
    # a detection left unmatched within 2 × tolerance is a timing miss
    why = miss_reasons(np.array([1.0, 1.9, 2.4]), np.array([1.0, 1.5, 2.4]), 0.25, np.zeros(0), np.zeros(0, bool))
    assert why.tolist() == ["matched", "timing", "matched"]
    # the offset shifts detections and crossings alike
    why = miss_reasons(np.array([1.1]), np.array([1.0, 2.0]), 0.05, np.array([2.1]), np.array([True]), offset_s=0.1)
    assert why.tolist() == ["matched", "dropped"]


def test_candidate_crossings_of_a_sine():
    fs = 100.0
    t = np.arange(0, 10, 1 / fs)
    x = G + np.sin(2 * np.pi * 2.0 * (t - 0.0123))  # upward crossings at 0.0123 + k / 2 s
    p = StepParams(level_mode="fixed", level_fixed_ms2=G)
    cc = candidate_crossings(x, fs, p)
    want = 0.0123 + 0.5 * np.arange(20)
    assert np.allclose(cc["t_offset_s"], want, atol=2e-4)
    assert cc["ok"].all() and np.allclose(cc["peak_height_ms2"], 1.0, atol=1e-3)
    small = candidate_crossings(G + 0.05 * (x - G), fs, p)  # below min_peak_height_ms2 = 0.15
    assert small["t_offset_s"].size == want.size and not small["ok"].any()
