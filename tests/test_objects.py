"""Stage 1, objects: loading, validation, repair and mass properties (METHOD A1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from conftest import YCB_DIR, YCB_OBJECTS, box_mesh, require, sphere_mesh, ycb

import drake_grasp as dg
from drake_grasp.errors import (
    DegenerateMeshError,
    EmptyMeshError,
    MeshUnitsError,
    NonFiniteMeshError,
    ObjectFileNotFoundError,
)


def test_box_mass_properties_are_exact():
    extents = np.array([0.06, 0.08, 0.10])
    obj = dg.load_object(trimesh.creation.box(extents=extents), density=1000.0)
    volume = float(np.prod(extents))
    assert obj.mass_method == "exact"
    assert obj.mass == pytest.approx(1000.0 * volume, rel=1e-9)
    np.testing.assert_allclose(obj.com, 0.0, atol=1e-12)
    a, b, c = extents
    expected = obj.mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    np.testing.assert_allclose(obj.inertia, expected, rtol=1e-9, atol=1e-15)


def test_mass_override_scales_inertia():
    obj = dg.load_object(trimesh.creation.box(extents=(0.1, 0.1, 0.1)), mass=2.0)
    assert obj.mass == pytest.approx(2.0)
    assert obj.inertia[0, 0] == pytest.approx(2.0 * (0.01 + 0.01) / 12.0, rel=1e-9)


def _box_with_hole(faces_removed: int) -> trimesh.Trimesh:
    closed = box_mesh(subdivisions=3)
    top = np.flatnonzero(closed.face_normals[:, 2] > 0.99)
    centre = np.argsort(np.linalg.norm(closed.triangles_center[top, :2], axis=1))
    hole = top[centre[:faces_removed]]
    return trimesh.Trimesh(closed.vertices, np.delete(closed.faces, hole, axis=0))


def test_scan_with_small_holes_uses_voxel_fill_close_to_the_true_solid():
    """A box with a small hole (eight faces, about 2 cm wide) is not watertight; the voxel fill
    recovers its volume and centre of mass."""
    obj = dg.load_object(_box_with_hole(8), density=1000.0)
    assert not obj.watertight
    assert obj.mass_method == "voxel_fill"
    assert any("voxel fill" in note for note in obj.notes)
    assert obj.mass == pytest.approx(1000.0 * 0.06 * 0.08 * 0.10, rel=0.03)
    np.testing.assert_allclose(obj.com, 0.0, atol=2e-3)


def test_scan_with_a_large_hole_falls_back_to_the_convex_hull():
    obj = dg.load_object(_box_with_hole(400), density=1000.0)
    assert obj.mass_method == "convex_hull"
    assert any("convex hull" in note for note in obj.notes)
    assert obj.mass == pytest.approx(1000.0 * 0.06 * 0.08 * 0.10, rel=0.02)


def test_repair_merges_duplicate_vertices_and_drops_bad_faces():
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    # Unmerge every vertex (as STL files do), add a degenerate and a duplicate face.
    vertices = box.vertices[box.faces].reshape(-1, 3)
    faces = np.arange(len(vertices)).reshape(-1, 3)
    vertices = np.vstack([vertices, [[0.0, 0.0, 0.0]] * 3])
    faces = np.vstack([faces, [len(vertices) - 3, len(vertices) - 2, len(vertices) - 1], faces[0]])
    obj = dg.load_object(trimesh.Trimesh(vertices, faces, process=False))
    assert obj.repair.merged_vertices >= 36 - 8
    assert obj.repair.removed_degenerate_faces == 1
    assert obj.repair.removed_duplicate_faces == 1
    assert len(obj.faces) == 12
    assert obj.watertight


def test_inconsistent_winding_is_fixed():
    box = box_mesh(subdivisions=1)
    faces = box.faces.copy()
    faces[:5] = faces[:5, ::-1]
    obj = dg.load_object(trimesh.Trimesh(box.vertices, faces, process=False))
    assert obj.repair.fixed_winding
    assert obj.watertight
    assert obj.mesh.volume > 0


def test_the_old_cog_keyword_and_method_still_work_with_a_warning():
    """``load_object(cog=...)`` and ``GraspObject.with_cog``, the names before issue 11: the
    same override, a DeprecationWarning that points at the caller's line."""
    with pytest.warns(
        DeprecationWarning,
        match=r"load_object\(cog=\.\.\.\) is deprecated: "
        "use com=",
    ) as record:
        obj = dg.load_object(sphere_mesh(), cog=(0.0, 0.0, -0.02))
    assert record[0].filename == __file__
    assert obj.com_is_override
    np.testing.assert_allclose(obj.com, [0.0, 0.0, -0.02])
    with pytest.warns(DeprecationWarning, match="with_cog is deprecated: use with_com"):
        moved = obj.with_cog((0.0, 0.0, 0.01))
    np.testing.assert_allclose(moved.com, [0.0, 0.0, 0.01])
    with (
        pytest.warns(DeprecationWarning),
        pytest.raises(dg.InvalidParameterError, match="not both"),
    ):
        dg.load_object(sphere_mesh(), com=(0.0, 0.0, 0.0), cog=(0.0, 0.0, 0.0))


def test_com_override_is_used_and_validated():
    obj = dg.load_object(sphere_mesh(), com=(0.0, 0.0, -0.02))
    assert obj.com_is_override
    np.testing.assert_allclose(obj.com, [0.0, 0.0, -0.02])
    with pytest.raises(dg.InvalidParameterError, match="outside the object's bounding box"):
        dg.load_object(sphere_mesh(), com=(0.0, 0.0, 0.5))
    with pytest.raises(dg.InvalidParameterError, match="three finite numbers"):
        dg.load_object(sphere_mesh(), com=(0.0, float("nan"), 0.0))


def test_ycb_scan_with_missing_mtl_loads(caplog):
    path = ycb("006")
    obj = dg.load_object(path)
    assert obj.name == "006_mustard_bottle"
    assert 0.05 < obj.mass < 1.0
    assert obj.mass_method in ("exact", "voxel_fill")
    assert np.all(obj.extents < 0.25)


def test_every_ycb_object_gets_plausible_mass_properties():
    require(YCB_DIR)
    assert len(YCB_OBJECTS) == 20, f"expected 20 YCB objects in ../shared, found {len(YCB_OBJECTS)}"
    for path in YCB_OBJECTS:
        obj = dg.load_object(path)
        lower, upper = obj.mesh.bounds
        assert np.all(obj.com > lower) and np.all(obj.com < upper), path.name
        assert np.all(np.linalg.eigvalsh(obj.inertia) > 0), path.name
        hull = obj.mesh.convex_hull.volume
        assert 0.05 * hull < obj.mass / obj.density <= 1.05 * hull, path.name


# Bad input: one test per error.


def test_missing_file():
    with pytest.raises(ObjectFileNotFoundError, match="object file not found"):
        dg.load_object("/no/such/mesh.obj")


def test_unreadable_file(tmp_path):
    path = tmp_path / "broken.stl"
    path.write_bytes(b"solid x\nfacet normal garbage\x00\x01\x02 not a mesh")
    with pytest.raises((dg.ObjectLoadError, EmptyMeshError), match=r"broken\.stl"):
        dg.load_object(path)


def test_unsupported_format(tmp_path):
    path = tmp_path / "mesh.xyz"
    path.write_text("1 2 3\n")
    with pytest.raises(dg.ObjectLoadError, match="unsupported mesh format"):
        dg.load_object(path)


def test_empty_mesh(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("# nothing here\n")
    with pytest.raises(EmptyMeshError, match="0 faces"):
        dg.load_object(path)


def test_nan_vertices():
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    vertices = box.vertices.copy()
    vertices[3, 1] = math.nan
    with pytest.raises(NonFiniteMeshError, match="NaN or infinite"):
        dg.load_object(trimesh.Trimesh(vertices, box.faces, process=False))


def test_all_faces_degenerate():
    vertices = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.05, 0.0]])
    faces = np.array([[0, 1, 2], [0, 0, 3]])
    with pytest.raises(DegenerateMeshError, match="degenerate"):
        dg.load_object(trimesh.Trimesh(vertices, faces, process=False))


def test_millimetre_mesh_is_refused_with_a_scale_hint(tmp_path):
    path = tmp_path / "box_mm.stl"
    trimesh.creation.box(extents=(60.0, 80.0, 100.0)).export(path)
    with pytest.raises(MeshUnitsError, match=r"scale=0\.001"):
        dg.load_object(path)
    obj = dg.load_object(path, scale=0.001)
    np.testing.assert_allclose(np.sort(obj.extents), [0.06, 0.08, 0.10], rtol=1e-9)


def test_tiny_mesh_is_refused():
    with pytest.raises(MeshUnitsError, match="too small"):
        dg.load_object(trimesh.creation.box(extents=(0.001, 0.001, 0.001)))


def test_bad_density_and_scale():
    with pytest.raises(dg.InvalidParameterError, match="density"):
        dg.load_object(sphere_mesh(), density=-1.0)
    with pytest.raises(dg.InvalidParameterError, match="scale"):
        dg.load_object(sphere_mesh(), scale=0.0)
