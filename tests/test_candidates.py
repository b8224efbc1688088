"""Stage 3, cone-sampled candidates (METHOD A3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import drake_grasp as dg
from drake_grasp.candidates import generate_candidates
from drake_grasp.parameters import HandParameters
from drake_grasp.raycast import RayCaster
from drake_grasp.regions import compute_regions

HAND = HandParameters()
PARAMS = dg.PipelineParameters()


@pytest.fixture(scope="module")
def sphere_setup(sphere_object):
    caster = RayCaster(sphere_object.mesh)
    regions = compute_regions(sphere_object, HAND, PARAMS, caster)
    return sphere_object, regions, caster


def _candidates(setup, n, params=PARAMS, hand=HAND, **kwargs):
    obj, regions, caster = setup
    return generate_candidates(obj, regions, n, hand, params, caster, **kwargs)


def test_two_finger_candidates_on_a_sphere_are_antipodal(sphere_setup):
    candidates = _candidates(sphere_setup, 2)
    assert candidates.size == sphere_setup[1].num_grasping  # one per thumb region
    assert candidates.finger_names == ("thumb", "index")
    thumb, finger = candidates.points[:, 0], candidates.points[:, 1]
    # Through the centre: p_o = -p_c (up to snapping onto a nearby region point).
    snap = PARAMS.snap_distance_factor * HAND.fingertip_radius
    np.testing.assert_allclose(finger, -thumb, atol=snap + 1e-3)
    exact = _candidates(sphere_setup, 2, params=PARAMS.replace(snap_distance_factor=0.0))
    np.testing.assert_allclose(exact.points[:, 1], -exact.points[:, 0], atol=1e-3)
    cos = np.einsum("ij,ij->i", candidates.normals[:, 0], candidates.normals[:, 1])
    assert np.all(cos < -0.97)


@pytest.mark.parametrize(
    ("n", "half_angles"), [(3, [0.5, 0.5]), (4, [1.0, 0.0, 1.0]), (5, [1.0, 0.0, 1.0, 2.0])]
)
def test_cone_contacts_lie_on_their_cones(sphere_setup, n, half_angles):
    """On a sphere, the angle at the thumb between the axis and each opposed contact is the
    cone half-angle (phi_F/2 for n = 3; phi_F, 0, phi_F and 2 phi_F for n = 4, 5)."""
    candidates = _candidates(sphere_setup, n, params=PARAMS.replace(snap_distance_factor=0.0))
    phi = math.radians(HAND.finger_angle_deg)
    thumb = candidates.points[:, 0]
    axis = -thumb / np.linalg.norm(thumb, axis=1)[:, None]
    for finger, factor in enumerate(half_angles, start=1):
        ray = candidates.points[:, finger] - thumb
        ray /= np.linalg.norm(ray, axis=1)[:, None]
        angle = np.arccos(np.clip(np.einsum("ij,ij->i", ray, axis), -1, 1))
        np.testing.assert_allclose(angle, factor * phi, atol=math.radians(1.5))


def test_candidate_count_is_linear_in_directrix_samples(sphere_setup):
    regions = sphere_setup[1]
    for step, samples in ((15.0, 12), (30.0, 6), (45.0, 4)):
        params = PARAMS.replace(directrix_step_deg=step)
        thumbs = regions.num_grasping
        assert _candidates(sphere_setup, 3, params=params).size == samples * thumbs
        assert _candidates(sphere_setup, 5, params=params).size == 2 * samples * thumbs


def test_five_finger_configurations_put_the_little_finger_on_either_side(sphere_setup):
    candidates = _candidates(sphere_setup, 5)
    assert candidates.finger_names == ("thumb", "index", "middle", "ring", "little")
    little, ring, index = (candidates.points[:, k] for k in (4, 3, 1))
    # The little finger sits next to the ring finger, farther from the index finger.
    assert np.all(np.linalg.norm(little - ring, axis=1) < np.linalg.norm(little - index, axis=1))


def test_seed_changes_only_the_directrix_phase(sphere_setup):
    a = _candidates(sphere_setup, 3, seed=0)
    b = _candidates(sphere_setup, 3, seed=0)
    c = _candidates(sphere_setup, 3, seed=7)
    np.testing.assert_array_equal(a.points, b.points)
    assert a.size == c.size
    assert not np.allclose(a.directrix_angle, c.directrix_angle)
    assert np.all(np.diff(np.unique(c.directrix_angle)) == pytest.approx(math.radians(15.0)))


def test_normal_mode_uses_inward_normals(box_object):
    caster = RayCaster(box_object.mesh)
    regions = compute_regions(box_object, HAND, PARAMS, caster)
    candidates = generate_candidates(box_object, regions, 2, HAND, PARAMS, caster, mode="normal")
    assert candidates.size > regions.num_grasping
    assert not candidates.through_com.any()
    chord = candidates.points[:, 1] - candidates.points[:, 0]
    chord /= np.linalg.norm(chord, axis=1)[:, None]
    # Along the thumb's inward normal, onto the opposite face.
    assert np.all(np.einsum("ij,ij->i", chord, -candidates.normals[:, 0]) > 0.99)


def test_rays_that_miss_or_hit_the_own_region_give_no_candidate(sphere_setup):
    tiny_sphere_hand = HandParameters(finger_angle_deg=55.0)
    candidates = _candidates(sphere_setup, 5, hand=tiny_sphere_hand)
    # 2 phi_F = 110 degrees: the little finger's rays leave the sphere at the thumb.
    assert candidates.size == 0
    assert candidates.rays_leaving_at_thumb > 0


def test_impossible_finger_count_is_refused(sphere_setup):
    with pytest.raises(dg.InvalidParameterError, match="n_fingers"):
        _candidates(sphere_setup, 6)


def test_adaptive_finger_angle_spreads_fingers_on_thin_objects():
    """Across a 3 cm thick slab, phi_F = 16 degrees would put two fingers 0.85 cm apart; the
    adaptive angle keeps them at least the hand's minimum spacing apart."""
    from conftest import box_mesh

    obj = dg.load_object(box_mesh(extents=(0.03, 0.12, 0.12)), name="slab")
    hand = HandParameters(finger_angle_deg=16.0, min_spacing=0.02)
    params = PARAMS.replace(opposite_mode="normal")  # thumbs all over the big faces
    caster = RayCaster(obj.mesh)
    regions = compute_regions(obj, hand, params, caster)
    across = regions.antipodal_ids[np.abs(regions.normal[regions.antipodal_ids, 0]) > 0.99]
    assert len(across) > 0
    fixed = generate_candidates(
        obj, regions, 3, hand, params.replace(adaptive_finger_angle=False), caster
    )
    adaptive = generate_candidates(obj, regions, 3, hand, params, caster)
    for candidates, expect_wide in ((fixed, False), (adaptive, True)):
        pinch = np.isin(candidates.thumb_region, across)
        gap = np.linalg.norm(candidates.points[pinch, 1] - candidates.points[pinch, 2], axis=1)
        if expect_wide:
            assert np.median(gap) >= hand.min_spacing
        else:
            assert np.median(gap) < hand.min_spacing
