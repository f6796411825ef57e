"""Window features of chapter 4.2: hand-worked values and synthetic signals with known truth."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from features_oracle import acc_features, gyro_features
from scipy.signal import detrend
from scipy.signal.windows import hann

from pipeline.errors import DataError
from pipeline.signal.features import (
    ACC_FEATURES,
    GYRO_FEATURES,
    WindowParams,
    _psd_rows,
    label_windows,
    make_windows,
    window_features,
)

FS = 25.0


def test_peak_frequency_and_amplitude_of_a_pure_sinusoid():
    t = np.arange(0, 20, 1 / FS)
    f0, amp = 1.83, 0.7  # Hz, m/s^2
    x = 9.81 + amp * np.sin(2 * np.pi * f0 * t + 0.3)
    df = window_features(t, x, FS)
    assert len(df) == 4
    np.testing.assert_allclose(df["peak_freq_hz"], f0, atol=0.01)
    np.testing.assert_allclose(df["peak_amp_ms2"], amp, rtol=0.03)
    # a steady sinusoid keeps its peak in every sub-frame (resolution of a 1.25 s sub-frame ~0.8 Hz)
    assert (df["peak_freq_change_hz"] < 0.1).all()
    # almost all the power sits near the peak, in band 2 (1-2.4 Hz): A^2 / 2
    np.testing.assert_allclose(df["band2_power_m2s4"], amp**2 / 2, rtol=0.02)
    assert (df["peak_power_fraction"] > 0.95).all()
    assert (df["peak_slope_db_hz"] > 10).all()


def test_peak_frequency_follows_a_frequency_change_between_subframes():
    t = np.arange(0, 5, 1 / FS)
    f = np.where(t < 2.5, 1.5, 3.0)
    phase = 2 * np.pi * np.cumsum(f) / FS
    df = window_features(t, 9.81 + np.sin(phase), FS)
    assert df["peak_freq_change_hz"].iloc[0] == pytest.approx(1.5, abs=0.25)


def test_band_powers_obey_parseval():
    rng = np.random.default_rng(7)
    n = 125
    x = rng.normal(9.8, 0.4, n) + 0.01 * np.arange(n)
    # independent computation: scipy's linear detrend and symmetric Hann window
    xd = detrend(x, type="linear")
    w = hann(n, sym=True)
    expected = np.sum((xd * w) ** 2) / np.sum(w**2)
    f, p = _psd_rows(x[None, :], FS, 512)  # the windows' spectra, one row here
    assert np.sum(p[0]) * (FS / 512) == pytest.approx(expected, rel=1e-10)
    params = WindowParams(band_edges_hz=(0.0, 1.0, 3.0, 6.0, 12.6), peak_search_hz=(0.5, 12.5))
    df = window_features(np.arange(n) / FS, x, FS, params)
    bands = df[[f"band{i}_power_m2s4" for i in range(1, 5)]].to_numpy().sum()
    assert bands == pytest.approx(expected, rel=1e-10)


def test_variance_std_and_range_by_hand():
    n = 125
    x = np.array([9.0 if i % 2 else 11.0 for i in range(n)])  # 63 of 11.0, 62 of 9.0
    mean = sum(x) / n
    var = sum((v - mean) ** 2 for v in x) / (n - 1)
    df = window_features(np.arange(n) / FS, x, FS)
    assert df["acc_var_m2s4"].iloc[0] == pytest.approx(var, rel=1e-12)
    assert df["acc_std_ms2"].iloc[0] == pytest.approx(var**0.5, rel=1e-12)
    assert df["acc_range_ms2"].iloc[0] == pytest.approx(2.0)
    assert df[list(GYRO_FEATURES)].isna().all(axis=None)


def test_gyro_features_when_a_gyro_is_given():
    n = 125
    g = np.linspace(0.0, 1.0, n)
    df = window_features(np.arange(n) / FS, np.full(n, 9.81), FS, gyro_norm=g)
    assert df["gyro_mean_rads"].iloc[0] == pytest.approx(0.5)
    assert df["gyro_range_rads"].iloc[0] == pytest.approx(1.0)
    assert df["gyro_std_rads"].iloc[0] == pytest.approx(np.std(g, ddof=1))


def test_windows_never_straddle_pieces_or_gaps():
    rng = np.random.default_rng(3)
    n = 3000
    piece = np.cumsum(rng.random(n) < 0.004)
    t = np.arange(n) / FS
    t[1500:] += 7.0  # a time gap without a piece change
    w = make_windows(t, FS, WindowParams(overlap_fraction=0.5), piece=piece)
    assert len(w) > 10
    for i0, i1 in zip(w["i0"], w["i1"], strict=True):
        assert np.unique(piece[i0:i1]).size == 1
        assert np.all(np.diff(t[i0:i1]) < 1.5 / FS)
        assert (i1 - i0) >= round(2.5 * FS)
    assert (w["window_end_s"] - w["window_start_s"] <= 5.0 + 1e-9).all()


def test_window_layout_overlap_short_span_and_boundaries():
    t = np.arange(0, 23, 1 / FS)
    full = make_windows(t, FS, WindowParams(min_window_s=5.0))
    np.testing.assert_allclose(full["window_start_s"], [0, 5, 10, 15])
    half = make_windows(t, FS, WindowParams(overlap_fraction=0.5, min_window_s=5.0))
    np.testing.assert_allclose(half["window_start_s"], np.arange(0, 18.01, 2.5), atol=1 / FS)  # 62.5-sample hop
    # default keeps a 3 s remainder (>= 2.5 s) as one shorter window
    d = make_windows(t, FS)
    assert d["window_start_s"].iloc[-1] == pytest.approx(20.0)
    assert d["window_end_s"].iloc[-1] == pytest.approx(23.0)
    # windows restart at boundaries: a 4 s stretch [0, 4) is one window of its own
    b = make_windows(t, FS, boundaries_s=np.array([4.0]))
    assert (b["window_start_s"].iloc[0], b["window_end_s"].iloc[0]) == pytest.approx((0.0, 4.0))
    assert b["window_start_s"].iloc[1] == pytest.approx(4.0)


def test_labels_from_segments_and_straddling_windows_marked():
    windows = pd.DataFrame({"window_start_s": [0.0, 2.5, 5.0, 10.0, 20.0],
                            "window_end_s": [5.0, 7.5, 10.0, 15.0, 25.0]})
    segments = pd.DataFrame({"start_s": [0.0, 5.0], "end_s": [5.0, 22.0], "label": ["stationary", "walking"]})
    label, straddles = label_windows(windows, segments, None)
    assert list(label) == ["stationary", None, "walking", "walking", None]
    assert list(straddles) == [False, True, False, False, True]  # last: walking + unknown time
    label, straddles = label_windows(windows, segments.iloc[:0], "walking")
    assert list(label) == ["walking"] * 5 and not straddles.any()
    label, straddles = label_windows(windows, None, None)
    assert all(v is None for v in label) and not straddles.any()
    # a window end overhanging a segment end by less than the tolerance is not a straddle
    w2 = pd.DataFrame({"window_start_s": [0.0], "window_end_s": [5.03]})
    label, straddles = label_windows(w2, segments, None, tolerance_s=0.04)
    assert label[0] == "stationary" and not straddles[0]


def test_invalid_samples_drop_a_window_and_bad_parameters_raise():
    t = np.arange(0, 10, 1 / FS)
    x = 9.81 + np.sin(2 * np.pi * 2 * t)
    x[10:60] = np.nan  # 40 % of the first window invalid
    df = window_features(t, x, FS, WindowParams(min_window_s=5.0))
    assert list(df["window_start_s"]) == [5.0]
    assert set(ACC_FEATURES) <= set(df.columns)
    for bad in (dict(window_s=0), dict(overlap_fraction=1.0), dict(band_edges_hz=(0, 2, 1, 3, 4)),
                dict(min_valid_fraction=0), dict(peak_search_hz=(3.0, 1.0)), dict(n_subframes=1)):
        with pytest.raises(ValueError):
            WindowParams(**bad)
    with pytest.raises(ValueError, match="fs_hz"):
        make_windows(t, 0.0)
    with pytest.raises(ValueError, match="shape"):
        window_features(t, x[:-1], FS)
    with pytest.raises(DataError, match="strictly increasing"):
        make_windows(t[::-1], FS)


def test_recording_window_features_labels_short_segments():
    t = np.arange(0, 30, 1 / FS)
    x = 9.81 + np.where((t >= 4.0) & (t < 26.0), 2.0 * np.sin(2 * np.pi * 1.9 * t), 0.01 * np.sin(2 * np.pi * 5 * t))
    seg = pd.DataFrame({"start_s": [0.0, 4.0, 26.0], "end_s": [4.0, 26.0, 30.0],
                        "label": ["stationary", "walking", "stationary"]})
    from pipeline.signal.features import recording_window_features

    wf = recording_window_features(t, x, FS, segments=seg)
    assert not wf["straddles"].any()
    # 0-4 s: one short window; 4-26 s: four full windows (the 2 s remainder is < min_window_s); 26-30 s: one
    assert list(wf["label"]) == ["stationary"] + ["walking"] * 4 + ["stationary"]
    np.testing.assert_allclose(wf["window_start_s"], [0, 4, 9, 14, 19, 26], atol=1e-9)
    assert (wf.loc[wf["label"] == "walking", "peak_freq_hz"].sub(1.9).abs() < 0.05).all()


def test_windows_computed_together_equal_one_window_at_a_time():
    """window_features computes the windows of one length as rows of one array; each row equals
    the per-window oracle (tests/features_oracle.py, to rounding): the windows with NaN samples
    (statistics of the finite samples, spectra with the invalid ones interpolated) and the short
    ones too."""
    from pipeline.signal import features as F

    rng = np.random.default_rng(3)
    fs = 25.0
    t = np.arange(int(600 * fs)) / fs
    f0 = 1.2 + 0.8 * (t > 300)  # walking then running cadence
    x = 9.8 + 1.5 * np.sin(2 * np.pi * np.cumsum(f0) / fs) + 0.2 * rng.standard_normal(t.size)
    x[int(40 * fs):int(40 * fs) + 5] = np.nan  # a window with invalid samples, kept
    x[int(80 * fs):int(84 * fs)] = np.nan  # one dropped
    g = np.abs(0.3 * rng.standard_normal(t.size))
    g[int(200 * fs)] = np.nan
    params = F.WindowParams()
    got = F.window_features(t, x, fs, params, gyro_norm=g, boundaries_s=np.array([103.0, 336.0]))
    win = F.make_windows(t, fs, params, boundaries_s=np.array([103.0, 336.0]))
    rows = []
    for ws, we, i0, i1 in win.itertuples(index=False):
        seg = x[i0:i1]
        if np.mean(np.isfinite(seg)) < params.min_valid_fraction or np.sum(np.isfinite(seg)) < 4:
            continue
        rows.append({"window_start_s": ws, "window_end_s": we, "n_samples": i1 - i0,
                     **acc_features(seg, fs, params), **gyro_features(g[i0:i1])})
    ref = pd.DataFrame(rows)
    assert len(got) == len(ref) == len(win) - 1 and len(set(got["n_samples"])) > 1
    for c in ref.columns:
        a, b = got[c].to_numpy(float), ref[c].to_numpy(float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), c
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12, err_msg=c)
