"""Stage 5, quality indices (METHOD A5): each against a known answer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_grasp.errors import InvalidParameterError
from drake_grasp.quality import (
    curvature_index,
    distribution_index,
    extension_index,
    ferrari_canny_epsilon,
    force_closure_epsilon,
    grasp_matrix,
    hull_volume,
    isotropy_index,
    narrowed_friction,
    polygon_area,
    primitive_wrenches,
)
from drake_grasp.regions import CurvatureClass

R = 0.04
ORIGIN = np.zeros(3)


def equator(angles_deg, radius=R):
    a = np.radians(angles_deg)
    normals = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    return radius * normals, normals


def test_grasp_matrix_maps_forces_to_wrenches():
    points = np.array([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]])
    G = grasp_matrix(points, ORIGIN, 0.1)
    force = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    wrench = G @ force
    np.testing.assert_allclose(wrench[:3], [0, 0, 1])
    np.testing.assert_allclose(wrench[3:], np.cross(points[0], [0, 0, 1]) / 0.1)


def test_isotropy_of_three_contacts_at_120_degrees():
    """G G^T = diag(3, 3, 3, 3/2, 3/2, 3) with L = R, so I_G = sqrt(1/2)."""
    points, _ = equator([0, 120, 240])
    assert isotropy_index(points, ORIGIN, R) == pytest.approx(math.sqrt(0.5), rel=1e-9)


def test_isotropy_of_any_two_finger_grasp_is_zero():
    points, _ = equator([0, 180])
    assert isotropy_index(points, ORIGIN, R) == pytest.approx(0.0, abs=1e-12)


def test_distribution_index_is_zero_for_even_spread_through_the_com():
    for angles in ([0, 180], [0, 120, 240], [0, 90, 180, 270], [0, 72, 144, 216, 288]):
        points, normals = equator(angles)
        assert distribution_index(points, normals, ORIGIN, R) == pytest.approx(0.0, abs=1e-12)


def test_distribution_index_penalizes_uneven_spread_and_com_offset():
    points, normals = equator([0, 120, 240])
    even = distribution_index(points, normals, ORIGIN, R)
    # Contacts at (1, 0), (-1/2, +-1/2) (scaled) have their centroid at the origin and are
    # seen from it at 0, 135 and 225 degrees: gaps 135, 90, 135, so sum |gap - 120| = 60 of
    # a possible 4 pi (n - 1) / n = 480 degrees; their normals point at the CoG.
    uneven = 0.02 * np.array([[1.0, 0.0, 0.0], [-0.5, 0.5, 0.0], [-0.5, -0.5, 0.0]])
    radial = uneven / np.linalg.norm(uneven, axis=1)[:, None]
    assert distribution_index(uneven, radial, ORIGIN, R) == pytest.approx(0.5 * 60 / 480)
    assert even == pytest.approx(0.0, abs=1e-12)
    offset = distribution_index(points, normals, np.array([0.0, 0.0, 0.02]), R)
    # Each normal line misses the shifted CoG by 2 cm: Q_com = 0.02 / R.
    assert offset == pytest.approx(0.5 * 0.02 / R, rel=1e-9)


def test_extension_index_distance_area_volume():
    two = np.array([[0, 0, 0], [0.07, 0, 0]], dtype=float)
    assert extension_index(two) == pytest.approx(0.07)
    side = 0.05
    triangle = np.array([[0, 0, 0], [side, 0, 0], [side / 2, side * math.sqrt(3) / 2, 0]])
    assert extension_index(triangle) == pytest.approx(math.sqrt(3) / 4 * side**2)
    tetra = np.array([[0, 0, 0], [0.03, 0, 0], [0, 0.03, 0], [0, 0, 0.03]], dtype=float)
    assert extension_index(tetra) == pytest.approx(0.03**3 / 6)
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) * 0.02
    assert hull_volume(cube[None])[0] == pytest.approx(0.02**3)
    # Nearly planar: a square of side a scores kappa * (a^2)^1.5.
    square = np.array([[0, 0, 0], [0.04, 0, 0], [0.04, 0.04, 0], [0, 0.04, 1e-6]])
    assert polygon_area(square) == pytest.approx(0.04**2, rel=1e-3)
    assert extension_index(square) == pytest.approx(0.05 * (0.04**2) ** 1.5, rel=1e-3)


def test_extension_index_is_batched():
    tetra = np.array([[0, 0, 0], [0.03, 0, 0], [0, 0.03, 0], [0, 0, 0.03]], dtype=float)
    batch = np.stack([tetra, 2 * tetra])
    np.testing.assert_allclose(extension_index(batch), [0.03**3 / 6, 8 * 0.03**3 / 6])


def test_curvature_index_weights():
    classes = np.array(
        [
            [CurvatureClass.PLANAR] * 3,
            [CurvatureClass.CONCAVE_ANGULAR, CurvatureClass.CONVEX_ANGULAR, CurvatureClass.CONCAVE],
        ]
    )
    np.testing.assert_array_equal(curvature_index(classes), [3, 15])
    assert curvature_index(np.array([CurvatureClass.CONVEX] * 4)) == 8


def test_epsilon_of_three_contacts_at_120_degrees_matches_the_hand_computation():
    """Hard contacts at 0, 120, 240 degrees on the equator of a sphere, m = 4 cone edges
    (t = +-z and +-h_i, h_i = z x n_i), L = R. Writing v = u / epsilon for the normal of the
    hull facet nearest the origin, the facet holds every edge of contact 0 and edge -z of
    contact 1, edges +z and -h_2 of contact 2. That gives six linear equations:
      (i)   v . (-n_0, 0) = 1                                  -> v_fx = -1
      (ii)  v . (z, n_0 x z) = 0 and v . (y, n_0 x y) = 0      -> v_fz = v_ty, v_fy = -v_tz
      (iii) v . (-n_1 - mu z, mu h_1) = 1
      (iv)  v . (-n_2 + mu z, -mu h_2) = 1
      (v)   v . (-n_2 - mu h_2, -mu z) = 1
    and epsilon = 1 / |v|."""
    points, normals = equator([0, 120, 240])
    z = np.array([0.0, 0.0, 1.0])
    h = np.cross(z, normals)
    for mu in (0.2, 0.3, 0.5, 0.8, 1.0):
        rows = [
            ([1, 0, 0, 0, 0, 0], -1.0),
            ([0, 0, 1, 0, -1, 0], 0.0),
            ([0, 1, 0, 0, 0, 1], 0.0),
            (np.r_[-normals[1] - mu * z, mu * h[1]], 1.0),
            (np.r_[-normals[2] + mu * z, -mu * h[2]], 1.0),
            (np.r_[-normals[2] - mu * h[2], -mu * z], 1.0),
        ]
        v = np.linalg.solve(np.array([r for r, _ in rows], float), [b for _, b in rows])
        by_hand = 1.0 / np.linalg.norm(v)
        computed = force_closure_epsilon(points, normals, ORIGIN, R, mu, cone_edges=4)
        assert computed == pytest.approx(by_hand, rel=1e-9), mu
        # The facet is a supporting plane: no primitive wrench lies beyond it.
        wrenches = primitive_wrenches(points, normals, ORIGIN, R, mu, cone_edges=4)
        assert np.max(wrenches @ v) == pytest.approx(1.0, abs=1e-9)


def test_epsilon_grows_with_friction_and_cone_edges():
    points, normals = equator([0, 120, 240])
    values = [force_closure_epsilon(points, normals, ORIGIN, R, mu, 8) for mu in (0.2, 0.5, 1)]
    assert values[0] < values[1] < values[2]
    four = force_closure_epsilon(points, normals, ORIGIN, R, 0.5, cone_edges=4)
    sixteen = force_closure_epsilon(points, normals, ORIGIN, R, 0.5, cone_edges=16)
    assert four < sixteen  # the 16-edge pyramid contains the 4-edge one


def test_two_hard_antipodal_contacts_are_not_force_closure_but_soft_ones_are():
    points, normals = equator([0, 180])
    assert force_closure_epsilon(points, normals, ORIGIN, R, 0.5, 8) == 0.0
    soft = force_closure_epsilon(points, normals, ORIGIN, R, 0.5, 8, torsional_friction=0.002)
    assert soft > 0
    # The weakest direction is a twist about the contact line: epsilon <= gamma / L.
    assert soft <= 0.002 / R + 1e-12


def test_contacts_that_cannot_oppose_are_not_force_closure():
    # Three contacts on the upper half of the sphere, normals all pointing up-ish.
    a = np.radians([0, 120, 240])
    normals = np.stack([0.3 * np.cos(a), 0.3 * np.sin(a), np.ones(3)], axis=1)
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    assert force_closure_epsilon(R * normals, normals, ORIGIN, R, 0.5, 8) <= 0.0
    # Frictionless contacts never hold a sphere.
    points, normals = equator([0, 120, 240])
    assert force_closure_epsilon(points, normals, ORIGIN, R, 1e-9, 8) <= 1e-9


def test_degenerate_wrench_sets_give_zero():
    assert ferrari_canny_epsilon(np.zeros((3, 6))) == 0.0
    flat = np.zeros((20, 6))
    flat[:, :5] = np.random.default_rng(0).normal(size=(20, 5))
    assert ferrari_canny_epsilon(flat) == 0.0


def test_narrowed_friction_narrows_the_cone_by_the_normal_error():
    """Known answer: mu = 0.5 (half-angle 26.57 deg) narrowed by 5 deg is tan(21.57 deg) =
    0.3952; no error gives mu back. And the claim behind it: a force within the narrowed cone
    about an estimated normal lies in the true cone of every normal within the error."""
    assert narrowed_friction(0.5) == 0.5
    assert narrowed_friction(0.5, 5.0) == pytest.approx(math.tan(math.atan(0.5) - math.radians(5)))
    assert narrowed_friction(0.5, 5.0) == pytest.approx(0.3952, abs=1e-4)
    assert narrowed_friction(1.0, 15.0) == pytest.approx(math.tan(math.radians(30.0)))
    rng = np.random.default_rng(3)
    mu, delta = 0.5, math.radians(8.0)
    narrowed = narrowed_friction(mu, math.degrees(delta))
    worst = 0.0
    for _ in range(2000):
        estimate = rng.normal(size=3)
        estimate /= np.linalg.norm(estimate)
        tangent = np.cross(estimate, rng.normal(size=3))
        tangent /= np.linalg.norm(tangent)
        # A force on the narrowed cone's boundary, and a true normal delta away, tilted the
        # worst way (away from the force) or any other way.
        force = -estimate + narrowed * tangent
        axis = np.cross(estimate, rng.normal(size=3) if rng.random() < 0.5 else tangent)
        axis /= np.linalg.norm(axis)
        true = estimate * math.cos(delta) + np.cross(axis, estimate) * math.sin(delta)
        normal_part = -force @ true
        tangential = np.linalg.norm(force + normal_part * true)
        worst = max(worst, tangential / normal_part)
    assert worst <= mu + 1e-9
    assert worst > mu - 0.01  # the worst tilt reaches the true cone's boundary


@pytest.mark.parametrize(("mu", "delta"), [(0.5, 26.6), (0.5, -1.0), (0.5, math.nan), (0.0, 1.0)])
def test_narrowed_friction_refuses_an_error_that_leaves_no_cone(mu, delta):
    with pytest.raises(InvalidParameterError):
        narrowed_friction(mu, delta)
