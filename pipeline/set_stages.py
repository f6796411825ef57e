"""The cross-recording Python stages of pipeline/stages.py: classification, the PDR tracks and
the simulation.

Each is a pair: a cache key (Build -> str) and a computation (Build -> {table: frame}); the stage
walker (:func:`pipeline.stages.run_stages`) stores the tables under the key and recomputes them
only when the key changes. The simulation's cache can also be filled by a worker beside the
recordings (:func:`compute_simulation`), since it reads no recording.
"""
from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from pipeline.config import Config
from pipeline.stages import Build, cached


def _key(*parts: object) -> str:
    from pipeline import cache_key

    return cache_key(*parts)


def _features(build: Build) -> pd.DataFrame:
    """Every recording's window features with its subject and split (read once per build)."""
    if "classify_features" not in build.memo:
        build.memo["classify_features"] = build.con.execute("""
            select w.*, r.subject, r.split
            from window_features w join recordings r using (recording_id)
            order by w.recording_id, w.window_start_s""").fetchdf()
    return build.memo["classify_features"]


def classify_key(build: Build) -> str:
    """The classification's cache key: the code, the [classify] parameters and the feature rows
    (with subject and split): an unchanged input is not cross-validated again."""
    feats = _features(build)
    rows_hash = pd.util.hash_pandas_object(feats, index=False).sum() if not feats.empty else 0
    return _key(repr(build.config.classify), list(feats.columns), int(rows_hash), len(feats))


def classify_tables(build: Build) -> dict[str, pd.DataFrame]:
    """Cross-validated motion-mode classification over every recording's windows (chapter 4), and
    the LDA projection of Fig. 12.

    The cross-validation is kept in OUT/warehouse/classify_cv/<key> (:func:`classify_cv_key`: the
    labelled windows, [classify], the code): a run whose labelled windows are unchanged (an
    unlabelled recording added or changed) only predicts the unlabelled windows. With ``--jobs``
    above 1 the fits are spread over that many worker processes."""
    from pipeline.classify import cv_part, evaluate, lda_projection_frame
    from pipeline.parallel import worker_pool

    feats = _features(build)
    if feats.empty:
        prune_key_folders(classify_cv_root(build.out_dir), keep=None)
        return {}
    jobs = int((build.run or {}).get("jobs", 1) or 1)
    cache = classify_cv_root(build.out_dir) / classify_cv_key(feats, build.config)
    cv = {p.stem: pd.read_parquet(p) for p in sorted(cache.glob("*.parquet"))} if cache.is_dir() else None
    pool = worker_pool(jobs) if jobs > 1 else None  # the run's cores: the set stages run alone
    try:
        results = dict(evaluate(feats, build.config.classify, n_jobs=jobs, pool=pool, cv=cv))
    finally:
        if pool is not None:
            pool.shutdown(wait=True)
    if cv is None:
        cached(cache, lambda: cv_part(results))
    prune_key_folders(cache.parent, keep=cache.name)  # another key's: a labelled set or [classify] no longer read
    results.pop("novelty_limits", None)
    results["lda_projection"] = lda_projection_frame(feats, build.config.classify)
    return results


def classify_cv_root(out_dir: Path | str) -> Path:
    return Path(out_dir) / "warehouse" / "classify_cv"


def classify_cv_key(feats: pd.DataFrame, config: Config) -> str:
    """The cross-validation's cache key: the code, [classify] and the labelled windows' rows
    (features, label, recording, subject, split, times), in the order the stage reads them."""
    lab = feats[feats["label"].notna()]
    rows_hash = int(pd.util.hash_pandas_object(lab, index=False).sum()) if not lab.empty else 0
    return _key("cv", repr(config.classify), list(feats.columns), rows_hash, len(lab))


#: the names of the cache key folders :func:`_key` makes (16 hex digits): the only folders pruned
KEY_FOLDER = re.compile(r"[0-9a-f]{16}")


def prune_key_folders(root: Path, keep: str | None) -> list[str]:
    """Remove the key folders of ``root`` (OUT/warehouse/classify_cv, OUT/warehouse/simulate) but
    ``keep`` (None: all), and return their names. Only folders named like a key and holding
    nothing but files (the cached tables, half-written temporaries) are removed: anything else in
    ``root`` (the simulate cache's noise_budget folder, a user's file) stays."""
    import shutil

    if not root.is_dir() or root.is_symlink():
        return []
    removed = []
    for old in sorted(root.iterdir()):
        if (old.name == keep or not KEY_FOLDER.fullmatch(old.name) or old.is_symlink() or not old.is_dir()
                or any(not p.is_file() or p.is_symlink() for p in old.iterdir())):
            continue
        shutil.rmtree(old, ignore_errors=True)
        removed.append(old.name)
    return removed


def inside(path: Path, out_dir: Path | str) -> bool:
    """Whether ``path`` lies in the output folder (a cache there is the run's to prune; one
    outside, ``PDR_BATCH_SIMULATE_CACHE``, is shared by several output folders)."""
    try:
        Path(path).resolve().relative_to(Path(out_dir).resolve())
    except ValueError:
        return False
    return True


def prune_simulate_cache(out_dir: Path | str, config: Config) -> list[str]:
    """Remove the simulation tables of OUT/warehouse/simulate computed for other [simulate]
    parameters or another code version (the run reads only its own key's); returns the folder
    names removed. A cache outside OUT (``PDR_BATCH_SIMULATE_CACHE``, shared) is left alone."""
    root = simulate_root(out_dir, config)
    if not inside(root, out_dir):
        return []
    return prune_key_folders(root, keep=simulate_cache(out_dir, config).name)


def trajectory_stage(build: Build) -> int:
    """Table `trajectory`: each recording's PDR track (eq. 19) from `trajectory_steps`, by
    :func:`pipeline.signal.heading.propagate`, the mechanization the simulations run; returns
    its row count."""
    import numpy as np

    from pipeline import db as dbm
    from pipeline.signal.heading import propagate

    steps = build.con.execute("select * from trajectory_steps order by recording_id, step_index").fetchdf()
    x, y = np.empty(len(steps)), np.empty(len(steps))
    rid = steps["recording_id"].to_numpy()
    bounds = np.flatnonzero(np.r_[True, rid[1:] != rid[:-1], True]) if len(steps) else np.zeros(1, int)
    ds, psi = steps["step_length_m"].to_numpy(float), steps["heading_rad"].to_numpy(float)
    x0, y0 = steps["x0_m"].to_numpy(float), steps["y0_m"].to_numpy(float)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):  # one recording's steps: [a, b)
        x[a:b], y[a:b] = propagate(ds[a:b], psi[a:b], float(x0[a]), float(y0[a]))  # eq. 19
    track = steps.drop(columns=["x0_m", "y0_m"])
    track.insert(track.columns.get_loc("step_length_m") + 1, "x_m", x)
    track.insert(track.columns.get_loc("x_m") + 1, "y_m", y)
    dbm.create_from_frame(build.con, "trajectory", track)
    return len(track)


def simulate_key(build: Build) -> str:
    """The simulation's cache key: the code and the [simulate] parameters (it reads no recording)."""
    return _key(repr(build.config.simulate))


def simulate_root(out_dir: Path | str, config: Config) -> Path:
    """The folder of the simulation's key folders: OUT/warehouse/simulate, or the folder
    ``PDR_BATCH_SIMULATE_CACHE`` names (shared by every output folder; the test suite uses it)."""
    import os

    shared = os.environ.get("PDR_BATCH_SIMULATE_CACHE")
    return Path(shared) if shared else Path(out_dir) / "warehouse" / "simulate"


def noise_budget_cache(out_dir: Path | str, config: Config) -> Path:
    """The folder of the recordings' noise budgets simulated so far, one file per input key
    (:func:`pipeline.recording.cached_noise_budget`): OUT/warehouse/simulate/noise_budget, or in
    the shared ``PDR_BATCH_SIMULATE_CACHE``."""
    return simulate_root(out_dir, config) / "noise_budget"


def simulate_cache(out_dir: Path | str, config: Config) -> Path:
    """The folder of the simulation tables for this code and [simulate]."""
    return simulate_root(out_dir, config) / _key(repr(config.simulate))


def simulate_cached(out_dir: Path | str, config: Config) -> bool:
    cache = simulate_cache(out_dir, config)
    return cache.is_dir() and any(cache.glob("*.parquet"))


def compute_simulation(out_dir: str, config: Config) -> dict:
    """Run the simulation into its cache (a task the run gives a worker beside the recordings,
    since it needs none); returns {"stage_timings": [...]}."""
    from pipeline.simulate import simulate_tables as compute
    from pipeline.timing import StageTimer

    timer = StageTimer()
    with timer("simulate (worker)"):
        cached(simulate_cache(out_dir, config), lambda: compute(config.simulate))
    return {"stage_timings": timer.records}


def simulate_tables(build: Build) -> dict[str, pd.DataFrame]:
    """The sensor-grade error budgets of Tables 2–4, the Monte Carlo budget and the Fig. 3/8/9
    series, by simulation (a run computes them in a worker beside the recordings when missing)."""
    from pipeline.simulate import simulate_tables as compute

    return compute(build.config.simulate)


def walk_edge_text(n_steps: int, mode: str, side: str, edge_s: float, period_s: float, labels: str) -> str:
    """The warning for steps that continue a PDR interval's rhythm past its edge without a stop
    (``walk_edges`` rows not kept for want of a stop); times in s."""
    where = "after" if side == "end" else "before"
    edge = "ending" if side == "end" else "starting"
    into = "no interval (rejected windows)" if labels == "none" else f"a stretch classified {labels.replace(',', '/')}"
    return (f"{n_steps} detected step(s) {where} the {mode} interval {edge} at {edge_s:.1f} s continue its rhythm "
            f"({period_s:.2f} s per step) into {into} and do not come to a stop within a window: "
            f"left out of PDR (pdr_steps, walk_edges); the walk may be longer than its interval")


def walk_through_text(n_steps: int, mode: str, from_s: float, to_s: float, period_s: float, labels: str) -> str:
    """The warning for a still stretch between two PDR intervals whose steps keep the walk's
    rhythm from one to the other (a U-turn or a slow stretch classified stationary in the middle
    of a walk, newuser5 N24); times in s."""
    return (f"{n_steps} detected step(s) from {from_s:.1f} to {to_s:.1f} s, a stretch classified "
            f"{labels.replace(',', '/')} between two {mode} intervals, keep the walk's rhythm ({period_s:.2f} s per "
            f"step) through it from one to the other: left out of PDR (pdr_steps, walk_edges), so the walk's count, "
            f"distance and track miss them; the classifier may have taken a turn or a slow stretch for standing "
            f"(label the recording's segments, or add labelled walks of its placement)")


def still_bout_text(n_steps: int, label: str, from_s: float, to_s: float, period_s: float) -> str:
    """The warning for a bout of detected steps that lies wholly in a stretch classified a still
    mode, away from any PDR interval (newuser6 M3: a mobgap daily-life bout of 17 slow steps,
    0.25 m/s, classified stationary at posterior 1.000 by a model trained on IPOL's trials); s."""
    pace = f", {1.0 / period_s:.2f} steps/s" if period_s > 0 else ""
    return (f"{n_steps} detected steps from {from_s:.1f} to {to_s:.1f} s{pace} lie in a stretch classified {label}: "
            "left out of PDR (pdr_steps), so the recording's walking, distance and track miss them; the classifier may "
            "have taken slow or unusual walking for standing (label the recording's segments, or add labelled walks "
            "at that pace and placement)")


#: The longest start-to-start interval inside one bout of :func:`still_bouts` (s): the slowest
#: walking the detector is asked to count, 0.4 steps/s.
STILL_BOUT_MAX_GAP_S = 2.5


def still_bouts(build: Build) -> list[tuple]:
    """Bouts of at least ``[steps] min_bout_steps`` consecutive detected steps (start to start at
    most :data:`STILL_BOUT_MAX_GAP_S`) whose midpoints lie in one interval of a ``[classify]
    still_modes`` mode, none of them in pdr_steps and none spoken of by a ``walk_edges``
    continuation: (recording_id, label, n_steps, first_mid_s, last_mid_s, period_s) (s)."""
    return build.con.execute("""
        with still as (
            select recording_id, interval_index, label, start_s, end_s
            from motion_intervals where list_contains($still_modes, label)
        ),
        inside as (
            select s.recording_id, s.step_index, s.t_start_s, (s.t_start_s + s.t_end_s) / 2 as mid_s,
                   i.interval_index, i.label
            from steps s
            join still i on i.recording_id = s.recording_id
             and (s.t_start_s + s.t_end_s) / 2 >= i.start_s and (s.t_start_s + s.t_end_s) / 2 < i.end_s
            where not exists (select 1 from pdr_steps p
                              where p.recording_id = s.recording_id and p.step_index = s.step_index)
        ),
        marked as (
            select *, t_start_s - lag(t_start_s) over w as gap_s,
                   case when lag(step_index) over w = step_index - 1
                         and t_start_s - lag(t_start_s) over w <= $max_gap then 0 else 1 end as new_run
            from inside
            window w as (partition by recording_id, interval_index order by step_index)
        ),
        runs as (
            select *, sum(new_run) over (partition by recording_id, interval_index order by step_index) as run
            from marked
        ),
        bouts as (
            select recording_id, any_value(label) as label, count(*) as n_steps, min(mid_s) as first_mid_s,
                   max(mid_s) as last_mid_s, median(case when new_run = 0 then gap_s end) as period_s
            from runs
            group by recording_id, interval_index, run
            having count(*) >= $min_steps
        )
        select recording_id, label, n_steps, first_mid_s, last_mid_s, coalesce(period_s, 0) from bouts b
        where not exists (select 1 from walk_edges e
                          where e.recording_id = b.recording_id and not e.kept
                            and least(e.edge_s, e.first_mid_s) <= b.last_mid_s
                            and greatest(e.edge_s, e.last_mid_s) >= b.first_mid_s)
        order by recording_id, first_mid_s""", {"still_modes": list(build.config.classify.still_modes),
                                                "max_gap": STILL_BOUT_MAX_GAP_S,
                                                "min_steps": int(build.config.steps.min_bout_steps)}).fetchall()


def walk_edge_warnings(build: Build) -> int:
    """Append to ``recordings.warnings`` the continuations of ``walk_edges`` that are dropped
    although they run into a still mode or into no interval (no stop within a window); returns
    the number of recordings warned. Written on every run, since `recordings` is.

    A still stretch whose steps continue the rhythm of the PDR interval before it and of the one
    after it (the two continuations meet: the end side's last step lies at or past the start
    side's first) is one warning naming the stretch, not two naming its edges. A bout that lies
    wholly in a still stretch (:func:`still_bouts`) is a warning of its own."""
    import logging

    rows = build.con.execute("""
        select e.recording_id, e.interval_index, e.n_steps, m.label, e.side, e.edge_s, e.period_s,
               e.stretch_labels, e.first_mid_s, e.last_mid_s
        from walk_edges e
        join motion_intervals m using (recording_id, interval_index)
        where not e.kept and e.reason = 'no stop within a window'
        order by e.recording_id, e.edge_s""").fetchall()
    through: dict[tuple, tuple] = {}  # (recording, end side's interval) -> the start side met
    for a in rows:
        for b in rows:
            if (a[0] == b[0] and a[4] == "end" and b[4] == "start" and b[1] > a[1] and a[9] >= b[8]
                    and not any(c[0] == a[0] and c[4] == "start" and a[1] < c[1] < b[1] for c in rows)):
                through[(a[0], a[1])] = b
    met = {(b[0], b[1]) for b in through.values()}
    texts: dict[str, list[str]] = {}
    for rid, idx, n, mode, side, edge_s, period_s, labels, _first, _last in rows:
        if side == "start" and (rid, idx) in met:
            continue
        if side == "end" and (rid, idx) in through:
            b = through[(rid, idx)]
            n_through = build.con.execute(
                "select count(*) from steps where recording_id = ? and (t_start_s + t_end_s) / 2 >= ? "
                "and (t_start_s + t_end_s) / 2 < ?", [rid, float(edge_s), float(b[5])]).fetchall()
            labels_all = ",".join(sorted(set(str(labels).split(",")) | set(str(b[7]).split(","))))
            texts.setdefault(str(rid), []).append(walk_through_text(
                int(n_through[0][0]) if n_through else int(n), str(mode), float(edge_s), float(b[5]),
                float(period_s), labels_all))
            continue
        texts.setdefault(str(rid), []).append(walk_edge_text(int(n), str(mode), str(side), float(edge_s),
                                                             float(period_s), str(labels)))
    for rid, label, n, first_s, last_s, period_s in still_bouts(build):
        texts.setdefault(str(rid), []).append(still_bout_text(int(n), str(label), float(first_s), float(last_s),
                                                              float(period_s)))
    if not texts:
        return 0
    frame = pd.DataFrame({"recording_id": list(texts), "more": ["; ".join(t) for t in texts.values()]})
    build.con.register("walk_edge_text", frame)
    try:
        build.con.execute("""
            update recordings
            set warnings = case when coalesce(recordings.warnings, '') = '' then w.more
                                else recordings.warnings || '; ' || w.more end
            from walk_edge_text w
            where recordings.recording_id = w.recording_id""").fetchall()
    finally:
        build.con.unregister("walk_edge_text")
    if not build.reused:
        log = logging.getLogger("pdr-batch")
        for rid, more in texts.items():
            log.warning("recording %s: %s", rid, more)
    return len(texts)
