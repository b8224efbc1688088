"""The fast "no" (drake_grasp.reach): known widths, the finger-pair reach against brute force,
the stop rule on made-up reports, and the too-big and too-heavy objects refused with their
reason without running IK on every candidate."""

from __future__ import annotations

import time

import numpy as np
import pytest
import trimesh

import drake_grasp as dg
from drake_grasp import reach
from drake_grasp.planner import RefinementReport


@pytest.fixture(scope="module")
def four_finger() -> dg.GraspPlanner:
    return dg.GraspPlanner(dg.bundled_hand("four_finger_hand"))


def _box(extents, mass: float, subdivisions: int = 3) -> dg.GraspObject:
    mesh = trimesh.creation.box(extents=extents)
    for _ in range(subdivisions):
        mesh = mesh.subdivide()
    return dg.load_object(mesh, mass=mass, name="box")


def test_narrowest_width_of_a_box_is_bounded_from_below():
    rng = np.random.default_rng(0)
    R = trimesh.transformations.random_rotation_matrix(rng.random(3))[:3, :3]
    corners = trimesh.creation.box(extents=(0.1, 0.2, 0.3)).vertices @ R.T
    lower, found = reach.narrowest_width(corners)
    assert lower <= 0.1 <= found + 1e-12 and found - 0.1 < 0.01 and 0.1 - lower < 0.05
    hull = trimesh.Trimesh(corners).convex_hull
    lower, found = reach.narrowest_width(corners, extra=hull.face_normals)
    assert found == pytest.approx(0.1, abs=1e-9) and lower <= 0.1


def test_widths_in_blocks_equal_the_whole_product():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(500, 3))
    directions = rng.normal(size=(3 * reach._WIDTH_BLOCK + 17, 3))
    projections = points @ directions.T
    whole = projections.max(axis=0) - projections.min(axis=0)
    assert np.array_equal(reach._widths(points, directions), whole)


def test_finger_pair_reach_is_the_largest_sample_distance(four_finger):
    hand = four_finger.hand
    pairs = reach.finger_pair_reach(hand)
    A, B = hand.workspaces["thumb"].centers, hand.workspaces["index"].centers
    brute = max(np.linalg.norm(a - B, axis=1).max() for a in A)
    assert pairs[("thumb", "index")] == pytest.approx(brute, rel=1e-9)
    assert pairs[("index", "thumb")] == pairs[("thumb", "index")]


class _Candidate:
    def __init__(self, points, normals, fingers):
        self.points, self.normals, self.fingers, self.rank = points, normals, fingers, 0


def test_contacts_farther_apart_than_the_fingers_span_are_out_of_reach(four_finger):
    obj = _box((0.05, 0.06, 0.07), 0.1, subdivisions=0)
    screen = reach.Screen(four_finger, obj, 3)
    near = _Candidate(
        np.array([[0.025, 0, 0], [-0.025, 0.01, 0], [-0.025, -0.01, 0]]),
        np.array([[1.0, 0, 0], [-1, 0, 0], [-1, 0, 0]]),
        ("thumb", "index", "middle"),
    )
    assert screen.unreachable(near) is None
    far = _Candidate(near.points * [20, 1, 1], near.normals, near.fingers)
    assert "out of reach" in screen.unreachable(far)
    # two fingers far apart, the thumb between them
    spread = _Candidate(
        np.array([[0.0, 0, 0], [0, 0.15, 0], [0, -0.15, 0]]), near.normals, near.fingers
    )
    assert "centres 1 and 2" in screen.unreachable(spread)


def _report(
    refined: int, needs: tuple[float, ...] = (), wrench_failed: int = 0, ik_failed: int = 0
) -> RefinementReport:
    """A report of ``refined`` candidates: one torque rejection per ``needs`` (N m, against a
    0.70 N m limit, in the planner's sentence), and the other failures."""
    return RefinementReport(
        refined=refined,
        torque_rejected=len(needs),
        wrench_failed=wrench_failed,
        ik_failed=ik_failed,
        torque_failures=[
            f"candidate {i}: thumb_mcp needs {need:.2f} N m for gravity -z, more "
            "than 100% of its 0.70 N m limit"
            for i, need in enumerate(needs)
        ],
    )


def test_the_stop_rule_waits_for_evidence_and_a_clear_margin(four_finger):
    screen = reach.Screen(four_finger, _box((0.1, 0.1, 0.1), 0.73, 0), 3)
    heavy = _report(6, needs=(2.63,) * 4, wrench_failed=2)
    assert "too heavy" in screen.should_stop(heavy, accepted=0)
    assert "3.8 times" in screen.should_stop(heavy, accepted=0)
    assert screen.should_stop(heavy, accepted=1) is None  # something passed: go on
    assert screen.should_stop(_report(5, needs=(2.63,) * 5), accepted=0) is None  # evidence
    assert screen.should_stop(_report(6, needs=(0.8,) * 6), accepted=0) is None  # 1.14x
    assert screen.should_stop(_report(6, needs=(2.63,) * 2, ik_failed=4), accepted=0) is None
    # IK failures do not count against (a): 4 of the 4 reached failed on the loads
    some_unreached = screen.should_stop(_report(6, needs=(2.63,) * 4, ik_failed=2), accepted=0)
    assert "4 of the 4 the hand reached failed on the loads" in some_unreached
    assert screen.should_stop(_report(6, needs=(2.63,) * 2, ik_failed=2), accepted=0) is None
    # fewer than half reached: wait (the Allegro's n = 4 mustard bottle passes at 31)
    assert screen.should_stop(_report(14, needs=(2.43,) * 3, ik_failed=11), accepted=0) is None
    # (b), off by default: after 12, the reached ones all torque-limited, however close
    reached = _report(12, needs=(0.8, 1.2, 3.0, 1.0), ik_failed=8)
    assert screen.should_stop(reached, accepted=0) is None
    screen = reach.Screen(four_finger, screen.obj, 3, reach.ReachParameters(patience=12))
    assert "could not reach 8" in screen.should_stop(reached, accepted=0)
    assert screen.should_stop(_report(11, needs=(0.8,) * 4, ik_failed=7), accepted=0) is None
    assert screen.should_stop(_report(12, needs=(0.8,) * 2, ik_failed=10), accepted=0) is None
    # a reached candidate that failed otherwise (e.g. no approach) keeps the search going
    mixed = _report(12, needs=(0.8,) * 3, ik_failed=6)
    assert screen.should_stop(mixed, accepted=0) is None


def test_the_stop_sentence_in_a_scene_says_which_grasps_are_too_weak(four_finger):
    """On a table the refined candidates are the ones it leaves: the stop sentence says the
    object is too heavy for those, not for every fingertip grasp of the hand."""
    obj = _box((0.1, 0.1, 0.1), 0.73, 0)
    heavy = _report(6, needs=(2.63,) * 6)
    free = reach.Screen(four_finger, obj, 3).should_stop(heavy, accepted=0)
    table = reach.Screen(four_finger, obj, 3, in_scene=True).should_stop(heavy, accepted=0)
    assert "grasps of this hand. First torque" in free and "table" not in free
    assert "grasps of this hand that the table and obstacles leave" in table
    assert table.endswith(heavy.torque_failures[0])


def test_too_big_object_is_refused_before_the_contact_pipeline(four_finger):
    start = time.perf_counter()
    result = four_finger.plan(_box((0.4, 0.4, 0.4), 0.3), n_fingers=4, num_grasps=1)
    assert not result.grasps and result.refinement.refined == 0
    assert "too big" in result.refinement.message
    assert "narrowest width is at least" in result.refinement.message
    assert time.perf_counter() - start < 30  # loaded CI machine; a few seconds here
    # a big but far from convex object is left to the pipeline (a handle may fit)
    ring = trimesh.creation.annulus(r_min=0.18, r_max=0.2, height=0.02)
    screen = reach.Screen(four_finger, dg.load_object(ring, mass=0.2), 4)
    assert screen.refusal() is None


def test_too_heavy_object_stops_early_with_the_reason(four_finger):
    result = four_finger.plan(_box((0.1, 0.1, 0.1), 0.73), n_fingers=3, num_grasps=5)
    report = result.refinement
    assert not result.grasps
    assert "too heavy" in report.stopped and "too heavy" in report.message
    assert report.refined < 30  # IK did not run for every candidate (60 without the rule)
    off = dg.GraspPlanner(four_finger.hand, dg.PlannerParameters(fast_no=False))
    assert off.config.fast_no is False


def test_a_graspable_object_still_gets_its_grasps(four_finger):
    result = four_finger.plan(_box((0.05, 0.06, 0.07), 0.1), n_fingers=3, num_grasps=2)
    assert len(result.grasps) == 2 and not result.refinement.stopped
