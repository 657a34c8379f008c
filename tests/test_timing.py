"""The protocol's Timing travels with a run: run.json records it, and the trace and the recorder
place frames by it, not by a default."""

from __future__ import annotations

import json

import numpy as np
import pytest

from backends.protocol.grasp_and_push import Frame, Timing
from benchmarks.plumbing.trace import JUDGED_PAUSE_S, pack, push_slot_s
from benchmarks.protocol_suite.recording import episode_window_s
from tests.conftest import run_inline


def _frame(segment: str, t_s: float) -> Frame:
    return Frame(segment, t_s, {"link": (np.zeros(3), np.array([1.0, 0, 0, 0]))}, np.zeros(3),
                 np.array([1.0, 0, 0, 0]), np.zeros(3), ())


def test_pushes_are_placed_by_the_run_s_timing():
    slow = Timing(push_s=1.5, push_settle_s=1.0)
    frames = [_frame("grasp", 3.0), _frame("push:right", 3.5)]  # right: slot 2 after left (0), outward (1)
    assert push_slot_s(slow) == 1.5 + 1.0 + JUDGED_PAUSE_S
    assert np.allclose(pack(frames, ["link"], slow).times_s, [3.0, 3.5 + 2 * push_slot_s(slow)])
    assert np.allclose(pack(frames, ["link"], Timing()).times_s, [3.0, 3.5 + 2 * push_slot_s(Timing())])
    assert episode_window_s(slow) > episode_window_s(Timing())
    assert Timing.from_json(slow.to_json()) == slow and Timing.from_json(None) == Timing()


def test_run_json_records_the_timing(tmp_path):
    out = tmp_path / "run"
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--objects", "stick", "--candidates", "1",
                      "--preset", "smoke", "--workers", "1", "--no-rrd", "--out", str(out))
    assert done.returncode == 0, done.stderr
    run = json.loads((out / "run.json").read_text())
    assert run["timing"] == Timing().to_json()
    # The real control interval: ten of MuJoCo's 2 ms steps.
    assert run["control_interval_s"] == {"mujoco": pytest.approx(0.02, rel=1e-12)}
