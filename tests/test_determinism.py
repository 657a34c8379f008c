"""Same inputs, same outcomes: an episode does not depend on the worker count, on the order the
episodes run in, or on what ran before it in the process, in any engine.

The same candidates run three ways through the suite's executor (one worker in order, two
workers, one worker in reverse order), traced, and every episode's record (timings aside) and
every traced frame (robot links, object pose, force, contacts) must be identical. Before
PyBullet's backend dropped its contact caches on reset and restore, the object's poses differed
by up to 2 mm between these layouts, and a push of the half-nut flipped between held and dropped.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from backends import BACKEND_NAMES
from benchmarks.plumbing.trace import Track
from benchmarks.protocol_suite.suite import ObjectSource, Task, TaskOutput, build_candidates, execute

ROBOT = "baxter"
OBJECTS = ("half-nut", "t-shape")
CANDIDATES = 8
SEED = 0


def _tasks() -> list[Task]:
    tasks = []
    for name in OBJECTS:
        source = ObjectSource(name)
        for candidate in build_candidates(source, ROBOT, CANDIDATES, SEED):
            tasks += [Task(backend, ROBOT, source, candidate, trace=True) for backend in BACKEND_NAMES]
    return tasks


def _run(tasks: list[Task], workers: int, out) -> dict[tuple, TaskOutput]:
    outputs: dict[tuple, TaskOutput] = {}

    def keep(output: TaskOutput) -> None:
        record = output.record
        outputs[(record["backend"], record["object"], record["candidate"])] = output

    execute(tasks, out, workers, on_output=keep)
    assert len(outputs) == len(tasks)
    return outputs


def _without_timing(record: dict) -> dict:
    """The record without what may differ between layouts: its wall time and the process that ran it."""
    return {k: v for k, v in record.items() if k not in ("wall_s", "worker")}


def _assert_same(got: dict[tuple, TaskOutput], want: dict[tuple, TaskOutput], layout: str) -> None:
    assert got.keys() == want.keys()
    for key in sorted(want):
        assert _without_timing(got[key].record) == _without_timing(want[key].record), f"{layout}: {key}"
        a, b = got[key].frames, want[key].frames
        assert (a is None) == (b is None), f"{layout}: {key}"
        if a is None:
            continue
        for field in fields(Track):
            np.testing.assert_array_equal(getattr(a, field.name), getattr(b, field.name),
                                          err_msg=f"{layout}: {key} {field.name}")


@pytest.fixture(scope="module")
def in_order(tmp_path_factory) -> dict[tuple, TaskOutput]:
    return _run(_tasks(), 1, tmp_path_factory.mktemp("one-worker"))


def test_two_workers_give_the_episodes_of_one(in_order, tmp_path):
    _assert_same(_run(_tasks(), 2, tmp_path), in_order, "two workers")


def test_reversed_order_gives_the_same_episodes(in_order, tmp_path):
    _assert_same(_run(list(reversed(_tasks())), 1, tmp_path), in_order, "reversed order")


def test_the_runs_lift_and_push_something(in_order):
    """The comparison means something only if some grasps lift and get pushed in each engine, and
    the episodes were traced (an episode without frames skips the frame comparison)."""
    for backend in BACKEND_NAMES:
        outputs = [o for k, o in in_order.items() if k[0] == backend]
        assert any(o.record["lifted"] for o in outputs), backend
        assert any(o.record["pushes"] for o in outputs), backend
        assert any(o.frames is not None for o in outputs), backend
