"""The contact pipeline end to end (METHOD part A): known answers, the CoG override,
determinism, every YCB object, and the report's explanations."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import box_mesh, sphere_mesh, ycb, ycb_params

import drake_grasp as dg
from drake_grasp.parameters import HandParameters
from drake_grasp.pipeline import ContactPlanner, PlanReport
from drake_grasp.ranking import ContactGrasp, line_distance, quality_table
from drake_grasp.regions import CurvatureClass


def test_sphere_two_finger_grasps_are_antipodal_with_best_distribution(sphere_object):
    plan = dg.plan_contacts(sphere_object, n_fingers=2)
    assert len(plan.grasps) == 5
    for grasp in plan.grasps:
        thumb, finger = grasp.points
        direction = (finger - thumb) / np.linalg.norm(finger - thumb)
        # Antipodal: the chord runs along both inward normals, through the centre.
        assert direction @ -grasp.normals[0] > 0.99
        assert direction @ grasp.normals[1] > 0.99
        assert grasp.com_distance < 2e-3
        assert grasp.distribution < 0.03  # near its best value, 0
        assert grasp.through_com
        assert grasp.epsilon > 0


def test_the_old_cog_field_names_warn_and_the_json_keys_stay(sphere_object):
    """Issue 11 renamed the cog fields com; the old names still read (with a warning) and the
    JSON keys are the ones files have always had, so old and new files read the same."""
    plan = dg.plan_contacts(sphere_object, n_fingers=2)
    grasp = plan.best
    with pytest.warns(
        DeprecationWarning, match="ContactGrasp.cog_distance is deprecated: use com_distance"
    ):
        assert grasp.cog_distance == grasp.com_distance
    with pytest.warns(DeprecationWarning, match="use through_com"):
        assert grasp.through_cog is grasp.through_com
    with pytest.warns(DeprecationWarning, match="CandidateSet.through_cog"):
        assert plan.candidates.through_cog is plan.candidates.through_com
    with pytest.warns(DeprecationWarning, match="use candidates_through_com"):
        assert plan.report.candidates_through_cog == plan.report.candidates_through_com > 0
    data = grasp.to_dict()
    assert data["cog_distance"] == grasp.com_distance and data["through_cog"] is True
    assert "com_distance" not in data and "through_com" not in data
    assert ContactGrasp.from_dict(data).com_distance == grasp.com_distance
    report = plan.report.to_dict()
    assert report["candidates_through_cog"] == plan.report.candidates_through_com
    assert "candidates_through_com" not in report
    assert PlanReport.from_dict(report) == plan.report


def test_box_face_grasps_have_curvature_index_n():
    """On a 6 x 8 x 10 cm box every candidate with all contacts on faces has I_C = n; the
    2-finger pinches returned include such face grasps (near an edge, where the palm fits)."""
    obj = dg.load_object(box_mesh())
    for n in (2, 3, 4):
        plan = dg.plan_contacts(obj, n_fingers=n)
        on_faces = np.all(plan.candidates.curvature_class == CurvatureClass.PLANAR, axis=1)
        feasible_faces = np.flatnonzero(on_faces & plan.feasibility.feasible)
        assert len(feasible_faces) > 0, n
        table = quality_table(obj, plan.candidates, feasible_faces)
        np.testing.assert_array_equal(table.curvature, n)
    pinches = dg.plan_contacts(obj, n_fingers=2).grasps
    faces = [g for g in pinches if set(g.curvature_classes) == {"planar"}]
    assert faces and all(g.curvature == 2 for g in faces)


def test_com_override_moves_the_best_grasp_toward_the_new_com():
    """The article's half-filled bottle: the CoG 4 cm lower. The new best grasp's force line
    passes closer to the new CoG than the old best grasp's does."""
    bottle = dg.load_object(ycb("006"))
    half_filled = bottle.with_com(bottle.com + np.array([0.0, 0.0, -0.04]))
    for n in (2, 3, 4, 5):
        old = dg.plan_contacts(bottle, n_fingers=n).best
        new = dg.plan_contacts(half_filled, n_fingers=n).best
        assert old is not None and new is not None
        old_distance = line_distance(half_filled.com, *old.force_line)
        assert new.com_distance < old_distance, n
        assert new.com_distance == pytest.approx(line_distance(half_filled.com, *new.force_line))


def test_same_seed_same_result_different_seed_other_candidates(mug_object):
    a = dg.plan_contacts(mug_object, n_fingers=4, seed=3)
    b = dg.plan_contacts(mug_object, n_fingers=4, seed=3)
    c = dg.plan_contacts(mug_object, n_fingers=4, seed=4)
    assert json.dumps([g.to_dict() for g in a.grasps]) == json.dumps(
        [g.to_dict() for g in b.grasps]
    )
    np.testing.assert_array_equal(a.candidates.points, b.candidates.points)
    assert not np.array_equal(a.candidates.directrix_angle, c.candidates.directrix_angle)


def test_report_counts_add_up(mug_object):
    plan = dg.plan_contacts(mug_object, n_fingers=3)
    r = plan.report
    assert r.num_elements == len(mug_object.faces)
    assert r.num_patches > r.num_grasping_regions > 0
    assert sum(r.class_counts.values()) == r.num_patches
    assert r.candidates == plan.candidates.size
    assert r.feasible == r.candidates - sum(r.rejected.values())
    assert set(r.seconds) >= {"regions", "candidates", "feasibility", "quality", "ranking"}
    assert r.grasps == len(plan.grasps) and "Found" in r.message
    json.dumps(plan.to_dict())  # JSON-ready


def test_grasp_round_trips_through_a_dict(mug_object):
    grasp = dg.plan_contacts(mug_object, n_fingers=3).best
    again = ContactGrasp.from_dict(json.loads(json.dumps(grasp.to_dict())))
    assert again.fingers == grasp.fingers
    np.testing.assert_array_equal(again.points, grasp.points)
    assert again.epsilon == grasp.epsilon


@pytest.mark.parametrize("path", ycb_params(), ids=lambda p: p.stem)
def test_every_ycb_object_has_force_closure_grasps_for_every_n(path):
    planner = ContactPlanner(path)
    for n in (2, 3, 4, 5):
        plan = planner.plan(n)
        assert plan.grasps, f"{path.stem}, n = {n}: {plan.report.message}"
        assert all(g.epsilon >= planner.params.min_epsilon for g in plan.grasps)
        assert all(g.n_fingers == n for g in plan.grasps)


def test_a_hand_too_small_for_the_object_is_explained():
    big = dg.load_object(sphere_mesh(radius=0.12), name="exercise ball")
    plan = dg.plan_contacts(big, n_fingers=3)
    assert plan.grasps == []
    assert plan.report.rejected["aperture"] == plan.report.candidates > 0
    assert "aperture" in plan.report.message and "16.0 cm" in plan.report.message


def test_no_grasping_region_is_explained(sphere_object):
    plan = dg.plan_contacts(
        sphere_object,
        n_fingers=2,
        hand=HandParameters(fingertip_radius=0.2, min_spacing=0.2, max_spacing=0.3),
    )
    assert plan.grasps == []
    assert "smaller than a fingertip" in plan.report.message


def test_finger_count_errors(sphere_object):
    with pytest.raises(dg.InvalidParameterError, match="from 2 to 5"):
        dg.plan_contacts(sphere_object, n_fingers=6)
    with pytest.raises(dg.InvalidParameterError, match="from 2 to 5"):
        dg.plan_contacts(sphere_object, n_fingers=1)
    three = HandParameters(num_fingers=3)
    with pytest.raises(dg.InvalidParameterError, match="the hand has 3 fingers"):
        dg.plan_contacts(sphere_object, n_fingers=4, hand=three)


def test_parameter_errors():
    with pytest.raises(dg.InvalidParameterError, match="fingertip_radius"):
        HandParameters(fingertip_radius=float("nan"))
    with pytest.raises(dg.InvalidParameterError, match="min_spacing"):
        HandParameters(min_spacing=0.1, max_spacing=0.05)
    with pytest.raises(dg.InvalidParameterError, match="opposite_mode"):
        dg.PipelineParameters(opposite_mode="random")
    with pytest.raises(dg.InvalidParameterError, match="unknown"):
        dg.PipelineParameters().replace(frictoin=0.3)
