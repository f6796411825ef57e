"""Allan-variance kernels: tau grid, centred cumulative sum, overlapping and non-overlapping sums.

NIST SP1065 eq. 6-8 and chapter eq. 1 on the cumulative sum S of the mean-removed rate samples.
"""
from __future__ import annotations

from typing import Optional, Sequence, Union

import numpy as np

from pipeline.errors import DataError

_CHUNK = 32768  # samples per chunk of the overlapping kernel (the chunk's arrays stay in L2 cache)
_DOT = 8192  # length of each dot product: below OpenBLAS's threading threshold (10000), so no BLAS
# helper threads spin on a shared machine


def _sumsq(w: np.ndarray) -> float:
    """Sum of squares of a cache-resident chunk by single-threaded BLAS dots of <= _DOT elements."""
    acc = 0.0
    with np.errstate(over="ignore"):  # an overflow gives inf, reported as a DataError by the caller
        for j in range(0, w.size, _DOT):
            x = w[j : j + _DOT]
            acc += float(np.dot(x, x))
    return acc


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
