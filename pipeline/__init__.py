"""pdr-batch: a batch pipeline for inertial (IMU) recordings.

Implements the methods of Collin, Davidson, Kirkko-Jaakkola and Leppäkoski,
"Inertial Sensors and Their Applications". Equation numbers in docstrings are the chapter's.
"""
from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

__version__ = "0.1.0"

# numba caches the compiled Allan kernel (signal/allan/_jit.py, cache=True) beside its source by
# default, i.e. inside an installed package. pip does not know those files, so `pip uninstall` (or
# `pip install -e .` after `pip install .`) leaves site-packages/pipeline/ behind as an empty
# namespace folder that then shadows the new install ("cannot import name 'code_version' from
# 'pipeline' (unknown location)"). The cache goes to the user's cache folder instead (numba falls
# back to its other locations when that one is not writable); NUMBA_CACHE_DIR set by the user wins.
os.environ.setdefault(
    "NUMBA_CACHE_DIR",
    str(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pdr-batch" / "numba"),
)


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """``__version__`` plus a digest of the package's Python and SQL sources.

    Results of a recording are reused only when this matches, so that a changed stage (an
    upgrade, or a local edit of a checkout) recomputes what it affects instead of serving
    stale rows under an unchanged version number.
    """
    from pipeline.db import sql_dir

    digest = hashlib.sha256()
    roots = [Path(__file__).resolve().parent, sql_dir()]
    files = sorted({p for root in roots for ext in ("*.py", "*.sql") for p in root.rglob(ext)})
    for path in files:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return f"{__version__}+{digest.hexdigest()[:12]}"
