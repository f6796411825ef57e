"""pdr-batch: a batch pipeline for inertial (IMU) recordings.

Implements the methods of Collin, Davidson, Kirkko-Jaakkola and Leppäkoski,
"Inertial Sensors and Their Applications". Equation numbers in docstrings are the chapter's.
"""
from __future__ import annotations

import functools
import hashlib
from pathlib import Path

__version__ = "0.1.0"


def cache_key(*parts: object, length: int = 16) -> str:
    """A cache entry's name: the first ``length`` hex digits of the SHA-256 of :func:`code_version`
    and ``parts`` (each as ``str``), so that a new code version never reads an old entry."""
    import json

    return hashlib.sha256(json.dumps([code_version(), *map(str, parts)]).encode()).hexdigest()[:length]


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """``__version__`` plus a digest of the package's Python and SQL sources.

    Results of a recording are reused only when this matches, so that a changed stage (an
    upgrade, or a local edit of a checkout) recomputes what it affects instead of serving
    stale rows under an unchanged version number.
    """
    from pipeline.paths import sql_dir  # the standard library only: `pdr-batch --version` stays fast

    digest = hashlib.sha256()
    package, sql = Path(__file__).resolve().parent, sql_dir().resolve()
    # Files by their name inside the project (sql/… for the SQL), not their absolute path: a
    # wheel keeps sql/ inside the package and a checkout beside it, and both must give one version.
    files: dict[str, Path] = {}
    for p in sql.rglob("*.sql"):
        files["sql/" + p.relative_to(sql).as_posix()] = p
    for ext in ("*.py", "*.sql"):
        for p in package.rglob(ext):
            if not p.is_relative_to(sql):
                files["pipeline/" + p.relative_to(package).as_posix()] = p
    for name in sorted(files):
        digest.update(name.encode())
        digest.update(files[name].read_bytes())
    return f"{__version__}+{digest.hexdigest()[:12]}"
