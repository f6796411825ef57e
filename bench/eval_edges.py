"""Short files cut out of continuous walks: the steps at a file's edges (newuser4 N15).

Each Oxford walk (every ``--every``-th, starting at ``--first``) is cut into pieces of ``--piece-s``
seconds; each piece is pre-processed and counted on its own, as a folder of short files would be,
and compared with the foot-pad events inside it. Prints the total error, the mean |detected − true|
per piece and how many events lie before the first / after the last detected step.

Usage:
    python bench/eval_edges.py [--data ../shared/data] [--piece-s 10] [--every 4] [--first 0] [--set key=value ...]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import walkdata as wd  # noqa: E402
from eval_generalise import parse_overrides  # noqa: E402

from pipeline.signal.preprocess import preprocess  # noqa: E402
from pipeline.signal.steps import StepParams, detect_steps  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=wd.DEFAULT_DATA)
    ap.add_argument("--piece-s", type=float, default=10.0)
    ap.add_argument("--every", type=int, default=4)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--set", nargs="*", default=[], help="StepParams overrides key=value, e.g. edge_steps=true")
    a = ap.parse_args(argv)
    p = StepParams(**parse_overrides(a.set))
    walks = wd.load_sets(a.data, ["oxford"])[a.first::a.every]
    det = true = before = after = 0
    diffs = []
    for w in walks:
        k = 0
        while w.t_s[0] + (k + 1) * a.piece_s <= w.t_s[-1]:
            t0, t1 = w.t_s[0] + k * a.piece_s, w.t_s[0] + (k + 1) * a.piece_s
            m = (w.t_s >= t0) & (w.t_s < t1)
            st = detect_steps(preprocess(w.t_s[m], w.acc[m], None), p)
            ev = w.events_s[(w.events_s >= t0) & (w.events_s < t1)]
            det += len(st)
            true += ev.size
            diffs.append(len(st) - ev.size)
            if len(st) and ev.size:
                ts = st["t_start_s"].to_numpy(float)
                before += int(np.sum(ev < ts.min() - 0.3))
                after += int(np.sum(ev > ts.max() + 0.3))
            k += 1
    d = np.asarray(diffs)
    print(f"{len(walks)} walks, {d.size} pieces of {a.piece_s:g} s: detected {det}, foot-pad events {true} "
          f"({100 * (det - true) / true:+.2f} %); mean |detected − true| per piece {np.abs(d).mean():.2f}; "
          f"exact {int((d == 0).sum())}, low {int((d < 0).sum())}, high {int((d > 0).sum())}; "
          f"events before the first detected step {before}, after the last {after}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
