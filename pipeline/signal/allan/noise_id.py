"""Power-law noise identification of rate data (Riley & Greenhall 2004, lag-1 autocorrelation).

Per tau, the lag-1 autocorrelation of the cluster averages gives a continuous estimate p of the
noise type alpha (S_y ~ f^alpha) and its standard error. Across the taus of one curve
(`noise_types`) the identification is kept stable where clusters are few, as Riley and Greenhall
recommend: a change of type needs evidence beyond the estimate's own scatter, and where too few
clusters remain for the lag-1 test the last reliable type is carried, unless the slope of the
curve over the whole span from the last identified tau says the noise is redder. A one-point
slope never chooses the type.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

_NOISE_ID_MAX_POINTS = 1 << 15  # lag-1 noise identification uses at most this many cluster averages
# (se of the estimate 2 / sqrt(2^15) = 0.011, far below the 0.5 that separates two types)
#: A change of noise type between neighbouring taus needs |p - alpha_prev| > max(0.5, Z * se(p)).
NOISE_CHANGE_Z = 2.0


def _lag1(x: np.ndarray) -> float:
    xc = x - x.mean()
    den = float(np.einsum("i,i->", xc, xc))  # einsum: not a threaded BLAS call
    if den <= 0.0:
        return 0.0
    return float(np.einsum("i,i->", xc[:-1], xc[1:])) / den


def lag1_estimate(cluster_means: np.ndarray, dmax: int = 2) -> tuple[float, float]:
    """Continuous noise-type estimate p = -2 (delta + d) of cluster averages, and its standard error.

    Riley & Greenhall (2004) for frequency (rate) data: remove a linear trend, difference until
    the lag-1 autocorrelation r1 gives delta = r1 / (1 + r1) < 0.25, p = -2 (delta + d). The
    standard error uses se(r1) = 1 / sqrt(k) of the k values the last r1 was taken on:
    se(p) = 2 se(r1) / (1 + r1)^2 [-].

    Parameters
    ----------
    cluster_means : (k,) array
        Averages over tau of the rate samples [any unit], k >= 8.
    dmax : int
        Most differencing steps (2 for the Allan variance).

    Returns
    -------
    (p, se) : (float, float)
        p in about -2.5 ... 2.5 (alpha is its rounding), se [-].
    """
    z = np.asarray(cluster_means, dtype=np.float64)
    t = np.arange(z.size, dtype=np.float64)
    t -= t.mean()
    zc = z - z.mean()
    z = zc - t * (np.einsum("i,i->", t, zc) / np.einsum("i,i->", t, t))  # linear detrend
    d = 0
    while True:
        r1 = _lag1(z)
        delta = r1 / (1.0 + r1) if r1 > -1.0 else -1.0
        if delta < 0.25 or d >= dmax or z.size < 4:
            se = 2.0 / math.sqrt(max(z.size, 1)) / max(1.0 + r1, 1e-3) ** 2
            return -2.0 * (delta + d), float(se)
        z = np.diff(z)
        d += 1


def noise_id_lag1(cluster_means: np.ndarray, dmax: int = 2) -> int:
    """Power-law noise type alpha of cluster averages by lag-1 autocorrelation (`lag1_estimate`).

    Returns
    -------
    int
        alpha rounded to an integer in -2 ... 2.
    """
    p, _ = lag1_estimate(cluster_means, dmax)
    return int(min(2, max(-2, round(p))))


def _local_slope_type(t: np.ndarray, d: np.ndarray, e: np.ndarray, i: int) -> tuple[float, float]:
    """Noise type p = -2 mu - 1 of the curve's slope mu between the neighbours of point i [-], and
    its standard error from their EDFs e [-] (log sigma has variance about 1 / (2 EDF));
    (nan, nan) at the ends or without finite neighbours. t [s], d [any unit]."""
    if i <= 0 or i >= t.size - 1:
        return float("nan"), float("nan")
    a, b = i - 1, i + 1
    if not (d[a] > 0 and d[b] > 0 and e[a] > 0 and e[b] > 0 and np.isfinite(e[a]) and np.isfinite(e[b])):
        return float("nan"), float("nan")
    span = math.log(t[b] / t[a])
    p = -2.0 * math.log(d[b] / d[a]) / span - 1.0
    return p, 2.0 * math.sqrt(0.5 / e[a] + 0.5 / e[b]) / span


def noise_types(est: np.ndarray, se: np.ndarray, taus: np.ndarray, dev: np.ndarray,
                edf_for: Callable[[np.ndarray, np.ndarray], np.ndarray], fallback: int = 0,
                z: float = NOISE_CHANGE_Z) -> tuple[np.ndarray, np.ndarray]:
    """Noise type alpha of every tau of one curve, stable where clusters are few.

    Parameters
    ----------
    est, se : (n,) arrays
        `lag1_estimate` per tau (ascending taus), NaN where too few clusters for the lag-1 test.
    taus : (n,) array
        Averaging times [s], ascending.
    dev : (n,) array
        Allan deviation [any unit].
    edf_for : callable
        (alpha array, index array) -> EDF of the curve's points at those indices (for the span
        slope's uncertainty).
    fallback : int
        Type used when no tau has enough clusters.
    z : float
        Evidence needed for a change of type, in standard errors [-].

    Returns
    -------
    alpha : (n,) int array
        Power-law noise type per tau, -2 ... 2.
    source : (n,) str array
        ``"lag1"`` (identified), ``"held"`` (lag-1 estimate within its scatter of the previous
        type, previous type kept), ``"carried"`` (too few clusters: last identified type),
        ``"span slope"`` (too few clusters, the slope since the last identified tau is redder),
        ``"slope"`` (the local slope over the neighbouring taus contradicts the lag-1 type beyond
        both estimates' scatter: the type of that slope, `_local_slope_type`).
    """
    est = np.asarray(est, dtype=float)
    n = est.size
    alpha = np.zeros(n, dtype=np.int64)
    source = np.full(n, "lag1", dtype=object)
    prev: int | None = None
    i0 = -1
    t = np.asarray(taus, dtype=float)
    d = np.asarray(dev, dtype=float)
    # the EDF of each point under its provisional lag-1 type: for the uncertainty of the local slope
    provisional = np.where(np.isfinite(est), np.clip(np.round(np.nan_to_num(est)), -2, 2), fallback).astype(np.int64)
    e_prov = np.asarray(edf_for(provisional, np.arange(n)), dtype=float) if n else np.zeros(0)
    for i in range(n):
        if not np.isfinite(est[i]):
            continue
        a = int(min(2, max(-2, round(est[i]))))
        if prev is not None and a != prev and abs(est[i] - prev) <= max(0.5, z * float(se[i])):
            a = prev
            source[i] = "held"
        p_s, se_s = _local_slope_type(t, d, e_prov, i)
        # the curve's own slope over the two neighbouring taus contradicts the lag-1 type: more
        # than a whole type away (neither that type alone nor mixed with a neighbouring one gives
        # the slope) and beyond both estimates' scatter. Lag-1 on cluster averages also sees power
        # below the Allan filter's band (a slow wander under a flicker floor read -2 on a flat
        # curve). The slope's type then, among those a slope tells apart (-2, -1, 0).
        if np.isfinite(p_s) and -2.5 <= p_s <= 0.5 and abs(p_s - a) > 1.0 and \
                abs(est[i] - p_s) > z * math.hypot(float(se[i]), se_s):
            a = int(round(p_s))
            source[i] = "slope"
        alpha[i], prev, i0 = a, a, i
    carried = np.flatnonzero(~np.isfinite(est))
    if carried.size == 0:
        return alpha, source
    a_c = fallback if prev is None else prev
    alpha[carried] = a_c
    source[carried] = "carried"
    ref = max(i0, 0)
    e = np.full(n, np.nan)
    e[carried] = np.asarray(edf_for(alpha, carried), dtype=float)
    if ref not in set(carried.tolist()):
        e[ref] = float(np.asarray(edf_for(alpha, np.array([ref])), dtype=float)[0])
    for i in map(int, carried):
        if i == ref or not (d[i] > 0 and d[ref] > 0 and e[i] > 0 and e[ref] > 0):
            continue
        span = math.log(t[i] / t[ref])
        p = -2.0 * math.log(d[i] / d[ref]) / span - 1.0  # alpha = -2 slope - 1 (mu = -alpha - 1)
        se_p = 2.0 * math.sqrt(0.5 / e[i] + 0.5 / e[ref]) / span
        if p < a_c - max(0.5, z * se_p):
            alpha[i] = int(max(-2, min(a_c - 1, round(p))))
            source[i] = "span slope"
    return alpha, source
