"""Distance, closure and turn of the pipeline's own tables, with every parameter chosen out of sample.

The pipeline is run (pipeline.run.run_pipeline) on data folders written by
data/manifests/make_manifests.py; the figures are read from its tables (step_length_groups /
step_length_honest: the selection-honest nested leave-one-walk-out distance; closure: the PDR
closure and turn of the 20 m out-and-back walks). Candidates:

- step-length selection (``[step_length]`` model_scope × model_average): only the set-based stages
  change, so the stages are re-run on a copy of the results database restricted to a subject half;
- heading (``[heading]``, e.g. bias_mode): the per-recording stage changes, so the pipeline is run
  once per candidate.

IPOL: the parameters are chosen on the odd subjects and scored on the even ones, and the other way
round; the out-of-sample figure pools the two scored halves (distance: mean over subjects of the
per-subject mean |error| of the selection-honest estimates; closure: median over trials).
trundlewheel (50 m pieces of one walk, one calibration group) and mobgap-lab (reference walking
bouts, one group per participant) are scored with the step-length parameters chosen on all of IPOL
(leave one data set out); their selection-honest distance is leave-one-piece-out / leave-one-bout-out
with nested model choice. In-sample figures (chosen and scored on the same data) are labelled.

Where IPOL's distance error comes from (``--split-sources``, on by default with ipol): the same
stages and the same out-of-sample choice, scored once more with the detector's steps of each trial
replaced by the reference footsteps (one step per annotated footstep, from one heel strike to the
next, patterns p1…p6 by the pipeline's own eq. 7–12 code on the same preprocessed signals, imputed
from neighbours where dropped packets ate the step, as the detector's are). The count is then exact
and the step windows are the reference's: what is left is the step-length model's error.

Why a subject's K scatters from walk to walk (``--scatter``, IPOL): per walk and form K = 20 m /
Σ p^q and its deviation from the subject's mean, with its correlates (speed, count error, dropped
packets, U-turn steps) and the true mean step length's scatter left after a fit on the true speed
(a model to compare with, not a floor: :func:`speed_fit_loo`).

Where the distance error comes from (``--decompose``, IPOL): the step count by region of the walk
(start, U-turn, straight legs, stop) against the reference footsteps, the same out-of-sample
procedure with one region's steps replaced by the reference's or with the first / last step left
out, where a fixed form's error sits along the walk (variance share per region), each form alone
without a choice, its step-to-step noise, and the selection among the 24 models. What dropped packets do (``--gap-masks N``): the drops of N trials with
drops imposed on each clean trial, count and Σ p^q before and after, with the shipped patterns and
with every step's own interpolated patterns.

Usage: python bench/eval_distance.py [--shared ../shared/data] [--work /tmp/eval_distance]
           [--jobs 2] [--sets ipol trundlewheel mobgap-lab] [--heading KEY=V1,V2 ...] [--no-split-sources]
           [--scatter] [--gap-masks N]
"""
from __future__ import annotations

import argparse
import itertools
import json
import shutil
import sys
import time
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "data" / "manifests"))

import make_manifests  # noqa: E402

from pipeline import db as dbm  # noqa: E402
from pipeline.config import load_config  # noqa: E402
from pipeline.run import run_pipeline  # noqa: E402
from pipeline.stages import run_stages  # noqa: E402

STEP_LENGTH_CANDIDATES = [{"model_scope": s, "model_average": k} for s in ("group", "shared") for k in (1, 2, 3, 5, 8)]
DEFAULT_SHARED = ROOT.parent / "shared" / "data"


def _toml(overrides: dict) -> str:
    lines = []
    for section, values in overrides.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


def run_set(data_dir: Path, out_dir: Path, heading: dict, jobs: int) -> Path:
    """Run the pipeline on one data folder with a [heading] override; returns results.duckdb."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    cfg = out_dir.parent / f"{out_dir.name}.toml"  # beside, not in, the output folder (it must be pdr-batch's own)
    cfg.write_text(_toml({"heading": heading}) if heading else "")
    summary = run_pipeline(data_dir, out_dir, config_path=cfg, jobs=jobs, progress=False)
    if summary.n_failed:
        print(f"note: {summary.n_failed} recordings failed in {data_dir.name}", file=sys.stderr)
    return out_dir / dbm.DB_NAME


def reference_steps(shared: Path, db: Path) -> pd.DataFrame:
    """IPOL trial steps at the reference footsteps, with the pipeline's patterns (eq. 7–12).

    Step k runs from the heel strike (footstep end) before it to its own heel strike (the first
    footstep of a trial from its own start); p1…p6 by :func:`step_patterns` on the preprocessed
    recording's wide-band norm and vertical (what the detector's steps use), with the recording's
    median detector crossing level as the g of eq. 10; a step that lost more than
    ``bridge_min_gap_fraction`` of its duration to dropped packets gets its neighbours' patterns,
    as a detected one does. Returns rows of the ``steps`` table (times s, patterns in their units).
    """
    import os

    os.environ.setdefault("PDR_SHARED_DATA", str(shared))
    import walkdata

    from pipeline.signal.steps import StepParams
    from pipeline.signal.steps.bridging import gap_overlap
    from pipeline.signal.steps.patterns import _impute_patterns, _piece_at, step_patterns

    con = duckdb.connect(str(db), read_only=True)
    try:
        levels = con.execute("select recording_id, median(level_ms2) as level from steps group by recording_id") \
            .fetchdf().set_index("recording_id")["level"]
        ids = set(con.execute("select recording_id from recordings where status = 'ok'").fetchdf()["recording_id"])
    finally:
        con.close()
    frac = StepParams().bridge_min_gap_fraction
    out = []
    for w in walkdata.load_sets(shared, ["ipol"]):
        if w.recording_id not in ids:
            continue
        meta = json.loads(Path(w.source.replace("_lb.txt", ".json")).read_text())
        a, b = meta["TrialBoundaries"]
        foot = sorted((e for e in meta["LeftFootEvents"] + meta["RightFootEvents"] if a <= e[0] < b), key=lambda e: e[1])
        if not foot:
            continue
        pre = walkdata.preprocessed(w)
        xp = pre.norm_pattern if pre.norm_pattern is not None else pre.norm
        v = pre.vertical_pattern if pre.vertical_pattern is not None else pre.vertical
        g = float(levels.get(w.recording_id, np.median(pre.norm)))
        ts = np.array([foot[0][0]] + [e[1] for e in foot[:-1]], float) / 100.0  # packets -> s (100 Hz)
        te = np.array([e[1] for e in foot], float) / 100.0
        rows = []
        for t0, t1 in zip(ts, te, strict=True):
            sel = np.flatnonzero((pre.t_s >= t0) & (pre.t_s < t1))
            pats = step_patterns(xp[sel], v[sel], pre.fs_hz, 0, sel.size, t0, t1, g) if sel.size >= 2 \
                else (1.0 / (t1 - t0),) + (np.nan,) * 5
            rows.append(pats)
        df = pd.DataFrame(rows, columns=["p1", "p2", "p3", "p4", "p5", "p6"])
        df.insert(0, "t_end_s", te)
        df.insert(0, "t_start_s", ts)
        hurt = gap_overlap(ts, te, pre.gaps_s) > frac * (te - ts)
        hurt |= df[["p2", "p3", "p4", "p5", "p6"]].isna().any(axis=1).to_numpy()
        if hurt.any():
            _impute_patterns(df, hurt)
        df["recording_id"] = w.recording_id
        df["piece"] = _piece_at(pre, ts)
        df["level_ms2"] = g
        df["inferred"] = False
        df["patterns_imputed"] = hurt
        out.append(df)
    return pd.concat(out, ignore_index=True)


def _replace_trial_steps(con, steps: pd.DataFrame) -> None:
    """Replace the steps inside each IPOL trial segment by ``steps`` (step_index from 1000001 on)."""
    con.execute("""delete from steps s using segments g
                   where g.recording_id = s.recording_id and g.segment_id = 'trial'
                     and s.recording_id in (select distinct recording_id from ref)
                     and (s.t_start_s + s.t_end_s) / 2 >= g.start_s and (s.t_start_s + s.t_end_s) / 2 < g.end_s""")
    con.execute("""insert into steps by name
                   select r.*, 1000000 + row_number() over (partition by r.recording_id order by r.t_start_s) as step_index
                   from ref r""")  # indices after the detector's (a recording may keep none of its own)


def restage(db: Path, work: Path, step_length: dict, subjects: list[str] | None,
            steps: pd.DataFrame | None = None, unknown: list[str] | None = None) -> dict[str, pd.DataFrame]:
    """Re-run the SQL stages on a copy of ``db`` (only ``subjects`` kept) with a [step_length] override
    (given ``steps``, the trial steps replaced by them: :func:`reference_steps`; the recordings in
    ``unknown`` lose their walked distance, as if it had not been measured)."""
    tmp = work / "restage.duckdb"
    Path(str(tmp) + ".wal").unlink(missing_ok=True)  # a stale WAL of an interrupted run
    shutil.copy(db, tmp)
    con = duckdb.connect(str(tmp))
    try:
        if steps is not None:
            con.register("ref", steps)
            _replace_trial_steps(con, steps)
            con.unregister("ref")
        if unknown:
            con.execute("update segments set walked_distance_m = null where recording_id in (select unnest($u))",
                        {"u": unknown}).fetchall()
        if subjects is not None:
            keep = "select recording_id from recordings where subject in (select unnest($s))"
            for table in ("segments", "steps", "segment_quality"):
                con.execute(f"delete from {table} where recording_id not in ({keep})", {"s": subjects}).fetchall()
            con.execute("delete from recordings where subject not in (select unnest($s))", {"s": subjects}).fetchall()
        names = tuple(name for name, _ in dbm.stage_files())
        run_stages(con, load_config(overrides={"step_length": step_length}), work, only=names)
    finally:
        con.close()
    con = duckdb.connect(str(tmp), read_only=True)
    try:
        out = {t: con.execute(f"select * from {t}").fetchdf()
               for t in ("step_length_groups", "step_length_honest", "closure", "step_count_errors", "segment_quality")}
        out["subjects"] = con.execute("select recording_id, subject from recordings").fetchdf()
    finally:
        con.close()
    tmp.unlink()
    return out


def distance_score(t: dict[str, pd.DataFrame]) -> dict:
    """Per-group mean |selection-honest error| (fractions) and the pooled figures."""
    h = t["step_length_honest"]
    h = h[h["calibration"]]
    per_group = h.groupby("calibration_group")["rel_error_selection_honest"].apply(lambda e: e.abs().mean())
    return {"per_group": per_group, "mean": float(per_group.mean()), "max_walk": float(h["rel_error_selection_honest"].abs().max()),
            "n_walks": int(len(h)), "n_missing": int(h["estimated_m_selection_honest"].isna().sum())}


def error_sources(t: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Mean |selection-honest error| of the calibration walks by step count (exact or not) and dropped packets.

    Says where the distance error comes from: a walk whose count is off, or whose raw samples
    were partly lost (segment_quality.missing_fraction > 0.1 %), against the walks with neither.
    """
    h = t["step_length_honest"]
    h = h[h["calibration"]]
    e = t["step_count_errors"][["recording_id", "segment_id", "true_steps", "detected_steps"]]
    q = t["segment_quality"][["recording_id", "segment_id", "missing_fraction"]]
    m = h.merge(e, on=["recording_id", "segment_id"], how="left").merge(q, on=["recording_id", "segment_id"], how="left")
    m["count"] = np.where(m["detected_steps"] == m["true_steps"], "exact", "off")
    m["packets"] = np.where(m["missing_fraction"].fillna(0) > 0.001, "dropped", "none")
    m["abs_error"] = m["rel_error_selection_honest"].abs()
    return m.groupby(["count", "packets"]).agg(walks=("abs_error", "size"), mean_abs_error=("abs_error", "mean")).reset_index()


def closure_score(t: dict[str, pd.DataFrame]) -> dict:
    c = t["closure"]
    c = c[c["closure_rel"].notna()]
    return {"closure": c["closure_rel"].to_numpy(float), "turn_err": np.abs(np.abs(c["turn_deg"].to_numpy(float)) - 180.0)}


def ipol(args, work: Path, headings: list[dict]) -> dict:
    data = work / "manifests" / "ipol"
    dbs = {json.dumps(h): run_set(data, work / "runs" / f"ipol_{i}", h, args.jobs) for i, h in enumerate(headings)}
    con = duckdb.connect(str(next(iter(dbs.values()))), read_only=True)
    subjects = sorted(con.execute("select distinct subject from recordings where subject is not null").fetchdf()["subject"])
    con.close()
    halves = {"odd": [s for s in subjects if int("".join(c for c in s if c.isdigit())) % 2 == 1]}
    halves["even"] = [s for s in subjects if s not in halves["odd"]]
    # every candidate scored on each half (and on all subjects: in-sample)
    table = {}
    for (hk, db), sl in itertools.product(dbs.items(), STEP_LENGTH_CANDIDATES):
        for half, subj in list(halves.items()) + [("all", None)]:
            t = restage(db, work, sl, subj)
            table[(hk, json.dumps(sl), half)] = (distance_score(t), closure_score(t))
    res = {"halves": halves, "table": table, "directions": []}
    for tune, score in (("odd", "even"), ("even", "odd")):
        sl_best = min(STEP_LENGTH_CANDIDATES, key=lambda sl: table[(json.dumps(headings[0]), json.dumps(sl), tune)][0]["mean"])
        h_best = min(headings, key=lambda h: np.median(table[(json.dumps(h), json.dumps(sl_best), tune)][1]["closure"]))
        d, c = table[(json.dumps(h_best), json.dumps(sl_best), score)]
        ref = None
        if args.split_sources:  # the same choice scored with the reference footsteps as the steps
            ref_steps = res.setdefault("ref_steps", reference_steps(args.shared, dbs[json.dumps(h_best)]))
            ref = distance_score(restage(dbs[json.dumps(h_best)], work, sl_best, halves[score], steps=ref_steps))
        res["directions"].append({"tune": tune, "score": score, "step_length": sl_best, "heading": h_best,
                                  "distance": d, "closure": c, "distance_ref": ref})
    sl_all = min(STEP_LENGTH_CANDIDATES, key=lambda sl: table[(json.dumps(headings[0]), json.dumps(sl), "all")][0]["mean"])
    h_all = min(headings, key=lambda h: np.median(table[(json.dumps(h), json.dumps(sl_all), "all")][1]["closure"]))
    res["in_sample"] = {"step_length": sl_all, "heading": h_all, "distance": table[(json.dumps(h_all), json.dumps(sl_all), "all")][0],
                        "closure": table[(json.dumps(h_all), json.dumps(sl_all), "all")][1]}
    default = load_config()
    dflt_sl = {"model_scope": default.step_length.model_scope, "model_average": default.step_length.model_average}
    res["default"] = {"step_length": dflt_sl, "distance": table[(json.dumps(headings[0]), json.dumps(dflt_sl), "all")][0],
                      "closure": table[(json.dumps(headings[0]), json.dumps(dflt_sl), "all")][1],
                      "sources": error_sources(restage(dbs[json.dumps(headings[0])], work, dflt_sl, None))}
    return res


def small_groups(db: Path, work: Path, step_length: dict, k: int, reps: int, seed: int = 0) -> pd.Series:
    """Selection-honest distance error of a subject that has only ``k`` calibration walks.

    Each IPOL subject in turn keeps ``k`` of its calibration walks (drawn at random, ``reps`` times)
    and loses the distance of its others; every other subject keeps all of theirs. The subject's
    kept walks are scored (step_length_honest: models chosen and K fitted without the walk
    predicted). Returns the mean |error| per subject (fraction), averaged over the draws.
    """
    con = duckdb.connect(str(db), read_only=True)
    try:
        cal = con.execute("""select r.subject, g.recording_id from segments g join recordings r using (recording_id)
                             left join segment_quality q using (recording_id, segment_id)
                             where g.segment_id = 'trial' and g.walked_distance_m is not null
                               and coalesce(q.missing_fraction, 0) <= $m""",
                          {"m": load_config().steps.max_missing_calibration}).fetchdf()
    finally:
        con.close()
    rng = np.random.default_rng(seed)
    per: dict[str, list[float]] = {}
    for subject, rows in cal.groupby("subject"):
        ids = sorted(rows["recording_id"])
        for _ in range(reps):
            kept = set(rng.choice(ids, size=min(k, len(ids)), replace=False))
            t = restage(db, work, step_length, None, unknown=[r for r in ids if r not in kept])
            h = t["step_length_honest"]
            e = h[h["recording_id"].isin(kept) & h["calibration"]]["rel_error_selection_honest"].abs()
            per.setdefault(subject, []).append(float(e.mean()))
    return pd.Series({s: float(np.mean(v)) for s, v in per.items()})


#: the forms the diagnostics below look at (no choice is made on them): the frequency, and the
#: amplitude patterns at the roots the IPOL groups rank first
DIAG_FORMS = [("p1", 1.0), ("p4", 1 / 3), ("p5", 1 / 3), ("p6", 1 / 3), ("p4", 1.0), ("p6", 1.0)]


def _form(p: str, q: float) -> str:
    return f"{p}^{q:.2g}"


def _trial_sums(st: pd.DataFrame, seg) -> tuple[int, dict[str, float]]:
    """Steps with their midpoint in the trial segment (as sql/010) and Σ p^q of the DIAG_FORMS."""
    mid = (st["t_start_s"] + st["t_end_s"]) / 2
    st = st[(mid >= seg.start_s) & (mid < seg.end_s)]
    return len(st), {_form(p, q): float((st[p] ** q).sum()) for p, q in DIAG_FORMS}


def gap_masks(shared: Path, reps: int, seed: int = 1) -> tuple[pd.DataFrame, pd.DataFrame]:
    """What dropped packets do to a walk's step count and Σ p^q, with everything else equal.

    Each IPOL trial without dropped packets (< 0.2 % of its trial missing) loses, ``reps`` times,
    the packets that one trial with dropped packets (> 3 %) lost, at the same offsets from the
    trial start (the drop pattern of a real recording, imposed on a clean one); it is then
    preprocessed and its steps detected as in the pipeline (shipped [preprocess], [steps]).
    Returns (walks, steps):

    - walks: per clean trial and mask, the missing fraction, the detected count before (n0) and
      after (n1), and the relative change of each DIAG_FORMS Σ p^q (eq. 14) with the shipped
      patterns (``imputed:``: a step that lost more than ``bridge_min_gap_fraction`` of its
      duration takes its neighbours' patterns) and with every step's own patterns, computed on
      the interpolated samples (``own:``);
    - steps: every step whose patterns were imputed, matched to the clean walk's step (start and
      end within 40 ms), with the relative error of p4 and p6 of the imputed and the own
      patterns against the clean ones, and the longest gap inside the step (s).
    """
    import os

    os.environ.setdefault("PDR_SHARED_DATA", str(shared))
    import walkdata

    from pipeline.signal.preprocess import preprocess
    from pipeline.signal.steps import detect_steps
    from pipeline.signal.steps.patterns import _patterns_at

    cfg = load_config()
    walks = walkdata.load_sets(shared, ["ipol"])

    def offsets(w):  # packets present, as offsets from the trial start (100 Hz)
        return np.round((w.t_s - w.segments[0].start_s) * 100).astype(int)

    def missing(w):
        seg = w.segments[0]
        inside = (w.t_s >= seg.start_s) & (w.t_s < seg.end_s)
        return 1.0 - inside.sum() / round((seg.end_s - seg.start_s) * 100)

    clean = [w for w in walks if missing(w) < 0.002]
    masks = [(w.recording_id, offsets(w)) for w in walks if missing(w) > 0.03]
    rng = np.random.default_rng(seed)
    rows, step_rows = [], []
    for w in clean:
        seg = w.segments[0]
        pre0 = preprocess(w.t_s, w.acc, w.gyro, cfg.preprocess)
        st0 = detect_steps(pre0, cfg.steps)
        n0, s0 = _trial_sums(st0, seg)
        off = offsets(w)
        for j in rng.choice(len(masks), size=min(reps, len(masks)), replace=False):
            name, present = masks[j]
            keep = (off < 0) | (off > present.max()) | np.isin(off, present)
            pre = preprocess(w.t_s[keep], w.acc[keep], w.gyro[keep], cfg.preprocess)
            st = detect_steps(pre, cfg.steps)
            own = st.copy()
            for i in np.flatnonzero(st["patterns_imputed"].to_numpy()):
                r = st.iloc[i]
                pats = _patterns_at(pre, float(r.t_start_s), float(r.t_end_s), float(r.level_ms2))
                if pats is None:
                    continue
                own.iloc[i, [own.columns.get_loc(c) for c in ("p2", "p3", "p4", "p5", "p6")]] = pats[1:]
                k = int(np.argmin(np.abs(st0["t_start_s"].to_numpy() - r.t_start_s)))
                c = st0.iloc[k]
                if abs(c.t_start_s - r.t_start_s) <= 0.04 and abs(c.t_end_s - r.t_end_s) <= 0.04:
                    g = pre.gaps_s
                    inside = (g[:, 1] > r.t_start_s) & (g[:, 0] < r.t_end_s)
                    step_rows.append({
                        "longest_gap_s": float((np.minimum(g[inside, 1], r.t_end_s)
                                                - np.maximum(g[inside, 0], r.t_start_s)).max()) if inside.any() else 0.0,
                        **{f"{how}_{pn}": v / c[pn] - 1 for pn, ix in (("p4", 3), ("p6", 5))
                           for how, v in (("imputed", r[pn]), ("own", pats[ix]))}})
            n1, s1 = _trial_sums(st, seg)
            _, so = _trial_sums(own, seg)
            rows.append({"recording_id": w.recording_id, "mask": name, "missing": 1.0 - keep[(w.t_s >= seg.start_s)
                                                                                                & (w.t_s < seg.end_s)].mean(),
                         "n0": n0, "n1": n1, **{f"imputed:{f}": s1[f] / s0[f] - 1 for f in s0},
                         **{f"own:{f}": so[f] / s0[f] - 1 for f in s0}})
    return pd.DataFrame(rows), pd.DataFrame(step_rows)


def k_scatter(shared: Path, db: Path) -> dict:
    """Where a subject's per-walk K scatters (IPOL, calibration trials, the DIAG_FORMS).

    Per walk and form, K_w = 20 m / Σ p^q (eq. 14 on one walk) and its deviation from the
    subject's mean K (of log K: a fraction). Returns the root mean square of that deviation
    (walks with and without dropped packets apart), its correlation with the walk's speed (20 m
    over the trial's duration), its count error (detected − reference footsteps), its missing
    fraction and the reference footsteps inside the U-turn, the mean correlation of the deviations
    of two different forms (a cause they share: the walk, not the pattern), and the within-subject scatter of the true mean step length (20 m / reference
    footsteps) left after a per-subject fit on the walk's true speed (RMS in sample, and leave-one-walk-out:
    :func:`speed_fit_loo`; a model to compare with, not a floor: see there).
    """
    con = duckdb.connect(str(db), read_only=True)
    try:
        w = con.execute("""select w.recording_id, w.pattern, w.q, w.sum_pq, w.walked_distance_m, w.n_steps,
                                  coalesce(w.missing_fraction, 0) as missing_fraction, r.subject
                           from step_length_walks w join recordings r using (recording_id)
                           where w.calibration and w.segment_id = 'trial'""").fetchdf()
    finally:
        con.close()
    ref = {}
    for f in sorted((shared / "ipol-gait" / "GaitData").glob("*.json")):
        meta = json.loads(f.read_text())
        a, b = meta["TrialBoundaries"]
        u0, u1 = meta["UTurnBoundaries"]
        foot = [e for e in meta["LeftFootEvents"] + meta["RightFootEvents"] if a <= e[0] < b]
        mid = np.array([(e[0] + e[1]) / 2 for e in foot])
        ref[f"ipol_{f.stem}"] = {"true_steps": len(foot), "duration_s": (b - a) / 100.0,
                                 "turn_steps": int(((mid >= u0) & (mid < u1)).sum())}
    ref_df = pd.DataFrame.from_dict(ref, orient="index").rename_axis("recording_id").reset_index()
    w = w.merge(ref_df, on="recording_id")
    w["form"] = [_form(p, q) for p, q in zip(w["pattern"], w["q"], strict=True)]
    w = w[w["form"].isin([_form(p, q) for p, q in DIAG_FORMS])].copy()
    w["log_k"] = np.log(w["walked_distance_m"] / w["sum_pq"])
    w["dev"] = w["log_k"] - w.groupby(["subject", "form"])["log_k"].transform("mean")
    w["speed"] = w["walked_distance_m"] / w["duration_s"]
    w["count_error"] = w["n_steps"] - w["true_steps"]
    n_subj = w["subject"].nunique()

    def pooled_sd(x: pd.Series, n: int) -> float:
        return float(np.sqrt((x ** 2).sum() / max(n - n_subj, 1)))

    per_form = {}
    for form, g in w.groupby("form"):
        dropped = g["missing_fraction"] > 0.001
        per_form[form] = {  # root mean square deviations
            "sd": float(np.sqrt((g["dev"] ** 2).mean())), "sd_none": float(np.sqrt((g.loc[~dropped, "dev"] ** 2).mean())),
            "sd_dropped": float(np.sqrt((g.loc[dropped, "dev"] ** 2).mean())), "n_dropped": int(dropped.sum()),
            **{f"corr_{c}": float(g["dev"].corr(g[c])) for c in ("speed", "count_error", "missing_fraction", "turn_steps")}}
    dev = w.pivot_table(index="recording_id", columns="form", values="dev")
    cc = dev.corr().to_numpy()
    walk = w.drop_duplicates("recording_id").copy()
    walk["log_l"] = np.log(walk["walked_distance_m"] / walk["true_steps"])  # true mean step length
    walk["log_v"] = np.log(walk["speed"])
    for c in ("log_l", "log_v"):
        walk[c] -= walk.groupby("subject")[c].transform("mean")
    slope = float((walk["log_l"] * walk["log_v"]).sum() / (walk["log_v"] ** 2).sum())
    return {"per_form": pd.DataFrame(per_form).T, "mean_form_corr": float(cc[np.triu_indices_from(cc, 1)].mean()),
            "n_walks": len(walk), "true_step_length_sd": pooled_sd(walk["log_l"], len(walk)),
            "after_speed_sd": pooled_sd(walk["log_l"] - slope * walk["log_v"], len(walk) - 1), "speed_slope": slope,
            "after_speed_loo": per_subject(speed_fit_loo(walk.set_index("recording_id")), walk.set_index("recording_id")["subject"])}


def speed_fit_loo(walk: pd.DataFrame) -> pd.Series:
    """Leave-one-walk-out error (fraction) of the true mean step length predicted from the walk's true speed.

    ``walk``: one row per walk (index recording_id) with subject, log_l and log_v (log of the true
    mean step length, m, and of 20 m over the trial's duration, m/s; any per-subject centring).
    Walk h: log L = the subject's mean over its other walks + b·(log v − their mean), b fitted on
    every other walk (within-subject centred). It is a model, not a floor: v is 20 m over the
    duration, so what it leaves is the cadence's share (L = v / f), which p1 measures.
    """
    out = {}
    for h in walk.index:
        o = walk.drop(index=h)
        yl = o["log_l"] - o.groupby("subject")["log_l"].transform("mean")
        xv = o["log_v"] - o.groupby("subject")["log_v"].transform("mean")
        b = float((yl * xv).sum() / (xv ** 2).sum())
        same = o[o["subject"] == walk.loc[h, "subject"]]
        pred = same["log_l"].mean() + b * (walk.loc[h, "log_v"] - same["log_v"].mean())
        out[h] = float(np.exp(pred - walk.loc[h, "log_l"]) - 1)
    return pd.Series(out)


# --- where a walk's distance error comes from (--decompose) -------------------------------------

#: the parts of an IPOL trial a step can fall in (reference times): the first two and the last two
#: footsteps (the start from standing, the stop), the U-turn (UTurnBoundaries), the straight legs
REGIONS = ("start", "turn", "straight", "end")


def ipol_reference(shared: Path) -> dict[str, dict]:
    """Per IPOL trial: reference footsteps inside TrialBoundaries as steps from one heel strike to the
    next (t_start_s, t_end_s, s; the first from its own toe-off), and the U-turn's [start, end) (s)."""
    out = {}
    for f in sorted((shared / "ipol-gait" / "GaitData").glob("*.json")):
        meta = json.loads(f.read_text())
        a, b = meta["TrialBoundaries"]
        foot = sorted((e for e in meta["LeftFootEvents"] + meta["RightFootEvents"] if a <= e[0] < b), key=lambda e: e[1])
        if not foot:
            continue
        te = np.array([e[1] for e in foot], float) / 100.0  # packets -> s (100 Hz)
        ts = np.r_[foot[0][0] / 100.0, te[:-1]]
        out[f"ipol_{f.stem}"] = {"t_start_s": ts, "t_end_s": te, "uturn_s": np.array(meta["UTurnBoundaries"], float) / 100.0,
                                 "duration_s": (b - a) / 100.0}
    return out


def step_regions(t_start_s: np.ndarray, t_end_s: np.ndarray, ref: dict, offset_s: float = 0.0) -> np.ndarray:
    """Region (REGIONS) of each step by its midpoint less ``offset_s`` (s), on the reference's times:
    before the second reference heel strike 'start', from the start of the second-last reference
    step 'end', inside the U-turn 'turn', else 'straight'."""
    mid = (np.asarray(t_start_s, float) + np.asarray(t_end_s, float)) / 2 - offset_s
    first_end, last_start = ref["t_end_s"][1], ref["t_start_s"][-2]
    u0, u1 = ref["uturn_s"]
    return np.where(mid < first_end, "start", np.where(mid >= last_start, "end",
                    np.where((mid >= u0) & (mid < u1), "turn", "straight")))


def step_offset(t_end_s: np.ndarray, ref_end_s: np.ndarray) -> float:
    """Median signed time (s) from the reference heel strike nearest each detected step's end to it."""
    j = np.clip(np.searchsorted(ref_end_s, t_end_s), 1, ref_end_s.size - 1)
    near = np.where(np.abs(t_end_s - ref_end_s[j - 1]) <= np.abs(t_end_s - ref_end_s[j]), ref_end_s[j - 1], ref_end_s[j])
    return float(np.median(t_end_s - near))


def count_by_region(steps: pd.DataFrame, ref: dict[str, dict]) -> pd.DataFrame:
    """Per walk: detected minus reference steps in each region (d_start … d_end), the total count
    error, and the reference count. ``steps``: the trial's steps (recording_id, t_start_s, t_end_s)."""
    rows = []
    for rid, st in steps.groupby("recording_id"):
        if rid not in ref:
            continue
        r = ref[rid]
        off = step_offset(st["t_end_s"].to_numpy(float), r["t_end_s"])
        det = step_regions(st["t_start_s"].to_numpy(float), st["t_end_s"].to_numpy(float), r, off)
        true = step_regions(r["t_start_s"], r["t_end_s"], r)
        rows.append({"recording_id": rid, "n_true": r["t_end_s"].size, "count_error": len(st) - r["t_end_s"].size,
                     **{f"d_{g}": int((det == g).sum() - (true == g).sum()) for g in REGIONS}})
    return pd.DataFrame(rows).set_index("recording_id")


def fixed_form_loo(walks: pd.DataFrame) -> pd.DataFrame:
    """Leave-one-walk-out relative error (fraction) of every form on its own, no choice made.

    ``walks``: rows of step_length_walks (calibration walks) with ``subject``; walk h of a subject is
    predicted by K fitted on the subject's other walks (eq. 14) times its Σ p^q (eq. 15).
    Returns walks × forms.
    """
    w = walks.assign(form=[_form(p, q) for p, q in zip(walks["pattern"], walks["q"], strict=True)])
    tot = w.groupby(["subject", "form"])[["walked_distance_m", "sum_pq"]].transform("sum")
    est = (tot["walked_distance_m"] - w["walked_distance_m"]) / (tot["sum_pq"] - w["sum_pq"]) * w["sum_pq"]  # eq. 14–15
    w["rel_error"] = est / w["walked_distance_m"] - 1
    return w.pivot_table(index="recording_id", columns="form", values="rel_error", aggfunc="first")


def per_subject(err: pd.Series, subject: pd.Series) -> float:
    """Mean over subjects of the per-subject mean |error| (the headline's statistic), fraction."""
    return float(err.abs().groupby(subject.loc[err.index]).mean().mean())


def region_variance(steps: pd.DataFrame, walks: pd.DataFrame, ref: dict[str, dict], pattern: str, q: float) -> pd.DataFrame:
    """Which part of the walk a fixed form's leave-one-walk-out error comes from.

    Each walk's estimate K·Σ p^q (K from the subject's other walks, eq. 14–15) is split by the
    region of its steps (REGIONS, 'straight' split at the U-turn into 'out' and 'back'); per region
    the metres (mean), their within-subject standard deviation (m) and the share of the variance
    of the walks' total that the region carries with its covariances (fraction; sums to 1).
    """
    w = walks[(walks["pattern"] == pattern) & np.isclose(walks["q"], q)].set_index("recording_id")
    parts = []
    for rid, st in steps[steps["recording_id"].isin(w.index)].groupby("recording_id"):
        r = ref[rid]
        off = step_offset(st["t_end_s"].to_numpy(float), r["t_end_s"])
        reg = step_regions(st["t_start_s"].to_numpy(float), st["t_end_s"].to_numpy(float), r, off)
        mid = (st["t_start_s"].to_numpy(float) + st["t_end_s"].to_numpy(float)) / 2 - off
        reg = np.where(reg == "straight", np.where(mid < r["uturn_s"][0], "out", "back"), reg)
        parts.append(pd.Series(st[pattern].to_numpy(float) ** q, index=reg).groupby(level=0).sum().rename(rid))
    R = pd.DataFrame(parts).fillna(0.0)
    subj, s = w.loc[R.index, "subject"], w.loc[R.index, "walked_distance_m"]
    tot_s, tot_p = s.groupby(subj).transform("sum"), R.sum(axis=1).groupby(subj).transform("sum")
    metres = R.mul((tot_s - s) / (tot_p - R.sum(axis=1)), axis=0)  # eq. 14 without the walk, eq. 15 per region
    dev = metres - metres.groupby(subj).transform("mean")
    cov = dev.cov(ddof=0)
    order = [c for c in ("start", "out", "turn", "back", "end") if c in metres]
    return pd.DataFrame({"metres": metres.mean(), "sd_m": dev.std(ddof=0), "variance_share": cov.sum() / cov.to_numpy().sum()}).loc[order]


def step_noise(steps: pd.DataFrame, ref: dict[str, dict], pattern: str, q: float) -> float:
    """Step-to-step noise of p^q on the straight legs (fraction of its mean): the standard deviation of
    successive differences / √2, steps whose patterns were imputed or inferred left out."""
    d, m = [], []
    for rid, st in steps.groupby("recording_id"):
        if rid not in ref:
            continue
        off = step_offset(st["t_end_s"].to_numpy(float), ref[rid]["t_end_s"])
        reg = step_regions(st["t_start_s"].to_numpy(float), st["t_end_s"].to_numpy(float), ref[rid], off)
        x = st[pattern].to_numpy(float) ** q
        ok = (reg == "straight") & ~st["patterns_imputed"].to_numpy(bool) & ~st["inferred"].to_numpy(bool)
        pair = ok[1:] & ok[:-1]
        d.append(np.diff(x)[pair])
        m.append(x[ok])
    return float(np.std(np.concatenate(d)) / np.sqrt(2) / np.mean(np.concatenate(m)))


def choose_and_score(db: Path, work: Path, halves: dict[str, list[str]], steps: pd.DataFrame | None = None) -> dict:
    """The headline's out-of-sample procedure for one variant of the trial steps: [step_length] chosen
    on one half of the subjects, scored on the other, both ways. Returns the pooled per-subject
    figure ('oos') and each scored half's (fraction) with its choice."""
    res, per = {}, []
    for tune, score in (("odd", "even"), ("even", "odd")):
        scores = {json.dumps(sl): distance_score(restage(db, work, sl, halves[tune], steps=steps))["mean"]
                  for sl in STEP_LENGTH_CANDIDATES}
        best = min(scores, key=lambda k: scores[k])
        d = distance_score(restage(db, work, json.loads(best), halves[score], steps=steps))
        res[score] = (d["mean"], json.loads(best))
        per.append(d["per_group"])
    res["oos"] = float(pd.concat(per).mean())
    return res


def decompose(shared: Path, db: Path, work: Path, halves: dict[str, list[str]]) -> None:
    """Print where IPOL's selection-honest distance error comes from, with numbers (--decompose)."""
    ref = ipol_reference(shared)
    con = duckdb.connect(str(db), read_only=True)
    try:
        walks = con.execute("""select w.*, r.subject from step_length_walks w join recordings r using (recording_id)
                               where w.calibration and w.segment_id = 'trial'""").fetchdf()
        trial = con.execute("""select s.*, p.patterns_imputed, p.inferred from step_segments s
                               join pdr_steps p using (recording_id, step_index)
                               where s.segment_id = 'trial' order by s.recording_id, s.t_start_s""").fetchdf()
        raw = con.execute("""select s.* exclude (step_index) from steps s join segments g using (recording_id)
                             where g.segment_id = 'trial' and (s.t_start_s + s.t_end_s) / 2 >= g.start_s
                               and (s.t_start_s + s.t_end_s) / 2 < g.end_s order by s.recording_id, s.t_start_s""").fetchdf()
    finally:
        con.close()
    cal = sorted(walks["recording_id"].unique())
    subject = walks.drop_duplicates("recording_id").set_index("recording_id")["subject"]
    print("  DECOMPOSITION of the IPOL distance error (66 calibration walks; out of sample = the headline's odd/even procedure)")
    cb = count_by_region(trial[trial["recording_id"].isin(cal)], ref)
    rest = cb["d_straight"] + cb["d_end"]  # a stop's short steps shift the boundary between the two
    print(f"  1. step count: {int((cb['count_error'] != 0).sum())} of {len(cb)} walks off, mean |error| "
          f"{cb['count_error'].abs().mean():.2f} steps ({pct((cb['count_error'].abs() / cb['n_true']).mean())}); "
          "detected − reference by region (walks off / net steps): " + ", ".join(
              f"{g} {int((cb[f'd_{g}'] != 0).sum())} / {int(cb[f'd_{g}'].sum()):+d}" for g in ("start", "turn"))
          + f", straight legs and stop {int((rest != 0).sum())} / {int(rest.sum()):+d}")
    fx = fixed_form_loo(walks)
    nd = walks[(walks["pattern"] == "p1") & np.isclose(walks["q"], 1.0)].set_index("recording_id")["n_steps"].loc[cb.index]
    for name, n in (("detected", nd.astype(float)), ("reference", cb["n_true"].astype(float))):
        m = walks.drop_duplicates("recording_id").set_index("recording_id")["walked_distance_m"].loc[n.index]
        g = subject.loc[n.index]
        est = (m.groupby(g).transform("sum") - m) / (n.groupby(g).transform("sum") - n) * n  # eq. 14–15 with p^0
        print(f"     a constant step length per subject (K·N, leave-one-walk-out) with the {name} count: "
              f"{pct(per_subject(est / m - 1, subject))}")
    base = choose_and_score(db, work, halves)
    print(f"     the shipped procedure, detector's steps: {pct(base['oos'])} (even {pct(base['even'][0])}, odd {pct(base['odd'][0])})")
    ref_steps = reference_steps(shared, db)
    ref_steps = ref_steps[ref_steps["recording_id"].isin(cal)]
    ref_reg = pd.concat([pd.Series(step_regions(g["t_start_s"], g["t_end_s"], ref[rid]), index=g.index)
                         for rid, g in ref_steps.groupby("recording_id")])
    det_reg = pd.concat([pd.Series(step_regions(g["t_start_s"], g["t_end_s"], ref[rid],
                                                step_offset(g["t_end_s"].to_numpy(float), ref[rid]["t_end_s"])), index=g.index)
                         for rid, g in raw.groupby("recording_id") if rid in ref])
    for name, regs in (("the start's", {"start"}), ("the U-turn's", {"turn"}), ("the straight legs' and the stop's", {"straight", "end"}),
                       ("all", set(REGIONS))):
        mixed = pd.concat([raw[~det_reg.reindex(raw.index).isin(regs) | ~raw["recording_id"].isin(cal)],
                           ref_steps[ref_reg.loc[ref_steps.index].isin(regs)]], ignore_index=True)
        v = choose_and_score(db, work, halves, steps=mixed.drop(columns=["step_index"], errors="ignore"))
        print(f"     {name} steps replaced by the reference footsteps (count exact there, the reference's windows): "
              f"{pct(v['oos'])} (even {pct(v['even'][0])}, odd {pct(v['odd'][0])})")
    raw = raw.sort_values(["recording_id", "t_start_s"])
    k_in = raw.groupby("recording_id").cumcount()
    n_in = raw.groupby("recording_id")["t_start_s"].transform("size")
    for name, keep in (("first step left out", k_in > 0), ("last step left out", k_in < n_in - 1),
                       ("first and last left out", (k_in > 0) & (k_in < n_in - 1))):
        v = choose_and_score(db, work, halves, steps=raw[keep.to_numpy()].reset_index(drop=True))
        print(f"  2. start/stop: {name}: {pct(v['oos'])} (even {pct(v['even'][0])}, odd {pct(v['odd'][0])})")
    edges = raw[((k_in == 0) | (k_in == n_in - 1)).to_numpy()]
    v3 = choose_and_score(db, work, halves, steps=pd.concat([raw, edges, edges], ignore_index=True))
    for form in ("p6^0.33", "p4^0.33"):
        p, q = form.split("^")[0], 1 / 3
        rv = region_variance(trial, walks, ref, p, q)
        print(f"     {form}: where its walk error comes from (region: mean metres, within-subject sd, share of the variance): "
              + "; ".join(f"{g} {r.metres:.2f} m, {r.sd_m:.3f} m, {100 * r.variance_share:.0f} %" for g, r in rv.iterrows()))
    print("  3. the pattern's scatter: each form alone, leave-one-walk-out per subject (no choice): " + ", ".join(
        f"{f} {pct(per_subject(fx[f], subject))}" for f in sorted(fx, key=lambda f: per_subject(fx[f], subject))[:6]))
    per = []
    for tune, score in (("odd", "even"), ("even", "odd")):
        f = min(fx, key=lambda f: per_subject(fx[f][subject.loc[fx.index].isin(halves[tune])], subject))
        e = fx[f][subject.loc[fx.index].isin(halves[score])]
        per.append(e)
        print(f"     one form chosen on {tune}: {f}, scored on {score} {pct(per_subject(e, subject))}")
    print(f"     one form chosen on the other half, pooled: {pct(per_subject(pd.concat(per), subject))}")
    print("     step-to-step noise on the straight legs (sd of successive differences / √2, of the mean): " + ", ".join(
        f"{p}^{q:.2g} {pct(step_noise(trial, ref, p, q))} (over 34 steps {pct(step_noise(trial, ref, p, q) / np.sqrt(34))})"
        for p, q in (("p1", 1.0), ("p4", 1 / 3), ("p6", 1 / 3), ("p6", 0.5))))
    best = fx.abs().groupby(subject.loc[fx.index]).mean().min(axis=1)
    print(f"     the best single form per subject, chosen seeing every walk of it (optimistic, not a floor): {pct(best.mean())}")
    print(f"  4. selection among 24 models: the procedure above {pct(base['oos'])} against one form chosen on the "
          f"other half {pct(per_subject(pd.concat(per), subject))}; each candidate's figure on all subjects is in "
          "'every candidate' above")
    print(f"  5. a caution for this measure: every IPOL walk is 20 m, so an estimate that responds less to its walk scores "
          f"better without being better: the shipped estimates moved 20 % of the way to the calibration walks' 20 m would read "
          f"{pct(0.8 * base['oos'])} (the statistic scales with the move), and the first and last step of each walk counted "
          f"3 times (in effect a constant of about 4 steps added to every walk) read {pct(v3['oos'])} (even {pct(v3['even'][0])}, "
          f"odd {pct(v3['odd'][0])}). Such gains belong to the equal lengths, not to the method: an offset or a shrinkage "
          "has to be shown on walks of other lengths before it is credited")


def other_set(name: str, work: Path, step_length: dict, heading: dict, jobs: int) -> dict:
    db = run_set(work / "manifests" / name, work / "runs" / name, heading, jobs)
    t = restage(db, work, step_length, None)
    d = distance_score(t)
    g = t["step_length_groups"]
    return {"distance": d, "groups": g, "loo_best": g.set_index("calibration_group")["rel_error_loo_best"]}


def pct(x: float) -> str:
    return f"{100 * x:.2f} %"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", type=Path, default=DEFAULT_SHARED)
    ap.add_argument("--work", type=Path, default=Path("/tmp/eval_distance"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--sets", nargs="+", default=["ipol", "trundlewheel", "mobgap-lab"],
                    choices=["ipol", "trundlewheel", "mobgap-lab"])
    ap.add_argument("--split-sources", action=argparse.BooleanOptionalAction, default=True,
                    help="IPOL: score the chosen step-length models once more on the reference footsteps "
                         "(exact count), to split the distance error into step count and step-length model")
    ap.add_argument("--small-group-walks", type=int, nargs="*", default=[],
                    help="IPOL: also score a subject cut to this many calibration walks (e.g. 1 2): the small-group "
                         "fallback of [step_length] min_group_walks")
    ap.add_argument("--reps", type=int, default=5, help="random draws per subject for --small-group-walks")
    ap.add_argument("--gap-masks", type=int, default=0, metavar="N",
                    help="IPOL: impose the dropped packets of N trials with drops on each clean trial and report "
                         "what they do to the count and to Σ p^q (shipped vs own patterns); 0 = off")
    ap.add_argument("--scatter", action="store_true",
                    help="IPOL: where a subject's per-walk K scatters (speed, count, dropped packets, U-turn) and "
                         "the floor the walks themselves set")
    ap.add_argument("--decompose", action="store_true",
                    help="IPOL: where the selection-honest distance error comes from: step count by region (start, "
                         "U-turn, straight, stop), start/stop steps left out, each form's scatter alone, step noise, "
                         "the selection among 24 models")
    ap.add_argument("--heading", nargs="*", default=[],
                    help="heading candidates as KEY=V1,V2 (e.g. bias_mode=interpolate,mean); default: the defaults only")
    a = ap.parse_args(argv)
    if not a.shared.is_dir():
        raise SystemExit(f"shared data folder {a.shared} not found (--shared)")
    t0 = time.time()
    a.work.mkdir(parents=True, exist_ok=True)
    make_manifests.main([str(a.work / "manifests"), "--shared", str(a.shared), "--sets", *a.sets])
    headings = [{}]
    for kv in a.heading:
        k, vs = kv.split("=", 1)
        headings = [dict(h, **{k: json.loads(v) if v[:1] in "0123456789-[" else v}) for h in headings for v in vs.split(",")]
    sl_for_others = {"model_scope": load_config().step_length.model_scope,
                     "model_average": load_config().step_length.model_average}
    heading_for_others: dict = {}
    if "ipol" in a.sets:
        r = ipol(a, a.work, headings)
        halves = r["halves"]  # (r is reused by the loops below)
        print("IPOL (subjects odd: " + " ".join(r["halves"]["odd"]) + "; even: " + " ".join(r["halves"]["even"]) + ")")
        per_subject, closures, turns = [], [], []
        for d in r["directions"]:
            dist, clo = d["distance"], d["closure"]
            per_subject.append(dist["per_group"])
            closures.append(clo["closure"])
            turns.append(clo["turn_err"])
            print(f"  chosen on {d['tune']}: step_length {d['step_length']}, heading {d['heading'] or 'defaults'}; "
                  f"scored on {d['score']}: per-subject selection-honest distance {pct(dist['mean'])} "
                  f"(max walk {pct(dist['max_walk'])}, {dist['n_walks']} walks), closure median {pct(np.median(clo['closure']))}, "
                  f"|turn − 180°| median {np.median(clo['turn_err']):.2f}°")
        ps = pd.concat(per_subject)
        print(f"  OUT OF SAMPLE (both scored halves): per-subject selection-honest distance error {pct(ps.mean())} "
              f"(worst subject {pct(ps.max())}); closure median {pct(np.median(np.concatenate(closures)))}; "
              f"|turn − 180°| median {np.median(np.concatenate(turns)):.2f}°")
        if a.split_sources:
            refs = [d["distance_ref"] for d in r["directions"]]
            pr = pd.concat([x["per_group"] for x in refs])
            print("  the same, with the reference footsteps as the steps (exact count; what is left is the step-length "
                  f"model's error): {pct(pr.mean())} (" + ", ".join(
                      f"scored on {d['score']} {pct(x['mean'])}" for d, x in zip(r["directions"], refs, strict=True))
                  + f"; max walk {pct(max(x['max_walk'] for x in refs))})")
        ins = r["in_sample"]
        print(f"  in-sample (chosen and scored on all subjects: {ins['step_length']}, heading {ins['heading'] or 'defaults'}): "
              f"distance {pct(ins['distance']['mean'])}, closure median {pct(np.median(ins['closure']['closure']))}, "
              f"|turn − 180°| median {np.median(ins['closure']['turn_err']):.2f}°")
        dd = r["default"]
        print(f"  shipped defaults {dd['step_length']} on all subjects (chosen on all of IPOL, so in-sample here): "
              f"distance {pct(dd['distance']['mean'])}, closure median {pct(np.median(dd['closure']['closure']))}")
        print("  where the error comes from (shipped defaults, all subjects; mean |selection-honest error| of the "
              "calibration walks): " + "; ".join(
                  f"count {r.count}, dropped packets {r.packets}: {r.walks} walks, {pct(r.mean_abs_error)}"
                  for r in dd["sources"].itertuples()))
        print("  every candidate, per-subject selection-honest distance (odd / even / all): " + "; ".join(
            f"{sl['model_scope']}×{sl['model_average']} "
            + "/".join(f"{100 * r['table'][(json.dumps(headings[0]), json.dumps(sl), h)][0]['mean']:.2f}" for h in ("odd", "even", "all"))
            for sl in STEP_LENGTH_CANDIDATES))
        sl_for_others, heading_for_others = ins["step_length"], ins["heading"]
        for k in a.small_group_walks:
            sg = small_groups(a.work / "runs" / "ipol_0" / dbm.DB_NAME, a.work, r["default"]["step_length"], k, a.reps)
            print(f"  a subject with only {k} calibration walk(s) (the others' distances dropped, {a.reps} draws; "
                  f"shipped defaults): selection-honest distance {pct(sg.mean())} mean over subjects "
                  f"(worst {pct(sg.max())})")
        if a.scatter:
            ks = k_scatter(a.shared, a.work / "runs" / "ipol_0" / dbm.DB_NAME)
            print(f"  per-walk K scatter (K = 20 m / Σ p^q of one walk, RMS deviation from the subject's mean K, "
                  f"{ks['n_walks']} calibration walks; shipped defaults):")
            for form, r in ks["per_form"].iterrows():
                print(f"    {form}: {pct(r.sd)} (no dropped packets {pct(r.sd_none)}, dropped {pct(r.sd_dropped)}, "
                      f"{int(r.n_dropped)} walks); correlation with speed {r.corr_speed:+.2f}, count error "
                      f"{r.corr_count_error:+.2f}, missing fraction {r.corr_missing_fraction:+.2f}, "
                      f"U-turn steps {r.corr_turn_steps:+.2f}")
            print(f"    mean correlation of two forms' deviations {ks['mean_form_corr']:.2f}; the true mean step length "
                  f"(20 m / reference footsteps) scatters {pct(ks['true_step_length_sd'])} within a subject, "
                  f"{pct(ks['after_speed_sd'])} (RMS, in sample) after a fit on the walk's true speed (slope "
                  f"{ks['speed_slope']:.2f}); leave-one-walk-out in the headline's statistic (per-subject mean |error|) "
                  f"that fit reads {pct(ks['after_speed_loo'])}. It is not a floor of K·p^q models: the speed is 20 m over "
                  "the duration, so what it leaves is the cadence's share of the step length (L = v/f), which p1 measures, "
                  "and amplitude patterns respond to the step length itself, not to speed alone")
        if a.decompose:
            decompose(a.shared, a.work / "runs" / "ipol_0" / dbm.DB_NAME, a.work, halves)
        if a.gap_masks:
            gw, gs = gap_masks(a.shared, a.gap_masks)
            print(f"  dropped packets imposed on clean trials ({len(gw)} walks; missing {pct(gw['missing'].mean())} "
                  f"mean): count changed in {int((gw['n1'] != gw['n0']).sum())} "
                  f"(mean |Δ| {np.abs(gw['n1'] - gw['n0']).mean():.2f} steps); Σ p^q change, mean ± sd:")
            for p, q in DIAG_FORMS:
                f = _form(p, q)
                print(f"    {f}: shipped patterns {100 * gw['imputed:' + f].mean():+.2f} ± {100 * gw['imputed:' + f].std():.2f} %, "
                      f"own patterns {100 * gw['own:' + f].mean():+.2f} ± {100 * gw['own:' + f].std():.2f} %")
            if len(gs):
                print(f"    the {len(gs)} steps whose patterns were imputed: median |error| of p4 imputed "
                      f"{pct(gs['imputed_p4'].abs().median())}, own {pct(gs['own_p4'].abs().median())}; p6 imputed "
                      f"{pct(gs['imputed_p6'].abs().median())}, own {pct(gs['own_p6'].abs().median())}; longest gap in "
                      f"a step {gs['longest_gap_s'].median():.3f} s median")
    for name in ("trundlewheel", "mobgap-lab"):
        if name not in a.sets:
            continue
        o = other_set(name, a.work, sl_for_others, heading_for_others, a.jobs)
        d = o["distance"]
        what = "50 m pieces, leave-one-piece-out" if name == "trundlewheel" else "reference bouts, leave-one-bout-out per participant"
        print(f"{name} ({what}; step_length {sl_for_others} chosen on IPOL): selection-honest distance error "
              f"{pct(d['mean'])} mean over groups (max piece {pct(d['max_walk'])}, {d['n_walks']} walks, "
              f"{d['n_missing']} without an estimate); best-model leave-one-out (choice in-sample): "
              + ", ".join(f"{g} {pct(v)}" for g, v in o["loo_best"].items() if pd.notna(v)))
        for w in o["groups"]["warning"].dropna():
            print(f"  warning: {w}")
    print(f"elapsed {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
