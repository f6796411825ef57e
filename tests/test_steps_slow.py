"""Slow walking: the longest step follows the norm's own step period (``[steps] period_step_rel``).

Synthetic walks with known step starts at 0.4–2 steps/s, a pause inside a fast and inside a slow
walk, and the ST HAR wrist walks (no step truth: the independent autocorrelation cadence is the
reference, and its doubt flag the test).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.signal.cadence import cadence_track, check_counts
from pipeline.signal.preprocess import preprocess
from pipeline.signal.steps import (
    StepParams,
    bout_links,
    detect_step_starts,
    detect_steps,
    interval_longest,
    longest_step,
    match_events,
)
from pipeline.synthetic import synthetic_walk
from pipeline.units import G0

ROOT = Path(__file__).resolve().parents[1]
#: the rule on: the longest step is 1.5 local step periods where that exceeds max_step_duration_s
PERIOD = StepParams(period_step_rel=1.5)
OFF = StepParams(period_step_rel=0.0)


def test_longest_step_hand_worked():
    fs = 10.0
    period = np.full(100, 0.8)  # 10 s at 10 Hz: periodic at 0.8 s …
    period[30:] = 2.0  # … slow from 3 s …
    period[60:] = np.nan  # … and standing from 6 s
    L = longest_step(period, fs, 1.0, 1.5)
    assert np.allclose(L[[0, 10, 29]], 1.2)  # 1.5 × 0.8 s
    assert np.allclose(L[[30, 30 + 0]], 3.0)  # 1.5 × 2.0 s, periodic through the next 3 s (to 6 s)
    assert np.allclose(L[[31, 45, 59, 60, 99]], 1.0)  # a would-be slow step runs into the standing
    assert longest_step(period, fs, 1.0, 0.0) == 1.0  # the rule off: the scalar max_step_duration_s
    assert longest_step(None, fs, 1.0, 1.5) == 1.0  # no period (no periodic norm at all)


def test_interval_longest_hand_worked():
    fs = 10.0
    T = np.full(100, 0.8)  # 10 s at 10 Hz, periodic at 0.8 s …
    T[40:46] = np.nan  # … but for 4.0–4.5 s (a pause)
    T[70:] = 2.0  # and slow from 7 s
    starts = np.array([0.0, 1.1, 2.0, 3.5, 5.0, 7.0, 9.0])
    # 1.5 × 0.8 = 1.2 s; the interval over the pause keeps max_step_s; 7 → 9 s: 1.5 × 2.0 = 3 s
    assert np.allclose(interval_longest(starts, T, fs, 1.0, 1.5), [1.2, 1.2, 1.2, 1.0, 1.2, 3.0])
    assert np.allclose(interval_longest(starts, T, fs, 1.0, 0.0), 1.0)  # the rule off
    assert interval_longest(starts[:1], T, fs, 1.0, 1.5).size == 0


def test_bout_links_take_one_limit_per_interval():
    t = np.array([0.0, 2.0, 4.0, 6.0, 6.5, 7.0, 10.0])
    limit = np.array([3.0, 3.0, 3.0, 1.0, 1.0, 1.0])  # slow walking, then a fast walk with a 3 s pause
    assert bout_links(t, limit).tolist() == [True, True, True, True, True, False]
    assert bout_links(t, 1.0).tolist() == [False, False, False, True, True, False]


def _walk(cadence: float, n: int = 30, seed: int = 1) -> dict:
    return synthetic_walk(n_steps=n, step_freq_hz=cadence, noise_std=0.2, seed=seed, fs_hz=100.0)


@pytest.mark.parametrize("cadence", [0.4, 0.6, 0.8, 1.0, 2.0])
def test_slow_walks_keep_their_steps(cadence):
    w = _walk(cadence)
    pre = preprocess(w["t_s"], w["acc"], w["gyro"])
    st = detect_steps(pre, PERIOD)
    m = match_events(st["t_start_s"], w["step_starts_s"], 0.25)
    # at 0.4 steps/s the first and the last step lie where the cadence's 6 s windows do not read
    # the walk as periodic all through the step (half of a window is standing)
    assert 28 <= len(st) <= 31 and m["recall"] >= 28 / 30, (len(st), m)
    if cadence < 1.5:  # a slow step lasts to the next start, not max_step_duration_s
        iv = np.diff(st["t_start_s"].to_numpy())
        dur = (st["t_end_s"] - st["t_start_s"]).to_numpy()[:-1]
        assert np.allclose(dur[iv < 1.4 / cadence], iv[iv < 1.4 / cadence])
    if cadence <= 0.8:  # without the rule every interval is above max_step_duration_s: no bout
        assert len(detect_steps(pre, OFF)) < 0.5 * 30
    if cadence == 2.0:  # walking at a normal cadence is left as it was
        assert st["t_start_s"].tolist() == detect_steps(pre, OFF)["t_start_s"].tolist()


def _two_walks(cadence: float, pause_s: float) -> tuple[dict, dict, np.ndarray, np.ndarray]:
    """Two walks of 20 steps at ``cadence`` with ``pause_s`` of standing between them."""
    a = synthetic_walk(n_steps=20, step_freq_hz=cadence, noise_std=0.2, seed=2, standing_s=pause_s / 2)
    b = synthetic_walk(n_steps=20, step_freq_hz=cadence, noise_std=0.2, seed=3, standing_s=pause_s / 2,
                       t0_s=a["t_s"][-1] + 0.01)
    t = np.concatenate([a["t_s"], b["t_s"]])
    return a, b, t, np.vstack([a["acc"], b["acc"]])


@pytest.mark.parametrize("cadence,pause_s", [(2.0, 3.0), (2.0, 2.0), (0.6, 5.0)])
def test_a_pause_inside_a_walk_still_ends_its_bout(cadence, pause_s):
    a, b, t, acc = _two_walks(cadence, pause_s)
    pre = preprocess(t, acc)
    found = detect_step_starts(pre.norm, pre.fs_hz, PERIOD)
    starts = pre.t_s[0] + found["t_offset_s"]
    links = bout_links(starts, found["longest_s"][:-1])
    k = int(np.searchsorted(starts, a["walk_end_s"])) - 1  # the last step before the pause
    assert starts[k + 1] - starts[k] > pause_s and not links[k]  # two bouts
    assert found["longest_s"][k] < pause_s
    truth = np.concatenate([a["step_starts_s"], b["step_starts_s"]])
    st = detect_steps(pre, PERIOD)
    assert abs(len(st) - 40) <= 2 and match_events(st["t_start_s"], truth, 0.25)["recall"] >= 37 / 40
    # the step before the pause ends at its longest step, not at the next walk's first start
    j = int(np.searchsorted(st["t_start_s"].to_numpy(), a["walk_end_s"])) - 1
    assert st["t_end_s"].iloc[j] - st["t_start_s"].iloc[j] <= found["longest_s"][k] + 1e-9


def _st_har(path: Path):
    acc = pd.read_csv(path, header=None).to_numpy(float) * G0 / 1000.0  # mg → m/s²
    return preprocess(np.arange(len(acc)) / 26.0, acc)  # 26 Hz, no time column


def _doubted(pre, params: StepParams) -> bool:
    st = detect_steps(pre, params)
    track = cadence_track(pre.t_s, pre.norm, pre.fs_hz, pre.piece)
    span = ("recording", "r", float(pre.t_s[0]), float(pre.t_s[-1]) + 1 / pre.fs_hz, len(st))
    return bool(check_counts(track, st["t_start_s"].to_numpy(), [span]).flagged.iloc[0])


def test_sample_st_har_wrist_walk_at_one_step_per_second():
    """sthar_walking_01 of data/sample: 1.0–1.2 steps/s at the wrist; the first 7.8 s, intervals of
    0.97–1.05 s, fell apart into bouts of fewer than 4 steps (35 detected, the cadence implies 44)."""
    pre = _st_har(ROOT / "data" / "sample" / "st-har" / "walking_01_26Hz_4g_mg.csv")
    assert _doubted(pre, OFF)
    assert not _doubted(pre, PERIOD)
    st = detect_steps(pre, PERIOD)
    assert st["t_start_s"].iloc[0] < 1.0 and len(st) >= 42


@pytest.mark.realdata
@pytest.mark.slow
def test_st_har_walks_agree_with_the_cadence():
    from conftest import shared_set

    files = sorted((shared_set("st-har") / "dataset" / "walking").glob("*.csv"))
    assert len(files) == 39
    off = on = 0
    for f in files:
        pre = _st_har(f)
        off += _doubted(pre, OFF)
        on += _doubted(pre, PERIOD)
    # measured: 6 of 39 doubted without the rule (4 of them slow walks, 0.8–1.2 steps/s), 2 with it
    assert on <= 2 < off, (on, off)
