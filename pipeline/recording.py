"""The per-recording computation: SI arrays in, result frames out (no I/O).

Called by the per-recording task of :mod:`pipeline.run` for every recording that changed.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.config import Config
from pipeline.manifest import RecordingSpec


def process_recording(t_s: np.ndarray, acc: np.ndarray, gyro: np.ndarray | None, fs_hz: float,
                      spec: RecordingSpec, config: Config) -> tuple[dict[str, pd.DataFrame], list[str]]:
    """Run the numeric stages on one recording.

    Parameters
    ----------
    t_s : (n,) s, recording clock, strictly increasing (may be irregular, may have gaps)
    acc : (n, 3) m/s², including gravity
    gyro : (n, 3) rad/s, or None
    fs_hz : Hz, the rate estimated from the time stamps

    Returns
    -------
    tables : per-recording result tables (without recording_id), keyed by table name
    warnings : what the stages had to say about this recording
    """
    tables: dict[str, pd.DataFrame] = {}
    warnings: list[str] = []
    return tables, warnings
