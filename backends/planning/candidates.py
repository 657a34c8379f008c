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

    The tip's disc is taken as shapely's 64-sided polygon, as it was when the runs' flags were
    first written; finger_overlap_m's exact circle can tell otherwise within 0.01 mm of the edge
    (2 of the 1,200 candidates of seeds 1 to 3, both robots)."""
    radius = robot.tip_radius()
    return any(footprint.intersects(Point(*centre).buffer(radius)) for centre in _open_tip_centres(robot, grasp))


def finger_overlap_m(footprint: BaseGeometry, robot: RobotModel, grasp: Grasp) -> float:
    """How far the open fingertips' discs reach over the object's silhouette, seen from above (the
    deeper of the two): the tip's radius less its axis's signed distance from the silhouette
    (negative inside it). Positive where a straight descent comes down on the object; negative,
    by the gap, where it clears it."""
    radius, depths = robot.tip_radius(), []
    for xy in _open_tip_centres(robot, grasp):
        centre = Point(*xy)
        edge = footprint.boundary.distance(centre)
        depths.append(radius + edge if footprint.contains(centre) else radius - edge)
    return max(depths)


def _open_tip_centres(robot: RobotModel, grasp: Grasp) -> tuple[np.ndarray, np.ndarray]:
    """Where the open fingertips' axes stand, seen from above."""
    axis = robot.tip_axis_distance(robot.finger_open)
    closing = np.array([math.cos(grasp.theta), math.sin(grasp.theta)])
    return tuple(np.array([grasp.x, grasp.y]) + side * axis * closing for side in (-1.0, 1.0))


def footprint(scene: Scene) -> BaseGeometry:
    """The object's top-down silhouette as it rests: the union of its convex parts' shadows."""
    body = make_transform(quat_to_matrix(scene.object_quaternion), scene.object_position)
    shadows = []
    for part in scene.obj.parts:
        world = trimesh.transform_points(np.asarray(part.vertices), body)
        shadows.append(MultiPoint(world[:, :2]).convex_hull)
    return unary_union(shadows)
