#!/usr/bin/env python3
"""Build the bundled sample data folder ``data/sample`` (committed; re-run to refresh it).

Contents, with their sources:

- ``oxford/``: three phone walks of the Oxford step-counter data set (CC BY 4.0, Salvi, Velardo,
  Brynes, University of Oxford; github.com/Oxford-step-counter/DataSet), accelerometer files as
  published, true steps recounted from the foot pads, the foot-pad events as ``events.csv`` rows;
- ``st-har/``: three recordings per class of the STMicroelectronics HAR data set (BSD-3-Clause,
  github.com/STMicroelectronics/stm32ai-wiki, AI_resources/HAR/dataset);
- ``synthetic/``: synthetic trunk-IMU walks with known step times and lengths, two runs, one
  unlabelled session of standing, walking and running (its truth in ``sessions/*_bouts.csv``)
  (``pipeline.synthetic.write_walks_folder``) and a synthetic 20-minute static IMU log with known
  white noise and random walk, quantised to integer counts like a real sensor.

Only the CC BY 4.0 and BSD-3 sets may be copied (see ../shared/data/README.md); the others are
not. Usage: ``python data/make_sample.py [--shared ../shared/data]``.
"""
from __future__ import annotations

import argparse
import csv
import gzip
import shutil
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE / "manifests"))

from make_manifests import oxford_step_times  # noqa: E402  (one recount of the foot pads for both scripts)

OXFORD_WALKS = ("Nexus_Jamie_Hard_InHand_1", "Nexus_Jamie_Hard_InHand_2", "Samsung_Jamie_Hard_InHand_1")
ST_HAR = {"stationary": (1, 2, 3), "walking": (1, 2, 3), "running": (1, 2, 3)}
HEADER = ["recording_id", "path", "delimiter", "skip_rows", "has_header", "time_column", "time_unit",
          "sample_rate_hz", "acc_columns", "acc_unit", "gyro_columns", "gyro_unit", "subject", "placement",
          "activity", "walked_distance_m", "true_steps", "calibration_group", "split", "purpose"]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def static_log(path: Path, seed: int = 11, fs: float = 50.0, minutes: float = 20.0) -> None:
    """A static 6-axis log: white noise + bias random walk; gyro in deg/s (0.1 mdps resolution), acc in mg counts."""
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * fs)
    arw = np.radians(0.3) / 60.0 * np.sqrt(fs)          # 0.3 °/√h as a per-sample std, rad/s
    rrw = np.radians(10.0) / 3600.0 / np.sqrt(fs)       # random-walk increments, rad/s per sample
    gyro = rng.normal(0, arw, (n, 3)) + np.cumsum(rng.normal(0, rrw, (n, 3)), axis=0) + np.radians([0.2, -0.1, 0.05])
    acc = rng.normal(0, 0.004 * np.sqrt(fs / 50.0), (n, 3)) + np.array([0.0, 0.0, 1.0])  # g
    with gzip.open(path, "wt", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["sample", "gx_dps", "gy_dps", "gz_dps", "ax_mg", "ay_mg", "az_mg"])
        g = np.degrees(gyro)
        a = np.round(acc * 1000).astype(int)
        for i in range(n):
            w.writerow([i, *(f"{v:.4f}" for v in g[i]), *a[i]])


def main(argv=None) -> int:
    from pipeline.synthetic import write_walks_folder

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--out", type=Path, default=HERE / "sample")
    args = parser.parse_args(argv)
    out: Path = args.out
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    recs, segs, events = [], [], []

    ox = args.shared / "oxford-step-counter" / "walks"
    for walk in OXFORD_WALKS:
        dst = out / "oxford" / walk
        dst.mkdir(parents=True)
        shutil.copyfile(ox / walk / "accelerometer.csv.gz", dst / "accelerometer.csv.gz")
        t_steps = oxford_step_times(ox / walk / "stepcounter.csv")
        recs.append({"recording_id": f"oxford_{walk}", "path": f"oxford/{walk}/accelerometer.csv.gz",
                     "delimiter": "comma", "has_header": "no", "time_column": "0", "time_unit": "ns",
                     "acc_columns": "2,3,4", "acc_unit": "m/s^2", "subject": "Jamie", "placement": "InHand",
                     "activity": "walking", "true_steps": len(t_steps), "purpose": "walk"})
        events += [{"recording_id": f"oxford_{walk}", "t_s": f"{t:.9f}", "kind": "step"} for t in t_steps]

    har = args.shared / "st-har" / "dataset"
    for cls, numbers in ST_HAR.items():
        for k in numbers:
            name = f"{cls}_{k:02d}_26Hz_4g_mg.csv"
            (out / "st-har").mkdir(exist_ok=True)
            shutil.copyfile(har / cls / name, out / "st-har" / name)
            recs.append({"recording_id": f"sthar_{cls}_{k:02d}", "path": f"st-har/{name}", "delimiter": "comma",
                         "has_header": "no", "sample_rate_hz": 26, "acc_columns": "0,1,2", "acc_unit": "mg",
                         "activity": cls})
    shutil.copyfile(har / "LICENSE", out / "st-har" / "LICENSE")

    syn = out / "synthetic"
    write_walks_folder(syn, n_walks=6, seed=7, n_subjects=2, n_runs=2, n_sessions=1)
    for r in _rows(syn / "recordings.csv"):
        r["path"] = f"synthetic/{r['path']}"
        recs.append(r)
    segs += _rows(syn / "segments.csv")
    events += _rows(syn / "events.csv")
    for name in ("recordings.csv", "segments.csv", "events.csv"):
        (syn / name).unlink()
    static_log(syn / "static_imu_50Hz.csv.gz")
    recs.append({"recording_id": "synthetic_static_imu", "path": "synthetic/static_imu_50Hz.csv.gz",
                 "delimiter": "comma", "has_header": "yes", "time_column": "sample", "time_unit": "samples",
                 "sample_rate_hz": 50, "acc_columns": "ax_mg,ay_mg,az_mg", "acc_unit": "mg",
                 "gyro_columns": "gx_dps,gy_dps,gz_dps", "gyro_unit": "deg/s", "placement": "bench",
                 "activity": "stationary", "purpose": "static"})

    with open(out / "recordings.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=HEADER, extrasaction="ignore")
        w.writeheader()
        w.writerows(recs)
    with open(out / "segments.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["recording_id", "segment_id", "start_s", "end_s", "label",
                                           "walked_distance_m", "true_steps", "returns_to_start"],
                           extrasaction="ignore")
        w.writeheader()
        w.writerows(segs)
    with open(out / "events.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["recording_id", "t_s", "kind"], extrasaction="ignore")
        w.writeheader()
        w.writerows(events)
    (out / "ATTRIBUTION.md").write_text(ATTRIBUTION)
    print(f"wrote {out}: {len(recs)} recordings")
    return 0


ATTRIBUTION = """# Sample data: sources and licences

- `oxford/`: accelerometer recordings from the Oxford Step Counter data set, folder
  `optimisation/`, by Dario Salvi, Carmelo Velardo, Jamieson Brynes (University of Oxford),
  github.com/Oxford-step-counter/DataSet, licensed under the Creative Commons Attribution 4.0
  International licence (CC BY 4.0, https://creativecommons.org/licenses/by/4.0/). Files copied
  unchanged; `events.csv` and `true_steps` were derived from the published `stepcounter.csv`
  foot-pad logs (0→1 transitions of either foot).
- `st-har/`: nine recordings of the STMicroelectronics "Human activities dataset" (educational),
  github.com/STMicroelectronics/stm32ai-wiki, folder `AI_resources/HAR/dataset`, commit
  5ed628af9aa8c884bdf7086bf0b947e76355f83d, BSD 3-Clause licence (`st-har/LICENSE`). Files copied
  unchanged.
- `synthetic/`: generated by `python data/make_sample.py` (pdr-batch, MIT licence).
"""

if __name__ == "__main__":
    raise SystemExit(main())
