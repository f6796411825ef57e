"""pdr-batch: a batch pipeline for inertial (IMU) recordings.

Implements the methods of Collin, Davidson, Kirkko-Jaakkola and Leppäkoski,
"Inertial Sensors and Their Applications". Equation numbers in docstrings are the chapter's.
"""
from __future__ import annotations

import functools
import hashlib
from pathlib import Path

__version__ = "0.1.0"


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
