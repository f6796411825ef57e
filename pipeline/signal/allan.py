"""Allan deviation of inertial-sensor rate data, its confidence intervals, noise terms and grade.

Chapter Sect. 2.1.2 (eq. 1) and 2.2 (Table 1). Pure numpy/scipy, no I/O.

Data are *rate* samples y_k (gyro rad/s, accelerometer m/s^2) at a constant rate ``rate`` [Hz].
With the cluster averages ybar_tau(i) over tau = m / rate seconds:

* non-overlapping Allan variance (chapter eq. 1, NIST SP1065 eq. 6)::

      sigma^2(tau) = 1 / (2 (N_b - 1)) * sum_{i=1}^{N_b-1} (ybar(i+1) - ybar(i))^2

  with N_b = floor(N / m) disjoint clusters;
* overlapping Allan variance (NIST SP1065 eq. 7-8), every start sample::

      sigma^2(tau) = 1 / (2 m^2 (N + 1 - 2m)) * sum_i (S_{i+2m} - 2 S_{i+m} + S_i)^2

  with S the cumulative sum of the (mean-removed) samples, S_0 = 0.

Both are computed from one cumulative sum of the mean-removed data (float64; subtracting the mean
first keeps the round-off of S at the level of the noise, not of the bias). The overlapping sum is
evaluated in cache-sized chunks, so memory is the input plus one array of the same length.

Confidence intervals: chi-squared with the equivalent degrees of freedom (EDF) of Greenhall &
Riley ("Uncertainty of stability variances based on finite differences", PTTI 2003; also
Riley, "Handbook of frequency stability analysis", NIST SP1065 Sect. 5.3), for the power-law
noise type alpha (S_y(f) ~ f^alpha) identified at each tau by the lag-1 autocorrelation method
(Riley & Greenhall 2004) on the cluster averages, or from the local slope of the curve where
fewer than ``noise_id_min_points`` clusters remain.

IMU naming (IEEE Std 952/1431): alpha = 0 white rate noise (angle/velocity random walk, N),
alpha = -1 flicker (bias instability, B), alpha = -2 rate random walk (K), alpha = +2 / +1
quantisation-like noise (Q).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence, Union

import numpy as np
import pandas as pd
import scipy.optimize
import scipy.special
import scipy.stats

from pipeline.errors import DataError
from pipeline.grades import (
    BELOW_CONSUMER,
    DEG_H_TO_RAD_S,
    DEG_SQRT_H_TO_RAD_SQRT_S,
    GRADE_ORDER,
    GRADES,
    MG_TO_M_S2,
)

#: Probability content of +-1 sigma of a normal distribution (0.6827).
ONE_SIGMA = float(scipy.special.erf(1.0 / math.sqrt(2.0)))
#: Flicker floor of the Allan deviation: sigma_min = sqrt(2 ln 2 / pi) * B = 0.664 B (IEEE 952).
FLICKER_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
_BI_DIVISOR = 0.664  # DESIGN §3: bias_instability = flat-region ADEV / 0.664
_CHUNK = 32768  # samples per chunk of the overlapping kernel (the chunk's arrays stay in L2 cache)
_DOT = 8192  # length of each dot product: below OpenBLAS's threading threshold (10000), so no BLAS
# helper threads spin on a shared machine


def _sumsq(w: np.ndarray) -> float:
    """Sum of squares of a cache-resident chunk by single-threaded BLAS dots of <= _DOT elements."""
    acc = 0.0
    for j in range(0, w.size, _DOT):
        x = w[j : j + _DOT]
        acc += float(np.dot(x, x))
    return acc
_TAU_KEYWORDS = ("octave", "decade", "all")
_NOISE_ID_MAX_POINTS = 1 << 17  # lag-1 noise identification uses at most this many cluster averages


@dataclass(frozen=True)
class AllanParams:
    """Parameters of the Allan stage (one TOML section ``[allan]``).

    Attributes
    ----------
    tau_grid : str
        ``"octave"`` (m = 1, 2, 4, ...), ``"decade"`` (m = 1, 2, 4, 10, 20, 40, ...) or ``"all"``
        (every m; O(N^2), only for short records). tau = m / fs [s].
    confidence : float
        Two-sided confidence level of ``adev_lo``/``adev_hi`` and of every ``*_lo``/``*_hi``
        bound, in (0, 1); default 0.6827 (1 sigma).
    min_terms : int
        Smallest number of difference terms kept at a tau (allantools keeps n > 1, i.e. 2).
    noise_id_min_points : int
        Fewest cluster averages for the lag-1 autocorrelation noise identification (Riley
        recommends >= 30); below it the noise type comes from the local slope of the curve.
    slope_tolerance : float
        Tolerance on the local log-log slope when reading the -1/2 (white) and +1/2 (rate random
        walk) lines [dimensionless].
    bias_instability_rel_accuracy : float
        Relative half-width of the bias-instability confidence interval for which the required
        record length is reported (0.1 = +-10 %) [fraction].
    bias_instability_min_edf : float
        The flat-region minimum is taken among taus whose Allan variance has at least this many
        equivalent degrees of freedom (20: +-16 % at 1 sigma), so a lucky low point at the longest
        taus is not read as the floor [-].
    fit_gauss_markov : bool
        Add a first-order Gauss-Markov term (eq. 3) to the least-squares model fit.
    fit_model_error : float
        Relative error floor of each Allan variance point in the model fit [fraction]: real
        sensors deviate from the power-law model (filters, sample-and-hold, periodic terms) by a
        few percent, which the chi-squared error of the many-EDF short-tau points does not cover.
        0 is optimal when the model is exact (synthetic power-law noise).
    min_samples : int
        Shortest record analysed [samples]; shorter ones raise DataError.
    static_window_s : float
        Window of the static-interval detector [s].
    static_acc_std_m_s2 : float
        Standard deviation of the acceleration norm in a window that always counts as static
        [m/s^2] (the threshold is at least this).
    static_gyro_std_rad_s : float
        Same for each gyro axis [rad/s].
    static_noise_factor : float
        A noisy sensor at rest can exceed the fixed thresholds, so the threshold is raised to this
        factor times the recording's quietest windows (10th percentile of the window standard
        deviations), capped by ``static_acc_std_max_m_s2`` / ``static_gyro_std_max_rad_s`` [-].
    static_acc_std_max_m_s2 : float
        Cap of the acceleration threshold: walking is never static [m/s^2].
    static_gyro_std_max_rad_s : float
        Cap of the gyro threshold [rad/s].
    static_min_duration_s : float
        Shortest static stretch reported by `find_static_intervals` [s].
    static_max_gap_factor : float
        A time step longer than this many nominal sample periods breaks a static stretch.
    """

    tau_grid: str = "octave"
    confidence: float = ONE_SIGMA
    min_terms: int = 2
    noise_id_min_points: int = 30
    slope_tolerance: float = 0.15
    bias_instability_rel_accuracy: float = 0.1
    bias_instability_min_edf: float = 20.0
    fit_gauss_markov: bool = False
    fit_model_error: float = 0.02
    min_samples: int = 1000
    static_window_s: float = 1.0
    static_acc_std_m_s2: float = 0.05
    static_gyro_std_rad_s: float = 0.01
    static_noise_factor: float = 3.0
    static_acc_std_max_m_s2: float = 0.2
    static_gyro_std_max_rad_s: float = 0.05
    static_min_duration_s: float = 600.0
    static_max_gap_factor: float = 3.0

    def __post_init__(self) -> None:
        if self.tau_grid not in _TAU_KEYWORDS:
            raise ValueError(f"AllanParams.tau_grid must be one of {_TAU_KEYWORDS}, got {self.tau_grid!r}")
        _check_confidence(self.confidence)
        if int(self.min_terms) < 1:
            raise ValueError(f"AllanParams.min_terms must be >= 1, got {self.min_terms}")
        if int(self.noise_id_min_points) < 8:
            raise ValueError(f"AllanParams.noise_id_min_points must be >= 8, got {self.noise_id_min_points}")
        if not 0.0 < self.slope_tolerance < 0.5:
            raise ValueError(f"AllanParams.slope_tolerance must be in (0, 0.5), got {self.slope_tolerance}")
        if not 0.0 < self.bias_instability_rel_accuracy < 1.0:
            raise ValueError(
                "AllanParams.bias_instability_rel_accuracy must be in (0, 1), "
                f"got {self.bias_instability_rel_accuracy}"
            )
        if not self.bias_instability_min_edf >= 1.0:
            raise ValueError(f"AllanParams.bias_instability_min_edf must be >= 1, got {self.bias_instability_min_edf}")
        if not 0.0 <= self.fit_model_error < 1.0:
            raise ValueError(f"AllanParams.fit_model_error must be in [0, 1), got {self.fit_model_error}")
        if int(self.min_samples) < 16:
            raise ValueError(f"AllanParams.min_samples must be >= 16, got {self.min_samples}")
        for name in ("static_window_s", "static_acc_std_m_s2", "static_gyro_std_rad_s", "static_min_duration_s",
                     "static_acc_std_max_m_s2", "static_gyro_std_max_rad_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"AllanParams.{name} must be > 0, got {getattr(self, name)}")
        if not self.static_noise_factor >= 1.0:
            raise ValueError(f"AllanParams.static_noise_factor must be >= 1, got {self.static_noise_factor}")
        if self.static_acc_std_max_m_s2 < self.static_acc_std_m_s2 or \
                self.static_gyro_std_max_rad_s < self.static_gyro_std_rad_s:
            raise ValueError("AllanParams.static_*_std_max_* must be >= the matching static_*_std_* threshold")
        if not self.static_max_gap_factor >= 1.0:
            raise ValueError(f"AllanParams.static_max_gap_factor must be >= 1, got {self.static_max_gap_factor}")


def _check_confidence(confidence: float) -> None:
    if not (isinstance(confidence, (int, float)) and 0.0 < float(confidence) < 1.0):
        raise ValueError(f"confidence must be a probability in (0, 1), got {confidence!r}")


# --------------------------------------------------------------------------------------------
# tau grid and kernels
# --------------------------------------------------------------------------------------------

def tau_factors(n_samples: int, rate: float, taus: Union[str, Sequence[float], np.ndarray] = "octave") -> np.ndarray:
    """Averaging factors m (tau = m / rate) for a record of ``n_samples`` rate samples.

    Same rules as allantools' ``tau_generator`` on the n_samples + 1 phase points: keywords
    ``"octave"`` (2^k), ``"decade"`` (1, 2, 4 x 10^k), ``"all"`` (1 ... n); an array of taus [s] is
    rounded to the nearest integer m, m outside 1 ... n dropped, duplicates removed, sorted.

    Returns
    -------
    numpy.ndarray of int64
        Averaging factors m [samples], possibly empty.
    """
    n_phase = int(n_samples) + 1
    rate = float(rate)
    if isinstance(taus, str):
        if taus == "octave":
            maxn = int(np.floor(np.log2(n_phase)))
            t = np.logspace(0, maxn, maxn + 1, base=2.0) / rate
        elif taus == "decade":
            maxn = int(np.floor(np.log10(n_phase)))
            t = np.array([f * 10.0**k for k in range(maxn + 1) for f in (1.0, 2.0, 4.0)]) / rate
        elif taus == "all":
            t = np.arange(1, n_phase + 1, dtype=float) / rate
        else:
            raise ValueError(f"taus must be 'octave', 'decade', 'all' or an array of seconds, got {taus!r}")
    else:
        t = np.asarray(taus, dtype=float).ravel()
        if t.size == 0:
            raise ValueError("taus array is empty")
        if not np.all(np.isfinite(t)):
            raise ValueError("taus must be finite seconds")
    m = np.round(t * rate)
    m = m[(m > 0) & (m < n_phase)]
    return np.unique(m).astype(np.int64)


def centered_cumsum(data: np.ndarray, mean: Optional[float] = None) -> np.ndarray:
    """Cumulative sum S of the mean-removed samples, S[0] = 0, length n + 1 (float64).

    Parameters
    ----------
    data : (n,) array
        Rate samples [any unit u]; the result is in u * samples.
    """
    y = np.asarray(data)
    s = np.empty(y.size + 1, dtype=np.float64)
    s[0] = 0.0
    mu = np.mean(y, dtype=np.float64) if mean is None else mean
    np.subtract(y, mu, out=s[1:], casting="unsafe")
    np.cumsum(s[1:], out=s[1:])  # sequential float64 additions, as allantools' frequency2phase
    return s


def _oavar_sum(s: np.ndarray, m: int, buf: np.ndarray, tmp: np.ndarray) -> tuple[float, int]:
    """Sum over i of (S[i+2m] - 2 S[i+m] + S[i])^2 and the number of terms (overlapping)."""
    n_terms = s.size - 2 * m
    if n_terms <= 0:
        return 0.0, 0
    acc = 0.0
    c = tmp.size
    if m <= c:
        # D[i] = S[i+m] - S[i] (cluster sums) over the chunk plus m, then v = D[i+m] - D[i]
        for a in range(0, n_terms, c):
            b = min(a + c, n_terms)
            ln = b - a
            d = buf[: ln + m]
            w = tmp[:ln]
            np.subtract(s[a + m : b + 2 * m], s[a : b + m], out=d)
            np.subtract(d[m:], d[:ln], out=w)
            acc += _sumsq(w)
    else:
        for a in range(0, n_terms, c):
            b = min(a + c, n_terms)
            ln = b - a
            v = buf[:ln]
            w = tmp[:ln]
            np.subtract(s[a + 2 * m : b + 2 * m], s[a + m : b + m], out=v)  # D[i+m]
            np.subtract(s[a + m : b + m], s[a:b], out=w)  # D[i]
            np.subtract(v, w, out=v)
            acc += _sumsq(v)
    return acc, n_terms


def _avar_sum_nonoverlapping(s: np.ndarray, m: int) -> tuple[float, int]:
    """Sum of squared differences of consecutive disjoint cluster sums (eq. 1), and their number."""
    k = (s.size - 1) // m  # number of disjoint clusters N_b
    if k < 2:
        return 0.0, 0
    d = np.diff(s[: k * m + 1 : m])  # cluster sums
    v = np.diff(d)  # eq. 1: ybar(i+1) - ybar(i), times m
    return float(np.sum(np.square(v))), int(v.size)  # pairwise sum; no threaded BLAS on long vectors


# --------------------------------------------------------------------------------------------
# noise identification and equivalent degrees of freedom
# --------------------------------------------------------------------------------------------

def _lag1(x: np.ndarray) -> float:
    xc = x - x.mean()
    den = float(np.einsum("i,i->", xc, xc))  # einsum: not a threaded BLAS call
    if den <= 0.0:
        return 0.0
    return float(np.einsum("i,i->", xc[:-1], xc[1:])) / den


def noise_id_lag1(cluster_means: np.ndarray, dmax: int = 2) -> int:
    """Power-law noise type alpha (S_y ~ f^alpha) of cluster averages by lag-1 autocorrelation.

    Riley & Greenhall (2004) for frequency (rate) data: remove a linear trend, difference until
    the lag-1 autocorrelation r1 gives delta = r1 / (1 + r1) < 0.25, alpha = -2 (delta + d).

    Parameters
    ----------
    cluster_means : (k,) array
        Averages over tau of the rate samples [any unit], k >= 8.
    dmax : int
        Most differencing steps (2 for the Allan variance).

    Returns
    -------
    int
        alpha rounded to an integer in -2 ... 2.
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
            alpha = int(-round(2.0 * delta)) - 2 * d
            return int(min(2, max(-2, alpha)))
        z = np.diff(z)
        d += 1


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
    m = float(m)
    f = m  # unmodified variance
    s = m if overlapping else 1.0
    length = m / f + m * d
    if n_phase < length:
        return float("nan")
    mm = 1.0 + math.floor(s * (n_phase - length) / m)
    jj = min(mm, (d + 1) * s)
    r = mm / s
    if alpha <= 0:
        if jj <= jmax:
            mp = m if m * (d + 1) <= jmax else float("inf")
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
            inv = _basic_sum(jj, mm, s, m, 1) / (float(_sz(np.array([0.0]), m, 1)[0]) ** 2 * mm)
        elif r > d + 1:
            a0, a1 = _G_TABLE2[1]
            inv = (a0 - a1 / r) / ((b0 + b1 * math.log(m)) ** 2 * r)
        else:
            mp = jmax / r
            inv = _basic_sum(jmax, jmax, mp, mp, 1) / ((b0 + b1 * math.log(m)) ** 2 * jmax)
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


# --------------------------------------------------------------------------------------------
# Allan deviation
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class AllanCurve:
    """An Allan deviation curve with its uncertainty (all arrays of one length).

    taus [s], adev / adev_lo / adev_hi [unit of the data], n [terms], edf [-], alpha [-]
    (power-law noise type used for the EDF), overlapping, n_samples, rate [Hz].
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


def _validate_data(data: np.ndarray, rate: float) -> tuple[np.ndarray, float]:
    """The samples as an array and their mean (float64), or ValueError / DataError."""
    if not (isinstance(rate, (int, float, np.floating, np.integer)) and np.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive sample rate in Hz, got {rate!r}")
    y = np.asarray(data)
    if y.ndim != 1:
        raise DataError(f"Allan deviation needs a 1-D series of rate samples, got shape {y.shape}")
    if not np.issubdtype(y.dtype, np.number):
        raise DataError(f"Allan deviation needs numeric samples, got dtype {y.dtype}")
    if y.size < 3:
        raise DataError(f"Allan deviation needs at least 3 samples, got {y.size}")
    # the mean is finite exactly when every sample is (barring overflow): one pass instead of two
    mean = float(np.mean(y, dtype=np.float64))
    if not np.isfinite(mean):
        bad = int(np.size(y) - np.count_nonzero(np.isfinite(y)))
        if bad:
            raise DataError(f"{bad} samples are NaN or infinite; remove or repair them before the Allan analysis")
        raise DataError("the samples overflow float64 when summed; check the unit of the data")
    return y, mean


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
    by the lag-1 autocorrelation of the first at most 2^17 cluster averages; where fewer than
    ``noise_id_min_points`` clusters exist, from the local slope of the curve, or without a curve
    the type identified at the longest averaging time that has enough clusters).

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
        c = _CHUNK
        buf = np.empty(c + int(min(ms.max(initial=1), c)))
        tmp = np.empty(c)
        for i, m in enumerate(ms):
            acc, k = _oavar_sum(s, int(m), buf, tmp)
            nterm[i] = k
            avar[i] = acc / (2.0 * k * float(m) ** 2) if k > 0 else 0.0
    else:
        for i, m in enumerate(ms):
            acc, k = _avar_sum_nonoverlapping(s, int(m))
            nterm[i] = k
            avar[i] = acc / (2.0 * k * float(m) ** 2) if k > 0 else 0.0  # eq. 1
    keep = nterm >= max(int(min_terms), 1)
    ms, avar, nterm = ms[keep], avar[keep], nterm[keep]
    dev = np.sqrt(avar)
    # noise type per tau: lag-1 ACF of the cluster averages where enough clusters, else slope
    alpha = np.full(ms.size, 0, dtype=np.int64)
    identified = np.zeros(ms.size, dtype=bool)
    if noise_alpha is not None:
        alpha[:] = int(noise_alpha)
        identified[:] = True
    else:
        for i, m in enumerate(ms):
            k = n // int(m)
            if k >= noise_id_min_points:
                k = min(k, _NOISE_ID_MAX_POINTS)  # the first 2^17 clusters identify the type well enough
                means = np.diff(s[: k * int(m) + 1 : int(m)]) / float(m) + mean
                alpha[i] = noise_id_lag1(means)
                identified[i] = True
        if not identified.all():
            slope = local_slopes(ms / rate, dev)
            m_last = n // noise_id_min_points  # the longest averaging factor that can be identified
            fallback = None
            for i in np.flatnonzero(~identified):
                if np.isfinite(slope[i]):
                    alpha[i] = int(np.clip(np.round(-2.0 * slope[i] - 1.0), -2, 1))
                    continue
                if fallback is None:  # no curve to take a slope from: the type at the longest tau possible
                    k = min(noise_id_min_points, n // max(m_last, 1))
                    fallback = (noise_id_lag1(np.diff(s[: k * m_last + 1 : m_last]) / float(m_last))
                                if m_last >= 1 and k >= 8 else 0)
                alpha[i] = fallback
    edf = np.array([edf_greenhall(int(a), int(m), n, overlapping) for a, m in zip(alpha, ms)])
    lo, hi = chi2_interval(dev, edf, confidence)
    return AllanCurve(
        taus=ms / rate, adev=dev, adev_lo=lo, adev_hi=hi, n=nterm, edf=edf, alpha=alpha,
        overlapping=bool(overlapping), n_samples=n, rate=rate, confidence=float(confidence),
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


# --------------------------------------------------------------------------------------------
# noise terms
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class NoiseTerms:
    """Noise terms read from an Allan curve, in SI (u = rad/s or m/s^2).

    white_noise N [u/sqrt(Hz)] (= -1/2 line at tau = 1 s), bias_instability B [u]
    (= flat-region minimum / 0.664), rate_random_walk K [u*sqrt(Hz)] = [u/sqrt(s)] (+1/2 line at
    tau = 3 s); ``*_lo``/``*_hi`` confidence bounds; ``*_bound`` True when the value is an upper
    bound only; fitted-model values ``fit_*`` (quantisation Q [u*s], white, flicker, random walk,
    ramp R [u/s], optional Gauss-Markov sigma [u] and correlation time [s]); warnings.
    """

    white_noise: float
    white_noise_lo: float
    white_noise_hi: float
    white_noise_bound: bool
    bias_instability: float
    bias_instability_lo: float
    bias_instability_hi: float
    bias_instability_bound: bool
    tau_bias_instability_s: float
    rate_random_walk: float
    rate_random_walk_lo: float
    rate_random_walk_hi: float
    rate_random_walk_bound: bool
    fit_quantization: float
    fit_white_noise: float
    fit_white_noise_lo: float
    fit_white_noise_hi: float
    fit_bias_instability: float
    fit_bias_instability_lo: float
    fit_bias_instability_hi: float
    fit_rate_random_walk: float
    fit_rate_random_walk_lo: float
    fit_rate_random_walk_hi: float
    fit_ramp: float
    fit_gm_sigma: float
    fit_gm_tau_s: float
    fit_rel_rms_residual: float
    fit_max_rel_residual: float
    fit_chi2_per_dof: float
    record_length_s: float
    required_record_length_s: float
    warnings: tuple[str, ...]


def _weighted_log_mean(values: np.ndarray, weights: np.ndarray) -> float:
    return float(np.exp(np.sum(weights * np.log(values)) / np.sum(weights)))


def _line_interval(value: float, vals: np.ndarray, w: np.ndarray, cand: np.ndarray, d: np.ndarray,
                   lo: np.ndarray, hi: np.ndarray, edf: np.ndarray) -> tuple[float, float]:
    """Interval of a slope-line reading: the chi-squared interval of its best point, widened (in
    log) by the weighted spread of the points about the line (how well the line fits them)."""
    j = cand[np.argmax(edf[cand])]
    lv = np.log(vals)
    mean = np.sum(w * lv) / np.sum(w)
    spread = math.sqrt(float(np.sum(w * (lv - mean) ** 2) / np.sum(w))) if vals.size > 1 else 0.0
    s_lo = math.log(d[j] / lo[j]) if lo[j] > 0 else float("inf")
    s_hi = math.log(hi[j] / d[j])
    return (value * math.exp(-math.hypot(s_lo, spread)), value * math.exp(math.hypot(s_hi, spread)))


def _gm_avar(tau: np.ndarray, tc: float) -> np.ndarray:
    """Allan variance of a first-order Gauss-Markov process (eq. 3) per unit q^2 = 2 sigma^2 / T."""
    x = np.asarray(tau / tc, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        exact = 1.0 - (-4.0 * np.expm1(-x) + np.expm1(-2.0 * x)) / (2.0 * x)
    # series for small tau / T, where the bracket cancels: x^2/3 - x^3/4 + 7 x^4/60 - x^5/24
    series = x**2 / 3.0 - x**3 / 4.0 + 7.0 * x**4 / 60.0 - x**5 / 24.0
    bracket = np.where(x < 1e-2, series, exact)
    return (tc**2 / tau) * bracket


def fit_noise_model(curve: AllanCurve, fit_gauss_markov: bool = False, confidence: float = ONE_SIGMA,
                    model_error: float = 0.02) -> dict:
    """Weighted non-negative least-squares fit of the full Allan-variance model.

    sigma^2(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2
    [+ Gauss-Markov term] (IEEE Std 952, Annex C). Each point's relative standard error of
    sigma^2 is sqrt(2 / edf + model_error^2): the chi-squared part (the variance of an Allan
    variance estimate with EDF nu is 2 sigma^4 / nu) plus a floor ``model_error`` [fraction] for
    what the power-law model cannot describe (filtering, sample-and-hold, periodic terms), so the
    many-EDF short-tau points do not pin the whole fit.

    Returns
    -------
    dict
        ``Q`` [u*s], ``N`` [u/sqrt(Hz)], ``B`` [u], ``K`` [u/sqrt(s)], ``R`` [u/s], their
        ``*_lo``/``*_hi`` bounds (normal approximation on the squared coefficient, clipped at 0),
        ``gm_sigma`` [u], ``gm_tau_s`` [s], residuals ``rel_residuals`` (adev_model/adev - 1, every
        point), ``rel_rms`` and ``max_rel`` over the points with edf >= 10, ``chi2_per_dof``.
        Points of the octave grid are correlated, so the bounds are optimistic.
    """
    ok = np.isfinite(curve.edf) & (curve.adev > 0)
    t = curve.taus[ok]
    av = curve.adev[ok] ** 2
    rel_se = np.sqrt(2.0 / curve.edf[ok] + model_error**2)
    base = np.column_stack([3.0 / t**2, 1.0 / t, np.full(t.size, FLICKER_FACTOR**2), t / 3.0, t**2 / 2.0])
    names = ["Q", "N", "B", "K", "R"]
    best = None
    gm_grid = [None]
    if fit_gauss_markov and t.size >= 4:
        gm_grid += list(np.geomspace(t[0], t[-1], 25))
    def solve(tc):
        a = base if tc is None else np.column_stack([base, _gm_avar(t, tc)])
        # iteratively reweighted: weights from the model, not from the noisy measured values
        # (weights 1/measured favour the points that happen to be low and bias the fit down)
        scale = av
        for _ in range(4):
            w = 1.0 / (rel_se * scale)
            coef, rnorm = scipy.optimize.nnls(a * w[:, None], av * w)
            model = a @ coef
            if not np.all(model > 0):
                break
            scale = model
        return coef, rnorm, tc, a, w

    for tc in gm_grid:
        cand = solve(tc)
        if best is None or cand[1] < best[1] * (1 - 1e-6):
            best = cand
    if best[2] is not None:
        # refine the Gauss-Markov correlation time between the neighbouring grid points
        i = gm_grid.index(best[2])
        lo_t = gm_grid[max(i - 1, 1)]
        hi_t = gm_grid[min(i + 1, len(gm_grid) - 1)]
        if hi_t > lo_t:
            res = scipy.optimize.minimize_scalar(lambda lt: solve(float(np.exp(lt)))[1],
                                                 bounds=(math.log(lo_t), math.log(hi_t)), method="bounded",
                                                 options={"xatol": 1e-3})
            cand = solve(float(np.exp(res.x)))
            if cand[1] <= best[1]:
                best = cand
    coef, rnorm, tc, a, w = best
    model = a @ coef
    rel = np.sqrt(model / av) - 1.0
    dof = max(t.size - int(np.count_nonzero(coef > 0)), 1)
    sure = curve.edf[ok] >= 10.0  # judge the fit where a point is known to better than ~25 %
    rs = rel[sure] if np.any(sure) else rel
    out: dict = {"rel_residuals": rel, "rel_rms": float(np.sqrt(np.mean(rs**2))) if rs.size else float("nan"),
                 "max_rel": float(np.max(np.abs(rs))) if rs.size else float("nan"),
                 "chi2_per_dof": float(rnorm**2 / dof)}
    z = float(scipy.stats.norm.ppf(0.5 + confidence / 2.0))
    active = np.flatnonzero(coef > 0)
    cov = np.full((coef.size, coef.size), np.nan)
    if active.size:
        aw = a[:, active] * w[:, None]
        try:
            cov_a = np.linalg.inv(aw.T @ aw)
            cov[np.ix_(active, active)] = cov_a
        except np.linalg.LinAlgError:
            pass
    for j, name in enumerate(names):
        c = float(coef[j])
        out[name] = math.sqrt(c)
        sd = math.sqrt(cov[j, j]) if np.isfinite(cov[j, j]) else float("nan")
        out[name + "_lo"] = math.sqrt(max(c - z * sd, 0.0)) if np.isfinite(sd) else float("nan")
        out[name + "_hi"] = math.sqrt(c + z * sd) if np.isfinite(sd) else float("nan")
    if tc is not None and coef[-1] > 0:
        out["gm_sigma"] = math.sqrt(coef[-1] * tc / 2.0)
        out["gm_tau_s"] = float(tc)
    else:
        out["gm_sigma"] = float("nan")
        out["gm_tau_s"] = float("nan")
    return out


def model_adev(taus: np.ndarray, q: float = 0.0, n: float = 0.0, b: float = 0.0, k: float = 0.0, r: float = 0.0,
               gm_sigma: float = float("nan"), gm_tau_s: float = float("nan")) -> np.ndarray:
    """Allan deviation of the noise model of `fit_noise_model` at ``taus`` [s].

    sigma^2 = 3 Q^2 / tau^2 + N^2 / tau + (2 ln2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2 (+ GM),
    units as in `fit_noise_model`; NaN coefficients count as 0.
    """
    t = np.asarray(taus, dtype=float)
    z = [0.0 if not np.isfinite(v) else float(v) for v in (q, n, b, k, r)]
    av = 3 * z[0] ** 2 / t**2 + z[1] ** 2 / t + (FLICKER_FACTOR * z[2]) ** 2 + z[3] ** 2 * t / 3 + z[4] ** 2 * t**2 / 2
    if np.isfinite(gm_sigma) and np.isfinite(gm_tau_s) and gm_tau_s > 0:
        av = av + 2.0 * gm_sigma**2 / gm_tau_s * _gm_avar(t, gm_tau_s)
    return np.sqrt(av)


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


def noise_terms(curve: AllanCurve, slope_tolerance: float = 0.15, rel_accuracy: float = 0.1,
                fit_gauss_markov: bool = False, model_error: float = 0.02, min_edf: float = 20.0) -> NoiseTerms:
    """Read white noise, bias instability and rate random walk from an Allan curve.

    Slope-line reading (IEEE Std 952 Annex C):

    * N: points before the minimum whose neighbouring segments both have slope -1/2 +-
      ``slope_tolerance``; the -1/2 line through them (weighted by 1 / (2 / edf + model_error^2))
      read at tau = 1 s. Without such a region N <= min sigma sqrt(tau)
      (every term adds to the variance) is reported as an upper bound, with a warning.
    * B: minimum of the curve (among points with EDF >= ``min_edf``) / 0.664; a warning (and
      upper bound) when the minimum is the longest tau (the curve has not levelled off) or the
      shortest.
    * K: points after the minimum on a +1/2 +- tolerance slope (both segments); the +1/2 line read at
      tau = 3 s. Without such a region K <= min sigma sqrt(3 / tau) over tau >= the minimum is an
      upper bound, with a warning (record too short to see the +1/2 slope).

    Parameters
    ----------
    curve : AllanCurve
        Preferably overlapping, rate data in u (rad/s or m/s^2).
    slope_tolerance : float
        Tolerance on the slope [-].
    rel_accuracy : float
        Relative accuracy for `required_record_length_s` [fraction].
    fit_gauss_markov : bool
        Add a Gauss-Markov term to the model fit.
    model_error : float
        Relative error floor of the fit (see `fit_noise_model`).
    min_edf : float
        The flat-region minimum is searched among the points with at least this EDF (all points
        when none has).
    """
    if not 0.0 < slope_tolerance < 0.5:
        raise ValueError(f"slope_tolerance must be in (0, 0.5), got {slope_tolerance}")
    t, d, lo, hi, edf = curve.taus, curve.adev, curve.adev_lo, curve.adev_hi, curve.edf
    warn: list[str] = []
    good = np.isfinite(edf) & (d > 0)
    if d.size and not np.any(d > 0):
        raise DataError("the signal is constant (Allan deviation 0 at every tau): a stuck or saturated sensor axis?")
    if np.count_nonzero(good) < 3:
        raise DataError("Allan curve has fewer than 3 usable points; the record is too short for noise terms")
    t, d, lo, hi, edf = t[good], d[good], lo[good], hi[good], edf[good]
    slope = local_slopes(t, d)
    # the minimum among the points known well enough: the global minimum of a noisy flat region
    # sits on a low-EDF point that happens to be low (biased low)
    firm = np.flatnonzero(edf >= min_edf)
    imin = int(firm[np.argmin(d[firm])]) if firm.size else int(np.argmin(d))
    # --- white noise, -1/2 line read at tau = 1 s
    # a point is on a slope line when both segments beside it have that slope (a central slope
    # alone lets a kink, e.g. sample-and-hold at the shortest tau, pass as -1/2)
    with np.errstate(divide="ignore", invalid="ignore"):
        seg = np.diff(np.log(d)) / np.diff(np.log(t))
    seg_l = np.concatenate([[np.nan], seg])
    seg_r = np.concatenate([seg, [np.nan]])

    def on_line(target: float) -> np.ndarray:
        ok_l = np.abs(seg_l - target) <= slope_tolerance
        ok_r = np.abs(seg_r - target) <= slope_tolerance
        ok_l[0] = ok_r[0]
        ok_r[-1] = ok_l[-1]
        return ok_l & ok_r

    # weights: chi-squared information with the fit's model-error floor, so the many-EDF shortest
    # taus do not decide alone
    wts = 1.0 / (2.0 / edf + max(model_error, 1e-3) ** 2)
    cand = np.flatnonzero(on_line(-0.5) & (np.arange(t.size) <= imin))
    if cand.size:
        vals = d[cand] * np.sqrt(t[cand])
        n_w = _weighted_log_mean(vals, wts[cand])
        n_lo, n_hi = _line_interval(n_w, vals, wts[cand], cand, d, lo, hi, edf)
        n_bound = False
        if not (t[cand].min() <= 1.0 <= t[cand].max()):
            warn.append(f"white noise: -1/2 slope seen for tau {t[cand].min():.3g}-{t[cand].max():.3g} s, "
                        "extrapolated to tau = 1 s")
    else:
        vals = d * np.sqrt(t)
        j = int(np.argmin(vals))
        n_w, n_lo, n_hi, n_bound = float(vals[j]), float(lo[j] * np.sqrt(t[j])), float(hi[j] * np.sqrt(t[j])), True
        warn.append("white noise: no -1/2 slope region; N is an upper bound (min of adev*sqrt(tau))")
    # --- bias instability, minimum / 0.664
    b = d[imin] / _BI_DIVISOR
    b_lo, b_hi = lo[imin] / _BI_DIVISOR, hi[imin] / _BI_DIVISOR
    b_bound = False
    if imin == t.size - 1:
        b_bound = True
        warn.append("bias instability: curve still falling at the longest tau (no flat region); B is an "
                    "upper bound, record longer")
    elif imin == 0:
        warn.append("bias instability: minimum at the shortest tau (no white-noise region); B is not a flicker floor")
    elif abs(slope[imin]) > slope_tolerance:
        warn.append(f"bias instability: flat region not clearly resolved (slope {slope[imin]:+.2f} at the minimum)")
    # --- rate random walk, +1/2 line read at tau = 3 s
    after = np.arange(t.size) > imin
    cand = np.flatnonzero(on_line(0.5) & after)
    if cand.size:
        vals = d[cand] * np.sqrt(3.0 / t[cand])
        k = _weighted_log_mean(vals, wts[cand])
        k_lo, k_hi = _line_interval(k, vals, wts[cand], cand, d, lo, hi, edf)
        k_bound = False
    else:
        idx = np.flatnonzero(np.arange(t.size) >= imin)
        vals = d[idx] * np.sqrt(3.0 / t[idx])
        j = idx[int(np.argmin(vals))]
        k = float(d[j] * np.sqrt(3.0 / t[j]))
        k_lo, k_hi, k_bound = 0.0, float(hi[j] * np.sqrt(3.0 / t[j])), True
        warn.append("rate random walk: no +1/2 slope after the minimum (record too short or RRW below the "
                    "flicker floor); K is an upper bound")
    if t.size >= 3 and slope[-1] > 0.5 + 2 * slope_tolerance:
        warn.append(f"slope {slope[-1]:+.2f} at the longest tau: a rate ramp or drift (e.g. temperature) is present")
    fit = fit_noise_model(curve, fit_gauss_markov, curve.confidence, model_error)
    if fit["rel_rms"] > 0.1:
        warn.append(f"model fit: rms relative residual {fit['rel_rms']:.3f} (> 0.10): the power-law model describes "
                    "the curve only roughly; prefer the slope readings")
    record_s = curve.n_samples / curve.rate
    try:
        need = required_record_length_s(t[imin], curve.rate, rel_accuracy, curve.confidence, curve.overlapping)
    except ValueError:
        need = float("nan")
    if need > record_s:
        warn.append(f"bias instability: +-{rel_accuracy:.0%} needs {need / 3600:.3g} h of data, record is "
                    f"{record_s / 3600:.3g} h")
    return NoiseTerms(
        white_noise=float(n_w), white_noise_lo=float(n_lo), white_noise_hi=float(n_hi), white_noise_bound=n_bound,
        bias_instability=float(b), bias_instability_lo=float(b_lo), bias_instability_hi=float(b_hi),
        bias_instability_bound=b_bound, tau_bias_instability_s=float(t[imin]),
        rate_random_walk=float(k), rate_random_walk_lo=float(k_lo), rate_random_walk_hi=float(k_hi),
        rate_random_walk_bound=k_bound,
        fit_quantization=fit["Q"], fit_white_noise=fit["N"], fit_white_noise_lo=fit["N_lo"],
        fit_white_noise_hi=fit["N_hi"], fit_bias_instability=fit["B"], fit_bias_instability_lo=fit["B_lo"],
        fit_bias_instability_hi=fit["B_hi"], fit_rate_random_walk=fit["K"], fit_rate_random_walk_lo=fit["K_lo"],
        fit_rate_random_walk_hi=fit["K_hi"], fit_ramp=fit["R"], fit_gm_sigma=fit["gm_sigma"],
        fit_gm_tau_s=fit["gm_tau_s"], fit_rel_rms_residual=fit["rel_rms"], fit_max_rel_residual=fit["max_rel"],
        fit_chi2_per_dof=fit["chi2_per_dof"], record_length_s=float(record_s),
        required_record_length_s=float(need), warnings=tuple(warn),
    )


# --------------------------------------------------------------------------------------------
# datasheet units and grade (Table 1)
# --------------------------------------------------------------------------------------------

RAD_S_TO_DEG_H = 1.0 / DEG_H_TO_RAD_S
RAD_SQRT_S_TO_DEG_SQRT_H = 1.0 / DEG_SQRT_H_TO_RAD_SQRT_S


def datasheet_units(sensor: str, white: float, bias: float, rrw: float) -> dict:
    """Convert SI noise terms to datasheet units.

    gyro: N [rad/s/sqrt(Hz) = rad/sqrt(s)] -> ARW [deg/sqrt(h)]; B [rad/s] -> [deg/h];
    K [rad/s/sqrt(s)] -> [deg/h/sqrt(h)].
    acc: N [m/s^2/sqrt(Hz)] -> VRW [m/s/sqrt(h)]; B [m/s^2] -> [mg]; K [m/s^2/sqrt(s)] -> [m/s/h/sqrt(h)].
    """
    if sensor == "gyro":
        return {
            "white_noise_datasheet": white * RAD_SQRT_S_TO_DEG_SQRT_H, "white_noise_unit": "deg/sqrt(h)",
            "bias_instability_datasheet": bias * RAD_S_TO_DEG_H, "bias_instability_unit": "deg/h",
            "rate_random_walk_datasheet": rrw * RAD_S_TO_DEG_H * 60.0, "rate_random_walk_unit": "deg/h/sqrt(h)",
        }
    if sensor == "acc":
        return {
            "white_noise_datasheet": white * 60.0, "white_noise_unit": "m/s/sqrt(h)",
            "bias_instability_datasheet": bias / MG_TO_M_S2, "bias_instability_unit": "mg",
            "rate_random_walk_datasheet": rrw * 3600.0 * 60.0, "rate_random_walk_unit": "m/s/h/sqrt(h)",
        }
    raise ValueError(f"sensor must be 'gyro' or 'acc', got {sensor!r}")


def grade_sensor(sensor: str, bias_instability: float, white_noise: float) -> tuple[str, str]:
    """Quality grade of a sensor axis against Table 1 of the chapter, with the reason.

    Gyro: the best grade whose bias instability [deg/h] AND angular random walk [deg/sqrt(h)]
    example values are both met. Accelerometer: Table 1 gives no accelerometer noise terms; the
    only comparable entry is the pre-calibration bias [mg], so the in-run bias instability [mg] is
    compared with it (a necessary condition: a bias wandering by more than a grade's whole
    pre-calibration bias cannot be of that grade); ``"below consumer"`` when even consumer grade
    is missed.

    Parameters
    ----------
    bias_instability : float
        B in SI (rad/s or m/s^2).
    white_noise : float
        N in SI (rad/sqrt(s) or m/s^2/sqrt(Hz)); not used for accelerometers.

    Returns
    -------
    (grade, reason) : (str, str)
    """
    if sensor == "gyro":
        b = bias_instability * RAD_S_TO_DEG_H
        arw = white_noise * RAD_SQRT_S_TO_DEG_SQRT_H
        for name in GRADE_ORDER:
            g = GRADES[name]
            if b <= g.gyro_bias_instability_deg_h and arw <= g.gyro_arw_deg_sqrt_h:
                reason = (f"bias instability {b:.3g} deg/h <= {g.gyro_bias_instability_deg_h:g} and ARW {arw:.3g} "
                          f"deg/sqrt(h) <= {g.gyro_arw_deg_sqrt_h:g} ({name}, Table 1)")
                better = _better(name)
                if better is not None:
                    gb = GRADES[better]
                    miss = []
                    if b > gb.gyro_bias_instability_deg_h:
                        miss.append(f"bias instability > {gb.gyro_bias_instability_deg_h:g} deg/h")
                    if arw > gb.gyro_arw_deg_sqrt_h:
                        miss.append(f"ARW > {gb.gyro_arw_deg_sqrt_h:g} deg/sqrt(h)")
                    reason += f"; not {better}: " + " and ".join(miss)
                return name, reason
        g = GRADES["consumer"]
        miss = []
        if b > g.gyro_bias_instability_deg_h:
            miss.append(f"bias instability {b:.3g} deg/h > {g.gyro_bias_instability_deg_h:g}")
        if arw > g.gyro_arw_deg_sqrt_h:
            miss.append(f"ARW {arw:.3g} deg/sqrt(h) > {g.gyro_arw_deg_sqrt_h:g}")
        return BELOW_CONSUMER, " and ".join(miss) + " (consumer limits, Table 1)"
    if sensor == "acc":
        b = bias_instability / MG_TO_M_S2
        for name in GRADE_ORDER:
            g = GRADES[name]
            if b <= g.acc_bias_mg:
                reason = (f"bias instability {b:.3g} mg <= {name} pre-calibration bias {g.acc_bias_mg:g} mg "
                          "(Table 1 has no accelerometer noise terms; necessary condition only)")
                better = _better(name)
                if better is not None:
                    reason += f"; not {better}: > {GRADES[better].acc_bias_mg:g} mg"
                return name, reason
        return BELOW_CONSUMER, (f"bias instability {b:.3g} mg > consumer pre-calibration bias "
                                f"{GRADES['consumer'].acc_bias_mg:g} mg (Table 1)")
    raise ValueError(f"sensor must be 'gyro' or 'acc', got {sensor!r}")


def _better(name: str) -> Optional[str]:
    i = GRADE_ORDER.index(name)
    return GRADE_ORDER[i - 1] if i > 0 else None


# --------------------------------------------------------------------------------------------
# per-recording entry points
# --------------------------------------------------------------------------------------------

ALLAN_COLUMNS = ["sensor", "axis", "method", "tau_s", "adev", "adev_lo", "adev_hi", "n_clusters", "edf", "noise_alpha",
                 "fit_adev"]


def characterise(fs_hz: float, acc: np.ndarray, gyro: Optional[np.ndarray],
                 params: AllanParams = AllanParams()) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Allan curves and noise parameters of one static recording (rows without recording_id).

    Parameters
    ----------
    fs_hz : float
        Constant sample rate [Hz] (resample irregular stamps first; gaps invalidate the analysis).
    acc : (n, 3) array
        Specific force [m/s^2] (gravity included; the mean is removed per axis).
    gyro : (n, 3) array or None
        Angular rate [rad/s]; None (or all NaN) when the recording has no gyro.
    params : AllanParams

    Returns
    -------
    allan : DataFrame
        sensor (gyro/acc), axis (x/y/z), method (overlapping/non_overlapping), tau_s [s],
        adev, adev_lo, adev_hi [rad/s or m/s^2], n_clusters [terms], edf [-], noise_alpha [-],
        fit_adev [rad/s or m/s^2] (the fitted model at tau_s; overlapping rows only, else NaN).
    noise_parameters : DataFrame
        sensor, axis, white_noise [rad/s/sqrt(Hz) | m/s^2/sqrt(Hz)], bias_instability [rad/s | m/s^2],
        rate_random_walk [rad/s/sqrt(s) | m/s^2/sqrt(s)], grade, warnings ("; "-joined), and
        ``*_lo``/``*_hi``/``*_bound`` columns, datasheet-unit values (``*_datasheet``,
        ``*_unit``), ``fit_*`` model values, ``tau_bias_instability_s`` [s], ``record_length_s``,
        ``required_record_length_s`` [s], ``grade_reason``.
    """
    if not (isinstance(fs_hz, (int, float, np.floating, np.integer)) and np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be a positive sample rate in Hz, got {fs_hz!r}")
    n_max_all = 200_000
    if params.tau_grid == "all" and np.asarray(acc).shape[0] > n_max_all:
        raise ValueError(f"tau_grid = 'all' costs O(n^2): use 'octave' or 'decade' for records longer than "
                         f"{n_max_all} samples (this one has {np.asarray(acc).shape[0]})")
    sensors = [("acc", acc)]
    if gyro is not None:
        g = np.asarray(gyro, dtype=float)
        if not np.all(np.isnan(g)):
            sensors.append(("gyro", g))
    sensors.sort(key=lambda s: s[0] != "gyro")
    allan_rows: list[pd.DataFrame] = []
    noise_rows: list[dict] = []
    for sensor, arr in sensors:
        x = np.asarray(arr, dtype=float)
        if x.ndim != 2 or x.shape[1] != 3:
            raise DataError(f"{sensor} must be an (n, 3) array, got shape {x.shape}")
        if x.shape[0] < params.min_samples:
            raise DataError(f"{sensor}: {x.shape[0]} samples, the Allan analysis needs at least "
                            f"{params.min_samples} ({params.min_samples / fs_hz:.3g} s)")
        for k, axis in enumerate("xyz"):
            y = np.ascontiguousarray(x[:, k])
            if not np.all(np.isfinite(y)):
                raise DataError(f"{sensor} {axis}: NaN or infinite samples; the Allan analysis needs a gap-free record")
            curves = {}
            for method, ov in (("overlapping", True), ("non_overlapping", False)):
                c = allan_curve(y, fs_hz, params.tau_grid, ov, params.confidence, params.min_terms,
                                None, params.noise_id_min_points)
                curves[method] = c
                allan_rows.append(pd.DataFrame({
                    "sensor": sensor, "axis": axis, "method": method, "tau_s": c.taus, "adev": c.adev,
                    "adev_lo": c.adev_lo, "adev_hi": c.adev_hi, "n_clusters": c.n.astype(np.int64),
                    "edf": c.edf, "noise_alpha": c.alpha.astype(np.int64),
                }))
            nt = noise_terms(curves["overlapping"], params.slope_tolerance, params.bias_instability_rel_accuracy,
                             params.fit_gauss_markov, params.fit_model_error, params.bias_instability_min_edf)
            fitted = model_adev(curves["overlapping"].taus, nt.fit_quantization, nt.fit_white_noise,
                                nt.fit_bias_instability, nt.fit_rate_random_walk, nt.fit_ramp,
                                nt.fit_gm_sigma, nt.fit_gm_tau_s)
            allan_rows[-2]["fit_adev"] = fitted  # overlapping rows of this axis
            allan_rows[-1]["fit_adev"] = np.nan
            grade, reason = grade_sensor(sensor, nt.bias_instability, nt.white_noise)
            g_lo, _ = grade_sensor(sensor, nt.bias_instability_lo, nt.white_noise_lo)
            g_hi, _ = grade_sensor(sensor, nt.bias_instability_hi, nt.white_noise_hi)
            if g_lo != g_hi:
                reason += f"; borderline: the confidence interval spans {g_lo} to {g_hi}"
            row = {"sensor": sensor, "axis": axis, "white_noise": nt.white_noise,
                   "bias_instability": nt.bias_instability, "rate_random_walk": nt.rate_random_walk,
                   "grade": grade, "warnings": "; ".join(nt.warnings)}
            for name, val in nt.__dict__.items():
                if name not in row and name != "warnings":
                    row[name] = val
            row.update(datasheet_units(sensor, nt.white_noise, nt.bias_instability, nt.rate_random_walk))
            row["grade_reason"] = reason
            noise_rows.append(row)
    allan = pd.concat(allan_rows, ignore_index=True) if allan_rows else pd.DataFrame(columns=ALLAN_COLUMNS)
    return allan, pd.DataFrame(noise_rows)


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
    a = np.asarray(acc, dtype=float)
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
    norm = np.sqrt(np.sum(a[sl] ** 2, axis=1)).reshape(nw, w)
    def threshold(stds: np.ndarray, floor: float, cap: float) -> float:
        fin = stds[np.isfinite(stds)]
        q10 = float(np.percentile(fin, 10)) if fin.size else 0.0
        return min(max(floor, params.static_noise_factor * q10), cap)

    sa = np.nanstd(norm, axis=1)
    ok = sa <= threshold(sa, params.static_acc_std_m_s2, params.static_acc_std_max_m_s2)
    ok &= np.all(np.isfinite(norm), axis=1)
    if gyro is not None:
        g = np.asarray(gyro, dtype=float)
        if not np.all(np.isnan(g)):
            gs = np.nanstd(g[sl].reshape(nw, w, 3), axis=1)
            thr = threshold(gs.ravel(), params.static_gyro_std_rad_s, params.static_gyro_std_max_rad_s)
            ok &= np.all(gs <= thr, axis=1)
            ok &= np.all(np.isfinite(g[sl]).reshape(nw, w * 3), axis=1)
    tw = t[sl].reshape(nw, w)
    gap_in = np.max(np.diff(tw, axis=1), axis=1) > params.static_max_gap_factor * dt
    ok &= ~gap_in
    out: list[tuple[float, float]] = []
    start = None
    for i in range(nw):
        joined = start is not None and ok[i] and (tw[i, 0] - tw[i - 1, -1]) <= params.static_max_gap_factor * dt
        if ok[i] and start is None:
            start = i
        elif start is not None and not joined:
            if tw[i - 1, -1] - tw[start, 0] >= min_d:
                out.append((float(tw[start, 0]), float(tw[i - 1, -1])))
            start = i if ok[i] else None
    if start is not None and tw[nw - 1, -1] - tw[start, 0] >= min_d:
        out.append((float(tw[start, 0]), float(tw[nw - 1, -1])))
    return out
