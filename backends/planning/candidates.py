"""Seeded grasp candidates around an object, the same for every backend in a run.

Positions are points of the object's top-down silhouette (sampled on its surface) plus a little
noise, as the study's patches sit on the object's pixels; angles cycle through the 18 bins so
every bin gets its share. Each candidate is also classified, engine-neutrally, by whether a
fingertip comes down on the object rather than beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
from shapely.affinity import affine_transform
from shapely.geometry import MultiPoint, Point
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from backends.planning.angle_bins import N_ANGLE_BINS, angle_to_bin, bin_to_angle
from backends.planning.planner import Grasp
from backends.world.robot import RobotModel
from backends.world.scene import Scene
from backends.world.transforms import make_transform, quat_to_matrix

POSITION_NOISE_M = 0.005


@dataclass(frozen=True)
class Candidate:
    """One grasp candidate.

    Attributes:
        index: Position in the run's candidate list.
        grasp: The grasp.
        angle_bin: Its angle bin (0..17, 10 degrees each).
        finger_on_object: Whether an open fingertip, coming straight down, lands on the object.
    """

    index: int
    grasp: Grasp
    angle_bin: int
    finger_on_object: bool


def make_candidates(scene: Scene, count: int, seed: int, grasp_z: float) -> list[Candidate]:
    """`count` candidates for the object in `scene`, reproducible from `seed`."""
    rng = np.random.default_rng(seed)
    mesh = world_mesh(scene)
    silhouette = footprint(scene)
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=int(rng.integers(2**31)))
    bins = (np.arange(count) + rng.integers(N_ANGLE_BINS)) % N_ANGLE_BINS
    rng.shuffle(bins)
    candidates = []
    for i in range(count):
        x, y = points[i, :2] + rng.normal(0.0, POSITION_NOISE_M, size=2)
        grasp = Grasp(float(x), float(y), bin_to_angle(int(bins[i])), grasp_z)
        candidates.append(Candidate(i, grasp, int(bins[i]), finger_lands_on_object(silhouette, scene.robot, grasp)))
    return candidates


def candidates_from_grasps(scene: Scene, grasps: list[Grasp]) -> list[Candidate]:
    """Given grasps as candidates (a user's own, benchmarks.protocol_suite.grasps_file), in their order, each with
    its angle bin and its finger-landing class."""
    silhouette = footprint(scene)
    return [Candidate(i, grasp, angle_to_bin(grasp.theta), finger_lands_on_object(silhouette, scene.robot, grasp))
            for i, grasp in enumerate(grasps)]


def world_mesh(scene: Scene) -> trimesh.Trimesh:
    """The object's mesh posed as it rests in the scene."""
    body = make_transform(quat_to_matrix(scene.object_quaternion), scene.object_position)
    return scene.obj.mesh.copy().apply_transform(body @ scene.obj.body_from_mesh)


def finger_lands_on_object(footprint: BaseGeometry, robot: RobotModel, grasp: Grasp) -> bool:
    """Whether an open fingertip, seen from above, overlaps the object's silhouette.

    The tip's disc alone, as shapely's 64-sided polygon, as it was when the runs' flags were first
    written: finger_reach_m also counts a finger's paddle, which reaches lower and 3.25 mm further
    out along the closing axis (the Baxter gripper's), and an exact circle would tell otherwise
    within 0.01 mm of the edge (2 of the 1,200 candidates of seeds 1 to 3, both robots)."""
    axis, radius = robot.tip_axis_distance(robot.finger_open), robot.tip_radius()
    closing = np.array([math.cos(grasp.theta), math.sin(grasp.theta)])
    for side in (-1.0, 1.0):
        centre = np.array([grasp.x, grasp.y]) + side * axis * closing
        if footprint.intersects(Point(*centre).buffer(radius)):
            return True
    return False


def finger_reach_m(region: BaseGeometry, robot: RobotModel, grasp: Grasp) -> float:
    """How far the open fingers reach over `region` (a shadow seen from above, as `footprint`'s),
    descending at the grasp: the deepest that any of their lowest shapes (`finger_shadows`: the
    tips, and a finger's paddle where it reaches as low) stands inside the region, from the
    region's edge; negative, by the gap, where none meets it. Positive where a straight descent
    comes down on the region."""
    c, s = math.cos(grasp.theta), math.sin(grasp.theta)
    # The tool frame's x (across the pads) runs along (-s, c) seen from above, its y (the closing axis) along (c, s).
    to_world = [-s, c, c, s, grasp.x, grasp.y]
    reach = -math.inf
    for shadow in finger_shadows(robot):
        placed = affine_transform(shadow, to_world)
        if not placed.intersects(region):
            reach = max(reach, -placed.distance(region))
            continue
        inside, beyond = 0.0, robot.tip_radius() * 4.0  # the depth lies between: bisect it
        while beyond - inside > 1e-7:
            middle = (inside + beyond) / 2.0
            eroded = region.buffer(-middle)
            inside, beyond = (middle, beyond) if not eroded.is_empty and eroded.intersects(placed) else (inside, middle)
        reach = max(reach, inside)
    return reach


def finger_shadows(robot: RobotModel) -> tuple[BaseGeometry, ...]:
    """The open fingers seen from above, in the tool frame's plane (x across the pads, y along the
    closing axis, origin between the tips): the shadow of each finger collision shape whose lowest
    point lies within one fingertip length of the fingers' lowest point, the shapes a descent
    brings down on an object's top first."""
    arm = np.zeros(len(robot.arm_joints))
    poses = robot.forward(arm, np.eye(4), robot.finger_open)
    from_world = np.linalg.inv(robot.tool_pose(arm, np.eye(4)))
    found = []
    for link in robot.links:
        if link.name not in robot.finger_links:
            continue
        for shape in link.collisions:
            points = (from_world @ poses[link.name] @ shape.transform @ _shape_corners(shape).T).T[:, :3]
            found.append((float(points[:, 2].max()), MultiPoint(points[:, :2]).convex_hull))  # tool z points down
    lowest = max(depth for depth, _ in found)
    low = {shadow.wkt: shadow for depth, shadow in found if depth >= lowest - 2.0 * robot.tip_half_length}
    return tuple(low.values())  # a tip's segments cast one shadow


def _shape_corners(shape) -> np.ndarray:
    """Points of a collision shape's outline in its own frame (homogeneous rows): a box's corners,
    a cylinder's two rims (its axis along z), each as a 64-sided polygon."""
    if shape.kind == "box":
        half = np.asarray(shape.size) / 2.0
        return np.array([[sx * half[0], sy * half[1], sz * half[2], 1.0]
                         for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    radius, half_length = shape.size[0], shape.size[1] / 2.0
    angles = np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False)
    return np.array([[radius * math.cos(a), radius * math.sin(a), end * half_length, 1.0]
                     for a in angles for end in (-1.0, 1.0)])


def footprint(scene: Scene) -> BaseGeometry:
    """The object's top-down silhouette as it rests: the union of its convex parts' shadows."""
    body = make_transform(quat_to_matrix(scene.object_quaternion), scene.object_position)
    shadows = []
    for part in scene.obj.parts:
        world = trimesh.transform_points(np.asarray(part.vertices), body)
        shadows.append(MultiPoint(world[:, :2]).convex_hull)
    return unary_union(shadows)
