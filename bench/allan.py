"""Benchmark: pipeline.signal.allan.adev (overlapping, with EDF intervals) against allantools.oadev.

Usage::

    python bench/allan.py [--n 10000000] [--n-all 20000] [--rate 100] [--seed 0] [--repeat 3]

Two cases in one run, each timed as the best of ``--repeat`` interleaved runs of both (the
machine is shared: load changes between runs): octave taus on ``--n`` samples, and
``taus="all"`` on ``--n-all`` samples. Prints the wall and CPU times, the speed-up of ours as
allantools' time / ours, the largest relative difference of the deviations, and the peak memory
of our octave call (tracemalloc, numpy allocations) as a multiple of the input size. The input is
white noise + a random walk on a 9.8 offset (an accelerometer axis at rest). Our first call
(compiling or loading the numba kernel) is made before the timing.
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


def _signal(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return 9.8 + 1e-3 * rng.standard_normal(n) + 1e-6 * np.cumsum(rng.standard_normal(n))


def _case(name: str, y: np.ndarray, rate: float, taus: str, repeat: int, allantools) -> None:
    wall = {"ours": float("inf"), "allantools": float("inf")}
    cpu = {"ours": float("inf"), "allantools": float("inf")}
    res: dict = {}
    for _ in range(max(repeat, 1)):
        for who in ("ours", "allantools"):
            t0, c0 = time.perf_counter(), time.process_time()
            if who == "ours":
                res[who] = adev(y, rate=rate, taus=taus, overlapping=True)
            else:
                res[who] = allantools.oadev(y, rate=rate, data_type="freq", taus=taus)
            wall[who] = min(wall[who], time.perf_counter() - t0)
            cpu[who] = min(cpu[who], time.process_time() - c0)
    t_o, d_o, _, _, n_o = res["ours"]
    t_a, d_a, _, n_a = res["allantools"]
    print(f"{name}: n = {y.size}, {t_o.size} taus ({taus}), rate {rate} Hz; best of {repeat} interleaved runs")
    print(f"  ours (adev, overlapping, with EDF CIs): wall {wall['ours']:.3f} s, cpu {cpu['ours']:.3f} s")
    print(f"  allantools.oadev(data_type='freq'):    wall {wall['allantools']:.3f} s, cpu {cpu['allantools']:.3f} s")
    print(f"  speed-up (allantools / ours): wall {wall['allantools'] / wall['ours']:.2f} x, "
          f"cpu {cpu['allantools'] / cpu['ours']:.2f} x")
    if not np.array_equal(t_a, t_o):
        print(f"  WARNING: tau grids differ ({t_o.size} against {t_a.size} taus)")
        return
    rel = float(np.max(np.abs(d_o / d_a - 1.0)))
    print(f"  max relative difference of adev: {rel:.3g}; term counts equal: {bool(np.array_equal(n_o, n_a))}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=10_000_000, help="samples of the octave case (default 1e7)")
    ap.add_argument("--n-all", type=int, default=20_000, help="samples of the taus='all' case (default 2e4)")
    ap.add_argument("--rate", type=float, default=100.0, help="sample rate [Hz]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="best of this many interleaved runs of each")
    ap.add_argument("--no-allantools", action="store_true", help="time only our implementation (octave)")
    args = ap.parse_args()
    if args.n < 100 or args.n_all < 100:
        ap.error("--n and --n-all must be >= 100")
    y = _signal(args.n, args.seed)
    adev(y[:1000], rate=args.rate)  # compile / load the kernel outside the timing
    if args.no_allantools:
        t0 = time.perf_counter()
        taus = adev(y, rate=args.rate)[0]
        print(f"ours: n = {args.n}, {taus.size} octave taus, wall {time.perf_counter() - t0:.3f} s")
    else:
        import allantools

        _case("octave", y, args.rate, "octave", args.repeat, allantools)
        _case("all", _signal(args.n_all, args.seed + 1), args.rate, "all", args.repeat, allantools)
    tracemalloc.start()
    adev(y, rate=args.rate, taus="octave", overlapping=True)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"peak memory of ours (octave): {peak / 1e6:.1f} MB = {peak / y.nbytes:.2f} x input ({y.nbytes / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
