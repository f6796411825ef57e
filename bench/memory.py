#!/usr/bin/env python3
"""Peak memory (RSS) and time of `pdr-batch run` on one long recording, against DuckDB's bare copy.

Writes one recording of ``--hours`` hours at 100 Hz, 6 channels (the day of bench/run.py: a
static stretch, then walking bouts and standing), then

- baseline: DuckDB's bare ``COPY (SELECT * FROM read_csv(f)) TO 'x.parquet'`` of the file, in a
  child process;
- ours: ``python -m pipeline run DIR --out OUT --jobs 1`` in a child process;

and prints the wall time of each, their ratio, and the peak RSS of each child
(``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss``, which on Linux is the largest resident set of
any waited-for child, KiB; each measurement runs in a fresh Python so they do not mix).

Targets (issue 15): a 24 h recording in <= 1 GB peak RSS and <= 3x the bare copy.
Usage: ``nice python bench/memory.py --hours 24``.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

CHILD = """
import json, resource, subprocess, sys, time
t0 = time.perf_counter()
rc = subprocess.run(sys.argv[1:]).returncode
seconds = time.perf_counter() - t0
peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(json.dumps({"rc": rc, "seconds": seconds, "peak_mb": peak_kib / 1024}))
"""


def measure(cmd: list[str]) -> dict:
    """Run ``cmd`` as the only child of a fresh Python; its wall time and peak RSS."""
    out = subprocess.run([sys.executable, "-c", CHILD, *cmd], cwd=ROOT, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    from run import make_folder  # bench/run.py

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--keep", type=Path, default=None, help="write the data folder here and keep it (reused if present)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="pdr-bench-mem-"))
    try:
        data = args.keep or tmp / "data"
        if not (data / "recordings.csv").exists():
            t0 = time.perf_counter()
            n = make_folder(data, 1, args.hours)
            print(f"wrote {n} samples in {time.perf_counter() - t0:.0f} s")
        csv = next((data / "imu").glob("*.csv"))
        print(f"one recording of {args.hours:g} h at 100 Hz, 6 channels: {csv.stat().st_size / 1e6:.0f} MB of CSV")
        copy = (f"import duckdb; duckdb.connect().execute(\"copy (select * from read_csv('{csv}')) "
                f"to '{tmp / 'bare.parquet'}' (format parquet)\").fetchall()")
        base = measure([sys.executable, "-c", copy])
        ours = measure([sys.executable, "-m", "pipeline", "run", str(data), "--out", str(tmp / "out"),
                        "--jobs", "1", "--quiet"])
        print(f"baseline bare copy: {base['seconds']:.1f} s, peak RSS {base['peak_mb']:.0f} MB")
        print(f"pdr-batch run:      {ours['seconds']:.1f} s, peak RSS {ours['peak_mb']:.0f} MB (exit {ours['rc']})")
        print(f"ratio run / bare copy = {ours['seconds'] / base['seconds']:.2f} (target <= 3); "
              f"peak RSS {ours['peak_mb']:.0f} MB (target <= 1024)")
        db = tmp / "out" / "results.duckdb"
        if db.exists():
            import duckdb

            con = duckdb.connect(str(db), read_only=True)
            rows = con.execute("""select phase, stage, round(sum(seconds), 2), round(max(max_rss_mb))
                                  from stage_timings where phase <> 'run' group by all order by min(rowid)""").fetchall()
            status = con.execute("select status, error from recordings").fetchall()
            con.close()
            print(f"recording: {status}")
            print("stages in order (seconds, peak RSS so far in MB):")
            for p, s, t, m in rows:
                print(f"  {p:<10} {s:<22} {t:8.2f} s {m:6.0f} MB")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
