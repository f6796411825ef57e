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
