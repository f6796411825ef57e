"""The stages of a run, in order: what each reads, what it writes, and what decides whether it is
recomputed. This list is the one place the order lives; ``run`` walks it.

Two phases:

- ``recording`` stages run in the per-recording task (a worker process or a Dask worker), for
  every recording whose fingerprint changed (file content, manifest row, configuration, code
  version; :mod:`pipeline.state`); an unchanged recording's warehouse files are reused whole.
- ``set`` stages run in list order on the new results database, once every recording is done.
  A Python set stage with a ``key`` is cached under that key (its tables as Parquet files in
  ``OUT/warehouse/<stage>/<key>/``) and computed only when the key changes; the SQL stages are
  cheap selects and are run on every build.

A run whose set inputs are those of the database in place (:data:`SET_INPUTS`: the same
:func:`pipeline.run.set_inputs_key` as the last run's ``runs.set_inputs_key``) builds no table
again: the new database is a copy of the previous one, in which only the ``every_run`` stages
(the recordings' per-run columns, the run history, the checks of those tables) are written.

A SQL stage is a file ``sql/NNN_name.sql`` (one select) that becomes table ``name``; its inputs
are read from the select's ``from`` and ``join`` clauses. A new SQL file must be added to
:data:`STAGES` (a run refuses a file that is not listed), where it is placed after the stages
whose tables it reads (tests/test_stages.py checks the order).
"""
from __future__ import annotations

import importlib
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal

import duckdb
import pandas as pd

from pipeline import db as dbm
from pipeline.config import Config
from pipeline.timing import StageTimer

log = logging.getLogger("pdr-batch")

#: Per-recording result tables written by the kernels stage, one Parquet file per recording.
PER_RECORDING_TABLES = ("steps", "step_event_scores", "step_cadence", "allan", "noise_parameters", "window_features",
                        "error_model_fits", "static_intervals", "noise_budget", "segment_quality", "norm_series")

#: What decides whether a per-recording stage runs again (pipeline.state.fingerprint).
FINGERPRINT = "the file content, the manifest row, the configuration, the code version"

#: What decides whether the set stages run at all (pipeline.run.set_inputs_key): when it equals
#: the last run's, the previous database's tables are reused.
SET_INPUTS = ("the manifest, the recordings' rows (per-run columns left out), their fingerprints and warehouse "
              "files, the configuration, the code version")


@dataclass
class Build:
    """What the set stages work on: the new database, the configuration, OUT, and (in a run) the
    manifest, the recordings' rows and the run's own record (for `runs` and `stage_timings`)."""
    con: duckdb.DuckDBPyConnection
    config: Config
    out_dir: Path
    manifest: Any = None                  # pipeline.manifest.Manifest
    rows: list[dict] | None = None        # the `recordings` rows of the per-recording phase
    run: dict | None = None               # run_id, started_at, history, data_dir, n_skipped, timings
    timer: StageTimer = field(default_factory=StageTimer)
    memo: dict[str, Any] = field(default_factory=dict)
    #: the database is a copy of the previous run's, whose set inputs were these: only the
    #: ``every_run`` stages are run
    reused: bool = False


@dataclass(frozen=True)
class Stage:
    """One stage of the run.

    name : the stage (and, for a SQL stage, its table)
    phase : ``recording`` (per recording, in a worker) or ``set`` (on the new database)
    inputs : the tables (or, in words, the files) it reads
    outputs : the tables it writes (per-recording stages: the warehouse files of those tables)
    cache : what decides whether it is recomputed, in words (the key's parts)
    func : ``"module:function"`` (resolved when run, so listing the stages imports nothing heavy).
        A set stage's function takes a :class:`Build` and returns either a row count or, for a
        stage with a ``key``, its tables {name: frame}; a recording stage's function takes the
        task's state (pipeline.run.RecordingWork)
    key : ``"module:function"`` of Build -> cache key (str), for a cached Python set stage
    cache_dir : ``"module:function"`` of (out_dir, config) -> the folder holding the key folders
        (default OUT/warehouse/<name>)
    sql : the SQL file of a SQL stage
    timed : whether its time goes into `stage_timings` (the stages that write that table are not)
    every_run : written on every run, also when the set inputs are unchanged and the previous
        database is reused (its outputs hold what differs from run to run)
    """
    name: str
    phase: Literal["recording", "set"]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    cache: str
    func: str | None = None
    key: str | None = None
    cache_dir: str | None = None
    sql: Path | None = None
    timed: bool = True
    every_run: bool = False

    def function(self) -> Callable:
        return _resolve(self.func)


def _resolve(ref: str | None) -> Callable:
    if ref is None:
        raise ValueError("stage has no function")
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


_CTE = re.compile(r"\b([a-z_][a-z0-9_]*)\s+as\s+(?:materialized\s+|not\s+materialized\s+)?\(", re.I)
_SOURCE = re.compile(r"\b(?:from|join)\s+\"?([a-z_][a-z0-9_]*)\"?", re.I)


def _strip_comments(sql: str) -> str:
    return "\n".join(line.split("--", 1)[0] for line in sql.splitlines())


def sql_inputs(sql: str) -> tuple[str, ...]:
    """The tables a select reads: names after ``from``/``join`` that are not its own CTEs (sorted)."""
    code = _strip_comments(sql)
    ctes = {m.group(1).lower() for m in _CTE.finditer(code)}
    names = {m.group(1).lower() for m in _SOURCE.finditer(code)}
    return tuple(sorted(names - ctes - {"unnest", "range", "generate_series", "read_parquet", "lateral"}))


def _sql(file: str) -> Stage:
    path = dbm.sql_dir() / file
    m = dbm.STAGE_RE.match(file)
    if m is None:
        raise ValueError(f"{file}: a SQL stage file is named NNN_name.sql")
    inputs = sql_inputs(dbm.read_sql(path)) if path.is_file() else ()
    return Stage(m.group(2), "set", inputs, (m.group(2),), "none (a select, run on every build)", sql=path)


SIMULATE_TABLES = ("table2_accel_scale_effect", "table2_by_pattern", "table3_gyro_bias_effect",
                   "table4_gyro_scale_effect", "pdr_error_budget", "fig3_series", "fig8_series", "fig9_series",
                   "fig9_heading")
CLASSIFY_TABLES = ("window_predictions", "classifier_evaluation", "reject_curve", "lda_projection")


def _stages() -> tuple[Stage, ...]:
    return (
        Stage("ingest", "recording", ("the recording's file", "its manifest row"), ("warehouse samples",),
              FINGERPRINT, func="pipeline.run:ingest_stage"),
        Stage("kernels", "recording", ("warehouse samples",), PER_RECORDING_TABLES, FINGERPRINT,
              func="pipeline.run:kernels_stage"),
        Stage("recordings", "set", ("the recordings' rows",), ("recordings",),
              "none (written on every run: its per-run columns)", func="pipeline.run:recordings_stage",
              every_run=True),
        Stage("warehouse", "set", ("the manifest", "recordings", "warehouse results"),
              ("segments", "events", *PER_RECORDING_TABLES),
              "none (gathered from the warehouse on every build)", func="pipeline.run:warehouse_stage"),
        # Classification first: the motion modes decide which steps of an unlabelled recording feed PDR (4.4).
        Stage("classify", "set", ("window_features", "recordings"), CLASSIFY_TABLES,
              "the feature rows (with subject and split), [classify], the code version",
              func="pipeline.set_stages:classify_tables", key="pipeline.set_stages:classify_key"),
        _sql("006_recording_labels.sql"),
        _sql("007_motion_intervals.sql"),
        _sql("007_walk_edges.sql"),
        _sql("008_pdr_steps.sql"),
        Stage("walk_edge_warnings", "set", ("walk_edges", "motion_intervals", "steps", "recordings"), (),
              "none (written on every run: recordings.warnings is)",
              func="pipeline.set_stages:walk_edge_warnings", timed=False, every_run=True),
        _sql("010_step_segments.sql"),
        _sql("020_step_count_errors.sql"),
        _sql("030_step_length_walks.sql"),
        _sql("040_step_length_models.sql"),
        _sql("045_step_length_honest.sql"),
        _sql("046_step_length_groups.sql"),
        _sql("050_distance_estimates.sql"),
        _sql("060_trajectory_steps.sql"),
        Stage("trajectory", "set", ("trajectory_steps",), ("trajectory",), "none (run on every build)",
              func="pipeline.set_stages:trajectory_stage"),
        _sql("070_confusion.sql"),
        _sql("080_closure.sql"),
        Stage("simulate", "set", (), SIMULATE_TABLES, "[simulate], the code version",
              func="pipeline.set_stages:simulate_tables", key="pipeline.set_stages:simulate_key",
              cache_dir="pipeline.set_stages:simulate_root"),
        Stage("runs", "set", ("the previous runs' history", "this run's record"), ("runs", "stage_timings"),
              "none (written on every run)", func="pipeline.run:runs_stage", timed=False, every_run=True),
        Stage("checks", "set", ("every table above",), ("checks",),
              "none (evaluated on every run; a reused database: the rules on the tables written again)",
              func="pipeline.stages:checks_stage", timed=False, every_run=True),
    )


#: The stages of a run, in order.
STAGES: tuple[Stage, ...] = _stages()
BY_NAME = {s.name: s for s in STAGES}


def recording_stages() -> tuple[Stage, ...]:
    return tuple(s for s in STAGES if s.phase == "recording")


def database_stages() -> tuple[Stage, ...]:
    return tuple(s for s in STAGES if s.phase == "set")


def unlisted_sql_files() -> list[Path]:
    """SQL stage files in sql/ that :data:`STAGES` does not list (a run refuses them)."""
    listed = {s.sql.name for s in STAGES if s.sql is not None}
    return [p for _, p in dbm.stage_files() if p.name not in listed]


def stage_params(config: Config) -> dict:
    """Values of the ``$name`` parameters the SQL stage files may use, from the configuration."""
    return {
        "model": config.classify.mode_model,          # [classify] applied_model
        "pdr_modes": list(config.classify.pdr_modes),  # [classify] pdr_modes
        "merge_gap_s": config.classify.merge_gap_s,    # [classify] merge_gap_s, s
        "still_modes": list(config.classify.still_modes),  # [classify] still_modes
        "window_s": config.windows.window_s,           # [windows] window_s, s
        "max_missing": config.steps.max_missing_calibration,  # [steps] max_missing_calibration
        "max_count_error": config.steps.max_count_error_calibration,  # [steps] max_count_error_calibration
        "min_group_walks": config.step_length.min_group_walks,  # [step_length] min_group_walks
        "model_scope": config.step_length.model_scope,          # [step_length] model_scope
        "model_average": config.step_length.model_average,      # [step_length] model_average
    }


def _params_for(sql: str, params: dict) -> dict:
    """The subset of ``params`` that ``sql`` names as ``$name`` (comments ignored): DuckDB refuses extras."""
    used = set(re.findall(r"\$([A-Za-z_]\w*)", _strip_comments(sql)))
    missing = used - params.keys()
    if missing:
        raise KeyError(f"SQL stage uses unknown parameters: {sorted(missing)}")
    return {k: v for k, v in params.items() if k in used}


def cache_root(stage: Stage, out_dir: Path | str, config: Config) -> Path:
    """The folder holding the key folders of a cached stage."""
    if stage.cache_dir:
        return Path(_resolve(stage.cache_dir)(out_dir, config))
    return Path(out_dir) / "warehouse" / stage.name


def cached(cache: Path, compute: Callable[[], dict[str, pd.DataFrame]]) -> dict[str, pd.DataFrame]:
    """The tables stored in folder ``cache`` (one Parquet file each), or ``compute()`` stored there.

    The folder's name is the cache key; it is written whole under another name and renamed, so a
    folder that exists is complete.
    """
    import os
    import shutil

    from pipeline.warehouse import parquet_whole

    if cache.is_dir():
        files = sorted(cache.glob("*.parquet"))
        if all(parquet_whole(p) for p in files):
            return {p.stem: pd.read_parquet(p) for p in files}
        log.warning("the cached tables in %s are damaged (a file cut short): computed again", cache)
        shutil.rmtree(cache, ignore_errors=True)
    tables = compute()
    building = cache.with_name(f"{cache.name}.building-{os.getpid()}")
    building.mkdir(parents=True, exist_ok=True)
    for name, df in tables.items():
        df.to_parquet(building / f"{name}.parquet", index=False)
    try:
        os.replace(building, cache)
    except OSError:  # another process wrote it meanwhile: the same tables
        shutil.rmtree(building, ignore_errors=True)
    return tables


def _run_one(stage: Stage, build: Build, params: dict) -> int | None:
    from pipeline import schema

    if stage.sql is not None:
        return dbm.run_stage(build.con, stage.name, stage.sql, _params_for(dbm.read_sql(stage.sql), params))
    func = stage.function()
    if stage.key is None:
        return func(build)
    key = _resolve(stage.key)(build)
    tables = cached(cache_root(stage, build.out_dir, build.config) / key, lambda: func(build))
    for table in stage.outputs:
        df = tables.get(table)
        if df is not None and not df.empty:
            dbm.create_from_frame(build.con, table, df)
        else:
            build.con.execute(schema.empty_table_sql(table)).fetchall()
    return None


def run_stages(con: duckdb.DuckDBPyConnection, config: Config, out_dir: Path,
               only: tuple[str, ...] | None = None, timer: StageTimer | None = None,
               build: Build | None = None) -> list[tuple[str, int | None]]:
    """Walk the set stages in order (only those named in ``only``, if given); returns (stage, rows).

    ``build`` carries what the run's own stages need (manifest, rows, run record); without it a
    Build of ``con``, ``config`` and ``out_dir`` alone is used (enough for the SQL, classify and
    simulate stages). ``timer`` (optional) records each timed stage's wall-clock time.
    """
    unlisted = unlisted_sql_files()
    if unlisted:
        raise RuntimeError(f"SQL stage files not in pipeline/stages.py STAGES: {', '.join(p.name for p in unlisted)}; "
                           "add each where its inputs are ready")
    build = build or Build(con, config, Path(out_dir))
    if timer is not None:
        build.timer = timer
    params = stage_params(config)
    done = []
    for stage in database_stages():
        if only is not None and stage.name not in only:
            continue
        if build.reused and not stage.every_run:
            continue
        if stage.timed:
            with build.timer(stage.name):
                done.append((stage.name, _run_one(stage, build, params)))
        else:
            done.append((stage.name, _run_one(stage, build, params)))
    return done


def rewritten_tables() -> tuple[str, ...]:
    """The tables a run writes also when it reuses the previous database (the ``every_run`` stages'
    outputs, but for `checks`)."""
    return tuple(t for s in database_stages() if s.every_run for t in s.outputs if t != "checks")


def checks_stage(build: Build) -> int:
    """The contract's rules and sql/checks/*.sql into table `checks`; returns the broken rules.
    On a reused database only the rules on the tables written again are evaluated again."""
    from pipeline import schema

    return schema.write_checks(build.con, only=rewritten_tables() if build.reused else None)


def markdown() -> str:
    """The stage list as a markdown table (for the README)."""
    lines = ["| # | stage | phase | reads | writes | cache key |", "|---|---|---|---|---|---|"]
    for i, s in enumerate(STAGES, 1):
        name = f"`{s.sql.name}`" if s.sql is not None else s.name
        lines.append(f"| {i} | {name} | {s.phase} | {', '.join(s.inputs) or '—'} | {', '.join(s.outputs)} "
                     f"| {s.cache} |")
    return "\n".join(lines)


README_BEGIN = "<!-- stages: generated from pipeline/stages.py by `python -m pipeline.stages`; do not edit -->"
README_END = "<!-- end of stages -->"


def replace_readme_block(text: str) -> str:
    """``text`` (the README) with its generated stage table brought up to date."""
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        raise ValueError(f"README has no generated stage block ({README_BEGIN!r} … {README_END!r})")
    return text[:start] + f"{README_BEGIN}\n{markdown()}\n{README_END}" + text[end + len(README_END):]


if __name__ == "__main__":  # python -m pipeline.stages: rewrite README.md's stage table
    readme = Path(__file__).resolve().parents[1] / "README.md"
    readme.write_text(replace_readme_block(readme.read_text(encoding="utf-8")), encoding="utf-8")
    print(f"updated the stage table of {readme}")
