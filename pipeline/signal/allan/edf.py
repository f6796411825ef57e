"""Equivalent degrees of freedom of the Allan variance (Greenhall & Riley 2003) and its intervals.

An Allan-variance estimate is the mean of M squared, correlated Gaussian differences z_i, a
quadratic form whose cumulants are k_r = 2^(r-1) (r-1)! tr(R^r) / M^r for the correlation matrix
R of the z_i (Toeplitz: a stationary noise). Greenhall's EDF matches the first two:
edf = M^2 / tr(R^2). Where the EDF is small the quadratic form is more skewed than chi2(edf)/edf,
and the chi-squared interval is too wide (exactly: 73.1 % instead of 68.3 % for the overlapping
estimator of white noise at 4 clusters). The interval therefore also matches the third cumulant
(Pearson's three-moment approximation, a shifted and scaled chi-squared; `chi2_interval` with a
``skew`` factor c = M tr(R^3) / tr(R^2)^2, c = 1: chi-squared); c comes from Greenhall's model of R
(`skew_factor_array`) or from the data's own differences (`edf_measured`).
"""
from __future__ import annotations

import functools

import numpy as np
import scipy  # its submodules load on first use (scipy.stats, …)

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


#: Greenhall's stride of the reduced estimator for the skew factor (his case 2.3 uses the same
#: reduction of an overlapping estimator to fewer, wider-strided terms; S' = 16 gives c within
#: 0.5 % of the exact value from the eigenvalues of the full quadratic form, N = 1024, every m)
_SKEW_STRIDE = 16
#: Below m (d + 1) <= Jmax = 100 (m <= 33) the published algorithm models the sampling of the
#: data (its filter factor F' = m), which is what the data's own differences measure instead
MEASURED_EDF_MAX_M = 33
#: Terms per lag needed for `edf_measured` (the sum of squared lag correlations it rests on is
#: then biased by at most 2 lags / terms <= 1 %)
MEASURED_EDF_TERMS_PER_LAG = 200
_MEASURED_EDF_MAX_TERMS = 1 << 16


def _traces(rho: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sorted lag spans and cumulative weights of tr(R^2) and tr(R^3) for lag correlations rho.

    For the Toeplitz R of size M with R_ij = rho_|i-j| (rho_0 = 1, zero beyond lag L = len - 1),
    tr(R^2) = sum_j (M - |j|)_+ rho_j^2 and tr(R^3) = sum_{a,b} rho_a rho_b rho_{a+b} (M - span)_+
    (span = max(0, a, a+b) - min(0, a, a+b)); both are sum_k w_k (M - s_k)_+, evaluated for any
    (real) M from the spans s_k sorted with cumulative sums of w_k and w_k s_k (`_eval_traces`).
    """
    big_l = rho.size - 1
    j = np.arange(-big_l, big_l + 1)
    r = rho[np.abs(j)]
    a, b = np.meshgrid(j, j, indexing="ij")
    c = a + b
    ok = np.abs(c) <= big_l
    span3 = (np.maximum(0, np.maximum(a, c)) - np.minimum(0, np.minimum(a, c)))[ok].astype(np.float64)
    w3 = r[a[ok] + big_l] * r[b[ok] + big_l] * r[c[ok] + big_l]
    out = []
    for span, w in ((np.abs(j).astype(np.float64), r * r), (span3, w3)):
        order = np.argsort(span, kind="stable")
        s, w = span[order], w[order]
        out += [s, np.concatenate([[0.0], np.cumsum(w)]), np.concatenate([[0.0], np.cumsum(w * s)])]
    return tuple(out)  # type: ignore[return-value]


def _eval_traces(tr: tuple, terms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(edf, skew factor) of the mean of ``terms`` squared correlated terms, from `_traces`."""
    mm = np.asarray(terms, dtype=np.float64)
    vals = []
    for s, cw, cws in (tr[0:3], tr[3:6]):
        k = np.searchsorted(s, mm, side="left")  # the spans below M contribute M - s
        vals.append(mm * cw[k] - cws[k])
    tr2, tr3 = vals
    with np.errstate(divide="ignore", invalid="ignore"):
        return mm * mm / tr2, mm * tr3 / (tr2 * tr2)


@functools.lru_cache(maxsize=64)
def _model_traces(alpha: int, stride: int) -> tuple:
    """`_traces` of Greenhall's model: rho_j = sz(j / S) / sz(0), F' = inf, lags j <= (d + 1) S."""
    lags = np.arange(0, 3 * stride + 1, dtype=np.float64) / stride
    sz = _sz(lags, np.full(lags.size, np.inf), alpha)
    return _traces(sz / sz[0])


def skew_factor_array(alpha: np.ndarray, m: np.ndarray, n_samples: int, overlapping: bool = True) -> np.ndarray:
    """Skew factor c = M tr(R^3) / tr(R^2)^2 of the Allan-variance estimate in Greenhall's model.

    c is the third cumulant of the estimate relative to that of chi2(edf)/edf (c = 1: exactly
    chi-squared), for the correlations R of its M terms under power-law noise alpha; used by
    `chi2_interval`. An overlapping estimator (stride tau / S, S = m) is reduced, like Greenhall's
    case 2.3, to stride tau / 16 with M * 16 / m terms.

    Parameters
    ----------
    alpha : (k,) int array
        Noise types -2 ... 2 (c = 1 for alpha > 0, phase noise: the chi-squared interval).
    m : (k,) int array
        Averaging factors [samples].
    n_samples : int
        Rate samples in the record.
    overlapping : bool
        Overlapping or non-overlapping estimator.

    Returns
    -------
    (k,) float array
        c >= 1 [-], NaN where fewer than 2m + 1 phase points.
    """
    alpha = np.asarray(alpha, dtype=np.int64).ravel()
    mf = np.asarray(m, dtype=np.float64).ravel()
    n_phase = float(n_samples) + 1.0
    length = 1.0 + 2.0 * mf
    s = mf if overlapping else np.ones_like(mf)
    ok = n_phase >= length
    terms = np.where(ok, 1.0 + np.floor(s * (n_phase - np.where(ok, length, 0.0)) / mf), np.nan)
    out = np.where(ok, 1.0, np.nan)
    for a in np.unique(alpha[ok]):
        a = int(a)
        if a > 0:
            continue
        for sv in np.unique(np.minimum(s[ok & (alpha == a)], _SKEW_STRIDE)):
            sel = ok & (alpha == a) & (np.minimum(s, _SKEW_STRIDE) == sv)
            _, c = _eval_traces(_model_traces(a, int(sv)), terms[sel] * sv / s[sel])
            out[sel] = np.maximum(c, 1.0)
    return out


def edf_measured(s: np.ndarray, m: int, overlapping: bool = True) -> tuple[float, float]:
    """EDF and skew factor of the Allan variance at m from the correlations of the data's own terms.

    The terms z_i = S[i + 2m] - 2 S[i + m] + S[i] (stride 1 overlapping, m non-overlapping) of the
    estimate; their sample correlations rho_j up to lag 3m (overlapping) or 3 (non-overlapping),
    from the first at most 2^16 terms, give edf = M^2 / tr(R^2) (Bartlett) and the skew factor
    c = M tr(R^3) / tr(R^2)^2 of the M terms. This is the EDF Greenhall's formula computes, with
    the correlations read from the record instead of a pure power law: near the sampling rate the
    spectrum depends on how the rate was sampled (averaged over the interval, point-sampled,
    filtered; Greenhall's F') and on mixtures of noise types, which the data show directly. A
    point-sampled random walk (cumulative sum of white noise) has white differences at m = 1,
    edf = M, where the f^-2 model gives 0.89 M (F' = inf) or 0.76 M (F' = m).

    Parameters
    ----------
    s : (n + 1,) array
        Centred cumulative sum of the rate samples (`kernel.centered_cumsum`) [u * samples].
    m : int
        Averaging factor [samples], at most `MEASURED_EDF_MAX_M`.

    Returns
    -------
    (edf, c) : (float, float)
        NaN, NaN when m > `MEASURED_EDF_MAX_M` or fewer than `MEASURED_EDF_TERMS_PER_LAG` terms
        per lag (then the model is used).
    """
    m = int(m)
    n = s.size - 1
    stride = 1 if overlapping else m
    if m < 1 or m > MEASURED_EDF_MAX_M or n < 2 * m:
        return float("nan"), float("nan")
    terms = (n - 2 * m) // stride + 1
    big_l = 3 * m if overlapping else 3
    k = min(terms, _MEASURED_EDF_MAX_TERMS)
    if k < MEASURED_EDF_TERMS_PER_LAG * big_l:
        return float("nan"), float("nan")
    top = (k - 1) * stride + 1
    z = s[2 * m : 2 * m + top : stride] - 2.0 * s[m : m + top : stride] + s[0:top:stride]
    g = np.array([np.einsum("i,i->", z[: k - j], z[j:]) / (k - j) for j in range(big_l + 1)])
    if not g[0] > 0.0:
        return float("nan"), float("nan")
    edf, c = _eval_traces(_traces(g / g[0]), np.array([float(terms)]))
    if not (np.isfinite(edf[0]) and edf[0] > 0):
        return float("nan"), float("nan")
    return float(max(edf[0], 1.0)), float(max(c[0], 1.0))


def chi2_interval(dev: np.ndarray, edf: np.ndarray, confidence: float = ONE_SIGMA,
                  skew: np.ndarray | float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Confidence interval of a deviation from its EDF (NIST SP1065 eq. 45) and skew factor.

    skew c = 1: sigma^2 * edf / chi2_{1-p/2}(edf) <= true sigma^2 <= sigma^2 * edf / chi2_{p/2}(edf).
    c > 1 (Pearson's three-moment approximation): the estimate / true sigma^2 is distributed as
    (1 - 1/c) + (c / edf) chi2(edf / c^2), which has the mean 1, the variance 2 / edf of the EDF and
    c times the third cumulant of chi2(edf)/edf; the bounds divide by its quantiles.

    Parameters
    ----------
    dev : array [u]
        Deviations.
    edf : array [-]
        Equivalent degrees of freedom.
    confidence : float
        Two-sided confidence level.
    skew : array or float [-]
        Skew factor c >= 1 (`skew_factor_array`, `edf_measured`); NaN is read as 1.

    Returns
    -------
    (lo, hi) : arrays in the unit of ``dev``.
    """
    _check_confidence(confidence)
    dev = np.asarray(dev, dtype=float)
    edf = np.asarray(edf, dtype=float)
    c = np.asarray(skew, dtype=float)
    c = np.where(np.isfinite(c), np.maximum(c, 1.0), 1.0)
    p_lo = (1.0 - confidence) / 2.0
    with np.errstate(invalid="ignore", divide="ignore"):
        h = edf / (c * c)
        shift, scale = 1.0 - 1.0 / c, c / edf
        q_hi = shift + scale * scipy.stats.chi2.ppf(1.0 - p_lo, h)
        q_lo = shift + scale * scipy.stats.chi2.ppf(p_lo, h)
        lo = dev / np.sqrt(q_hi)
        hi = dev / np.sqrt(q_lo)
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
