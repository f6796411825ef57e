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
from typing import Any, Callable, Iterator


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
            release_memory()


def release_memory() -> None:
    """Give the memory freed by a stage back to the system (per-stage release).

    NumPy's blocks of a few MB come from the C heap once glibc has raised its mmap threshold, and
    glibc keeps freed heap pages; ``malloc_trim`` returns them, and Arrow's pool returns its
    unused memory, so the next stage of a long recording starts from the live arrays only. A few
    ms; no-op where glibc is absent."""
    global _libc
    if _libc is None:
        try:
            import ctypes

            _libc = ctypes.CDLL("libc.so.6") if sys.platform.startswith("linux") else False
        except OSError:
            _libc = False
    if _libc:
        _libc.malloc_trim(0)
    pa = sys.modules.get("pyarrow")
    if pa is not None:
        pa.default_memory_pool().release_unused()


_libc: Any = None


def max_rss_mb() -> float:
    """Peak resident set size of this process so far, MB (ru_maxrss is KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024


#: A timer that nobody reads (the default of the numeric entry points).
def null_timer() -> StageTimer:
    return StageTimer()
