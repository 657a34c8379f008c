"""Objects: watertight meshes, CoACD parts and their cache, user meshes and their errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from backends.world.robot import baxter_right_arm
from objects.catalog import OBJECT_NAMES, STUDY_OBJECTS
from objects.model import load_mesh_object, load_study_object
from objects.support.errors import ObjectError


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_study_meshes_are_watertight_and_carry_study_parameters(name):
    spec = STUDY_OBJECTS[name]
    mesh = spec.build_mesh()
    assert mesh.is_watertight and mesh.is_volume
    assert mesh.bounds[0][2] == pytest.approx(0.0)
    assert spec.mass_kg > 0 and 0 < spec.alpha < 1 and spec.push_force_n > spec.push_down_force_n > 0


def test_every_object_has_a_width_the_gripper_can_close_on():
    robot = baxter_right_arm()
    closed, opened = robot.finger_gap(0.0), robot.finger_gap(robot.finger_open)
    assert closed == pytest.approx(0.0065, abs=1e-4) and opened == pytest.approx(0.0482, abs=1e-4)
    # The narrowest horizontal extent (or the stick's 20 mm, the ring's 14 mm wall) must fit.
    graspable = {"bottle": 0.034, "t-shape": 0.024, "half-nut": 0.0117, "round-nut": 0.014, "stick": 0.020}
    for name, width in graspable.items():
        assert closed < width < opened, name


def test_coacd_splits_the_t_shape_and_the_nuts_and_the_cache_is_hit(fresh_cache):
    first = {name: load_study_object(name) for name in ("t-shape", "half-nut", "round-nut")}
    for name, obj in first.items():
        assert len(obj.parts) > 1, name
        assert not obj.decomposition.from_cache
        assert all(part.is_convex for part in obj.parts)
    again = load_study_object("round-nut")
    assert again.decomposition.from_cache
    assert len(again.parts) == len(first["round-nut"].parts)


def test_a_corrupt_cache_entry_is_rebuilt(fresh_cache):
    obj = load_study_object("t-shape")
    obj.decomposition.cache_path.write_bytes(b"not an npz file")
    rebuilt = load_study_object("t-shape")
    assert not rebuilt.decomposition.from_cache
    assert len(rebuilt.parts) == len(obj.parts)
    assert load_study_object("t-shape").decomposition.from_cache


def test_mass_properties_are_the_meshes(fresh_cache):
    obj = load_study_object("half-nut")
    # The body frame is the principal frame at the centre of mass.
    assert obj.body_from_mesh[:3, 3] == pytest.approx(-obj.mesh.center_mass, abs=1e-9)
    inertia = obj.mesh.moment_inertia * obj.mass_kg / obj.mesh.volume
    assert sorted(obj.inertia_diag) == pytest.approx(sorted(np.linalg.eigvalsh(inertia)), rel=1e-6)


def test_a_user_mesh_goes_through_the_same_pipeline(tmp_path, fresh_cache):
    path = tmp_path / "block.stl"
    trimesh.creation.box(extents=(0.03, 0.05, 0.02)).export(path)
    obj = load_mesh_object(path, scale=1.5, mass_kg=0.2)
    assert obj.name == "block" and obj.mass_kg == 0.2
    assert obj.mesh.extents == pytest.approx([0.045, 0.075, 0.03])
    assert obj.mesh.bounds[0][2] == pytest.approx(0.0)
    assert len(obj.parts) >= 1


def test_unknown_object_names_the_choices():
    with pytest.raises(ObjectError, match="unknown object 'mug'; choose from bottle, t-shape"):
        load_study_object("mug")


@pytest.mark.parametrize(
    ("content", "suffix", "message"),
    [
        (None, ".obj", "mesh file not found"),
        (b"hello", ".txt", "is not a mesh file; use one of .obj, .stl, .ply"),
        (b"solid x\nfacet garbage\n", ".stl", "cannot read mesh"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", ".obj", "degenerate"),
    ],
)
def test_bad_mesh_files_are_refused_clearly(tmp_path, content, suffix, message):
    path = tmp_path / f"thing{suffix}"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ObjectError, match=message):
        load_mesh_object(path)


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan")])
def test_bad_scale_is_refused(tmp_path, scale):
    path = tmp_path / "block.stl"
    trimesh.creation.box(extents=(0.03, 0.03, 0.03)).export(path)
    with pytest.raises(ObjectError, match="--object-scale must be a positive number"):
        load_mesh_object(path, scale=scale)
