"""Step detection from the acceleration norm (chapter 3.1, steps 3–4), step patterns p1…p6
(eq. 7–12), step-event scoring, and a numpy oracle of the step-length maths (eq. 13–16).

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

The rise-rate and peak-height limits are absolute floors (m/s³, m/s²) combined with limits
relative to the local signal amplitude (robust standard deviation of the norm around the step),
so that they scale with placement (hand, pocket, belt) and with sensor scale. The minimum time
between crossings is cadence-aware: an absolute floor, raised to a fraction of the local median
step interval measured in a first pass.

Walking is periodic, handling a phone is not: a crossing is kept only when the norm around it
repeats itself after one step or one stride (normalised autocorrelation ≥ ``min_periodicity``),
which rejects the crossings made while a phone is taken out of or put into a pocket or purse
before and after a walk. Runs of fewer than ``min_bout_steps`` steps are then dropped.

The patterns p2…p6 are computed on the wider-band norm and vertical acceleration of
:class:`~pipeline.signal.preprocess.Preprocessed` (``norm_pattern``, ``vertical_pattern``), the
detection on the narrow-band ``norm``.

Pure numpy/scipy: no file I/O.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import ndimage

from pipeline.signal.preprocess import Preprocessed

G0 = 9.80665  # m/s², standard gravity

LEVEL_MODES = ("running_median", "running_mean", "mean", "stationary", "fixed")
PATTERNS = ("p1", "p2", "p3", "p4", "p5", "p6")
Q_VALUES = (1.0, 1.0 / 2.0, 1.0 / 3.0, 1.0 / 4.0)


@dataclass(frozen=True)
class StepParams:
    """Parameters of :func:`detect_steps` (TOML section ``[steps]``).

    Attributes
    ----------
    level_mode : str
        Crossing level: ``running_mean`` (default), ``mean``, ``stationary`` or ``fixed``.
    level_window_s : float
        Length of the centred running mean for ``running_mean``, s (a few step periods).
    level_fixed_mps2 : float
        Level for ``fixed``, m/s² (9.80665 is the chapter's plain g-crossing).
    stationary_std_mps2 : float
        A 1 s window whose norm standard deviation is below this is stationary, m/s²
        (``stationary`` mode; also used to find the static norm reported as diagnostics).
    min_peak_height_mps2 : float
        Absolute floor of the peak height above the crossing level, m/s².
    peak_height_rel : float
        Peak height must also exceed this × the local robust amplitude (standard deviation of the
        norm over ``amplitude_window_s``), dimensionless.
    min_rise_rate_mps3 : float
        Absolute floor of the largest rise rate of the norm between the crossing and the peak, m/s³.
    rise_rate_rel : float
        Rise rate must also exceed this × local amplitude × 2π·(1 / 1 s), i.e. relative to the
        slope of a 1 Hz sine of the local amplitude, dimensionless.
    amplitude_window_s : float
        Window of the local amplitude estimate, s.
    peak_search_s : float
        The peak is searched up to the next downward crossing, at most this long after the
        upward crossing, s.
    max_above_s : float
        A step's norm oscillates: after the upward crossing it must fall back below the level
        within this time, s (rejects the crossing where the norm settles back to g when a walk
        stops; 0 disables).
    above_rel : float
        A slow step stays above the level longer: the limit ``max_above_s`` is raised to this ×
        the time since the previous upward crossing, dimensionless (0 disables; a walk's settling
        crossing comes soon after its last step, a slow step long after the previous one).
    min_step_interval_s : float
        Absolute minimum time between accepted crossings, s (≈ 0.25 s: 4 steps/s, a sprint).
    cadence_fraction : float
        The minimum interval is raised to this × the local median step interval (from a first
        pass), dimensionless; 0 disables the cadence-aware interval.
    cadence_window_s : float
        Window over which the local median step interval is taken, s.
    max_step_duration_s : float
        Maximum duration of a step, s (chapter 3.1 step 4).
    bout_gap_s : float
        Longest interval between two starts inside one walking bout, s: an interval above
        ``max_step_duration_s`` still links two starts when it is at most this and keeps the
        rhythm of a neighbouring interval (:func:`bout_links`), so that slow walking (0.4–1
        steps/s) and a placement that shows only every stride keep their bouts; a value at or
        below ``max_step_duration_s`` disables the rule.
    bout_rhythm : float
        Largest ratio between neighbouring intervals that keeps one rhythm, dimensionless.
    bout_end_rel : float
        The last step of a walking bout is dropped when its peak height is below this × the
        bout's median peak height, dimensionless: when a walk stops, the norm settles back to
        g with a small upward crossing that is not a step (0 disables).
    min_bout_steps : int
        Steps come in walking bouts: a run of accepted starts whose consecutive intervals are all
        at most ``max_step_duration_s`` (and, if ``bout_regularity`` > 0, similar to each other)
        is kept only when it holds at least this many steps. Rejects isolated crossings from
        handling the device (putting a phone into a pocket); 1 disables the rule.
    bout_regularity : float
        When > 0, two consecutive intervals whose ratio r has |ln r| above this break the bout,
        dimensionless (e.g. 0.7 ≈ a factor of 2).
    min_periodicity : float
        Walking is periodic: a step start is kept only when the norm around it (minus the crossing
        level, over ``periodicity_window_s`` centred on it) correlates with itself shifted by one
        step or one stride at least this much — the largest normalised autocorrelation over lags
        ``periodicity_min_lag_s`` … 2 × ``max_step_duration_s``, dimensionless in [0, 1); rejects
        the crossings of handling a phone before and after a walk; 0 disables.
    periodicity_window_s : float
        Length of the window of that autocorrelation, s (≥ a stride or two).
    periodicity_min_lag_s : float
        Shortest lag tried, s (above the correlation time of the low-passed norm, so that a
        smooth but aperiodic signal does not pass; a stride of two fast steps is still tried).
    stride_fill_max_sps : float
        A placement that shows the stride (pocket, hand, pushing something) gives one crossing per
        stride: the other foot's step is a bump below the crossing level. Where the local
        autocorrelation cadence (:func:`local_step_period`) says that an interval between two
        starts spans two or more step periods, the steps the crossings skipped are added
        (:func:`cadence_fill`, ``inferred``). The cadence reads a period as a stride only when
        that gives at most this many steps/s: walking, not a run, because a phone in the hand
        shows a step as a large and a small hump that would read as a stride at 2.5 steps/s and
        more, steps/s (2.2: the fast end of walking cadence; not tuned on the data); 0 disables.
    turn_steps : bool
        Steps in a turn are not periodic (a walker pivots or shuffles round): a start where the
        heading turns by ``bridge_turn_deg`` within ``periodicity_window_s`` (:func:`turning_mask`,
        needs a gyro) is exempt from ``min_periodicity``.
    bridge_lost_steps : bool
        Infer the steps the norm cannot show (see :func:`lost_steps`): where two detected starts
        are more than ``bridge_ratio`` local step intervals apart and raw data are missing
        between them (dropped packets) or the heading turns by ``bridge_turn_deg`` (a U-turn),
        the missing steps are added (``inferred``); a detected step that lost more than
        ``bridge_min_gap_fraction`` of its samples gets its neighbours' patterns
        (``patterns_imputed``).
    bridge_ratio : float
        An interval counts as holding lost steps when it exceeds this × the local step interval.
    bridge_min_gap_fraction : float
        Missing raw data inside the interval must be at least this × the local step interval
        (a shorter gap cannot hide a step); also the share of a step's duration that must be
        missing for its patterns to be imputed, dimensionless.
    bridge_turn_deg : float
        Heading change inside an interval that marks a turn, degrees (needs a gyro).
    bridge_activity_rel : float
        An interval whose norm varies at least this × as much as the surrounding walking
        (standard deviation) holds steps too irregular to pass the periodicity rule, dimensionless;
        0 disables this case.
    bridge_max_s : float
        Longest interval between two detected starts that is bridged, s (a longer one may be a
        stop, not lost data).
    max_missing_calibration : float
        A walk of known length whose raw samples are missing (dropped packets) for more than this
        fraction of its duration does not calibrate: it is left out of the K fit (eq. 14) and of
        the model ranking, and gets an out-of-sample estimate like any new walk; 1 keeps all.
    """

    level_mode: str = "running_mean"
    level_window_s: float = 2.0  # s
    level_fixed_mps2: float = G0  # m/s²
    stationary_std_mps2: float = 0.15  # m/s²
    min_peak_height_mps2: float = 0.15  # m/s²
    peak_height_rel: float = 0.2  # × local std of the norm
    min_rise_rate_mps3: float = 0.5  # m/s³
    rise_rate_rel: float = 0.0  # × local std × 2π /s
    amplitude_window_s: float = 4.0  # s
    peak_search_s: float = 0.5  # s
    max_above_s: float = 0.8  # s
    min_step_interval_s: float = 0.25  # s
    cadence_fraction: float = 0.6  # × local median step interval
    cadence_window_s: float = 10.0  # s
    max_step_duration_s: float = 1.0  # s
    above_rel: float = 0.0  # × time since the previous upward crossing, 0 = off
    bout_gap_s: float = 1.0  # s, longest interval inside a walking bout
    bout_rhythm: float = 1.5  # largest ratio of neighbouring intervals in a slow bout
    bout_end_rel: float = 0.3  # × median peak height of the bout
    min_bout_steps: int = 4  # steps
    bout_regularity: float = 0.0  # max |log(interval ratio)|, 0 = off
    min_periodicity: float = 0.5  # normalised autocorrelation at a step or stride lag, 0 = off
    periodicity_window_s: float = 3.0  # s
    periodicity_min_lag_s: float = 0.5  # s
    stride_fill_max_sps: float = 2.2  # steps/s, fastest walking a stride reading may give; 0 = off
    turn_steps: bool = True
    bridge_lost_steps: bool = True
    bridge_ratio: float = 1.5  # × local step interval
    bridge_min_gap_fraction: float = 0.25  # × local step interval
    bridge_turn_deg: float = 45.0  # degrees
    bridge_activity_rel: float = 0.5  # × local walking std of the norm, 0 = off
    bridge_max_s: float = 4.0  # s
    max_missing_calibration: float = 0.10  # fraction of the walk's samples

    def __post_init__(self) -> None:
        if self.level_mode not in LEVEL_MODES:
            raise ValueError(f"level_mode must be one of {LEVEL_MODES}, got {self.level_mode!r}")
        positive = {
            "level_window_s": self.level_window_s,
            "level_fixed_mps2": self.level_fixed_mps2,
            "stationary_std_mps2": self.stationary_std_mps2,
            "amplitude_window_s": self.amplitude_window_s,
            "peak_search_s": self.peak_search_s,
            "min_step_interval_s": self.min_step_interval_s,
            "cadence_window_s": self.cadence_window_s,
            "max_step_duration_s": self.max_step_duration_s,
        }
        for name, value in positive.items():
            if not value > 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        for name in ("bout_end_rel", "max_above_s", "min_peak_height_mps2", "peak_height_rel", "min_rise_rate_mps3", "rise_rate_rel"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not (0.0 <= self.cadence_fraction < 1.0):
            raise ValueError(f"cadence_fraction must be in [0, 1), got {self.cadence_fraction}")
        if int(self.min_bout_steps) < 1:
            raise ValueError(f"min_bout_steps must be >= 1, got {self.min_bout_steps}")
        if not (0.0 <= self.min_periodicity < 1.0):
            raise ValueError(f"min_periodicity must be in [0, 1), got {self.min_periodicity}")
        if not self.periodicity_window_s > 0:
            raise ValueError(f"periodicity_window_s must be > 0 s, got {self.periodicity_window_s}")
        if not (0.0 < self.periodicity_min_lag_s < 2 * self.max_step_duration_s):
            raise ValueError(
                f"periodicity_min_lag_s must be > 0 and below 2 × max_step_duration_s "
                f"({2 * self.max_step_duration_s} s), got {self.periodicity_min_lag_s}"
            )
        if not self.bout_gap_s > 0 or not self.bout_rhythm > 1:
            raise ValueError(f"bout_gap_s must be > 0 s and bout_rhythm > 1, got {self.bout_gap_s}, {self.bout_rhythm}")
        if self.bout_regularity < 0:
            raise ValueError(f"bout_regularity must be >= 0, got {self.bout_regularity}")
        if self.stride_fill_max_sps < 0:
            raise ValueError(f"stride_fill_max_sps must be >= 0 steps/s (0: off), got {self.stride_fill_max_sps}")
        if not self.bridge_ratio > 1:
            raise ValueError(f"bridge_ratio must be > 1, got {self.bridge_ratio}")
        if not (0.0 < self.bridge_min_gap_fraction <= 1.0):
            raise ValueError(f"bridge_min_gap_fraction must be in (0, 1], got {self.bridge_min_gap_fraction}")
        if self.bridge_activity_rel < 0:
            raise ValueError(f"bridge_activity_rel must be >= 0, got {self.bridge_activity_rel}")
        if not self.bridge_turn_deg > 0:
            raise ValueError(f"bridge_turn_deg must be > 0 degrees, got {self.bridge_turn_deg}")
        if not (0.0 <= self.max_missing_calibration <= 1.0):
            raise ValueError(f"max_missing_calibration must be in [0, 1], got {self.max_missing_calibration}")
        if not self.bridge_max_s > 0:
            raise ValueError(f"bridge_max_s must be > 0 s, got {self.bridge_max_s}")
        if self.max_step_duration_s <= self.min_step_interval_s:
            raise ValueError(
                f"max_step_duration_s ({self.max_step_duration_s} s) must exceed "
                f"min_step_interval_s ({self.min_step_interval_s} s)"
            )


STEP_COLUMNS = (
    "step_index", "t_start_s", "t_end_s", "p1", "p2", "p3", "p4", "p5", "p6",
    "piece", "level_mps2", "peak_height_mps2", "rise_rate_mps3", "inferred", "patterns_imputed",
)


# --------------------------------------------------------------------------- helpers


def _moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean over n samples, edges by reflection."""
    n = max(1, min(int(n), x.size))
    return ndimage.uniform_filter1d(x, size=n, mode="reflect")


def _moving_std(x: np.ndarray, n: int) -> np.ndarray:
    m = _moving_mean(x, n)
    m2 = _moving_mean(x * x, n)
    return np.sqrt(np.maximum(m2 - m * m, 0.0))


def stationary_mask(norm: np.ndarray, fs_hz: float, std_thresh_mps2: float, window_s: float = 1.0) -> np.ndarray:
    """Samples whose surrounding ``window_s`` of norm has a standard deviation below the threshold.

    Parameters
    ----------
    norm : (n,) acceleration norm, m/s²
    fs_hz : sampling rate, Hz
    std_thresh_mps2 : threshold on the moving standard deviation, m/s²
    window_s : window length, s

    Returns
    -------
    (n,) bool
    """
    return _moving_std(np.asarray(norm, float), int(round(window_s * fs_hz))) < std_thresh_mps2


def crossing_level(norm: np.ndarray, fs_hz: float, params: StepParams) -> np.ndarray:
    """Crossing level of one continuous piece, m/s², per sample (see the module docstring)."""
    x = np.asarray(norm, float)
    if params.level_mode == "fixed":
        return np.full(x.size, params.level_fixed_mps2)
    if params.level_mode == "mean":
        return np.full(x.size, float(np.mean(x)))
    if params.level_mode == "stationary":
        still = stationary_mask(x, fs_hz, params.stationary_std_mps2)
        if still.sum() >= fs_hz:  # at least 1 s of standing
            return np.full(x.size, float(np.median(x[still])))
        return np.full(x.size, float(np.mean(x)))
    n = max(1, min(int(round(params.level_window_s * fs_hz)), x.size))
    if params.level_mode == "running_median":
        return ndimage.median_filter(x, size=n, mode="reflect")
    return _moving_mean(x, n)


def _upward_crossings(x: np.ndarray, level: np.ndarray) -> np.ndarray:
    """Indices i with x[i-1] < level[i-1] and x[i] >= level[i]."""
    d = x - level
    return np.flatnonzero((d[:-1] < 0) & (d[1:] >= 0)) + 1


def _candidates(x, level, amp, fs, p: StepParams):
    """Upward crossings with their sub-sample time offset, peak height and rise rate."""
    d = x - level
    idx = _upward_crossings(x, level)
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
            lim = max(above, p.above_rel * (i - idx[k - 1])) if k > 0 and p.above_rel > 0 else above
            returns[k] = pos < neg.size and neg[pos] - i <= lim
        d0, d1 = d[i - 1], d[i]
        frac[k] = d0 / (d0 - d1) if d1 != d0 else 0.0  # linear interpolation of the crossing
        j_end = min(n, i + search)
        seg = d[i:j_end]
        below = np.flatnonzero(seg < 0)
        stop = below[0] if below.size else seg.size
        stop = max(stop, 1)
        j_peak = int(np.argmax(seg[:stop]))
        heights[k] = seg[j_peak]
        rises[k] = float(np.max(slope[i - 1 : i + j_peak + 1]))
    ok = returns & (heights >= np.maximum(p.min_peak_height_mps2, p.peak_height_rel * amp[idx])) & (
        rises >= np.maximum(p.min_rise_rate_mps3, p.rise_rate_rel * amp[idx] * 2 * np.pi)
    )
    return idx, frac, heights, rises, ok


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


def local_step_period(norm: np.ndarray, fs_hz: float, max_stride_sps: float) -> np.ndarray:
    """Step period of the walking around each sample of one piece, s; NaN where the norm is not periodic.

    The autocorrelation cadence of :func:`pipeline.signal.cadence.cadence_track` (windows of a
    few seconds; a period L is read as a stride when r(L / 2) is not anti-correlated and 2 / L is
    at most ``max_stride_sps``), one value per sample of the slot each window speaks for.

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
    tr = cadence_track(np.arange(x.size) / fs_hz, x, fs_hz, None, CadenceParams(max_stride_cadence_sps=max_stride_sps))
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


# --------------------------------------------------------------------------- detection


def detect_step_starts(norm: np.ndarray, fs_hz: float, params: StepParams | None = None,
                       turning: np.ndarray | None = None):
    """Step starts in one continuous, uniformly sampled piece of the acceleration norm.

    Parameters
    ----------
    norm : (n,) acceleration norm, m/s² (eq. 6), uniform at fs_hz
    fs_hz : sampling rate, Hz
    params : StepParams
    turning : (n,) bool or None, samples inside a turn (:func:`turning_mask`): steps on the spot
        are not periodic, so a start there is exempt from the periodicity rule

    Returns
    -------
    dict of arrays (one entry per step): ``t_offset_s`` start time from the first sample, s
    (sub-sample, linear interpolation of the crossing); ``index`` sample index at or just after the
    crossing; ``level_mps2``; ``peak_height_mps2``; ``rise_rate_mps3``.
    """
    p = params or StepParams()
    x = np.asarray(norm, float)
    empty = {k: np.zeros(0) for k in ("t_offset_s", "level_mps2", "peak_height_mps2", "rise_rate_mps3")}
    empty["index"] = np.zeros(0, int)
    empty["filled"] = np.zeros(0, bool)
    if x.size < 3:
        return empty
    level = crossing_level(x, fs_hz, p)
    amp = _moving_std(x, int(round(p.amplitude_window_s * fs_hz)))
    idx, frac, heights, rises, ok = _candidates(x, level, amp, fs_hz, p)
    idx, frac, heights, rises = idx[ok], frac[ok], heights[ok], rises[ok]
    times = (idx - 1 + frac) / fs_hz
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
    if p.stride_fill_max_sps > 0 and keep.sum() >= 2:
        period = local_step_period(x, fs_hz, p.stride_fill_max_sps)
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
    if p.min_periodicity > 0 and keep.any():
        kidx = np.flatnonzero(keep)
        r = periodicity(x - level, fs_hz, idx[kidx], p.periodicity_window_s, p.periodicity_min_lag_s,
                        max(2 * p.max_step_duration_s, p.bout_gap_s))  # a stride, or one slow step
        aperiodic = r < p.min_periodicity
        if turning is not None:
            aperiodic &= ~turning[idx[kidx]]
        keep[kidx[aperiodic]] = False
    keep[keep] = bout_mask(times[keep], p.max_step_duration_s, int(p.min_bout_steps), p.bout_regularity,
                           p.bout_gap_s, p.bout_rhythm)
    if p.bout_end_rel > 0 and keep.any():
        kidx = np.flatnonzero(keep)
        kt, kh = times[kidx], heights[kidx]
        bout_id = np.concatenate([[0], np.cumsum(~bout_links(kt, p.max_step_duration_s, p.bout_gap_s, p.bout_rhythm))])
        for b in np.unique(bout_id):
            members = np.flatnonzero(bout_id == b)
            if members.size >= 3 and kh[members[-1]] < p.bout_end_rel * np.nanmedian(kh[members]):
                keep[kidx[members[-1]]] = False
    return {
        "t_offset_s": times[keep],
        "index": idx[keep],
        "level_mps2": level[idx[keep]],
        "peak_height_mps2": heights[keep],
        "rise_rate_mps3": rises[keep],
        "filled": filled[keep],
    }


def bout_links(times: np.ndarray, max_interval_s: float, gap_s: float = 0.0, rhythm: float = 2.5) -> np.ndarray:
    """Which consecutive step starts belong to one walking bout.

    Starts k and k+1 are linked when their interval I_k is at most ``max_interval_s`` (a step), or
    when I_k lies in a run of at least 3 consecutive intervals, each in (max_interval_s / 2,
    gap_s], whose neighbours differ by at most a factor ``rhythm``: slow walking (0.4–1 steps/s)
    and a placement that shows only every stride keep their bouts, while an isolated crossing of
    handling the device, or the one or two long intervals of a walk slowing to a stop, do not.

    Parameters
    ----------
    times : (m,) sorted step start times, s
    max_interval_s : an interval up to this always links, s
    gap_s : longest interval inside a bout, s (≤ max_interval_s disables the rhythm rule)
    rhythm : largest ratio between neighbouring intervals that keeps the rhythm, dimensionless

    Returns
    -------
    (m − 1,) bool
    """
    iv = np.diff(np.asarray(times, float))
    link = iv <= max_interval_s
    if gap_s > max_interval_s and iv.size > 2:
        ok = (iv <= gap_s) & (iv > max_interval_s / 2)
        pair = ok[1:] & ok[:-1] & (np.abs(np.log(np.maximum(iv[1:], 1e-9) / np.maximum(iv[:-1], 1e-9))) <= np.log(rhythm))
        # pair k joins intervals k and k+1; a run of m ≥ 2 consecutive pairs keeps one rhythm over
        # m + 1 ≥ 3 intervals (a walk slowing to a stop gives one or two long intervals, not three)
        k = 0
        while k < pair.size:
            if not pair[k]:
                k += 1
                continue
            j = k
            while j + 1 < pair.size and pair[j + 1]:
                j += 1
            if j - k + 2 >= 3:
                link[k:j + 2] = True
            k = j + 1
    return link


def bout_mask(times: np.ndarray, max_interval_s: float, min_steps: int, regularity: float = 0.0,
              gap_s: float = 0.0, rhythm: float = 2.5) -> np.ndarray:
    """Mask of the step starts that belong to walking bouts of at least ``min_steps`` steps.

    Parameters
    ----------
    times : (m,) sorted step start times, s
    max_interval_s, gap_s, rhythm : how consecutive starts link into a bout (:func:`bout_links`)
    min_steps : smallest bout kept, steps
    regularity : if > 0, a bout also breaks where |ln(interval_k / interval_{k-1})| > regularity

    Returns
    -------
    (m,) bool
    """
    m = times.size
    if m == 0 or min_steps <= 1:
        return np.ones(m, bool)
    iv = np.diff(times)
    link = bout_links(times, max_interval_s, gap_s, rhythm)  # link[k]: step k and k+1 in the same bout
    if regularity > 0 and iv.size > 1:
        ratio = np.abs(np.log(np.maximum(iv[1:], 1e-9) / np.maximum(iv[:-1], 1e-9)))
        # an irregular interval breaks the link it belongs to
        link[1:] &= ratio <= regularity
    bout_id = np.concatenate([[0], np.cumsum(~link)])
    sizes = np.bincount(bout_id)
    return sizes[bout_id] >= min_steps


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


def step_patterns(norm: np.ndarray, vertical: np.ndarray, fs_hz: float, i0: int, i1: int,
                  t_start_s: float, t_end_s: float, g_mps2: float) -> tuple[float, ...]:
    """Patterns p1…p6 of one step over samples i0 ≤ i < i1 (eq. 7–12).

    Parameters
    ----------
    norm, vertical : (n,) acceleration norm and vertical acceleration, m/s²
    fs_hz : sampling rate, Hz (the integral of eq. 10 is a rectangle sum, dt = 1/fs)
    i0, i1 : sample range of the step, t_s ≤ t < t_e
    t_start_s, t_end_s : step start and end, s
    g_mps2 : local gravity subtracted in eq. 10, m/s² (the crossing level)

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
    p4 = float(np.sum(np.abs(an - g_mps2)) / fs_hz)  # eq. 10
    p5 = float(np.max(an) - np.min(an))  # eq. 11
    p6 = float(np.max(av) - np.min(av))  # eq. 12
    return p1, p2, p3, p4, p5, p6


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


def turn_angle(pre: Preprocessed, a_s: np.ndarray, b_s: np.ndarray) -> np.ndarray:
    """Heading change inside each interval [a, b), rad, from the vertical gyro rate (eq. 17).

    ω = gyro · ĝ with ĝ the low-passed gravity direction of ``pre``; the heading is its running
    rectangle integral (no bias removal: over the few seconds of an interval a consumer gyro's
    bias adds a degree or two). Zero everywhere when the recording has no gyro.
    """
    a = np.asarray(a_s, float)
    if pre.gyro is None or a.size == 0:
        return np.zeros(a.size)
    from pipeline.signal.heading import integrate_heading

    g = pre.gravity / np.maximum(np.linalg.norm(pre.gravity, axis=1, keepdims=True), 1e-9)
    omega = np.sum(pre.gyro * g, axis=1)  # vertical rate, rad/s
    psi = integrate_heading(pre.t_s, omega)  # eq. 17, rad
    return np.interp(np.asarray(b_s, float), pre.t_s, psi) - np.interp(a, pre.t_s, psi)


def turning_mask(pre: Preprocessed, window_s: float, min_turn_rad: float) -> np.ndarray | None:
    """Samples around which the heading changes by at least ``min_turn_rad`` within ``window_s``.

    The heading change over the centred window [t − window_s / 2, t + window_s / 2] of the
    vertical gyro rate (:func:`turn_angle`, eq. 17); None without a gyro.

    Parameters
    ----------
    pre : Preprocessed
    window_s : s; min_turn_rad : rad

    Returns
    -------
    (n,) bool or None
    """
    if pre.gyro is None:
        return None
    return np.abs(turn_angle(pre, pre.t_s - window_s / 2, pre.t_s + window_s / 2)) >= min_turn_rad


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
               window_s: float, activity: np.ndarray | None = None, min_activity_rel: float = 0.0) -> np.ndarray:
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
    if clean.sum() < 3:
        return np.zeros(0)
    mid = (t[:-1] + t[1:]) / 2
    cm, civ = mid[clean], iv[clean]
    use_act = activity is not None and min_activity_rel > 0
    act = np.asarray(activity, float) if use_act else np.zeros(iv.size)
    cact = act[clean]
    out = []
    # candidates: intervals with missing data or a turn, and intervals longer than a step (the
    # activity case only applies to these: within max_step_s, an active interval is just a step
    # the detector read as one, e.g. a stride of an arm-swinging phone)
    long = iv > max_step_s
    for k in np.flatnonzero((long | (missing > 0) | (turn >= min_turn_rad)) & (iv <= max_bridge_s)):
        lo, hi = np.searchsorted(cm, mid[k] - window_s / 2), np.searchsorted(cm, mid[k] + window_s / 2)
        if hi - lo < 3:
            continue
        T = float(np.median(civ[lo:hi]))
        if iv[k] < ratio * T:
            continue
        active = use_act and long[k] and act[k] >= min_activity_rel * float(np.median(cact[lo:hi]))
        if missing[k] < min_gap_fraction * T and turn[k] < min_turn_rad and not active:
            continue
        n = int(round(iv[k] / T)) - 1
        if n >= 1:
            out.extend(t[k] + iv[k] * np.arange(1, n + 1) / (n + 1))
    return np.asarray(sorted(out))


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


def _with_lost_steps(df: pd.DataFrame, pre: Preprocessed, p: StepParams) -> pd.DataFrame:
    """Add the steps lost in raw-data gaps and turns (:func:`lost_steps`) to the detected ones.

    Step ends and p1 are recomputed (3.1 step 4, eq. 7). The patterns p2…p6 of an inferred step
    come from its own samples when they are there (a turn), else from its neighbours (a gap);
    a detected step that lost more than ``bridge_min_gap_fraction`` of its duration to a gap gets
    its neighbours' patterns too. ``inferred`` and ``patterns_imputed`` flag both.
    """
    df = df.sort_values("t_start_s", kind="stable").reset_index(drop=True)
    ts = df["t_start_s"].to_numpy(float)
    missing = gap_overlap(ts[:-1], ts[1:], pre.gaps_s)
    turn = turn_angle(pre, ts[:-1], ts[1:])
    lost = lost_steps(ts, missing, turn, p.max_step_duration_s, p.bridge_ratio, p.bridge_min_gap_fraction,
                      np.deg2rad(p.bridge_turn_deg), p.bridge_max_s, p.cadence_window_s,
                      activity=interval_activity(pre, ts), min_activity_rel=p.bridge_activity_rel)
    if lost.size:
        prev = np.clip(np.searchsorted(ts, lost) - 1, 0, None)
        add = df.iloc[prev].copy()
        add["t_start_s"] = lost
        add["piece"] = _piece_at(pre, lost)
        add[["peak_height_mps2", "rise_rate_mps3"]] = np.nan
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
        te = np.where(link, np.minimum(nxt, ts + p.max_step_duration_s), te_old)
        df["t_end_s"] = te
        df["p1"] = 1.0 / (te - ts)  # eq. 7
        # an inferred step, and a detected one that now ends earlier, get the patterns of their samples
        for i in np.flatnonzero(inferred | (np.abs(te - te_old) > 1e-9)):
            pats = _patterns_at(pre, float(ts[i]), float(te[i]), float(df.loc[i, "level_mps2"]))
            if pats is not None:
                df.loc[i, list(PATTERNS[1:])] = pats[1:]
    dur = (df["t_end_s"] - df["t_start_s"]).to_numpy(float)
    lost_part = gap_overlap(ts, df["t_end_s"].to_numpy(float), pre.gaps_s)
    hurt = lost_part > p.bridge_min_gap_fraction * dur
    df["patterns_imputed"] = hurt
    if hurt.any():
        _impute_patterns(df, hurt, exclude=inferred)
    return df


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
    next start or start + max_step_duration_s, never beyond the piece), p1 (1/s), p2 and p3
    ((m/s²)²), p4 (m/s), p5 and p6 (m/s²), piece, level_mps2 (crossing level used, also the g
    of eq. 10), peak_height_mps2 (above the level), rise_rate_mps3.
    """
    p = params or StepParams()
    turning = turning_mask(pre, p.periodicity_window_s, np.deg2rad(p.bridge_turn_deg)) if p.turn_steps else None
    rows = []
    for k in np.unique(pre.piece):
        sel = np.flatnonzero(pre.piece == k)
        x = pre.norm[sel]
        # patterns (eq. 8–12) on the wider-band signal when preprocess provides it
        xp = (pre.norm_pattern if pre.norm_pattern is not None else pre.norm)[sel]
        v = (pre.vertical_pattern if pre.vertical_pattern is not None else pre.vertical)[sel]
        t = pre.t_s[sel]
        fs = pre.fs_hz
        found = detect_step_starts(x, fs, p, None if turning is None else turning[sel])
        starts = t[0] + found["t_offset_s"]
        piece_end = t[-1] + 1.0 / fs
        for j in range(starts.size):
            ts = float(starts[j])
            nxt = float(starts[j + 1]) if j + 1 < starts.size else np.inf
            te = min(nxt, ts + p.max_step_duration_s, piece_end)  # 3.1 step 4
            i0 = int(np.ceil((ts - t[0]) * fs - 1e-9))
            i1 = int(np.ceil((te - t[0]) * fs - 1e-9))
            i1 = max(i1, i0 + 1)
            g_level = float(found["level_mps2"][j])
            pats = step_patterns(xp, v, fs, i0, min(i1, x.size), ts, te, g_level)
            rows.append((ts, te, *pats, int(k), g_level, float(found["peak_height_mps2"][j]),
                         float(found["rise_rate_mps3"][j]), bool(found["filled"][j]), False))
    df = pd.DataFrame(rows, columns=list(STEP_COLUMNS[1:]))
    if p.bridge_lost_steps and len(df) >= 3:
        df = _with_lost_steps(df, pre, p)
    df.insert(0, "step_index", np.arange(len(df), dtype=int))
    return df


# --------------------------------------------------------------------------- scoring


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

