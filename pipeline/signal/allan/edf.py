"""Equivalent degrees of freedom of the Allan variance (Greenhall & Riley 2003) and chi-squared intervals."""
from __future__ import annotations

import numpy as np
import scipy.optimize
import scipy.special
import scipy.stats

from pipeline.signal.allan.params import ONE_SIGMA, _check_confidence


def _sw(t: np.ndarray, alpha: int) -> np.ndarray:
    """Greenhall's generalised autocovariance sw(t) for integer alpha (2003, eq. 7)."""
    t = np.abs(np.asarray(t, dtype=np.float64))
    if alpha == 2:
        return -t
    if alpha == 0:
        return t**3
    if alpha == -2:
        return -(t**5)
    if alpha == -4:
        return t**7
    if alpha not in (1, -1, -3):
        raise ValueError(f"noise type alpha must be an integer in -4 ... 2, got {alpha}")
    with np.errstate(divide="ignore", invalid="ignore"):
        lg = np.log(np.where(t > 0, t, 1.0))  # t^k log t -> 0 at t = 0
    if alpha == 1:
        return t**2 * lg
    if alpha == -1:
        return -(t**4) * lg
    return t**6 * lg


def _sx(t: np.ndarray, f: np.ndarray, alpha: int) -> np.ndarray:
    """Greenhall's sx(t) for filter factor f (f = inf: the limit sw(t, alpha + 2)); f broadcasts with t."""
    t = np.asarray(t, dtype=np.float64)
    f = np.broadcast_to(np.asarray(f, dtype=np.float64), np.broadcast_shapes(np.shape(t), np.shape(f)))
    fin = np.isfinite(f)
    if not fin.any():
        return _sw(np.broadcast_to(t, f.shape), alpha + 2)
    ff = np.where(fin, f, 1.0)
    out = ff * ff * (2.0 * _sw(t, alpha) - _sw(t - 1.0 / ff, alpha) - _sw(t + 1.0 / ff, alpha))
    if not fin.all():
        out = np.where(fin, out, _sw(np.broadcast_to(t, f.shape), alpha + 2))
    return out


def _sz(t: np.ndarray, f: np.ndarray, alpha: int) -> np.ndarray:
    # second difference (d = 2, Allan variance)
    return (6.0 * _sx(t, f, alpha) - 4.0 * _sx(t - 1.0, f, alpha) - 4.0 * _sx(t + 1.0, f, alpha)
            + _sx(t - 2.0, f, alpha) + _sx(t + 2.0, f, alpha))


def _basic_sum(jj: np.ndarray, mm: np.ndarray, ss: np.ndarray, f: np.ndarray, alpha: int) -> np.ndarray:
    """Greenhall's BasicSum (2003, eq. 10) for arrays of (J, M, S, F) of one alpha (J <= 100)."""
    jj, mm, ss, f = (np.asarray(v, dtype=np.float64) for v in (jj, mm, ss, f))
    jmax = int(jj.max(initial=1.0))
    j = np.arange(1, max(jmax, 2), dtype=np.float64)[None, :]
    first = _sz(np.zeros_like(jj), f, alpha) ** 2
    second = (1.0 - jj / mm) * _sz(jj / ss, f, alpha) ** 2
    terms = 2.0 * (1.0 - j / mm[:, None]) * _sz(j / ss[:, None], f[:, None], alpha) ** 2
    third = np.sum(np.where(j < jj[:, None], terms, 0.0), axis=1)
    return first + second + third


# Greenhall & Riley 2003, Tables 2 and 3, column d = 2 (Allan variance), rows alpha = 2 ... -2
_G_TABLE2 = {2: (35.0 / 18.0, 1.0), 1: (790.0, 410.0), 0: (2.0 / 3.0, 1.0 / 3.0),
             -1: (0.852, 0.375), -2: (1.079, 0.368)}
_G_TABLE3_ALPHA1 = (15.23, 12.0)


def edf_greenhall(alpha: int, m: int, n_samples: int, overlapping: bool = True) -> float:
    """Equivalent degrees of freedom of the Allan variance (Greenhall & Riley 2003), one tau.

    Parameters
    ----------
    alpha : int
        Power-law noise type of the rate data, -2 ... 2.
    m : int
        Averaging factor, tau = m / rate [samples].
    n_samples : int
        Number of rate samples (phase points = n_samples + 1).
    overlapping : bool
        Overlapping estimator (stride 1) or the non-overlapping one of eq. 1 (stride m).

    Returns
    -------
    float
        EDF (>= 1), NaN when fewer than 2m + 1 phase points.
    """
    return float(edf_greenhall_array(np.array([alpha]), np.array([m]), n_samples, overlapping)[0])


def edf_greenhall_array(alpha: np.ndarray, m: np.ndarray, n_samples: int, overlapping: bool = True) -> np.ndarray:
    """`edf_greenhall` for arrays of noise types and averaging factors (one record), vectorised.

    Parameters
    ----------
    alpha : (k,) int array
        Noise types, -2 ... 2.
    m : (k,) int array
        Averaging factors [samples].
    n_samples : int
        Rate samples in the record.
    overlapping : bool
        Overlapping or non-overlapping estimator.

    Returns
    -------
    (k,) float array
        EDF per point (>= 1), NaN where fewer than 2m + 1 phase points.
    """
    alpha = np.asarray(alpha, dtype=np.int64).ravel()
    mf = np.asarray(m, dtype=np.float64).ravel()
    if alpha.size != mf.size:
        raise ValueError(f"alpha and m must have one length, got {alpha.size} and {mf.size}")
    bad = sorted(set(int(a) for a in np.unique(alpha)) - set(_G_TABLE2))
    if bad:
        raise ValueError(f"alpha must be an integer in -2 ... 2 for the Allan variance, got {bad[0]}")
    d, jmax = 2, 100
    n_phase = float(n_samples) + 1.0
    out = np.full(mf.size, np.nan)
    s = mf if overlapping else np.ones_like(mf)
    length = 1.0 + mf * d  # m / f + m d with f = m (unmodified variance)
    ok = n_phase >= length
    mm = np.where(ok, 1.0 + np.floor(s * (n_phase - np.where(ok, length, 0.0)) / mf), 1.0)
    jj = np.minimum(mm, (d + 1) * s)
    r = mm / s
    inv = np.full(mf.size, np.nan)
    for a in np.unique(alpha):
        a = int(a)
        sel = ok & (alpha == a)
        if not sel.any():
            continue
        if a == 2:
            a0 = scipy.special.binom(4 * d, 2 * d) / scipy.special.binom(2 * d, d) ** 2
            # Greenhall's K <= d case (fewer than ~3 independent terms) is approximated by the same
            # formula, clipped at 1 degree of freedom below.
            inv[sel] = (a0 - (d / 2.0) / np.maximum(r[sel], d + 1.0)) / mm[sel]
            continue
        a0, a1 = _G_TABLE2[a]
        small = sel & (jj <= jmax)
        table = sel & ~small & (r > d + 1)
        long_ = sel & ~small & ~table
        if small.any():
            # Greenhall's F' = m (for m (d + 1) <= Jmax) models phase read through a one-sample
            # filter; rate samples are exact averages over their interval, so their cumulative sum
            # is the phase sampled without one: F' = inf. Measured (3000 records of 16384 samples):
            # white noise at m = 1, 4, 16 has EDF 10583, 5660, 1622; F' = inf gives 10922, 5697,
            # 1526 (= NIST SP1065's white-FM formula), F' = m 12822, 5039, 1446.
            fp = np.full(int(small.sum()), np.inf) if a <= 0 else mf[small]
            inv[small] = _basic_sum(jj[small], mm[small], s[small], fp, a) / (
                _sz(np.zeros(fp.size), fp, a) ** 2 * mm[small])
        if table.any():
            if a <= 0:
                inv[table] = (a0 - a1 / r[table]) / r[table]
            else:
                b0, b1 = _G_TABLE3_ALPHA1
                inv[table] = (a0 - a1 / r[table]) / ((b0 + b1 * np.log(mf[table])) ** 2 * r[table])
        if long_.any():
            mp = jmax / r[long_]
            jv = np.full(mp.size, float(jmax))
            if a <= 0:
                fi = np.full(mp.size, np.inf)
                inv[long_] = _basic_sum(jv, jv, mp, fi, a) / (_sz(np.zeros(1), np.full(1, np.inf), a)[0] ** 2 * jmax)
            else:
                b0, b1 = _G_TABLE3_ALPHA1
                inv[long_] = _basic_sum(jv, jv, mp, mp, a) / ((b0 + b1 * np.log(mf[long_])) ** 2 * jmax)
    with np.errstate(divide="ignore"):
        out[ok] = np.where(inv[ok] > 0, np.maximum(1.0, 1.0 / inv[ok]), 1.0)
    return out


def chi2_interval(dev: np.ndarray, edf: np.ndarray, confidence: float = ONE_SIGMA) -> tuple[np.ndarray, np.ndarray]:
    """Confidence interval of a deviation from its EDF (NIST SP1065 eq. 45).

    sigma^2 * edf / chi2_{1-p/2} <= true sigma^2 <= sigma^2 * edf / chi2_{p/2}.

    Returns
    -------
    (lo, hi) : arrays in the unit of ``dev``.
    """
    _check_confidence(confidence)
    dev = np.asarray(dev, dtype=float)
    edf = np.asarray(edf, dtype=float)
    p_lo = (1.0 - confidence) / 2.0
    with np.errstate(invalid="ignore", divide="ignore"):
        c_hi = scipy.stats.chi2.ppf(1.0 - p_lo, edf)
        c_lo = scipy.stats.chi2.ppf(p_lo, edf)
        lo = dev * np.sqrt(edf / c_hi)
        hi = dev * np.sqrt(edf / c_lo)
    return lo, hi


def required_record_length_s(tau_s: float, rate: float, rel_accuracy: float = 0.1,
                             confidence: float = ONE_SIGMA, overlapping: bool = True) -> float:
    """Record length for a bias-instability estimate of a given relative accuracy.

    The smallest duration T for which the chi-squared confidence interval of the Allan deviation
    at ``tau_s`` (flicker noise, alpha = -1, Greenhall EDF) has half-width <= ``rel_accuracy``
    times the value: (hi - lo) / 2 <= rel_accuracy * sigma.

    Parameters
    ----------
    tau_s : float
        Averaging time of the flat-region minimum [s].
    rate : float
        Sample rate [Hz].
    rel_accuracy : float
        Relative half-width of the interval, in (0, 1) [fraction].
    confidence : float
        Confidence level of the interval.

    Returns
    -------
    float
        Required record length [s].
    """
    if not 0.0 < rel_accuracy < 1.0:
        raise ValueError(f"rel_accuracy must be in (0, 1), got {rel_accuracy}")
    if not (tau_s > 0 and rate > 0):
        raise ValueError(f"tau_s and rate must be > 0, got {tau_s}, {rate}")
    _check_confidence(confidence)
    m = max(int(round(tau_s * rate)), 1)

    def half_width(n: int) -> float:
        e = edf_greenhall(-1, m, n, overlapping)
        lo, hi = chi2_interval(np.array([1.0]), np.array([e]), confidence)
        return float(hi[0] - lo[0]) / 2.0

    lo_n, hi_n = 2 * m + 2, 4 * m + 4
    while half_width(hi_n) > rel_accuracy:
        lo_n, hi_n = hi_n, hi_n * 2
        if hi_n > 1e15:
            return float("inf")
    while hi_n - lo_n > max(1, lo_n // 1000):
        mid = (lo_n + hi_n) // 2
        if half_width(mid) > rel_accuracy:
            lo_n = mid
        else:
            hi_n = mid
    return hi_n / float(rate)
