"""Step counts on gravity-free acceleration: the real walking sets with their gravity removed.

Each walk of bench/walkdata.py is made gravity-free (the trundle-wheel walk with its own
``m_acc_*`` columns, the phone's linear acceleration; the others as acc − its 0.3 Hz zero-phase
low-pass), g is put back along the dominant axis (pipeline.signal.preprocess.restore_gravity,
``[preprocess] up_window_s``), and the steps are counted as the pipeline counts them. A recording
whose count the cadence check flags (recording scope) is refused, as the pipeline refuses it.
Printed per set: walks counted and refused, the step MAPE of the counted ones and of all, and
the same with gravity.

Usage: PDR_SHARED_DATA=../shared/data python bench/eval_gravity_free.py [--sets oxford ipol mobgap trundle]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import signal as sps

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from walkdata import SETS, load_sets  # noqa: E402

from pipeline.signal.cadence import cadence_track, check_counts  # noqa: E402
from pipeline.signal.preprocess import PreprocessParams, preprocess, restore_gravity  # noqa: E402
from pipeline.signal.steps import detect_steps  # noqa: E402


def remove_gravity(t: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """acc − its 0.3 Hz zero-phase low-pass (order 2), m/s²."""
    fs = 1.0 / float(np.median(np.diff(t)))
    sos = sps.butter(2, 0.3, fs=fs, output="sos")
    return acc - sps.sosfiltfilt(sos, acc, axis=0)


def linear(walk) -> np.ndarray:
    if walk.dataset == "trundle":
        d = pd.read_csv(walk.source, sep=";")
        t, idx = np.unique(d["time"].to_numpy(float) * 1e-3, return_index=True)
        assert np.allclose(t, walk.t_s)
        return d[["m_acc_x", "m_acc_y", "m_acc_z"]].to_numpy(float)[idx]
    return remove_gravity(walk.t_s, walk.acc)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", nargs="+", default=list(SETS), choices=SETS)
    args = ap.parse_args()
    up_window = PreprocessParams().up_window_s
    rows = []
    for w in load_sets(names=args.sets):
        for kind, acc in (("with gravity", w.acc), ("gravity-free", restore_gravity(w.t_s, linear(w), up_window))):
            pre = preprocess(w.t_s, acc)
            ts = detect_steps(pre)["t_start_s"].to_numpy()
            track = cadence_track(pre.t_s, pre.norm, pre.fs_hz, pre.piece)
            span = ("recording", "all", float(pre.t_s[0]), float(pre.t_s[-1]) + 1.0 / pre.fs_hz, ts.size)
            flagged = bool(check_counts(track, ts, [span])["flagged"].iloc[0])
            for s in w.segments:
                n = int(np.count_nonzero((ts >= s.start_s) & (ts < s.end_s)))
                rows.append((w.dataset, w.recording_id, kind, s.true_steps, n, flagged))
    df = pd.DataFrame(rows, columns=["set", "recording", "input", "true", "detected", "flagged"])
    df["ape"] = (df["detected"] - df["true"]).abs() / df["true"].clip(lower=1)
    out = []
    for (name, kind), g in df.groupby(["set", "input"], sort=False):
        refused = g["flagged"] & (kind == "gravity-free")  # with gravity a flagged count is only warned about
        kept = g[~refused]
        out.append({"set": name, "input": kind, "walks": g["recording"].nunique(),
                    "refused": g.loc[refused, "recording"].nunique(),
                    "MAPE counted %": 100 * kept["ape"].mean() if len(kept) else float("nan"),
                    "MAPE all %": 100 * g["ape"].mean()})
    print(pd.DataFrame(out).round(2).to_string(index=False))


if __name__ == "__main__":
    main()
