#!/usr/bin/env python3
"""Ingest speed against DuckDB's bare CSV -> Parquet copy of the same files, in the same run.

Writes N CSV files of synthetic 6-axis IMU data (t_s, ax..az m/s², gx..gz rad/s at 100 Hz) of
about --mb MB in total, then times, per file and in total,

- baseline: ``COPY (SELECT * FROM read_csv(f)) TO 'x.parquet' (FORMAT parquet)``;
- ours: ``pipeline.ingest.ingest_recording`` (column mapping, unit conversion, the DESIGN §6
  checks, Parquet output), with the same DuckDB thread count.

Target (issue 2): ours within 1.5× of the baseline. Usage: ``python bench/ingest.py --mb 300``.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import duckdb

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.config import IngestParams  # noqa: E402
from pipeline.ingest import connect, ingest_recording  # noqa: E402
from pipeline.manifest import RecordingSpec  # noqa: E402


def make_files(folder: Path, total_mb: float, n_files: int) -> list[Path]:
    rows_per_file = int(total_mb * 1e6 / 75 / n_files)  # ~75 bytes a row
    con = duckdb.connect()
    files = []
    for i in range(n_files):
        path = folder / f"imu_{i}.csv"
        con.execute(f"""
            copy (select i / 100.0 as t_s,
                         0.3 * sin(i / 7.0) + random() * 0.1 as ax,
                         0.2 * cos(i / 5.0) + random() * 0.1 as ay,
                         9.81 + 2.0 * sin(i / 8.0) + random() * 0.1 as az,
                         random() * 0.02 as gx, random() * 0.02 as gy, 0.1 * sin(i / 50.0) as gz
                  from range({rows_per_file}) t(i))
            to '{path}' (header, delimiter ',')""").fetchall()
        files.append(path)
    con.close()
    return files


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mb", type=float, default=300.0, help="total CSV size to generate (MB)")
    ap.add_argument("--files", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2, help="take the best of this many runs of each")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="pdr-bench-ingest-") as tmp:
        tmp = Path(tmp)
        files = make_files(tmp, args.mb, args.files)
        size = sum(f.stat().st_size for f in files) / 1e6
        print(f"{len(files)} CSV files, {size:.0f} MB in total, DuckDB {duckdb.__version__}, threads={args.threads}")
        params = IngestParams()
        best_base, best_ours = float("inf"), float("inf")
        for _ in range(args.repeat):
            con = connect(threads=args.threads, memory_limit="4GB")
            t0 = time.perf_counter()
            for f in files:
                con.execute(f"copy (select * from read_csv('{f}')) to '{tmp / 'base.parquet'}' (format parquet)").fetchall()
            base = time.perf_counter() - t0
            t0 = time.perf_counter()
            for i, f in enumerate(files):
                spec = RecordingSpec(recording_id=f"r{i}", path=f.name, row=2, time_column="t_s", time_unit="s",
                                     acc_columns=("ax", "ay", "az"), gyro_columns=("gx", "gy", "gz"))
                ingest_recording(spec, tmp, tmp / "ours" / f"r{i}.parquet", params, con=con)
            ours = time.perf_counter() - t0
            con.close()
            best_base, best_ours = min(best_base, base), min(best_ours, ours)
            print(f"  run: baseline {base:.2f} s, ours {ours:.2f} s, ratio {ours / base:.2f}")
        print(f"best: baseline COPY {best_base:.2f} s ({size / best_base:.0f} MB/s), pdr-batch ingest "
              f"{best_ours:.2f} s ({size / best_ours:.0f} MB/s); ratio ours/baseline = {best_ours / best_base:.2f} "
              f"(target <= 1.5)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
