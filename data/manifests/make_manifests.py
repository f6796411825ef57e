#!/usr/bin/env python3
"""Write pdr-batch data folders (manifests) for the real recordings in ../shared/data.

The raw files are not copied: each data folder gets a symbolic link ``raw`` to the read-only set,
and the manifest's paths go through it (``raw/walks/.../accelerometer.csv.gz``). Ground truth is
taken from the sets' own annotation files:

- oxford-step-counter: true steps = 0→1 transitions of either foot pad in stepcounter.csv (this
  recount gives exactly the totals of stats.csv); the transitions become events.csv.
- ipol-gait: the trial segment between the TrialBoundaries packets (20 m walked, out 10 m, U-turn,
  back 10 m) with true steps = number of footsteps starting inside it, stationary segments
  before it and after the last annotated footstep (some trials annotate footsteps after the trial
  end, walking off: that stretch is left unlabelled, neither walking of the 20 m nor standing),
  and the heel strikes (the footsteps' ends, packet / 100 Hz: a footstep is a swing, toe-off to
  heel strike) as events, the contacts of every set's events; the trial returns to its start
  (``returns_to_start`` yes: its PDR closure is an error). Calibration groups per subject (default) or one
  group for all (``--ipol-group all``).
- st-har: one recording per file, activity = the class folder; no subject ids.
- adis16405-static: the two static logs, purpose = static.
- mobgap-lab: already a data folder; its manifests are copied and ``raw`` links to its raw/.
- trundlewheel: the publisher's conditioned export (semicolon separated, time in ms), read with the
  with-gravity columns ``m_accG_*`` and the rotation rate (deg/s); the walk is cut into 50 m
  segments at the trundle wheel's metre ticks (the time its ``distance`` column reaches 0, 50,
  100, … m), which do not return to their start (``returns_to_start`` no: no closure error).
  Their ``true_steps`` is the PHONE PEDOMETER's count over the piece (its cumulative
  ``steps`` column, rounded), not ground truth: the segment_id says so (``pedometer_…``).

Usage::

    python data/manifests/make_manifests.py reports/manifests            # all sets
    python data/manifests/make_manifests.py reports/manifests --sets ipol --ipol-group all
    pdr-batch run reports/manifests/ipol --out reports/ipol
"""
from __future__ import annotations

import argparse
import csv
import json
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SHARED = ROOT.parent / "shared" / "data"
FS_IPOL = 100.0


def _link(folder: Path, target: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    link = folder / "raw"
    if link.is_symlink() or link.exists():
        link.unlink()
    os.symlink(target.resolve(), link, target_is_directory=True)


def _write(path: Path, header: list[str], rows: list[dict]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=header, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)


REC_HEADER = ["recording_id", "path", "delimiter", "skip_rows", "has_header", "time_column", "time_unit",
              "sample_rate_hz", "acc_columns", "acc_unit", "gyro_columns", "gyro_unit", "subject", "placement",
              "activity", "walked_distance_m", "true_steps", "calibration_group", "split", "purpose",
              "returns_to_start"]
SEG_HEADER = ["recording_id", "segment_id", "start_s", "end_s", "label", "walked_distance_m", "true_steps",
              "returns_to_start"]
EV_HEADER = ["recording_id", "t_s", "kind"]


def oxford_step_times(stepcounter: Path) -> list[float]:
    """Step times (s) of an Oxford walk: 0→1 transitions of either foot pad in stepcounter.csv.

    Both feet can switch on in one row; each transition counts.
    """
    t_steps: list[float] = []
    prev = None
    with open(stepcounter) as fh:
        for line in csv.reader(fh):
            t, left, right = int(line[0]), int(line[1]), int(line[2])
            if prev is not None:
                n = int(prev[0] == 0 and left == 1) + int(prev[1] == 0 and right == 1)
                t_steps += [t * 1e-9] * n
            prev = (left, right)
    return t_steps


def oxford(shared: Path, out: Path) -> int:
    src = shared / "oxford-step-counter"
    _link(out, src)
    stats = {}
    with open(src / "stats.csv") as fh:
        for row in csv.reader(fh, skipinitialspace=True):
            if row and not row[0].startswith("#"):
                stats[row[0].strip()] = [c.strip() for c in row]
    recs, events = [], []
    for walk in sorted((src / "walks").iterdir()):
        if not (walk / "accelerometer.csv.gz").exists():
            continue
        rid = walk.name
        t_steps = oxford_step_times(walk / "stepcounter.csv")
        user, phone, position = (stats.get(rid, [rid, "", "", ""]) + ["", "", ""])[1:4]
        recs.append({"recording_id": rid, "path": f"raw/walks/{rid}/accelerometer.csv.gz", "delimiter": "comma",
                     "has_header": "no", "time_column": "0", "time_unit": "ns", "acc_columns": "2,3,4",
                     "acc_unit": "m/s^2", "subject": user, "placement": position, "activity": "walking",
                     "true_steps": len(t_steps), "purpose": "walk"})
        events += [{"recording_id": rid, "t_s": f"{t:.9f}", "kind": "step"} for t in t_steps]
    _write(out / "recordings.csv", REC_HEADER, recs)
    _write(out / "events.csv", EV_HEADER, events)
    return len(recs)


def _packet_range(path: Path) -> tuple[float, float]:
    first = last = None
    with open(path) as fh:
        fh.readline()
        fh.readline()
        for line in fh:
            if line.strip():
                value = float(line.split("\t", 1)[0])
                first = value if first is None else first
                last = value
    return first, last


def ipol(shared: Path, out: Path, group: str = "subject") -> int:
    src = shared / "ipol-gait"
    _link(out, src)
    recs, segs, events = [], [], []
    for meta_path in sorted((src / "GaitData").glob("*.json"), key=lambda p: [int(x) for x in p.stem.split("-")]):
        raw = meta_path.with_name(meta_path.stem + "_lb.txt")
        if not raw.exists():
            continue
        meta = json.loads(meta_path.read_text())
        rid = f"ipol_{meta_path.stem}"
        start, end = meta["TrialBoundaries"]
        foot = meta["LeftFootEvents"] + meta["RightFootEvents"]
        first, last = _packet_range(raw)
        recs.append({"recording_id": rid, "path": f"raw/GaitData/{raw.name}", "delimiter": "tab", "skip_rows": 1,
                     "has_header": "yes", "time_column": "PacketCounter", "time_unit": "samples",
                     "sample_rate_hz": FS_IPOL, "acc_columns": "Acc_X,Acc_Y,Acc_Z", "acc_unit": "m/s^2",
                     "gyro_columns": "Gyr_X,Gyr_Y,Gyr_Z", "gyro_unit": "rad/s", "subject": f"S{meta['Subject']:02d}",
                     "placement": "lower_back", "activity": "",
                     "calibration_group": f"S{meta['Subject']:02d}" if group == "subject" else "all",
                     "purpose": "walk"})
        # Packets -> seconds on the recording's clock (PacketCounter / 100 Hz), as ingest does.
        if start > first:
            segs.append({"recording_id": rid, "segment_id": "stand_before", "start_s": first / FS_IPOL,
                         "end_s": start / FS_IPOL, "label": "stationary"})
        segs.append({"recording_id": rid, "segment_id": "trial", "start_s": start / FS_IPOL, "end_s": end / FS_IPOL,
                     "label": "walking", "walked_distance_m": 20,
                     "returns_to_start": "yes",  # out 10 m, U-turn, back 10 m to the start
                     # some trials annotate footsteps after the trial end (walking off): only the
                     # steps that start inside the boundaries belong to the 20 m
                     "true_steps": sum(1 for e in foot if start <= e[0] < end)})
        # walking off: footsteps annotated after the trial end are no standing (newuser6 M4: 36 of 166
        # "stationary" training windows held them)
        still_from = max([end] + [e[1] for e in foot if e[0] >= end])
        if last > still_from:
            segs.append({"recording_id": rid, "segment_id": "stand_after", "start_s": still_from / FS_IPOL,
                         "end_s": (last + 1) / FS_IPOL, "label": "stationary"})
        # the contacts (heel strikes, the footsteps' ends), as bench/walkdata.py and the README say
        # (newuser6 M1: the starts, toe-offs, read precision and recall 1.9 points high)
        events += [{"recording_id": rid, "t_s": f"{e[1] / FS_IPOL:.2f}", "kind": "step"} for e in sorted(foot)]
    _write(out / "recordings.csv", REC_HEADER, recs)
    _write(out / "segments.csv", SEG_HEADER, segs)
    _write(out / "events.csv", EV_HEADER, events)
    return len(recs)


def st_har(shared: Path, out: Path) -> int:
    src = shared / "st-har"
    _link(out, src)
    recs = []
    for cls_dir in sorted((src / "dataset").iterdir()):
        if not cls_dir.is_dir():
            continue
        for f in sorted(cls_dir.glob("*.csv")):
            recs.append({"recording_id": f"sthar_{f.stem}", "path": f"raw/dataset/{cls_dir.name}/{f.name}",
                         "delimiter": "comma", "has_header": "no", "sample_rate_hz": 26, "acc_columns": "0,1,2",
                         "acc_unit": "mg", "activity": cls_dir.name})
    _write(out / "recordings.csv", REC_HEADER, recs)
    return len(recs)


def adis(shared: Path, out: Path) -> int:
    src = shared / "adis16405-static"
    _link(out, src)
    recs = []
    for f in sorted(src.glob("adis_16405_imu*_100Hz.csv.gz")):
        recs.append({"recording_id": f.name.split("_100Hz")[0], "path": f"raw/{f.name}", "delimiter": "comma",
                     "has_header": "yes", "time_column": "sample", "time_unit": "samples", "sample_rate_hz": 100,
                     "acc_columns": "acc_x_g,acc_y_g,acc_z_g", "acc_unit": "g",
                     "gyro_columns": "gyro_x_dps,gyro_y_dps,gyro_z_dps", "gyro_unit": "deg/s",
                     "placement": "bench", "activity": "stationary", "purpose": "static"})
    _write(out / "recordings.csv", REC_HEADER, recs)
    return len(recs)


def mobgap_lab(shared: Path, out: Path) -> int:
    """The mobgap-lab set is a data folder already: copy its three manifests, link raw/."""
    src = shared / "mobgap-lab"
    _link(out, src / "raw")
    n = 0
    for name in ("recordings.csv", "segments.csv", "events.csv"):
        text = (src / name).read_text()
        (out / name).write_text(text)
        if name == "recordings.csv":
            n = sum(1 for line in csv.reader(text.splitlines()[1:]) if line)
    return n


TRUNDLE_FILE = "fast_speed_2_conditioned_2.csv"
TRUNDLE_PIECE_M = 50.0  # m, length of a distance segment


def trundle_pieces(time_s: list[float], distance_m: list[float], steps: list[float],
                   piece_m: float = TRUNDLE_PIECE_M) -> list[dict]:
    """50 m pieces of a trundle-wheel walk, cut at the wheel's metre ticks.

    Parameters
    ----------
    time_s : sample times, s (increasing)
    distance_m : the wheel's cumulative metres at those times (non-decreasing; linear between ticks)
    steps : the phone pedometer's cumulative step count at those times
    piece_m : piece length, m

    Returns
    -------
    one dict per whole piece: segment_id, start_s, end_s (times at which the wheel reads
    k·piece_m and (k+1)·piece_m, s), walked_distance_m, true_steps (the pedometer's count over the
    piece, rounded; not ground truth)
    """
    import numpy as np

    t, d, st = (np.asarray(v, float) for v in (time_s, distance_m, steps))
    # first time the wheel reaches each mark (d is flat before the first tick)
    marks = np.arange(0.0, d[-1] + 1e-9, piece_m)
    i_at = np.searchsorted(d, marks, side="left")
    rows = []
    for k in range(marks.size - 1):
        i0, i1 = int(i_at[k]), int(i_at[k + 1])
        if i1 >= d.size:
            break
        t0 = float(np.interp(marks[k], d[i0 - 1:i0 + 1], t[i0 - 1:i0 + 1])) if i0 > 0 else float(t[0])
        t1 = float(np.interp(marks[k + 1], d[i1 - 1:i1 + 1], t[i1 - 1:i1 + 1]))
        n = float(np.interp(t1, t, st) - np.interp(t0, t, st))
        rows.append({"segment_id": f"pedometer_m{int(marks[k]):04d}-{int(marks[k + 1]):04d}",
                     "start_s": f"{t0:.3f}", "end_s": f"{t1:.3f}", "label": "walking",
                     "walked_distance_m": piece_m, "true_steps": int(round(n)),
                     "returns_to_start": "no"})
    return rows


def trundlewheel(shared: Path, out: Path) -> int:
    src = shared / "trundlewheel"
    _link(out, src)
    time_s, dist, steps = [], [], []
    with open(src / TRUNDLE_FILE) as fh:
        rd = csv.DictReader(fh, delimiter=";")
        for row in rd:
            time_s.append(float(row["time"]) * 1e-3)
            dist.append(float(row["distance"]))
            steps.append(float(row["steps"]))
    rid = "trundle_fast_speed_2"
    segs = [{"recording_id": rid, **r} for r in trundle_pieces(time_s, dist, steps)]
    recs = [{"recording_id": rid, "path": f"raw/{TRUNDLE_FILE}", "delimiter": "semicolon", "has_header": "yes",
             "time_column": "time", "time_unit": "ms", "acc_columns": "m_accG_x,m_accG_y,m_accG_z",
             "acc_unit": "m/s^2", "gyro_columns": "m_rotTate_beta,m_rotTate_gamma,m_rotTate_alpha",
             "gyro_unit": "deg/s", "subject": "trundle", "placement": "", "activity": "",
             "calibration_group": "trundlewheel", "purpose": "walk", "returns_to_start": "no",
             "notes": "trundlewheel fast walk (conditioned export); segments pedometer_*: 50 m by the wheel, "
                      "true_steps = the phone pedometer's count, not ground truth"}]
    _write(out / "recordings.csv", REC_HEADER + ["notes"], recs)
    _write(out / "segments.csv", SEG_HEADER, segs)
    return len(recs)


SETS = {"oxford": oxford, "ipol": ipol, "st-har": st_har, "adis": adis, "mobgap-lab": mobgap_lab,
        "trundlewheel": trundlewheel}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="parent folder for the data folders (one per set)")
    parser.add_argument("--shared", type=Path, default=DEFAULT_SHARED, help="the shared data folder")
    parser.add_argument("--sets", nargs="+", default=list(SETS), choices=list(SETS))
    parser.add_argument("--ipol-group", choices=("subject", "all"), default="subject",
                        help="calibration groups for IPOL: one per subject, or one for all")
    args = parser.parse_args(argv)
    if not args.shared.is_dir():
        parser.error(f"shared data folder {args.shared} not found")
    for name in args.sets:
        folder = args.out / name
        n = ipol(args.shared, folder, args.ipol_group) if name == "ipol" else SETS[name](args.shared, folder)
        print(f"{folder}: {n} recordings")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
