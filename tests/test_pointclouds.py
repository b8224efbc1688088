"""Point clouds as object input (issue 16): reading, table removal, reconstruction, partial
views, and the contact pipeline on clouds compared with the meshes they were sampled from."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import trimesh
from conftest import REPO, box_mesh, sphere_mesh

import drake_grasp as dg
from drake_grasp.errors import MeshUnitsError, NonFiniteMeshError
from drake_grasp.pipeline import ContactPlanner
from drake_grasp.pointclouds import (
    CloudObject,
    CloudParameters,
    PointCloudError,
    assumed_geometry,
    completion_centre,
    detect_support_plane,
    read_point_cloud,
    rotation_axis,
    surface_distances,
    surface_nets,
    symmetry_centre,
    write_point_cloud,
)
from drake_grasp.quality import force_closure_epsilon

RADIUS = 0.04
BOX = np.array([0.06, 0.08, 0.10])
FULL = CloudParameters(table="keep")


def sampled(mesh: trimesh.Trimesh, count: int = 8000) -> tuple[np.ndarray, np.ndarray]:
    points, faces = trimesh.sample.sample_surface_even(mesh, count, seed=0)
    return points, mesh.face_normals[faces]


@pytest.fixture(scope="module")
def sphere_plan() -> dg.ContactPlan:
    return ContactPlanner(dg.load_object(sphere_mesh(RADIUS), name="sphere")).plan(3)


@pytest.fixture(scope="module")
def box_plan() -> dg.ContactPlan:
    return ContactPlanner(dg.load_object(box_mesh(tuple(BOX)), name="box")).plan(3, num_grasps=20)


# --- reading --------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".npy", ".npz"])
@pytest.mark.parametrize("with_normals", [True, False])
def test_formats_round_trip(tmp_path, suffix, with_normals):
    points, normals = sampled(sphere_mesh(RADIUS), 500)
    path = write_point_cloud(tmp_path / f"cloud{suffix}", points, normals if with_normals else None)
    read, read_normals, _ = read_point_cloud(path)
    np.testing.assert_allclose(read, points, atol=1e-6)  # float32 in PLY and PCD
    if with_normals:
        np.testing.assert_allclose(read_normals, normals, atol=1e-6)
    else:
        assert read_normals is None
    assert dg.load_object(path, cloud=FULL).view == "full"


def test_drake_point_cloud():
    from pydrake.perception import BaseField, Fields, PointCloud

    points, normals = sampled(sphere_mesh(RADIUS), 3000)
    cloud = PointCloud(len(points), Fields(BaseField.kXYZs | BaseField.kNormals))
    cloud.mutable_xyzs()[:] = points.T
    cloud.mutable_normals()[:] = normals.T
    obj = dg.load_object(cloud, cloud=FULL)
    assert isinstance(obj, CloudObject) and obj.view == "full"
    np.testing.assert_allclose(obj.normals, normals, atol=1e-6)  # given normals are kept


# --- known answers --------------------------------------------------------------------------


def test_surface_nets_sphere_known_answer():
    """The zero level of |x| - r on a grid: every vertex within a tenth of a voxel of the
    sphere, a closed surface whose volume is the ball's within 2 %."""
    pitch, r = 0.002, 0.03
    n = 40
    origin = np.full(3, -n / 2 * pitch)
    grid = origin + pitch * np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), axis=-1)
    vertices, faces = surface_nets(np.linalg.norm(grid, axis=-1) - r, origin, pitch)
    assert np.abs(np.linalg.norm(vertices, axis=1) - r).max() < 0.1 * pitch
    mesh = trimesh.Trimesh(vertices, faces)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(4 / 3 * math.pi * r**3, rel=0.02)  # outward winding


def test_a_cloud_takes_the_com_override_and_the_old_cog_keyword():
    """``com=`` reaches a cloud's object; ``cog=``, its name before issue 11, too, with a
    DeprecationWarning (load_point_cloud's own keyword and load_object's)."""
    from drake_grasp.pointclouds import load_point_cloud

    points, normals = sampled(sphere_mesh(RADIUS), 3000)
    cloud = np.hstack([points, normals])
    com = (0.0, 0.0, 0.01)
    np.testing.assert_allclose(load_point_cloud(cloud, com=com, params=FULL).com, com)
    with pytest.warns(DeprecationWarning, match=r"load_point_cloud\(cog=\.\.\.\)"):
        np.testing.assert_allclose(load_point_cloud(cloud, cog=com, params=FULL).com, com)
    with pytest.warns(DeprecationWarning, match=r"load_object\(cog=\.\.\.\)"):
        obj = dg.load_object(cloud, cog=com, cloud=FULL)
    assert isinstance(obj, CloudObject) and obj.com_is_override
    np.testing.assert_allclose(obj.com, com)


def test_table_plane_found_and_a_box_face_is_not_a_table():
    """A box on a tilted table (points in a camera-like frame): the plane is the table, within
    a degree and a millimetre; the box alone has large flat faces but no table."""
    box, _ = sampled(trimesh.creation.box(BOX), 6000)
    box = box[box[:, 2] > -BOX[2] / 2 + 1e-4]  # the face on the table is not seen
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.15, 0.15, (4000, 2)), np.full(4000, -BOX[2] / 2)])
    table = table[np.any(np.abs(table[:, :2]) > BOX[:2] / 2 + 0.002, axis=1)]
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("xyz", [30, -20, 10], degrees=True).as_matrix()
    cloud = np.concatenate([box, table]) @ R.T + [0.1, 0.0, 0.5]
    plane, inliers = detect_support_plane(cloud)
    assert plane is not None
    assert math.degrees(math.acos(min(1.0, plane[:3] @ R[:, 2]))) < 1.0
    assert plane[3] == pytest.approx(
        R[:, 2] @ ([0.1, 0.0, 0.5] + R @ [0, 0, -BOX[2] / 2]), abs=1e-3
    )
    assert inliers.sum() == pytest.approx(len(table), rel=0.05)
    assert detect_support_plane(box)[0] is None

    obj = dg.load_object(cloud)
    assert obj.support_plane is not None and len(obj.points) < len(box) + 10
    scene = obj.support_scene()
    scene.check_resting(obj)  # the reconstruction stands on the detected table
    # The world z of the object's top is the box's height.
    top = (obj.mesh.vertices @ scene.X_WO[:3, :3].T + scene.X_WO[:3, 3])[:, 2].max()
    assert top == pytest.approx(BOX[2], abs=0.003)


# --- full clouds give the mesh's grasps -----------------------------------------------------


@pytest.mark.parametrize("with_normals", [True, False])
def test_sphere_cloud_grasps_equal_the_mesh_ones(sphere_plan, with_normals):
    """Every grasp on the cloud of a sphere has its contacts on the true sphere with radial
    normals, and force closure as good as the mesh plan's (the sphere's grasps are all alike
    up to a rotation, so positions are not compared)."""
    points, normals = sampled(sphere_mesh(RADIUS))
    obj = dg.load_object(
        points if not with_normals else np.column_stack([points, normals]), cloud=FULL
    )
    assert obj.view == "full" and not obj.mass_uncertain
    assert surface_distances(obj.mesh, sphere_mesh(RADIUS))["chamfer"] < 0.001
    plan = ContactPlanner(obj).plan(3)
    assert len(plan.grasps) == len(sphere_plan.grasps) > 0
    mesh_epsilon = min(g.epsilon for g in sphere_plan.grasps)
    for grasp in plan.grasps:
        radial = grasp.points / np.linalg.norm(grasp.points, axis=1, keepdims=True)
        assert np.abs(np.linalg.norm(grasp.points, axis=1) - RADIUS).max() < 0.0015
        assert np.degrees(np.arccos(np.einsum("ij,ij->i", radial, grasp.normals))).max() < 10
        true_epsilon = force_closure_epsilon(grasp.points, radial, np.zeros(3), RADIUS, 0.5)
        assert true_epsilon >= 0.8 * mesh_epsilon


def _box_normals(points: np.ndarray) -> np.ndarray:
    k = np.argmax(np.abs(points) / (BOX / 2), axis=-1)
    normals = np.zeros_like(points)
    np.put_along_axis(
        normals, k[..., None], np.sign(np.take_along_axis(points, k[..., None], axis=-1)), axis=-1
    )
    return normals


@pytest.mark.parametrize("with_normals", [True, False])
def test_box_cloud_grasps_match_mesh_candidates(box_plan, with_normals):
    """Each grasp on the box's cloud uses the contact regions of one of the mesh pipeline's
    feasible candidates (the same box faces, the thumb within a patch, 2.5 cm, of such a
    candidate's thumb), lies on the true box, and is in force closure with the true normals."""
    points, normals = sampled(box_mesh(tuple(BOX)))
    obj = dg.load_object(
        points if not with_normals else np.column_stack([points, normals]), cloud=FULL
    )
    plan = ContactPlanner(obj).plan(3, num_grasps=5)
    assert len(plan.grasps) == 5
    feasible = box_plan.candidates.points[box_plan.feasibility.feasible]
    for grasp in plan.grasps:
        on_box = np.max(np.abs(grasp.points) / (BOX / 2), axis=1)
        assert np.abs(on_box - 1).max() * BOX.min() / 2 < 0.002
        # The same faces, in any finger order; then the nearest such candidate contact by
        # contact (the two surfaces' patches are seeded apart, up to a patch, 2.5 r_f).
        faces = np.sort(_box_normals(feasible) @ [1, 2, 3], axis=1)
        mine = np.sort(_box_normals(grasp.points) @ [1, 2, 3])
        same = np.all(faces == mine, axis=1)
        assert same.any(), f"no mesh candidate on the faces {mine}"
        nearest = np.linalg.norm(feasible[same][:, 0] - grasp.points[0], axis=1).min()
        assert nearest < 0.025, f"nearest mesh thumb {1000 * nearest:.1f} mm"
        epsilon = force_closure_epsilon(
            grasp.points,
            _box_normals(grasp.points),
            np.zeros(3),
            float(np.linalg.norm(BOX / 2)),
            0.5,
        )
        assert epsilon > 0


# --- a rendered single view -----------------------------------------------------------------


@pytest.fixture(scope="module")
def mug_view():
    from drake_grasp.camera import CameraParameters, render_views, resting_pose

    path = dg.bundled_object("mug")
    true = dg.load_object(path)
    X_WO = resting_pose(true.mesh)
    world = true.mesh.copy().apply_transform(X_WO)
    eye = world.bounds.mean(axis=0) + np.array([0.35, 0.1, 0.3])
    (view,) = render_views(path, X_WO, [eye], CameraParameters(width=320, height=240))
    return world, view


def _assert_seen_from(
    eye: np.ndarray, world: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray
) -> None:
    """Every contact lies within 5 mm of the TRUE mesh, its normal faces the camera, and the
    ray from the camera reaches it first on the TRUE mesh (within 6 mm)."""
    if not len(points):
        return
    closest, _, _ = trimesh.proximity.closest_point(world, points)
    assert np.linalg.norm(closest - points, axis=1).max() < 0.005
    to_eye = eye - points
    assert np.all(np.einsum("ij,ij->i", normals, to_eye) > 0)
    direction = -to_eye / np.linalg.norm(to_eye, axis=1, keepdims=True)
    hits, rays, _ = trimesh.ray.ray_triangle.RayMeshIntersector(world).intersects_location(
        np.tile(eye, (len(points), 1)), direction, multiple_hits=False
    )
    first = np.full(len(points), np.inf)
    first[rays] = np.linalg.norm(hits - eye, axis=1)
    assert np.all(first >= np.linalg.norm(to_eye, axis=1) - 0.006)


def test_single_view_contacts_lie_on_the_observed_side(mug_view):
    """The mug seen once from a camera on a table, contacts on observed surface only
    (``contacts="observed"``; the mirror completion, whose mesh has observed grasps on this
    view): a partial view with the table removed; every contact the pipeline returns faces the
    camera and is visible from it on the TRUE mesh, none is flagged assumed, and the report
    names the assumed CoG. With the full friction cone (``normal_error_deg=0``): narrowed by
    the default 5 deg for the normals' error, this view's observed surface gives no grasp."""
    world, view = mug_view
    params = CloudParameters(
        viewpoint=tuple(view.eye), contacts="observed", completion="mirror", normal_error_deg=0
    )
    obj = dg.load_object(view.points, cloud=params)
    assert obj.view == "partial" and obj.mass_uncertain and obj.support_plane is not None
    assert obj.support_plane[:3] @ [0, 0, 1] > 0.999 and abs(obj.support_plane[3]) < 0.002
    assert obj.with_completed_contacts() is None
    scene = obj.support_scene()
    plan = ContactPlanner(obj, scene=scene.in_object_frame()).plan(3, num_grasps=5)
    assert plan.grasps, plan.report.message
    assert plan.report.rejected["observed"] > 0
    assert plan.report.assumed_grasps == 0 and plan.report.observed_only_message == ""
    for grasp in plan.grasps:
        assert grasp.assumed == (False,) * 3
        _assert_seen_from(view.eye, world, grasp.points, grasp.normals)
    reasons = assumed_geometry(obj, np.array([g.points for g in plan.grasps]), 0.01)
    assert all("CoG from the completed view" in r for r in reasons)
    # A plan with no grasp has nothing that relies on assumed geometry (it raised before).
    assert assumed_geometry(obj, np.array([g.points for g in []]), 0.01) == []


def test_single_view_observed_grasps_come_first(mug_view):
    """The default policy on the mug's view: when observed surface gives fewer grasps than
    asked, grasps with a contact on the completion follow the observed ones (never before),
    each contact's flag is exactly "not on observed surface", the unflagged contacts are seen
    from the camera on the TRUE mesh, and the report says why observed surface fell short."""
    world, view = mug_view
    obj = dg.load_object(view.points, cloud=CloudParameters(viewpoint=tuple(view.eye)))
    scene = obj.support_scene()
    plan = ContactPlanner(obj, scene=scene.in_object_frame()).plan(3, num_grasps=12)
    relies = [g.relies_on_assumed for g in plan.grasps]
    assert relies == sorted(relies), relies  # observed-only grasps first
    assert plan.report.assumed_grasps == sum(relies) > 0
    assert plan.report.observed_only_message
    for grasp in plan.grasps:
        flags = np.array(grasp.assumed)
        np.testing.assert_array_equal(flags, ~obj.on_observed_surface(grasp.points, grasp.normals))
        _assert_seen_from(view.eye, world, grasp.points[~flags], grasp.normals[~flags])
    reasons = assumed_geometry(
        obj, np.array([g.points for g in plan.grasps]), 0.01, [g.assumed for g in plan.grasps]
    )
    assert [("on assumed surface" in r) for r in reasons] == relies


# --- a partial view completed: known answers ------------------------------------------------

CAP_EYE = np.array([0.5, 0.0, 0.0])
CAP_RELIABLE_DEG = 60.0


def _sphere_cap(unseen_margin: float = 0.01) -> CloudObject:
    """A sphere (radius 4 cm, centre at the origin) seen from +x: the points within 80 degrees
    of the view axis (a camera loses the grazing rest), 0.3 mm noise, no table; normals are
    reliable within 60 degrees of the camera."""
    points, _ = trimesh.sample.sample_surface_even(
        trimesh.creation.icosphere(5, radius=RADIUS), 12000, seed=0
    )
    cap = points[points[:, 0] / RADIUS > math.cos(math.radians(80.0))]
    cap = cap + np.random.default_rng(0).normal(0.0, 0.0003, cap.shape)
    params = CloudParameters(
        viewpoint=tuple(CAP_EYE), grazing_angle_deg=CAP_RELIABLE_DEG, unseen_margin=unseen_margin
    )
    return dg.load_object(cap, cloud=params)


@pytest.fixture(scope="module")
def sphere_cap() -> CloudObject:
    return _sphere_cap()


def _view_angle(points: np.ndarray) -> np.ndarray:
    """Degrees between each point's direction from the sphere's centre and the camera's."""
    return np.degrees(np.arccos(points[:, 0] / np.linalg.norm(points, axis=1)))


def test_half_sphere_grasps_use_the_completed_side(sphere_cap):
    """Known answer: at mu = 0.5 a contact can push back towards the camera only if its
    normal is more than 90 - atan(0.5) = 63.4 degrees from the view axis (68.4 with the cone
    narrowed by the view's 5 deg normal error), and the reliable observed normals are within
    60: no observed-only grasp is in force closure. So every grasp
    has a contact on the completion (the point reflection through the centre the normals point
    at, here the sphere's), flagged assumed exactly where it is on the far side (checked by
    the angle alone, independently of the flags), every contact within 1.5 mm of the TRUE
    sphere, and in force closure with the TRUE radial normals."""
    obj = sphere_cap
    assert obj.view == "partial" and obj.completion == "symmetric"
    np.testing.assert_allclose(obj.symmetry[:3, :3], -np.eye(3))
    assert np.linalg.norm(obj.symmetry[:3, 3]) < 0.002  # reflection through ~the centre
    assert surface_distances(obj.mesh, sphere_mesh(RADIUS))["chamfer"] < 0.0015
    plan = ContactPlanner(obj).plan(3, num_grasps=4)
    assert len(plan.grasps) == 4, plan.report.message
    assert plan.report.observed_only_message.startswith("No 3-finger grasp")
    # The reliable cap's normals span at most 2 x 60 degrees (plus the noise), fewer than a
    # pinch's 180 - 2 atan(0.5) = 126.9, and than the 136.9 of the cone narrowed by the view's
    # 5 deg normal error (mu = tan(atan(0.5) - 5 deg) = 0.395): the report says so.
    assert 110 < obj.observed_normal_spread() < 126.9
    assert (
        "two opposed contacts need 137 at mu = 0.395 (0.5 with its cone narrowed by 5 deg"
        in plan.report.observed_only_message
    )
    assert plan.report.assumed_grasps == 4
    for grasp in plan.grasps:
        angle = _view_angle(grasp.points)
        flags = np.array(grasp.assumed)
        assert flags.any()
        np.testing.assert_array_equal(flags, angle > 90.0)
        # Contacts only on the reliable cap (< 60 deg) or its copy (> 120 deg).
        assert np.all((angle < CAP_RELIABLE_DEG + 3) | (angle > 180 - CAP_RELIABLE_DEG - 3))
        assert np.abs(np.linalg.norm(grasp.points, axis=1) - RADIUS).max() < 0.0015
        radial = grasp.points / np.linalg.norm(grasp.points, axis=1, keepdims=True)
        assert force_closure_epsilon(grasp.points, radial, np.zeros(3), RADIUS, 0.5) > 0
    reasons = assumed_geometry(
        obj, np.array([g.points for g in plan.grasps]), 0.01, [g.assumed for g in plan.grasps]
    )
    assert all("on assumed surface (the symmetric completion)" in r for r in reasons)


def test_half_sphere_observed_only_explains_itself(sphere_cap):
    """With ``contacts="observed"`` the same view gives no grasp, and the message says why."""
    obj = replace(sphere_cap, contacts="observed")
    plan = ContactPlanner(obj).plan(3, num_grasps=4)
    assert plan.grasps == []
    assert plan.report.message.startswith("No 3-finger grasp")
    assert plan.report.observed_only_message == ""


def test_unseen_volume_ends_near_the_completion():
    """The palm test's unseen volume is the camera's shadow within ``unseen_margin`` of the
    completion: on the view axis behind the sphere's completed back (x = -R), 2 mm further is
    occupied, 7 mm is free with a 4 mm margin (occupied before the margin existed: the whole
    shadow was), and 2 mm outside the sphere's side in front of it is free."""
    obj = _sphere_cap(unseen_margin=0.004)
    assert obj.occupancy.pitch < 0.001
    assert obj.occupancy.contains(np.array([-RADIUS - 0.002, 0.0, 0.0]), deep=True)
    assert not obj.occupancy.contains(np.array([-RADIUS - 0.007, 0.0, 0.0]), deep=True)
    assert not obj.occupancy.contains(np.array([0.0, RADIUS + 0.002, 0.0]), deep=True)


def _cylinder_front(axis: int, centre: np.ndarray, eye: np.ndarray) -> tuple:
    """Points and outward normals of a cylinder (radius 3 cm, 10 cm long, along ``axis``)
    on the half facing ``eye``."""
    cylinder = trimesh.creation.cylinder(radius=0.03, height=0.10, sections=96)
    if axis != 2:
        cylinder.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
    cylinder.apply_translation(centre)
    points, faces = trimesh.sample.sample_surface_even(cylinder, 6000, seed=0)
    normals = cylinder.face_normals[faces]
    front = np.einsum("ij,ij->i", normals, eye - points) > 0.1
    return points[front], normals[front]


@pytest.mark.parametrize("axis", [2, 1])
def test_symmetry_centre_is_on_a_cylinder_axis(axis):
    """A cylinder standing (axis z) or lying (axis y) seen from the side: the normals' lines
    meet on its axis, so the centre is on it within 0.5 mm (along the axis itself the middle
    of the seen extent)."""
    centre = np.array([0.10, -0.05, 0.08])
    points, normals = _cylinder_front(axis, centre, centre + np.array([0.5, 0.1, 0.3]))
    found = symmetry_centre(points, normals)
    off_axis = [k for k in range(3) if k != axis]
    np.testing.assert_allclose(found[off_axis], centre[off_axis], atol=5e-4)


def test_symmetry_centre_of_a_box_seen_at_a_corner():
    """A box seen from above a corner shows three faces; each face's normal lines pass
    through that face's middle, so together they meet at the box's centre (0.5 mm)."""
    box = box_mesh(tuple(BOX))
    centre = np.array([0.02, 0.03, 0.05])
    box.apply_translation(centre)
    eye = centre + np.array([0.4, 0.3, 0.35])
    points, faces = trimesh.sample.sample_surface_even(box, 8000, seed=0)
    normals = box.face_normals[faces]
    seen = np.einsum("ij,ij->i", normals, eye - points) > 0
    np.testing.assert_allclose(symmetry_centre(points[seen], normals[seen]), centre, atol=5e-4)


def _rendered_view(mesh: trimesh.Trimesh, elevation_deg: float):
    """One 320 x 240 view (1.5 mm noise) of ``mesh`` resting on the table, from 0.6 m at
    ``elevation_deg`` (the benchmark's camera)."""
    from drake_grasp.camera import CameraParameters, orbit_eyes, render_views

    X_WO = np.eye(4)
    X_WO[2, 3] = -mesh.bounds[0, 2]
    centre = mesh.bounds.mean(axis=0) + X_WO[:3, 3]
    (eye,) = orbit_eyes(centre, 0.6, elevation_deg, 1, azimuth0_deg=30.0)
    (view,) = render_views(mesh, X_WO, [eye], CameraParameters(width=320, height=240))
    return centre, view


@pytest.mark.parametrize("elevation", [35.0, 55.0])
def test_rendered_ball_is_completed_about_its_centre(elevation):
    """A ball of radius 4 cm on the table seen once (the benchmark's camera, 1.5 mm depth
    noise): a sphere explains the view, so the half turn is about the vertical through the
    fitted centre: radius within 1.5 mm, the axis within 1.5 mm of the ball's centre, and the
    completed ball's depth along the view at its equator within 3 mm of its diameter (its back
    is where the ball's is; below, the unseen space down to the table is filled)."""
    from drake_grasp.pointclouds import completion_centre

    centre, view = _rendered_view(sphere_mesh(RADIUS), elevation)
    params = CloudParameters(viewpoint=tuple(view.eye), assumed_inset=0.0)
    obj = dg.load_object(view.points, cloud=params)
    found = completion_centre(obj.points, obj.normals, obj.reliable, floor=True)
    assert found.method == "sphere"
    assert any("centre of a sphere" in note for note in obj.notes)
    assert abs(found.sphere_radius - RADIUS) < 0.0015
    axis = 0.5 * obj.symmetry[:2, 3]  # a half turn about (x, y): t = 2 (x, y)
    assert np.linalg.norm(axis - centre[:2]) < 0.0015
    along = centre[:2] - view.eye[:2]
    along /= np.linalg.norm(along)
    equator = np.abs(obj.mesh.vertices[:, 2] - centre[2]) < 0.004
    depth = np.ptp(obj.mesh.vertices[equator, :2] @ along)
    assert abs(depth - 2 * RADIUS) < 0.003, f"completed depth {1000 * depth:.1f} mm"


def test_assumed_inset_moves_the_copy_in():
    """The ball's completion with a 3 mm ``assumed_inset``: its back at the equator is 3 mm
    nearer the camera than without (within 1 mm), the front (observed) stays, and a contact
    on the completed copy is accepted on the inset copy, not 6 mm out (without the inset: 3
    mm out, where the copy then is)."""
    centre, view = _rendered_view(sphere_mesh(RADIUS), 35.0)
    along = centre[:2] - view.eye[:2]
    along /= np.linalg.norm(along)
    spans, objects = {}, {}
    for inset in (0.0, 0.003):
        obj = dg.load_object(
            view.points, cloud=CloudParameters(viewpoint=tuple(view.eye), assumed_inset=inset)
        )
        assert obj.assumed_inset == inset
        v = obj.mesh.vertices[np.abs(obj.mesh.vertices[:, 2] - centre[2]) < 0.004]
        depth = (v[:, :2] - centre[:2]) @ along
        spans[inset], objects[inset] = (depth.min(), depth.max()), obj.with_completed_contacts()
    assert abs(spans[0.003][0] - spans[0.0][0]) < 0.001  # the observed front
    assert abs((spans[0.0][1] - spans[0.003][1]) - 0.003) < 0.001  # the back
    back = np.append(centre[:2] + (RADIUS - 0.003) * along, centre[2])
    normal = np.append(along, 0.0)
    assert objects[0.003].on_completed_copy(back, normal, tolerance=0.0025)
    assert not objects[0.003].on_completed_copy(back + 0.006 * normal, normal, tolerance=0.0025)
    assert objects[0.0].on_completed_copy(back + 0.003 * normal, normal, tolerance=0.0025)


def test_rendered_box_turns_about_its_top_face():
    """A box seen once at a corner: no sphere explains its flat faces (the fit's residual is
    several noise floors); its flat top covers its outline, so the half turn is about the
    top's centroid, the box's centre within 1.5 mm (the normals' meeting point missed it by
    2.9 mm on this view: its sides are seen in part and obliquely)."""
    from drake_grasp.pointclouds import completion_centre

    centre, view = _rendered_view(box_mesh(tuple(BOX)), 35.0)
    obj = dg.load_object(view.points, cloud=CloudParameters(viewpoint=tuple(view.eye)))
    found = completion_centre(obj.points, obj.normals, obj.reliable, floor=True)
    assert found.sphere_rms > 3 * found.noise_floor
    assert found.method == "top" and found.top_cover > 0.85
    assert np.linalg.norm(0.5 * obj.symmetry[:2, 3] - centre[:2]) < 0.0015


def _pear_mesh() -> trimesh.Trimesh:
    """A pear-like solid of revolution about z, 10 cm long: a big end (up to 3 cm radius)
    and a small one, so a half turn about a line across its axis does not map it onto
    itself, while a reflection about any plane through its axis does."""
    z = np.linspace(0.0, 0.10, 41)
    r = 0.035 * np.sin(np.pi * z / 0.10) ** 0.5 * (1.0 - 0.45 * z / 0.10)
    r[0] = r[-1] = 0.0
    mesh = trimesh.creation.revolve(np.column_stack([r, z]), sections=64)
    mesh.fix_normals()
    return mesh


def test_rotation_axis_of_a_tilted_solid_of_revolution():
    """Every normal line of a solid of revolution meets its axis: sampled exactly, the pear
    tilted by 40 degrees and moved gives its axis within 0.2 degrees and 0.5 mm, the lines
    within 1.5 mm of it (RMS; the facets' normals), while a box's normals fit no axis (RMS
    over 1 cm)."""
    R = trimesh.transformations.rotation_matrix(0.7, [0.3, 1.0, 0.2])
    origin = np.array([0.05, -0.02, 0.03])
    pear = _pear_mesh().apply_transform(R).apply_translation(origin)
    points, faces = trimesh.sample.sample_surface_even(pear, 4000, seed=0)
    axis = rotation_axis(points, pear.face_normals[faces])
    direction = R[:3, :3] @ [0.0, 0.0, 1.0]
    assert math.degrees(math.acos(min(1.0, abs(axis.direction @ direction)))) < 0.2
    offset = origin - axis.point
    assert np.linalg.norm(offset - (offset @ axis.direction) * axis.direction) < 5e-4
    assert axis.rms < 0.0015
    box = box_mesh(tuple(BOX))
    points, faces = trimesh.sample.sample_surface_even(box, 4000, seed=0)
    assert rotation_axis(points, box.face_normals[faces]).rms > 0.01


@pytest.mark.parametrize("elevation", [35.0, 55.0])
def test_a_pear_lying_on_its_side_is_completed_about_its_axis_plane(elevation):
    """The pear resting on its side, seen once across its axis (the benchmark's camera):
    its normals fit a lying axis, and the view contradicts the half turn's copies (its big
    end turned onto the small one sticks out of the outline), so the completion is the
    reflection about the vertical plane through the axis: its copies of the observed points
    lie within 4 mm of the true surface (95th percentile), the half turn's about the same
    centre more than twice as far, and the completed CoG is within 5 mm."""
    from scipy.spatial import cKDTree

    from drake_grasp.camera import CameraParameters, render_views, resting_pose

    pear = _pear_mesh()
    X_WO = resting_pose(pear)
    world = pear.copy().apply_transform(X_WO)
    along = X_WO[:3, :3] @ [0.0, 0.0, 1.0]
    side = np.array([-along[1], along[0], 0.0]) / np.linalg.norm(along[:2])
    up = math.radians(elevation)
    eye = world.bounds.mean(axis=0) + 0.6 * (
        math.cos(up) * side + np.array([0.0, 0.0, math.sin(up)])
    )
    (view,) = render_views(pear, X_WO, [eye], CameraParameters(width=320, height=240))
    obj = dg.load_object(view.points, cloud=CloudParameters(viewpoint=tuple(view.eye)))
    assert any("lying axis of revolution" in note for note in obj.notes)
    assert np.linalg.det(obj.symmetry[:3, :3]) < 0  # a reflection, not a half turn
    truth = cKDTree(trimesh.sample.sample_surface(world, 30000, seed=0)[0])

    def copy_error(X: np.ndarray) -> float:
        copies = obj.points @ X[:3, :3].T + X[:3, 3]
        return float(np.percentile(truth.query(copies)[0], 95))

    centre = completion_centre(obj.points, obj.normals, obj.reliable, floor=True).centre
    turn = np.eye(4)
    turn[:3, :3] = np.diag([-1.0, -1.0, 1.0])
    turn[:2, 3] = 2.0 * centre[:2]
    assert copy_error(obj.symmetry) < 0.004
    assert copy_error(turn) > 2.0 * copy_error(obj.symmetry)
    assert np.linalg.norm(obj.com - dg.load_object(world).com) < 0.005


def test_a_standing_can_keeps_the_half_turn():
    """A can standing on the table: its axis is vertical, where the half turn is exact and
    a vertical plane through the axis is not defined, so the map stays the half turn."""
    can = trimesh.creation.cylinder(radius=0.035, height=0.10, sections=64)
    _, view = _rendered_view(can, 35.0)
    obj = dg.load_object(view.points, cloud=CloudParameters(viewpoint=tuple(view.eye)))
    # (in the cloud's frame: the fitted table plane is tilted by a fraction of a degree)
    np.testing.assert_allclose(obj.symmetry[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=0.01)


def test_fingertip_normals_of_a_reconstructed_sphere():
    """A sphere's cloud reconstructed by surface nets: at points on the reconstruction, the
    fingertip disc's mean normal is within 2 deg of the true radial direction at the 95th
    percentile, and nearer it than the single facet's normal there (the contouring's facets
    scatter)."""
    points = sampled(sphere_mesh(RADIUS))[0]
    obj = dg.load_object(points, cloud=CloudParameters(table="keep"))
    on_surface, faces = trimesh.sample.sample_surface(obj.mesh, 300, seed=3)
    radial = on_surface / np.linalg.norm(on_surface, axis=1, keepdims=True)

    def degrees(n: np.ndarray) -> np.ndarray:
        return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, radial), -1.0, 1.0)))

    disc = degrees(obj.fingertip_normals(on_surface))
    facet = degrees(obj.mesh.face_normals[faces])
    assert np.percentile(disc, 95) < 2.0
    assert np.median(disc) < np.median(facet)


def test_completion_parameters_are_checked():
    for bad in ({"completion": "hull"}, {"contacts": "any"}, {"unseen_margin": -0.01}):
        with pytest.raises(dg.InvalidParameterError):
            CloudParameters(**bad)


def test_contact_grasp_json_keeps_the_assumed_flags(sphere_cap):
    """``ContactGrasp.assumed`` is written as the JSON key "assumed" and read back; a
    dictionary without it (written before issue 16's second pass) reads as no flags."""
    from drake_grasp.ranking import ContactGrasp

    grasp = ContactPlanner(sphere_cap).plan(3, num_grasps=1).grasps[0]
    data = grasp.to_dict()
    assert data["assumed"] == list(grasp.assumed)
    assert ContactGrasp.from_dict(data).assumed == grasp.assumed
    del data["assumed"]
    old = ContactGrasp.from_dict(data)
    assert old.assumed == () and not old.relies_on_assumed


def test_unseen_volume_blocks_the_palm(mug_view):
    """The occupancy grid the palm test reads marks the space behind the observed surface:
    a point 2 cm behind the mug's visible side along the camera ray is occupied, although the
    completion may not reach there; a point 2 cm in front is free."""
    _, view = mug_view
    obj = dg.load_object(view.points, cloud=CloudParameters(viewpoint=tuple(view.eye)))
    p = obj.points[obj.reliable][0]
    ray = (p - view.eye) / np.linalg.norm(p - view.eye)
    assert obj.occupancy.contains(p + 0.02 * ray, deep=True)
    assert not obj.occupancy.contains(p - 0.02 * ray, deep=True)


# --- bad input ------------------------------------------------------------------------------


def _run_plan(path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "drake_grasp.cli", "plan", str(path), "--no-progress"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
    )


def _table_only() -> np.ndarray:
    rng = np.random.default_rng(1)
    table = np.column_stack([rng.uniform(-0.2, 0.2, (3000, 2)), rng.normal(0, 0.0005, 3000)])
    blob = rng.normal([0, 0, 0.01], 0.001, (50, 3))  # a crumb on the table
    return np.concatenate([table, blob])


@pytest.mark.parametrize(
    ("make", "message", "error"),
    [
        (
            lambda p: np.where(np.arange(len(p))[:, None] == 7, np.nan, p),
            "NaN or infinite",
            NonFiniteMeshError,
        ),
        (lambda p: p[:50], "at least 200", PointCloudError),
        (lambda p: 1000 * p, "scale=0.001", MeshUnitsError),
        (lambda p: _table_only(), "mostly a table plane", PointCloudError),
    ],
)
def test_bad_clouds_exit_2_with_one_line(tmp_path, make, message, error):
    points, _ = sampled(sphere_mesh(RADIUS), 2000)
    path = write_point_cloud(tmp_path / "bad.ply", make(points))
    with pytest.raises(error, match=message):
        dg.load_object(path)
    result = _run_plan(path)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in result.stderr


def test_cli_plans_on_a_cloud(tmp_path):
    """``drake-grasp contacts CLOUD.npz`` finds grasps on a sampled box cloud (exit 0)."""
    points, normals = sampled(box_mesh(tuple(BOX)), 6000)
    path = write_point_cloud(tmp_path / "box.npz", points, normals)
    result = subprocess.run(
        [sys.executable, "-m", "drake_grasp.cli", "contacts", str(path), "--cloud-table", "keep"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "point cloud (full view)" in result.stdout


# --- the optional extra ---------------------------------------------------------------------


def test_open3d_poisson_reconstruction():
    pytest.importorskip("open3d")
    points, normals = sampled(sphere_mesh(RADIUS))
    obj = dg.load_object(
        np.column_stack([points, normals]),
        cloud=CloudParameters(table="keep", reconstruction="poisson"),
    )
    assert surface_distances(obj.mesh, sphere_mesh(RADIUS))["chamfer"] < 0.001


def test_a_single_views_normal_error_is_carried_by_the_object(sphere_cap):
    """A partial view carries ``CloudParameters.normal_error_deg`` (5 deg by default, what
    the planner narrows its cones by) and says so in its notes; a full cloud, like a mesh,
    carries none; the parameter is checked."""
    assert sphere_cap.view == "partial" and sphere_cap.normal_error_deg == 5.0
    assert any("narrowed by 5 deg" in note for note in sphere_cap.notes)
    points, normals = sampled(sphere_mesh(RADIUS))
    assert dg.load_object(np.column_stack([points, normals]), cloud=FULL).normal_error_deg == 0
    assert dg.load_object(sphere_mesh(RADIUS)).normal_error_deg == 0
    for bad in (-1.0, 45.0, math.nan):
        with pytest.raises(dg.InvalidParameterError):
            CloudParameters(normal_error_deg=bad)


def test_a_rendered_single_view_of_a_ycb_can_passes_the_pick_on_the_true_mesh():
    """End to end from what a camera sees: the YCB master chef can (its measured mass) rests
    on a table in its most stable pose; Drake's renderer takes one depth view from 35 deg
    above, 0.6 m away (1.5 mm noise, grazing pixels dropped); the human hand plans 3-finger
    grasps on that cloud alone, its detected table the scene; every returned grasp is
    verified in the pick test against the TRUE mesh. Its contacts lie within 5 mm of the
    true surface, the ones on observed surface face the camera, their normals are the
    fingertip discs' means, and the grasps pass."""
    from conftest import YCB_MASSES, ycb

    from drake_grasp import simulate
    from drake_grasp.camera import CameraParameters, orbit_eyes, render_views, resting_pose

    path = ycb("002")
    mass = YCB_MASSES[path.stem]
    true = dg.load_object(path, mass=mass)
    X_WO = resting_pose(true.mesh)
    world = dg.load_object(true.mesh.copy().apply_transform(X_WO), mass=mass, name="can")
    eyes = orbit_eyes(world.mesh.bounds.mean(axis=0), 0.6, 35.0, 1)
    (view,) = render_views(path, X_WO, eyes, CameraParameters(width=320, height=240))
    obj = dg.load_object(view.points, mass=mass, cloud=CloudParameters(viewpoint=tuple(view.eye)))
    assert obj.view == "partial" and obj.normal_error_deg > 0
    planner = dg.GraspPlanner(dg.bundled_hand("human_hand"))
    result = planner.plan(obj, n_fingers=3, num_grasps=2, scene=obj.support_scene())
    assert result.grasps, result.summary()
    for grasp in result.grasps:
        points = np.asarray(grasp.contact_points)
        distance = trimesh.proximity.closest_point(world.mesh, points)[1]
        assert distance.max() < 0.005
        observed = ~np.asarray(grasp.contact.assumed or [False] * len(points), bool)
        towards_camera = np.einsum("ij,ij->i", view.eye - points, grasp.contact_normals)
        assert np.all(towards_camera[observed] > 0)
        # the forces were planned on the fingertip discs' normals, not single facets'
        np.testing.assert_allclose(grasp.contact_normals, obj.fingertip_normals(points), atol=1e-9)
    verdicts = simulate.verify_result(result, planner.hand, obj=world)
    assert all(v.passed for v in verdicts), [v.reason for v in verdicts]
