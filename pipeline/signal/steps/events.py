"""Scoring detected step starts against reference step events (one-to-one matching, constant lag).

Pure numpy: no file I/O.
"""
from __future__ import annotations

import numpy as np


def match_events(detected_t, reference_t, tolerance_s: float, offset_s: float = 0.0) -> dict:
    """One-to-one matching of detected step times to reference step events.

    Detected times are shifted by ``-offset_s`` (the constant lag of the detector's step start
    behind the reference event) and matched greedily in order of increasing time difference,
    each detection and each reference used once, only pairs within ``tolerance_s``.

    Parameters
    ----------
    detected_t, reference_t : array_like, s
    tolerance_s : float, s
    offset_s : float, s (detected ≈ reference + offset_s)

    Returns
    -------
    dict with precision, recall, f1 (fractions), n_detected, n_reference, n_matched,
    mean_abs_timing_error_s and mean_timing_error_s (detected − offset − reference over matched
    pairs, s), median_offset_s (median raw detected − reference over matched pairs, s).
    """
    if tolerance_s <= 0:
        raise ValueError(f"tolerance_s must be > 0, got {tolerance_s}")
    d = np.sort(np.asarray(detected_t, float)) - offset_s
    r = np.sort(np.asarray(reference_t, float))
    matched, _, _ = _greedy_pairs(d, r, tolerance_s)
    m = len(matched)
    err = np.asarray(matched)
    precision = m / d.size if d.size else float("nan")
    recall = m / r.size if r.size else float("nan")
    f1 = 2 * precision * recall / (precision + recall) if m else 0.0
    return {
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "n_detected": int(d.size),
        "n_reference": int(r.size),
        "n_matched": m,
        "mean_abs_timing_error_s": float(np.mean(np.abs(err))) if m else float("nan"),
        "mean_timing_error_s": float(np.mean(err)) if m else float("nan"),
        "median_offset_s": float(np.median(err) + offset_s) if m else float("nan"),
    }


def _greedy_pairs(d: np.ndarray, r: np.ndarray, tolerance_s: float) -> tuple[list[float], np.ndarray, np.ndarray]:
    """One-to-one pairs of sorted detections d and references r (s) within tolerance, closest
    first: (d − r of each pair, s; used mask of d; used mask of r)."""
    pairs = []
    if d.size and r.size:
        # candidate pairs within tolerance (two-pointer over sorted arrays)
        lo = np.searchsorted(r, d - tolerance_s, side="left")
        hi = np.searchsorted(r, d + tolerance_s, side="right")
        for i in range(d.size):
            for j in range(lo[i], hi[i]):
                pairs.append((abs(d[i] - r[j]), i, j))
    pairs.sort()
    used_d = np.zeros(d.size, bool)
    used_r = np.zeros(r.size, bool)
    matched = []
    for _, i, j in pairs:
        if not used_d[i] and not used_r[j]:
            used_d[i] = used_r[j] = True
            matched.append(d[i] - r[j])
    return matched, used_d, used_r


MISS_REASONS = ("matched", "timing", "dropped", "weak", "none")


def miss_reasons(detected_t, reference_t, tolerance_s: float, crossings_t, crossing_ok,
                 offset_s: float = 0.0) -> np.ndarray:
    """Why each reference event is or is not matched (:func:`match_events`), one of
    :data:`MISS_REASONS`:

    - ``matched``;
    - ``timing``: a detection left unmatched lies within 2 × tolerance (a late or early contact,
      not a missing step);
    - ``dropped``: an upward crossing within tolerance passed the peak-height and rise-rate
      limits, and a later rule (minimum interval, periodicity, bout) removed it;
    - ``weak``: the only crossings within tolerance fail those limits;
    - ``none``: no upward crossing within tolerance at all.

    Parameters
    ----------
    detected_t : (m,) detected step starts, s; reference_t : (r,) reference events, s
    tolerance_s : s
    crossings_t : (c,) every upward crossing of the norm (:func:`~pipeline.signal.steps.detect.candidate_crossings`), s
    crossing_ok : (c,) bool, the crossings that pass the peak-height and rise-rate limits
    offset_s : the detector's constant lag behind the events, s (subtracted from detections and crossings)

    Returns
    -------
    (r,) str, in the order of ``np.sort(reference_t)``
    """
    d = np.sort(np.asarray(detected_t, float)) - offset_s
    r = np.sort(np.asarray(reference_t, float))
    _, used_d, used_r = _greedy_pairs(d, r, tolerance_s)
    c = np.asarray(crossings_t, float) - offset_s
    ok = np.asarray(crossing_ok, bool)
    free = d[~used_d]
    out = np.full(r.size, "none", dtype=object)
    for j, e in enumerate(r):
        near = np.abs(c - e) <= tolerance_s
        if used_r[j]:
            out[j] = "matched"
        elif free.size and np.min(np.abs(free - e)) <= 2 * tolerance_s:
            out[j] = "timing"
        elif (near & ok).any():
            out[j] = "dropped"
        elif near.any():
            out[j] = "weak"
    return out.astype(str)


def estimate_offset(detected_t, reference_t, max_offset_s: float = 0.5) -> float:
    """Constant lag of detections behind reference events, s: median of (nearest detection − event).

    Each reference event is paired with its nearest detection; pairs farther than max_offset_s are
    ignored. Returns NaN when nothing pairs.
    """
    d = np.sort(np.asarray(detected_t, float))
    r = np.asarray(reference_t, float)
    if d.size == 0 or r.size == 0:
        return float("nan")
    pos = np.clip(np.searchsorted(d, r), 1, d.size - 1) if d.size > 1 else np.zeros(r.size, int)
    cand = np.stack([d[np.maximum(pos - 1, 0)], d[pos]])
    diffs = cand - r
    best = diffs[np.argmin(np.abs(diffs), axis=0), np.arange(r.size)]
    best = best[np.abs(best) <= max_offset_s]
    return float(np.median(best)) if best.size else float("nan")
