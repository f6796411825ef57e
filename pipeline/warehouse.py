"""The Parquet warehouse of normalised samples: OUT/warehouse/samples/recording=<key>/part.parquet.

One file per recording, columns t_s (s, the recording's own clock; double), ax, ay, az (m/s²), gx,
gy, gz (rad/s, NaN where the recording has no gyro; float32, :data:`SAMPLE_DTYPE`), sorted by t_s. The partition key is a file-name-safe
form of the recording id plus a short hash so that different ids never collide.
"""
from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pandas as pd

SAMPLE_COLUMNS = ("t_s", "ax", "ay", "az", "gx", "gy", "gz")

#: Storage and in-memory type of the acc and gyro samples (t_s stays float64). float32 resolves
#: 6e-8 of a value: 1e-6 m/s² at 9.8 m/s², about the 6th decimal a CSV export writes, and far
#: below any MEMS sensor's noise; it halves the memory of a recording (a 24 h 100 Hz 6-channel
#: recording: 276 MB instead of 484 MB). Not enough for: time stamps (86 400 s has a float32 step
#: of 8 ms), and sums over many samples (the filters' states, the Allan cluster sums, the heading
#: integral, window means), which the stages keep in float64.
SAMPLE_DTYPE = np.float32


def partition_key(recording_id: str) -> str:
    """File-name-safe, collision-free folder name for a recording id."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", recording_id)[:80]
    digest = hashlib.sha1(recording_id.encode("utf-8")).hexdigest()[:8]
    return f"{safe}-{digest}"


def samples_path(out_dir: Path, recording_id: str) -> Path:
    """Path of a recording's Parquet file in the warehouse."""
    return Path(out_dir) / "warehouse" / "samples" / f"recording={partition_key(recording_id)}" / "part.parquet"


def read_samples(out_dir: Path, recording_id: str, columns: list[str] | None = None) -> pd.DataFrame:
    """Read a recording's normalised samples (SI units, recording clock) from the warehouse."""
    path = samples_path(out_dir, recording_id)
    if not path.exists():
        raise FileNotFoundError(f"no warehouse samples for recording {recording_id!r} at {path}")
    return pd.read_parquet(path, columns=columns)


def parquet_whole(path: Path) -> bool:
    """Whether ``path`` looks like a whole Parquet file: ``PAR1`` at both ends and a footer length
    that fits (a file cut short, by a full disk or a copy that stopped, fails this; reads 12 bytes)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
            size = fh.seek(0, 2)
            if size < 12:
                return False
            fh.seek(size - 8)
            tail = fh.read(8)
    except OSError:
        return False
    footer = int.from_bytes(tail[:4], "little")
    return head == b"PAR1" and tail[4:] == b"PAR1" and footer + 12 <= size
