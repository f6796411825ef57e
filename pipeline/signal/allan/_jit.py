"""Compiled inner loop of the overlapping Allan variance (numba; imported on first use).

The sum over i of (S[i+2m] - 2 S[i+m] + S[i])^2 for every tau in one pass over S, blocked: for
each block of ``block`` start indices i, every tau is summed before the next block, so S[i ...]
stays in cache for all taus, and on the octave grid the block S[i + 2m] of one tau is the block
S[i + m] of the next. Memory traffic is about one read of S per long tau instead of three (or of
ten with full-length temporaries), which is what limits this loop on a shared machine. Each
block's partial sum (vectorised: reassociated) is added to the tau's total, so the rounding
error grows with block + n / block terms, not with n.
"""
from __future__ import annotations

import os
from pathlib import Path

import numba
import numpy as np


def _user_cache_dir() -> str:
    """Where numba keeps the compiled kernel: the user's cache, never inside the installed package.

    numba's default writes ``__pycache__/*.nbi|nbc`` next to this file. In an installed
    ``site-packages/pipeline`` those files are not in pip's RECORD, so a later ``pip install -e .``
    leaves an empty ``pipeline/`` tree behind that shadows the editable install (``pdr-batch``
    then fails with ImportError). A user-set ``NUMBA_CACHE_DIR`` is respected.
    """
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "pdr-batch" / "numba")


if not numba.config.CACHE_DIR:  # type: ignore[attr-defined]  # numba.config is built at import
    numba.config.CACHE_DIR = _user_cache_dir()  # type: ignore[attr-defined]


@numba.njit(cache=True, fastmath={"reassoc", "nsz", "contract"}, nogil=True)
def oavar_sums(s: np.ndarray, ms: np.ndarray, block: int, out: np.ndarray) -> None:  # pragma: no cover
    """out[t] = sum over i = 0 ... len(s) - 2 m_t - 1 of (s[i + 2 m_t] - 2 s[i + m_t] + s[i])^2."""
    n = s.size
    for t in range(ms.size):
        out[t] = 0.0
    for a in range(0, n, block):
        for t in range(ms.size):
            m = ms[t]
            b = min(a + block, n - 2 * m)
            if b <= a:
                continue
            x0 = s[a:b]  # three views of one length: the compiler vectorises the loop over them
            x1 = s[a + m : b + m]
            x2 = s[a + 2 * m : b + 2 * m]
            acc = 0.0
            for i in range(b - a):
                v = x2[i] - 2.0 * x1[i] + x0[i]
                acc += v * v
            out[t] += acc
