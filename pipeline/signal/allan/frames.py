"""Per-recording entry point: Allan curves and noise-parameter rows of a static recording."""
from __future__ import annotations

from typing import Optional

import numpy as np
import pandas as pd

from pipeline.errors import DataError
from pipeline.signal.allan.curve import allan_curve
from pipeline.signal.allan.fit import model_adev
from pipeline.signal.allan.grade import datasheet_units, grade_sensor
from pipeline.signal.allan.params import AllanParams
from pipeline.signal.allan.periodic import PeriodicLine, line_allan_variance, periodic_lines, periodic_share
from pipeline.signal.allan.terms import NoiseTerms, noise_terms

ALLAN_COLUMNS = ["sensor", "axis", "method", "tau_s", "adev", "adev_lo", "adev_hi", "n_clusters", "edf", "noise_alpha",
                 "interval_skew", "edf_source", "fit_adev", "periodic_share"]
_UNIT = {"acc": "m/s^2", "gyro": "rad/s"}


def characterise(fs_hz: float, acc: np.ndarray, gyro: Optional[np.ndarray],
                 params: AllanParams = AllanParams()) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Allan curves and noise parameters of one static recording (rows without recording_id).

    Parameters
    ----------
    fs_hz : float
        Constant sample rate [Hz] (resample irregular stamps first; gaps invalidate the analysis).
    acc : (n, 3) array
        Specific force [m/s^2] (gravity included; the mean is removed per axis).
    gyro : (n, 3) array or None
        Angular rate [rad/s]; None (or all NaN) when the recording has no gyro.
    params : AllanParams

    Returns
    -------
    allan : DataFrame
        sensor (gyro/acc), axis (x/y/z), method (overlapping/non_overlapping), tau_s [s],
        adev, adev_lo, adev_hi [rad/s or m/s^2], n_clusters [terms], edf [-], noise_alpha [-],
        interval_skew [-] (third-cumulant factor of the interval, 1: chi-squared), edf_source
        ("measured" from the data's own differences, or "model"), fit_adev [rad/s or m/s^2] (the fitted model at tau_s; overlapping rows only, else NaN),
        periodic_share [-] (fraction of the Allan variance at tau_s explained by narrow spectral
        lines, `periodic.periodic_share`).
    noise_parameters : DataFrame
        sensor, axis, white_noise [rad/s/sqrt(Hz) | m/s^2/sqrt(Hz)], bias_instability [rad/s | m/s^2],
        rate_random_walk [rad/s/sqrt(s) | m/s^2/sqrt(s)], grade, warnings ("; "-joined), and
        ``*_lo``/``*_hi``/``*_bound`` columns, datasheet-unit values (``*_datasheet``,
        ``*_unit``), ``fit_*`` model values, ``tau_bias_instability_s`` [s], ``record_length_s``,
        ``required_record_length_s`` [s], ``grade_reason``, ``grade_basis`` (`grade_basis`),
        ``white_noise_extrapolated``, ``periodic_hz`` [Hz] and ``periodic_rms`` [rad/s | m/s^2]
        (the spectral line that holds most of the Allan variance where the periodic share exceeds
        ``params.periodic_share_max``; NaN when no tau does).
    """
    if not (isinstance(fs_hz, (int, float, np.floating, np.integer)) and np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be a positive sample rate in Hz, got {fs_hz!r}")
    n_max_all = 200_000
    if params.tau_grid == "all" and np.asarray(acc).shape[0] > n_max_all:
        raise ValueError(f"tau_grid = 'all' costs O(n^2): use 'octave' or 'decade' for records longer than "
                         f"{n_max_all} samples (this one has {np.asarray(acc).shape[0]})")
    sensors = [("acc", acc)]
    if gyro is not None:
        g = np.asarray(gyro, dtype=float)
        if not np.all(np.isnan(g)):
            sensors.append(("gyro", g))
    sensors.sort(key=lambda s: s[0] != "gyro")
    allan_rows: list[pd.DataFrame] = []
    noise_rows: list[dict] = []
    for sensor, arr in sensors:
        x = np.asarray(arr, dtype=float)
        if x.ndim != 2 or x.shape[1] != 3:
            raise DataError(f"{sensor} must be an (n, 3) array, got shape {x.shape}")
        if x.shape[0] < params.min_samples:
            raise DataError(f"{sensor}: {x.shape[0]} samples, the Allan analysis needs at least "
                            f"{params.min_samples} ({params.min_samples / fs_hz:.3g} s)")
        for k, axis in enumerate("xyz"):
            y = np.ascontiguousarray(x[:, k])
            if not np.all(np.isfinite(y)):
                raise DataError(f"{sensor} {axis}: NaN or infinite samples; the Allan analysis needs a gap-free record")
            curves = {}
            lines = periodic_lines(y, fs_hz)
            for method, ov in (("overlapping", True), ("non_overlapping", False)):
                c = allan_curve(y, fs_hz, params.tau_grid, ov, params.confidence, params.min_terms,
                                None, params.noise_id_min_points)
                curves[method] = c
                allan_rows.append(pd.DataFrame({
                    "sensor": sensor, "axis": axis, "method": method, "tau_s": c.taus, "adev": c.adev,
                    "adev_lo": c.adev_lo, "adev_hi": c.adev_hi, "n_clusters": c.n.astype(np.int64),
                    "edf": c.edf, "noise_alpha": c.alpha.astype(np.int64),
                    "interval_skew": c.skew, "edf_source": c.edf_source,
                    "periodic_share": periodic_share(lines, c.taus, c.adev),
                }))
            ovc = curves["overlapping"]
            exclude = allan_rows[-2]["periodic_share"].to_numpy(float) > params.periodic_share_max
            nt = noise_terms(ovc, params.slope_tolerance, params.bias_instability_rel_accuracy,
                             params.fit_gauss_markov, params.fit_model_error, params.bias_instability_min_edf,
                             exclude=exclude)
            main_line, periodic_warn = periodic_note(lines, ovc.taus, ovc.adev, exclude, params.periodic_share_max,
                                                     _UNIT[sensor])
            fitted = model_adev(curves["overlapping"].taus, nt.fit_quantization, nt.fit_white_noise,
                                nt.fit_bias_instability, nt.fit_rate_random_walk, nt.fit_ramp,
                                nt.fit_gm_sigma, nt.fit_gm_tau_s)
            allan_rows[-2]["fit_adev"] = fitted  # overlapping rows of this axis
            allan_rows[-1]["fit_adev"] = np.nan
            grade, reason = grade_sensor(sensor, nt.bias_instability, nt.white_noise)
            g_lo, _ = grade_sensor(sensor, nt.bias_instability_lo, nt.white_noise_lo)
            g_hi, _ = grade_sensor(sensor, nt.bias_instability_hi, nt.white_noise_hi)
            basis = grade_basis(sensor, nt)
            if basis != "measured":
                reason += "; " + basis_note(sensor, nt)
            elif g_lo != g_hi:
                reason += f"; borderline: the confidence interval spans {g_lo} to {g_hi}"
            row = {"sensor": sensor, "axis": axis, "white_noise": nt.white_noise,
                   "bias_instability": nt.bias_instability, "rate_random_walk": nt.rate_random_walk,
                   "grade": grade, "warnings": "; ".join(periodic_warn + list(nt.warnings)),
                   "periodic_hz": main_line.f_hz if main_line else np.nan,
                   "periodic_rms": main_line.rms if main_line else np.nan}
            for name, val in nt.__dict__.items():
                if name not in row and name != "warnings":
                    row[name] = val
            row.update(datasheet_units(sensor, nt.white_noise, nt.bias_instability, nt.rate_random_walk))
            row["grade_reason"] = reason
            row["grade_basis"] = basis
            noise_rows.append(row)
    allan = pd.concat(allan_rows, ignore_index=True) if allan_rows else pd.DataFrame(columns=ALLAN_COLUMNS)
    return allan, pd.DataFrame(noise_rows)


def grade_basis(sensor: str, nt: NoiseTerms) -> str:
    """What the grade of one axis rests on: ``"measured"``, ``"bound"`` (an upper bound of B, or
    of N for a gyro), ``"extrapolation"`` (a gyro's N read from a -1/2 line away from tau = 1 s),
    or ``"bound, extrapolation"``. Accelerometer grades use B only."""
    bound = nt.bias_instability_bound or (sensor == "gyro" and nt.white_noise_bound)
    extrap = sensor == "gyro" and nt.white_noise_extrapolated and not nt.white_noise_bound
    parts = (["bound"] if bound else []) + (["extrapolation"] if extrap else [])
    return ", ".join(parts) if parts else "measured"


def basis_note(sensor: str, nt: NoiseTerms) -> str:
    """The sentence of ``grade_reason`` that says what an unmeasured grade rests on."""
    notes = []
    bounds = [name for name, flag in (("bias instability", nt.bias_instability_bound),
                                      ("white noise", sensor == "gyro" and nt.white_noise_bound)) if flag]
    if bounds:
        notes.append(f"rests on an upper bound of the {' and the '.join(bounds)} (not resolved in this record): "
                     "the sensor is at least this grade, possibly better")
    if sensor == "gyro" and nt.white_noise_extrapolated and not nt.white_noise_bound:
        notes.append("the ARW is extrapolated to tau = 1 s from a -1/2 slope elsewhere on the curve")
    return "; ".join(notes)


def periodic_note(lines: list[PeriodicLine], taus: np.ndarray, adev: np.ndarray, exclude: np.ndarray,
                  share_max: float, unit: str) -> tuple[Optional[PeriodicLine], list[str]]:
    """The line that holds most of the Allan variance at the excluded taus, and the warning that
    names it (frequency [Hz], period [s], rms [unit], the other lines, the tau range [s] left out).
    (None, []) when no tau is excluded."""
    if not lines or not np.any(exclude):
        return None, []
    avar = np.asarray(adev, dtype=float) ** 2
    own = [float(np.max(line_allan_variance([ln], taus)[exclude] / avar[exclude])) for ln in lines]
    order = np.argsort(own)[::-1]
    main = lines[int(order[0])]
    others = [lines[int(i)] for i in order[1:] if own[int(i)] >= 0.01]
    more = ""
    if others:
        shown = ", ".join(f"{ln.f_hz:.3g}" for ln in others[:4])
        more = f"; with {len(others)} weaker line{'s' if len(others) > 1 else ''} at {shown}{' …' if len(others) > 4 else ''} Hz"
    t_out = np.asarray(taus, dtype=float)[exclude]
    return main, [f"periodic disturbance: a spectral line at {main.f_hz:.3g} Hz (period {1.0 / main.f_hz:.3g} s, rms "
                  f"{main.rms:.2g} {unit}, {main.ratio:.0f}x the spectrum around it{more}) makes more than "
                  f"{share_max:.0%} of the Allan variance at tau {t_out.min():.3g}–{t_out.max():.3g} s (IEEE 952 "
                  "sinusoidal term: a hump, then a fall steeper than white noise); those taus are left out of "
                  "the N, B and K readings and the model fit"]
