"""Watertight meshes of the five study objects, built procedurally with trimesh.

Sizes are set by Baxter's electric gripper as example-robot-data models it (right hand, narrow
extended fingers, half-round tips): the tips' inner faces are 6.5 mm apart when closed and
48.2 mm apart fully open (0 to 20.8 mm travel per finger), and the tips reach 0.099-0.136 m
below the gripper base, whose body starts 0.089 m above the tip centre. So every object offers
grasps 10-44 mm wide, and nothing that is grasped near the table rises more than ~8 cm.
Each mesh is in its authored frame: resting on z = 0, centred on the origin in x and y.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh
from shapely.geometry import Point, Polygon, box

CIRCLE_SEGMENTS = 48


def bottle() -> trimesh.Trimesh:
    """An upright bottle: 34 mm body, a shoulder, and a 16 mm neck; 90 mm tall."""
    profile = [
        (0.0, 0.0),
        (0.017, 0.0),
        (0.017, 0.055),
        (0.008, 0.072),
        (0.008, 0.090),
        (0.0, 0.090),
    ]
    return trimesh.creation.revolve(np.array(profile), sections=CIRCLE_SEGMENTS)


def t_shape() -> trimesh.Trimesh:
    """A flat T: a 100 x 24 mm bar on a 24 x 66 mm stem, 25 mm thick."""
    bar = box(-0.050, 0.021, 0.050, 0.045)
    stem = box(-0.012, -0.045, 0.012, 0.021)
    outline = bar.union(stem)
    return _extrude_centred(outline, 0.025)


def round_nut() -> trimesh.Trimesh:
    """A ring: 66 mm outside, 38 mm hole, 20 mm tall; only its 14 mm wall can be grasped."""
    ring = Point(0.0, 0.0).buffer(0.033, quad_segs=CIRCLE_SEGMENTS // 4).difference(
        Point(0.0, 0.0).buffer(0.019, quad_segs=CIRCLE_SEGMENTS // 4)
    )
    return _extrude_centred(ring, 0.020)


def half_nut() -> trimesh.Trimesh:
    """Half of a hexagonal nut (64 mm across corners, 32 mm hole), 20 mm tall: a thick C.

    The nut is cut through two opposite flats, leaving 11.7 mm wall ends and a 32 mm mouth.
    """
    angles = np.radians(np.arange(30.0, 390.0, 60.0))
    corners = [(0.032 * math.cos(a), 0.032 * math.sin(a)) for a in angles]
    hexagon = Polygon(corners).difference(Point(0.0, 0.0).buffer(0.016, quad_segs=CIRCLE_SEGMENTS // 4))
    half = hexagon.intersection(box(-0.1, 0.0, 0.1, 0.1))
    return _extrude_centred(half, 0.020)


def stick() -> trimesh.Trimesh:
    """A 200 x 20 x 20 mm stick lying flat along x."""
    mesh = trimesh.creation.box(extents=(0.200, 0.020, 0.020))
    mesh.apply_translation((0.0, 0.0, 0.010))
    return mesh


def box_mesh(extents: tuple[float, float, float]) -> trimesh.Trimesh:
    """A box resting on z = 0 (used by the analytic friction check and pretraining)."""
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation((0.0, 0.0, extents[2] / 2.0))
    return mesh


def cylinder_mesh(radius: float, height: float) -> trimesh.Trimesh:
    """An upright cylinder resting on z = 0."""
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=CIRCLE_SEGMENTS)
    mesh.apply_translation((0.0, 0.0, height / 2.0))
    return mesh


def _extrude_centred(outline: Polygon, height: float) -> trimesh.Trimesh:
    """Extrude a planar outline upwards and centre its bounding box on the origin in x, y."""
    mesh = trimesh.creation.extrude_polygon(outline, height)
    lo, hi = mesh.bounds
    mesh.apply_translation((-(lo[0] + hi[0]) / 2.0, -(lo[1] + hi[1]) / 2.0, -lo[2]))
    return mesh
