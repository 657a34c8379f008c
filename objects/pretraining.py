"""Objects for self-supervised pretraining, disjoint from the five study objects.

Three kinds, drawn from one seed: boxes, upright cylinders, and random non-convex extrusions
(star-shaped outlines and pairs of crossing bars) split into convex parts by CoACD. Sizes keep a
grasp within the Baxter gripper's 48 mm opening along some direction, and stay clear of the study
objects by construction: boxes are at most 12 cm long (the stick is 20 cm), cylinders have no
neck (the bottle has), the extrusions have no hole (the nuts have) and their bars never cross at
right angles (the T-shape's do). Each object gets a random colour, so that the network does not
learn one colour as "object".

Each mesh is written to a folder as STL and built through objects.model.load_mesh_object, so it
takes the same pipeline (and decomposition cache) as a user's mesh. CoACD can abort the whole
process on some meshes, so every mesh is first decomposed in a child process; a mesh whose child
fails is recorded as rejected and replaced by the next draw. A marker file remembers the verdict.
"""

from __future__ import annotations

import colorsys
import dataclasses
import hashlib
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from shapely import affinity
from shapely.geometry import Polygon, box
from shapely.ops import unary_union

from objects.meshes.shapes import box_mesh, cylinder_mesh
from objects.model import ObjectModel, load_mesh_object

REPO_ROOT = Path(__file__).resolve().parents[1]

DECOMPOSE_TIMEOUT_S = 300.0
"""Longest a child process may spend decomposing one mesh before the mesh is rejected."""

MAX_DRAWS_PER_MESH = 4
"""Random meshes drawn per accepted one at most, before giving up on filling the set."""

TABLE_RGB = (158, 158, 153)
"""The table's colour (backends.world.scene.Table, 0.62 0.62 0.60); object colours keep away from it."""

_DECOMPOSE_SCRIPT = "import sys\nfrom objects.model import load_mesh_object\nload_mesh_object(sys.argv[1])\n"


@dataclass(frozen=True)
class PretrainObjectSet:
    """How many pretraining objects of each kind, and the seed they are drawn from.

    Attributes:
        boxes: Boxes.
        cylinders: Upright cylinders.
        random_meshes: Random non-convex extrusions (decomposed by CoACD).
        seed: Seed of the shapes, sizes, masses and colours.
    """

    boxes: int
    cylinders: int
    random_meshes: int
    seed: int = 0

    def __post_init__(self) -> None:
        counts = (self.boxes, self.cylinders, self.random_meshes)
        if min(counts) < 0 or sum(counts) == 0:
            raise ValueError(f"pretraining needs at least one object and no negative count, got {counts}")


@dataclass(frozen=True)
class PretrainObjects:
    """The built objects and what was rejected on the way.

    Attributes:
        objects: The objects, boxes first, then cylinders, then random meshes.
        kinds: The kind of each object ("box", "cylinder", "random-mesh").
        rejected: Names of random meshes whose decomposition failed.
    """

    objects: tuple[ObjectModel, ...]
    kinds: tuple[str, ...]
    rejected: tuple[str, ...]

    def describe(self) -> list[dict]:
        """A JSON-ready line per object: name, kind, size, mass, convex parts."""
        return [
            {
                "name": obj.name,
                "kind": kind,
                "extents_m": [round(float(e), 4) for e in obj.footprint_extents],
                "mass_kg": round(obj.mass_kg, 4),
                "parts": len(obj.parts),
            }
            for obj, kind in zip(self.objects, self.kinds, strict=True)
        ]


def _random_colour(rng: np.random.Generator) -> tuple[float, float, float, float]:
    """A saturated colour that differs from the table by more than the object-mask tolerance."""
    while True:
        r, g, b = colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.5, 0.9), rng.uniform(0.35, 0.9))
        if max(abs(255 * c - t) for c, t in zip((r, g, b), TABLE_RGB, strict=True)) > 60:
            return (float(r), float(g), float(b), 1.0)


def _box(rng: np.random.Generator) -> trimesh.Trimesh:
    width = rng.uniform(0.015, 0.040)
    return box_mesh((rng.uniform(width, 0.12), width, rng.uniform(0.015, 0.05)))


def _cylinder(rng: np.random.Generator) -> trimesh.Trimesh:
    return cylinder_mesh(rng.uniform(0.008, 0.020), rng.uniform(0.02, 0.08))


def _star_outline(rng: np.random.Generator) -> Polygon:
    corners = int(rng.integers(5, 9))
    angles = np.sort(rng.uniform(0.0, 2.0 * math.pi, corners))
    radii = rng.uniform(0.010, 0.035, corners)
    return Polygon([(r * math.cos(a), r * math.sin(a)) for r, a in zip(radii, angles, strict=True)])


def _crossing_bars(rng: np.random.Generator) -> Polygon:
    bars = []
    # Oblique crossings only: a right-angled pair of bars could make a T-shape.
    crossing_deg = rng.choice([-1.0, 1.0]) * rng.uniform(25.0, 65.0)
    for angle_deg in (0.0, crossing_deg):
        width, length = rng.uniform(0.012, 0.030), rng.uniform(0.04, 0.09)
        bar = affinity.rotate(box(-length / 2, -width / 2, length / 2, width / 2), angle_deg, origin=(0, 0))
        bars.append(affinity.translate(bar, rng.uniform(-0.015, 0.015), rng.uniform(-0.015, 0.015)))
    return unary_union(bars)


def _random_mesh(rng: np.random.Generator) -> trimesh.Trimesh | None:
    """A random extrusion, or None when the outline came out unusable (self-crossing, split)."""
    outline = _star_outline(rng) if rng.random() < 0.5 else _crossing_bars(rng)
    height = rng.uniform(0.015, 0.04)
    if not outline.is_valid or outline.geom_type != "Polygon" or outline.interiors or outline.area < 2e-4:
        return None
    return trimesh.creation.extrude_polygon(outline, height)


def _decomposes_safely(mesh_path: Path) -> bool:
    """Whether CoACD decomposes the mesh in a child process; the verdict is kept beside the file."""
    accepted, rejected = mesh_path.with_suffix(".ok"), mesh_path.with_suffix(".rejected")
    if accepted.exists():
        return True
    if rejected.exists():
        return False
    try:
        child = subprocess.run(
            [sys.executable, "-c", _DECOMPOSE_SCRIPT, str(mesh_path)],
            cwd=REPO_ROOT, capture_output=True, text=True, timeout=DECOMPOSE_TIMEOUT_S,
        )
        verdict = child.returncode == 0
        why = child.stderr.strip().splitlines()[-1:] if child.stderr.strip() else [f"exit {child.returncode}"]
    except subprocess.TimeoutExpired:
        verdict, why = False, [f"no result within {DECOMPOSE_TIMEOUT_S:.0f} s"]
    (accepted if verdict else rejected).write_text(("" if verdict else why[0]) + "\n")
    return verdict


def _write_mesh(folder: Path, name: str, mesh: trimesh.Trimesh) -> Path:
    # The file name carries a hash of the geometry, so a changed generator never reuses a verdict.
    digest = hashlib.sha256(np.ascontiguousarray(mesh.vertices).tobytes()).hexdigest()[:12]
    path = folder / f"{name}-{digest}.stl"
    if not path.exists():
        temporary = path.with_suffix(".stl.tmp")
        mesh.export(temporary, file_type="stl")
        temporary.replace(path)
    return path


def build_pretrain_objects(spec: PretrainObjectSet, folder: Path) -> PretrainObjects:
    """Draw and build the pretraining objects of `spec`, writing their meshes under `folder`.

    Args:
        spec: How many of each kind, and the seed.
        folder: Where the meshes and the decomposition verdicts are kept; created if missing.

    Returns:
        The objects (named pretrain-box-0, pretrain-cylinder-0, pretrain-mesh-0, ...), their
        kinds, and the names of the random meshes that were rejected.
    """
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(spec.seed)
    objects: list[ObjectModel] = []
    kinds: list[str] = []
    rejected: list[str] = []

    def add(kind: str, name: str, mesh: trimesh.Trimesh) -> bool:
        path = _write_mesh(folder, name, mesh)
        if not _decomposes_safely(path):
            rejected.append(path.stem)
            return False
        obj = load_mesh_object(path, 1.0, float(rng.uniform(0.05, 0.20)))
        objects.append(dataclasses.replace(obj, name=name, rgba=_random_colour(rng)))
        kinds.append(kind)
        return True

    for index in range(spec.boxes):
        add("box", f"pretrain-box-{index}", _box(rng))
    for index in range(spec.cylinders):
        add("cylinder", f"pretrain-cylinder-{index}", _cylinder(rng))
    accepted = 0
    for draw in range(MAX_DRAWS_PER_MESH * spec.random_meshes):
        if accepted == spec.random_meshes:
            break
        mesh = _random_mesh(rng)
        if mesh is not None and add("random-mesh", f"pretrain-mesh-{accepted}", mesh):
            accepted += 1
        elif mesh is None:
            rejected.append(f"draw {draw}: unusable outline")
    return PretrainObjects(tuple(objects), tuple(kinds), tuple(rejected))
