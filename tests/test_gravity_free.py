"""Gravity-free ("linear") acceleration: steps counted on the dominant-axis vertical, or refused.

Synthetic walks of known truth have their gravity removed exactly and are counted again; real
recordings of ../shared/data have theirs removed (IPOL) or come without it (the trundle wheel's
``m_acc_*`` columns), and either count close to the truth or are refused with a message that says
what to export instead.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import shared_set
from helpers import recording_row, write_csv, write_manifest

from pipeline.signal.cadence import cadence_track, check_counts
from pipeline.signal.preprocess import G0, dominant_axis, preprocess, restore_gravity
from pipeline.signal.steps import detect_steps
from pipeline.synthetic import synthetic_walk


def _without_gravity(w: dict) -> np.ndarray:
    """The walk's acceleration minus its (constant, body-frame) gravity: the standing mean, m/s²."""
    standing = w["t_s"] < w["walk_start_s"] - 0.5
    return w["acc"] - w["acc"][standing].mean(axis=0)


def _count(t, acc) -> int:
    return len(detect_steps(preprocess(t, acc)))


@pytest.mark.parametrize("tilt", [(0.0, 0.0), (0.4, -0.3), (1.3, 0.2)])
@pytest.mark.parametrize("freq", [1.2, 1.8, 2.4])
def test_a_walk_without_gravity_counts_like_with_it(tilt, freq):
    w = synthetic_walk(n_steps=40, step_freq_hz=freq, fs_hz=50.0, noise_std=0.05, seed=3, tilt_rad=tilt,
                       forward_ratio=0.4, turn_deg=90.0)
    lin = _without_gravity(w)
    assert np.median(np.linalg.norm(lin, axis=1)) < 0.3 * G0  # what ingest recognises as gravity-free
    up, share = dominant_axis(w["t_s"], lin, 10.0)
    g_dir = w["acc"][w["t_s"] < 1.0].mean(axis=0)
    g_dir /= np.linalg.norm(g_dir)
    walking = (w["t_s"] > w["walk_start_s"] + 5) & (w["t_s"] < w["walk_end_s"] - 5)
    # the dominant axis is the vertical (the synthetic vertical is a sine: symmetric, so either sign)
    assert np.median(np.abs(up[walking] @ g_dir)) > 0.95
    assert np.median(share[walking]) > 0.5
    n = _count(w["t_s"], restore_gravity(w["t_s"], lin, 10.0))
    assert abs(n - w["true_steps"]) <= 1
    assert _count(w["t_s"], w["acc"]) == pytest.approx(n, abs=1)


def test_the_vertical_points_up_when_contacts_are_sharp(rng):
    # a trunk's vertical specific force: a sharp upward peak at each foot contact, flat between
    fs, f = 50.0, 1.8
    t = np.arange(0.0, 40.0, 1 / fs)
    ph = (t * f) % 1.0
    v = 6.0 * np.exp(-((ph - 0.2) / 0.05) ** 2)
    v -= v.mean()
    g_dir = np.array([0.3, -0.5, 0.81])
    g_dir /= np.linalg.norm(g_dir)
    fwd = np.cross(g_dir, [1.0, 0.0, 0.0])
    fwd /= np.linalg.norm(fwd)
    lin = v[:, None] * g_dir + (1.0 * np.sin(2 * np.pi * f * t + 1.0))[:, None] * fwd + rng.normal(0, 0.05, (t.size, 3))
    up, _ = dominant_axis(t, lin, 10.0)
    assert np.median(up @ g_dir) > 0.95
    assert abs(_count(t, restore_gravity(t, lin, 10.0)) - round(40 * f)) <= 2


def test_the_norm_of_a_gravity_free_walk_does_not_count_it():
    # why the vertical must be put back: |a| of a walk without gravity is rectified (two humps per
    # step cycle of the vertical), and the detector does not count it right
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, fs_hz=50.0, noise_std=0.05, seed=3)
    lin = _without_gravity(w)
    naive = _count(w["t_s"], lin)
    assert abs(naive - 40) > 4
    assert abs(_count(w["t_s"], restore_gravity(w["t_s"], lin, 10.0)) - 40) <= 1


def test_standing_without_gravity_gives_no_step_and_no_doubt(rng):
    t = np.arange(0.0, 30.0, 0.02)
    lin = rng.normal(0.0, 0.03, (t.size, 3))
    pre = preprocess(t, restore_gravity(t, lin, 10.0))
    steps = detect_steps(pre)
    assert len(steps) == 0
    chk = check_counts(cadence_track(pre.t_s, pre.norm, pre.fs_hz, pre.piece), np.zeros(0),
                       [("recording", "all", 0.0, 30.0, 0)]).iloc[0]
    assert not chk.flagged
    assert np.allclose(np.median(pre.norm), G0, rtol=0.01)


def _gravity_free_run(tmp_path, t, lin, true_steps=None):
    """Run the pipeline on one gravity-free CSV; returns (status, error, warnings, steps or None)."""
    import duckdb

    from pipeline import run as runmod

    data = tmp_path / "data"
    write_csv(data / "lin.csv", ["t_s", "ax", "ay", "az"],
              [[f"{a:.4f}", f"{b:.5f}", f"{c:.5f}", f"{d:.5f}"] for a, b, c, d in zip(t, *lin.T, strict=True)])
    row = recording_row("lin", "lin.csv", gyro_columns="", gyro_unit="")
    if true_steps is not None:
        row["true_steps"] = str(true_steps)
    write_manifest(data, [row])
    runmod.run_pipeline(data, tmp_path / "out", progress=False)
    with duckdb.connect(str(tmp_path / "out" / "results.duckdb"), read_only=True) as con:
        status, gf, error, warnings = con.execute(
            "select status, gravity_free, error, warnings from recordings").fetchone()
        n = con.execute("select count(*) from steps").fetchone()[0] if status == "ok" else None
    assert gf or status == "failed"
    return status, error or "", warnings or "", n


@pytest.mark.slow
def test_the_pipeline_counts_a_gravity_free_walk_and_says_how(tmp_path):
    w = synthetic_walk(n_steps=40, step_freq_hz=1.8, fs_hz=50.0, noise_std=0.05, seed=5, tilt_rad=(0.5, 0.2),
                       forward_ratio=0.4)
    status, error, warnings, n = _gravity_free_run(tmp_path, w["t_s"], _without_gravity(w), 40)
    assert status == "ok", error
    assert abs(n - 40) <= 1
    assert "g was put back along the axis of largest acceleration variance" in warnings


# ----------------------------------------------------------------- real recordings


def _remove_gravity(t, acc):
    """acc − its 0.3 Hz zero-phase low-pass: a gravity-free export made from a with-gravity one, m/s²."""
    from scipy import signal as sps

    fs = 1.0 / float(np.median(np.diff(t)))
    sos = sps.butter(2, 0.3, fs=fs, output="sos")
    return acc - sps.sosfiltfilt(sos, acc, axis=0)


@pytest.mark.slow
def test_ipol_trials_without_gravity_count_close_to_the_footsteps():
    import json

    root = shared_set("ipol-gait") / "GaitData"
    errors = []
    for name in ("1-1", "2-3", "5-2", "8-4", "11-6"):  # one trial each of five subjects
        d = pd.read_csv(root / f"{name}_lb.txt", sep="\t", skiprows=1)
        t = d["PacketCounter"].to_numpy(float) / 100.0
        keep = np.concatenate([[True], np.diff(t) > 0])
        t, acc = t[keep], d[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy(float)[keep]
        meta = json.loads((root / f"{name}.json").read_text())
        b0, b1 = (x / 100.0 for x in meta["TrialBoundaries"])
        true = sum(b0 <= e[0] / 100.0 < b1 for e in meta["LeftFootEvents"] + meta["RightFootEvents"])
        st = detect_steps(preprocess(t, restore_gravity(t, _remove_gravity(t, acc), 10.0)))
        n = int(np.count_nonzero((st["t_start_s"] >= b0) & (st["t_start_s"] < b1)))
        errors.append(abs(n - true) / true)
    assert np.mean(errors) < 0.06, errors  # with gravity the detector gets about 3 % on IPOL


@pytest.mark.slow
def test_a_real_gravity_free_phone_walk_is_refused_with_what_to_export(tmp_path):
    # the trundle-wheel walk's m_acc_* columns (Android linear acceleration, phone in the hand
    # pushing the wheel): the axis of largest variance is not the vertical there, the count on it
    # disagrees with its cadence, and the recording is refused instead of reporting a wrong count
    f = shared_set("trundlewheel") / "fast_speed_2_conditioned_2.csv"
    d = pd.read_csv(f, sep=";")
    t, idx = np.unique(d["time"].to_numpy(float) * 1e-3, return_index=True)
    cut = t < t[0] + 240.0  # four minutes are enough
    lin = d[["m_acc_x", "m_acc_y", "m_acc_z"]].to_numpy(float)[idx][cut]
    status, error, _, _ = _gravity_free_run(tmp_path, t[cut] - t[0], lin)
    assert status == "failed"
    assert "acceleration without gravity" in error and "Acceleration (with g)" in error
    assert "TYPE_ACCELEROMETER" in error


def test_a_static_gravity_free_log_keeps_its_own_samples_for_allan(rng):
    # g is put back only for the walking stages: the Allan analysis of a still, gravity-free log
    # must see the input noise, not a g along a direction that wanders with the noise
    from pipeline.config import load_config
    from pipeline.ingest import IngestResult
    from pipeline.manifest import RecordingSpec
    from pipeline.recording import process_recording
    from pipeline.signal.allan import characterise

    fs = 50.0
    t = np.arange(0.0, 600.0, 1 / fs)
    lin = rng.normal(0.0, 0.02, (t.size, 3))
    gyro = rng.normal(0.0, 0.001, (t.size, 3))
    info = IngestResult(n_samples=t.size, duration_s=float(t[-1]), t_first_s=0.0, fs_hz=fs, fs_nominal_hz=None,
                        has_gyro=True, median_norm_ms2=0.03, n_gaps=0, missing_fraction=0.0, warnings=[],
                        gravity_free=True)
    spec = RecordingSpec(recording_id="s", path="s.csv", row=2, time_column="t", time_unit="s",
                         acc_columns=("ax", "ay", "az"), gyro_columns=("gx", "gy", "gz"), purpose="static")
    cfg = load_config(None)
    tables, _ = process_recording(t, lin, gyro, fs, spec, cfg, ingest=info)
    expected, _ = characterise(fs, lin, gyro, cfg.allan)
    got = tables["allan"]
    acc_rows = got["sensor"] == "acc"
    np.testing.assert_allclose(got.loc[acc_rows, "adev"].to_numpy(float),
                               expected.loc[expected["sensor"] == "acc", "adev"].to_numpy(float), rtol=1e-12)
