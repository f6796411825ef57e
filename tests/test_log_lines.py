"""Without a progress bar (--quiet, cron) each recording processed with warnings gets one log
line; a recording reused unchanged on the next run is not logged again."""
from __future__ import annotations

import logging

import pytest
from helpers import recording_row, write_manifest, write_walk

from pipeline.run import run_pipeline


@pytest.mark.slow  # two end-to-end runs
def test_warnings_of_processed_recordings_are_logged_once(tmp_path, caplog):
    data = tmp_path / "data"
    data.mkdir()
    write_walk(data / "w1.csv", fs=50.0)
    write_manifest(data, [recording_row("w1", "w1.csv", sample_rate_hz=100)])  # the stamps say 50 Hz
    with caplog.at_level(logging.WARNING, logger="pdr-batch"):
        run_pipeline(data, tmp_path / "out", progress=False)
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("recording w1: ")]
    assert len(lines) == 1 and "sample_rate_hz says 100 Hz" in lines[0] and "\n" not in lines[0]
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="pdr-batch"):
        summary = run_pipeline(data, tmp_path / "out", progress=False)
    assert summary.n_skipped == 1
    assert not [r for r in caplog.records if r.getMessage().startswith("recording w1")]
