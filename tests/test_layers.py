"""The package layers hold: objects -> backends -> grasp_net -> adversaries -> benchmarks.

import-linter checks the `layers` contract in pyproject.toml; a module that imports from a
higher package (at the top of a file or inside a function) breaks it.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def _lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    command = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    return subprocess.run([command, "--no-cache"], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_imports_only_go_down():
    done = _lint_imports(REPO_ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "1 kept, 0 broken" in done.stdout


def test_an_upward_import_breaks_the_contract(tmp_path):
    """The contract is not vacuous: a copy of the tree with one upward import fails it."""
    for package in ("objects", "backends", "grasp_net", "adversaries", "benchmarks"):
        shutil.copytree(REPO_ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO_ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    with open(tmp_path / "objects" / "catalog.py", "a") as handle:
        handle.write("\n\ndef _reach_up():\n    from benchmarks import stats  # noqa: F401\n")
    done = subprocess.run([sys.executable, "-c", "import sys; sys.path.insert(0, '.'); "
                           "from importlinter.cli import lint_imports_command; lint_imports_command()", "--no-cache"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0, done.stdout
    assert "objects.catalog -> benchmarks.stats" in done.stdout, done.stdout
