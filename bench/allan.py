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

    allantools = None
    if not args.no_allantools:
        import allantools
    # interleaved runs, best of each: the machine is shared, so load changes between runs
    wall = {"ours": float("inf"), "allantools": float("inf")}
    cpu = {"ours": float("inf"), "allantools": float("inf")}
    res = {}
    for _ in range(max(args.repeat, 1)):
        for name in ("ours", "allantools"):
            if name == "allantools" and allantools is None:
                continue
            t0, c0 = time.perf_counter(), time.process_time()
            if name == "ours":
                res[name] = adev(y, rate=args.rate, taus=args.taus, overlapping=True)
            else:
                res[name] = allantools.oadev(y, rate=args.rate, data_type="freq", taus=res["ours"][0])
            wall[name] = min(wall[name], time.perf_counter() - t0)
            cpu[name] = min(cpu[name], time.process_time() - c0)
    taus, dev, lo, hi, n = res["ours"]

    tracemalloc.start()
    adev(y, rate=args.rate, taus=args.taus, overlapping=True)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    print(f"n = {args.n}, {taus.size} taus ({args.taus}), rate {args.rate} Hz; best of {args.repeat} interleaved runs")
    print(f"ours (pipeline.signal.allan.adev, overlapping, with EDF CIs): wall {wall['ours']:.3f} s, "
          f"cpu {cpu['ours']:.3f} s")
    print(f"peak memory of ours: {peak / 1e6:.1f} MB = {peak / y.nbytes:.2f} x input ({y.nbytes / 1e6:.1f} MB)")
    if allantools is None:
        return
    t_a, d_a, _, n_a = res["allantools"]
    if not np.array_equal(t_a, taus):
        print("WARNING: tau grids differ", t_a, taus)
        return
    rel = np.max(np.abs(dev / d_a - 1.0))
    print(f"allantools.oadev(data_type='freq', same taus): wall {wall['allantools']:.3f} s, "
          f"cpu {cpu['allantools']:.3f} s")
    print(f"speed-up: wall {wall['allantools'] / wall['ours']:.2f} x, cpu {cpu['allantools'] / cpu['ours']:.2f} x")
    print(f"max relative difference of adev: {rel:.3g}; n equal: {bool(np.array_equal(n, n_a))}")

if __name__ == "__main__":
    main()
