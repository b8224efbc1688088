"""The pick-and-lift verification (drake_grasp.simulate, mode="pick"; issue 13): a light sphere
picked from a table with a good three-finger grasp passes; the same grasp with every fingertip
1 cm off the surface finds no contact; a sphere 50 times too heavy slips in the lift; the
commanded motion, the default approach and the driven base have known answers."""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
import pytest
from conftest import SHARED, require, rotation_taking, sphere_mesh

import drake_grasp as dg
from drake_grasp import cli_verify, simulate
from drake_grasp.scene import Scene
from drake_grasp.simulate import VerificationParameters, verify_grasp

ALLEGRO = SHARED / "hands" / "allegro_right" / "allegro_rh.sdf"
RADIUS = 0.04
LIGHT = 0.05  # kg


def _top_down_scene(grasp: dg.RefinedGrasp, sphere: dg.GraspObject) -> Scene:
    """``sphere`` (centred at the object frame's origin) resting on the table z = 0, turned so
    that the grasp's palm approaches straight down (the hand comes from above, its fingers
    around the upper part), then a little more so that the facet of the sphere's polyhedron
    nearest to the bottom lies flat on the table: a polyhedral ball set on a vertex tips and
    rolls away."""
    down = np.array([0.0, 0.0, -1.0])
    R = rotation_taking(grasp.X_W_palm[:3, 2], down)
    normals = sphere.mesh.convex_hull.face_normals
    facet = normals[np.argmax(normals @ (R.T @ down))]
    R = rotation_taking(R @ facet, down) @ R
    X = np.eye(4)
    X[:3, :3] = R
    X[2, 3] = -float((sphere.mesh.vertices @ R.T)[:, 2].min())
    return Scene(X_WO=X, table_height=0.0)


@pytest.fixture(scope="module")
def allegro() -> dg.GraspPlanner:
    return dg.GraspPlanner(require(ALLEGRO))


@pytest.fixture(scope="module")
def light_sphere() -> dg.GraspObject:
    return dg.load_object(sphere_mesh(RADIUS), name="sphere", mass=LIGHT)


@pytest.fixture(scope="module")
def grasp(allegro, light_sphere) -> dg.RefinedGrasp:
    result = allegro.plan(light_sphere, n_fingers=3, num_grasps=1)
    assert result.grasps, result.refinement.message
    return result.best


@pytest.fixture(scope="module")
def picked(allegro, light_sphere, grasp) -> simulate.VerificationResult:
    return verify_grasp(
        allegro.hand, light_sphere, grasp, scene=_top_down_scene(grasp, light_sphere)
    )


def test_light_sphere_pick_passes(picked, grasp):
    v, r = picked, picked.pick
    assert v.mode == "pick" and v.passed and v.reason == "", v.summary()
    assert [d.direction for d in (v.settle, *v.directions)] == list(simulate.PICK_PHASES)
    assert all(d.passed for d in (v.settle, *v.directions))
    # Came up with the hand and stayed in it (relative to the palm) through the shake.
    assert r.lifted and r.failed_phase == ""
    assert r.lift_translation < 0.02 and r.lift_rotation_deg < 15
    assert r.shake_translation < 0.02 and r.shake_rotation_deg < 15
    assert r.shake_acceleration >= 2.0  # the "at least 2 m/s^2", measured
    # The planner's own pre-grasp and approach (it plans them also without a scene).
    assert len(grasp.pregrasp_joint_positions) and len(grasp.approach)
    assert r.pregrasp == "plan" and r.approach == "plan" and r.scene == "plan"
    assert not r.hand_touched_table
    # Recorded in the planned object frame: the grasp fingers all touch from the lift on, and
    # the object rises with the root by the lift height (independently of the report, from
    # the trajectories taken back to the world).
    lift = v.directions[2].trajectory
    assert lift.contacts.all()
    X_WO = r.X_WO

    def world_z(pose7: np.ndarray, point: np.ndarray) -> float:
        from pydrake.common.eigen_geometry import Quaternion
        from pydrake.math import RotationMatrix

        R = RotationMatrix(Quaternion(pose7[:4])).matrix()
        p_O0 = R @ point + pose7[4:]
        return float((X_WO[:3, :3] @ p_O0 + X_WO[:3, 3])[2])

    rise_object = world_z(lift.object_pose[-1], np.zeros(3)) - world_z(
        lift.object_pose[0], np.zeros(3)
    )
    rise_root = world_z(lift.root_pose[-1], np.zeros(3)) - world_z(lift.root_pose[0], np.zeros(3))
    assert rise_root == pytest.approx(0.10, abs=2e-3)
    assert rise_object == pytest.approx(rise_root, abs=0.02)
    # The approach ends at the grasp pose: the root's last approach sample is X_W_root.
    approach = v.directions[0].trajectory
    np.testing.assert_allclose(approach.root_pose[-1, 4:], grasp.X_W_root[:3, 3], atol=2e-3)
    # The approach and closing motion are reported (the aim is < 5 mm, 5 deg; not
    # asserted: a sphere rolls on a table).
    for x in (
        r.approach_translation,
        r.approach_rotation_deg,
        r.closing_translation,
        r.closing_rotation_deg,
    ):
        assert math.isfinite(x)


def test_a_grasp_without_pregrasp_and_approach_gets_the_defaults(allegro, light_sphere, grasp):
    """A plan written before issue 13 has no pre-grasp and no approach: the pick test opens
    the fingers along their contact normals and backs the root off along the palm axis, says
    so, and the good grasp is still picked."""
    older = dataclasses.replace(
        grasp, pregrasp_joint_positions=np.zeros(0), approach=np.zeros((0, 4, 4))
    )
    v = verify_grasp(allegro.hand, light_sphere, older, scene=_top_down_scene(grasp, light_sphere))
    assert v.passed, v.summary()
    assert v.pick.pregrasp == "default" and v.pick.approach == "default"
    # The default stand-off: the root starts 10 cm back along the palm's approach axis.
    start = v.directions[0].trajectory.root_pose[0, 4:]
    np.testing.assert_allclose(
        start, grasp.X_W_root[:3, 3] - 0.10 * grasp.X_W_palm[:3, 2], atol=2e-3
    )


def test_pick_result_json_round_trip(picked):
    back = simulate.verifications_from_json(simulate.verifications_to_json([picked]))[0]
    assert back.mode == "pick" and back.passed == picked.passed
    assert back.pick == dataclasses.replace(back.pick)  # a PickReport, not a dict
    np.testing.assert_array_equal(back.pick.X_WO, picked.pick.X_WO)
    assert back.pick.shake_acceleration == picked.pick.shake_acceleration
    for a, b in zip(back.directions, picked.directions, strict=True):
        np.testing.assert_array_equal(a.trajectory.root_pose, b.trajectory.root_pose)
        # The viewer's layout: the root's pose then the joints.
        assert a.hand_q.shape == (len(a.times), 7 + len(picked.joint_names))
    assert picked.verdict()["pick"]["lifted"] is True
    assert "disturbance" not in picked.verdict()


def test_fingers_one_cm_out_find_no_contact(allegro, grasp):
    """The same grasp on a sphere 1 cm smaller: every fingertip closes 1 cm short of the
    surface, nothing holds the object and it stays on the table."""
    smaller = dg.load_object(sphere_mesh(RADIUS - 0.01), name="sphere", mass=LIGHT)
    v = verify_grasp(allegro.hand, smaller, grasp, scene=_top_down_scene(grasp, smaller))
    assert not v.passed
    assert "no contact" in v.reason, v.summary()
    assert "never touched the object" in v.reason
    assert v.pick.failed_phase == "lift" and not v.pick.lifted
    assert "stayed on the table" in v.reason


def test_fifty_times_too_heavy_slips_in_the_lift(allegro, grasp):
    heavy = dg.load_object(sphere_mesh(RADIUS), name="sphere", mass=50 * LIGHT)
    v = verify_grasp(allegro.hand, heavy, grasp, scene=_top_down_scene(grasp, heavy))
    assert not v.passed
    assert v.pick.failed_phase == "lift", v.summary()
    assert v.reason.startswith("slipped during the lift"), v.reason
    approach, close, lift, _ = v.directions
    assert approach.passed and close.passed and not lift.passed
    # Why: the Allegro's joints cannot squeeze 2.5 kg hard enough, and the reason says so.
    assert v.squeeze_limit == "effort" and "capped the squeeze" in v.reason


def test_mode_defaults_to_pick_with_a_scene(allegro, light_sphere, grasp, tmp_path, capsys):
    assert simulate.resolve_mode(None, None) == "hold"
    scene = _top_down_scene(grasp, light_sphere)
    assert simulate.resolve_mode(None, scene) == "pick"
    assert simulate.resolve_mode("hold", scene) == "hold"
    with pytest.raises(dg.InvalidParameterError, match="mode"):
        simulate.resolve_mode("lift", None)
    # A plan with a scene is verified with the pick test, through the CLI too; --mode hold
    # still gives the six pushes.
    mesh = tmp_path / "sphere.obj"
    sphere_mesh(RADIUS).export(mesh)
    ball = dg.load_object(mesh, mass=LIGHT)
    result = allegro.plan(ball, n_fingers=3, num_grasps=1)
    result = dataclasses.replace(result, scene=_top_down_scene(result.best, ball))
    path = tmp_path / "plan.json"
    result.to_json(path)
    parser = argparse.ArgumentParser(prog="drake-grasp")
    cli_verify.add_verify_command(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["verify", str(path), "--no-progress"])
    status = args.handler(args)
    text = capsys.readouterr().out
    assert "verified: 1/1 grasps passed the pick test" in text, text
    assert status == 0
    args = parser.parse_args(["verify", str(path), "--no-progress", "--mode", "hold"])
    args.handler(args)
    assert "grasps passed the hold test" in capsys.readouterr().out


def test_pick_without_a_scene_rests_the_object_on_a_table(allegro, grasp):
    """``mode="pick"`` on a grasp planned in free space (no scene): the object's most stable
    resting pose on the table z = 0, said in the report (whatever the verdict). A coarse
    ball: trimesh's stable poses of the fine one take about 20 s."""
    short = VerificationParameters(
        settle_time=0.05,
        approach_speed=1.0,
        close_time=0.1,
        squeeze_time=0.1,
        lift_height=0.02,
        lift_speed=0.2,
        hold_time=0.0,
        shake_axes=(),
    )
    coarse = dg.load_object(sphere_mesh(RADIUS, subdivisions=2), name="ball", mass=LIGHT)
    v = verify_grasp(allegro.hand, coarse, grasp, short, mode="pick")
    assert v.mode == "pick" and v.pick.scene == "resting"
    assert [d.direction for d in v.directions] == ["approach", "close", "lift"]
    assert v.passed or v.reason


def test_default_approach_backs_off_along_the_palm_axis(grasp):
    waypoints = simulate.default_approach(grasp, standoff=0.10, step=0.005)
    assert waypoints.shape == (21, 4, 4)
    np.testing.assert_allclose(waypoints[-1], grasp.X_W_root)
    axis = grasp.X_W_palm[:3, 2]
    np.testing.assert_allclose(waypoints[0][:3, 3], grasp.X_W_root[:3, 3] - 0.10 * axis)
    steps = np.linalg.norm(np.diff(waypoints[:, :3, 3], axis=0), axis=1)
    assert np.all(steps <= 0.005 + 1e-12)
    np.testing.assert_allclose(
        waypoints[:, :3, :3], np.repeat(grasp.X_W_root[None, :3, :3], 21, axis=0)
    )


def test_commanded_motion_known_answers():
    """The schedule alone: lift by the lift height and stop, shake out and back with the
    peak acceleration, velocities the derivatives of the positions, fingers pre-grasp ->
    grasp -> squeeze."""
    p = VerificationParameters()
    path = np.zeros((3, 6))
    path[:, 0] = [-0.1, -0.05, 0.0]
    q_pre, q_grasp, q_squeeze = np.zeros(2), np.array([0.5, 0.4]), np.array([0.55, 0.45])
    m = simulate._PickMotion.make(path, q_pre, q_grasp, q_squeeze, p)
    names = [name for name, _, _ in m.phases]
    assert names == list(simulate.PICK_PHASES)
    a0, a1 = m.span("approach")
    assert a1 - a0 == pytest.approx(0.1 / p.approach_speed, abs=p.time_step)
    np.testing.assert_allclose(m.base(a0)[0], path[0])
    np.testing.assert_allclose(m.base(a1)[0], path[-1], atol=1e-12)
    l0, _ = m.span("lift")
    top = l0 + p.lift_height / p.lift_speed
    q, v = m.base(top)
    assert q[2] == pytest.approx(p.lift_height) and np.allclose(v, 0.0)
    s0, s1 = m.span("shake")
    assert s1 - s0 == pytest.approx(3 * p.shake_period)
    t = np.linspace(s0, s1, 3001)
    q = np.array([m.base(x)[0] for x in t])
    v = np.array([m.base(x)[1] for x in t])
    np.testing.assert_allclose(np.gradient(q[:, 0], t)[5:-5], v[5:-5, 0], atol=2e-3)
    acc = np.gradient(v, t, axis=0)
    for k in range(3):  # each axis in its own period, back where it started
        inside = (t > s0 + k * p.shake_period + 0.01) & (t < s0 + (k + 1) * p.shake_period - 0.01)
        assert np.abs(acc[inside, k]).max() == pytest.approx(p.shake_acceleration, rel=0.02)
        rest = p.lift_height if k == 2 else 0.0
        assert q[np.searchsorted(t, s0 + (k + 1) * p.shake_period), k] == pytest.approx(
            rest, abs=1e-4
        )
    np.testing.assert_allclose(q[t < s0 + 2 * p.shake_period, 2], p.lift_height, atol=1e-12)
    c0, c1 = m.span("close")
    np.testing.assert_allclose(m.fingers(c0)[0], q_pre)
    np.testing.assert_allclose(m.fingers(c0 + p.close_time)[0], q_grasp)
    np.testing.assert_allclose(m.fingers(c1)[0], q_squeeze)
    np.testing.assert_allclose(m.fingers(c1)[1], 0.0)


def test_driven_base_puts_the_root_where_its_coordinates_say(allegro, light_sphere):
    from drake_grasp.plant import DRIVEN_BASE_JOINTS, build_plant

    hand = allegro.hand
    X_ref = np.eye(4)
    X_ref[:3, :3] = rotation_taking(np.array([0.0, 0.0, 1.0]), np.array([0.6, 0.0, 0.8]))
    X_ref[:3, 3] = [0.1, -0.2, 0.3]
    system = build_plant(hand, light_sphere, time_step=0.002, object_free=True, driven_base=X_ref)
    plant = system.plant
    assert system.floating_base_position_start == -1
    joints = [
        plant.get_joint_actuator(i).joint()
        for i in plant.GetJointActuatorIndices(system.base_instance)
    ]
    assert [j.name() for j in joints] == list(DRIVEN_BASE_JOINTS)
    assert all(
        plant.get_joint_actuator(i).has_controller()
        for i in plant.GetJointActuatorIndices(system.base_instance)
    )
    context = plant.CreateDefaultContext()
    root = plant.GetBodyByName(hand.root_body, system.hand_instance)
    np.testing.assert_allclose(
        plant.EvalBodyPoseInWorld(context, root).GetAsMatrix4(), X_ref, atol=1e-12
    )
    target = X_ref.copy()
    target[:3, :3] = (
        rotation_taking(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.6, 0.8])) @ X_ref[:3, :3]
    )
    target[:3, 3] += [0.05, 0.02, -0.1]
    q = plant.GetPositions(context).copy()
    for joint, value in zip(joints, simulate._base_coordinates(X_ref, target), strict=True):
        q[joint.position_start()] = value
    plant.SetPositions(context, q)
    np.testing.assert_allclose(
        plant.EvalBodyPoseInWorld(context, root).GetAsMatrix4(), target, atol=1e-9
    )
    with pytest.raises(dg.InvalidParameterError, match="discrete"):
        build_plant(hand, light_sphere, driven_base=X_ref)


def test_pick_parameters():
    with pytest.raises(dg.InvalidParameterError, match="shake_axes"):
        VerificationParameters(shake_axes=("x", "w"))
    with pytest.raises(dg.InvalidParameterError, match="lift_speed"):
        VerificationParameters(lift_speed=0.0)
    with pytest.raises(dg.InvalidParameterError, match="hold_time"):
        VerificationParameters(hold_time=-1.0)
    p = VerificationParameters(shake_axes=("z",), lift_height=0.05)
    assert VerificationParameters.from_dict(p.to_dict()) == p
