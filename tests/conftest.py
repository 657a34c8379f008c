"""Shared test settings: headless MuJoCo, and the repository root for CLI subprocesses."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REPO_ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, timeout: float = 600, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run `python -m <args>` from the repository root, as a user would."""
    return subprocess.run(
        [sys.executable, "-m", *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=timeout,
        env={**os.environ, **(env or {})},
    )


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch) -> Path:
    """An empty decomposition cache for this test only."""
    monkeypatch.setenv("HAGBENCH_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"
