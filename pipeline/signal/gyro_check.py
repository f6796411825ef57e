"""Is the gyro's unit consistent with how fast the accelerometer sees gravity turn?

Gravity is fixed in the world, so in the sensor frame its direction ĝ (the low-passed
acceleration, normalised) turns only as the body turns: d ĝ/dt = ĝ × ω, hence
|d ĝ/dt| = |ĝ × ω| ≤ |ω| (ω: the gyro's rate, rad/s). Linear acceleration makes the direction
look as if it turned faster, never the gyro slower. Over a recording that moves, the ratio of
the 95th percentiles p95|ω| / p95|d ĝ/dt| is therefore about 1 or more for a gyro in the
declared unit (measured 0.35–6.5 over the 79 IPOL, mobgap-lab and trundlewheel recordings),
and 57 times smaller or larger when rad/s and deg/s are swapped. The ratio does not depend on
the order or signs of the gyro axes: it checks the unit, not the axis mapping.
"""
from __future__ import annotations

import math

import numpy as np

from pipeline.signal.moving import moving_mean

#: below this ratio the gyro turns slower than gravity is seen to turn: its values are too small
MIN_RATIO = 0.15
#: above it the gyro turns far faster than gravity is ever seen to turn: its values are too large
MAX_RATIO = 20.0
#: p95 of the tilt rate (rad/s) below which the recording does not move enough to tell
MIN_TILT_RAD_S = 0.1
#: beyond these the declared unit is refused, not warned about, when the other unit explains the
#: ratio: 3.5 times below and 7.7 times above the 0.35–6.5 measured on real recordings
REFUSE_BELOW = 0.1
REFUSE_ABOVE = 50.0


def rate_ratio(t_s: np.ndarray, acc_ms2: np.ndarray, gyro_rad_s: np.ndarray, rate_hz: float = 25.0,
               smooth_s: float = 1.0, max_s: float = 7200.0) -> tuple[float, float] | None:
    """(p95 |ω| / p95 |d ĝ/dt| (dimensionless), p95 |d ĝ/dt| (rad/s)), or None when too short.

    t_s (n,) s sorted; acc_ms2 (n, 3) m/s² (with gravity); gyro_rad_s (n, 3) rad/s in the declared
    unit. Both are put on a ``rate_hz`` (Hz) grid over the first ``max_s`` s and low-passed with the
    same ``smooth_s``-s moving average (which removes most of the steps' linear acceleration).
    """
    grid = np.arange(float(t_s[0]), min(float(t_s[-1]), float(t_s[0]) + max_s), 1.0 / rate_hz)
    if grid.size < 10 * rate_hz:
        return None
    w = max(1, int(round(smooth_s * rate_hz)))

    def lp(x: np.ndarray) -> np.ndarray:
        return moving_mean(np.column_stack([np.interp(grid, t_s, x[:, j].astype(float)) for j in range(3)]), w)

    a = lp(acc_ms2)
    norm = np.linalg.norm(a, axis=1)
    if not (norm > 0).all():
        return None
    u = a / norm[:, None]  # ĝ, dimensionless
    tilt = np.linalg.norm(np.gradient(u, 1.0 / rate_hz, axis=0), axis=1)  # |d ĝ/dt|, rad/s
    omega = np.linalg.norm(lp(gyro_rad_s), axis=1)  # |ω|, rad/s
    t95 = float(np.percentile(tilt, 95))
    if t95 <= 0:
        return None
    return float(np.percentile(omega, 95)) / t95, t95


def unit_warning(ratio: float, tilt95_rad_s: float, gyro_unit: str) -> str | None:
    """The warning for a gyro unit that the turning of gravity contradicts and the other unit
    explains, or None.

    ``ratio`` and ``tilt95_rad_s`` from :func:`rate_ratio`; ``gyro_unit`` as declared.
    """
    if tilt95_rad_s < MIN_TILT_RAD_S:
        return None
    if ratio < MIN_RATIO and gyro_unit == "deg/s" and MIN_RATIO <= ratio * 180 / math.pi:
        fix = "the values look like rad/s: set gyro_unit = rad/s"
    elif ratio > MAX_RATIO and gyro_unit == "rad/s" and ratio * math.pi / 180 <= MAX_RATIO:
        fix = "the values look like deg/s: set gyro_unit = deg/s"
    else:
        # in range, or out of range with no unit that fits: strong linear acceleration (or a
        # synthetic signal whose axes do not rotate together) can do that, so nothing is claimed
        return None
    return (f"gyro unit: with gyro_unit {gyro_unit} the gyro turns {ratio:.3g} times as fast as the accelerometer "
            f"sees gravity turn (95th percentiles, {tilt95_rad_s:.2f} rad/s of tilt; a rotation gives about 1 or "
            f"more); {fix}")


def unit_refused(ratio: float, tilt95_rad_s: float, gyro_unit: str) -> bool:
    """Whether the contradiction is strong enough to refuse the recording (a wrong gyro unit changes
    the step detector's turn rules, every heading and turn, and through them counts and
    distances): :func:`unit_warning` names the fix, and the ratio lies beyond ``REFUSE_BELOW`` or
    ``REFUSE_ABOVE`` (dimensionless)."""
    if unit_warning(ratio, tilt95_rad_s, gyro_unit) is None:
        return False
    return ratio < REFUSE_BELOW or ratio > REFUSE_ABOVE
