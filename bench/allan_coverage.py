"""Coverage of the Allan-deviation intervals and the bias-instability bound on pure white noise.

Usage::

    python bench/allan_coverage.py [--reps 200] [--n 16384] [--seed 0] [--white-seeds 10]

1. For ``--reps`` realisations each of white rate noise and of a discrete random walk
   (``--n`` samples, rate 1 Hz, octave taus), the fraction whose nominal 68.3 % interval of the
   overlapping and of the non-overlapping ADEV holds the true deviation, per tau (the binomial
   standard deviation is 100 * sqrt(0.683 * 0.317 / reps) %).
2. For ``--white-seeds`` seeds, 6 h of white noise at 100 Hz
   (``1e-3 * default_rng(1000 + seed).standard_normal(2_160_000)``): whether the bias
   instability is reported as a bound (it must be: white noise has no flicker floor), and whether
   a "model fit" warning is raised.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import scipy.stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.signal.allan import allan_curve, noise_terms  # noqa: E402


def coverage(kind: str, reps: int, n: int, seed: int, overlapping: bool) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    hits = None
    m = np.array([])
    for _ in range(reps):
        w = rng.standard_normal(n)
        y = w if kind == "white" else np.cumsum(w)
        c = allan_curve(y, 1.0, "octave", overlapping)
        m = c.taus
        # white: sigma^2 = 1 / m; discrete random walk: sigma^2 = (2 m^2 + 1) / (6 m)
        true = 1.0 / np.sqrt(m) if kind == "white" else np.sqrt((2.0 * m**2 + 1.0) / (6.0 * m))
        h = ((c.adev_lo <= true) & (true <= c.adev_hi)).astype(int)
        hits = h if hits is None else hits + h
    return m, np.asarray(hits) / reps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--n", type=int, default=16384)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, default=1, help="number of seeds, from --seed on")
    ap.add_argument("--white-seeds", type=int, default=10)
    args = ap.parse_args()
    t0 = time.perf_counter()
    p = 0.6827
    sd = 100 * np.sqrt(p * (1 - p) / args.reps)
    k_lo, k_hi = int(np.ceil(0.63 * args.reps - 1e-9)), int(np.floor(0.73 * args.reps + 1e-9))
    p_out = 1.0 - (scipy.stats.binom.cdf(k_hi, args.reps, p) - scipy.stats.binom.cdf(k_lo - 1, args.reps, p))
    print(f"coverage of the nominal 68.3 % intervals, {args.reps} realisations of {args.n} samples "
          f"(binomial sd {sd:.2f} %; exact intervals leave a tau outside 63-73 % with probability {p_out:.4f})")
    for kind in ("white", "random_walk"):
        for ov in (True, False):
            name = f"{kind:11s} {'overlapping' if ov else 'non-overlap'}"
            covs, outs = [], []
            for seed in range(args.seed, args.seed + args.seeds):
                m, cov = coverage(kind, args.reps, args.n, seed, ov)
                out = int(np.count_nonzero((cov < 0.63) | (cov > 0.73)))
                covs.append(cov)
                outs.append(out)
                print(f"  {name} seed {seed}: "
                      + " ".join(f"{int(a)}:{100 * c:.1f}" for a, c in zip(m, cov, strict=True))
                      + f"  [{100 * cov.min():.1f}-{100 * cov.max():.1f} %, {m.size - out}/{m.size} taus in 63-73 %]")
            if args.seeds > 1:
                pooled = np.mean(covs, axis=0)
                print(f"  {name}: taus outside 63-73 % per seed {outs}, total {sum(outs)} of {m.size * args.seeds} "
                      f"(binomial expectation {p_out * m.size * args.seeds:.1f}); pooled over "
                      f"{args.reps * args.seeds} realisations: "
                      + " ".join(f"{int(a)}:{100 * c:.1f}" for a, c in zip(m, pooled, strict=True)))
    bound = fitwarn = 0
    for seed in range(1000, 1000 + args.white_seeds):
        y = 1e-3 * np.random.default_rng(seed).standard_normal(2_160_000)
        nt = noise_terms(allan_curve(y, 100.0))
        bound += nt.bias_instability_bound
        fitwarn += any(w.startswith("model fit") for w in nt.warnings)
    print(f"pure white noise, 6 h at 100 Hz: bias instability reported as a bound in {bound} of "
          f"{args.white_seeds} seeds; 'model fit' warning in {fitwarn} of {args.white_seeds}")
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
