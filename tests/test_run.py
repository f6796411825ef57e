"""The run as a whole: exit codes, one bad recording alone, incremental re-runs, atomicity, lock,
read-only queries, report escaping — through the CLI runner as a user would."""
from __future__ import annotations

import re
import shutil

import duckdb
import pytest
from helpers import recording_row, write_manifest, write_walk
from typer.testing import CliRunner

from pipeline import run as runmod
from pipeline import schema
from pipeline.cli import app
from pipeline.db import run_lock
from pipeline.errors import PdrError

runner = CliRunner()


def _write_folder(tmp_path):
    data = tmp_path / "data"
    for i in range(3):
        write_walk(data / f"w{i}.csv", seed=i)
    write_walk(data / "bad_units.csv", seed=9, acc_scale=1 / 9.80665)
    rows = [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(3)]
    rows.append(recording_row("<b>units|bad</b>", "bad_units.csv"))
    write_manifest(data, rows)
    return data, tmp_path / "out"


@pytest.fixture
def folder(tmp_path):
    """Three walks and a recording in the wrong units; not run yet."""
    return _write_folder(tmp_path)


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """The folder run once (module-wide; read it only): (data, out, the run's CLI result)."""
    data, out = _write_folder(tmp_path_factory.mktemp("done"))
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "--jobs", "1", "--quiet"])
    return data, out, res


@pytest.fixture
def ran(done, tmp_path):
    """A copy of the folder and of its finished run, for the tests that change them."""
    data, out, _ = done
    shutil.copytree(data, tmp_path / "data")
    shutil.copytree(out, tmp_path / "out")
    return tmp_path / "data", tmp_path / "out"


def test_run_exit_1_when_one_fails_and_the_rest_is_processed(done):
    data, out, res = done
    assert res.exit_code == 1, res.output
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    st = dict(con.execute("select recording_id, status from recordings").fetchall())
    err = con.execute("select error from recordings where status = 'failed'").fetchall()[0][0]
    con.close()
    assert st == {"walk 0": "ok", "walk 1": "ok", "walk 2": "ok", "<b>units|bad</b>": "failed"}
    assert "look like g" in err
    page = (out / "run.md").read_text()
    # names from the data are escaped: no HTML tag can open, the | cannot split a table cell
    assert "\\<b>units\\|bad\\</b>" in page and not re.search(r"(?<!\\)<b>", page)
    assert (out / "warehouse" / "samples").is_dir()


def test_exit_0_and_incremental_rerun(folder):
    data, out = folder
    (data / "bad_units.csv").unlink()
    rows = [recording_row(f"walk {i}", f"w{i}.csv") for i in range(3)]
    write_manifest(data, rows)
    assert runner.invoke(app, ["run", str(data), "--out", str(out), "--jobs", "2", "-q"]).exit_code == 0
    assert runner.invoke(app, ["run", str(data), "--out", str(out), "-q"]).exit_code == 0
    write_walk(data / "w1.csv", seed=42)  # new content: only this one is processed again
    assert runner.invoke(app, ["run", str(data), "--out", str(out), "-q"]).exit_code == 0
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    runs = con.execute("select n_recordings, n_ok, n_failed, n_skipped from runs order by started_at").fetchall()
    reused = dict(con.execute("select recording_id, reused from recordings").fetchall())
    assert schema.schema_problems(con) == []  # the database is the column contract
    n_checks, n_broken = con.execute("select count(*), count(*) filter (where n_failing > 0) from checks").fetchone()
    con.close()
    assert runs == [(3, 3, 0, 0), (3, 3, 0, 3), (3, 3, 0, 2)]
    assert reused == {"walk 0": True, "walk 1": False, "walk 2": True}
    assert n_checks > 100 and n_broken == 0
    assert f"## Checks ({n_checks} rules, 0 broken)" in (out / "run.md").read_text()


def test_new_content_with_the_old_size_and_mtime_is_processed_again(ran):
    """newuser5 N11: a re-export copied with `cp -p` / `rsync -a` (same size, mtime restored) was
    "unchanged since the last run, reused": the content hash was kept while size and mtime matched.
    The status-change time cannot be restored, so it is in the shortcut too."""
    import os

    data, out = ran
    f = data / "w1.csv"
    st = f.stat()
    text = f.read_bytes()
    i = text.index(b"\n", len(text) // 2) + 1
    j = text.index(b",", i) + 1
    changed = text[:j] + (b"1" if text[j:j + 1] != b"1" else b"2") + text[j + 1:]  # one digit of one value
    assert len(changed) == len(text) and changed != text
    f.write_bytes(changed)
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert f.stat().st_size == st.st_size and f.stat().st_mtime_ns == st.st_mtime_ns
    runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    reused = dict(con.execute("select recording_id, reused from recordings where status = 'ok'").fetchall())
    con.close()
    assert reused == {"walk 0": True, "walk 1": False, "walk 2": True}


def test_a_broken_rule_is_an_error_in_run_md_and_exit_1(folder, monkeypatch):
    data, out = folder
    rule = ("sql/checks/no_step_before_2s.sql", "select recording_id, t_start_s from steps where t_start_s < 2")
    real = schema.sql_checks
    monkeypatch.setattr(schema, "sql_checks", lambda folder=None: [*real(folder), rule])
    (data / "bad_units.csv").unlink()
    write_manifest(data, [recording_row(f"walk {i}", f"w{i}.csv") for i in range(3)])
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert res.exit_code == 1
    assert "check failed: sql/checks/no_step_before_2s.sql" in res.output
    page = (out / "run.md").read_text()
    assert "1 broken)" in page and "**Error**: sql/checks/no_step_before_2s.sql" in page


def test_config_change_reprocesses_everything(ran):
    data, out = ran
    (data / "pdr-batch.toml").write_text("[ingest]\nmin_duration_s = 3.0\n")
    runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    skipped = con.execute("select n_skipped from runs order by started_at").fetchall()
    con.close()
    assert skipped == [(0,), (0,)]


def test_unusable_arguments_exit_2(tmp_path, folder):
    data, out = folder
    assert runner.invoke(app, ["run", str(tmp_path / "nope")]).exit_code == 2
    (data / "pdr-batch.toml").write_text("[steps]\nno_such_key = 1\n")
    res = runner.invoke(app, ["run", str(data), "--out", str(out)])
    assert res.exit_code == 2 and "no_such_key" in res.output


def test_a_crash_leaves_the_previous_database_intact(ran, monkeypatch):
    data, out = ran
    before = (out / "results.duckdb").read_bytes()

    real_build = runmod.build_database

    def boom(*a, **k):  # the database is built, not yet swapped in
        real_build(*a, **k)
        raise KeyboardInterrupt("killed")

    monkeypatch.setattr(runmod, "build_database", boom)
    with pytest.raises(KeyboardInterrupt):
        runmod.run_pipeline(data, out, progress=False)
    assert (out / "results.duckdb").read_bytes() == before
    assert not list(out.glob(".results.duckdb.building-*"))


def test_lock_stops_a_second_run(folder):
    data, out = folder
    with run_lock(out):
        with pytest.raises(PdrError, match="another pdr-batch run"):
            runmod.run_pipeline(data, out, progress=False)


def test_query_formats_and_read_only(done):
    data, out, _ = done
    res = runner.invoke(app, ["query", str(out), "select recording_id from recordings order by 1", "--format", "csv"])
    assert res.exit_code == 0 and res.output.splitlines()[0] == "recording_id"
    res = runner.invoke(app, ["query", str(out), "select count(*) as n from recordings", "--format", "json"])
    assert '"n": 4' in res.output
    res = runner.invoke(app, ["query", str(out), "select 1 as a", "--format", "markdown"])
    assert "| a |" in res.output
    res = runner.invoke(app, ["query", str(out), "delete from recordings"])
    assert res.exit_code == 2 and "read-only" in res.output
    res = runner.invoke(app, ["query", str(out), "select * from no_such_table"])
    assert res.exit_code == 2 and "SQL error" in res.output
    res = runner.invoke(app, ["query", str(out), "select * from recording"])  # DuckDB's suggestion is kept
    assert res.exit_code == 2 and "recordings" in res.output.split("does not exist", 1)[1]
    res = runner.invoke(app, ["query", str(out), "select 1; select 2"])  # N14: only the last result was shown
    assert res.exit_code == 2 and "query takes one SQL statement, this text has 2" in res.output
    res = runner.invoke(app, ["query", str(out), "select 1 as a;"])
    assert res.exit_code == 0 and res.output.split() == ["a", "1"]


@pytest.mark.slow  # an end-to-end run of its own (3-4 s)
def test_report_rebuilds_from_database_alone(ran, monkeypatch):
    data, out = ran
    (out / "run.md").unlink()
    res = runner.invoke(app, ["report", str(out)])
    assert res.exit_code == 0 and (out / "run.md").exists()

    # a page that cannot be rendered: exit 1, the page and the error on stderr, no stale page left
    from pipeline.report import pdr as pdr_page

    def broken(con, out_dir):
        raise KeyError("closure_rel")

    monkeypatch.setattr(pdr_page, "render", broken)
    res = runner.invoke(app, ["report", str(out)])
    assert res.exit_code == 1
    assert "report page pdr.md could not be rendered: KeyError: 'closure_rel'" in res.stderr
    assert not (out / "pdr.md").exists() and (out / "run.md").exists()
    res = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert res.exit_code == 1 and "report page pdr.md could not be rendered" in res.stderr


def test_init_and_check(tmp_path):
    data = tmp_path / "d"
    write_walk(data / "a.csv")
    write_walk(data / "sub" / "b.csv", seed=1)
    res = runner.invoke(app, ["init", str(data)])
    assert res.exit_code == 0, res.output
    text = (data / "recordings.csv").read_text()
    assert "sub/b.csv" in text and "ax,ay,az" in text and "m/s^2" in text
    res = runner.invoke(app, ["check", str(data)])
    assert res.exit_code == 0, res.output
    assert "2 ok" in res.output
    assert runner.invoke(app, ["init", str(data)]).exit_code == 2  # refuses to overwrite


def test_init_leaves_out_files_that_hold_no_accelerometer(tmp_path):
    """N9: a README, a results table or a step counter's ground truth became recording rows that
    `check` then failed with advice to run init."""
    data = tmp_path / "d"
    write_walk(data / "a.csv")
    (data / "README.txt").write_text("Recorded in the lab.\nSee the paper.\n")
    (data / "weather.csv").write_text("temp_c,humidity\n" + "".join(f"{20 + i % 3},{50 + i % 7}\n" for i in range(400)))
    res = runner.invoke(app, ["init", str(data)])
    assert res.exit_code == 0, res.output
    import pandas as pd

    rows = pd.read_csv(data / "recordings.csv", dtype=str)
    assert list(rows["path"]) == ["a.csv"]
    assert "left out README.txt: not a sensor file?" in res.output and "left out weather.csv" in res.output
    only = tmp_path / "notes"
    (only / "x").mkdir(parents=True)
    (only / "x" / "weather.csv").write_text((data / "weather.csv").read_text())
    res = runner.invoke(app, ["init", str(only)])
    assert res.exit_code == 1 and "none of the 1 file in" in res.output and not (only / "recordings.csv").exists()


def test_init_out_writes_the_manifest_elsewhere_and_leaves_the_data_folder_as_it_is(tmp_path):
    """A data folder the user cannot write (a share, another user's): `init --out FOLDER` writes
    FOLDER/recordings.csv, naming the files through the link FOLDER/data; check and run use FOLDER."""
    data = tmp_path / "readonly"
    write_walk(data / "a.csv")
    write_walk(data / "sub" / "b.csv", seed=1)
    (data / "segments.csv").write_text("recording_id,start_s,end_s\n")
    before = sorted(p.relative_to(data) for p in data.rglob("*"))
    mine = tmp_path / "mine"
    res = runner.invoke(app, ["init", str(data), "--out", str(mine)])
    assert res.exit_code == 0, res.output
    assert sorted(p.relative_to(data) for p in data.rglob("*")) == before  # nothing written there
    assert (mine / "data").resolve() == data.resolve()
    text = (mine / "recordings.csv").read_text()
    assert "data/sub/b.csv" in text and "data/a.csv" in text
    assert f"{data / 'segments.csv'} is read from the manifest's folder only" in res.output
    res = runner.invoke(app, ["check", str(mine)])
    assert res.exit_code == 0 and "2 ok" in res.output, res.output
    assert runner.invoke(app, ["init", str(data), "--out", str(mine), "--force"]).exit_code == 0  # again: the same link
    res = runner.invoke(app, ["init", str(data), "--out", str(data / "sub")])
    assert res.exit_code == 2 and "inside the data folder" in res.output
    (tmp_path / "busy" / "x.txt").parent.mkdir()
    (tmp_path / "busy" / "x.txt").write_text("mine")
    res = runner.invoke(app, ["init", str(data), "--out", str(tmp_path / "busy")])
    assert res.exit_code == 2 and "holds other files (x.txt)" in res.output
    # where the manifest cannot be written, the message says what to do
    (tmp_path / "d2").mkdir()
    write_walk(tmp_path / "d2" / "a.csv")
    (tmp_path / "d2" / "recordings.csv").mkdir()  # not writable as a file
    res = runner.invoke(app, ["init", str(tmp_path / "d2"), "--force"])
    assert res.exit_code == 2 and "cannot be written" in res.output and "--out FOLDER" in res.output
    assert "Traceback" not in res.output


def test_every_command_has_an_example():
    import typer.main

    group = typer.main.get_command(app)
    for name, cmd in group.commands.items():
        sub = getattr(cmd, "commands", None)
        for c in ([cmd] + list(sub.values()) if sub else [cmd]):
            assert "Example:" in (c.help or ""), f"command {name} {c.name} lacks an Example"


def test_code_version_tracks_the_sources(tmp_path, monkeypatch):
    """Reuse is keyed on a digest of the package's sources, not only its version number."""
    import pipeline
    from pipeline import paths

    pipeline.code_version.cache_clear()
    before = pipeline.code_version()
    assert before.startswith(pipeline.__version__ + "+")
    sql = tmp_path / "sql"
    sql.mkdir()
    (sql / "010_x.sql").write_text("select 1 as x")
    monkeypatch.setattr(paths, "sql_dir", lambda: sql)
    pipeline.code_version.cache_clear()
    try:
        assert pipeline.code_version() != before  # another SQL stage: another code version
    finally:
        pipeline.code_version.cache_clear()


def test_config_command_prints_a_commented_loadable_toml(tmp_path):
    import dataclasses
    import tomllib

    from pipeline.config import field_docs, load_config

    (tmp_path / "pdr-batch.toml").write_text("[steps]\nbridge_max_s = 2.5\n")
    res = runner.invoke(app, ["config", str(tmp_path)])
    assert res.exit_code == 0, res.output
    parsed = tomllib.loads(res.output)
    assert parsed["steps"]["bridge_max_s"] == 2.5
    out = tmp_path / "again.toml"
    out.write_text(res.output)
    assert load_config(out).hash == load_config(tmp_path / "pdr-batch.toml").hash
    # every parameter of every stage is documented (the comment above its key)
    for name, obj in load_config().sections.items():
        docs = field_docs(type(obj))
        assert all(docs.get(f.name) for f in dataclasses.fields(obj)), name
    assert res.output.count("\n# ") > 100


def test_version_option_prints_release_and_source_digest():
    import pipeline

    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0
    assert res.output.strip() == f"pdr-batch {pipeline.code_version()}"
    assert pipeline.code_version().startswith(pipeline.__version__ + "+")


def test_classification_is_cached_by_its_feature_rows_and_configuration(ran, monkeypatch):
    import pipeline.classify as classify

    data, out = ran  # run once already: the classification is in its cache
    calls = []
    real = classify.evaluate
    monkeypatch.setattr(classify, "evaluate", lambda *a, **k: calls.append(1) or real(*a, **k))
    runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])  # nothing changed: from the cache
    assert len(calls) == 0
    (data / "pdr-batch.toml").write_text("[classify]\nreject_threshold = 0.7\n")
    runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])  # another configuration: evaluated again
    assert len(calls) == 1


def _set_stages_of_last_run(out) -> set[str]:
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    try:
        return {r[0] for r in con.execute("select stage from stage_timings where phase = 'set' and run_id = "
                                          "(select run_id from runs order by started_at desc limit 1)").fetchall()}
    finally:
        con.close()


def _results(out) -> dict[str, list]:
    """Every table's rows but the run record (runs, stage_timings) and the per-run columns."""
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    try:
        got = {}
        for t in sorted(runmod.dbm.table_names(con) - set(schema.RUN_RECORD_TABLES)):
            cols = [r[0] for r in con.execute(f'describe "{t}"').fetchall() if r[0] not in schema.PER_RUN_COLUMNS.get(t, ())]
            got[t] = con.execute(f'select {", ".join(chr(34) + c + chr(34) for c in cols)} from "{t}" order by all').fetchall()
        return got
    finally:
        con.close()


@pytest.mark.slow
def test_a_no_op_rerun_reuses_the_database_and_writes_only_the_run_record(ran):
    """Nothing changed: the set stages do not run, the tables are the previous ones; a changed
    recording, or tables changed by `pdr-batch simulate`, build the database again."""
    data, out = ran
    before = _results(out)
    assert runner.invoke(app, ["run", str(data), "--out", str(out), "-q"]).exit_code == 1  # the bad recording
    assert _set_stages_of_last_run(out) == {"previous database copied (set inputs unchanged)", "recordings"}
    assert _results(out) == before
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    keys = [r[0] for r in con.execute("select set_inputs_key from runs order by started_at").fetchall()]
    reused = con.execute("select count(*) filter (where reused) from recordings").fetchone()[0]
    con.close()
    assert len(keys) == 2 and keys[0] == keys[1] and keys[0] and reused == 3
    assert "3 unchanged since the last run" in (out / "run.md").read_text()

    write_walk(data / "w1.csv", seed=42)  # one recording changed: every set stage runs
    runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert {"classify", "step_length_models", "trajectory", "closure"} <= _set_stages_of_last_run(out)
    assert _results(out)["steps"] != before["steps"]

    assert runner.invoke(app, ["simulate", "--out", str(out)]).exit_code == 0  # its tables, not the run's
    runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert "simulate" in _set_stages_of_last_run(out)


def test_a_no_op_rerun_imports_no_numeric_or_plotting_library(ran):
    """What a no-op re-run need not do includes importing scikit-learn, matplotlib and scipy's
    submodules (the configuration's parameter classes live apart from them, their imports are lazy)."""
    import subprocess
    import sys

    from conftest import ROOT

    data, out = ran
    code = ("import sys\nfrom pipeline.cli import app\n"
            f"sys.argv = ['pdr-batch', 'run', {str(data)!r}, '--out', {str(out)!r}, '-q']\n"
            "try:\n    app()\nexcept SystemExit:\n    pass\n"
            "heavy = ('sklearn', 'matplotlib', 'numba', 'scipy.signal', 'scipy.stats', 'scipy.ndimage')\n"
            "print(sorted(m for m in sys.modules if m.startswith(heavy)))\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.stdout.strip().splitlines()[-1] == "[]", done.stdout + done.stderr
    assert _set_stages_of_last_run(out) == {"previous database copied (set inputs unchanged)", "recordings"}


def test_a_removed_recordings_figures_are_removed_and_a_users_file_stays(ran):
    """Figures and Kalibr files of a recording removed from the manifest stayed in OUT/figures for
    good; the pages' own earlier files that no page shows any more are removed, nothing else."""
    data, out = ran
    figures = out / "figures"
    before = sorted(p.name for p in figures.iterdir())
    own = [n for n in before if "walk_2" in n]
    assert own, before  # the recording to be removed has figures of its own
    (figures / "mine.png").write_bytes(b"a user's picture")
    rows = [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(2)]
    rows.append(recording_row("<b>units|bad</b>", "bad_units.csv"))
    write_manifest(data, rows)
    assert runner.invoke(app, ["run", str(data), "--out", str(out), "-q"]).exit_code == 1  # bad_units fails
    after = sorted(p.name for p in figures.iterdir())
    assert not [n for n in after if "walk_2" in n], after
    assert "mine.png" in after
    # every figure a page links is there, and every file left but the user's is linked by a page
    linked = {m for page in out.glob("*.md") for m in re.findall(r"\(figures/([^)]+)\)", page.read_text())}
    assert linked <= set(after)
    assert set(after) - linked - {"mine.png"} == set()


def test_the_simulation_tables_of_other_parameters_are_removed_from_out(tmp_path, monkeypatch):
    from pipeline.config import load_config
    from pipeline.set_stages import prune_simulate_cache, simulate_cache, simulate_root

    monkeypatch.delenv("PDR_BATCH_SIMULATE_CACHE", raising=False)
    out = tmp_path / "out"
    config = load_config()
    current = simulate_cache(out, config)
    root = simulate_root(out, config)
    old = root / ("0" * 16)
    for folder in (current, old, root / "noise_budget", root / "mine"):
        folder.mkdir(parents=True)
        (folder / "t.parquet").write_bytes(b"PAR1")
    assert prune_simulate_cache(out, config) == ["0" * 16]
    assert sorted(p.name for p in root.iterdir()) == sorted([current.name, "mine", "noise_budget"])
    # a cache shared through PDR_BATCH_SIMULATE_CACHE (outside OUT) is never pruned
    shared = tmp_path / "shared"
    (shared / ("1" * 16)).mkdir(parents=True)
    monkeypatch.setenv("PDR_BATCH_SIMULATE_CACHE", str(shared))
    assert prune_simulate_cache(out, config) == [] and (shared / ("1" * 16)).is_dir()
