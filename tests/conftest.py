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


#: the file in a session's simulation cache folder naming the pytest process that made it
OWNER_FILE = ".pdr-batch-session-pid"
SIMULATE_PREFIX = "pdr-batch-simulate-"


def _alive(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's live process
    return True


def sweep_stale_simulate_caches(tmp_dir: Path, unowned_age_s: float = 6 * 3600.0) -> list[Path]:
    """Remove the simulation cache folders of test sessions that ended without removing theirs
    (killed: SIGKILL, a timeout, a lost terminal), and return them. A folder is a session's when
    it is named ``pdr-batch-simulate-*`` and either names in OWNER_FILE a process that no longer
    runs, or has no OWNER_FILE (made before it existed) and nothing in it changed for
    ``unowned_age_s`` s. A live session's folder and anything else in the temp directory are left."""
    import shutil
    import time

    removed = []
    for folder in sorted(tmp_dir.glob(SIMULATE_PREFIX + "*")):
        if not folder.is_dir() or folder.is_symlink():
            continue
        owner = folder / OWNER_FILE
        try:
            if owner.is_file():
                stale = not _alive(int(owner.read_text().split()[0]))
            else:
                newest = max((p.stat().st_mtime for p in [folder, *folder.rglob("*")]), default=0.0)
                stale = time.time() - newest > unowned_age_s
        except (OSError, ValueError, IndexError):
            continue
        if stale:
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def pytest_configure(config):
    """One simulation cache for the whole session: the sensor-grade tables depend only on the code
    and the [simulate] parameters, so every end-to-end run shares them (pipeline/stages.py, pipeline/set_stages.py).
    The folder names its session's process, so that a later session removes it when this one
    was killed before pytest_unconfigure; SIGTERM ends the session as Ctrl-C does (teardown and
    pytest_unconfigure run)."""
    import os
    import signal
    import tempfile

    if "PDR_BATCH_SIMULATE_CACHE" not in os.environ:
        sweep_stale_simulate_caches(Path(tempfile.gettempdir()))
        made = tempfile.mkdtemp(prefix=SIMULATE_PREFIX)
        (Path(made) / OWNER_FILE).write_text(f"{os.getpid()}\n")
        os.environ["PDR_BATCH_SIMULATE_CACHE"] = made
        config._pdr_simulate_cache = made  # ours: removed at the end
        if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
            def interrupted(signum, frame):
                raise KeyboardInterrupt(f"signal {signum}")
            signal.signal(signal.SIGTERM, interrupted)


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
