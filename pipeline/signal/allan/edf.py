"""Equivalent degrees of freedom of the Allan variance (Greenhall & Riley 2003) and chi-squared intervals."""
from __future__ import annotations

import math

import numpy as np
import scipy.optimize
import scipy.special
import scipy.stats

from pipeline.signal.allan.params import ONE_SIGMA, _check_confidence


def _sw(t: np.ndarray, alpha: int) -> np.ndarray:
    """Greenhall's generalised autocovariance sw(t) for integer alpha (2003, eq. 7)."""
    t = np.abs(np.asarray(t, dtype=np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        lg = np.where(t > 0, np.log(np.where(t > 0, t, 1.0)), 0.0)
    if alpha == 2:
        return -t
    if alpha == 1:
        return t**2 * lg
    if alpha == 0:
        return t**3
    if alpha == -1:
        return -(t**4) * lg
    if alpha == -2:
        return -(t**5)
    if alpha == -3:
        return t**6 * lg
    if alpha == -4:
        return t**7
    raise ValueError(f"noise type alpha must be an integer in -4 ... 2, got {alpha}")


def _sx(t: np.ndarray, f: float, alpha: int) -> np.ndarray:
    if math.isinf(f):
        return _sw(t, alpha + 2)
    return f * f * (2.0 * _sw(t, alpha) - _sw(t - 1.0 / f, alpha) - _sw(t + 1.0 / f, alpha))


def _sz(t: np.ndarray, f: float, alpha: int) -> np.ndarray:
    # second difference (d = 2, Allan variance)
    return (6.0 * _sx(t, f, alpha) - 4.0 * _sx(t - 1.0, f, alpha) - 4.0 * _sx(t + 1.0, f, alpha)
            + _sx(t - 2.0, f, alpha) + _sx(t + 2.0, f, alpha))


def _basic_sum(jj: float, mm: float, ss: float, f: float, alpha: int) -> float:
    j = np.arange(1, int(jj), dtype=np.float64)
    first = float(_sz(np.array([0.0]), f, alpha)[0]) ** 2
    second = (1.0 - jj / mm) * float(_sz(np.array([jj / ss]), f, alpha)[0]) ** 2
    third = float(np.sum(2.0 * (1.0 - j / mm) * _sz(j / ss, f, alpha) ** 2)) if j.size else 0.0
    return first + second + third


# Greenhall & Riley 2003, Tables 2 and 3, column d = 2 (Allan variance), rows alpha = 2 ... -2
_G_TABLE2 = {2: (35.0 / 18.0, 1.0), 1: (790.0, 410.0), 0: (2.0 / 3.0, 1.0 / 3.0),
             -1: (0.852, 0.375), -2: (1.079, 0.368)}
_G_TABLE3_ALPHA1 = (15.23, 12.0)


def edf_greenhall(alpha: int, m: int, n_samples: int, overlapping: bool = True) -> float:
    """Equivalent degrees of freedom of the Allan variance (Greenhall & Riley 2003).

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
    alpha = int(alpha)
    if alpha not in _G_TABLE2:
        raise ValueError(f"alpha must be an integer in -2 ... 2 for the Allan variance, got {alpha}")
    d, jmax = 2, 100
    n_phase = float(n_samples) + 1.0
    mf = float(m)
    f = mf  # unmodified variance
    s = mf if overlapping else 1.0
    length = mf / f + mf * d
    if n_phase < length:
        return float("nan")
    mm = 1.0 + math.floor(s * (n_phase - length) / mf)
    jj = min(mm, (d + 1) * s)
    r = mm / s
    if alpha <= 0:
        if jj <= jmax:
            mp = mf if mf * (d + 1) <= jmax else float("inf")
            inv = _basic_sum(jj, mm, s, mp, alpha) / (float(_sz(np.array([0.0]), mp, alpha)[0]) ** 2 * mm)
        elif r > d + 1:
            a0, a1 = _G_TABLE2[alpha]
            inv = (a0 - a1 / r) / r
        else:
            mp = jmax / r
            inv = _basic_sum(jmax, jmax, mp, float("inf"), alpha) / (
                float(_sz(np.array([0.0]), float("inf"), alpha)[0]) ** 2 * jmax)
    elif alpha == 1:
        b0, b1 = _G_TABLE3_ALPHA1
        if jj <= jmax:
            inv = _basic_sum(jj, mm, s, mf, 1) / (float(_sz(np.array([0.0]), mf, 1)[0]) ** 2 * mm)
        elif r > d + 1:
            a0, a1 = _G_TABLE2[1]
            inv = (a0 - a1 / r) / ((b0 + b1 * math.log(mf)) ** 2 * r)
        else:
            mp = jmax / r
            inv = _basic_sum(jmax, jmax, mp, mp, 1) / ((b0 + b1 * math.log(mf)) ** 2 * jmax)
    else:  # alpha == 2
        a0 = scipy.special.binom(4 * d, 2 * d) / scipy.special.binom(2 * d, d) ** 2
        a1 = d / 2.0
        # Greenhall's K <= d case (fewer than ~3 independent terms) is approximated by the same
        # formula, clipped at 1 degree of freedom below.
        inv = (a0 - a1 / max(r, d + 1.0)) / mm
    if not inv > 0:
        return 1.0
    return max(1.0, 1.0 / inv)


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
