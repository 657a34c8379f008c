"""Every backend keeps every promise of the `Backend` interface (backends/base.py).

One set of checks runs over every name in BACKEND_NAMES, so a new engine is held to the same
promises as soon as it is listed (as dm_control's suite test runs one test over every task).
Each test names the method and the docstring promise it checks. The floating gripper and the
bottle keep it quick; the object rests off-centre and turned, so that its body frame, the
scene's frame and the world frame differ.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from backends import BACKEND_NAMES, Backend, BackendError, make_backend
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import Protocol, grasp_height
from backends.world.scene import GRAVITY, make_scene, resting_pose
from backends.world.transforms import quat_multiply, quat_to_matrix
from objects.model import load_study_object

ROBOT = "gripper"
XY, YAW = (0.03, -0.02), 0.6
# A hover posture (slide x, y, z, yaw) well clear of the object and the table, and an opening.
HOVER_Q = np.array([0.12, 0.1, 0.3, 0.7])
HOVER_OPENING = 0.01
# Every engine restores exactly: what ran before a reset or a restore leaves no trace after it
# (PyBullet drops its contact caches; see backends/engines/pybullet_engine.py).
EXACT = 1e-12
SURFACE_TOLERANCE_M = 0.002


@pytest.fixture(scope="module")
def bottle():
    return load_study_object("bottle")


@pytest.fixture(scope="module")
def scene(bottle):
    return make_scene(ROBOT, bottle, XY, YAW)


@pytest.fixture(scope="module", params=BACKEND_NAMES)
def engine(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def backend(engine, scene):
    """One backend per engine, shared by the tests that do not change its scene (each starts
    with reset(), itself under test)."""
    backend = make_backend(engine, scene)
    yield backend
    backend.close()


def _seconds(backend: Backend, seconds: float) -> int:
    return max(1, round(seconds / backend.timestep_s))


def _parked(backend: Backend) -> None:
    backend.reset()
    backend.set_configuration(backend.scene.park_q, backend.scene.robot.finger_open)


def _state(backend: Backend) -> dict[str, np.ndarray]:
    """Everything the interface reads back, flattened per quantity."""
    position, quaternion = backend.object_pose()
    linear, angular = backend.object_velocity()
    links = backend.link_poses()
    return {
        "object_position": position,
        "object_quaternion": quaternion,
        "object_linear_velocity": linear,
        "object_angular_velocity": angular,
        "arm": backend.arm_positions(),
        "fingers": np.array(backend.finger_positions()),
        "links": np.concatenate([np.concatenate(links[name]) for name in sorted(links)]),
    }


def _assert_states_equal(got: dict, want: dict, atol: float) -> None:
    for key in want:
        np.testing.assert_allclose(got[key], want[key], rtol=0, atol=atol, err_msg=key)


def _same_rotation(q1: np.ndarray, q2: np.ndarray, atol: float = 1e-6) -> bool:
    return abs(abs(float(np.dot(q1, q2))) - 1.0) < atol


def _surface_distance(backend: Backend, points: np.ndarray) -> np.ndarray:
    """Distance (signed: negative inside) from world points to the surface of the object's convex
    parts, posed where the engine has the object."""
    position, quaternion = backend.object_pose()
    body = (np.asarray(points) - position) @ quat_to_matrix(quaternion)  # world -> body frame
    per_part = []
    for part in backend.scene.obj.parts:
        normals = np.asarray(part.face_normals)
        offsets = np.einsum("ij,ij->i", normals, np.asarray(part.triangles)[:, 0, :])
        per_part.append((body @ normals.T - offsets).max(axis=1))
    return np.min(per_part, axis=0)


def _held_bottle(engine: str, bottle) -> Protocol:
    """The bottle grasped at its centre across its axis by the floating gripper, lifted and held."""
    protocol = Protocol(make_backend(engine, make_scene(ROBOT, bottle)))
    result = protocol.grasp(Grasp(0.0, 0.0, math.pi / 2, grasp_height(protocol.backend.scene.robot)))
    assert result.success, result.reason
    return protocol


# -- attributes ------------------------------------------------------------------------------


def test_name_is_the_command_line_name_and_the_timestep_is_positive(backend, engine):
    assert backend.name == engine
    assert math.isfinite(backend.timestep_s) and backend.timestep_s > 0


def test_a_fresh_backend_holds_the_scene_as_described(engine, scene):
    """__init__/reset: everything as the scene describes it, at rest."""
    backend = make_backend(engine, scene)
    position, quaternion = backend.object_pose()
    np.testing.assert_allclose(position, scene.object_position, atol=1e-9)
    assert _same_rotation(quaternion, scene.object_quaternion)
    for velocity in backend.object_velocity():
        np.testing.assert_allclose(velocity, 0.0, atol=1e-12)
    np.testing.assert_allclose(backend.object_rest_position, scene.object_position)
    backend.close()


# -- step and timestep_s ---------------------------------------------------------------------


def test_step_takes_steps_of_timestep_s(engine, bottle):
    """step advances n_steps physics steps of timestep_s: a dropped object falls at g."""
    backend = make_backend(engine, make_scene(ROBOT, bottle, XY, YAW))
    position, quaternion = resting_pose(bottle, XY, YAW)
    backend.place_object(position + np.array([0.0, 0.0, 0.1]), quaternion)
    backend.set_configuration(backend.scene.park_q, backend.scene.robot.finger_open)
    n = _seconds(backend, 0.05)
    backend.step(n)
    linear, angular = backend.object_velocity()
    np.testing.assert_allclose(linear, np.array(GRAVITY) * n * backend.timestep_s, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(angular, 0.0, atol=1e-9)
    # n steps at once are n single steps.
    state = backend.save_state()
    backend.step(7)
    once = _state(backend)
    backend.restore_state(state)
    for _ in range(7):
        backend.step(1)
    _assert_states_equal(_state(backend), once, EXACT)
    backend.close()


# -- poses, velocities and contacts, in the world frame ---------------------------------------


def test_an_object_at_rest_sits_where_the_scene_put_it_and_touches_only_the_table(backend):
    """object_pose, object_velocity, contacts: world frame, on the object's surface."""
    _parked(backend)
    backend.step(_seconds(backend, 0.3))
    position, quaternion = backend.object_pose()
    np.testing.assert_allclose(position, backend.scene.object_position, atol=0.002)
    assert _same_rotation(quaternion, backend.scene.object_quaternion, atol=1e-4)
    assert np.linalg.norm(backend.object_velocity()[0]) < 0.02
    contacts = backend.contacts()
    assert contacts.table and not contacts.left_finger and not contacts.right_finger
    assert contacts.finger_normals == () == backend.finger_normals()
    assert backend.fingers_touching() == (False, False)
    # The protocol's sample after each control interval: the pose and the arm's joints, bit for bit.
    state = backend.motion_state()
    assert state.tobytes() == np.concatenate([position, quaternion, backend.arm_positions()]).tobytes()
    points = np.array(contacts.points)
    assert len(points) >= 3, "a resting object stands on at least three contact points"
    np.testing.assert_allclose(points[:, 2], 0.0, atol=SURFACE_TOLERANCE_M)  # on the table top
    assert np.all(np.abs(_surface_distance(backend, points)) < SURFACE_TOLERANCE_M)
    radius = np.linalg.norm(backend.scene.obj.footprint_extents[:2]) / 2.0
    assert np.all(np.linalg.norm(points[:, :2] - np.array(XY), axis=1) < radius + SURFACE_TOLERANCE_M)


def test_object_velocity_is_in_the_world_frame(backend):
    """object_velocity: linear and angular velocity in the world frame, as the pose moves.

    At most steps the velocity read back is the pose's change over the step. Not at every step:
    PhysX moves a body out of a contact by position corrections that its velocity does not carry,
    so while the bottle pivots on its rim a few steps differ (by up to 0.4 rad/s); the median step
    agrees within 2% in every engine, where a body-frame reading would be off by more than 20%.
    """
    _parked(backend)
    weight_n = backend.scene.obj.mass_kg * -GRAVITY[2]
    backend.apply_object_force(np.array([0.6 * weight_n, 0.0, 0.0]))  # tips the bottle over about +y
    linear_errors, angular_errors, body_frame_errors = [], [], []
    for _ in range(_seconds(backend, 0.04)):
        before = backend.object_pose()
        backend.step(1)
        after = backend.object_pose()
        linear, angular = backend.object_velocity()
        moved = (after[0] - before[0]) / backend.timestep_s
        turn = quat_multiply(after[1], before[1] * np.array([1.0, -1.0, -1.0, -1.0]))
        turn *= np.sign(turn[0])
        turned = 2.0 * turn[1:] / backend.timestep_s
        linear_errors.append(np.linalg.norm(linear - moved) / max(np.linalg.norm(moved), 0.05))
        angular_errors.append(np.linalg.norm(angular - turned) / max(np.linalg.norm(turned), 0.05))
        body_turned = quat_to_matrix(after[1]).T @ turned
        body_frame_errors.append(np.linalg.norm(angular - body_turned) / max(np.linalg.norm(turned), 0.05))
    assert np.median(linear_errors) < 0.02
    assert np.median(angular_errors) < 0.02
    assert np.median(body_frame_errors) > 0.2
    # It tips about +y. PhysX's contact generation keeps fewer points of the bottle's faceted rim,
    # so it pivots on one of them, off the push's line, and turns about x too (0.37 against
    # 1.05 rad/s about y; MuJoCo 0.01, PyBullet 0.09 against 1.1).
    assert angular[1] > 0.3 and abs(angular[1]) > 2.5 * np.linalg.norm(angular[[0, 2]])
    backend.apply_object_force(np.zeros(3))


def test_link_poses_are_every_link_s_world_pose(backend):
    """link_poses: world pose (position, quaternion w x y z) of every robot link, by URDF name."""
    backend.reset()
    backend.set_configuration(HOVER_Q, HOVER_OPENING)
    robot = backend.scene.robot
    expected = robot.forward(HOVER_Q, backend.scene.base, HOVER_OPENING)
    poses = backend.link_poses()
    assert set(poses) == {link.name for link in robot.links}
    for name, (position, quaternion) in poses.items():
        np.testing.assert_allclose(position, expected[name][:3, 3], atol=1e-6, err_msg=name)
        np.testing.assert_allclose(np.linalg.norm(quaternion), 1.0, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(quat_to_matrix(quaternion), expected[name][:3, :3], atol=1e-6, err_msg=name)
    tool = poses[robot.tool_link][0]
    for finger in robot.finger_links:
        assert np.linalg.norm(poses[finger][0] - tool) < 0.15, finger
    # While the robot moves too: the poses of the joint values it now has.
    backend.command_arm(HOVER_Q + np.array([0.05, 0.05, -0.05, 0.5]))
    backend.command_fingers(0.0)
    backend.step(_seconds(backend, 0.1))
    left, right = backend.finger_positions()  # while moving, the coupling lets right stray from -left
    expected = robot.forward(backend.arm_positions(), backend.scene.base, left)
    right_link = robot.finger_links[1]
    expected[right_link] = robot.forward(backend.arm_positions(), backend.scene.base, -right)[right_link]
    for name, (position, quaternion) in backend.link_poses().items():
        np.testing.assert_allclose(position, expected[name][:3, 3], atol=1e-6, err_msg=name)
        np.testing.assert_allclose(quat_to_matrix(quaternion), expected[name][:3, :3], atol=1e-6, err_msg=name)


def test_a_held_object_touches_both_fingers_on_its_surface_with_unit_normals(engine, bottle):
    """contacts: which fingers touch; world points on the object; unit finger normals."""
    protocol = _held_bottle(engine, bottle)
    backend = protocol.backend
    contacts = backend.contacts()
    assert contacts.left_finger and contacts.right_finger and not contacts.table
    assert backend.finger_normals() == contacts.finger_normals  # an engine's shortcut gives the same
    assert backend.fingers_touching() == (True, True)
    state, (position, quaternion) = backend.motion_state(), backend.object_pose()
    assert state.tobytes() == np.concatenate([position, quaternion, backend.arm_positions()]).tobytes()
    points, normals = np.array(contacts.points), np.array(contacts.finger_normals)
    assert len(points) >= 2 and len(normals) >= 2
    assert np.all(np.abs(_surface_distance(backend, points)) < SURFACE_TOLERANCE_M)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    # The tool frame sits between the fingertip centres, y along the closing axis (here world y:
    # grasp angle pi/2). The normals (sign free) point along that axis, and the points lie on the
    # pads: half the finger gap either side of the tool frame, within the tips' length.
    robot = backend.scene.robot
    link_position, link_quaternion = backend.link_poses()[robot.tool_link]
    link = np.eye(4)
    link[:3, :3], link[:3, 3] = quat_to_matrix(link_quaternion), link_position
    tool = link @ robot.tool_offset
    closing = tool[:3, 1]
    assert abs(closing[1]) > 0.99
    assert np.all(np.abs(normals @ closing) > 0.9), normals
    in_tool = (points - tool[:3, 3]) @ tool[:3, :3]
    half_gap = robot.finger_gap(backend.finger_positions()[0]) / 2.0
    np.testing.assert_allclose(np.abs(in_tool[:, 1]), half_gap, atol=SURFACE_TOLERANCE_M)
    assert np.all(np.abs(in_tool[:, 2]) < robot.tip_half_length + 0.001)
    backend.close()


# -- commands ---------------------------------------------------------------------------------


def test_set_configuration_teleports_the_robot_and_holds_it(backend):
    """set_configuration: joints at the values, at rest, held as the commands."""
    backend.reset()
    backend.set_configuration(HOVER_Q, HOVER_OPENING)
    np.testing.assert_allclose(backend.arm_positions(), HOVER_Q, atol=1e-9)
    np.testing.assert_allclose(backend.finger_positions(), (HOVER_OPENING, -HOVER_OPENING), atol=1e-9)
    backend.step(_seconds(backend, 0.3))
    np.testing.assert_allclose(backend.arm_positions(), HOVER_Q, atol=0.002)
    np.testing.assert_allclose(backend.finger_positions(), (HOVER_OPENING, -HOVER_OPENING), atol=0.001)


def test_command_arm_drives_the_arm_joints_to_their_targets(backend):
    """command_arm: position targets for the arm joints; the fingers stay."""
    backend.reset()
    backend.set_configuration(HOVER_Q, HOVER_OPENING)
    target = HOVER_Q + np.array([0.03, -0.02, 0.03, 0.3])
    backend.command_arm(target)
    backend.step(_seconds(backend, 1.0))
    np.testing.assert_allclose(backend.arm_positions(), target, atol=0.1 * 0.02)
    np.testing.assert_allclose(backend.arm_positions()[3], target[3], atol=0.1 * 0.3)
    np.testing.assert_allclose(backend.finger_positions(), (HOVER_OPENING, -HOVER_OPENING), atol=0.001)


def test_command_fingers_drives_the_left_finger_and_the_right_follows_mirrored(backend):
    """command_fingers: the driven finger's target; the other follows it, mirrored."""
    backend.reset()
    backend.set_configuration(HOVER_Q, backend.scene.robot.finger_open)
    backend.command_fingers(HOVER_OPENING)
    backend.step(_seconds(backend, 0.5))
    left, right = backend.finger_positions()
    assert abs(left - HOVER_OPENING) < 0.001
    assert abs(right + left) < 0.001
    np.testing.assert_allclose(backend.arm_positions(), HOVER_Q, atol=0.002)


# -- forces -----------------------------------------------------------------------------------


def test_apply_object_force_acts_in_the_world_frame_at_the_centre_of_mass_until_changed(backend):
    """apply_object_force: world frame, at the centre of mass (no spin), lasts across step()
    calls until changed, and zero clears it."""
    _parked(backend)
    mass, gravity = backend.scene.obj.mass_kg, np.array(GRAVITY)
    n = _seconds(backend, 0.1)
    seconds = n * backend.timestep_s
    backend.apply_object_force(mass * (np.array([0.0, 0.0, 2.0]) - gravity))  # off the table first
    backend.step(n)
    v0, w0 = backend.object_velocity()
    acceleration = np.array([1.0, -0.5, 2.0])  # net of gravity: along world +x, -y and up
    backend.apply_object_force(mass * (acceleration - gravity))
    backend.step(n)
    v1, _ = backend.object_velocity()
    backend.step(n)  # a second call, the force not set again
    v2, w2 = backend.object_velocity()
    np.testing.assert_allclose(v1 - v0, acceleration * seconds, rtol=0.01, atol=1e-4)
    np.testing.assert_allclose(v2 - v1, acceleration * seconds, rtol=0.01, atol=1e-4)
    np.testing.assert_allclose(w2, w0, atol=0.01)  # at the centre of mass: no torque
    backend.apply_object_force(np.zeros(3))
    backend.step(n)
    v3, _ = backend.object_velocity()
    np.testing.assert_allclose(v3 - v2, gravity * seconds, rtol=0.01, atol=1e-4)


# -- reset, save and restore ------------------------------------------------------------------


def test_reset_puts_everything_back_with_no_force(backend, engine):
    """reset: object and robot back as the scene describes them, at rest, no force applied;
    the same commands then give the same motion as from a fresh start."""
    backend.reset()
    initial = _state(backend)
    backend.set_configuration(backend.scene.park_q, backend.scene.robot.finger_open)
    n = _seconds(backend, 0.2)
    backend.step(n)
    reference = _state(backend)

    backend.set_configuration(HOVER_Q, HOVER_OPENING)
    backend.command_arm(HOVER_Q + 0.05)
    backend.apply_object_force(np.array([0.5, 0.0, 3.0]))
    backend.step(n)
    backend.reset()
    _assert_states_equal(_state(backend), initial, EXACT)
    backend.set_configuration(backend.scene.park_q, backend.scene.robot.finger_open)
    backend.step(n)
    _assert_states_equal(_state(backend), reference, EXACT)


def test_restore_returns_to_the_snapshot_through_resets_and_other_snapshots(backend, engine):
    """save_state/restore_state: after restoring, the same commands and force give the same
    motion, exactly, whatever ran in between (a reset, another snapshot)."""
    _parked(backend)
    weight_n = backend.scene.obj.mass_kg * -GRAVITY[2]
    push = np.array([0.3 * weight_n, 0.1 * weight_n, 0.0])  # slides and turns it on the table

    def commanded() -> None:
        backend.command_arm(HOVER_Q)
        backend.command_fingers(HOVER_OPENING)
        backend.apply_object_force(push)

    backend.set_configuration(backend.scene.park_q, backend.scene.robot.finger_open)
    commanded()
    backend.step(_seconds(backend, 0.1))
    snapshot = backend.save_state()
    saved = _state(backend)
    # The reference starts from a restore too: an engine may cache more than its state holds
    # (PyBullet's contact manifolds), and a restore drops that, whatever ran before it.
    backend.restore_state(snapshot)
    commanded()
    n = _seconds(backend, 0.2)
    backend.step(n)
    reference = _state(backend)

    backend.reset()
    backend.set_configuration(HOVER_Q, 0.0)
    backend.step(n)
    other = backend.save_state()
    backend.reset()
    backend.restore_state(snapshot)
    _assert_states_equal(_state(backend), saved, EXACT)
    commanded()
    backend.step(n)
    _assert_states_equal(_state(backend), reference, EXACT)
    backend.restore_state(other)  # the later snapshot is still good too
    np.testing.assert_allclose(backend.arm_positions()[:3], HOVER_Q[:3], atol=0.01)
    backend.apply_object_force(np.zeros(3))


def test_place_object_makes_reset_put_the_object_at_the_new_pose(engine, bottle):
    """place_object: reset() then puts the object at this pose, for good."""
    backend = make_backend(engine, make_scene(ROBOT, bottle, XY, YAW))
    position, quaternion = resting_pose(bottle, (-0.04, 0.05), 2.0)
    backend.place_object(position, quaternion)
    backend.set_configuration(HOVER_Q, HOVER_OPENING)
    backend.step(_seconds(backend, 0.1))
    backend.reset()
    got_position, got_quaternion = backend.object_pose()
    np.testing.assert_allclose(got_position, position, atol=1e-9)
    assert _same_rotation(got_quaternion, quaternion)
    np.testing.assert_allclose(backend.object_rest_position, position)
    backend.set_configuration(backend.scene.park_q, backend.scene.robot.finger_open)
    backend.step(_seconds(backend, 0.3))
    np.testing.assert_allclose(backend.object_pose()[0], position, atol=0.002)  # at rest there
    assert backend.contacts().table
    backend.close()


# -- divergence -------------------------------------------------------------------------------


def test_diverged_is_false_on_a_sane_scene_and_true_after_a_blow_up_until_reset(engine, scene):
    """diverged: whether the simulation has blown up; reset() gives back a sane scene even then,
    one that moves as a fresh backend's does. A snapshot from before the blow-up is either
    restored as it was, not diverged, or refused with BackendError (restore_state)."""
    fresh = make_backend(engine, scene)
    _parked(fresh)
    n = _seconds(fresh, 0.2)
    fresh.step(n)
    assert not fresh.diverged()
    reference = _state(fresh)
    fresh.close()

    backend = make_backend(engine, scene)
    _parked(backend)
    snapshot = backend.save_state()
    saved = _state(backend)
    backend.apply_object_force(np.array([0.0, 0.0, np.inf]))
    backend.step(3)
    assert backend.diverged()
    try:
        backend.restore_state(snapshot)
    except BackendError:
        pass
    else:
        assert not backend.diverged()
        _assert_states_equal(_state(backend), saved, EXACT)
    backend.apply_object_force(np.array([0.0, 0.0, np.inf]))
    backend.step(3)
    assert backend.diverged()
    _parked(backend)
    assert not backend.diverged()
    backend.step(n)
    _assert_states_equal(_state(backend), reference, EXACT)
    backend.close()


# -- render and close -------------------------------------------------------------------------


def test_render_gives_the_top_down_camera_image(backend):
    """render: the top-down camera's (H, W, 3) uint8 image, the object where the camera sees it."""
    _parked(backend)
    image = backend.render()
    camera = backend.scene.camera
    assert image.shape == (camera.size_px, camera.size_px, 3) and image.dtype == np.uint8
    table = np.array(backend.scene.table.rgba[:3]) * 255.0
    rows, columns = np.nonzero(np.abs(image.astype(float) - table).max(axis=2) > 40)
    assert len(rows) > 100, "the object is in view"
    u, v = camera.table_to_pixel(*XY, z=backend.scene.obj.rest_height_m)
    assert abs(columns.mean() - u) < 6 and abs(rows.mean() - v) < 6


def test_render_shows_the_engine_s_own_state(backend):
    """render: the picture is of this engine's state: after a push tips the bottle over, it is
    drawn where the engine now has it (its centre of mass seen from above)."""
    _parked(backend)
    weight_n = backend.scene.obj.mass_kg * -GRAVITY[2]
    backend.apply_object_force(np.array([0.6 * weight_n, 0.0, 0.0]))
    backend.step(_seconds(backend, 0.3))
    backend.apply_object_force(np.zeros(3))
    backend.step(_seconds(backend, 0.5))
    position, _ = backend.object_pose()
    assert position[0] - XY[0] > 0.03 and position[2] < backend.object_rest_position[2] - 0.01, "it fell over"
    image = backend.render()
    camera = backend.scene.camera
    table = np.array(backend.scene.table.rgba[:3]) * 255.0
    rows, columns = np.nonzero(np.abs(image.astype(float) - table).max(axis=2) > 40)
    u, v = camera.table_to_pixel(position[0], position[1], z=position[2])
    assert len(rows) > 100 and abs(columns.mean() - u) < 6 and abs(rows.mean() - v) < 6


def test_render_view_shows_the_scene_from_where_it_is_asked(backend):
    """render_view: a (height, width, 3) uint8 picture from an eye towards a target; the table
    fills the lower part of a view from above and in front, and a view turned away sees less of it."""
    _parked(backend)
    towards = backend.render_view(np.array([0.8, -0.8, 0.65]), np.array([0.0, 0.0, 0.05]), 320, 240)
    away = backend.render_view(np.array([0.8, -0.8, 0.65]), np.array([1.6, -1.6, 1.3]), 320, 240)
    assert towards.shape == (240, 320, 3) and towards.dtype == np.uint8
    table = np.array(backend.scene.table.rgba[:3]) * 255.0
    on_table = [(np.abs(view.astype(float) - table).max(axis=2) < 30).mean() for view in (towards, away)]
    assert on_table[0] > 0.3 and on_table[1] < 0.05


def _held_resources(backend: Backend) -> list[tuple[str, object]]:
    """What the engine holds once it has rendered, as (what, still_held) pairs: MuJoCo's two
    renderers (their GL and MuJoCo rendering contexts); PyBullet's physics client; PhysX's
    picture painter, a PyBullet client of its own (PhysX draws through PyBullet's TinyRenderer)."""
    import pybullet

    if backend.name == "mujoco":
        renderers = {"top-down": backend._renderer, "view": backend._view_renderer[1]}
        return [(f"MuJoCo's {name} renderer", lambda r=r: r._gl_context is not None or r._mjr_context is not None)
                for name, r in renderers.items()]
    if backend.name in ("pybullet", "physx"):
        client = backend.client if backend.name == "pybullet" else backend._renderer._backend.client
        return [(f"{backend.name}'s PyBullet client {client}", lambda: bool(pybullet.isConnected(client)))]
    pytest.fail(f"say here what {backend.name} holds once it has rendered, so that its close() is checked")


def test_close_releases_the_engine(engine, scene):
    """close: releases the engine's resources (also after rendering; a second close is harmless)."""
    backend = make_backend(engine, scene)
    backend.render()
    backend.render_view(np.array([0.8, -0.8, 0.65]), np.array([0.0, 0.0, 0.05]), 64, 48)
    held = _held_resources(backend)
    assert [what for what, still_held in held if not still_held()] == [], "rendering holds them"
    backend.close()
    assert [what for what, still_held in held if still_held()] == [], "close() let go of everything"
    backend.close()
    assert [what for what, still_held in held if still_held()] == []
