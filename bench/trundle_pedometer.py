"""Is the phone pedometer a sound reference on the trundlewheel walk? Its count per 50 m piece,
the step length that count implies, and how the pedometer reports the start of the walk.

An Android step counter reports late when walking starts (it confirms a few seconds of walking
before it counts); the publisher's export interpolates the cumulative count between reports.
This prints, per 50 m piece (the manifest's own cutting rule, ``make_manifests.trundle_pieces``):
the pedometer's count, the piece's duration, the step length 50 m / count and the pedometer's
cadence; then the pedometer's first reports and its step rate before and after its second report.

Usage:
    python bench/trundle_pedometer.py [--data ../shared/data]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "data" / "manifests"))

import walkdata as wd  # noqa: E402
from make_manifests import trundle_pieces  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=wd.DEFAULT_DATA)
    a = ap.parse_args(argv)
    f = a.data / "trundlewheel" / wd.TRUNDLE_FILE
    if not f.exists():
        raise SystemExit(f"{f} not found (set --data or PDR_SHARED_DATA)")
    d = pd.read_csv(f, sep=";")
    t = d["time"].to_numpy(float) * 1e-3  # s
    steps = d["steps"].to_numpy(float)
    dist = d["distance"].to_numpy(float)  # m
    rows = []
    for p in trundle_pieces(t, dist, steps):
        t0, t1 = float(p["start_s"]), float(p["end_s"])
        n = float(np.interp(t1, t, steps) - np.interp(t0, t, steps))
        rows.append(dict(piece=p["segment_id"], pedometer_steps=n, duration_s=t1 - t0,
                         step_length_m=p["walked_distance_m"] / n, pedometer_sps=n / (t1 - t0)))
    df = pd.DataFrame(rows)
    print(df.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    rest = df.iloc[1:]
    print(f"pieces 2–{len(df)}: step length median {rest.step_length_m.median():.3f} m "
          f"(range {rest.step_length_m.min():.3f}–{rest.step_length_m.max():.3f}), pedometer cadence median "
          f"{rest.pedometer_sps.median():.3f} steps/s; piece 1: {df.step_length_m.iloc[0]:.3f} m, "
          f"{df.pedometer_sps.iloc[0]:.3f} steps/s; piece 1 at the median step length: "
          f"{50.0 / rest.step_length_m.median():.1f} steps")
    ch = np.flatnonzero(np.diff(steps) != 0) + 1  # the pedometer's reports (and interpolated samples)
    i1, i2 = ch[0], ch[1]
    i_end = int(np.searchsorted(t, float(df.duration_s.iloc[0]) + t[0]))
    print(f"pedometer: {steps[i1]:.3f} at {t[i1]:.2f} s (wheel {dist[i1]:.2f} m), unchanged until {t[i2]:.2f} s, "
          f"then {steps[i2]:.3f} (wheel {dist[i2]:.2f} m): {(steps[i2] - steps[i1]) / (t[i2] - t[i1]):.3f} steps/s "
          f"while the wheel moves {(dist[i2] - dist[i1]) / (t[i2] - t[i1]):.3f} m/s; "
          f"{t[i2]:.2f}–{t[i_end]:.2f} s: {(steps[i_end] - steps[i2]) / (t[i_end] - t[i2]):.3f} steps/s, "
          f"{(dist[i_end] - dist[i2]) / (t[i_end] - t[i2]):.3f} m/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
