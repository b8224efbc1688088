"""The scene: resting poses, the resting check, signed distances, the table in the plant."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import trimesh

import drake_grasp as dg
from drake_grasp.scene import BoxObstacle, Scene, resting_scene


@pytest.fixture(scope="module")
def box() -> dg.GraspObject:
    return dg.load_object(trimesh.creation.box((0.06, 0.04, 0.10)), name="box")


def test_a_box_rests_on_its_largest_face(box):
    scene = resting_scene(box, table_height=0.7)
    vertices = box.mesh.vertices @ scene.X_WO[:3, :3].T + scene.X_WO[:3, 3]
    assert vertices[:, 2].min() == pytest.approx(0.7, abs=1e-9)
    assert np.ptp(vertices[:, 2]) == pytest.approx(0.04, abs=1e-9)  # lying on the 6 x 10 face
    com = scene.X_WO[:3, :3] @ box.com + scene.X_WO[:3, 3]
    np.testing.assert_allclose(com[:2], [0.0, 0.0], atol=1e-9)


def test_a_pose_that_floats_sinks_or_tips_is_refused(box):
    up = np.eye(4)
    up[2, 3] = 0.05  # the 10 cm side upright, bottom at z = 0
    Scene(X_WO=up).check_resting(box)
    for dz, word in ((0.01, "floats"), (-0.01, "sinks")):
        X = up.copy()
        X[2, 3] += dz
        with pytest.raises(dg.InvalidParameterError, match=word):
            Scene(X_WO=X).check_resting(box)
    # balanced on an edge, its centre of mass beside the edge it stands on: tips over
    tilt = trimesh.transformations.rotation_matrix(np.radians(30), [0, 1, 0])
    corner = box.mesh.vertices @ tilt[:3, :3].T
    tilt[2, 3] = -corner[:, 2].min()
    with pytest.raises(dg.InvalidParameterError, match="tip over") as refused:
        Scene(X_WO=tilt).check_resting(box)
    assert "an estimate" not in str(refused.value)  # the box's CoG is exact
    # An estimated CoG (a non-watertight scan's, a cloud's reconstruction) is named, with
    # what to do when the object does rest like that.
    guessed = replace(box, mass_method="voxel_fill")
    with pytest.raises(dg.InvalidParameterError, match=r"an estimate \(voxel_fill\).*--com"):
        Scene(X_WO=tilt).check_resting(guessed)


def test_signed_distance_in_the_object_frame(box):
    scene = resting_scene(
        box, obstacles=(BoxObstacle([0.02, 0.2, 0.2], _translation([0.1, 0.0, 0.1])),)
    )
    geometry = scene.in_object_frame()
    X_OW = np.linalg.inv(scene.X_WO)

    def in_object(p_W):
        return X_OW[:3, :3] @ np.asarray(p_W, float) + X_OW[:3, 3]

    # 3 cm above the table, far from the wall
    assert geometry.signed_distance(in_object([-0.2, 0.0, 0.03])) == pytest.approx(0.03)
    # 1 cm under the table
    assert geometry.signed_distance(in_object([-0.2, 0.0, -0.01])) == pytest.approx(-0.01)
    # 5 mm in front of the wall's face at x = 0.09, 10 cm up
    assert geometry.signed_distance(in_object([0.085, 0.0, 0.1])) == pytest.approx(0.005)
    # inside the wall, 4 mm from its nearest face
    assert geometry.signed_distance(in_object([0.094, 0.0, 0.1])) == pytest.approx(-0.004)
    np.testing.assert_allclose(geometry.up, scene.X_WO[:3, :3].T @ [0, 0, 1])


def test_scene_json_round_trip(box):
    scene = resting_scene(box, obstacles=(BoxObstacle([0.1, 0.2, 0.3], _translation([1, 2, 3])),))
    again = Scene.from_dict(scene.to_dict())
    np.testing.assert_allclose(again.X_WO, scene.X_WO)
    assert again.table_height == scene.table_height
    np.testing.assert_allclose(again.obstacles[0].size, [0.1, 0.2, 0.3])


def test_the_table_is_in_the_plant_and_filtered_against_the_welded_object(box):
    from drake_grasp.plant import build_plant

    scene = resting_scene(box)
    hand = dg.load_hand(dg.bundled_hand("three_finger_hand"))
    system = build_plant(hand, box, scene=scene.in_object_frame())
    assert len(system.scene_geometries) == 1
    context, _ = system.create_context()
    query = system.scene_graph.get_query_output_port().Eval(
        system.scene_graph.GetMyContextFromRoot(context)
    )
    table, pieces = set(system.scene_geometries), set(system.piece_geometries)
    pairs = [{p.id_A, p.id_B} for p in query.ComputeSignedDistancePairwiseClosestPoints(1.0)]
    assert any(ids & table for ids in pairs)  # the hand sees the table
    assert not any(ids & table and ids & pieces for ids in pairs)  # both welded: filtered


def _translation(p) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = p
    return X


# Planning in a scene: what the table and an obstacle exclude, checked independently of the
# planner's own tests with SceneGraph queries on a plant holding the same scene.
@pytest.fixture(scope="module")
def three_finger() -> dg.GraspPlanner:
    return dg.GraspPlanner(dg.bundled_hand("three_finger_hand"))


def _deepest_overlap(planner, obj, scene, joints, X_W_root, exclude_tips_of=()):
    """The deepest overlap (m, >= 0) of any hand geometry with the object's pieces, the table
    and the obstacles (the named fingers' tips may touch the object)."""
    from drake_grasp.plant import build_plant

    system = build_plant(planner.hand, obj, scene=scene.in_object_frame())
    context, plant_context = system.create_context()
    system.set_hand_posture(plant_context, joints, X_W_root)
    query = system.scene_graph.get_query_output_port().Eval(
        system.scene_graph.GetMyContextFromRoot(context)
    )
    pieces, table = set(system.piece_geometries), set(system.scene_geometries)
    tips = {g for f in exclude_tips_of for g in system.fingertip_geometries[f]}
    deepest = 0.0
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.0):
        ids = {pair.id_A, pair.id_B}
        if ids & table or (ids & pieces and not ids & tips and len(ids & pieces) == 1):
            deepest = max(deepest, -pair.distance)
    return deepest


def test_a_box_on_the_table_is_grasped_from_its_sides_and_top_only(box, three_finger):
    scene = resting_scene(box)
    result = three_finger.plan(box, n_fingers=3, num_grasps=2, scene=scene)
    assert result.grasps, result.summary()
    assert result.scene is scene
    up = scene.in_object_frame().up
    for g in result.grasps:
        assert np.all(g.contact_normals @ up > -0.5), "a contact on the bottom face"
        # the squeeze checked against the effort limits: friction 0.5 carrying, with safety
        # 1.25, the largest net design load, the pick's lift m (g + 2 m/s^2) (not 2 m g)
        squeeze = np.mean(-np.sum(g.squeeze_forces * g.contact_normals, axis=1))
        lift = 1.25 * box.mass * (9.81 + 2.0) / (0.5 * 3)
        assert squeeze == pytest.approx(max(lift, np.mean(g.finger_max_normal_force)), rel=1e-6)
        assert g.X_W_palm[:3, 2] @ up < 0.5, "the palm comes from below the table"
        # the grasp and its whole approach stay out of the table and the object
        assert (
            _deepest_overlap(three_finger, box, scene, g.joint_positions, g.X_W_root, g.fingers)
            <= 1.5e-3
        )
        assert len(g.approach) >= 20 and g.pregrasp_joint_positions.shape == g.joint_positions.shape
        np.testing.assert_allclose(g.approach[-1], g.X_W_root)
        assert np.linalg.norm(g.approach[0][:3, 3] - g.X_W_root[:3, 3]) == pytest.approx(0.1)
        for X in g.approach[::4]:
            assert _deepest_overlap(three_finger, box, scene, g.pregrasp_joint_positions, X) <= 1e-3


def test_a_wall_beside_the_box_removes_the_grasps_from_that_side(box, three_finger):
    free = resting_scene(box)
    # the box lies on its 6 x 10 face, 4 cm high: a wall 5 mm from its +x world side
    vertices = box.mesh.vertices @ free.X_WO[:3, :3].T + free.X_WO[:3, 3]
    x_side = vertices[:, 0].max()
    wall = BoxObstacle([0.01, 0.4, 0.3], _translation([x_side + 0.005 + 0.005, 0.0, 0.15]))
    scene = resting_scene(box, obstacles=(wall,))
    result = three_finger.plan(box, n_fingers=3, num_grasps=3, scene=scene)
    toward_wall = scene.X_WO[:3, :3].T @ np.array([1.0, 0.0, 0.0])
    assert result.grasps, result.summary()
    for g in result.grasps:
        assert np.all(g.contact_normals @ toward_wall < 0.5), "a fingertip between box and wall"
        assert (
            _deepest_overlap(three_finger, box, scene, g.joint_positions, g.X_W_root, g.fingers)
            <= 1.5e-3
        )
    assert result.contact_report.rejected["scene"] > 0


def test_plan_result_keeps_the_scene_and_the_approach_through_json(box, three_finger, tmp_path):
    scene = resting_scene(box)
    result = three_finger.plan(box, n_fingers=3, num_grasps=1, scene=scene)
    path = tmp_path / "plan.json"
    result.to_json(path)
    again = dg.PlanResult.load(path)
    np.testing.assert_allclose(again.scene.X_WO, scene.X_WO)
    np.testing.assert_allclose(again.grasps[0].approach, result.grasps[0].approach)
    np.testing.assert_allclose(
        again.grasps[0].pregrasp_joint_positions, result.grasps[0].pregrasp_joint_positions
    )
    world = again.grasps[0].approach_in_world(again.scene.X_WO)
    np.testing.assert_allclose(world[-1], scene.X_WO @ result.grasps[0].X_W_root)


def test_a_pose_that_does_not_rest_is_refused_by_the_planner(box, three_finger):
    with pytest.raises(dg.InvalidParameterError, match="floats"):
        three_finger.plan(
            box, n_fingers=3, num_grasps=1, scene=Scene(X_WO=_translation([0.0, 0.0, 0.2]))
        )


def test_cli_plans_on_the_table_by_default_and_says_what_is_wrong(tmp_path, capsys):
    from drake_grasp.cli import ExitStatus, main

    mug = str(dg.bundled_object("mug"))
    hand = str(dg.bundled_hand("three_finger_hand"))
    out = tmp_path / "plan.json"
    assert (
        main(
            ["plan", mug, "--hand", hand, "-n", "3", "-k", "1", "--no-progress", "--out", str(out)]
        )
        == ExitStatus.OK
    )
    result = dg.PlanResult.load(out)
    assert result.scene is not None and result.scene.table_height == 0.0
    assert len(result.grasps[0].approach) > 0
    capsys.readouterr()
    # floating above the table, a malformed obstacle, obstacles without the table: exit 2
    assert (
        main(
            [
                "plan",
                mug,
                "--hand",
                hand,
                "--object-pose",
                "0",
                "0",
                "0.3",
                "0",
                "0",
                "0",
                "--no-progress",
            ]
        )
        == ExitStatus.BAD_INPUT
    )
    assert "floats" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["plan", mug, "--obstacle", "box:1,2@0,0,0"])
    assert exit_info.value.code == ExitStatus.BAD_INPUT
    assert "box:SX,SY,SZ@X,Y,Z" in capsys.readouterr().err
    assert (
        main(
            [
                "plan",
                mug,
                "--hand",
                hand,
                "--no-table",
                "--obstacle",
                "box:0.1,0.1,0.1@0.3,0,0.05",
                "--no-progress",
            ]
        )
        == ExitStatus.BAD_INPUT
    )
    assert "--no-table" in capsys.readouterr().err


def test_the_viewer_draws_the_table_and_the_approach(box, three_finger):
    from drake_grasp.viz import viewer as vw

    scene = resting_scene(box)
    result = three_finger.plan(box, n_fingers=3, num_grasps=1, scene=scene)
    viewer = vw.build_viewer(result, vw.start_meshcat("localhost"), obj=box, rerun_contacts=False)
    meshcat = viewer.meshcat
    assert meshcat.HasPath(f"{vw.SCENE_PATH}/table")
    assert meshcat.HasPath(f"{vw.OBJECT_PATH}/grasps/n3/g0/approach")
    viewer.close()
    free = three_finger.plan(box, n_fingers=3, num_grasps=1, scene=None)
    viewer = vw.build_viewer(free, vw.start_meshcat("localhost"), obj=box, rerun_contacts=False)
    assert not viewer.meshcat.HasPath(f"{vw.SCENE_PATH}/table")
    viewer.close()


def _contact_plans(extents):
    """The contact pipeline on a box of ``extents`` resting on the table, and free-floating."""
    from drake_grasp.parameters import HandParameters
    from drake_grasp.pipeline import ContactPlanner

    obj = dg.load_object(trimesh.creation.box(extents=extents), name="slab")
    scene = resting_scene(obj).in_object_frame()
    on_table = ContactPlanner(obj, HandParameters(), scene=scene).plan(3)
    free = ContactPlanner(obj, HandParameters()).plan(3)
    return scene, on_table, free


def test_the_no_grasp_sentence_names_the_table_when_it_removes_the_only_passing_candidates():
    """A 30 x 30 x 1.2 cm plate lying flat, three default fingertips: free-floating, the only
    candidates that pass aperture and spacing pinch it through its 1.2 cm thickness (its top
    against its bottom: across the plate it is wider than the aperture), so each has a contact
    on the bottom face, which the table covers. On the table none passes, the spacing test
    counts most rejections, and the sentence must name the table, not the spacing."""
    scene, on_table, free = _contact_plans((0.30, 0.30, 0.012))
    feasible = free.candidates.points[free.feasibility.feasible]
    assert len(feasible) > 0
    # Independent of the scene test: every passing candidate touches the bottom face.
    height = feasible @ scene.up
    bottom = float((free.object.mesh.vertices @ scene.up).min())
    assert np.all(np.abs(height - bottom).min(axis=1) < 1e-6)
    report = on_table.report
    assert report.grasps == 0 and report.feasible == 0
    assert max(report.rejected, key=report.rejected.get) == "spacing"
    assert report.scene_only == free.report.feasible
    assert "the table or an obstacle is the reason" in report.message, report.message
    assert f"the {free.report.feasible} of the {report.candidates} candidates" in report.message
    assert "Adjacent fingers" not in report.message
    assert free.report.scene_only == 0


def test_the_no_grasp_sentence_does_not_blame_the_table_when_nothing_would_pass_without_it():
    """A 30 x 30 x 10 cm box: wider than the 16 cm aperture across every pair of faces but
    its 10 cm height, and the pinches across the height fail the palm test free-floating
    (the palm curve of a 10 cm chord cuts the box): no candidate passes with or without the
    table, so the table, which blocks the bottom face's candidates, is not the reason."""
    _, on_table, free = _contact_plans((0.30, 0.30, 0.10))
    assert free.report.feasible == 0
    report = on_table.report
    assert report.feasible == 0 and report.scene_only == 0 and report.scene_blocked > 0
    assert "is the reason" not in report.message
    assert "without the table and obstacles none would pass either" in report.message
    assert "aperture test rejected most" in report.message, report.message


def test_the_approach_check_answers_the_same_with_a_reused_context(box, three_finger):
    """plan_approach with a context another check (and a stray posture) used before gives
    the answer a new context gives: the free approach and one pushed into the table."""
    from drake_grasp.approach import plan_approach
    from drake_grasp.plant import build_plant

    scene = resting_scene(box)
    result = three_finger.plan(box, n_fingers=3, num_grasps=2, scene=scene)
    assert result.grasps, result.summary()
    system = build_plant(three_finger.hand, box, scene=scene.in_object_frame())
    context = system.create_context()
    stray = np.array(three_finger.hand.joint_upper, float)
    system.set_hand_posture(context[1], stray, np.eye(4))
    down = scene.in_object_frame().up * -0.02
    answers = []
    for g in result.grasps:
        for shift in (np.zeros(3), down):  # the second goes 2 cm into the table
            X_root, X_palm = g.X_W_root.copy(), g.X_W_palm.copy()
            X_root[:3, 3] += shift
            X_palm[:3, 3] += shift
            args = (
                system,
                g.joint_positions,
                X_root,
                X_palm,
                g.fingers,
                g.contact_points + shift,
                g.contact_normals,
            )
            new, reused = plan_approach(*args), plan_approach(*args, context=context)
            for name in ("pregrasp_joint_positions", "waypoints", "closing", "opened"):
                np.testing.assert_array_equal(getattr(new, name), getattr(reused, name))
            assert (new.clearance, new.reason) == (reused.clearance, reused.reason)
            answers.append(new.ok)
    assert True in answers and False in answers


def test_support_points_lie_on_the_hand_geometry(tmp_path):
    """Known answer: the generated gripper's links are boxes, so their support points are the
    boxes' corners (radius 0); the shipped hand's fingertip spheres give their centres with
    the sphere's radius."""
    from test_hands_classes import gripper_urdf

    from drake_grasp.ik import support_points
    from drake_grasp.plant import build_plant

    path = tmp_path / "g.urdf"
    path.write_text(gripper_urdf())
    system = build_plant(dg.load_hand(path), dg.load_object(dg.bundled_object("mug")))
    supports = {frame.body().name(): (p, r) for frame, p, r in support_points(system)}
    points, radii = supports["left_jaw"]
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    expected = corners * [0.01, 0.005, 0.025] + [0, 0.005, 0.04]
    np.testing.assert_allclose(np.sort(points, axis=0), np.sort(expected, axis=0), atol=1e-9)
    np.testing.assert_array_equal(radii, 0.0)
    hand = dg.load_hand(dg.bundled_hand("three_finger_hand"))
    system = build_plant(hand, dg.load_object(dg.bundled_object("mug")))
    supports = {frame.body().name(): (p, r) for frame, p, r in support_points(system)}
    for finger in hand.fingers:
        points, radii = supports[finger.tip_body]
        hit = np.flatnonzero(np.linalg.norm(points - finger.sphere_center, axis=1) < 1e-9)
        assert np.any(np.isclose(radii[hit], finger.radius)), finger.name


def _lowest_support(ik, plane, q) -> float:
    """The lowest height (m) of the IK's support points (less their radii) above ``plane``
    at posture ``q``, by forward kinematics in a context of the test's own."""
    plant = ik.system.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    low = np.inf
    for frame, points, radii in ik._supports:
        X = frame.CalcPoseInWorld(context)
        height = (points @ X.rotation().matrix().T + X.translation()) @ plane[:3] - plane[3]
        low = min(low, float(np.min(height - radii)))
    return low


def test_a_first_ik_posture_above_the_table_is_kept_as_it_is(box, three_finger):
    """The table's active set after the IK's first program changes nothing when that posture
    is already clear of the table (the box's grasps, seeded on the palm test's free side)."""
    scene = resting_scene(box)
    ik = three_finger.inverse_kinematics(box, scene)
    plane = scene.in_object_frame().planes[0]
    fingers = three_finger.hand.select_fingers(3)
    for contact in [g.contact for g in three_finger.plan(box, 3, 2, scene=scene).grasps]:
        q_seed, assignment, targets = ik._seed(contact, fingers, contact.palm_direction, False)
        normals = contact.normals[assignment]
        q, _, message = ik._solve_program(fingers, targets, normals, q_seed, False)
        assert q is not None, message
        assert _lowest_support(ik, plane, q) >= ik.params.min_distance
        assert ik._above_table(fingers, targets, normals, q)[0] is q


def test_the_table_active_set_lifts_first_postures_out_of_the_table():
    """The Allegro on the YCB cup resting on the table: some of the first program's postures
    (no distance constraint) have links in the table; the active set lifts them to at least
    min_distance above it, and the second program, which failed from the postures in the
    table, succeeds from the lifted ones."""
    from conftest import shared_hand, ycb_object

    from drake_grasp.pipeline import ContactPlanner

    cup = ycb_object("065-a")
    planner = dg.GraspPlanner(shared_hand("allegro_right/allegro_rh.sdf"))
    scene = resting_scene(cup)
    ik = planner.inverse_kinematics(cup, scene)
    plane = scene.in_object_frame().planes[0]
    fingers = planner.hand.select_fingers(3)
    contacts = ContactPlanner(
        cup,
        planner.hand_parameters(3),
        planner.config.pipeline.replace(max_grasps_per_thumb_region=2),
        scene=scene.in_object_frame(),
    ).plan(3, seed=0, num_grasps=8)
    lifted, second_from_table, second_from_lifted = 0, 0, 0
    for contact in contacts.grasps:
        q_seed, assignment, targets = ik._seed(contact, fingers, contact.palm_direction, False)
        normals = contact.normals[assignment]
        q, _, _ = ik._solve_program(fingers, targets, normals, q_seed, False)
        if q is None or _lowest_support(ik, plane, q) >= ik.params.min_distance:
            continue
        above = ik._above_table(fingers, targets, normals, q)[0]
        if above is None:
            continue
        lifted += 1
        assert _lowest_support(ik, plane, above) >= ik.params.min_distance - 1e-4
        second_from_table += ik._solve_program(fingers, targets, normals, q, True)[0] is not None
        second_from_lifted += (
            ik._solve_program(fingers, targets, normals, above, True)[0] is not None
        )
    assert lifted >= 1
    assert second_from_lifted > second_from_table


def _flat_box_pinches_on_the_table(planner):
    """The IK of ``planner``'s hand on a flat box (5 x 7 x 3 cm) resting on the table, and the
    contact pipeline's first four two-finger candidates in that scene."""
    from drake_grasp.pipeline import ContactPlanner

    flat = dg.load_object(trimesh.creation.box((0.05, 0.07, 0.03)), name="flat box")
    scene = resting_scene(flat)
    ik = planner.inverse_kinematics(flat, scene)
    contacts = ContactPlanner(
        flat, planner.hand_parameters(2), planner.config.pipeline, scene=scene.in_object_frame()
    ).plan(2, seed=0, num_grasps=4)
    return ik, contacts


def _table_clearance(ik):
    """The hand's collision geometries, and a function of a posture q: the smallest signed
    distance (m) from any of them to the table box, measured with SceneGraph in a context of
    the test's own (not the IK's)."""
    system = ik.system
    plant, scene_graph = system.plant, system.scene_graph
    hand = [
        g
        for b in plant.GetBodyIndices(system.hand_instance)
        for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))
    ]
    table = system.scene_geometries[0]
    diagram_context = system.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(diagram_context)
    sg_context = scene_graph.GetMyContextFromRoot(diagram_context)

    def lowest(q):
        plant.SetPositions(plant_context, q)
        query = scene_graph.get_query_output_port().Eval(sg_context)
        return min(query.ComputeSignedDistancePairClosestPoints(g, table).distance for g in hand)

    return hand, lowest


def test_the_second_ik_program_keeps_every_link_above_the_table_by_support_points(three_finger):
    """The second program holds the exactly supported hand geometries above the table by
    their support points instead of SceneGraph's table pairs. Two-finger grasps of a flat box
    on the table start (the first program's postures) with links 2-4 cm in the table; the
    same program with the table left out keeps some there, and with the support points every
    solution keeps every link at least min_distance from the table, measured independently
    with SceneGraph (each hand geometry against the table box, in a context of the test's
    own)."""
    from drake_grasp.ik import exactly_supported_geometries

    ik, contacts = _flat_box_pinches_on_the_table(three_finger)
    hand, lowest = _table_clearance(ik)
    assert set(exactly_supported_geometries(ik.system)) == set(hand)  # boxes, capsules, spheres
    fingers = three_finger.hand.select_fingers(2)
    solved, left_in_table = 0, 0
    for contact in contacts.grasps:
        q_seed, assignment, targets = ik._seed(contact, fingers, contact.palm_direction, False)
        normals = contact.normals[assignment]
        q1 = ik._solve_program(fingers, targets, normals, q_seed, False)[0]
        assert q1 is not None
        above = ik._above_table(fingers, targets, normals, q1)[0]
        q1 = q1 if above is None else above
        ignored = ik._solve_program(
            fingers, targets, normals, q1, True, table_points=[], table_pairs=False
        )[0]
        left_in_table += ignored is not None and lowest(ignored) < 0
        q = ik._solve_clear_of_table(fingers, targets, normals, q1, False)[0]
        if q is not None:
            solved += 1
            assert lowest(q) >= ik.params.min_distance - 1e-4
    assert left_in_table >= 1
    assert solved >= 2


def test_ik_without_the_scene_is_the_same_ik_with_the_table_taken_out(three_finger):
    """``HandIK.solve(..., without_scene=True)`` (the planner's diagnosis of IK failures in a
    scene): on two-finger grasps of a flat box on the table, some of its postures put a link
    into the table, measured independently with SceneGraph; the scene's own solves never do,
    and a diagnosis leaves the IK as it was (the next ordinary solve keeps the table)."""

    ik, contacts = _flat_box_pinches_on_the_table(three_finger)
    _, lowest = _table_clearance(ik)
    in_table = 0
    for contact in contacts.grasps:
        free = ik.solve(contact, without_scene=True)
        in_table += free.success and lowest(free.q) < 0
        held = ik.solve(contact)
        if held.success:
            assert lowest(held.q) >= ik.params.min_distance - 1e-4
    assert in_table >= 1


def test_the_no_grasp_sentence_says_whether_the_scene_blocks_the_ik():
    """The sentence for the planner's scene diagnosis (:meth:`GraspPlanner._diagnose_scene`)
    names the scene only as far as the re-solves without it found postures."""
    from drake_grasp.planner import RefinementReport, _explain

    def sentence(checked, blocked):
        report = RefinementReport(
            candidates=5, refined=5, ik_failed=5, ik_failures=["candidate 0: no seed converged"]
        )
        report.scene_ik_checked, report.scene_ik_blocked = checked, blocked
        # The contacts' report is read only with no candidates; an object with exact normals.
        return _explain(report, None, 3, 3, friction=0.5, normal_error_deg=0.0)

    assert "The table or an obstacle is what blocks the first 3 IK failures" in sentence(3, 3)
    assert "blocks 1 of the first 3 IK failures" in sentence(3, 1)
    assert "The scene is not what blocks the first 3 IK failures" in sentence(3, 0)
    assert "table" not in sentence(0, 0)
