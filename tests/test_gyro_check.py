"""Gyro unit against the turning of gravity (findings F24): synthetic rotations with known truth,
the real recordings (silent when the unit is right, a warning when rad/s and deg/s are swapped)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_set

from pipeline.config import IngestParams
from pipeline.errors import DataError
from pipeline.ingest import ingest_samples
from pipeline.signal.gyro_check import REFUSE_BELOW, rate_ratio, unit_refused, unit_warning
from pipeline.units import G0


def _rotating_sensor(seconds=60.0, fs=100.0, seed=0, linear=1.0):
    """A sensor tumbling with a smooth random rate (rad/s): gravity in its frame from the integrated
    orientation, plus white linear acceleration of ``linear`` m/s² RMS."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    t = np.arange(n) / fs
    w = np.column_stack([np.convolve(rng.normal(0, 1.0, n), np.ones(50) / 50 * 7, "same") for _ in range(3)])
    g = np.array([0.0, 0.0, G0])
    acc = np.empty((n, 3))
    for i in range(n):  # d g_b/dt = g_b × ω (a world-fixed vector seen from the turning body)
        acc[i] = g
        g = g + np.cross(g, w[i]) / fs
        g *= G0 / np.linalg.norm(g)
    return t, acc + rng.normal(0, linear, (n, 3)), w


def test_a_rotation_in_the_declared_unit_gives_a_ratio_near_one():
    t, acc, w = _rotating_sensor()
    ratio, tilt = rate_ratio(t, acc, w)
    assert 0.9 <= ratio <= 3.0 and tilt > 0.3
    assert unit_warning(ratio, tilt, "rad/s") is None


@pytest.mark.parametrize("declared, factor, fix", [("deg/s", math.pi / 180, "set gyro_unit = rad/s"),
                                                  ("rad/s", 180 / math.pi, "set gyro_unit = deg/s")])
def test_swapped_rad_and_deg_are_named(declared, factor, fix):
    t, acc, w = _rotating_sensor(seed=1)
    ratio, tilt = rate_ratio(t, acc, w * factor)  # what ingest stores with the wrong unit
    msg = unit_warning(ratio, tilt, declared)
    assert msg is not None and fix in msg and f"with gyro_unit {declared}" in msg
    assert unit_refused(ratio, tilt, declared)  # 57 times off: refused, not only warned about
    assert not unit_refused(ratio * 180 / math.pi if declared == "deg/s" else ratio * math.pi / 180, tilt,
                            "rad/s" if declared == "deg/s" else "deg/s")


def test_a_mild_contradiction_is_a_warning_only():
    """Between the warning's 0.15 and the refusal's 0.1 the recording is kept, with the warning."""
    assert unit_warning(0.12, 0.5, "deg/s") is not None and not unit_refused(0.12, 0.5, "deg/s")
    assert unit_refused(REFUSE_BELOW * 0.9, 0.5, "deg/s")
    assert not unit_refused(0.05, 0.05, "deg/s")  # too little tilt to tell


def test_a_still_sensor_says_nothing():
    rng = np.random.default_rng(2)
    t = np.arange(6000) / 100.0
    acc = np.array([0, 0, G0]) + rng.normal(0, 0.02, (t.size, 3))
    ratio, tilt = rate_ratio(t, acc, rng.normal(0, 0.01, (t.size, 3)) * math.pi / 180)
    assert unit_warning(ratio, tilt, "deg/s") is None  # too little tilt to tell


def _ipol_spec(data: Path, unit: str):
    from pipeline.manifest import RecordingSpec

    return RecordingSpec(recording_id="ipol_1-1", path="GaitData/1-1_lb.txt", row=2, delimiter="\t", skip_rows=1,
                         has_header=True, time_column="PacketCounter", time_unit="samples", sample_rate_hz=100.0,
                         acc_columns=("Acc_X", "Acc_Y", "Acc_Z"), gyro_columns=("Gyr_X", "Gyr_Y", "Gyr_Z"),
                         gyro_unit=unit)


def test_real_ipol_is_silent_and_deg_declared_for_rad_is_caught(tmp_path):
    data = shared_set("ipol-gait")
    info, _ = ingest_samples(_ipol_spec(data, "rad/s"), data, tmp_path / "a.parquet", IngestParams())
    assert not any("gyro unit" in w for w in info.warnings)
    # newuser5 N12: rad/s read as deg/s changed counts, distances and every turn and was only a warning
    with pytest.raises(DataError, match=r"gyro unit: with gyro_unit deg/s .*set gyro_unit = rad/s"):
        ingest_samples(_ipol_spec(data, "deg/s"), data, tmp_path / "b.parquet", IngestParams())
