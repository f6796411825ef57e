"""The set-based stages after the per-recording work: SQL files and cross-recording Python stages.

SQL stage files ``sql/NNN_name.sql`` each hold one select and become table ``name``. Python stages
that need all recordings at once (the classifier's cross-validation, the sensor-grade simulation)
are registered here with a number of the same kind, and everything runs in number order.
"""
from __future__ import annotations

import logging
import re
from functools import partial
from pathlib import Path
from typing import Callable

import duckdb
import pandas as pd

from pipeline import db as dbm
from pipeline import schema
from pipeline.config import Config
from pipeline.timing import StageTimer

log = logging.getLogger("pdr-batch")

def _cached(cache: Path, compute: Callable[[], dict[str, pd.DataFrame]]) -> dict[str, pd.DataFrame]:
    """The tables stored in folder ``cache`` (one Parquet file each), or ``compute()`` stored there.

    The folder's name is the cache key; it is written whole under another name and renamed, so a
    folder that exists is complete.
    """
    import os
    import shutil

    if cache.is_dir():
        return {p.stem: pd.read_parquet(p) for p in sorted(cache.glob("*.parquet"))}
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


def _key(*parts: object) -> str:
    import hashlib
    import json

    from pipeline import code_version

    return hashlib.sha256(json.dumps([code_version(), *map(str, parts)]).encode()).hexdigest()[:16]


def _stage_classify(con: duckdb.DuckDBPyConnection, config: Config, out_dir: Path) -> None:
    """Cross-validated motion-mode classification over every recording's windows (chapter 4).

    Cached in OUT/warehouse/classify/ by the code, the [classify] parameters and the feature rows
    (with subject and split): an unchanged input is not cross-validated again.
    """
    from pipeline.classify import evaluate, lda_projection_frame

    feats = con.execute("""
        select w.*, r.subject, r.split
        from window_features w join recordings r using (recording_id)
        order by w.recording_id, w.window_start_s""").fetchdf()
    rows_hash = pd.util.hash_pandas_object(feats, index=False).sum() if not feats.empty else 0
    key = _key(repr(config.classify), list(feats.columns), int(rows_hash), len(feats))

    def compute() -> dict[str, pd.DataFrame]:
        if feats.empty:
            return {}
        results = dict(evaluate(feats, config.classify))
        results["lda_projection"] = lda_projection_frame(feats, config.classify)
        return results

    results = _cached(Path(out_dir) / "warehouse" / "classify" / key, compute)
    for table in ("window_predictions", "classifier_evaluation", "reject_curve", "lda_projection"):
        df = results.get(table)
        if df is not None and not df.empty:
            dbm.create_from_frame(con, table, df)
        else:
            con.execute(schema.empty_table_sql(table)).fetchall()


def simulate_cache(out_dir: Path | str, config: Config) -> Path:
    """The folder of the simulation tables for this code and [simulate]: OUT/warehouse/simulate/<key>,
    or <key> in the folder ``PDR_BATCH_SIMULATE_CACHE`` names (shared by every output folder; the
    test suite uses it)."""
    import os

    shared = os.environ.get("PDR_BATCH_SIMULATE_CACHE")
    return (Path(shared) if shared else Path(out_dir) / "warehouse" / "simulate") / _key(repr(config.simulate))


def simulate_cached(out_dir: Path | str, config: Config) -> bool:
    cache = simulate_cache(out_dir, config)
    return cache.is_dir() and any(cache.glob("*.parquet"))


def compute_simulation(out_dir: str, config: Config) -> dict:
    """Run the simulation into its cache (a task the run gives a worker beside the recordings,
    since it needs none); returns {"stage_timings": [...]}."""
    from pipeline.simulate import simulate_tables
    from pipeline.timing import StageTimer

    timer = StageTimer()
    with timer("simulate (worker)"):
        _cached(simulate_cache(out_dir, config), lambda: simulate_tables(config.simulate))
    return {"stage_timings": timer.records}


def _stage_simulate(con: duckdb.DuckDBPyConnection, config: Config, out_dir: Path) -> None:
    """The sensor-grade error budgets of Tables 2–4 (and the Monte Carlo budget), by simulation.

    The simulation depends only on the code and the [simulate] parameters, so its tables are
    cached (:func:`simulate_cache`) and recomputed only when either changes; a run computes them
    in a worker beside the recordings when they are missing.
    """
    from pipeline.simulate import simulate_tables

    tables = _cached(simulate_cache(out_dir, config), lambda: simulate_tables(config.simulate))
    for table, df in tables.items():
        dbm.create_from_frame(con, table, df)


#: number -> (name, function); run between the SQL files of neighbouring numbers. Classification
#: comes first: the motion modes decide which steps of an unlabelled recording feed PDR (4.4).
PYTHON_STAGES: dict[int, tuple[str, Callable]] = {
    5: ("classify", _stage_classify),
    90: ("simulate", _stage_simulate),
}


def stage_params(config: Config) -> dict:
    """Values of the ``$name`` parameters the SQL stage files may use, from the configuration."""
    return {
        "model": config.classify.mode_model,          # [classify] applied_model
        "pdr_modes": list(config.classify.pdr_modes),  # [classify] pdr_modes
        "merge_gap_s": config.classify.merge_gap_s,    # [classify] merge_gap_s, s
        "max_missing": config.steps.max_missing_calibration,  # [steps] max_missing_calibration
        "min_group_walks": config.step_length.min_group_walks,  # [step_length] min_group_walks
        "model_scope": config.step_length.model_scope,          # [step_length] model_scope
        "model_average": config.step_length.model_average,      # [step_length] model_average
    }


def _params_for(sql: str, params: dict) -> dict:
    """The subset of ``params`` that ``sql`` names as ``$name`` (comments ignored): DuckDB refuses extras."""
    code = "\n".join(line.split("--", 1)[0] for line in sql.splitlines())
    used = set(re.findall(r"\$([A-Za-z_]\w*)", code))
    missing = used - params.keys()
    if missing:
        raise KeyError(f"SQL stage uses unknown parameters: {sorted(missing)}")
    return {k: v for k, v in params.items() if k in used}


def run_stages(con: duckdb.DuckDBPyConnection, config: Config, out_dir: Path,
               only: tuple[str, ...] | None = None, timer: StageTimer | None = None) -> list[tuple[str, int | None]]:
    """Run the SQL files and Python stages in number order; returns (stage, rows) pairs.

    ``timer`` (optional) records each stage's wall-clock time."""
    timer = timer or StageTimer()
    stages: list[tuple[int, str, Callable[[], int | None]]] = []
    params = stage_params(config)
    for name, path in dbm.stage_files():
        number = int(path.name[:3])
        used = _params_for(dbm.read_sql(path), params)
        stages.append((number, name, partial(dbm.run_stage, con, name, path, used)))
    for number, (name, func) in PYTHON_STAGES.items():
        stages.append((number, name, partial(func, con, config, out_dir)))
    done = []
    for _, name, call in sorted(stages, key=lambda s: s[0]):
        if only is not None and name not in only:
            continue
        with timer(name):
            done.append((name, call()))
    return done
