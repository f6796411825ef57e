"""Golden snapshots of the bundled sample (data/sample): the report pages and key tables of a run,
compared with tests/snapshots/. A deliberate change is recorded with `pytest --snapshot-update`
(then review the diff of tests/snapshots/). Run-specific text (run id, times, code version, paths)
is masked; numbers are compared as printed (pages) or to 6 significant digits (tables).

A second run over the same output (every recording unchanged, reused) must give the same pages and
tables: the outputs depend on the data and the configuration only.
"""
from __future__ import annotations

import re
import shutil

import duckdb
import pytest
from conftest import ROOT
from typer.testing import CliRunner

from pipeline.cli import app

pytestmark = pytest.mark.slow

SNAPSHOTS = ROOT / "tests" / "snapshots"
PAGES = ("run.md", "steps.md", "pdr.md", "allan.md", "simulate.md", "classify.md")
TABLES = {
    "recordings": "select recording_id, status, fs_hz, n_samples, duration_s, has_gyro, n_gaps, missing_fraction, "
                  "warnings from recordings order by recording_id",
    "step_count_errors": "select * from step_count_errors order by recording_id, segment_id",
    "step_event_scores": "select * from step_event_scores order by recording_id, scope, segment_id",
    "step_length_models": "select * from step_length_models order by calibration_group, rank, pattern, q",
    "distance_estimates": "select * from distance_estimates where rank = 1 order by recording_id, segment_id",
    "closure": "select * from closure order by recording_id, segment_id",
    "noise_parameters": "select recording_id, sensor, axis, white_noise, bias_instability, rate_random_walk, grade, "
                        "grade_basis from noise_parameters order by recording_id, sensor, axis",
    "classifier_evaluation": "select model, scheme, accuracy, balanced_accuracy, coverage, n_windows "
                             "from classifier_evaluation order by model, scheme",
    "motion_intervals": "select * from motion_intervals order by recording_id, interval_index",
    "table2_accel_scale_effect": "select * from table2_accel_scale_effect order by q",
    "table3_gyro_bias_effect": "select * from table3_gyro_bias_effect order by bias_instability_deg_h",
    "table4_gyro_scale_effect": "select * from table4_gyro_scale_effect order by scale_factor_error_pct",
    "checks": "select count(*) as rules, count(*) filter (where n_failing > 0) as broken from checks",
}
_MASKS = [
    (re.compile(r"run id: `[^`]*`"), "run id: `<run id>`"),
    (re.compile(r"started: .*, finished: .*"), "started: <time>, finished: <time>"),
    (re.compile(r"code version [^\s]+"), "code version <version>"),
    (re.compile(r"\(hash `[0-9a-f]+`\)"), "(hash `<config hash>`)"),
    (re.compile(r"data folder: .*"), "data folder: <data>"),
    (re.compile(r"\d+ unchanged since the last run"), "<n> unchanged since the last run"),
    (re.compile(r"## Time per stage\n.*", re.S), "## Time per stage\n\n<stage_timings of the run>\n"),
]


def _masked(text: str) -> str:
    for pattern, repl in _MASKS:
        text = pattern.sub(repl, text)
    return text


def _tables(out) -> dict[str, str]:
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    try:
        return {name: con.execute(sql).fetchdf().to_csv(index=False, float_format="%.6g", lineterminator="\n")
                for name, sql in TABLES.items()}
    finally:
        con.close()


def _outputs(out) -> dict[str, str]:
    got = {f"pages/{p}": _masked((out / p).read_text(encoding="utf-8")) for p in PAGES}
    got.update({f"tables/{name}.csv": text for name, text in _tables(out).items()})
    return got


@pytest.fixture(scope="module")
def sample_runs(tmp_path_factory):
    """data/sample run twice into one output folder: (outputs of run 1, outputs of run 2, the folder)."""
    data = tmp_path_factory.mktemp("golden") / "sample"
    shutil.copytree(ROOT / "data" / "sample", data)
    out = data.parent / "out"
    runner = CliRunner()
    first = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert first.exit_code == 0, first.output
    one = _outputs(out)
    second = runner.invoke(app, ["run", str(data), "--out", str(out), "-q"])
    assert second.exit_code == 0, second.output
    return one, _outputs(out), out


def test_sample_pages_and_tables_match_the_snapshots(sample_runs, request):
    got, _, _ = sample_runs
    if request.config.getoption("--snapshot-update"):
        for name, text in got.items():
            path = SNAPSHOTS / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        return
    missing = [name for name in got if not (SNAPSHOTS / name).exists()]
    assert not missing, f"no snapshot for {missing}: run `pytest tests/test_golden.py --snapshot-update`"
    changed = [name for name, text in got.items() if (SNAPSHOTS / name).read_text(encoding="utf-8") != text]
    assert not changed, (f"outputs differ from tests/snapshots/ for {changed}; if the change is intended, "
                         "run `pytest tests/test_golden.py --snapshot-update` and review the diff")


def test_a_second_run_gives_the_same_pages_and_tables(sample_runs):
    one, two, _ = sample_runs
    assert [k for k in one if one[k] != two[k]] == []


def test_report_on_a_copied_database_alone_gives_the_same_pages_figures_and_kalibr_files(sample_runs, tmp_path):
    *_, out = sample_runs
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copyfile(out / "results.duckdb", copy / "results.duckdb")
    res = CliRunner().invoke(app, ["report", str(copy)])
    assert res.exit_code == 0, res.output
    assert {p: (copy / p).read_text(encoding="utf-8") for p in PAGES} == \
        {p: (out / p).read_text(encoding="utf-8") for p in PAGES}
    files = sorted(str(p.relative_to(out)) for d in ("figures", "kalibr") for p in (out / d).glob("*"))
    assert files and sorted(str(p.relative_to(copy)) for d in ("figures", "kalibr") for p in (copy / d).glob("*")) == files
    assert [f for f in files if (copy / f).read_bytes() != (out / f).read_bytes()] == []


def _readme_query(comment: str) -> str:
    """The SQL of the README's example query under the shell comment `comment`."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split(f"# {comment}\n", 1)[1]
    return block.split('pdr-batch query reports/sample "', 1)[1].split('"', 1)[0]


def test_readme_unlabelled_query_counts_each_mode_its_own_steps(sample_runs):
    """The README's 'how much of each unlabelled recording was walking' query: a recording's steps
    are split over its modes (not its totals repeated on every mode's row, N14)."""
    *_, out = sample_runs
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    try:
        got = con.execute(_readme_query("how much of each unlabelled recording was walking, and how many of "
                                        "its steps were kept for PDR")).fetchdf()
        assert len(got) and got.groupby("recording_id")["label"].nunique().max() > 1  # several modes per recording
        for rid, g in got.groupby("recording_id"):
            n_pdr = con.execute("select count(*) from pdr_steps where recording_id = ?", [rid]).fetchone()[0]
            n_all = con.execute("select count(*) from steps where recording_id = ?", [rid]).fetchone()[0]
            assert g["pdr_steps"].sum() == n_pdr
            assert g["detected_steps"].sum() <= n_all
            assert (g["pdr_steps"] <= g["detected_steps"]).all()
            # a PDR step in a mode's interval other than walking continues a walking interval's
            # rhythm up to a stop (walk_edges.kept): the sample session's walk starts at 49.15 s, 0.85 s
            # before its walking interval, and those two steps are kept
            continued = con.execute("""
                select m.label, count(*) from pdr_steps p
                join motion_intervals m on m.recording_id = p.recording_id
                 and (p.t_start_s + p.t_end_s) / 2 >= m.start_s and (p.t_start_s + p.t_end_s) / 2 < m.end_s
                join walk_edges e on e.recording_id = p.recording_id and e.kept
                 and (p.t_start_s + p.t_end_s) / 2 between e.first_mid_s and e.last_mid_s
                where p.recording_id = ? and m.label <> 'walking' group by all""", [rid]).fetchall()
            others = g.loc[~g["label"].isin(["walking"])].set_index("label")["pdr_steps"]
            assert others[others > 0].to_dict() == dict(continued)
        assert int(got.loc[got["label"] == "running", "pdr_steps"].sum()) == 0  # another gait: not continued
    finally:
        con.close()
