"""Allan intervals and bounds that say what they know: coverage, stable noise types, bounds, edge cases."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.report import allan as RA
from pipeline.signal import allan as A


def _coverage(kind: str, reps: int, n: int, seed: int, overlapping: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Fraction of realisations whose interval holds the true deviation, per octave tau."""
    rng = np.random.default_rng(seed)
    hits = None
    for _ in range(reps):
        w = rng.standard_normal(n)
        y = w if kind == "white" else np.cumsum(w)
        c = A.allan_curve(y, 1.0, "octave", overlapping)
        m = c.taus
        # white: sigma^2 = 1 / m; discrete random walk y_k = sum w: sigma^2 = (2 m^2 + 1) / (6 m)
        # (hand-derived: the cluster-mean difference weighs w_j by j - 1, then 2m - j + 1)
        true = 1.0 / np.sqrt(m) if kind == "white" else np.sqrt((2.0 * m**2 + 1.0) / (6.0 * m))
        h = ((c.adev_lo <= true) & (true <= c.adev_hi)).astype(int)
        hits = h if hits is None else hits + h
    return m, hits / reps


@pytest.mark.parametrize("kind", ["white", "random_walk"])
def test_interval_coverage_every_tau_fast(kind):
    # 60 realisations of 4096 samples: binomial sd 6 % about the nominal 68.3 %, so 50-85 % is
    # about 3 sd; the slow test below checks 63-73 % with 200 realisations
    m, cov = _coverage(kind, 60, 4096, seed=101)
    assert m[-1] >= 1024  # the last octave has 4 clusters: the few-cluster regime is tested
    assert np.all((cov >= 0.50) & (cov <= 0.85)), dict(zip(m.tolist(), cov.round(2).tolist(), strict=True))


# binomial scatter of a coverage measured on n realisations, p = 0.6827: sd = sqrt(p (1 - p) / n),
# 3.29 % at n = 200 and 1.47 % at n = 1000. The target window 63-73 % is -1.6 / +1.4 sd at n = 200:
# exact intervals leave a tau outside it with probability 0.112 (scipy.stats.binom), 2.5 of the
# 22 taus of the two noises on average, and all 22 inside in only ~7 % of seeds. At n = 1000 the
# window is -3.6 / +3.2 sd (0.07 % per tau), so that is where 63-73 % is asserted at every tau.
@pytest.mark.slow
def test_interval_coverage_every_tau_200_realisations():
    outside = 0
    for kind in ("white", "random_walk"):
        m, cov = _coverage(kind, 200, 4096, seed=2027)
        shown = dict(zip(m.tolist(), cov.round(3).tolist(), strict=True))
        # +-3.6 sd at every tau (all 22 inside for exact intervals with probability 0.996)
        assert np.all((cov >= 0.56) & (cov <= 0.80)), (kind, shown)
        outside += int(np.count_nonzero((cov < 0.63) | (cov > 0.73)))
    # exact intervals: more than 7 of 22 outside 63-73 % with probability 0.002 (binomial 22, 0.112)
    assert outside <= 7, outside


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["white", "random_walk"])
def test_interval_coverage_every_tau_1000_realisations(kind):
    # 1000 realisations: 63-73 % at every tau, no exception: before the three-cumulant interval
    # white noise at 4 clusters covered 72-75 % (exactly 73.1 %) and before the measured EDF the
    # point-sampled random walk at tau = 1 covered 71-73 % (exactly 71.1 %)
    m, cov = _coverage(kind, 1000, 4096, seed=2026)
    shown = dict(zip(m.tolist(), cov.round(3).tolist(), strict=True))
    assert np.all((cov >= 0.63) & (cov <= 0.73)), shown


def _difference_matrix(n: int, m: int, overlapping: bool, kind: str) -> np.ndarray:
    """D with the estimate = |D w|^2 for i.i.d. N(0, 1) w: rate samples y = w (white) or cumsum(w).

    Row k: (mean of y[k+m : k+2m] - mean of y[k : k+m]) / sqrt(2 K), K rows (hand-derived from
    the definition; y = L w with L the lower triangle of ones turns the columns into suffix sums).
    """
    ks = np.arange(0, n - 2 * m + 1) if overlapping else np.arange(0, (n // m - 1) * m, m)
    d = np.zeros((ks.size, n))
    for r, k in enumerate(ks):
        d[r, k : k + m] = -1.0 / m
        d[r, k + m : k + 2 * m] = 1.0 / m
    if kind == "random_walk":
        d = np.cumsum(d[:, ::-1], axis=1)[:, ::-1]
    return d / math.sqrt(2.0 * ks.size)


def _weighted_chi2_cdf(lam: np.ndarray, x: float) -> float:
    """P(sum lam_i chi2_1 <= x) by Imhof's (1961) inversion of the characteristic function."""
    import scipy.integrate

    def f(u: float) -> float:
        th = 0.5 * float(np.sum(np.arctan(lam * u))) - 0.5 * x * u
        return math.sin(th) / (u * math.exp(0.25 * float(np.sum(np.log1p((lam * u) ** 2)))))

    # integrate to where the tail, at most int 1 / (u rho(u)) <= 4 / (rank rho(top)), is below
    # ~1e-4, in pieces of 8 periods of the x u / 2 oscillation (a rank-3 form decays like u^-2.5)
    top = 1.0 / lam.max()
    while 0.25 * float(np.sum(np.log1p((lam * top) ** 2))) < 10.0:
        top *= 2.0
    edges = np.append(np.arange(0.0, top, 32.0 * math.pi / x), top)
    v = sum(scipy.integrate.quad(f, a, b, limit=200)[0] for a, b in zip(edges[:-1], edges[1:], strict=True))
    return 0.5 - v / math.pi


@pytest.mark.parametrize("overlapping", [True, False])
@pytest.mark.parametrize("kind", ["white", "random_walk"])
def test_interval_exact_coverage_of_the_quadratic_form(kind, overlapping):
    # exact coverage, no Monte Carlo: the estimate is a quadratic form sum lam_i chi2_1 in i.i.d.
    # normals (lam: eigenvalues of D D'), so P(lo <= sigma <= hi) = F(1 / lo^2) - F(1 / hi^2) for the
    # interval of an estimate 1 and a truth scaled to 1. Model EDF and skew factor for the noise
    # (the random walk from m = 8, where the f^-2 model holds for a point-sampled walk; m < 8 is
    # the measured EDF's, test_measured_edf_of_a_point_sampled_random_walk)
    import scipy.linalg

    n, alpha = 256, 0 if kind == "white" else -2
    m = A.tau_factors(n, 1.0, "octave")
    m = m[(n - 2 * m + 1 if overlapping else n // m - 1) >= 2]
    m = m[m >= (1 if kind == "white" else 8)]
    edf = A.edf_greenhall_array(np.full(m.size, alpha), m, n, overlapping)
    skew = A.skew_factor_array(np.full(m.size, alpha), m, n, overlapping)
    lo, hi = A.chi2_interval(np.ones(m.size), edf, A.ONE_SIGMA, skew)
    lo1, hi1 = A.chi2_interval(np.ones(m.size), edf, A.ONE_SIGMA)  # chi-squared alone
    for i, mi in enumerate(m):
        d = _difference_matrix(n, int(mi), overlapping, kind)
        lam = scipy.linalg.eigvalsh(d @ d.T if d.shape[0] <= d.shape[1] else d.T @ d)
        lam = lam[lam > lam.max() * 1e-12]
        lam = lam / lam.sum()
        assert 1.0 / np.sum(lam**2) == pytest.approx(edf[i], rel=0.02)  # Greenhall's EDF is exact here
        exact = _weighted_chi2_cdf(lam, 1.0 / lo[i] ** 2) - _weighted_chi2_cdf(lam, 1.0 / hi[i] ** 2)
        assert abs(exact - A.ONE_SIGMA) <= 0.01, (int(mi), edf[i], exact)
        if overlapping and kind == "white" and i == m.size - 1:  # 4 clusters: chi-squared alone is too wide
            chi2_only = _weighted_chi2_cdf(lam, 1.0 / lo1[i] ** 2) - _weighted_chi2_cdf(lam, 1.0 / hi1[i] ** 2)
            assert chi2_only > 0.725 and edf[i] < 5.0


def test_measured_edf_of_a_point_sampled_random_walk():
    # y = cumsum(w): at m = 1 the terms y[k+1] - y[k] = w[k+1] are independent, edf = M exactly;
    # Greenhall's f^-2 model gives 0.89 M (F' = inf, interval averages) and allantools' published
    # F' = m 0.76 M: both too few, an interval too wide (exactly 71.1 % at N = 1024). White noise:
    # measured and model agree (2 M / 3 at m = 1)
    from allantools import ci

    n = 1 << 15
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.standard_normal(n))
    c = A.allan_curve(y, 1.0)
    assert c.edf_source[0] == "measured" and c.alpha[0] == -2
    assert c.edf[0] == pytest.approx(n - 1, rel=0.03)
    assert A.edf_greenhall(-2, 1, n) == pytest.approx(0.89 * (n - 1), rel=0.01)
    assert ci.edf_greenhall(-2, 2, 1, n + 1, overlapping=True) < 0.8 * (n - 1)
    assert c.skew[0] == pytest.approx(1.0, abs=0.02)  # independent terms: chi-squared
    w = A.allan_curve(rng.standard_normal(n), 1.0)
    for i in range(4):  # m = 1, 2, 4, 8: measured within its scatter of the exact model
        assert w.edf_source[i] == "measured"
        assert w.edf[i] == pytest.approx(A.edf_greenhall(0, int(w.taus[i]), n), rel=0.05)
        assert w.skew[i] == pytest.approx(float(A.skew_factor_array(np.array([0]), w.taus[i : i + 1], n)[0]), rel=0.05)
    # too few terms per lag: the model is used
    short = A.allan_curve(rng.standard_normal(500), 1.0)
    assert np.all(short.edf_source == "model")
    assert short.edf[0] == pytest.approx(A.edf_greenhall(0, 1, 500), rel=1e-12)


def test_noise_type_stable_where_clusters_are_few():
    # the bug: at m = 4096 of 16384 white samples a one-point slope read alpha = +1 (EDF 45.9
    # instead of 4.0) and an interval [0.0079, 0.0097] around a truth of 0.0156
    y = np.random.default_rng(15).standard_normal(16384)
    c = A.allan_curve(y, 1.0)
    i = int(np.flatnonzero(c.taus == 4096.0)[0])
    assert c.alpha[i] == 0
    assert c.alpha_source[i] == "carried"
    assert c.edf[i] == pytest.approx(A.edf_greenhall(0, 4096, 16384), rel=1e-12)
    assert c.edf[i] < 5.0
    assert np.all(c.alpha == 0)


def test_noise_type_follows_a_real_change():
    # white noise at short tau, rate random walk dominating at long tau: the identification moves
    rng = np.random.default_rng(5)
    n = 1 << 16
    y = rng.standard_normal(n) + np.cumsum(0.02 * rng.standard_normal(n))
    c = A.allan_curve(y, 1.0)
    assert c.alpha[0] == 0 and c.alpha[-1] == -2
    assert np.all(np.diff(c.alpha) <= 0)


def test_noise_types_hold_and_span_slope():
    # unit test of the rule itself: a lag-1 estimate within its scatter of the previous type is
    # held; a carried type gives way only to a span slope that is significantly redder
    est = np.array([0.05, 0.6, np.nan, np.nan])
    se = np.array([0.05, 0.4, np.nan, np.nan])
    taus = np.array([1.0, 2.0, 4.0, 8.0])
    dev = np.array([1.0, 0.7071, 0.5, 1.0])  # the last point rises: random walk beyond the record
    alpha, source = A.noise_id.noise_types(est, se, taus, dev, lambda a, idx: np.full(idx.size, 1e4))
    assert list(alpha[:3]) == [0, 0, 0] and list(source[:3]) == ["lag1", "held", "carried"]
    assert alpha[3] < 0 and source[3] == "span slope"
    # a significant change is followed
    alpha, source = A.noise_id.noise_types(np.array([0.0, -1.9]), np.array([0.05, 0.05]), taus[:2], dev[:2],
                                           lambda a, idx: np.full(idx.size, 1e4))
    assert list(alpha) == [0, -2] and list(source) == ["lag1", "lag1"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pure_white_noise_reports_bias_instability_as_bound(seed):
    # 6 h at 100 Hz of white noise: no flicker floor exists, so B must be an upper bound
    y = 1e-3 * np.random.default_rng(seed).standard_normal(2_160_000)
    nt = A.noise_terms(A.allan_curve(y, 100.0))
    assert nt.bias_instability_bound
    assert nt.bias_instability_lo == 0.0
    assert any("white noise alone" in w or "still falling" in w for w in nt.warnings)
    assert nt.white_noise == pytest.approx(1e-4, rel=0.02) and not nt.white_noise_bound
    assert not any(w.startswith("model fit") for w in nt.warnings)


@pytest.mark.slow
def test_pure_white_noise_bias_instability_bound_10_of_10_seeds():
    flagged = 0
    for seed in range(1000, 1010):
        y = 1e-3 * np.random.default_rng(seed).standard_normal(2_160_000)
        nt = A.noise_terms(A.allan_curve(y, 100.0))
        flagged += nt.bias_instability_bound
    assert flagged == 10


def test_flicker_floor_is_still_a_measurement():
    # a flicker floor well above the white line is resolved: B is a measurement, not a bound
    from test_allan import flicker_noise, white_noise
    rng = np.random.default_rng(99)
    fs, n, B = 10.0, 1 << 20, 1e-3
    y = white_noise(n, fs, 2e-4, rng) + flicker_noise(n, fs, B, rng)
    nt = A.noise_terms(A.allan_curve(y, fs))
    assert not nt.bias_instability_bound
    assert nt.bias_instability == pytest.approx(B, rel=0.05)


def _phone_like(seed: int) -> tuple[np.ndarray, float]:
    """3 h at 10 Hz whose output is smoothed over 3 s: the -1/2 slope appears only at long tau."""
    rng = np.random.default_rng(seed)
    fs, n, density = 10.0, 36_000 * 3, 1e-3
    w = density * math.sqrt(fs) * rng.standard_normal(n + 29)
    y = np.convolve(w, np.ones(30) / 30.0, mode="valid")
    return y, fs


def test_extrapolated_white_noise_is_flagged_everywhere():
    y, fs = _phone_like(3)
    acc = np.column_stack([y, np.roll(y, 1000), np.roll(y, 2000)]) + [0.0, 0.0, 9.81]
    _, noise = A.characterise(fs, acc, acc - [0.0, 0.0, 9.81])
    g = noise[noise.sensor == "gyro"]
    assert g.white_noise_extrapolated.all() and not g.white_noise_bound.any()
    assert all("extrapolation" in b for b in g.grade_basis)
    assert all("extrapolated to tau = 1 s" in r for r in g.grade_reason)
    assert all("x the curve at tau = 1 s" in w for w in g.warnings)
    text = RA.kalibr_yaml(noise, fs)
    assert "gyroscope_noise_density" in text and "extrapolated" in text
    table = RA._terms_table(g)
    assert "extrap." in table


def test_an_extrapolated_white_noise_from_a_long_stretch_keeps_its_interval():
    """A -1/2 stretch of three or more points fixes the line; the readings just beside it are
    bent by the terms that end it (here the 3 s smoothing), so they do not widen N's interval
    (a stretch of one or two points does: the ADIS16405 accelerometer test in
    test_allan_readings.py)."""
    import re

    y, fs = _phone_like(4)
    curve = A.allan_curve(y, fs)
    nt = A.noise_terms(curve)
    assert nt.white_noise_extrapolated
    a, b = map(float, re.search(r"-1/2 slope seen for tau ([\d.e+-]+)-([\d.e+-]+) s", " ".join(nt.warnings)).groups())
    t, reads = curve.taus, curve.adev * np.sqrt(curve.taus)
    inside = np.flatnonzero((t >= a * 0.999) & (t <= b * 1.001))
    assert inside.size >= 3
    before = reads[inside.min() - 1]  # lowered by the smoothing
    assert before < nt.white_noise_lo and (nt.white_noise_hi - nt.white_noise_lo) / nt.white_noise < 0.2

def test_grade_basis_bound_for_white_noise_gyro():
    rng = np.random.default_rng(8)
    n, fs = 200_000, 100.0
    gyro = 1e-4 * math.sqrt(fs) * rng.standard_normal((n, 3))
    acc = 1e-3 * math.sqrt(fs) * rng.standard_normal((n, 3)) + [0.0, 0.0, 9.81]
    _, noise = A.characterise(fs, acc, gyro)
    g = noise[noise.sensor == "gyro"]
    assert g.bias_instability_bound.all()
    assert (g.grade_basis == "bound").all()
    assert all("at least this grade" in r for r in g.grade_reason)
    assert "at least" in RA._terms_table(g)


# ------------------------------------------------------------------ edge cases
def test_masked_samples_are_refused_and_an_empty_mask_is_dropped():
    y = np.random.default_rng(0).standard_normal(1000)
    with pytest.raises(DataError, match="masked"):
        A.adev(np.ma.masked_array(y, mask=np.arange(y.size) % 50 == 0))
    d_plain = A.adev(y)[1]
    d_masked = A.adev(np.ma.masked_array(y, mask=np.zeros(y.size, bool)))[1]
    np.testing.assert_array_equal(d_plain, d_masked)


def test_complex_samples_are_refused():
    with pytest.raises(DataError, match="real samples"):
        A.adev(np.ones(100) * (1 + 1j))


def test_overflowing_squares_are_a_data_error():
    y = np.array([1e300, -1e300] * 50)
    with pytest.raises(DataError, match="overflow"):
        A.adev(y)
    with pytest.raises(DataError, match="overflow"):
        A.adev(np.full(100, 1.7e308))  # the sum overflows


@pytest.mark.parametrize("dtype", [np.float16, np.float32])
def test_mean_removed_in_float64_whatever_the_input_precision(dtype):
    # a large offset: removing it in the input's precision would round the noise away
    rng = np.random.default_rng(1)
    y = (1000.0 + rng.standard_normal(4096)).astype(dtype)
    np.testing.assert_allclose(A.adev(y)[1], A.adev(y.astype(np.float64))[1], rtol=1e-12)
    s = A.centered_cumsum(y)
    assert s.dtype == np.float64
    np.testing.assert_allclose(s, A.centered_cumsum(y.astype(np.float64)), rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_white_plus_rate_random_walk_reports_bias_instability_as_bound(seed):
    # the bundled sample's gyro (data/make_sample.py): white noise and rate random walk, no flicker.
    # The curve's minimum is sqrt(N^2/tau + K^2 tau/3) of the two lines alone, so B is only a bound
    # (it read 22 deg/h "measured" when only the white line was compared with the minimum).
    from test_allan import rate_random_walk, white_noise
    rng = np.random.default_rng(seed)
    fs, n = 50.0, 20 * 60 * 50
    N, K = 8.7e-5, 5.2e-5  # rad/s/sqrt(Hz), rad/s/sqrt(s)
    nt = A.noise_terms(A.allan_curve(white_noise(n, fs, N, rng) + rate_random_walk(n, fs, K, rng), fs))
    assert nt.bias_instability_bound and nt.bias_instability_lo == 0.0
    assert any("rate random walk together" in w or "rate-random-walk terms together" in w for w in nt.warnings)
    assert nt.white_noise == pytest.approx(N, rel=0.1) and not nt.white_noise_bound


@pytest.mark.realdata
def test_ten_minutes_of_a_static_log_give_bias_instability_as_a_bound():
    """N16: in the first 10 min of the ADIS16405 log the minimum among the taus with EDF >= 20 sits at
    the longest of them (20.5 s) while the curve falls on (1.3e-4 at 164 s, allantools agrees):
    that is no flat region, so B is an upper bound, not 74 deg/h "measured" (the whole 2.8 h record
    gives 46 deg/h for this axis)."""
    import pandas as pd
    from conftest import shared_set

    path = sorted(shared_set("adis16405-static").glob("adis_16405_imu1_100Hz.csv.gz"))[0]
    gyro_y = np.deg2rad(pd.read_csv(path, nrows=60_000)["gyro_y_dps"].to_numpy(float))
    nt = A.noise_terms(A.allan_curve(gyro_y, 100.0))
    assert nt.tau_bias_instability_s == pytest.approx(20.48)
    assert nt.bias_instability_bound and nt.bias_instability_lo == 0.0
    assert any("the curve falls further beyond it" in w for w in nt.warnings)


def test_the_white_noise_interval_covers_about_its_nominal_share():
    """newuser6 M6: on clean synthetic logs N's 68 % interval covered the truth on 36 of 36 axes,
    2.1-2.7x wider than N's error: the points' own sampling scatter about the -1/2 line was added
    to the best point's interval as if it were lack of fit. Now only the excess over it is."""
    fs, n = 50.0, 60_000
    density = 8.727e-5  # rad/s/sqrt(Hz), 0.3 deg/sqrt(h)
    rrw = math.radians(10.0) / 3600.0  # rad/s/sqrt(s)
    for k_scale in (0.0, 1.0):  # white alone; white and a rate random walk (N extrapolated past it)
        cover, half, err = [], [], []
        for seed in range(30):
            rng = np.random.default_rng(seed)
            y = density * math.sqrt(fs) * rng.standard_normal(n) + np.cumsum(
                rng.normal(0, k_scale * rrw / math.sqrt(fs), n))
            nt = A.noise_terms(A.allan_curve(y, fs))
            cover.append(nt.white_noise_lo <= density <= nt.white_noise_hi)
            half.append((nt.white_noise_hi - nt.white_noise_lo) / 2 / density)
            err.append(nt.white_noise / density - 1)
        assert 0.45 <= np.mean(cover) <= 0.93, (k_scale, np.mean(cover))
        assert np.mean(half) < 2.0 * np.std(err), (k_scale, np.mean(half), np.std(err))
