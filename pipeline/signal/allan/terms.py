"""Noise terms read from an Allan curve: white noise N, bias instability B, rate random walk K."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from statistics import NormalDist
from typing import Optional

import numpy as np
import scipy  # its submodules load on first use (scipy.stats, …)

from pipeline.errors import DataError
from pipeline.signal.allan.curve import AllanCurve, local_slopes
from pipeline.signal.allan.edf import chi2_interval, required_record_length_s
from pipeline.signal.allan.fit import fit_noise_model
from pipeline.signal.allan.params import _BI_DIVISOR

_NAN = float("nan")


@dataclass(frozen=True)
class NoiseTerms:
    """Noise terms read from an Allan curve, in SI (u = rad/s or m/s^2).

    white_noise N [u/sqrt(Hz)] (= -1/2 line at tau = 1 s), bias_instability B [u]
    (= flat-region minimum / 0.664), rate_random_walk K [u*sqrt(Hz)] = [u/sqrt(s)] (+1/2 line at
    tau = 3 s); ``*_lo``/``*_hi`` confidence bounds; ``*_bound`` True when the value is an upper
    bound only; fitted-model values ``fit_*`` (quantisation Q [u*s], white, flicker, random walk,
    ramp R [u/s], optional Gauss-Markov sigma [u] and correlation time [s]); warnings.

    The one noise-terms type of the project: `noise_terms` fills every field from a curve; a
    model source (a Table 1 grade for the PDR error budget, `pipeline.simulate`) sets only
    ``white_noise``, ``bias_instability`` and ``rate_random_walk`` (the rest stay NaN / False).
    """

    white_noise: float = _NAN
    white_noise_lo: float = _NAN
    white_noise_hi: float = _NAN
    white_noise_bound: bool = False
    white_noise_extrapolated: bool = False
    bias_instability: float = _NAN
    bias_instability_lo: float = _NAN
    bias_instability_hi: float = _NAN
    bias_instability_bound: bool = False
    tau_bias_instability_s: float = _NAN
    rate_random_walk: float = _NAN
    rate_random_walk_lo: float = _NAN
    rate_random_walk_hi: float = _NAN
    rate_random_walk_bound: bool = False
    fit_quantization: float = _NAN
    fit_white_noise: float = _NAN
    fit_white_noise_lo: float = _NAN
    fit_white_noise_hi: float = _NAN
    fit_bias_instability: float = _NAN
    fit_bias_instability_lo: float = _NAN
    fit_bias_instability_hi: float = _NAN
    fit_rate_random_walk: float = _NAN
    fit_rate_random_walk_lo: float = _NAN
    fit_rate_random_walk_hi: float = _NAN
    fit_ramp: float = _NAN
    fit_gm_sigma: float = _NAN
    fit_gm_tau_s: float = _NAN
    fit_rel_rms_residual: float = _NAN
    fit_max_rel_residual: float = _NAN
    fit_chi2_per_dof: float = _NAN
    record_length_s: float = _NAN
    required_record_length_s: float = _NAN
    warnings: tuple[str, ...] = ()


def _weighted_log_mean(values: np.ndarray, weights: np.ndarray) -> float:
    return float(np.exp(np.sum(weights * np.log(values)) / np.sum(weights)))


def _line_interval(value: float, vals: np.ndarray, w: np.ndarray, cand: np.ndarray, d: np.ndarray,
                   lo: np.ndarray, hi: np.ndarray, edf: np.ndarray, confidence: float) -> tuple[float, float]:
    """Interval of a slope-line reading [u]: the chi-squared interval of its best point, widened
    (in log) by how much more the points scatter about the line than their own sampling error
    explains (the line's lack of fit).

    The points' weighted spread in log, ``spread``, holds their sampling scatter too: added whole,
    it made a clean white noise's 68 % interval 2-10x its error (36 of 36 axes covered, newuser6
    M6). Only the excess, sqrt(max(0, spread² − mean σ_i²)), widens the interval, σ_i being a
    point's log standard error, its log interval width / (2 z) at the curve's ``confidence``."""
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    j = cand[np.argmax(edf[cand])]
    lv = np.log(vals)
    mean = np.sum(w * lv) / np.sum(w)
    excess = 0.0
    if vals.size > 1:
        spread2 = float(np.sum(w * (lv - mean) ** 2) / np.sum(w))
        with np.errstate(divide="ignore"):
            sig = np.log(hi[cand] / lo[cand]) / (2.0 * z)
        sig2 = float(np.sum(w * sig**2) / np.sum(w)) if np.all(np.isfinite(sig)) else 0.0
        excess = z * math.sqrt(max(0.0, spread2 - sig2))
    s_lo = math.log(d[j] / lo[j]) if lo[j] > 0 else float("inf")
    s_hi = math.log(hi[j] / d[j])
    return (value * math.exp(-math.hypot(s_lo, excess)), value * math.exp(math.hypot(s_hi, excess)))


def _first_floor_minimum(d: np.ndarray, lo: np.ndarray, pool: np.ndarray) -> int:
    """Index of the flat region's first minimum: among the points ``pool`` (ascending indices), the
    first local minimum whose interval reaches the lowest point's value (the floor begins there:
    chapter 2.1.2, "the curve levels off"; IEEE 952 reads B at the flat region), not a later point
    that happens to lie lower within the scatter. d, lo: Allan deviation and its lower limit [u]."""
    g = int(pool[np.argmin(d[pool])])
    for k, i in enumerate(map(int, pool)):
        left = k == 0 or d[i] <= d[int(pool[k - 1])]
        right = k == pool.size - 1 or d[i] <= d[int(pool[k + 1])]
        if left and right and lo[i] <= d[g]:
            return i
    return g


def _widen_to_neighbours(n_lo: float, n_hi: float, d: np.ndarray, t: np.ndarray, cand: np.ndarray, imin: int,
                         out: np.ndarray) -> tuple[float, float]:
    """An extrapolated white noise's interval [u/sqrt(Hz)] widened to the readings
    sigma·sqrt(tau) at the tau just outside its -1/2 region (the points before the minimum).

    Where the -1/2 stretch is a point or two, its own interval is the sampling error of those
    points (ADIS16405 acc x: +-0.17 %), while the reading moves by 7-15 % one tau either side
    (newuser6 M8): the choice of tau is the larger uncertainty, and the interval says so. A
    stretch of three or more points fixes the line, and the readings beside it are bent by the
    terms that end it (a rate random walk: white + RRW logs read N +4 % at the next tau), so its
    interval is left as it is.
    ``d`` adev, ``t`` tau [s], ``cand`` the region's indices, ``imin`` the minimum's, ``out`` the
    excluded taus."""
    nb = [i for i in (int(cand.min()) - 1, int(cand.max()) + 1) if 0 <= i <= imin and not out[i]]
    if not nb or cand.size > 2:  # a longer stretch fixes the line; its neighbours are bent by other terms
        return n_lo, n_hi
    vals = d[nb] * np.sqrt(t[nb])
    return min(n_lo, float(vals.min())), max(n_hi, float(vals.max()))


def noise_terms(curve: AllanCurve, slope_tolerance: float = 0.15, rel_accuracy: float = 0.1,
                fit_gauss_markov: bool = False, model_error: float = 0.02, min_edf: float = 20.0,
                exclude: Optional[np.ndarray] = None) -> NoiseTerms:
    """Read white noise, bias instability and rate random walk from an Allan curve.

    Slope-line reading (IEEE Std 952 Annex C):

    * N: points before the minimum whose neighbouring segments both have slope -1/2 +-
      ``slope_tolerance``; the -1/2 line through them (weighted by 1 / (2 / edf + model_error^2))
      read at tau = 1 s; ``white_noise_extrapolated`` when the region does not include 1 s. Without
      such a region N <= min sigma sqrt(tau) (every term adds to the variance) is reported as an
      upper bound, with a warning; an extrapolated line more than 25 % away from the curve at
      tau = 1 s is warned about.
    * B: the flat region's first minimum (`_first_floor_minimum`, among points with EDF >=
      ``min_edf``) / 0.664; when later points lie lower within the scatter, its interval reaches
      down to the lowest of them (with a warning), beyond the scatter B is a bound. An upper bound
      (``bias_instability_bound``, lower limit 0) when the minimum is the longest tau (the curve
      has not levelled off), or the longest tau with that EDF while a later point is lower, or when white noise and a measured rate random walk explain it (their
      lines, added in variance, reach the one-sided 99 % lower limit of the minimum: no flicker
      floor resolved); a warning when the minimum is the shortest tau.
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
    exclude : (n,) bool array, optional
        Taus of the curve left out of every reading and of the fit (a periodic component holds
        too much of their variance: `periodic.periodic_share`); their neighbours' slopes are still
        measured on the whole curve.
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
    skew = curve.skew if curve.skew.size == curve.taus.size else np.ones(curve.taus.size)
    out = np.zeros(curve.taus.size, dtype=bool) if exclude is None else np.asarray(exclude, dtype=bool)
    if out.shape != curve.taus.shape:
        raise ValueError(f"exclude must have one flag per tau ({curve.taus.size}), got shape {out.shape}")
    if np.count_nonzero(good & ~out) < 3:
        out = np.zeros_like(out)  # too little left: read the whole curve (the caller's warning says why)
    t, d, lo, hi, edf, skew, out = t[good], d[good], lo[good], hi[good], edf[good], skew[good], out[good]
    slope = local_slopes(t, d)
    # the minimum among the points known well enough: the global minimum of a noisy flat region
    # sits on a low-EDF point that happens to be low (biased low)
    firm = np.flatnonzero((edf >= min_edf) & ~out)
    imin = _first_floor_minimum(d, lo, firm if firm.size else np.flatnonzero(~out))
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
        return ok_l & ok_r & ~out

    # weights: chi-squared information with the fit's model-error floor, so the many-EDF shortest
    # taus do not decide alone
    wts = 1.0 / (2.0 / edf + max(model_error, 1e-3) ** 2)
    cand = np.flatnonzero(on_line(-0.5) & (np.arange(t.size) <= imin))
    if cand.size:
        vals = d[cand] * np.sqrt(t[cand])
        n_w = _weighted_log_mean(vals, wts[cand])
        n_lo, n_hi = _line_interval(n_w, vals, wts[cand], cand, d, lo, hi, edf, curve.confidence)
        n_bound = False
        n_extrap = not (t[cand].min() <= 1.0 <= t[cand].max())
        if n_extrap:
            warn.append(f"white noise: -1/2 slope seen for tau {t[cand].min():.3g}-{t[cand].max():.3g} s, "
                        "extrapolated to tau = 1 s")
            n_lo, n_hi = _widen_to_neighbours(n_lo, n_hi, d, t, cand, imin, out)
        at_1s = np.flatnonzero((t[:-1] <= 1.0) & (t[1:] >= 1.0))
        periodic_at_1s = at_1s.size > 0 and bool(out[at_1s[0]] or out[at_1s[0] + 1])
        if n_extrap and t[0] <= 1.0 <= t[-1] and not periodic_at_1s:
            d1 = float(np.exp(np.interp(0.0, np.log(t), np.log(d))))  # the curve at tau = 1 s
            if n_w > 1.25 * d1 or n_w < 0.8 * d1:
                warn.append(f"white noise: the extrapolated -1/2 line is {n_w / d1:.2g}x the curve at tau = 1 s "
                            "(the output is filtered or correlated at short tau); N describes the noise at the "
                            "taus it was read from, not at 1 s")
    else:
        vals = d * np.sqrt(t)
        j = int(np.argmin(vals))
        n_w, n_lo, n_hi, n_bound = float(vals[j]), 0.0, float(hi[j] * np.sqrt(t[j])), True
        n_extrap = False
        warn.append("white noise: no -1/2 slope region; N is an upper bound (min of adev*sqrt(tau))")
    # --- rate random walk, +1/2 line read at tau = 3 s
    after = np.arange(t.size) > imin
    cand = np.flatnonzero(on_line(0.5) & after)
    if cand.size:
        vals = d[cand] * np.sqrt(3.0 / t[cand])
        k = _weighted_log_mean(vals, wts[cand])
        k_lo, k_hi = _line_interval(k, vals, wts[cand], cand, d, lo, hi, edf, curve.confidence)
        k_bound = False
    else:
        idx = np.flatnonzero((np.arange(t.size) >= imin) & ~out)
        vals = d[idx] * np.sqrt(3.0 / t[idx])
        j = idx[int(np.argmin(vals))]
        k = float(d[j] * np.sqrt(3.0 / t[j]))
        k_lo, k_hi, k_bound = 0.0, float(hi[j] * np.sqrt(3.0 / t[j])), True
        warn.append("rate random walk: no +1/2 slope after the minimum (record too short or RRW below the "
                    "flicker floor); K is an upper bound")
    if exclude is not None and np.any(exclude):
        fit_curve = replace(curve, edf=np.where(np.asarray(exclude, dtype=bool), np.nan, curve.edf))
    else:
        fit_curve = curve
    fit = fit_noise_model(fit_curve, fit_gauss_markov, curve.confidence, model_error)
    # --- bias instability, minimum / 0.664
    b = d[imin] / _BI_DIVISOR
    b_lo, b_hi = lo[imin] / _BI_DIVISOR, hi[imin] / _BI_DIVISOR
    b_bound = False
    # a flicker floor is resolved only when the curve at its minimum lies above the white-noise
    # line significantly (one-sided 99 %): otherwise white noise alone explains the minimum
    lo99 = float(chi2_interval(d[imin : imin + 1], edf[imin : imin + 1], 0.98, skew[imin : imin + 1])[0][0])
    # what the white-noise and (a measured) rate-random-walk line give at the minimum, added in
    # variance: sigma^2 = N^2 / tau + K^2 tau / 3 (IEEE 952 Table C.2)
    white_at_min = n_w / math.sqrt(t[imin])
    rrw_at_min = 0.0 if k_bound else k * math.sqrt(t[imin] / 3.0)
    lines_at_min = math.hypot(white_at_min, rrw_at_min)
    # beyond the firmly known taus the curve may go on falling (a 10-min record: the minimum of the
    # firm points sits at their longest tau, the points after it are lower): no flat region seen
    lower_after = np.flatnonzero((np.arange(t.size) > imin) & (d < d[imin]) & ~out)
    if imin == t.size - 1:
        b_bound = True
        warn.append("bias instability: curve still falling at the longest tau (no flat region); B is an "
                    "upper bound, record longer")
    elif lo99 <= lines_at_min:
        b_bound = True
        alone = "white noise alone" if rrw_at_min == 0.0 else "white noise and rate random walk together"
        warn.append(f"bias instability: the minimum at tau = {t[imin]:.3g} s is explained by {alone} "
                    "(no flicker floor above their lines, 99 %); B is an upper bound, record longer")
    elif not (fit["B"] > 0 and fit["B_lo"] > 0):
        # the slope-read K scatters (few EDF at long tau); the fit of every term at once is the
        # second opinion: it needs no flicker term when its B interval reaches 0
        b_bound = True
        warn.append(f"bias instability: the minimum at tau = {t[imin]:.3g} s is explained by the white-noise and "
                    "rate-random-walk terms together (the noise-model fit's B interval reaches 0: no flicker floor "
                    "resolved); B is an upper bound, record longer")
    elif firm.size and imin == firm[-1] and lower_after.size:
        b_bound = True
        j = int(lower_after[np.argmin(d[lower_after])])
        warn.append(f"bias instability: the minimum at tau = {t[imin]:.3g} s is the longest tau known with EDF >= "
                    f"{min_edf:g}, and the curve falls further beyond it (to {d[j]:.3g} at tau = {t[j]:.3g} s, EDF "
                    f"{edf[j]:.2g}): no flat region resolved; B is an upper bound, record longer")
    elif lower_after.size and float(hi[lower_after].min()) < lo[imin]:
        b_bound = True
        j = int(lower_after[np.argmin(hi[lower_after])])
        warn.append(f"bias instability: the curve falls below the first minimum (tau = {t[imin]:.3g} s) beyond its "
                    f"interval later (to {d[j]:.3g} at tau = {t[j]:.3g} s, EDF {edf[j]:.2g}): no flat region "
                    "resolved; B is an upper bound, record longer")
    elif imin == 0:
        warn.append("bias instability: minimum at the shortest tau (no white-noise region); B is not a flicker floor")
    elif abs(slope[imin]) > slope_tolerance:
        warn.append(f"bias instability: flat region not clearly resolved (slope {slope[imin]:+.2f} at the minimum)")
    if b_bound:
        b_lo = 0.0  # an upper bound: any smaller value, 0 included, fits the curve
    elif lower_after.size:
        # later points of the flat region lie lower, within the scatter: which tau B is read at is
        # part of its uncertainty, so its interval reaches down to the lowest of them
        j = int(lower_after[np.argmin(d[lower_after])])
        b_lo = min(b_lo, float(d[j]) / _BI_DIVISOR)
        warn.append(f"bias instability: read at the flat region's first minimum (tau = {t[imin]:.3g} s); the curve "
                    f"dips to {d[j]:.3g} at tau = {t[j]:.3g} s (EDF {edf[j]:.2g}, within the scatter), and B's "
                    f"interval covers a reading there ({d[j] / _BI_DIVISOR:.3g})")
    if t.size >= 3 and slope[-1] > 0.5 + 2 * slope_tolerance:
        warn.append(f"slope {slope[-1]:+.2f} at the longest tau: a rate ramp or drift (e.g. temperature) is present")
    # a poor fit is one whose residuals exceed both 10 % and what the points' own scatter explains
    # (chi-squared per degree of freedom above its 99th percentile)
    chi2_99 = float(scipy.stats.chi2.ppf(0.99, fit["dof"])) / fit["dof"]
    if fit["rel_rms"] > 0.1 and fit["chi2_per_dof"] > chi2_99:
        warn.append(f"model fit: rms relative residual {fit['rel_rms']:.3f} (> 0.10) and chi2/dof "
                    f"{fit['chi2_per_dof']:.2g} (> {chi2_99:.2g}): the power-law model describes the curve only "
                    "roughly; prefer the slope readings")
    record_s = curve.n_samples / curve.rate
    try:
        need = required_record_length_s(t[imin], curve.rate, rel_accuracy, curve.confidence, curve.overlapping)
    except ValueError:
        need = float("nan")
    if need > record_s:
        warn.append(f"bias instability: +-{rel_accuracy:.0%} needs {need / 3600:.3g} h of data, record is "
                    f"{record_s / 3600:.3g} h")
    return NoiseTerms(
        white_noise=float(n_w), white_noise_lo=float(n_lo), white_noise_hi=float(n_hi), white_noise_bound=n_bound, white_noise_extrapolated=bool(n_extrap),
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
