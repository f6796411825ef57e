"""Table 1 of the chapter (Sect. 2.2): example specifications of IMU quality grades, as data.

The chapter stresses that these are *examples*, not definitions of the grades; pdr-batch uses
them as grade thresholds (a sensor is placed in the best grade whose example values it meets,
see `pipeline.signal.allan.grade_sensor`) and as the sensor presets of the PDR simulations
(Tables 2-4).

Units are in the field names (datasheet units, as printed in Table 1): mg, %, mrad, deg/h,
deg/sqrt(h), kg, cm^3, W. ``None`` where the table has "–" (not specified for that grade).
Names are stable: other modules import ``GRADES`` and ``GradeSpec``; do not rename fields.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from pipeline.units import G0


@dataclass(frozen=True)
class GradeSpec:
    """One column of Table 1 (chapter Sect. 2.2), in the table's units.

    Attributes
    ----------
    name : str
        ``"navigation"``, ``"tactical"`` or ``"consumer"``.
    acc_bias_mg : float
        Accelerometer pre-calibration bias [mg] (1 mg = 9.80665e-3 m/s^2).
    acc_scale_factor_pct : float
        Accelerometer scale factor error [%].
    acc_misalignment_mrad : float or None
        Accelerometer misalignment [mrad]; not specified for consumer grade.
    acc_cross_axis_pct : float or None
        Accelerometer cross-axis sensitivity [%]; only specified for consumer grade.
    gyro_bias_deg_h : float
        Gyro pre-calibration bias [deg/h].
    gyro_bias_instability_deg_h : float
        Gyro bias instability [deg/h].
    gyro_arw_deg_sqrt_h : float
        Gyro angular random walk [deg/sqrt(h)].
    gyro_scale_factor_pct : float
        Gyro scale factor error [%].
    gyro_misalignment_mrad : float or None
        Gyro misalignment [mrad]; not specified for consumer grade.
    gyro_cross_axis_pct : float or None
        Gyro cross-axis sensitivity [%]; only specified for consumer grade.
    imu_weight_kg, imu_volume_cm3, imu_power_w : float
        IMU weight [kg], volume [cm^3], power consumption [W] (consumer weight/volume are the
        table's footnoted example values).
    """

    name: str
    acc_bias_mg: float
    acc_scale_factor_pct: float
    acc_misalignment_mrad: Optional[float]
    acc_cross_axis_pct: Optional[float]
    gyro_bias_deg_h: float
    gyro_bias_instability_deg_h: float
    gyro_arw_deg_sqrt_h: float
    gyro_scale_factor_pct: float
    gyro_misalignment_mrad: Optional[float]
    gyro_cross_axis_pct: Optional[float]
    imu_weight_kg: float
    imu_volume_cm3: float
    imu_power_w: float


# Table 1 of the chapter, column by column.
NAVIGATION = GradeSpec(
    name="navigation",
    acc_bias_mg=0.050,
    acc_scale_factor_pct=0.002,
    acc_misalignment_mrad=0.05,
    acc_cross_axis_pct=None,
    gyro_bias_deg_h=0.005,
    gyro_bias_instability_deg_h=0.0035,
    gyro_arw_deg_sqrt_h=0.005,
    gyro_scale_factor_pct=0.001,
    gyro_misalignment_mrad=0.01,
    gyro_cross_axis_pct=None,
    imu_weight_kg=5.0,
    imu_volume_cm3=5000.0,
    imu_power_w=10.0,
)

TACTICAL = GradeSpec(
    name="tactical",
    acc_bias_mg=1.0,
    acc_scale_factor_pct=0.03,
    acc_misalignment_mrad=0.5,
    acc_cross_axis_pct=None,
    gyro_bias_deg_h=1.0,
    gyro_bias_instability_deg_h=1.0,
    gyro_arw_deg_sqrt_h=0.125,
    gyro_scale_factor_pct=0.015,
    gyro_misalignment_mrad=0.5,
    gyro_cross_axis_pct=None,
    imu_weight_kg=1.0,
    imu_volume_cm3=500.0,
    imu_power_w=5.0,
)

CONSUMER = GradeSpec(
    name="consumer",
    acc_bias_mg=10.0,
    acc_scale_factor_pct=1.0,
    acc_misalignment_mrad=None,
    acc_cross_axis_pct=1.0,
    gyro_bias_deg_h=1000.0,
    gyro_bias_instability_deg_h=25.0,
    gyro_arw_deg_sqrt_h=2.0,
    gyro_scale_factor_pct=1.0,
    gyro_misalignment_mrad=None,
    gyro_cross_axis_pct=1.0,
    imu_weight_kg=0.01,
    imu_volume_cm3=30.0,
    imu_power_w=0.3,
)

#: Table 1 keyed by grade name, best grade first (iteration order is navigation, tactical, consumer).
GRADES: dict[str, GradeSpec] = {g.name: g for g in (NAVIGATION, TACTICAL, CONSUMER)}

#: Grade names from best to worst; "below consumer" is used when a sensor misses consumer grade.
GRADE_ORDER: tuple[str, ...] = ("navigation", "tactical", "consumer")
BELOW_CONSUMER = "below consumer"

#: Conversion constants between Table 1's units and SI.
G0_M_S2 = G0  # m/s^2 per g (standard gravity)
DEG_H_TO_RAD_S = 3.141592653589793 / 180.0 / 3600.0  # rad/s per deg/h
DEG_SQRT_H_TO_RAD_SQRT_S = 3.141592653589793 / 180.0 / 60.0  # rad/sqrt(s) per deg/sqrt(h)
MG_TO_M_S2 = G0_M_S2 * 1e-3  # m/s^2 per mg

#: Time units used by the printed tables [s].
DAY_S, HOUR_S, MIN_S = 86400.0, 3600.0, 60.0

#: The chapter's printed Tables 2–4, to compare the simulated ones with.
PRINTED_TABLE2 = {1.0: 1.00, 0.5: 0.50, 1 / 3: 0.33, 0.25: 0.25}  # q -> step length error %
PRINTED_TABLE3 = {  # grade -> (time to 2 %, time to 3 %, time to 3 deg) [s]
    "navigation": (27 * DAY_S, 41 * DAY_S, 35 * DAY_S),
    "tactical": (2.3 * HOUR_S, 3.4 * HOUR_S, 3.0 * HOUR_S),
    "consumer": (5.5 * MIN_S, 8.3 * MIN_S, 7.2 * MIN_S),
}
PRINTED_TABLE4 = {  # grade -> (heading error deg, relative position error %)
    "navigation": (0.0018, 0.00314),
    "tactical": (0.027, 0.047),
    "consumer": (1.8, 3.14),
}
