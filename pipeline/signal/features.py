"""Window features of the acceleration norm for motion-mode classification (chapter 4.2).

Pure numpy; no file I/O. The input is a preprocessed, uniformly sampled recording: times ``t_s``
(s), the acceleration norm ``norm`` (m/s², eq. 6 with its squares: sqrt(ax² + ay² + az²)) and,
optionally, the gyro norm (rad/s), at ``fs_hz`` (Hz). An optional integer ``piece`` array marks
continuous stretches (the preprocessor starts a new piece after a long gap); a window never spans
two pieces.

Windows
-------
The chapter uses non-overlapping 5 s windows (Fig. 11); that is the default. Windows are laid
out inside *spans*: a span is a continuous piece, further cut at optional ``boundaries_s`` (the
start/end times of labelled segments, so that a short labelled stretch is not swallowed by a
window that straddles it). Inside a span of length D:

* full windows of ``window_s`` every ``window_s * (1 - overlap_fraction)`` seconds from the span
  start;
* the remainder after the last full window (or the whole span when D < ``window_s``) gets one
  shorter window when it is at least ``min_window_s`` long.

``min_window_s`` (default 2.5 s) is what makes the short stationary stretches of the IPOL trials
(3–6 s before and after the walk) count as windows instead of being lost or straddled: 2.5 s
still holds four or more steps at any walking cadence (≥ 1.6 Hz), 60+ samples at 25 Hz for the
variance, and every spectral feature below is a *power* (energy per second) on a fixed FFT grid,
so features of a shorter window are on the same scale as those of a full one. Set
``min_window_s = window_s`` to get the chapter's fixed-length windows only.

Features (columns of :func:`window_features`)
---------------------------------------------

=========================== ========== ==============================================================
column                      unit       meaning (chapter 4.2 list)
=========================== ========== ==============================================================
acc_var_m2s4                m²/s⁴      sample variance of the norm (ddof = 1)
acc_std_ms2                 m/s²       sample standard deviation of the norm (Fig. 11)
acc_range_ms2               m/s²       maximum minus minimum of the norm
peak_freq_hz                Hz         peak frequency of the spectrum in ``peak_search_hz`` (Fig. 11)
peak_amp_ms2                m/s²       amplitude of the sinusoid at the peak frequency
peak_slope_db_hz            dB/Hz      slope of the peak: drop of the spectrum from the peak to
                                       ±``peak_halfwidth_hz`` divided by ``peak_halfwidth_hz``
peak_freq_change_hz         Hz         change of the peak frequency over 4 sub-frames (max − min)
band1_power_m2s4 … band4    m²/s⁴      energy per second (power) in the four ``band_edges_hz`` bands
peak_band_power_m2s4        m²/s⁴      power within ±``peak_halfwidth_hz`` of the peak frequency
peak_power_fraction         1          power near the peak / power in ``peak_search_hz`` (0–1)
gyro_mean_rads              rad/s      mean of the gyro norm (only with a gyro; NaN otherwise)
gyro_std_rads               rad/s      sample standard deviation of the gyro norm
gyro_range_rads             rad/s      maximum minus minimum of the gyro norm
=========================== ========== ==============================================================

Spectra: the window is linearly detrended (removes the mean, i.e. gravity, and a slow drift),
multiplied by a Hann window and zero-padded to ``nfft`` = the next power of two giving a bin
spacing ≤ ``fft_resolution_hz``; the one-sided power spectral density is
P_k = c_k |X_k|² / (fs Σ w²) (c_k = 2 except at DC and Nyquist), so that Σ P_k Δf equals
Σ (x w)² / Σ w² (Parseval) and band powers are comparable between windows of different length.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.errors import DataError

ACC_FEATURES: tuple[str, ...] = (
    "acc_var_m2s4",
    "acc_std_ms2",
    "acc_range_ms2",
    "peak_freq_hz",
    "peak_amp_ms2",
    "peak_slope_db_hz",
    "peak_freq_change_hz",
    "band1_power_m2s4",
    "band2_power_m2s4",
    "band3_power_m2s4",
    "band4_power_m2s4",
    "peak_band_power_m2s4",
    "peak_power_fraction",
)
GYRO_FEATURES: tuple[str, ...] = ("gyro_mean_rads", "gyro_std_rads", "gyro_range_rads")
FEATURES: tuple[str, ...] = ACC_FEATURES + GYRO_FEATURES

#: Features that are positive scales (variances, powers, amplitudes, ranges): their logarithm is far
#: closer to Gaussian than the raw value (chapter 4.1 warns the Gaussian model is invalid for a
#: variance), so the classifier may take their log.
SCALE_FEATURES: tuple[str, ...] = (
    "acc_var_m2s4",
    "acc_std_ms2",
    "acc_range_ms2",
    "peak_amp_ms2",
    "band1_power_m2s4",
    "band2_power_m2s4",
    "band3_power_m2s4",
    "band4_power_m2s4",
    "peak_band_power_m2s4",
    "gyro_mean_rads",
    "gyro_std_rads",
    "gyro_range_rads",
)

WINDOW_COLUMNS = ("window_start_s", "window_end_s", "i0", "i1")


@dataclass(frozen=True)
class WindowParams:
    """Windowing and spectral-feature parameters (chapter 4.2).

    Attributes
    ----------
    window_s : window length, s (the chapter: 5 s).
    overlap_fraction : overlap of consecutive full windows, fraction in [0, 1) (chapter: 0).
    min_window_s : shortest window kept for a span (or a span's remainder) shorter than
        ``window_s``, s; ``min_window_s >= window_s`` keeps full windows only.
    min_valid_fraction : a window is kept only when at least this fraction of its samples is
        finite (NaN marks invalid samples).
    band_edges_hz : five increasing edges of the four energy bands, Hz: posture/sway below the
        first step band, walking cadence (1–2.4 Hz), running cadence (2.4–4 Hz), impacts and
        harmonics (4–10 Hz).
    peak_search_hz : (low, high) band in which the peak frequency is searched, Hz; the low edge
        keeps slow drift and posture changes out, the high edge stays below the 25 Hz Nyquist.
    peak_halfwidth_hz : half-width of the neighbourhood of the peak for the near-peak energy and
        the peak slope, Hz.
    n_subframes : number of sub-frames for the change of peak frequency (chapter: 4).
    fft_resolution_hz : largest FFT bin spacing after zero padding, Hz.
    """

    window_s: float = 5.0  # s, chapter 4 (Fig. 11): five-second windows
    overlap_fraction: float = 0.0  # fraction; chapter: non-overlapping
    min_window_s: float = 2.5  # s; short labelled stretches (IPOL stands 3-6 s) still count
    min_valid_fraction: float = 0.8  # fraction of finite samples in a window
    band_edges_hz: tuple[float, float, float, float, float] = (0.2, 1.0, 2.4, 4.0, 10.0)  # Hz
    peak_search_hz: tuple[float, float] = (0.5, 8.0)  # Hz
    peak_halfwidth_hz: float = 0.3  # Hz
    n_subframes: int = 4  # chapter 4.2: change in the peak frequency over 4 sub-frames
    fft_resolution_hz: float = 0.05  # Hz

    def __post_init__(self) -> None:
        if not (np.isfinite(self.window_s) and self.window_s > 0):
            raise ValueError(f"window_s must be a positive number of seconds, got {self.window_s!r}")
        if not (0.0 <= self.overlap_fraction < 1.0):
            raise ValueError(f"overlap_fraction must be in [0, 1), got {self.overlap_fraction!r}")
        if not (np.isfinite(self.min_window_s) and self.min_window_s > 0):
            raise ValueError(f"min_window_s must be a positive number of seconds, got {self.min_window_s!r}")
        if not (0.0 < self.min_valid_fraction <= 1.0):
            raise ValueError(f"min_valid_fraction must be in (0, 1], got {self.min_valid_fraction!r}")
        edges = tuple(self.band_edges_hz)
        if len(edges) != 5 or any(not np.isfinite(e) for e in edges) or edges[0] < 0 or any(
            b <= a for a, b in zip(edges, edges[1:], strict=False)
        ):
            raise ValueError(f"band_edges_hz must be 5 increasing non-negative frequencies (Hz), got {edges!r}")
        lo, hi = self.peak_search_hz
        if not (0 <= lo < hi):
            raise ValueError(f"peak_search_hz must be (low, high) with 0 <= low < high, got {self.peak_search_hz!r}")
        if not (self.peak_halfwidth_hz > 0):
            raise ValueError(f"peak_halfwidth_hz must be > 0 Hz, got {self.peak_halfwidth_hz!r}")
        if not (isinstance(self.n_subframes, (int, np.integer)) and self.n_subframes >= 2):
            raise ValueError(f"n_subframes must be an integer >= 2, got {self.n_subframes!r}")
        if not (self.fft_resolution_hz > 0):
            raise ValueError(f"fft_resolution_hz must be > 0 Hz, got {self.fft_resolution_hz!r}")


def _check_fs(fs_hz: float) -> float:
    fs = float(fs_hz)
    if not (np.isfinite(fs) and fs > 0):
        raise ValueError(f"fs_hz must be a positive sampling rate in Hz, got {fs_hz!r}")
    return fs


def _spans(t: np.ndarray, fs: float, piece: np.ndarray | None, boundaries_s) -> list[tuple[int, int]]:
    """Index ranges [a, b) of continuous spans: new span at a piece change, a time gap, a boundary."""
    n = t.size
    if n == 0:
        return []
    cut = np.zeros(n, dtype=bool)
    cut[0] = True
    if n > 1:
        cut[1:] |= np.diff(t) > 1.5 / fs  # a gap in the uniform grid
        if piece is not None:
            cut[1:] |= piece[1:] != piece[:-1]
    if boundaries_s is not None:
        b = np.asarray(boundaries_s, dtype=float)
        b = b[np.isfinite(b)]
        if b.size:
            # the first sample at or after each boundary starts a new span
            idx = np.searchsorted(t, b - 0.5 / fs * 1e-6, side="left")
            idx = idx[(idx > 0) & (idx < n)]
            cut[idx] = True
    starts = np.flatnonzero(cut)
    ends = np.append(starts[1:], n)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def make_windows(
    t_s: np.ndarray,
    fs_hz: float,
    params: WindowParams = WindowParams(),
    piece: np.ndarray | None = None,
    boundaries_s: np.ndarray | None = None,
) -> pd.DataFrame:
    """Lay out analysis windows over a uniformly sampled recording.

    Parameters
    ----------
    t_s : (n,) sample times, s, strictly increasing (uniform at ``fs_hz`` inside a piece).
    fs_hz : sampling rate, Hz.
    params : window parameters.
    piece : optional (n,) integer labels of continuous pieces; a window never spans two pieces.
        A time step above 1.5 sample intervals also starts a new piece.
    boundaries_s : optional times, s (e.g. labelled segment starts and ends); a window never
        spans one of them.

    Returns
    -------
    DataFrame with columns window_start_s (s, time of the first sample), window_end_s (s, time
    of the last sample + 1/fs), i0 (first sample index), i1 (one past the last sample index).
    """
    fs = _check_fs(fs_hz)
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t_s must be one-dimensional, got shape {t.shape}")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise DataError("sample times t_s are not strictly increasing: repair (sort, drop duplicates) before windowing")
    if not np.all(np.isfinite(t)):
        raise DataError("sample times t_s contain NaN or infinite values")
    if piece is not None:
        piece = np.asarray(piece)
        if piece.shape != t.shape:
            raise ValueError(f"piece must have the shape of t_s {t.shape}, got {piece.shape}")
    n_full = int(round(params.window_s * fs))
    hop = max(1.0, params.window_s * (1.0 - params.overlap_fraction) * fs)  # samples, may be fractional
    n_min = int(np.ceil(params.min_window_s * fs - 1e-9))
    n_min = max(n_min, 2)
    rows: list[tuple[int, int]] = []
    for a, b in _spans(t, fs, piece, boundaries_s):
        length = b - a
        last_end = a
        k = 0
        start = a
        while start + n_full <= b:
            rows.append((start, start + n_full))
            last_end = start + n_full
            k += 1
            start = a + int(np.floor(k * hop + 0.5))  # no drift of the hop for fractional hops
        if length < n_full:
            if length >= n_min:
                rows.append((a, b))
        elif b - last_end >= n_min:
            rows.append((last_end, b))
    if not rows:
        return pd.DataFrame({"window_start_s": pd.Series(dtype=float), "window_end_s": pd.Series(dtype=float),
                             "i0": pd.Series(dtype=np.int64), "i1": pd.Series(dtype=np.int64)})
    idx = np.array(sorted(rows), dtype=np.int64)
    return pd.DataFrame(
        {
            "window_start_s": t[idx[:, 0]],
            "window_end_s": t[idx[:, 1] - 1] + 1.0 / fs,
            "i0": idx[:, 0],
            "i1": idx[:, 1],
        }
    )


def _nfft(n: int, fs: float, resolution_hz: float) -> int:
    need = max(n, int(np.ceil(fs / resolution_hz)))
    return int(2 ** int(np.ceil(np.log2(need))))


def _psd_rows(X: np.ndarray, fs_hz: float, nfft: int) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD of every row of X (m, n) of finite samples, linearly detrended, Hann-windowed,
    zero-padded to ``nfft`` (>= n): U in, U²/Hz out, with Σ P Δf = Σ (x_d w)² / Σ w² (x_d the
    detrended row, w the window); f (nfft//2 + 1,) Hz."""
    m, n = X.shape
    k = np.arange(n, dtype=float)
    if n >= 2:
        slope, icpt = np.polyfit(k, X.T, 1)  # one least-squares solve for all rows
        Xd = X - (slope[:, None] * k + icpt[:, None])
    else:
        Xd = X - X.mean(axis=1, keepdims=True)
    w = np.hanning(n) if n > 2 else np.ones(n)
    sw2 = float(np.sum(w * w))
    F = np.fft.rfft(Xd * w, nfft, axis=1)
    P = (np.abs(F) ** 2) / (fs_hz * sw2)
    P[:, 1:] *= 2.0
    if nfft % 2 == 0:
        P[:, -1] /= 2.0
    return np.fft.rfftfreq(nfft, 1.0 / fs_hz), P


def _peak_rows(f: np.ndarray, P: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """The peak of every row of P (m, len(f)) in [lo, hi] Hz: the maximum bin refined with a parabola
    on log power; peak frequency (Hz, NaN if none) and bin (-1)."""
    m = np.flatnonzero((f >= lo) & (f <= hi))
    rows = np.arange(P.shape[0])
    if m.size == 0:
        return np.full(P.shape[0], np.nan), np.full(P.shape[0], -1)
    k = m[np.argmax(P[:, m], axis=1)]
    fk = f[k].astype(float)
    inner = (k > 0) & (k < P.shape[1] - 1)
    kk = np.clip(k, 1, P.shape[1] - 2)
    pa, pb, pc = P[rows, kk - 1], P[rows, kk], P[rows, kk + 1]
    ok = inner & (pa > 0) & (pb > 0) & (pc > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b, c = np.log(pa), np.log(pb), np.log(pc)
        den = a - 2 * b + c
        use = ok & (den < 0)
        delta = np.where(use, 0.5 * (a - c) / np.where(use, den, -1.0), 0.0)
    fk = np.where(use, fk + np.clip(delta, -0.5, 0.5) * float(f[1] - f[0]), fk)
    return fk, k


def _band_rows(f: np.ndarray, P: np.ndarray, lo, hi, df: float) -> np.ndarray:
    """The power of every row in a band: Σ P[f in [lo, hi)] · df; lo, hi scalars or (m,) arrays."""
    lo = np.broadcast_to(np.asarray(lo, float), (P.shape[0],))
    hi = np.broadcast_to(np.asarray(hi, float), (P.shape[0],))
    mask = (f >= lo[:, None]) & (f < hi[:, None])
    return np.sum(np.where(mask, P, 0.0), axis=1) * df


def _fill_nan_rows(X: np.ndarray) -> np.ndarray:
    """X (m, n) with each row's invalid (non-finite) samples interpolated linearly from its finite
    ones (held at the ends); every row needs a finite sample."""
    bad = ~np.isfinite(X)
    if not bad.any():
        return X
    X = X.copy()
    idx = np.arange(X.shape[1])
    for r in np.flatnonzero(bad.any(axis=1)):
        ok = ~bad[r]
        X[r] = np.interp(idx, idx[ok], X[r, ok])
    return X


def _acc_features_rows(X: np.ndarray, fs: float, params: WindowParams) -> dict[str, np.ndarray]:
    """The acceleration features of 4.2 of every row (a window) of X (m, n), m/s², vectorised over
    rows. Invalid (NaN) samples: the variance, standard deviation and range are those of a row's
    finite samples, the spectral features those of the row with its invalid samples interpolated."""
    m, n = X.shape
    out: dict[str, np.ndarray] = {}
    if np.isfinite(X).all():
        var = np.var(X, axis=1, ddof=1) if n > 1 else np.full(m, np.nan)
        out["acc_range_ms2"] = X.max(axis=1) - X.min(axis=1)
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            var = np.nanvar(X, axis=1, ddof=1)
        out["acc_range_ms2"] = np.nanmax(X, axis=1) - np.nanmin(X, axis=1)
        X = _fill_nan_rows(X)
    out["acc_var_m2s4"] = var
    out["acc_std_ms2"] = np.sqrt(var)
    nfft = _nfft(n, fs, params.fft_resolution_hz)
    f, P = _psd_rows(X, fs, nfft)
    df = fs / nfft
    lo, hi = params.peak_search_hz
    hi = min(hi, fs / 2.0)
    fpk, k = _peak_rows(f, P, lo, hi)
    out["peak_freq_hz"] = fpk
    w = np.hanning(n) if n > 2 else np.ones(n)
    has = k >= 0
    rows = np.arange(m)
    kk = np.where(has, k, 0)
    XW = np.fft.rfft((X - X.mean(axis=1, keepdims=True)) * w, nfft, axis=1)
    out["peak_amp_ms2"] = np.where(has, 2.0 * np.abs(XW[rows, kk]) / np.sum(w), np.nan)
    h = params.peak_halfwidth_hz
    pk_db = 10 * np.log10(np.maximum(P[rows, kk], 1e-300))
    side = np.stack([_interp_rows(fpk - h, f, P), _interp_rows(fpk + h, f, P)], axis=1)
    side_db = 10 * np.log10(np.maximum(side, 1e-300))
    out["peak_slope_db_hz"] = np.where(has, (pk_db - side_db.mean(axis=1)) / h, np.nan)
    # change of the peak frequency over sub-frames (np.array_split's sizes, equal for every row)
    bounds = np.cumsum([0] + [len(a) for a in np.array_split(np.arange(n), params.n_subframes)])
    peaks = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b - a >= 4:
            fs_, ps_ = _psd_rows(X[:, a:b], fs, _nfft(b - a, fs, params.fft_resolution_hz))
            peaks.append(_peak_rows(fs_, ps_, lo, hi)[0])
    if peaks:
        fsub = np.stack(peaks, axis=1)
        fin = np.isfinite(fsub)
        big = np.where(fin, fsub, -np.inf).max(axis=1)
        small = np.where(fin, fsub, np.inf).min(axis=1)
        out["peak_freq_change_hz"] = np.where(fin.sum(axis=1) >= 2, big - small, np.nan)
    else:
        out["peak_freq_change_hz"] = np.full(m, np.nan)
    e = params.band_edges_hz
    for i in range(4):
        out[f"band{i + 1}_power_m2s4"] = _band_rows(f, P, e[i], e[i + 1], df)
    fin_pk = np.isfinite(fpk)
    fpk0 = np.where(fin_pk, fpk, 0.0)
    out["peak_band_power_m2s4"] = np.where(fin_pk, _band_rows(f, P, fpk0 - h, fpk0 + h + 1e-12, df), np.nan)
    total = _band_rows(f, P, lo, hi + 1e-12, df)
    near_in = np.where(fin_pk, _band_rows(f, P, np.maximum(fpk0 - h, lo), np.minimum(fpk0 + h, hi) + 1e-12, df),
                       np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        out["peak_power_fraction"] = np.where(total > 0, near_in / total, np.nan)
    return out


def _interp_rows(x: np.ndarray, f: np.ndarray, P: np.ndarray) -> np.ndarray:
    """np.interp(x[r], f, P[r]) for every row r (f increasing; held at the ends)."""
    j = np.clip(np.searchsorted(f, x, side="right") - 1, 0, f.size - 2)
    rows = np.arange(P.shape[0])
    with np.errstate(invalid="ignore"):
        slope = (P[rows, j + 1] - P[rows, j]) / (f[j + 1] - f[j])
        v = slope * (x - f[j]) + P[rows, j]
    v = np.where(x <= f[0], P[:, 0], v)
    return np.where(x >= f[-1], P[:, -1], v)


def _gyro_features_rows(G: np.ndarray) -> dict[str, np.ndarray]:
    """Mean, standard deviation and range of the finite samples of every row (a window) of the
    gyro norm G (m, n), rad/s; NaN for a row with fewer than 2 finite samples."""
    fin = np.isfinite(G)
    cnt = fin.sum(axis=1)
    mean = np.where(fin, G, 0.0).sum(axis=1) / np.maximum(cnt, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        std = np.sqrt(np.where(fin, (G - mean[:, None]) ** 2, 0.0).sum(axis=1) / (cnt - 1))
    rng = np.where(fin, G, -np.inf).max(axis=1) - np.where(fin, G, np.inf).min(axis=1)
    ok = cnt >= 2
    return {"gyro_mean_rads": np.where(ok, mean, np.nan), "gyro_std_rads": np.where(ok, std, np.nan),
            "gyro_range_rads": np.where(ok, rng, np.nan)}


def window_features(
    t_s: np.ndarray,
    norm: np.ndarray,
    fs_hz: float,
    params: WindowParams = WindowParams(),
    gyro_norm: np.ndarray | None = None,
    piece: np.ndarray | None = None,
    boundaries_s: np.ndarray | None = None,
) -> pd.DataFrame:
    """Features of chapter 4.2 for every window of a recording.

    Parameters
    ----------
    t_s : (n,) sample times, s (uniform at ``fs_hz`` inside each piece).
    norm : (n,) acceleration norm, m/s² (eq. 6); NaN marks an invalid sample.
    fs_hz : sampling rate, Hz.
    params : window and spectrum parameters.
    gyro_norm : optional (n,) gyro norm, rad/s; gyro columns are NaN without it.
    piece : optional (n,) integer continuous-piece labels (see :func:`make_windows`).
    boundaries_s : optional times, s, that windows must not span (labelled segment edges).

    Returns
    -------
    DataFrame with window_start_s, window_end_s (s), n_samples, and the columns of
    :data:`FEATURES` (units in the module docstring). Windows with less than
    ``min_valid_fraction`` finite samples are dropped.
    """
    fs = _check_fs(fs_hz)
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(norm, dtype=float)
    if x.shape != t.shape:
        raise ValueError(f"norm must have the shape of t_s {t.shape}, got {x.shape}")
    g = None
    if gyro_norm is not None:
        g = np.asarray(gyro_norm, dtype=float)
        if g.shape != t.shape:
            raise ValueError(f"gyro_norm must have the shape of t_s {t.shape}, got {g.shape}")
    win = make_windows(t, fs, params, piece=piece, boundaries_s=boundaries_s)
    cols = ["window_start_s", "window_end_s", "n_samples", *FEATURES]
    i0 = win["i0"].to_numpy(np.int64)
    i1 = win["i1"].to_numpy(np.int64)
    finite = np.isfinite(x)
    csum = np.concatenate([[0], np.cumsum(finite, dtype=np.int64)])
    n_fin = csum[i1] - csum[i0]  # finite samples of each window
    length = i1 - i0
    keep = (n_fin >= params.min_valid_fraction * length) & (n_fin >= 4)
    if not keep.any():
        return pd.DataFrame({c: pd.Series(dtype=np.int64 if c == "n_samples" else float) for c in cols})
    out = pd.DataFrame({"window_start_s": win["window_start_s"].to_numpy()[keep],
                        "window_end_s": win["window_end_s"].to_numpy()[keep],
                        "n_samples": length[keep].astype(int)})
    feats = {c: np.full(int(keep.sum()), np.nan) for c in FEATURES}
    j_all = np.flatnonzero(keep)
    whole = n_fin[j_all] == length[j_all]
    # the windows of one length, all at once (the features of 4.2 are row-wise); those with invalid
    # samples apart, so that a batch without one takes the plain path of _acc_features_rows
    for n in np.unique(length[j_all]):
        for group in (whole, ~whole):
            sel = np.flatnonzero(group & (length[j_all] == n))
            for c0 in range(0, sel.size, 4096):  # bounded memory: (4096, nfft) spectra at a time
                part = sel[c0:c0 + 4096]
                idx = i0[j_all[part], None] + np.arange(n)
                rows = _acc_features_rows(x[idx], fs, params)
                if g is not None:
                    rows.update(_gyro_features_rows(g[idx]))
                for name, values in rows.items():
                    feats[name][part] = values
    for c in FEATURES:
        out[c] = feats[c]
    return out[cols]


def label_windows(
    windows: pd.DataFrame,
    segments: pd.DataFrame | None,
    default_label: str | None,
    tolerance_s: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Labels of windows from labelled segments, marking windows that straddle two labels.

    Parameters
    ----------
    windows : DataFrame with window_start_s, window_end_s (s).
    segments : DataFrame with start_s, end_s (s) and label; may be None or empty. Time not covered
        by any segment carries ``default_label``.
    default_label : label of uncovered time (the recording's ``activity``), or None when unknown.
    tolerance_s : overlaps shorter than this (s) are ignored: touching windows and segments, and
        the up-to-one-sample overhang of a window end (last sample + 1/fs) past a segment end;
        the default is about one sample at 20–25 Hz.

    Returns
    -------
    label : (m,) object array, the single label that covers the whole window, None when the window
        is unlabelled or straddles two labels (a labelled and an unknown part counts as two).
    straddles : (m,) bool, True when the window covers more than one label; never guessed.
    """
    m = len(windows)
    label = np.empty(m, dtype=object)
    straddles = np.zeros(m, dtype=bool)
    default = None if default_label is None or (isinstance(default_label, float) and np.isnan(default_label)) else default_label
    if segments is None or len(segments) == 0:
        label[:] = default
        return label, straddles
    seg = segments[["start_s", "end_s", "label"]].copy()
    seg = seg.sort_values("start_s").reset_index(drop=True)
    s0 = seg["start_s"].to_numpy(float)
    s1 = seg["end_s"].to_numpy(float)
    lab = [None if (v is None or (isinstance(v, float) and np.isnan(v))) else v for v in seg["label"]]
    for j, (ws, we) in enumerate(zip(windows["window_start_s"].to_numpy(float), windows["window_end_s"].to_numpy(float), strict=True)):
        labels: set = set()
        ov = np.minimum(s1, we) - np.maximum(s0, ws)
        hit = np.flatnonzero(ov > tolerance_s)
        for i in hit:
            labels.add(lab[i])
        # time in the window not covered by any segment carries the default label
        covered = 0.0
        if hit.size:
            iv = sorted((max(s0[i], ws), min(s1[i], we)) for i in hit)
            cur_a, cur_b = iv[0]
            for a, b in iv[1:]:
                if a <= cur_b:
                    cur_b = max(cur_b, b)
                else:
                    covered += cur_b - cur_a
                    cur_a, cur_b = a, b
            covered += cur_b - cur_a
        if (we - ws) - covered > tolerance_s:
            labels.add(default)
        if len(labels) == 1:
            label[j] = next(iter(labels))
        else:
            label[j] = None
            straddles[j] = True
    return label, straddles


def recording_window_features(
    t_s: np.ndarray,
    norm: np.ndarray,
    fs_hz: float,
    params: WindowParams = WindowParams(),
    gyro_norm: np.ndarray | None = None,
    piece: np.ndarray | None = None,
    segments: pd.DataFrame | None = None,
    activity: str | None = None,
) -> pd.DataFrame:
    """Windows, features and labels of one recording: the rows of the ``window_features`` table.

    Windows restart at the labelled segments' start and end times (so a short labelled stretch
    gets windows of its own), never span two pieces, and are labelled by :func:`label_windows`
    with the recording's ``activity`` for time outside the segments.

    Parameters
    ----------
    t_s, norm, fs_hz, params, gyro_norm, piece : as :func:`window_features` (s, m/s², Hz, rad/s).
    segments : optional DataFrame with start_s, end_s (s, recording clock) and label.
    activity : label of the whole recording (time outside segments), or None.

    Returns
    -------
    DataFrame: window_start_s, window_end_s, n_samples, the :data:`FEATURES` columns, label
    (None = unlabelled or straddling) and straddles (bool).
    """
    boundaries = None
    if segments is not None and len(segments):
        boundaries = np.unique(np.r_[segments["start_s"].to_numpy(float), segments["end_s"].to_numpy(float)])
    wf = window_features(t_s, norm, fs_hz, params, gyro_norm=gyro_norm, piece=piece, boundaries_s=boundaries)
    label, straddles = label_windows(wf, segments, activity, tolerance_s=1.0 / float(fs_hz))
    wf["label"] = label
    wf["straddles"] = straddles
    return wf
