"""Sensor error time-series models (chapter Sect. 2.1.3, eq. 2-5): generators and fits.

Models of an error series x(t) sampled every Δt:

* random constant (eq. 2):       x(t) = x(t-1)
* first-order Gauss-Markov (eq. 3): x(t) = exp(-Δt/γ)·x(t-1) + η(t), γ the correlation time
* random walk (eq. 4):           x(t) = x(t-1) + η(t)
* autoregressive AR(p) (eq. 5):  x(t) = Σ_i a_i·x(t-i) + η(t)

η is the *driving noise*: independent zero-mean variables of standard deviation σ_η. Every
generator accepts an explicit driving-noise array (so that several models can be driven by the
SAME noise, as in the chapter's Fig. 3) or a seeded ``numpy.random.Generator``.

GM limits: γ → ∞ gives the random walk (φ = exp(-Δt/γ) → 1); γ → 0 gives white noise (φ → 0).
The stationary variance of GM is σ_η² / (1 − φ²) and its autocorrelation at lag k is φ^k.

Fitting: the GM model is an AR(1) with coefficient φ = exp(-Δt/γ); φ and σ_η are estimated by
(conditional) maximum likelihood = least squares of x(t) on x(t-1) (a zero-mean process after
removing the series mean). AR(p) is fitted by Yule-Walker, with optional order selection by AIC.

Units: the series unit is whatever the bias is in (e.g. rad/s); Δt and γ in s. No I/O.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.errors import DataError


@dataclass(frozen=True)
class ErrorModelParams:
    """Tunable parameters of the error-model fits (TOML section ``[error_models]``).

    Attributes
    ----------
    ar_max_order : int
        Largest AR order tried by the AIC order selection (eq. 5).
    block_s : float
        Averaging block [s] used to turn a static recording's gyro output into a bias series.
    min_samples : int
        Fewest bias-series samples accepted for a fit.
    """

    ar_max_order: int = 5
    block_s: float = 1.0
    min_samples: int = 20

    def __post_init__(self) -> None:
        if self.ar_max_order < 1:
            raise ValueError(f"ErrorModelParams.ar_max_order must be >= 1, got {self.ar_max_order}")
        if not self.block_s > 0:
            raise ValueError(f"ErrorModelParams.block_s must be > 0, got {self.block_s}")
        if self.min_samples < 3:
            raise ValueError(f"ErrorModelParams.min_samples must be >= 3, got {self.min_samples}")


def _noise(n: int, sigma: float, noise: np.ndarray | None, rng: np.random.Generator | None) -> np.ndarray:
    if noise is not None:
        eta = np.asarray(noise, float)
        if eta.ndim != 1:
            raise ValueError(f"driving noise must be 1-D, got shape {eta.shape}")
        return eta
    if rng is None:
        raise ValueError("give either the driving noise array or a seeded numpy Generator (rng)")
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    return sigma * rng.standard_normal(n)


def random_constant(n: int, sigma: float = 1.0, rng: np.random.Generator | None = None, value: float | None = None) -> np.ndarray:
    """Random constant (eq. 2): x(t) = x(t-1), the value drawn once from N(0, σ²).

    Parameters
    ----------
    n : int
        Number of samples.
    sigma : float
        Standard deviation of the constant [series unit] (used when ``value`` is None).
    rng : numpy.random.Generator, optional
        Seeded generator for the draw.
    value : float, optional
        The constant itself, instead of a draw.

    Returns
    -------
    ndarray (n,)
    """
    if value is None:
        if rng is None:
            raise ValueError("give the constant value or a seeded numpy Generator (rng)")
        value = sigma * rng.standard_normal()
    return np.full(n, float(value))  # eq. 2


def _ar1(phi: float, eta: np.ndarray, x0) -> np.ndarray:
    """x(t) = φ·x(t-1) + η(t), vectorised with scipy's lfilter (exact recursion); ``eta`` (n,) with a
    float ``x0``, or (m, n) rows with (m,) starts (the same numbers as one call per row)."""
    from scipy.signal import lfilter

    if eta.size == 0:
        return eta.copy()
    zi = phi * np.asarray(x0, float)
    y, _ = lfilter([1.0], [1.0, -phi], eta, axis=-1, zi=zi[..., None] if eta.ndim > 1 else [float(zi)])
    return y


def gauss_markov(
    n: int,
    dt_s: float,
    tau_s: float,
    sigma_eta: float = 1.0,
    rng: np.random.Generator | None = None,
    noise: np.ndarray | None = None,
    x0: float = 0.0,
) -> np.ndarray:
    """First-order Gauss-Markov process (eq. 3): x(t) = exp(-Δt/γ)·x(t-1) + η(t).

    Parameters
    ----------
    n : int
        Number of samples (ignored when ``noise`` is given: its length is used).
    dt_s : float
        Sample interval Δt [s].
    tau_s : float
        Correlation time γ [s]; ``np.inf`` gives the random walk, 0 white noise.
    sigma_eta : float
        Driving-noise standard deviation [series unit] (when drawing the noise).
    rng : numpy.random.Generator, optional
    noise : ndarray, optional
        Explicit driving noise η (length n).
    x0 : float
        x(0) before the first driving sample (x(1) = φ·x0 + η(1)).

    Returns
    -------
    ndarray (n,)
    """
    _gm_phi(dt_s, tau_s)  # the parameters are checked before anything is drawn
    eta = _noise(n, sigma_eta, noise, rng)
    return _ar1(_gm_phi(dt_s, tau_s), eta, x0)  # eq. 3


def _gm_phi(dt_s: float, tau_s: float) -> float:
    """φ = exp(-Δt/γ) of eq. 3 (0 for γ = 0: white noise)."""
    if not dt_s > 0:
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    if not tau_s >= 0:
        raise ValueError(f"tau_s (correlation time) must be >= 0, got {tau_s!r}")
    return 0.0 if tau_s == 0 else float(np.exp(-dt_s / tau_s))


def gauss_markov_rows(dt_s: float, tau_s: float, noise: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """:func:`gauss_markov` of every row of ``noise`` at once (eq. 3).

    Parameters
    ----------
    dt_s, tau_s : float
        Δt and γ [s], as :func:`gauss_markov`.
    noise : ndarray (m, n)
        Driving noise η of m processes [series unit].
    x0 : ndarray (m,)
        Their values before the first driving sample [series unit].

    Returns
    -------
    ndarray (m, n): row i is ``gauss_markov(n, dt_s, tau_s, noise=noise[i], x0=x0[i])``.
    """
    eta = np.asarray(noise, float)
    if eta.ndim != 2 or np.shape(x0) != eta.shape[:1]:
        raise ValueError(f"noise must be (m, n) and x0 (m,), got {eta.shape} and {np.shape(x0)}")
    return _ar1(_gm_phi(dt_s, tau_s), eta, x0)  # eq. 3


def gm_driving_sigma(sigma_x: float, dt_s: float, tau_s: float) -> float:
    """Driving-noise σ_η [series unit] that gives a GM process the stationary std σ_x.

    σ_η = σ_x·sqrt(1 − exp(-2Δt/γ)).
    """
    if not (dt_s > 0 and tau_s > 0):
        raise ValueError("dt_s and tau_s must be > 0")
    return float(sigma_x * np.sqrt(-np.expm1(-2.0 * dt_s / tau_s)))


def random_walk(
    n: int, sigma_eta: float = 1.0, rng: np.random.Generator | None = None, noise: np.ndarray | None = None, x0: float = 0.0
) -> np.ndarray:
    """Random walk (eq. 4): x(t) = x(t-1) + η(t).

    Parameters
    ----------
    n : int
        Number of samples (ignored when ``noise`` is given).
    sigma_eta : float
        Increment standard deviation [series unit].
    rng : numpy.random.Generator, optional
    noise : ndarray, optional
        Explicit increments η.
    x0 : float
        Starting value.

    Returns
    -------
    ndarray (n,)
    """
    eta = _noise(n, sigma_eta, noise, rng)
    return x0 + np.cumsum(eta)  # eq. 4


def autoregressive(
    coefficients: np.ndarray,
    n: int,
    sigma_eta: float = 1.0,
    rng: np.random.Generator | None = None,
    noise: np.ndarray | None = None,
    x_init: np.ndarray | None = None,
) -> np.ndarray:
    """AR(p) process (eq. 5): x(t) = Σ_{i=1..p} a_i·x(t-i) + η(t).

    Parameters
    ----------
    coefficients : array (p,)
        a_1 … a_p (a_1 multiplies the previous sample).
    n : int
        Number of samples (ignored when ``noise`` is given).
    sigma_eta : float
        Driving-noise standard deviation [series unit].
    rng : numpy.random.Generator, optional
    noise : ndarray, optional
        Explicit driving noise η.
    x_init : array (p,), optional
        x(0), x(-1), …, x(1-p) before the first sample (zeros by default).

    Returns
    -------
    ndarray (n,)
    """
    from scipy.signal import lfilter, lfiltic

    a = np.atleast_1d(np.asarray(coefficients, float))
    if a.ndim != 1 or a.size == 0:
        raise ValueError("coefficients must be a non-empty 1-D array a_1..a_p")
    eta = _noise(n, sigma_eta, noise, rng)
    den = np.concatenate([[1.0], -a])  # eq. 5 as a recursive filter
    init = np.zeros(a.size) if x_init is None else np.asarray(x_init, float)
    if init.shape != a.shape:
        raise ValueError(f"x_init must have the AR order's length {a.size}")
    zi = lfiltic([1.0], den, y=init)
    y, _ = lfilter([1.0], den, eta, zi=zi)
    return y


def white_noise(n: int, sigma: float = 1.0, rng: np.random.Generator | None = None, noise: np.ndarray | None = None) -> np.ndarray:
    """White noise: the driving noise itself (GM with γ → 0)."""
    return _noise(n, sigma, noise, rng).copy()


# ----------------------------------------------------------------------------------- fitting


def _check_series(x: np.ndarray, min_samples: int) -> np.ndarray:
    x = np.asarray(x, float)
    if x.ndim != 1:
        raise DataError(f"bias series must be 1-D, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise DataError("bias series contains NaN or infinite values")
    if x.size < min_samples:
        raise DataError(f"bias series has {x.size} samples; at least {min_samples} are needed for an error-model fit")
    if np.ptp(x) == 0:
        raise DataError("bias series is constant: no stochastic model can be fitted")
    return x


@dataclass(frozen=True)
class GaussMarkovFit:
    """Result of :func:`fit_gauss_markov`.

    Attributes
    ----------
    phi : float
        AR(1) coefficient exp(-Δt/γ) [-].
    tau_s : float
        Correlation time γ [s] (inf when φ ≥ 1: a random walk; 0 when φ ≤ 0: white).
    sigma_eta : float
        Driving-noise standard deviation [series unit].
    sigma_x : float
        Stationary standard deviation σ_η/sqrt(1−φ²) [series unit] (inf for a random walk).
    mean : float
        Series mean removed before the fit [series unit].
    log_likelihood : float
        Conditional Gaussian log-likelihood.
    aic : float
        2·k − 2·logL with k = 3 (mean, φ, σ_η).
    n : int
        Samples used.
    """

    phi: float
    tau_s: float
    sigma_eta: float
    sigma_x: float
    mean: float
    log_likelihood: float
    aic: float
    n: int


def _gauss_loglik(resid: np.ndarray, sigma: float) -> float:
    m = resid.size
    return float(-0.5 * m * np.log(2 * np.pi * sigma**2) - 0.5 * np.sum(resid**2) / sigma**2)


def fit_gauss_markov(x: np.ndarray, dt_s: float, min_samples: int = 20) -> GaussMarkovFit:
    """Fit a first-order GM model (eq. 3) by conditional maximum likelihood (AR(1) least squares).

    Parameters
    ----------
    x : ndarray (n,)
        Bias series [any unit], evenly sampled.
    dt_s : float
        Sample interval Δt [s].
    min_samples : int
        Fewest samples accepted.

    Returns
    -------
    GaussMarkovFit
        γ = −Δt / ln φ.
    """
    if not dt_s > 0:
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    x = _check_series(x, min_samples)
    mean = float(x.mean())
    z = x - mean
    x0, x1 = z[:-1], z[1:]
    phi = float(np.dot(x0, x1) / np.dot(x0, x0))  # ML of φ given x(t-1) (eq. 3)
    resid = x1 - phi * x0
    sigma = float(np.sqrt(np.mean(resid**2)))
    if phi >= 1.0:
        tau, sx = float("inf"), float("inf")
    elif phi <= 0.0:
        tau, sx = 0.0, sigma / np.sqrt(1 - phi**2)
    else:
        tau, sx = -dt_s / np.log(phi), sigma / np.sqrt(1 - phi**2)
    ll = _gauss_loglik(resid, sigma)
    return GaussMarkovFit(phi, float(tau), sigma, float(sx), mean, ll, 2 * 3 - 2 * ll, int(x.size))


@dataclass(frozen=True)
class ARFit:
    """Result of :func:`fit_ar`.

    Attributes
    ----------
    coefficients : tuple of float
        a_1 … a_p of eq. 5.
    sigma_eta : float
        Driving-noise standard deviation [series unit] (one-step prediction residual).
    mean : float
        Series mean removed [series unit].
    log_likelihood, aic : float
        Conditional Gaussian log-likelihood of the residuals, AIC = 2(p+2) − 2 logL.
    order : int
    n : int
    """

    coefficients: tuple
    sigma_eta: float
    mean: float
    log_likelihood: float
    aic: float
    order: int
    n: int


def _yule_walker(z: np.ndarray, p: int) -> np.ndarray:
    from scipy.linalg import solve_toeplitz

    n = z.size
    r = np.array([np.dot(z[: n - k], z[k:]) / n for k in range(p + 1)])  # biased autocovariance
    return solve_toeplitz(r[:p], r[1 : p + 1])


def fit_ar(x: np.ndarray, order: int | None = None, max_order: int = 5, min_samples: int = 20) -> ARFit:
    """Fit an AR(p) model (eq. 5) by Yule-Walker; with ``order=None`` p is chosen by AIC.

    Parameters
    ----------
    x : ndarray (n,)
        Bias series [any unit], evenly sampled.
    order : int, optional
        AR order p; None selects p in 1..max_order by the smallest AIC (all candidates scored on
        the same samples, those after the first ``max_order``).
    max_order : int
    min_samples : int

    Returns
    -------
    ARFit
    """
    x = _check_series(x, min_samples)
    mean = float(x.mean())
    z = x - mean
    orders = [order] if order is not None else list(range(1, max_order + 1))
    if min(orders) < 1:
        raise ValueError(f"AR order must be >= 1, got {order}")
    p_max = max(orders)
    if z.size <= 2 * p_max + 2:
        raise DataError(f"bias series of {z.size} samples is too short for an AR({p_max}) fit")
    best: ARFit | None = None
    for p in orders:
        a = _yule_walker(z, p)
        # one-step prediction residuals on a common sample range t = p_max..n-1
        pred = sum(a[i] * z[p_max - 1 - i : z.size - 1 - i] for i in range(p))  # eq. 5
        resid = z[p_max:] - pred
        sigma = float(np.sqrt(np.mean(resid**2)))
        ll = _gauss_loglik(resid, sigma)
        aic = 2 * (p + 2) - 2 * ll
        fit = ARFit(tuple(float(v) for v in a), sigma, mean, ll, aic, p, int(x.size))
        if best is None or fit.aic < best.aic:
            best = fit
    assert best is not None  # orders is not empty (p_max above)
    return best


def bias_series(gyro: np.ndarray, fs_hz: float, block_s: float = 1.0) -> tuple[np.ndarray, float]:
    """Bias series of a static recording: the sensor output averaged over blocks of ``block_s``.

    Parameters
    ----------
    gyro : ndarray (n,) or (n, k)
        Sensor output at rest [rad/s or m/s^2], uniformly sampled.
    fs_hz : float
        Sampling rate [Hz].
    block_s : float
        Block length [s] (e.g. 1 s or 10 s); an incomplete last block is dropped.

    Returns
    -------
    series : ndarray (m,) or (m, k)
        Block means [input unit].
    dt_s : float
        Interval [s] of the series (the true block length, round(block_s·fs)/fs).
    """
    if not (fs_hz > 0 and block_s > 0):
        raise ValueError("fs_hz and block_s must be > 0")
    g = np.asarray(gyro, float)
    w = int(round(block_s * fs_hz))
    if w < 1:
        raise ValueError(f"block_s={block_s} s is shorter than one sample at {fs_hz} Hz")
    m = g.shape[0] // w
    if m < 1:
        raise DataError(f"recording of {g.shape[0]} samples is shorter than one {block_s} s block")
    blocks = g[: m * w].reshape((m, w) + g.shape[1:])
    return blocks.mean(axis=1), w / fs_hz


def fit_error_models(bias: np.ndarray, dt_s: float, params: ErrorModelParams = ErrorModelParams(), unit: str = "rad/s") -> pd.DataFrame:
    """Fit the error models of Sect. 2.1.3 to one bias series: rows for table ``error_model_fits``.

    Models: ``random_constant`` (eq. 2: the mean, and the residual std it leaves), ``gauss_markov``
    (eq. 3), ``random_walk`` (eq. 4: increment std), ``ar`` (eq. 5, order by AIC up to
    ``params.ar_max_order``).

    Parameters
    ----------
    bias : ndarray (n,)
        Bias series (e.g. :func:`bias_series` of a static recording) [``unit``].
    dt_s : float
        Interval of the series [s].
    params : ErrorModelParams
    unit : str
        Unit of the series, written into the ``unit`` column.

    Returns
    -------
    DataFrame
        Columns ``model, parameter, value, unit, log_likelihood, aic, n`` (log-likelihood and AIC
        repeated on each row of a model; for comparison between models on the same series) and
        ``note`` (:func:`unresolved_correlation_note` on the gauss_markov and random_walk rows, else None).
    """
    x = _check_series(bias, params.min_samples)
    rows: list[tuple] = []
    n = int(x.size)

    # random constant (eq. 2): x(t) = c, residual = white measurement scatter around c
    c = float(x.mean())
    s0 = float(x.std())
    ll0 = _gauss_loglik(x[1:] - c, s0)
    aic0 = 2 * 2 - 2 * ll0
    rows += [("random_constant", "value", c, unit, ll0, aic0, n), ("random_constant", "residual_std", s0, unit, ll0, aic0, n)]

    gm = fit_gauss_markov(x, dt_s, params.min_samples)
    rows += [
        ("gauss_markov", "correlation_time", gm.tau_s, "s", gm.log_likelihood, gm.aic, n),
        ("gauss_markov", "phi", gm.phi, "1", gm.log_likelihood, gm.aic, n),
        ("gauss_markov", "driving_sigma", gm.sigma_eta, unit, gm.log_likelihood, gm.aic, n),
        ("gauss_markov", "stationary_sigma", gm.sigma_x, unit, gm.log_likelihood, gm.aic, n),
        ("gauss_markov", "mean", gm.mean, unit, gm.log_likelihood, gm.aic, n),
    ]

    # random walk (eq. 4): increments η = x(t) − x(t-1)
    inc = np.diff(x)
    s_rw = float(np.sqrt(np.mean(inc**2)))
    ll_rw = _gauss_loglik(inc, s_rw)
    aic_rw = 2 * 1 - 2 * ll_rw
    rows += [
        ("random_walk", "driving_sigma", s_rw, unit, ll_rw, aic_rw, n),
        ("random_walk", "driving_sigma_per_sqrt_s", s_rw / np.sqrt(dt_s), f"{unit}/sqrt(s)", ll_rw, aic_rw, n),
    ]

    max_p = min(params.ar_max_order, max((n - 3) // 2 - 1, 1))
    ar = fit_ar(x, None, max_p, params.min_samples)
    rows.append(("ar", "order", float(ar.order), "1", ar.log_likelihood, ar.aic, n))
    rows += [("ar", f"a{i + 1}", v, "1", ar.log_likelihood, ar.aic, n) for i, v in enumerate(ar.coefficients)]
    rows.append(("ar", "driving_sigma", ar.sigma_eta, unit, ar.log_likelihood, ar.aic, n))
    out = pd.DataFrame(rows, columns=["model", "parameter", "value", "unit", "log_likelihood", "aic", "n"])
    note = unresolved_correlation_note(gm.tau_s, dt_s)
    out["note"] = [note if m in ("gauss_markov", "random_walk") else None for m in out["model"]]
    return out


#: Blocks a fitted Gauss–Markov correlation time must span for the bias correlation to be resolved
#: at that block length (φ = exp(−Δt/γ) ≥ exp(−1/3) ≈ 0.72 between neighbouring block means).
RESOLVED_BLOCKS = 3.0


def unresolved_correlation_note(tau_s: float, dt_s: float) -> str | None:
    """Why a GM (eq. 3) and a random-walk (eq. 4) fit say nothing about the bias drift, or None.

    A correlation time γ [s] shorter than :data:`RESOLVED_BLOCKS` intervals Δt [s] of the series
    means the block means are nearly white: white noise dominates at that averaging time, γ is a
    property of the block length (it grows with it; a bias instability, flicker, has no single
    correlation time) and the random walk's driving σ is the white noise's, not a drift
    (newuser6 M2: an ADIS16405 gyro at 1 s blocks gave γ = 0.45–0.84 s while its Allan curve
    falls to 40–80 s)."""
    if not (np.isfinite(tau_s) and tau_s < RESOLVED_BLOCKS * dt_s):
        return None
    return (f"correlation time {tau_s:.3g} s is shorter than {RESOLVED_BLOCKS:g} blocks of {dt_s:.3g} s: the "
            "block means are nearly white (white noise dominates at this averaging time), so the bias "
            "correlation is not resolved and the random walk's sigma is the white noise's, not a drift; read "
            "the bias drift from the Allan curve (bias instability, allan.md), or fit longer blocks "
            "([error_models] block_s)")


def fit_static_recording(
    gyro: np.ndarray, fs_hz: float, params: ErrorModelParams = ErrorModelParams(), sensor: str = "gyro", unit: str = "rad/s"
) -> pd.DataFrame:
    """Error-model fits of every axis of a static recording (rows for ``error_model_fits``).

    The output of each axis is averaged over blocks of ``params.block_s`` (:func:`bias_series`)
    and fitted with :func:`fit_error_models`. An axis too short for a fit is skipped.

    Parameters
    ----------
    gyro : ndarray (n, 3)
        Sensor output at rest [rad/s] (or an accelerometer [m/s^2] with ``sensor="acc"``).
    fs_hz : float
        Sampling rate [Hz].
    params : ErrorModelParams
    sensor, unit : str
        Written into the ``sensor`` and ``unit`` columns.

    Returns
    -------
    DataFrame
        ``sensor, axis, block_s, model, parameter, value, unit, log_likelihood, aic, n, note``
        (empty with these columns when no axis could be fitted).
    """
    g = np.asarray(gyro, float)
    if g.ndim != 2 or g.shape[1] != 3:
        raise DataError(f"static recording must have shape (n, 3), got {g.shape}")
    frames = []
    for j, axis in enumerate("xyz"):
        try:
            series, dt = bias_series(g[:, j], fs_hz, params.block_s)
            df = fit_error_models(series, dt, params, unit)
        except DataError:
            continue
        df.insert(0, "block_s", dt)
        df.insert(0, "axis", axis)
        df.insert(0, "sensor", sensor)
        frames.append(df)
    cols = ["sensor", "axis", "block_s", "model", "parameter", "value", "unit", "log_likelihood", "aic", "n", "note"]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=cols)
