"""Weighted least-squares fit of the power-law Allan-variance model (IEEE Std 952 Annex C)."""
from __future__ import annotations

import math

import numpy as np
import scipy  # its submodules load on first use (scipy.stats, …)

from pipeline.signal.allan.curve import AllanCurve
from pipeline.signal.allan.params import FLICKER_FACTOR, ONE_SIGMA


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
        point), ``rel_rms`` and ``max_rel`` over the points with edf >= 10, ``chi2_per_dof`` and its
        ``dof``.
        Points of the octave grid are correlated, so the bounds are optimistic.
    """
    ok = np.isfinite(curve.edf) & (curve.adev > 0)
    t = curve.taus[ok]
    av = curve.adev[ok] ** 2
    rel_se = np.sqrt(2.0 / curve.edf[ok] + model_error**2)
    base = np.column_stack([3.0 / t**2, 1.0 / t, np.full(t.size, FLICKER_FACTOR**2), t / 3.0, t**2 / 2.0])
    names = ["Q", "N", "B", "K", "R"]
    best: tuple | None = None
    gm_taus: list[float] = [float(v) for v in np.geomspace(t[0], t[-1], 25)] if fit_gauss_markov and t.size >= 4 else []
    gm_grid: list[float | None] = [None, *gm_taus]  # None: no Gauss-Markov term

    def solve(tc: float | None) -> tuple:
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
    assert best is not None  # gm_grid holds at least the fit without a Gauss-Markov term
    if best[2] is not None:
        # refine the Gauss-Markov correlation time between the neighbouring grid points
        i = gm_taus.index(best[2])
        lo_t = gm_taus[max(i - 1, 0)]
        hi_t = gm_taus[min(i + 1, len(gm_taus) - 1)]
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
                 "chi2_per_dof": float(rnorm**2 / dof), "dof": int(dof)}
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
