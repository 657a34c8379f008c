"""The grasp-and-push protocol in both real engines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from backends import BACKEND_NAMES, make_backend
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import LIFT_THRESHOLD_M, Protocol, ProtocolError, grasp_height
from backends.protocol.pushes import DIRECTION_BY_NAME, PUSH_DIRECTIONS
from backends.world.scene import make_scene
from benchmarks.protocol_suite.suite import ObjectSource, build_candidates
from objects.catalog import OBJECT_NAMES
from objects.model import load_study_object

GRAVITY = 9.81


def _protocol(engine: str, object_name: str, robot: str = "baxter") -> Protocol:
    return Protocol(make_backend(engine, make_scene(robot, load_study_object(object_name))))


@pytest.fixture(scope="module", params=BACKEND_NAMES)
def bottle_protocol(request):
    protocol = _protocol(request.param, "bottle")
    yield protocol
    protocol.backend.close()


def _centre_grasp(protocol: Protocol) -> Grasp:
    return Grasp(0.0, 0.0, math.pi / 2, grasp_height(protocol.backend.scene.robot))


@pytest.mark.parametrize("engine", BACKEND_NAMES)
@pytest.mark.parametrize("object_name", OBJECT_NAMES)
def test_the_sweep_finds_a_grasp_that_lifts_each_object(engine, object_name):
    protocol = _protocol(engine, object_name)
    candidates = build_candidates(ObjectSource(object_name), "baxter", 60, seed=0)
    # A lifted grasp is held by both fingers. It may still touch the table: in PhysX a stick held
    # near one end turns about the closing axis until its far end rests on the table (the pads'
    # load gathers on one point each, and the torsional friction of a one-point patch is all that
    # holds it), so the search goes on to a grasp that holds the object clear.
    for candidate in candidates:
        result = protocol.grasp(candidate.grasp)
        if result.success:
            lifted = protocol.backend.object_pose()[0][2] - protocol.backend.scene.object_position[2]
            assert lifted > LIFT_THRESHOLD_M
            contacts = protocol.backend.contacts()
            assert contacts.left_finger and contacts.right_finger
            if not contacts.table:
                break
    else:
        pytest.fail(f"no grasp lifted the {object_name} in {engine} in {len(candidates)} candidates")
    protocol.backend.close()


def test_a_stable_grasp_survives_a_small_push_and_drops_under_a_large_one(bottle_protocol):
    result = bottle_protocol.grasp(_centre_grasp(bottle_protocol))
    assert result.success, result.reason
    weight_n = bottle_protocol.backend.scene.obj.mass_kg * GRAVITY
    for direction in PUSH_DIRECTIONS:
        small = bottle_protocol.push(result, direction, force_n=0.2 * weight_n)
        assert small.held, f"{direction.name}: {small.reason}"
    # Up is left out: it drives the 90 mm bottle into the palm, which stops it.
    for name in ("left", "outward", "right", "inside"):
        large = bottle_protocol.push(result, DIRECTION_BY_NAME[name], force_n=10.0 * weight_n)
        assert not large.held, name
        assert large.reason in ("not_lifted", "one_finger")


def test_the_same_grasp_gives_the_same_outcome_twice(bottle_protocol):
    grasp = Grasp(0.004, -0.003, 0.7, grasp_height(bottle_protocol.backend.scene.robot))
    first = bottle_protocol.episode(grasp)
    first_pose = bottle_protocol.backend.object_pose()
    bottle_protocol.episode(Grasp(-0.01, 0.01, 2.0, grasp.z))  # something else in between
    second = bottle_protocol.episode(grasp)
    assert (first.success, first.reason, first.sim_steps) == (second.success, second.reason, second.sim_steps)
    assert [p.held for p in first.pushes] == [p.held for p in second.pushes]
    np.testing.assert_array_equal(first_pose[0], bottle_protocol.backend.object_pose()[0])


def test_an_unreachable_grasp_is_a_failure_with_a_reason(bottle_protocol):
    result = bottle_protocol.episode(Grasp(0.8, 0.0, 0.5, 0.02))
    assert not result.success and result.reason == "out_of_workspace" and result.pushes == []


@pytest.mark.parametrize("force", [float("nan"), -1.0, float("inf")])
def test_a_nan_or_negative_force_is_refused(bottle_protocol, force):
    result = bottle_protocol.grasp(_centre_grasp(bottle_protocol))
    with pytest.raises(ProtocolError, match="push force must be a finite number >= 0 N"):
        bottle_protocol.push(result, PUSH_DIRECTIONS[0], force_n=force)


@pytest.mark.parametrize("theta", [-0.1, math.pi, 4.0, float("nan")])
def test_a_grasp_angle_outside_the_bins_is_refused(bottle_protocol, theta):
    with pytest.raises(ProtocolError, match=r"grasp (angle must be in \[0, pi\)|coordinates must be finite)"):
        bottle_protocol.grasp(Grasp(0.0, 0.0, theta, 0.02))


def test_the_floating_gripper_lifts_the_bottle_in_both_engines():
    for engine in BACKEND_NAMES:
        protocol = _protocol(engine, "bottle", robot="gripper")
        result = protocol.episode(_centre_grasp(protocol))
        assert result.success, (engine, result.reason)
        assert len(result.pushes) == len(PUSH_DIRECTIONS)
        protocol.backend.close()


def test_every_engine_renders_the_same_picture():
    scene = make_scene("baxter", load_study_object("t-shape"), xy=(0.02, -0.01), yaw=0.4)
    images = {}
    for engine in BACKEND_NAMES:
        backend = make_backend(engine, scene)
        backend.set_configuration(scene.park_q, scene.robot.finger_open)
        images[engine] = backend.render().astype(float)
        backend.close()
    reference = images[BACKEND_NAMES[0]]
    table = np.array(scene.table.rgba[:3]) * 255
    object_pixels = np.abs(reference - table).max(axis=2) > 40
    assert 0.03 < object_pixels.mean() < 0.5, "the object is in view and the arm is not"
    for engine, image in images.items():
        assert image.shape == (224, 224, 3)
        # Measured against MuJoCo: PyBullet 1.2 / 255 mean absolute difference, all of it at the
        # object's edges; PhysX (its own poses, drawn by PyBullet's rasterizer) the same.
        assert np.abs(image - reference).mean() < 4.0, engine


def test_a_grasp_that_leaves_the_object_behind_ends_its_lift_early_with_the_same_outcome(bottle_protocol):
    # The fingers close on nothing 12 cm from the bottle; the hand rises clear of it.
    engine = bottle_protocol.backend
    missed = Grasp(0.12, 0.0, math.pi / 2, grasp_height(engine.scene.robot))
    fast = bottle_protocol.grasp(missed)
    full = Protocol(make_backend(engine.name, engine.scene), settle_until_rest=False)
    try:
        reference = full.grasp(missed)
        held = full.grasp(_centre_grasp(full))
    finally:
        full.backend.close()
    assert (fast.success, fast.reason) == (reference.success, reference.reason) == (False, "not_lifted")
    # Cut inside the lift, not only in the hold after it.
    assert reference.sim_steps - fast.sim_steps > round(full.timing.hold_s / engine.timestep_s)
    # A lifted object is never cut short: its grasp runs every step.
    assert held.success and bottle_protocol.grasp(_centre_grasp(bottle_protocol)).sim_steps == held.sim_steps
