"""Stage 2, grasping regions: R, R_C with curvature classes, R_G (METHOD A2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import box_mesh, cylinder_mesh, sphere_mesh

import drake_grasp as dg
from drake_grasp.parameters import HandParameters
from drake_grasp.raycast import RayCaster
from drake_grasp.regions import CurvatureClass, RegionSet, compute_regions

HAND = HandParameters()
PARAMS = dg.PipelineParameters()


def regions_of(obj: dg.GraspObject, hand=HAND, params=PARAMS) -> RegionSet:
    return compute_regions(obj, hand, params, RayCaster(obj.mesh))


def test_every_face_belongs_to_exactly_one_fingertip_sized_patch(sphere_object):
    regions = regions_of(sphere_object)
    assert regions.num_elements == len(sphere_object.faces)
    assert regions.patch_of_face.min() == 0
    assert regions.patch_of_face.max() == regions.num_patches - 1
    np.testing.assert_allclose(regions.area.sum(), sphere_object.mesh.area, rtol=1e-9)
    # About 2 r_f across: mean area near pi r_f^2, no patch larger than a 3 r_f disc.
    r_f = HAND.fingertip_radius
    assert 0.4 * math.pi * r_f**2 < regions.area.mean() < 1.6 * math.pi * r_f**2
    assert regions.area.max() < math.pi * (1.5 * r_f) ** 2 * 1.5
    # Contact points lie on the surface, normals point out.
    radius = np.linalg.norm(regions.point, axis=1)
    assert np.all(radius > 0.0395) and np.all(radius <= 0.04 + 1e-9)
    assert np.all(np.einsum("ij,ij->i", regions.normal, regions.point / radius[:, None]) > 0.98)


def test_patches_are_connected(box_object):
    regions = regions_of(box_object)
    adjacency = box_object.mesh.face_adjacency
    same = regions.patch_of_face[adjacency[:, 0]] == regions.patch_of_face[adjacency[:, 1]]
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix(
        (np.ones(same.sum()), (adjacency[same, 0], adjacency[same, 1])),
        shape=(len(box_object.faces),) * 2,
    )
    _, component = connected_components(graph, directed=False)
    for patch in range(regions.num_patches):
        assert len(np.unique(component[regions.patch_of_face == patch])) == 1, patch


def test_sphere_is_all_convex_and_every_region_is_minimal_inertia(sphere_object):
    regions = regions_of(sphere_object)
    assert np.all(regions.curvature_class == CurvatureClass.CONVEX)
    # H = 1/R for a sphere.
    np.testing.assert_allclose(regions.mean_curvature, 1.0 / 0.04, rtol=0.05)
    big = regions.area >= PARAMS.min_region_area_factor * math.pi * HAND.fingertip_radius**2
    # Every line through the centre is antipodal: every fingertip-sized patch is in R_G.
    np.testing.assert_array_equal(regions.is_grasping, big)
    np.testing.assert_allclose(
        regions.opposite_point[regions.grasping_ids],
        -regions.point[regions.grasping_ids],
        atol=1.5e-3,
    )


def test_box_faces_are_planar_and_edges_convex_angular(box_object):
    regions = regions_of(box_object)
    half = np.array([0.03, 0.04, 0.05])
    # Distance of each patch's contact point from the nearest box edge (two coordinates at
    # their limits): face centres far from edges, edge patches on them.
    slack = np.sort(half - np.abs(regions.point), axis=1)
    edge_distance = slack[:, 1]
    cls = regions.curvature_class
    central = edge_distance > 0.015
    assert central.sum() >= 6
    assert np.all(cls[central] == CurvatureClass.PLANAR)
    on_edge = edge_distance < 0.004
    assert on_edge.sum() >= 12
    assert np.all(cls[on_edge] == CurvatureClass.CONVEX_ANGULAR)
    assert not np.any(cls == CurvatureClass.CONCAVE)
    assert not np.any(cls == CurvatureClass.CONCAVE_ANGULAR)


def test_cylinder_side_convex_caps_planar_rims_angular():
    obj = dg.load_object(cylinder_mesh(radius=0.03, height=0.10))
    regions = regions_of(obj)
    z = np.abs(regions.point[:, 2])
    rho = np.linalg.norm(regions.point[:, :2], axis=1)
    cls = regions.curvature_class
    side = (z < 0.03) & (rho > 0.029)
    assert side.sum() >= 20
    assert np.all(cls[side] == CurvatureClass.CONVEX)
    np.testing.assert_allclose(regions.mean_curvature[side], 1.0 / (2 * 0.03), rtol=0.1)
    cap_centre = (z > 0.0499) & (rho < 0.015)
    assert cap_centre.sum() >= 2
    assert np.all(cls[cap_centre] == CurvatureClass.PLANAR)
    rim = (z > 0.045) & (rho > 0.027)
    assert rim.sum() >= 8
    assert np.all(cls[rim] == CurvatureClass.CONVEX_ANGULAR)


def test_mug_has_concave_regions_inside(mug_object):
    regions = regions_of(mug_object)
    cls = regions.curvature_class
    concave = cls == CurvatureClass.CONCAVE
    assert concave.sum() >= 10
    # The concave patches are the cavity's wall: inside the 36 mm inner radius, facing in.
    rho = np.linalg.norm(regions.point[concave, :2], axis=1)
    assert np.median(rho) < 0.037
    outward = np.einsum("ij,ij->i", regions.normal[concave, :2], regions.point[concave, :2])
    assert np.mean(outward < 0) > 0.8
    # The outer wall is convex, the rim's sharp inner edge concave-angular or convex-angular.
    assert regions.class_counts()["convex"] >= 10
    assert regions.class_counts()["convex-angular"] >= 5


def test_resolution_r_grows_linearly_rc_rg_level_off():
    sizes = []
    for subdivisions in (3, 4, 5, 6):
        obj = dg.load_object(sphere_mesh(subdivisions=subdivisions))
        regions = regions_of(obj)
        sizes.append((regions.num_elements, regions.num_patches, regions.num_grasping))
    faces, patches, grasping = (np.array(column) for column in zip(*sizes, strict=True))
    np.testing.assert_array_equal(faces[1:] / faces[:-1], 4)  # |R| linear in the resolution
    # From 5k to 80k faces (16x), |R_C| and |R_G| change by less than 10 %.
    assert abs(patches[-1] / patches[1] - 1.0) < 0.10
    assert abs(grasping[-1] / grasping[1] - 1.0) < 0.15
    assert grasping[-1] > 0.3 * patches[-1]


def test_minimal_inertia_follows_the_com():
    """On a long box, only regions whose CoG line is inside the friction cone at both ends
    are kept; moving the CoG off-centre moves R_G with it."""
    obj = dg.load_object(box_mesh(extents=(0.04, 0.04, 0.16)))
    centred = regions_of(obj)
    shifted = regions_of(obj.with_com((0.0, 0.0, 0.05)))
    z_centred = centred.point[centred.grasping_ids, 2]
    z_shifted = shifted.point[shifted.grasping_ids, 2]
    side = np.abs(centred.point[centred.grasping_ids, 0]) > 0.019
    side_shifted = np.abs(shifted.point[shifted.grasping_ids, 0]) > 0.019
    # Side regions (pinch across the 4 cm) must be within mu * 2 cm of the CoG height.
    mu = PARAMS.friction
    assert np.all(np.abs(z_centred[side]) <= mu * 0.02 + 0.005)
    assert np.all(np.abs(z_shifted[side_shifted] - 0.05) <= mu * 0.02 + 0.005)
    assert side.sum() >= 2 and side_shifted.sum() >= 2


@pytest.mark.parametrize("factor", [0.7, 1.4])
def test_patch_size_parameter_scales_patches(sphere_object, factor):
    default = regions_of(sphere_object)
    scaled = regions_of(sphere_object, params=PARAMS.replace(patch_diameter_factor=factor))
    ratio = default.area.mean() / scaled.area.mean()
    assert ratio == pytest.approx(1.0 / factor**2, rel=0.35)
