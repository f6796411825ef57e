"""The per-recording computation: SI arrays in, result frames out (no I/O).

Called by the per-recording task of :mod:`pipeline.run` for every recording that changed. Which
stages run depends on the manifest's ``purpose``: ``static`` recordings get the Allan analysis
(eq. 1), noise terms, error-model fits (eq. 2–5) and the PDR budget their noise terms imply;
``walk`` recordings get steps (3.1), patterns (eq. 7–12) and step headings (eq. 17–18); an empty
purpose gets steps and, where long static stretches are found, the Allan analysis of the longest.
Every recording gets the motion-mode window features (4.2).
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np
import pandas as pd

from pipeline.config import Config
from pipeline.errors import DataError
from pipeline.ingest import IngestResult
from pipeline.manifest import RecordingSpec
from pipeline.timing import StageTimer

if TYPE_CHECKING:
    from typing import Protocol
else:
    Protocol = object

#: A detected step start matches a reference event within this, s, after the constant offset.
EVENT_TOLERANCE_S = 0.25

#: A recording with more raw samples than this (11.6 h at 100 Hz) lets go of them while the 25 Hz
#: stages run and has them read back for the heading and the Allan analysis (``raw_store``).
RELEASE_ABOVE = 1 << 22


class RawStore(Protocol):
    """Where the raw samples of a recording can be dropped and read back from (the warehouse)."""

    def release(self) -> None:
        """Drop the caller's references to the raw arrays."""

    def reload(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The raw samples again: t_s (s), acc (m/s²), gyro (rad/s) or None."""
        ...


#: The step-detection figure of steps.md: this long a stretch of the norm, s, from
#: ``STEP_FIGURE_LEAD_S`` before the recording's first step.
STEP_FIGURE_S = 10.0
STEP_FIGURE_LEAD_S = 1.0
#: The motion-mode figure of a recording without labels keeps the minimum and the maximum of the
#: norm in this many equal bins (at most twice as many points): a figure's width in pixels.
MODE_FIGURE_BINS = 2000


def _segments_frame(spec: RecordingSpec) -> pd.DataFrame:
    return pd.DataFrame([{"start_s": s.start_s, "end_s": s.end_s, "label": s.label} for s in spec.segments],
                        columns=["start_s", "end_s", "label"])


def segment_quality(t_s: np.ndarray, fs_hz: float, spec: RecordingSpec) -> pd.DataFrame:
    """Share of the raw samples missing (dropped packets) in each segment, or the whole recording,
    and the longest hole in its stamps (a clock that jumps forward leaves one such hole, dropped
    packets leave many short ones).

    Parameters
    ----------
    t_s : (n,) raw time stamps, s
    fs_hz : the rate estimated from the stamps, Hz
    spec : the recording's manifest row (segments; none = one segment ``all``)

    Returns
    -------
    DataFrame segment_id, n_samples, expected_samples ((end − start) · fs), missing_fraction
    (1 − n / expected, clipped to [0, 1]), longest_gap_s (s: the longest time without a sample
    inside the segment beyond one sample interval, from its start to its end; 0 below half an
    interval).
    """
    t = np.asarray(t_s, float)
    segs = [(s.segment_id, s.start_s, s.end_s) for s in spec.segments if s.start_s is not None and s.end_s is not None]
    if not spec.segments:
        segs = [("all", float(t[0]), float(t[-1]) + 1.0 / fs_hz)]
    rows = []
    for sid, a, b in segs:
        inside = t[(t >= a) & (t < b)]
        n = int(inside.size)
        expected = max((b - a) * fs_hz, 1.0)
        stops = np.concatenate([[max(a, float(t[0]))], inside, [min(b, float(t[-1]) + 1.0 / fs_hz)]])
        holes = np.diff(stops) - 1.0 / fs_hz
        rows.append({"segment_id": sid, "n_samples": n, "expected_samples": expected,
                     "missing_fraction": _fraction_missing(n, expected),
                     "longest_gap_s": longest if (longest := float(holes.max(initial=0.0))) >= 0.5 / fs_hz else 0.0})
    return pd.DataFrame(rows, columns=["segment_id", "n_samples", "expected_samples", "missing_fraction",
                                       "longest_gap_s"])


def _fraction_missing(n: int, expected: float) -> float:
    """1 − n / expected samples, clipped to [0, 1]; below 1e-9 (the rounding of a whole segment's
    span × rate) it is 0, so that ``missing_fraction = 0`` finds the walks with none missing
    (newuser6 M15: 2.1e-14)."""
    frac = float(np.clip(1.0 - n / expected, 0.0, 1.0))
    return 0.0 if frac < 1e-9 else frac


def envelope(n: int, y: np.ndarray, bins: int) -> np.ndarray:
    """Indices (sorted, unique) of the minimum and the maximum of ``y`` in each of ``bins`` equal
    runs of its ``n`` samples; every index when n <= 2 · bins (a plot of them looks like the whole)."""
    if n <= 2 * bins:
        return np.arange(n)
    edges = np.linspace(0, n, bins + 1).astype(int)
    idx = [a + int(f(y[a:b])) for a, b in zip(edges[:-1], edges[1:], strict=True) for f in (np.argmin, np.argmax)]
    return np.unique(np.asarray(idx))


def norm_series(pre, steps: pd.DataFrame | None, labelled: bool, focus_s: float | None = None) -> pd.DataFrame:
    """The acceleration norm (eq. 6) behind the step figures of steps.md.

    Parameters
    ----------
    pre : the preprocessed recording (``t_s`` s, ``norm`` m/s²)
    steps : its detected steps (``t_start_s``, s), or None (a static recording)
    labelled : whether the recording has labels (activity or a labelled segment)
    focus_s : where the step figure's excerpt should start instead of the first step, s
        (:func:`figure_focus`: the doubtful stretch steps.md's caption names), or None

    Returns
    -------
    DataFrame figure, t_s (s), norm_ms2 (m/s²): ``step_detection`` rows for ``STEP_FIGURE_S``
    from ``STEP_FIGURE_LEAD_S`` before ``focus_s`` or else the first step (when there are steps);
    ``motion_modes`` rows, the norm's envelope over the whole recording (:func:`envelope`), for a
    recording without labels that has steps.
    """
    parts = []
    if steps is not None and len(steps):
        start = float(steps["t_start_s"].min()) if focus_s is None or not np.isfinite(focus_s) else float(focus_s)
        t0 = start - STEP_FIGURE_LEAD_S
        m = (pre.t_s >= t0) & (pre.t_s <= t0 + STEP_FIGURE_S)
        parts.append(pd.DataFrame({"figure": "step_detection", "t_s": pre.t_s[m], "norm_ms2": pre.norm[m]}))
        if not labelled:
            i = envelope(pre.t_s.size, pre.norm, MODE_FIGURE_BINS)
            parts.append(pd.DataFrame({"figure": "motion_modes", "t_s": pre.t_s[i], "norm_ms2": pre.norm[i]}))
    if not parts:
        return pd.DataFrame(columns=["figure", "t_s", "norm_ms2"])
    return pd.concat(parts, ignore_index=True).astype({"figure": object, "t_s": "float64", "norm_ms2": "float64"})


def unlabel_windows(wf: pd.DataFrame, intervals_s: list[tuple[float, float]]) -> pd.DataFrame:
    """``wf`` with no label on the windows overlapping any (start_s, end_s) interval (s)."""
    if wf.empty or "label" not in wf:
        return wf
    a = wf["window_start_s"].to_numpy(float)
    b = wf["window_end_s"].to_numpy(float)
    hit = np.zeros(len(wf), bool)
    for start, end in intervals_s:
        hit |= (a < end) & (b > start)
    wf = wf.copy()
    wf["label"] = wf["label"].astype(object)
    wf.loc[hit, "label"] = None
    return wf


def process_recording(t_s: np.ndarray, acc: np.ndarray, gyro: np.ndarray | None, fs_hz: float,
                      spec: RecordingSpec, config: Config,
                      ingest: IngestResult | None = None,
                      timer: StageTimer | None = None,
                      raw_store: RawStore | None = None,
                      budget_cache: Path | None = None,
                      budget_used: list[str] | None = None) -> tuple[dict[str, pd.DataFrame], list[str]]:
    """Run the numeric stages on one recording.

    Parameters
    ----------
    t_s : (n,) s, recording clock, strictly increasing (may be irregular, may have gaps)
    acc : (n, 3) m/s², including gravity (unless ``ingest.gravity_free``)
    gyro : (n, 3) rad/s, or None
    fs_hz : Hz, the rate estimated from the time stamps
    ingest : what ingest found: ``gravity_free`` is passed on as ``Preprocessed.gravity_free``;
        windows overlapping ``flat_intervals_s`` (a stuck sensor) lose their label, so that they
        neither train nor score the classifier
    timer : records the wall-clock time of each stage (``stage_timings``), optional
    raw_store : for a recording longer than ``RELEASE_ABOVE`` samples the raw arrays are let go
        (``raw_store.release()``, and this function's own references) while the 25 Hz stages run,
        and read back (``raw_store.reload()``) for the heading and the Allan analysis: the peak
        memory holds either the raw or the 25 Hz signals with their stage, not both
    budget_cache : folder of the noise budgets already simulated (:func:`cached_noise_budget`),
        optional: a budget whose inputs are there is read, not simulated again
    budget_used : the cache entries (file stems) this recording's budget read or wrote are
        appended to it (so that a run can prune the entries no recording uses), optional

    Returns
    -------
    tables : per-recording result tables (without recording_id), keyed by table name
    warnings : what the stages had to say about this recording
    """
    from pipeline.signal.features import recording_window_features
    from pipeline.signal.preprocess import preprocess

    timer = timer or StageTimer()
    tables: dict[str, pd.DataFrame] = {}
    warnings: list[str] = []
    gravity_free = bool(ingest.gravity_free) if ingest is not None else False
    acc_walk = acc  # what steps, heading and features see; the static (Allan) stages keep the input
    with timer("preprocess"):
        if gravity_free:
            from pipeline.signal.preprocess import restore_gravity

            acc_walk = restore_gravity(t_s, acc, config.preprocess.up_window_s)
            warnings.append(f"gravity-free acceleration: g was put back along the axis of largest acceleration "
                            f"variance over {config.preprocess.up_window_s:g} s windows (the vertical of a walking "
                            "trunk), and steps, heading and features use that signal; the count is refused when "
                            "it disagrees with the independent cadence estimate")
        pre = preprocess(t_s, acc_walk, gyro, config.preprocess)
    pre.gravity_free = gravity_free
    warnings += list(pre.warnings)

    with timer("window_features"):
        gyro_norm = np.linalg.norm(pre.gyro, axis=1) if pre.gyro is not None else None
        tables["window_features"] = recording_window_features(
            pre.t_s, pre.norm, pre.fs_hz, config.windows, gyro_norm=gyro_norm, piece=pre.piece,
            segments=_segments_frame(spec), activity=spec.activity)
        if ingest is not None and ingest.flat_intervals_s:
            tables["window_features"] = unlabel_windows(tables["window_features"], ingest.flat_intervals_s)
        tables["segment_quality"] = segment_quality(t_s, fs_hz, spec)

    # (not a gravity-free one: its heading needs the restored acceleration, not the stored one)
    released = raw_store is not None and t_s.size > RELEASE_ABOVE and not gravity_free
    if released:
        assert raw_store is not None
        del t_s, acc, acc_walk, gyro
        raw_store.release()
    if spec.purpose != "static":
        with timer("steps"):
            steps = _detect(pre, config)
        with timer("cadence"):
            step_tables, cadence_warnings = _cadence_and_events(pre, steps, spec, config)
        labelled = spec.activity is not None or any(s.label is not None for s in spec.segments)
        tables["norm_series"] = norm_series(pre, steps, labelled,
                                            figure_focus(step_tables["step_cadence"], steps["t_start_s"].to_numpy(float)))
        del pre  # the 25 Hz signals are done with: the heading and the Allan analysis use the raw samples
        if released:
            assert raw_store is not None
            with timer("read_samples"):
                t_s, acc, gyro = raw_store.reload()
            acc_walk = acc
        tables.update(_headings(t_s, acc_walk, gyro, fs_hz, steps, spec, config, warnings, timer,
                                ingest.gyro_missing_s if ingest is not None else []))
        tables.update(step_tables)
        warnings += cadence_warnings
    else:
        del pre
        if released:
            assert raw_store is not None
            with timer("read_samples"):
                t_s, acc, gyro = raw_store.reload()

    if spec.purpose == "static":
        tables.update(_static(t_s, acc, gyro, fs_hz, spec, config, warnings, timer, whole=True, budget_cache=budget_cache,
                              budget_used=budget_used))
    elif spec.purpose is None:
        tables.update(_static(t_s, acc, gyro, fs_hz, spec, config, warnings, timer, whole=False,
                              budget_cache=budget_cache, budget_used=budget_used))
    return tables, warnings


def figure_focus(cadence: pd.DataFrame, step_starts_s: np.ndarray) -> float | None:
    """Where steps.md's figure of this recording should start, s, or None (at its first step).

    steps.md captions the figure of a doubtful recording with its most doubtful ``step_cadence``
    row (the largest |cadence_disagreement|, then scope and segment_id, as
    ``pipeline.report.steps``): the figure shows that row's periodic stretch with no step when it
    has one, else the first step inside a doubtful segment (or the segment's start).
    ``step_starts_s`` (m,) the detected step starts, s.
    """
    flagged = cadence[cadence["flagged"]]
    if flagged.empty:
        return None
    order = flagged.assign(_d=flagged["cadence_disagreement"].abs()).sort_values(
        ["_d", "scope", "segment_id"], ascending=[False, True, True], na_position="last", kind="stable")
    r = order.iloc[0]
    if np.isfinite(r["silent_start_s"]):
        return float(r["silent_start_s"])
    if r["scope"] != "segment":
        return None
    inside = step_starts_s[(step_starts_s >= r["start_s"]) & (step_starts_s < r["end_s"])]
    return float(inside.min()) if inside.size else float(r["start_s"])


def _detect(pre, config: Config) -> pd.DataFrame:
    """Steps (3.1) and their patterns (eq. 7–12) on the preprocessed signals."""
    from pipeline.signal.steps import detect_steps

    return detect_steps(pre, config.steps)


def _cadence_and_events(pre, steps: pd.DataFrame, spec: RecordingSpec,
                        config: Config) -> tuple[dict[str, pd.DataFrame], list[str]]:
    """The cadence check and the event scores of the detected steps, and the cadence warnings."""
    warnings: list[str] = []
    out = {"step_cadence": _cadence_check(pre, steps, spec, config, warnings)}
    if pre.gravity_free:
        _refuse_doubtful_gravity_free(out["step_cadence"])
    if spec.events_t_s:
        out["step_event_scores"] = _event_scores(steps["t_start_s"].to_numpy(), np.asarray(spec.events_t_s, float),
                                                 spec, config)
    return out, warnings


def _headings(t_s, acc, gyro, fs_hz, steps: pd.DataFrame, spec, config, warnings,
              timer: StageTimer, gyro_missing_s: list[tuple[float, float]]) -> dict[str, pd.DataFrame]:
    """Step headings (eq. 17–18) from the raw samples; returns the steps table with them and
    ``heading_gap_s`` (the gaps across which the heading is unknown, with the stretches that a
    gyro file does not cover, ``gyro_missing_s``: (time [s] where the heading is known again or no
    longer, length [s]))."""
    out: dict[str, pd.DataFrame] = {}
    steps["heading_rad"] = np.nan
    steps["heading_gap_s"] = np.nan
    if gyro is None:
        warnings.append("no gyro: steps are counted but no heading or PDR track can be computed "
                        "(eq. 17 needs an angular rate); add gyro_columns if the file has them, or gyro_path and "
                        "gyro_columns if the gyro is in a file of its own (phyphox: one CSV per sensor)")
    elif len(steps):
        from pipeline.signal.heading import step_headings

        try:
            # The raw-rate signal: the heading filters work best on it (measured on IPOL).
            with timer("heading"):
                res = step_headings(t_s, acc, gyro, fs_hz, steps["t_start_s"].to_numpy(),
                                    steps["t_end_s"].to_numpy(), spec.psi0_rad, config.heading)
        except DataError as exc:
            warnings.append(f"no PDR track: {exc}")
        else:
            steps["heading_rad"] = res.heading_rad
            gap = res.gap_s if res.gap_s is not None else np.full(len(steps), np.nan)
            if gyro_missing_s:
                from pipeline.signal.heading import step_gaps

                gap = np.fmax(gap, step_gaps(gyro_missing_s, steps["t_start_s"].to_numpy(float)))
            steps["heading_gap_s"] = gap
            warnings += list(res.warnings)
    out["steps"] = steps
    return out


def _cadence_check(pre, steps: pd.DataFrame, spec: RecordingSpec, config: Config, warnings: list[str]) -> pd.DataFrame:
    """The detected count beside the count implied by an independent cadence estimate.

    One row for the whole recording (scope ``recording``, segment_id ``all``: every detected step
    against the cadence over the periodic time) and one per segment that is labelled walking (a
    label of ``[classify] pdr_modes``) or has a true step count (scope ``segment``: the steps whose
    midpoint lies in [start, end), as sql/010_step_segments.sql). A row is flagged, and a warning
    added, when the two counts differ by more than ``[cadence] max_disagreement`` of the
    cadence-implied count, or when periodic motion lasts more than ``[cadence] min_silent_s``
    with no detected step.
    """
    from pipeline.signal.cadence import cadence_track, check_counts

    cp = config.cadence
    track = cadence_track(pre.t_s, pre.norm, pre.fs_hz, pre.piece, cp)
    ts = steps["t_start_s"].to_numpy(float)
    mid = (ts + steps["t_end_s"].to_numpy(float)) / 2
    t0, t1 = float(pre.t_s[0]), float(pre.t_s[-1]) + 1.0 / pre.fs_hz
    still = config.classify.still_modes  # a label in which nobody walks: its periodic motion is no missed step
    spans: list[tuple] = [("recording", "all", t0, t1, ts.size, False,
                           spec.activity if spec.activity in still else None)]
    for seg in spec.segments:
        if seg.start_s is None or seg.end_s is None:
            continue
        walking = seg.label in config.classify.pdr_modes
        if walking or seg.true_steps is not None:
            n = int(np.count_nonzero((mid >= seg.start_s) & (mid < seg.end_s)))
            spans.append(("segment", seg.segment_id, seg.start_s, seg.end_s, n, walking,
                          seg.label if seg.label in still else None))
    out = check_counts(track, ts, spans, cp)
    for r in out[out.flagged].itertuples():
        where = "recording" if r.scope == "recording" else f"segment {r.segment_id}"
        warnings.append(f"doubtful step count in {where}: {r.reason}")
    edges = walking_at_edges(track, ts, steps["t_end_s"].to_numpy(float), t0, t1)
    if edges:
        warnings.append(edge_warning(edges))
    return out


def walking_at_edges(track: pd.DataFrame, t_start_s: np.ndarray, t_end_s: np.ndarray, t0: float, t1: float,
                     ) -> list[tuple[str, float]]:
    """The edges of a recording (``start``, ``end``) that walking runs into, each with the time
    from the edge to its nearest counted step (s): the cadence track's slot at the edge is periodic
    and the first (last) detected step lies between half a step period and
    :data:`EDGE_REACH_PERIODS` step periods from the edge — room for the one step the edge cut.
    A step farther in says the motion at the edge was not the walk's (picking the sensor up before
    a walk that starts standing, newuser6 M0); a long periodic stretch with no step is the cadence
    check's warning, not this one. ``track`` from :func:`pipeline.signal.cadence.cadence_track`;
    times in s."""
    out: list[tuple[str, float]] = []
    per = track[track["periodic"].astype(bool)]
    if per.empty or t_start_s.size == 0:
        return out
    first, last = per.iloc[0], per.iloc[-1]
    slot = float(track["t1_s"].iloc[0] - track["t0_s"].iloc[0])
    gap0, gap1 = float(t_start_s[0] - t0), float(t1 - t_end_s[-1])
    p0, p1 = 1.0 / float(first["cadence_sps"]), 1.0 / float(last["cadence_sps"])  # step periods, s
    if float(first["t0_s"]) <= t0 + slot and 0.5 * p0 < gap0 <= EDGE_REACH_PERIODS * p0:
        out.append(("start", gap0))
    if float(last["t1_s"]) >= t1 - slot and 0.5 * p1 < gap1 <= EDGE_REACH_PERIODS * p1:
        out.append(("end", gap1))
    return out


#: How far from a file's edge (in step periods) its first or last counted step may lie for the walk
#: to run into the edge: the cut step's own period and a margin for a short first step.
EDGE_REACH_PERIODS = 2.0


def edge_warning(edges: list[tuple[str, float]]) -> str:
    """The warning for :func:`walking_at_edges`'s edges (each named with its gap, s)."""
    where = " and ".join(f"{e} (its {'first' if e == 'start' else 'last'} counted step "
                         f"{'begins' if e == 'start' else 'ends'} {gap:.2f} s from it)" for e, gap in edges)
    return (f"walking runs into the recording's {where}: a step cut by the file's edge is not counted, so pieces "
            "of one continuous walk count low (about half a step at each cut edge; set [steps] edge_steps = true "
            "to count a step whose heel strike is in the file)")


#: What to export instead of a gravity-free acceleration, for the message that refuses one.
WITH_GRAVITY_HINT = ("export the accelerometer WITH gravity instead (phyphox: \"Acceleration (with g)\", "
                     "not \"Linear Acceleration\"; Android: TYPE_ACCELEROMETER, not TYPE_LINEAR_ACCELERATION; "
                     "a logger's accG/acc_with_gravity columns) and set acc_columns to those three columns")


def _refuse_doubtful_gravity_free(cadence: pd.DataFrame) -> None:
    """Fail a gravity-free recording whose count the cadence check doubts (DataError, with what to export).

    Without gravity the vertical is only a guess (the axis of largest variance, see
    :func:`pipeline.signal.preprocess.dominant_axis`); where the count on it disagrees with the
    independent cadence estimate of the same signal (the recording-scope row of ``step_cadence``
    flagged), the guess failed, and a count would be a number nobody can trust.
    """
    rec = cadence[cadence["scope"] == "recording"]
    if rec.empty or not bool(rec["flagged"].iloc[0]):
        return
    raise DataError(f"acceleration without gravity: the vertical is only guessed (the axis of largest variance), "
                    f"and the independent cadence check does not confirm the count on it ({rec['reason'].iloc[0]}), "
                    f"so it is not reported; {WITH_GRAVITY_HINT}")


def _event_scores(det: np.ndarray, ref: np.ndarray, spec, config) -> pd.DataFrame:
    """Step-event precision, recall and timing against the reference events (events.csv).

    One row for the whole recording (scope ``recording``) and one per labelled walking segment
    (a label of ``[classify] pdr_modes``; scope ``segment``): the reference events starting inside
    the segment against the detected starts that, corrected by the recording's constant offset,
    lie in [start − tolerance, end + tolerance] (symmetric: a detection just after the last
    contact still matches it). The offset (detector start − event, s) is estimated once per
    recording.
    """
    from pipeline.signal.steps import estimate_offset, match_events

    offset = estimate_offset(det, ref)
    off = 0.0 if np.isnan(offset) else offset
    tol = EVENT_TOLERANCE_S
    scopes = [("recording", None, np.ones(det.size, bool), np.ones(ref.size, bool))]
    for seg in spec.segments:
        if seg.label in config.classify.pdr_modes and seg.start_s is not None and seg.end_s is not None:
            scopes.append(("segment", seg.segment_id, (det - off >= seg.start_s - tol) & (det - off <= seg.end_s + tol),
                           (ref >= seg.start_s) & (ref <= seg.end_s)))
    rows = []
    for scope, seg_id, d_in, r_in in scopes:
        score = match_events(det[d_in], ref[r_in], tol, offset_s=off)
        rows.append({"scope": scope, "segment_id": seg_id, "n_reference": int(r_in.sum()),
                     "n_detected": int(d_in.sum()), "precision": score["precision"], "recall": score["recall"],
                     "timing_error_s": score["mean_abs_timing_error_s"], "offset_s": offset, "tolerance_s": tol})
    return pd.DataFrame(rows)


#: share of windows that move (:func:`moving_fraction`) above which a recording declared static is
#: said not to be at rest: a knock on the bench in an hour's log is far below it, a walk far above
MAX_MOVING_SHARE = 0.01


def _static(t_s, acc, gyro, fs_hz, spec, config, warnings, timer: StageTimer, whole: bool,
            budget_cache: Path | None = None, budget_used: list[str] | None = None) -> dict[str, pd.DataFrame]:
    """Allan deviation (eq. 1), noise terms, grade, error-model fits (eq. 2–5), implied PDR budget."""
    from pipeline.signal.allan import characterise, find_static_intervals, moving_fraction

    out: dict[str, pd.DataFrame] = {}
    if whole:
        sel = slice(None)
        intervals = [(float(t_s[0]), float(t_s[-1]))]
        share, first_s = moving_fraction(t_s, acc, config.allan)
        if share > MAX_MOVING_SHARE:
            warnings.append(
                f"purpose = static, but the recording moves: in {100 * share:.0f}% of its "
                f"{config.allan.static_window_s:g}-s windows (the first at {first_s:.1f} s) the acceleration norm "
                f"varies by more than {config.allan.static_acc_std_max_ms2:g} m/s² (std), which no sensor at rest "
                "does; the Allan terms and the grade then describe the motion, not the sensor's noise. Check the "
                "row, or leave purpose empty to analyse the longest static stretch")
    else:
        with timer("static_intervals"):
            intervals = find_static_intervals(t_s, acc, gyro, params=config.allan)
        if not intervals:
            return out
        start, end = max(intervals, key=lambda iv: iv[1] - iv[0])
        sel = slice(int(np.searchsorted(t_s, start)), int(np.searchsorted(t_s, end, side="right")))
        warnings.append(f"Allan analysis on the longest static stretch found, {start:.1f}–{end:.1f} s")
    out["static_intervals"] = pd.DataFrame(intervals, columns=["start_s", "end_s"])
    dt = np.diff(t_s[sel])
    if dt.size and np.max(dt) > 1.5 * np.median(dt):
        warnings.append("the static log has gaps (dropped samples): the Allan analysis treats the samples as "
                        "contiguous, which biases long-τ values")
    g = gyro[sel] if gyro is not None else None
    with timer("allan"):
        allan, noise = characterise(fs_hz, acc[sel], g, config.allan)
    out["allan"], out["noise_parameters"] = allan, noise
    if g is not None:
        from pipeline.signal.error_models import fit_static_recording

        try:
            with timer("error_models"):
                out["error_model_fits"] = fit_static_recording(g, fs_hz, config.error_models)
        except DataError as exc:
            warnings.append(f"no error-model fit: {exc}")
        with timer("noise_budget"):
            out["noise_budget"] = _noise_budget(noise, acc[sel], config, spec.recording_id, warnings, budget_cache,
                                                budget_used)
    return out


def noise_budget_key(terms: tuple, config: Config) -> str:
    """The cache key (file stem) of the noise budget of gyro noise ``terms`` under ``[simulate]``
    and this code version."""
    from pipeline import cache_key

    values = [repr(float(v)) if v is not None else "None" for v in terms]
    return cache_key(repr(config.simulate), *values, length=20)


def cached_noise_budget(cache: Path | None, terms: tuple, config: Config,
                        compute: Callable[[], pd.DataFrame], used: list[str] | None = None) -> pd.DataFrame:
    """The Monte Carlo budget of the gyro noise ``terms`` (white noise, bias instability, rate random
    walk; as ``noise_parameters``) under ``[simulate]``: read from folder ``cache`` when simulated
    before with the same inputs and code, else ``compute()`` (raises ValueError for unusable
    terms) stored there. The budget depends on nothing else (its seed and run count are fixed), so
    a recording processed again (another ``[steps]`` setting, a changed manifest row) whose noise
    terms are the same does not simulate it again; changed terms or ``[simulate]`` do. ``source``
    is the caller's to set. ``used`` (optional) gets the entry's key appended."""
    import os
    import uuid

    if cache is None:
        return compute()
    key = noise_budget_key(terms, config)
    if used is not None:
        used.append(key)
    path = Path(cache) / f"{key}.parquet"
    if path.is_file():
        try:
            return pd.read_parquet(path)
        except (OSError, ValueError):  # a damaged file: simulated again and replaced
            pass
    df = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:6]}")
        df.to_parquet(tmp, index=False)
        os.replace(tmp, path)
    except OSError:  # a cache that cannot be written costs time, not results
        pass
    return df


def prune_noise_budgets(cache: Path, keep: set[str]) -> int:
    """Remove from ``cache`` the budgets (``<key>.parquet``) whose key is not in ``keep``, and the
    half-written files of a run that died (``.<key>.parquet.<pid>-<tag>``); returns how many files
    were removed. A file that cannot be removed stays (it costs space, not results)."""
    removed = 0
    if not Path(cache).is_dir():
        return 0
    for path in Path(cache).iterdir():
        entry = path.name.endswith(".parquet") and not path.name.startswith(".")
        if not path.is_file() or (entry and path.stem in keep):
            continue
        if not entry and not path.name.startswith("."):
            continue  # not ours
        try:
            path.unlink()
            removed += 1
        except OSError:
            pass
    return removed


def _noise_budget(noise: pd.DataFrame, acc: np.ndarray, config: Config, source: str,
                  warnings: list[str], cache: Path | None = None, used: list[str] | None = None) -> pd.DataFrame:
    """PDR error budget implied by the measured noise terms of the heading gyro.

    ``cache``: folder of budgets simulated before (:func:`cached_noise_budget`), or None; ``used``
    gets the key of the cache entry read or written.

    The heading gyro is the axis closest to the gravity direction of the static log (``acc`` in
    m/s²). Where the log's mean acceleration is far from g (gravity removed, or a moving log), the
    vertical is unknown and the budget is that of the noisiest gyro axis (largest white noise), with
    a warning: a conservative budget rather than an arbitrary axis.
    """
    from pipeline.signal.preprocess import G0
    from pipeline.simulate import budget_from_noise_terms

    gyro_rows = noise[noise["sensor"] == "gyro"]
    if gyro_rows.empty:
        return pd.DataFrame()
    mean_acc = np.nanmean(acc, axis=0)
    if float(np.linalg.norm(mean_acc)) >= 0.5 * G0:
        axis = "xyz"[int(np.argmax(np.abs(mean_acc)))]
    else:
        axis = str(gyro_rows.sort_values("white_noise", ascending=False, na_position="last").iloc[0]["axis"])
        warnings.append(f"the static log's mean acceleration ({np.linalg.norm(mean_acc):.2f} m/s²) is far from g, "
                        f"so the vertical gyro axis is unknown: the PDR noise budget uses the noisiest axis, {axis}")
    rows = gyro_rows[gyro_rows["axis"] == axis]
    if rows.empty:
        return pd.DataFrame()
    r = rows.iloc[0]
    terms = (r["white_noise"], r["bias_instability"], r["rate_random_walk"])
    try:
        df = cached_noise_budget(cache, terms, config, lambda: budget_from_noise_terms(*terms, params=config.simulate),
                                 used)
    except ValueError:
        return pd.DataFrame()
    df["source"] = source
    df.insert(0, "gyro_axis", axis)
    return df
