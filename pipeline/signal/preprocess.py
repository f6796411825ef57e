"""Pre-processing of raw accelerometer/gyro samples for step detection (chapter 3.1, steps 1–2).

Irregular time stamps (phones deliver 100–400 Hz with jitter) and dropped samples (packet
counters that jump) are normal input. The recording is split into *pieces* at long gaps (never
interpolated across); inside a piece the samples are linearly interpolated onto a uniform grid at
an intermediate rate close to the raw rate, low-passed there with a zero-phase Butterworth filter
(anti-alias, below the target Nyquist frequency) and then sampled onto the target grid
(default 25 Hz; the chapter says 20–25 Hz is enough).

Outputs: filtered acceleration, the acceleration norm (eq. 6, with the squares the printed text
lost), the gravity vector tracked by a slower low-pass filter, and the vertical acceleration as
the projection of the acceleration on the gravity direction (used by p3 and p6, eq. 9 and 12).

Pure numpy/scipy: no file I/O.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.errors import DataError
from pipeline.signal import block_spans, floats
from pipeline.signal.moving import moving_mean
from pipeline.text import plural
from pipeline.units import G0


@dataclass(frozen=True)
class PreprocessParams:
    """Parameters of :func:`preprocess` (TOML section ``[preprocess]``).

    Attributes
    ----------
    target_rate_hz : float
        Output sampling rate, Hz (chapter 3.1: 20–25 Hz; allowed range 20–25).
    lowpass_cutoff_hz : float
        Cut-off of the zero-phase Butterworth low-pass applied to acc and gyro, Hz. Must be below
        the target Nyquist frequency (anti-alias).
    lowpass_order : int
        Butterworth order of that filter (applied forward and backward, so the effective order
        doubles and the phase is zero).
    pattern_cutoff_hz : float
        Cut-off of a second, wider-band zero-phase low-pass (same order) whose norm and vertical
        acceleration feed the step patterns p2…p6 (eq. 8–12), Hz. Detection wants a narrow band
        (one smooth crossing per step); the patterns want the step's impact peaks that a 3 Hz
        filter smooths away. Below the target Nyquist frequency; a value at or below
        ``lowpass_cutoff_hz`` makes the pattern signal the detection signal.
    gravity_cutoff_hz : float
        Cut-off of the low-pass that tracks the gravity vector, Hz (time constant
        1/(2π·f) ≈ 0.53 s at 0.3 Hz): slow enough to average out steps, fast enough to follow a
        phone turned in the hand.
    max_gap_s : float
        Longest gap between two consecutive raw stamps that is bridged by interpolation, s. A
        longer gap splits the recording into pieces.
    gap_factor : float
        A raw interval longer than ``gap_factor`` × the median interval counts as a gap (dropped
        samples), reported in the warnings when it is interpolated.
    min_piece_s : float
        Pieces shorter than this are dropped (with a warning), s.
    up_window_s : float
        Gravity-free input only (:func:`restore_gravity`): length of the centred window of the
        local covariance whose dominant axis is taken as the vertical, s (several strides;
        10 s was the best of 2, 4, 10 s and the whole recording on the odd IPOL subjects with
        gravity removed, and on the even ones).
    """

    target_rate_hz: float = 25.0  # Hz
    lowpass_cutoff_hz: float = 3.0  # Hz
    lowpass_order: int = 4  # Butterworth order (zero-phase: applied twice)
    pattern_cutoff_hz: float = 5.0  # Hz, wider band for the step patterns p2…p6 (see docstring)
    gravity_cutoff_hz: float = 0.3  # Hz
    max_gap_s: float = 0.5  # s
    gap_factor: float = 1.5  # × median raw interval
    min_piece_s: float = 2.0  # s
    up_window_s: float = 10.0  # s, gravity-free input: window of the dominant-axis vertical

    def __post_init__(self) -> None:
        if not (20.0 <= self.target_rate_hz <= 25.0):
            raise ValueError(f"target_rate_hz must be within 20–25 Hz (chapter 3.1), got {self.target_rate_hz}")
        if not (0.0 < self.lowpass_cutoff_hz < self.target_rate_hz / 2.0):
            raise ValueError(
                f"lowpass_cutoff_hz must be > 0 and below the target Nyquist frequency "
                f"{self.target_rate_hz / 2.0} Hz, got {self.lowpass_cutoff_hz}"
            )
        if not (0.0 < self.pattern_cutoff_hz < self.target_rate_hz / 2.0):
            raise ValueError(
                f"pattern_cutoff_hz must be > 0 and below the target Nyquist frequency "
                f"{self.target_rate_hz / 2.0} Hz, got {self.pattern_cutoff_hz}"
            )
        if not (1 <= int(self.lowpass_order) <= 10):
            raise ValueError(f"lowpass_order must be 1..10, got {self.lowpass_order}")
        if not (0.0 < self.gravity_cutoff_hz < self.lowpass_cutoff_hz):
            raise ValueError(
                f"gravity_cutoff_hz must be > 0 and below lowpass_cutoff_hz ({self.lowpass_cutoff_hz} Hz), "
                f"got {self.gravity_cutoff_hz}"
            )
        if not self.max_gap_s > 0:
            raise ValueError(f"max_gap_s must be > 0 s, got {self.max_gap_s}")
        if not self.gap_factor > 1:
            raise ValueError(f"gap_factor must be > 1, got {self.gap_factor}")
        if not self.min_piece_s > 0:
            raise ValueError(f"min_piece_s must be > 0 s, got {self.min_piece_s}")
        if not self.up_window_s > 0:
            raise ValueError(f"up_window_s must be > 0 s, got {self.up_window_s}")


@dataclass
class Preprocessed:
    """Result of :func:`preprocess`; all arrays have the same length n.

    Attributes
    ----------
    t_s : (n,) float
        Time, s, on the recording's own clock; uniform at ``fs_hz`` inside each piece.
    acc : (n, 3) float
        Low-passed acceleration including gravity, m/s².
    gyro : (n, 3) float or None
        Low-passed angular rate, rad/s (None when the recording has no gyro).
    norm : (n,) float
        Acceleration norm sqrt(ax² + ay² + az²), m/s² (eq. 6).
    gravity : (n, 3) float
        Gravity vector tracked by the slow low-pass, m/s².
    vertical : (n,) float
        Projection of ``acc`` on the gravity direction, m/s² (includes g: ≈ +9.8 at rest).
    fs_hz : float
        Sampling rate of the grid, Hz.
    piece : (n,) int
        Index (0, 1, …) of the continuous piece a sample belongs to.
    warnings : list of str
        What was repaired (interpolated gaps, dropped pieces).
    norm_pattern : (n,) float or None
        Acceleration norm (eq. 6) of the wider-band (``pattern_cutoff_hz``) acceleration, m/s²;
        the step patterns use it (None: use ``norm``).
    vertical_pattern : (n,) float or None
        Projection of the wider-band acceleration on the gravity direction, m/s² (None: use
        ``vertical``).
    gaps_s : (g, 2) float
        Raw-data gaps (dropped packets) as (last stamp before, first stamp after), s: the short
        ones that were interpolated and the long ones that split the recording.
    """

    t_s: np.ndarray
    acc: np.ndarray
    gyro: np.ndarray | None
    norm: np.ndarray
    gravity: np.ndarray
    vertical: np.ndarray
    fs_hz: float
    piece: np.ndarray
    warnings: list[str] = field(default_factory=list)
    norm_pattern: np.ndarray | None = None
    vertical_pattern: np.ndarray | None = None
    gaps_s: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    #: ingest found the acceleration without gravity (a "linear acceleration" export): the
    #: norm is near 0, not g, at rest (set by :func:`pipeline.recording.process_recording`)
    gravity_free: bool = False

    @property
    def n_pieces(self) -> int:
        """Number of continuous pieces."""
        return int(self.piece.max()) + 1 if self.piece.size else 0


def _validate(t_s, acc, gyro):
    t = np.asarray(t_s, dtype=float)
    a = floats(acc)
    if t.ndim != 1:
        raise DataError(f"time stamps must be a 1-D array, got shape {t.shape}")
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] != t.size:
        raise DataError(f"acceleration must have shape ({t.size}, 3), got {a.shape}")
    if t.size < 2:
        raise DataError(f"recording has {t.size} samples; at least a few seconds are needed")
    if not np.all(np.isfinite(t)):
        raise DataError("time stamps contain NaN or inf")
    if not np.all(np.isfinite(a)):
        raise DataError("acceleration contains NaN or inf values")
    if np.any(np.diff(t) <= 0):
        raise DataError("time stamps must be strictly increasing (repair them at ingest)")
    g = None
    if gyro is not None:
        g = floats(gyro)
        if g.shape != a.shape:
            raise DataError(f"gyro must have shape {a.shape}, got {g.shape}")
        if np.all(np.isnan(g)):
            g = None
        elif not np.all(np.isfinite(g)):
            raise DataError("gyro contains NaN or inf values")
    return t, a, g


def _zero_phase_lowpass(x: np.ndarray, fs_hz: float, cutoff_hz: float, order: int) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (sosfiltfilt, odd padding, shortened for short x)."""
    from scipy import signal as sps  # here: a run that filters nothing does not import scipy.signal

    sos = sps.butter(order, cutoff_hz, btype="low", fs=fs_hz, output="sos")
    padlen = min(3 * (2 * len(sos) + 1) * 4, x.shape[0] - 1)
    return sps.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=max(padlen, 0))


#: Above this many fine-grid samples (≈ 44 min at 100 Hz) a piece is filtered in blocks of
#: ``_BLOCK`` samples with ``_MARGIN_S`` of signal on each side, so that memory stays bounded by
#: the block, not the recording; the margins are discarded. The filters' edge transients decay
#: by many orders of magnitude within the margin (3 Hz, order 4: a few tenths of a second), so
#: the blocks agree with filtering the whole piece to ~1e-12 m/s² (tests/test_preprocess.py).
_BLOCK = 1 << 18
_MARGIN_S = 30.0


def _blocked_lowpass(x: np.ndarray, fs_hz: float, cutoff_hz: float, order: int) -> np.ndarray:
    """:func:`_zero_phase_lowpass` of a uniform (n, 3) signal, in blocks of ``_BLOCK`` samples with
    ``_MARGIN_S`` of context when it is longer (bounded memory; same result to ~1e-12)."""
    if x.shape[0] <= _BLOCK:
        return _zero_phase_lowpass(x, fs_hz, cutoff_hz, order)
    out = np.empty(x.shape)
    for lo, a, b, hi in block_spans(x.shape[0], _BLOCK, int(np.ceil(_MARGIN_S * fs_hz))):
        out[a:b] = _zero_phase_lowpass(x[lo:hi], fs_hz, cutoff_hz, order)[a - lo:b - lo]
    return out


def _rows(f, *xs: np.ndarray) -> np.ndarray:
    """``f(*blocks)`` of (n, 3) arrays, a block of rows at a time, into one (n,) float64 array
    (the same values as ``f(*xs)``, without its full-length temporaries)."""
    out = np.empty(xs[0].shape[0])
    for i in range(0, out.size, _BLOCK):
        out[i:i + _BLOCK] = f(*(x[i:i + _BLOCK] for x in xs))
    return out


def _lowpass_on_grid(tp: np.ndarray, xp: np.ndarray, fine_fs: float, n_fine: int, t_out: np.ndarray,
                     cutoff_hz: float, order: int) -> np.ndarray:
    """Raw samples ``xp`` (m, 3) at stamps ``tp`` (s), interpolated to the uniform fine grid
    tp[0] + i / fine_fs (i < n_fine), zero-phase low-passed at ``cutoff_hz`` (Hz) and sampled at
    ``t_out`` (s); returns (len(t_out), 3) float64 in the unit of ``xp`` (float32 or float64).
    Long grids go in blocks; each block interpolates from the raw samples around it only."""
    def fine(i0: int, i1: int) -> tuple[np.ndarray, np.ndarray]:
        t_f = tp[0] + np.arange(i0, i1) / fine_fs
        r0 = max(int(np.searchsorted(tp, t_f[0], side="right")) - 1, 0)
        r1 = min(int(np.searchsorted(tp, t_f[-1], side="left")) + 1, tp.size)
        tr, xr = tp[r0:r1], xp[r0:r1]
        x_f = np.column_stack([np.interp(t_f, tr, xr[:, j].astype(float)) for j in range(3)])
        return t_f, _zero_phase_lowpass(x_f, fine_fs, cutoff_hz, order)

    if n_fine <= _BLOCK:
        t_f, x_f = fine(0, n_fine)
        return np.column_stack([np.interp(t_out, t_f, x_f[:, j]) for j in range(3)])
    out = np.empty((t_out.size, 3))
    margin = int(np.ceil(_MARGIN_S * fine_fs))
    for f0 in range(0, n_fine, _BLOCK):
        f1 = min(n_fine, f0 + _BLOCK)
        lo = np.searchsorted(t_out, tp[0] + f0 / fine_fs) if f0 else 0
        hi = np.searchsorted(t_out, tp[0] + f1 / fine_fs) if f1 < n_fine else t_out.size
        if hi <= lo:
            continue
        t_f, x_f = fine(max(0, f0 - margin), min(n_fine, f1 + margin))
        for j in range(3):
            out[lo:hi, j] = np.interp(t_out[lo:hi], t_f, x_f[:, j])
    return out


def preprocess(t_s, acc, gyro=None, params: PreprocessParams | None = None) -> Preprocessed:
    """Low-pass, resample to a uniform grid, acceleration norm and vertical acceleration.

    Parameters
    ----------
    t_s : (m,) array_like
        Raw time stamps, s, strictly increasing, possibly irregular and with gaps.
    acc : (m, 3) array_like
        Raw acceleration including gravity, m/s².
    gyro : (m, 3) array_like or None
        Raw angular rate, rad/s (all-NaN counts as absent).
    params : PreprocessParams

    Returns
    -------
    Preprocessed
        See the class; ``norm`` is eq. 6 (with squares), ``vertical`` the projection on the
        low-pass gravity direction.

    Raises
    ------
    DataError
        Non-finite values, non-increasing stamps, wrong shapes, or nothing long enough left.
    """
    p = params or PreprocessParams()
    t, a, g = _validate(t_s, acc, gyro)
    warnings: list[str] = []

    dt = np.diff(t)
    dt_med = float(np.median(dt))
    raw_fs = 1.0 / dt_med
    # Intermediate uniform rate for anti-alias filtering: the raw rate, at least the target rate.
    fine_fs = max(raw_fs, p.target_rate_hz)
    gap_thresh = max(p.gap_factor * dt_med, 1.0 / p.target_rate_hz * 0.5)
    long_gap = dt > p.max_gap_s
    short_gap = (dt > gap_thresh) & ~long_gap
    if short_gap.any():
        why = ("half an output sample" if gap_thresh > p.gap_factor * dt_med
               else f"{p.gap_factor:g} × the median interval")
        missing = float(np.sum(dt[short_gap] - dt_med))
        warnings.append(
            f"interpolated {plural(int(short_gap.sum()), 'short gap')} (> {gap_thresh:.3g} s, {why}; longest "
            f"{dt[short_gap].max():.3f} s, "
            f"about {missing:.2f} s of missing samples in total)"
        )
    cuts = np.flatnonzero(long_gap) + 1
    gap_at = np.flatnonzero(short_gap | long_gap)
    gaps_s = np.column_stack([t[gap_at], t[gap_at + 1]]) if gap_at.size else np.zeros((0, 2))
    bounds = np.concatenate([[0], cuts, [t.size]])
    if cuts.size:
        warnings.append(
            f"split the recording at {plural(int(cuts.size), 'gap')} longer than {p.max_gap_s} s "
            f"(longest {dt[long_gap].max():.2f} s); not interpolated across"
        )

    out_t, out_a, out_w, out_g, out_grav, out_piece = [], [], [], [], [], []
    dropped = 0
    k = 0
    for i0, i1 in zip(bounds[:-1], bounds[1:], strict=True):
        tp = t[i0:i1]
        if tp.size < 2 or tp[-1] - tp[0] < p.min_piece_s:
            dropped += 1
            continue
        n_fine = int(np.floor((tp[-1] - tp[0]) * fine_fs)) + 1
        n_out = int(np.floor((tp[-1] - tp[0]) * p.target_rate_hz + 1e-9)) + 1
        t_out = tp[0] + np.arange(n_out) / p.target_rate_hz
        a_out = _lowpass_on_grid(tp, a[i0:i1], fine_fs, n_fine, t_out, p.lowpass_cutoff_hz, p.lowpass_order)
        if p.pattern_cutoff_hz > p.lowpass_cutoff_hz:
            w_out = _lowpass_on_grid(tp, a[i0:i1], fine_fs, n_fine, t_out, p.pattern_cutoff_hz, p.lowpass_order)
        else:
            w_out = a_out
        grav = _blocked_lowpass(a_out, p.target_rate_hz, p.gravity_cutoff_hz, 2)
        out_t.append(t_out)
        out_a.append(a_out)
        out_w.append(w_out)
        out_grav.append(grav)
        out_piece.append(np.full(n_out, k, dtype=int))
        if g is not None:
            out_g.append(_lowpass_on_grid(tp, g[i0:i1], fine_fs, n_fine, t_out, p.lowpass_cutoff_hz, p.lowpass_order))
        k += 1
    if dropped:
        warnings.append(f"dropped {plural(dropped, 'piece')} shorter than {p.min_piece_s} s between long gaps")
    if k == 0:
        raise DataError(
            f"no continuous piece of at least {p.min_piece_s} s (recording spans {t[-1] - t[0]:.2f} s "
            f"with {plural(int(cuts.size), 'gap')} longer than {p.max_gap_s} s)"
        )
    def join(parts: list[np.ndarray]) -> np.ndarray:  # one piece: no copy
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    t_all = join(out_t)
    a_all = join(out_a)
    grav_all = join(out_grav)
    norm = _rows(lambda a: np.sqrt(np.sum(a**2, axis=1)), a_all)  # eq. 6 (with the squares the printed text lost)
    gnorm = _rows(lambda g: np.sqrt(np.sum(g**2, axis=1)), grav_all)
    gnorm = np.where(gnorm > 1e-9, gnorm, 1.0)
    vertical = _rows(lambda a, g: np.sum(a * g, axis=1), a_all, grav_all) / gnorm  # a_v = a · ĝ
    w_all = join(out_w)
    del out_w, w_out  # (the loop's name for the last piece)
    norm_w = _rows(lambda w: np.sqrt(np.sum(w**2, axis=1)), w_all)  # eq. 6 of the wider-band acceleration
    vertical_w = _rows(lambda w, g: np.sum(w * g, axis=1), w_all, grav_all) / gnorm
    del w_all
    return Preprocessed(
        t_s=t_all,
        acc=a_all,
        gyro=join(out_g) if g is not None else None,
        norm=norm,
        gravity=grav_all,
        vertical=vertical,
        fs_hz=float(p.target_rate_hz),
        piece=join(out_piece),
        warnings=warnings,
        norm_pattern=norm_w,
        vertical_pattern=vertical_w,
        gaps_s=gaps_s,
    )




def dominant_axis(t_s, acc, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit axis of the largest local variance of a gravity-free acceleration, and its share.

    The covariance of the acceleration over a centred window of ``window_s`` (moving means of the
    products, over samples: the raw rate is taken as the median one) is decomposed at every
    sample; its leading eigenvector is the axis along which the body's acceleration varies most —
    the vertical for a walking trunk, where each step lifts and drops the body. The eigenvector's
    sign is made continuous in time (each one points the way of the one before), then chosen for
    the whole recording so that the projection is positively skewed: the vertical specific force
    of walking has sharp upward peaks at foot contact and flat troughs.

    Parameters
    ----------
    t_s : (n,) s, increasing; acc : (n, 3) m/s², without gravity; window_s : s

    Returns
    -------
    up : (n, 3) unit vectors (dimensionless); share : (n,) the leading eigenvalue over the trace
    (dimensionless, 1/3 … 1; 1/3 when the variance has no preferred axis)
    """
    t = np.asarray(t_s, float)
    a = np.asarray(acc, float)
    fs = 1.0 / float(np.median(np.diff(t)))
    n = max(3, min(a.shape[0], int(round(window_s * fs))))
    m = moving_mean(a, n)
    c = np.empty((a.shape[0], 3, 3))
    for i in range(3):
        for j in range(i, 3):
            c[:, i, j] = c[:, j, i] = moving_mean(a[:, i] * a[:, j], n) - m[:, i] * m[:, j]
    w, v = np.linalg.eigh(c)
    up = v[:, :, 2]
    flip = np.sign(np.sum(up[1:] * up[:-1], axis=1))
    flip[flip == 0] = 1.0
    up = up * np.concatenate([[1.0], np.cumprod(flip)])[:, None]
    d = np.sum((a - m) * up, axis=1)
    if float(np.mean(d ** 3)) < 0:
        up = -up
    share = w[:, 2] / np.maximum(w.sum(axis=1), 1e-12)
    return up, share


def restore_gravity(t_s, acc, window_s: float) -> np.ndarray:
    """A gravity-free ("linear") acceleration with g put back along the dominant axis, m/s².

    a_g = a + G0 · û, û from :func:`dominant_axis`. Its norm (eq. 6) is then, to first order,
    g + a·û, the vertical specific force the detector counts on with-gravity input
    (|g ĝ + a| ≈ g + a·ĝ). Inputs as :func:`dominant_axis`; returns (n, 3) m/s².
    """
    up, _ = dominant_axis(t_s, acc, window_s)
    return np.asarray(acc, float) + G0 * up
