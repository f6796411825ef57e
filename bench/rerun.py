#!/usr/bin/env python3
"""The cost of a re-run, in one run: full run, no-op re-run, one recording changed; for the
synthetic days and the IPOL set.

Per data set:
1. full: ``run_pipeline`` into a fresh output folder;
2. no-op: the same again into the same folder (nothing changed), in this process (its modules
   already imported by the full run);
3. no-op as a new process, ``python -m pipeline run DATA --out OUT`` the way cron runs it (imports
   counted; against the full run of this process, which imported them once): answered by the quick
   check (pipeline/quick.py), and once more with ``--recheck`` (the normal no-op path); the import
   time of each from ``python -X importtime``;
4. one changed: one recording's file rewritten with other content, then a run.

Prints the seconds of each and the ratios to the full run, and whether the no-op re-runs left every
table identical (content digests of every table except ``runs`` and ``stage_timings``, which keep
the history, and the per-run columns of ``recordings``: reused, processed_at, processing_s).

Data sets (``--sets``, default both): ``synthetic``, ``--files N --hours H`` synthetic recordings at
100 Hz (a static stretch, then walking bouts and standing, labelled as segments; every stage runs);
``ipol``, the IPOL gait set of ``--shared`` (data/manifests/make_manifests.py writes its manifest).
``--data DIR`` measures an existing data folder instead. Each is copied to a scratch folder first,
so that the changed recording does not touch the original.

Targets (issue 14): no-op <= 2 % of full, byte-identical tables. Usage:
``nice python bench/rerun.py --files 4 --hours 1`` (both sets) or ``--data DIR``.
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
sys.path.insert(0, str(ROOT / "data" / "manifests"))

import make_manifests  # noqa: E402

from pipeline.manifest import read_manifest  # noqa: E402
from pipeline.parallel import stop_fork_server  # noqa: E402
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
    stop_fork_server()  # as a `pdr-batch run` process ends: its workers' CPU is counted once they are reaped
    seconds, cpu = time.perf_counter() - t0, _cpu_s() - c0
    if summary.n_failed or summary.broken_checks or summary.report_failures:
        raise SystemExit(f"bench: the run did not succeed: {summary}")
    return seconds, cpu


def _cli_env(pycache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(pycache)
    return env


def timed_cli_run(data: Path, out: Path, jobs: int, pycache: Path, *more: str) -> tuple[float, float, float]:
    """(wall-clock s, CPU s, import s) of ``python -m pipeline run`` in a new process.

    Every module it imports is byte-compiled first, as an installed package's are (also where
    PYTHONDONTWRITEBYTECODE is set): an untimed run of the same command under ``-X importtime``
    fills ``pycache`` (PYTHONPYCACHEPREFIX) before the timed one, and a third run under
    ``-X importtime`` gives the import time (the top-level imports' cumulative times)."""
    env = _cli_env(pycache)
    cmd = ["-m", "pipeline", "run", str(data), "--out", str(out), "--jobs", str(jobs), *more]
    subprocess.run([sys.executable, *cmd], cwd=ROOT, env=env, capture_output=True, check=True)
    c0 = _cpu_s()
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, *cmd], cwd=ROOT, env=env, capture_output=True, text=True)
    seconds, cpu = time.perf_counter() - t0, _cpu_s() - c0
    if done.returncode != 0:
        raise SystemExit(f"bench: the run did not succeed: {done.stderr[-2000:]}")
    imports = subprocess.run([sys.executable, "-X", "importtime", *cmd], cwd=ROOT, env=env, capture_output=True,
                             text=True, check=True)
    return seconds, cpu, import_seconds(imports.stderr)


def import_seconds(importtime: str) -> float:
    """The seconds spent importing, from ``python -X importtime``'s report (the cumulative
    microseconds of the top-level imports)."""
    total = 0
    for line in importtime.splitlines():
        if line.startswith("import time:") and "|" in line:
            _, cumulative, name = line.split("|", 2)
            if cumulative.strip().isdigit() and not name[1:].startswith(" "):
                total += int(cumulative)
    return total / 1e6


def _ratio(part: tuple, full: tuple) -> str:
    return f"{part[0]:8.2f} s {part[0] / full[0]:6.1%}    {part[1]:8.2f} s {part[1] / full[1]:6.1%}"


def measure(data: Path, scratch: Path, jobs: int, change) -> dict:
    """The full, no-op and one-changed runs of one data folder (copied already into ``scratch``);
    ``change(path)`` rewrites the recording file ``path`` with other content."""
    out = scratch / "out"
    changed = data / read_manifest(data).recordings[0].path
    n = len(read_manifest(data).recordings)
    if not changed.resolve().is_relative_to(scratch.resolve()):
        raise SystemExit(f"bench: {changed} is not a copy in the scratch folder; it is not changed")
    print(f"{n} recordings ({data}), --jobs {jobs}", flush=True)
    print("                             wall clock          CPU (this process and its workers)")
    r: dict = {"n": n}
    r["full"] = full = timed_run(data, out, jobs)
    print(f"full run                    {full[0]:8.2f} s            {full[1]:8.2f} s", flush=True)
    before = table_digests(out)
    r["noop"] = timed_run(data, out, jobs)
    r["identical"] = [table_digests(out) == before]
    print(f"no-op, this process         {_ratio(r['noop'], full)}   (target <= 2 %)", flush=True)
    pycache = scratch / "pycache"
    r["recheck"] = timed_cli_run(data, out, jobs, pycache, "--recheck")
    r["identical"].append(table_digests(out) == before)
    print(f"no-op, new process --recheck{_ratio(r['recheck'], full)}   imports {r['recheck'][2]:.2f} s", flush=True)
    r["quick"] = timed_cli_run(data, out, jobs, pycache)
    r["identical"].append(table_digests(out) == before)
    print(f"no-op, new process (quick)  {_ratio(r['quick'], full)}   imports {r['quick'][2]:.3f} s  (target <= 2 %)",
          flush=True)
    print("no-op tables identical" if all(r["identical"]) else f"no-op tables DIFFER: {r['identical']}", flush=True)
    change(changed)
    r["one"] = timed_run(data, out, jobs)
    print(f"one of {n} changed{' ' * max(1, 10 - len(str(n)))}{_ratio(r['one'], full)}", flush=True)
    return r


def _drop_last_line(path: Path) -> None:
    """Other content: the file's last line dropped (its header, wherever it is, stays)."""
    opener = gzip.open if path.name.endswith(".gz") else open
    with opener(path, "rb") as f:
        lines = f.read().splitlines(keepends=True)
    with opener(path, "wb") as f:
        f.write(b"".join(lines[:-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--files", type=int, default=4)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--sets", nargs="+", choices=("synthetic", "ipol"), default=["synthetic", "ipol"])
    ap.add_argument("--shared", type=Path, default=Path(os.environ.get("PDR_SHARED_DATA", ROOT.parent / "shared" / "data")),
                    help="the real data sets (for ipol)")
    ap.add_argument("--data", type=Path, help="an existing data folder instead of --sets")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()

    results = {}
    with tempfile.TemporaryDirectory(prefix="pdr-rerun-") as tmp:
        sets = [str(a.data)] if a.data else a.sets
        for name in sets:
            scratch = Path(tmp) / f"set{len(results)}"
            data = scratch / "data"
            scratch.mkdir()
            if name == "synthetic":
                data.mkdir()
                make_folder(data, a.files, a.hours)
                label = f"{a.files} synthetic x {a.hours:g} h"

                def change(path: Path) -> None:
                    write_recording(path, a.hours, seed=99)
            else:
                if name == "ipol":
                    if not (a.shared / "ipol-gait").is_dir():
                        print(f"ipol: skipped, {a.shared / 'ipol-gait'} not found")
                        continue
                    make_manifests.main([str(scratch / "manifests"), "--shared", str(a.shared), "--sets", "ipol"])
                    source, label = scratch / "manifests" / "ipol", "IPOL"
                else:
                    source, label = Path(name), name
                shutil.copytree(source, data)  # links followed: the recordings are copies
                change = _drop_last_line
            results[label] = measure(data, scratch, a.jobs, change)
            print(flush=True)
    print("| data | full run (wall / CPU) | no-op, this process | no-op, new process (quick) | "
          "no-op, new process --recheck | one changed | tables identical |")
    print("|---|---|---|---|---|---|---|")
    for label, r in results.items():
        f = r["full"]

        def pct(x: tuple, f: tuple = f) -> str:
            return f"{x[0] / f[0]:.1%} / {x[1] / f[1]:.1%}"

        print(f"| {label} ({r['n']} recordings) | {f[0]:.2f} s / {f[1]:.2f} s | {pct(r['noop'])} | {pct(r['quick'])} "
              f"({r['quick'][0]:.2f} s, imports {r['quick'][2]:.3f} s) | {pct(r['recheck'])} (imports {r['recheck'][2]:.2f} s) "
              f"| {pct(r['one'])} | {'yes' if all(r['identical']) else 'NO'} |")
    print(f"load average at the end {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
