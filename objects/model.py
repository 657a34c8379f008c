"""The engine-neutral object model: convex parts, mass, inertia and friction, in the body frame.

The body frame sits at the centre of mass with its axes along the principal axes of inertia, so
every engine gets the same parts, mass, centre of mass and (diagonal) inertia with no inertial
frame offset, which sidesteps PyBullet's bounding-box inertia for compound shapes.

A user's mesh is read as stored, refused if a vertex is not finite, and repaired where that is
exact (coincident vertices merged, triangle and quad holes filled). One that is still open goes
through CoACD's manifold pre-pass, and takes its mass properties from the closed convex parts.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from objects.catalog import (
    DEFAULT_USER_ALPHA,
    DEFAULT_USER_DOWN_PUSH_N,
    DEFAULT_USER_FRICTION,
    DEFAULT_USER_MASS_KG,
    DEFAULT_USER_PUSH_N,
    ObjectSpec,
    PushMagnitudes,
    get_spec,
)
from objects.meshes.decompose import CoacdParams, Decomposition, decompose
from objects.support.errors import ObjectError

MESH_SUFFIXES = (".obj", ".stl", ".ply")

MIN_VOLUME_M3 = 1e-9
"""A mesh enclosing no more than this (1 mm^3) is degenerate."""


@dataclass(frozen=True)
class ObjectModel:
    """One object ready to be handed to an engine.

    Attributes:
        name: Name in results.
        mesh: The mesh in its authored frame (resting on z = 0), for display: watertight, except a
            user's mesh that only CoACD's pre-pass could close, which is kept as read.
        parts: Convex collision parts in the body frame.
        mass_kg: Mass.
        inertia_diag: Principal moments of inertia about the centre of mass, kg m^2.
        body_from_mesh: 4x4 transform from the authored frame to the body frame.
        friction: Sliding friction of every contact the object makes.
        push_force_n: Fixed push magnitude, except down.
        push_down_force_n: Magnitude of the down push.
        alpha: The study's adversary weight for this object.
        rgba: Display colour.
        decomposition: Where the parts came from (cache path, cache hit).
    """

    name: str
    mesh: trimesh.Trimesh
    parts: tuple[trimesh.Trimesh, ...]
    mass_kg: float
    inertia_diag: tuple[float, float, float]
    body_from_mesh: np.ndarray
    friction: float
    push_force_n: float
    push_down_force_n: float
    alpha: float
    rgba: tuple[float, float, float, float]
    decomposition: Decomposition

    @property
    def study_magnitudes(self) -> PushMagnitudes:
        """The study's push magnitudes for this object (the catalog's, or a mesh's defaults)."""
        return PushMagnitudes.study(self.push_force_n, self.push_down_force_n)

    @property
    def com_in_mesh(self) -> np.ndarray:
        """The centre of mass in the authored frame."""
        return -self.body_rotation.T @ self.body_from_mesh[:3, 3]

    @property
    def rest_height_m(self) -> float:
        """Height of the centre of mass above the table when resting as authored."""
        return float(self.com_in_mesh[2])

    @property
    def body_rotation(self) -> np.ndarray:
        """Rotation from the authored frame to the body frame."""
        return self.body_from_mesh[:3, :3]

    @property
    def footprint_extents(self) -> np.ndarray:
        """x, y, z extents of the authored mesh."""
        return self.mesh.extents

    def parts_digest(self) -> str:
        """SHA-256 of the collision parts' vertices and faces: two objects with the same digest
        collide the same way (a worker checks by it that it rebuilt the driver's object)."""
        digest = hashlib.sha256()
        for part in self.parts:
            digest.update(np.ascontiguousarray(part.vertices, dtype=np.float64).tobytes())
            digest.update(np.ascontiguousarray(part.faces, dtype=np.int64).tobytes())
        return digest.hexdigest()


def load_study_object(name: str, params: CoacdParams = CoacdParams(),
                      echo: Callable[[str], None] | None = None) -> ObjectModel:
    """Build one of the five study objects (parts from the cache when possible).

    Args:
        echo: Told, before CoACD runs on a cache miss (seconds to minutes), what is being built.
    """
    spec = get_spec(name)
    mesh = spec.build_mesh()
    return _build(spec.name, mesh, spec, decompose(mesh, params, echo=echo, label=f"the {spec.name}"), solid=mesh)


def load_mesh_object(
    path: str | Path,
    scale: float = 1.0,
    mass_kg: float = DEFAULT_USER_MASS_KG,
    params: CoacdParams = CoacdParams(),
    fit_problem: Callable[[np.ndarray], str | None] | None = None,
) -> ObjectModel:
    """Build an object from a user's OBJ, STL or PLY file through the same pipeline.

    The mesh is scaled, centred on the origin in x and y, and set down on z = 0. Coincident
    vertices are merged (texture seams and vertex normals split them in OBJ files) and triangle
    and quad holes filled; a mesh still open after that is closed by CoACD's manifold pre-pass,
    which closes holes narrower than 1/`params.preprocess_resolution` of its longest side, and
    its mass properties are those of the convex parts.

    Args:
        fit_problem: Given the scaled mesh's (x, y, z) extents, why an object of that size cannot
            be used, or None (the grasp workspace's check, from the caller): asked before the
            decomposition, which takes minutes for a large mesh.

    Raises:
        ObjectError: If the file is missing, not a mesh, unreadable, empty, has non-finite
            vertices, encloses no volume or is one CoACD cannot close, or the scale or mass is not
            a positive finite number, or `fit_problem` names a problem.
    """
    path = Path(path)
    _require_positive("--object-scale", scale)
    _require_positive("--object-mass", mass_kg)
    if not path.is_file():
        raise ObjectError(f"mesh file not found: {path}")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ObjectError(f"{path} is not a mesh file; use one of {', '.join(MESH_SUFFIXES)}")
    mesh = _read_mesh(path)
    mesh.apply_scale(scale)
    problem = None if fit_problem is None else fit_problem(mesh.extents)
    if problem is not None:
        raise ObjectError(f"object {path.stem!r} at scale {scale:g} {problem}")
    if not mesh.is_volume:
        trimesh.repair.fill_holes(mesh)
        trimesh.repair.fix_normals(mesh)
    if not mesh.is_volume or mesh.volume <= MIN_VOLUME_M3:
        return _close_with_coacd(path, mesh, mass_kg, params)
    mesh.apply_translation(_table_offset(mesh.bounds))
    return make_object(path.stem, mesh, mass_kg, params=params)


def make_object(
    name: str,
    mesh: trimesh.Trimesh,
    mass_kg: float,
    friction: float = DEFAULT_USER_FRICTION,
    params: CoacdParams = CoacdParams(),
) -> ObjectModel:
    """An object from a watertight mesh resting on z = 0 (procedural objects, analytic checks).

    It gets the study-like defaults of a user's mesh for its push magnitudes and alpha.

    Raises:
        ObjectError: If the mass or friction is not a positive number or the mesh has no volume.
    """
    _require_positive("mass", mass_kg)
    _require_positive("friction", friction)
    if not mesh.is_volume:
        raise ObjectError(f"mesh of {name!r} is degenerate: it does not enclose a volume")
    spec = _user_spec(name, mesh, mass_kg, friction)
    return _build(name, mesh, spec, decompose(mesh, params), solid=mesh)


def _user_spec(name: str, mesh: trimesh.Trimesh, mass_kg: float, friction: float) -> ObjectSpec:
    """The study-like parameters of an object that is not one of the study's."""
    return ObjectSpec(
        name=name,
        build_mesh=lambda: mesh,
        mass_kg=mass_kg,
        friction=friction,
        push_force_n=DEFAULT_USER_PUSH_N,
        push_down_force_n=DEFAULT_USER_DOWN_PUSH_N,
        alpha=DEFAULT_USER_ALPHA,
    )


def _read_mesh(path: Path) -> trimesh.Trimesh:
    """The triangles stored in `path`, with coincident vertices merged whatever their UVs and normals.

    Raises:
        ObjectError: If the file is empty or unreadable, holds no triangles, or has a vertex that is
            not finite.
    """
    kind = path.suffix[1:].upper()
    if path.stat().st_size == 0:
        raise ObjectError(f"cannot read mesh {path}: it is not a readable {kind} file (the file is empty)")
    try:
        # Unprocessed: processing would drop non-finite vertices, and their faces, without a word.
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types for bad files
        raise ObjectError(f"cannot read mesh {path}: it is not a readable {kind} file ({_why(exc)})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ObjectError(f"cannot read mesh {path}: it is not a readable {kind} file (it holds no triangles)")
    finite = np.isfinite(mesh.vertices).all(axis=1)
    if not finite.all():
        raise ObjectError(
            f"mesh {path} has a NaN or infinite coordinate in {int((~finite).sum())} of its {len(finite)} "
            "vertices; fix or remove them"
        )
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    return mesh


def _why(exc: Exception) -> str:
    """What trimesh's failure to read a file says about the file, in one line."""
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def _close_with_coacd(path: Path, mesh: trimesh.Trimesh, mass_kg: float, params: CoacdParams) -> ObjectModel:
    """An object from a mesh that is still open: CoACD's manifold pre-pass closes it, and the mass
    properties come from the convex parts, which are closed (where parts overlap, twice).

    Raises:
        ObjectError: If the mesh encloses no volume even with its narrow holes closed, or CoACD did
            not close it.
    """
    enclosed_m3 = _enclosed_volume_m3(mesh, params.preprocess_resolution)
    if enclosed_m3 <= MIN_VOLUME_M3:
        raise ObjectError(
            f"mesh {path} is degenerate: it does not enclose a volume, even with its holes narrower than "
            f"1/{params.preprocess_resolution} of its size closed"
        )
    decomposition = decompose(mesh, params, preprocess_mode="on")
    solid = trimesh.util.concatenate(decomposition.parts) if decomposition.parts else None
    # A pre-pass that left the surface open returns a thin skin around it, not the enclosed solid.
    if solid is None or solid.volume < enclosed_m3 / 2.0:
        raise ObjectError(f"CoACD's manifold pre-pass could not close mesh {path}; close its holes and try again")
    offset = _table_offset(solid.bounds)
    mesh.apply_translation(offset)
    solid.apply_translation(offset)
    parts = tuple(part.copy().apply_translation(offset) for part in decomposition.parts)
    spec = _user_spec(path.stem, mesh, mass_kg, DEFAULT_USER_FRICTION)
    return _build(path.stem, mesh, spec, dataclasses.replace(decomposition, parts=parts), solid=solid)


def _enclosed_volume_m3(mesh: trimesh.Trimesh, resolution: int) -> float:
    """The volume that the mesh's surface, as cells of 1/`resolution` of its longest side, closes off
    from the outside (the surface's own cells not counted): zero for an open surface."""
    pitch = float(mesh.extents.max()) / resolution
    surface = mesh.voxelized(pitch)
    return (surface.copy().fill().filled_count - surface.filled_count) * pitch**3


def _table_offset(bounds: np.ndarray) -> tuple[float, float, float]:
    """The translation that centres `bounds` on the origin in x and y and sets them down on z = 0."""
    lo, hi = bounds
    return (-(lo[0] + hi[0]) / 2.0, -(lo[1] + hi[1]) / 2.0, -lo[2])


def _require_positive(option: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ObjectError(f"{option} must be a positive number, got {value!r}")


def _build(
    name: str, mesh: trimesh.Trimesh, spec: ObjectSpec, decomposition: Decomposition, solid: trimesh.Trimesh
) -> ObjectModel:
    """The object whose mass properties are those of the closed mesh `solid`, in `mesh`'s frame."""
    body_from_mesh, inertia_diag = _principal_frame(solid, spec.mass_kg)
    parts = tuple(part.copy().apply_transform(body_from_mesh) for part in decomposition.parts)
    return ObjectModel(
        name=name,
        mesh=mesh,
        parts=parts,
        mass_kg=spec.mass_kg,
        inertia_diag=inertia_diag,
        body_from_mesh=body_from_mesh,
        friction=spec.friction,
        push_force_n=spec.push_force_n,
        push_down_force_n=spec.push_down_force_n,
        alpha=spec.alpha,
        rgba=spec.rgba,
        decomposition=decomposition,
    )


def _principal_frame(mesh: trimesh.Trimesh, mass_kg: float) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Transform from the authored frame to the principal frame at the centre of mass."""
    inertia = np.asarray(mesh.moment_inertia) * (mass_kg / mesh.volume)
    off_diagonal = inertia - np.diag(np.diag(inertia))
    if np.abs(off_diagonal).max() <= 1e-9 * np.trace(inertia):
        rotation, moments = np.eye(3), np.diag(inertia)
    else:
        moments, axes = np.linalg.eigh(inertia)
        if np.linalg.det(axes) < 0:
            axes[:, 2] *= -1.0
        rotation = axes.T
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = -rotation @ np.asarray(mesh.center_mass)
    return transform, tuple(float(m) for m in moments)
