#!/usr/bin/env python3
"""A full `pdr-batch run` against DuckDB's bare CSV -> Parquet copy of the same files, in one run.

Writes N recordings of ``--hours`` hours each at 100 Hz (t_s, ax..az m/s², gx..gz rad/s): a long
static stretch (the device on a table, for the Allan analysis), then walking bouts of 60–400
steps separated by standing (:func:`pipeline.synthetic.synthetic_session`), with the bouts as
labelled segments (walking ones with their walked distance) and two subjects, so that every stage
runs: ingest, preprocess, steps, headings, window features, Allan and error models on the static
stretch, classification, the SQL stages, the simulation and the reports. Then, interleaved and
``--repeat`` times in this process,

- baseline: ``COPY (SELECT * FROM read_csv(f)) TO 'x.parquet' (FORMAT parquet)`` of every file
  (DuckDB's own thread count);
- ours: ``run_pipeline`` (``pdr-batch run``) into a fresh output folder, ``--jobs`` workers,
  once with everything computed (a first run) and once with the simulation's tables taken from a
  shared cache (``PDR_BATCH_SIMULATE_CACHE``; what every later run into any OUT costs: the
  simulation depends on ``[simulate]`` and the code only);

and prints the best of each, the ratios ours / baseline (also less the noise-budget Monte Carlo,
the other stage whose cost does not grow with the data), samples/s per core and the time per
stage from the run's ``stage_timings`` table. ``--compare-jobs`` also times ``--jobs 1`` against
``--jobs 2`` on the same data with the simulation cached (``uptime``'s load average beside it:
the cores may be shared).

Targets (issue 15): ours <= 3x baseline on 4 h of data; --jobs 2 >= 1.7x faster than --jobs 1 on
8 recordings. Usage: ``nice python bench/run.py --files 4`` and
``nice python bench/run.py --files 8 --compare-jobs``.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.parallel import stop_fork_server  # noqa: E402
from pipeline.run import run_pipeline  # noqa: E402
from pipeline.synthetic import synthetic_session  # noqa: E402

FS_HZ = 100.0


def day_plan(hours: float, rng: np.random.Generator, static_s: float = 900.0) -> list[tuple[str, float]]:
    """Bouts of one recording: a static stretch (s), then walking bouts (steps) and standing (s)."""
    bouts: list[tuple[str, float]] = [("stationary", min(static_s, 0.25 * hours * 3600.0))]
    total = bouts[0][1]
    while total < hours * 3600.0 - 200.0:
        steps = int(rng.integers(60, 400))
        stand = float(rng.uniform(20.0, 120.0))
        bouts += [("walking", steps), ("stationary", stand)]
        total += steps / 1.8 + stand
    return bouts


def write_recording(path: Path, hours: float, seed: int) -> tuple[int, pd.DataFrame]:
    """Write one recording as CSV; returns its sample count and its bouts (mode, start_s, end_s, …)."""
    rng = np.random.default_rng(seed)
    w = synthetic_session(day_plan(hours, rng), fs_hz=FS_HZ, seed=seed,
                          tilt_rad=(float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.2, 0.2))))
    frame = pd.DataFrame({"t_s": w["t_s"], "ax": w["acc"][:, 0], "ay": w["acc"][:, 1], "az": w["acc"][:, 2],
                          "gx": w["gyro"][:, 0], "gy": w["gyro"][:, 1], "gz": w["gyro"][:, 2]})
    con = duckdb.connect()
    con.execute("set enable_progress_bar = false")
    con.register("frame", frame)
    cols = ", ".join(f"round({c}, 6) as {c}" for c in frame.columns)
    con.execute(f"copy (select {cols} from frame) to '{path}' (header, delimiter ',')").fetchall()
    con.close()
    return len(frame), w["bouts"]


def make_folder(folder: Path, n_files: int, hours: float, seed: int = 1) -> int:
    """A data folder of ``n_files`` recordings with manifest and segments; returns the sample count."""
    (folder / "imu").mkdir(parents=True, exist_ok=True)
    recs, segs, total = [], [], 0
    for i in range(n_files):
        rid = f"day{i + 1:02d}"
        n, bouts = write_recording(folder / "imu" / f"{rid}.csv", hours, seed + i)
        total += n
        subject = f"s{i % 2 + 1}"
        recs.append({"recording_id": rid, "path": f"imu/{rid}.csv", "time_column": "t_s", "time_unit": "s",
                     "acc_columns": "ax,ay,az", "acc_unit": "m/s^2", "gyro_columns": "gx,gy,gz",
                     "gyro_unit": "rad/s", "subject": subject, "placement": "lower_back",
                     "calibration_group": "all"})
        for j, b in enumerate(bouts.itertuples(index=False)):
            segs.append({"recording_id": rid, "segment_id": f"b{j:03d}", "start_s": b.start_s, "end_s": b.end_s,
                         "label": b.mode, "walked_distance_m": round(b.distance_m, 4) if b.mode == "walking" else None,
                         "true_steps": int(b.n_steps)})
    pd.DataFrame(recs).to_csv(folder / "recordings.csv", index=False)
    segments = pd.DataFrame(segs)
    segments["true_steps"] = segments["true_steps"].astype("Int64")
    segments.to_csv(folder / "segments.csv", index=False)
    return total


def cpu_s() -> float:
    """CPU seconds (user + system) of this process and of its children that have ended."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


#: CPU seconds of the last bare_copy / full_run (the cores are shared: CPU time is steadier than
#: wall time under load, though contention still inflates it).
LAST_CPU_S: dict[str, float] = {}


def bare_copy(files: list[Path], scratch: Path) -> float:
    """Seconds for DuckDB's bare CSV -> Parquet copy of every file."""
    con = duckdb.connect()
    t0, c0 = time.perf_counter(), cpu_s()
    for f in files:
        con.execute(f"copy (select * from read_csv('{f}')) to '{scratch / 'bare.parquet'}' (format parquet)").fetchall()
    seconds = time.perf_counter() - t0
    LAST_CPU_S["base"] = cpu_s() - c0
    con.close()
    return seconds


def full_run(data: Path, out: Path, jobs: int, simulate_cache: Path | None = None) -> tuple[float, pd.DataFrame]:
    """Seconds for a full `pdr-batch run` into a fresh OUT, and the run's stage_timings.

    ``simulate_cache``: the simulation's tables are taken from this shared cache folder
    (``PDR_BATCH_SIMULATE_CACHE``) instead of being computed for the fresh OUT. The recordings'
    noise budgets kept there by an earlier run are removed first: they depend on the recordings'
    noise terms, so every timed run computes its own (kept, a run after another over the same data
    skipped their Monte Carlo: the --jobs 2 run of --compare-jobs did, after the --jobs 1 run)."""
    shutil.rmtree(out, ignore_errors=True)
    if simulate_cache is not None:
        shutil.rmtree(simulate_cache / "noise_budget", ignore_errors=True)
    old = os.environ.pop("PDR_BATCH_SIMULATE_CACHE", None)
    if simulate_cache is not None:
        os.environ["PDR_BATCH_SIMULATE_CACHE"] = str(simulate_cache)
    try:
        t0, c0 = time.perf_counter(), cpu_s()
        summary = run_pipeline(data, out, jobs=jobs, progress=False)
        stop_fork_server()  # as a `pdr-batch run` process ends; its workers' CPU is counted once it is reaped
        seconds = time.perf_counter() - t0
        LAST_CPU_S["run"] = cpu_s() - c0
    finally:
        os.environ.pop("PDR_BATCH_SIMULATE_CACHE", None)
        if old is not None:
            os.environ["PDR_BATCH_SIMULATE_CACHE"] = old
    if summary.n_failed:
        raise SystemExit(f"bench: {summary.n_failed} recordings failed: {summary.failures}")
    con = duckdb.connect(str(out / "results.duckdb"), read_only=True)
    timings = con.execute("select * from stage_timings").fetchdf()
    con.close()
    return seconds, timings


#: Stages whose cost does not grow with the data: the sensor-grade simulation (a set stage that
#: needs no recording, cached by [simulate] and the code) and the PDR noise budget's Monte Carlo
#: of each static stretch (a fixed number of simulated walks per static recording).
FIXED_COST = (("set", "simulate"), ("set", "simulate (worker)"), ("recording", "noise_budget"))


def fixed_cost_s(timings: pd.DataFrame, workers: int) -> float:
    """Wall seconds of the FIXED_COST stages, the per-recording ones divided among ``workers``
    (an estimate: they ran beside other recordings' stages)."""
    total = 0.0
    for phase, stage in FIXED_COST:
        sec = float(timings.loc[(timings["phase"] == phase) & (timings["stage"] == stage), "seconds"].sum())
        total += sec / workers if phase == "recording" else sec
    return total


def stage_summary(timings: pd.DataFrame) -> pd.DataFrame:
    """Seconds per stage (summed over recordings) and their share of the summed stage time."""
    g = timings.groupby(["phase", "stage"], sort=False)["seconds"].agg(["sum", "count"]).reset_index()
    g["share"] = g["sum"] / g["sum"].sum()
    return g.sort_values("sum", ascending=False)


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f}"


def report_ratio(args, best: dict[str, float], b: float, n_samples: int, cores: int, fixed: float,
                 best_timings: pd.DataFrame) -> None:
    """Print the best times, the ratios to the bare copy and the time per stage."""
    print(f"best of {args.repeat}: baseline COPY {b:.2f} s ({n_samples / b:,.0f} samples/s)")
    print(f"  full run, everything computed:            {best['cold']:7.2f} s  ratio {best['cold'] / b:6.2f} (target <= 3); "
          f"{n_samples / best['cold'] / cores:,.0f} samples/s per core ({cores} cores)")
    print(f"  simulation cached (a re-run's set stage):  {best['warm']:7.2f} s  ratio {best['warm'] / b:6.2f}")
    rest = best["warm"] - fixed
    print(f"  ... less the noise-budget Monte Carlo (est. {fixed:.2f} s of fixed cost): {rest:7.2f} s  "
          f"ratio {rest / b:6.2f} (the part that grows with the data)")
    summary = stage_summary(best_timings)
    print("time per stage (best full run; per-recording stages summed over recordings and workers):")
    for r in summary.itertuples(index=False):
        print(f"  {r.phase:<14} {r.stage:<34} {r.sum:8.2f} s  {100 * r.share:5.1f} %  (x{r.count})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--files", type=int, default=4, help="recordings to generate")
    ap.add_argument("--hours", type=float, default=1.0, help="length of each recording, h")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes of the full run")
    ap.add_argument("--repeat", type=int, default=2, help="interleaved repetitions; the best of each counts")
    ap.add_argument("--compare-jobs", action="store_true", help="also time --jobs 1 against --jobs 2")
    ap.add_argument("--jobs-only", action="store_true",
                    help="with --compare-jobs: only that comparison (no baseline, no cold/warm runs)")
    ap.add_argument("--keep", type=Path, default=None, help="write the data folder here and keep it (reused if present)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="pdr-bench-run-"))
    try:
        data = args.keep or tmp / "data"
        t0 = time.perf_counter()
        if not (data / "recordings.csv").exists():
            make_folder(data, args.files, args.hours)
        files = sorted((data / "imu").glob("*.csv"))
        n_samples = sum(1 for f in files for _ in open(f, "rb")) - len(files)
        size = sum(f.stat().st_size for f in files) / 1e6
        print(f"{len(files)} recordings x {args.hours:g} h at {FS_HZ:g} Hz: {n_samples} samples, {size:.0f} MB of CSV "
              f"(ready in {time.perf_counter() - t0:.0f} s); DuckDB {duckdb.__version__}, {os.cpu_count()} cores, {load()}")
        cache = tmp / "simulate-cache"
        workers = min(args.jobs, len(files))
        best = {"base": float("inf"), "cold": float("inf"), "warm": float("inf")}
        best_timings = pd.DataFrame()
        fixed = float("nan")
        for _ in range(0 if args.jobs_only else args.repeat):
            base = bare_copy(files, tmp)
            base_cpu = LAST_CPU_S["base"]
            cold, timings = full_run(data, tmp / "out", args.jobs)  # what a first run into a new OUT costs
            cold_cpu = LAST_CPU_S["run"]
            warm, warm_t = full_run(data, tmp / "out", args.jobs, simulate_cache=cache)  # simulation cached
            warm_cpu = LAST_CPU_S["run"]
            print(f"  baseline {base:.2f} s; pdr-batch run --jobs {args.jobs}: {cold:.2f} s (ratio {cold / base:.2f}), "
                  f"simulation cached {warm:.2f} s (ratio {warm / base:.2f}); {load()}")
            print(f"  CPU time: baseline {base_cpu:.2f} s, run {cold_cpu:.2f} s (ratio {cold_cpu / base_cpu:.2f}), "
                  f"simulation cached {warm_cpu:.2f} s (ratio {warm_cpu / base_cpu:.2f})")
            best["base"] = min(best["base"], base)
            if cold < best["cold"]:
                best["cold"], best_timings = cold, timings
            if warm < best["warm"]:
                best["warm"], fixed = warm, fixed_cost_s(warm_t, workers)
        cores = min(args.jobs, os.cpu_count() or 1)
        b = best["base"]
        if args.jobs_only:
            args.compare_jobs = True
            warm = tmp / "warm-up-data"  # a short recording: the simulation depends on no recording
            make_folder(warm, 1, 0.1)
            full_run(warm, tmp / "warm-up", 1, simulate_cache=cache)  # fills the simulation cache
        else:
            report_ratio(args, best, b, n_samples, cores, fixed, best_timings)
        if args.compare_jobs:
            # same data, same cached simulation: only the recordings' workers differ
            print(f"--jobs 1 against --jobs 2, simulation cached ({load()} before):")
            one = two = float("inf")
            for _ in range(args.repeat):
                one = min(one, full_run(data, tmp / "out", 1, simulate_cache=cache)[0])
                cpu_one = LAST_CPU_S["run"]
                two = min(two, full_run(data, tmp / "out", 2, simulate_cache=cache)[0])
                cpu_two = LAST_CPU_S["run"]
                print(f"  --jobs 1 {one:.2f} s, --jobs 2 {two:.2f} s (best so far); CPU time of this round: "
                      f"--jobs 1 {cpu_one:.2f} s, --jobs 2 {cpu_two:.2f} s; {load()}")
            print(f"  speed-up {one / two:.2f} (target >= 1.7); {load()} after")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
