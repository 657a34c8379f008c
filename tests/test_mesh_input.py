"""A user's mesh file as it comes: non-finite vertices, unreadable files, and meshes that are not watertight."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from shapely.geometry import Polygon, box

from backends.world.scene import Workspace
from objects.meshes.decompose import CoacdParams, cache_key
from objects.model import load_mesh_object
from objects.support.errors import ObjectError
from tests.conftest import run_inline

EXTENTS = (0.03, 0.04, 0.05)
MASS_KG = 0.2


def _box_inertia(extents, mass_kg: float) -> list[float]:
    a, b, c = extents
    return sorted(mass_kg / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b]))


def _box_without_top(subdivisions: int = 0) -> trimesh.Trimesh:
    """A box whose top face is missing: two triangles, or 2 * 4**subdivisions of them."""
    mesh = trimesh.creation.box(extents=EXTENTS)
    for _ in range(subdivisions):
        mesh = mesh.subdivide()
    return trimesh.Trimesh(mesh.vertices, mesh.faces[mesh.face_normals[:, 2] < 0.5], process=False)


def _textured_box_obj(extents) -> str:
    """An OBJ box as texturing tools write it: each face its own 4 vertices with UVs, 24 in all."""
    half = np.asarray(extents) / 2.0
    vertices, uvs, faces = [], [], []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for sign in (-1.0, 1.0):
            corners = []
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                corner = np.zeros(3)
                corner[[axis, u, v]] = (sign, du, dv)
                corners.append(corner * half)
            if sign < 0:
                corners.reverse()
            first = len(vertices) + 1
            vertices += corners
            uvs += [(0, 0), (1, 0), (1, 1), (0, 1)]
            faces += [(first, first + 1, first + 2), (first, first + 2, first + 3)]
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vt {s} {t}" for s, t in uvs]
    lines += ["f " + " ".join(f"{i}/{i}" for i in face) for face in faces]
    return "\n".join(lines) + "\n"


def _box_with_small_hole(hole_radius_m: float) -> trimesh.Trimesh:
    """A box whose top has a pentagonal hole: too many sides for trimesh to fill, narrow enough for CoACD."""
    body = _box_without_top()
    half_x, half_y, top = np.asarray(EXTENTS) / 2.0
    angles = np.linspace(0.0, 2.0 * np.pi, 5, endpoint=False)
    hole = np.column_stack([np.cos(angles), np.sin(angles)]) * hole_radius_m
    lid_2d, lid_faces = trimesh.creation.triangulate_polygon(Polygon(box(-half_x, -half_y, half_x, half_y).exterior,
                                                                     [hole]))
    lid = trimesh.Trimesh(np.column_stack([lid_2d, np.full(len(lid_2d), top)]), lid_faces)
    if lid.face_normals[0, 2] < 0:
        lid.invert()
    return trimesh.util.concatenate([body, lid])


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_a_non_finite_vertex_in_an_obj_is_refused_with_the_file_and_the_count(tmp_path, bad):
    mesh = trimesh.creation.box(extents=EXTENTS)
    lines = [f"v {x} {y} {z}" for x, y, z in mesh.vertices]
    lines[0] = f"v {bad} 0 0"
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    path = tmp_path / "corner.obj"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ObjectError) as refused:
        load_mesh_object(path)
    assert str(refused.value) == (
        f"mesh {path} has a NaN or infinite coordinate in 1 of its 8 vertices; fix or remove them"
    )


def test_a_non_finite_vertex_in_an_stl_counts_each_facet_corner(tmp_path):
    mesh = trimesh.creation.box(extents=EXTENTS)
    vertices = mesh.vertices.copy()
    vertices[0, 2] = np.nan
    path = tmp_path / "corner.stl"
    trimesh.Trimesh(vertices, mesh.faces, process=False).export(path)
    # STL stores every facet's three corners, so the one bad corner is in each facet around it.
    facets_at_corner = int((mesh.faces == 0).sum())
    with pytest.raises(ObjectError) as refused:
        load_mesh_object(path)
    assert str(refused.value) == (
        f"mesh {path} has a NaN or infinite coordinate in {facets_at_corner} of its 36 vertices; fix or remove them"
    )


@pytest.mark.parametrize(
    ("name", "content", "why"),
    [
        ("noise.stl", np.random.default_rng(0).bytes(1000), "it holds no triangles"),
        ("notes.stl", b"These are my notes, not a mesh.\n", "it holds no triangles"),
        ("empty.stl", b"", "the file is empty"),
        ("points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "it holds no triangles"),
        ("noise.ply", np.random.default_rng(0).bytes(1000), "Not a ply file!"),
    ],
)
def test_an_unreadable_file_is_refused_saying_what_is_wrong_with_it(tmp_path, name, content, why):
    path = tmp_path / name
    path.write_bytes(content)
    kind = path.suffix[1:].upper()
    with pytest.raises(ObjectError) as refused:
        load_mesh_object(path)
    assert str(refused.value) == f"cannot read mesh {path}: it is not a readable {kind} file ({why})"


def test_the_cli_reports_a_garbage_stl_in_one_line(tmp_path):
    path = tmp_path / "noise.stl"
    path.write_bytes(np.random.default_rng(0).bytes(1000))
    done = run_inline("benchmarks.run", "--object-mesh", str(path), "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    assert done.stderr == (
        f"python -m benchmarks.run: error: cannot read mesh {path}: it is not a readable STL file "
        "(it holds no triangles)\n"
    )


def test_an_ascii_stl_that_is_not_utf8_is_read(tmp_path, fresh_cache):
    """A valid ASCII STL whose name is latin-1 text (trimesh guesses its encoding)."""
    path = tmp_path / "piece.stl"
    text = trimesh.exchange.stl.export_stl_ascii(trimesh.creation.box(EXTENTS)).replace("solid", "solid pi\u00e8ce", 1)
    path.write_bytes(text.encode("latin-1"))
    obj = load_mesh_object(path, mass_kg=MASS_KG)
    assert obj.mesh.volume == pytest.approx(np.prod(EXTENTS), rel=1e-6)


def test_a_textured_obj_with_vertices_split_at_uv_seams_loads_as_a_closed_box(tmp_path, fresh_cache):
    path = tmp_path / "textured.obj"
    path.write_text(_textured_box_obj(EXTENTS))
    assert path.read_text().count("\nv ") + 1 == 24 and path.read_text().count("\nvt ") == 24
    obj = load_mesh_object(path, mass_kg=MASS_KG)
    assert len(obj.mesh.vertices) == 8 and obj.mesh.is_watertight
    assert obj.mesh.volume == pytest.approx(np.prod(EXTENTS), rel=1e-9)
    assert sorted(obj.inertia_diag) == pytest.approx(_box_inertia(EXTENTS, MASS_KG), rel=1e-9)
    assert len(obj.parts) == 1


def test_a_box_missing_one_face_is_closed_exactly(tmp_path, fresh_cache):
    # trimesh fills a hole of three or four edges exactly, so this one never needs CoACD's pre-pass
    # (exactly up to STL's single-precision coordinates).
    path = tmp_path / "lidless.stl"
    _box_without_top().export(path)
    obj = load_mesh_object(path, mass_kg=MASS_KG)
    assert obj.mesh.is_watertight and obj.mesh.volume == pytest.approx(np.prod(EXTENTS), rel=1e-6)
    assert sorted(obj.inertia_diag) == pytest.approx(_box_inertia(EXTENTS, MASS_KG), rel=1e-6)


@pytest.mark.parametrize("defect", ["small hole", "duplicated faces"])
def test_a_mesh_still_open_after_repair_is_closed_by_coacd(tmp_path, fresh_cache, defect):
    if defect == "small hole":
        mesh = _box_with_small_hole(hole_radius_m=0.0003)
    else:
        closed = trimesh.creation.box(extents=EXTENTS)
        mesh = trimesh.Trimesh(closed.vertices, np.vstack([closed.faces, closed.faces[:2]]), process=False)
    path = tmp_path / "leaky.stl"
    mesh.export(path)
    obj = load_mesh_object(path, mass_kg=MASS_KG)
    assert not obj.mesh.is_watertight
    assert obj.mass_kg == MASS_KG and all(part.is_volume for part in obj.parts)
    # Mass properties are the parts': the pre-pass's remeshing grows the box by a fraction of a millimetre.
    assert sorted(obj.inertia_diag) == pytest.approx(_box_inertia(EXTENTS, MASS_KG), rel=0.1)
    lo, hi = np.min([p.bounds[0] for p in obj.decomposition.parts], axis=0), np.max(
        [p.bounds[1] for p in obj.decomposition.parts], axis=0)
    assert lo[2] == pytest.approx(0.0, abs=1e-12) and lo[:2] == pytest.approx(-hi[:2], abs=1e-12)
    again = load_mesh_object(path, mass_kg=MASS_KG)
    assert again.decomposition.from_cache and not obj.decomposition.from_cache
    assert again.inertia_diag == obj.inertia_diag


@pytest.mark.parametrize(
    ("name", "mesh"),
    [
        ("open-top.stl", _box_without_top(subdivisions=1)),
        ("sheets.obj", trimesh.Trimesh(
            [[0, 0, 0], [0.04, 0, 0], [0.04, 0.04, 0], [0, 0.04, 0],
             [0, 0, 0.02], [0.04, 0, 0.02], [0.04, 0.04, 0.02], [0, 0.04, 0.02]],
            [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]], process=False)),
    ],
)
def test_an_open_surface_that_encloses_nothing_is_refused_as_degenerate(tmp_path, fresh_cache, name, mesh):
    path = tmp_path / name
    mesh.export(path)
    with pytest.raises(ObjectError) as refused:
        load_mesh_object(path)
    assert str(refused.value) == (
        f"mesh {path} is degenerate: it does not enclose a volume, even with its holes narrower than 1/50 of its "
        "size closed"
    )
    # Refused before CoACD runs: nothing was decomposed or cached.
    assert not (fresh_cache / "coacd").exists()


def test_the_preprocess_mode_is_part_of_the_cache_key():
    mesh, params = trimesh.creation.box(extents=EXTENTS), CoacdParams()
    keys = {cache_key(mesh, params, mode) for mode in ("auto", "on", "off")}
    assert len(keys) == 3 and cache_key(mesh, params) == cache_key(mesh, params, "auto")


def test_a_mesh_too_big_for_the_workspace_is_refused_before_its_decomposition(tmp_path, fresh_cache):
    path = tmp_path / "crate.stl"
    trimesh.creation.box((0.04, 0.04, 0.04)).export(path)
    with pytest.raises(ObjectError) as refused:
        load_mesh_object(path, scale=20.0, fit_problem=Workspace().fit_problem)
    assert str(refused.value).startswith("object 'crate' at scale 20 is 0.8 x 0.8 x 0.8 m")
    assert "the grasp workspace takes objects up to 0.5 m across" in str(refused.value)
    assert not fresh_cache.exists() or not any(fresh_cache.rglob("*")), "CoACD ran before the size was checked"
