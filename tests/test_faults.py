"""Faults: kills at each phase, locks, special files, query escapes, a folder that is not ours,
bad configuration values, a full disk. Nothing is lost, nothing escapes, nothing hangs.

The kill tests run the real CLI (`python -m pipeline run`) in a subprocess that the hook
``PDR_BATCH_FAULT=kill:<phase>`` (pipeline.run.fault_point) SIGKILLs at a named phase.
"""
from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import duckdb
import pytest
from helpers import children_of, recording_row, write_manifest, write_walk
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from pipeline import db as dbm
from pipeline import run as runmod
from pipeline import schema
from pipeline.cli import app
from pipeline.config import load_config
from pipeline.errors import ConfigError
from pipeline.schema import PER_RUN_COLUMNS, RUN_RECORD_TABLES

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


class Hung(BaseException):
    """Raised by :func:`no_hang`. Not an OSError (TimeoutError is one): code that catches OSError
    around a blocking open swallowed it, so a 60-s hang on a FIFO passed as a refusal."""


@contextmanager
def no_hang(seconds: float = 60.0):
    """Fail (instead of hanging the suite) when the block takes longer than ``seconds``."""

    def alarm(signum, frame):
        raise Hung(f"blocked for more than {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def make_folder(data: Path, n: int = 2) -> Path:
    for i in range(n):
        write_walk(data / f"w{i}.csv", seed=i, duration_s=12.0)
    write_manifest(data, [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(n)])
    return data


def cli(*args: str, env: dict | None = None, timeout: float = 300.0, user: str | None = None) -> subprocess.CompletedProcess:
    """The real CLI in a subprocess (run from the source tree)."""
    cmd = [sys.executable, "-m", "pipeline", *args]
    if user is not None:
        cmd = ["setpriv", f"--reuid={user}", "--regid=nogroup", "--clear-groups", *cmd]
    full_env = {k: v for k, v in os.environ.items() if k != "PDR_BATCH_FAULT"}
    full_env.update(PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.run(cmd, cwd=ROOT, env=full_env, capture_output=True, text=True, timeout=timeout)


def public_tables(out: Path) -> dict[str, list]:
    """Every table's rows, without what differs between equal runs (times, run ids, reuse)."""
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    try:
        out_rows = {}
        for table in sorted(dbm.table_names(con) - set(RUN_RECORD_TABLES)):
            volatile = PER_RUN_COLUMNS.get(table, ())
            cols = [r[0] for r in con.execute(f'describe "{table}"').fetchall() if r[0] not in volatile]
            sel = ", ".join(f'"{c}"' for c in cols)
            out_rows[table] = (cols, con.execute(f'select {sel} from "{table}" order by all').fetchall())
        return out_rows
    finally:
        con.close()


def run_ids(out: Path) -> list[str]:
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    try:
        return [r[0] for r in con.execute("select run_id from runs order by started_at").fetchall()]
    finally:
        con.close()



def dead(pid: int) -> bool:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    return "\nState:\tZ" in text


# ---------------------------------------------------------------------------------------------
# Special files: refused with a message, never waited on
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["recordings.csv", "segments.csv", "events.csv", "pdr-batch.toml"])
@pytest.mark.parametrize("command", ["check", "run"])
def test_a_fifo_in_place_of_a_manifest_file_is_refused_at_once(tmp_path, name, command):
    data = make_folder(tmp_path / "data")
    target = data / name
    target.unlink(missing_ok=True)
    os.mkfifo(target)
    args = [command, str(data)] + (["--out", str(tmp_path / "out"), "-q"] if command == "run" else [])
    with no_hang(60):
        res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "FIFO" in res.output and name in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


# ---------------------------------------------------------------------------------------------
# query is a sandbox
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def done_run(tmp_path_factory):
    """One finished run (module-wide), copied by the tests that change it."""
    base = tmp_path_factory.mktemp("done")
    data = make_folder(base / "data", n=2)
    out = base / "out"
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q", "-j", "1"])
    assert res.exit_code == 0, res.output
    return data, out


@pytest.mark.parametrize("sql", [
    "copy (select 'x') to '{out}/run.md'",
    "copy (select 'x' as a) to '{tmp}/any.csv'",
    "copy recordings to '{tmp}/any.parquet' (format parquet)",
    "export database '{tmp}/exported'",
    "attach '{tmp}/other.duckdb' as o (read_write); drop table o.keep",
    "attach '{tmp}/other.duckdb' as o",
    "install httpfs",
    "load httpfs",
    "set enable_external_access = true",
    "reset lock_configuration",
    "select * from read_csv('{tmp}/secret.csv')",
    "select * from glob('{tmp}/*')",
])
def test_query_cannot_escape(done_run, tmp_path, sql):
    _, out = done_run
    other = tmp_path / "other.duckdb"
    with duckdb.connect(str(other)) as con:
        con.execute("create table keep as select 42 as answer")
    (tmp_path / "secret.csv").write_text("a\n1\n")
    before = {p: p.read_bytes() for p in [*out.glob("*.md"), out / "results.duckdb", other]}
    res = runner.invoke(app, ["query", str(out), sql.format(out=out, tmp=tmp_path)])
    assert res.exit_code == 2, res.output
    assert "pdr-batch:" in res.output
    after = {p: p.read_bytes() for p in before}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.duckdb", "secret.csv"]
    with duckdb.connect(str(other), read_only=True) as con:
        assert con.execute("select answer from keep").fetchone() == (42,)


def test_query_still_reads_the_tables(done_run):
    _, out = done_run
    res = runner.invoke(app, ["query", str(out), "select count(*) as n from recordings", "-f", "csv"])
    assert res.exit_code == 0 and res.output.split() == ["n", "2"]


@pytest.mark.parametrize("kind", ["fifo", "socket", "device"])
def test_a_special_recording_file_fails_alone(done_run, tmp_path, kind):
    data_done, done = done_run
    data = tmp_path / "data"
    shutil.copytree(data_done, data)
    out = tmp_path / "out"
    shutil.copytree(done, out)
    special = data / "x.csv"
    if kind == "fifo":
        os.mkfifo(special)
    elif kind == "socket":
        sock = socket.socket(socket.AF_UNIX)
        sock.bind(str(special))
    else:
        special.symlink_to("/dev/zero")
    rows = [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(2)] + [recording_row("special", "x.csv")]
    write_manifest(data, rows)
    with no_hang(120):
        res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q", "-j", "1"])
    assert res.exit_code == 1, res.output
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    status = dict(con.execute("select recording_id, status from recordings").fetchall())
    error = con.execute("select error from recordings where recording_id = 'special'").fetchone()[0]
    con.close()
    assert status == {"walk 0": "ok", "walk 1": "ok", "special": "failed"}
    assert "only a regular file" in error


# ---------------------------------------------------------------------------------------------
# A folder that is not ours
# ---------------------------------------------------------------------------------------------

def _users_folder(path: Path) -> dict[Path, bytes]:
    path.mkdir(parents=True)
    with duckdb.connect(str(path / "results.duckdb")) as con:
        con.execute("create table thesis_data as select 1 as x")
    (path / "run.md").write_text("my notes\n")
    (path / "classify.md").write_text("my chapter\n")
    return {p: p.read_bytes() for p in path.iterdir()}


@pytest.mark.parametrize("command", ["run", "simulate", "report"])
def test_a_users_folder_is_not_overwritten(done_run, tmp_path, command):
    data, _ = done_run
    out = tmp_path / "mine"
    before = _users_folder(out)
    args = {"run": ["run", str(data), "--out", str(out), "-q"], "simulate": ["simulate", "--out", str(out)],
            "report": ["report", str(out)]}[command]
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "not written by pdr-batch" in res.output and "--force" in res.output
    assert {p: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.slow  # an end-to-end run of its own (3-4 s)
def test_force_writes_into_a_users_folder_and_marks_it(done_run, tmp_path):
    data, _ = done_run
    out = tmp_path / "mine"
    _users_folder(out)
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q", "--force"])
    assert res.exit_code == 0, res.output
    assert (out / dbm.MARKER_NAME).is_file()
    assert "thesis_data" not in dbm.table_names(duckdb.connect(str(out / "results.duckdb"), read_only=True))
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])  # ours now
    assert res.exit_code == 0, res.output


def test_an_output_folder_of_an_older_version_without_marker_is_ours(done_run, tmp_path):
    data, done = done_run
    out = tmp_path / "old"
    shutil.copytree(done, out)
    (out / dbm.MARKER_NAME).unlink()
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("case", ["file", "file-parent"])
def test_out_that_is_a_file_is_a_message(done_run, tmp_path, case):
    data, _ = done_run
    target = tmp_path / "f"
    target.write_text("x")
    out = target if case == "file" else target / "sub"
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert res.exit_code == 2, res.output
    assert "is a file, not a folder" in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


# ---------------------------------------------------------------------------------------------
# Leftovers, history, column order, pages
# ---------------------------------------------------------------------------------------------

def test_leftover_build_files_of_a_dead_run_are_removed(done_run, tmp_path, caplog):
    data, done = done_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    junk = [out / ".results.duckdb.building-999999", out / ".results.duckdb.building-999999.wal",
            out / ".run.md.tmp-999999-abcdef", out / "warehouse" / "state" / "x.json.tmp"]
    for p in junk:
        p.write_bytes(b"\0" * 1000)
    (out / dbm.LOCK_NAME).write_text("999999")  # the dead run's pid, lock not held
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    assert not [p for p in junk if p.exists()]
    assert "pid 999999" in caplog.text and "did not finish" in caplog.text


@contextlib.contextmanager
def holding_open(db):
    """Another process (a user's `duckdb` shell) holding the database ``db`` open read-write."""
    holder = subprocess.Popen([sys.executable, "-c", "import duckdb, sys, time; c = duckdb.connect(sys.argv[1]); "
                               "print('ready', flush=True); time.sleep(120)", str(db)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "ready"
        yield holder
    finally:
        holder.kill()
        holder.wait()


def test_history_that_cannot_be_read_stops_the_run(done_run, tmp_path):
    data, done = done_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    db = out / "results.duckdb"
    with holding_open(db):
        res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert res.exit_code == 2, res.output
    assert "cannot read the run history" in res.output
    assert run_ids(out) == run_ids(done)


def test_recordings_columns_keep_their_order_when_rows_are_reused(done_run, tmp_path):
    data, done = done_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    write_walk(data / "w1.csv", seed=77, duration_s=12.0)  # walk 0 reused, walk 1 processed
    try:
        res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    finally:
        write_walk(data / "w1.csv", seed=1, duration_s=12.0)
    assert res.exit_code == 0, res.output
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    cols = [r[0] for r in con.execute("describe recordings").fetchall()]
    reused = dict(con.execute("select recording_id, reused from recordings").fetchall())
    con.close()
    assert reused == {"walk 0": True, "walk 1": False}
    assert cols == [c.name for c in schema.table("recordings").all_columns]


@pytest.mark.slow  # an end-to-end run of its own (3-4 s)
def test_two_concurrent_reports_both_succeed(done_run, tmp_path):
    _, done = done_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    procs = [subprocess.Popen([sys.executable, "-m", "pipeline", "report", str(out)], cwd=ROOT,
                              env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    assert [rc for rc, _ in results] == [0, 0], results
    assert not list(out.glob(".*.tmp-*"))
    assert f"`{run_ids(out)[-1]}`" in (out / "run.md").read_text()


def test_report_waits_for_the_lock(done_run, tmp_path):
    _, done = done_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    (out / "run.md").unlink()
    got: list = []
    with dbm.run_lock(out):
        worker = threading.Thread(target=lambda: got.append(runmod.rebuild_reports(out)))
        worker.start()
        time.sleep(1.0)
        assert worker.is_alive() and not (out / "run.md").exists()  # waiting, not writing
    worker.join(300)
    assert got and (out / "run.md").exists()


# ---------------------------------------------------------------------------------------------
# Kills at each phase (real subprocess runs)
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def kill_setup(tmp_path_factory):
    """A data folder of 4 recordings, a previous OUT (run on the first 2) and a clean OUT of all 4."""
    base = tmp_path_factory.mktemp("kill")
    data = make_folder(base / "data", n=4)
    prev_data = base / "prev"
    prev_data.mkdir()
    for i in range(2):
        shutil.copy(data / f"w{i}.csv", prev_data / f"w{i}.csv")
    write_manifest(prev_data, [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(2)])
    previous = base / "previous"
    res = cli("run", str(prev_data), "--out", str(previous), "-q", "-j", "2")
    assert res.returncode == 0, res.stderr
    clean = base / "clean"
    res = cli("run", str(data), "--out", str(clean), "-q", "-j", "2")
    assert res.returncode == 0, res.stderr
    return data, previous, clean


@pytest.mark.slow
@pytest.mark.parametrize("phase", ["workers", "build", "swap", "pages"])
def test_a_kill_at_any_phase_is_recovered_by_the_next_run(kill_setup, tmp_path, phase):
    data, previous, clean = kill_setup
    out = tmp_path / "out"
    shutil.copytree(previous, out)
    before_db = (out / "results.duckdb").read_bytes()
    res = cli("run", str(data), "--out", str(out), "-q", "-j", "2", env={"PDR_BATCH_FAULT": f"kill:{phase}"})
    assert res.returncode == -signal.SIGKILL, res.stderr
    m = re.search(r"children ([\d ]*)", res.stderr)
    children = [int(p) for p in m.group(1).split()] if m else []
    if phase in ("workers", "pages"):  # the recording workers; the page workers (-j 2)
        assert children, res.stderr
    deadline = time.monotonic() + 10
    while not all(dead(p) for p in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert all(dead(p) for p in children), "worker processes outlived the killed run"
    assert dbm.lock_is_free(out)
    if phase in ("workers", "build"):  # killed before the swap: the previous results, untouched
        assert (out / "results.duckdb").read_bytes() == before_db
    else:  # killed after the swap: the new database; the page describes a run that is in it
        assert len(run_ids(out)) == 2
    page_id = re.search(r"run id: `([^`]+)`", (out / "run.md").read_text()).group(1)
    assert page_id in run_ids(out)
    res = cli("run", str(data), "--out", str(out), "-q", "-j", "2")
    assert res.returncode == 0, res.stderr
    assert "did not finish" in res.stderr
    assert not list(out.glob(".results.duckdb.building-*")) and not list(out.glob(".*.tmp-*"))
    assert public_tables(out) == public_tables(clean)
    assert f"`{run_ids(out)[-1]}`" in (out / "run.md").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("phase, sig", [("workers", signal.SIGTERM), ("build", signal.SIGTERM), ("pages", signal.SIGTERM),
                                        ("workers", signal.SIGINT)], ids=["workers", "build", "pages", "ctrl-c"])
def test_sigterm_stops_a_run_as_ctrl_c_does(kill_setup, tmp_path, phase, sig):
    """SIGTERM to the run's process alone (kill, cron, a container's stop) at a named phase, or
    Ctrl-C (SIGINT to the run's whole process group, its workers too): the run stops its workers,
    removes its half-built database, frees the lock, says so on stderr and exits 128 + the signal;
    before the swap the previous results are untouched; the next run needs no recovery."""
    data, previous, clean = kill_setup
    out = tmp_path / "out"
    shutil.copytree(previous, out)
    before_db = (out / "results.duckdb").read_bytes()
    env = {k: v for k, v in os.environ.items() if k != "PDR_BATCH_FAULT"}
    env.update(PYTHONPATH=str(ROOT), PDR_BATCH_FAULT=f"stop:{phase}")
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "run", str(data), "--out", str(out), "-q", "-j", "2"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,  # its own process group, as a terminal's foreground job
                            # SIGINT as a terminal leaves it (a test session started in the background ignores it)
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 300
        while "\nState:\tT" not in Path(f"/proc/{proc.pid}/status").read_text():  # stopped at the phase
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        children = children_of(proc.pid)
        if phase in ("workers", "pages"):
            assert children  # the recording workers; the page workers (-j 2)
        if sig == signal.SIGINT:
            os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the whole foreground group
            os.killpg(proc.pid, signal.SIGCONT)
        else:
            proc.send_signal(sig)
            proc.send_signal(signal.SIGCONT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, err
    assert ("stopped by SIGTERM" if sig == signal.SIGTERM else "interrupted (Ctrl-C)") in err and "Traceback" not in err
    deadline = time.monotonic() + 10
    while not all(dead(p) for p in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert all(dead(p) for p in children), "worker processes outlived the stopped run"
    assert dbm.lock_is_free(out) and (out / dbm.LOCK_NAME).read_text() == ""  # released, not taken over
    assert not list(out.glob(".results.duckdb.building-*"))
    if phase in ("workers", "build"):
        assert (out / "results.duckdb").read_bytes() == before_db
    res = cli("run", str(data), "--out", str(out), "-q", "-j", "2")
    assert res.returncode == 0, res.stderr
    assert "did not finish" not in res.stderr  # nothing to recover from
    assert public_tables(out) == public_tables(clean)


def test_a_task_whose_run_has_ended_writes_nothing(tmp_path):
    """A Dask worker runs on after its client is gone: the task sees that OUT's lock no longer
    names its run and stops before its next stage, without saving a state (pipeline.run.abandoned)."""
    from pipeline.config import load_config
    from pipeline.manifest import read_manifest
    from pipeline.state import load_state
    from pipeline.warehouse import partition_key

    data = make_folder(tmp_path / "data", n=1)
    spec = read_manifest(data).recordings[0]
    out = tmp_path / "out"
    out.mkdir()
    (out / dbm.LOCK_NAME).write_text("")  # the run that submitted the task has ended
    row = runmod.recording_task(spec, str(data), str(out), load_config(), {}, owner="12345")
    assert row["status"] == "failed" and row["error"] == runmod.ABANDONED
    assert load_state(out, partition_key(spec.recording_id)) is None
    (out / dbm.LOCK_NAME).write_text("12345")  # its run still holds OUT
    assert runmod.recording_task(spec, str(data), str(out), load_config(), {}, owner="12345")["status"] == "ok"


# ---------------------------------------------------------------------------------------------
# Configuration values: validated at load, the key and the allowed range in the message, exit 2
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("toml, words", [
    ("[ingest]\nacc_norm_range_ms2 = [40.0]\n", ["acc_norm_range_ms2", "two numbers", "[40.0]"]),
    ("[ingest]\nacc_norm_range_ms2 = [40.0, 3.0]\n", ["acc_norm_range_ms2 high", "(40.0, inf]"]),
    ("[ingest]\nmin_duration_s = -1\n", ["min_duration_s", "[0.0, inf]", "-1"]),
    ("[ingest]\nmin_samples = -5\n", ["min_samples", "[2, inf]", "-5"]),
    ("[ingest]\nmax_out_of_order_fraction = 5.0\n", ["max_out_of_order_fraction", "[0.0, 1.0]", "5.0"]),
    ("[run]\njobs = -3\n", ["jobs", "[0, 512]", "-3"]),
    ("[steps]\nmin_step_interval_s = nan\n", ["min_step_interval_s", "nan"]),
    ("[classify]\nmodels = [1, 2]\n", ["models", "names"]),
])
@pytest.mark.parametrize("command", ["check", "run"])
def test_bad_configuration_values_exit_2_naming_key_and_range(tmp_path, toml, words, command):
    data = make_folder(tmp_path / "data", n=1)
    (data / "pdr-batch.toml").write_text(toml)
    args = [command, str(data)] + (["--out", str(tmp_path / "out"), "-q"] if command == "run" else [])
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "pdr-batch.toml" in res.output
    for word in words:
        assert word in res.output
    assert not (tmp_path / "out").exists()


def test_a_non_utf8_configuration_is_a_message(tmp_path):
    data = make_folder(tmp_path / "data", n=1)
    (data / "pdr-batch.toml").write_bytes(b"\xff\xfe[ingest]\nmin_samples = 3\n")
    for args in (["check", str(data)], ["run", str(data), "--out", str(tmp_path / "out")]):
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and "not a UTF-8 text file" in res.output, res.output


_TOML_VALUES = st.recursive(
    st.one_of(st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
              st.text(max_size=8)),
    lambda children: st.lists(children, max_size=4), max_leaves=6)


def _known_keys() -> list[tuple[str, str]]:
    import dataclasses

    from pipeline.config import SECTIONS, _load_class

    return [(name, f.name) for name, spec in SECTIONS.items() for f in dataclasses.fields(_load_class(spec))]


@settings(max_examples=200, deadline=None)
@given(entries=st.lists(st.tuples(st.sampled_from(_known_keys()), _TOML_VALUES), min_size=1, max_size=3))
def test_any_configuration_value_loads_or_is_a_config_error(entries):
    """Whatever value a key gets, loading gives a Config or a ConfigError naming the table."""
    overrides: dict = {}
    for (section, key), value in entries:
        overrides.setdefault(section, {})[key] = value
    try:
        load_config(overrides=overrides)
    except ConfigError as exc:
        assert any(f"[{section}]" in str(exc) for section in overrides)


_SPECIAL = ["fifo", "folder", "dev_null", "dev_zero", "dangling", "loop", "socket"]


def _make_special(path: Path, kind: str) -> None:
    path.unlink(missing_ok=True)
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "folder":
        path.mkdir()
    elif kind in ("dev_null", "dev_zero"):
        path.symlink_to("/dev/null" if kind == "dev_null" else "/dev/zero")
    elif kind == "dangling":
        path.symlink_to(path.with_name("nowhere"))
    elif kind == "loop":
        path.symlink_to(path)
    else:
        socket.socket(socket.AF_UNIX).bind(str(path))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(choice=st.dictionaries(st.sampled_from(["recordings.csv", "segments.csv", "events.csv", "pdr-batch.toml",
                                               "w0.csv"]), st.sampled_from(_SPECIAL), min_size=1, max_size=3))
def test_special_files_anywhere_give_a_message_never_a_hang(tmp_path_factory, choice):
    data = make_folder(tmp_path_factory.mktemp("special") / "data", n=1)
    for name, kind in choice.items():
        _make_special(data / name, kind)
    with no_hang(60):
        res = runner.invoke(app, ["check", str(data)])
    assert res.exit_code in (1, 2), res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert "Traceback" not in res.output


# ---------------------------------------------------------------------------------------------
# Permissions (as root, the CLI runs as `nobody`: root may read and write everything)
# ---------------------------------------------------------------------------------------------

@pytest.fixture
def shared_tmp():
    """A scratch folder that an unprivileged user may enter (pytest's tmp_path is private to root)."""
    if os.geteuid() == 0 and not shutil.which("setpriv"):
        pytest.skip("running as root without setpriv: permissions cannot be tested")
    base = Path(tempfile.mkdtemp(prefix="pdr-perm-"))
    base.chmod(0o755)
    (base / "mpl").mkdir(mode=0o777)
    (base / "mpl").chmod(0o777)
    sim = base / "simulate-cache"  # the session's simulation cache, readable by that user
    shared = os.environ.get("PDR_BATCH_SIMULATE_CACHE")
    if shared and Path(shared).is_dir():
        shutil.copytree(shared, sim)
    sim.mkdir(exist_ok=True)
    for p in [sim, *sim.rglob("*")]:
        p.chmod(0o777 if p.is_dir() else 0o644)
    yield base
    for p in base.rglob("*"):
        if p.is_dir() and not p.is_symlink():
            p.chmod(0o755)
    shutil.rmtree(base, ignore_errors=True)


def as_user(base: Path, *args: str) -> subprocess.CompletedProcess:
    user = "nobody" if os.geteuid() == 0 else None
    return cli(*args, user=user, env={"MPLCONFIGDIR": str(base / "mpl"),
                                      "PDR_BATCH_SIMULATE_CACHE": str(base / "simulate-cache")})


@pytest.mark.slow
def test_a_recording_in_an_unreadable_folder_fails_alone(done_run, shared_tmp):
    data = shared_tmp / "data"
    shutil.copytree(done_run[0], data)
    (data / "locked").mkdir()
    shutil.copy(data / "w0.csv", data / "locked" / "w9.csv")
    write_manifest(data, [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(2)]
                   + [recording_row("hidden", "locked/w9.csv")])
    for p in [data, *data.rglob("*")]:
        p.chmod(0o755 if p.is_dir() else 0o644)
    (data / "locked").chmod(0)
    (shared_tmp / "out").mkdir(mode=0o777)
    (shared_tmp / "out").chmod(0o777)
    shutil.copytree(done_run[1], shared_tmp / "out" / "o")  # the recordings done: no fresh simulation
    if os.geteuid() == 0:
        for p in [shared_tmp / "out" / "o", *(shared_tmp / "out" / "o").rglob("*")]:
            os.chown(p, 65534, 65534, follow_symlinks=False)
    res = as_user(shared_tmp, "check", str(data))
    assert res.returncode == 1, res.stdout + res.stderr
    assert "FAILED hidden" in res.stdout and "permission denied" in res.stdout and "Traceback" not in res.stderr
    res = as_user(shared_tmp, "run", str(data), "--out", str(shared_tmp / "out" / "o"), "-q", "-j", "1")
    assert res.returncode == 1, res.stderr
    assert "failed: hidden" in res.stderr and "Traceback" not in res.stderr
    assert "2 ok, 1 failed" in res.stdout


@pytest.mark.slow
@pytest.mark.parametrize("case", ["parent", "itself"])
def test_an_out_folder_that_cannot_be_written_is_a_message(shared_tmp, case):
    data = make_folder(shared_tmp / "data", n=1)
    (shared_tmp / "ro").mkdir(mode=0o755)
    out = shared_tmp / "ro" / "o" if case == "parent" else shared_tmp / "ro"
    res = as_user(shared_tmp, "run", str(data), "--out", str(out), "-q")
    assert res.returncode == 2, res.stderr
    assert "cannot be written (permission denied)" in res.stderr and "Traceback" not in res.stderr


# ---------------------------------------------------------------------------------------------
# A full disk: said as such, the previous results kept, the recordings not blamed
# ---------------------------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """A 16 MiB tmpfs (needs root and mount; skipped otherwise)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16M", "tmpfs", str(mnt)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (needs root): the full disk is not tested")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.slow
def test_a_full_disk_says_so_and_keeps_the_previous_result(done_run, small_disk):
    data_done, done = done_run
    out = small_disk / "out"
    shutil.copytree(done, out)
    data = small_disk.parent / "data"
    shutil.copytree(data_done, data)
    write_walk(data / "w2.csv", seed=2, duration_s=12.0)  # one new recording to ingest
    write_manifest(data, [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(3)])
    before = (out / "results.duckdb").read_bytes()
    ids = run_ids(out)
    filler = small_disk / "filler"
    with open(filler, "wb") as fh:  # leave ~20 kB free
        free = os.statvfs(small_disk).f_bavail * os.statvfs(small_disk).f_frsize
        fh.write(b"\0" * max(free - 20_000, 0))
    res = cli("run", str(data), "--out", str(out), "-q", "-j", "1")
    assert res.returncode == 2, res.stdout + res.stderr
    assert "is full" in res.stderr and "Traceback" not in res.stderr
    assert "failed:" not in res.stderr  # no recording is blamed
    assert (out / "results.duckdb").read_bytes() == before and run_ids(out) == ids
    assert not list(out.glob(".results.duckdb.building-*"))
    filler.unlink()
    res = cli("run", str(data), "--out", str(out), "-q", "-j", "1")
    assert res.returncode == 0, res.stderr


def test_a_zombie_counts_as_dead_for_the_lock_and_the_watchdog():
    """pipeline.procs.pid_alive, the one liveness test of the lock and the workers' watchdog: a
    child that exited but is not reaped yet (a zombie) is dead; this process is alive."""
    import os
    import subprocess
    import sys
    import time

    from pipeline.procs import pid_alive

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 10
    while pid_alive(child.pid) and time.monotonic() < deadline:  # exits, stays unreaped
        time.sleep(0.05)
    assert not pid_alive(child.pid)
    child.wait()
    assert pid_alive(os.getpid())


@pytest.mark.slow
def test_a_read_only_out_of_a_previous_run_is_a_message_and_keeps_its_results(done_run, shared_tmp):
    """An OUT whose previous results were made read-only (chmod -R a-w, a mounted backup): the run
    says that it cannot write there, exits 2 and leaves everything as it was."""
    data = shared_tmp / "data"
    shutil.copytree(done_run[0], data)
    for p in [data, *data.rglob("*")]:
        p.chmod(0o755 if p.is_dir() else 0o644)
    out = shared_tmp / "o"
    shutil.copytree(done_run[1], out)
    write_walk(data / "w1.csv", seed=78, duration_s=12.0)  # something to do
    if os.geteuid() == 0:
        for p in [out, *out.rglob("*")]:
            os.chown(p, 65534, 65534, follow_symlinks=False)
    for p in [out, *out.rglob("*")]:
        p.chmod(0o555 if p.is_dir() else 0o444)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    res = as_user(shared_tmp, "run", str(data), "--out", str(out), "-q", "-j", "1")
    assert res.returncode == 2, res.stdout + res.stderr
    assert "cannot be written (permission denied)" in res.stderr and "Traceback" not in res.stderr
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


@pytest.mark.slow
def test_a_worker_killed_mid_recording_fails_that_recording_alone_and_the_next_run_redoes_it(kill_setup, tmp_path):
    """SIGKILL of one worker after its recording's results are written, before its state is
    saved (the out-of-memory killer): that recording fails with a message saying so, the other
    three are processed and the run completes; the next run processes it again (its half-done
    files are not taken) and the tables equal those of a run without the fault."""
    data, _, clean = kill_setup
    out = tmp_path / "out"
    res = cli("run", str(data), "--out", str(out), "-q", "-j", "2", env={"PDR_BATCH_FAULT": "kill:task:walk 2"})
    assert res.returncode == 1, res.stdout + res.stderr
    assert "recording walk 2 failed: the worker process died while processing this recording" in res.stderr
    assert "3 ok, 1 failed" in res.stdout and "Traceback" not in res.stderr
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    status = dict(con.execute("select recording_id, status from recordings").fetchall())
    n_steps = dict(con.execute("select recording_id, count(*) from steps group by all").fetchall())
    con.close()
    assert status == {"walk 0": "ok", "walk 1": "ok", "walk 2": "failed", "walk 3": "ok"}
    assert "walk 2" not in n_steps and len(n_steps) == 3  # its written files are not read
    res = cli("run", str(data), "--out", str(out), "-q", "-j", "2")
    assert res.returncode == 0, res.stderr
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    reused = dict(con.execute("select recording_id, reused from recordings").fetchall())
    con.close()
    assert reused == {"walk 0": True, "walk 1": True, "walk 2": False, "walk 3": True}
    assert public_tables(out) == public_tables(clean)


def _cut_short(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _footer_zeroed(path: Path) -> None:
    """Ends and footer length intact, the footer's content zeroed: looks whole, cannot be read."""
    data = bytearray(path.read_bytes())
    n = int.from_bytes(data[-8:-4], "little")
    data[-8 - n:-8] = bytes(n)
    path.write_bytes(bytes(data))


def test_a_cut_short_warehouse_file_is_processed_again(done_run, tmp_path, caplog):
    """A recording's warehouse files cut short (a full disk, a copy that stopped): the recording
    is not reused but processed again, with a warning; the tables are those of the run before."""
    from pipeline.warehouse import partition_key, samples_path

    data, done = done_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    (out / "warehouse" / "quick_check.json").unlink(missing_ok=True)  # no quick answer: the run looks
    _cut_short(runmod.results_path(out, "steps", partition_key("walk 0")))
    _cut_short(samples_path(out, "walk 1"))
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q", "-j", "1"])
    assert res.exit_code == 0, res.output
    assert "recording walk 0: its warehouse file(s) warehouse/results/steps/" in caplog.text
    assert "are damaged (cut short?): processed again" in caplog.text
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    reused = dict(con.execute("select recording_id, reused from recordings").fetchall())
    con.close()
    assert reused == {"walk 0": False, "walk 1": False}
    assert public_tables(out) == public_tables(done)


def test_an_unreadable_warehouse_file_that_looks_whole_stops_the_run_and_the_next_one_redoes_it(done_run, tmp_path):
    from pipeline.state import state_path
    from pipeline.warehouse import partition_key

    data, done = done_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    (out / "warehouse" / "quick_check.json").unlink(missing_ok=True)
    write_walk(data / "w1.csv", seed=79, duration_s=12.0)  # walk 1 processed, walk 0 reused
    try:
        _footer_zeroed(runmod.results_path(out, "steps", partition_key("walk 0")))
        before = (out / "results.duckdb").read_bytes()
        res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q", "-j", "1"])
        assert res.exit_code == 2, res.output
        assert "warehouse result files cannot be read: warehouse/results/steps/" in res.output
        assert "(walk 0)" in res.output and "run again" in res.output and "Traceback" not in res.output
        assert (out / "results.duckdb").read_bytes() == before
        assert not state_path(out, partition_key("walk 0")).exists()
        res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q", "-j", "1"])
        assert res.exit_code == 0, res.output
    finally:
        write_walk(data / "w1.csv", seed=1, duration_s=12.0)
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    n = dict(con.execute("select recording_id, count(*) from steps group by all").fetchall())
    con.close()
    assert set(n) == {"walk 0", "walk 1"}


def test_a_damaged_set_stage_cache_is_computed_again(tmp_path, caplog):
    import pandas as pd

    from pipeline.stages import cached

    calls = []

    def compute():
        calls.append(1)
        return {"t": pd.DataFrame({"x": range(1000)})}

    cached(tmp_path / "k", compute)
    assert cached(tmp_path / "k", compute)["t"]["x"].sum() == 499500 and len(calls) == 1  # read
    _cut_short(tmp_path / "k" / "t.parquet")
    assert cached(tmp_path / "k", compute)["t"]["x"].sum() == 499500 and len(calls) == 2
    assert "damaged" in caplog.text
    assert cached(tmp_path / "k", compute)["t"]["x"].sum() == 499500 and len(calls) == 2  # whole again


def test_a_results_database_held_by_a_duckdb_shell_is_a_message_in_every_command(done_run, tmp_path):
    """A user's `duckdb results.duckdb` shell (or a notebook) holds the file for writing: run,
    query and report say who holds it and what to do, exit 2, and change nothing."""
    data, done = done_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    (out / "warehouse" / "quick_check.json").unlink(missing_ok=True)
    db = out / "results.duckdb"
    with holding_open(db) as holder:
        before = db.read_bytes()
        for args in (["run", str(data), "--out", str(out), "-q"], ["query", str(out), "select 1"],
                     ["report", str(out)]):
            res = runner.invoke(app, args)
            assert res.exit_code == 2, (args, res.output)
            assert f"process {holder.pid} has it open for writing" in res.output, (args, res.output)
            assert "close it there" in res.output and "Traceback" not in res.output
        assert db.read_bytes() == before
