"""The test session's simulation cache (tests/conftest.py) does not outlive the session: removed at
its end, also when it is ended by SIGTERM, and by the next session when it was killed outright
(30 pdr-batch-simulate-* folders of killed sessions had piled up in /tmp)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import OWNER_FILE, SIMULATE_PREFIX, sweep_stale_simulate_caches

CONFTEST = Path(__file__).with_name("conftest.py")


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_the_sweep_removes_the_folders_of_ended_sessions_only(tmp_path):
    dead = tmp_path / f"{SIMULATE_PREFIX}dead"
    live = tmp_path / f"{SIMULATE_PREFIX}live"
    old = tmp_path / f"{SIMULATE_PREFIX}old"          # made before the owner file existed
    fresh = tmp_path / f"{SIMULATE_PREFIX}fresh"
    other = tmp_path / "pdr-perm-x"                   # not a simulation cache: never touched
    for d in (dead, live, old, fresh, other):
        (d / "key").mkdir(parents=True)
        (d / "key" / "t.parquet").write_bytes(b"PAR1")
    (dead / OWNER_FILE).write_text(f"{_dead_pid()}\n")
    (live / OWNER_FILE).write_text(f"{os.getpid()}\n")
    week = time.time() - 7 * 86400
    for p in (old, *old.rglob("*"), other, *other.rglob("*")):
        os.utime(p, (week, week))
    removed = sweep_stale_simulate_caches(tmp_path)
    assert sorted(p.name for p in removed) == sorted([dead.name, old.name])
    assert not dead.exists() and not old.exists()
    assert live.is_dir() and fresh.is_dir() and other.is_dir()


def _session(tmp_path: Path, sleep_s: float) -> tuple[subprocess.Popen, Path]:
    """A pytest session with the project's conftest whose one test sleeps; its temp dir."""
    root = tmp_path / "session"
    root.mkdir(exist_ok=True)
    (root / "conftest.py").write_text(f"exec(compile(open({str(CONFTEST)!r}).read(), {str(CONFTEST)!r}, 'exec'))\n")
    (root / "pytest.ini").write_text("[pytest]\n")
    (root / "test_sleep.py").write_text(f"import time\n\ndef test_sleep():\n    time.sleep({sleep_s})\n")
    tmp = tmp_path / "tmp"
    tmp.mkdir(exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k != "PDR_BATCH_SIMULATE_CACHE"}
    env["TMPDIR"] = str(tmp)
    proc = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-c",
                             str(root / "pytest.ini"), "--rootdir", str(root), str(root / "test_sleep.py")],
                            cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    return proc, tmp


def _wait_for_cache(tmp: Path, proc: subprocess.Popen) -> Path:
    for _ in range(600):
        made = list(tmp.glob(SIMULATE_PREFIX + "*"))
        if made and (made[0] / OWNER_FILE).is_file():
            time.sleep(0.5)  # the session is in its test now
            return made[0]
        assert proc.poll() is None, proc.communicate()[0]
        time.sleep(0.1)
    raise AssertionError("the session made no simulation cache")


@pytest.mark.slow
def test_a_session_ended_by_sigterm_removes_its_cache(tmp_path):
    proc, tmp = _session(tmp_path, 120)
    made = _wait_for_cache(tmp, proc)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert not made.exists()


@pytest.mark.slow
def test_the_cache_of_a_killed_session_is_removed_by_the_next(tmp_path):
    proc, tmp = _session(tmp_path, 120)
    made = _wait_for_cache(tmp, proc)
    proc.kill()
    proc.communicate(timeout=60)
    assert made.exists()  # SIGKILL: nothing of the session ran
    proc, _ = _session(tmp_path, 0)
    out = proc.communicate(timeout=120)[0]
    assert proc.returncode == 0, out
    assert list(tmp.glob(SIMULATE_PREFIX + "*")) == []
