"""The engine-neutral scene: table, lights, colours, robot placement, object and camera.

Every fact that the engines must agree on lives here, once: each backend only translates it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from backends.world.camera import TopDownCamera
from backends.world.robot import RobotModel, get_robot
from backends.world.transforms import make_transform, matrix_to_quat, quat_multiply, rpy_to_matrix, yaw_quat
from objects.model import ObjectModel
from objects.support.errors import HagbenchError

GRAVITY = (0.0, 0.0, -9.81)
"""Gravity, m/s^2, in the world frame (z up): standard gravity, the same in every engine."""


class SceneError(HagbenchError, ValueError):
    """An object that the scene cannot hold: too big for the grasp workspace."""


# Baxter's torso stands behind the table's -x edge on its right-hand side; its right arm mount
# sits where the URDF puts it on the torso. Objects are placed near the world origin.
BAXTER_TORSO_XYZ = (-0.65, 0.25, 0.10)
BAXTER_MOUNT_IN_TORSO_XYZ = (0.024645, -0.219645, 0.118588)
BAXTER_MOUNT_YAW = -math.pi / 4
# A posture that keeps the arm out of the camera's view, for the pre-grasp image.
BAXTER_PARK_Q = (-0.2, -1.0, 0.0, 1.6, 0.0, 0.9, 0.0)
GRIPPER_PARK_Q = (0.35, 0.35, 0.45, 0.0)


@dataclass(frozen=True)
class Table:
    """A box whose top face is the plane z = 0."""

    half_extents: tuple[float, float, float] = (0.5, 0.5, 0.025)
    rgba: tuple[float, float, float, float] = (0.62, 0.62, 0.60, 1.0)


@dataclass(frozen=True)
class Lighting:
    """One directional light plus ambient, rendered the same way in every engine.

    Attributes:
        direction: Direction the light travels (towards the scene), world frame.
        ambient: Ambient coefficient.
        diffuse: Diffuse coefficient.
    """

    direction: tuple[float, float, float] = (0.3, 0.2, -1.0)
    ambient: float = 0.55
    diffuse: float = 0.45


ROBOT_RGBA = (0.25, 0.25, 0.28, 1.0)
FINGER_RGBA = (0.12, 0.12, 0.12, 1.0)
BACKGROUND_RGB = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Scene:
    """One episode's world, as every engine builds it.

    Attributes:
        robot: The robot model.
        base: 4x4 world pose of the robot's root link.
        park_q: Arm joints with the robot out of the camera's view.
        obj: The object model.
        object_position: World position of the object's body frame (its centre of mass).
        object_quaternion: Its orientation, (w, x, y, z).
        table: The table.
        camera: The top-down camera.
        lighting: The light.
        gripper_force_n: Force limit of the finger actuator; each pad then squeezes with half
            of it (the two fingers share one drive through the mimic coupling).
        arm_servo_time_constant_s: The arm's servo law, the same in every engine: each arm
            joint is driven at the velocity (q_target - q) / T, by a torque no larger than the
            joint's effort limit, which carries gravity, the load and the arm's own inertia (no
            gravity compensation, no armature). T is the time constant PyBullet's joint motor
            had at its position gain 0.3 and its default 1/240 s step, so PyBullet's arm moves
            as before; MuJoCo's arm, which was a PD servo (damping ratio 1, gravity compensated),
            now follows the same law.
        rolling_friction_m: The object's rolling friction coefficient, metres: none, in every
            engine. PhysX has no rolling friction, so the others get none either (MuJoCo's third
            friction coefficient, which its condim 4 leaves unused, and PyBullet's
            rollingFriction).
    """

    robot: RobotModel
    base: np.ndarray
    park_q: np.ndarray
    obj: ObjectModel
    object_position: np.ndarray
    object_quaternion: np.ndarray
    table: Table = field(default_factory=Table)
    camera: TopDownCamera = field(default_factory=TopDownCamera)
    lighting: Lighting = field(default_factory=Lighting)
    gripper_force_n: float = 12.0
    arm_servo_time_constant_s: float = 1.0 / 72.0
    rolling_friction_m: float = 0.0

    @property
    def torsional_friction_m(self) -> float:
        """The object's torsional friction coefficient, metres: torque limit per newton of normal
        force at a contact, in every engine.

        A fingertip is a cylinder along the fingers, so it presses on the object along a line of
        length L (the tip's length). Under a uniform load N, turning the object about the contact
        normal (the closing axis) is resisted by at most the integral of mu * (N / L) * |s| ds
        over s in [-L/2, L/2], that is mu * N * L / 4. PyBullet and PhysX apply this coefficient at
        every contact point in proportion to that point's normal force, which gives the line's
        limit however many points they keep, where those points carry no turn of their own.
        It is the pads' coefficient: PyBullet's contacts of the object with the table take none
        (PybulletSettings.table_spinning_friction), since its spinning friction, solved apart
        from sliding, kept a sliding base from turning (the walk check).
        MuJoCo's points span the line with equal loads and their sliding friction alone gives
        1.11 times it, so its fingertips' contacts take no torsional friction
        (MujocoSettings.fingertip_torsional_friction). The twist-out check holds each engine to the
        line's limit (docs/analytic-checks.md).
        """
        return self.obj.friction * 2.0 * self.robot.tip_half_length / 4.0


@dataclass(frozen=True)
class Workspace:
    """The table region grasps may target, metres (world frame)."""

    x_range: tuple[float, float] = (-0.25, 0.25)
    y_range: tuple[float, float] = (-0.25, 0.25)
    z_range: tuple[float, float] = (0.0, 0.15)

    def fit_problem(self, extents_m: np.ndarray) -> str | None:
        """Why an object of these (x, y, z) extents cannot be grasped here, or None if it fits.

        It fits if, turned any way about z, its footprint lies within the table region and its
        height within the grasp heights.
        """
        across = float(np.hypot(extents_m[0], extents_m[1]))
        width = min(self.x_range[1] - self.x_range[0], self.y_range[1] - self.y_range[0])
        height = self.z_range[1]
        if across <= width and float(extents_m[2]) <= height:
            return None
        size = " x ".join(f"{float(v):.3g}" for v in extents_m)
        return (f"is {size} m ({across:.3g} m across its footprint); the grasp workspace takes objects up to "
                f"{width:.3g} m across and {height:.3g} m tall")

    def contains(self, grasp) -> bool:
        """Whether a grasp (anything with x, y and z in metres) targets this region."""
        return (
            self.x_range[0] <= grasp.x <= self.x_range[1]
            and self.y_range[0] <= grasp.y <= self.y_range[1]
            and self.z_range[0] <= grasp.z <= self.z_range[1]
        )


def robot_base(robot: RobotModel) -> np.ndarray:
    """World pose of the robot's root link."""
    if robot.name == "baxter":
        torso = np.array(BAXTER_TORSO_XYZ)
        return make_transform(rpy_to_matrix(0.0, 0.0, BAXTER_MOUNT_YAW), torso + np.array(BAXTER_MOUNT_IN_TORSO_XYZ))
    return np.eye(4)


def park_posture(robot: RobotModel) -> np.ndarray:
    return np.array(BAXTER_PARK_Q if robot.name == "baxter" else GRIPPER_PARK_Q)


def resting_pose(obj: ObjectModel, xy: tuple[float, float], yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose (centre of mass, quaternion w x y z) of `obj` resting as authored at `xy`, turned by `yaw`."""
    quaternion = quat_multiply(yaw_quat(yaw), matrix_to_quat(obj.body_rotation.T))
    position = np.array([xy[0], xy[1], 0.0]) + rpy_to_matrix(0.0, 0.0, yaw) @ obj.com_in_mesh
    return position, quaternion


def make_scene(
    robot_name: str,
    obj: ObjectModel,
    xy: tuple[float, float] = (0.0, 0.0),
    yaw: float = 0.0,
) -> Scene:
    """The scene with `obj` resting on the table at `xy`, turned by `yaw` about z.

    Raises:
        SceneError: If the object does not fit the grasp workspace.
    """
    problem = Workspace().fit_problem(obj.mesh.extents)
    if problem is not None:
        raise SceneError(f"object {obj.name!r} {problem}")
    robot = get_robot(robot_name)
    position, body_quat = resting_pose(obj, xy, yaw)
    return Scene(
        robot=robot,
        base=robot_base(robot),
        park_q=park_posture(robot),
        obj=obj,
        object_position=position,
        object_quaternion=body_quat,
    )
