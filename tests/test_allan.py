"""Tests of pipeline.signal.allan (chapter Sect. 2.1.2 eq. 1, Sect. 2.2 Table 1) and pipeline.grades."""
from __future__ import annotations

import math
import os

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT, shared_set

from pipeline.db import create_from_frame
from pipeline.errors import DataError
from pipeline.grades import BELOW_CONSUMER, DEG_H_TO_RAD_S, DEG_SQRT_H_TO_RAD_SQRT_S, G0_M_S2, GRADES
from pipeline.report import allan as RA
from pipeline.signal import allan as A

allantools = pytest.importorskip("allantools")


# ------------------------------------------------------------------ synthetic noise generators
def flicker_noise(n: int, fs: float, b: float, rng: np.random.Generator) -> np.ndarray:
    """Flicker (1/f) rate noise whose Allan deviation floor is 0.664 * b (spectral shaping).

    One-sided PSD S(f) = h / f with 2 ln2 h = (0.664 b)^2; generated at twice the length and cut
    so the FFT's periodicity does not show.
    """
    h = (0.664 * b) ** 2 / (2.0 * math.log(2.0))
    m = 2 * n
    f = np.fft.rfftfreq(m, 1.0 / fs)
    s = np.zeros_like(f)
    s[1:] = h / f[1:]
    x = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * np.sqrt(s * m * fs / 4.0)
    return np.fft.irfft(x, m)[:n]


def white_noise(n: int, fs: float, density: float, rng: np.random.Generator) -> np.ndarray:
    """White rate noise of density N [u/sqrt(Hz)]: sigma(tau) = N / sqrt(tau)."""
    return density * math.sqrt(fs) * rng.standard_normal(n)


def rate_random_walk(n: int, fs: float, k: float, rng: np.random.Generator) -> np.ndarray:
    """Rate random walk (eq. 4) with sigma(tau) = K sqrt(tau / 3)."""
    return np.cumsum(k / math.sqrt(fs) * rng.standard_normal(n))


# ------------------------------------------------------------------ eq. 1 by hand
def test_eq1_hand_worked_value():
    # y = 1, 3, 2, 6, 4, 4 at 1 Hz, tau = 2 s: bins (1,3) (2,6) (4,4) -> means 2, 4, 4;
    # eq. 1: 1 / (2 (3 - 1)) * ((4 - 2)^2 + (4 - 4)^2) = 4 / 4 = 1 -> adev = 1
    y = np.array([1.0, 3.0, 2.0, 6.0, 4.0, 4.0])
    taus, dev, lo, hi, n = A.adev(y, rate=1.0, taus=[2.0], overlapping=False)
    assert taus.tolist() == [2.0]
    assert dev[0] == pytest.approx(1.0, rel=1e-14)
    assert n.tolist() == [2]
    assert lo[0] < dev[0] < hi[0]
    # tau = 1 s: differences 2, -1, 4, -2, 0 -> sum of squares 25 / (2 * 5) = 2.5
    _, dev1, _, _, n1 = A.adev(y, rate=1.0, taus=[1.0], overlapping=False)
    assert dev1[0] == pytest.approx(math.sqrt(2.5), rel=1e-14)
    assert n1.tolist() == [5]
    # overlapping, tau = 2 s: cluster means at starts 0..2 are 2, 2.5, 4, 5, 4 ->
    # differences (mean[i+2] - mean[i]) = 2, 2.5, 0 -> (4 + 6.25 + 0) / (2 * 3)
    _, devo, _, _, no = A.adev(y, rate=1.0, taus=[2.0], overlapping=True)
    assert devo[0] == pytest.approx(math.sqrt(10.25 / 6.0), rel=1e-14)
    assert no.tolist() == [3]


# ------------------------------------------------------------------ agreement with allantools
@pytest.mark.parametrize("taus", ["octave", "decade", "all", np.array([0.05, 0.1, 0.11, 0.3, 1.7, 2.0, 5.0, 1e9])])
@pytest.mark.parametrize("overlapping", [True, False])
def test_matches_allantools_synthetic(taus, overlapping):
    rng = np.random.default_rng(7)
    n = 3001 if isinstance(taus, str) and taus == "all" else 40_000
    # large offset + white + random walk + flicker: the mean removal and cumsum round-off matter
    y = (9.81 + white_noise(n, 20.0, 1e-3, rng) + rate_random_walk(n, 20.0, 1e-4, rng)
         + flicker_noise(n, 20.0, 1e-4, rng))
    ours = A.adev(y, rate=20.0, taus=taus, overlapping=overlapping)
    fn = allantools.oadev if overlapping else allantools.adev
    ref = fn(y, rate=20.0, data_type="freq", taus=taus)
    np.testing.assert_array_equal(ours[0], ref[0])
    np.testing.assert_array_equal(ours[4], ref[3])
    np.testing.assert_allclose(ours[1], ref[1], rtol=1e-9, atol=0)


@pytest.mark.realdata
def test_matches_allantools_adis_slice():
    path = shared_set("adis16405-static")
    f = sorted(path.glob("adis_16405_imu*_100Hz.csv.gz"))[0]
    df = pd.read_csv(f, nrows=200_000)
    for col, scale in (("gyro_z_dps", math.pi / 180.0), ("acc_z_g", G0_M_S2)):
        y = df[col].to_numpy(float) * scale
        for overlapping, fn in ((True, allantools.oadev), (False, allantools.adev)):
            t, d, lo, hi, n = A.adev(y, rate=100.0, taus="octave", overlapping=overlapping)
            rt, rd, _, rn = fn(y, rate=100.0, data_type="freq", taus="octave")
            np.testing.assert_array_equal(t, rt)
            np.testing.assert_array_equal(n, rn)
            np.testing.assert_allclose(d, rd, rtol=1e-9, atol=0)
            assert np.all(lo <= d) and np.all(d <= hi)


def test_tau_rounding_like_allantools():
    m = A.tau_factors(1000, 100.0, [0.014, 0.016, 0.02, 0.02, 0.0001, 20.0, 5.0])
    # 0.014 s -> m = 1, 0.016 and 0.02 -> 2 (duplicates dropped), 0.0001 -> 0 and 20 s -> 2000 dropped
    assert m.tolist() == [1, 2, 500]


# ------------------------------------------------------------------ EDF and confidence intervals
@pytest.mark.parametrize("alpha", [2, 1, 0, -1, -2])
@pytest.mark.parametrize("m,n", [(1, 1000), (8, 1000), (64, 100_000), (300, 2000), (4096, 100_000)])
@pytest.mark.parametrize("overlapping", [True, False])
def test_edf_matches_published_algorithm(alpha, m, n, overlapping):
    from allantools import ci

    ours = A.edf_greenhall(alpha, m, n, overlapping)
    if alpha <= 0 and 3 * m <= 100:
        pytest.skip("F' = inf for rate data where Greenhall takes F' = m: see test_edf_white_noise_exact")
    try:
        ref = ci.edf_greenhall(alpha, 2, m, n + 1, overlapping=overlapping)
    except NotImplementedError:
        pytest.skip("allantools does not implement this case")
    assert ours == pytest.approx(max(ref, 1.0), rel=1e-9)


@pytest.mark.parametrize("m,n", [(1, 1000), (4, 16384), (8, 1000), (33, 100_000), (64, 100_000)])
def test_edf_white_noise_exact(m, n):
    # white rate noise, where the EDF is known in closed form:
    # overlapping: NIST SP1065 Sect. 5.2.3 (Howe, Allan & Barnes), N phase points,
    #   edf = (3 (N - 1) / (2 m) - 2 (N - 2) / N) * 4 m^2 / (4 m^2 + 5);
    # non-overlapping: K = floor(n / m) i.i.d. cluster means, sigma^2 a quadratic form z'Az with
    #   A = D'D (D the first difference), edf = (tr A)^2 / tr(A^2) = 4 (K - 1)^2 / (6 K - 8)
    N = n + 1
    sp1065 = (3.0 * (N - 1) / (2.0 * m) - 2.0 * (N - 2) / N) * 4.0 * m**2 / (4.0 * m**2 + 5.0)
    assert A.edf_greenhall(0, m, n, True) == pytest.approx(sp1065, rel=2e-3)
    k = n // m
    assert A.edf_greenhall(0, m, n, False) == pytest.approx(4.0 * (k - 1) ** 2 / (6.0 * k - 8.0), rel=2e-3)


def test_edf_white_noise_close_to_independent_terms():
    # non-overlapping ADEV of white rate noise: N_b - 1 differences with lag-1 correlation -1/2
    # -> EDF a bit below N_b - 1; overlapping gives more EDF than non-overlapping
    e_non = A.edf_greenhall(0, 10, 10_000, overlapping=False)
    e_ov = A.edf_greenhall(0, 10, 10_000, overlapping=True)
    assert 0.5 * 999 < e_non < 999
    assert e_ov > e_non


def test_confidence_interval_coverage_white_noise():
    rng = np.random.default_rng(2024)
    reps, n, m = 300, 2048, 16
    hits_ov = hits_non = 0
    for _ in range(reps):
        y = rng.standard_normal(n)
        true = 1.0 / math.sqrt(m)  # white noise, density 1 at 1 Hz: sigma(tau) = 1 / sqrt(tau)
        _, d, lo, hi, _ = A.adev(y, 1.0, [float(m)], overlapping=True)
        hits_ov += lo[0] <= true <= hi[0]
        _, d, lo, hi, _ = A.adev(y, 1.0, [float(m)], overlapping=False)
        hits_non += lo[0] <= true <= hi[0]
    # nominal 68.3 %; binomial sd with 300 reps is 2.7 %
    assert 0.60 <= hits_ov / reps <= 0.77
    assert 0.60 <= hits_non / reps <= 0.77


@pytest.mark.parametrize("kind", ["random_walk", "flicker"])
def test_confidence_interval_coverage_correlated_noise(kind):
    # the EDF must follow the noise type: with white-noise EDF these intervals would be far too
    # narrow at long tau (random walk) and coverage would collapse
    rng = np.random.default_rng(77)
    reps, n = 150, 4096
    hits, total = 0, 0
    for _ in range(reps):
        if kind == "random_walk":
            y = rate_random_walk(n, 1.0, 1.0, rng)
        else:
            y = flicker_noise(n, 1.0, 1.0 / 0.664, rng)
        t, d, lo, hi, _ = A.adev(y, 1.0, "octave", overlapping=True)
        sel = t >= 16
        true = np.sqrt(t[sel] / 3.0) if kind == "random_walk" else np.ones(int(sel.sum()))
        hits += int(np.sum((lo[sel] <= true) & (true <= hi[sel])))
        total += int(sel.sum())
    # nominal 0.683; with the white-noise EDF forced (noise_alpha=0) this gives 0.59-0.62
    assert 0.63 <= hits / total <= 0.74


def test_confidence_level_parameter_widens_interval():
    rng = np.random.default_rng(5)
    y = rng.standard_normal(5000)
    _, d, lo68, hi68, _ = A.adev(y, 1.0, "octave")
    _, _, lo95, hi95, _ = A.adev(y, 1.0, "octave", confidence=0.95)
    assert np.all(lo95 < lo68) and np.all(hi95 > hi68)


def test_noise_identification_by_lag1():
    rng = np.random.default_rng(11)
    n = 1 << 16
    assert A.noise_id_lag1(rng.standard_normal(n)) == 0  # white rate
    assert A.noise_id_lag1(np.cumsum(rng.standard_normal(n))) == -2  # random walk rate
    assert A.noise_id_lag1(np.diff(rng.standard_normal(n + 1))) == 2  # white phase
    assert A.noise_id_lag1(flicker_noise(n, 1.0, 1.0, rng)) == -1  # flicker


# ------------------------------------------------------------------ noise terms
def test_white_noise_density_recovered():
    rng = np.random.default_rng(1)
    fs, density = 100.0, 2e-3  # rad/s/sqrt(Hz)
    y = 0.3 + white_noise(400_000, fs, density, rng)
    nt = A.noise_terms(A.allan_curve(y, fs))
    assert nt.white_noise == pytest.approx(density, rel=0.05)
    assert nt.fit_white_noise == pytest.approx(density, rel=0.05)
    assert nt.white_noise_lo < density < nt.white_noise_hi * 1.01
    assert not nt.white_noise_bound
    # pure white noise never turns up: the +1/2 slope is missing and K is an upper bound
    assert nt.rate_random_walk_bound
    assert any("rate random walk" in w for w in nt.warnings)


@pytest.mark.slow
def test_white_flicker_random_walk_recovered():
    # regimes: white up to ~2 s, flicker floor 2-64 s, rate random walk after; 2^22 samples at 4 Hz
    rng = np.random.default_rng(20240601)
    fs, n = 4.0, 1 << 22
    fl = 0.01  # flicker ADEV floor = 0.664 B
    N = fl * math.sqrt(2.0)
    B = fl / 0.664
    K = math.sqrt(3.0 * fl**2 / 64.0)
    y = white_noise(n, fs, N, rng) + flicker_noise(n, fs, B, rng) + rate_random_walk(n, fs, K, rng)
    curve = A.allan_curve(y, fs)
    # the power-law model is exact here: no model-error floor in the fit
    nt = A.noise_terms(curve, model_error=0.0)
    assert nt.fit_white_noise == pytest.approx(N, rel=0.05)
    assert nt.fit_bias_instability == pytest.approx(B, rel=0.05)
    assert nt.fit_rate_random_walk == pytest.approx(K, rel=0.05)
    # slope reading: B from the minimum includes white and RRW, so it reads high (not low)
    assert B * 0.98 < nt.bias_instability < B * 1.3
    assert not nt.rate_random_walk_bound and not nt.bias_instability_bound
    assert nt.fit_rel_rms_residual < 0.1


def test_slope_readings_in_clean_regimes():
    rng = np.random.default_rng(99)
    fs, n = 10.0, 1 << 20
    # flicker floor far above white and RRW: min / 0.664 reads B
    B = 1e-3
    y = white_noise(n, fs, 2e-4, rng) + flicker_noise(n, fs, B, rng)
    nt = A.noise_terms(A.allan_curve(y, fs))
    assert nt.bias_instability == pytest.approx(B, rel=0.05)
    # random walk dominating early: +1/2 line read at tau = 3 s gives K
    K = 1e-3
    y = white_noise(n, fs, 1e-3, rng) + rate_random_walk(n, fs, K, rng)
    nt = A.noise_terms(A.allan_curve(y, fs))
    assert nt.rate_random_walk == pytest.approx(K, rel=0.05)
    assert not nt.rate_random_walk_bound
    assert nt.white_noise == pytest.approx(1e-3, rel=0.05)


def test_short_record_warns_and_bounds():
    rng = np.random.default_rng(3)
    # flicker only, 2000 samples: no white region, no +1/2 region
    y = flicker_noise(2000, 1.0, 1.0, rng)
    nt = A.noise_terms(A.allan_curve(y, 1.0))
    assert nt.white_noise_bound or any("white noise" in w for w in nt.warnings)
    assert nt.rate_random_walk_bound
    assert nt.required_record_length_s > 0


def test_required_record_length_grows_with_accuracy():
    t10 = A.required_record_length_s(100.0, 100.0, 0.10)
    t05 = A.required_record_length_s(100.0, 100.0, 0.05)
    assert t05 > 3.5 * t10  # ~ 1 / accuracy^2
    # at that length the flicker-noise interval half-width is at most the target
    n = int(round(t10 * 100.0))
    e = A.edf_greenhall(-1, 10_000, n, True)
    lo, hi = A.chi2_interval(np.array([1.0]), np.array([e]))
    assert (hi[0] - lo[0]) / 2 <= 0.10 + 1e-6


# ------------------------------------------------------------------ grades (Table 1)
def test_grades_table1_values():
    assert GRADES["navigation"].gyro_bias_instability_deg_h == 0.0035
    assert GRADES["tactical"].gyro_arw_deg_sqrt_h == 0.125
    assert GRADES["consumer"].gyro_bias_instability_deg_h == 25
    assert GRADES["consumer"].acc_misalignment_mrad is None
    assert GRADES["navigation"].acc_bias_mg == 0.050
    assert list(GRADES) == ["navigation", "tactical", "consumer"]


def test_grade_sensor():
    b = 0.5 * DEG_H_TO_RAD_S
    arw = 0.1 * DEG_SQRT_H_TO_RAD_SQRT_S
    g, why = A.grade_sensor("gyro", b, arw)
    assert g == "tactical" and "not navigation" in why
    g, _ = A.grade_sensor("gyro", 0.5 * DEG_H_TO_RAD_S, 1.0 * DEG_SQRT_H_TO_RAD_SQRT_S)
    assert g == "consumer"  # ARW decides
    g, why = A.grade_sensor("gyro", 30 * DEG_H_TO_RAD_S, 0.1 * DEG_SQRT_H_TO_RAD_SQRT_S)
    assert g == BELOW_CONSUMER and "bias instability" in why
    g, why = A.grade_sensor("acc", 0.5e-3 * G0_M_S2, 0.0)
    assert g == "tactical" and "pre-calibration" in why


# ------------------------------------------------------------------ characterise
def test_characterise_tables():
    rng = np.random.default_rng(8)
    n, fs = 60_000, 100.0
    acc = np.column_stack([white_noise(n, fs, 1e-3, rng) for _ in range(3)]) + [0.0, 0.0, 9.81]
    gyro = np.column_stack([white_noise(n, fs, 5e-4, rng) + 0.01 for _ in range(3)])
    allan, noise = A.characterise(fs, acc, gyro, A.AllanParams())
    for col in ["sensor", "axis", "method", "tau_s", "adev", "adev_lo", "adev_hi", "n_clusters"]:
        assert col in allan.columns
    assert set(allan.method) == {"overlapping", "non_overlapping"}
    assert len(noise) == 6 and set(noise.sensor) == {"gyro", "acc"}
    for col in ["sensor", "axis", "white_noise", "bias_instability", "rate_random_walk", "grade", "warnings",
                "white_noise_datasheet", "fit_white_noise", "tau_bias_instability_s", "required_record_length_s"]:
        assert col in noise.columns
    g = noise[noise.sensor == "gyro"]
    np.testing.assert_allclose(g.white_noise, 5e-4, rtol=0.05)
    np.testing.assert_allclose(g.white_noise_datasheet, 5e-4 * 180 / math.pi * 60, rtol=0.05)
    a = noise[noise.sensor == "acc"]
    np.testing.assert_allclose(a.white_noise, 1e-3, rtol=0.05)
    # no gyro
    allan2, noise2 = A.characterise(fs, acc, None)
    assert set(noise2.sensor) == {"acc"}


def test_bad_parameters_and_data():
    with pytest.raises(ValueError, match="rate"):
        A.adev(np.zeros(100), rate=0.0)
    with pytest.raises(ValueError, match="taus"):
        A.adev(np.zeros(100), rate=1.0, taus="weekly")
    with pytest.raises(ValueError, match="confidence"):
        A.adev(np.zeros(100), rate=1.0, confidence=1.5)
    with pytest.raises(ValueError, match="noise_alpha"):
        A.adev(np.zeros(100), rate=1.0, noise_alpha=5)
    with pytest.raises(ValueError, match="tau_grid"):
        A.AllanParams(tau_grid="weekly")
    with pytest.raises(ValueError, match="slope_tolerance"):
        A.AllanParams(slope_tolerance=0.7)
    with pytest.raises(ValueError, match="fs_hz"):
        A.characterise(-1.0, np.zeros((2000, 3)), None)
    with pytest.raises(DataError, match="NaN"):
        A.adev(np.array([1.0, np.nan, 2.0, 3.0]), rate=1.0)
    with pytest.raises(DataError, match="at least"):
        A.characterise(100.0, np.zeros((50, 3)), None)


def test_find_static_intervals():
    rng = np.random.default_rng(4)
    fs = 50.0
    t = np.arange(0, 3000.0, 1.0 / fs)
    acc = np.tile([0.0, 0.0, 9.81], (t.size, 1)) + 0.005 * rng.standard_normal((t.size, 3))
    gyro = 1e-3 * rng.standard_normal((t.size, 3))
    moving = (t >= 1000) & (t < 1300)
    acc[moving] += 2.0 * np.sin(2 * np.pi * 2.0 * t[moving])[:, None]
    gyro[moving] += 0.5
    iv = A.find_static_intervals(t, acc, gyro, min_duration_s=600.0)
    assert len(iv) == 2
    assert iv[0][0] == pytest.approx(0.0, abs=1.0) and iv[0][1] == pytest.approx(1000.0, abs=1.5)
    assert iv[1][0] == pytest.approx(1300.0, abs=1.5) and iv[1][1] == pytest.approx(3000.0, abs=1.5)
    # a gap of 10 s breaks a stretch
    keep = (t < 2000) | (t > 2010)
    iv2 = A.find_static_intervals(t[keep], acc[keep], gyro[keep], min_duration_s=600.0)
    assert len(iv2) == 3
    assert all(e - s >= 600.0 for s, e in iv2)
    assert not any(s < 2005 < e for s, e in iv2)


# ------------------------------------------------------------------ report page and Kalibr file
def _tables_for_report():
    rng = np.random.default_rng(21)
    n, fs = 30_000, 100.0
    acc = np.column_stack([white_noise(n, fs, 1e-3, rng) for _ in range(3)]) + [0.0, 0.0, 9.81]
    gyro = np.column_stack([white_noise(n, fs, 5e-4, rng) for _ in range(3)])
    allan, noise = A.characterise(fs, acc, gyro, A.AllanParams())
    allan.insert(0, "recording_id", "bench|1")
    noise.insert(0, "recording_id", "bench|1")
    return allan, noise


def test_kalibr_yaml_values():
    _, noise = _tables_for_report()
    text = RA.kalibr_yaml(noise, 100.0)
    vals = {}
    for line in text.splitlines():
        if ":" in line and not line.startswith("#"):
            key, rest = line.split(":", 1)
            vals[key.strip()] = rest.split("#")[0].strip()
    assert float(vals["gyroscope_noise_density"]) == pytest.approx(noise[noise.sensor == "gyro"].white_noise.max())
    assert float(vals["accelerometer_noise_density"]) == pytest.approx(noise[noise.sensor == "acc"].white_noise.max())
    assert float(vals["update_rate"]) == 100.0
    assert "accelerometer_random_walk" in vals and "gyroscope_random_walk" in vals
    # white noise only: the random walks are upper bounds and say so
    assert "upper bound" in text
    no_gyro = RA.kalibr_yaml(noise[noise.sensor == "acc"], 100.0)
    assert "gyroscope_noise_density: .nan" in no_gyro
    with pytest.raises(ValueError, match="fs_hz"):
        RA.kalibr_yaml(noise, 0.0)


def test_render_page(tmp_path):
    duckdb = pytest.importorskip("duckdb")
    con = duckdb.connect()
    report = RA
    empty = report.render(con, tmp_path)
    assert "No Allan analysis" in empty
    allan, noise = _tables_for_report()
    create_from_frame(con, "allan", allan)
    create_from_frame(con, "noise_parameters", noise)
    md = report.render(con, tmp_path)
    assert "bench\\|1" in md  # escaped recording id
    from pipeline.report.common import safe_name

    name = safe_name("bench|1")  # bench_1 and a digest of the id
    assert name.startswith("bench_1-")
    assert f"(figures/allan_{name}_gyro.png)" in md and (tmp_path / "figures" / f"allan_{name}_gyro.png").is_file()
    assert (tmp_path / "kalibr" / f"{name}_imu.yaml").is_file()
    assert "Grade beside Table 1" in md and "0.0035" in md


def test_constant_axis_is_data_error():
    acc = np.tile([0.0, 0.0, 9.81], (5000, 1))
    with pytest.raises(DataError, match="constant"):
        A.characterise(100.0, acc, None)


def test_model_adev_terms():
    t = np.array([1.0, 3.0, 100.0])
    np.testing.assert_allclose(A.model_adev(t, n=2.0), 2.0 / np.sqrt(t))
    np.testing.assert_allclose(A.model_adev(t, k=2.0), 2.0 * np.sqrt(t / 3.0))
    np.testing.assert_allclose(A.model_adev(t, b=2.0), 2.0 * 0.6643, rtol=1e-3)
    # a Gauss-Markov process looks like a random walk for tau << T: sigma^2 ~ q^2 tau / 3
    tc, sig = 1e6, 1.0
    np.testing.assert_allclose(A.model_adev(np.array([1.0]), gm_sigma=sig, gm_tau_s=tc),
                               np.sqrt(2 * sig**2 / tc / 3.0), rtol=1e-3)


def test_gauss_markov_term_fitted():
    import scipy.signal

    rng = np.random.default_rng(5)
    fs, n, tc, sig = 10.0, 1 << 20, 50.0, 1e-2
    phi = math.exp(-1.0 / (fs * tc))  # eq. 3 with dt = 1 / fs
    gm = scipy.signal.lfilter([1.0], [1.0, -phi], sig * math.sqrt(1 - phi**2) * rng.standard_normal(n))
    y = gm + white_noise(n, fs, 1e-3, rng)
    curve = A.allan_curve(y, fs)
    with_gm = A.noise_terms(curve, fit_gauss_markov=True, model_error=0.0)
    without = A.noise_terms(curve, fit_gauss_markov=False, model_error=0.0)
    assert with_gm.fit_gm_sigma == pytest.approx(sig, rel=0.1)
    assert with_gm.fit_gm_tau_s == pytest.approx(tc, rel=0.2)
    assert with_gm.fit_white_noise == pytest.approx(1e-3, rel=0.05)
    assert with_gm.fit_rel_rms_residual < without.fit_rel_rms_residual


def test_render_with_key_columns_only(tmp_path):
    duckdb = pytest.importorskip("duckdb")
    allan, noise = _tables_for_report()
    allan = allan[["recording_id", "sensor", "axis", "method", "tau_s", "adev", "adev_lo", "adev_hi", "n_clusters"]]
    noise = noise[["recording_id", "sensor", "axis", "white_noise", "bias_instability", "rate_random_walk",
                   "grade", "warnings"]]
    con = duckdb.connect()
    create_from_frame(con, "allan", allan)
    create_from_frame(con, "noise_parameters", noise)
    md = RA.render(con, tmp_path)
    assert "Grade beside Table 1" in md and "update_rate: 100" in md


@pytest.mark.realdata
def test_find_static_intervals_noisy_sensor_at_rest():
    # the ADIS at rest is noisier per sample (acc ~0.045 m/s^2, gyro ~0.007 rad/s at 100 Hz) than
    # the fixed thresholds allow; the adaptive threshold still finds one long stretch
    path = shared_set("adis16405-static")
    f = sorted(path.glob("adis_16405_imu*_100Hz.csv.gz"))[0]
    df = pd.read_csv(f, nrows=120_000)
    acc = df[["acc_x_g", "acc_y_g", "acc_z_g"]].to_numpy(float) * G0_M_S2
    gyro = np.deg2rad(df[["gyro_x_dps", "gyro_y_dps", "gyro_z_dps"]].to_numpy(float))
    t = np.arange(len(df)) / 100.0
    iv = A.find_static_intervals(t, acc, gyro, min_duration_s=600.0)
    assert len(iv) >= 1 and max(e - s for s, e in iv) > 0.9 * t[-1]
    # walking-level motion stays non-static even though it is "the recording's own noise"
    rng = np.random.default_rng(0)
    walk = acc + 2.0 * rng.standard_normal(acc.shape)
    assert A.find_static_intervals(t, walk, None, min_duration_s=60.0) == []


def test_a_recording_declared_static_that_moves_is_said_to_move():
    """N15: a walk with purpose = static gave 'bias instability 34014 deg/h' and a Kalibr file with
    no warning. 30 s of walking-level motion in a 600 s log is 5 % of its windows; sensor noise
    at rest (0.05 m/s², the ADIS's level) is 0 %."""
    from pipeline.config import load_config
    from pipeline.ingest import IngestResult
    from pipeline.manifest import RecordingSpec
    from pipeline.recording import process_recording

    rng = np.random.default_rng(3)
    fs = 50.0
    t = np.arange(0.0, 600.0, 1 / fs)
    still = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, G0_M_S2)])
    still += rng.normal(0.0, 0.05, still.shape)
    assert A.moving_fraction(t, still)[0] == 0.0
    walk = still.copy()
    moves = (t >= 100.0) & (t < 130.0)
    walk[moves, 2] += 2.0 * np.sin(2 * np.pi * 1.8 * t[moves])
    share, first = A.moving_fraction(t, walk)
    assert share == pytest.approx(30 / 600, abs=0.004) and first == pytest.approx(100.0)

    gyro = rng.normal(0.0, 0.001, (t.size, 3))
    spec = RecordingSpec(recording_id="s", path="s.csv", row=2, time_column="t", time_unit="s",
                         acc_columns=("ax", "ay", "az"), gyro_columns=("gx", "gy", "gz"), purpose="static")
    cfg = load_config(None)

    def warnings_of(acc):
        info = IngestResult(n_samples=t.size, duration_s=float(t[-1]), t_first_s=0.0, fs_hz=fs, fs_nominal_hz=None,
                            has_gyro=True, median_norm_ms2=G0_M_S2, n_gaps=0, missing_fraction=0.0, warnings=[])
        return [w for w in process_recording(t, acc, gyro, fs, spec, cfg, ingest=info)[1] if "purpose = static" in w]

    assert warnings_of(still) == []
    (said,) = warnings_of(walk)
    assert "in 5% of its 1-s windows (the first at 100.0 s)" in said and "leave purpose empty" in said


def test_compiled_kernel_cache_is_kept_outside_the_package(tmp_path):
    """numba's cache goes to the user's cache dir: files it wrote inside an installed
    site-packages/pipeline were not in pip's RECORD, and the empty tree they left behind after
    `pip install -e .` shadowed the editable install (every pdr-batch command then failed)."""
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    code = (
        "import numpy as np\n"
        "from pipeline.signal.allan.kernel import _oavar, centered_cumsum\n"
        "s = centered_cumsum(np.random.default_rng(0).normal(size=256))\n"
        "_oavar(s, np.array([1, 2, 4]))\n"
        "import numba; print(numba.config.CACHE_DIR)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == str(tmp_path / "pdr-batch" / "numba")
    assert list((tmp_path / "pdr-batch" / "numba").rglob("*.nbi")), "the compiled kernel was not cached there"


def test_figure_legend_covers_no_point_or_marker():
    """An ADIS16405-like gyro (white noise, a flicker floor, rate random walk): every plotted point
    and noise-term marker (▼ N, ◆ B, ▲ K) lies inside the axes and outside the legend (N2 f: the
    legend's box in the lower left hid the K markers at τ = 3 s, the y range cut a K off)."""
    rng = np.random.default_rng(5)
    n, fs = 400_000, 100.0
    gyro = np.column_stack([white_noise(n, fs, 7e-4, rng) + flicker_noise(n, fs, 2e-4, rng)
                            + rate_random_walk(n, fs, k, rng) for k in (3e-6, 1.2e-5, 1.6e-5)])
    acc = np.column_stack([white_noise(n, fs, 4e-3, rng) for _ in range(3)])
    allan, noise = A.characterise(fs, acc, gyro)
    fig = RA._figure(allan[allan["sensor"] == "gyro"], noise[noise["sensor"] == "gyro"], "gyro", "gyro")
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = [b.get_window_extent() for b in fig.legends + ([ax.get_legend()] if ax.get_legend() else [])]
    box = ax.get_window_extent()
    points = 0
    for line in ax.lines:
        if line.get_marker() in ("None", None, "") or not len(line.get_xdata()):
            continue
        xy = ax.transData.transform(np.column_stack([line.get_xdata(), line.get_ydata()]).astype(float))
        for x, y in xy[np.all(np.isfinite(xy), axis=1)]:
            points += 1
            assert box.x0 <= x <= box.x1 and box.y0 <= y <= box.y1, (line.get_marker(), x, y)
            assert not any(b.contains(x, y) for b in legend), (line.get_marker(), x, y)
    assert points > 100
    plt = pytest.importorskip("matplotlib.pyplot")
    plt.close(fig)
