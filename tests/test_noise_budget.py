"""Which gyro axis the PDR noise budget of a static log uses (`recording._noise_budget`)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.config import load_config
from pipeline.recording import _noise_budget


def _noise() -> pd.DataFrame:
    # Gyro noise terms per axis (rad/s/√Hz, rad/s, rad/s/√s); z is the noisiest.
    return pd.DataFrame({
        "sensor": ["gyro"] * 3, "axis": ["x", "y", "z"],
        "white_noise": [1e-4, 2e-4, 8e-4], "bias_instability": [1e-5, 1e-5, 1e-5],
        "rate_random_walk": [np.nan] * 3,
    })


def test_axis_follows_gravity_when_the_log_holds_it():
    acc = np.tile([0.1, 9.79, 0.2], (200, 1))  # y up, m/s²
    warnings: list[str] = []
    df = _noise_budget(_noise(), acc, load_config(), "static", warnings)
    assert set(df["gyro_axis"]) == {"y"}
    assert warnings == []


def test_gravity_free_log_uses_the_noisiest_axis_and_says_so():
    rng = np.random.default_rng(0)
    acc = rng.normal(0.0, 0.02, (200, 3))  # gravity removed: the mean is near 0 m/s², no vertical
    warnings: list[str] = []
    df = _noise_budget(_noise(), acc, load_config(), "static", warnings)
    assert set(df["gyro_axis"]) == {"z"}
    assert len(warnings) == 1 and "noisiest axis, z" in warnings[0]
