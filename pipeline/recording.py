"""The per-recording computation: SI arrays in, result frames out (no I/O).

Called by the per-recording task of :mod:`pipeline.run` for every recording that changed. Which
stages run depends on the manifest's ``purpose``: ``static`` recordings get the Allan analysis
(eq. 1), noise terms, error-model fits (eq. 2–5) and the PDR budget their noise terms imply;
``walk`` recordings get steps (3.1), patterns (eq. 7–12) and step headings (eq. 17–18); an empty
purpose gets steps and, where long static stretches are found, the Allan analysis of the longest.
Every recording gets the motion-mode window features (4.2).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.config import Config
from pipeline.errors import DataError
from pipeline.manifest import RecordingSpec


def _segments_frame(spec: RecordingSpec) -> pd.DataFrame:
    return pd.DataFrame([{"start_s": s.start_s, "end_s": s.end_s, "label": s.label} for s in spec.segments],
                        columns=["start_s", "end_s", "label"])


def process_recording(t_s: np.ndarray, acc: np.ndarray, gyro: np.ndarray | None, fs_hz: float,
                      spec: RecordingSpec, config: Config) -> tuple[dict[str, pd.DataFrame], list[str]]:
    """Run the numeric stages on one recording.

    Parameters
    ----------
    t_s : (n,) s, recording clock, strictly increasing (may be irregular, may have gaps)
    acc : (n, 3) m/s², including gravity
    gyro : (n, 3) rad/s, or None
    fs_hz : Hz, the rate estimated from the time stamps

    Returns
    -------
    tables : per-recording result tables (without recording_id), keyed by table name
    warnings : what the stages had to say about this recording
    """
    from pipeline.signal.features import recording_window_features
    from pipeline.signal.preprocess import preprocess

    tables: dict[str, pd.DataFrame] = {}
    warnings: list[str] = []
    pre = preprocess(t_s, acc, gyro, config.preprocess)
    warnings += list(pre.warnings)

    gyro_norm = np.linalg.norm(pre.gyro, axis=1) if pre.gyro is not None else None
    tables["window_features"] = recording_window_features(
        pre.t_s, pre.norm, pre.fs_hz, config.windows, gyro_norm=gyro_norm, piece=pre.piece,
        segments=_segments_frame(spec), activity=spec.activity)

    if spec.purpose != "static":
        tables.update(_steps(t_s, acc, gyro, fs_hz, pre, spec, config, warnings))

    if spec.purpose == "static":
        tables.update(_static(t_s, acc, gyro, fs_hz, spec, config, warnings, whole=True))
    elif spec.purpose is None:
        tables.update(_static(t_s, acc, gyro, fs_hz, spec, config, warnings, whole=False))
    return tables, warnings


def _steps(t_s, acc, gyro, fs_hz, pre, spec, config, warnings) -> dict[str, pd.DataFrame]:
    """Steps (3.1), patterns (eq. 7–12), step headings (eq. 17–18) and event scores."""
    from pipeline.signal.steps import detect_steps, estimate_offset, match_events

    out: dict[str, pd.DataFrame] = {}
    steps = detect_steps(pre, config.steps)
    steps["heading_rad"] = np.nan
    if gyro is None:
        warnings.append("no gyro: steps are counted but no heading or PDR track can be computed "
                        "(eq. 17 needs an angular rate); add gyro_columns if the file has them")
    elif len(steps):
        from pipeline.signal.heading import step_headings

        try:
            # The raw-rate signal: the heading filters work best on it (measured on IPOL).
            res = step_headings(t_s, acc, gyro, fs_hz, steps["t_start_s"].to_numpy(), steps["t_end_s"].to_numpy(),
                                spec.psi0_rad, config.heading)
        except DataError as exc:
            warnings.append(f"no PDR track: {exc}")
        else:
            steps["heading_rad"] = res.heading_rad
            warnings += list(res.warnings)
    out["steps"] = steps
    if spec.events_t_s:
        ref = np.asarray(spec.events_t_s, float)
        det = steps["t_start_s"].to_numpy()
        offset = estimate_offset(det, ref)
        tol = config.steps.event_tolerance_s if hasattr(config.steps, "event_tolerance_s") else 0.25
        score = match_events(det, ref, tol, offset_s=0.0 if np.isnan(offset) else offset)
        out["step_event_scores"] = pd.DataFrame([{
            "n_reference": int(ref.size), "n_detected": int(det.size),
            "precision": score["precision"], "recall": score["recall"],
            "timing_error_s": score["mean_abs_timing_error_s"], "offset_s": offset, "tolerance_s": tol,
        }])
    return out


def _static(t_s, acc, gyro, fs_hz, spec, config, warnings, whole: bool) -> dict[str, pd.DataFrame]:
    """Allan deviation (eq. 1), noise terms, grade, error-model fits (eq. 2–5), implied PDR budget."""
    from pipeline.signal.allan import characterise, find_static_intervals

    out: dict[str, pd.DataFrame] = {}
    if whole:
        sel = slice(None)
        intervals = [(float(t_s[0]), float(t_s[-1]))]
    else:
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
    allan, noise = characterise(fs_hz, acc[sel], g, config.allan)
    out["allan"], out["noise_parameters"] = allan, noise
    if g is not None:
        from pipeline.signal.error_models import fit_static_recording

        try:
            out["error_model_fits"] = fit_static_recording(g, fs_hz, config.error_models)
        except DataError as exc:
            warnings.append(f"no error-model fit: {exc}")
        out["noise_budget"] = _noise_budget(noise, acc[sel], config, spec.recording_id)
    return out


def _noise_budget(noise: pd.DataFrame, acc: np.ndarray, config: Config, source: str) -> pd.DataFrame:
    """PDR error budget implied by the measured noise terms of the heading gyro.

    The heading gyro is the axis closest to the gravity direction of the static log.
    """
    from pipeline.simulate import budget_from_noise_terms

    axis = "xyz"[int(np.argmax(np.abs(np.nanmean(acc, axis=0))))]
    rows = noise[(noise["sensor"] == "gyro") & (noise["axis"] == axis)]
    if rows.empty:
        return pd.DataFrame()
    r = rows.iloc[0]
    try:
        df = budget_from_noise_terms(r["white_noise"], r["bias_instability"], r["rate_random_walk"],
                                     params=config.simulate, source=source)
    except ValueError:
        return pd.DataFrame()
    df.insert(0, "gyro_axis", axis)
    return df
