"""The speed-ups give the outcomes of the protocol without them: a fixed sample of
benchmarks.perf.equivalence's comparisons, and the plan cache's own promise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from backends.planning.planner import Grasp, _cross, planner_for
from backends.protocol.grasp_and_push import grasp_height
from backends.world.scene import make_scene
from benchmarks.perf.equivalence import compare_object
from objects.model import load_study_object

# One engine, robot and object each; five drawn candidates whose grasps lift (so that their pushes
# run) and, in each, a shortened wait (a finger landing or a drop) so that the fast protocol's
# steps differ from the reference's: the equivalence runs of docs/results/ found both there.
SAMPLE = [("mujoco", "baxter", "stick"), ("pybullet", "gripper", "stick"), ("physx", "baxter", "stick")]


@pytest.mark.parametrize(("engine", "robot", "object_name"), SAMPLE)
def test_the_fast_protocol_gives_the_reference_outcomes(engine, robot, object_name):
    tally = compare_object(engine, robot, object_name, candidates=5)
    assert tally.differences == []
    assert tally.grasps == 5 and tally.grasp_differences == 0 and tally.push_differences == 0
    assert tally.pushes >= 6, "the sample must push: a lifted grasp is what a settle can change"
    assert tally.fast_steps < tally.reference_steps, "the sample must shorten a wait"


def test_a_lift_cut_short_gives_the_reference_outcome():
    # Five gripper candidates on the round nut: four finger landings and one grasp that leaves the
    # nut on the table, whose lift the fast protocol ends early (1,050 of 1,600 steps here).
    tally = compare_object("mujoco", "gripper", "round-nut", candidates=5)
    assert tally.differences == [] and tally.grasps == 5 and tally.grasp_differences == 0
    # Only a grasp that closed and was cut short can have other diagnostics (a landing has none).
    assert tally.grasps_shortened == 5 and tally.grasp_diagnostics_differences >= 1


def test_a_plan_is_kept_bit_for_bit_and_read_only():
    scene = make_scene("baxter", load_study_object("stick"))
    planner = planner_for(scene)
    grasp = Grasp(0.013, -0.021, math.pi / 3, grasp_height(scene.robot))
    kept = planner.plan(grasp)
    assert kept.ok and planner.plan(grasp) is kept
    fresh = planner.plan_afresh(grasp)
    for a, b in zip((kept.approach, *kept.descent, *kept.lift), (fresh.approach, *fresh.descent, *fresh.lift),
                    strict=True):
        assert a.tobytes() == b.tobytes()
        assert not a.flags.writeable
    with pytest.raises(ValueError):
        kept.approach[0] = 0.0
    # Another seed posture gives other plans: the kept ones are dropped.
    seed = planner.seed_q
    try:
        planner.seed_q = seed + 0.01
        assert planner.plan(grasp) is not kept
    finally:
        planner.seed_q = seed
    assert np.array_equal(planner.plan(grasp).approach, kept.approach)


def _model_tool_and_jacobian(planner, q):
    """The tool frame and Jacobian from RobotModel.forward, as the planner computed them before it
    stepped only through the joints on the way to the tool."""
    robot = planner.robot
    poses = robot.forward(q, planner.base)
    tool = poses[robot.tool_link] @ robot.tool_offset
    jacobian = np.zeros((6, len(robot.arm_joints)))
    for column, name in enumerate(robot.arm_joints):
        joint = robot.joint(name)
        frame = poses[joint.parent] @ joint.origin
        axis = frame[:3, :3] @ joint.axis
        if joint.kind == "prismatic":
            jacobian[:3, column] = axis
        else:
            jacobian[:3, column] = _cross(axis, tool[:3, 3] - frame[:3, 3])
            jacobian[3:, column] = axis
    return tool, jacobian


@pytest.mark.parametrize("robot", ["baxter", "gripper"])
def test_the_planners_kinematics_are_the_robot_models_bit_for_bit(robot):
    planner = planner_for(make_scene(robot, load_study_object("stick")))
    rng = np.random.default_rng(3)
    for _ in range(40):
        q = np.clip(planner.seed_q + rng.normal(scale=0.4, size=len(planner.seed_q)),
                    planner.robot.arm_lower, planner.robot.arm_upper)
        tool, jacobian = planner._tool_and_jacobian(q)
        model_tool, model_jacobian = _model_tool_and_jacobian(planner, q)
        assert tool.tobytes() == model_tool.tobytes()
        assert jacobian.tobytes() == model_jacobian.tobytes()
