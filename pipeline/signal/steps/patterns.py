"""Step patterns p1…p6 (chapter 3.1, eq. 7–12) of a detected or inferred step.

The patterns p2…p6 are computed on the wider-band norm and vertical acceleration of
:class:`~pipeline.signal.preprocess.Preprocessed` (``norm_pattern``, ``vertical_pattern``), the
detection on the narrow-band ``norm``.

Pure numpy: no file I/O.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.signal.preprocess import Preprocessed
from pipeline.signal.steps.params import PATTERNS


def step_patterns(norm: np.ndarray, vertical: np.ndarray, fs_hz: float, i0: int, i1: int,
                  t_start_s: float, t_end_s: float, g_ms2: float) -> tuple[float, ...]:
    """Patterns p1…p6 of one step over samples i0 ≤ i < i1 (eq. 7–12).

    Parameters
    ----------
    norm, vertical : (n,) acceleration norm and vertical acceleration, m/s²
    fs_hz : sampling rate, Hz (the integral of eq. 10 is a rectangle sum, dt = 1/fs)
    i0, i1 : sample range of the step, t_s ≤ t < t_e
    t_start_s, t_end_s : step start and end, s
    g_ms2 : local gravity subtracted in eq. 10, m/s² (the crossing level)

    Returns
    -------
    (p1 1/s, p2 (m/s²)², p3 (m/s²)², p4 m/s, p5 m/s², p6 m/s²)
    """
    an = norm[i0:i1]
    av = vertical[i0:i1]
    p1 = 1.0 / (t_end_s - t_start_s)  # eq. 7
    if an.size == 0:
        return p1, np.nan, np.nan, np.nan, np.nan, np.nan
    p2 = float(np.var(an))  # eq. 8
    p3 = float(np.var(av))  # eq. 9
    p4 = float(np.sum(np.abs(an - g_ms2)) / fs_hz)  # eq. 10
    p5 = float(np.max(an) - np.min(an))  # eq. 11
    p6 = float(np.max(av) - np.min(av))  # eq. 12
    return p1, p2, p3, p4, p5, p6


def _piece_at(pre: Preprocessed, t_s: np.ndarray) -> np.ndarray:
    """Piece index of each time (s), −1 for a time in a hole between pieces."""
    i = np.clip(np.searchsorted(pre.t_s, t_s, side="right") - 1, 0, pre.t_s.size - 1)
    piece = pre.piece[i].copy()
    inside = t_s <= pre.t_s[i] + 1.0 / pre.fs_hz
    nxt = np.minimum(i + 1, pre.t_s.size - 1)
    inside |= pre.piece[nxt] == pre.piece[i]  # between two samples of one piece
    piece[~inside] = -1
    return piece


def _patterns_at(pre: Preprocessed, ts: float, te: float, level: float):
    """Patterns p1…p6 (eq. 7–12) of the samples of one piece in [ts, te); None when there are none."""
    k = _piece_at(pre, np.array([ts]))[0]
    if k < 0:
        return None
    sel = np.flatnonzero((pre.piece == k) & (pre.t_s >= ts) & (pre.t_s < te))
    if sel.size < 2:
        return None
    xp = pre.norm_pattern if pre.norm_pattern is not None else pre.norm
    v = pre.vertical_pattern if pre.vertical_pattern is not None else pre.vertical
    return step_patterns(xp[sel], v[sel], pre.fs_hz, 0, sel.size, ts, te, level)


def _impute_patterns(df: pd.DataFrame, bad: np.ndarray, exclude: np.ndarray | None = None, n_side: int = 4) -> None:
    """Replace p2…p6 of the ``bad`` rows by the median of up to n_side good neighbours each side.

    Good neighbours are rows neither ``bad`` nor ``exclude``d (inferred steps: a turn's short
    steps are no guide to the walking around a gap); the median of up to 2·n_side of them is
    robust to one odd neighbour.
    """
    good = np.flatnonzero(~bad & (~exclude if exclude is not None else True))
    if good.size == 0:
        return
    cols = [df.columns.get_loc(c) for c in PATTERNS[1:]]
    vals = df.iloc[:, cols].to_numpy(float)
    for i in np.flatnonzero(bad):
        pos = np.searchsorted(good, i)
        nb = np.concatenate([good[max(0, pos - n_side):pos], good[pos:pos + n_side]])
        df.iloc[i, cols] = np.median(vals[nb], axis=0)
