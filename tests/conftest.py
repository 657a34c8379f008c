"""Shared test settings: headless MuJoCo, the repository root for CLI subprocesses, and the study's
human logs (HAGBENCH_HUMAN_LOGS)."""

from __future__ import annotations

import compileall
import contextlib
import importlib
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
# The project's numerical pins before anything imports numpy, as in the commands' processes
# (objects/__init__.py: numpy reads its setting when it is first imported).
import objects  # noqa: E402, F401

REPO_ROOT = Path(__file__).resolve().parents[1]

PACKAGES = ("objects", "backends", "grasp_net", "adversaries", "benchmarks")
"""The project's packages, lowest layer first."""


def pytest_sessionstart(session) -> None:
    """Compile the project's modules once, before the workers start.

    pytest-xdist's workers run with PYTHONDONTWRITEBYTECODE=1 (execnet sets it), and every process a
    test starts inherits it, so on a clean checkout no process would write the bytecode and each
    would compile the project's modules from source again. The controller (the one process without
    xdist's `workerinput`) writes it, where it is missing or stale, as any import would."""
    if hasattr(session.config, "workerinput"):
        return
    for package in (*PACKAGES, "tests"):
        compileall.compile_dir(REPO_ROOT / package, quiet=1)


def run_cli(*args: str, timeout: float = 600, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run `python -m <args>` from the repository root, as a user would."""
    return subprocess.run(
        [sys.executable, "-m", *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=timeout,
        env={**os.environ, **(env or {})},
    )


def run_inline(module: str, *args: str) -> subprocess.CompletedProcess:
    """Run `python -m <module> <args>`'s main() in this process: its exit code and what it wrote
    to stdout and stderr, as run_cli gives them.

    The same parser, checks, run and one-line report as the command, without starting an
    interpreter and importing the project for each (2.4 CPU-seconds of imports for a MuJoCo
    protocol run, 5 to 6 for a study's; the engines, torch and the statistics are imported in this
    process already). For the runs whose test reads
    their files and their words; what only a process of its own shows (its exit status, warnings
    printed at import, what an engine prints to the terminal, signals) is checked by the tests that
    keep run_cli. A result must not depend on what ran before in the process, so running here also
    tests that."""
    command = importlib.import_module(module)
    if hasattr(command, "__path__"):  # a package: `python -m` runs its __main__
        command = importlib.import_module(f"{module}.__main__")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = command.main(list(args))
        except SystemExit as stop:  # argparse's own errors exit
            code = stop.code
    return subprocess.CompletedProcess([module, *args], code, out.getvalue(), err.getvalue())


def run_here(capsys, module: str, *args: str) -> tuple[int, str]:
    """run_inline's exit code and stderr, for the refusals (which end before any work); what the
    test printed before is dropped."""
    capsys.readouterr()
    done = run_inline(module, *args)
    return done.returncode, done.stderr


@pytest.fixture(scope="session")
def human_logs_dir() -> Path:
    """The folder that holds the study's public logs/ (Duan et al., IROS 2019), named by
    HAGBENCH_HUMAN_LOGS as for the commands (.ci/run sets it); the tests that need the logs fail,
    in one line, where it is unset or names a folder without logs/."""
    # Imported here: the project's imports wait for MUJOCO_GL above.
    from adversaries.human_logs.log_reader import LOGS_ENV_VAR

    value = os.environ.get(LOGS_ENV_VAR)
    root = Path(value) if value else None
    if root is None or not (root / "logs").is_dir():
        where = "is not set" if root is None else f"is {value!r}, which has no logs/ folder"
        pytest.fail(f"{LOGS_ENV_VAR} {where}: set it to the folder that holds the study's public logs/ "
                    "(logs/config, logs/human)", pytrace=False)
    return root


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch) -> Path:
    """An empty decomposition cache for this test only."""
    monkeypatch.setenv("HAGBENCH_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture
def xvfb():
    """A private Xvfb server; skips when Xvfb or xdotool is not installed (.ci/run installs both)."""
    missing = [tool for tool in ("Xvfb", "xdotool") if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"{' and '.join(missing)} not installed (apt-get install xvfb xdotool)")
    read_end, write_end = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write_end), "-screen", "0", "1024x768x24", "-nolisten",
                               "tcp"], pass_fds=(write_end,), stderr=subprocess.DEVNULL)
    os.close(write_end)
    with os.fdopen(read_end) as pipe:
        number = pipe.readline().strip()
    if not number:
        server.kill()
        pytest.skip("Xvfb did not start")
    yield f":{number}"
    server.terminate()
    server.wait(timeout=10)
