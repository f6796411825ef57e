"""Allan-variance kernels: tau grid, centred cumulative sum, overlapping and non-overlapping sums.

NIST SP1065 eq. 6-8 and chapter eq. 1 on the cumulative sum S of the mean-removed rate samples.
"""
from __future__ import annotations

from typing import Optional, Sequence, Union

import numpy as np

from pipeline.errors import DataError

_BLOCK = 4096  # start indices per block of the compiled overlapping loop (its three rows of S stay in L2)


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
    np.subtract(y, mu, out=s[1:], dtype=np.float64)  # in float64 whatever the input precision
    np.cumsum(s[1:], out=s[1:])  # sequential float64 additions, as allantools' frequency2phase
    return s


def _oavar(s: np.ndarray, ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan variance (NIST SP1065 eq. 7-8) of every averaging factor, and its term count.

    sigma^2(m) = 1 / (2 m^2 (N + 1 - 2m)) * sum_i (S[i+2m] - 2 S[i+m] + S[i])^2, with S the
    centred cumulative sum (`centered_cumsum`, N + 1 points) and m in samples; the sums come from
    the compiled, cache-blocked loop of `_jit.oavar_sums`.

    Returns
    -------
    avar : ndarray [u^2]
        0 where fewer than one term.
    n_terms : ndarray of int64
        N + 1 - 2m, clipped at 0.
    """
    from pipeline.signal.allan._jit import oavar_sums  # numba: compiled (or loaded from cache) on first use

    ms = np.ascontiguousarray(ms, dtype=np.int64)
    n_terms = np.maximum(s.size - 2 * ms, 0)
    sums = np.zeros(ms.size)
    ok = n_terms > 0
    if ok.any():
        part = np.empty(int(ok.sum()))
        with np.errstate(over="ignore"):
            oavar_sums(np.ascontiguousarray(s, dtype=np.float64), ms[ok], _BLOCK, part)
        sums[ok] = part
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        avar = np.where(ok, sums / (2.0 * np.maximum(n_terms, 1) * ms.astype(np.float64) ** 2), 0.0)
    return avar, n_terms.astype(np.int64)


def _avar_sum_nonoverlapping(s: np.ndarray, m: int) -> tuple[float, int]:
    """Sum of squared differences of consecutive disjoint cluster sums (eq. 1), and their number."""
    k = (s.size - 1) // m  # number of disjoint clusters N_b
    if k < 2:
        return 0.0, 0
    d = np.diff(s[: k * m + 1 : m])  # cluster sums
    v = np.diff(d)  # eq. 1: ybar(i+1) - ybar(i), times m
    return float(np.sum(np.square(v))), int(v.size)  # pairwise sum; no threaded BLAS on long vectors


def _validate_data(data: np.ndarray, rate: float) -> tuple[np.ndarray, float]:
    """The samples as an array and their mean (float64), or ValueError / DataError.

    A masked array with masked samples, complex samples, NaN / infinite samples and sums that
    overflow float64 are DataErrors (a mask without masked samples is dropped).
    """
    if not (isinstance(rate, (int, float, np.floating, np.integer)) and np.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive sample rate in Hz, got {rate!r}")
    if isinstance(data, np.ma.MaskedArray):
        n_masked = int(np.count_nonzero(np.ma.getmaskarray(data)))
        if n_masked:
            raise DataError(f"{n_masked} samples are masked; the Allan analysis needs a gap-free record: analyse "
                            "the unmasked stretches separately (or fill the gaps) and pass a plain array")
        data = np.ma.getdata(data)
    y = np.asarray(data)
    if y.ndim != 1:
        raise DataError(f"Allan deviation needs a 1-D series of rate samples, got shape {y.shape}")
    if not np.issubdtype(y.dtype, np.number):
        raise DataError(f"Allan deviation needs numeric samples, got dtype {y.dtype}")
    if np.issubdtype(y.dtype, np.complexfloating):
        raise DataError(f"Allan deviation needs real samples, got dtype {y.dtype}: analyse the real and imaginary "
                        "parts (or the magnitude) separately")
    if y.size < 3:
        raise DataError(f"Allan deviation needs at least 3 samples, got {y.size}")
    # the mean is finite exactly when every sample is (barring overflow): one pass instead of two
    with np.errstate(over="ignore", invalid="ignore"):
        mean = float(np.mean(y, dtype=np.float64))
    if not np.isfinite(mean):
        bad = int(np.size(y) - np.count_nonzero(np.isfinite(y)))
        if bad:
            raise DataError(f"{bad} samples are NaN or infinite; remove or repair them before the Allan analysis")
        raise DataError("the samples overflow float64 when summed; check the unit of the data")
    return y, mean
