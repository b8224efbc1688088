"""The hand-plus-object plant (drake_grasp.plant) and the convex decomposition."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import ALLEGRO, require

from drake_grasp import plant as plant_module
from drake_grasp.decomposition import ConvexDecomposition, convex_pieces
from drake_grasp.hands import load_hand
from drake_grasp.hands.shipped_models import MODEL_DIR
from drake_grasp.objects import load_object
from drake_grasp.plant import build_plant

pytestmark = pytest.mark.usefixtures("private_cache")


@pytest.fixture(scope="module")
def hand():
    return load_hand(MODEL_DIR / "human_hand.sdf")


@pytest.fixture(scope="module")
def torus():
    mesh = trimesh.creation.torus(
        major_radius=0.05, minor_radius=0.015, major_sections=48, minor_sections=24
    )
    return load_object(mesh, name="torus")


def _tip_in_hole_distance(hp, hand):
    """Put the index fingertip sphere's centre at the torus centre (its hole); return the
    smallest signed distance between the tip's geometry and the object's pieces."""
    from pydrake.math import RigidTransform

    context, pc = hp.create_context()
    plant = hp.plant
    hp.set_hand_posture(pc, hand.rest_posture)
    finger = hand.finger("index")
    tip = plant.GetBodyByName(finger.tip_body, hp.hand_instance)
    root = plant.GetBodyByName(hand.root_body, hp.hand_instance)
    X_RT = (
        plant.EvalBodyPoseInWorld(pc, root).inverse().multiply(plant.EvalBodyPoseInWorld(pc, tip))
    )
    plant.SetFreeBodyPose(pc, root, RigidTransform(-finger.sphere_center).multiply(X_RT.inverse()))
    centre = plant.EvalBodyPoseInWorld(pc, tip).multiply(finger.sphere_center)
    np.testing.assert_allclose(centre, 0.0, atol=1e-12)
    query = hp.scene_graph.get_query_output_port().Eval(
        hp.scene_graph.GetMyContextFromRoot(context)
    )
    tip_ids = hp.fingertip_geometries["index"]
    return min(
        query.ComputeSignedDistancePairClosestPoints(a, b).distance
        for a in tip_ids
        for b in hp.piece_geometries
    ), query


def test_torus_hole_is_free_with_decomposition_not_with_hull(hand, torus, monkeypatch):
    hp = build_plant(hand, torus)
    assert hp.decomposition.method in ("coacd", "cache") and len(hp.piece_geometries) > 4
    distance, query = _tip_in_hole_distance(hp, hand)
    assert distance > 0.01  # hole radius 35 mm, fingertip radius 9 mm
    # The true mesh is there for point queries: the hole centre is 35 mm from the surface.
    point = [
        r.distance
        for r in query.ComputeSignedDistanceToPoint([0.0, 0.0, 0.0])
        if r.id_G == hp.mesh_geometry
    ]
    assert point == [pytest.approx(0.035, abs=1e-3)]

    hull = ConvexDecomposition((np.asarray(torus.mesh.convex_hull.vertices),), False, 0.0, "hull")
    monkeypatch.setattr(plant_module, "convex_pieces", lambda *a, **k: hull)
    hp_hull = build_plant(hand, torus)
    assert len(hp_hull.piece_geometries) == 1
    distance_hull, _ = _tip_in_hole_distance(hp_hull, hand)
    assert distance_hull < 0


def test_decomposition_is_cached(hand, torus, monkeypatch, tmp_path):
    """CoACD runs once per mesh: the memory cache answers the second call, the disk cache the
    third; ``use_cache=False`` runs it again (benchmarks/timing.py measures the plant builds)."""
    from drake_grasp import decomposition

    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    monkeypatch.setattr(decomposition, "_memory", {})
    runs = []

    def counting_coacd(mesh, params, *args):  # CoACD itself is the torus test's: the hull stands in
        runs.append(len(mesh.faces))
        return (np.asarray(mesh.convex_hull.vertices), np.asarray(mesh.vertices[:8]))

    monkeypatch.setattr(decomposition, "_run_coacd", counting_coacd)
    first = convex_pieces(torus.mesh, torus.mesh_hash)
    assert not first.from_cache and first.method == "coacd" and runs == [len(torus.faces)]
    second = convex_pieces(torus.mesh, torus.mesh_hash)
    assert second.from_cache and second.seconds == 0.0
    decomposition._memory.clear()
    third = convex_pieces(torus.mesh, torus.mesh_hash)
    assert third.from_cache  # from the disk cache
    for again in (second, third):
        assert len(again.pieces) == len(first.pieces)
        for a, b in zip(first.pieces, again.pieces, strict=True):
            np.testing.assert_allclose(a, b)
    assert build_plant(hand, torus).decomposition.from_cache
    assert runs == [len(torus.faces)]
    uncached = build_plant(hand, torus, use_cache=False)
    assert not uncached.decomposition.from_cache and uncached.decomposition.method == "coacd"
    assert len(runs) == 2


def test_convex_object_is_one_piece():
    box = load_object(trimesh.creation.box([0.05, 0.06, 0.07]), name="box")
    result = convex_pieces(box.mesh, box.mesh_hash, use_cache=False)
    assert result.method == "convex" and len(result.pieces) == 1


def test_welded_continuous_plant(hand, torus):
    hp = build_plant(hand, torus, friction=0.8)
    plant = hp.plant
    assert plant.time_step() == 0.0
    assert plant.num_positions() == 7 + len(hand.joint_names)  # the object is welded
    assert hp.floating_base_position_start == 0
    inspector = hp.scene_graph.model_inspector()
    props = inspector.GetProximityProperties(hp.piece_geometries[0])
    assert props.GetProperty("material", "coulomb_friction").static_friction() == 0.8
    tip = hp.fingertip_geometries["thumb"][0]
    tip_props = inspector.GetProximityProperties(tip)
    assert tip_props.GetProperty("material", "coulomb_friction").dynamic_friction() == 0.8


def test_free_discrete_plant_with_mass_properties(hand, torus):
    obj = torus.with_com(torus.com + np.array([0.01, 0.0, 0.0]))
    X_WO = np.eye(4)
    X_WO[:3, 3] = [0.3, 0.0, 0.1]
    hp = build_plant(hand, obj, time_step=0.001, object_free=True, X_WO=X_WO)
    plant = hp.plant
    assert plant.time_step() == 0.001
    assert plant.num_positions() == 7 + len(hand.joint_names) + 7
    assert hp.object_body.default_mass() == pytest.approx(obj.mass)
    np.testing.assert_allclose(hp.object_body.default_com(), obj.com)
    for index in plant.GetJointActuatorIndices(hp.hand_instance):
        actuator = plant.get_joint_actuator(index)
        assert actuator.has_controller() and actuator.get_controller_gains().p > 0
    context, pc = hp.create_context()
    np.testing.assert_allclose(
        plant.EvalBodyPoseInWorld(pc, hp.object_body).translation(), [0.3, 0.0, 0.1]
    )
    # A short simulation step runs (PD actuators need the SAP family of solvers).
    from pydrake.systems.analysis import Simulator

    plant.get_desired_state_input_port(hp.hand_instance).FixValue(
        pc, np.zeros(2 * len(hand.joint_names))
    )
    simulator = Simulator(hp.diagram, context)
    simulator.AdvanceTo(0.005)


def test_hydroelastic_tips_are_compliant_spheres_on_rigid_pieces(hand, torus):
    from pydrake.geometry import Role, Sphere

    hp = build_plant(
        hand,
        torus,
        time_step=0.002,
        object_free=True,
        hydroelastic_tips=True,
        tip_hydroelastic_modulus=2.0e6,
    )
    inspector = hp.scene_graph.model_inspector()

    def compliance(gid, inspector=inspector):
        # (pydrake cannot read the compliance_type value; compliant geometry has a modulus.)
        props = inspector.GetProximityProperties(gid)
        if not props.HasProperty("hydroelastic", "compliance_type"):
            return None
        return "compliant" if props.HasProperty("hydroelastic", "hydroelastic_modulus") else "rigid"

    for gid in hp.piece_geometries:
        assert "rigid" in compliance(gid)
    for name in hand.finger_names:
        spheres = [
            g for g in hp.fingertip_geometries[name] if isinstance(inspector.GetShape(g), Sphere)
        ]
        assert spheres
        for gid in spheres:
            props = inspector.GetProximityProperties(gid)
            assert "compliant" in compliance(gid)
            assert props.GetProperty("hydroelastic", "hydroelastic_modulus") == 2.0e6
    # Nothing else of the hand is hydroelastic: those pairs fall back to point contact.
    others = [
        g
        for b in hp.plant.GetBodyIndices(hp.hand_instance)
        for g in hp.plant.GetCollisionGeometriesForBody(hp.plant.get_body(b))
        if not any(g in ids for ids in hp.fingertip_geometries.values())
    ]
    assert others and all(compliance(g) is None for g in others)
    assert inspector.NumGeometriesWithRole(Role.kProximity) > len(others)
    # Without the option no geometry is hydroelastic.
    plain = build_plant(hand, torus, time_step=0.002, object_free=True)
    plain_inspector = plain.scene_graph.model_inspector()
    assert all(compliance(g, plain_inspector) is None for g in plain.piece_geometries)


@pytest.mark.parametrize("model", ["human_hand.sdf", "allegro"])
def test_hand_is_collision_free_at_rest(model, torus):
    hand = load_hand(require(ALLEGRO) if model == "allegro" else MODEL_DIR / model)
    X_WO = np.eye(4)
    X_WO[:3, 3] = [1.0, 0.0, 0.0]  # the object out of the way
    hp = build_plant(hand, torus, X_WO=X_WO)
    context, pc = hp.create_context()
    hp.set_hand_posture(pc, hand.rest_posture)
    query = hp.scene_graph.get_query_output_port().Eval(
        hp.scene_graph.GetMyContextFromRoot(context)
    )
    pairs = query.ComputeSignedDistancePairwiseClosestPoints(0.002)
    assert all(p.distance > 0.001 for p in pairs), [p.distance for p in pairs]


def _compliant(shape, hint: float, modulus: float = 1e6):
    """A SceneGraph holding ``shape`` with compliant hydroelastic properties: (inspector, id)."""
    from pydrake.geometry import (
        AddCompliantHydroelasticProperties,
        GeometryFrame,
        GeometryInstance,
        ProximityProperties,
        SceneGraph,
    )
    from pydrake.math import RigidTransform

    scene_graph = SceneGraph()
    source = scene_graph.RegisterSource("test")
    frame = scene_graph.RegisterFrame(source, GeometryFrame("f"))
    geometry = scene_graph.RegisterGeometry(
        source, frame, GeometryInstance(RigidTransform(), shape, "tip")
    )
    props = ProximityProperties()
    AddCompliantHydroelasticProperties(hint, modulus, props)
    scene_graph.AssignRole(source, geometry, props)
    return scene_graph.model_inspector(), geometry


@pytest.mark.parametrize("force", [2.0, 8.0])
def test_compliant_contact_depth_of_a_sphere_matches_its_pressure_field(force):
    """Drake's sphere field is p = E (1 - r/R); a plane at depth d cuts the disc of radius a,
    a^2 = R^2 - h^2 (h = R - d), and carries F = 2 pi E (a^2/2 - (R^3 - h^3)/(3R)). With a fine
    tetrahedral mesh (1 mm hint) Drake's discretized field is within a few per cent of it, in
    any direction."""
    from pydrake.geometry import Sphere

    radius, modulus = 0.01, 1e6
    inspector, geometry = _compliant(Sphere(radius), 0.001, modulus)
    direction = np.array([0.3, 0.4, np.sqrt(1 - 0.25)])
    depth = plant_module.compliant_contact_depth(inspector, geometry, direction, force)
    h = radius - depth
    analytic = 2 * np.pi * modulus * ((radius**2 - h**2) / 2 - (radius**3 - h**3) / (3 * radius))
    assert analytic == pytest.approx(force, rel=0.08)
    assert 0.5e-3 < depth < 3e-3


def test_compliant_contact_depth_of_a_box_face_and_of_a_rigid_geometry():
    """A box's field rises linearly from its faces to its medial axis, E at half its smallest
    size h: a plane pressed flat on a whole face of area A at small depth d carries E A d / h.
    A geometry without compliant properties needs no depth."""
    from pydrake.geometry import Box

    size, modulus = np.array([0.022, 0.008, 0.019]), 1e6
    inspector, geometry = _compliant(Box(*size), 0.004, modulus)
    depth = plant_module.compliant_contact_depth(inspector, geometry, np.array([0, 1.0, 0]), 10.0)
    expected = 10.0 * (0.5 * size[1]) / (modulus * size[0] * size[2])
    assert depth == pytest.approx(expected, rel=0.05)

    from pydrake.geometry import (
        GeometryFrame,
        GeometryInstance,
        ProximityProperties,
        SceneGraph,
        Sphere,
    )
    from pydrake.math import RigidTransform

    scene_graph = SceneGraph()
    source = scene_graph.RegisterSource("rigid")
    frame = scene_graph.RegisterFrame(source, GeometryFrame("f"))
    rigid = scene_graph.RegisterGeometry(
        source, frame, GeometryInstance(RigidTransform(), Sphere(0.01), "s")
    )
    scene_graph.AssignRole(source, rigid, ProximityProperties())
    assert (
        plant_module.compliant_contact_depth(
            scene_graph.model_inspector(), rigid, np.array([0, 0, 1.0]), 10.0
        )
        == 0.0
    )
