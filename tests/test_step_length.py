"""Step-length maths (eq. 14–16) worked by hand on the test oracle, and the oracle's ranking."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from step_length_oracle import estimate_distance, fit_K, loo_estimates, rank_models, relative_error

# ----------------------------------------------------------------- eq. 14-16, worked by hand


def test_step_length_maths_hand_worked():
    sums = [10.0, 20.0]  # Σ p^q per walk
    dist = [5.0, 9.0]  # m
    K = fit_K(sums, dist)
    assert K == pytest.approx(14 / 30)  # eq. 14, unequal walks: Σ s_i / Σ Σ p^q
    est = estimate_distance(K, sums)
    assert est == pytest.approx([14 / 3, 28 / 3])  # eq. 15
    assert relative_error(est, dist) == pytest.approx((1 / 3 + 1 / 3) / 14)  # eq. 16
    loo = loo_estimates(sums, dist)
    assert loo == pytest.approx([9 / 20 * 10, 5 / 10 * 20])  # K without the walk predicted
    assert relative_error(loo, dist) == pytest.approx((0.5 + 1.0) / 14)


def test_fit_K_equal_walks_is_chapter_eq14():
    sums = np.array([30.0, 32.0, 28.0])
    sw = 20.0
    assert fit_K(sums, [sw] * 3) == pytest.approx(3 * sw / sums.sum())


def test_fit_K_rejects_bad_input():
    with pytest.raises(ValueError):
        fit_K([], [])
    with pytest.raises(ValueError):
        fit_K([0.0, 0.0], [1.0, 2.0])


def test_rank_models_recovers_exact_model():
    rng = np.random.default_rng(3)
    walks, dist = {}, {}
    for i in range(5):
        p5 = rng.uniform(2, 6, 30)
        walks[f"w{i}"] = pd.DataFrame({f"p{j}": rng.uniform(0.5, 2, 30) for j in range(1, 7)} | {"p5": p5})
        dist[f"w{i}"] = float(np.sum(0.45 * p5**0.25))
    r = rank_models(walks, dist)
    best = r.iloc[0]
    assert (best.pattern, best.q) == ("p5", 0.25)
    assert best.K == pytest.approx(0.45)
    assert best.rel_error_loo == pytest.approx(0.0, abs=1e-12)
    assert list(r["rank"][:3]) == [1, 2, 3]
