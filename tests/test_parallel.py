"""Where the per-recording tasks run: a process pool and a Dask LocalCluster give the same
tables, and a task that kills its worker fails alone."""
from __future__ import annotations

import os
import re
import threading
from pathlib import Path

import duckdb
import pandas as pd
import pytest

from pipeline.errors import ConfigError
from pipeline.parallel import WORKER_DIED, parse_scheduler, run_tasks, worker_pool
from pipeline.run import run_pipeline
from pipeline.schema import PER_RUN_COLUMNS, RUN_RECORD_TABLES

ROOT = Path(__file__).resolve().parents[1]


def _double_or_die(x: int) -> int:
    """2·x, except that x = 3 kills the worker process at once (as the out-of-memory killer would)."""
    if x == 3:
        os._exit(9)
    return 2 * x


def _collect(jobs: int, scheduler: str | None, n: int = 6) -> dict[int, tuple]:
    got: dict[int, tuple] = {}
    run_tasks(_double_or_die, [(i,) for i in range(n)], jobs, scheduler,
              lambda i, result, error: got.__setitem__(i, (result, error)))
    return got


def test_parse_scheduler():
    assert parse_scheduler("local", 3) == ("local", 3)
    assert parse_scheduler("local:2", 1) == ("local", 2)
    assert parse_scheduler("tcp://10.0.0.5:8786", 1) == ("remote", "tcp://10.0.0.5:8786")
    for bad in ("local:0", "local:x", "cluster"):
        with pytest.raises(ConfigError):
            parse_scheduler(bad, 1)


def test_an_unusable_scheduler_is_refused_before_out_is_touched(tmp_path, monkeypatch):
    sample = ROOT / "data" / "sample"
    with pytest.raises(ConfigError, match="'local', 'local:N'"):
        run_pipeline(sample, tmp_path / "typo", scheduler="lokal", progress=False)
    assert not (tmp_path / "typo").exists()
    # distributed not installed (the dask extra): the message says what to install, no traceback
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else real(name, *a))
    with pytest.raises(ConfigError, match=r"needs Dask distributed: pip install distributed"):
        run_pipeline(sample, tmp_path / "nodask", scheduler="local", progress=False)
    assert not (tmp_path / "nodask").exists()


def test_a_task_that_kills_its_pool_worker_fails_alone():
    got = _collect(jobs=2, scheduler=None)
    assert got[3] == (None, WORKER_DIED)
    assert {i: r for i, (r, e) in got.items() if i != 3} == {0: 0, 1: 2, 2: 4, 4: 8, 5: 10}


#: Held by a thread of the test process while workers start (see the test below).
HELD = threading.Lock()


def _takes_the_held_lock(i: int = 0) -> bool:
    """Whether this worker process gets HELD within 10 s. A worker forked while a thread of its
    parent held the lock inherits it held, by a thread that does not exist in the child: it would
    wait for ever (the CI hang of two forked page workers); the timeout turns that into False."""
    got = HELD.acquire(timeout=10)
    if got:
        HELD.release()
    return got


def test_workers_do_not_inherit_a_lock_another_thread_of_the_run_holds():
    """The run's process has other threads (DuckDB, the progress bar, Dask, the test runner) that
    may hold a lock when it starts workers: the page pool and the recording pool (both
    worker_pool) and the one-at-a-time re-run pools must not copy it."""
    taken, release = threading.Event(), threading.Event()

    def hold() -> None:
        with HELD:
            taken.set()
            release.wait(120)

    holder = threading.Thread(target=hold, daemon=True)
    holder.start()
    assert taken.wait(10)
    try:
        with worker_pool(2) as pool:  # the page pool
            assert [f.result(timeout=120) for f in [pool.submit(_takes_the_held_lock) for _ in range(2)]] == [True, True]
        got: dict[int, tuple] = {}
        run_tasks(_takes_the_held_lock, [(i,) for i in range(3)], 2, None,  # the recording pool
                  lambda i, result, error: got.__setitem__(i, (result, error)))
        assert got == {i: (True, None) for i in range(3)}
    finally:
        release.set()
        holder.join(10)


def _what_the_worker_has(i: int = 0) -> tuple:
    import sys

    return (os.environ.get("PDR_TEST_WORKER_ENV"), os.getcwd(), "scipy.signal" in sys.modules,
            "pipeline.report.allan" in sys.modules, os.getpid())


def test_workers_come_preloaded_with_the_runs_environment_folder_and_path(tmp_path, monkeypatch):
    """Workers forked from the fork server have its libraries imported already (a spawned worker
    imports them again: 0.6–1.8 s of CPU each), yet the environment, working folder and import
    path of the run as they are when the pool starts, not as they were when the server started."""
    import sys

    from pipeline.parallel import start_method

    with worker_pool(1) as pool:  # the fork server runs from here on, in this folder and environment
        assert pool.submit(_what_the_worker_has).result(timeout=120)[0] is None
    monkeypatch.setenv("PDR_TEST_WORKER_ENV", "changed after the server started")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "pdr_test_only_here.py").write_text("def f(i=0):\n    return 'imported from the new path'\n")
    import pdr_test_only_here

    with worker_pool(2) as pool:
        got = [pool.submit(_what_the_worker_has, i).result(timeout=120) for i in range(2)]
        assert pool.submit(pdr_test_only_here.f).result(timeout=120) == "imported from the new path"
    sys.modules.pop("pdr_test_only_here", None)
    for env, cwd, scipy_signal, allan_page, _pid in got:
        assert env == "changed after the server started"
        assert Path(cwd).resolve() == tmp_path.resolve()
        if start_method() == "forkserver":
            assert scipy_signal and allan_page  # preloaded, not imported by the task
    if sys.platform.startswith("linux"):
        assert start_method() == "forkserver"


def test_the_pipeline_starts_processes_in_worker_pool_only():
    """No other process pool, fork or fork-context in the package (a new one would fork a process
    with threads again); subprocess (fork + exec at once) is not concerned."""
    pattern = re.compile(r"ProcessPoolExecutor\(|multiprocessing\.Pool\(|\.Pool\(|os\.fork\(|get_context\(\s*['\"]fork['\"]")
    found = []
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if pattern.search(line):
                found.append(f"{path.relative_to(ROOT)}:{n}")
    assert found == ["pipeline/parallel.py:" + str(_line_of("pipeline/parallel.py", "return cf.ProcessPoolExecutor("))]


def _line_of(rel: str, text: str) -> int:
    return next(n for n, line in enumerate((ROOT / rel).read_text().splitlines(), 1) if text in line)


def test_a_task_that_kills_its_dask_worker_fails_alone():
    pytest.importorskip("distributed")
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        got = _collect(jobs=2, scheduler="local:2")
    assert got[3] == (None, WORKER_DIED)
    assert {i: r for i, (r, e) in got.items() if i != 3} == {0: 0, 1: 2, 2: 4, 4: 8, 5: 10}


def test_a_local_cluster_does_not_flood_stderr():
    """The README promises warnings and failures on stderr, one line each: the LocalCluster's
    nannies log INFO per worker (and a WARNING when they kill a worker at close) in this
    process, and a second cluster on the machine warned that port 8787 was taken."""
    pytest.importorskip("distributed")
    import subprocess
    import sys

    code = ("import logging\n"
            "logging.basicConfig(level=logging.INFO)  # as the CLI on a terminal\n"
            "from pipeline.parallel import run_tasks\n"
            "got = []\n"
            "run_tasks(abs, [(-1,), (-2,), (3,)], 2, 'local:2', lambda i, r, e: got.append((i, r, e)))\n"
            "print(sorted(got))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=300, check=True)
    assert out.stdout.strip() == "[(0, 1, None), (1, 2, None), (2, 3, None)]"
    assert out.stderr.strip() == "", out.stderr


def _tables(out: Path) -> dict[str, pd.DataFrame]:
    """Every result table, rows sorted, without the columns that record when and how long."""
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    try:
        names = [r[0] for r in con.execute("select table_name from information_schema.tables").fetchall()]
        out_tables = {}
        for name in sorted(set(names) - set(RUN_RECORD_TABLES)):
            df = con.execute(f'select * from "{name}"').fetchdf()
            df = df.drop(columns=[c for c in PER_RUN_COLUMNS.get(name, ()) if c in df.columns])
            out_tables[name] = df.sort_values(list(df.columns)).reset_index(drop=True) if len(df) else df
        return out_tables
    finally:
        con.close()


@pytest.fixture(scope="module")
def sample_pool_run(tmp_path_factory):
    """data/sample run with --jobs 2 (a process pool): (summary, OUT)."""
    out = tmp_path_factory.mktemp("pool") / "out"
    return run_pipeline(ROOT / "data" / "sample", out, jobs=2, progress=False), out


@pytest.mark.slow
def test_jobs_2_gives_the_tables_pages_and_figures_of_jobs_1(sample_pool_run, tmp_path):
    """--jobs 2 spreads the per-recording tasks, the simulation, the classifier's fits and the
    pages' figures over two processes: every table, page (but run.md's times) and file is the
    same as one process writes."""
    pool, out2 = sample_pool_run
    one = run_pipeline(ROOT / "data" / "sample", tmp_path / "one", jobs=1, progress=False)
    assert (one.n_ok, one.n_failed) == (pool.n_ok, pool.n_failed) and one.n_ok > 0
    a, b = _tables(tmp_path / "one"), _tables(out2)
    assert a.keys() == b.keys()
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], check_exact=True, obj=name)
    files = sorted(str(p.relative_to(tmp_path / "one")) for d in ("figures", "kalibr")
                   for p in (tmp_path / "one" / d).iterdir())
    assert files == sorted(str(p.relative_to(out2)) for d in ("figures", "kalibr") for p in (out2 / d).iterdir())
    assert any(f.startswith("figures/allan_") for f in files)
    for f in files + [p.name for p in out2.glob("*.md") if p.name != "run.md"]:
        assert (tmp_path / "one" / f).read_bytes() == (out2 / f).read_bytes(), f


@pytest.mark.slow
def test_local_cluster_gives_the_same_tables_as_the_process_pool(sample_pool_run, tmp_path):
    pytest.importorskip("distributed")
    sample = ROOT / "data" / "sample"
    pool, pool_out = sample_pool_run
    dask_run = run_pipeline(sample, tmp_path / "dask", jobs=2, scheduler="local:2", progress=False)
    assert (pool.n_ok, pool.n_failed) == (dask_run.n_ok, dask_run.n_failed) and pool.n_ok > 0
    a, b = _tables(pool_out), _tables(tmp_path / "dask")
    assert a.keys() == b.keys()
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], check_exact=True, obj=name)


def test_stage_timings_are_recorded_and_shown(tmp_path):
    from helpers import recording_row, write_manifest, write_walk

    data = tmp_path / "data"
    for i in range(2):
        write_walk(data / f"w{i}.csv", seed=i)
    write_manifest(data, [recording_row(f"walk {i}", f"w{i}.csv") for i in range(2)])
    summary = run_pipeline(data, tmp_path / "out", jobs=1, progress=False)
    con = duckdb.connect(str(tmp_path / "out" / "results.duckdb"), read_only=True)
    t = con.execute("select * from stage_timings").fetchdf()
    con.close()
    assert set(t["run_id"]) == {summary.run_id}
    per_rec = t[t["phase"] == "recording"]
    assert set(per_rec["recording_id"]) == {"walk 0", "walk 1"}
    assert {"ingest", "preprocess", "steps", "window_features"} <= set(per_rec["stage"])
    assert t.loc[t["phase"] == "set", "recording_id"].isna().all()
    assert {"classify", "step_length_models"} <= set(t.loc[t["phase"] == "set", "stage"])
    # The pages are rendered after the swap, from the read-only database: they are not timed there.
    assert set(t["phase"]) == {"recording", "set", "run"}
    assert (t["seconds"] >= 0).all()
    page = (tmp_path / "out" / "run.md").read_text()
    assert "## Time per stage" in page and "window_features" in page


def test_a_recording_too_long_for_the_memory_budget_fails_alone_before_loading(tmp_path):
    from helpers import recording_row, write_manifest, write_walk

    from pipeline.run import estimated_peak_mb

    data = tmp_path / "data"
    write_walk(data / "short.csv", seed=1, duration_s=20.0)  # 1000 samples at 50 Hz
    write_walk(data / "long.csv", seed=2, duration_s=600.0)  # 30000 samples
    write_manifest(data, [recording_row("short", "short.csv"), recording_row("long", "long.csv")])
    budget = (estimated_peak_mb(1000) + estimated_peak_mb(30000)) / 2
    (data / "pdr-batch.toml").write_text(f"[run]\nmemory_per_worker_mb = {budget}\n")
    summary = run_pipeline(data, tmp_path / "out", jobs=1, progress=False)
    assert (summary.n_ok, summary.n_failed) == (1, 1)
    [(rid, error)] = summary.failures
    # ingest stops reading at the budget's sample count (here after its first batch of rows)
    assert rid == "long" and "too long to process in memory: more than 30000 samples" in error
    assert "not read further" in error and "memory_per_worker_mb" in error
