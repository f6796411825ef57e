"""Datasheet units and the quality grade of a sensor axis (chapter Table 1)."""
from __future__ import annotations

from typing import Optional

from pipeline.grades import (
    BELOW_CONSUMER,
    DEG_H_TO_RAD_S,
    DEG_SQRT_H_TO_RAD_SQRT_S,
    GRADE_ORDER,
    GRADES,
    MG_TO_M_S2,
)

RAD_S_TO_DEG_H = 1.0 / DEG_H_TO_RAD_S
RAD_SQRT_S_TO_DEG_SQRT_H = 1.0 / DEG_SQRT_H_TO_RAD_SQRT_S


def datasheet_units(sensor: str, white: float, bias: float, rrw: float) -> dict:
    """Convert SI noise terms to datasheet units.

    gyro: N [rad/s/sqrt(Hz) = rad/sqrt(s)] -> ARW [deg/sqrt(h)]; B [rad/s] -> [deg/h];
    K [rad/s/sqrt(s)] -> [deg/h/sqrt(h)].
    acc: N [m/s^2/sqrt(Hz)] -> VRW [m/s/sqrt(h)]; B [m/s^2] -> [mg]; K [m/s^2/sqrt(s)] -> [m/s/h/sqrt(h)].
    """
    if sensor == "gyro":
        return {
            "white_noise_datasheet": white * RAD_SQRT_S_TO_DEG_SQRT_H, "white_noise_unit": "deg/sqrt(h)",
            "bias_instability_datasheet": bias * RAD_S_TO_DEG_H, "bias_instability_unit": "deg/h",
            "rate_random_walk_datasheet": rrw * RAD_S_TO_DEG_H * 60.0, "rate_random_walk_unit": "deg/h/sqrt(h)",
        }
    if sensor == "acc":
        return {
            "white_noise_datasheet": white * 60.0, "white_noise_unit": "m/s/sqrt(h)",
            "bias_instability_datasheet": bias / MG_TO_M_S2, "bias_instability_unit": "mg",
            "rate_random_walk_datasheet": rrw * 3600.0 * 60.0, "rate_random_walk_unit": "m/s/h/sqrt(h)",
        }
    raise ValueError(f"sensor must be 'gyro' or 'acc', got {sensor!r}")


def grade_sensor(sensor: str, bias_instability: float, white_noise: float) -> tuple[str, str]:
    """Quality grade of a sensor axis against Table 1 of the chapter, with the reason.

    Gyro: the best grade whose bias instability [deg/h] AND angular random walk [deg/sqrt(h)]
    example values are both met. Accelerometer: Table 1 gives no accelerometer noise terms; the
    only comparable entry is the pre-calibration bias [mg], so the in-run bias instability [mg] is
    compared with it (a necessary condition: a bias wandering by more than a grade's whole
    pre-calibration bias cannot be of that grade); ``"below consumer"`` when even consumer grade
    is missed.

    Parameters
    ----------
    bias_instability : float
        B in SI (rad/s or m/s^2).
    white_noise : float
        N in SI (rad/sqrt(s) or m/s^2/sqrt(Hz)); not used for accelerometers.

    Returns
    -------
    (grade, reason) : (str, str)
    """
    if sensor == "gyro":
        b = bias_instability * RAD_S_TO_DEG_H
        arw = white_noise * RAD_SQRT_S_TO_DEG_SQRT_H
        for name in GRADE_ORDER:
            g = GRADES[name]
            if b <= g.gyro_bias_instability_deg_h and arw <= g.gyro_arw_deg_sqrt_h:
                reason = (f"bias instability {b:.3g} deg/h <= {g.gyro_bias_instability_deg_h:g} and ARW {arw:.3g} "
                          f"deg/sqrt(h) <= {g.gyro_arw_deg_sqrt_h:g} ({name}, Table 1)")
                better = _better(name)
                if better is not None:
                    gb = GRADES[better]
                    miss = []
                    if b > gb.gyro_bias_instability_deg_h:
                        miss.append(f"bias instability > {gb.gyro_bias_instability_deg_h:g} deg/h")
                    if arw > gb.gyro_arw_deg_sqrt_h:
                        miss.append(f"ARW > {gb.gyro_arw_deg_sqrt_h:g} deg/sqrt(h)")
                    reason += f"; not {better}: " + " and ".join(miss)
                return name, reason
        g = GRADES["consumer"]
        miss = []
        if b > g.gyro_bias_instability_deg_h:
            miss.append(f"bias instability {b:.3g} deg/h > {g.gyro_bias_instability_deg_h:g}")
        if arw > g.gyro_arw_deg_sqrt_h:
            miss.append(f"ARW {arw:.3g} deg/sqrt(h) > {g.gyro_arw_deg_sqrt_h:g}")
        return BELOW_CONSUMER, " and ".join(miss) + " (consumer limits, Table 1)"
    if sensor == "acc":
        b = bias_instability / MG_TO_M_S2
        for name in GRADE_ORDER:
            g = GRADES[name]
            if b <= g.acc_bias_mg:
                reason = (f"bias instability {b:.3g} mg <= {name} pre-calibration bias {g.acc_bias_mg:g} mg "
                          "(Table 1 has no accelerometer noise terms; necessary condition only)")
                better = _better(name)
                if better is not None:
                    reason += f"; not {better}: > {GRADES[better].acc_bias_mg:g} mg"
                return name, reason
        return BELOW_CONSUMER, (f"bias instability {b:.3g} mg > consumer pre-calibration bias "
                                f"{GRADES['consumer'].acc_bias_mg:g} mg (Table 1)")
    raise ValueError(f"sensor must be 'gyro' or 'acc', got {sensor!r}")


def _better(name: str) -> Optional[str]:
    i = GRADE_ORDER.index(name)
    return GRADE_ORDER[i - 1] if i > 0 else None
