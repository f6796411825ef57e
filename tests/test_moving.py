"""The one moving window (reflected edges) and the one stationary-sample detector built on it,
against hand-worked values; it is the detector of the heading's bias intervals and of the step
level, and not the Allan stage's search for long static stretches."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.signal import heading, moving
from pipeline.signal.allan import find_static_intervals
from pipeline.signal.heading import HeadingParams


def test_moving_mean_reflects_the_ends():
    # [1 2 3 4 5], 3 samples: the ends see (1 1 2) and (4 5 5)
    np.testing.assert_allclose(moving.moving_mean(np.array([1.0, 2, 3, 4, 5]), 3), [4 / 3, 2, 3, 4, 14 / 3])
    x = np.arange(8.0).reshape(4, 2)  # along axis 0, column by column
    np.testing.assert_allclose(moving.moving_mean(x, 2)[:, 1], moving.moving_mean(x[:, 1], 2))
    # a window longer than the signal is clipped to its length: 2 samples, [i - 1, i], (2 2) and (2 4)
    np.testing.assert_allclose(moving.moving_mean(np.array([2.0, 4.0]), 10), [2.0, 3.0])


def test_moving_std_by_hand():
    # [0 0 3 3], 2 samples (window [i-1, i]): the std of (0 0), (0 0), (0 3), (3 3)
    np.testing.assert_allclose(moving.moving_std(np.array([0.0, 0, 3, 3]), 2), [0, 0, 1.5, 0], atol=1e-12)


def test_stationary_mask_needs_every_criterion():
    fs = 50.0
    t = np.arange(0, 10, 1 / fs)
    norm = np.where(t < 5, 9.81, 9.81 + np.sin(2 * np.pi * 2 * t))  # still, then 2 Hz steps of ±1 m/s²
    still = moving.stationary_mask(norm, fs, 1.0, 0.15)
    assert still[t < 4.4].all() and not still[t > 5.6].any()
    gyro = np.zeros((t.size, 3))
    gyro[:, 2] = np.where(t < 2.0, 0.5, 0.0)  # turning on the spot for 2 s, then not
    still_g = moving.stationary_mask(norm, fs, 1.0, 0.15, gyro, 0.05, 0.05)
    assert not still_g[t < 1.4].any() and still_g[(t > 2.6) & (t < 4.4)].all()


def test_the_heading_uses_that_detector():
    rng = np.random.default_rng(3)
    fs, n = 100.0, 3000
    acc = np.column_stack([rng.normal(0, 0.02, n), rng.normal(0, 0.02, n), 9.81 + rng.normal(0, 0.3, n)])
    acc[1000:2000, 2] = 9.81 + rng.normal(0, 0.02, 1000)  # 10 s still in the middle
    gyro = rng.normal(0, 0.002, (n, 3))
    p = HeadingParams()
    expect = moving.stationary_mask(np.linalg.norm(acc, axis=1), fs, p.stationary_window_s, p.stationary_acc_std_max_ms2,
                                    gyro, p.stationary_gyro_std_max_rad_s, p.stationary_gyro_mean_max_rad_s)
    got = heading.stationary_mask(acc, gyro, fs, p)
    assert expect[1100:1900].all() and got[1100:1900].all()
    np.testing.assert_array_equal(got & ~expect, False)  # the minimum duration only removes samples


def test_not_the_allan_static_search():
    """A 20 s stop is still for the sample mask, but no static stretch for an Allan curve."""
    fs = 100.0
    t = np.arange(0, 120, 1 / fs)
    rng = np.random.default_rng(0)
    acc = np.column_stack([np.zeros_like(t), np.zeros_like(t), 9.81 + rng.normal(0, 0.01, t.size)])
    walking = (t < 50) | (t > 70)
    acc[walking, 2] += 2.0 * np.sin(2 * np.pi * 1.8 * t[walking])
    still = moving.stationary_mask(np.linalg.norm(acc, axis=1), fs, 1.0, 0.15)
    assert still[(t > 51) & (t < 69)].all()
    assert find_static_intervals(t, acc, None) == []
    (start, end), = find_static_intervals(t, acc, None, min_duration_s=15.0)
    assert start == pytest.approx(50.0, abs=1.0) and end == pytest.approx(70.0, abs=1.0)
