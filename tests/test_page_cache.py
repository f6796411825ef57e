"""A re-run does not draw again the pages whose tables are unchanged (pipeline/page_cache.py),
and does draw a page again when a table it reads, or one of its files, changed."""
from __future__ import annotations

import duckdb
import pytest
from helpers import two_walks

from pipeline import page_cache
from pipeline.run import rebuild_reports, run_pipeline


@pytest.fixture
def folder(tmp_path):
    return two_walks(tmp_path)


def _mtimes(out):
    return {p.relative_to(out).as_posix(): p.stat().st_mtime_ns
            for p in [*out.glob("*.md"), *(out / "figures").glob("*.png")]}


def test_unchanged_pages_are_not_drawn_again_and_changed_ones_are(folder):
    data, out = folder
    run_pipeline(data, out, jobs=1, progress=False)
    first = _mtimes(out)
    texts = {p.name: p.read_text() for p in out.glob("*.md")}
    run_pipeline(data, out, jobs=1, progress=False)
    second = _mtimes(out)
    redrawn = sorted(k for k in first if second.get(k) != first[k])
    assert redrawn == ["run.md"]  # it shows this run's id, times and stage timings
    assert {p.name: p.read_text() for p in out.glob("*.md") if p.name != "run.md"} == \
        {k: v for k, v in texts.items() if k != "run.md"}

    # a missing figure: its page is drawn again, the figure is back
    fig = next(k for k in first if k.startswith("figures/steps_"))
    (out / fig).unlink()
    run_pipeline(data, out, jobs=1, progress=False)
    third = _mtimes(out)
    assert fig in third and third["steps.md"] != second["steps.md"]
    assert third["pdr.md"] == second["pdr.md"]

    # `pdr-batch report` draws every page
    rebuild_reports(out)
    assert all(v != third[k] for k, v in _mtimes(out).items())


def test_the_key_follows_the_tables_a_page_reads(tmp_path):
    con = duckdb.connect()
    con.execute("create table a as select 1 as x")
    con.execute("create table b as select 2 as y")
    log = page_cache.ReadLog(con)
    log.execute("with c as (select * from a) select * from c").fetchall()
    log.execute("describe b").fetchall()
    log.execute("select count(*) from information_schema.tables where table_name = ?", ["zz"]).fetchall()
    assert log.tables == {"a", "b", "zz"}
    before = page_cache.table_digest(con, "a")
    con.execute("insert into a values (3)")
    assert page_cache.table_digest(con, "a") != before
    assert page_cache.table_digest(con, "zz") == "missing"


@pytest.mark.slow
def test_pages_rendered_beside_each_other_are_the_pages_rendered_one_by_one(folder, tmp_path):
    """--jobs 2 draws the pages in two worker processes: the same pages, and each page's record
    names its own files only (a snapshot of OUT/figures could not tell two pages' files apart)."""
    import json

    data, out = folder
    run_pipeline(data, out, jobs=1, progress=False)
    one = {p.name: p.read_text() for p in out.glob("*.md") if p.name != "run.md"}
    records_one = {p.name: json.loads(p.read_text())["files"] for p in (out / "warehouse" / "pages").glob("*.json")}
    out2 = tmp_path / "out2"
    run_pipeline(data, out2, jobs=2, progress=False)
    assert {p.name: p.read_text() for p in out2.glob("*.md") if p.name != "run.md"} == one
    records_two = {p.name: json.loads(p.read_text())["files"] for p in (out2 / "warehouse" / "pages").glob("*.json")}
    assert {k: sorted(v) for k, v in records_two.items()} == {k: sorted(v) for k, v in records_one.items()}
    assert any(records_two.values())
    before = _mtimes(out2)
    run_pipeline(data, out2, jobs=2, progress=False)  # unchanged: only run.md is drawn again
    assert sorted(k for k, v in _mtimes(out2).items() if before.get(k) != v) == ["run.md"]
