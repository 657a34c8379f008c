"""The engine-neutral grasp planner: top-down grasps at (x, y, theta) to joint-space plans.

Inverse kinematics runs on the robot model's own forward kinematics (damped least squares over
position and orientation, within joint limits), so every engine receives the same joint targets.
A grasp is planned as joint-space knots: above the grasp, down to it in short straight steps,
and back up; the protocol interpolates between knots in time.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from backends.world.robot import Joint, RobotModel, get_robot, joint_motion, revolute_motion
from backends.world.scene import Scene, Workspace, park_posture, robot_base

# Heights of the tool point (between the fingertip centres) above the table, metres.
APPROACH_CLEARANCE_M = 0.10
LIFT_HEIGHT_M = 0.15
DESCENT_STEPS = 5
LIFT_STEPS = 5

IK_POSITION_TOL_M = 5e-4
IK_ANGLE_TOL_RAD = 5e-3
IK_ITERATIONS = 200
IK_DAMPING = 0.05

PLAN_CACHE_SIZE = 4096
"""Plans a planner keeps (about 1 kB each): a grasp asked again is not planned again."""


@dataclass(frozen=True)
class _ChainJoint:
    """One joint on the way from the robot's root to its tool link, as the IK steps through it.

    Attributes:
        joint: The joint.
        column: Its arm-joint index (its column of the Jacobian), or None for a joint the arm does
            not move.
        unit_axis: Its axis normalised, as forward kinematics normalises it at every call.
        motion: For a joint the arm does not move, its transform at the value forward kinematics
            gives it (0; a finger's at the fingers' closed value).
    """

    joint: Joint
    column: int | None
    unit_axis: tuple[float, float, float]
    motion: np.ndarray | None


def _chain(robot: RobotModel) -> tuple[_ChainJoint, ...]:
    """The joints from the root to the tool link, root first."""
    by_child = {joint.child: joint for joint in robot.joints}
    chain, link = [], robot.tool_link
    while link != robot.root:
        joint = by_child[link]
        chain.append(joint)
        link = joint.parent
    missing = set(robot.arm_joints) - {joint.name for joint in chain}
    if missing:
        raise ValueError(f"robot {robot.name!r}: arm joints {sorted(missing)} are not on the way to its tool link")
    entries = []
    for joint in reversed(chain):
        column = robot.arm_joints.index(joint.name) if joint.name in robot.arm_joints else None
        unit = tuple(float(v) for v in joint.axis / np.linalg.norm(joint.axis))
        motion = None
        if column is None:  # the value RobotModel.forward gives it with the fingers closed
            motion = joint_motion(joint, -0.0 if joint.name == robot.right_finger else 0.0)
        entries.append(_ChainJoint(joint, column, unit, motion))
    return tuple(entries)


@dataclass(frozen=True)
class Grasp:
    """A top-down grasp.

    Attributes:
        x: World x of the point between the fingertips, metres.
        y: World y of that point, metres.
        theta: Angle of the closing axis (the line between the fingers) from world +x, radians
            in [0, pi); theta and theta + pi are the same grasp.
        z: Height of the fingertip centres above the table at the grasp, metres.
    """

    x: float
    y: float
    theta: float
    z: float


@dataclass(frozen=True)
class GraspPlan:
    """Joint-space knots for one grasp, or why there is none.

    Attributes:
        approach: Arm joints with the tool above the grasp.
        descent: Knots from above down to the grasp (the last one is the grasp itself).
        lift: Knots from the grasp up to the lift height.
        reason: Empty when the plan exists; else why not ("ik_failed", "out_of_workspace").
    """

    approach: np.ndarray | None
    descent: tuple[np.ndarray, ...] = ()
    lift: tuple[np.ndarray, ...] = ()
    reason: str = ""

    @property
    def ok(self) -> bool:
        return not self.reason


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # numpy.cross costs ~40 us per call on 3-vectors; IK calls it thousands of times per plan.
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def top_down_rotation(theta: float) -> np.ndarray:
    """Tool orientation for a top-down grasp: fingers pointing down, closing along theta."""
    closing = np.array([math.cos(theta), math.sin(theta), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    return np.column_stack([np.cross(closing, down), closing, down])


class Planner:
    """Plans top-down grasps for one robot standing at one base pose."""

    def __init__(self, robot: RobotModel, base: np.ndarray, seed_q: np.ndarray, workspace: Workspace = Workspace()):
        self.robot = robot
        self.base = base
        self.workspace = workspace
        self._lower = robot.arm_lower
        self._upper = robot.arm_upper
        self._plans: OrderedDict[Grasp, GraspPlan] = OrderedDict()
        self._chain = _chain(robot)
        self._damping = IK_DAMPING**2 * np.eye(6)
        self.seed_q = seed_q

    @property
    def seed_q(self) -> np.ndarray:
        """The posture every plan starts its search from."""
        return self._seed_q

    @seed_q.setter
    def seed_q(self, q: np.ndarray) -> None:
        # Another seed gives other plans: the kept ones no longer hold.
        self._seed_q = np.asarray(q, dtype=float)
        self._plans.clear()

    def plan(self, grasp: Grasp) -> GraspPlan:
        """Plan approach, descent and lift for `grasp` (an unreachable one gets a reason).

        A plan depends on the grasp alone (the robot, its base and the seed posture are the
        planner's), so the last PLAN_CACHE_SIZE plans are kept and a grasp asked again (in
        another engine, another condition, a repeated test pose) gets the same plan back, its
        arrays read-only.
        """
        plan = self._plans.get(grasp)
        if plan is None:
            plan = _read_only(self.plan_afresh(grasp))
            self._plans[grasp] = plan
            if len(self._plans) > PLAN_CACHE_SIZE:
                self._plans.popitem(last=False)
        else:
            self._plans.move_to_end(grasp)
        return plan

    def plan_afresh(self, grasp: Grasp) -> GraspPlan:
        """The plan for `grasp`, computed now whether or not it is kept (for timing the planner)."""
        if not self.workspace.contains(grasp):
            return GraspPlan(None, reason="out_of_workspace")
        best: GraspPlan | None = None
        best_cost = math.inf
        # The gripper is symmetric, so theta and theta + pi are the same grasp; take whichever
        # the wrist reaches with less travel from the seed posture.
        for theta in (grasp.theta, grasp.theta + math.pi):
            plan = self._plan_one(grasp, theta)
            if plan.ok:
                cost = float(np.abs(plan.descent[-1] - self.seed_q).sum())
                if cost < best_cost:
                    best, best_cost = plan, cost
        return best if best is not None else GraspPlan(None, reason="ik_failed")

    def _plan_one(self, grasp: Grasp, theta: float) -> GraspPlan:
        rotation = top_down_rotation(theta)
        approach_z = grasp.z + APPROACH_CLEARANCE_M
        lift_z = grasp.z + LIFT_HEIGHT_M
        q = self.solve(np.array([grasp.x, grasp.y, approach_z]), rotation, self.seed_q)
        if q is None:
            return GraspPlan(None, reason="ik_failed")
        approach = q
        descent = []
        for z in np.linspace(approach_z, grasp.z, DESCENT_STEPS + 1)[1:]:
            q = self.solve(np.array([grasp.x, grasp.y, z]), rotation, q)
            if q is None:
                return GraspPlan(None, reason="ik_failed")
            descent.append(q)
        lift = []
        for z in np.linspace(grasp.z, lift_z, LIFT_STEPS + 1)[1:]:
            q = self.solve(np.array([grasp.x, grasp.y, z]), rotation, q)
            if q is None:
                return GraspPlan(None, reason="ik_failed")
            lift.append(q)
        return GraspPlan(approach, tuple(descent), tuple(lift))

    def solve(self, position: np.ndarray, rotation: np.ndarray, start: np.ndarray) -> np.ndarray | None:
        """Damped least-squares IK for the tool frame; None if it does not converge in limits."""
        q = np.clip(np.asarray(start, dtype=float).copy(), self._lower, self._upper)
        for _ in range(IK_ITERATIONS):
            tool, jacobian = self._tool_and_jacobian(q)
            position_error = position - tool[:3, 3]
            angle_error = 0.5 * sum(_cross(tool[:3, i], rotation[:, i]) for i in range(3))
            if np.linalg.norm(position_error) < IK_POSITION_TOL_M and np.linalg.norm(angle_error) < IK_ANGLE_TOL_RAD:
                return q
            error = np.concatenate([position_error, angle_error])
            jjt = jacobian @ jacobian.T + self._damping
            step = jacobian.T @ np.linalg.solve(jjt, error)
            q = np.clip(q + step, self._lower, self._upper)
        return None

    def _tool_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tool frame's world transform and its Jacobian (position rows, then rotation) at q.

        The same arithmetic as RobotModel.forward over the joints on the way to the tool link, in
        the same order, so the same bits (tests/test_equivalence.py); the joints off that way are
        skipped, and each joint's frame is computed once for both.
        """
        pose = self.base
        moved = []
        for link in self._chain:
            joint = link.joint
            frame = pose @ joint.origin
            if link.column is None:
                pose = frame @ link.motion
                continue
            value = q[link.column]
            if joint.kind == "prismatic":
                pose = frame @ joint_motion(joint, value)
            else:
                pose = frame @ revolute_motion(*link.unit_axis, value)
            moved.append((link, frame))
        tool = pose @ self.robot.tool_offset
        point = tool[:3, 3]
        jacobian = np.zeros((6, len(self.robot.arm_joints)))
        for link, frame in moved:
            axis = frame[:3, :3] @ link.joint.axis
            if link.joint.kind == "prismatic":
                jacobian[:3, link.column] = axis
            else:
                jacobian[:3, link.column] = _cross(axis, point - frame[:3, 3])
                jacobian[3:, link.column] = axis
        return tool, jacobian


def _read_only(plan: GraspPlan) -> GraspPlan:
    """The plan with its knots made read-only: a cached plan is shared by every caller."""
    for knot in (plan.approach, *plan.descent, *plan.lift):
        if knot is not None:
            knot.flags.writeable = False
    return plan


def planner_for(scene: Scene) -> Planner:
    """The scene's robot's planner, made once per robot: every plan is seeded from the same posture."""
    return _planner(scene.robot.name)


@lru_cache(maxsize=4)
def _planner(robot_name: str) -> Planner:
    robot = get_robot(robot_name)
    base = robot_base(robot)
    planner = Planner(robot, base, park_posture(robot), Workspace())
    # Seed every plan from a top-down posture over the workspace centre, found once.
    seed = planner.solve(np.array([0.0, 0.0, 0.12]), top_down_rotation(0.0), _initial_guess(robot))
    if seed is None:
        raise RuntimeError(f"no top-down posture over the table for robot {robot_name}")
    planner.seed_q = seed
    return planner


def _initial_guess(robot: RobotModel) -> np.ndarray:
    if robot.name == "baxter":
        return np.array([0.0, -0.55, 0.0, 1.3, 0.0, 0.8, 0.0])
    return np.array([0.0, 0.0, 0.25, 0.0])
