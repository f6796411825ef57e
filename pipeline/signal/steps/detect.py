"""Step detection from the acceleration norm (chapter 3.1, steps 3–4).

Detection (3.1 step 3): a step starts at an upward crossing of the norm through the crossing
level ("g-crossing") that is followed by a rise rate and a peak height above limits, and that comes
long enough after the previous accepted crossing. Step 4: the step ends at the next start, or
``max_step_duration_s`` after its start, whichever is first; steps never span two pieces.

The crossing level. A phone's static norm is rarely 9.81 m/s² (scale-factor and offset errors
of a few percent, local gravity), and a fixed 9.81 then sits high or low on the step waveform,
where it misses or doubles crossings. The default level is therefore the recording's own: a
centred running mean of the norm (``level_mode = "running_mean"``), which follows both the sensor's
static norm and the walk's own mean (the norm's mean while walking exceeds the static norm a
little). ``"stationary"`` uses the median norm of the recording's stationary parts (falls back
to the piece mean), ``"mean"`` the mean norm of each piece, ``"fixed"`` a constant.

The thresholds follow the signal, not the recording: the peak height must exceed an absolute
floor (m/s²) and a fraction of the local amplitude (standard deviation of the norm over a few
seconds around the step), so that it scales with placement (hand, pocket, belt), with sensor
scale and with a quiet stretch inside a loud walk; the rise rate has an absolute floor (m/s³).
The minimum time between crossings is cadence-aware: an absolute floor, raised to a fraction of
the local median step interval measured in a first pass.

The local cadence. Where the norm is periodic, its autocorrelation
(:mod:`pipeline.signal.cadence`) gives the local step period, read as a stride when half the
period is not anti-correlated and two steps in it are a walking cadence. A placement that shows
the stride gives one crossing per stride; the steps the crossings skip are added
(:mod:`pipeline.signal.steps.bridging`, ``inferred``).

Walking is periodic, handling a phone is not: a crossing is kept only when the norm around it
repeats itself after one step or one stride (normalised autocorrelation ≥ ``min_periodicity``),
which rejects the crossings made while a phone is taken out of or put into a pocket or purse
before and after a walk; a crossing inside a turn (gyro) is exempt, since shuffling round on the
spot is not periodic. Runs of fewer than ``min_bout_steps`` steps are then dropped.

Pure numpy/scipy: no file I/O.
"""
from __future__ import annotations

import bisect

import numpy as np
import pandas as pd

from pipeline.signal.moving import moving_mean, moving_std, stationary_mask
from pipeline.signal.preprocess import Preprocessed
from pipeline.signal.runs import true_runs
from pipeline.signal.steps.bridging import (
    _with_lost_steps,
    cadence_fill,
    local_step_period,
    turn_steps,
    turning_mask,
    vertical_heading,
)
from pipeline.signal.steps.params import STEP_COLUMNS, StepParams
from pipeline.signal.steps.patterns import step_patterns


def crossing_level(norm: np.ndarray, fs_hz: float, params: StepParams) -> np.ndarray:
    """Crossing level of one continuous piece, m/s², per sample (see the module docstring)."""
    x = np.asarray(norm, float)
    if params.level_mode == "fixed":
        return np.full(x.size, params.level_fixed_ms2)
    if params.level_mode == "mean":
        return np.full(x.size, float(np.mean(x)))
    if params.level_mode == "stationary":
        still = stationary_mask(x, fs_hz, 1.0, params.stationary_std_ms2)  # a 1 s window, norm only
        if still.sum() >= fs_hz:  # at least 1 s of standing
            return np.full(x.size, float(np.median(x[still])))
        return np.full(x.size, float(np.mean(x)))
    n = max(1, min(int(round(params.level_window_s * fs_hz)), x.size))
    if params.level_mode == "running_median":
        from scipy import ndimage

        return ndimage.median_filter(x, size=n, mode="reflect")
    return moving_mean(x, n)


def _upward_crossings(x: np.ndarray, level: np.ndarray, edge: bool = False) -> np.ndarray:
    """Indices i with x[i-1] < level[i-1] and x[i] >= level[i]; with ``edge``, also 0 when
    x[0] >= level[0] and the norm rises from there (a piece that starts inside a step's rise: its
    crossing came before the first sample, but the heel strike that follows is in the piece)."""
    d = x - level
    idx = np.flatnonzero((d[:-1] < 0) & (d[1:] >= 0)) + 1
    if edge and d.size > 1 and d[0] >= 0 and d[1] > d[0]:
        idx = np.concatenate([[0], idx])
    return idx


def _candidates(x, level, amp, fs, p: StepParams, longest: np.ndarray | None = None):
    """Upward crossings with their sub-sample time offset, peak height and rise rate.

    ``longest`` (per sample, s, or None): the longest step there (:func:`longest_step`); the
    limit ``max_above_s`` grows with it by longest / ``max_step_duration_s`` (a slow step stays
    above the level longer).

    With ``edge_steps``, where the signal runs out at the piece's edges: a step whose crossing came
    before the first sample starts at it (:func:`_upward_crossings`); a crossing whose norm has
    not fallen back below the level when the piece ends within ``max_above_s`` (the file cut the
    step) is not rejected for that, once its peak is in the piece."""
    d = x - level
    idx = _upward_crossings(x, level, p.edge_steps)
    n = x.size
    search = max(2, int(round(p.peak_search_s * fs)))
    slope = np.gradient(x) * fs  # m/s³
    frac = np.zeros(idx.size)
    heights = np.zeros(idx.size)
    rises = np.zeros(idx.size)
    returns = np.ones(idx.size, bool)
    above = int(round(p.max_above_s * fs))
    neg = np.flatnonzero(d < 0)
    for k, i in enumerate(idx):
        if above > 0:
            pos = np.searchsorted(neg, i)
            own = above if longest is None else max(above, int(round(p.max_above_s * longest[i] / p.max_step_duration_s * fs)))
            lim = max(own, p.above_rel * (i - idx[k - 1])) if k > 0 and p.above_rel > 0 else own
            returns[k] = neg[pos] - i <= lim if pos < neg.size else (p.edge_steps and n - i <= lim)  # piece ended first
        if i == 0:  # the piece starts above the level, rising: its first sample
            frac[k] = 1.0
        else:
            d0, d1 = d[i - 1], d[i]
            frac[k] = d0 / (d0 - d1) if d1 != d0 else 0.0  # linear interpolation of the crossing
        j_end = min(n, i + search)
        seg = d[i:j_end]
        below = np.flatnonzero(seg < 0)
        stop = below[0] if below.size else seg.size
        stop = max(stop, 1)
        j_peak = int(np.argmax(seg[:stop]))
        heights[k] = seg[j_peak]
        if p.edge_steps and i + j_peak >= n - 1:
            returns[k] = False  # still rising when the piece ends: its peak (the heel strike) is not in it
        rises[k] = float(np.max(slope[max(i - 1, 0) : i + j_peak + 1]))
    ok = returns & (heights >= np.maximum(p.min_peak_height_ms2, p.peak_height_rel * amp[idx])) & (
        rises >= p.min_rise_rate_ms3
    )
    return idx, frac, heights, rises, ok


def candidate_crossings(norm: np.ndarray, fs_hz: float, params: StepParams,
                        longest: np.ndarray | None = None) -> dict:
    """Every upward crossing of one piece's norm through its crossing level (3.1 step 3), before
    any interval, periodicity or bout rule.

    Parameters
    ----------
    norm : (n,) acceleration norm, m/s², uniform at fs_hz
    fs_hz : sampling rate, Hz
    params : StepParams
    longest : (n,) longest step at each sample, s (:func:`longest_step`), or None: max_step_duration_s

    Returns
    -------
    dict of arrays, one entry per crossing: ``t_offset_s`` (s from the first sample, sub-sample),
    ``index``, ``peak_height_ms2``, ``rise_rate_ms3``, ``ok`` (passes the peak-height, rise-rate
    and return limits); and, per sample, ``level_ms2`` and ``amplitude_ms2`` (the local amplitude)
    """
    x = np.asarray(norm, float)
    level = crossing_level(x, fs_hz, params)
    amp = moving_std(x, int(round(params.amplitude_window_s * fs_hz)))
    idx, frac, heights, rises, ok = _candidates(x, level, amp, fs_hz, params, longest)
    return {"t_offset_s": (idx - 1 + frac) / fs_hz, "index": idx, "peak_height_ms2": heights,
            "rise_rate_ms3": rises, "ok": ok, "level_ms2": level, "amplitude_ms2": amp}


def longest_step(period_s: np.ndarray | None, fs_hz: float, max_step_s: float, rel: float) -> np.ndarray | float:
    """The longest step that may start at each sample, s: L = max(max_step_s, rel × T) where the
    norm is periodic with the autocorrelation step period T
    (:func:`~pipeline.signal.steps.bridging.local_step_period`) from that sample all through the
    next rel × T (the step it would start: a short periodic stretch inside handling or standing
    does not make a slow step), max_step_s elsewhere and when ``rel`` is 0.

    Parameters
    ----------
    period_s : (n,) local step period per sample, s (NaN: not periodic), or None
    fs_hz : sampling rate, Hz
    max_step_s : longest step at a normal cadence, s (``max_step_duration_s``, chapter 3.1 step 4)
    rel : dimensionless (``period_step_rel``)

    Returns
    -------
    (n,) s, or the scalar max_step_s when there is no period or rel is 0
    """
    if period_s is None or rel <= 0:
        return max_step_s
    T = np.asarray(period_s, float)
    n = T.size
    gaps = np.flatnonzero(~np.isfinite(T))
    pos = np.searchsorted(gaps, np.arange(n))
    next_gap = np.where(pos < gaps.size, gaps[np.minimum(pos, max(gaps.size - 1, 0))] if gaps.size else n, n)
    L = rel * np.nan_to_num(T, nan=0.0)  # s
    periodic = np.isfinite(T) & (next_gap - np.arange(n) >= np.ceil(L * fs_hz))  # through the would-be step
    return np.where(periodic, np.maximum(max_step_s, L), max_step_s)


def interval_longest(starts_s: np.ndarray, period_s: np.ndarray | None, fs_hz: float, max_step_s: float,
                     rel: float) -> np.ndarray:
    """The longest step allowed for each interval between consecutive starts, s.

    L_k = max(max_step_s, rel × T_k), T_k the median autocorrelation step period
    (:func:`~pipeline.signal.steps.bridging.local_step_period`) over [t_k, t_{k+1}], when the norm is
    periodic at every sample of it (as :func:`~pipeline.signal.steps.bridging.cadence_fill`
    asks); max_step_s where it is not (a pause, handling, standing) and when ``rel`` is 0: an
    interval I_k ≤ L_k is one step (:func:`bout_links`).

    Parameters
    ----------
    starts_s : (m,) sorted step starts, s from the piece's first sample
    period_s : (n,) local step period per sample of the piece, s (NaN: not periodic), or None
    fs_hz : sampling rate, Hz
    max_step_s : longest step at a normal cadence, s (``max_step_duration_s``, chapter 3.1 step 4)
    rel : dimensionless (``period_step_rel``)

    Returns
    -------
    (m − 1,) s
    """
    t = np.asarray(starts_s, float)
    out = np.full(max(t.size - 1, 0), float(max_step_s))
    if period_s is None or rel <= 0 or t.size < 2:
        return out
    T = np.asarray(period_s, float)
    for k, (a, b) in enumerate(zip(t[:-1], t[1:], strict=True)):
        i0, i1 = max(int(np.ceil(a * fs_hz)), 0), min(int(np.floor(b * fs_hz)) + 1, T.size)
        v = T[i0:i1]
        if v.size and np.all(np.isfinite(v)):
            out[k] = max(max_step_s, rel * float(np.median(v)))
    return out


def _select(times: np.ndarray, min_interval: np.ndarray) -> np.ndarray:
    """Greedy selection: keep a crossing when it is at least min_interval after the last kept one."""
    keep = np.zeros(times.size, bool)
    last = -np.inf
    for k, t in enumerate(times):
        if t - last >= min_interval[k]:
            keep[k] = True
            last = t
    return keep


def _local_median_interval(t_kept: np.ndarray, t_query: np.ndarray, window_s: float, max_s: float) -> np.ndarray:
    """Median of the step intervals (shorter than max_s) whose midpoints lie within ±window/2."""
    if t_kept.size < 3:
        return np.full(t_query.size, np.nan)
    iv = np.diff(t_kept)
    mid = t_kept[:-1] + iv / 2
    good = iv < max_s
    iv, mid = iv[good], mid[good]
    out = np.full(t_query.size, np.nan)
    if iv.size == 0:
        return out
    lo = np.searchsorted(mid, t_query - window_s / 2)
    hi = np.searchsorted(mid, t_query + window_s / 2)
    for k in range(t_query.size):
        if hi[k] - lo[k] >= 3:
            out[k] = np.median(iv[lo[k] : hi[k]])
    return out


def _select_best(times: np.ndarray, heights: np.ndarray, min_interval: np.ndarray) -> np.ndarray:
    """Keep crossings at least min_interval apart, resolving conflicts in favour of higher peaks.

    Candidates are visited from the highest peak down; one is kept when no already kept
    crossing lies within its minimum interval on either side.
    """
    order = np.argsort(-heights, kind="stable")
    keep = np.zeros(times.size, bool)
    kept_t: list[float] = []
    for k in order:
        t = float(times[k])
        pos = bisect.bisect_left(kept_t, t)  # = np.searchsorted(kept_t, t), without converting the list
        if pos > 0 and t - kept_t[pos - 1] < min_interval[k]:
            continue
        if pos < len(kept_t) and kept_t[pos] - t < min_interval[k]:
            continue
        kept_t.insert(pos, t)
        keep[k] = True
    return keep


def periodicity(d: np.ndarray, fs_hz: float, idx: np.ndarray, window_s: float, min_lag_s: float,
                max_lag_s: float) -> np.ndarray:
    """Largest normalised autocorrelation of ``d`` around each index over a range of lags.

    For a window w of ``window_s`` centred on sample i, r(L) = Σ w·w_L / sqrt(Σ w² Σ w_L²) where
    w_L is the same window shifted by L samples forward or backward (each direction where it
    stays inside the signal); the result is the max over both directions and over L in
    [min_lag_s, max_lag_s] of r(L). Cost: O(m · lags · window) per piece.

    Parameters
    ----------
    d : (n,) norm minus its crossing level, m/s²
    fs_hz : sampling rate, Hz
    idx : (m,) sample indices of the candidate step starts
    window_s, min_lag_s, max_lag_s : window length and lag range, s

    Returns
    -------
    (m,) float in [-1, 1] (0 where the signal is too short or flat)
    """
    n = d.size
    half = max(1, int(round(window_s * fs_hz / 2)))
    lags = np.arange(max(1, int(round(min_lag_s * fs_hz))), max(2, int(round(max_lag_s * fs_hz))) + 1)
    out = np.zeros(idx.size)
    views: dict[int, np.ndarray] = {}
    for k, i in enumerate(idx):
        a0, a1 = max(0, i - half), min(n, i + half)
        w = d[a0:a1]
        if w.size not in views:  # every window of this length, as a view (no copy)
            views[w.size] = np.lib.stride_tricks.sliding_window_view(d, w.size)
        windows = views[w.size]
        best = 0.0
        for sign in (1, -1):
            ok = (a0 + sign * lags >= 0) & (a1 + sign * lags <= n)
            if not ok.any():
                continue
            L = sign * lags[ok]
            seg = windows[a0 + L]  # (nl, len(w)): d[a0 + lag : a1 + lag] for each lag
            num = seg @ w
            den = np.sqrt(np.sum(seg * seg, axis=1) * np.dot(w, w))
            r = np.where(den > 1e-12, num / np.maximum(den, 1e-12), 0.0)
            best = max(best, float(r.max()))
        out[k] = best
    return out


def detect_step_starts(norm: np.ndarray, fs_hz: float, params: StepParams | None = None,
                       turning: np.ndarray | None = None, heading_rad: np.ndarray | None = None):
    """Step starts in one continuous, uniformly sampled piece of the acceleration norm.

    Parameters
    ----------
    norm : (n,) acceleration norm, m/s² (eq. 6), uniform at fs_hz
    fs_hz : sampling rate, Hz
    params : StepParams
    turning : (n,) bool or None, samples inside a turn (:func:`turning_mask`): steps on the spot
        are not periodic, so a start there is exempt from the periodicity rule
    heading_rad : (n,) heading (eq. 17), rad, or None: with ``turning``, a slow step of a turn
        links into its bout (:func:`turn_steps`, ``turn_gap_s``)

    Returns
    -------
    dict of arrays (one entry per step): ``t_offset_s`` start time from the first sample, s
    (sub-sample, linear interpolation of the crossing); ``index`` sample index at or just after the
    crossing; ``level_ms2``; ``peak_height_ms2``; ``rise_rate_ms3``; ``filled`` (added by
    :func:`cadence_fill`); ``extended`` (:func:`extend_bouts`); ``longest_s`` the longest step
    of the interval to the next start, s (:func:`interval_longest`: ``max_step_duration_s``, or
    more in slow walking with ``period_step_rel``; ``max_step_duration_s`` for the last).
    """
    p = params or StepParams()
    x = np.asarray(norm, float)
    empty = {k: np.zeros(0) for k in ("t_offset_s", "level_ms2", "peak_height_ms2", "rise_rate_ms3")}
    empty["index"] = np.zeros(0, int)
    empty["filled"] = np.zeros(0, bool)
    empty["extended"] = np.zeros(0, bool)
    empty["longest_s"] = np.zeros(0)
    if x.size < 3:
        return empty
    period = (local_step_period(x, fs_hz, p.stride_fill_max_sps if p.stride_fill_max_sps > 0 else 1e-9)
              if p.period_step_rel > 0 or p.stride_fill_max_sps > 0 else None)
    longest_here = longest_step(period, fs_hz, p.max_step_duration_s, p.period_step_rel)
    longest = None if np.isscalar(longest_here) else np.asarray(longest_here, float)
    cc = candidate_crossings(x, fs_hz, p, longest)
    level, ok = cc["level_ms2"], cc["ok"]
    idx, heights, rises, times = cc["index"][ok], cc["peak_height_ms2"][ok], cc["rise_rate_ms3"][ok], cc["t_offset_s"][ok]
    # pass 1: absolute minimum interval (3.1 step 3)
    keep = _select(times, np.full(times.size, p.min_step_interval_s))
    if p.cadence_fraction > 0 and keep.sum() >= 3:
        # pass 2: cadence-aware minimum interval
        med = _local_median_interval(times[keep], times, p.cadence_window_s, p.max_step_duration_s)
        min_iv = np.where(np.isfinite(med), np.maximum(p.min_step_interval_s, p.cadence_fraction * med),
                          p.min_step_interval_s)
        # where several candidates compete inside one interval, prefer the one with the larger peak:
        keep = _select_best(times, heights, min_iv)
    filled = np.zeros(times.size, bool)
    if p.stride_fill_max_sps > 0 and keep.sum() >= 2 and period is not None:
        add_t = cadence_fill(times[keep], period, fs_hz, p.bridge_max_s)
        if add_t.size:
            add_i = np.clip(np.floor(add_t * fs_hz).astype(int) + 1, 1, x.size - 1)
            times = np.concatenate([times, add_t])
            idx = np.concatenate([idx, add_i])
            heights = np.concatenate([heights, (x - level)[add_i]])
            rises = np.concatenate([rises, np.full(add_t.size, np.nan)])
            keep = np.concatenate([keep, np.ones(add_t.size, bool)])
            filled = np.concatenate([filled, np.ones(add_t.size, bool)])
            order = np.argsort(times, kind="stable")
            times, idx, heights, rises, keep, filled = (a[order] for a in (times, idx, heights, rises, keep, filled))
    pool = keep & ~filled  # crossings that pass the step rules: what a bout may grow by (extend_bouts)
    # the longest step at each start, s (the limits of a slow step's crossing and periodicity)
    step_max = np.full(times.size, p.max_step_duration_s) if longest is None else longest[idx]

    def limits(k: np.ndarray) -> np.ndarray:  # the longest step of each interval between the starts k (sorted)
        return interval_longest(times[k], period, fs_hz, p.max_step_duration_s, p.period_step_rel)
    if p.min_periodicity > 0 and keep.any():
        kidx = np.flatnonzero(keep)
        max_lag = max(2 * p.max_step_duration_s, p.bout_gap_s)  # a stride, or one slow step
        r = periodicity(x - level, fs_hz, idx[kidx], p.periodicity_window_s, p.periodicity_min_lag_s, max_lag)
        slow = step_max[kidx] > p.max_step_duration_s
        if slow.any():  # a slow walk's stride: lags up to two of its longest steps
            r[slow] = periodicity(x - level, fs_hz, idx[kidx[slow]], p.periodicity_window_s, p.periodicity_min_lag_s,
                                  max(max_lag, 2 * float(step_max[kidx[slow]].max())))
        aperiodic = r < p.min_periodicity
        if turning is not None:
            aperiodic &= ~turning[idx[kidx]]
        keep[kidx[aperiodic]] = False

    def turn_step_of(k: np.ndarray) -> np.ndarray | None:  # slow turn steps between the starts k (sorted)
        if heading_rad is None or turning is None:
            return None
        return turn_steps(turning[idx[k]], heading_rad[idx[k]], np.deg2rad(p.bridge_turn_deg))

    kidx = np.flatnonzero(keep)
    keep[kidx] = bout_mask(times[kidx], limits(kidx), int(p.min_bout_steps), p.bout_gap_s, p.bout_rhythm,
                           turn_step_of(kidx), p.turn_gap_s)
    if p.bout_end_rel > 0 and keep.any():
        kidx = np.flatnonzero(keep)
        kh = heights[kidx]
        links = bout_links(times[kidx], limits(kidx), p.bout_gap_s, p.bout_rhythm, turn_step_of(kidx),
                           p.turn_gap_s)
        bout_id = np.concatenate([[0], np.cumsum(~links)])
        for b in np.unique(bout_id):
            members = np.flatnonzero(bout_id == b)
            if members.size >= 3 and kh[members[-1]] < p.bout_end_rel * np.nanmedian(kh[members]):
                keep[kidx[members[-1]]] = False
    extended = np.zeros(times.size, bool)
    if p.extend_max_gap_s > 0 and keep.any():
        extended = extend_bouts(times, heights, idx, x - level, fs_hz, keep, pool, p)
        keep |= extended
    kidx = np.flatnonzero(keep)
    step_limit = np.append(limits(kidx), p.max_step_duration_s)  # of each kept start's interval to the next
    return {
        "t_offset_s": times[keep],
        "index": idx[keep],
        "level_ms2": level[idx[keep]],
        "peak_height_ms2": heights[keep],
        "rise_rate_ms3": rises[keep],
        "filled": filled[keep],
        "extended": extended[keep],
        "longest_s": step_limit,
    }


def step_similarity(d: np.ndarray, fs_hz: float, members: np.ndarray, cands: np.ndarray,
                    period_s: float) -> np.ndarray:
    """How much each candidate crossing's step looks like the steps of its bout.

    One step cycle of the norm around each crossing, [i − T/4, i + 3T/4) with T the bout's step
    period, is centred and scaled to unit norm; the bout's template is the mean of its members'
    cycles, and a candidate's similarity is the correlation of its cycle with the template
    (Pearson's r: independent of the candidate's amplitude, so a quieter step of the same gait
    still matches, while the settling of the norm when a walk stops, or handling the device,
    does not).

    Parameters
    ----------
    d : (n,) norm minus its crossing level, m/s²
    fs_hz : sampling rate, Hz
    members : (m,) sample indices of the bout's step starts
    cands : (c,) sample indices of the candidate crossings
    period_s : the bout's step period, s

    Returns
    -------
    (c,) dimensionless in [−1, 1] (0 where a cycle runs off the piece or is flat)
    """
    n = d.size
    L = max(3, int(round(period_s * fs_hz)))
    a = L // 4

    def cycles(ix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ix = np.asarray(ix, int)
        ok = (ix - a >= 0) & (ix - a + L <= n)
        w = np.zeros((ix.size, L))
        if ok.any():
            w[ok] = np.lib.stride_tricks.sliding_window_view(d, L)[ix[ok] - a]
        w = w - w.mean(axis=1, keepdims=True)
        nrm = np.linalg.norm(w, axis=1)
        ok &= nrm > 1e-12
        w[ok] /= nrm[ok, None]
        w[~ok] = 0.0
        return w, ok

    wm, okm = cycles(members)
    out = np.zeros(np.asarray(cands).size)
    if not okm.any() or out.size == 0:
        return out
    tpl = wm[okm].mean(axis=0)
    tn = np.linalg.norm(tpl)
    if tn <= 1e-12:
        return out
    wc, okc = cycles(cands)
    out[okc] = wc[okc] @ (tpl / tn)
    return out


def extend_bouts(times: np.ndarray, heights: np.ndarray, idx: np.ndarray, d: np.ndarray, fs_hz: float,
                 keep: np.ndarray, pool: np.ndarray, p: StepParams) -> np.ndarray:
    """Steps at the ends of each walking bout that the bout rules dropped, found by the bout's own steps.

    A walker starting, stopping or turning round steps slowly and irregularly (1–2.5 s apart, no
    rhythm), so the first and last steps of a bout fall outside the interval and periodicity
    rules, though each is a clear heel strike. From each bout of ``keep`` (starts linked by
    :func:`bout_links`), the nearest candidate of ``pool`` before its first step (after its last)
    is added when it lies at most ``extend_max_gap_s`` away, at least the cadence-aware minimum
    interval (``cadence_fraction`` × the bout's median step interval T), peaks at least
    ``bout_end_rel`` × the bout's median peak height and its step cycle correlates with the bout's
    (:func:`step_similarity`) at least ``extend_min_similarity``; the bout then grows from it,
    and so on. A candidate that fails is passed over, and the search goes on to the next one
    within the gap. Only slow steps are added (more than ``max_step_duration_s`` from the edge: a
    crossing at a walking interval that the periodicity rule dropped stays dropped), and a bout
    never grows towards another bout that starts within ``extend_max_gap_s`` or, with
    ``bridge_lost_steps``, ``bridge_max_s`` (that gap is left to
    :func:`~pipeline.signal.steps.bridging.lost_steps`).

    Parameters
    ----------
    times : (m,) sorted candidate start times, s; heights : (m,) their peak heights, m/s²
    idx : (m,) their sample indices; d : (n,) norm minus its crossing level, m/s²
    fs_hz : Hz
    keep : (m,) bool, the starts kept so far; pool : (m,) bool, the candidates a bout may grow by
    p : StepParams (``extend_max_gap_s``, ``extend_min_similarity``, ``cadence_fraction``,
        ``min_step_interval_s``, ``bout_end_rel``, and the bout rules of :func:`bout_links`)

    Returns
    -------
    (m,) bool, the added starts
    """
    added = np.zeros(times.size, bool)
    kidx = np.flatnonzero(keep)
    if kidx.size < 2:
        return added
    links = bout_links(times[kidx], p.max_step_duration_s, p.bout_gap_s, p.bout_rhythm)
    bout_id = np.concatenate([[0], np.cumsum(~links)])
    free = pool & ~keep
    for b in np.unique(bout_id):
        members = kidx[bout_id == b]
        if members.size < max(2, int(p.min_bout_steps)):
            continue
        iv = np.diff(times[members])
        iv = iv[iv <= p.max_step_duration_s]
        if iv.size == 0:
            continue
        T = float(np.median(iv))
        h_min = p.bout_end_rel * float(np.nanmedian(heights[members]))
        slow = p.max_step_duration_s  # a step at a walking interval that the rules dropped stays dropped
        near = max(p.extend_max_gap_s, p.bridge_max_s if p.bridge_lost_steps else 0.0)
        for direction in (1, -1):
            edge = members[-1] if direction == 1 else members[0]
            while True:
                dt = direction * (times - times[edge])
                ahead = dt[kidx][dt[kidx] > 0]  # the next bout's start in this direction
                if ahead.size and ahead.min() <= near:
                    break  # two bouts this close: the gap between them is lost_steps' (bridging)
                cand = np.flatnonzero(free & (dt > slow) & (dt <= p.extend_max_gap_s) & (heights >= h_min))
                if cand.size == 0:
                    break
                cand = cand[np.argsort(dt[cand], kind="stable")]
                sim = step_similarity(d, fs_hz, idx[members], idx[cand], T)
                good = cand[sim >= p.extend_min_similarity]
                if good.size == 0:
                    break
                edge = int(good[0])
                added[edge] = True
                free[edge] = False
    return added


def bout_links(times: np.ndarray, max_interval_s: float | np.ndarray, gap_s: float = 0.0, rhythm: float = 2.5,
               turn_step: np.ndarray | None = None, turn_gap_s: float = 0.0) -> np.ndarray:
    """Which consecutive step starts belong to one walking bout.

    Starts k and k+1 are linked when their interval I_k is at most ``max_interval_s`` (a step), or
    when I_k lies in a run of at least 3 consecutive intervals, each in (max_interval_s / 2,
    gap_s], whose neighbours differ by at most a factor ``rhythm``: slow walking (0.4–1 steps/s)
    and a placement that shows only every stride keep their bouts, while an isolated crossing of
    handling the device, or the one or two long intervals of a walk slowing to a stop, do not.
    A walker turning round steps irregularly (pivot, shuffle, pause, step): an interval that is
    one step of a turn (``turn_step``: both starts in a turn, from the gyro) links up to
    ``turn_gap_s`` without the rhythm.

    Parameters
    ----------
    times : (m,) sorted step start times, s
    max_interval_s : an interval up to this always links, s (scalar, or (m − 1,) one per interval:
        the longest step of each interval, :func:`interval_longest`)
    gap_s : longest interval inside a bout, s (≤ max_interval_s disables the rhythm rule)
    rhythm : largest ratio between neighbouring intervals that keeps the rhythm, dimensionless
    turn_step : (m − 1,) bool or None, intervals that are a step of a turn (:func:`turn_steps`)
    turn_gap_s : longest such interval that links, s (0 disables)

    Returns
    -------
    (m − 1,) bool
    """
    iv = np.diff(np.asarray(times, float))
    link = iv <= max_interval_s
    if turn_step is not None and turn_gap_s > 0 and iv.size:
        link |= np.asarray(turn_step, bool) & (iv <= turn_gap_s)
    if iv.size > 2 and gap_s > float(np.min(max_interval_s)):
        ok = (iv <= gap_s) & (iv > max_interval_s / 2)
        pair = ok[1:] & ok[:-1] & (np.abs(np.log(np.maximum(iv[1:], 1e-9) / np.maximum(iv[:-1], 1e-9))) <= np.log(rhythm))
        # pair k joins intervals k and k+1; a run of m ≥ 2 consecutive pairs keeps one rhythm over
        # m + 1 ≥ 3 intervals (a walk slowing to a stop gives one or two long intervals, not three)
        for k, e in true_runs(pair):
            if e - k + 1 >= 3:
                link[k:e + 1] = True
    return link


def bout_mask(times: np.ndarray, max_interval_s: float | np.ndarray, min_steps: int, gap_s: float = 0.0,
              rhythm: float = 2.5, turn_step: np.ndarray | None = None, turn_gap_s: float = 0.0) -> np.ndarray:
    """Mask of the step starts that belong to walking bouts of at least ``min_steps`` steps.

    Parameters
    ----------
    times : (m,) sorted step start times, s
    max_interval_s, gap_s, rhythm, turn_step, turn_gap_s : how consecutive starts link into a bout
        (:func:`bout_links`)
    min_steps : smallest bout kept, steps

    Returns
    -------
    (m,) bool
    """
    m = times.size
    if m == 0 or min_steps <= 1:
        return np.ones(m, bool)
    link = bout_links(times, max_interval_s, gap_s, rhythm, turn_step, turn_gap_s)  # link[k]: step k and k+1 in the same bout
    bout_id = np.concatenate([[0], np.cumsum(~link)])
    sizes = np.bincount(bout_id)
    return sizes[bout_id] >= min_steps


def detect_steps(pre: Preprocessed, params: StepParams | None = None) -> pd.DataFrame:
    """Detect steps and compute their patterns p1…p6 over a whole pre-processed recording.

    Parameters
    ----------
    pre : Preprocessed
        Output of :func:`pipeline.signal.preprocess.preprocess`.
    params : StepParams

    Returns
    -------
    DataFrame, one row per step, columns:
    step_index (0-based, over the recording), t_start_s and t_end_s (s, recording clock; end =
    next start or start + max_step_duration_s (with ``period_step_rel``, the next start when it
    lies within the interval's longest step, :func:`interval_longest`), never beyond the piece), p1 (1/s), p2 and p3
    ((m/s²)²), p4 (m/s), p5 and p6 (m/s²), piece, level_ms2 (crossing level used, also the g
    of eq. 10), peak_height_ms2 (above the level), rise_rate_ms3.
    """
    p = params or StepParams()
    psi = vertical_heading(pre) if p.turn_steps else None
    turning = None if psi is None else turning_mask(pre, p.periodicity_window_s, np.deg2rad(p.bridge_turn_deg), psi)
    rows = []
    extended: list[bool] = []  # a slow first or last step of a bout (extend_bouts)
    longest: list[float] = []  # the longest step of each start's interval to the next, s (interval_longest)
    for k in np.unique(pre.piece):
        sel = np.flatnonzero(pre.piece == k)
        x = pre.norm[sel]
        # patterns (eq. 8–12) on the wider-band signal when preprocess provides it
        xp = (pre.norm_pattern if pre.norm_pattern is not None else pre.norm)[sel]
        v = (pre.vertical_pattern if pre.vertical_pattern is not None else pre.vertical)[sel]
        t = pre.t_s[sel]
        fs = pre.fs_hz
        found = detect_step_starts(x, fs, p, None if turning is None else turning[sel], None if psi is None else psi[sel])
        starts = t[0] + found["t_offset_s"]
        piece_end = t[-1] + 1.0 / fs
        for j in range(starts.size):
            ts = float(starts[j])
            nxt = float(starts[j + 1]) if j + 1 < starts.size else np.inf
            te = min(nxt, ts + float(found["longest_s"][j]), piece_end)  # 3.1 step 4
            i0 = int(np.ceil((ts - t[0]) * fs - 1e-9))
            i1 = int(np.ceil((te - t[0]) * fs - 1e-9))
            i1 = max(i1, i0 + 1)
            g_level = float(found["level_ms2"][j])
            pats = step_patterns(xp, v, fs, i0, min(i1, x.size), ts, te, g_level)
            rows.append((ts, te, *pats, int(k), g_level, float(found["peak_height_ms2"][j]),
                         float(found["rise_rate_ms3"][j]), bool(found["filled"][j]), False))
            extended.append(bool(found["extended"][j]))
            longest.append(float(found["longest_s"][j]))
    df = pd.DataFrame(rows, columns=list(STEP_COLUMNS[1:]))
    if p.bridge_lost_steps and len(df) >= 3:
        df = _with_lost_steps(df, pre, p, turning, psi, np.asarray(extended, bool), np.asarray(longest, float))
    df.insert(0, "step_index", np.arange(len(df), dtype=int))
    return df
