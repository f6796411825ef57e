"""Pure numpy/scipy kernels: arrays in, arrays out, no I/O. Units are SI unless a name says otherwise."""
from __future__ import annotations

import numpy as np


def floats(x) -> np.ndarray:
    """``x`` as a floating array; float32 input is kept as it is (no full-length float64 copy).

    The raw samples arrive as float32 (:data:`pipeline.warehouse.SAMPLE_DTYPE`); the kernels
    convert a block at a time where they need float64 (filters, cumulative sums)."""
    x = np.asarray(x)
    return x if x.dtype in (np.float32, np.float64) else x.astype(float)


def block_spans(n: int, block: int, margin: int):
    """(lo, a, b, hi) for blocks [a, b) of at most ``block`` of n samples, with up to ``margin``
    samples of context on each side, [lo, hi): a filter or moving window run over [lo, hi) gives
    the whole signal's values on [a, b) when its response has died out within the margin."""
    for a in range(0, max(n, 1), block):
        b = min(n, a + block)
        yield max(0, a - margin), a, b, min(n, b + margin)
