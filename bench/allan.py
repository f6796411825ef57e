"""Benchmark: pipeline.signal.allan.adev (overlapping) against allantools.oadev, same run, same taus.

Usage::

    python bench/allan.py --n 10000000 [--rate 100] [--taus octave] [--seed 0] [--repeat 3]

Prints both wall times, their ratio, the largest relative difference of the deviations, and the
peak memory of our call (tracemalloc, numpy allocations) as a multiple of the input size.
The input is white noise + a random walk on a 9.8 offset (an accelerometer axis at rest).
"""
from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.signal.allan import adev  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1_000_000, help="number of samples (default 1e6)")
    ap.add_argument("--rate", type=float, default=100.0, help="sample rate [Hz]")
    ap.add_argument("--taus", default="octave", help="octave or decade")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs of each (shared machine)")
    ap.add_argument("--no-allantools", action="store_true", help="time only our implementation")
    args = ap.parse_args()
    if args.n < 100:
        ap.error("--n must be >= 100")

    rng = np.random.default_rng(args.seed)
    y = 9.8 + 1e-3 * rng.standard_normal(args.n) + 1e-6 * np.cumsum(rng.standard_normal(args.n))

    t_ours = float("inf")
    for _ in range(max(args.repeat, 1)):
        t0 = time.perf_counter()
        taus, dev, lo, hi, n = adev(y, rate=args.rate, taus=args.taus, overlapping=True)
        t_ours = min(t_ours, time.perf_counter() - t0)

    tracemalloc.start()
    adev(y, rate=args.rate, taus=args.taus, overlapping=True)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    print(f"n = {args.n}, {taus.size} taus ({args.taus}), rate {args.rate} Hz")
    print(f"best of {args.repeat}: ours (pipeline.signal.allan.adev, overlapping, with EDF CIs): {t_ours:.3f} s")
    print(f"peak memory of ours: {peak / 1e6:.1f} MB = {peak / y.nbytes:.2f} x input ({y.nbytes / 1e6:.1f} MB)")
    if args.no_allantools:
        return
    import allantools

    t_at = float("inf")
    for _ in range(max(args.repeat, 1)):
        t0 = time.perf_counter()
        t_a, d_a, _, n_a = allantools.oadev(y, rate=args.rate, data_type="freq", taus=taus)
        t_at = min(t_at, time.perf_counter() - t0)
    if not np.array_equal(t_a, taus):
        print("WARNING: tau grids differ", t_a, taus)
        return
    rel = np.max(np.abs(dev / d_a - 1.0))
    print(f"best of {args.repeat}: allantools.oadev(data_type='freq', same taus): {t_at:.3f} s")
    print(f"speed-up: {t_at / t_ours:.2f} x")
    print(f"max relative difference of adev: {rel:.3g}; n equal: {bool(np.array_equal(n, n_a))}")


if __name__ == "__main__":
    main()
