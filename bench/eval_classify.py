"""Measure motion-mode classification on the real sets (issue 6 targets).

Reads the raw files directly (a tiny reader; no dependency on the pipeline's ingest):

* IPOL gait (lower back, 100 Hz): stationary before the trial boundaries' start and after the
  last annotated footstep, walking between the boundaries (some trials annotate walking-off
  footsteps after the trial's end: that stretch is left unlabelled, as
  data/manifests/make_manifests.py leaves it); the subject is the person; leave-one-subject-out.
* ST HAR (26 Hz, mg, three classes, one recording per CSV, no subject ids): recording-grouped,
  class-stratified k-fold (``recording_cv``).

Both are brought to 25 Hz with scipy.signal.resample_poly (its FIR is the anti-alias low-pass),
the acceleration norm (eq. 6) is windowed and featurised by pipeline.signal.features and
evaluated by pipeline.classify.evaluate.

Usage::

    python bench/eval_classify.py [--set ipol|st-har|both] [--size N] [--data DIR]
                                  [--window-s 5] [--overlap 0] [--min-window-s 2.5] [--grid]
                                  [--no-gyro] [--block N] [--models a,b] [--pipeline-lowpass-hz F]

``--size N`` keeps the first N recordings per set (per class for ST HAR); 0 = all.
``--grid`` lays windows on a plain grid instead of restarting them at labelled-segment edges.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.signal import resample_poly

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.classify import ClassifyParams, evaluate  # noqa: E402
from pipeline.signal.features import WindowParams, label_windows, window_features  # noqa: E402

FS = 25.0  # Hz, target rate (DESIGN: 20-25 Hz)
MG = 9.80665e-3  # m/s^2 per mg
MAX_INTERP_GAP_S = 0.2  # s: shorter packet losses are interpolated, longer ones start a new piece


def _pieces_100hz(counter: np.ndarray, data: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """Split a packet-counter series into continuous pieces on the 100 Hz grid (short gaps filled)."""
    jumps = np.flatnonzero(np.diff(counter) > 1 + MAX_INTERP_GAP_S * 100)
    starts = np.r_[0, jumps + 1]
    ends = np.r_[jumps + 1, counter.size]
    out = []
    for a, b in zip(starts, ends, strict=True):
        c = counter[a:b]
        grid = np.arange(c[0], c[-1] + 1)
        filled = np.column_stack([np.interp(grid, c, data[a:b, k]) for k in range(data.shape[1])])
        out.append((grid[0] / 100.0, filled))
    return out


def _pipeline_pre(t: np.ndarray, acc: np.ndarray, gyro, cutoff_hz: float) -> dict:
    """The pipeline's own preprocess (pipeline.signal.preprocess) with the given low-pass cut-off."""
    from pipeline.signal.preprocess import PreprocessParams, preprocess

    pre = preprocess(t, acc, gyro, PreprocessParams(target_rate_hz=FS, lowpass_cutoff_hz=cutoff_hz))
    g = None if pre.gyro is None else np.linalg.norm(pre.gyro, axis=1)
    return {"t": pre.t_s, "norm": pre.norm, "gyro": g, "piece": pre.piece}


def _ipol_segments(t0: float, t1: float, start: float, end: float, still_from: float) -> pd.DataFrame:
    """A trial's labelled stretches (s): standing to the trial's start, walking to its end, the
    walking-off footsteps after it unlabelled, standing from ``still_from`` to ``t1``."""
    return pd.DataFrame({"start_s": [t0, start, end, still_from], "end_s": [start, end, still_from, t1],
                         "label": ["stationary", "walking", None, "stationary"]}).query("end_s > start_s")


def load_ipol(root: Path, size: int, cutoff_hz: float = 0.0) -> list[dict]:
    recs = []
    files = sorted(root.glob("GaitData/*_lb.txt"), key=lambda p: [int(v) for v in p.name[:-7].split("-")])
    if size:
        files = files[:size]
    for f in files:
        meta = json.loads(f.with_name(f.name.replace("_lb.txt", ".json")).read_text())
        df = pd.read_csv(f, sep="\t", skiprows=1)
        counter = df["PacketCounter"].to_numpy(float)
        order = np.argsort(counter, kind="stable")
        counter = counter[order]
        keep = np.r_[True, np.diff(counter) > 0]
        counter = counter[keep]
        acc = df[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy(float)[order][keep]
        gyr = df[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy(float)[order][keep]
        start, end = (v / 100.0 for v in meta["TrialBoundaries"])
        base = {"recording_id": f"ipol-{meta['Filename']}", "subject": f"ipol-{meta['Subject']}",
                "boundaries": np.array([start, end]), "activity": None}
        feet = meta["LeftFootEvents"] + meta["RightFootEvents"]
        still_from = max([end] + [e[1] / 100.0 for e in feet if e[0] / 100.0 >= end])  # after walking off

        if cutoff_hz > 0:
            sig = _pipeline_pre(counter / 100.0, acc, gyr, cutoff_hz)
            seg = _ipol_segments(sig["t"][0], sig["t"][-1] + 1 / FS, start, end, still_from)
            recs.append({**base, **sig, "segments": seg})
            continue
        ts, ns, gs, ps = [], [], [], []
        for k, (t0, block) in enumerate(_pieces_100hz(counter, np.column_stack([acc, gyr]))):
            if block.shape[0] < 40:
                continue
            r = resample_poly(block, 1, 4, axis=0)  # 100 Hz -> 25 Hz with anti-alias FIR
            ts.append(t0 + np.arange(r.shape[0]) / FS)
            ns.append(np.sqrt(np.sum(r[:, :3] ** 2, axis=1)))  # eq. 6
            gs.append(np.sqrt(np.sum(r[:, 3:] ** 2, axis=1)))
            ps.append(np.full(r.shape[0], k))
        t = np.concatenate(ts)
        seg = _ipol_segments(t[0], t[-1] + 1 / FS, start, end, still_from)
        recs.append({**base, "t": t, "norm": np.concatenate(ns), "gyro": np.concatenate(gs),
                     "piece": np.concatenate(ps), "segments": seg})
    return recs


def load_st_har(root: Path, size: int, cutoff_hz: float = 0.0) -> list[dict]:
    recs = []
    for cls in ("stationary", "walking", "running"):
        files = sorted((root / "dataset" / cls).glob("*.csv"))
        if size:
            files = files[:size]
        for f in files:
            raw = pd.read_csv(f, header=None, skipinitialspace=True).to_numpy(float)[:, :3] * MG  # mg -> m/s^2
            base = {"recording_id": f"st-har-{f.stem}", "subject": None, "segments": None, "boundaries": None,
                    "activity": cls}
            if cutoff_hz > 0:
                recs.append({**base, **_pipeline_pre(np.arange(raw.shape[0]) / 26.0, raw, None, cutoff_hz)})
                continue
            r = resample_poly(raw, 25, 26, axis=0)  # 26 Hz -> 25 Hz
            recs.append({**base, "t": np.arange(r.shape[0]) / FS, "norm": np.sqrt(np.sum(r ** 2, axis=1)),
                         "gyro": None, "piece": None})
    return recs


def featurise(recs: list[dict], wp: WindowParams, grid: bool) -> pd.DataFrame:
    frames = []
    for r in recs:
        wf = window_features(r["t"], r["norm"], FS, wp, gyro_norm=r["gyro"], piece=r["piece"],
                             boundaries_s=None if grid else r["boundaries"])
        lab, strad = label_windows(wf, r["segments"], r["activity"], tolerance_s=1.0 / FS)
        wf.insert(0, "recording_id", r["recording_id"])
        wf.insert(1, "subject", r["subject"])
        wf["label"], wf["straddles"] = lab, strad
        frames.append(wf)
    return pd.concat(frames, ignore_index=True)


def report(name: str, feats: pd.DataFrame, cp: ClassifyParams, schemes) -> None:
    t0 = time.perf_counter()
    res = evaluate(feats, ClassifyParams(**{**cp.__dict__, "schemes": tuple(schemes)}))
    ev = res["classifier_evaluation"]
    lab = feats["label"].value_counts().to_dict()
    print(f"\n=== {name}: {feats['recording_id'].nunique()} recordings, windows per label {lab}, "
          f"straddling {int(feats['straddles'].sum())}  ({time.perf_counter() - t0:.1f} s)")
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(ev.drop(columns=["features"]).round(4).to_string(index=False))
        rc = res["reject_curve"]
        rc = rc[rc["scheme"].isin([s for s in schemes if s != "in_sample"])]
        print(rc.round(4).to_string(index=False))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--set", choices=["ipol", "st-har", "both"], default="both")
    ap.add_argument("--size", type=int, default=0, help="recordings per set (per class for ST HAR); 0 = all")
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--window-s", type=float, default=WindowParams.window_s)
    ap.add_argument("--overlap", type=float, default=WindowParams.overlap_fraction)
    ap.add_argument("--min-window-s", type=float, default=WindowParams.min_window_s)
    ap.add_argument("--grid", action="store_true", help="plain window grid (no restart at segment edges)")
    ap.add_argument("--no-gyro", action="store_true", help="IPOL: accelerometer features only")
    ap.add_argument("--models", default=",".join(ClassifyParams.models))
    ap.add_argument("--block", type=int, default=0,
                    help="ST HAR: also cross-validate with N consecutive files of a class as one group "
                         "(a stricter check in case neighbouring files share a session or person)")
    ap.add_argument("--pipeline-lowpass-hz", type=float, default=0.0,
                    help="use pipeline.signal.preprocess with this low-pass cut-off (Hz) instead of plain "
                         "resample_poly; 0 = resample_poly only (anti-alias at the 12.5 Hz Nyquist)")
    args = ap.parse_args(argv)
    wp = WindowParams(window_s=args.window_s, overlap_fraction=args.overlap, min_window_s=args.min_window_s)
    cp = ClassifyParams(models=tuple(args.models.split(",")))
    if args.set in ("ipol", "both"):
        recs = load_ipol(args.data / "ipol-gait", args.size, args.pipeline_lowpass_hz)
        if args.no_gyro:
            for r in recs:
                r["gyro"] = None
        feats = featurise(recs, wp, args.grid)
        report("IPOL stationary vs walking", feats, cp, ["loso", "per_subject", "in_sample"])
    if args.set in ("st-har", "both"):
        feats = featurise(load_st_har(args.data / "st-har", args.size, args.pipeline_lowpass_hz), wp, args.grid)
        report("ST HAR stationary / walking / running", feats, cp, ["recording_cv", "in_sample"])
        if args.block > 0:
            num = feats["recording_id"].str.extract(r"_(\d+)_26Hz")[0].astype(int)
            blocked = feats.copy()
            blocked["recording_id"] = feats["label"].astype(str) + "-block" + ((num - 1) // args.block).astype(str)
            report(f"ST HAR, {args.block} consecutive files per group", blocked, cp, ["recording_cv"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
