"""MuJoCo backend: writes the scene as MJCF and translates the backend interface into MuJoCo calls.

MuJoCo specifics handled here, and only here:
- friction: MuJoCo takes the larger of two geoms' coefficients; the object's geoms get a
  higher `priority`, so every object contact uses the object's friction, as in PyBullet, and
  its torsional friction (the scene's: condim 4; no rolling friction, as in PyBullet), except
  the fingertips' contacts with the object: explicit contact pairs with the object's sliding
  friction and no torsional friction (`fingertip_torsional_friction`), since
  MuJoCo's points along a fingertip's line contact already carry its torsional grip;
- the arm's servo law (the scene's: velocity (q_target - q) / T, torque-limited) is PyBullet's
  rigid velocity motor; MuJoCo has no such constraint, so each arm joint gets a position actuator
  with damping kv = servo_rigidity times the joint's inertia per step, handled implicitly, and
  kp = kv / T (kp e - kv qdot = kv (e / T - qdot)); the robot's weight is compensated through the
  arm's actuators (actuatorgravcomp), so that it counts against their effort limit, as the weight
  does against PyBullet's motors;
- the finger pair is coupled by a joint equality (right = -left), as the URDF's mimic joint;
- the headlight is off and one directional light matches the PyBullet renderer's lighting.

Every number MuJoCo's physics takes here is a `MujocoSettings` field or a fact of the scene
(docs/engine-settings.md lists them); the MJCF text holds no physics literal of its own.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass

import numpy as np

from backends.base import Backend, Contacts
from backends.engines.settings import Limits, setting, timestep
from backends.planning.planner import planner_for
from backends.world.robot import Collision
from backends.world.scene import BACKGROUND_RGB, FINGER_RGBA, GRAVITY, ROBOT_RGBA, Scene
from backends.world.transforms import matrix_to_quat
from objects.support.numerics import pin_environment

os.environ.setdefault("MUJOCO_GL", "egl")
pin_environment()  # llvmpipe reads its code path when the process's first GL context starts

import mujoco  # noqa: E402 - MUJOCO_GL must be set before the import

# Which geoms meet (contype and conaffinity bits; not how they push): the object meets the robot
# and the table, the robot meets the object and the table but not itself, and the fingertips meet
# the table; their contacts with the object are explicit pairs (scene_to_mjcf).
OBJECT_BIT, ROBOT_BIT, TABLE_BIT, FINGERTIP_BIT = 1, 2, 4, 8
OBJECT_CONTYPE, OBJECT_CONAFFINITY = OBJECT_BIT, ROBOT_BIT | TABLE_BIT
ROBOT_CONTYPE, ROBOT_CONAFFINITY = ROBOT_BIT, OBJECT_BIT | TABLE_BIT
TABLE_CONTYPE, TABLE_CONAFFINITY = TABLE_BIT, OBJECT_BIT | ROBOT_BIT | FINGERTIP_BIT
FINGERTIP_CONTYPE, FINGERTIP_CONAFFINITY = FINGERTIP_BIT, TABLE_BIT
# What the MJCF writes for the arm actuators' gains, which MujocoBackend._set_servo_gains then
# replaces with kp and kv from the joints' inertias: a placeholder, never simulated with.
_UNSET_GAIN = 1


@dataclass(frozen=True)
class MujocoSettings:
    """MuJoCo's settings: its solver's, converged for this protocol (docs/feasibility-probe.md), and the contact,
    finger and arm-servo values the module docstring's rules give.

    Attributes:
        timestep_s: Physics step.
        integrator: "implicitfast" handles actuator damping implicitly and stays stable.
        cone: "elliptic" friction cones, with impratio, keep grasps from creeping.
        impratio: Ratio of frictional to normal constraint impedance.
        iterations: Maximum main-solver iterations per step.
        tolerance: Solver tolerance for early termination.
        noslip_iterations: Iterations of MuJoCo's no-slip solver after the main solver: 50. Its
            soft friction let a held object creep under a steady torque about the closing axis
            (the pivot check's bar turned 2.3 to 3.7 degrees at 0.8 of the analytic threshold,
            where it must hold); the no-slip solver, MuJoCo's remedy for creeping friction,
            removes it (0.05 degrees there; lost from 1.1, at both frictions). 50 is the smallest
            of 5, 10, 20, 50 whose pivot trials all came out as at 100 (docs/analytic-checks.md).
            It does not mend the twist-out's holding too much. 0: off (the model before
            2026-12-24).
        contact_timeconst_s: Time constant of every contact (the geoms' default solref): 4 ms,
            the shortest MuJoCo takes at the default 2 ms step (2 steps), so that contacts are
            as hard as its soft constraints allow.
        contact_dampratio: Damping ratio of every contact (the geoms' default solref): 1,
            critical, so that a contact does not bounce.
        hard_timeconst_s: Time constant of the finger coupling and the finger limits (their
            solref): the shortest MuJoCo takes at the default 2 ms step (2 steps), so that they
            are as rigid as its soft constraints allow and match PyBullet's gear constraint and
            hard limits (measured: docs/results/2026-12-15-one-physical-system.md, step 4).
        hard_dampratio: Damping ratio of the finger coupling and limits (their solref): 1,
            critical.
        hard_impedance_min: Impedance of the finger coupling and limits at no violation
            (solimp's dmin): near 1, so that they take nearly their whole force at once.
        hard_impedance_max: Impedance of the finger coupling and limits once violated by the
            width (solimp's dmax): nearer 1 still.
        hard_impedance_width_m: Violation over which the finger coupling's and limits'
            impedance goes from dmin to dmax (solimp's width): 0.1 mm.
        sliding_friction_robot: Sliding friction of the robot's and the table's geoms, MuJoCo's
            default: the object's geoms have the higher priority, so every object contact has
            the object's friction, and this one acts only where the robot touches the table.
        torsional_friction_robot_m: Torsional friction of the robot's and the table's geoms,
            MuJoCo's default, unused: their contacts with each other have condim 3, and object
            contacts take the object's.
        rolling_friction_robot_m: Rolling friction of the robot's and the table's geoms, MuJoCo's
            default, unused likewise.
        object_condim: Contact dimensionality of the object's geoms: 4, sliding and torsional
            friction (the scene's torsional_friction_m) and no rolling friction, as in PyBullet.
        servo_rigidity: The arm servo's damping kv, in units of each arm joint's inertia per
            step (kv = R M / dt): 1, the largest round value under 2, a rule of stability, not
            of agreement. The implicit integrator then closes half of the joint's velocity
            error each step, and a step in which the actuator saturates (MuJoCo then integrates
            it explicitly) stays stable, which needs kv dt / M < 2: with R = 100 the saturated
            arm chattered between its effort limits.
        robot_gravcomp: Gravity compensation of every robot body (gravcomp): 1, its whole
            weight, which the arm joints' actuators carry (actuatorgravcomp), so that it counts
            against their effort limit as the weight does against PyBullet's motors (the finger
            joints, which have no such flag, take their share as a passive force).
        finger_kp_n_per_m: Position gain of the finger actuator, stiff: commanded past the
            closed limit, the fingers squeeze with the actuator's force limit (the scene's
            gripper_force_n), not with this gain.
        finger_target_min_m: Smallest finger position target the actuator takes (ctrlrange):
            below the protocol's closing target, so that it clamps none of its commands.
        finger_target_max_m: Largest finger position target the actuator takes (ctrlrange):
            above the fingers' open limit, so that it clamps none of the protocol's commands.
        fingertip_torsional_friction: Whether the fingertip cylinders' contacts with the object
            take the scene's torsional friction: no. MuJoCo resolves a fingertip's line contact
            into a point at each end of each of its segments, sharing the load equally; their
            sliding friction alone resists a turn about the contact normal with 5/18 mu N L, 1.11
            times the line's torsional grip mu N L / 4 (`Scene.torsional_friction_m`), and the
            scene's coefficient at every point on top of that made it 1.55 times (the twist-out
            check held the box at 1.5 times its analytic threshold: docs/analytic-checks.md).
            Off, those contacts are explicit pairs with the object's sliding friction and condim
            and a torsional coefficient of 0 (MuJoCo's floor, 1e-5 m, in effect none); on, they
            take the object's condim and torsional friction as its other contacts do (the model
            before 2026-12-23).
    """

    timestep_s: float = timestep(0.002)
    integrator: str = setting("implicitfast", Limits(choices=("Euler", "RK4", "implicit", "implicitfast")))
    cone: str = setting("elliptic", Limits(choices=("pyramidal", "elliptic")))
    impratio: float = setting(10.0, Limits(0.0, low_open=True))
    iterations: int = setting(100, Limits(1, 100_000))
    tolerance: float = setting(1e-8, Limits(0.0))
    noslip_iterations: int = setting(50, Limits(0, 100_000))
    contact_timeconst_s: float = setting(0.004, Limits(0.0, low_open=True))
    contact_dampratio: float = setting(1.0, Limits(0.0, low_open=True))
    hard_timeconst_s: float = setting(0.004, Limits(0.0, low_open=True))
    hard_dampratio: float = setting(1.0, Limits(0.0, low_open=True))
    hard_impedance_min: float = setting(0.99, Limits(0.0, 1.0, low_open=True, high_open=True))
    hard_impedance_max: float = setting(0.999, Limits(0.0, 1.0, low_open=True, high_open=True))
    hard_impedance_width_m: float = setting(0.0001, Limits(0.0, low_open=True))
    sliding_friction_robot: float = setting(1.0, Limits(0.0))
    torsional_friction_robot_m: float = setting(0.005, Limits(0.0))
    rolling_friction_robot_m: float = setting(0.0001, Limits(0.0))
    object_condim: int = setting(4, Limits(choices=(1, 3, 4, 6)))
    servo_rigidity: float = setting(1.0, Limits(0.0, low_open=True))
    robot_gravcomp: float = setting(1.0, Limits(0.0))
    finger_kp_n_per_m: float = setting(5000.0, Limits(0.0, low_open=True))
    finger_target_min_m: float = setting(-0.01)
    finger_target_max_m: float = setting(0.03)
    fingertip_torsional_friction: bool = False


def _consecutive(addresses: np.ndarray) -> slice | np.ndarray:
    """A slice over the addresses where they are consecutive (reading through it is cheaper), else
    the addresses themselves: the same elements either way."""
    first = int(addresses[0])
    if np.array_equal(addresses, np.arange(first, first + len(addresses))):
        return slice(first, first + len(addresses))
    return addresses


def describe_settings(settings: MujocoSettings = MujocoSettings()) -> dict:
    """The settings as results files record them."""
    return {"engine": "mujoco", "version": mujoco.__version__, **asdict(settings)}


def _vec(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _quat(rotation: np.ndarray) -> str:
    return _vec(matrix_to_quat(rotation))


def _geom(shape: Collision, rgba, extra: str = "") -> str:
    pos, quat = shape.transform[:3, 3], _quat(shape.transform[:3, :3])
    if shape.kind == "box":
        size = f'type="box" size="{_vec(np.asarray(shape.size) / 2.0)}"'
    else:
        size = f'type="cylinder" size="{shape.size[0]:.9g} {shape.size[1] / 2.0:.9g}"'
    return f'<geom {size} pos="{_vec(pos)}" quat="{quat}" rgba="{_vec(rgba)}" {extra}/>'


def scene_to_mjcf(scene: Scene, settings: MujocoSettings) -> str:
    """The whole scene as one MJCF document."""
    robot, obj = scene.robot, scene.obj
    children: dict[str, list] = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint)
    links = {link.name: link for link in robot.links}
    finger_links = set(robot.finger_links)
    fingers = {robot.left_finger, robot.right_finger}
    # The robot's and the table's friction, and the finger coupling's and limits' softness.
    robot_friction = _vec((settings.sliding_friction_robot, settings.torsional_friction_robot_m,
                           settings.rolling_friction_robot_m))
    hard_solref = _vec((settings.hard_timeconst_s, settings.hard_dampratio))
    hard_solimp = _vec((settings.hard_impedance_min, settings.hard_impedance_max, settings.hard_impedance_width_m))
    robot_geom = f'contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" friction="{robot_friction}"'
    fingertip_geom = robot_geom if settings.fingertip_torsional_friction else (
        f'contype="{FINGERTIP_CONTYPE}" conaffinity="{FINGERTIP_CONAFFINITY}" friction="{robot_friction}"')
    fingertips: list[str] = []

    def geoms(link) -> list[str]:
        out = []
        rgba = FINGER_RGBA if link.name in finger_links else ROBOT_RGBA
        for shape in link.collisions:
            if link.name in finger_links and shape.kind == "cylinder":
                name = f"fingertip{len(fingertips)}"
                fingertips.append(name)
                out.append(_geom(shape, rgba, f'name="{name}" {fingertip_geom}'))
            else:
                out.append(_geom(shape, rgba, robot_geom))
        return out

    def body(name: str, pos: np.ndarray, rotation: np.ndarray, joint_xml: str) -> str:
        link = links[name]
        parts = [
            f'<body name="{name}" pos="{_vec(pos)}" quat="{_quat(rotation)}" '
            f'gravcomp="{settings.robot_gravcomp:.9g}">',
            joint_xml,
            f'<inertial pos="{_vec(link.com)}" mass="{link.mass:.9g}" diaginertia="{_vec(link.inertia)}"/>',
        ]
        parts += geoms(link)
        for joint in children.get(name, []):
            kind = "slide" if joint.kind == "prismatic" else "hinge"
            # The fingers' limits are as hard as MuJoCo's constraints get (PyBullet's are hard).
            hard = f' solreflimit="{hard_solref}" solimplimit="{hard_solimp}"' if joint.name in fingers else ""
            # The arm's actuators carry the arm's weight within their effort limit, as PyBullet's motors do.
            if joint.name in robot.arm_joints:
                hard += f' actuatorgravcomp="true" actuatorfrcrange="{-joint.effort:.9g} {joint.effort:.9g}"'
            joint_el = (
                f'<joint name="{joint.name}" type="{kind}" axis="{_vec(joint.axis)}" limited="true" '
                f'range="{joint.lower:.9g} {joint.upper:.9g}" damping="{joint.damping:.9g}" '
                f'{hard}/>'
            )
            parts.append(body(joint.child, joint.origin[:3, 3], joint.origin[:3, :3], joint_el))
        parts.append("</body>")
        return "\n".join(parts)

    robot_xml = body(robot.root, scene.base[:3, 3], scene.base[:3, :3], "")

    assets, object_geoms = [], []
    for i, part in enumerate(obj.parts):
        assets.append(
            f'<mesh name="part{i}" vertex="{_vec(np.asarray(part.vertices).ravel())}" '
            f'face="{" ".join(str(int(v)) for v in np.asarray(part.faces).ravel())}"/>'
        )
        object_geoms.append(
            f'<geom name="part{i}" type="mesh" mesh="part{i}" rgba="{_vec(obj.rgba)}" priority="1" '
            f'condim="{settings.object_condim}" '
            f'friction="{obj.friction:.9g} {scene.torsional_friction_m:.9g} {scene.rolling_friction_m:.9g}" '
            f'contype="{OBJECT_CONTYPE}" '
            f'conaffinity="{OBJECT_CONAFFINITY}" density="0"/>'
        )
    # The fingertips' contacts with the object, where they have no torsional friction of their own.
    contact_solref = _vec((settings.contact_timeconst_s, settings.contact_dampratio))
    no_torsion = _vec((obj.friction, obj.friction, 0.0, scene.rolling_friction_m, scene.rolling_friction_m))
    pairs = [] if settings.fingertip_torsional_friction else [
        f'<pair geom1="{tip}" geom2="part{i}" condim="{settings.object_condim}" friction="{no_torsion}" '
        f'solref="{contact_solref}"/>'
        for tip in fingertips for i in range(len(obj.parts))
    ]

    actuators = []
    for name in robot.arm_joints:
        effort = robot.joint(name).effort
        # The gains are set once the joint inertias are known (MujocoBackend._set_servo_gains).
        actuators.append(
            f'<position name="{name}" joint="{name}" kp="{_UNSET_GAIN}" kv="{_UNSET_GAIN}" '
            f'forcelimited="true" forcerange="{-effort:.9g} {effort:.9g}"/>'
        )
    force = scene.gripper_force_n
    actuators.append(
        f'<position name="fingers" joint="{robot.left_finger}" kp="{settings.finger_kp_n_per_m}" '
        f'forcelimited="true" forcerange="{-force:.9g} {force:.9g}" '
        f'ctrlrange="{_vec((settings.finger_target_min_m, settings.finger_target_max_m))}" ctrllimited="true"/>'
    )

    cam, light, table = scene.camera, scene.lighting, scene.table
    direction = np.asarray(light.direction) / np.linalg.norm(light.direction)
    return f"""
<mujoco model="hagbench">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{settings.timestep_s:.9g}" integrator="{settings.integrator}" cone="{settings.cone}"
          impratio="{settings.impratio:.9g}" iterations="{settings.iterations}" tolerance="{settings.tolerance:.9g}"
          noslip_iterations="{settings.noslip_iterations}" gravity="{_vec(GRAVITY)}"/>
  <visual>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <rgba haze="{_vec(BACKGROUND_RGB)} 1"/>
    <global offwidth="{cam.size_px}" offheight="{cam.size_px}"/>
  </visual>
  <default>
    <geom solref="{contact_solref}"/>
  </default>
  <asset>
    {"".join(assets)}
  </asset>
  <worldbody>
    <light directional="true" dir="{_vec(direction)}" pos="0 0 2" castshadow="false"
           ambient="{light.ambient} {light.ambient} {light.ambient}"
           diffuse="{light.diffuse} {light.diffuse} {light.diffuse}" specular="0 0 0"/>
    <camera name="top" pos="{_vec(cam.eye)}" xyaxes="1 0 0 0 1 0" fovy="{cam.fovy_deg:.9g}"/>
    <geom name="table" type="box" size="{_vec(table.half_extents)}" pos="0 0 {-table.half_extents[2]:.9g}"
          rgba="{_vec(table.rgba)}" contype="{TABLE_CONTYPE}" conaffinity="{TABLE_CONAFFINITY}"
          friction="{robot_friction}"/>
    <body name="object" pos="{_vec(scene.object_position)}" quat="{_vec(scene.object_quaternion)}">
      <freejoint name="object"/>
      <inertial pos="0 0 0" mass="{obj.mass_kg:.9g}" diaginertia="{_vec(obj.inertia_diag)}"/>
      {"".join(object_geoms)}
    </body>
    {robot_xml}
  </worldbody>
  <contact>
    {"".join(pairs)}
  </contact>
  <equality>
    <joint joint1="{robot.right_finger}" joint2="{robot.left_finger}" polycoef="0 -1 0 0 0"
           solref="{hard_solref}" solimp="{hard_solimp}"/>
  </equality>
  <actuator>
    {"".join(actuators)}
  </actuator>
</mujoco>
"""


class MujocoBackend(Backend):
    """The scene in MuJoCo."""

    name = "mujoco"

    def __init__(self, scene: Scene, settings: MujocoSettings = MujocoSettings()):
        super().__init__(scene)
        self.settings = settings
        self.timestep_s = settings.timestep_s
        self.model = mujoco.MjModel.from_xml_string(scene_to_mjcf(scene, settings))
        self.data = mujoco.MjData(self.model)
        robot = scene.robot
        model = self.model
        self._arm_qpos = np.array([model.joint(n).qposadr[0] for n in robot.arm_joints])
        self._arm_dof = np.array([model.joint(n).dofadr[0] for n in robot.arm_joints])
        self._finger_qpos = [model.joint(robot.left_finger).qposadr[0], model.joint(robot.right_finger).qposadr[0]]
        self._finger_dof = [model.joint(robot.left_finger).dofadr[0], model.joint(robot.right_finger).dofadr[0]]
        self._object_body = model.body("object").id
        self._object_qpos = model.joint("object").qposadr[0]
        self._object_dof = model.joint("object").dofadr[0]
        self._left_body = model.body(robot.finger_links[0]).id
        self._right_body = model.body(robot.finger_links[1]).id
        self._table_geom = model.geom("table").id
        self._n_arm = len(robot.arm_joints)
        self._link_bodies = {link.name: model.body(link.name).id for link in robot.links}
        self._renderer: mujoco.Renderer | None = None
        self._view_renderer: tuple[tuple[int, int], mujoco.Renderer] | None = None
        self._state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        # mj_step leaves data.xpos at the positions it started from; link_poses() runs the
        # kinematics of the current qpos here, so that the simulation's own data stays untouched.
        self._kinematics = mujoco.MjData(model)
        # The queries read these views of the simulation's own arrays (the buffers live as long as
        # self.data), through slices where the addresses are consecutive: each lookup and copy
        # comes after many steps, when nothing of it is in the CPU's caches.
        self._qpos = self.data.qpos
        self._arm_read = _consecutive(self._arm_qpos)
        self._object_pose_read = slice(self._object_qpos, self._object_qpos + 7)
        self._motion_read = np.concatenate([np.arange(self._object_qpos, self._object_qpos + 7), self._arm_qpos])
        self._warning_counts = self.data.warning.number
        self._geom_body = model.geom_bodyid
        self._set_servo_gains()
        self.reset()

    def _set_servo_gains(self) -> None:
        """The arm actuators' kv and kp = kv / T, from each joint's inertia (the diagonal of the
        joint-space inertia, everything outboard of the joint included) in the grasping posture
        every plan starts from (the planner's seed)."""
        model, data = self.model, self.data
        mujoco.mj_resetData(model, data)
        data.qpos[self._arm_qpos] = planner_for(self.scene).seed_q
        mujoco.mj_forward(model, data)
        inertia = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, inertia)
        kv = self.settings.servo_rigidity * np.diag(inertia)[self._arm_dof] / model.opt.timestep
        kp = kv / self.scene.arm_servo_time_constant_s
        actuators = np.arange(self._n_arm)
        model.actuator_gainprm[actuators, 0] = kp
        model.actuator_biasprm[actuators, 1] = -kp
        model.actuator_biasprm[actuators, 2] = -kv

    def place_object(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        self.model.qpos0[self._object_qpos : self._object_qpos + 3] = position
        self.model.qpos0[self._object_qpos + 3 : self._object_qpos + 7] = quaternion
        self.object_rest_position = np.asarray(position, dtype=float).copy()
        self.object_rest_quaternion = np.asarray(quaternion, dtype=float).copy()
        self.reset()

    def reset(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.xfrc_applied[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def step(self, n_steps: int) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n_steps)

    def set_configuration(self, q_arm: np.ndarray, finger_opening: float) -> None:
        data = self.data
        data.qpos[self._arm_qpos] = q_arm
        data.qpos[self._finger_qpos[0]] = finger_opening
        data.qpos[self._finger_qpos[1]] = -finger_opening
        data.qvel[self._arm_dof] = 0.0
        data.qvel[self._finger_dof] = 0.0
        self.command_arm(q_arm)
        self.command_fingers(finger_opening)
        mujoco.mj_forward(self.model, data)

    def command_arm(self, q_arm: np.ndarray) -> None:
        self.data.ctrl[: self._n_arm] = q_arm

    def command_fingers(self, opening: float) -> None:
        self.data.ctrl[self._n_arm] = opening

    def drive_arm(self, references: np.ndarray) -> None:
        model, data, arm = self.model, self.data, self.data.ctrl[: self._n_arm]
        for q in references:
            arm[:] = q
            mujoco.mj_step(model, data)

    def drive_fingers(self, references: np.ndarray) -> None:
        model, data, ctrl, finger = self.model, self.data, self.data.ctrl, self._n_arm
        for opening in references:
            ctrl[finger] = opening
            mujoco.mj_step(model, data)

    def apply_object_force(self, force_n: np.ndarray) -> None:
        self.data.xfrc_applied[self._object_body, :3] = force_n
        self.data.xfrc_applied[self._object_body, 3:] = 0.0

    def save_state(self) -> object:
        size = mujoco.mj_stateSize(self.model, self._state_spec)
        state = np.empty(size)
        mujoco.mj_getState(self.model, self.data, state, self._state_spec)
        # The warning counters are not part of MuJoCo's state, but diverged() reads them.
        warnings = tuple(self.data.warning.number.tolist())
        return (state, float(self.data.time), warnings)

    def restore_state(self, state: object) -> None:
        values, _, warnings = state
        mujoco.mj_setState(self.model, self.data, values, self._state_spec)
        # A blow-up after the snapshot must not make the restored, sane state look diverged.
        self.data.warning.number[:] = warnings
        self.data.xfrc_applied[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def diverged(self) -> bool:
        # MuJoCo resets the data itself on a bad acceleration and counts a warning.
        bad = self._warning_counts[mujoco.mjtWarning.mjWARN_BADQACC] > 0
        return bool(bad or not np.isfinite(self._qpos).all())

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pose = self._qpos[self._object_pose_read].copy()  # one copy; position and quaternion view it
        return pose[:3], pose[3:]

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        qvel = self.data.qvel[self._object_dof : self._object_dof + 6]
        # A free joint's angular velocity is in the body frame; rotate it to the world.
        rotation = self.data.xmat[self._object_body].reshape(3, 3)
        return qvel[:3].copy(), rotation @ qvel[3:]

    def arm_positions(self) -> np.ndarray:
        return self._qpos[self._arm_read].copy()

    def motion_state(self) -> np.ndarray:
        return self._qpos[self._motion_read]  # one copy of the object's pose and the arm's joints

    def finger_positions(self) -> tuple[float, float]:
        return float(self.data.qpos[self._finger_qpos[0]]), float(self.data.qpos[self._finger_qpos[1]])

    def contacts(self) -> Contacts:
        model, data = self.model, self.data
        n = data.ncon
        if n == 0:
            return Contacts(False, False, False)
        # Column access over all contacts at once: a Python loop over them dominated traced runs.
        contact = data.contact
        geoms = contact.geom[:n]
        bodies = model.geom_bodyid[geoms]
        # Touching is distance <= 0, the rule of every engine (a geom margin would report nearer ones).
        mine = ((bodies[:, 0] == self._object_body) | (bodies[:, 1] == self._object_body)) & (contact.dist[:n] <= 0.0)
        if not mine.any():
            return Contacts(False, False, False)
        bodies, geoms = bodies[mine], geoms[mine]
        on_left = (bodies[:, 0] == self._left_body) | (bodies[:, 1] == self._left_body)
        on_right = (bodies[:, 0] == self._right_body) | (bodies[:, 1] == self._right_body)
        on_finger = on_left | on_right
        return Contacts(
            left_finger=bool(on_left.any()),
            right_finger=bool(on_right.any()),
            table=bool((geoms == self._table_geom).any()),
            points=tuple(map(tuple, contact.pos[:n][mine].tolist())),
            finger_normals=tuple(map(tuple, contact.frame[:n, :3][mine][on_finger].tolist())),
        )

    def finger_normals(self) -> tuple[tuple[float, float, float], ...]:
        # contacts()'s finger normals, in its order, without its points and flags.
        data = self.data
        n = data.ncon
        if n == 0:
            return ()
        contact = data.contact
        bodies = self._geom_body[contact.geom[:n]]
        on_finger = ((bodies == self._left_body) | (bodies == self._right_body)).any(axis=1)
        chosen = on_finger & (bodies == self._object_body).any(axis=1) & (contact.dist[:n] <= 0.0)
        if not chosen.any():
            return ()
        return tuple(map(tuple, contact.frame[:n, :3][chosen].tolist()))

    def fingers_touching(self) -> tuple[bool, bool]:
        # contacts()'s two finger flags, without its points and normals.
        data = self.data
        n = data.ncon
        if n == 0:
            return False, False
        contact = data.contact
        bodies = self._geom_body[contact.geom[:n]]
        mine = (bodies == self._object_body).any(axis=1) & (contact.dist[:n] <= 0.0)
        return bool(((bodies == self._left_body).any(axis=1) & mine).any()), \
            bool(((bodies == self._right_body).any(axis=1) & mine).any())

    def link_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        kinematics = self._kinematics
        kinematics.qpos[:] = self.data.qpos
        mujoco.mj_kinematics(self.model, kinematics)
        return {
            name: (kinematics.xpos[i].copy(), kinematics.xquat[i].copy()) for name, i in self._link_bodies.items()
        }

    def render(self) -> np.ndarray:
        if self._renderer is None:
            size = self.scene.camera.size_px
            self._renderer = mujoco.Renderer(self.model, size, size)
        self._renderer.update_scene(self.data, camera="top")
        return self._renderer.render().copy()

    def render_view(self, eye: np.ndarray, target: np.ndarray, width_px: int = 480, height_px: int = 360,
                    fovy_deg: float = 45.0) -> np.ndarray:
        key = (width_px, height_px)
        if self._view_renderer is None or self._view_renderer[0] != key:
            if self._view_renderer is not None:
                self._view_renderer[1].close()
            self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width_px)
            self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height_px)
            self._view_renderer = (key, mujoco.Renderer(self.model, height_px, width_px))
        renderer = self._view_renderer[1]
        eye, target = np.asarray(eye, dtype=float), np.asarray(target, dtype=float)
        forward = target - eye
        distance = float(np.linalg.norm(forward))
        forward /= distance
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = target
        camera.distance = distance
        camera.azimuth = math.degrees(math.atan2(forward[1], forward[0]))
        camera.elevation = math.degrees(math.asin(forward[2]))
        self.model.vis.global_.fovy = fovy_deg
        renderer.update_scene(self.data, camera=camera)
        return renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._view_renderer is not None:
            self._view_renderer[1].close()
            self._view_renderer = None


ENGINE = MujocoBackend
SETTINGS = MujocoSettings
