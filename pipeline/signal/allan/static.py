"""Long static stretches of a recording, for an Allan analysis of a non-static recording."""
from __future__ import annotations

from typing import Optional

import numpy as np

from pipeline.errors import DataError
from pipeline.signal import floats
from pipeline.signal.allan.params import AllanParams


def find_static_intervals(t_s: np.ndarray, acc: np.ndarray, gyro: Optional[np.ndarray] = None,
                          min_duration_s: Optional[float] = None,
                          params: AllanParams = AllanParams()) -> list[tuple[float, float]]:
    """Long static stretches of a recording, for an Allan analysis of a non-static recording.

    A window of ``params.static_window_s`` is static when the standard deviation of the
    acceleration norm is <= the acceleration threshold and (with a gyro) that of each gyro axis is
    <= the gyro threshold; a threshold is ``static_*_std_*`` raised to ``static_noise_factor`` times
    the 10th percentile of the window standard deviations (the sensor's own noise at rest), capped
    at ``static_*_std_max_*``; consecutive static windows without a time gap longer than
    ``static_max_gap_factor`` median sample periods are merged; stretches shorter than
    ``min_duration_s`` (default ``params.static_min_duration_s``) are dropped.

    Parameters
    ----------
    t_s : (n,) array
        Time stamps [s], increasing.
    acc : (n, 3) array
        Acceleration [m/s^2].
    gyro : (n, 3) array or None
        Angular rate [rad/s].

    Returns
    -------
    list of (start_s, end_s)
        On the recording's clock [s]; end is the time of the last sample of the stretch.
    """
    min_d = params.static_min_duration_s if min_duration_s is None else float(min_duration_s)
    if not min_d > 0:
        raise ValueError(f"min_duration_s must be > 0, got {min_duration_s}")
    t = np.asarray(t_s, dtype=float)
    a = floats(acc)  # float32 samples stay float32; each block of windows is taken in float64
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] != t.size:
        raise DataError(f"acc must be (n, 3) with n = len(t_s) = {t.size}, got {a.shape}")
    if t.size < 3:
        return []
    if np.any(np.diff(t) <= 0):
        raise DataError("t_s must be strictly increasing for static-interval detection")
    dt = float(np.median(np.diff(t)))
    w = max(int(round(params.static_window_s / dt)), 2)
    nw = t.size // w
    if nw == 0:
        return []
    sl = slice(0, nw * w)
    def threshold(stds: np.ndarray, floor: float, cap: float) -> float:
        fin = stds[np.isfinite(stds)]
        q10 = float(np.percentile(fin, 10)) if fin.size else 0.0
        return min(max(floor, params.static_noise_factor * q10), cap)

    g = floats(gyro) if gyro is not None else None
    if g is not None and np.all(np.isnan(g)):
        g = None
    sa, fin, gs = _window_stats(a, g, w, nw)
    ok = sa <= threshold(sa, params.static_acc_std_ms2, params.static_acc_std_max_ms2)
    ok &= fin
    if gs is not None:
        thr = threshold(gs.ravel(), params.static_gyro_std_rad_s, params.static_gyro_std_max_rad_s)
        ok &= np.all(gs <= thr, axis=1)
    tw = t[sl].reshape(nw, w)
    gap_in = np.max(np.diff(tw, axis=1), axis=1) > params.static_max_gap_factor * dt
    ok &= ~gap_in
    return _stretches(ok, tw, params.static_max_gap_factor * dt, min_d)


def moving_fraction(t_s: np.ndarray, acc: np.ndarray, params: AllanParams = AllanParams()) -> tuple[float, float]:
    """(fraction of the ``params.static_window_s`` windows that move, start of the first such window [s]).

    A window moves when the standard deviation of its acceleration norm exceeds
    ``params.static_acc_std_max_ms2`` [m/s²], the level above which :func:`find_static_intervals`
    never calls a window static (walking is far above it). t_s (n,) s increasing; acc (n, 3) m/s².
    A recording declared static whose fraction is well above zero was not at rest.
    """
    t = np.asarray(t_s, dtype=float)
    if t.size < 3:
        return 0.0, float("nan")
    w = max(int(round(params.static_window_s / float(np.median(np.diff(t))))), 2)
    nw = t.size // w
    if nw == 0:
        return 0.0, float("nan")
    moving = _window_stats(floats(acc), None, w, nw)[0] > params.static_acc_std_max_ms2
    first = float(t[int(np.argmax(moving)) * w]) if moving.any() else float("nan")
    return float(moving.mean()), first


def _window_stats(a: np.ndarray, g: np.ndarray | None, w: int, nw: int):
    """Per window of ``w`` samples (``nw`` windows): std of the acc norm (m/s²), all finite (bool),
    std of each gyro axis ((nw, 3) rad/s, or None without ``g``); a block of windows at a time
    (no full-length float64 temporaries)."""
    sa = np.empty(nw)
    fin = np.empty(nw, bool)
    gs = np.empty((nw, 3)) if g is not None else None
    step = max(1, (1 << 20) // w)
    for i0 in range(0, nw, step):
        i1 = min(nw, i0 + step)
        rows = slice(i0 * w, i1 * w)
        norm = np.sqrt(np.sum(a[rows].astype(float) ** 2, axis=1)).reshape(i1 - i0, w)
        sa[i0:i1] = np.nanstd(norm, axis=1)
        fin[i0:i1] = np.all(np.isfinite(norm), axis=1)
        if g is not None:
            assert gs is not None
            gb = g[rows].astype(float)
            gs[i0:i1] = np.nanstd(gb.reshape(i1 - i0, w, 3), axis=1)
            fin[i0:i1] &= np.all(np.isfinite(gb).reshape(i1 - i0, w * 3), axis=1)
    return sa, fin, gs


def _stretches(ok: np.ndarray, tw: np.ndarray, max_gap_s: float, min_d: float) -> list[tuple[float, float]]:
    """Runs of consecutive ``ok`` windows (times ``tw`` (nw, w) s) joined across gaps up to
    ``max_gap_s`` s, as (start, end) s, those at least ``min_d`` s long."""
    nw = ok.size
    out: list[tuple[float, float]] = []
    start = None
    for i in range(nw):
        joined = start is not None and ok[i] and (tw[i, 0] - tw[i - 1, -1]) <= max_gap_s
        if ok[i] and start is None:
            start = i
        elif start is not None and not joined:
            if tw[i - 1, -1] - tw[start, 0] >= min_d:
                out.append((float(tw[start, 0]), float(tw[i - 1, -1])))
            start = i if ok[i] else None
    if start is not None and tw[nw - 1, -1] - tw[start, 0] >= min_d:
        out.append((float(tw[start, 0]), float(tw[nw - 1, -1])))
    return out
