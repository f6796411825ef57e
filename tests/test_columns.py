"""Column names -> sensor triples: one stem, three axes, never mixed across sensors."""
from __future__ import annotations

import pytest

from pipeline.columns import find_triples, names_sensors, row_sensor, sensor_kind, split_name


@pytest.mark.parametrize("name, expected", [
    ("m_accG_x", ("m_accG", "x", ())),
    ("m_acc_x", ("m_acc", "x", ())),
    ("acc_x_g", ("acc", "x", ("g",))),
    ("gyr_z_dps", ("gyr", "z", ("dps",))),
    ("Linear Acceleration y (m/s^2)", ("Linear_Acceleration", "y", ("m/s^2",))),
    ("ax", ("a", "x", ())),
    ("Gyr_Z", ("Gyr", "z", ())),
    ("m_rotTate_gamma", ("m_rotTate", "gamma", ())),
    ("X-Axis", ("Axis", "x", ())),
    ("time", None),
    ("steps", None),
])
def test_split_name(name, expected):
    assert split_name(name) == expected


def test_triples_never_mix_sensors():
    cols = ["time", "o_alpha", "o_beta", "o_gamma", "m_acc_x", "m_acc_y", "m_acc_z", "m_accG_x", "m_accG_y",
            "m_accG_z", "m_rotTate_alpha", "m_rotTate_beta", "m_rotTate_gamma", "m_mag_x", "m_mag_y", "m_mag_z",
            "steps", "distance"]
    got = {tr.stem: (tr.columns, tr.kind) for tr in find_triples(cols)}
    assert got["m_acc"] == (("m_acc_x", "m_acc_y", "m_acc_z"), "acc")
    assert got["m_accG"] == (("m_accG_x", "m_accG_y", "m_accG_z"), "acc")
    # W3C DeviceMotion: beta about x, gamma about y, alpha about z
    assert got["m_rotTate"] == (("m_rotTate_beta", "m_rotTate_gamma", "m_rotTate_alpha"), "gyro")
    assert got["m_mag"][1] == "other" and got["o"][1] == "other"


def test_incomplete_stems_make_no_triple():
    assert find_triples(["acc_z", "gyro_x", "gyro_y", "t"]) == []


@pytest.mark.parametrize("stem, kind", [("gravity", "other"), ("Acceleration_including_gravity", "acc"),
                                        ("Beschleunigung", "unknown"), ("Drehrate", "gyro"), ("g", "gyro")])
def test_sensor_kind(stem, kind):
    assert sensor_kind(stem) == kind


@pytest.mark.parametrize("value, expected", [
    ("ACC", ("acc", 0)), ("android.sensor.accelerometer", ("acc", 0)), ("TotalAcceleration", ("acc", 0)),
    ("android.sensor.accelerometer_uncalibrated", ("acc", 1)), ("1", ("acc", 0)), ("35", ("acc", 1)),
    ("GYRO", ("gyro", 0)), ("android.sensor.gyroscope", ("gyro", 0)), ("4", ("gyro", 0)), ("16", ("gyro", 1)),
    ("android.sensor.linear_acceleration", None), ("UserAcceleration", None), ("android.sensor.gravity", None),
    ("MAG", None), ("walking", None), ("2", None),
])
def test_row_sensor_names(value, expected):
    assert row_sensor(value) == expected


def test_a_label_column_does_not_name_sensors_but_a_sensor_column_does():
    assert not names_sensors(["walking", "standing"])
    assert not names_sensors(["MAG", "LIGHT"])  # no accelerometer or gyro among them
    assert names_sensors(["ACC", "GYRO"]) and names_sensors(["android.sensor.accelerometer", "android.sensor.light"])
