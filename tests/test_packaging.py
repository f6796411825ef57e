"""The installed package holds every module of the source tree (a non-editable `pip install .`).

CI installs the project editable, which maps the source tree and so hides a subpackage missing
from pyproject's explicit package list; this test reads the list itself.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _setuptools() -> dict:
    with open(ROOT / "pyproject.toml", "rb") as fh:
        return tomllib.load(fh)["tool"]["setuptools"]


def test_every_subpackage_of_pipeline_is_installed():
    listed = set(_setuptools()["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "pipeline").rglob("__init__.py")}
    missing = sorted(found - listed)
    assert not missing, f"add {missing} to [tool.setuptools] packages in pyproject.toml"


def test_sql_files_are_package_data():
    st = _setuptools()
    dirs = st["package-dir"]
    for pkg, folder in dirs.items():
        assert pkg in st["packages"], pkg
        assert (ROOT / folder / "__init__.py").exists(), f"{folder} has no __init__.py"
        patterns = st["package-data"][pkg]
        assert any((ROOT / folder).glob(patterns[0])), f"no {patterns[0]} in {folder}"
