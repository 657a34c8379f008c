"""PyBullet backend: loads the scene into a DIRECT client and translates the backend interface.

PyBullet specifics handled here, and only here:
- friction: PyBullet multiplies two bodies' coefficients, so the robot and table get 1.0 and
  every object contact then has the object's friction, as in MuJoCo;
- the default lateral friction (0.5) and damping (0.04) are replaced explicitly;
- the object's inertia is set explicitly (PyBullet would give a compound a bounding-box one),
  and its convex parts are passed as OBJ files, which createCollisionShapeArray accepts;
- the collision shapes are the scene's, at their size: the URDF's cylinders load as true
  cylinders (URDF_USE_IMPLICIT_CYLINDER; otherwise faceted hulls), whose margin, like a box's,
  lies inside the shape, and the object's convex parts get no margin (PyBullet's 1 mm lies
  outside a hull, so the object rested 1 mm high and was 2 mm wider), as in MuJoCo;
- the finger pair is coupled by a gear constraint (right = -left), as the URDF's mimic joint;
  the finger motor has no speed cap of its own: the protocol's closing ramp sets the speed in
  every engine;
- the arm's servo law (the scene's: velocity (q_target - q) / T, torque-limited) is the joint
  motor itself, with position gain step / T and velocity gain 1, its impulse clamped at the
  joint's effort; so T stays the same whatever the step;
- an external force lasts one step, so pushes re-apply it every step;
- restoreState sets positions and velocities but keeps the contact manifolds (their points,
  friction anchors and warm-start impulses), so the motion after a restore depended on what ran
  before it in the process (bullet3 #2982, #4387): every reset and restore therefore drops them
  (see `_forget_contacts`), and an episode's outcome depends only on its inputs;
- a saved state lives in the engine until it is removed, and PyBullet reuses a removed state's
  id, so each snapshot is a handle that removes its state when the handle is dropped, never
  before (reset() keeps every snapshot that is still referenced);
- a blow-up leaves non-finite bounds in PyBullet's broadphase that restoreState does not mend
  (the object then falls through the table in every later episode), so after one the world is
  built again, which loses the saved states: restoring one of them raises BackendError;
- torsional friction (the scene's, as in MuJoCo) is spinning friction on the object's contacts
  with the robot and none on its contacts with the table (`table_spinning_friction`): PyBullet
  combines spinning friction as spin_a * friction_b + spin_b * friction_a, so the object gets
  none, each robot link torsional_friction_m / mu (with the object's friction mu, the robot's 1,
  that gives the scene's coefficient exactly), and the table none.

Every number PyBullet's physics takes here is a `PybulletSettings` field or a fact of the scene
(docs/engine-settings.md lists them).
"""

from __future__ import annotations

import hashlib
import itertools
import os
import sys
import weakref
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from backends.base import Backend, BackendError, Contacts
from backends.engines.settings import Limits, setting, timestep
from backends.world.scene import FINGER_RGBA, GRAVITY, ROBOT_RGBA, Scene
from backends.world.transforms import matrix_to_quat, wxyz_to_xyzw, xyzw_to_wxyz
from objects.support.files import cache_dir, write_atomic


def _import_pybullet():
    """Import pybullet without the "pybullet build time" banner it writes to stderr on import,
    which every worker process would print into the progress bar."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            import pybullet as module
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return module


pybullet = _import_pybullet()

# Bullet's broadphase filter groups (btBroadphaseProxy): what PyBullet gives a body by default,
# a dynamic one colliding with all and a fixed one with all but the other fixed ones.
_DYNAMIC_FILTER = (1, -1)
_STATIC_FILTER = (2, -1 ^ 2)


@dataclass(frozen=True)
class PybulletSettings:
    """PyBullet's solver settings, chosen against friction creep rather than by step size alone.

    PyBullet does not converge as its step shrinks on this protocol: a held object creeps down
    between the pads, more the smaller the step (over one lift: 0.6 cm at 1/240 s, 3.5 cm at
    1/480 s, 7 cm at 1 ms, for a bottle weighing 1.5 N in pads that hold 9.6 N). Friction anchors
    cut the creep but not its growth, so finer steps drop more grasps (bottle success 0.35 at
    1/240 s, 0.17 at 1/480 s, 0.03 at 1 ms; MuJoCo 0.30, the same at 2 ms and 1 ms). 1/240 s
    with 150 iterations and anchors holds the analytic 2 mu N friction limit and agrees best
    with MuJoCo (88-90% of grasp outcomes on the bottle and the stick).

    Attributes:
        timestep_s: Physics step (PyBullet's default is 1/240 s).
        solver_iterations: Constraint-solver iterations (PyBullet's default is 50).
        lateral_friction_robot: Friction of robot and table, multiplied with the object's.
        linear_damping: Object linear damping (PyBullet's default is 0.04; MuJoCo has none).
        angular_damping: Object angular damping (PyBullet's default is 0.04; MuJoCo has none).
        friction_anchor: Positional friction correction on the object and the robot. Without it,
            a held object creeps down between the pads under loads far below 2 mu N, and creeps
            more the smaller the step (3.5 cm over a lift at 1/480 s).
        spinning_friction_robot_m: Spinning friction of robot and table beyond what the object's
            contacts need: 0. PyBullet combines spinning friction as spin_object * friction_robot
            + friction_object * spin_robot; the robot's links get torsional_friction_m / mu on
            top of this, so that the object's contacts with the robot have the scene's torsional
            friction exactly.
        table_spinning_friction: Whether the object's contacts with the table take the scene's
            torsional friction too: no. Bullet solves spinning friction apart from sliding
            friction, each to its own limit, so a base that slides on the table still resists
            turning with the whole of it, and a cylinder one finger pushes across the table
            slid without turning, where any rigid base must turn (the walk check,
            docs/analytic-checks.md); a flat face on the table resists turning by the spread of
            its contact points. On, the object itself takes the coefficient, on every contact
            (the model until 2026-12-24).
        rolling_friction_robot_m: Rolling friction of robot and table: 0, since PyBullet combines
            rolling friction as it does spinning friction, so that the object's contacts have the
            scene's rolling friction (none).
        object_collision_margin_m: Collision margin of the object's convex parts: 0, since
            PyBullet's default 1 mm lies outside a hull (the object rested 1 mm high and was 2 mm
            wider than in the other engines).
        coupling_force_n: Largest force of the gear constraint that couples the two fingers
            (right = -left): far above the grip force (the scene's gripper_force_n), so that the
            coupling holds as the URDF's mimic joint does.
        arm_velocity_gain: Velocity gain of the arm's joint motors: 1, so that the motor drives
            each joint at position_gain * (target - q) / step (btMultiBodyJointMotor), the
            scene's servo law with the position gain step / T.
    """

    timestep_s: float = timestep(1.0 / 240.0)
    solver_iterations: int = setting(150, Limits(1, 100_000))
    lateral_friction_robot: float = setting(1.0, Limits(0.0))
    linear_damping: float = setting(0.0, Limits(0.0))
    angular_damping: float = setting(0.0, Limits(0.0))
    friction_anchor: bool = True
    spinning_friction_robot_m: float = setting(0.0, Limits(0.0))
    table_spinning_friction: bool = False
    rolling_friction_robot_m: float = setting(0.0, Limits(0.0))
    object_collision_margin_m: float = setting(0.0, Limits(0.0))
    coupling_force_n: float = setting(1000.0, Limits(0.0, low_open=True))
    arm_velocity_gain: float = setting(1.0, Limits(0.0))


def describe_settings(settings: PybulletSettings = PybulletSettings()) -> dict:
    """The settings as results files record them."""
    from importlib.metadata import version

    return {"engine": "pybullet", "version": version("pybullet"), **asdict(settings)}


def _write_once(path: Path, text: str) -> Path:
    """Write a generated file atomically unless an identical one is already there."""
    if path.exists():
        return path
    return write_atomic(path, text)


def _generated(text: str, suffix: str) -> Path:
    digest = hashlib.sha256(text.encode()).hexdigest()[:24]
    return _write_once(cache_dir() / "pybullet" / f"{digest}{suffix}", text)


def _part_obj_text(part: trimesh.Trimesh) -> str:
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(part.vertices)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(part.faces)]
    return "\n".join(lines) + "\n"


_BACKEND_SERIALS = itertools.count()


class _World:
    """One build of a backend's world in its physics client, and whether its saved states still
    exist (not once the client is closed, since its id is reused, nor once the world is rebuilt)."""

    __slots__ = ("client", "backend", "valid")

    def __init__(self, client: int, backend: int):
        self.client = client
        self.backend = backend
        self.valid = True


class _Snapshot:
    """An in-memory PyBullet state, removed from the engine once this handle is dropped."""

    __slots__ = ("world", "state_id", "__weakref__")

    def __init__(self, world: _World, state_id: int):
        self.world = world
        self.state_id = state_id
        finalizer = weakref.finalize(self, _remove_state, world, state_id)
        finalizer.atexit = False

    def __repr__(self) -> str:
        return f"<pybullet state {self.state_id} of client {self.world.client}>"


def _remove_state(world: _World, state_id: int) -> None:
    if world.valid:
        pybullet.removeState(state_id, physicsClientId=world.client)


class PybulletBackend(Backend):
    """The scene in PyBullet."""

    name = "pybullet"

    def __init__(self, scene: Scene, settings: PybulletSettings = PybulletSettings()):
        super().__init__(scene)
        self.settings = settings
        self.timestep_s = settings.timestep_s
        self.client = self._connect()
        self._world = _World(self.client, next(_BACKEND_SERIALS))
        self._call = lambda fn, *a, **k: fn(*a, physicsClientId=self.client, **k)
        self._force = np.zeros(3)
        self._build()
        self._initial_state = self._call(pybullet.saveState)

    def _connect(self) -> int:
        """A physics client for this backend: DIRECT (no window); a GUI variant overrides it."""
        return pybullet.connect(pybullet.DIRECT)

    # -- building -------------------------------------------------------------------------

    def _build(self) -> None:
        call, scene, settings = self._call, self.scene, self.settings
        call(pybullet.resetSimulation)
        call(pybullet.setGravity, *GRAVITY)
        # No substeps (numSubSteps 0): PyBullet's step is timestep_s, which the arm's position gain
        # (step / T) and the protocol's step counts read; overlapping pairs in a fixed order.
        call(pybullet.setPhysicsEngineParameter, fixedTimeStep=settings.timestep_s,
             numSolverIterations=settings.solver_iterations, numSubSteps=0, deterministicOverlappingPairs=1)

        half = scene.table.half_extents
        table_shape = call(pybullet.createCollisionShape, pybullet.GEOM_BOX, halfExtents=half)
        table_visual = call(pybullet.createVisualShape, pybullet.GEOM_BOX, halfExtents=half, rgbaColor=scene.table.rgba)
        # Mass 0: a static body.
        self.table = call(pybullet.createMultiBody, 0.0, table_shape, table_visual, [0.0, 0.0, -half[2]])

        obj = scene.obj
        files = [str(_generated(_part_obj_text(p), ".obj")) for p in obj.parts]
        zeros = [[0.0, 0.0, 0.0]] * len(files)
        identity = [[0.0, 0.0, 0.0, 1.0]] * len(files)
        shape = call(pybullet.createCollisionShapeArray, [pybullet.GEOM_MESH] * len(files),
                     fileNames=files, collisionFramePositions=zeros, collisionFrameOrientations=identity)
        visual = call(pybullet.createVisualShapeArray, [pybullet.GEOM_MESH] * len(files), fileNames=files,
                      visualFramePositions=zeros, visualFrameOrientations=identity)
        self.object = call(pybullet.createMultiBody, obj.mass_kg, shape, visual,
                           list(scene.object_position), wxyz_to_xyzw(scene.object_quaternion))
        call(pybullet.changeVisualShape, self.object, -1, rgbaColor=obj.rgba)
        # The torsional friction: the object's own (every contact), or the robot's alone (its
        # contacts with the robot only; see table_spinning_friction).
        object_spin = scene.torsional_friction_m if settings.table_spinning_friction else 0.0
        robot_spin = settings.spinning_friction_robot_m + (
            0.0 if settings.table_spinning_friction or obj.friction <= 0.0
            else scene.torsional_friction_m / obj.friction)
        call(pybullet.changeDynamics, self.object, -1, mass=obj.mass_kg, localInertiaDiagonal=list(obj.inertia_diag),
             lateralFriction=obj.friction, spinningFriction=object_spin,
             rollingFriction=scene.rolling_friction_m, linearDamping=settings.linear_damping,
             angularDamping=settings.angular_damping, frictionAnchor=int(settings.friction_anchor),
             collisionMargin=settings.object_collision_margin_m)
        call(pybullet.changeDynamics, self.table, -1, lateralFriction=settings.lateral_friction_robot,
             spinningFriction=settings.spinning_friction_robot_m, rollingFriction=settings.rolling_friction_robot_m)

        robot = scene.robot
        urdf = _generated(robot.to_urdf(ROBOT_RGBA, FINGER_RGBA), ".urdf")
        base_position = scene.base[:3, 3]
        base_quat = wxyz_to_xyzw(matrix_to_quat(scene.base[:3, :3]))
        self.robot = call(pybullet.loadURDF, str(urdf), list(base_position), base_quat, useFixedBase=True,
                          flags=pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER)
        self._joint_index: dict[str, int] = {}
        self._link_index: dict[str, int] = {robot.root: -1}
        for i in range(call(pybullet.getNumJoints, self.robot)):
            info = call(pybullet.getJointInfo, self.robot, i)
            self._joint_index[info[1].decode()] = i
            self._link_index[info[12].decode()] = i
        # Damping is a base-only property in changeDynamics: passing it for a link makes PyBullet
        # drop the whole call, friction included, without a word. The robot's base is fixed.
        for index in self._link_index.values():
            call(pybullet.changeDynamics, self.robot, index, lateralFriction=settings.lateral_friction_robot,
                 spinningFriction=robot_spin, rollingFriction=settings.rolling_friction_robot_m,
                 frictionAnchor=int(settings.friction_anchor))
        for index in self._link_index.values():
            if call(pybullet.getDynamicsInfo, self.robot, index)[1] != settings.lateral_friction_robot:
                raise RuntimeError("PyBullet did not take the robot's friction")
        for name, index in self._joint_index.items():
            call(pybullet.changeDynamics, self.robot, index, jointDamping=robot.joint(name).damping)
            # Disable PyBullet's default velocity motors; the commanded joints get theirs below.
            call(pybullet.setJointMotorControl2, self.robot, index, pybullet.VELOCITY_CONTROL, force=0.0)
        self._arm = [self._joint_index[n] for n in robot.arm_joints]
        self._arm_effort = [robot.joint(n).effort for n in robot.arm_joints]
        self._left = self._joint_index[robot.left_finger]
        self._right = self._joint_index[robot.right_finger]
        # Gear ratio 1 about the fingers' axes: the URDF's mimic joint (right = -left), kinematics, not a setting.
        gear = call(pybullet.createConstraint, self.robot, self._left, self.robot, self._right,
                    pybullet.JOINT_GEAR, [0, 1, 0], [0, 0, 0], [0, 0, 0])
        call(pybullet.changeConstraint, gear, gearRatio=1.0, maxForce=settings.coupling_force_n)
        # Every collision object and its default filter, for _forget_contacts (the robot's base is fixed).
        self._colliders = [(self.object, -1, _DYNAMIC_FILTER)] + [
            (self.robot, index, _STATIC_FILTER if index < 0 else _DYNAMIC_FILTER) for index in self._link_index.values()
        ]
        self._left_links = {self._link_index[robot.finger_links[0]]}
        self._right_links = {self._link_index[robot.finger_links[1]]}

        camera = scene.camera
        self._view = pybullet.computeViewMatrix(list(camera.eye), [camera.centre_x, camera.centre_y, 0.0], [0, 1, 0])
        self._projection = pybullet.computeProjectionMatrixFOV(camera.fovy_deg, 1.0, camera.near_m, camera.far_m)

    # -- the interface --------------------------------------------------------------------

    def _rebuild_if_blown_up(self) -> None:
        """Build the world again if the simulation has blown up (see the module docstring); the
        saved states are then gone."""
        if not self.diverged():
            return
        call = self._call
        self._world.valid = False
        self._world = _World(self.client, self._world.backend)
        self._build()
        call(pybullet.resetBasePositionAndOrientation, self.object, [float(v) for v in self.object_rest_position],
             wxyz_to_xyzw(self.object_rest_quaternion))
        call(pybullet.resetBaseVelocity, self.object, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        self._initial_state = call(pybullet.saveState)
        self._force = np.zeros(3)

    def place_object(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        call = self._call
        self._rebuild_if_blown_up()
        call(pybullet.restoreState, self._initial_state)
        call(pybullet.resetBasePositionAndOrientation, self.object, [float(v) for v in position],
             wxyz_to_xyzw(quaternion))
        call(pybullet.resetBaseVelocity, self.object, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        call(pybullet.removeState, self._initial_state)
        self._initial_state = call(pybullet.saveState)
        self.object_rest_position = np.asarray(position, dtype=float).copy()
        self.object_rest_quaternion = np.asarray(quaternion, dtype=float).copy()
        self.reset()

    def _forget_contacts(self) -> None:
        """Drop every cached contact manifold, so that the next step depends on the state alone.

        Setting a collider's filter makes PyBullet take it out of the broadphase and put it back,
        which removes its overlapping pairs and their manifolds; the filters set are PyBullet's
        defaults, so what collides with what is unchanged. The table is static and touches
        nothing but the object and the robot, whose pairs go with them.
        """
        for body, link, (group, mask) in self._colliders:
            self._call(pybullet.setCollisionFilterGroupMask, body, link, group, mask)

    def reset(self) -> None:
        self._rebuild_if_blown_up()
        self._call(pybullet.restoreState, self._initial_state)
        self._forget_contacts()
        self._force = np.zeros(3)

    def step(self, n_steps: int) -> None:
        call = self._call
        if not self._force.any():
            for _ in range(n_steps):
                call(pybullet.stepSimulation)
            return
        for _ in range(n_steps):
            position, _ = call(pybullet.getBasePositionAndOrientation, self.object)
            call(pybullet.applyExternalForce, self.object, -1, self._force.tolist(), position, pybullet.WORLD_FRAME)
            call(pybullet.stepSimulation)

    def set_configuration(self, q_arm: np.ndarray, finger_opening: float) -> None:
        call = self._call
        for index, value in zip(self._arm, q_arm, strict=True):
            call(pybullet.resetJointState, self.robot, index, float(value), 0.0)
        call(pybullet.resetJointState, self.robot, self._left, float(finger_opening), 0.0)
        call(pybullet.resetJointState, self.robot, self._right, -float(finger_opening), 0.0)
        self.command_arm(q_arm)
        self.command_fingers(finger_opening)

    def command_arm(self, q_arm: np.ndarray) -> None:
        self._command_arm([float(v) for v in q_arm])

    def _command_arm(self, targets: list[float]) -> None:
        # The motor drives each joint at velocity position_gain * (target - q) / step, with
        # velocity gain 1 (btMultiBodyJointMotor), up to the joint's effort: the scene's servo law.
        n = len(self._arm)
        gain = self.timestep_s / self.scene.arm_servo_time_constant_s
        pybullet.setJointMotorControlArray(
            self.robot, self._arm, pybullet.POSITION_CONTROL, targetPositions=targets, forces=self._arm_effort,
            positionGains=[gain] * n, velocityGains=[self.settings.arm_velocity_gain] * n, physicsClientId=self.client)

    def command_fingers(self, opening: float) -> None:
        self._call(pybullet.setJointMotorControl2, self.robot, self._left, pybullet.POSITION_CONTROL,
                   targetPosition=float(opening), force=self.scene.gripper_force_n)

    def drive_arm(self, references: np.ndarray) -> None:
        command, step = self._command_arm, self.step
        for targets in references.tolist():
            command(targets)
            step(1)

    def apply_object_force(self, force_n: np.ndarray) -> None:
        self._force = np.asarray(force_n, dtype=float).copy()

    def save_state(self) -> object:
        return _Snapshot(self._world, self._call(pybullet.saveState))

    def restore_state(self, state: object) -> None:
        if not isinstance(state, _Snapshot) or state.world.backend != self._world.backend:
            raise BackendError(f"not a snapshot saved by this PyBullet backend: {state!r}")
        self._rebuild_if_blown_up()
        if state.world is not self._world:
            raise BackendError("this snapshot is gone: PyBullet blew up after it was saved, and rebuilding "
                               "the world dropped every saved state")
        self._call(pybullet.restoreState, state.state_id)
        self._forget_contacts()
        self._force = np.zeros(3)

    def diverged(self) -> bool:
        position, orientation = self.object_pose()
        joints = self._call(pybullet.getJointStates, self.robot, [*self._arm, self._left, self._right])
        values = [*position, *orientation, *(value for joint in joints for value in joint[:2])]
        return not np.all(np.isfinite(values))

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        position, orientation = self._call(pybullet.getBasePositionAndOrientation, self.object)
        return np.array(position), xyzw_to_wxyz(orientation)

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        linear, angular = self._call(pybullet.getBaseVelocity, self.object)
        return np.array(linear), np.array(angular)

    def arm_positions(self) -> np.ndarray:
        states = self._call(pybullet.getJointStates, self.robot, self._arm)
        return np.array([s[0] for s in states])

    def finger_positions(self) -> tuple[float, float]:
        left, right = self._call(pybullet.getJointStates, self.robot, [self._left, self._right])
        return float(left[0]), float(right[0])

    def contacts(self) -> Contacts:
        # PyBullet also reports points within its contact margin that do not touch yet (distance
        # > 0); MuJoCo reports penetrating ones (distance <= 0) only. One rule: touching is <= 0.
        call = self._call
        left = right = False
        points, normals = [], []
        for contact in call(pybullet.getContactPoints, bodyA=self.object, bodyB=self.robot):
            if contact[8] > 0.0:
                continue
            points.append(tuple(contact[5]))
            on_left, on_right = contact[4] in self._left_links, contact[4] in self._right_links
            if on_left or on_right:
                normals.append(tuple(contact[7]))
            left |= on_left
            right |= on_right
        table_contacts = [c for c in call(pybullet.getContactPoints, bodyA=self.object, bodyB=self.table)
                          if c[8] <= 0.0]
        points += [tuple(c[5]) for c in table_contacts]
        return Contacts(left, right, bool(table_contacts), tuple(points), tuple(normals))

    def link_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        call = self._call
        poses = {}
        for name, index in self._link_index.items():
            if index < 0:
                position, orientation = call(pybullet.getBasePositionAndOrientation, self.robot)
            else:
                state = call(pybullet.getLinkState, self.robot, index, computeForwardKinematics=True)
                position, orientation = state[4], state[5]
            poses[name] = (np.array(position), xyzw_to_wxyz(orientation))
        return poses

    def render(self) -> np.ndarray:
        camera, light = self.scene.camera, self.scene.lighting
        # PyBullet's lightDirection points from the scene towards the light.
        towards_light = -np.asarray(light.direction) / np.linalg.norm(light.direction)
        _, _, rgba, _, _ = self._call(
            pybullet.getCameraImage, camera.size_px, camera.size_px, self._view, self._projection,
            renderer=pybullet.ER_TINY_RENDERER, lightDirection=towards_light.tolist(), lightColor=[1, 1, 1],
            lightAmbientCoeff=light.ambient, lightDiffuseCoeff=light.diffuse, lightSpecularCoeff=0.0, shadow=0,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(camera.size_px, camera.size_px, 4)[:, :, :3].copy()

    def render_view(self, eye: np.ndarray, target: np.ndarray, width_px: int = 480, height_px: int = 360,
                    fovy_deg: float = 45.0) -> np.ndarray:
        light = self.scene.lighting
        towards_light = -np.asarray(light.direction) / np.linalg.norm(light.direction)
        view = pybullet.computeViewMatrix([float(v) for v in eye], [float(v) for v in target], [0.0, 0.0, 1.0])
        projection = pybullet.computeProjectionMatrixFOV(fovy_deg, width_px / height_px, 0.02, 5.0)
        _, _, rgba, _, _ = self._call(
            pybullet.getCameraImage, width_px, height_px, view, projection, renderer=pybullet.ER_TINY_RENDERER,
            lightDirection=towards_light.tolist(), lightColor=[1, 1, 1], lightAmbientCoeff=light.ambient,
            lightDiffuseCoeff=light.diffuse, lightSpecularCoeff=0.0, shadow=0,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height_px, width_px, 4)[:, :, :3].copy()

    def close(self) -> None:
        self._world.valid = False  # its snapshots' ids mean nothing once the client id is reused
        if self.client is not None and pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)
        self.client = None


class PosePainter:
    """Draws another engine's scene state with PyBullet's TinyRenderer, a CPU rasterizer: the
    scene is built here once and never stepped; each picture first puts the object and the
    robot's joints where the other engine has them. So an engine with no renderer of its own
    (PhysX on a machine without Vulkan) gets pictures of its own state with the same camera,
    lights, colours and shapes as the PyBullet backend's."""

    def __init__(self, scene: Scene):
        self._backend = PybulletBackend(scene)

    def _show(self, position: np.ndarray, quaternion: np.ndarray, joints: dict[str, float]) -> None:
        backend = self._backend
        backend._call(pybullet.resetBasePositionAndOrientation, backend.object, [float(v) for v in position],
                      wxyz_to_xyzw(quaternion))
        for name, value in joints.items():
            backend._call(pybullet.resetJointState, backend.robot, backend._joint_index[name], float(value), 0.0)

    def render(self, position: np.ndarray, quaternion: np.ndarray, joints: dict[str, float]) -> np.ndarray:
        """The top-down camera image of the object at this pose and the robot at these joint values."""
        self._show(position, quaternion, joints)
        return self._backend.render()

    def render_view(self, position: np.ndarray, quaternion: np.ndarray, joints: dict[str, float],
                    eye: np.ndarray, target: np.ndarray, width_px: int, height_px: int,
                    fovy_deg: float) -> np.ndarray:
        """A picture for people (Backend.render_view) of the same state."""
        self._show(position, quaternion, joints)
        return self._backend.render_view(eye, target, width_px, height_px, fovy_deg)

    def close(self) -> None:
        self._backend.close()


ENGINE = PybulletBackend
SETTINGS = PybulletSettings
