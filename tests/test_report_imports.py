"""Reports only read tables: no report module imports the numeric code (pipeline.signal,
pipeline.classify, pipeline.simulate), so `pdr-batch report OUT` on a copied results.duckdb gives
the same pages without recomputing anything."""
from __future__ import annotations

import ast

from conftest import ROOT

FORBIDDEN = ("pipeline.signal", "pipeline.classify", "pipeline.simulate")
#: Report modules that still compute (a ratchet: remove an entry when its page reads tables only).
#: steps.md draws its norm snippets from the warehouse samples through pipeline.signal.preprocess.
STILL_COMPUTING: set[str] = set()


def _imports(path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_report_modules_do_not_import_the_numeric_code():
    computing = set()
    for path in sorted((ROOT / "pipeline" / "report").glob("*.py")):
        if any(name == f or name.startswith(f + ".") for name in _imports(path) for f in FORBIDDEN):
            computing.add(path.name)
    assert computing == STILL_COMPUTING


def test_only_the_run_page_shows_the_per_run_columns():
    """The page keys of pipeline/page_cache.py leave out schema.PER_RUN_COLUMNS (they change on
    every re-run): a page other than run.md that showed them would be left stale."""
    from pipeline.schema import PER_RUN_COLUMNS

    names = {c for cols in PER_RUN_COLUMNS.values() for c in cols}
    for path in sorted((ROOT / "pipeline" / "report").glob("*.py")):
        if path.name != "run.py":
            text = path.read_text(encoding="utf-8")
            assert not [n for n in names if n in text], path.name
