"""Stage 4, feasibility tests (METHOD A4), each with a geometric known answer."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import box_mesh, sphere_mesh

import drake_grasp as dg
from drake_grasp.feasibility import aperture_test, pad_test, palm_test, spacing_test
from drake_grasp.parameters import HandParameters
from drake_grasp.pipeline import ContactPlanner


def test_aperture_limits_every_thumb_to_finger_distance():
    points = np.array(
        [[[0, 0, 0], [0.05, 0, 0], [0.09, 0, 0]], [[0, 0, 0], [0.05, 0, 0], [0.11, 0, 0]]],
        dtype=float,
    )
    np.testing.assert_array_equal(aperture_test(points, 0.10), [True, False])


def test_spacing_limits_adjacent_opposed_fingers():
    thumb = [0.0, 0.0, 0.0]
    points = np.array(
        [
            [thumb, [0.08, 0.00, 0], [0.08, 0.02, 0], [0.08, 0.04, 0]],  # 2 cm apart: ok
            [thumb, [0.08, 0.00, 0], [0.08, 0.01, 0], [0.08, 0.04, 0]],  # 1 cm: too close
            [thumb, [0.08, 0.00, 0], [0.08, 0.02, 0], [0.08, 0.12, 0]],  # 10 cm: too far
        ]
    )
    np.testing.assert_array_equal(spacing_test(points, 0.015, 0.07), [True, False, False])
    # The thumb-to-finger distance is not a spacing.
    np.testing.assert_array_equal(spacing_test(points[:, :2], 0.015, 0.07), [True] * 3)


def test_palm_curves_clear_a_sphere_only_when_the_clearance_exceeds_its_radius():
    """A diametral pinch of a sphere of radius R: every semi-ellipse with semi-axes (R, b)
    stays outside iff b >= R (it touches the sphere only at the contacts)."""
    obj = dg.load_object(sphere_mesh(radius=0.04))
    points = np.array([[[0.04, 0.0, 0.0], [-0.04, 0.0, 0.0]]])
    wide, _ = palm_test(
        obj, points, palm_clearance=0.05, fingertip_radius=0.005, rotation_step_deg=30.0
    )
    narrow, _ = palm_test(
        obj, points, palm_clearance=0.03, fingertip_radius=0.005, rotation_step_deg=30.0
    )
    assert wide[0] and not narrow[0]


def test_palm_finds_the_free_side_of_a_box_edge_grasp():
    """A pinch across a 4 cm thick box, 1 cm from its top edge: the palm fits above the box
    (palm direction +z), not on any other side."""
    obj = dg.load_object(box_mesh(extents=(0.04, 0.2, 0.2)))
    points = np.array(
        [[[0.02, 0.0, 0.09], [-0.02, 0.0, 0.09]], [[0.02, 0.0, 0.0], [-0.02, 0.0, 0.0]]]
    )
    passed, direction = palm_test(
        obj, points, palm_clearance=0.06, fingertip_radius=0.008, rotation_step_deg=30.0
    )
    np.testing.assert_array_equal(passed, [True, False])
    assert direction[0] @ np.array([0.0, 0.0, 1.0]) > 0.8
    assert np.isnan(direction[1]).all()


def test_check_feasibility_counts_each_rejection_once_in_order(sphere_object):
    planner = ContactPlanner(sphere_object, HandParameters(max_aperture=0.05))
    plan = planner.plan(2)
    # The sphere is 8 cm across: every 2-finger candidate is wider than the aperture.
    assert plan.report.rejected == {
        "aperture": plan.report.candidates,
        "spacing": 0,
        "scene": 0,
        "palm": 0,
    }
    assert plan.grasps == []
    assert "aperture" in plan.report.message


@pytest.mark.parametrize("clearance", [0.01, 0.08])
def test_palm_clearance_decides_sphere_grasps(sphere_object, clearance):
    plan = ContactPlanner(sphere_object, HandParameters(palm_clearance=clearance)).plan(2)
    if clearance < 0.04:
        assert plan.report.rejected["palm"] == plan.report.candidates > 0
        assert "palm" in plan.report.message
    else:
        assert plan.report.rejected["palm"] == 0


def test_the_report_says_what_the_table_alone_blocks_when_another_test_counts_first():
    """Tests run in order, so candidates the table blocks are often counted by an earlier test
    (a plate lying flat: the aperture counts first). ``scene_blocked`` counts the scene test on
    every candidate, and the no-grasp sentence says what the table alone costs; without a
    table it is 0 and the sentence does not mention one."""
    from drake_grasp.scene import resting_scene

    plate = dg.load_object(box_mesh(extents=(0.30, 0.30, 0.012)), name="plate")
    scene = resting_scene(plate).in_object_frame()
    on_table = ContactPlanner(plate, HandParameters(), scene=scene).plan(3)
    free = ContactPlanner(plate, HandParameters()).plan(3)
    report = on_table.report
    assert report.feasible == 0 and report.candidates > 0
    assert report.scene_blocked >= report.rejected["scene"]
    # Half the thumb positions are on the bottom face: at least every candidate with its thumb
    # there is blocked, whichever test counted it.
    assert report.scene_blocked >= 0.4 * report.candidates
    assert max(report.rejected, key=report.rejected.get) != "scene"
    # The table removes the only candidates the other tests leave (tests/test_scene.py).
    assert "the table or an obstacle is the reason" in report.message, report.message
    assert free.report.scene_blocked == 0
    assert "scene test" not in free.report.message


def test_pad_test_known_answers():
    """Flat pads (test 1b): antipodal contacts across from each other pass; a 20 degree
    wedge fails a 9 degree limit; a finger contact 3 cm off the thumb's normal line fails a
    2 cm limit; no limits pass everything."""
    thumb = ([0.0, 0.0, 0.0], [-1.0, 0.0, 0.0])
    wedge = np.radians(20.0)
    points = np.array(
        [
            [thumb[0], [0.04, 0.0, 0.0]],
            [thumb[0], [0.04, 0.0, 0.0]],
            [thumb[0], [0.04, 0.03, 0.0]],
            [thumb[0], [0.04, 0.015, 0.0]],
        ]
    )
    normals = np.array(
        [
            [thumb[1], [1.0, 0.0, 0.0]],
            [thumb[1], [np.cos(wedge), np.sin(wedge), 0.0]],
            [thumb[1], [1.0, 0.0, 0.0]],
            [thumb[1], [1.0, 0.0, 0.0]],
        ]
    )
    np.testing.assert_array_equal(pad_test(points, normals, 9.0, 0.02), [True, False, False, True])
    np.testing.assert_array_equal(pad_test(points, normals, 21.0, None), [True] * 4)
    np.testing.assert_array_equal(pad_test(points, normals, None, None), [True] * 4)
    assert pad_test(points[:0], normals[:0], 9.0, 0.02).shape == (0,)


@pytest.mark.parametrize(
    ("shape", "clearance", "passes"),
    [("ellipse", 0.05, False), ("jaws", 0.05, True), ("jaws", 0.04, False)],
)
def test_gripper_jaws_reach_a_box_face_centre(shape, clearance, passes):
    """Known answer: contacts at the centres of a 38 x 89 x 175 mm box's two large faces. A
    gripper's straight jaws slide along the faces, so its palm clears the box once the
    clearance exceeds the 44.5 mm to the nearest edge; the semi-ellipse crosses the box's
    inside at any clearance."""
    box = dg.load_object(box_mesh((0.038, 0.089, 0.175)), name="sugar box")
    points = np.array([[[-0.019, 0.0, 0.0], [0.019, 0.0, 0.0]]])
    passed, _ = palm_test(
        box,
        points,
        palm_clearance=clearance,
        fingertip_radius=0.0076,
        rotation_step_deg=30.0,
        shape=shape,
    )
    assert bool(passed[0]) is passes
