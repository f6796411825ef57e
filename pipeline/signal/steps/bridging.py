"""Steps the crossings of the norm do not show, found from the local cadence, gaps and turns.

- :func:`local_step_period` and :func:`cadence_fill`: where the norm is periodic, its
  autocorrelation cadence (:mod:`pipeline.signal.cadence`) gives the local step period T; an
  interval between two detected starts that spans n ≥ 2 periods holds n − 1 steps the crossings
  skipped (a placement that shows the stride: pocket, hand, pushing something; a short gap).
- :func:`turning_mask`: samples inside a turn (vertical gyro rate, eq. 17), where steps on the
  spot need not be periodic.
- :func:`lost_steps` / :func:`_with_lost_steps`: steps in dropped-packet gaps, U-turns and
  irregular active stretches between two detected starts.

Pure numpy/pandas: no file I/O.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.signal.preprocess import Preprocessed
from pipeline.signal.steps.params import PATTERNS, StepParams
from pipeline.signal.steps.patterns import _impute_patterns, _patterns_at, _piece_at

#: Slowest cadence whose period :func:`local_step_period` reports, steps/s: the detector is for
#: walking from 0.4 steps/s (issue 11), and a period read at a whole lag scatters by a lag sample
#: or two (0.04 s at 25 Hz): at exactly 0.4 steps/s every other window read 2.52 s and was dropped
#: as out of the cadence check's range (0.4 steps/s); this margin keeps them.
SLOWEST_STEP_SPS = 0.35


def local_step_period(norm: np.ndarray, fs_hz: float, max_stride_sps: float) -> np.ndarray:
    """Step period of the walking around each sample of one piece, s; NaN where the norm is not periodic.

    The autocorrelation cadence of :func:`pipeline.signal.cadence.cadence_track` (windows of a
    few seconds; a period L is read as a stride when r(L / 2) is not anti-correlated and 2 / L is
    at most ``max_stride_sps``), one value per sample of the slot each window speaks for; periods
    down to ``SLOWEST_STEP_SPS``.

    Parameters
    ----------
    norm : (n,) acceleration norm, m/s², uniform at fs_hz
    fs_hz : sampling rate, Hz
    max_stride_sps : fastest cadence a stride reading may give, steps/s

    Returns
    -------
    (n,) s
    """
    from pipeline.signal.cadence import CadenceParams, cadence_track

    x = np.asarray(norm, float)
    out = np.full(x.size, np.nan)
    tr = cadence_track(np.arange(x.size) / fs_hz, x, fs_hz, None,
                       CadenceParams(max_stride_cadence_sps=max_stride_sps, min_cadence_sps=SLOWEST_STEP_SPS))
    tr = tr[tr["periodic"]]
    i0 = np.clip(np.round(tr["t0_s"].to_numpy(float) * fs_hz).astype(int), 0, x.size)
    i1 = np.clip(np.round(tr["t1_s"].to_numpy(float) * fs_hz).astype(int), 0, x.size)
    for a, b, c in zip(i0, i1, tr["cadence_sps"].to_numpy(float), strict=True):
        out[a:b] = 1.0 / c
    return out


def cadence_fill(starts_s: np.ndarray, period_s: np.ndarray, fs_hz: float, max_bridge_s: float,
                 tolerance: float = 0.3) -> np.ndarray:
    """Start times of the steps the crossings skip inside periodic walking, s.

    A placement that shows the stride (a phone in a pocket or hand, pushing something) gives one
    upward crossing per stride: the other foot's step is a bump below the crossing level. The
    autocorrelation cadence reads the stride as two steps (:func:`local_step_period`); an interval
    I between consecutive starts that spans n = round(I / T) ≥ 2 step periods T, with
    |I / T − n| ≤ ``tolerance`` and the norm periodic all through it, holds n − 1 more steps, placed
    evenly.

    Parameters
    ----------
    starts_s : (m,) sorted step starts, s from the piece's first sample
    period_s : (n,) local step period per sample, s (NaN: not periodic)
    fs_hz : sampling rate, Hz
    max_bridge_s : longest interval filled, s
    tolerance : largest distance of I / T from a whole number, dimensionless

    Returns
    -------
    (r,) sorted start times, s
    """
    t = np.asarray(starts_s, float)
    out: list[float] = []
    for a, b in zip(t[:-1], t[1:], strict=True):
        iv = b - a
        if iv > max_bridge_s:
            continue
        i0, i1 = int(np.ceil(a * fs_hz)), int(np.floor(b * fs_hz)) + 1
        T = period_s[max(i0, 0):min(i1, period_s.size)]
        if T.size == 0 or not np.all(np.isfinite(T)):
            continue
        ratio = iv / float(np.median(T))
        n = int(round(ratio))
        if n >= 2 and abs(ratio - n) <= tolerance:
            out.extend(a + iv * np.arange(1, n) / n)
    return np.asarray(out)


def gap_overlap(a_s: np.ndarray, b_s: np.ndarray, gaps_s: np.ndarray) -> np.ndarray:
    """Time of missing raw data inside each interval [a, b), s.

    Parameters
    ----------
    a_s, b_s : (m,) interval starts and ends, s
    gaps_s : (g, 2) raw gaps (last stamp before, first stamp after), s

    Returns
    -------
    (m,) s
    """
    a = np.asarray(a_s, float)[:, None]
    b = np.asarray(b_s, float)[:, None]
    g = np.asarray(gaps_s, float).reshape(-1, 2)
    if g.size == 0 or a.size == 0:
        return np.zeros(a.shape[0])
    return np.clip(np.minimum(b, g[None, :, 1]) - np.maximum(a, g[None, :, 0]), 0.0, None).sum(axis=1)


def vertical_heading(pre: Preprocessed) -> np.ndarray | None:
    """Heading at every sample, rad (eq. 17): the running rectangle integral of the vertical gyro
    rate ω = gyro · ĝ, ĝ the low-passed gravity direction of ``pre`` (no bias removal: over the
    few seconds of an interval a consumer gyro's bias adds a degree or two); None without a gyro."""
    if pre.gyro is None:
        return None
    from pipeline.signal.heading import integrate_heading

    g = pre.gravity / np.maximum(np.linalg.norm(pre.gravity, axis=1, keepdims=True), 1e-9)
    return integrate_heading(pre.t_s, np.sum(pre.gyro * g, axis=1))  # eq. 17, rad


def turn_angle(pre: Preprocessed, a_s: np.ndarray, b_s: np.ndarray, psi: np.ndarray | None = None) -> np.ndarray:
    """Heading change inside each interval [a, b), rad (:func:`vertical_heading`, or ``psi`` when
    given: the heading per sample of ``pre``, rad). Zero everywhere when the recording has no gyro."""
    a = np.asarray(a_s, float)
    psi = vertical_heading(pre) if psi is None else psi
    if psi is None or a.size == 0:
        return np.zeros(a.size)
    return np.interp(np.asarray(b_s, float), pre.t_s, psi) - np.interp(a, pre.t_s, psi)


def turning_mask(pre: Preprocessed, window_s: float, min_turn_rad: float,
                 psi: np.ndarray | None = None) -> np.ndarray | None:
    """Samples around which the heading changes by at least ``min_turn_rad`` within ``window_s``.

    The heading change over the centred window [t − window_s / 2, t + window_s / 2] of the
    vertical gyro rate (:func:`turn_angle`, eq. 17); None without a gyro.

    Parameters
    ----------
    pre : Preprocessed
    window_s : s; min_turn_rad : rad
    psi : (n,) heading per sample, rad (:func:`vertical_heading`), or None to compute it

    Returns
    -------
    (n,) bool or None
    """
    if pre.gyro is None:
        return None
    return np.abs(turn_angle(pre, pre.t_s - window_s / 2, pre.t_s + window_s / 2, psi)) >= min_turn_rad


def turn_steps(turning: np.ndarray, heading_rad: np.ndarray, min_turn_rad: float) -> np.ndarray:
    """Which intervals between consecutive step starts are one slow step of a turn.

    A walker turning round on the spot pivots or shuffles with pauses: steps a second or two
    apart, each turning the body a little. An interval is such a step when both its starts lie
    in a turn (:func:`turning_mask`) and the heading changes by less than ``min_turn_rad`` inside
    it; an interval that turns more is the part of a turn where steps do not show (a U-turn in
    stride, :func:`lost_steps`).

    Parameters
    ----------
    turning : (m,) bool, each start inside a turn
    heading_rad : (m,) heading at each start, rad
    min_turn_rad : rad

    Returns
    -------
    (m − 1,) bool
    """
    tm = np.asarray(turning, bool)
    return tm[1:] & tm[:-1] & (np.abs(np.diff(np.asarray(heading_rad, float))) < min_turn_rad)


def interval_period(pre: Preprocessed, starts_s: np.ndarray, window_s: float, max_stride_sps: float) -> np.ndarray:
    """Autocorrelation step period of the norm around each interval between consecutive starts, s.

    The median of :func:`local_step_period` (per piece) over the samples within ±``window_s`` / 2
    of the interval's midpoint that are periodic; NaN where none is.

    Parameters
    ----------
    pre : Preprocessed
    starts_s : (m,) sorted step starts, s (recording clock)
    window_s : s
    max_stride_sps : fastest cadence a stride reading may give, steps/s (0: never read as a stride)

    Returns
    -------
    (m − 1,) s
    """
    t = np.asarray(starts_s, float)
    if t.size < 2:
        return np.zeros(0)
    period = np.full(pre.t_s.size, np.nan)
    for k in np.unique(pre.piece):
        sel = np.flatnonzero(pre.piece == k)
        if sel.size >= 3:
            period[sel] = local_step_period(pre.norm[sel], pre.fs_hz, max_stride_sps if max_stride_sps > 0 else 1e-9)
    mid = (t[:-1] + t[1:]) / 2
    lo = np.searchsorted(pre.t_s, mid - window_s / 2)
    hi = np.searchsorted(pre.t_s, mid + window_s / 2)
    out = np.full(mid.size, np.nan)
    for j in range(mid.size):
        v = period[lo[j]:hi[j]]
        v = v[np.isfinite(v)]
        if v.size:
            out[j] = float(np.median(v))
    return out


def interval_activity(pre: Preprocessed, starts_s: np.ndarray) -> np.ndarray:
    """Standard deviation of the norm (m/s²) inside each interval between consecutive starts (s)."""
    t = np.asarray(starts_s, float)
    if t.size < 2:
        return np.zeros(0)
    lo = np.searchsorted(pre.t_s, t[:-1])
    hi = np.searchsorted(pre.t_s, t[1:])
    c1 = np.concatenate([[0.0], np.cumsum(pre.norm)])
    c2 = np.concatenate([[0.0], np.cumsum(pre.norm ** 2)])
    n = np.maximum(hi - lo, 1)
    mean = (c1[hi] - c1[lo]) / n
    return np.sqrt(np.maximum((c2[hi] - c2[lo]) / n - mean ** 2, 0.0))


def lost_steps(starts_s: np.ndarray, missing_s: np.ndarray, turn_rad: np.ndarray, max_step_s: float,
               ratio: float, min_gap_fraction: float, min_turn_rad: float, max_bridge_s: float,
               window_s: float, activity: np.ndarray | None = None, min_activity_rel: float = 0.0,
               seen: np.ndarray | None = None, in_turn: np.ndarray | None = None,
               exclude: np.ndarray | None = None, cadence_period_s: np.ndarray | None = None) -> np.ndarray:
    """Start times of the steps a norm detector cannot see between two detected step starts.

    Three cases leave a walker stepping while the detector sees no step: a gap in the raw data (a
    wireless sensor drops packets, and the interpolated norm is flat), a turn on the spot (at a
    U-turn a trunk sensor's norm is nearly flat while the feet pivot), and a stretch where the
    norm keeps moving as much as in walking but too irregularly for the periodicity rule (a
    phone in the hand while the arm moves). Between consecutive detected starts
    t_k < t_{k+1}, I = t_{k+1} − t_k, the steps are taken as lost, not paused, when

        ratio · T ≤ I ≤ max_bridge_s   and   (missing data ≥ min_gap_fraction · T
                                              or |Δψ| ≥ min_turn_rad
                                              or I > max_step_s and activity ≥ min_activity_rel · A),

    T and A being the local step interval and the local activity (standard deviation of the norm
    inside an interval): medians over the nearby intervals (midpoints within ±window_s/2) that
    are at most max_step_s long, contain no missing data and no such turn. A pause is still: its
    activity is far below A. The activity case needs I > max_step_s: a shorter active interval is
    a real step where the detector found two crossings elsewhere (T too short), and filling it
    over-counted one Oxford walk by 23 %. round(I / T) − 1 starts are then placed evenly in the
    interval.

    Parameters
    ----------
    starts_s : (m,) sorted detected step starts, s
    missing_s : (m − 1,) missing raw data inside each interval, s (:func:`gap_overlap`)
    turn_rad : (m − 1,) heading change inside each interval, rad (:func:`turn_angle`)
    max_step_s : longest step interval taken as walking, s
    ratio, min_gap_fraction : dimensionless thresholds above
    min_turn_rad : smallest heading change that marks a turn, rad
    max_bridge_s : longest interval bridged, s
    window_s : window of the local step interval, s
    activity : (m − 1,) standard deviation of the norm inside each interval, m/s² (None: not used)
    min_activity_rel : activity threshold relative to the local walking activity; 0 disables
    seen : (m − 1,) bool or None, intervals of slow steps round a turn (linked by
        :func:`~pipeline.signal.steps.detect.bout_links`): their activity is the turn's, not
        hidden steps, so the activity case does not apply (missing data or a turn inside the
        interval still do)
    exclude : (m − 1,) bool or None, intervals that are one step each, seen (the slow first or
        last step of a bout, :func:`~pipeline.signal.steps.detect.extend_bouts`): never bridged
    in_turn : (m − 1,) bool or None, intervals with a start inside a turn (:func:`turning_mask`):
        T and A are the straight walking's, so these are not among the nearby intervals (a
        walker shuffling round makes short, irregular intervals)
    cadence_period_s : (m − 1,) s or None, the autocorrelation step period of the norm at each
        interval (:func:`local_step_period`; NaN where the norm is not periodic): T where fewer
        than 3 nearby intervals are left to give it (with ``in_turn``, a U-turn beside a gap
        leaves few straight ones), an estimate that does not rest on the detected starts; A is
        then the median activity of every nearby interval of at most max_step_s without missing
        data, in a turn or not

    Returns
    -------
    (r,) sorted start times of the inferred steps, s
    """
    t = np.asarray(starts_s, float)
    if t.size < 3:
        return np.zeros(0)
    iv = np.diff(t)
    missing = np.asarray(missing_s, float)
    turn = np.abs(np.asarray(turn_rad, float))
    clean = (iv <= max_step_s) & (missing == 0) & (turn < min_turn_rad)
    if in_turn is not None:
        clean &= ~np.asarray(in_turn, bool)
    # T where fewer than 3 nearby intervals give it (NaN: none)
    fallback = np.full(iv.size, np.nan) if cadence_period_s is None else np.asarray(cadence_period_s, float)
    if clean.sum() < 3 and cadence_period_s is None:
        return np.zeros(0)
    mid = (t[:-1] + t[1:]) / 2
    cm, civ = mid[clean], iv[clean]
    use_act = activity is not None and min_activity_rel > 0
    act = np.asarray(activity, float) if use_act else np.zeros(iv.size)
    cact = act[clean]
    # where T is the cadence's, A is that of every nearby step-long interval without missing data
    # (turn or not: a walker stepping round moves the norm as much as walking)
    wide = (iv <= max_step_s) & (missing == 0)
    wm, wact = mid[wide], act[wide]
    out = []
    # candidates: intervals with missing data or a turn, and intervals longer than a step (the
    # activity case only applies to these: within max_step_s, an active interval is just a step
    # the detector read as one, e.g. a stride of an arm-swinging phone)
    long = iv > max_step_s
    todo = (long | (missing > 0) | (turn >= min_turn_rad)) & (iv <= max_bridge_s)
    if exclude is not None:
        todo &= ~np.asarray(exclude, bool)
    for k in np.flatnonzero(todo):
        lo, hi = np.searchsorted(cm, mid[k] - window_s / 2), np.searchsorted(cm, mid[k] + window_s / 2)
        own = hi - lo >= 3
        if not own and not np.isfinite(fallback[k]):
            continue
        T = float(np.median(civ[lo:hi])) if own else float(fallback[k])
        if iv[k] < ratio * T:
            continue
        if own:
            a_near = cact[lo:hi]
        else:
            a_near = wact[np.searchsorted(wm, mid[k] - window_s / 2):np.searchsorted(wm, mid[k] + window_s / 2)]
        active = (use_act and long[k] and not (seen is not None and seen[k]) and a_near.size >= 3
                  and act[k] >= min_activity_rel * float(np.median(a_near)))
        if missing[k] < min_gap_fraction * T and turn[k] < min_turn_rad and not active:
            continue
        n = int(round(iv[k] / T)) - 1
        if n >= 1:
            out.extend(t[k] + iv[k] * np.arange(1, n + 1) / (n + 1))
    return np.asarray(sorted(out))


def _with_lost_steps(df: pd.DataFrame, pre: Preprocessed, p: StepParams, turning: np.ndarray | None = None,
                     psi: np.ndarray | None = None, extended: np.ndarray | None = None,
                     longest: np.ndarray | None = None) -> pd.DataFrame:
    """Add the steps lost in raw-data gaps and turns (:func:`lost_steps`) to the detected ones.

    ``turning`` and ``psi`` (per sample of ``pre``: :func:`turning_mask`, :func:`vertical_heading`):
    an interval of at most ``turn_gap_s`` that is one slow step of a turn (:func:`turn_steps`) is
    a walker stepping round, each step seen: its activity is the turn's, not hidden steps.
    ``extended`` (per row of ``df``, or None): the slow first and last steps of a bout
    (:func:`~pipeline.signal.steps.detect.extend_bouts`); the interval that joins one to its
    bout is one step, seen (a walker starting or stopping, not steps the norm hid): never bridged.
    ``longest`` (per row of ``df``, s, or None: ``max_step_duration_s``): the longest step of each
    start's interval to the next (:func:`~pipeline.signal.steps.detect.interval_longest`); an interval longer than
    ``max_step_duration_s`` but within it is one slow step, seen (slow walking, the norm periodic
    at that period): its activity is not hidden steps, and a step ends at most this long after
    its start.

    Step ends and p1 are recomputed (3.1 step 4, eq. 7). The patterns p2…p6 of an inferred step
    come from its own samples when they are there (a turn), else from its neighbours (a gap);
    a detected step that lost more than ``bridge_min_gap_fraction`` of its duration to a gap gets
    its neighbours' patterns too. ``inferred`` and ``patterns_imputed`` flag both.
    """
    order = np.argsort(df["t_start_s"].to_numpy(float), kind="stable")
    df = df.iloc[order].reset_index(drop=True)
    longest_s = (np.full(len(df), p.max_step_duration_s) if longest is None
                 else np.asarray(longest, float)[order])
    ts = df["t_start_s"].to_numpy(float)
    missing = gap_overlap(ts[:-1], ts[1:], pre.gaps_s)
    turn = turn_angle(pre, ts[:-1], ts[1:], psi)
    activity = interval_activity(pre, ts)
    seen = in_turn = exclude = cadence_T = None
    if turning is not None and psi is not None and p.turn_gap_s > 0:
        at = np.clip(np.searchsorted(pre.t_s, ts), 0, pre.t_s.size - 1)
        seen = turn_steps(turning[at], psi[at], np.deg2rad(p.bridge_turn_deg)) & (np.diff(ts) <= p.turn_gap_s)
        in_turn = turning[at][1:] | turning[at][:-1]
        # the turn's intervals give no T: where fewer than 3 straight ones are left, the norm's cadence does
        cadence_T = interval_period(pre, ts, p.cadence_window_s, p.stride_fill_max_sps)
    if extended is not None and extended.any():
        ext = np.asarray(extended, bool)[order]
        exclude = ext[1:] | ext[:-1]
    iv = np.diff(ts)
    slow_step = (iv > p.max_step_duration_s) & (iv <= longest_s[:-1])  # one slow step each, seen
    if slow_step.any():
        seen = slow_step if seen is None else (seen | slow_step)
    lost = lost_steps(ts, missing, turn, p.max_step_duration_s, p.bridge_ratio, p.bridge_min_gap_fraction,
                      np.deg2rad(p.bridge_turn_deg), p.bridge_max_s, p.cadence_window_s,
                      activity=activity, min_activity_rel=p.bridge_activity_rel, seen=seen, in_turn=in_turn, exclude=exclude,
                      cadence_period_s=cadence_T)
    df["_longest_s"] = longest_s
    if lost.size:
        prev = np.clip(np.searchsorted(ts, lost) - 1, 0, None)
        add = df.iloc[prev].copy()
        add["_longest_s"] = p.max_step_duration_s
        add["t_start_s"] = lost
        add["piece"] = _piece_at(pre, lost)
        add[["peak_height_ms2", "rise_rate_ms3"]] = np.nan
        add["inferred"] = True
        df = pd.concat([df, add], ignore_index=True).sort_values("t_start_s", kind="stable").reset_index(drop=True)
    ts = df["t_start_s"].to_numpy(float)
    inferred = df["inferred"].to_numpy(bool)
    if inferred.any():
        # the next start ends a step in the same piece (3.1 step 4); an inferred step (in a hole
        # between pieces, piece −1, or not) ends at the next start or after max_step_duration_s:
        # the end it was copied with is its predecessor's; a detected step never leaves its piece
        piece = df["piece"].to_numpy()
        link = np.append((piece[1:] == piece[:-1]) | (piece[:-1] < 0), False) | inferred
        nxt = np.append(ts[1:], np.inf)
        te_old = df["t_end_s"].to_numpy(float)
        te = np.where(link, np.minimum(nxt, ts + df["_longest_s"].to_numpy(float)), te_old)
        df["t_end_s"] = te
        df["p1"] = 1.0 / (te - ts)  # eq. 7
        # an inferred step, and a detected one that now ends earlier, get the patterns of their samples
        for i in np.flatnonzero(inferred | (np.abs(te - te_old) > 1e-9)):
            pats = _patterns_at(pre, float(ts[i]), float(te[i]), float(df.loc[i, "level_ms2"]))
            if pats is not None:
                df.loc[i, list(PATTERNS[1:])] = pats[1:]
    df = df.drop(columns="_longest_s")
    dur = (df["t_end_s"] - df["t_start_s"]).to_numpy(float)
    lost_part = gap_overlap(ts, df["t_end_s"].to_numpy(float), pre.gaps_s)
    hurt = lost_part > p.bridge_min_gap_fraction * dur
    df["patterns_imputed"] = hurt
    if hurt.any():
        _impute_patterns(df, hurt, exclude=inferred)
    return df
