"""Pushing an earlier grasp's result, after other work in the engine, does what pushing it right
after its own grasp did.

Each EpisodeResult carries what its pushes need (the post-lift snapshot and the hold posture),
and a backend's saved states outlive reset() and a blow-up, so a result can be pushed at any
later time. Before this, push() held the latest grasp's posture and PyBullet's reset() removed
every saved state (and reused the ids), so pushing an earlier result pushed the latest one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from backends import BACKEND_NAMES, BackendError, make_backend
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import Protocol, grasp_height
from backends.protocol.pushes import PUSH_DIRECTIONS
from backends.world.scene import make_scene
from objects.model import load_study_object

# The object's final pose must equal the right-after-its-grasp push's exactly, in every engine.
EXACT = 1e-12


@pytest.fixture(scope="module")
def bottle():
    return load_study_object("bottle")


def _protocol(engine: str, obj) -> Protocol:
    return Protocol(make_backend(engine, make_scene("gripper", obj)))


def _grasps(obj) -> tuple[Grasp, Grasp]:
    z = grasp_height(make_scene("gripper", obj).robot)
    # Two grasps that lift the bottle in every engine, at different places and angles, so with
    # different hold postures.
    return Grasp(0.0, 0.0, math.pi / 2, z), Grasp(0.01, 0.005, 1.2, z)


def _pushes(protocol: Protocol, result) -> list[tuple[bool, str, np.ndarray, np.ndarray]]:
    outcomes = []
    for direction in PUSH_DIRECTIONS:
        outcome = protocol.push(result, direction)
        position, quaternion = protocol.backend.object_pose()
        outcomes.append((outcome.held, outcome.reason, position, quaternion))
    return outcomes


@pytest.fixture(scope="module", params=BACKEND_NAMES)
def pushed_right_away(request, bottle):
    """The engine, and grasp A's six pushes made right after grasp A in a fresh protocol."""
    protocol = _protocol(request.param, bottle)
    result = protocol.grasp(_grasps(bottle)[0])
    assert result.success, result.reason
    yield request.param, _pushes(protocol, result)
    protocol.backend.close()


def _assert_same(engine: str, got, expected) -> None:
    tolerance = EXACT
    for direction, (held, reason, *pose), (want_held, want_reason, *want_pose) in zip(
        PUSH_DIRECTIONS, got, expected, strict=True
    ):
        assert (held, reason) == (want_held, want_reason), direction.name
        for value, want in zip(pose, want_pose, strict=True):  # position, then quaternion
            np.testing.assert_allclose(value, want, rtol=0, atol=tolerance, err_msg=direction.name)


def test_pushing_an_earlier_grasp_matches_pushing_it_right_after_its_grasp(pushed_right_away, bottle):
    engine, expected = pushed_right_away
    grasp_a, grasp_b = _grasps(bottle)
    protocol = _protocol(engine, bottle)
    result_a = protocol.grasp(grasp_a)
    result_b = protocol.grasp(grasp_b)
    assert result_a.success and result_b.success, (result_a.reason, result_b.reason)
    got = _pushes(protocol, result_a)
    protocol.backend.close()
    _assert_same(engine, got, expected)
    assert not np.allclose(result_a.hold_q, result_b.hold_q), "B should hold another posture"


def test_a_blow_up_after_the_grasp_never_spoils_its_pushes_silently(pushed_right_away, bottle):
    """After a blow-up an engine either restores the snapshot as it was (MuJoCo) or, if the
    blow-up cost it its saved states (PyBullet rebuilds its world), refuses it; and the next grasp
    is as good as in a fresh engine."""
    engine, expected = pushed_right_away
    protocol = _protocol(engine, bottle)
    result = protocol.grasp(_grasps(bottle)[0])
    assert result.success, result.reason
    backend = protocol.backend
    backend.apply_object_force(np.array([0.0, 0.0, np.inf]))
    backend.step(3)
    assert backend.diverged()
    try:
        got = _pushes(protocol, result)
    except BackendError as error:
        assert "blew up" in str(error)
    else:
        _assert_same(engine, got, expected)
    again = protocol.grasp(_grasps(bottle)[0])
    assert again.success, again.reason
    _assert_same(engine, _pushes(protocol, again), expected)
    backend.close()
