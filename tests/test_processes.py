"""Processes and files: workers die with their parent, files get the user's usual mode, and the
engines print nothing of their own into the progress bar."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = [sys.executable, "-m", "benchmarks.run", "--objects", "stick", "--no-rrd"]


def _environment() -> dict:
    return {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}


def _children(pid: int) -> set[int]:
    """The live processes whose parent is `pid` (Linux /proc)."""
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and _parent_and_state(int(entry.name))[0] == pid:
            found.add(int(entry.name))
    return found


def _parent_and_state(pid: int) -> tuple[int | None, str]:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None, "gone"
    fields = stat[stat.rindex(")") + 2:].split()
    return int(fields[1]), fields[0]


def _alive(pid: int) -> bool:
    return _parent_and_state(pid)[1] not in ("gone", "Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from Linux's /proc")
def test_workers_exit_when_the_parent_is_killed(tmp_path):
    out = tmp_path / "run"
    command = [*RUN, "--backend", "pybullet", "--candidates", "60", "--workers", "2", "--out", str(out)]
    parent = subprocess.Popen(command, cwd=tmp_path, env=_environment(), stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        # Both workers are running episodes once the first ones are in the log.
        while not ((out / "episodes.jsonl").exists() and (out / "episodes.jsonl").read_text().count("\n") >= 2):
            assert parent.poll() is None and time.monotonic() < deadline, "the run did not get going"
            time.sleep(0.2)
        children = _children(parent.pid)
        assert len(children) >= 2  # the two workers (and Python's resource tracker)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 20
        while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [pid for pid in children if _alive(pid)], "workers outlived their killed parent"
    finally:
        if parent.poll() is None:
            os.killpg(parent.pid, signal.SIGKILL)
        try:
            os.killpg(parent.pid, signal.SIGKILL)  # anything left of the group, were the test to fail
        except ProcessLookupError:
            pass


def test_files_take_the_users_umask_and_no_engine_banner_is_printed(tmp_path):
    out = tmp_path / "run"
    done = subprocess.run(f"umask 027 && exec {' '.join(RUN)} --backend all --candidates 2 --workers 2 "
                          f"--preset smoke --out {out}", shell=True, cwd=tmp_path, env=_environment(),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "build time" not in done.stderr + done.stdout  # PyBullet's import banner
    names = [".lock", "episodes.jsonl", "results.json", "results.md", "run.json"]
    assert sorted(p.name for p in out.iterdir()) == names
    for name in names:
        assert (out / name).stat().st_mode & 0o777 == 0o640, name
    json.loads((out / "results.json").read_text())
