"""Out-of-sample evaluation of the step detector: parameters chosen on one part, scored on another.

Every detector parameter that the grid below varies is chosen on a training part (lowest mean
step-count MAPE over the training part's data sets, each set weighted equally; exact ties go to the
first configuration in grid order; ``--select tie-vote`` is a rule robust to near-ties,
:func:`choose`, measured worse and not the default), together with the
constant offset between the detector's step start and the reference contact (each training set's
median lag, averaged over the sets), and scored on the held-out part. Every set's events are
contacts: Oxford's foot-pad transitions, IPOL's heel strikes (the ends of its footsteps, which
are swings), mobgap's initial contacts:

- IPOL odd subjects → even subjects, and even → odd;
- leave one data set out across Oxford / IPOL / mobgap-lab / trundlewheel;
- leave one participant out on mobgap-lab (trained on every other walk: the other sets and the
  other participant).

For each held-out part it prints the step MAPE (mean |detected − true| / true over the part's
segments), the event recall and precision (±tolerance, default 0.25 s; detections whose
offset-corrected start lies in [segment start − tolerance, segment end + tolerance], a symmetric
window, against the reference events inside the segment) and the number of reference bouts with
≥ 5 steps that got 0 detected. The shipped defaults are scored too, labelled in-sample: they were
chosen while looking at all four sets.

Segments: Oxford = the whole walk (pad recount), IPOL = the 20 m trial, mobgap-lab = each
reference walking bout (``daily`` = Test11, simulated daily life; ``lab`` = Test5), trundlewheel =
the 50 m pieces whose "true" count is the PHONE PEDOMETER's, not ground truth. A detected step
belongs to a segment when its midpoint lies in [start, end) (as sql/010_step_segments.sql).

Usage:
    python bench/eval_generalise.py [--data ../shared/data] [--tolerance 0.25] [--grid default|reduced|none]
        [--sets oxford ipol mobgap trundle] [--set key=value ...] [--grid-add key=v1,v2 ...]
        [--reference-duplicates merge|keep] [--per-segment] [--misses]
For iterating: ``--grid none`` scores the shipped defaults only (about 20 s once the walks are
cached), ``--sets mobgap`` or ``--sets oxford mobgap`` loads fewer sets. The loaded walks and their preprocessing are cached on disk (bench/walkdata.py). The full grid (32
configurations) takes about 3 min on an idle core, ``--grid reduced`` (4) well under one.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import itertools
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import walkdata as wd  # noqa: E402

from pipeline.signal.cadence import CadenceParams, cadence_track, check_counts  # noqa: E402
from pipeline.signal.steps import (  # noqa: E402
    MISS_REASONS,
    StepParams,
    candidate_crossings,
    detect_steps,
    match_events,
    miss_reasons,
)

#: The parameters the training part chooses (every value is tried with every other).
GRID: dict[str, tuple] = {
    "min_periodicity": (0.3, 0.5),
    "peak_height_rel": (0.1, 0.2),
    "max_step_duration_s": (1.0, 2.0),
    "bout_gap_s": (1.0, 2.5),
    "level_mode": ("running_mean", "running_median"),
}
#: A quick grid for iterating (``--grid reduced``, 4 configurations); the full grid is the one reported.
REDUCED_GRID: dict[str, tuple] = {
    "min_periodicity": (0.3, 0.5),
    "bout_gap_s": (1.0, 2.5),
}


#: Two of mobgap's reference initial contacts closer than this are one contact listed twice, s: no
#: gait puts two initial contacts 0.1 s apart (4 steps/s, a sprint, is 0.25 s). HA001 Test11's
#: bout wb3 starts with 76.41 and 76.42 s, of the same foot (reference/wb_reference.csv:
#: min_ic_gap_s 0.01, n_same_side_consecutive 1), and its true_steps (contacts − 1) counts both.
#: The other sets are left as they are: Oxford's events are either foot pad's transitions (the two
#: pads switch within 0.1 s of each other 16 times) and its counts are the official ones.
LISTED_TWICE_S = 0.1


def merge_listed_twice(walks: list, min_gap_s: float = LISTED_TWICE_S) -> tuple[list, int]:
    """The walks with every mobgap reference contact less than ``min_gap_s`` after the one before it
    dropped (one contact listed twice, s) and the bout's true steps (its contacts − 1) recounted;
    other sets' walks unchanged; returns (walks, number of contacts dropped).

    One-to-one matching (:func:`~pipeline.signal.steps.match_events`) can pair one detection with
    only one of the two, so a contact listed twice is always a miss and one step too many."""
    out, n = [], 0
    for w in walks:
        ev = np.sort(np.asarray(w.events_s, float))
        if w.dataset != "mobgap" or ev.size < 2:
            out.append(w)
            continue
        keep = np.ones(ev.size, bool)
        last = ev[0]
        for i in range(1, ev.size):
            if ev[i] - last < min_gap_s:
                keep[i] = False
            else:
                last = ev[i]
        if keep.all():
            out.append(w)
            continue
        n += int((~keep).sum())
        segs = [dataclasses.replace(s, true_steps=max(int(np.sum((ev[keep] >= s.start_s) & (ev[keep] <= s.end_s))) - 1, 0))
                for s in w.segments]
        out.append(dataclasses.replace(w, events_s=ev[keep], segments=segs))
    return out, n


def parse_overrides(items: list[str]) -> dict:
    """key=value pairs → typed StepParams keyword arguments."""
    kinds = {f.name: f.type for f in dataclasses.fields(StepParams)}
    out = {}
    for kv in items:
        k, v = kv.split("=", 1)
        if k not in kinds:
            raise SystemExit(f"unknown StepParams field {k!r}")
        t = str(kinds[k])
        out[k] = v if "str" in t else (v.lower() in ("1", "true", "yes") if "bool" in t else
                                       int(v) if "int" in t else float(v))
    return out


def _detector_stamp() -> str:
    """Changes whenever the detector's or the cadence's code changes (read once, at import, so that
    results computed by the imported code are never stored under the key of an edited file)."""
    sig = ROOT / "pipeline" / "signal"
    files = sorted(sig.glob("steps/*.py")) + sorted(sig.glob("steps.py")) + [sig / "cadence.py"]
    return hashlib.sha1(b"".join(f.read_bytes() for f in files)).hexdigest()[:16]


DETECTOR_STAMP = _detector_stamp()


def cached_segment_rows(walks, pres, params: StepParams) -> pd.DataFrame:
    """:func:`segment_rows`, kept on disk beside the walk cache, keyed by the walks (and their
    reference events), the parameters and the detector's code (so that a repeated evaluation of one configuration costs nothing)."""
    key = hashlib.sha1(json.dumps([[(w.recording_id, w.source, os.stat(w.source).st_mtime, len(w.segments),
                                     hashlib.sha1(np.ascontiguousarray(w.events_s, float).tobytes()).hexdigest())
                                    for w in walks],
                                   repr(params),
                                   DETECTOR_STAMP, wd.preprocessed_stamp()]).encode()).hexdigest()[:20]
    path = wd.cache_dir() / f"rows-{key}.pkl"
    if path.exists():
        return pd.read_pickle(path)
    rows = segment_rows(walks, pres, params)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    rows.to_pickle(tmp)
    os.replace(tmp, path)
    return rows


def segment_rows(walks, pres, params: StepParams) -> pd.DataFrame:
    """One row per reference segment: counts and the detections / events needed for matching."""
    rows = []
    for w, pre in zip(walks, pres, strict=True):
        st = detect_steps(pre, params)
        ts = st["t_start_s"].to_numpy(float)
        mid = (ts + st["t_end_s"].to_numpy(float)) / 2
        ct, cok = [], []  # every upward crossing and whether it passes the step limits (for --misses)
        for k in np.unique(pre.piece):
            sel = np.flatnonzero(pre.piece == k)
            cc = candidate_crossings(pre.norm[sel], pre.fs_hz, params)
            ct.append(pre.t_s[sel][0] + cc["t_offset_s"])
            cok.append(cc["ok"])
        crossings, crossing_ok = np.concatenate(ct), np.concatenate(cok)
        for s in w.segments:
            n = int(np.sum((mid >= s.start_s) & (mid < s.end_s)))
            ev = w.events_s[(w.events_s >= s.start_s) & (w.events_s <= s.end_s)] if w.events_s.size else w.events_s
            rows.append(dict(dataset=w.dataset, participant=w.participant, recording_id=w.recording_id,
                             segment_id=s.segment_id, kind=s.kind, start_s=s.start_s, end_s=s.end_s,
                             true_steps=s.true_steps, detected_steps=n,
                             rel_error=(n - s.true_steps) / s.true_steps, starts=ts, events=ev,
                             crossings=crossings, crossing_ok=crossing_ok))
    return pd.DataFrame(rows)


def misses(rows: pd.DataFrame, offset: float, tol: float, slow_s: float = 1.0) -> pd.DataFrame:
    """Every reference event of a part with why it is missed (:func:`miss_reasons`) and where it
    lies: ``start`` / ``end`` (before the first / after the last detection inside the segment's
    window), else ``inside``; ``slow``: its nearer neighbouring event is more than ``slow_s`` away."""
    out = []
    for r in rows.itertuples():
        if r.events.size == 0:
            continue
        d = r.starts - offset
        d = d[(d >= r.start_s - tol) & (d <= r.end_s + tol)]
        why = miss_reasons(d + offset, r.events, tol, r.crossings, r.crossing_ok, offset)
        ev = np.sort(r.events)
        gap = np.diff(ev)
        near = np.minimum(np.r_[np.inf, gap], np.r_[gap, np.inf])
        where = np.where(d.size == 0, "inside", np.where(ev < (d.min() if d.size else 0) - tol, "start",
                         np.where(ev > (d.max() if d.size else 0) + tol, "end", "inside")))
        for e, y, wh, nr in zip(ev, why, where, near, strict=True):
            out.append(dict(recording_id=r.recording_id, segment_id=r.segment_id, kind=r.kind, event_s=e,
                            reason=y, where=str(wh), slow=bool(nr > slow_s)))
    return pd.DataFrame(out, columns=["recording_id", "segment_id", "kind", "event_s", "reason", "where", "slow"])


def _misses_table(m: pd.DataFrame) -> str:
    """Missed events by reason (rows) and place (columns; ``slow`` counted apart)."""
    x = m[m.reason != "matched"]
    if x.empty:
        return "    no missed events"
    t = pd.crosstab(pd.Categorical(x.reason, MISS_REASONS[1:]), x["where"], dropna=False)
    t.index.name, t.columns.name = "reason", None
    t["of them slow"] = x.groupby("reason").slow.sum().reindex(t.index).fillna(0).astype(int)
    t["all"] = t.drop(columns="of them slow").sum(axis=1)
    return "\n".join("    " + line for line in t.to_string().splitlines())


def cadence_coverage(walks, pres, rows: pd.DataFrame, params: CadenceParams | None = None) -> pd.DataFrame:
    """The pipeline's cadence check on every segment of ``rows`` (same detections): flagged, reason."""
    cp = params or CadenceParams()
    out = []
    for w, pre in zip(walks, pres, strict=True):
        r = rows[rows.recording_id == w.recording_id]
        if r.empty:
            continue
        track = cadence_track(pre.t_s, pre.norm, pre.fs_hz, pre.piece, cp)
        # as the pipeline: a segment labelled walking (IPOL trials, mobgap bouts, trundle pieces) implies
        # cadence × its span; an Oxford walk is a whole file with activity walking (its recording row)
        spans = [("segment", x.segment_id, x.start_s, x.end_s, x.detected_steps, w.dataset != "oxford")
                 for x in r.itertuples()]
        chk = check_counts(track, r.starts.iloc[0], spans, cp)
        chk["recording_id"] = w.recording_id
        out.append(chk)
    flags = pd.concat(out, ignore_index=True)[["recording_id", "segment_id", "cadence_steps", "flagged", "reason"]]
    return rows.merge(flags, on=["recording_id", "segment_id"], how="left")


def _coverage_line(df: pd.DataFrame) -> str:
    off = df.rel_error.abs() > 0.10
    return (f"{int((off & df.flagged).sum())} of {int(off.sum())} segments off by > 10 % carry the warning; "
            f"{int((~off & df.flagged).sum())} of {int((~off).sum())} within 10 % are flagged too")


def train_offset(rows: pd.DataFrame, tol: float) -> float:
    """Lag of the detector's step start behind the reference contact over a part, s: the median
    lag of each data set, averaged over the sets (each set weighted equally, as :func:`_objective`:
    the lag depends on the placement, and one set's thousands of events would otherwise decide it)."""
    per_set = [_median_lag(r, tol) for _, r in rows.groupby("dataset")]
    per_set = [x for x in per_set if np.isfinite(x)]
    return float(np.mean(per_set)) if per_set else 0.0


def _median_lag(rows: pd.DataFrame, tol: float) -> float:
    """Median over a set's events of (nearest step start − event) within 2 × tol, s (NaN: none)."""
    lags: list[float] = []
    for r in rows.itertuples():
        if r.events.size == 0 or r.starts.size == 0:
            continue
        pos = np.clip(np.searchsorted(r.starts, r.events), 1, max(r.starts.size - 1, 1))
        cand = np.stack([r.starts[np.maximum(pos - 1, 0)], r.starts[np.minimum(pos, r.starts.size - 1)]])
        d = cand - r.events
        best = d[np.argmin(np.abs(d), axis=0), np.arange(r.events.size)]
        lags += list(best[np.abs(best) <= 2 * tol])
    return float(np.median(lags)) if lags else float("nan")


def summary(rows: pd.DataFrame, offset: float, tol: float) -> dict:
    """Step MAPE, pooled event recall / precision (symmetric window), zero-step bouts of a part."""
    m = n_ref = n_det = 0
    for r in rows.itertuples():
        if r.events.size == 0:
            continue
        d = r.starts - offset
        d = d[(d >= r.start_s - tol) & (d <= r.end_s + tol)]
        sc = match_events(d, r.events, tol)
        m += sc["n_matched"]
        n_ref += sc["n_reference"]
        n_det += sc["n_detected"]
    big = rows[rows.true_steps >= 5]
    return dict(n=len(rows), mape=100 * rows.rel_error.abs().mean(), signed=100 * rows.rel_error.mean(),
                total=100 * (rows.detected_steps.sum() - rows.true_steps.sum()) / rows.true_steps.sum(),
                recall=m / n_ref if n_ref else np.nan, precision=m / n_det if n_det else np.nan,
                zero=int((big.detected_steps == 0).sum()), n_big=len(big), offset=offset)


def _objective(rows: pd.DataFrame) -> float:
    """Mean over the part's data sets of each set's step MAPE (each set weighted equally)."""
    return float(rows.groupby("dataset").rel_error.apply(lambda e: e.abs().mean()).mean())


def _paired_se(rows_k: pd.DataFrame, rows_b: pd.DataFrame) -> tuple[float, float]:
    """Objective difference D = J_k − J_b of two configurations on the same segments, and its standard
    error: per segment d_i = |e_k,i| − |e_b,i|; D = mean over sets of the set's mean d (as
    :func:`_objective`), SE = sqrt(Σ_s var_s(d) / n_s) / S (var with ddof 1, 0 for a one-segment set)."""
    d = pd.DataFrame({"dataset": rows_k.dataset.to_numpy(),
                      "d": rows_k.rel_error.abs().to_numpy() - rows_b.rel_error.abs().to_numpy()})
    g = d.groupby("dataset").d
    n = g.size()
    var = g.var(ddof=1).fillna(0.0)
    return float(g.mean().mean()), float(np.sqrt((var / n).sum()) / len(n))


def choose(results: list[pd.DataFrame], grid: list[dict], train: np.ndarray, rule: str = "tie-vote") -> tuple[int, int]:
    """Index of the configuration chosen on the training rows (``train``, a mask of the segments),
    and the number of configurations tied with the best (1 for ``best``).

    ``best`` (the default): the lowest training objective (:func:`_objective`; exact ties: the first
    in grid order). ``tie-vote`` (fixed before any held-out score was looked at, 2026-12-15, so that
    a one-step difference on one of mobgap's 11 bouts would not decide the other sets' parameters):
    configurations whose objective is within one paired standard error of the best
    (:func:`_paired_se`; a difference carried by a single segment is exactly one SE, a tie) are
    ties; each grid parameter takes the value most of the ties hold (a split vote: the best's
    value); that combination is chosen when it is a tie, else the tie that differs from it in the
    fewest parameters (then the lowest objective). Measured (README), it is worse on IPOL odd →
    even, Oxford, IPOL and mobgap's count held out (the training objective is flat: 3–28 of the 32
    configurations tie, 28 on either IPOL half), so it is not the default.
    """
    scores = [_objective(r[train]) for r in results]
    b = int(np.argmin(scores))
    if rule == "best" or not grid or not grid[0]:
        return b, 1
    ties = []
    for k, r in enumerate(results):
        diff, se = _paired_se(r[train], results[b][train])
        if diff <= se + 1e-12:
            ties.append(k)
    vote = {}
    for key in grid[0]:
        counts: dict = {}
        for k in ties:
            counts[grid[k][key]] = counts.get(grid[k][key], 0) + 1
        top = max(counts.values())
        winners = [v for v, c in counts.items() if c == top]
        vote[key] = grid[b][key] if grid[b][key] in winners else winners[0]
    return min(ties, key=lambda k: (sum(grid[k][key] != vote[key] for key in vote), scores[k], k)), len(ties)


def folds(rows: pd.DataFrame) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, train mask, test mask) of every split."""
    subj = rows.participant.str.extract(r"ipol:S(\d+)")[0].astype(float)
    ipol = (rows.dataset == "ipol").to_numpy()
    odd = ipol & (subj % 2 == 1).to_numpy()
    even = ipol & (subj % 2 == 0).to_numpy()
    out = [("IPOL odd → even subjects", odd, even), ("IPOL even → odd subjects", even, odd)]
    for s in wd.SETS:
        test = (rows.dataset == s).to_numpy()
        if test.any():
            out.append((f"leave {s} out", ~test, test))
    for p in sorted(rows.loc[rows.dataset == "mobgap", "participant"].unique()):
        test = (rows.participant == p).to_numpy()
        out.append((f"leave {p} out", ~test, test))
    return out


def _fmt(name: str, s: dict, extra: str = "") -> str:
    rec = "" if np.isnan(s["recall"]) else f", recall {s['recall']:.3f} precision {s['precision']:.3f}"
    return (f"  {name:<36s} {s['n']:3d} segs  MAPE {s['mape']:6.2f}%  (signed {s['signed']:+6.2f}%, "
            f"total {s['total']:+6.2f}%){rec}, bouts ≥5 steps at 0: {s['zero']}/{s['n_big']}{extra}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=wd.DEFAULT_DATA)
    ap.add_argument("--tolerance", type=float, default=0.25, help="event matching tolerance, s")
    ap.add_argument("--grid", choices=("default", "reduced", "none"), default="default",
                    help="reduced: a 4-configuration grid for iterating; none: score the shipped defaults only "
                         "(no choice, in-sample)")
    ap.add_argument("--sets", nargs="*", default=list(wd.SETS), choices=wd.SETS, help="data sets to load")
    ap.add_argument("--set", nargs="*", default=[], help="StepParams overrides key=value (applied to every config)")
    ap.add_argument("--grid-add", nargs="*", default=[], metavar="KEY=V1,V2",
                    help="one more StepParams field for the training part to choose (every value with every "
                         "configuration of the grid), e.g. turn_gap_s=0,2.5")
    ap.add_argument("--select", choices=("best", "tie-vote"), default="best",
                    help="how the training part chooses a configuration (see choose(); best: the lowest objective)")
    ap.add_argument("--reference-duplicates", choices=("merge", "keep"), default="merge",
                    help="merge: a reference contact less than 0.1 s after the one before is one contact listed "
                         "twice and is dropped (mobgap bouts recounted); keep: score the references as listed")
    ap.add_argument("--per-segment", action="store_true", help="print every segment of the held-out parts")
    ap.add_argument("--misses", action="store_true",
                    help="classify every missed reference event of the held-out mobgap parts (timing: a detection "
                         "within 2 × tolerance; dropped: a crossing within tolerance passed the step limits and a "
                         "later rule removed it; weak: it failed them; none: no crossing) by place (bout start / "
                         "end / inside, slow: the nearer neighbouring event > max_step_duration_s away)")
    a = ap.parse_args(argv)
    t0 = time.time()
    if not wd.available(a.data):
        raise SystemExit(f"no data sets found under {a.data} (set --data or PDR_SHARED_DATA)")
    walks = wd.load_sets(a.data, a.sets)
    n_twice = 0
    if a.reference_duplicates == "merge":
        walks, n_twice = merge_listed_twice(walks)
    pres = [wd.preprocessed(w) for w in walks]
    base = parse_overrides(a.set)
    default_p = StepParams(**base)
    g = dict(REDUCED_GRID if a.grid == "reduced" else GRID)
    for kv in a.grid_add:  # key=v1,v2: one more parameter the training part chooses
        k, vs = kv.split("=", 1)
        g[k] = tuple(parse_overrides([f"{k}={v}"])[k] for v in vs.split(","))
    grid = [{}] if a.grid == "none" else [dict(zip(g, v, strict=True)) for v in itertools.product(*g.values())]
    configs = [StepParams(**{**base, **g}) for g in grid]
    cache: dict[StepParams, pd.DataFrame] = {}
    results = []
    for p in configs:  # identical configurations (a rule that another value disables) run once
        if p not in cache:
            cache[p] = cached_segment_rows(walks, pres, p)
        results.append(cache[p])
    default_rows = (results[configs.index(default_p)] if default_p in configs
                    else cached_segment_rows(walks, pres, default_p))
    print(f"reference contacts listed twice (< {LISTED_TWICE_S} s after the one before): "
          + (f"{n_twice} dropped" if a.reference_duplicates == "merge" else "kept (--reference-duplicates keep)"))
    print(f"{len(walks)} recordings, {len(default_rows)} segments, {len(configs)} detector configurations "
          f"({', '.join(f'{k} ∈ {v}' for k, v in g.items()) if a.grid != 'none' else 'defaults only'}); "
          f"tolerance ±{a.tolerance} s")
    print("\nOUT OF SAMPLE (parameters and offset chosen on the training part, scored on the held-out part):")
    oos_by_set: dict[str, list] = {}
    for name, tr, te in folds(default_rows):
        k, n_ties = choose(results, grid, tr, a.select)
        off = train_offset(results[k][tr], a.tolerance)
        test = results[k][te]
        chosen = (", ".join(f"{key}={v}" for key, v in grid[k].items()) or "defaults") + (
            f"; {n_ties} of {len(grid)} tied" if a.select == "tie-vote" and len(grid) > 1 else "")
        print(_fmt(name, summary(test, off, a.tolerance), f"  [{chosen}]"))
        if name.startswith("leave ") and name[6:-4] in wd.SETS:
            oos_by_set[name[6:-4]] = test
            if name == "leave mobgap out":
                for kind in ("daily", "lab"):
                    print(_fmt(f"  mobgap {kind} bouts", summary(test[test.kind == kind], off, a.tolerance)))
        if a.misses and name == "leave mobgap out":
            m = misses(test[test.kind == "daily"], off, a.tolerance, configs[k].max_step_duration_s)
            print(f"    missed daily-life events ({int((m.reason != 'matched').sum())} of {len(m)}):")
            print(_misses_table(m))
            if a.per_segment:
                print(m[m.reason != "matched"].to_string(index=False))
        if a.per_segment:
            print(test[["recording_id", "segment_id", "true_steps", "detected_steps", "rel_error"]].to_string(index=False))
    print("\nIN SAMPLE (the shipped defaults, chosen while looking at every set; offset per set):")
    for s in wd.SETS:
        r = default_rows[default_rows.dataset == s]
        if len(r):
            off = train_offset(r, a.tolerance)
            print(_fmt(s, summary(r, off, a.tolerance)))
            if s == "mobgap":
                for kind in ("daily", "lab"):
                    print(_fmt(f"  mobgap {kind} bouts", summary(r[r.kind == kind], off, a.tolerance)))
    print("\nCADENCE CHECK (the pipeline's warning: detected vs the autocorrelation cadence, > 10 % or "
          "periodic motion > 5 s with no step; shipped defaults, in sample):")
    cov = cadence_coverage(walks, pres, default_rows)
    for s in wd.SETS:
        r = cov[cov.dataset == s]
        if len(r):
            print(f"  {s:<10s} {_coverage_line(r)}")
    print(f"  {'all':<10s} {_coverage_line(cov)}")
    if a.per_segment:
        r = cov[cov.dataset.isin(["mobgap", "trundle"])]
        print(r[["recording_id", "segment_id", "true_steps", "detected_steps", "rel_error", "cadence_steps",
                 "flagged"]].to_string(index=False))
    print(f"elapsed {time.time() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
