"""Runs of consecutive True values in a boolean mask (index arithmetic, no units)."""
from __future__ import annotations

import numpy as np


def true_runs(mask: np.ndarray, joined: np.ndarray | None = None) -> list[tuple[int, int]]:
    """Half-open index ranges [start, end) of the runs of consecutive True in ``mask``.

    Parameters
    ----------
    mask : (n,) bool
    joined : (n − 1,) bool, optional
        Whether elements k and k + 1 may belong to one run (e.g. their time slots touch); a False
        splits a run there. Default: always.

    Returns
    -------
    list of (start, end) int, in order; empty when no element is True.
    """
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    link = m[:-1] & m[1:]
    if joined is not None:
        link &= np.asarray(joined, dtype=bool)
    starts = np.flatnonzero(m & ~np.concatenate([[False], link]))
    ends = np.flatnonzero(m & ~np.concatenate([link, [False]])) + 1
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]
