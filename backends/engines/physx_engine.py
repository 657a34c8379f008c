"""PhysX backend (NVIDIA PhysX 5 on the CPU, through SAPIEN 3): builds the scene's bodies itself
and translates the backend interface into PhysX calls.

SAPIEN's renderer and URDF loader need a Vulkan device this project cannot count on, so the scene
is built from the project's `Scene` directly, with a PhysX system and no render system; the
camera image is drawn from this engine's poses by PyBullet's CPU rasterizer
(backends.engines.pybullet_engine.PosePainter), which never steps.

PhysX specifics handled here, and only here:
- friction: PhysX averages two materials' coefficients, so the robot and the table get the
  object's own coefficient and every object contact has the object's friction, as in the other
  engines; static and dynamic friction are the one coefficient, restitution is 0;
- torsional friction (the scene's coefficient) is PhysX's torsional patch radius: a friction
  patch held by one anchor resists turning about its normal up to radius * mu * N, so the
  object's shapes get a minimum patch radius of torsional_friction_m / mu (and no
  penetration-dependent part); a patch with two anchors resists turning through their spacing,
  as the other engines' several points do;
- the object's inertia and centre of mass are set explicitly (PhysX would compute them from the
  hulls with a uniform density), its convex parts are cooked from their vertices;
- collision filtering is SAPIEN's four groups: robot shapes ignore each other (group 2) and
  collide with the table and the object, which collide with everything, as MuJoCo's contype and
  conaffinity;
- the arm's servo law (the scene's: velocity (q_target - q) / T, torque-limited) is each joint's
  PhysX drive, an implicit spring-damper: damping kd = servo_rigidity times the joint's inertia
  per step, plus the URDF's joint damping, and stiffness kd / T, so that kp e - kd qdot =
  kd (e / T - qdot); the drive's force limit is the joint's effort, and it carries the arm's
  weight, as PyBullet's motors do;
- the finger pair is coupled by a fixed tendon (left + right = 0), as the URDF's mimic joint;
  the driven finger's drive is stiff and limited to the scene's grip force;
- an external force lasts one step, so pushes re-apply it every step;
- nothing sleeps (a sleeping body would wake on a force in a way that depends on its history);
- contacts: PhysX holds touching shapes at the rest offset, a fraction of a millimetre apart, so
  a point touches if it penetrates or carries an impulse; the points are sorted, since PhysX's
  order of contact pairs depends on memory;
- a saved state is the system's packed state (poses, velocities, joint values); PhysX also keeps
  contact caches and warm starts outside it, so every reset and restore builds the world again
  and unpacks the state into it (see `_rebuilt`), and an episode's outcome depends only on its
  inputs; the commands are set again after a restore, as the interface asks.

Every number PhysX's physics takes here is a `PhysxSettings` field or a fact of the scene
(docs/engine-settings.md lists them).
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np

from backends.base import Backend, BackendError, Contacts
from backends.engines.settings import Limits, setting, timestep
from backends.planning.planner import planner_for
from backends.world.robot import Collision, Joint
from backends.world.scene import GRAVITY, Scene
from backends.world.transforms import make_transform, quat_to_matrix


def _import_sapien():
    """Import SAPIEN without the warning it gives when the machine has no Vulkan loader: this
    backend makes no render system, so it needs none."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import sapien as module
    return module


sapien = _import_sapien()
physx = sapien.physx

# SAPIEN's collision groups: [collides-as, collides-with, ignore-if-shared, scene] (which shapes
# meet, not how they push).
ROBOT_GROUPS = [2, 1, 1, 0]
WORLD_GROUPS = [1, 3, 0, 0]


@dataclass(frozen=True)
class PhysxSettings:
    """PhysX's solver settings, chosen by convergence (docs/results/2026-12-17-physx-settings.md).

    The rule: of the settings tried, the cheapest whose grasp and push outcomes agree with a finer
    reference on at least 0.97 of candidates and 0.96 of (candidate, push) pairs (the other
    engines' noise floors), on 20 Baxter candidates per object, and that passes the analytic slip
    check (tests/test_analytic_checks.py). The reference first named, 1 ms with 64 position
    iterations, disagreed with every other setting on 5% of pushes, so 1 ms with 32 is the
    reference; against it 1 ms x 8 and 2 ms x 32 meet the agreement rule (0.98 / 0.973 both), and
    of the two only 2 ms x 32 holds the box below 0.8 of the friction bound (2.3 mm of slide;
    1 ms x 8 let it slide 24.5 mm). PGS at 2 ms with 32 iterations agreed on 0.94 / 0.92 only.
    Of the later analytic checks (docs/analytic-checks.md), TGS fails the squeeze-out narrowly
    (at 2 ms, 1 ms and 64/8 iterations alike) and PGS the twist-out badly: no solver tried passes
    all three, so the rule's choice stands.

    Attributes:
        timestep_s: Physics step.
        solver: "TGS" (temporal Gauss-Seidel, PhysX 5's default in SAPIEN) or "PGS".
        position_iterations: Solver position iterations per step.
        velocity_iterations: Solver velocity iterations per step.
        contact_offset_m: Distance at which PhysX starts generating contacts for a shape.
        rest_offset_m: Distance at which shapes come to rest (0: touching surfaces, as in the
            other engines).
        enable_pcm: PhysX's persistent contact manifolds (SAPIEN's default).
        enable_ccd: Continuous collision detection: off (SAPIEN's default), as in the other
            engines; nothing in the protocol moves fast enough to tunnel at the step.
        enable_friction_every_iteration: Friction solved in every solver iteration, not only in
            the last ones (SAPIEN's default).
        bounce_threshold_m_s: Relative normal speed below which contacts do not bounce: PhysX's
            default (restitution is 0, so nothing bounces anyway).
        restitution: Restitution of every material: 0, contacts do not bounce, as PyBullet's
            default and MuJoCo's critically damped contacts.
        torsional_patch_radius_m: PhysX's penetration-dependent torsional patch radius of the
            object's shapes: 0, so that their torsional friction is the scene's coefficient alone
            (through the minimum patch radius torsional_friction_m / mu).
        linear_damping: Object linear damping (SAPIEN's default is 0; the other engines have none).
        angular_damping: Object angular damping (SAPIEN's default is 0.05; the other engines have
            none).
        max_linear_velocity_m_s: Largest linear speed PhysX lets the object reach: far above any
            the protocol sees (it calls a run diverged past 20 m/s), so that it caps nothing, as
            the other engines cap nothing.
        max_angular_velocity_rad_s: Largest angular speed PhysX lets the object reach: raised
            from PhysX's default, 100 rad/s, which could cap a spinning object; the other engines
            cap none.
        max_depenetration_velocity_m_s: Largest speed at which PhysX pushes the object out of a
            penetration: in effect uncapped, as in the other engines.
        sleep_threshold: Kinetic energy per unit mass, (m/s)^2, below which a body may sleep: 0,
            nothing sleeps, since a sleeping body would wake on a force in a way that depends on
            its history.
        joint_friction: Friction of the robot's joints: 0, as the URDF has none (its joints have
            damping only) and the other engines' joints have none.
        servo_rigidity: The arm drive's damping kd, in units of each arm joint's inertia per step
            (kd = R M / dt): 1, the rule MuJoCo's arm servo follows (its servo_rigidity).
        finger_stiffness_n_per_m: Stiffness of the driven finger's drive, stiff as MuJoCo's
            finger_kp_n_per_m: commanded past the closed limit, the fingers squeeze with the
            drive's force limit (the scene's gripper_force_n), not with this stiffness.
        coupling_stiffness_n_per_m: Stiffness of the fixed tendon that couples the fingers
            (left + right = 0): its error at the 12 N grip force is 12 N / 1e5 N/m, about 0.1 mm.
        coupling_damping_n_s_per_m: Damping of the finger tendon: of the order of its critical
            damping for the 0.03 kg fingers (sqrt(2 k m) = 77 to 2 sqrt(k m) = 110 N s/m), so
            that the stiff tendon does not ring.
    """

    timestep_s: float = timestep(0.002)
    solver: str = setting("TGS", Limits(choices=("TGS", "PGS")))
    position_iterations: int = setting(32, Limits(1, 255))
    velocity_iterations: int = setting(4, Limits(0, 255))
    contact_offset_m: float = setting(0.002, Limits(0.0, low_open=True))
    rest_offset_m: float = setting(0.0, Limits(0.0))
    enable_pcm: bool = True
    enable_ccd: bool = False
    enable_friction_every_iteration: bool = True
    bounce_threshold_m_s: float = setting(2.0, Limits(0.0))
    restitution: float = setting(0.0, Limits(0.0, 1.0))
    torsional_patch_radius_m: float = setting(0.0, Limits(0.0))
    linear_damping: float = setting(0.0, Limits(0.0))
    angular_damping: float = setting(0.0, Limits(0.0))
    max_linear_velocity_m_s: float = setting(1e4, Limits(0.0, low_open=True))
    max_angular_velocity_rad_s: float = setting(1e4, Limits(0.0, low_open=True))
    max_depenetration_velocity_m_s: float = setting(1e4, Limits(0.0, low_open=True))
    sleep_threshold: float = setting(0.0, Limits(0.0))
    joint_friction: float = setting(0.0, Limits(0.0))
    servo_rigidity: float = setting(1.0, Limits(0.0, low_open=True))
    finger_stiffness_n_per_m: float = setting(5000.0, Limits(0.0, low_open=True))
    coupling_stiffness_n_per_m: float = setting(1e5, Limits(0.0, low_open=True))
    coupling_damping_n_s_per_m: float = setting(100.0, Limits(0.0))


def describe_settings(settings: PhysxSettings = PhysxSettings()) -> dict:
    """The settings as results files record them."""
    from importlib.metadata import version

    return {"engine": "physx", "version": f"sapien {version('sapien')}, physx {physx.version()}", **asdict(settings)}


def _pose(transform: np.ndarray):
    return sapien.Pose(np.asarray(transform, dtype=np.float64))


def _axis_frame(axis: np.ndarray) -> np.ndarray:
    """A rotation whose x axis is `axis` (PhysX joints move along or about their frame's x)."""
    x = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    frame = np.eye(4)
    frame[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
    return frame


# A PhysX cylinder's axis is its x axis; the scene's (URDF's) is z.
_Z_TO_X = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


class PhysxBackend(Backend):
    """The scene in PhysX."""

    name = "physx"

    def __init__(self, scene: Scene, settings: PhysxSettings = PhysxSettings()):
        super().__init__(scene)
        self.settings = settings
        self.timestep_s = settings.timestep_s
        self._force = np.zeros(3)
        self._renderer = None
        self._servo_gains: dict[str, tuple[float, float]] | None = None
        self._build()
        self._initial = self.system.pack()
        self.reset()

    # -- building -------------------------------------------------------------------------

    def _build(self) -> None:
        scene, settings = self.scene, self.settings
        # Enhanced determinism on one thread (cpu_workers 0): an episode's outcome depends only on its inputs.
        physx.set_scene_config(gravity=np.array(GRAVITY, dtype=np.float32),
                               bounce_threshold=settings.bounce_threshold_m_s, enable_pcm=settings.enable_pcm,
                               enable_tgs=settings.solver == "TGS", enable_ccd=settings.enable_ccd,
                               enable_enhanced_determinism=True,
                               enable_friction_every_iteration=settings.enable_friction_every_iteration,
                               cpu_workers=0)
        physx.set_shape_config(contact_offset=settings.contact_offset_m, rest_offset=settings.rest_offset_m)
        physx.set_body_config(solver_position_iterations=settings.position_iterations,
                              solver_velocity_iterations=settings.velocity_iterations,
                              sleep_threshold=settings.sleep_threshold)
        self.system = physx.PhysxCpuSystem()
        self.system.timestep = settings.timestep_s
        self.world = sapien.Scene([self.system])
        obj = scene.obj
        material = physx.PhysxMaterial(obj.friction, obj.friction, settings.restitution)

        table = physx.PhysxRigidStaticComponent()
        box = physx.PhysxCollisionShapeBox(half_size=np.array(scene.table.half_extents), material=material)
        box.set_collision_groups(WORLD_GROUPS)
        table.attach(box)
        self._table = self._add(table, make_transform(np.eye(3), [0.0, 0.0, -scene.table.half_extents[2]]), "table")

        body = physx.PhysxRigidDynamicComponent()
        patch_radius = scene.torsional_friction_m / obj.friction if obj.friction > 0 else 0.0
        for part in obj.parts:
            shape = physx.PhysxCollisionShapeConvexMesh(
                vertices=np.asarray(part.vertices, dtype=np.float32), scale=np.ones(3), material=material)
            shape.set_collision_groups(WORLD_GROUPS)
            shape.set_min_patch_radius(patch_radius)
            shape.set_patch_radius(settings.torsional_patch_radius_m)
            body.attach(shape)
        body.mass = obj.mass_kg
        body.cmass_local_pose = sapien.Pose()
        body.inertia = np.array(obj.inertia_diag, dtype=np.float32)
        body.linear_damping = settings.linear_damping
        body.angular_damping = settings.angular_damping
        body.max_linear_velocity = settings.max_linear_velocity_m_s
        body.max_angular_velocity = settings.max_angular_velocity_rad_s
        body.max_depenetration_velocity = settings.max_depenetration_velocity_m_s
        self._object = body
        self._add(body, make_transform(quat_to_matrix(scene.object_quaternion), scene.object_position), "object")
        self._build_robot(material)

    def _add(self, component, transform: np.ndarray, name: str):
        entity = sapien.Entity()
        entity.name = name
        entity.add_component(component)
        entity.set_pose(_pose(transform))
        self.world.add_entity(entity)
        return component

    def _shape(self, collision: Collision, material):
        if collision.kind == "box":
            shape = physx.PhysxCollisionShapeBox(half_size=np.asarray(collision.size) / 2.0, material=material)
            local = collision.transform
        else:
            radius, length = collision.size[:2]
            shape = physx.PhysxCollisionShapeCylinder(radius=radius, half_length=length / 2.0, material=material)
            local = collision.transform @ _Z_TO_X
        shape.set_local_pose(_pose(local))
        shape.set_collision_groups(ROBOT_GROUPS)
        return shape

    def _build_robot(self, material) -> None:
        robot = self.scene.robot
        incoming: dict[str, Joint] = {joint.child: joint for joint in robot.joints}
        components: dict[str, physx.PhysxArticulationLinkComponent] = {}
        entities = []
        for link in robot.links:
            joint = incoming.get(link.name)
            parent = components[joint.parent] if joint is not None else None
            component = physx.PhysxArticulationLinkComponent(parent)
            for collision in link.collisions:
                component.attach(self._shape(collision, material))
            component.mass = link.mass
            component.cmass_local_pose = _pose(make_transform(np.eye(3), link.com))
            component.inertia = np.asarray(link.inertia, dtype=np.float32)
            component.name = link.name
            if joint is None:
                component.joint.type = "fixed"
            else:
                frame = _axis_frame(joint.axis)
                component.joint.name = joint.name
                component.joint.type = "prismatic" if joint.kind == "prismatic" else "revolute"
                component.joint.pose_in_parent = _pose(joint.origin @ frame)
                component.joint.pose_in_child = _pose(frame)
                component.joint.limit = np.array([[joint.lower, joint.upper]], dtype=np.float32)
                component.joint.friction = self.settings.joint_friction
            components[link.name] = component
            entity = sapien.Entity()
            entity.name = link.name
            entity.add_component(component)
            entities.append(entity)
        entities[0].set_pose(_pose(self.scene.base))
        for entity in entities:
            self.world.add_entity(entity)
        self._links = components
        self.articulation = components[robot.root].articulation
        self.articulation.set_solver_position_iterations(self.settings.position_iterations)
        self.articulation.set_solver_velocity_iterations(self.settings.velocity_iterations)
        self.articulation.set_sleep_threshold(self.settings.sleep_threshold)
        joints = {joint.name: joint for joint in self.articulation.get_active_joints()}
        order = [joint.name for joint in self.articulation.get_active_joints()]
        self._index = {name: i for i, name in enumerate(order)}
        self._arm = np.array([self._index[n] for n in robot.arm_joints])
        self._left = self._index[robot.left_finger]
        self._right = self._index[robot.right_finger]
        self._arm_joints = [joints[n] for n in robot.arm_joints]
        self._finger_joint = joints[robot.left_finger]
        if self._servo_gains is None:
            self._servo_gains = self._servo_gains_at_seed()
        for name, (kp, kd) in self._servo_gains.items():
            joint = robot.joint(name)
            joints[name].set_drive_properties(kp, kd + joint.damping, joint.effort, "force")
        finger = robot.joint(robot.left_finger)
        self._finger_joint.set_drive_properties(self.settings.finger_stiffness_n_per_m, finger.damping,
                                                self.scene.gripper_force_n, "force")
        # The mimic finger has no drive (no stiffness, no force), only its joint damping.
        other = joints[robot.right_finger]
        other.set_drive_properties(0.0, robot.joint(robot.right_finger).damping, 0.0, "force")
        left_link, right_link = components[robot.finger_links[0]], components[robot.finger_links[1]]
        common = left_link.parent
        # Coefficients 1 and 1, rest length 0: left + right = 0, the URDF's mimic joint (kinematics, not a setting).
        self.articulation.create_fixed_tendon([common, left_link, right_link], [0.0, 1.0, 1.0], [0.0, 1.0, 1.0],
                                              rest_length=0.0, stiffness=self.settings.coupling_stiffness_n_per_m,
                                              damping=self.settings.coupling_damping_n_s_per_m)
        self._left_link, self._right_link = left_link, right_link

    def _servo_gains_at_seed(self) -> dict[str, tuple[float, float]]:
        """Each arm drive's kp = kd / T and kd, by joint name, from the joint's inertia (the diagonal
        of the joint-space inertia, everything outboard of the joint included) in the posture every
        plan starts from (the planner's seed), as MuJoCo's arm servo. Computed once: every rebuilt
        world has the same robot."""
        qpos = np.zeros(self.articulation.dof)
        qpos[self._arm] = planner_for(self.scene).seed_q
        inertia = np.asarray(self.articulation.create_pinocchio_model().compute_generalized_mass_matrix(qpos))
        gains = {}
        for name, index in zip(self.scene.robot.arm_joints, self._arm, strict=True):
            kd = self.settings.servo_rigidity * inertia[index, index] / self.timestep_s
            gains[name] = (kd / self.scene.arm_servo_time_constant_s, kd)
        return gains

    # -- the interface --------------------------------------------------------------------

    def _rebuilt(self, state: bytes) -> None:
        """Build the world again and give it `state`, so that the next step depends on the state
        alone. PhysX keeps contact pairs, their persistent manifolds, friction anchors and warm
        starts outside the packed state, and neither unpacking nor re-filtering the shapes drops
        them: without a new world, a grasp's pushes ended up to 6 cm apart after other episodes."""
        self._build()
        self.system.unpack(state)
        self._force = np.zeros(3)

    def place_object(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        self.system.unpack(self._initial)
        self._object.entity.set_pose(sapien.Pose(np.asarray(position, dtype=np.float32),
                                                 np.asarray(quaternion, dtype=np.float32)))
        self._object.set_linear_velocity(np.zeros(3))
        self._object.set_angular_velocity(np.zeros(3))
        self._initial = self.system.pack()
        self.object_rest_position = np.asarray(position, dtype=float).copy()
        self.object_rest_quaternion = np.asarray(quaternion, dtype=float).copy()
        self.reset()

    def reset(self) -> None:
        self._rebuilt(self._initial)

    def step(self, n_steps: int) -> None:
        body, force = self._object, self._force
        pushing = bool(force.any())
        zero = np.zeros(3, dtype=np.float32)
        for _ in range(n_steps):
            if pushing:
                body.add_force_torque(force, zero)
            self.world.step()

    def set_configuration(self, q_arm: np.ndarray, finger_opening: float) -> None:
        qpos = np.asarray(self.articulation.get_qpos(), dtype=float)
        qpos[self._arm] = q_arm
        qpos[self._left] = finger_opening
        qpos[self._right] = -finger_opening
        self.articulation.set_qpos(qpos.astype(np.float32))
        self.articulation.set_qvel(np.zeros(self.articulation.dof, dtype=np.float32))
        self.command_arm(q_arm)
        self.command_fingers(finger_opening)

    def command_arm(self, q_arm: np.ndarray) -> None:
        for joint, value in zip(self._arm_joints, q_arm, strict=True):
            joint.set_drive_target(float(value))

    def command_fingers(self, opening: float) -> None:
        self._finger_joint.set_drive_target(float(opening))

    def apply_object_force(self, force_n: np.ndarray) -> None:
        self._force = np.asarray(force_n, dtype=np.float32).copy()

    def save_state(self) -> object:
        data = self.system.pack()
        # Unpacking recomputes the links' poses from the joint values, which can differ from the
        # poses the last step left by a float32 rounding; so the state goes on from its unpacked
        # form here too, and a restore returns to exactly what was saved.
        self.system.unpack(data)
        return _Snapshot(self, data)

    def restore_state(self, state: object) -> None:
        if not isinstance(state, _Snapshot) or state.owner is not self:
            raise BackendError(f"not a snapshot saved by this PhysX backend: {state!r}")
        self._rebuilt(state.data)

    def diverged(self) -> bool:
        position, orientation = self.object_pose()
        values = [*position, *orientation, *self.articulation.get_qpos(), *self.articulation.get_qvel()]
        return not np.all(np.isfinite(values))

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pose = self._object.entity.get_pose()
        return np.asarray(pose.p, dtype=float), np.asarray(pose.q, dtype=float)

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.asarray(self._object.get_linear_velocity(), dtype=float),
                np.asarray(self._object.get_angular_velocity(), dtype=float))

    def arm_positions(self) -> np.ndarray:
        return np.asarray(self.articulation.get_qpos(), dtype=float)[self._arm]

    def finger_positions(self) -> tuple[float, float]:
        qpos = self.articulation.get_qpos()
        return float(qpos[self._left]), float(qpos[self._right])

    def contacts(self) -> Contacts:
        left = right = table = False
        points, normals = [], []
        for other, touching in self._object_contacts():
            points += [tuple(float(v) for v in p.position) for p in touching]
            if other is self._table:
                table = True
            elif other is self._left_link or other is self._right_link:
                normals += [tuple(float(v) for v in p.normal) for p in touching]
                left |= other is self._left_link
                right |= other is self._right_link
        # PhysX lists its contact pairs in an order that depends on where in memory they were made
        # (it differed between processes for the same episode); the interface's lists are sets.
        return Contacts(left, right, table, tuple(sorted(points)), tuple(sorted(normals)))

    def finger_normals(self) -> tuple[tuple[float, float, float], ...]:
        # contacts()'s finger normals, without its points and flags.
        left, right = self._left_link, self._right_link
        return tuple(sorted(tuple(float(v) for v in p.normal) for other, touching in self._object_contacts()
                            if other is left or other is right for p in touching))

    def fingers_touching(self) -> tuple[bool, bool]:
        # contacts()'s two finger flags, without its points and normals.
        others = [other for other, _ in self._object_contacts()]
        return any(o is self._left_link for o in others), any(o is self._right_link for o in others)

    def _object_contacts(self):
        """(the other body, the contact's touching points) for each of the object's contacts that touches.

        PhysX pushes apart shapes that are within their contact offset but not yet touching (its
        solver keeps them at the rest offset, a fraction of a millimetre apart): a point touches
        if it penetrates or carries an impulse.
        """
        target = self._object
        for contact in self.system.get_contacts():
            a, b = contact.bodies
            if a is target:
                other = b
            elif b is target:
                other = a
            else:
                continue
            touching = [p for p in contact.points if p.separation <= 0.0 or np.any(p.impulse)]
            if touching:
                yield other, touching

    def motion_state(self) -> np.ndarray:
        pose = self._object.entity.get_pose()  # one query of each, where object_pose and arm_positions make two
        return np.concatenate([np.asarray(pose.p, dtype=float), np.asarray(pose.q, dtype=float),
                               np.asarray(self.articulation.get_qpos(), dtype=float)[self._arm]])

    def link_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        poses = {}
        for name, component in self._links.items():
            pose = component.entity.get_pose()
            poses[name] = (np.asarray(pose.p, dtype=float), np.asarray(pose.q, dtype=float))
        return poses

    def _joint_values(self) -> dict[str, float]:
        qpos = self.articulation.get_qpos()
        return {name: float(qpos[i]) for name, i in self._index.items()}

    def render(self) -> np.ndarray:
        return self._pose_renderer().render(*self.object_pose(), self._joint_values())

    def render_view(self, eye: np.ndarray, target: np.ndarray, width_px: int = 480, height_px: int = 360,
                    fovy_deg: float = 45.0) -> np.ndarray:
        return self._pose_renderer().render_view(*self.object_pose(), self._joint_values(), eye, target,
                                                 width_px, height_px, fovy_deg)

    def _pose_renderer(self):
        if self._renderer is None:
            from backends.engines.pybullet_engine import PosePainter

            self._renderer = PosePainter(self.scene)
        return self._renderer

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class _Snapshot:
    """A packed PhysX state and the backend that packed it."""

    __slots__ = ("owner", "data")

    def __init__(self, owner: PhysxBackend, data: bytes):
        self.owner = owner
        self.data = data

    def __repr__(self) -> str:
        return f"<physx state of {len(self.data)} bytes>"


ENGINE = PhysxBackend
SETTINGS = PhysxSettings
