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


def test_budgets_no_recording_of_the_run_uses_are_pruned(tmp_path, monkeypatch):
    """OUT/warehouse/simulate/noise_budget keeps the entries the run's ok recordings used (listed in
    their states, reused recordings' too) and loses the others and half-written leftovers; a cache
    shared through PDR_BATCH_SIMULATE_CACHE is not touched."""
    from pipeline.run import prune_noise_budget_cache
    from pipeline.set_stages import noise_budget_cache
    from pipeline.state import save_state
    from pipeline.warehouse import partition_key

    monkeypatch.delenv("PDR_BATCH_SIMULATE_CACHE", raising=False)
    out, config = tmp_path / "out", load_config()
    cache = noise_budget_cache(out, config)
    acc = np.tile([0.1, 9.79, 0.2], (200, 1))
    used: list[str] = []
    _noise_budget(_noise(), acc, config, "a", [], cache, used)           # recording a's budget
    other = _noise()
    other.loc[1, "white_noise"] = 3e-4
    used_b: list[str] = []
    _noise_budget(other, acc, config, "b", [], cache, used_b)            # b's, before b changed
    assert len(used) == 1 and (cache / f"{used[0]}.parquet").is_file() and len(list(cache.glob("*.parquet"))) == 2
    (cache / f".{used[0]}.parquet.999-abcdef").write_bytes(b"half")      # a dead run's leftover
    (cache / "README.txt").write_text("not ours")
    save_state(out, partition_key("a"), {"row": {"status": "ok"}, "noise_budget_keys": used})
    save_state(out, partition_key("b"), {"row": {"status": "ok"}, "noise_budget_keys": []})  # b is not static now
    save_state(out, partition_key("c"), {"row": {"status": "failed"}, "noise_budget_keys": used_b})
    rows = [{"recording_id": r, "status": s} for r, s in (("a", "ok"), ("b", "ok"), ("c", "failed"))]
    assert prune_noise_budget_cache(out, config, rows) == 2
    assert sorted(p.name for p in cache.iterdir()) == sorted([f"{used[0]}.parquet", "README.txt"])
    again: list[str] = []
    _noise_budget(_noise(), acc, config, "a", [], cache, again)          # read, not simulated again
    assert again == used
    # a shared cache serves other output folders: left alone
    monkeypatch.setenv("PDR_BATCH_SIMULATE_CACHE", str(tmp_path / "shared"))
    shared = noise_budget_cache(out, config)
    _noise_budget(other, acc, config, "b", [], shared, [])
    assert prune_noise_budget_cache(out, config, rows) == 0 and len(list(shared.glob("*.parquet"))) == 1
