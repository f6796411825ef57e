"""Kill `pdr-batch run` at random times and at named phases; count how many kills the next run
recovers from without manual help.

Each trial starts from the same previous OUT (a run on 2 of the recordings), starts a run on all
of them, kills it (SIGKILL or SIGTERM to the run's process only, as a user, cron or the OOM
killer would), then checks:

- no worker process outlives the killed run (within 10 s);
- the lock of OUT is free;
- results.duckdb opens, and holds the previous run history (before the swap: byte for byte the
  previous file);
- run.md names a run that is in the database;
- the next plain `pdr-batch run` exits 0, removes the leftovers, and its tables equal those of a
  clean run on a fresh OUT.

Usage::

    python bench/kill_test.py [--kills 19] [--seed 1] [--recordings 4] [--work /tmp/kill_test]
"""
from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import duckdb

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from helpers import children_of, recording_row, write_manifest, write_walk  # noqa: E402

from pipeline import db as dbm  # noqa: E402
from pipeline.schema import PER_RUN_COLUMNS, RUN_RECORD_TABLES  # noqa: E402

PHASES = ("workers", "task", "build", "swap", "pages")


def cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    full = {k: v for k, v in os.environ.items() if k != "PDR_BATCH_FAULT"}
    full.update(PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=ROOT, env=full,
                          capture_output=True, text=True, timeout=1800)


def tables(out: Path) -> dict:
    con = duckdb.connect(str(out / dbm.DB_NAME), read_only=True)
    try:
        res = {}
        for t in sorted(dbm.table_names(con) - set(RUN_RECORD_TABLES)):
            cols = [r[0] for r in con.execute(f'describe "{t}"').fetchall() if r[0] not in PER_RUN_COLUMNS.get(t, ())]
            res[t] = (cols, con.execute(f'select {", ".join(chr(34) + c + chr(34) for c in cols)} from "{t}" order by all').fetchall())
        return res
    finally:
        con.close()


def run_ids(out: Path) -> list[str]:
    con = duckdb.connect(str(out / dbm.DB_NAME), read_only=True)
    try:
        return [r[0] for r in con.execute("select run_id from runs order by started_at").fetchall()]
    finally:
        con.close()


def dead(pid: int) -> bool:
    try:
        return "\nState:\tZ" in Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True



def setup(work: Path, n: int) -> tuple[Path, Path, Path, float]:
    data, prev_data = work / "data", work / "prev_data"
    for i in range(n):
        write_walk(data / f"w{i}.csv", seed=i, duration_s=12.0)
    write_manifest(data, [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(n)])
    prev_data.mkdir(parents=True)
    for i in range(2):
        shutil.copy(data / f"w{i}.csv", prev_data / f"w{i}.csv")
    write_manifest(prev_data, [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(2)])
    previous, clean = work / "previous", work / "clean"
    for d, o in ((prev_data, previous), (data, clean)):
        res = cli("run", str(d), "--out", str(o), "-q", "-j", "2")
        if res.returncode != 0:
            sys.exit(f"setup run failed: {res.stderr}")
    trial = work / "timing"
    shutil.copytree(previous, trial)
    t0 = time.monotonic()
    cli("run", str(data), "--out", str(trial), "-q", "-j", "2")
    duration = time.monotonic() - t0
    shutil.rmtree(trial)
    return data, previous, clean, duration


def trial(k: int, how: str, data: Path, previous: Path, clean: Path, work: Path, rng: random.Random,
          duration: float) -> tuple[bool, str]:
    out = work / f"out{k}"
    shutil.copytree(previous, out)
    before = (out / dbm.DB_NAME).read_bytes()
    prev_ids = run_ids(out)
    env = {k_: v for k_, v in os.environ.items() if k_ != "PDR_BATCH_FAULT"}
    env["PYTHONPATH"] = str(ROOT)
    if how.startswith("phase:"):
        env["PDR_BATCH_FAULT"] = "kill:" + how.split(":", 1)[1]
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "run", str(data), "--out", str(out), "-q", "-j", "2"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    kids: list[int] = []
    at = None
    if how.startswith("phase:"):
        _, err = proc.communicate(timeout=1800)
        m = re.search(r"children ([\d ]*)", err)
        kids = [int(p) for p in m.group(1).split()] if m else []
        if how == "phase:task":  # the workers killed themselves; the run goes on and finishes
            pass
    else:
        at = rng.uniform(0.3, duration)
        deadline = time.monotonic() + at
        while time.monotonic() < deadline and proc.poll() is None:
            kids = children_of(proc.pid) or kids
            time.sleep(0.05)
        kids = children_of(proc.pid) or kids
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM if how == "sigterm" else signal.SIGKILL)
        proc.communicate(timeout=1800)
    label = f"{how}" + (f" at {at:.1f} s" if at is not None else "")
    problems = []
    end = time.monotonic() + 10
    while not all(dead(p) for p in kids) and time.monotonic() < end:
        time.sleep(0.1)
    alive = [p for p in kids if not dead(p)]
    if alive:
        problems.append(f"workers alive: {alive}")
        for p in alive:
            os.kill(p, signal.SIGKILL)
    if not dbm.lock_is_free(out):
        problems.append("lock held")
    try:
        ids = run_ids(out)
        if ids[: len(prev_ids)] != prev_ids:
            problems.append("history lost")
        if len(ids) == len(prev_ids) and (out / dbm.DB_NAME).read_bytes() != before:
            problems.append("previous database changed")
        page = re.search(r"run id: `([^`]+)`", (out / "run.md").read_text())
        if not page or page.group(1) not in ids:
            problems.append("run.md names a run not in the database")
    except Exception as exc:  # any failure to read is a finding
        problems.append(f"results unreadable: {type(exc).__name__}: {exc}")
    res = cli("run", str(data), "--out", str(out), "-q", "-j", "2")
    if res.returncode != 0:
        problems.append(f"next run exit {res.returncode}: {res.stderr.strip()[-300:]}")
    else:
        if list(out.glob(dbm.BUILDING_GLOB)) or list(out.glob(".*.tmp-*")):
            problems.append("leftovers not removed")
        if tables(out) != tables(clean):
            problems.append("next run differs from a clean run")
    shutil.rmtree(out, ignore_errors=True)
    return not problems, label + (": " + "; ".join(problems) if problems else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=19)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--recordings", type=int, default=4)
    ap.add_argument("--work", type=Path, default=Path("/tmp/kill_test"))
    args = ap.parse_args()
    shutil.rmtree(args.work, ignore_errors=True)
    args.work.mkdir(parents=True)
    rng = random.Random(args.seed)
    data, previous, clean, duration = setup(args.work, args.recordings)
    print(f"a run from the previous OUT takes {duration:.1f} s; killing {args.kills} runs", flush=True)
    kinds = [f"phase:{p}" for p in PHASES] + ["sigterm", "sigterm"]
    kinds += ["sigkill"] * max(args.kills - len(kinds), 0)
    kinds = kinds[: args.kills]
    rng.shuffle(kinds)
    n_ok = 0
    for k, how in enumerate(kinds):
        ok, label = trial(k, how, data, previous, clean, args.work, rng, duration)
        n_ok += ok
        print(f"{k + 1:2d} {'recovered' if ok else 'NOT RECOVERED'}  {label}", flush=True)
    print(f"{n_ok} of {len(kinds)} kills recovered without manual help")
    sys.exit(0 if n_ok == len(kinds) else 1)


if __name__ == "__main__":
    main()
