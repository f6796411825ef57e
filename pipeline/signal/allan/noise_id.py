"""Power-law noise identification of rate data (Riley & Greenhall 2004, lag-1 autocorrelation)."""
from __future__ import annotations

import numpy as np

_NOISE_ID_MAX_POINTS = 1 << 17  # lag-1 noise identification uses at most this many cluster averages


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
