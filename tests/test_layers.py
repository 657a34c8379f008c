"""The layers hold: objects -> backends -> grasp_net -> adversaries -> benchmarks, and inside them.

import-linter checks the contracts in pyproject.toml: one between the top-level packages, one
inside each package with sub-packages, and one between the wings of benchmarks/ (a wing imports
only the plumbing and the tier below it, never a sibling). A module that imports from a higher
layer or a sibling wing (at the top of a file or inside a function) breaks them.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

from tests.conftest import PACKAGES, REPO_ROOT


def _lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    command = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    return subprocess.run([command, "--no-cache"], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_imports_only_go_down():
    contracts = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    assert len(contracts) == 5
    done = _lint_imports(REPO_ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"{len(contracts)} kept, 0 broken" in done.stdout


@pytest.mark.parametrize(("module", "line", "broken"), [
    ("objects/catalog.py", "from benchmarks.plumbing import stats", "objects.catalog -> benchmarks.plumbing.stats"),
    ("backends/world/scene.py", "from backends.protocol import pushes",
     "backends.world.scene -> backends.protocol.pushes"),
    ("benchmarks/gym/env.py", "from benchmarks.study import runner", "benchmarks.gym.env -> benchmarks.study.runner"),
    ("benchmarks/learning/episodes.py", "from benchmarks.protocol_suite import report",
     "benchmarks.learning.episodes -> benchmarks.protocol_suite.report"),
])
def test_an_upward_or_sibling_import_breaks_a_contract(tmp_path, module, line, broken):
    """The contracts are not vacuous: a copy of the tree with one bad import fails them."""
    for package in PACKAGES:
        shutil.copytree(REPO_ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO_ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    with open(tmp_path / module, "a") as handle:
        handle.write(f"\n\ndef _reach_across():\n    {line}  # noqa: F401\n")
    done = subprocess.run([sys.executable, "-c", "import sys; sys.path.insert(0, '.'); "
                           "from importlinter.cli import lint_imports_command; lint_imports_command()", "--no-cache"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0, done.stdout
    assert broken in done.stdout, done.stdout
