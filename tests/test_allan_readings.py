"""How the noise terms are read from an Allan curve (new-user findings N2 b, c, h): periodic
components (IEEE Std 952 sinusoidal term) against allantools, their detection and the terms read
around them; B at the flat region's first minimum; noise types that agree with the curve's slope.
The ADIS16405 record of the finding is the real-data case, allantools the oracle."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from conftest import shared_set
from test_allan import flicker_noise, rate_random_walk, white_noise

from pipeline.grades import G0_M_S2
from pipeline.signal import allan as A
from pipeline.signal.allan.periodic import line_allan_variance, periodic_lines, periodic_share

allantools = pytest.importorskip("allantools")

TAUS = np.array([0.08, 0.16, 0.32, 0.5, 0.64, 1.0, 1.28, 2.56, 5.12])


def _sine_and_white(rng, n=400_000, fs=100.0, amp=0.01, f0=0.565, density=0.004):
    t = np.arange(n) / fs
    return amp * np.sin(2 * np.pi * f0 * t + 0.3) + white_noise(n, fs, density, rng)


def test_line_allan_variance_is_ieee952_sinusoid_and_allantools(rng):
    """A 0.565 Hz sinusoid of amplitude A in white noise N: the line found in the spectrum has rms
    A/sqrt(2), and its Allan variance is IEEE 952's A^2 sin^4(pi f0 tau) / (pi f0 tau)^2, which is
    what allantools' overlapping Allan variance holds above the white noise's N^2 / tau."""
    fs, amp, f0, density = 100.0, 0.01, 0.565, 0.004
    y = _sine_and_white(rng, fs=fs, amp=amp, f0=f0, density=density)
    lines = periodic_lines(y, fs)
    assert len(lines) == 1
    assert lines[0].f_hz == pytest.approx(f0, abs=fs / (1 << 15))  # within a bin of the Welch spectrum
    assert lines[0].rms == pytest.approx(amp / math.sqrt(2), rel=0.02)
    t, d, _, _ = allantools.oadev(y, rate=fs, data_type="freq", taus=TAUS)
    x = np.pi * f0 * t
    ieee = amp**2 * np.sin(x) ** 4 / x**2
    got = line_allan_variance(lines, t)
    big = ieee > 0.2 * d**2  # where the sinusoid holds a fifth of the variance or more
    assert big.sum() >= 4
    np.testing.assert_allclose(got[big], ieee[big], rtol=0.03)
    np.testing.assert_allclose(got[big], d[big] ** 2 - density**2 / t[big], rtol=0.1)  # allantools' own scatter
    share = periodic_share(lines, t, d)
    np.testing.assert_allclose(share[big], 1 - density**2 / t[big] / d[big] ** 2, atol=0.05)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_power_law_noise_has_no_line(seed):
    """White, flicker and rate-random-walk noise: no line, no periodic share, no warning."""
    rng = np.random.default_rng(seed)
    fs, n = 100.0, 300_000
    y = white_noise(n, fs, 0.004, rng) + flicker_noise(n, fs, 0.002, rng) + rate_random_walk(n, fs, 2e-5, rng)
    assert periodic_lines(y, fs) == []
    allan, noise = A.characterise(fs, np.column_stack([y, y[::-1], -y]), None)
    assert allan["periodic_share"].max() < 0.01
    assert noise["periodic_hz"].isna().all()
    assert not noise["warnings"].str.contains("periodic").any()


def test_a_sinusoid_is_named_and_left_out_of_the_noise_terms(rng):
    """White noise, a flicker floor and a 0.565 Hz sinusoid (the ADIS16405 accelerometers' case):
    the warning names the line and the taus it affects, the allan table gives each tau's periodic
    share, N is read from the taus without it (the white noise's own density), and the model fit
    gives the terms of the same noise without the sinusoid."""
    fs, n, density = 100.0, 600_000, 0.0036
    t = np.arange(n) / fs
    base = white_noise(n, fs, density, rng) + flicker_noise(n, fs, 0.003, rng)
    acc = np.column_stack([base, base + 0.0058 * np.sin(2 * np.pi * 0.565 * t + 1.0), base[::-1]])
    allan, noise = A.characterise(fs, acc, None)
    noise = noise.set_index("axis")
    assert noise.loc["y", "periodic_hz"] == pytest.approx(0.565, abs=0.005)
    assert noise.loc["y", "periodic_rms"] == pytest.approx(0.0058 / math.sqrt(2), rel=0.05)
    w = noise.loc["y", "warnings"]
    assert "periodic disturbance: a spectral line at 0.565 Hz (period 1.77 s" in w
    assert "left out of the N, B and K readings and the model fit" in w
    assert "filtered or correlated" not in w
    assert noise[["periodic_hz"]].drop(index="y").isna().all().all()
    ov = allan[(allan["axis"] == "y") & (allan["method"] == "overlapping")].set_index("tau_s")
    assert ov.loc[0.64, "periodic_share"] > 0.3 and ov.loc[0.04, "periodic_share"] < 0.01
    assert noise.loc["y", "white_noise"] == pytest.approx(density, rel=0.02)
    assert noise.loc["y", "white_noise"] == pytest.approx(noise.loc["x", "white_noise"], rel=0.02)
    for term in ("fit_white_noise", "fit_bias_instability"):  # the fit sees the noise, not the sinusoid
        assert noise.loc["y", term] == pytest.approx(noise.loc["x", term], rel=0.02)


@pytest.fixture(scope="module")
def adis1():
    """ADIS16405 unit 1 (2.8 h at rest): (acc [m/s^2], gyro [rad/s], allan, noise_parameters)."""
    path = shared_set("adis16405-static") / "adis_16405_imu1_100Hz.csv.gz"
    df = pd.read_csv(path)
    df.columns = [c.strip() for c in df.columns]
    acc = df[["acc_x_g", "acc_y_g", "acc_z_g"]].to_numpy(float) * G0_M_S2
    gyro = np.radians(df[["gyro_x_dps", "gyro_y_dps", "gyro_z_dps"]].to_numpy(float))
    allan, noise = A.characterise(100.0, acc, gyro)
    return acc, gyro, allan, noise.set_index(["sensor", "axis"])


@pytest.mark.slow
def test_adis16405_accelerometers_have_a_0565_hz_line_the_gyros_none(adis1):
    """The finding's data: the ADIS16405 accelerometers carry a 0.565 Hz line (in the raw file, not
    made by the pipeline), the gyros none. acc y/z N (Kalibr's accelerometer noise density) equals
    the white noise that allantools shows at tau 0.04-0.16 s, where the curve is on the -1/2 slope
    and the line holds < 10 % of the variance (before: +4 %, from tau = 2.56 s on the far side of
    the line's hump, and not marked extrapolated)."""
    acc, _, _, noise = adis1
    assert noise.loc["gyro", "periodic_hz"].isna().all()
    np.testing.assert_allclose(noise.loc["acc", "periodic_hz"], 0.565, atol=0.005)
    for k, axis in ((1, "y"), (2, "z")):
        taus = np.array([0.04, 0.08, 0.16])
        t, d, _, _ = allantools.oadev(acc[:, k], rate=100.0, data_type="freq", taus=taus)
        white = float(np.exp(np.mean(np.log(d * np.sqrt(t)))))
        assert noise.loc[("acc", axis), "white_noise"] == pytest.approx(white, rel=0.025)
        assert noise.loc[("acc", axis), "white_noise_extrapolated"]
    # acc x reads N from the one tau 0.08 s: its interval spans the readings at 0.04 and 0.16 s
    # (newuser6 M8: it was +-0.17 %, the sampling error of that one point)
    t, d, _, _ = allantools.oadev(acc[:, 0], rate=100.0, data_type="freq", taus=np.array([0.04, 0.16]))
    lo, hi = noise.loc[("acc", "x"), "white_noise_lo"], noise.loc[("acc", "x"), "white_noise_hi"]
    assert np.all((lo <= d * np.sqrt(t) * 1.001) & (d * np.sqrt(t) <= hi * 1.001)), (lo, hi, d * np.sqrt(t))


@pytest.mark.slow
def test_adis16405_gyro_x_bias_instability_at_the_first_minimum(adis1):
    """Gyro x levels off at 81.92 s (allantools 1.2327e-4) and dips within the scatter to
    9.1e-5 at 1311 s (EDF ~6): B is read at the first minimum (chapter 2.1.2: the value at the
    flat region; allantools / 0.664), the page says so, and B's interval reaches down to the dip
    (N2 b: it was [1.74e-4, 1.99e-4], as if the choice of tau were certain)."""
    _, gyro, _, noise = adis1
    t, d, _, _ = allantools.oadev(gyro[:, 0], rate=100.0, data_type="freq", taus=np.array([81.92, 1310.72]))
    r = noise.loc[("gyro", "x")]
    assert r["tau_bias_instability_s"] == pytest.approx(81.92)
    assert r["bias_instability"] == pytest.approx(d[0] / 0.664, rel=1e-9)
    assert not r["bias_instability_bound"]
    assert r["bias_instability_lo"] == pytest.approx(d[1] / 0.664, rel=1e-9)
    assert "read at the flat region's first minimum (tau = 81.9 s); the curve dips to 9.1e-05 at tau = 1.31e+03 s" \
        in r["warnings"]


@pytest.mark.slow
def test_adis16405_gyro_noise_type_follows_the_flat_curve(adis1):
    """Gyro x is flat from 82 s on (slope -0.06 over 41-164 s): flicker (alpha -1), not random-walk
    FM (-2, +1/2 slope), which lag-1 read there (N2 c). Gyro y and z rise after their floor:
    -2 stays where lag-1 finds it."""
    _, _, allan, _ = adis1
    ov = allan[(allan["sensor"] == "gyro") & (allan["method"] == "overlapping")]
    alpha = ov.pivot_table(index="tau_s", columns="axis", values="noise_alpha", aggfunc="first")
    assert (alpha.loc[81.92:, "x"] == -1).all()
    assert (alpha.loc[327.68:, ["y", "z"]] == -2).all().all()


def test_first_floor_minimum_and_a_significant_fall_after_it():
    """A white + flicker + RRW curve (floor 2.30e-4 at 128 s, EDF 234) whose last point (2048 s,
    EDF 15, below min_edf) lies lower: within the scatter (2.1e-4), B is read at the first minimum
    and its interval covers the reading there; far below it (0.9e-4), the curve still falls and B
    is an upper bound."""
    from pipeline.signal.allan.curve import AllanCurve

    taus = 2.0 ** np.arange(0, 12)
    base = np.sqrt(1e-3**2 / taus + 2e-4**2 + 1.1e-5**2 * taus / 3)
    edf = 3e4 / taus
    rel = 1.4 / np.sqrt(edf)

    def terms(last):
        d = base.copy()
        d[-1] = last
        return A.noise_terms(AllanCurve(
            taus=taus, adev=d, adev_lo=d * (1 - rel), adev_hi=d * (1 + rel), n=np.full(taus.size, 100), edf=edf,
            alpha=np.full(taus.size, -1), overlapping=True, n_samples=4_000_000, rate=100.0, confidence=A.ONE_SIGMA))

    nt = terms(2.1e-4)
    assert nt.tau_bias_instability_s == 128.0 and nt.bias_instability == pytest.approx(base[7] / 0.664)
    assert not nt.bias_instability_bound and nt.bias_instability_lo <= 2.1e-4 / 0.664 < nt.bias_instability
    assert any("read at the flat region's first minimum (tau = 128 s); the curve dips to 0.00021" in w
               for w in nt.warnings)
    low = terms(0.9e-4)
    assert low.tau_bias_instability_s == 128.0 and low.bias_instability_bound and low.bias_instability_lo == 0.0
    assert any("falls below the first minimum" in w for w in low.warnings)


def test_flat_region_is_read_where_it_begins():
    """Of two firm points of one floor (2.0 then, within its interval, 1.95), the first is read; a
    lower point beyond the first one's interval is the floor itself."""
    from pipeline.signal.allan.terms import _first_floor_minimum

    d = np.array([5.0, 3.0, 2.0, 2.1, 1.95, 2.4])
    assert _first_floor_minimum(d, d * 0.95, np.arange(d.size)) == 2
    assert _first_floor_minimum(d, d * 0.99, np.arange(d.size)) == 4
    d2 = np.array([3.0, 3.1, 2.0, 1.5, 1.6])  # a kink at the shortest tau is no floor
    assert _first_floor_minimum(d2, d2 * 0.95, np.arange(d2.size)) == 3


def test_welch_psd_is_scipys(rng):
    """The blocked Welch estimate equals scipy.signal.welch (Hann, half overlap, mean removed)."""
    import scipy.signal

    from pipeline.signal.allan.periodic import welch_psd

    y = rng.standard_normal(100_003) + 3.0
    f, p, k = welch_psd(y, 50.0, 2048)
    f2, p2 = scipy.signal.welch(y, fs=50.0, nperseg=2048, noverlap=1024, detrend="constant")
    np.testing.assert_array_equal(f, f2)
    np.testing.assert_allclose(p, p2, rtol=1e-12)
    assert k == (y.size - 2048) // 1024 + 1
