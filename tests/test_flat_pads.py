"""Flat fingertip pads (drake_grasp.hands.PadFace, the IK's flat-pad model): a box or flat mesh
pad is found where it reaches past the fitted sphere, and the inverse kinematics lays it flat on
the surface, so the tip's real geometry stays out of the object (the sphere model lets the
pad tilt up to 60 degrees and its edge digs in)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import MODELS, SHARED, require, sphere_mesh
from test_hands_classes import gripper_urdf, write

import drake_grasp as dg
from drake_grasp.hands import load_hand
from drake_grasp.ik import IKParameters
from drake_grasp.plant import build_plant

LEAP = SHARED / "hands" / "leap_hand_urdf" / "leap_hand_right.urdf"


def test_box_jaws_get_their_inner_faces_as_flat_pads(tmp_path, private_cache):
    """Known answer: each jaw of the generated gripper is a 20 x 10 x 50 mm box whose inner
    face (20 x 50 mm, 1 cm from the jaw's centre plane) faces the other jaw."""
    hand = load_hand(write(tmp_path, "g.urdf", gripper_urdf()))
    for finger in hand.fingers:
        face = finger.pad_face
        assert face is not None, finger.name
        np.testing.assert_allclose(face.normal, finger.pad_normal, atol=1e-6)
        np.testing.assert_allclose(sorted(2 * face.half_extents), [0.02, 0.05], atol=1e-4)
        # On the inner face: the jaw boxes span y in [0, 0.01] (left) and [-0.01, 0] (right)
        # of their link frames, so both inner faces lie at y = 0.
        assert face.center[1] == pytest.approx(0.0, abs=1e-6)
        np.testing.assert_allclose(face.axes @ face.normal, 0.0, atol=1e-9)
        # The tilt that keeps the farthest corner within 1 mm of the plane: asin(1 / 26.9).
        assert face.max_tilt_deg(1e-3) == pytest.approx(
            math.degrees(math.asin(1e-3 / math.hypot(0.01, 0.025))), rel=1e-3
        )


@pytest.mark.parametrize("path", sorted(MODELS.glob("*.sdf")), ids=lambda p: p.stem)
def test_sphere_tipped_hands_have_no_flat_pad(path, private_cache):
    """The shipped hands' fingertips are spheres: the sphere is where they touch."""
    hand = load_hand(path)
    assert all(f.pad_face is None for f in hand.fingers)


def _tip_penetrations(hand: dg.HandDescription, obj: dg.GraspObject, grasps) -> list[float]:
    """Per grasp, the deepest penetration (m, >= 0) of any collision geometry of the contacting
    fingers' tip bodies into the object, measured on a plant the test builds (SceneGraph's
    signed distances to the object's pieces), not with the planner's own measurement."""
    system = build_plant(hand, obj)
    context = system.diagram.CreateDefaultContext()
    plant_context = system.plant.GetMyContextFromRoot(context)
    sg_context = system.scene_graph.GetMyContextFromRoot(context)
    pieces = set(system.piece_geometries)
    depths = []
    for grasp in grasps:
        system.plant.SetPositions(plant_context, grasp.q)
        query = system.scene_graph.get_query_output_port().Eval(sg_context)
        tips = {g for name in grasp.fingers for g in system.fingertip_geometries[name]}
        deepest = 0.0
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.01):
            ids = {pair.id_A, pair.id_B}
            if ids & tips and ids & pieces:
                deepest = max(deepest, -pair.distance)
        depths.append(deepest)
    return depths


@pytest.fixture(scope="module")
def ball() -> dg.GraspObject:
    return dg.load_object(sphere_mesh(0.04), mass=0.1, name="ball")


def test_leap_pads_lie_flat_on_a_ball(ball, private_cache):
    """The LEAP's flat mesh pads: with the flat-pad model every returned grasp keeps the real
    tip geometry within the IK's 1 mm tolerance of the ball, the pad normal within its tilt
    limit; the sphere model's grasps of the same ball put a pad edge millimetres in."""
    hand = load_hand(require(LEAP))
    assert all(f.pad_face is not None for f in hand.fingers)
    flat = dg.GraspPlanner(hand).plan(ball, n_fingers=3, num_grasps=2, seed=0)
    assert flat.grasps, flat.refinement.message
    limit = max(f.pad_face.max_tilt_deg(1e-3) for f in hand.fingers)
    assert max(_tip_penetrations(hand, ball, flat.grasps)) <= 1e-3 + 1e-4
    for grasp in flat.grasps:
        assert np.all(grasp.pad_angles_deg <= limit + 0.1)
    sphere_model = dg.GraspPlanner(
        hand, dg.PlannerParameters(ik=IKParameters(flat_pads=False))
    ).plan(ball, n_fingers=3, num_grasps=2, seed=0)
    assert sphere_model.grasps, sphere_model.refinement.message
    deepest = max(_tip_penetrations(hand, ball, sphere_model.grasps))
    assert deepest > 2e-3


def test_parallel_jaws_bound_the_contact_pairs_they_can_lie_on(tmp_path, private_cache):
    """Known answer: the generated gripper's jaws stay parallel, so two flat pads laid within
    their tilt limit t = asin(1 mm / 26.9 mm) touch contact normals antipodal within 2 t (no
    sampling margin: the jaws' relative pose never changes); a sphere model has no limit."""
    hand = load_hand(write(tmp_path, "g.urdf", gripper_urdf()))
    tilt = math.degrees(math.asin(1e-3 / math.hypot(0.01, 0.025)))
    params = dg.GraspPlanner(hand).hand_parameters(2)
    assert params.max_pad_misalignment_deg == pytest.approx(2 * tilt, rel=1e-6)
    # The contacts may sit anywhere on the two 20 x 50 mm faces (half diagonals 26.9 mm),
    # plus the thumb's tilt over the aperture: the jaws' faces are across from each other.
    assert params.max_pad_offset == pytest.approx(
        2 * math.hypot(0.01, 0.025) + params.max_aperture * math.sin(math.radians(tilt)),
        rel=1e-6,
    )
    spheres = dg.GraspPlanner(hand, dg.PlannerParameters(ik=IKParameters(flat_pads=False)))
    limits = spheres.hand_parameters(2)
    assert limits.max_pad_misalignment_deg is None and limits.max_pad_offset is None


def test_parallel_jaws_get_only_contact_pairs_they_can_reach(tmp_path, private_cache):
    """On a frustum (radius 2.5 cm at the bottom, 1.5 cm at the top, 5 cm high) most CoG lines
    join sides that lean 11 degrees or a side and a cap: flat parallel jaws cannot lie on
    both contacts. The pads test removes them before the inverse kinematics (without it 46
    of the first 48 refined candidates are unreachable for the kinematics alone), and every
    returned grasp's contact normals are antipodal within the limit."""
    import trimesh

    hand = load_hand(write(tmp_path, "g.urdf", gripper_urdf()))
    mesh = trimesh.creation.cylinder(radius=0.025, height=0.05, sections=48)
    mesh = mesh.subdivide().subdivide()
    vertices = mesh.vertices.copy()
    vertices[:, :2] *= (1.0 - 0.4 * (vertices[:, 2] + 0.025) / 0.05)[:, None]
    frustum = dg.load_object(trimesh.Trimesh(vertices, mesh.faces), mass=0.1, name="frustum")
    planner = dg.GraspPlanner(hand)
    result = planner.plan(frustum, n_fingers=2, num_grasps=2, seed=0)
    assert result.grasps, result.refinement.message
    assert result.contact_report.rejected.get("pads", 0) > 0
    assert not any("without collision constraints" in f for f in result.refinement.ik_failures)
    limit = planner.hand_parameters(2).max_pad_misalignment_deg
    for grasp in result.grasps:
        n = grasp.contact.normals
        assert math.degrees(math.acos(np.clip(-n[0] @ n[1], -1, 1))) <= limit + 1e-6
    # The viewer colours the candidates the pads test rejected as such.
    from drake_grasp.pipeline import ContactPlanner
    from drake_grasp.viz.viewer import candidate_status

    plan = ContactPlanner(frustum, planner.hand_parameters(2)).plan(2)
    status = candidate_status(plan, result)
    assert (status == "pads").sum() == plan.feasibility.rejected["pads"] > 0
    assert (status == "feasible").sum() == plan.feasibility.num_feasible
