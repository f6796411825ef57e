"""Small synthetic data folders for the foundation tests (no real data needed)."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from pipeline.units import G0

HEADER = ["recording_id", "path", "delimiter", "skip_rows", "has_header", "time_column", "time_unit",
          "sample_rate_hz", "acc_columns", "acc_unit", "gyro_columns", "gyro_unit", "subject", "placement",
          "activity", "walked_distance_m", "true_steps", "calibration_group", "split", "purpose"]


def walk_signal(duration_s: float = 20.0, fs: float = 50.0, seed: int = 0):
    """A trunk-like walk at 2 steps/s: t (s), acc (n,3) m/s² with gravity on z, gyro (n,3) rad/s."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, duration_s, 1 / fs)
    az = G0 + 2.5 * np.sin(2 * np.pi * 2.0 * t) + rng.normal(0, 0.05, t.size)
    ax = 0.8 * np.sin(2 * np.pi * 1.0 * t) + rng.normal(0, 0.05, t.size)
    ay = rng.normal(0, 0.05, t.size)
    gyro = np.column_stack([rng.normal(0, 0.01, t.size), rng.normal(0, 0.01, t.size),
                            0.05 * np.sin(2 * np.pi * 1.0 * t)])
    return t, np.column_stack([ax, ay, az]), gyro


def write_csv(path: Path, header: list[str] | None, rows, delimiter: str = ",") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, delimiter=delimiter)
        if header:
            w.writerow(header)
        for r in rows:
            w.writerow(r)


def write_walk(path: Path, seed: int = 0, duration_s: float = 20.0, fs: float = 50.0, acc_scale: float = 1.0,
               delimiter: str = ",") -> None:
    t, acc, gyro = walk_signal(duration_s, fs, seed)
    rows = np.column_stack([t, acc * acc_scale, gyro])
    write_csv(path, ["t_s", "ax", "ay", "az", "gx", "gy", "gz"], [[f"{v:.6f}" for v in r] for r in rows], delimiter)


def recording_row(rid: str, path: str, **kw) -> dict:
    row = {"recording_id": rid, "path": path, "time_column": "t_s", "time_unit": "s", "acc_columns": "ax,ay,az",
           "acc_unit": "m/s^2", "gyro_columns": "gx,gy,gz", "gyro_unit": "rad/s", "activity": "walking"}
    row.update(kw)
    return row


def write_manifest(data_dir: Path, rows: list[dict]) -> None:
    with open(data_dir / "recordings.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=HEADER)
        w.writeheader()
        for r in rows:
            w.writerow(r)


def two_walks(tmp_path: Path) -> tuple[Path, Path]:
    """A data folder of two synthetic walks with their manifest, and the OUT beside it (not run)."""
    data = tmp_path / "data"
    for i in range(2):
        write_walk(data / f"w{i}.csv", seed=i)
    write_manifest(data, [recording_row(f"walk {i}", f"w{i}.csv", subject=f"S{i}") for i in range(2)])
    return data, tmp_path / "out"


def children_of(pid: int) -> list[int]:
    """The pids whose parent is ``pid`` (Linux /proc; [] elsewhere)."""
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.append(int(d.name))
    return kids


def closure_stage(heading_rad, step_length_m=None, walked_distance_m: float | None = None) -> dict:
    """The pipeline's own closure and turn (sql/080_closure.sql, the one definition) of one walk that
    returns to its start, from its step headings (rad, unwrapped, eq. 18) and step lengths (m; 1 m
    each unless given): the track by eq. 19 (pipeline.signal.heading.propagate, as the trajectory
    stage) into the tables the SQL reads; returns the `closure` row (closure_rel (1), turn_deg (°), ...)."""
    import duckdb
    import pandas as pd

    from pipeline import db as dbm
    from pipeline.signal.heading import propagate

    psi = np.asarray(heading_rad, float)
    ds = np.ones(psi.size) if step_length_m is None else np.asarray(step_length_m, float)
    x, y = propagate(ds, psi)  # eq. 19
    k = np.arange(psi.size)
    con = duckdb.connect()
    try:
        tables = {
            "segments": pd.DataFrame({"recording_id": ["r"], "segment_id": ["all"], "start_s": [0.0],
                                      "end_s": [float(psi.size)], "returns_to_start": [True],
                                      "walked_distance_m": [float(ds.sum()) if walked_distance_m is None
                                                            else walked_distance_m]}),
            "steps": pd.DataFrame({"recording_id": "r", "step_index": k, "t_start_s": k.astype(float),
                                   "t_end_s": k + 1.0, "heading_gap_s": np.nan}),
            "trajectory": pd.DataFrame({"recording_id": "r", "step_index": k, "step_length_m": ds, "x_m": x, "y_m": y,
                                        "heading_rad": psi}),
        }
        for name, frame in tables.items():
            con.register(f"_{name}", frame)
            con.execute(f"create table {name} as select * from _{name}")
        dbm.run_stage(con, "closure", dict(dbm.stage_files())["closure"])
        return con.execute("select * from closure").fetchdf().iloc[0].to_dict()
    finally:
        con.close()
