"""Heading from the vertical gyro rate and PDR position propagation (chapter Sect. 3.3, eq. 17-19).

Conventions
-----------
* Local level frame: x east, y north, z up (the ENU frame of Sect. 3). Eq. 19 propagates
  ``x += Δs·cos ψ̄``, ``y += Δs·sin ψ̄``, so the heading ψ is measured from the +x (east) axis and
  **increases counter-clockwise seen from above** (a left turn increases ψ).
* The vertical rate ω (eq. 17) is the gyro vector projected on the *up* direction. At rest an
  accelerometer measures the specific force, which points up (+g along up), so the unit vector of
  the low-passed accelerometer output is the up direction in the sensor frame. By the right-hand
  rule a rotation about up with ω > 0 is counter-clockwise seen from above, which is exactly the
  sign of ψ above. The projection makes a tilted unit work (the chapter's closing remark on tilt:
  an axis tilted by θ from vertical would otherwise scale the rate by cos θ and mix in other axes).
  The sensor frame must be right-handed.
* The up direction through a turn: the low-passed accelerometer is pulled toward the turn's centre
  by the centripetal acceleration v·ω (≈ 1 m/s² at 1 m/s and 1 rad/s) and lags the trunk's lean
  into the turn; projecting on that tilted axis reads every turn short by 1–3° (|ω|·cos of the
  error). ``up_estimate = "gyro"`` propagates the up vector with the gyro and lets the
  accelerometer correct only its slow drift (time constant ``up_time_constant_s``), forward and
  backward in time, averaged.
* Dropped packets: eq. 17 integrates across a gap with the rates at its two ends. Inside a turn
  that misses the rate's peak; no interpolation recovers it reliably (the trunk's step
  oscillation dominates the curvature), so a gap longer than ``turn_gap_warn_s`` where the rate
  exceeds ``turn_rate_warn_rad_s`` is reported in the warnings.
* Gyro bias: "calibrate whenever the IMU is stationary" (Sect. 2.2). The 3-axis gyro bias vector is
  the mean gyro output over each stationary interval; between intervals it is interpolated
  linearly, before the first / after the last interval it is held constant. It is removed before
  the projection, so a change of tilt between the calibration and the walk does not matter.

All functions are pure numpy/scipy; no I/O. Units: s, m, m/s^2, rad, rad/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from pipeline.errors import DataError
from pipeline.signal import block_spans, floats, moving

BIAS_MODES = ("interpolate", "first", "mean", "none")
UP_ESTIMATES = ("gyro", "lowpass")


@dataclass(frozen=True)
class HeadingParams:
    """Tunable parameters of the heading stage (one TOML section ``[heading]``).

    Attributes
    ----------
    gravity_lowpass_hz : float
        Cut-off [Hz] of the zero-phase Butterworth low-pass applied to the accelerometer to
        estimate the gravity (up) direction; well below the step frequency (~2 Hz) so that the
        walking accelerations average out.
    gravity_filter_order : int
        Order of that Butterworth filter (applied forward and backward).
    stationary_window_s : float
        Length [s] of the moving window of the stillness test.
    stationary_gyro_std_max_rad_s : float
        Maximum moving standard deviation [rad/s] of each gyro axis for a window to be still.
    stationary_gyro_mean_max_rad_s : float
        Maximum norm [rad/s] of the moving-mean gyro vector (rejects steady rotation; large enough
        to accept a consumer gyro's uncalibrated bias of ~1000 deg/h = 0.005 rad/s).
    stationary_acc_std_max_ms2 : float
        Maximum moving standard deviation [m/s^2] of the acceleration norm.
    stationary_min_duration_s : float
        Shortest stationary interval [s] used for a bias estimate.
    bias_edge_trim_s : float
        Time [s] trimmed from both ends of a stationary interval before averaging the gyro.
    bias_mode : str
        ``"interpolate"`` (bias of each stationary interval, linear in between), ``"first"`` (the
        first stationary interval only, held), ``"mean"`` (duration-weighted mean of all
        intervals, held) or ``"none"`` (no bias removal).
    integration : str
        ``"rectangle"`` (eq. 17 as printed: ψ_λ = ψ_{λ-1} + ω_λ Δt_λ) or ``"trapezoid"`` (mean
        of ω_{λ-1}, ω_λ; better across dropped samples). Δt_λ always comes from the time stamps.
    up_estimate : str
        ``"gyro"``: the up direction propagated by the gyro and corrected by the accelerometer
        (complementary filter, forward and backward); ``"lowpass"``: the low-passed accelerometer
        alone (pulled off vertical by the centripetal acceleration of a turn).
    up_time_constant_s : float
        Time constant [s] of the accelerometer's correction of the gyro-propagated up direction.
    turn_gap_warn_s : float
        A gap of dropped samples at least this long [s] inside a turn is reported in the warnings.
    turn_rate_warn_rad_s : float
        Vertical rate [rad/s] at a gap's edges above which the gap counts as inside a turn.
    unknown_gap_s : float
        A gap of dropped samples at least this long [s] leaves the heading across it unknown
        wherever it lies (a walker turns 90° in a second): with the turn gaps, the steps after
        such gaps carry ``heading_gap_s`` and a walk holding one gets no closure or turn.
    """

    gravity_lowpass_hz: float = 0.3
    gravity_filter_order: int = 2
    stationary_window_s: float = 0.5
    stationary_gyro_std_max_rad_s: float = 0.03
    stationary_gyro_mean_max_rad_s: float = 0.1
    stationary_acc_std_max_ms2: float = 0.15
    stationary_min_duration_s: float = 1.0
    bias_edge_trim_s: float = 0.1
    bias_mode: str = "interpolate"
    integration: str = "trapezoid"
    up_estimate: str = "lowpass"
    up_time_constant_s: float = 10.0
    turn_gap_warn_s: float = 0.25
    turn_rate_warn_rad_s: float = 0.5
    unknown_gap_s: float = 1.0

    def __post_init__(self) -> None:
        positive = (
            "gravity_lowpass_hz",
            "stationary_window_s",
            "stationary_gyro_std_max_rad_s",
            "stationary_gyro_mean_max_rad_s",
            "stationary_acc_std_max_ms2",
            "up_time_constant_s",
            "turn_gap_warn_s",
            "turn_rate_warn_rad_s",
            "unknown_gap_s",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"HeadingParams.{name} must be > 0, got {getattr(self, name)!r}")
        if self.gravity_filter_order < 1:
            raise ValueError(f"HeadingParams.gravity_filter_order must be >= 1, got {self.gravity_filter_order}")
        if self.stationary_min_duration_s < 0 or self.bias_edge_trim_s < 0:
            raise ValueError("HeadingParams.stationary_min_duration_s and bias_edge_trim_s must be >= 0")
        if self.bias_mode not in BIAS_MODES:
            raise ValueError(f"HeadingParams.bias_mode must be one of {BIAS_MODES}, got {self.bias_mode!r}")
        if self.up_estimate not in UP_ESTIMATES:
            raise ValueError(f"HeadingParams.up_estimate must be one of {UP_ESTIMATES}, got {self.up_estimate!r}")
        if self.integration not in ("rectangle", "trapezoid"):
            raise ValueError(f"HeadingParams.integration must be 'rectangle' or 'trapezoid', got {self.integration!r}")


class StepHeadingResult(NamedTuple):
    """Output of :func:`step_headings`.

    Attributes
    ----------
    heading_rad : ndarray (m,)
        Mean heading ψ̄_k of each step [rad] (eq. 18), unwrapped (not reduced to ±π).
    psi_rad : ndarray (n,)
        Heading at every sample [rad] (eq. 17).
    omega_rad_s : ndarray (n,)
        Bias-corrected vertical rate [rad/s].
    bias_vertical_rad_s : float
        Mean over the recording of the removed gyro bias projected on up [rad/s].
    stationary_fraction : float
        Fraction of samples flagged stationary.
    n_stationary_intervals : int
        Number of stationary intervals used for the bias.
    tilt_deg : float
        Median angle [deg] between the sensor z axis and up (diagnostic of mounting tilt).
    warnings : tuple of str
        Human-readable notes (e.g. no stationary interval found, bias not removed).
    gap_s : ndarray (m,)
        Per step, the longest gap [s] before it across which the heading is unknown
        (:func:`turn_gaps`, :func:`step_gaps`); NaN where none.
    """

    heading_rad: np.ndarray
    psi_rad: np.ndarray
    omega_rad_s: np.ndarray
    bias_vertical_rad_s: float
    stationary_fraction: float
    n_stationary_intervals: int
    tilt_deg: float
    warnings: tuple
    gap_s: np.ndarray | None = None


def _check_acc(acc: np.ndarray, fs_hz: float) -> np.ndarray:
    acc = floats(acc)
    if acc.ndim != 2 or acc.shape[1] != 3:
        raise DataError(f"accelerometer array must have shape (n, 3), got {acc.shape}")
    if not np.all(np.isfinite(acc)):
        raise DataError("accelerometer contains NaN or infinite values")
    if not fs_hz > 0:
        raise ValueError(f"fs_hz must be > 0, got {fs_hz!r}")
    return acc


def _check_imu(acc: np.ndarray, gyro: np.ndarray, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    acc = _check_acc(acc, fs_hz)
    gyro = floats(gyro)
    if gyro.shape != acc.shape:
        raise DataError(f"gyro array shape {gyro.shape} differs from accelerometer shape {acc.shape}")
    if not np.all(np.isfinite(gyro)):
        raise DataError("gyro contains NaN or infinite values; heading needs a complete gyro signal")
    return acc, gyro


def gravity_direction(acc: np.ndarray, fs_hz: float, params: HeadingParams = HeadingParams()) -> np.ndarray:
    """Unit up vector in the sensor frame at each sample, from the low-passed accelerometer.

    Parameters
    ----------
    acc : ndarray (n, 3)
        Accelerometer output [m/s^2] including gravity (specific force; +g along up at rest).
    fs_hz : float
        Sampling rate [Hz] (samples assumed close to uniform).
    params : HeadingParams

    Returns
    -------
    ndarray (n, 3)
        Unit vectors [-] along up.
    """
    acc = _check_acc(acc, fs_hz)
    n = acc.shape[0]
    if n == 0:
        return acc.copy()
    wn = params.gravity_lowpass_hz / (0.5 * fs_hz)
    if wn >= 1.0:
        raise ValueError(f"gravity_lowpass_hz={params.gravity_lowpass_hz} Hz is not below the Nyquist rate of {fs_hz} Hz")
    from scipy import signal as sps  # here: importing this module does not import scipy.signal

    sos = sps.butter(params.gravity_filter_order, wn, output="sos")
    padlen = min(3 * (2 * len(sos) + 1) * 10, n - 1)
    if n > 3 * 2 * len(sos) + 1:
        low = sps.sosfiltfilt(sos, acc, axis=0, padlen=max(padlen, 0))
    else:
        low = np.repeat(acc.mean(axis=0, keepdims=True), n, axis=0)
    norm = np.linalg.norm(low, axis=1, keepdims=True)
    if np.any(norm < 1e-6):
        raise DataError("low-passed acceleration is zero somewhere: the gravity direction is undefined (free fall?)")
    return low / norm


def _complementary_pass(t_s: np.ndarray, a_unit: np.ndarray, gyro: np.ndarray, order: np.ndarray,
                        time_constant_s: float) -> np.ndarray:
    """One pass (in the sample order ``order``) of the gyro-propagated, accelerometer-corrected up vector."""
    out = np.empty_like(a_unit)
    k0 = int(order[0])
    near = np.abs(t_s - t_s[k0]) <= time_constant_s
    ux, uy, uz = (float(v) for v in a_unit[near].mean(axis=0))
    r = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / r, uy / r, uz / r
    out[k0] = (ux, uy, uz)
    tl, al, gl, ol = t_s.tolist(), a_unit.tolist(), gyro.tolist(), order.tolist()
    for j in range(1, len(ol)):
        k, kp = ol[j], ol[j - 1]
        h = tl[k] - tl[kp]                       # < 0 on the backward pass
        gk, gp = gl[k], gl[kp]
        wx, wy, wz = 0.5 * (gk[0] + gp[0]), 0.5 * (gk[1] + gp[1]), 0.5 * (gk[2] + gp[2])
        wn = math.sqrt(wx * wx + wy * wy + wz * wz)
        if wn > 0.0:
            # a world-fixed vector seen from the sensor turns by −ω·h (Rodrigues' rotation)
            c, s = math.cos(-wn * h), math.sin(-wn * h)
            ex, ey, ez = wx / wn, wy / wn, wz / wn
            d = (ex * ux + ey * uy + ez * uz) * (1.0 - c)
            cx, cy, cz = ey * uz - ez * uy, ez * ux - ex * uz, ex * uy - ey * ux
            ux, uy, uz = ux * c + cx * s + ex * d, uy * c + cy * s + ey * d, uz * c + cz * s + ez * d
        alpha = min(abs(h) / time_constant_s, 1.0)
        ak = al[k]
        ux, uy, uz = ux + alpha * (ak[0] - ux), uy + alpha * (ak[1] - uy), uz + alpha * (ak[2] - uz)
        r = math.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / r, uy / r, uz / r
        out[k] = (ux, uy, uz)
    return out


def gyro_aided_up(t_s: np.ndarray, acc: np.ndarray, gyro: np.ndarray, time_constant_s: float) -> np.ndarray:
    """Unit up vector in the sensor frame, propagated by the gyro and corrected by the accelerometer.

    A complementary filter, run forward and backward in time and averaged (no lag either way):
    u_λ = normalise(R(−ω Δt_λ) u_{λ−1} + (Δt_λ/τ)(a_λ/|a_λ| − R(−ω Δt_λ) u_{λ−1})). Through a turn the
    gyro keeps the vertical, where the accelerometer alone is pulled toward the turn's centre by
    the centripetal acceleration and lags the trunk's lean.

    Parameters
    ----------
    t_s : ndarray (n,)
        Sample times [s], strictly increasing (gaps allowed).
    acc : ndarray (n, 3)
        Accelerometer output [m/s^2] including gravity (+g along up at rest).
    gyro : ndarray (n, 3)
        Gyro output [rad/s], bias removed.
    time_constant_s : float
        τ [s] of the accelerometer correction.

    Returns
    -------
    ndarray (n, 3)
        Unit vectors [-] along up.
    """
    t_s = np.asarray(t_s, float)
    acc, gyro = _check_imu(acc, gyro, 1.0)
    if acc.shape[0] == 0:
        return acc.copy()
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    if np.any(norm < 1e-6):
        raise DataError("acceleration is zero somewhere: the gravity direction is undefined (free fall?)")
    a_unit = acc / norm
    idx = np.arange(acc.shape[0])
    u = _complementary_pass(t_s, a_unit, gyro, idx, time_constant_s) + \
        _complementary_pass(t_s, a_unit, gyro, idx[::-1], time_constant_s)
    n = np.linalg.norm(u, axis=1, keepdims=True)
    return u / np.where(n > 0, n, 1.0)


def turn_gaps(t_s: np.ndarray, omega: np.ndarray, fs_hz: float, min_gap_s: float, min_rate_rad_s: float,
              unknown_gap_s: float = np.inf) -> list[tuple[float, float]]:
    """Gaps of dropped samples across which the heading is unknown: (start time [s], length [s]) of
    each interval between consecutive samples that is at least ``min_gap_s`` long where |ω| at
    either end is at least ``min_rate_rad_s`` [rad/s] (inside a turn: eq. 17 bridges it linearly and
    misses the turn, or adds one), or at least ``unknown_gap_s`` long wherever it lies."""
    t_s = np.asarray(t_s, float)
    omega = np.asarray(omega, float)
    dt = np.diff(t_s)
    i = np.flatnonzero(dt >= max(min_gap_s, 1.5 / fs_hz))  # the (few) gaps first: no full-length temporaries
    i = i[(np.maximum(np.abs(omega[i]), np.abs(omega[i + 1])) >= min_rate_rad_s) | (dt[i] >= unknown_gap_s)]
    return [(float(t_s[k]), float(dt[k])) for k in i]


def step_gaps(gaps: list[tuple[float, float]], t_start_s: np.ndarray) -> np.ndarray:
    """Per step, the longest of ``gaps`` ((start [s], length [s]), :func:`turn_gaps`) that begins
    after the previous step's start and before its own [s]; NaN where none. A walk's turn is the
    heading of its last steps minus its first, so a gap before any but its first step spoils it."""
    out = np.full(np.asarray(t_start_s).size, np.nan)
    for t0, g in gaps:
        k = int(np.searchsorted(t_start_s, t0, side="right"))
        if k < out.size:
            out[k] = g if np.isnan(out[k]) else max(out[k], g)
    return out


def vertical_rate(acc: np.ndarray, gyro: np.ndarray, fs_hz: float, params: HeadingParams = HeadingParams()) -> np.ndarray:
    """Angular rate about the up direction (the heading rate of eq. 17).

    Parameters
    ----------
    acc : ndarray (n, 3)
        Accelerometer output [m/s^2] including gravity.
    gyro : ndarray (n, 3)
        Gyro output [rad/s] (bias already removed if wanted).
    fs_hz : float
        Sampling rate [Hz].
    params : HeadingParams

    Returns
    -------
    ndarray (n,)
        ω [rad/s], positive = counter-clockwise seen from above (ψ increases to the left).
    """
    acc, gyro = _check_imu(acc, gyro, fs_hz)
    up = gravity_direction(acc, fs_hz, params)
    return np.einsum("ij,ij->i", gyro, up)


#: Above this many samples step_headings runs its filters and windows in blocks of this size with
#: ``_MARGIN_S`` of context on each side (the results agree with one pass to ~1e-12).
_BLOCK = 1 << 18
_MARGIN_S = 30.0


def _intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs of a boolean mask."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def stationary_mask(acc: np.ndarray, gyro: np.ndarray, fs_hz: float, params: HeadingParams = HeadingParams()) -> np.ndarray:
    """Flag the samples where the IMU is stationary.

    A sample is still when, over a centred window of ``stationary_window_s``, the standard
    deviation of every gyro axis is below ``stationary_gyro_std_max_rad_s``, the norm of the mean
    gyro vector is below ``stationary_gyro_mean_max_rad_s`` and the standard deviation of the
    acceleration norm is below ``stationary_acc_std_max_ms2`` (:func:`pipeline.signal.moving.stationary_mask`,
    the detector the step detector's crossing level uses too). Runs shorter than
    ``stationary_min_duration_s`` are dropped.

    Parameters
    ----------
    acc : ndarray (n, 3)
        Accelerometer output [m/s^2].
    gyro : ndarray (n, 3)
        Gyro output [rad/s].
    fs_hz : float
        Sampling rate [Hz].
    params : HeadingParams

    Returns
    -------
    ndarray (n,) of bool
    """
    acc, gyro = _check_imu(acc, gyro, fs_hz)
    n = acc.shape[0]
    if n == 0:
        return np.zeros(0, bool)
    return _min_duration(_still(acc, gyro, fs_hz, params), fs_hz, params)


def _still(acc: np.ndarray, gyro: np.ndarray, fs_hz: float, params: HeadingParams) -> np.ndarray:
    """The window criteria of :func:`stationary_mask` at every sample (no minimum duration), bool (n,);
    acc [m/s^2] and gyro [rad/s] (n, 3), computed in float64."""
    acc, gyro = acc.astype(float, copy=False), gyro.astype(float, copy=False)
    return moving.stationary_mask(np.linalg.norm(acc, axis=1), fs_hz, params.stationary_window_s,
                                  params.stationary_acc_std_max_ms2, gyro, params.stationary_gyro_std_max_rad_s,
                                  params.stationary_gyro_mean_max_rad_s)


def _min_duration(still: np.ndarray, fs_hz: float, params: HeadingParams) -> np.ndarray:
    """``still`` (bool (n,)) without its runs shorter than ``stationary_min_duration_s``."""
    n = still.size
    min_len = int(np.ceil(params.stationary_min_duration_s * fs_hz))
    out = np.zeros(n, bool)
    for a, b in _intervals(still):
        if b - a >= max(min_len, 1):
            out[a:b] = True
    return out


def gyro_bias(
    t_s: np.ndarray, gyro: np.ndarray, mask: np.ndarray, fs_hz: float, params: HeadingParams = HeadingParams()
) -> tuple[np.ndarray, int]:
    """Gyro bias vector at every sample, estimated on the stationary intervals.

    Parameters
    ----------
    t_s : ndarray (n,)
        Sample times [s], increasing.
    gyro : ndarray (n, 3)
        Gyro output [rad/s].
    mask : ndarray (n,) of bool
        Stationary samples (:func:`stationary_mask`).
    fs_hz : float
        Sampling rate [Hz] (for the edge trim).
    params : HeadingParams
        ``bias_mode`` and ``bias_edge_trim_s`` are used.

    Returns
    -------
    bias : ndarray (n, 3)
        Bias [rad/s] to subtract from the gyro output (zeros if no interval or mode ``"none"``).
    n_intervals : int
        Number of stationary intervals used.
    """
    t_s = np.asarray(t_s, float)
    knots = _bias_knots(t_s, floats(gyro), mask, fs_hz, params)
    return _bias_at(t_s, knots), knots.n_intervals


class _BiasKnots(NamedTuple):
    """The gyro bias of :func:`gyro_bias` as knots: times kt [s] (k,), bias kb [rad/s] (k, 3), and
    how it is evaluated (``mode``: "interpolate" linear between knots, "hold" kb[0] everywhere)."""

    kt: np.ndarray
    kb: np.ndarray
    mode: str
    n_intervals: int


def _bias_knots(t_s: np.ndarray, gyro: np.ndarray, mask: np.ndarray, fs_hz: float,
                params: HeadingParams) -> _BiasKnots:
    """The stationary-interval means of ``gyro`` [rad/s] as :class:`_BiasKnots` (see :func:`gyro_bias`)."""
    none = _BiasKnots(np.zeros(0), np.zeros((0, 3)), "hold", 0)
    if params.bias_mode == "none" or gyro.shape[0] == 0:
        return none
    trim = int(round(params.bias_edge_trim_s * fs_hz))
    knots_t, knots_b, weights = [], [], []
    for a, b in _intervals(mask):
        a2, b2 = a + trim, b - trim
        if b2 - a2 < 2:
            a2, b2 = a, b
        mean = gyro[a2:b2].astype(float).mean(axis=0)
        knots_t += [t_s[a], t_s[b - 1]]
        knots_b += [mean, mean]
        weights.append(t_s[b - 1] - t_s[a] + 1.0 / fs_hz)
    n_int = len(weights)
    if n_int == 0:
        return none
    kb = np.asarray(knots_b)
    if params.bias_mode == "first":
        return _BiasKnots(np.zeros(1), kb[:1], "hold", 1)
    if params.bias_mode == "mean":
        w = np.repeat(np.asarray(weights), 2)
        return _BiasKnots(np.zeros(1), ((kb * w[:, None]).sum(axis=0) / w.sum())[None, :], "hold", n_int)
    return _BiasKnots(np.asarray(knots_t), kb, "interpolate", n_int)


def _bias_at(t_s: np.ndarray, knots: _BiasKnots) -> np.ndarray:
    """The bias [rad/s] (n, 3) at times ``t_s`` [s] (zeros without knots)."""
    bias = np.zeros((t_s.size, 3))
    if knots.n_intervals == 0:
        return bias
    if knots.mode == "hold":
        bias[:] = knots.kb[0]
        return bias
    for j in range(3):  # linear between intervals, held outside
        bias[:, j] = np.interp(t_s, knots.kt, knots.kb[:, j])
    return bias


def integrate_heading(t_s: np.ndarray, omega: np.ndarray, psi0: float = 0.0, method: str = "rectangle",
                      hold_gap_s: float = np.inf) -> np.ndarray:
    """Heading at every gyro sample (eq. 17): ψ_λ = ψ_{λ-1} + ω_λ Δt_λ.

    Parameters
    ----------
    t_s : ndarray (n,)
        Sample times [s], strictly increasing (gaps allowed: Δt_λ = t_λ - t_{λ-1}).
    omega : ndarray (n,) or (m, n)
        Vertical angular rate [rad/s], positive counter-clockwise seen from above; (m, n): m
        rates on the same clock (Monte Carlo runs), each integrated as a 1-D one.
    psi0 : float
        Heading at the first sample [rad].
    method : str
        ``"rectangle"`` (eq. 17 as printed) or ``"trapezoid"`` (ω averaged over each interval).
    hold_gap_s : float
        Across an interval Δt_λ at least this long [s] the heading is held (no increment): a gap
        of dropped samples too long to bridge, where an edge's rate × the gap invents a turn (a
        trunk's yaw oscillation of 0.45 rad/s over a 2 s hole bent a straight walk by 52°).

    Returns
    -------
    ndarray, the shape of omega
        ψ [rad], ψ[0] = psi0, not wrapped.
    """
    t_s = np.asarray(t_s, float)
    omega = np.asarray(omega, float)
    if t_s.ndim != 1 or omega.shape[-1:] != t_s.shape or omega.ndim > 2:
        raise ValueError(f"t_s {t_s.shape} and omega {omega.shape} must be 1-D of equal length (or omega (m, n))")
    if t_s.size == 0:
        return np.zeros(omega.shape)
    dt = np.diff(t_s)
    if np.any(dt <= 0):
        raise DataError("time stamps must be strictly increasing for heading integration")
    if method not in ("rectangle", "trapezoid"):
        raise ValueError(f"method must be 'rectangle' or 'trapezoid', got {method!r}")
    # in place in the result (one full-length temporary, dt): the same operations in the same order
    psi = np.empty(omega.shape)
    psi[..., 0] = 0.0
    inc = psi[..., 1:]
    if method == "rectangle":
        np.multiply(omega[..., 1:], dt, out=inc)  # eq. 17
    else:
        np.add(omega[..., 1:], omega[..., :-1], out=inc)
        inc *= 0.5
        inc *= dt  # eq. 17, trapezoidal rate over Δt
    if np.isfinite(hold_gap_s):
        inc[..., np.flatnonzero(dt >= hold_gap_s)] = 0.0
    del dt
    np.cumsum(inc, axis=-1, out=inc)
    psi += psi0
    return psi


def step_mean_heading(t_s: np.ndarray, psi: np.ndarray, t_start_s: np.ndarray, t_end_s: np.ndarray) -> np.ndarray:
    """Mean heading over each step (eq. 18): samples with t_s(k) ≤ t < t_e(k).

    A step that contains no sample (inside a gap of dropped samples) gets the heading interpolated
    at its mid time.

    Parameters
    ----------
    t_s : ndarray (n,)
        Sample times [s], increasing.
    psi : ndarray (n,) or (r, n)
        Heading [rad] at the samples (unwrapped); (r, n): r headings on the same clock.
    t_start_s, t_end_s : ndarray (m,)
        Step start and end times [s].

    Returns
    -------
    ndarray (m,) or (r, m)
        ψ̄_k [rad].
    """
    t_s = np.asarray(t_s, float)
    psi = np.asarray(psi, float)
    ts = np.atleast_1d(np.asarray(t_start_s, float))
    te = np.atleast_1d(np.asarray(t_end_s, float))
    if ts.shape != te.shape:
        raise ValueError("t_start_s and t_end_s must have the same length")
    if np.any(te < ts):
        raise DataError("a step ends before it starts (t_end_s < t_start_s)")
    if t_s.size == 0:
        raise DataError("no samples to average the heading over")
    c = np.concatenate([np.zeros(psi.shape[:-1] + (1,)), np.cumsum(psi, axis=-1)], axis=-1)
    lo = np.searchsorted(t_s, ts, side="left")  # first sample with t >= t_s(k)
    hi = np.searchsorted(t_s, te, side="left")  # first sample with t >= t_e(k)
    n_k = hi - lo
    out = np.empty(psi.shape[:-1] + ts.shape)
    ok = n_k > 0
    out[..., ok] = (c[..., hi[ok]] - c[..., lo[ok]]) / n_k[ok]  # eq. 18
    if np.any(~ok):
        mid = 0.5 * (ts[~ok] + te[~ok])
        if psi.ndim == 1:
            out[~ok] = np.interp(mid, t_s, psi)
        else:
            for row, p in zip(out, psi, strict=True):
                row[~ok] = np.interp(mid, t_s, p)
    return out


def propagate(step_lengths_m: np.ndarray, mean_heading_rad: np.ndarray, x0: float = 0.0, y0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Position after each step (eq. 19), vectorised as cumulative sums.

    Parameters
    ----------
    step_lengths_m : ndarray (m,) or (r, m)
        Δs_k [m].
    mean_heading_rad : ndarray (m,) or (r, m)
        ψ̄_k [rad], from +x (east) counter-clockwise; (r, m): r walks, each as a 1-D one.
    x0, y0 : float
        Start position [m] (east, north).

    Returns
    -------
    x, y : ndarray, the shape of the headings
        x_k, y_k [m] after step k.
    """
    ds = np.asarray(step_lengths_m, float)
    psi = np.asarray(mean_heading_rad, float)
    if ds.shape != psi.shape:
        raise ValueError(f"step_lengths_m {ds.shape} and mean_heading_rad {psi.shape} differ in shape")
    x = x0 + np.cumsum(ds * np.cos(psi), axis=-1)  # eq. 19
    y = y0 + np.cumsum(ds * np.sin(psi), axis=-1)  # eq. 19
    return x, y


def step_headings(
    t_s: np.ndarray,
    acc: np.ndarray,
    gyro: np.ndarray,
    fs_hz: float,
    t_start_s: np.ndarray,
    t_end_s: np.ndarray,
    psi0_rad: float = 0.0,
    params: HeadingParams = HeadingParams(),
) -> StepHeadingResult:
    """Heading of each step of one recording: bias removal, vertical projection, eq. 17-18.

    Parameters
    ----------
    t_s : ndarray (n,)
        Sample times [s] on the recording clock, strictly increasing (gaps allowed).
    acc : ndarray (n, 3)
        Accelerometer [m/s^2] including gravity.
    gyro : ndarray (n, 3)
        Gyro [rad/s]. The raw-rate signal is recommended (the filters here assume near-uniform
        samples at ``fs_hz``; the 25 Hz preprocessed signal works as well).
    fs_hz : float
        Nominal sampling rate [Hz].
    t_start_s, t_end_s : ndarray (m,)
        Step start / end times [s] (steps table).
    psi0_rad : float
        Heading ψ_0 [rad] at the first sample (from +x east, counter-clockwise).
    params : HeadingParams

    Returns
    -------
    StepHeadingResult
        ``heading_rad`` per step plus diagnostics. Positions then follow from
        :func:`propagate` (eq. 19): cumulative sums of Δs·cos ψ̄ and Δs·sin ψ̄.
    """
    if gyro is None:
        raise DataError("recording has no gyro: heading (eq. 17) needs an angular rate sensor")
    acc, gyro = _check_imu(acc, gyro, fs_hz)
    t_s = np.asarray(t_s, float)
    if t_s.shape[0] != acc.shape[0]:
        raise DataError(f"{t_s.shape[0]} time stamps for {acc.shape[0]} samples")
    if acc.shape[0] < 2:
        raise DataError("fewer than 2 samples: no heading can be integrated")
    warnings: list[str] = []
    n = t_s.size
    # Long recordings go in blocks with 30 s of context (the 0.3 Hz gravity filter and the 0.5 s
    # windows have died out by then): memory follows the block, not the recording; float64 inside.
    spans = list(block_spans(n, _BLOCK, int(np.ceil(_MARGIN_S * fs_hz))))
    still = np.empty(n, bool)
    for lo, a, b, hi in spans:
        still[a:b] = _still(acc[lo:hi], gyro[lo:hi], fs_hz, params)[a - lo:b - lo]
    mask = _min_duration(still, fs_hz, params)
    del still
    knots = _bias_knots(t_s, gyro, mask, fs_hz, params)
    n_int = knots.n_intervals
    if n_int == 0 and params.bias_mode != "none":
        warnings.append("no stationary interval found: gyro bias not removed")
    omega = np.empty(n)
    up_z = np.empty(n)
    bias_up = 0.0
    if params.up_estimate == "gyro":  # one pass over the whole recording (a recursive filter)
        bias = _bias_at(t_s, knots)
        up = gyro_aided_up(t_s, acc, gyro - bias, params.up_time_constant_s)
        spans = [(0, 0, n, n)]
    for lo, a, b, hi in spans:
        bias_b = _bias_at(t_s[a:b], knots)
        if params.up_estimate != "gyro":
            up = gravity_direction(acc[lo:hi].astype(float), fs_hz, params)[a - lo:b - lo]
        omega[a:b] = np.einsum("ij,ij->i", gyro[a:b].astype(float) - bias_b, up)
        up_z[a:b] = up[:, 2]
        bias_up += float(np.sum(np.einsum("ij,ij->i", bias_b, up)))
    gaps = turn_gaps(t_s, omega, fs_hz, params.turn_gap_warn_s, params.turn_rate_warn_rad_s, params.unknown_gap_s)
    if gaps:
        where = ", ".join(f"{g:.2f} s at t = {t0:.2f} s" for t0, g in gaps[:5]) + (" …" if len(gaps) > 5 else "")
        warnings.append(f"{len(gaps)} gap(s) of dropped samples inside a turn or longer than {params.unknown_gap_s:g} s "
                        f"({where}): the heading across them is unknown (held across those of {params.unknown_gap_s:g} s or "
                        "more, bridged across shorter ones, which can miss a turn or add one), so a walk that holds "
                        "one gets no closure or turn (closure.reason)")
    np.clip(up_z, -1.0, 1.0, out=up_z)
    tilt = float(np.degrees(np.median(np.arccos(up_z, out=up_z))))
    del up_z
    # the heading is held across a gap of unknown_gap_s or more (its walk's closure is void anyway):
    # bridging at the edges' rates would bend the track
    psi = integrate_heading(t_s, omega, psi0_rad, params.integration, hold_gap_s=params.unknown_gap_s)
    heading = step_mean_heading(t_s, psi, t_start_s, t_end_s)
    return StepHeadingResult(
        heading_rad=heading,
        psi_rad=psi,
        omega_rad_s=omega,
        bias_vertical_rad_s=bias_up / n,
        stationary_fraction=float(mask.mean()),
        n_stationary_intervals=int(n_int),
        tilt_deg=tilt,
        warnings=tuple(warnings),
        gap_s=step_gaps(gaps, np.asarray(t_start_s, float)),
    )
