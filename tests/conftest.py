"""Shared fixtures: where the real recordings live, and a seeded random generator."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(
    __import__("os").environ.get("PDR_SHARED_DATA", ROOT.parent / "shared" / "data")
).resolve()


def shared_set(name: str) -> Path:
    """Path of one real data set in ../shared/data, or skip the test with the reason."""
    path = SHARED_DATA / name
    if not path.is_dir():
        pytest.skip(f"real data set {name!r} not found at {path} (../shared/data is absent on a fresh clone; PDR_SHARED_DATA=/path/to/data points the tests at it)")
    return path


def pytest_addoption(parser):
    parser.addoption("--snapshot-update", action="store_true", default=False,
                     help="rewrite the golden snapshots in tests/snapshots/ instead of comparing with them")


def pytest_configure(config):
    """One simulation cache for the whole session: the sensor-grade tables depend only on the code
    and the [simulate] parameters, so every end-to-end run shares them (pipeline/stages.py, pipeline/set_stages.py)."""
    import os
    import tempfile

    if "PDR_BATCH_SIMULATE_CACHE" not in os.environ:
        os.environ["PDR_BATCH_SIMULATE_CACHE"] = tempfile.mkdtemp(prefix="pdr-batch-simulate-")
        config._pdr_simulate_cache = os.environ["PDR_BATCH_SIMULATE_CACHE"]  # ours: removed at the end


def pytest_unconfigure(config):
    """Remove the session's simulation cache if this session made it (one folder per test run
    otherwise piles up in the temp directory)."""
    import os
    import shutil

    made = getattr(config, "_pdr_simulate_cache", None)
    if made:
        shutil.rmtree(made, ignore_errors=True)
        if os.environ.get("PDR_BATCH_SIMULATE_CACHE") == made:
            del os.environ["PDR_BATCH_SIMULATE_CACHE"]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
