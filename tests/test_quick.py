"""The quick no-op check (pipeline/quick.py): a `pdr-batch run` that finds nothing changed since the
last successful run is answered with the standard library alone, printing what the normal no-op
re-run prints; anything that changed, or any doubt, falls through to the normal run."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT
from helpers import two_walks, write_walk

from pipeline import quick
from pipeline.run import run_pipeline

#: modules the quick answer must not import (nor anything that imports them)
HEAVY = ("pandas", "numpy", "duckdb", "typer", "click", "rich", "scipy", "sklearn", "matplotlib", "pyarrow")


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """Two walks, run once (module-wide; copied by the tests)."""
    data, out = two_walks(tmp_path_factory.mktemp("quick"))
    summary = run_pipeline(data, out, jobs=1, progress=False)
    assert not summary.n_failed and not summary.broken_checks and not summary.report_failures
    return data, out


def _copy_and_rerun(first, tmp_path):
    """A copy of the first run, run again (a copy has other inodes, so the first run's record does
    not match it; the re-run records the copy's), and answered quickly."""
    data, out = first
    shutil.copytree(data, tmp_path / "data")
    shutil.copytree(out, tmp_path / "out")
    data, out = tmp_path / "data", tmp_path / "out"
    assert quick.answer(_argv(data, out)) is None  # copied: not the files the record lists
    run_pipeline(data, out, jobs=1, progress=False)
    assert quick.answer(_argv(data, out)) == 0
    return data, out


@pytest.fixture
def ran(first, tmp_path):
    """For a test that changes the folders."""
    return _copy_and_rerun(first, tmp_path)


@pytest.fixture(scope="module")
def answered(first, tmp_path_factory):
    """For the tests that change nothing (module-wide)."""
    return _copy_and_rerun(first, tmp_path_factory.mktemp("answered"))


def _argv(data, out, *more):
    return ["run", str(data), "--out", str(out), "-q", *more]


def _cli(*args, env=None):
    """``python -m pipeline ARGS`` in a new process, with the modules it imported on stderr's last line."""
    code = ("import sys\nfrom pipeline.__main__ import main\n"
            f"sys.argv = ['pdr-batch', *{list(map(str, args))!r}]\n"
            "try:\n    main()\nexcept SystemExit as exc:\n    code = exc.code\nelse:\n    code = 0\n"
            "sys.stdout.flush()\n"
            "print('modules:', ' '.join(sorted(sys.modules)), file=sys.stderr)\n"
            "sys.exit(code)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, **(env or {})))
    *err, modules = done.stderr.rstrip("\n").split("\n")
    return done.returncode, done.stdout, "\n".join(err), set(modules.split()[1:])


def _heavy(modules):
    return sorted(m for m in modules if m.split(".")[0] in HEAVY)


def _undated(text):
    return re.sub(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d[+-]\d{4} ", "", text, flags=re.M)


def test_an_unchanged_run_prints_what_the_normal_no_op_prints_without_the_heavy_libraries(ran):
    data, out = ran
    listing = quick.out_files(out)
    code, stdout, stderr, modules = _cli(*_argv(data, out))
    assert code == 0 and not _heavy(modules), (stdout, stderr, _heavy(modules))
    assert "pipeline.cli" not in modules
    assert quick.out_files(out) == listing  # OUT untouched: every file's inode, size and times
    # the normal no-op re-run (--recheck: no quick answer) prints the same and exits the same
    code2, stdout2, stderr2, modules2 = _cli(*_argv(data, out, "--recheck"))
    assert code2 == code and "pandas" in modules2
    assert _undated(stdout2) == _undated(stdout) and "2 recordings: 2 ok, 0 failed (2 of the 2 ok unchanged" in stdout
    assert stderr2 == stderr
    # that run rewrote OUT and recorded its own key: the next one is answered again
    assert quick.out_files(out) != listing and quick.answer(_argv(data, out)) == 0


def _rewrite_walk(data, out):
    write_walk(data / "w1.csv", seed=42)


def _touch_walk(data, out):
    st = os.stat(data / "w1.csv")
    os.utime(data / "w1.csv", ns=(st.st_atime_ns, st.st_mtime_ns + 1))


def _same_bytes_other_file(data, out):  # content equal, another inode: the check does not guess
    shutil.copy2(data / "w1.csv", data / "w1.tmp")
    os.replace(data / "w1.tmp", data / "w1.csv")


def _config(data, out):
    (data / "pdr-batch.toml").write_text("[classify]\nreject_threshold = 0.7\n")


def _manifest(data, out):
    (data / "segments.csv").write_text("recording_id,start_s,end_s,label\nwalk 0,1,10,walking\n")


def _delete_page(data, out):
    (out / "steps.md").unlink()


def _delete_figure(data, out):
    next((out / "figures").iterdir()).unlink()


def _edit_page(data, out):
    with open(out / "pdr.md", "a") as fh:
        fh.write("\n")


def _delete_warehouse_file(data, out):
    next((out / "warehouse" / "samples").rglob("*.parquet")).unlink()


def _extra_file_in_out(data, out):  # e.g. a build file a killed run left
    (out / ".results.duckdb.building-123").write_bytes(b"")


def _killed_run(data, out):  # a killed run leaves its pid in the lock file
    (out / ".pdr-batch.lock").write_text("999999")


def _code_version(data, out, monkeypatch):
    import pipeline

    monkeypatch.setattr(pipeline, "code_version", lambda: "0.1.0+another")


def _renamed_config_key(data, out, monkeypatch):  # warned about on every run: always a normal run
    (data / "pdr-batch.toml").write_text("[steps]\nmin_peak_height_mps2 = 0.3\n")
    run_pipeline(data, out, jobs=1, progress=False)


def _environment(data, out, monkeypatch):
    monkeypatch.setenv("PDR_BATCH_FAULT", "kill:swap")


@pytest.mark.parametrize("change", [
    _rewrite_walk, _touch_walk, _same_bytes_other_file, _config, _manifest, _delete_page, _delete_figure, _edit_page,
    _delete_warehouse_file, _extra_file_in_out, _killed_run, _code_version, _environment, _renamed_config_key,
], ids=lambda f: f.__name__.strip("_"))
def test_any_change_falls_through_to_the_normal_run(ran, change, monkeypatch):
    data, out = ran
    if change.__code__.co_argcount == 3:  # the code or the environment changed, or a run was made
        change(data, out, monkeypatch)
    else:
        change(data, out)
    assert quick.answer(_argv(data, out)) is None


@pytest.mark.parametrize("more", [
    ["--scheduler", "local"], ["--recheck"], ["--jobs", "-1"], ["--jobs", "x"], ["--help"], ["-qj2"], ["--out", "elsewhere"],
    ["--config", "other.toml"], ["--frobnicate"], ["second_data_dir"],
], ids=" ".join)
def test_other_arguments_fall_through(answered, more):
    data, out = answered
    assert quick.answer(["run", str(data), "--out", str(out), *more]) is None


def test_a_different_out_falls_through(answered, tmp_path):
    data, out = answered
    shutil.copytree(out, tmp_path / "out2")  # even with the record copied along
    assert quick.answer(_argv(data, tmp_path / "out2")) is None


def test_the_same_arguments_in_other_spellings_are_answered(answered, monkeypatch):
    data, out = answered
    assert quick.answer(["run", f"--out={out}", str(data), "--jobs", "2", "--force", "--quiet"]) == 0
    assert quick.answer(["run", str(data), "-o", str(out), "-j", "0"]) == 0
    monkeypatch.chdir(out.parent)
    assert quick.answer(["run", "data", "--out", "out"]) == 0  # relative: the same folders


def test_a_lock_held_by_a_run_falls_through(answered):
    data, out = answered
    holder = subprocess.Popen([sys.executable, "-c", "import fcntl, sys, time\n"
                               f"fh = open({str(out / '.pdr-batch.lock')!r}, 'r+')\n"
                               "fcntl.lockf(fh.fileno(), fcntl.LOCK_EX)\nprint('held', flush=True)\ntime.sleep(60)\n"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert quick.answer(_argv(data, out)) is None
    finally:
        holder.kill()
        holder.wait()
    assert quick.answer(_argv(data, out)) == 0


@pytest.mark.slow  # five runs and a simulation
def test_a_failed_run_a_report_rebuild_and_a_simulation_leave_no_record(ran):
    from pipeline.run import rebuild_reports, simulate_only

    data, out = ran
    rebuild_reports(out)  # took OUT's lock: the record is gone, whatever the pages
    assert not quick.record_path(out).exists() and quick.answer(_argv(data, out)) is None
    run_pipeline(data, out, jobs=1, progress=False)
    simulate_only(out)
    assert not quick.record_path(out).exists()
    run_pipeline(data, out, jobs=1, progress=False)
    assert quick.answer(_argv(data, out)) == 0

    (data / "w1.csv").write_text("not,a,recording\n")  # fails: exit 1, so never answered quickly
    summary = run_pipeline(data, out, jobs=1, progress=False)
    assert summary.n_failed == 1
    assert not quick.record_path(out).exists() and quick.answer(_argv(data, out)) is None
    summary = run_pipeline(data, out, jobs=1, progress=False)  # failed again: still no record
    assert summary.n_failed == 1 and quick.answer(_argv(data, out)) is None


def test_a_page_that_fails_leaves_no_record(ran, monkeypatch):
    import pipeline.report.pdr as page

    data, out = ran
    (out / "pdr.md").unlink()  # rendered again by the next run

    def broken(con, out_dir):
        raise RuntimeError("boom")

    monkeypatch.setattr(page, "render", broken)
    summary = run_pipeline(data, out, jobs=1, progress=False)
    assert summary.report_failures and quick.answer(_argv(data, out)) is None


def test_version_is_answered_without_the_command_line_libraries():
    import pipeline

    code, stdout, _, modules = _cli("--version")
    assert code == 0 and stdout.strip() == f"pdr-batch {pipeline.code_version()}"
    assert not _heavy(modules), _heavy(modules)
