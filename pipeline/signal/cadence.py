"""An independent cadence estimate from the autocorrelation of the acceleration norm.

The step detector (:mod:`pipeline.signal.steps`) counts crossings one by one; this module does
not look at crossings at all. In windows of the norm it finds the step period as the lag of the
autocorrelation's first strong peak, so that a count it implies (cadence × time) can be set
beside the detected count, and a disagreement said (a warning, a flagged row) instead of a
doubtful count passing silently. The detector also reads this local period to add the steps that
a stride-showing placement hides between two crossings; the check stays independent where the
crossings show every step, and where they are filled, detector and cadence agree by
construction (the check then rests on the cadence alone).

Step or stride. Walking repeats itself after one step and after one stride (two steps). A trunk
sensor shows every step; a phone in a pocket or a hand pushing something may show mostly the
stride, with a small bump between two large peaks. The first strong autocorrelation peak is then
at the stride lag L; the window is read as strides when the autocorrelation at L/2 is not
anti-correlated (r(L/2) > ``half_lag_max_r``): when every step shows, shifting by half a step
period puts peaks onto troughs (r ≈ −0.9 measured on trunk and phone walks), and when only the
stride shows, half a stride puts a large peak onto the small one (r ≈ 0). The test is not
always clear: a phone in the hand shows each step as a large and a small hump (heel strike,
push-off), and at 1.3 steps/s r(L/2) scatters around −0.5 (Oxford Pixel_Jamie_Carpet_InHand_1),
so that a window may read the step as a stride of 2.7 steps/s. ``max_stride_cadence_sps`` limits
the stride reading to a cadence range.

Pure numpy: no file I/O.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.signal.runs import true_runs
from pipeline.text import plural

#: The shortest walking bout, steps (issue 11: bouts of 3 steps and more): a disagreement between
#: two counts that are both below it is no doubt about a walk (:func:`check_counts`).
MIN_BOUT_STEPS = 3

#: The activity test of a slot looks this far beyond each side of it, s (:func:`cadence_track`):
#: a standing slot this close to walking still counts as periodic, which places each end of a
#: periodic stretch only to within hop_s / 2 + this (:func:`count_resolution`).
ACTIVITY_MARGIN_S = 0.5


@dataclass(frozen=True)
class CadenceParams:
    """Parameters of the cadence estimate (TOML section ``[cadence]``).

    Attributes
    ----------
    window_s : float
        Length of an autocorrelation window, s. Lags up to half of it are searched, so a 6 s
        window finds steps down to 1/3 step/s and strides down to 2/3 step/s.
    hop_s : float
        Step between window centres, s; each window speaks for the ``hop_s`` around its centre.
    min_cadence_sps : float
        Slowest step frequency searched, steps/s (lags up to 2 / min_cadence_sps: its stride).
    max_cadence_sps : float
        Fastest step frequency searched, steps/s (lags from 1 / max_cadence_sps).
    min_periodicity : float
        A window is periodic (walking) when its autocorrelation at the step or stride period is
        at least this, dimensionless in (0, 1).
    peak_rel : float
        The period is the first autocorrelation maximum at least this × the largest one,
        dimensionless.
    half_lag_max_r : float
        A period L is a stride (cadence 2/L) when r(L/2) exceeds this, dimensionless.
    max_stride_cadence_sps : float
        ... and when 2/L is at most this, steps/s. The check keeps the whole range (a wrist while
        running shows the arm's stride at 2.8 steps/s); the step detector, which adds steps from
        this reading, limits it to walking (``[steps] stride_fill_max_sps``).
    max_disagreement : float
        Detected and cadence-implied counts that differ by more than this fraction of the
        cadence-implied count are flagged.
    min_silent_s : float
        Periodic motion lasting longer than this with no detected step is flagged, s.
    activity_rel : float
        A window speaks for its centre only where the norm moves: the standard deviation over the
        ``hop_s`` slot ± ``ACTIVITY_MARGIN_S`` must be at least this × the whole window's, dimensionless (so that
        the standing just before and after a walk, inside a window that holds the walk, is not
        counted as walking time).
    min_motion_std_ms2 : float
        ... and at least this in absolute terms, m/s²: a still sensor's noise (0.005–0.03 m/s² for
        MEMS accelerometers at 50–100 Hz) or a machine's hum can be periodic, but it is not a
        walk; a step's heel strike moves the norm by far more (0.5–5 m/s²).
    """

    window_s: float = 6.0  # s
    hop_s: float = 0.5  # s
    min_cadence_sps: float = 0.4  # steps/s
    max_cadence_sps: float = 3.5  # steps/s
    min_periodicity: float = 0.5
    peak_rel: float = 0.8
    half_lag_max_r: float = -0.5
    max_disagreement: float = 0.10
    min_silent_s: float = 5.0  # s
    activity_rel: float = 0.3
    min_motion_std_ms2: float = 0.05  # m/s²
    max_stride_cadence_sps: float = 3.5  # steps/s (= max_cadence_sps: no limit)

    def __post_init__(self) -> None:
        if not (self.window_s > 0 and self.hop_s > 0):
            raise ValueError("window_s and hop_s must be > 0 s")
        if not (0 < self.min_cadence_sps < self.max_cadence_sps):
            raise ValueError(f"need 0 < min_cadence_sps < max_cadence_sps, got {self.min_cadence_sps}, "
                             f"{self.max_cadence_sps}")
        if not (0 < self.min_periodicity < 1 and 0 < self.peak_rel <= 1):
            raise ValueError("min_periodicity must be in (0, 1) and peak_rel in (0, 1]")
        if not (-1 <= self.half_lag_max_r <= 1):
            raise ValueError(f"half_lag_max_r must be in [-1, 1], got {self.half_lag_max_r}")
        if not self.min_motion_std_ms2 >= 0:
            raise ValueError(f"min_motion_std_ms2 must be >= 0 m/s², got {self.min_motion_std_ms2}")
        if not (0 <= self.activity_rel < 1):
            raise ValueError(f"activity_rel must be in [0, 1), got {self.activity_rel}")
        if not self.max_stride_cadence_sps > 0:
            raise ValueError(f"max_stride_cadence_sps must be > 0 steps/s, got {self.max_stride_cadence_sps}")
        if not (self.max_disagreement > 0 and self.min_silent_s > 0):
            raise ValueError("max_disagreement and min_silent_s must be > 0")


def autocorrelation(x: np.ndarray, max_lag: int) -> np.ndarray:
    """Normalised autocorrelation r(L), L = 0 … max_lag samples, of a zero-mean signal.

    r(L) = Σ x_i x_{i+L} / sqrt(Σ x_i² · Σ x_{i+L}²) over the overlap (dimensionless, in [−1, 1];
    0 where the overlap is flat). ``x`` (n,) or (m, n): m signals of one length, one r per row
    (the same numbers as one call per row: the FFT and the sums run along each row).
    """
    x = np.asarray(x, float)
    n = x.shape[-1]
    m = min(max_lag, n - 2)
    out = np.zeros(x.shape[:-1] + (max_lag + 1,))
    if m < 0:
        return out
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(x, nfft, axis=-1)
    power = f.reshape(-1, f.shape[-1])
    for row in power:  # one row at a time: a batched complex product can round differently
        np.multiply(row, np.conj(row), out=row)
    num = np.fft.irfft(f, nfft, axis=-1)[..., : m + 1]  # Σ x_i x_{i+L}
    c2 = np.concatenate([np.zeros(x.shape[:-1] + (1,)), np.cumsum(x * x, axis=-1)], axis=-1)
    L = np.arange(m + 1)
    den = np.sqrt(c2[..., n - L] * (c2[..., n:n + 1] - c2[..., L]))
    out[..., : m + 1] = np.where(den > 1e-12, num / np.maximum(den, 1e-12), 0.0)
    return out


def step_period(x: np.ndarray, fs_hz: float, params: CadenceParams | None = None) -> tuple[float, float]:
    """Step period of one window of the norm, s, and its periodicity (autocorrelation there).

    Parameters
    ----------
    x : (n,) acceleration norm, m/s² (the window's mean is removed here)
    fs_hz : sampling rate, Hz

    Returns
    -------
    (period_s, r): NaN and 0 when no autocorrelation maximum lies in the searched lags.
    """
    period, r, _ = _step_periods(np.asarray(x, float)[None, :], fs_hz, params or CadenceParams())
    return float(period[0]), float(r[0])


def _step_periods(w: np.ndarray, fs_hz: float, p: CadenceParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`step_period` of each row of ``w`` ((m, n) windows of the norm, m/s²): the periods
    (s), their periodicities and whether each period found was read as a stride (halved)."""
    rows, n = w.shape
    period = np.full(rows, np.nan)
    strength = np.zeros(rows)
    stride = np.zeros(rows, bool)
    lo = max(1, int(np.floor(fs_hz / p.max_cadence_sps)))
    hi = int(np.ceil(2 * fs_hz / p.min_cadence_sps))  # a stride of the slowest walk
    hi = min(hi, n // 2)  # at least half the window overlaps itself
    if hi <= lo + 1 or rows == 0:
        return period, strength, stride
    x = w - np.mean(w, axis=1, keepdims=True)
    r = autocorrelation(x, hi + 1)
    k = np.arange(lo, hi + 1)
    rk = r[:, k]
    is_max = (rk > r[:, k - 1]) & (rk >= r[:, np.minimum(k + 1, hi + 1)]) & (rk > 0)
    found = is_max.any(axis=1)
    best = np.where(is_max, rk, -np.inf).max(axis=1)
    # the first maximum at least peak_rel × the largest one
    L = k[np.argmax(is_max & (rk >= p.peak_rel * best[:, None]), axis=1)]
    i = np.arange(rows)
    s = r[i, L]
    half = L / 2.0
    # r(L/2) as np.interp gives it: r[L/2], or halfway between its neighbours for an odd L
    i0 = L // 2
    r_half = np.where(L % 2 == 1, (r[i, i0 + 1] - r[i, i0]) * 0.5 + r[i, i0], r[i, i0])
    # a stride must be one of walking: two steps at most max_stride_cadence_sps (a shorter period
    # with a weak second peak is one step with two humps: a phone in the hand)
    st = (half >= lo) & (2.0 * fs_hz / L <= p.max_stride_cadence_sps) & (r_half > p.half_lag_max_r)
    per = np.where(st, half, L) / fs_hz  # a stride: a step takes half of it
    per[~((1.0 / p.max_cadence_sps <= per) & (per <= 1.0 / p.min_cadence_sps))] = np.nan
    period[found], strength[found], stride[found] = per[found], s[found], st[found]
    return period, strength, stride


#: Windows handled in one batch by :func:`cadence_track` (bounds its temporaries to a few MB).
_BATCH_WINDOWS = 1024


def _rows_of(x: np.ndarray, start: np.ndarray, length: int) -> np.ndarray:
    """(m, length) copy of x[start_j : start_j + length] for every j."""
    return x[start[:, None] + np.arange(length)]


def _batched_std(x: np.ndarray, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
    """np.std of x[start_j:stop_j] for every j, batched by length."""
    out = np.empty(start.size)
    for length in np.unique(stop - start):
        j = np.flatnonzero(stop - start == length)
        for c in range(0, j.size, _BATCH_WINDOWS):
            jj = j[c:c + _BATCH_WINDOWS]
            out[jj] = np.std(_rows_of(x, start[jj], int(length)), axis=1)
    return out


def cadence_track(t_s: np.ndarray, norm: np.ndarray, fs_hz: float, piece: np.ndarray | None = None,
                  params: CadenceParams | None = None) -> pd.DataFrame:
    """Cadence in windows of ``window_s`` every ``hop_s`` over a (piecewise uniform) recording.

    Parameters
    ----------
    t_s : (n,) s; norm : (n,) m/s²; fs_hz : Hz (uniform inside a piece)
    piece : (n,) index of the continuous piece of each sample (windows never span two)

    Returns
    -------
    DataFrame t_s (window centre, s), t0_s and t1_s (the slot the row speaks for, s),
    cadence_sps (steps/s, NaN when not periodic), periodicity (autocorrelation at the period,
    dimensionless), periodic (bool: periodicity ≥ min_periodicity, a period found, and the norm
    moving in the slot, see ``activity_rel``), cadence_resolution_sps (half a lag sample of the
    period, c² / (2 fs), steps/s: the cadence cannot be read finer, NaN when not periodic), stride
    (bool: the autocorrelation period was read as a stride and halved).

    The windows of a piece are computed together (:func:`_step_periods` on batches of equal
    length), not one by one.
    """
    p = params or CadenceParams()
    t = np.asarray(t_s, float)
    x = np.asarray(norm, float)
    pc = np.zeros(t.size, int) if piece is None else np.asarray(piece)
    half = int(round(p.window_s * fs_hz / 2))
    hop = max(1, int(round(p.hop_s * fs_hz)))
    near = int(round(ACTIVITY_MARGIN_S * fs_hz))  # either side of a slot
    parts = []
    for k in np.unique(pc):
        sel = np.flatnonzero(pc == k)
        if sel.size < half:
            continue
        xs, ts = x[sel], t[sel]
        c = np.arange(hop // 2, sel.size, hop)
        a, b = np.maximum(0, c - half), np.minimum(sel.size, c + half)
        inside = b - a >= half  # not less than half a window at a piece edge
        c, a, b = c[inside], a[inside], b[inside]
        if c.size == 0:
            continue
        period = np.empty(c.size)
        r = np.empty(c.size)
        stride = np.empty(c.size, bool)
        for length in np.unique(b - a):
            j = np.flatnonzero(b - a == length)
            for s in range(0, j.size, _BATCH_WINDOWS):
                jj = j[s:s + _BATCH_WINDOWS]
                period[jj], r[jj], stride[jj] = _step_periods(_rows_of(xs, a[jj], int(length)), fs_hz, p)
        ok = np.isfinite(period) & (r >= p.min_periodicity)
        if p.activity_rel > 0 and ok.any():
            j = np.flatnonzero(ok)
            s0 = np.maximum(0, c[j] - hop // 2 - near)
            s1 = np.minimum(sel.size, c[j] - hop // 2 + hop + near)
            slot_std = _batched_std(xs, s0, s1)
            ok[j] = (slot_std >= p.activity_rel * _batched_std(xs, a[j], b[j])) & (slot_std >= p.min_motion_std_ms2)
        t0 = ts[c - hop // 2]
        cad = np.where(ok, 1.0 / period, np.nan)
        parts.append(pd.DataFrame({"t_s": ts[c], "t0_s": t0, "t1_s": t0 + hop / fs_hz, "cadence_sps": cad,
                                   "periodicity": r, "periodic": ok, "cadence_resolution_sps": cad * cad / (2 * fs_hz),
                                   "stride": stride}))
    columns = ["t_s", "t0_s", "t1_s", "cadence_sps", "periodicity", "periodic", "cadence_resolution_sps", "stride"]
    if not parts:
        return pd.DataFrame([], columns=columns)
    return pd.concat(parts, ignore_index=True)[columns]


def expected_steps(track: pd.DataFrame, start_s: float, end_s: float) -> tuple[float, float, float]:
    """Steps implied by the cadence track over [start_s, end_s), and its periodic time and mean cadence.

    Σ cadence × (the part of each row's slot [t0_s, t1_s) inside the span) over the periodic rows.

    Returns
    -------
    (expected steps, periodic time s, mean cadence steps/s over the periodic time; NaN if none)
    """
    if track.empty:
        return 0.0, 0.0, float("nan")
    lo = np.maximum(track["t0_s"].to_numpy(float), start_s)
    hi = np.minimum(track["t1_s"].to_numpy(float), end_s)
    w = np.clip(hi - lo, 0.0, None) * track["periodic"].to_numpy(bool)
    cad = np.nan_to_num(track["cadence_sps"].to_numpy(float))
    t_per = float(w.sum())
    n = float(np.sum(w * cad))
    return n, t_per, (n / t_per if t_per > 0 else float("nan"))


def count_resolution(track: pd.DataFrame, start_s: float, end_s: float) -> float:
    """The smallest count difference over [start_s, end_s) the cadence estimate can resolve, steps.

    The implied count N = Σ c · (periodic time) (:func:`expected_steps`) is uncertain for two
    reasons of the estimate's own making, not of the walk:

    - the ends of periodic motion: a slot of ``hop_s`` counts whole or not at all, and its
      activity test looks ``ACTIVITY_MARGIN_S`` beyond it, so each end of a run of periodic
      slots that lies inside the span (not on the span's own, exact, ends) is placed only to
      within e = hop_s / 2 + ACTIVITY_MARGIN_S; a run cannot be wrong by more than its own length
      L inside the span, so it moves N by up to c_run · min(k · e, L), k ∈ {0, 1, 2} its ends
      inside the span (the 1–2 steps a standing segment next to a walk is given are all of this);
    - the period: it is read at an integer lag, ± half a sample, so the cadence is known to
      δc = c² / (2 fs) (``cadence_resolution_sps``), which moves N by δc × the periodic time.

        δN = Σ_runs c_run · min(k · e, L) + Σ_slots δc · (periodic time of the slot)   [steps]

    0 when nothing is periodic.
    """
    if track.empty:
        return 0.0
    t0 = track["t0_s"].to_numpy(float)
    t1 = track["t1_s"].to_numpy(float)
    inside = np.flatnonzero((t1 > start_s) & (t0 < end_s) & track["periodic"].to_numpy(bool))
    if inside.size == 0:
        return 0.0
    e = float(np.median(t1 - t0)) / 2 + ACTIVITY_MARGIN_S
    a = np.maximum(t0[inside], start_s)
    b = np.minimum(t1[inside], end_s)
    cad = np.nan_to_num(track["cadence_sps"].to_numpy(float)[inside])
    res = (np.nan_to_num(track["cadence_resolution_sps"].to_numpy(float)[inside])
           if "cadence_resolution_sps" in track else np.zeros(inside.size))
    lag_term = float(np.sum((b - a) * res))
    # runs of contiguous periodic slots
    new_run = np.concatenate([[True], (np.diff(inside) != 1) | (t0[inside][1:] - t1[inside][:-1] > 1e-6)])
    run = np.cumsum(new_run) - 1
    edge_term = 0.0
    for r in range(int(run[-1]) + 1):
        sel = run == r
        length = float(np.sum(b[sel] - a[sel]))
        k = int(t0[inside][sel][0] > start_s) + int(t1[inside][sel][-1] < end_s)
        c_run = float(np.sum(cad[sel] * (b[sel] - a[sel])) / length) if length > 0 else 0.0
        edge_term += c_run * min(k * e, length)
    return edge_term + lag_term


def silent_periodic_runs(track: pd.DataFrame, step_starts_s: np.ndarray, min_s: float) -> list[tuple[float, float]]:
    """Stretches of periodic motion longer than ``min_s`` with no detected step start in them, s."""
    if track.empty:
        return []
    t0 = track["t0_s"].to_numpy(float)
    t1 = track["t1_s"].to_numpy(float)
    per = track["periodic"].to_numpy(bool)
    st = np.sort(np.asarray(step_starts_s, float))
    out = []
    for i, e in true_runs(per, joined=t0[1:] - t1[:-1] < 1e-6):  # slots that touch
        a, b = t0[i], t1[e - 1]
        # the longest sub-stretch of [a, b) without a step start
        cuts = np.concatenate([[a], st[(st > a) & (st < b)], [b]])
        gaps = np.diff(cuts)
        g = int(np.argmax(gaps))
        if gaps[g] > min_s:
            out.append((float(cuts[g]), float(cuts[g + 1])))
    return out


def _judge(track: pd.DataFrame, ts: np.ndarray, a: float, b: float, n: int, walking: bool, exp: float,
           t_per: float, cad: float, p: CadenceParams) -> tuple[float, float, float, list[str], tuple | None]:
    """One span of :func:`check_counts` that is not labelled a still mode: (implied count, steps;
    disagreement, fraction; count resolution, steps; the reasons to flag it; the longest periodic
    stretch with no step start, (start, end) in s, or None). ``exp``, ``t_per`` (s), ``cad``
    (steps/s): :func:`expected_steps` of the span [a, b) (s); ``ts`` the step starts, s."""
    if walking and t_per > 0:
        exp = cad * (b - a)  # the label says the whole span is walking
    inside = track[(track["t_s"] >= a) & (track["t_s"] < b)] if not track.empty else track
    silent = silent_periodic_runs(inside, ts, p.min_silent_s)
    dis = (n - exp) / exp if exp > 0 else float("nan")
    res = count_resolution(track, a, b)
    reasons = []
    # with no step detected, a disagreement needs periodic motion of min_silent_s (issue 11 item 3:
    # "periodic motion lasts more than 5 s with no step"): a fidget of a second or two while
    # standing is periodic for 2–4 s once the slots' margins are added, and implies a few steps
    judged = n > 0 or t_per >= p.min_silent_s
    if (judged and exp >= 1 and abs(dis) > p.max_disagreement
            and (abs(n - exp) > res or max(n, exp) >= MIN_BOUT_STEPS)):
        within = (f", within the ±{res:.0f} steps the estimate resolves here: the count is not confirmed"
                  if abs(n - exp) <= res else "")
        # what the implied count rests on, so that a user can judge it (a broken-up bout is periodic
        # for only part of its span, and then implies too few steps)
        basis = (f" = {cad:.2f} steps/s × {b - a:.1f} s labelled walking ({t_per:.1f} s of it periodic)"
                 if walking and t_per > 0 else f" = {cad:.2f} steps/s × {t_per:.1f} s periodic of {b - a:.1f} s")
        reasons.append(f"{plural(n, 'step')} detected, the cadence implies {exp:.0f}{basis} "
                       f"({100 * dis:+.0f} %){within}")
    elif exp < 1 and n >= 3:
        reasons.append(f"{plural(n, 'step')} detected but no periodic motion found")
    longest = max(silent, key=lambda g: g[1] - g[0]) if silent else None
    if longest is not None:
        reasons.append(f"periodic motion with no step for {longest[1] - longest[0]:.1f} s "
                       f"({longest[0]:.1f}–{longest[1]:.1f} s)")
    return exp, dis, res, reasons, longest


def check_counts(track: pd.DataFrame, step_starts_s: np.ndarray, spans, params: CadenceParams | None = None) -> pd.DataFrame:
    """Detected counts beside the cadence-implied ones, flagged where they disagree.

    Parameters
    ----------
    track : :func:`cadence_track` of the recording
    step_starts_s : (m,) detected step starts, s
    spans : iterable of (scope, segment_id, start_s, end_s, detected steps[, walking[, still]]);
        ``walking`` (default False): the span is labelled walking from start to end (a reference
        bout), so the implied count is the cadence over its periodic time × the whole span: the
        estimate's slots blur a short bout's ends and its turns into "not periodic", and its
        periodic time alone implied 8 steps for a 12.3 s daily-life bout of 17 (mobgap-lab).
        ``still`` (default None): the span's label when it is a mode in which nobody walks
        (``[classify] still_modes``): its periodic motion (gestures, handling) implies no step, so
        nothing is implied (cadence_steps NaN) and the row is flagged only when
        ``MIN_BOUT_STEPS`` or more steps are detected against the label (newuser6 M7: ST HAR
        recordings labelled stationary read "0 steps detected, the cadence implies 13")
    params : CadenceParams (max_disagreement, min_silent_s)

    Returns
    -------
    DataFrame scope, segment_id, start_s, end_s (s), detected_steps, cadence_sps (steps/s over the
    periodic time), periodic_s (s), cadence_steps (implied count), cadence_disagreement
    ((detected − implied) / implied, fraction; NaN when nothing is implied), count_resolution_steps
    (:func:`count_resolution`, steps), silent_periodic_s (longest periodic stretch without a step
    start, s, 0 when none exceeds min_silent_s), silent_start_s (where that stretch starts, s; NaN
    when there is none), flagged, reason. Flagged: |disagreement| >
    max_disagreement, unless the difference is within count_resolution_steps and neither count
    reaches ``MIN_BOUT_STEPS`` (standing beside a walk is given 1–2 steps: no walk, no doubt; a
    bout whose count the estimate cannot resolve to max_disagreement is flagged, its reason says
    the count is not confirmed; with 0 detected, only when the periodic time reaches min_silent_s:
    a standing segment's fidget of a second or two is no walk), ≥ 3 steps where
    no periodic motion is found, or periodic motion longer than min_silent_s without a step.
    """
    p = params or CadenceParams()
    ts = np.asarray(step_starts_s, float)
    rows = []
    for span in spans:
        scope, sid, a, b, n = span[:5]
        walking = bool(span[5]) if len(span) > 5 else False
        still = span[6] if len(span) > 6 else None
        exp, t_per, cad = expected_steps(track, a, b)
        if still:  # nothing implied; steps against the label are the doubt
            exp = dis = res = float("nan")
            longest = None
            reasons = ([f"{plural(n, 'step')} detected where the manifest says {still!r}, a mode in which "
                        "nobody walks ([classify] still_modes): the steps or the label are wrong"]
                       if n >= MIN_BOUT_STEPS else [])
        else:
            exp, dis, res, reasons, longest = _judge(track, ts, a, b, int(n), walking, exp, t_per, cad, p)
        rows.append({"scope": scope, "segment_id": sid, "start_s": a, "end_s": b, "detected_steps": int(n),
                     "cadence_sps": cad, "periodic_s": t_per, "cadence_steps": exp, "cadence_disagreement": dis,
                     "count_resolution_steps": res, "silent_periodic_s": (longest[1] - longest[0]) if longest else 0.0,
                     "silent_start_s": longest[0] if longest else float("nan"),
                     "flagged": bool(reasons), "reason": "; ".join(reasons) or None})
    return pd.DataFrame(rows, columns=["scope", "segment_id", "start_s", "end_s", "detected_steps", "cadence_sps",
                                       "periodic_s", "cadence_steps", "cadence_disagreement", "count_resolution_steps",
                                       "silent_periodic_s", "silent_start_s",
                                       "flagged", "reason"])
