"""`init` on real-world layouts (new-user findings F5, F8, F12): alpha/beta/gamma gyro columns in
the W3C DeviceMotion order (as data/manifests/make_manifests.py maps trundlewheel), symlinked
folders followed, phyphox Linear Accelerometer named gravity-free."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from helpers import walk_signal, write_csv

from pipeline.sniff import sniff_folder


def _trundle_like(path: Path) -> None:
    t, acc, gyro = walk_signal(20.0, 50.0, 0)
    head = ["time", "m_accG_x", "m_accG_y", "m_accG_z", "m_rotTate_alpha", "m_rotTate_beta", "m_rotTate_gamma"]
    rows = np.column_stack([t * 1000, acc, np.degrees(gyro[:, [2, 0, 1]])])  # alpha = about z
    write_csv(path, head, [[f"{v:.5f}" for v in r] for r in rows], delimiter=";")


def test_alpha_beta_gamma_gyro_is_ordered_like_make_manifests(tmp_path):
    _trundle_like(tmp_path / "walk.csv")
    [row] = sniff_folder(tmp_path)
    make_manifests = Path(__file__).parents[1] / "data" / "manifests" / "make_manifests.py"
    ordered = "m_rotTate_beta,m_rotTate_gamma,m_rotTate_alpha"
    assert row["gyro_columns"] == ordered and f'"gyro_columns": "{ordered}"' in make_manifests.read_text()
    assert "W3C DeviceMotion order (beta = rate about x, gamma about y, alpha about z)" in str(row["notes"])


def test_init_follows_a_symlinked_folder_with_a_loop_guard(tmp_path):
    raw = tmp_path / "elsewhere" / "walks" / "w1"
    _trundle_like(raw / "walk.csv")
    (raw / "back").symlink_to(tmp_path / "elsewhere", target_is_directory=True)  # a loop
    data = tmp_path / "mine"
    data.mkdir()
    (data / "raw").symlink_to(tmp_path / "elsewhere" / "walks", target_is_directory=True)
    rows = sniff_folder(data)
    assert [r["path"] for r in rows] == ["raw/w1/walk.csv"]
    assert re.fullmatch(r"m_accG_x,m_accG_y,m_accG_z", str(rows[0]["acc_columns"]))


def test_phyphox_linear_accelerometer_is_named_gravity_free_not_g(tmp_path):
    rng = np.random.default_rng(3)
    t = np.arange(0, 20, 0.01)
    lin = np.column_stack([0.6 * np.sin(2 * np.pi * t), 0.7 * np.cos(2 * np.pi * t), 0.3 + rng.normal(0, 0.2, t.size)])
    head = ["Time (s)", "Linear Acceleration x (m/s^2)", "Linear Acceleration y (m/s^2)", "Linear Acceleration z (m/s^2)"]
    write_csv(tmp_path / "walk1" / "Linear Accelerometer.csv", head, np.column_stack([t, lin + 0.5]).tolist())
    [row] = sniff_folder(tmp_path)
    assert "look like g" not in str(row["notes"])
    assert "hold acceleration without gravity" in str(row["notes"]) and row["acc_unit"] == "m/s^2"
