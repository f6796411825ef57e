"""Periodic (sinusoidal) components of a static record and their share of its Allan variance.

A sinusoid y(t) = A sin(2 pi f0 t) has the Allan variance (IEEE Std 952 Annex C, sinusoidal
noise)::

    sigma^2(tau) = A^2 sin^4(pi f0 tau) / (pi f0 tau)^2

a hump near tau = 0.37 / f0 and a fall steeper than any power-law noise after it (nulls at
tau = k / f0), which the slope-line readings of `terms.noise_terms` would take for white noise or a
flicker floor. In general, for a one-sided power spectral density G(f) [u^2/Hz] of rate data::

    sigma^2(tau) = integral_0^inf G(f) 2 sin^4(pi f tau) / (pi f tau)^2 df

so the lines found in a Welch spectrum give each tau's share of the Allan variance that is
periodic. Pure numpy/scipy, no I/O.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy  # its submodules (signal, ndimage, stats) load on first use: a no-op run imports none

#: Longest Welch window, 2^16 samples (0.0015 Hz bins at 100 Hz): a longer record averages more
#: windows instead (a 24 h record at 100 Hz: 263), which keeps the cost linear in its length.
_MAX_LOG2_WINDOW = 16
#: Spectral bins of the running median that estimates the background spectrum around a line.
_BACKGROUND_BINS = 31
#: Bins left unsearched at either end of the spectrum: there the running median has too few bins on
#: one side (and the Nyquist bin half the EDF).
_MIN_BIN = 16


@dataclass(frozen=True)
class PeriodicLine:
    """One narrow spectral line: frequency f_hz [Hz] of its highest bin, ratio [-] of that bin to
    the background spectrum around it, rms [u] (square root of the line's power above the
    background), and the bins it covers: freqs [Hz] and excess power per bin [u^2]."""

    f_hz: float
    ratio: float
    rms: float
    freqs: np.ndarray
    excess: np.ndarray


def periodic_lines(y: np.ndarray, rate: float, false_alarm: float = 0.001) -> list[PeriodicLine]:
    """Narrow lines of the Welch power spectral density of a rate record (sinusoids, hum, vibration).

    Welch estimate with Hann windows of 2^k samples (the largest power of two at most n / 8, about
    15 half-overlapping windows, and at most 2^16), each window's mean removed. The background is the running median
    of the spectrum over 31 bins scaled to a mean (unbiased for a spectrum that changes monotonically
    across the window: power-law noise, filter roll-off); a bin is part of a line when it exceeds the
    background by the chi-squared quantile of the estimate's EDF (36 K^2 / (19 K - 1) for K
    half-overlapping Hann windows, Percival & Walden) at ``false_alarm`` / (number of bins searched)
    (Bonferroni: about ``false_alarm`` chance of a line in white noise; measured 2 in 60 records at 0.01). Neighbouring bins within 3
    of each other form one line; its power is the excess over the background in its bins and 2 bins
    either side (the Hann main lobe).

    Parameters
    ----------
    y : (n,) array
        Rate samples [u] (rad/s or m/s^2), gap-free, n >= 512.
    rate : float
        Sample rate [Hz].
    false_alarm : float
        Probability of a spurious line in a record of white noise [-].

    Returns
    -------
    list of PeriodicLine
        Strongest (highest ratio) first; empty when the spectrum has no line.
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    if n < 512 or not np.all(np.isfinite(y)):
        return []
    nper = 1 << min(int(math.floor(math.log2(n / 8))), _MAX_LOG2_WINDOW)
    f, p, k = welch_psd(y, rate, nper)
    nu = 36.0 * k * k / (19.0 * k - 1.0)
    # the median of chi2(nu) / nu lies below its mean 1
    bg = scipy.ndimage.median_filter(p, size=_BACKGROUND_BINS, mode="nearest") / (scipy.stats.chi2.median(nu) / nu)
    n_search = f.size - 2 * _MIN_BIN  # the running median needs bins on both sides
    if n_search < 1:
        return []
    threshold = float(scipy.stats.chi2.isf(false_alarm / n_search, nu)) / nu
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(bg > 0, p / bg, 0.0)
    hit = np.flatnonzero(ratio[_MIN_BIN:f.size - _MIN_BIN] > threshold) + _MIN_BIN
    if hit.size == 0:
        return []
    df = float(f[1] - f[0])
    lines = []
    for g in np.split(hit, np.flatnonzero(np.diff(hit) > 3) + 1):
        sl = slice(max(int(g[0]) - 2, 0), min(int(g[-1]) + 2, f.size - 1) + 1)
        excess = np.clip(p[sl] - bg[sl], 0.0, None) * df
        j = int(g[np.argmax(ratio[g])])
        lines.append(PeriodicLine(float(f[j]), float(ratio[j]), float(math.sqrt(excess.sum())), f[sl].copy(), excess))
    return sorted(lines, key=lambda line: -line.ratio)


def welch_psd(y: np.ndarray, rate: float, nper: int) -> tuple[np.ndarray, np.ndarray, int]:
    """One-sided Welch power spectral density [u^2/Hz] of y [u] at rate [Hz]: periodic Hann windows
    of nper samples, half overlapping, each window's mean removed (as scipy.signal.welch with
    detrend="constant", evaluated in blocks of windows). Returns (f [Hz], psd, number of windows)."""
    step = nper // 2
    k = (y.size - nper) // step + 1
    win = scipy.signal.get_window("hann", nper)
    acc = np.zeros(nper // 2 + 1)
    view = np.lib.stride_tricks.sliding_window_view(y, nper)[::step][:k]
    block = max(1, (1 << 21) // nper)  # 2^21 samples (16 MB) per block
    for s in range(0, k, block):
        seg = view[s : s + block]
        spec = np.fft.rfft((seg - seg.mean(axis=1, keepdims=True)) * win, axis=1)
        acc += np.einsum("ij,ij->j", spec.real, spec.real) + np.einsum("ij,ij->j", spec.imag, spec.imag)
    psd = acc / (k * rate * float(np.sum(win**2)))
    psd[1 : -1 if nper % 2 == 0 else None] *= 2.0
    return np.fft.rfftfreq(nper, 1.0 / rate), psd, k


def line_allan_variance(lines: list[PeriodicLine], taus: np.ndarray) -> np.ndarray:
    """Allan variance [u^2] of the lines at each tau [s]: sum over their bins of excess power times
    the Allan transfer function 2 sin^4(pi f tau) / (pi f tau)^2 (IEEE Std 952 Annex C)."""
    taus = np.asarray(taus, dtype=float)
    out = np.zeros(taus.size)
    for line in lines:
        x = np.pi * np.outer(taus, line.freqs)
        with np.errstate(divide="ignore", invalid="ignore"):
            h = np.where(x > 0, 2.0 * np.sin(x) ** 4 / x**2, 0.0)
        out += h @ line.excess
    return out


def periodic_share(lines: list[PeriodicLine], taus: np.ndarray, adev: np.ndarray) -> np.ndarray:
    """Fraction [-] (0 ... 1) of the Allan variance adev^2 [u^2] at each tau [s] that the lines explain."""
    avar = np.asarray(adev, dtype=float) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(avar > 0, line_allan_variance(lines, taus) / avar, 0.0)
    return np.clip(np.nan_to_num(share), 0.0, 1.0)
