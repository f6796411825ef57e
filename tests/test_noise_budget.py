"""Which gyro axis the PDR noise budget of a static log uses (`recording._noise_budget`)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.config import load_config
from pipeline.recording import _noise_budget


def _noise() -> pd.DataFrame:
    # Gyro noise terms per axis (rad/s/√Hz, rad/s, rad/s/√s); z is the noisiest.
    return pd.DataFrame({
        "sensor": ["gyro"] * 3, "axis": ["x", "y", "z"],
        "white_noise": [1e-4, 2e-4, 8e-4], "bias_instability": [1e-5, 1e-5, 1e-5],
        "rate_random_walk": [np.nan] * 3,
    })


def test_axis_follows_gravity_when_the_log_holds_it():
    acc = np.tile([0.1, 9.79, 0.2], (200, 1))  # y up, m/s²
    warnings: list[str] = []
    df = _noise_budget(_noise(), acc, load_config(), "static", warnings)
    assert set(df["gyro_axis"]) == {"y"}
    assert warnings == []


def test_gravity_free_log_uses_the_noisiest_axis_and_says_so():
    rng = np.random.default_rng(0)
    acc = rng.normal(0.0, 0.02, (200, 3))  # gravity removed: the mean is near 0 m/s², no vertical
    warnings: list[str] = []
    df = _noise_budget(_noise(), acc, load_config(), "static", warnings)
    assert set(df["gyro_axis"]) == {"z"}
    assert len(warnings) == 1 and "noisiest axis, z" in warnings[0]


def test_a_budget_simulated_before_is_read_not_simulated_again(tmp_path, monkeypatch):
    """The Monte Carlo budget depends on the noise terms, [simulate] and the code only: a recording
    processed again with the same terms reads it (the same table, to the bit, its own source), while
    changed terms or a changed [simulate] simulate again."""
    from pipeline import simulate

    calls: list[tuple] = []
    real = simulate.budget_from_noise_terms

    def counted(*args, **kw):
        calls.append(args)
        return real(*args, **kw)

    monkeypatch.setattr(simulate, "budget_from_noise_terms", counted)
    acc = np.tile([0.1, 9.79, 0.2], (200, 1))
    config = load_config()
    plain = _noise_budget(_noise(), acc, config, "rec_a", [])  # no cache: simulated
    first = _noise_budget(_noise(), acc, config, "rec_a", [], tmp_path)
    assert len(calls) == 2 and len(list(tmp_path.glob("*.parquet"))) == 1
    again = _noise_budget(_noise(), acc, config, "rec_b", [], tmp_path)
    assert len(calls) == 2  # read from the cache
    pd.testing.assert_frame_equal(first, plain)
    pd.testing.assert_frame_equal(again.drop(columns="source"), plain.drop(columns="source"))
    assert set(again["source"]) == {"rec_b"} and set(plain["source"]) == {"rec_a"}
    # the Parquet file a recording writes is the same whether its budget was simulated or read
    plain.to_parquet(tmp_path / "plain.parq")
    again.assign(source="rec_a").to_parquet(tmp_path / "again.parq")
    assert (tmp_path / "plain.parq").read_bytes() == (tmp_path / "again.parq").read_bytes()
    # another grade (noise terms) or another [simulate]: simulated again
    other = _noise()
    other.loc[1, "white_noise"] = 3e-4
    _noise_budget(other, acc, config, "rec_c", [], tmp_path)
    assert len(calls) == 3
    changed = load_config(overrides={"simulate": {"step_length_m": 0.8}})
    moved = _noise_budget(_noise(), acc, changed, "rec_a", [], tmp_path)
    assert len(calls) == 4 and not moved["distance_m"].equals(plain["distance_m"])
