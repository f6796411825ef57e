"""The Parquet warehouse of normalised samples: OUT/warehouse/samples/recording=<key>/part.parquet.

One file per recording, columns t_s (s, the recording's own clock), ax, ay, az (m/s²), gx, gy, gz
(rad/s, NaN where the recording has no gyro), sorted by t_s. The partition key is a file-name-safe
form of the recording id plus a short hash so that different ids never collide.
"""
from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pandas as pd

SAMPLE_COLUMNS = ("t_s", "ax", "ay", "az", "gx", "gy", "gz")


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
