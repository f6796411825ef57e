"""Per-window oracle of the window features (pipeline/signal/features.py, chapter 4.2).

Test-only: the pipeline computes the features of all windows of one length as rows of one array
(``_acc_features_rows``, ``_gyro_features_rows``); these compute one window at a time with plain
loops, the way the chapter states them, to check those against.
"""
from __future__ import annotations

import numpy as np

from pipeline.signal.features import GYRO_FEATURES, WindowParams, _nfft


def psd_onesided(x: np.ndarray, fs_hz: float, nfft: int) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD of a linearly detrended, Hann-windowed, zero-padded segment.

    Parameters
    ----------
    x : (n,) signal, any unit U (here m/s²), finite.
    fs_hz : sampling rate, Hz.
    nfft : FFT length (>= n).

    Returns
    -------
    f : (nfft//2 + 1,) frequencies, Hz.
    p : PSD, U²/Hz, with Σ p Δf = Σ (x_d w)² / Σ w² (x_d the detrended signal, w the Hann window).
    """
    n = x.size
    k = np.arange(n, dtype=float)
    if n >= 2:
        slope, icpt = np.polyfit(k, x, 1)
        xd = x - (slope * k + icpt)  # detrend: removes the mean (gravity) and a slow drift
    else:
        xd = x - x.mean()
    w = np.hanning(n) if n > 2 else np.ones(n)
    sw2 = float(np.sum(w * w))
    X = np.fft.rfft(xd * w, nfft)
    p = (np.abs(X) ** 2) / (fs_hz * sw2)
    p[1:] *= 2.0
    if nfft % 2 == 0:
        p[-1] /= 2.0  # Nyquist bin appears once
    f = np.fft.rfftfreq(nfft, 1.0 / fs_hz)
    return f, p


def band_power(f: np.ndarray, p: np.ndarray, lo: float, hi: float, df: float) -> float:
    m = (f >= lo) & (f < hi)
    return float(np.sum(p[m]) * df)


def peak(f: np.ndarray, p: np.ndarray, lo: float, hi: float) -> tuple[float, int]:
    """Peak frequency (Hz) in [lo, hi] by the maximum bin refined with a parabola on log power."""
    m = np.flatnonzero((f >= lo) & (f <= hi))
    if m.size == 0:
        return float("nan"), -1
    k = int(m[np.argmax(p[m])])
    fk = float(f[k])
    if 0 < k < p.size - 1 and p[k - 1] > 0 and p[k] > 0 and p[k + 1] > 0:
        a, b, c = np.log(p[k - 1]), np.log(p[k]), np.log(p[k + 1])
        den = a - 2 * b + c
        if den < 0:
            delta = 0.5 * (a - c) / den
            fk += float(np.clip(delta, -0.5, 0.5)) * float(f[1] - f[0])
    return fk, k


def fill_nan(x: np.ndarray) -> np.ndarray:
    ok = np.isfinite(x)
    if ok.all():
        return x
    idx = np.arange(x.size)
    return np.interp(idx, idx[ok], x[ok])


def acc_features(x: np.ndarray, fs: float, params: WindowParams) -> dict[str, float]:
    finite = x[np.isfinite(x)]
    out: dict[str, float] = {}
    var = float(np.var(finite, ddof=1)) if finite.size > 1 else float("nan")
    out["acc_var_m2s4"] = var
    out["acc_std_ms2"] = float(np.sqrt(var))
    out["acc_range_ms2"] = float(finite.max() - finite.min())
    xs = fill_nan(x)
    nfft = _nfft(xs.size, fs, params.fft_resolution_hz)
    f, p = psd_onesided(xs, fs, nfft)
    df = fs / nfft
    lo, hi = params.peak_search_hz
    hi = min(hi, fs / 2.0)
    fpk, k = peak(f, p, lo, hi)
    out["peak_freq_hz"] = fpk
    n = xs.size
    w = np.hanning(n) if n > 2 else np.ones(n)
    # amplitude of a sinusoid at the peak: |X_k| = A * Σw / 2 for a bin-centred sinusoid
    xw = np.fft.rfft((xs - xs.mean()) * w, nfft)
    out["peak_amp_ms2"] = float(2.0 * np.abs(xw[k]) / np.sum(w)) if k >= 0 else float("nan")
    h = params.peak_halfwidth_hz
    if k >= 0:
        pk_db = 10 * np.log10(max(p[k], 1e-300))
        side = np.interp([fpk - h, fpk + h], f, p)
        side_db = 10 * np.log10(np.maximum(side, 1e-300))
        out["peak_slope_db_hz"] = float((pk_db - side_db.mean()) / h)
    else:
        out["peak_slope_db_hz"] = float("nan")
    # change of the peak frequency over sub-frames
    sub = np.array_split(xs, params.n_subframes)
    peaks = []
    for s in sub:
        if s.size >= 4:
            fs_, ps_ = psd_onesided(s, fs, _nfft(s.size, fs, params.fft_resolution_hz))
            peaks.append(peak(fs_, ps_, lo, hi)[0])
    fsub = np.array([v for v in peaks if np.isfinite(v)])
    out["peak_freq_change_hz"] = float(fsub.max() - fsub.min()) if fsub.size >= 2 else float("nan")
    e = params.band_edges_hz
    for i in range(4):
        out[f"band{i + 1}_power_m2s4"] = band_power(f, p, e[i], e[i + 1], df)
    near = band_power(f, p, fpk - h, fpk + h + 1e-12, df) if np.isfinite(fpk) else float("nan")
    out["peak_band_power_m2s4"] = near
    total = band_power(f, p, lo, hi + 1e-12, df)
    # fraction of the search-band power near the peak (the neighbourhood clipped to the search band)
    near_in = band_power(f, p, max(fpk - h, lo), min(fpk + h, hi) + 1e-12, df) if np.isfinite(fpk) else float("nan")
    out["peak_power_fraction"] = float(near_in / total) if total > 0 else float("nan")
    return out


def gyro_features(g: np.ndarray) -> dict[str, float]:
    gf = g[np.isfinite(g)]
    if gf.size < 2:
        return {k: float("nan") for k in GYRO_FEATURES}
    return {
        "gyro_mean_rads": float(gf.mean()),
        "gyro_std_rads": float(np.std(gf, ddof=1)),
        "gyro_range_rads": float(gf.max() - gf.min()),
    }
