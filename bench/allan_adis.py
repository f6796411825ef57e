"""Noise terms, grade and allantools agreement on the ADIS16405 static logs.

Usage::

    python bench/allan_adis.py [--data ../shared/data/adis16405-static] [--n 1000000] [--no-allantools]

Reads each ``adis_16405_imu*_100Hz.csv.gz`` (gyro deg/s, acc g, 100 Hz, no time column),
converts to SI, runs `pipeline.signal.allan.characterise`, prints per axis the noise terms with
their confidence intervals (SI and datasheet units), the grade with its reason, the warnings, and
the largest relative difference of our overlapping / non-overlapping ADEV from
``allantools.oadev`` / ``allantools.adev`` on the same taus, with the wall times.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.grades import G0_M_S2  # noqa: E402
from pipeline.signal.allan import AllanParams, characterise  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "adis16405-static")
    ap.add_argument("--n", type=int, default=0, help="use only the first n samples (0 = all)")
    ap.add_argument("--no-allantools", action="store_true")
    args = ap.parse_args()
    files = sorted(args.data.glob("adis_16405_imu*_100Hz.csv.gz"))
    if not files:
        sys.exit(f"no ADIS files in {args.data}")
    fs = 100.0
    pd.set_option("display.width", 250)
    for f in files:
        df = pd.read_csv(f)
        if args.n:
            df = df.iloc[: args.n]
        gyro = np.deg2rad(df[["gyro_x_dps", "gyro_y_dps", "gyro_z_dps"]].to_numpy(float))
        acc = df[["acc_x_g", "acc_y_g", "acc_z_g"]].to_numpy(float) * G0_M_S2
        t0 = time.perf_counter()
        allan, noise = characterise(fs, acc, gyro, AllanParams())
        t_ours = time.perf_counter() - t0
        print(f"\n=== {f.name}: {len(df)} samples ({len(df) / fs / 3600:.2f} h); "
              f"characterise: {t_ours:.2f} s (6 axes x 2 methods)")
        for r in noise.itertuples(index=False):
            print(f"{r.sensor} {r.axis}: grade {r.grade} — {r.grade_reason}")
            print(f"   N = {r.white_noise:.4g} [{r.white_noise_lo:.4g}, {r.white_noise_hi:.4g}] SI"
                  f" = {r.white_noise_datasheet:.4g} {r.white_noise_unit}"
                  f"{' (upper bound)' if r.white_noise_bound else ''}; fit {r.fit_white_noise:.4g}")
            print(f"   B = {r.bias_instability:.4g} [{r.bias_instability_lo:.4g}, {r.bias_instability_hi:.4g}] SI"
                  f" = {r.bias_instability_datasheet:.4g} {r.bias_instability_unit}"
                  f" at tau {r.tau_bias_instability_s:.4g} s;"
                  f" fit {r.fit_bias_instability:.4g}; +-10% needs {r.required_record_length_s / 3600:.3g} h")
            print(f"   K = {r.rate_random_walk:.4g} [{r.rate_random_walk_lo:.4g}, {r.rate_random_walk_hi:.4g}] SI"
                  f" = {r.rate_random_walk_datasheet:.4g} {r.rate_random_walk_unit}"
                  f"{' (upper bound)' if r.rate_random_walk_bound else ''}; fit {r.fit_rate_random_walk:.4g};"
                  f" fit rms rel. residual {r.fit_rel_rms_residual:.3f}")
            if r.warnings:
                print(f"   warnings: {r.warnings}")
        if args.no_allantools:
            continue
        import allantools

        worst = {"overlapping": 0.0, "non_overlapping": 0.0}
        t_at = 0.0
        for sensor, arr in (("gyro", gyro), ("acc", acc)):
            for k, axis in enumerate("xyz"):
                for method, fn in (("overlapping", allantools.oadev), ("non_overlapping", allantools.adev)):
                    sel = allan[(allan.sensor == sensor) & (allan.axis == axis) & (allan.method == method)]
                    t1 = time.perf_counter()
                    ta, da, _, na = fn(arr[:, k], rate=fs, data_type="freq", taus=sel.tau_s.to_numpy())
                    t_at += time.perf_counter() - t1
                    assert np.array_equal(ta, sel.tau_s.to_numpy()), "tau grids differ"
                    assert np.array_equal(na, sel.n_clusters.to_numpy()), "term counts differ"
                    worst[method] = max(worst[method], float(np.max(np.abs(sel.adev.to_numpy() / da - 1.0))))
        print(f"allantools on the same taus: max rel. diff overlapping {worst['overlapping']:.3g}, "
              f"non-overlapping {worst['non_overlapping']:.3g}; allantools time {t_at:.2f} s (without CIs)")


if __name__ == "__main__":
    main()
