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


def test_a_warning_shared_by_many_recordings_is_logged_three_times_then_counted(caplog):
    """newuser4 N14: an accelerometer-only folder of 276 files logged 276 identical 'no gyro' lines."""
    from pipeline.run import REPEATED_WARNINGS_SHOWN, _Progress

    progress = _Progress(10, enabled=False)
    with caplog.at_level(logging.WARNING, logger="pdr-batch"):
        for i in range(10):
            progress.advance({"recording_id": f"r{i}", "status": "ok", "error": None,
                              "warnings": "no gyro: steps are counted but no heading" if i != 4 else "gaps"})
        progress.close()
    msgs = [r.getMessage() for r in caplog.records]
    assert sum("no gyro" in m and m.startswith("recording r") for m in msgs) == REPEATED_WARNINGS_SHOWN == 3
    assert "recording r4: gaps" in msgs
    assert "6 more recordings with the same warning (recordings.warnings has each): no gyro: steps are counted " \
           "but no heading" in msgs


def test_a_shared_warning_is_counted_on_its_own_beside_a_recordings_other_warnings(caplog):
    """Every recording of a folder says 'no gyro', some say more: the other warnings are still logged
    for each, the shared one three times and then counted (they were one text per recording, so a
    second warning made every line unique and each 'no gyro' was repeated)."""
    from pipeline.run import REPEATED_WARNINGS_SHOWN, _Progress

    progress = _Progress(10, enabled=False)
    with caplog.at_level(logging.WARNING, logger="pdr-batch"):
        for i in range(10):
            ws = ["no gyro: steps are counted"] + ([f"walking runs into the recording's start ({i})"] if i % 2 else [])
            progress.advance({"recording_id": f"r{i}", "status": "ok", "error": None, "warnings": "; ".join(ws)}, ws)
        progress.close()
    msgs = [r.getMessage() for r in caplog.records]
    assert sum("no gyro" in m and m.startswith("recording r") for m in msgs) == REPEATED_WARNINGS_SHOWN
    for i in (1, 3, 5, 7, 9):
        assert f"recording r{i}: " in "\n".join(msgs) and any(f"start ({i})" in m for m in msgs)
    assert "recording r9: walking runs into the recording's start (9)" in msgs
    assert "7 more recordings with the same warning (recordings.warnings has each): no gyro: steps are counted" in msgs
