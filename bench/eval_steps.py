"""Evaluate step detection and step-length models on the real recordings in ../shared/data.

Reads the raw files directly (a tiny reader, independent of the pipeline's ingest), runs
preprocess + detect_steps, and prints:
- Oxford phone walks: step-count MAPE against the foot-pad counts (0→1 transitions of either pad),
  and, as secondary figures, against the pad counts with bounces removed and skipped strikes
  filled (the pads' own errors), with the score a perfect detector would get on the official counts;
- IPOL lower-back trials: step-count MAPE on the trial segment ([TrialBoundaries]; true steps =
  foot events starting inside it), step-event precision/recall/timing against the foot-event
  starts. (Distances: bench/eval_distance.py scores the pipeline's own step-length tables.)

Usage:
    python bench/eval_steps.py [--data ../shared/data] [--n-oxford 48] [--n-ipol all]
        [--tolerance 0.25] [--set key=value ...] [--subjects odd|even|all] [--quiet]
"""
from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.signal.preprocess import PreprocessParams, preprocess  # noqa: E402
from pipeline.signal.steps import StepParams, detect_steps, estimate_offset, match_events  # noqa: E402

# ----------------------------------------------------------------------------- tiny readers


def read_oxford(walk_dir: str):
    """(t_s, acc, true_steps, true_step_times_s, true_steps_debounced, true_steps_cleaned) of one Oxford walk.

    ``true_steps`` is the official count (0→1 transitions of either pad, = stats.csv);
    ``true_steps_debounced`` drops pad bounces; ``true_steps_cleaned`` also fills skipped strikes
    (see :func:`filled_strikes`).
    """
    a = pd.read_csv(os.path.join(walk_dir, "accelerometer.csv.gz"), header=None).to_numpy(float)
    t = a[:, 0] * 1e-9
    order = np.argsort(t, kind="stable")
    t, acc = t[order], a[order, 2:5]
    keep = np.concatenate([[True], np.diff(t) > 0])
    sc = pd.read_csv(os.path.join(walk_dir, "stepcounter.csv"), header=None).to_numpy(float)
    ts = sc[:, 0] * 1e-9
    ev, ev_clean = [], []
    for col in (1, 2):
        x = sc[:, col]
        up = np.flatnonzero((x[1:] == 1) & (x[:-1] == 0)) + 1
        ev.append(ts[up])
        ev_clean.append(debounce(ts[up], SAME_FOOT_MIN_S))
    ev = np.sort(np.concatenate(ev))
    n_db = int(sum(e.size for e in ev_clean))
    return t[keep], acc[keep], ev.size, ev, n_db, n_db + sum(filled_strikes(e) for e in ev_clean)


# The same foot cannot strike twice within 0.6 s (a walking stride takes 0.9–1.3 s): a pad that
# re-triggers sooner bounced. Used only for a secondary, "debounced" figure; the official truth is
# the raw count (it equals stats.csv).
SAME_FOOT_MIN_S = 0.6  # s


def debounce(t: np.ndarray, min_s: float) -> np.ndarray:
    """Drop events less than min_s after the previous kept event (s)."""
    out, last = [], -np.inf
    for x in t:
        if x - last >= min_s:
            out.append(x)
            last = x
    return np.asarray(out)


def filled_strikes(t: np.ndarray) -> int:
    """Number of strikes one (debounced) pad skipped: a same-foot interval of k strides while
    walking (1.5–3.5 × the pad's median stride) hid k − 1 strikes (events in s)."""
    iv = np.diff(t)
    if iv.size < 3:
        return 0
    med = float(np.median(iv))
    long = iv[(iv > 1.5 * med) & (iv < 3.5 * med)]
    return int(np.sum(np.round(long / med) - 1))


def read_ipol(lb_path: str):
    """(t_s, acc, gyro, meta) of one IPOL trial; time = PacketCounter / 100."""
    d = pd.read_csv(lb_path, sep="\t", skiprows=1)
    t = d["PacketCounter"].to_numpy(float) / 100.0
    keep = np.concatenate([[True], np.diff(t) > 0]) & (t >= np.maximum.accumulate(t))
    acc = d[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy(float)
    gyr = d[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy(float)
    meta = json.load(open(lb_path.replace("_lb.txt", ".json")))
    return t[keep], acc[keep], gyr[keep], meta


# ----------------------------------------------------------------------------- evaluation


def eval_oxford(data: Path, n: int, pp, sp, quiet: bool):
    walks = sorted(glob.glob(str(data / "oxford-step-counter" / "walks" / "*")))[:n]
    rows = []
    for w in walks:
        t, acc, true, ev, true_db, true_cl = read_oxford(w)
        pre = preprocess(t, acc, None, pp)
        st = detect_steps(pre, sp)
        rows.append((os.path.basename(w), true, len(st), (len(st) - true) / true, true_db,
                     (len(st) - true_db) / true_db, true_cl, (len(st) - true_cl) / true_cl))
    df = pd.DataFrame(rows, columns=["walk", "true_steps", "detected_steps", "rel_error", "true_debounced",
                                     "rel_error_debounced", "true_cleaned", "rel_error_cleaned"])
    if not quiet:
        print(df.to_string(index=False))
    return df


def eval_ipol(data: Path, n: int, pp, sp, tol: float, subjects: str, quiet: bool):
    files = sorted(glob.glob(str(data / "ipol-gait" / "GaitData" / "*_lb.txt")))
    if subjects in ("odd", "even"):
        par = 1 if subjects == "odd" else 0
        files = [f for f in files if int(os.path.basename(f).split("-")[0]) % 2 == par]
    files = files[:n]
    recs = []
    for f in files:
        t, acc, gyr, meta = read_ipol(f)
        pre = preprocess(t, acc, gyr, pp)
        st = detect_steps(pre, sp)
        tb0, tb1 = (x / 100.0 for x in meta["TrialBoundaries"])
        ev = np.sort([e[0] / 100.0 for e in meta["LeftFootEvents"] + meta["RightFootEvents"]])
        inside = (t >= tb0) & (t <= tb1)
        missing = 1.0 - inside.sum() / ((tb1 - tb0) * 100.0 + 1)  # share of the trial's packets lost
        recs.append(dict(name=meta["Filename"], subject=meta["Subject"], steps=st, tb=(tb0, tb1), ev=ev,
                         warnings=pre.warnings, missing=missing))
    # constant offset of the detector's step start relative to the foot-event start
    all_off = []
    for r in recs:
        ev_in = r["ev"][(r["ev"] >= r["tb"][0]) & (r["ev"] <= r["tb"][1])]
        off = estimate_offset(r["steps"]["t_start_s"].to_numpy(), ev_in)
        if np.isfinite(off):
            all_off.append(off)
    offset = float(np.median(all_off)) if all_off else 0.0
    rows, walk_steps = [], {}
    for r in recs:
        tb0, tb1 = r["tb"]
        st = r["steps"]
        ts = st["t_start_s"].to_numpy()
        # a step belongs to the trial when its start, corrected by the detector's constant
        # offset, lies inside the trial boundaries
        in_seg = (ts - offset >= tb0 - tol) & (ts - offset <= tb1)
        ev_in = r["ev"][(r["ev"] >= tb0) & (r["ev"] <= tb1)]
        sc = match_events(ts[in_seg], ev_in, tol, offset_s=offset)
        rows.append((r["name"], r["subject"], ev_in.size, r["ev"].size, int(in_seg.sum()),
                     (in_seg.sum() - ev_in.size) / ev_in.size, sc["precision"], sc["recall"],
                     sc["mean_abs_timing_error_s"], len(r["warnings"]) > 0))
        walk_steps[r["name"]] = st[in_seg]
    df = pd.DataFrame(rows, columns=["trial", "subject", "true_steps", "all_events", "detected_steps", "rel_error",
                                     "precision", "recall", "abs_timing_s", "had_gaps"])
    if not quiet:
        print(df.to_string(index=False))
    return df, offset


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--n-oxford", type=int, default=48, help="number of Oxford walks (size argument)")
    ap.add_argument("--n-ipol", type=int, default=1000, help="number of IPOL trials (size argument)")
    ap.add_argument("--tolerance", type=float, default=0.25, help="event matching tolerance, s")
    ap.add_argument("--subjects", default="all", choices=["all", "odd", "even"], help="IPOL subject half")
    ap.add_argument("--set", nargs="*", default=[], help="StepParams/PreprocessParams overrides key=value")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    sp_kw, pp_kw = {}, {}
    sp_fields = {f.name: f.type for f in dataclasses.fields(StepParams)}
    pp_fields = {f.name: f.type for f in dataclasses.fields(PreprocessParams)}
    for kv in a.set:
        k, v = kv.split("=", 1)
        target = sp_kw if k in sp_fields else pp_kw if k in pp_fields else None
        if target is None:
            raise SystemExit(f"unknown parameter {k}")
        ftype = (sp_fields.get(k) or pp_fields.get(k))
        target[k] = v if "str" in str(ftype) else (int(v) if "int" in str(ftype) else float(v))
    sp, pp = StepParams(**sp_kw), PreprocessParams(**pp_kw)
    data = Path(a.data)
    t0 = time.time()
    if a.n_oxford > 0:
        ox = eval_oxford(data, a.n_oxford, pp, sp, a.quiet)
        print(f"Oxford: {len(ox)} walks, step-count MAPE {100 * ox.rel_error.abs().mean():.2f}% "
              f"(max {100 * ox.rel_error.abs().max():.1f}%, mean signed {100 * ox.rel_error.mean():+.2f}%)")
        print(f"Oxford, truth with pad bounces removed (same foot < {SAME_FOOT_MIN_S} s; "
              f"{int((ox.true_steps - ox.true_debounced).sum())} of {int(ox.true_steps.sum())} events): MAPE "
              f"{100 * ox.rel_error_debounced.abs().mean():.2f}% (mean signed {100 * ox.rel_error_debounced.mean():+.2f}%)")
        floor = ((ox.true_cleaned - ox.true_steps).abs() / ox.true_steps).mean()
        print(f"Oxford, truth cleaned (bounces removed, {int((ox.true_cleaned - ox.true_debounced).sum())} skipped "
              f"strikes filled): MAPE {100 * ox.rel_error_cleaned.abs().mean():.2f}%; a detector that counted "
              f"exactly the cleaned truth would score {100 * floor:.2f}% against the official counts")
    if a.n_ipol > 0:
        ip, off = eval_ipol(data, a.n_ipol, pp, sp, a.tolerance, a.subjects, a.quiet)
        print(f"IPOL: {len(ip)} trials, trial-segment step-count MAPE {100 * ip.rel_error.abs().mean():.2f}% "
              f"(max {100 * ip.rel_error.abs().max():.1f}%, signed {100 * ip.rel_error.mean():+.2f}%)")
        print(f"IPOL events: tolerance ±{a.tolerance} s, detector offset (step start − foot-event start) "
              f"{off:+.3f} s; precision {ip.precision.mean():.4f} recall {ip.recall.mean():.4f} "
              f"(means over trials), mean |timing error| after offset {ip.abs_timing_s.mean():.3f} s")
    print(f"elapsed {time.time() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
