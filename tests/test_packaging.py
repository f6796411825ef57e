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


def test_code_version_is_the_same_installed_as_in_the_checkout(tmp_path):
    """A wheel keeps sql/ inside the package (pipeline/sql), a checkout beside it: one commit must
    give one code version (it keys every cache), whichever way it was installed."""
    import shutil
    import subprocess
    import sys

    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "pipeline", tmp_path / "pipeline", ignore=ignore)
    shutil.copytree(ROOT / "sql", tmp_path / "pipeline" / "sql", ignore=ignore)
    probe = "import pipeline; print(pipeline.code_version(), pipeline.db.sql_dir())"

    def version(where: Path) -> list[str]:
        out = subprocess.run([sys.executable, "-c", f"import pipeline.db; {probe}"], cwd=where, check=True,
                             capture_output=True, text=True, env={"PYTHONPATH": str(where), "PATH": ""})
        return out.stdout.split()

    installed, checkout = version(tmp_path), version(ROOT)
    assert Path(installed[1]) == tmp_path / "pipeline" / "sql" and Path(checkout[1]) == ROOT / "sql"
    assert installed[0] == checkout[0]
