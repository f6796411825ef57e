"""Wall-clock time per stage, for the `stage_timings` table and the progress bar.

``with timer("steps"): ...`` records (stage, seconds, max_rss_mb); ``on_start`` (optional) is told
the name of every stage as it begins, which is how the progress bar shows the current stage.
``max_rss_mb`` is the process's peak resident memory so far (``getrusage(RUSAGE_SELF).ru_maxrss``)
when the stage ended: the stage where it first jumps is where memory peaks.
"""
from __future__ import annotations

import resource
import sys
import time
from contextlib import contextmanager
from typing import Callable, Iterator


class StageTimer:
    """Collects (stage, seconds) pairs in the order the stages finished."""

    def __init__(self, on_start: Callable[[str], None] | None = None):
        self.records: list[tuple[str, float, float]] = []
        self.on_start = on_start

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        if self.on_start is not None:
            self.on_start(stage)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.records.append((stage, time.perf_counter() - t0, max_rss_mb()))


def max_rss_mb() -> float:
    """Peak resident set size of this process so far, MB (ru_maxrss is KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024


#: A timer that nobody reads (the default of the numeric entry points).
def null_timer() -> StageTimer:
    return StageTimer()
