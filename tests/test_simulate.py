"""Tests of pipeline.simulate: Tables 2-4 within 5 % of the chapter's printed values, IMU model, MC."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.db import create_from_frame
from pipeline.grades import DEG_H_TO_RAD_S, GRADES, PRINTED_TABLE2, PRINTED_TABLE3, PRINTED_TABLE4
from pipeline.simulate import (
    ImuErrors,
    SimulationParams,
    budget_from_noise_terms,
    fig3_realisations,
    imu_errors_from_grade,
    monte_carlo_budget,
    simulate_imu,
    table2_accel_scale_effect,
    table2_by_pattern,
    table3_gyro_bias_effect,
    table4_gyro_scale_effect,
)


def test_table2_within_5pct_of_printed():
    df = table2_accel_scale_effect()
    assert list(df.columns) == ["function", "q", "step_length_error_pct"]
    assert len(df) == 4
    for q, v in zip(df["q"], df["step_length_error_pct"], strict=True):
        printed = next(p for k, p in PRINTED_TABLE2.items() if abs(k - q) < 1e-9)
        assert v == pytest.approx(printed, rel=0.05)


def test_table2_by_pattern_frequency_immune_variance_doubled():
    df = table2_by_pattern()
    raw = df[df["q"] == 1.0].set_index("pattern")["step_length_error_pct"]
    assert raw["p1"] == pytest.approx(0.0, abs=1e-9)  # step frequency ignores the scale factor
    assert raw["p2"] == pytest.approx(2.01, rel=0.01)  # a variance scales with (1.01)^2
    assert raw["p5"] == pytest.approx(1.0, rel=0.01)


@pytest.mark.slow
def test_table3_within_5pct_of_printed():
    df = table3_gyro_bias_effect()
    assert list(df.columns) == ["grade", "bias_instability_deg_h", "time_to_2pct_s", "time_to_3pct_s", "time_to_3deg_s"]
    assert list(df["grade"]) == ["navigation", "tactical", "consumer"]
    for row in df.itertuples():
        for got, printed in zip((row.time_to_2pct_s, row.time_to_3pct_s, row.time_to_3deg_s), PRINTED_TABLE3[row.grade], strict=True):
            assert got == pytest.approx(printed, rel=0.05), (row.grade, got, printed)


def test_table4_within_5pct_of_printed():
    df = table4_gyro_scale_effect()
    assert list(df.columns) == ["grade", "scale_factor_error_pct", "heading_error_deg", "relative_position_error_pct"]
    for row in df.itertuples():
        h, r = PRINTED_TABLE4[row.grade]
        assert row.heading_error_deg == pytest.approx(h, rel=0.05)
        assert row.relative_position_error_pct == pytest.approx(r, rel=0.05)


def test_table4_turn_direction_and_error_growth_with_scale_factor():
    # a larger scale factor gives a proportionally larger heading error (eq. 17 with (1+s)ω)
    p = SimulationParams(table4_walk_s=10.0)
    df = table4_gyro_scale_effect(p)
    h = df.set_index("grade")["heading_error_deg"]
    assert h["consumer"] / h["tactical"] == pytest.approx(1.0 / 0.015, rel=1e-3)


def test_simulate_imu_applies_scale_bias_coupling_and_noise():
    rng = np.random.default_rng(1)
    n, fs = 20_000, 100.0
    f = np.tile([0.0, 0.0, 9.80665], (n, 1))
    w = np.tile([0.0, 0.0, 1.0], (n, 1))
    err = ImuErrors(gyro_scale_factor=(0.0, 0.0, 0.01), gyro_bias_rad_s=(0.1, 0.0, 0.0),
                    gyro_cross_coupling=(0, 0, 0.002, 0, 0, 0, 0, 0, 0),
                    gyro_g_sensitivity_rad_s_per_ms2=(0, 0, 0, 0, 0, 1e-3, 0, 0, 0))
    _, g = simulate_imu(f, w, fs, err)
    np.testing.assert_allclose(g[:, 2], 1.01)
    np.testing.assert_allclose(g[:, 0], 0.1 + 0.002)
    np.testing.assert_allclose(g[:, 1], 9.80665e-3)
    # ARW: the integrated white noise grows as N·sqrt(t)
    arw = 1e-3
    ang = [np.cumsum(simulate_imu(f[:1000], 0 * w[:1000], fs, ImuErrors(gyro_arw_rad_sqrt_s=arw), rng)[1][:, 0])[-1] / fs
           for _ in range(400)]
    assert np.std(ang) == pytest.approx(arw * np.sqrt(10.0), rel=0.12)
    # grade presets: nominal uses Table 1 values, draws are reproducible with the seed
    e = imu_errors_from_grade(GRADES["consumer"], nominal=True)
    assert e.gyro_scale_factor[2] == pytest.approx(0.01)
    assert e.gyro_bias_instability_rad_s == pytest.approx(25 * DEG_H_TO_RAD_S)
    a = imu_errors_from_grade(GRADES["tactical"], np.random.default_rng(4))
    b = imu_errors_from_grade(GRADES["tactical"], np.random.default_rng(4))
    assert a == b
    with pytest.raises(ValueError):
        imu_errors_from_grade(GRADES["tactical"])


def test_monte_carlo_reproducible_and_ordered_by_grade():
    p = SimulationParams(mc_gyro_rate_hz=4.0)
    a = monte_carlo_budget("consumer", 30, seed=5, durations_s=(60, 300), params=p)
    b = monte_carlo_budget("consumer", 30, seed=5, durations_s=(60, 300), params=p)
    assert a.equals(b)
    c = monte_carlo_budget("consumer", 30, seed=6, durations_s=(60, 300), params=p)
    assert not a.equals(c)
    t = monte_carlo_budget("tactical", 30, seed=5, durations_s=(60, 300), params=p)
    assert (a["median_position_error_m"] > 10 * t["median_position_error_m"]).all()
    assert (a["p95_position_error_m"] >= a["median_position_error_m"]).all()
    assert a["median_position_error_m"].iloc[1] > a["median_position_error_m"].iloc[0]
    n = budget_from_noise_terms(1e-4, 2e-5, float("nan"), 0.0, 20, 1, (60,), p, source="rec")
    assert n["source"].item() == "rec" and n["median_position_error_m"].item() > 0
    with pytest.raises(ValueError):
        budget_from_noise_terms(0.0, 0.0, 0.0)


def _budget_one_run_at_a_time(terms, n_runs, seed, durations, p, sf=0.0, precal=0.0):
    """The Monte Carlo budget's errors as computed before the runs were batched (an oracle): each
    run through simulate_imu's full three-axis model, then eq. 17-19."""
    from pipeline.signal.heading import integrate_heading, propagate, step_mean_heading
    from pipeline.simulate import _budget_walk, _level_static_acc

    arw, bias, rrw = terms
    rng = np.random.default_rng(seed)
    t, omega, ts, te = _budget_walk(float(max(durations)), p)
    psi_true = step_mean_heading(t, integrate_heading(t, omega, 0.0, "rectangle"), ts, te)
    ds = np.full(ts.size, p.step_length_m)
    xt, yt = propagate(ds, psi_true)
    k = np.clip(np.round(np.asarray(durations) * p.step_rate_hz).astype(int) - 1, 0, ts.size - 1)
    true_gyro = np.zeros((t.size, 3))
    true_gyro[:, 2] = omega
    pos = []
    for _ in range(n_runs):
        err = ImuErrors(gyro_bias_rad_s=(0.0, 0.0, bias * rng.standard_normal() + precal * rng.standard_normal()),
                        gyro_scale_factor=(0.0, 0.0, sf * rng.standard_normal()), gyro_arw_rad_sqrt_s=arw,
                        gyro_bias_instability_rad_s=bias, gyro_bias_correlation_time_s=p.mc_gm_correlation_time_s,
                        gyro_rate_random_walk_rad_s_sqrt_s=rrw)
        _, gyro = simulate_imu(_level_static_acc(t.size), true_gyro, p.mc_gyro_rate_hz, err, rng)
        psi = step_mean_heading(t, integrate_heading(t, gyro[:, 2], 0.0, "rectangle"), ts, te)
        x, y = propagate(ds, psi)
        pos.append(np.hypot(x[k] - xt[k], y[k] - yt[k]))
    return np.median(pos, axis=0), np.percentile(pos, 95, axis=0)


@pytest.mark.parametrize("terms, sf", [((1e-4, 2e-5, 1e-6), 0.0), ((1e-4, 2e-5, 0.0), 0.01), ((0.0, 3e-5, 0.0), 0.0),
                                       ((2e-4, 0.0, 2e-6), 0.0)])
def test_batched_budget_is_the_run_by_run_one(terms, sf):
    # 21 runs: more than one batch (MC_BATCH_RUNS) and a partial one; the same draws in the same order
    p = SimulationParams()
    got = budget_from_noise_terms(*terms, sf, 21, 4, (60.0, 300.0), p)
    med, p95 = _budget_one_run_at_a_time(terms, 21, 4, (60.0, 300.0), p, sf=sf)
    np.testing.assert_array_equal(got["median_position_error_m"], med)
    np.testing.assert_array_equal(got["p95_position_error_m"], p95)


def test_budget_walk_is_an_open_path_unless_laps_are_asked_for():
    """N1: the budget walked a closed 45 m square (always left), so its error per distance walked fell
    with time (consumer 0.7 % after 30 min with a 35° heading error, against Table 3's 2 % after
    5.5 min). The default serpentine path is open; its consumer error grows with time."""
    from pipeline.signal.heading import integrate_heading, propagate, step_mean_heading
    from pipeline.simulate import _budget_walk

    def end_distance(pattern: str) -> float:
        p = SimulationParams(mc_turn_pattern=pattern)
        t, omega, ts, te = _budget_walk(1800.0, p)
        x, y = propagate(np.full(ts.size, p.step_length_m), step_mean_heading(t, integrate_heading(t, omega, 0.0, "rectangle"), ts, te))
        return float(np.hypot(x[-1], y[-1]))

    assert end_distance("laps") < 50.0  # back near the start of a 22.5 m square
    assert end_distance("serpentine") > 600.0 and end_distance("zigzag") > 1000.0  # of 2700 m walked
    rel = monte_carlo_budget("consumer", n_runs=40, seed=2)["median_relative_error_pct"].to_numpy()
    assert rel[0] < rel[1] < rel[2] and rel[2] > 2.0  # Table 3: consumer passes 2 % within 5.5 min straight
    assert "open serpentine path" in monte_carlo_budget("tactical", n_runs=2)["walk_path"].iloc[0]
    with pytest.raises(ValueError, match="mc_turn_pattern must be one of serpentine, zigzag, laps"):
        SimulationParams(mc_turn_pattern="square")


def test_fig3_same_driving_noise():
    df = fig3_realisations(500, 300.0, seed=1)
    np.testing.assert_allclose(df["random_walk"], np.cumsum(df["white_noise"]))
    assert df["random_walk"].abs().max() > df["white_noise"].abs().max()


@pytest.mark.slow
def test_report_pages_render_with_and_without_tables(tmp_path):
    import duckdb
    import pandas as pd

    from pipeline.report import pdr
    from pipeline.report import simulate as rs

    con = duckdb.connect()
    text = rs.render(con, tmp_path)  # no tables: "no data" sentences, never a crash
    assert "No Table 2 data" in text and "No Fig. 3 data" in text
    assert not (tmp_path / "figures" / "sim_fig3_error_models.png").exists()
    create_from_frame(con, "fig3_series", fig3_realisations(200, 50.0, seed=1))
    rs.render(con, tmp_path)  # the figure is drawn from the table
    assert (tmp_path / "figures" / "sim_fig3_error_models.png").exists()
    assert "No tracks" in pdr.render(con, tmp_path)
    t4 = table4_gyro_scale_effect(SimulationParams(table4_walk_s=5.0))
    create_from_frame(con, "table4_gyro_scale_effect", t4)
    assert "| consumer | 1 | 1.8 | 1.8 |" in rs.render(con, tmp_path)
    tr = pd.DataFrame({"recording_id": ["a|b"] * 4, "step_index": range(4), "t_s": [0.5, 1, 1.5, 2.0],
                       "heading_rad": [0, 0, np.pi, np.pi], "step_length_m": [1.0] * 4,
                       "x_m": [1.0, 2, 1, 0], "y_m": [0.0] * 4})
    cl = pd.DataFrame({"recording_id": ["a|b", "c"], "segment_id": ["all", "all"], "n_steps": [4, 4],
                       "walked_distance_m": [4.0, 4.0], "pdr_distance_m": [4.0, 4.0], "returns_to_start": [True, False],
                       "closure_m": [0.0, None], "closure_rel": [0.0, None], "turn_deg": [180.0, None],
                       "reason": [None, "the walk does not return to its start"]})
    create_from_frame(con, "trajectory", tr)
    create_from_frame(con, "closure", cl)  # first/last_step_index NULL (not given)
    md = pdr.render(con, tmp_path)
    assert "a\\|b" in md and "median closure error **0.00 %**" in md
    con.execute("update closure set first_step_index = 10, last_step_index = 12")  # steps not in trajectory
    assert "median closure error **0.00 %**" in pdr.render(con, tmp_path)
    con.execute("alter table closure drop column first_step_index")  # an earlier version's database
    assert "median closure error **0.00 %**" in pdr.render(con, tmp_path)
    # the walk that does not come back is listed with its reason, not scored
    assert "Walks that return to their start: **1**" in md and "| c | all | 4 | 4 | 4 | the walk does not return" in md
    assert (tmp_path / "figures" / "pdr_tracks_1.png").exists()


def test_a_measured_budget_shows_the_grade_allan_md_gives_its_gyro_axis():
    """newuser5 N16: the budget implied by measured noise terms showed grade "–" for the ADIS units,
    which allan.md grades "below consumer"."""
    import duckdb

    from pipeline.report.simulate import _budget

    con = duckdb.connect()
    con.execute("create table noise_budget as select * from (values ('adis', 'z', 'adis', null::varchar, 60.0, "
                "'a walk'), ('adis', 'x', 'adis', null, 60.0, 'a walk')) t(recording_id, gyro_axis, source, grade, "
                "duration_s, walk_path)")
    con.execute("create table noise_parameters as select * from (values ('adis', 'gyro', 'z', 'below consumer'), "
                "('adis', 'acc', 'x', 'consumer')) t(recording_id, sensor, axis, grade)")
    page = _budget(con)
    assert "| adis | z | adis | below consumer (Allan) | 60 |" in page
    assert "| adis | x | adis | – | 60 |" in page  # no gyro grade for that axis: nothing claimed
