"""Tests of pipeline.signal.error_models: eq. 2-5 generators, limits, and fits on seeded series."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.signal import error_models as em


def test_generators_by_hand_with_explicit_noise():
    eta = np.array([1.0, -2.0, 0.5, 0.0])
    np.testing.assert_allclose(em.random_walk(0, noise=eta), [1.0, -1.0, -0.5, -0.5])  # eq. 4
    phi = np.exp(-1.0 / 2.0)
    gm = em.gauss_markov(0, 1.0, 2.0, noise=eta, x0=3.0)  # eq. 3
    exp = [phi * 3 + 1]
    for e in eta[1:]:
        exp.append(phi * exp[-1] + e)
    np.testing.assert_allclose(gm, exp)
    ar = em.autoregressive([0.5, -0.25], 0, noise=eta, x_init=[2.0, 4.0])  # eq. 5
    hist = [4.0, 2.0]  # x(-1) = 4, x(0) = 2 (x_init lists x(0), x(-1))
    out = []
    for e in eta:
        v = 0.5 * hist[-1] - 0.25 * hist[-2] + e
        out.append(v)
        hist.append(v)
    np.testing.assert_allclose(ar, out)
    np.testing.assert_allclose(em.random_constant(5, value=0.3), 0.3)  # eq. 2


def test_same_driving_noise_and_limits():
    rng = np.random.default_rng(7)
    eta = rng.standard_normal(2000)
    # γ → ∞: random walk; γ → 0: white noise (the chapter's remark after eq. 4)
    np.testing.assert_allclose(em.gauss_markov(0, 1.0, np.inf, noise=eta), em.random_walk(0, noise=eta))
    np.testing.assert_allclose(em.gauss_markov(0, 1.0, 0.0, noise=eta), eta)
    near_rw = em.gauss_markov(0, 1.0, 1e9, noise=eta)
    assert np.max(np.abs(near_rw - np.cumsum(eta))) < 1e-3
    near_white = em.gauss_markov(0, 1.0, 1e-3, noise=eta)
    np.testing.assert_allclose(near_white, eta, atol=1e-12)
    with pytest.raises(ValueError):
        em.gauss_markov(10, 1.0, 5.0)  # neither noise nor rng
    with pytest.raises(ValueError):
        em.gauss_markov(10, 0.0, 5.0, rng=rng)


def test_gm_variance_and_autocorrelation_match_theory():
    rng = np.random.default_rng(11)
    dt, tau, s_eta = 1.0, 20.0, 0.5
    x = em.gauss_markov(400_000, dt, tau, s_eta, rng=rng)
    phi = np.exp(-dt / tau)
    assert x.var() == pytest.approx(s_eta**2 / (1 - phi**2), rel=0.05)
    z = x - x.mean()
    for k in (1, 5, 20):
        r = np.dot(z[:-k], z[k:]) / np.dot(z, z)
        assert r == pytest.approx(phi**k, abs=0.02)
    assert em.gm_driving_sigma(np.sqrt(s_eta**2 / (1 - phi**2)), dt, tau) == pytest.approx(s_eta)


def test_fit_gm_recovers_tau_and_sigma():
    rng = np.random.default_rng(5)
    x = em.gauss_markov(200_000, 0.5, 30.0, 0.02, rng=rng) + 0.7
    fit = em.fit_gauss_markov(x, 0.5)
    assert fit.tau_s == pytest.approx(30.0, rel=0.1)
    assert fit.sigma_eta == pytest.approx(0.02, rel=0.02)
    assert fit.mean == pytest.approx(0.7, abs=0.05)
    # white noise fits a tiny correlation time, a random walk a huge one
    w = em.fit_gauss_markov(rng.standard_normal(50_000), 1.0)
    assert w.tau_s < 0.5
    rw = em.fit_gauss_markov(np.cumsum(rng.standard_normal(50_000)), 1.0)
    assert rw.tau_s > 1000


def test_fit_ar_recovers_coefficients_and_order():
    rng = np.random.default_rng(9)
    a = [0.6, -0.3, 0.15]
    x = em.autoregressive(a, 100_000, 0.1, rng=rng)
    fit = em.fit_ar(x, max_order=6)
    assert fit.order == 3
    np.testing.assert_allclose(fit.coefficients, a, atol=0.02)
    assert fit.sigma_eta == pytest.approx(0.1, rel=0.02)
    fixed = em.fit_ar(x, order=1)
    assert fixed.order == 1 and fixed.aic > fit.aic


def test_bias_series_and_fit_error_models_table():
    rng = np.random.default_rng(3)
    fs = 100.0
    bias = np.repeat(em.gauss_markov(600, 1.0, 50.0, 1e-4, rng=rng), int(fs))
    raw = bias + 1e-3 * rng.standard_normal(bias.size)
    series, dt = em.bias_series(raw, fs, 1.0)
    assert dt == 1.0 and series.shape == (600,)
    np.testing.assert_allclose(series, bias[:: int(fs)], atol=5e-4)
    df = em.fit_error_models(series, dt)
    assert list(df.columns) == ["model", "parameter", "value", "unit", "log_likelihood", "aic", "n", "note"]
    assert set(df["model"]) == {"random_constant", "gauss_markov", "random_walk", "ar"}
    tau = df.query("model == 'gauss_markov' and parameter == 'correlation_time'")["value"].item()
    assert 10 < tau < 500
    assert df.query("model == 'gauss_markov' and parameter == 'correlation_time'")["unit"].item() == "s"
    with pytest.raises(DataError):
        em.fit_error_models(np.ones(100), 1.0)
    with pytest.raises(DataError):
        em.fit_error_models(np.arange(5.0), 1.0)
    with pytest.raises(DataError):
        em.bias_series(np.zeros(10), 100.0, 1.0)


@pytest.mark.realdata
@pytest.mark.slow
def test_static_adis_gyro_bias_is_correlated():
    """On a real static log the 10 s bias series is better explained by GM / AR than a constant."""
    import pandas as pd
    from conftest import shared_set

    path = shared_set("adis16405-static") / "adis_16405_imu1_100Hz.csv.gz"
    gz = np.radians(pd.read_csv(path, usecols=["gyro_z_dps"])["gyro_z_dps"].to_numpy())
    series, dt = em.bias_series(gz, 100.0, 10.0)
    df = em.fit_error_models(series, dt)
    aic = df.groupby("model")["aic"].first()
    assert aic["gauss_markov"] < aic["random_constant"]
    assert aic["ar"] <= aic["gauss_markov"] + 10
    tau = df.query("model == 'gauss_markov' and parameter == 'correlation_time'")["value"].item()
    assert dt < tau < 1e5
    three = em.fit_static_recording(np.column_stack([gz, gz, gz])[:200_000], 100.0)
    assert set(three["axis"]) == {"x", "y", "z"} and (three["sensor"] == "gyro").all()
    gm = three[three["model"] == "gauss_markov"]  # 1 s blocks: nearly white, said so (newuser6 M2)
    assert gm["note"].notna().all() and "not resolved" in gm["note"].iloc[0]
    assert em.fit_static_recording(np.zeros((50, 3)) + 1.0, 100.0).empty


def test_a_correlation_time_shorter_than_its_blocks_is_said_to_resolve_nothing():
    """newuser6 M2: 1 s block means of an ADIS16405 gyro gave GM correlation times of 0.45–0.84 s
    (and a random-walk sigma 60–300x the Allan K) with no caveat. Nearly white block means get a
    note on the GM and random-walk rows; a GM series with a correlation time of 30 blocks none."""
    rng = np.random.default_rng(5)
    white = em.fit_error_models(rng.normal(0, 1e-3, 3000), 1.0)
    noted = white[white["note"].notna()]
    assert set(noted["model"]) == {"gauss_markov", "random_walk"}
    tau = float(white.query("model == 'gauss_markov' and parameter == 'correlation_time'")["value"].iloc[0])
    assert tau < em.RESOLVED_BLOCKS and "not resolved" in noted["note"].iloc[0] and f"{tau:.3g} s" in noted["note"].iloc[0]
    gm = em.fit_error_models(em.gauss_markov(3000, 1.0, 30.0, 1e-4, rng=rng), 1.0)
    assert gm["note"].isna().all()
    assert em.unresolved_correlation_note(2.9, 1.0) and em.unresolved_correlation_note(3.1, 1.0) is None
    assert em.unresolved_correlation_note(float("inf"), 1.0) is None  # a random walk: phi >= 1
