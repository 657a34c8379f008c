"""An analytic check that trusts neither engine: a box between the pads slips at 2 * mu * N.

The fingers share one drive through the mimic coupling, so each pad presses with half the
actuator's force limit, N = F / 2. A push along the pads (horizontal, across the closing
axis, through the centre of mass) adds to the box's weight in the pads' tangent plane, so the
box holds while sqrt(push^2 + (m g)^2) <= 2 mu N. Run on the floating gripper, which keeps the
arm's control out of it, in every engine.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from backends import BACKEND_NAMES, make_backend
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import Protocol, grasp_height
from backends.world.scene import make_scene
from objects.meshes.shapes import box_mesh
from objects.model import make_object

MASS_KG = 0.05
FRICTION = 0.8


def _held_box(engine: str):
    robot_height = grasp_height(make_scene("gripper", _box()).robot)
    # A box whose centre of mass sits at the fingertip centres, so the push makes no torque.
    obj = _box(height=2.0 * robot_height)
    protocol = Protocol(make_backend(engine, make_scene("gripper", obj)))
    grasp = Grasp(0.0, 0.0, 0.0, robot_height)  # closing along x: the pads face +-x
    result = protocol.grasp(grasp)
    assert result.success, result.reason
    return protocol, result


def _box(height: float = 0.045):
    return make_object("friction-box", box_mesh((0.03, 0.03, height)), MASS_KG, friction=FRICTION)


@pytest.mark.parametrize("engine", BACKEND_NAMES)
def test_a_push_along_the_pads_holds_below_and_slips_above_two_mu_n(engine):
    protocol, result = _held_box(engine)
    grip_n = protocol.backend.scene.gripper_force_n / 2.0
    weight_n = MASS_KG * 9.81
    threshold_n = math.sqrt((2.0 * FRICTION * grip_n) ** 2 - weight_n**2)
    along_pads = np.array([0.0, 1.0, 0.0])
    backend = protocol.backend
    held_at = result.lifted_position

    def slide_after_push(force_n: float) -> float:
        backend.restore_state(result.lift_state)
        backend.command_arm(result.hold_q)
        backend.command_fingers(-0.005)
        backend.apply_object_force(along_pads * force_n)
        backend.step(round(0.3 / backend.timestep_s))
        backend.apply_object_force(np.zeros(3))
        return float(np.linalg.norm(backend.object_pose()[0] - held_at))

    assert slide_after_push(0.8 * threshold_n) < 0.005, "held below 0.8 of 2 mu N"
    assert slide_after_push(1.2 * threshold_n) > 0.03, "slipped above 1.2 of 2 mu N"
