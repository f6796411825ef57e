"""Allan deviation curves with EDF-based confidence intervals (chapter eq. 1; NIST SP1065 eq. 7)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import numpy as np

from pipeline.errors import DataError
from pipeline.signal.allan.edf import (
    _G_TABLE2,
    MEASURED_EDF_MAX_M,
    chi2_interval,
    edf_greenhall_array,
    edf_measured,
    skew_factor_array,
)
from pipeline.signal.allan.kernel import _avar_sum_nonoverlapping, _oavar, _validate_data, centered_cumsum, tau_factors
from pipeline.signal.allan.noise_id import (
    _NOISE_ID_MAX_POINTS,
    lag1_estimate,
    noise_types,
)
from pipeline.signal.allan.params import ONE_SIGMA, _check_confidence


@dataclass(frozen=True)
class AllanCurve:
    """An Allan deviation curve with its uncertainty (all arrays of one length).

    taus [s], adev / adev_lo / adev_hi [unit of the data], n [terms], edf [-], alpha [-]
    (power-law noise type of the point), overlapping, n_samples, rate [Hz], confidence,
    alpha_source (how each alpha was found, see `allan_curve`), skew [-] (third-cumulant factor
    of the interval, `edf.chi2_interval`), edf_source (``"measured"``: EDF and skew from the data's
    own terms, `edf.edf_measured`; ``"model"``: Greenhall's EDF for alpha).
    """

    taus: np.ndarray
    adev: np.ndarray
    adev_lo: np.ndarray
    adev_hi: np.ndarray
    n: np.ndarray
    edf: np.ndarray
    alpha: np.ndarray
    overlapping: bool
    n_samples: int
    rate: float
    confidence: float
    alpha_source: np.ndarray = field(default_factory=lambda: np.array([], dtype=str))
    skew: np.ndarray = field(default_factory=lambda: np.array([], dtype=float))
    edf_source: np.ndarray = field(default_factory=lambda: np.array([], dtype=str))


def allan_curve(
    data: np.ndarray,
    rate: float = 1.0,
    taus: Union[str, Sequence[float], np.ndarray] = "octave",
    overlapping: bool = True,
    confidence: float = ONE_SIGMA,
    min_terms: int = 2,
    noise_alpha: Optional[int] = None,
    noise_id_min_points: int = 30,
) -> AllanCurve:
    """Allan deviation with EDF-based confidence intervals; see `adev` for the parameters.

    ``noise_alpha`` forces one power-law noise type for every tau (default: identified per tau
    by the lag-1 autocorrelation of the first at most 2^15 cluster averages, a change of type
    between neighbouring taus only on evidence beyond the estimate's scatter; where fewer than
    ``noise_id_min_points`` clusters exist, the last identified type is carried, or a redder one
    when the slope over the span from the last identified tau demands it: `noise_id.noise_types`).
    ``alpha_source`` says which, per tau.

    The EDF is Greenhall's for that alpha, except at m <= 33 samples with enough terms, where it
    is measured from the correlations of the estimate's own terms (`edf.edf_measured`: the
    sampling and mixtures of noise types near the sample rate, which the published algorithm
    models with its filter factor F'). The interval matches the estimate's first three
    cumulants (`edf.chi2_interval` with the skew factor), not only its EDF: where the EDF is small
    the chi-squared interval is too wide.

    Returns
    -------
    AllanCurve
        taus [s], adev / adev_lo / adev_hi [unit of data], n [terms], edf, alpha.
    """
    y, mean = _validate_data(data, rate)
    _check_confidence(confidence)
    if int(min_terms) < 1:
        raise ValueError(f"min_terms must be >= 1, got {min_terms}")
    if noise_alpha is not None and int(noise_alpha) not in _G_TABLE2:
        raise ValueError(f"noise_alpha must be None or an integer in -2 ... 2, got {noise_alpha}")
    rate = float(rate)
    n = y.size
    ms = tau_factors(n, rate, taus)
    s = centered_cumsum(y, mean)
    del y
    avar = np.zeros(ms.size)
    nterm = np.zeros(ms.size, dtype=np.int64)
    if overlapping:
        avar, nterm = _oavar(s, ms)
    else:
        for i, m in enumerate(ms):
            acc, k = _avar_sum_nonoverlapping(s, int(m))
            nterm[i] = k
            avar[i] = acc / (2.0 * k * float(m) ** 2) if k > 0 else 0.0  # eq. 1
    if not np.all(np.isfinite(avar)):
        raise DataError("the squared differences of the samples overflow float64 (differences above ~1e154): "
                        "rescale the data, e.g. check its unit, before the Allan analysis")
    keep = nterm >= max(int(min_terms), 1)
    ms, avar, nterm = ms[keep], avar[keep], nterm[keep]
    dev = np.sqrt(avar)
    # noise type per tau: lag-1 estimate of the cluster averages where enough clusters, kept
    # stable across taus, carried (or read from the span slope) where too few (noise_id.noise_types)
    def edf_for(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
        return edf_greenhall_array(a[idx], ms[idx], n, overlapping)

    if noise_alpha is not None:
        alpha = np.full(ms.size, int(noise_alpha), dtype=np.int64)
        source = np.full(ms.size, "given", dtype=object)
    else:
        est = np.full(ms.size, np.nan)
        se = np.full(ms.size, np.nan)
        for i, m in enumerate(ms):
            k = n // int(m)
            if k >= noise_id_min_points:
                k = min(k, _NOISE_ID_MAX_POINTS)  # the first 2^15 clusters identify the type well enough
                est[i], se[i] = lag1_estimate(np.diff(s[: k * int(m) + 1 : int(m)]) / float(m))
        fallback = 0
        if not np.isfinite(est).any() and n >= 8:  # a record shorter than noise_id_min_points samples
            fallback = int(min(1, max(-2, round(lag1_estimate(np.diff(s))[0]))))
        alpha, source = noise_types(est, se, ms / rate, dev, edf_for, fallback)
    edf = edf_greenhall_array(alpha, ms, n, overlapping)
    skew = skew_factor_array(alpha, ms, n, overlapping)
    edf_source = np.full(ms.size, "model", dtype=object)
    for j in map(int, np.flatnonzero(ms <= MEASURED_EDF_MAX_M)):
        e, c = edf_measured(s, int(ms[j]), overlapping)
        if np.isfinite(e):
            edf[j], skew[j], edf_source[j] = e, c, "measured"
    lo, hi = chi2_interval(dev, edf, confidence, skew)
    return AllanCurve(
        taus=ms / rate, adev=dev, adev_lo=lo, adev_hi=hi, n=nterm, edf=edf, alpha=alpha,
        overlapping=bool(overlapping), n_samples=n, rate=rate, confidence=float(confidence),
        alpha_source=np.asarray(source, dtype=str), skew=skew, edf_source=np.asarray(edf_source, dtype=str),
    )


def adev(
    data: np.ndarray,
    rate: float = 1.0,
    taus: Union[str, Sequence[float], np.ndarray] = "octave",
    overlapping: bool = True,
    confidence: float = ONE_SIGMA,
    min_terms: int = 2,
    noise_alpha: Optional[int] = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Allan deviation of rate data (chapter eq. 1, or the overlapping form), with CIs.

    Parameters
    ----------
    data : (n,) array
        Rate samples at a constant rate: gyro [rad/s] or accelerometer [m/s^2] (any unit u).
    rate : float
        Sample rate [Hz].
    taus : {"octave", "decade", "all"} or array of float
        Averaging times [s]; an array is rounded to integer multiples m of 1/rate (duplicates and
        taus with fewer than ``min_terms`` terms dropped), as allantools does.
    overlapping : bool
        True: overlapping ADEV (NIST SP1065 eq. 7, same values as ``allantools.oadev(data,
        rate, data_type="freq")``); False: the chapter's eq. 1 (``allantools.adev``).
    confidence : float
        Two-sided confidence level of ``adev_lo``/``adev_hi`` (default 0.6827, 1 sigma).
    min_terms : int
        Fewest difference terms kept at a tau.
    noise_alpha : int or None
        Force the power-law noise type alpha for the EDF (default: identified per tau).

    Returns
    -------
    taus : ndarray [s]
    adev : ndarray [u]
    adev_lo, adev_hi : ndarray [u]
        Chi-squared confidence interval from the Greenhall EDF.
    n : ndarray of int
        Number of difference terms (overlapping) or N_b - 1 (non-overlapping, eq. 1).
    """
    c = allan_curve(data, rate, taus, overlapping, confidence, min_terms, noise_alpha)
    return c.taus, c.adev, c.adev_lo, c.adev_hi, c.n


def local_slopes(taus: np.ndarray, dev: np.ndarray) -> np.ndarray:
    """Local log-log slope d ln(adev) / d ln(tau) at each point (central where possible) [-]."""
    t = np.asarray(taus, dtype=float)
    d = np.asarray(dev, dtype=float)
    out = np.full(t.size, np.nan)
    if t.size < 2:
        return out
    with np.errstate(divide="ignore", invalid="ignore"):
        lt, ld = np.log(t), np.log(d)
        seg = np.diff(ld) / np.diff(lt)
        out[0] = seg[0]
        out[-1] = seg[-1]
        if t.size > 2:
            out[1:-1] = (ld[2:] - ld[:-2]) / (lt[2:] - lt[:-2])
    return out
