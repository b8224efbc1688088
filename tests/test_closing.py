"""Pregrasp and squeeze postures by inverse kinematics (drake_grasp.ik.closing_postures):
each contacting fingertip backed off / pushed in along its contact normal, the root and the
other fingers where they are, within the joint limits; stored in the PlanResult."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import REPO, sphere_mesh

import drake_grasp as dg
from drake_grasp.ik import HandIK, closing_postures

HAND = REPO / "models" / "sdf" / "three_finger_hand.sdf"


@pytest.fixture(scope="module")
def planned():
    planner = dg.GraspPlanner(HAND)
    sphere = dg.load_object(sphere_mesh(0.04), name="sphere")
    plan = planner.plan(sphere, n_fingers=2, num_grasps=1)
    assert plan.grasps, plan.refinement.message
    return planner, sphere, plan


def _tips(planner, sphere, grasp, joints):
    """Fingertip sphere centres (n, 3) of ``joints`` at the grasp's root pose."""
    ik = planner.inverse_kinematics(sphere)
    system = ik.system
    context = system.plant.CreateDefaultContext()
    system.set_hand_posture(context, joints, grasp.X_W_root)
    out = []
    for name in grasp.fingers:
        finger = planner.hand.finger(name)
        body = system.plant.GetBodyByName(finger.tip_body, system.hand_instance)
        out.append(system.plant.EvalBodyPoseInWorld(context, body).multiply(finger.sphere_center))
    return np.array(out)


def test_fingertips_back_off_and_push_in_along_their_normals(planned):
    """The "normal" squeeze posture (and the pregrasp): every fingertip 1 cm along its
    normal."""
    planner, sphere, plan = planned
    ik = planner.inverse_kinematics(sphere)
    normal = HandIK(ik.system, sphere, dataclasses.replace(ik.params, squeeze_posture="normal"))
    closing = closing_postures(normal, plan.best)
    g = dataclasses.replace(
        plan.best,
        ik_pregrasp_joint_positions=closing.pregrasp,
        squeeze_joint_positions=closing.squeeze,
        closing_offsets=closing.offsets,
    )
    hand = planner.hand
    n = g.contact_normals / np.linalg.norm(g.contact_normals, axis=1, keepdims=True)
    for joints, distance in (
        (g.ik_pregrasp_joint_positions, 0.01),
        (g.squeeze_joint_positions, -0.01),
    ):
        moved = _tips(planner, sphere, g, joints) - g.sphere_centers
        # On a ball the targets are reachable: each centre moved 1 cm along its normal.
        np.testing.assert_allclose(moved, distance * n, atol=5e-4)
        assert np.all(joints >= hand.joint_lower - 1e-9)
        assert np.all(joints <= hand.joint_upper + 1e-9)
        # The finger the two-finger grasp does not use stays where it was.
        unused = [
            k
            for k, name in enumerate(hand.joint_names)
            if not any(name in hand.finger(f).joint_names for f in g.fingers)
        ]
        assert unused
        np.testing.assert_allclose(joints[unused], g.joint_positions[unused])
    np.testing.assert_allclose(g.closing_offsets, [[0.01, -0.01]] * 2, atol=5e-4)


def test_unreachable_targets_stop_at_the_joint_limits(planned):
    """Backing off 30 cm is out of reach: the fingers go as far as their limits let them, no
    further, and the offsets say how far that is."""
    planner, sphere, plan = planned
    ik = planner.inverse_kinematics(sphere)
    far = HandIK(
        ik.system,
        sphere,
        dataclasses.replace(ik.params, pregrasp_distance=0.3, squeeze_distance=0.0),
    )
    closing = closing_postures(far, plan.best)
    assert np.all(closing.offsets[:, 0] < 0.3 - 0.05) and np.all(closing.offsets[:, 0] > 0.01)
    assert np.all(closing.pregrasp >= planner.hand.joint_lower - 1e-9)
    assert np.all(closing.pregrasp <= planner.hand.joint_upper + 1e-9)
    # No distance: the grasp posture itself.
    np.testing.assert_allclose(closing.squeeze, plan.best.joint_positions, atol=1e-6)
    np.testing.assert_allclose(closing.offsets[:, 1], 0.0, atol=1e-6)


def test_postures_survive_the_json_and_older_files_load(planned):
    _, _, plan = planned
    again = dg.PlanResult.from_json(plan.to_json())
    for a, b in zip(again.grasps, plan.grasps, strict=True):
        np.testing.assert_array_equal(a.ik_pregrasp_joint_positions, b.ik_pregrasp_joint_positions)
        np.testing.assert_array_equal(a.squeeze_joint_positions, b.squeeze_joint_positions)
        np.testing.assert_array_equal(a.closing_offsets, b.closing_offsets)
    data = json.loads(plan.to_json())
    for g in data["grasps"]:
        for key in ("ik_pregrasp_joint_positions", "squeeze_joint_positions", "closing_offsets"):
            del g[key]
    old = dg.PlanResult.from_dict(data)
    assert old.best.ik_pregrasp_joint_positions is None and old.best.closing_offsets is None
    assert dg.IKParameters().pregrasp_distance == 0.01 == dg.IKParameters().squeeze_distance
    with pytest.raises(dg.InvalidParameterError):
        dg.IKParameters(squeeze_distance=-0.01)


def test_the_balanced_squeeze_posture_presses_in_balance():
    """Under servos of one stiffness k a finger blocked at its contact presses with
    J^T f = k dq: the forces read back from the balanced squeeze posture's joint offsets put no
    net force or torque on the ball, are the grasp's squeeze forces up to one scale, and the
    deepest fingertip is commanded 1 cm in. The thumb opposing two fingers presses hardest."""
    from pydrake.multibody.tree import JacobianWrtVariable

    planner = dg.GraspPlanner(HAND)
    ball = dg.load_object(sphere_mesh(0.04), name="sphere")
    plan = planner.plan(ball, n_fingers=3, num_grasps=1)
    assert plan.grasps, plan.refinement.message
    g = plan.best
    system = planner.inverse_kinematics(ball).system
    plant, hand = system.plant, planner.hand
    context = plant.CreateDefaultContext()
    system.set_hand_posture(context, g.joint_positions, g.X_W_root)
    dq = g.squeeze_joint_positions - g.joint_positions
    velocity = [
        plant.GetJointByName(n, system.hand_instance).velocity_start() for n in hand.joint_names
    ]
    forces = []
    for name, center in zip(g.fingers, g.sphere_centers, strict=True):
        finger = hand.finger(name)
        body = plant.GetBodyByName(finger.tip_body, system.hand_instance)
        p_B = plant.EvalBodyPoseInWorld(context, body).inverse().multiply(center)
        J = plant.CalcJacobianTranslationalVelocity(
            context,
            JacobianWrtVariable.kV,
            body.body_frame(),
            p_B,
            plant.world_frame(),
            plant.world_frame(),
        )[:, velocity]
        chain = [hand.joint_names.index(j) for j in finger.joint_names]
        forces.append(np.linalg.lstsq(J[:, chain].T, dq[chain], rcond=None)[0])
    forces = np.array(forces)
    scale = np.linalg.norm(forces)
    assert scale > 0
    np.testing.assert_allclose(forces.sum(axis=0) / scale, 0.0, atol=1e-3)
    torque = np.cross(g.sphere_centers - ball.com, forces).sum(axis=0)
    np.testing.assert_allclose(torque / (scale * 0.04), 0.0, atol=1e-3)
    ratio = np.linalg.norm(g.squeeze_forces) / scale
    np.testing.assert_allclose(
        forces * ratio, g.squeeze_forces, atol=1e-3 * np.linalg.norm(g.squeeze_forces)
    )
    assert g.closing_offsets[:, 1].min() == pytest.approx(-0.01, abs=5e-4)
    thumb = g.fingers.index("thumb")
    assert int(np.argmax(np.linalg.norm(forces, axis=1))) == thumb


def test_a_pregrasp_inside_the_object_is_blocked_and_the_approach_one_is_not(planned):
    """closing_blocked checks a pre-grasp as the approach does: the plan's own approach
    pre-grasp and the stored IK pregrasp pass; the squeeze posture (every contacting fingertip
    commanded into the object) as a "pre-grasp" is refused, naming the overlap."""
    from drake_grasp.approach import closing_blocked

    planner, sphere, plan = planned
    g = plan.best
    system = planner.inverse_kinematics(sphere).system
    args = (g.joint_positions, g.X_W_root, g.fingers)
    assert closing_blocked(system, g.pregrasp_joint_positions, *args) == ""
    assert closing_blocked(system, g.ik_pregrasp_joint_positions, *args) == ""
    reason = closing_blocked(system, g.squeeze_joint_positions, *args)
    assert reason.startswith("the pre-grasp collides:") and "the object overlap by" in reason


def test_the_planner_stores_the_approach_pregrasp_where_the_ik_one_collides(monkeypatch):
    """Where the IK pregrasp collides with the object (here: forced to the squeeze posture),
    the plan stores the approach's pre-grasp as its IK pregrasp, with that posture's fingertip
    offsets (out, as far as the approach opened them)."""
    from drake_grasp import planner as planner_module

    real = planner_module.closing_postures

    def colliding(ik, grasp):
        c = real(ik, grasp)
        return dataclasses.replace(c, pregrasp=c.squeeze.copy())

    monkeypatch.setattr(planner_module, "closing_postures", colliding)
    planner = dg.GraspPlanner(HAND)
    sphere = dg.load_object(sphere_mesh(0.04), name="sphere")
    plan = planner.plan(sphere, n_fingers=2, num_grasps=1)
    g = plan.best
    np.testing.assert_array_equal(g.ik_pregrasp_joint_positions, g.pregrasp_joint_positions)
    assert np.all(g.closing_offsets[:, 0] > 0.01), g.closing_offsets
