#!/usr/bin/env python3
"""The cost of a re-run, in one run: full run, no-op re-run, one recording changed.

1. full: ``run_pipeline`` into a fresh output folder;
2. no-op: the same again into the same folder (nothing changed);
3. one changed: one recording's file rewritten with other content, then a run.

Prints the seconds of each and the ratios no-op / full and one-changed / full, and whether the
no-op re-run left every table identical (content digests of every table except ``runs`` and ``stage_timings``, which
keeps the history, and the per-run columns of ``recordings``: reused, processed_at, processing_s).

Data: ``--files N --hours H`` synthetic recordings at 100 Hz (a static stretch, then walking bouts
and standing, labelled as segments; every stage runs), or ``--data DIR`` an existing data folder
(copied to a scratch folder first, so that the changed recording does not touch the original).

The no-op re-run is measured twice: in this process (its modules already imported by the full run)
and as a new process, ``python -m pipeline run DATA --out OUT`` the way cron runs it (its imports
counted; against the full run of this process, which imported them once).

Targets (issue 14): no-op <= 2 % of full, byte-identical tables. Usage:
``nice python bench/rerun.py --files 4 --hours 1`` and ``nice python bench/rerun.py --data DIR``.
"""
from __future__ import annotations

import argparse
import gzip
import hashlib
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.manifest import read_manifest  # noqa: E402
from pipeline.run import run_pipeline  # noqa: E402
from pipeline.schema import PER_RUN_COLUMNS, RUN_RECORD_TABLES  # noqa: E402
from pipeline.synthetic import synthetic_session  # noqa: E402

FS_HZ = 100.0


def _plan(hours: float, rng: np.random.Generator) -> list[tuple[str, float]]:
    bouts: list[tuple[str, float]] = [("stationary", min(900.0, 0.25 * hours * 3600.0))]
    total = bouts[0][1]
    while total < hours * 3600.0 - 200.0:
        steps, stand = int(rng.integers(60, 400)), float(rng.uniform(20.0, 120.0))
        bouts += [("walking", steps), ("stationary", stand)]
        total += steps / 1.8 + stand
    return bouts


def write_recording(path: Path, hours: float, seed: int) -> pd.DataFrame:
    """One synthetic recording as CSV; returns its bouts."""
    rng = np.random.default_rng(seed)
    w = synthetic_session(_plan(hours, rng), fs_hz=FS_HZ, seed=seed)
    frame = pd.DataFrame({"t_s": w["t_s"], **{a: w["acc"][:, i] for i, a in enumerate(("ax", "ay", "az"))},
                          **{g: w["gyro"][:, i] for i, g in enumerate(("gx", "gy", "gz"))}})
    frame.round(6).to_csv(path, index=False)
    return w["bouts"]


def make_folder(folder: Path, n_files: int, hours: float) -> list[Path]:
    recs, segs, files = [], [], []
    for i in range(n_files):
        rid = f"day{i + 1:02d}"
        path = folder / f"{rid}.csv"
        bouts = write_recording(path, hours, seed=i + 1)
        files.append(path)
        recs.append({"recording_id": rid, "path": path.name, "time_column": "t_s", "time_unit": "s",
                     "acc_columns": "ax,ay,az", "acc_unit": "m/s^2", "gyro_columns": "gx,gy,gz",
                     "gyro_unit": "rad/s", "subject": f"s{i % 2 + 1}", "calibration_group": "all"})
        for j, b in enumerate(bouts.itertuples(index=False)):
            segs.append({"recording_id": rid, "segment_id": f"b{j:03d}", "start_s": b.start_s, "end_s": b.end_s,
                         "label": b.mode, "true_steps": int(b.n_steps),
                         "walked_distance_m": round(b.distance_m, 4) if b.mode == "walking" else None})
    pd.DataFrame(recs).to_csv(folder / "recordings.csv", index=False)
    pd.DataFrame(segs).astype({"true_steps": "Int64"}).to_csv(folder / "segments.csv", index=False)
    return files


def table_digests(out: Path) -> dict[str, str]:
    """A digest of every table's rows (in a fixed order), per-run columns left out."""
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    try:
        digests = {}
        for (name,) in con.execute("select table_name from information_schema.tables order by 1").fetchall():
            if name in RUN_RECORD_TABLES:  # the record of how each run went, not its results
                continue
            df = con.execute(f'select * from "{name}"').fetchdf()
            df = df.drop(columns=[c for c in PER_RUN_COLUMNS.get(name, ()) if c in df.columns])
            df = df.sort_values(list(df.columns), ignore_index=True) if len(df) else df
            digests[name] = hashlib.sha256(df.to_csv(index=False).encode()).hexdigest()
        return digests
    finally:
        con.close()


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished children (the workers), user + system."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def timed_run(data: Path, out: Path, jobs: int) -> tuple[float, float]:
    """(wall-clock s, CPU s) of one run."""
    t0, c0 = time.perf_counter(), _cpu_s()
    summary = run_pipeline(data, out, jobs=jobs, progress=False)
    seconds, cpu = time.perf_counter() - t0, _cpu_s() - c0
    if summary.n_failed or summary.broken_checks or summary.report_failures:
        raise SystemExit(f"bench: the run did not succeed: {summary}")
    return seconds, cpu


def timed_cli_run(data: Path, out: Path, jobs: int, pycache: Path) -> tuple[float, float]:
    """(wall-clock s, CPU s) of ``python -m pipeline run`` in a new process (imports included).

    Every module it imports is byte-compiled first, as an installed package's are (also where
    PYTHONDONTWRITEBYTECODE is set): an untimed run of the same command fills ``pycache``
    (PYTHONPYCACHEPREFIX) before the timed one."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(pycache)
    cmd = [sys.executable, "-m", "pipeline", "run", str(data), "--out", str(out), "--jobs", str(jobs)]
    subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, check=True)
    c0 = _cpu_s()
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"bench: the run did not succeed: {done.stderr[-2000:]}")
    return seconds, _cpu_s() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--files", type=int, default=4)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--data", type=Path, help="an existing data folder instead of synthetic recordings")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="pdr-rerun-") as tmp:
        data, out = Path(tmp) / "data", Path(tmp) / "out"
        if a.data:
            shutil.copytree(a.data, data)
            changed = data / read_manifest(data).recordings[0].path
        else:
            data.mkdir()
            changed = make_folder(data, a.files, a.hours)[0]
        n = len(read_manifest(data).recordings)
        if not changed.resolve().is_relative_to(Path(tmp).resolve()):
            raise SystemExit(f"bench: {changed} is not a copy in the scratch folder; it is not changed")
        print(f"{n} recordings ({a.data or f'{a.files} synthetic x {a.hours:g} h'}), --jobs {a.jobs}", flush=True)
        print("                     wall clock          CPU (this process and its workers)")
        full = timed_run(data, out, a.jobs)
        print(f"full run            {full[0]:8.2f} s            {full[1]:8.2f} s", flush=True)
        before = table_digests(out)
        noop = timed_run(data, out, a.jobs)
        after = table_digests(out)
        differ = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
        print(f"no-op re-run        {noop[0]:8.2f} s {noop[0] / full[0]:6.1%}    {noop[1]:8.2f} s {noop[1] / full[1]:6.1%}"
              "   (target <= 2 %)")
        print("no-op tables identical" if not differ else f"no-op tables DIFFER: {differ}", flush=True)
        cli = timed_cli_run(data, out, a.jobs, Path(tmp) / "pycache")
        print(f"no-op, new process  {cli[0]:8.2f} s {cli[0] / full[0]:6.1%}    {cli[1]:8.2f} s {cli[1] / full[1]:6.1%}"
              "   (python -m pipeline run: imports counted)", flush=True)
        after_cli = table_digests(out)
        differ = sorted(k for k in set(before) | set(after_cli) if before.get(k) != after_cli.get(k))
        print("no-op tables identical" if not differ else f"no-op tables DIFFER: {differ}", flush=True)
        if a.data:  # other content: the file's last line dropped (its header, wherever it is, stays)
            opener = gzip.open if changed.name.endswith(".gz") else open
            with opener(changed, "rb") as f:
                lines = f.read().splitlines(keepends=True)
            with opener(changed, "wb") as f:
                f.write(b"".join(lines[:-1]))
        else:
            write_recording(changed, a.hours, seed=99)
        one = timed_run(data, out, a.jobs)
    print(f"one of {n} changed  {one[0]:8.2f} s {one[0] / full[0]:6.1%}    {one[1]:8.2f} s {one[1] / full[1]:6.1%}")
    print(f"load average at the end {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")

if __name__ == "__main__":
    main()
