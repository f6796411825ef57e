"""Tests of pipeline.signal.preprocess: resampling, anti-alias low-pass, norm, vertical, gaps."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.signal.preprocess import PreprocessParams, preprocess


def _static(n=2000, fs=100.0, g=(0.0, 0.0, 9.81), jitter=0.0, rng=None):
    t = np.arange(n) / fs
    if jitter:
        t = t + rng.uniform(-jitter, jitter, n) / fs
    acc = np.tile(np.asarray(g, float), (n, 1))
    return t, acc


def test_static_norm_and_vertical_equal_gravity():
    t, acc = _static(g=(3.0, 4.0, 12.0))  # |a| = 13
    pre = preprocess(t, acc)
    assert pre.fs_hz == 25.0
    assert np.allclose(np.diff(pre.t_s), 1 / 25.0)
    assert np.allclose(pre.norm, 13.0, atol=1e-9)  # eq. 6 with squares: sqrt(9+16+144)
    assert np.allclose(pre.vertical, 13.0, atol=1e-6)
    assert pre.gyro is None
    assert pre.warnings == []
    assert set(pre.piece) == {0}


def test_irregular_stamps_resampled_to_uniform_grid(rng):
    fs = 200.0
    n = 4000
    t = np.cumsum(rng.uniform(0.5, 1.5, n) / fs)  # Android-like jitter
    f = 1.5  # Hz, a slow vertical oscillation passes the 3 Hz low-pass almost unchanged
    acc = np.column_stack([np.zeros(n), np.zeros(n), 9.81 + np.sin(2 * np.pi * f * t)])
    pre = preprocess(t, acc)
    assert np.allclose(np.diff(pre.t_s), 0.04)
    expected = 9.81 + np.sin(2 * np.pi * f * pre.t_s)
    inner = slice(25, -25)
    assert np.max(np.abs(pre.norm[inner] - expected[inner])) < 0.05


def test_anti_alias_removes_high_frequency():
    fs = 100.0
    t = np.arange(3000) / fs
    # 11 Hz: would alias to 25 - 11 = 14 → 11 Hz at 25 Hz sampling without a low-pass
    acc = np.column_stack([np.sin(2 * np.pi * 11 * t), np.zeros_like(t), np.full_like(t, 9.81)])
    pre = preprocess(t, acc)
    assert np.std(pre.acc[50:-50, 0]) < 0.01


def test_vertical_follows_tilted_gravity():
    fs = 100.0
    t = np.arange(3000) / fs
    up = np.array([0.0, np.sin(0.6), np.cos(0.6)])  # gravity direction in the sensor frame
    bump = 2.0 * np.sin(2 * np.pi * 1.0 * t)
    acc = np.outer(9.81 + bump, up)
    pre = preprocess(t, acc)
    inner = slice(50, -50)
    assert np.allclose(pre.vertical[inner], pre.norm[inner], atol=0.05)
    gdir = pre.gravity / np.linalg.norm(pre.gravity, axis=1, keepdims=True)
    assert np.allclose(gdir[inner], up, atol=0.02)


def test_short_gaps_interpolated_with_warning_long_gaps_split():
    t, acc = _static(n=3000)
    keep = np.ones(t.size, bool)
    keep[500:505] = False  # 0.05 s missing: interpolated
    keep[1500:1600] = False  # 1 s missing: split
    pre = preprocess(t[keep], acc[keep])
    assert pre.n_pieces == 2
    assert any("interpolated 1 short gap (" in w for w in pre.warnings)
    assert any("split the recording at 1 gap longer" in w for w in pre.warnings)
    # nothing on the grid inside the long gap
    assert not np.any((pre.t_s > 15.0 + 1e-9) & (pre.t_s < 16.0 - 1e-9))


def test_gyro_is_filtered_and_resampled():
    t, acc = _static()
    gyro = np.column_stack([np.zeros(t.size), np.zeros(t.size), np.full(t.size, 0.5)])
    pre = preprocess(t, acc, gyro)
    assert pre.gyro.shape == pre.acc.shape
    assert np.allclose(pre.gyro[:, 2], 0.5, atol=1e-6)


@pytest.mark.parametrize(
    "kwargs",
    [dict(target_rate_hz=50.0), dict(target_rate_hz=19.0), dict(lowpass_cutoff_hz=13.0),
     dict(gravity_cutoff_hz=4.0), dict(max_gap_s=0.0), dict(gap_factor=1.0)],
)
def test_bad_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        PreprocessParams(**kwargs)


def test_bad_data_raise():
    t, acc = _static(n=500)
    bad = acc.copy()
    bad[10, 0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        preprocess(t, bad)
    with pytest.raises(DataError, match="increasing"):
        preprocess(t[::-1], acc)
    with pytest.raises(DataError, match="shape"):
        preprocess(t, acc[:, :2])
    with pytest.raises(DataError, match="no continuous piece"):
        preprocess(t[:50], acc[:50])


def test_pattern_signal_keeps_the_band_the_detection_filter_removes():
    # a 4 Hz ripple on the vertical axis: attenuated by the 3 Hz detection low-pass (order 4,
    # twice: |H|^2 = 1/(1+(4/3)^8) ≈ 0.09), kept by the 5 Hz pattern low-pass (≈ 0.87)
    fs = 100.0
    t = np.arange(3000) / fs
    acc = np.column_stack([np.zeros(t.size), np.zeros(t.size), 9.81 + 1.0 * np.sin(2 * np.pi * 4.0 * t)])
    pre = preprocess(t, acc, None, PreprocessParams(lowpass_cutoff_hz=3.0, pattern_cutoff_hz=5.0))
    inner = slice(100, -100)
    amp_det = (pre.norm[inner].max() - pre.norm[inner].min()) / 2
    amp_pat = (pre.norm_pattern[inner].max() - pre.norm_pattern[inner].min()) / 2
    assert amp_det == pytest.approx(1 / (1 + (4 / 3) ** 8), abs=0.03)
    assert amp_pat == pytest.approx(1 / (1 + (4 / 5) ** 8), abs=0.03)
    assert np.allclose(pre.vertical_pattern[inner], pre.norm_pattern[inner], atol=0.02)
    # a pattern band at or below the detection band gives the detection signal itself
    same = preprocess(t, acc, None, PreprocessParams(lowpass_cutoff_hz=3.0, pattern_cutoff_hz=2.0))
    assert np.array_equal(same.norm_pattern, same.norm)


@pytest.mark.parametrize("bad", [0.0, 12.5, 20.0])
def test_bad_pattern_cutoff_raises(bad):
    with pytest.raises(ValueError, match="pattern_cutoff_hz"):
        PreprocessParams(pattern_cutoff_hz=bad)


def test_long_pieces_filtered_in_blocks_agree_with_the_whole_piece(monkeypatch, rng):
    """Bounded memory: a piece longer than the block is filtered in blocks with margins; the
    result equals filtering it whole (the edge transients die out inside the margin)."""
    import pipeline.signal.preprocess as pp
    from pipeline.synthetic import synthetic_session

    w = synthetic_session([("stationary", 100.0), ("walking", 500), ("stationary", 200.0), ("walking", 300)],
                          seed=3)
    t = w["t_s"] + 1e-4 * rng.standard_normal(w["t_s"].size)  # irregular stamps
    t.sort()
    whole = preprocess(t, w["acc"], w["gyro"])
    monkeypatch.setattr(pp, "_BLOCK", 1 << 14)  # 164 s at 100 Hz: ~5 blocks
    blocks = preprocess(t, w["acc"], w["gyro"])
    assert whole.t_s.size > 4 * (1 << 14) / 4  # more than four blocks' worth of output
    for name in ("acc", "gyro", "norm", "vertical", "norm_pattern", "vertical_pattern", "gravity"):
        np.testing.assert_allclose(getattr(blocks, name), getattr(whole, name), rtol=0, atol=1e-9, err_msg=name)
