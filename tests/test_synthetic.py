"""Tests of pipeline.synthetic: known truth recovered by preprocess + detect_steps + eq. 14."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from step_length_oracle import estimate_distance, fit_K, relative_error, step_sums

from pipeline.signal.preprocess import preprocess
from pipeline.signal.steps import detect_steps, match_events
from pipeline.synthetic import synthetic_walk, write_walks_folder


def test_clean_walk_truth_is_consistent():
    w = synthetic_walk(n_steps=10, step_freq_hz=2.0, step_lengths_m=0.8, fs_hz=100.0, model_K=0.5, model_q=0.5)
    assert w["true_steps"] == 10
    assert w["walked_distance_m"] == pytest.approx(8.0)
    assert w["step_amplitudes_ms2"] == pytest.approx((0.8 / 0.5) ** 2)  # Δs = K·A^q, eq. 13
    assert np.diff(w["step_starts_s"]) == pytest.approx(0.5)
    # standing: the norm equals g; no rotation without a turn
    still = w["t_s"] < w["walk_start_s"]
    assert np.linalg.norm(w["acc"][still], axis=1) == pytest.approx(9.80665)
    assert np.abs(w["gyro"]).max() == 0.0


def test_turn_integrates_to_the_heading_change():
    w = synthetic_walk(n_steps=30, turn_deg=180.0, tilt_rad=(0.1, 0.2))
    dt = np.diff(w["t_s"]).mean()
    # the gyro measures the yaw rate in the tilted body frame: its norm integrates to π
    assert np.sum(np.linalg.norm(w["gyro"], axis=1)) * dt == pytest.approx(np.pi, rel=1e-3)
    assert w["heading_rad"][-1] == pytest.approx(np.pi, rel=1e-3)


def _walks(noise_std, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i, L in enumerate((0.55, 0.65, 0.75, 0.85)):
        lengths = L * (1 + 0.02 * rng.standard_normal(36))
        out.append(synthetic_walk(n_steps=36, step_freq_hz=1.3 + (L - 0.5), step_lengths_m=lengths, fs_hz=100.0,
                                  noise_std=noise_std, seed=seed + i, model_K=0.5, model_q=0.25,
                                  tilt_rad=(0.1 * i, -0.05 * i), turn_deg=180.0 * (i % 2)))
    return out


def _fit(walks):
    sums, dist, counts = [], [], []
    for w in walks:
        st = detect_steps(preprocess(w["t_s"], w["acc"], w["gyro"]))
        counts.append((len(st), w["true_steps"]))
        sums.append(step_sums(st, "p5", 0.25))
        dist.append(w["walked_distance_m"])
    K = fit_K(sums, dist)
    return K, relative_error(estimate_distance(K, sums), dist), counts


def test_clean_walks_exact_counts_and_K():
    K, err, counts = _fit(_walks(noise_std=0.0))
    assert all(d == t for d, t in counts), counts
    # patterns come from the 5 Hz pattern band, which passes the 1.35–1.65 Hz step waveform
    # unattenuated (|H|² > 0.999): K = 0.5 within 0.5 %
    assert K == pytest.approx(0.5, rel=0.005)
    assert err < 0.003


@pytest.mark.parametrize(
    "freq,length,forward,scale,fs",
    [(1.3, 0.55, 0.25, 1.0, 100.0), (1.6, 0.7, 0.5, 1.05, 200.0), (2.2, 0.85, 0.25, 0.97, 50.0),
     (1.8, 0.7, 0.0, 1.0, 400.0), (2.6, 0.9, 0.25, 1.0, 100.0)],
)
def test_clean_phone_like_walks_exact_counts(freq, length, forward, scale, fs):
    # jittered stamps (±30 % of the interval), sensor scale error, tilt, a turn: every step found
    rng = np.random.default_rng(3)
    w = synthetic_walk(n_steps=50, step_freq_hz=freq, step_lengths_m=length, fs_hz=fs, forward_ratio=forward,
                       acc_scale=scale, tilt_rad=(0.3, -0.2), turn_deg=90.0)
    t = w["t_s"] + rng.uniform(-0.3, 0.3, w["t_s"].size) / fs
    st = detect_steps(preprocess(t, w["acc"], w["gyro"]))
    assert len(st) == 50
    m = match_events(st["t_start_s"], w["step_starts_s"], 0.1)
    assert m["precision"] == 1.0 and m["recall"] == 1.0
    # p5 tracks the amplitude (approximately when there is a forward component and a scale error)
    ratio = 0.5 * step_sums(st, "p5", 0.25) / w["walked_distance_m"]
    assert ratio == pytest.approx(1.0, abs=0.02 + abs(scale - 1.0) * 0.25)


def test_noise_degrades_gracefully():
    K, err, counts = _fit(_walks(noise_std=0.3, seed=7))
    assert all(abs(d - t) <= 1 for d, t in counts), counts
    assert K == pytest.approx(0.5, rel=0.05)
    assert err < 0.03


def test_write_walks_folder(tmp_path):
    out = write_walks_folder(tmp_path / "synth", n_walks=3, seed=1, n_subjects=2)
    rec = pd.read_csv(tmp_path / "synth" / "recordings.csv")
    seg = pd.read_csv(tmp_path / "synth" / "segments.csv")
    ev = pd.read_csv(tmp_path / "synth" / "events.csv")
    assert list(rec.columns[:8]) == ["recording_id", "path", "time_column", "time_unit", "acc_columns", "acc_unit",
                                     "gyro_columns", "gyro_unit"]
    assert rec.recording_id.is_unique and len(rec) == 3
    assert set(rec.calibration_group) == {"synth1", "synth2"}
    assert (rec.purpose == "walk").all() and (rec.activity == "walking").all()
    assert len(seg) == 9 and set(seg.label) == {"stationary", "walking"}
    assert ev.groupby("recording_id").size().to_dict() == rec.set_index("recording_id").true_steps.to_dict()
    for r in rec.itertuples():
        df = pd.read_csv(tmp_path / "synth" / r.path)
        assert list(df.columns) == ["t_s", "ax", "ay", "az", "gx", "gy", "gz"]
        st = detect_steps(preprocess(df.t_s.to_numpy(), df[["ax", "ay", "az"]].to_numpy(), df[["gx", "gy", "gz"]].to_numpy()))
        m = match_events(st.t_start_s, ev[ev.recording_id == r.recording_id].t_s, 0.1)
        assert m["recall"] == 1.0 and m["precision"] == 1.0
    assert out["events"].shape[0] == len(ev)


def test_bad_arguments_raise():
    with pytest.raises(ValueError):
        synthetic_walk(n_steps=0)
    with pytest.raises(ValueError):
        synthetic_walk(step_lengths_m=3.0)  # amplitude above 2 g
    with pytest.raises(ValueError):
        write_walks_folder("/tmp/unused", n_walks=0)


def test_session_truth_and_bad_bouts():
    from pipeline.synthetic import BOUT_GAITS, synthetic_session

    s = synthetic_session([("stationary", 2.0), ("walking", 10), ("running", 8), ("stationary", 1.5)], fs_hz=50.0)
    b = s["bouts"]
    assert b["mode"].tolist() == ["stationary", "walking", "running", "stationary"]
    assert np.allclose(b["start_s"].to_numpy()[1:], b["end_s"].to_numpy()[:-1])  # bouts are contiguous
    assert np.all(np.diff(s["t_s"]) > 0)
    assert s["step_starts_s"].size == 18 and list(s["step_modes"]).count("running") == 8
    walk = b.iloc[1]
    assert walk.end_s - walk.start_s == pytest.approx(10 / BOUT_GAITS["walking"][0], rel=0.05)
    with pytest.raises(ValueError):
        synthetic_session([("swimming", 3)])
    with pytest.raises(ValueError):
        synthetic_session([])


@pytest.mark.slow
def test_unlabelled_session_feeds_only_its_walking_to_pdr(tmp_path):
    """4.4 end to end: the classifier, trained on the labelled walks, runs and standing, finds the
    walking bouts of an unlabelled session; its running steps are detected but left out of PDR."""
    import duckdb
    from typer.testing import CliRunner

    from pipeline.cli import app

    data = tmp_path / "synth"
    truth = write_walks_folder(data, n_walks=4, seed=5, n_subjects=1, fs_hz=50.0, n_runs=2, n_sessions=1)
    (rid, bouts), = truth["sessions"].items()
    res = CliRunner().invoke(app, ["run", str(data), "--out", str(tmp_path / "out"), "-q"])
    assert res.exit_code == 0, res.output
    con = duckdb.connect(str(tmp_path / "out" / "results.duckdb"), read_only=True)
    n_all = con.execute("select count(*) from steps where recording_id = ?", [rid]).fetchall()[0][0]
    used = con.execute("select (t_start_s + t_end_s) / 2, mode_source from pdr_steps where recording_id = ?",
                       [rid]).fetchall()
    track = con.execute("select sum(step_length_m) from trajectory where recording_id = ?", [rid]).fetchall()[0][0]
    modes = con.execute("select distinct label from motion_intervals where recording_id = ?", [rid]).fetchall()
    con.close()
    walking = bouts[bouts["mode"] == "walking"]
    n_walk, n_run = int(walking["n_steps"].sum()), int(bouts.loc[bouts["mode"] == "running", "n_steps"].sum())
    assert {m for (m,) in modes} >= {"walking", "running", "stationary"}
    assert abs(n_all - (n_walk + n_run)) <= 2          # every step is detected ...
    assert abs(len(used) - n_walk) <= 2                # ... but only the walking ones feed PDR
    assert {s for _, s in used} == {"classifier"}
    run_bout = bouts[bouts["mode"] == "running"].iloc[0]
    assert sum(run_bout.start_s + 0.5 <= m < run_bout.end_s - 0.5 for m, _ in used) == 0
    # the track is as long as the walking, not the walking plus the running
    assert track == pytest.approx(float(walking["distance_m"].sum()), rel=0.05)
    page = (tmp_path / "out" / "steps.md").read_text()
    assert "Walking in recordings without labels" in page and f"walking_{rid}.png" in page
