"""The column contract (pipeline/schema.py): it generates the README's table list and the empty
tables, and its checks find the rows that break a rule."""
from __future__ import annotations

import math

import duckdb
import pytest
from conftest import ROOT

from pipeline import schema


def _empty_db() -> duckdb.DuckDBPyConnection:
    con = duckdb.connect()
    for t in schema.TABLES:
        con.execute(schema.empty_table_sql(t.name))
    return con


def _failing(con) -> dict[str, int]:
    return {r["rule"]: r["n_failing"] for r in schema.evaluate_checks(con) if r["n_failing"]}


def test_readme_table_list_is_generated_from_the_contract():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert schema.readme_block() in readme, "README's table list drifted: run `python -m pipeline.schema`"
    for t in schema.TABLES:
        assert f"| `{t.name}` |" in readme


def test_every_table_and_column_is_declared_once_with_a_known_type():
    names = [t.name for t in schema.TABLES]
    assert len(names) == len(set(names))
    types = {schema.VARCHAR, schema.DOUBLE, schema.BIGINT, schema.INTEGER, schema.BOOLEAN, schema.TIMESTAMPTZ}
    for t in schema.TABLES:
        cols = [col.name for col in t.all_columns]
        assert len(cols) == len(set(cols)), t.name
        assert all(col.type in types for col in t.all_columns), t.name
        assert set(t.unique) <= set(cols), t.name


def test_empty_tables_match_the_contract_and_pass_every_check():
    con = _empty_db()
    assert schema.schema_problems(con) == []
    assert _failing(con) == {}


def test_checks_find_rows_that_break_a_rule():
    con = _empty_db()
    con.execute("""insert into step_length_models (calibration_group, pattern, q, K, n_walks, n_walks_excluded,
                   total_m, rank) values ('g', 'p1', 1.0, 0.0, 2, 0, 10.0, 1), ('g', 'p9', 0.5, 0.4, 2, 0, 10.0, 2),
                   ('g', 'p1', 1.0, 0.5, 2, 0, 10.0, 3)""")
    con.execute("""insert into steps (recording_id, step_index, t_start_s, t_end_s, inferred, patterns_imputed)
                   values ('r', 0, 1.0, 0.5, false, false), ('r', 1, null, 2.0, false, false)""")
    con.execute("insert into recordings (recording_id, path, manifest_row, status, reused) "
                "values ('r', 'r.csv', 2, 'ok', false)")
    con.execute("insert into step_event_scores (recording_id, scope, n_reference, n_detected, precision, recall) "
                "values ('r', 'recording', 0, 3, 'NaN', 1.5)")
    failing = _failing(con)
    assert failing == {
        "step_length_models.K > 0": 1,                       # K = 0 (eq. 14 needs K > 0)
        "step_length_models.pattern in (p1, p2, p3, p4, p5, p6)": 1,
        "step_length_models unique (calibration_group, pattern, q)": 1,
        "steps.t_start_s not null": 1,
        "sql/checks/steps_end_after_start.sql": 1,           # t_end_s <= t_start_s
        "step_event_scores.recall >= 0 and <= 1": 1,         # NaN precision is allowed, 1.5 is not
    }


def test_a_database_that_drifts_from_the_contract_is_reported():
    con = _empty_db()
    con.execute("drop table closure")
    con.execute("alter table steps add column surprise double")
    con.execute("alter table trajectory drop column y_m")
    con.execute("create or replace table confusion as select 'm' as model, 's' as scheme, 'a' as true_label, "
                "'b' as predicted_label, 1.5 as n, 0::bigint as n_rejected")
    con.execute("create table scratch (x integer)")
    problems = {name: problem for name, _, problem in schema.schema_problems(con)}
    assert problems == {
        "closure exists": "table missing",
        "steps.surprise declared": "column not in pipeline/schema.py",
        "trajectory.y_m exists": "column missing",
        "confusion.n is BIGINT": "column is DECIMAL(2,1)",
        "scratch declared": "table not in pipeline/schema.py",
    }
    failing = _failing(con)
    assert "trajectory.y_m not null" not in failing  # reported once, as the missing column
    assert failing["closure exists"] == 1


def test_conform_adds_missing_columns_and_casts_untyped_ones():
    con = duckdb.connect()
    con.execute("create table segments as select 'r' as recording_id, 'all' as segment_id, null as label, "
                "2.0 as true_steps, true as whole_recording, 'x' as surplus")
    schema.conform(con, "segments")
    cols = dict(con.execute("select column_name, data_type from information_schema.columns "
                            "where table_name = 'segments'").fetchall())
    expected = {col.name: col.type for col in schema.table("segments").all_columns}
    assert {k: v for k, v in cols.items() if k != "surplus"} == expected
    assert cols["surplus"] == "VARCHAR"  # kept, and reported by the schema check
    assert con.execute("select true_steps, start_s from segments").fetchall() == [(2, None)]


def test_a_renamed_column_keeps_its_old_name_as_a_copy():
    """steps.level_mps2 is now level_ms2 (one spelling of m/s²); SQL that names the old column keeps
    working: conform gives the table a copy under the old name, declared in the contract."""
    con = duckdb.connect()
    con.execute("create table steps as select 'r' as recording_id, 0::bigint as step_index, 9.7 as level_ms2, "
                "1.5 as peak_height_ms2, 20.0 as rise_rate_ms3")
    schema.conform(con, "steps")
    assert con.execute("select level_mps2, peak_height_mps2, rise_rate_mps3 from steps").fetchall() == [(9.7, 1.5, 20.0)]
    names = [col.name for col in schema.table("steps").columns]
    for old, new in schema.RENAMED_COLUMNS["steps"].items():
        assert names.index(old) > names.index(new)
    assert not [p for p in schema.schema_problems(con) if p[1] == "steps"]


@pytest.mark.parametrize("t", schema.TABLES, ids=lambda t: t.name)
def test_every_range_rule_is_a_number(t):
    for col in t.all_columns:
        for bound in (col.ge, col.gt, col.le):
            assert bound is None or math.isfinite(bound)
        if col.ge is not None or col.gt is not None or col.le is not None:
            assert col.type in (schema.DOUBLE, schema.BIGINT, schema.INTEGER), (t.name, col.name)
