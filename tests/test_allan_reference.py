"""Allan deviations against published reference values (NIST SP 1065's NBS14 suite, Stable32).

Sources:
- NBS14 10-point and 1000-point data and their ADEV/OADEV: W. J. Riley, "Handbook of Frequency
  Stability Analysis", NIST Special Publication 1065 (2008), Sect. 12 (the NBS14 test suite),
  pp. 107-108 (a US government work, public domain); the 1000-point data are made by the
  generator printed there, n_{i+1} = 16807 n_i mod 2147483647, n_0 = 1234567890, divided by
  2147483647. The values are as quoted in allantools' tests/nbs14/test_nbs14.py.
- tests/data/allan/phase_dat_oadev_stable32.txt: Stable32's OADEV table of PHASE.DAT (see the
  file's header); PHASE.DAT is the phase of the NBS14 1000-point data.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.signal import allan as A

DATA = Path(__file__).resolve().parent / "data" / "allan"

NBS14_10_FREQ = np.array([892.0, 809.0, 823.0, 798.0, 671.0, 644.0, 883.0, 903.0, 677.0])


def nbs14_1000() -> np.ndarray:
    """The NBS14 1000-point frequency data (NIST SP 1065's generator)."""
    n = [1234567890]
    for _ in range(999):
        n.append((16807 * n[-1]) % 2147483647)
    assert n[1:4] == [395529916, 1209410747, 633705974]  # the first three, printed in SP 1065
    return np.array(n, dtype=np.float64) / 2147483647.0


@pytest.mark.parametrize("overlapping,expected", [
    (False, [91.22945, 115.8082]),  # ADEV, tau = 1, 2
    (True, [91.22945, 85.95287]),  # OADEV
])
def test_nbs14_10_point(overlapping, expected):
    taus, dev, _, _, _ = A.adev(NBS14_10_FREQ, 1.0, [1.0, 2.0], overlapping=overlapping)
    assert list(taus) == [1.0, 2.0]
    np.testing.assert_allclose(dev, expected, rtol=1e-6)


@pytest.mark.parametrize("overlapping,expected", [
    (False, [2.922319e-01, 9.965736e-02, 3.897804e-02]),  # ADEV, tau = 1, 10, 100
    (True, [2.922319e-01, 9.159953e-02, 3.241343e-02]),  # OADEV
])
def test_nbs14_1000_point(overlapping, expected):
    taus, dev, lo, hi, _ = A.adev(nbs14_1000(), 1.0, [1.0, 10.0, 100.0], overlapping=overlapping)
    assert list(taus) == [1.0, 10.0, 100.0]
    np.testing.assert_allclose(dev, expected, rtol=2e-6)
    assert np.all((lo < dev) & (dev < hi))


def test_phase_dat_oadev_matches_stable32_table():
    table = np.loadtxt(DATA / "phase_dat_oadev_stable32.txt", comments="#")
    af, n_terms, sigma = table[:, 0], table[:, 1].astype(int), table[:, 3]
    taus, dev, _, _, n = A.adev(nbs14_1000(), 1.0, af, overlapping=True)
    np.testing.assert_array_equal(taus, af)
    np.testing.assert_array_equal(n, n_terms)
    # Stable32 prints 5 significant digits: ours must round to the printed value
    printed = np.array([float(f"{v:.4e}") for v in dev])
    bad = np.flatnonzero(np.abs(printed - sigma) > 1e-9 * sigma)
    assert bad.size == 0, [(af[i], dev[i], sigma[i]) for i in bad]


def test_cs5071a_intervals_match_stable32():
    # Stable32's 68.3 % interval of every decade tau of the Cs5071A record, rebuilt from its printed
    # sigma, noise type, m and record length: our Greenhall EDF with the plain chi-squared (skew
    # 1) is Stable32's interval to its printed digits (<= 3e-4 relative; m = 1e5: EDF 6.23,
    # [2.1069, 3.8333]e-14). The interval we report also matches the third cumulant; it differs
    # from Stable32's only where the EDF is small: at m = 1e5 the upper bound is 2.5 % lower
    # (the chi-squared interval covers 73 % there, not 68.3 %: test_allan_honesty)
    table = np.loadtxt(DATA / "cs5071a_oadev_stable32.txt", comments="#")
    af, n_terms, alpha = table[:, 0].astype(int), table[:, 2].astype(int), table[:, 3].astype(int)
    lo32, sigma, hi32 = table[:, 4], table[:, 5], table[:, 6]
    n = 556989  # rate samples between the 556990 phase points
    np.testing.assert_array_equal(n + 1 - 2 * af, n_terms)
    edf = np.array([A.edf_greenhall(int(a), int(m), n) for a, m in zip(alpha, af, strict=True)])
    lo, hi = A.chi2_interval(sigma, edf)
    np.testing.assert_allclose(lo, lo32, rtol=3e-4)
    np.testing.assert_allclose(hi, hi32, rtol=3e-4)
    assert edf[-1] == pytest.approx(6.23, abs=0.01)
    skew = A.skew_factor_array(alpha, af, n)
    lo3, hi3 = A.chi2_interval(sigma, edf, skew=skew)
    np.testing.assert_allclose(lo3[:4], lo32[:4], rtol=3e-4)  # EDF ~ 3e5: the same interval
    assert hi3[-1] == pytest.approx(0.975 * hi32[-1], rel=0.005) and lo3[-1] > lo32[-1]
