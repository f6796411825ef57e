"""The stage list of pipeline/stages.py: every SQL file is listed once, every stage reads only
tables written by earlier stages, every public table is written by exactly one stage, and the
README's stage table is the list's."""
from __future__ import annotations

import re

import pytest
from conftest import ROOT

from pipeline import db as dbm
from pipeline import schema, stages


def test_every_sql_file_is_listed_once_and_in_file_order():
    listed = [s.sql.name for s in stages.STAGES if s.sql is not None]
    assert sorted(listed) == sorted(p.name for _, p in dbm.stage_files())
    assert len(listed) == len(set(listed))
    assert listed == sorted(listed), "the SQL files are listed in the order of their number prefixes"


def test_every_stage_reads_tables_written_before_it():
    tables = set(schema.BY_NAME)
    written: set[str] = set()
    for stage in stages.STAGES:
        if stage.phase == "set":
            missing = {t for t in stage.inputs if t in tables} - written
            assert not missing, f"{stage.name} reads {sorted(missing)} before any stage writes them"
        written |= set(stage.outputs) if stage.phase == "set" else set()
    # what a SQL stage reads is a table
    for stage in stages.STAGES:
        if stage.sql is not None:
            assert set(stage.inputs) <= tables, stage.name


def test_every_public_table_is_written_by_one_set_stage():
    writers: dict[str, list[str]] = {}
    for stage in stages.database_stages():
        for t in stage.outputs:
            writers.setdefault(t, []).append(stage.name)
    assert {t: w for t, w in writers.items() if len(w) > 1} == {}
    assert set(writers) == set(schema.BY_NAME)


def test_sql_inputs_skip_ctes_and_comments():
    sql = """-- from nothing
    with walks as (select * from steps s join segments g using (recording_id)),
         k as materialized (select * from walks)
    select * from k left join "recordings" r on true"""
    assert stages.sql_inputs(sql) == ("recordings", "segments", "steps")


def test_a_sql_file_that_is_not_listed_is_refused(tmp_path, monkeypatch):
    import duckdb

    from pipeline.config import load_config

    (tmp_path / "999_extra.sql").write_text("select 1 as x")
    monkeypatch.setattr(dbm, "sql_dir", lambda: tmp_path)
    with pytest.raises(RuntimeError, match="999_extra.sql is not listed|999_extra.sql"):
        stages.run_stages(duckdb.connect(), load_config(), tmp_path, only=())


def test_readme_stage_table_is_generated_from_the_list():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(re.escape(stages.README_BEGIN) + r"\n(.*?)\n" + re.escape(stages.README_END), text, re.S)
    assert m, "README.md lacks the stage table; `python -m pipeline.stages --readme` writes it"
    assert m.group(1).strip() == stages.markdown().strip()
