"""The published hands of ../shared/hands, loaded unmodified: fingers, thumb, the model facts
drake_grasp reads from them, and grasps on the bundled mug that pass the verification."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_hand

import drake_grasp as dg
from drake_grasp.simulate import VerificationParameters, verify_result

#: file, finger count, thumb's tip body.
PUBLISHED = {
    "allegro": ("allegro_right/allegro_rh.sdf", 4, "algr_rh_th_ds"),
    "leap": ("leap_hand_urdf/leap_hand_right.urdf", 4, "thumb_fingertip"),
    "panda": ("panda_gripper_urdf/panda_gripper_glb.urdf", 2, None),
    "shadow": ("shadow_hand_mjcf/right_hand.xml", 5, "rh_thdistal"),
    "robotiq": ("robotiq_2f85_mjcf/2f85.xml", 2, None),
}
#: Finger joints without an actuator on purpose: the 2F-85's linkage, driven through its two
#: loop closures by the one actuated joint.
PASSIVE = {
    "robotiq": {
        f"{side}_{joint}_joint"
        for side in ("left", "right")
        for joint in ("coupler", "follower", "spring_link")
    }
}
#: Known to fail the verification, with the reason (see the README's hands section): hand
#: name, or (hand name, n). Empty since the flat-pad model (the LEAP at n = 4 on the mug, which
#: was here with the sphere model, passes 3/3).
WEAK: dict = {}


@pytest.fixture(scope="module")
def published_hand():
    cache: dict[str, dg.HandDescription] = {}

    def get(name: str) -> dg.HandDescription:
        if name not in cache:
            cache[name] = dg.load_hand(shared_hand(PUBLISHED[name][0]))
        return cache[name]

    return get


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_loads_with_the_right_fingers_and_thumb(name, published_hand):
    hand = published_hand(name)
    _, fingers, thumb = PUBLISHED[name]
    assert hand.num_fingers == fingers
    if thumb is not None:
        assert hand.thumb.tip_body == thumb
    # Every hand can act: each independent joint of a finger has a finite effort limit, but
    # for the passive joints of a closed linkage, which its loop closures move.
    used = {j for f in hand.fingers for j in f.joint_names}
    free = {
        j
        for j, independent in zip(hand.joint_names, hand.independent_joints, strict=True)
        if independent
    }
    actuated = {
        j for j, e in zip(hand.joint_names, hand.effort_limits, strict=True) if np.isfinite(e)
    }
    assert used & free & actuated
    assert (used & free) - actuated == PASSIVE.get(name, set())


def test_leap_urdf_is_actuated_with_its_effort_limits(published_hand):
    hand = published_hand("leap")
    assert np.all(np.isfinite(hand.effort_limits))
    assert any("no <transmission>" in n for n in hand.notes)


def test_shadow_mjcf_as_mujoco_reads_it(published_hand):
    hand = published_hand("shadow")
    limits = dict(zip(hand.joint_names, hand.effort_limits, strict=True))
    # forcerange, not ctrlrange (Drake alone reads 0.52 for the wrist's 10 N m)
    assert limits["rh_WRJ2"] == pytest.approx(10.0)
    # The J1/J2 tendons: J1 follows J2 in every finger.
    assert {(c.follower, c.leader) for c in hand.couplings} == {
        (f"rh_{f}J1", f"rh_{f}J2") for f in ("FF", "MF", "RF", "LF")
    }
    # The thumb's THJ4 axis is inherited through a class without <joint> defaults.
    from drake_grasp.hands.parsing import parse_for_analysis

    parsed = parse_for_analysis(hand.parse_path, hand.model_facts, hand.model_path)
    axis = parsed.plant.GetJointByName("rh_THJ4", parsed.instance).revolute_axis()
    np.testing.assert_allclose(axis, [1.0, 0.0, 0.0])


# Cases over a minute each in the default run (the CI run of 2026-12-16 on 2 cores: the LEAP at
# n = 2 3.4 min, most of its candidates failing IK before three refine; the Shadow at n = 2
# 1.2 min): slow, so the suite keeps its margin under 15 minutes. n = 3 of both stays default.
LONG = {("leap", 2), ("shadow", 2)}


def _cases():
    for name, (_, fingers, _) in sorted(PUBLISHED.items()):
        for n in sorted({2, min(3, fingers), fingers}):
            weak = WEAK.get(name) or WEAK.get((name, n))
            marks = []
            if weak:  # strict: one that starts passing fails the run, and leaves WEAK
                marks.append(pytest.mark.xfail(reason=weak, strict=True, raises=AssertionError))
            if n > 3 or (name, n) in LONG:  # 4-5 fingers: 1-2 min each
                marks.append(pytest.mark.slow)
            yield pytest.param(name, n, id=f"{name}-n{n}", marks=marks)


@pytest.mark.parametrize(("name", "n"), list(_cases()))
def test_plans_on_the_mug_and_two_of_three_pass(name, n, published_hand):
    hand = published_hand(name)
    mug = dg.load_object(dg.bundled_object("mug"))
    result = dg.GraspPlanner(hand).plan(mug, n_fingers=n, num_grasps=3, seed=0)
    assert result.grasps, result.refinement.message
    for grasp in result.grasps:
        assert grasp.torque_ratio <= 1.0
        q = dict(zip(grasp.joint_names, grasp.joint_positions, strict=True))
        for c in hand.couplings:  # the IK keeps every coupling
            assert q[c.follower] == pytest.approx(c.multiplier * q[c.leader] + c.offset, abs=1e-6)
    _check_spring_loaded_linkages(hand, result)
    # No wall-time cap: the verdict must not depend on the machine's load. (LEAP's pads take
    # about 60 s of CPU per grasp at n = 2; on a busy two-core machine the default 120 s of
    # wall time ran out and two grasps that hold failed with "time cap reached".)
    verdicts = verify_result(result, hand, mug, VerificationParameters(wall_time_limit=None))
    passed = sum(v.passed for v in verdicts)
    assert passed >= 2 * len(verdicts) / 3, [v.reason for v in verdicts]


def _check_spring_loaded_linkages(hand: dg.HandDescription, result: dg.PlanResult) -> None:
    """An underactuated linkage's spring holds it at rest before contact: every spring-loaded
    passive joint of a planned posture is at its spring's rest (clipped to its limits), or the
    linkage is against a stop (a passive joint of the hand at a limit), as the 2F-85's
    coupler is when its spring link pulls it closed. Drake's parser drops MJCF springs; without
    them the IK posed the linkage mid-range and the pads swung under the squeeze."""
    actuated = {
        j for j, e in zip(hand.joint_names, hand.effort_limits, strict=True) if np.isfinite(e)
    }
    followers = {c.follower for c in hand.couplings}
    lower = dict(zip(hand.joint_names, hand.joint_lower, strict=True))
    upper = dict(zip(hand.joint_names, hand.joint_upper, strict=True))
    passive = [j for j in hand.joint_names if j not in actuated and j not in followers]
    for spring in hand.model_facts.springs:
        if spring.joint not in passive:
            continue
        rest = float(np.clip(spring.reference, lower[spring.joint], upper[spring.joint]))
        for grasp in result.grasps:
            q = dict(zip(grasp.joint_names, grasp.joint_positions, strict=True))
            at_stop = [j for j in passive if min(abs(q[j] - lower[j]), abs(q[j] - upper[j])) < 2e-3]
            assert abs(q[spring.joint] - rest) < 2e-3 or at_stop, (spring.joint, q)
