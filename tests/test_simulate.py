"""Physics verification (drake_grasp.simulate) and the benchmark baselines
(drake_grasp.baselines): a held sphere passes, a slippery one slips, fingers off the object and
an empty hand fail, the report's fields, determinism, errors, the CLI pieces. The sphere cases
use the shipped four-finger hand (0.7 N m joints, like the Allegro's), so they run on a clone
alone; the YCB cases use the Allegro of ../shared."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import (
    ALLEGRO,
    MODELS,
    require,
    rotation_taking,
    sphere_mesh,
    ycb_object,
)

import drake_grasp as dg
from drake_grasp import baselines, cli_verify, simulate
from drake_grasp.errors import ResultFileError
from drake_grasp.simulate import (
    SimulationDivergedError,
    VerificationParameters,
    VerificationResult,
    verify_grasp,
)


@pytest.fixture(scope="module")
def planner() -> dg.GraspPlanner:
    return dg.GraspPlanner(MODELS / "four_finger_hand.sdf")


@pytest.fixture(scope="module")
def allegro() -> dg.GraspPlanner:
    return dg.GraspPlanner(require(ALLEGRO))


@pytest.fixture(scope="module")
def sphere() -> dg.GraspObject:
    return dg.load_object(sphere_mesh(0.04), name="sphere")


@pytest.fixture(scope="module")
def sphere_plan(planner, sphere) -> dg.PlanResult:
    result = planner.plan(sphere, n_fingers=3, num_grasps=1)
    assert result.grasps, result.refinement.message
    return result


@pytest.fixture(scope="module")
def held(planner, sphere, sphere_plan) -> VerificationResult:
    return verify_grasp(planner.hand, sphere, sphere_plan.best)


def test_sphere_held_by_three_fingers_passes(held, sphere_plan):
    assert held.passed, held.summary()
    assert held.reason == ""
    assert [d.direction for d in held.directions] == ["+x", "-x", "+y", "-y", "+z", "-z"]
    mg = 9.81 * sphere_plan.object_info["mass"]
    for d in held.directions:
        assert d.passed and d.translation < 0.02 and d.rotation_deg < 15
        assert not d.lost_contact and not d.no_contact
        # Gravity turned to each axis: the net force is k m g along d, the push is that
        # minus gravity (so -z pushes nothing and +z pulls 2 m g up).
        d_unit = np.asarray(simulate.DIRECTIONS[d.direction])
        np.testing.assert_allclose(d.net_force, held.force_magnitude * d_unit)
        np.testing.assert_allclose(d.force, d.net_force + np.array([0.0, 0.0, mg]), atol=1e-12)
    # k = 1: the disturbance is the object's weight.
    assert held.force_magnitude == pytest.approx(mg)
    assert held.disturbance == simulate.DISTURBANCE_CONVENTION
    assert "gravity turned to each axis" in held.verdict()["disturbance"]
    assert held.initial_penetration < 1e-3
    assert held.contact_model == "point"  # no hydroelastic properties: point contact
    assert held.fingers == sphere_plan.best.fingers


def test_squeeze_is_balanced_and_capped_by_the_effort_limits(planner, sphere, sphere_plan, held):
    grasp = sphere_plan.best
    f = held.squeeze_forces
    assert f.shape == (3, 3) and held.squeeze_limit == ""
    # Zero net force and torque on the sphere: the squeeze alone does not push it.
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-4 * np.abs(f).max())
    torque = np.cross(grasp.contact_points - sphere.com, f).sum(axis=0)
    np.testing.assert_allclose(torque, 0.0, atol=1e-4 * np.abs(f).max())
    normal = -np.sum(f * grasp.contact_normals, axis=1)
    assert normal.mean() == pytest.approx(held.squeeze_force, rel=1e-6)
    # Asked for 3 (1 + k) m g / (0.5 n) per finger: a light sphere gets it ...
    assert held.squeeze_force == pytest.approx(3 * 2 * 9.81 * sphere.mass / (0.5 * 3), rel=1e-6)
    # ... a 3 kg one does not: the hand's 0.7 N m joints cap the squeeze, and say so.
    heavy = dg.load_object(sphere_mesh(0.04), name="sphere", mass=3.0)
    v = verify_grasp(planner.hand, heavy, grasp, VerificationParameters(directions=("-z",)))
    assert v.squeeze_limit == "effort"
    assert v.squeeze_force < 3 * 2 * 9.81 * 3.0 / (0.5 * 3)
    assert not v.passed and "capped the squeeze" in v.reason, v.reason
    # ... and a 5 g one is squeezed harder than it asks for, in balance, so that every finger
    # is commanded at least min_squeeze_travel past its contact (its force would otherwise be
    # lost within the IK's contact tolerance).
    light = dg.load_object(sphere_mesh(0.04), name="sphere", mass=0.005)
    wanted = 3 * 2 * 9.81 * 0.005 / (0.5 * 3)
    v = verify_grasp(planner.hand, light, grasp, VerificationParameters(directions=("-z",)))
    assert v.squeeze_force > 2 * wanted and v.squeeze_limit == ""
    np.testing.assert_allclose(
        v.squeeze_forces.sum(axis=0), 0.0, atol=1e-4 * np.abs(v.squeeze_forces).max()
    )
    exact = verify_grasp(
        planner.hand,
        light,
        grasp,
        VerificationParameters(
            directions=("-z",), min_squeeze_travel=1e-9, squeeze_covers_design_loads=False
        ),
    )
    assert exact.squeeze_force == pytest.approx(wanted, rel=1e-6)
    # By default the squeeze also covers the normal forces the planner's contact-force
    # program needs for its design loads (planned here for the heavier sphere).
    covered = verify_grasp(
        planner.hand,
        light,
        grasp,
        VerificationParameters(directions=("-z",), min_squeeze_travel=1e-9),
    )
    assert covered.squeeze_force == pytest.approx(
        max(wanted, float(np.mean(grasp.finger_max_normal_force))), rel=1e-6
    )
    assert covered.squeeze_force > wanted


def test_two_finger_pinch_needs_the_hydroelastic_patch_to_resist_torsion(allegro):
    """A two-finger pinch of the apple with its CoG 2 mm off the pinch axis (sideways, level):
    with point contacts nothing resists the turn about the pinch axis and the apple spins; the
    compliant fingertips' pressure patches (the soft-finger model the planner assumes) hold it
    in every direction. (The planner puts its pinch axes within 0.4 mm of the CoG, where point
    contacts hold too, so the CoG is moved for the test: a known offset, not a planned one.)"""
    apple = ycb_object("013")
    grasp = allegro.plan(apple, n_fingers=2, num_grasps=1, seed=0).best
    p = grasp.contact.points
    axis = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    side = np.cross(axis, [0.0, 0.0, 1.0])
    com = apple.com + 0.002 * side / np.linalg.norm(side)
    off = dg.load_object(apple.mesh, name="apple", mass=apple.mass, com=com)
    point = verify_grasp(allegro.hand, off, grasp, VerificationParameters(contact="point"))
    patch = verify_grasp(allegro.hand, off, grasp)  # "auto": hydroelastic for n = 2
    assert point.contact_model == "point"
    assert not point.passed and "turned" in point.reason, point.summary()
    assert patch.passed, patch.summary()
    assert "hydroelastic" in patch.contact_model


def test_com_override_reaches_the_simulated_body(planner, tmp_path):
    """A plan made with a CoG override is verified with that CoG (and the plan's mass), also
    when the object is reloaded from the plan's JSON; the simulated free body carries it."""
    mesh_path = tmp_path / "ball.obj"
    sphere_mesh(0.04).export(mesh_path)
    com = np.array([0.01, 0.0, -0.005])
    obj = dg.load_object(mesh_path, com=com, mass=0.2)
    result = planner.plan(obj, n_fingers=3, num_grasps=1)
    assert result.grasps, result.refinement.message
    plan_path = tmp_path / "plan.json"
    result.to_json(plan_path)
    hand, again = simulate.hand_and_object_for(dg.PlanResult.load(plan_path))
    np.testing.assert_allclose(again.com, com)
    assert again.mass == pytest.approx(0.2) and again.com_is_override
    params = VerificationParameters(directions=("-z",))
    v = verify_grasp(hand, again, result.best, params)
    system = simulate._system(hand, again, params, v.friction, "point")
    np.testing.assert_allclose(system.object_body.default_com(), com)
    assert system.object_body.default_mass() == pytest.approx(0.2)


def test_auto_contact_is_hydroelastic_for_pinches_only():
    auto = VerificationParameters()
    assert auto.contact == "auto"
    assert simulate.contact_for(auto, 2) == "hydroelastic"
    assert [simulate.contact_for(auto, n) for n in (3, 4, 5)] == ["point"] * 3
    for model in ("point", "hydroelastic"):
        assert simulate.contact_for(VerificationParameters(contact=model), 2) == model
    with pytest.raises(dg.InvalidParameterError, match="contact"):
        VerificationParameters(contact="soft")


def test_trajectories_and_json_round_trip(held):
    rate = held.params["record_rate"]
    for d in (held.settle, *held.directions):
        t = d.trajectory
        assert t.object_pose.shape == (len(t.times), 7)
        assert t.hand_joints.shape == (len(t.times), len(held.joint_names))
        assert t.contacts.shape == (len(t.times), len(held.fingers))
        assert np.allclose(np.diff(t.times), 1.0 / rate, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(t.object_pose[:, :4], axis=1), 1, atol=1e-9)
    np.testing.assert_allclose(
        held.settle.trajectory.object_pose[0], [1, 0, 0, 0, 0, 0, 0], atol=1e-12
    )
    # The viewer's duck-typed names.
    d = held.directions[0]
    assert d.times is d.trajectory.times and d.object_poses.shape[1] == 7
    assert d.hand_q.shape == d.trajectory.hand_joints.shape
    back = simulate.verifications_from_json(simulate.verifications_to_json([held]))[0]
    assert back.passed == held.passed and back.reason == held.reason
    for a, b in zip(back.directions, held.directions, strict=True):
        assert a.translation == b.translation and a.lost_contact == b.lost_contact
        np.testing.assert_array_equal(a.trajectory.object_pose, b.trajectory.object_pose)
        np.testing.assert_array_equal(a.trajectory.contacts, b.trajectory.contacts)
    np.testing.assert_array_equal(back.X_W_root, held.X_W_root)


def test_verifications_load_a_file_and_from_json_parses_text(held, tmp_path):
    """load_verifications reads a file only, verifications_from_json text only: JSON text
    given as a path is a clear error, not a file-not-found about a strange path."""
    path = tmp_path / "v.json"
    text = simulate.verifications_to_json([held], path)
    assert [v.reason for v in simulate.load_verifications(path)] == [held.reason]
    assert [v.reason for v in simulate.load_verifications(str(path))] == [held.reason]
    assert [v.reason for v in simulate.verifications_from_json(text)] == [held.reason]
    with pytest.raises(
        ResultFileError,
        match="looks like JSON text; use "
        r"verifications_from_json\(text\)",
    ):
        simulate.load_verifications(text)
    with pytest.raises(ResultFileError, match="not valid JSON"):
        simulate.verifications_from_json(str(path))
    with pytest.raises(ResultFileError, match="file not found"):
        simulate.load_verifications(tmp_path / "none.json")


def test_deterministic(planner, sphere, sphere_plan, held):
    # Through verify_result with a planner and a grasp list: the same simulation.
    (again,) = simulate.verify_result(planner, obj=sphere, grasps=[sphere_plan.best])
    for a, b in zip(again.directions, held.directions, strict=True):
        np.testing.assert_array_equal(a.trajectory.object_pose, b.trajectory.object_pose)


def _rotated(grasp, R: np.ndarray):
    """``grasp`` turned by the rotation ``R`` about the object frame's origin (a symmetry of a
    sphere centred there: the same grasp with gravity pointing elsewhere on the object)."""
    T = np.eye(4)
    T[:3, :3] = R
    return dataclasses.replace(
        grasp,
        X_W_root=T @ grasp.X_W_root,
        X_W_palm=T @ grasp.X_W_palm,
        contact_points=grasp.contact_points @ R.T,
        contact_normals=grasp.contact_normals @ R.T,
        sphere_centers=grasp.sphere_centers @ R.T,
        forces=grasp.forces @ R.T,
    )


def test_plus_z_loads_the_grasp_gravity_turned_to_each_axis(allegro, sphere):
    """Issue 13: a slippery grasp (friction 0.01, no squeeze: the fingers hold their posture)
    turned so that gravity points into its fingertips' cradle (along the sum of the outward
    contact normals) is held by the contact normals alone: it settles and passes -z (gravity
    alone). The +z case must load it: its net force is m g up, which nothing holds, so it
    slips. With the push-only convention (before issue 13) the +z push cancelled gravity and
    this case passed."""
    grasp = allegro.plan(sphere, n_fingers=3, num_grasps=1).best  # measured on this hand
    down = grasp.contact_normals.sum(axis=0)
    cradle = _rotated(
        grasp, rotation_taking(down / np.linalg.norm(down), np.array([0.0, 0.0, -1.0]))
    )
    v = verify_grasp(
        allegro.hand,
        sphere,
        cradle,
        VerificationParameters(friction=0.01, squeeze_force=0.0, directions=("-z", "+z")),
    )
    minus, plus = v.directions
    assert v.settle.passed, v.summary()  # held under gravity, friction 0.01
    assert minus.passed, v.summary()  # -z is gravity alone
    assert not plus.passed and "slipped along +z" in plus.reason, v.summary()
    assert plus.translation > 0.02
    mg = 9.81 * sphere.mass
    np.testing.assert_allclose(plus.net_force, [0.0, 0.0, mg])
    np.testing.assert_allclose(plus.force, [0.0, 0.0, 2.0 * mg])
    np.testing.assert_allclose(minus.force, 0.0, atol=1e-12)


def test_low_friction_slips(planner, sphere, sphere_plan):
    slippery = verify_grasp(
        planner.hand, sphere, sphere_plan.best, VerificationParameters(friction=0.05)
    )
    assert not slippery.passed
    assert slippery.friction == 0.05
    assert "slipped" in slippery.reason, slippery.summary()
    assert any(
        not d.passed and "slipped" in d.reason for d in (slippery.settle, *slippery.directions)
    )


def test_fingers_off_the_object_lose_contact(planner, sphere_plan):
    # The same grasp on a sphere 1 cm smaller: every fingertip is 1 cm off the surface.
    smaller = dg.load_object(sphere_mesh(0.03), name="smaller_sphere")
    off = verify_grasp(planner.hand, smaller, sphere_plan.best)
    assert not off.passed
    assert "contact" in off.reason, off.summary()
    assert set(off.settle.no_contact) | set(off.settle.lost_contact) == set(off.fingers)
    assert not any(d.passed for d in off.directions)


def test_empty_hand_drops_the_object_in_every_direction(planner, sphere, sphere_plan):
    grasp = sphere_plan.best
    X = grasp.X_W_root.copy()
    X[:3, 3] += 0.3 * X[:3, 3] / np.linalg.norm(X[:3, 3])  # the hand 30 cm further out
    empty = verify_grasp(planner.hand, sphere, dataclasses.replace(grasp, X_W_root=X))
    assert not empty.passed
    assert not empty.settle.passed and "slipped while settling" in empty.settle.reason
    assert all(not d.passed for d in empty.directions)
    assert empty.contact_model == "none"
    assert set(empty.settle.no_contact) == set(grasp.fingers)


def test_divergence_and_time_cap_are_reported(planner, sphere, sphere_plan):
    with pytest.raises(SimulationDivergedError, match="diverged during settle"):
        verify_grasp(
            planner.hand,
            sphere,
            sphere_plan.best,
            VerificationParameters(max_speed=1e-9, settle_time=0.02),
        )
    capped = verify_grasp(
        planner.hand, sphere, sphere_plan.best, VerificationParameters(wall_time_limit=1e-6)
    )
    assert capped.timed_out and not capped.passed
    assert all("time cap" in d.reason for d in capped.directions)


def test_parameters():
    with pytest.raises(dg.InvalidParameterError):
        VerificationParameters(time_step=0)
    with pytest.raises(dg.InvalidParameterError):
        VerificationParameters(directions=("up",))
    with pytest.raises(dg.InvalidParameterError):
        VerificationParameters(ramp_time=1.0, disturb_time=0.5)
    bench = VerificationParameters.dexgraspbench()
    assert bench.force_magnitude(0.2) == pytest.approx(2.0)  # 10 x mass
    assert bench.max_translation == 0.10 and not bench.gravity
    assert math.isinf(bench.max_rotation_deg)
    assert VerificationParameters().force_magnitude(0.2) == pytest.approx(0.2 * 9.81)
    p = VerificationParameters(force_factor=2.0, directions=("-z",))
    assert VerificationParameters.from_dict(json.loads(json.dumps(p.to_dict()))) == p


def test_verify_command(planner, tmp_path, capsys):
    """``drake-grasp verify PLAN.json`` through the real command line (cli.main)."""
    from drake_grasp import cli

    mesh_path = tmp_path / "sphere.obj"
    sphere_mesh(0.04).export(mesh_path)
    result = planner.plan(dg.load_object(mesh_path), n_fingers=3, num_grasps=1)
    assert result.grasps, result.refinement.message
    plan_path = tmp_path / "plan.json"
    result.to_json(plan_path)
    out = tmp_path / "verify.json"
    status = cli.main(
        ["verify", str(plan_path), "--grasp", "0", "--no-progress", "--verify-out", str(out)]
    )
    text = capsys.readouterr().out
    assert "verified: 1/1 grasps passed" in text, text
    assert status == cli.ExitStatus.OK
    assert simulate.load_verifications(out)[0].passed
    # A moved object file is reported clearly: bad input, one line naming the option to use.
    mesh_path.unlink()
    assert cli.main(["verify", str(plan_path), "--no-progress"]) == cli.ExitStatus.BAD_INPUT
    assert "--object" in capsys.readouterr().err


def test_plan_verify_html_end_to_end(tmp_path, capsys):
    """``drake-grasp plan MUG --verify --html PAGE``: plans on the table (the default), picks
    each grasp up (the default test with a scene), and the page carries the recorded physics
    motion (its phase labels)."""
    from drake_grasp import cli

    page = tmp_path / "mug.html"
    status = cli.main(
        [
            "plan",
            str(dg.bundled_object("mug")),
            "--fingers",
            "3",
            "--grasps",
            "1",
            "--verify",
            "--html",
            str(page),
            "--no-progress",
        ]
    )
    text = capsys.readouterr().out
    assert "verified: 1/1 grasps passed the pick test" in text, text
    assert status == 0
    html = page.read_text()
    assert "pick: approach" in html and "pick: shake" in html


def test_verify_options_fit_the_plan_command():
    """``plan --verify`` takes the verification options without clashing with plan's: the
    command line's own parser, as ``drake-grasp`` builds it (nothing added here)."""
    from drake_grasp import cli

    parser = cli._build_parser()
    args = parser.parse_args(
        [
            "plan",
            "x.obj",
            "-k",
            "2",
            "--verify",
            "--time-step",
            "0.001",
            "--dexgraspbench",
            "--verify-out",
            "v.json",
        ]
    )
    assert args.command == "plan" and args.grasps == 2 and args.verify
    assert args.verify_out is not None and args.verify_out.name == "v.json"
    params = cli_verify.parameters_from_args(args)
    assert params.time_step == 0.001 and params.force_mode == "mass"
    assert not parser.parse_args(["plan", "x.obj"]).verify


def test_baseline_candidates(planner, sphere):
    random = baselines.random_pose_candidates(planner, sphere, 3, 5, seed=1)
    again = baselines.random_pose_candidates(planner, sphere, 3, 5, seed=1)
    assert len(random) == 5
    for a, b in zip(random, again, strict=True):
        np.testing.assert_array_equal(a.points, b.points)
        assert a.points.shape == (3, 3)
        np.testing.assert_allclose(np.linalg.norm(a.points, axis=1), 0.04, atol=1e-3)
    pairs = baselines.antipodal_candidates(planner, sphere, 5, seed=0)
    assert pairs
    cone = math.cos(math.atan(planner.config.pipeline.friction))
    for c in pairs:
        axis = (c.points[1] - c.points[0]) / np.linalg.norm(c.points[1] - c.points[0])
        assert -c.normals[0] @ axis >= cone - 1e-9 and c.normals[1] @ axis >= cone - 1e-9
        assert abs(c.palm_direction @ axis) < 1e-9
    refined = baselines.refine_candidates(planner, sphere, pairs, 2, 1, method="antipodal")
    assert refined.grasps and refined.grasps[0].n_fingers == 2
    assert "antipodal" in refined.contact_report.message


def test_surface_approach_candidates_face_the_object_from_outside(sphere):
    planner = dg.GraspPlanner(dg.bundled_hand("three_finger_hand"))
    sets = baselines.surface_approach_candidates(planner, sphere, 3, 6, seed=2, max_tilt_deg=0.0)
    again = baselines.surface_approach_candidates(planner, sphere, 3, 6, seed=2, max_tilt_deg=0.0)
    assert len(sets) == 6
    for a, b in zip(sets, again, strict=True):
        np.testing.assert_array_equal(a.points, b.points)  # deterministic in the seed
        assert a.points.shape == (3, 3) and a.fingers[0] == "thumb"
        # on the surface, with outward normals
        np.testing.assert_allclose(np.linalg.norm(a.points, axis=1), 0.04, atol=1e-3)
        assert np.all(np.einsum("ij,ij->i", a.normals, a.points) > 0)
        # no tilt on a sphere: the palm direction is the radial hull normal at q, and the
        # fingertips' centroid sits on that side of the centre
        d = a.palm_direction
        assert abs(np.linalg.norm(d) - 1.0) < 1e-9
        assert a.points.mean(axis=0) @ d > 0
    with pytest.raises(dg.InvalidParameterError):
        baselines.surface_approach_candidates(planner, sphere, 3, 0)


@pytest.mark.slow
def test_sphere_held_by_four_fingers_and_slips_when_slippery(planner, sphere):
    result = planner.plan(sphere, n_fingers=4, num_grasps=2)
    assert result.grasps, result.refinement.message
    verified = simulate.verify_result(result, planner.hand, sphere)
    assert all(v.passed for v in verified), [v.summary() for v in verified]
    slippery = simulate.verify_result(
        result, planner.hand, sphere, VerificationParameters(friction=0.05)
    )
    assert not any(v.passed for v in slippery)
    assert all("slipped" in v.reason for v in slippery)


@pytest.mark.slow
@pytest.mark.parametrize("prefix", ["013", "054", "061", "005"])
def test_ycb_grasps_pass(allegro, prefix):
    """At least one grasp holds, and every verdict explains a failure and only a failure.
    (Measured with the Allegro, n = 4: all three returned grasps pass on each object.)"""
    obj = ycb_object(prefix)
    result = allegro.plan(obj, n_fingers=4, num_grasps=3)
    verified = simulate.verify_result(result, allegro.hand, obj)
    assert any(v.passed for v in verified), [v.summary() for v in verified]
    for v in verified:  # a failure says why; a pass has nothing to explain
        assert bool(v.reason) != v.passed, v.summary()


@pytest.mark.slow
def test_ycb_initial_penetration_within_1mm(allegro):
    obj = ycb_object("013")
    result = allegro.plan(obj, n_fingers=4, num_grasps=3)
    verified = simulate.verify_result(result, allegro.hand, obj)
    assert all(v.initial_penetration <= 1e-3 for v in verified), [
        v.initial_penetration for v in verified
    ]


@pytest.mark.slow
def test_dexgraspbench_mode(planner, sphere, sphere_plan):
    v = verify_grasp(planner.hand, sphere, sphere_plan.best, VerificationParameters.dexgraspbench())
    assert v.passed, v.summary()
    assert v.force_magnitude == pytest.approx(10 * sphere.mass)


@pytest.mark.slow
def test_human_hand_five_fingers():
    """Five fingers on a ball of the YCB softball's size and mass (9.6 cm, 191 g): the shipped
    human hand finds the two grasps asked for and both hold (measured, as on the scan 054)."""
    planner = dg.GraspPlanner(MODELS / "human_hand.sdf")
    ball = dg.load_object(sphere_mesh(0.048), name="softball", mass=0.191)
    result = planner.plan(ball, n_fingers=5, num_grasps=2)
    assert len(result.grasps) == 2, result.refinement.message
    assert all(g.n_fingers == 5 for g in result.grasps)
    verified = simulate.verify_result(result, planner.hand, ball)
    assert all(v.passed for v in verified), [v.summary() for v in verified]
    assert all(v.contact_model == "point" for v in verified)


# The squeeze the servos command: a pure function with known answers (one joint per finger,
# fingertip moving along x with unit lever, two fingers pressing against each other).
def _pinch_jacobians() -> np.ndarray:
    jacobians = np.zeros((2, 3, 2))
    jacobians[0, 0, 0] = 1.0  # finger 0's joint moves its tip along +x (1 m/rad)
    jacobians[1, 0, 1] = -1.0  # finger 1's joint moves its tip along -x
    return jacobians


def test_squeeze_command_as_wanted_when_within_every_limit():
    from drake_grasp.simulate import squeeze_command

    forces = np.array([[2.0, 0, 0], [-2.0, 0, 0]])  # 2 N each, in balance
    command = squeeze_command(
        _pinch_jacobians(),
        forces,
        kp=np.array([500.0, 500.0]),
        effort=np.array([10.0, 10.0]),
        params=VerificationParameters(),
    )
    assert command.limit == "" and command.scale == pytest.approx(1.0)
    np.testing.assert_allclose(command.joint_offsets, [2.0 / 500, 2.0 / 500])  # tau / Kp
    np.testing.assert_allclose(command.forces, forces)


def test_squeeze_command_raised_to_the_minimum_travel_then_capped_by_effort():
    from drake_grasp.simulate import squeeze_command

    params = VerificationParameters()  # min travel 1 mm, 90 % of effort, max travel 2 cm
    forces = np.array([[0.1, 0, 0], [-0.1, 0, 0]])
    stiff = squeeze_command(
        _pinch_jacobians(), forces, np.array([1000.0, 1000.0]), np.array([10.0, 10.0]), params
    )
    # 0.1 N / 1000 N/m = 0.1 mm of travel: raised ten times, to 1 mm
    assert stiff.limit == "" and stiff.scale == pytest.approx(10.0)
    np.testing.assert_allclose(np.abs(stiff.joint_offsets), [1e-3, 1e-3])
    weak = squeeze_command(
        _pinch_jacobians(), forces, np.array([1000.0, 1000.0]), np.array([0.5, 0.5]), params
    )
    # the raise would need 1 N m of a 0.5 N m joint: capped at 90 % of it, 0.45 N
    assert weak.limit == "effort"
    np.testing.assert_allclose(np.abs(weak.forces[:, 0]), [0.45, 0.45])


def test_squeeze_command_capped_by_travel_on_a_soft_servo():
    from drake_grasp.simulate import squeeze_command

    forces = np.array([[5.0, 0, 0], [-5.0, 0, 0]])
    command = squeeze_command(
        _pinch_jacobians(),
        forces,
        np.array([50.0, 50.0]),
        np.array([100.0, 100.0]),
        VerificationParameters(),
    )
    # 5 N / 50 N/m = 10 cm of travel > 2 cm: scaled to 2 cm, i.e. 1 N
    assert command.limit == "travel" and command.scale == pytest.approx(0.2)
    np.testing.assert_allclose(np.abs(command.joint_offsets), [0.02, 0.02])


def test_squeeze_target_by_hand():
    from types import SimpleNamespace

    obj = SimpleNamespace(mass=0.2)
    grasp = SimpleNamespace(finger_max_normal_force=[20.0, 30.0, 40.0])
    target = simulate._squeeze_target
    assert target(obj, grasp, VerificationParameters(squeeze_force=4), 3) == 4.0
    # safety (k + 1) m g / (design_friction n) = 3 * 2 * 0.2 * 9.81 / (0.5 * 3)
    formula = 3 * 2 * 0.2 * simulate.GRAVITY / (0.5 * 3)
    alone = VerificationParameters(squeeze_covers_design_loads=False)
    assert target(obj, grasp, alone, 3) == pytest.approx(formula)
    assert target(obj, grasp, VerificationParameters(), 3) == pytest.approx(30.0)  # the loads'
    no_gravity = dataclasses.replace(alone, gravity=False)
    assert target(obj, grasp, no_gravity, 3) == pytest.approx(formula / 2)  # the push alone


def test_contacts_in_world_with_the_object_turned_and_moved():
    from types import SimpleNamespace

    X_WO = np.eye(4)
    X_WO[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 degrees about z
    X_WO[:3, 3] = [1.0, 0.0, 0.5]
    grasp = SimpleNamespace(
        contact_points=[[0.1, 0, 0], [0, 0, 0.2]], contact_normals=[[1, 0, 0], [0, 0, -1]]
    )
    contacts = simulate._contacts_in_world(X_WO, grasp, SimpleNamespace(com=[0, 0.1, 0]), 2)
    np.testing.assert_allclose(contacts.points, [[1.0, 0.1, 0.5], [1.0, 0.0, 0.7]], atol=1e-15)
    np.testing.assert_allclose(contacts.normals, [[0, 1, 0], [0, 0, -1]], atol=1e-15)
    np.testing.assert_allclose(contacts.com, [0.9, 0.0, 0.5], atol=1e-15)
    np.testing.assert_array_equal(contacts.forces, np.zeros((2, 3)))  # the grasp has none
    grasp.forces = [[0, 0, 1.0], [2.0, 0, 0]]
    contacts = simulate._contacts_in_world(X_WO, grasp, SimpleNamespace(com=[0, 0, 0]), 2)
    np.testing.assert_allclose(contacts.forces, [[0, 0, 1.0], [0, 2.0, 0]], atol=1e-15)


def test_actuator_jacobian_through_the_couplings_and_the_chain():
    # Hand joints a, b, c; b follows a (b = 2 a), so the independent joints are a and c. The
    # finger's chain is a and b: c does not move it. Actuators: a's, one of no independent
    # joint, c's.
    J_hand = np.array([[1.0, 2, 3], [4, 5, 6], [7, 8, 9]])
    B = np.array([[1.0, 0], [2, 0], [0, 1]])
    J = simulate._actuator_jacobian(J_hand, np.array([True, True, False]), B, [0, None, 1])
    np.testing.assert_array_equal(J, [[5, 0, 0], [14, 0, 0], [23, 0, 0]])  # a: J_a + 2 J_b
    assert simulate._actuator_jacobian(J_hand, np.ones(3, bool), B, []).shape == (3, 0)


def test_compliant_fingertips_press_with_the_commanded_squeeze():
    """With hydroelastic fingertips the pads deform before they carry force: the squeeze
    command covers that deformation (:func:`drake_grasp.plant.compliant_contact_depth`), so the
    simulated normal force of each pinching fingertip reaches the commanded squeeze instead of
    the small part of it a rigid-contact command gives (about 10 % for the shipped pinch's
    1 MPa spheres). Gravity off: the sphere stays between the pads."""
    from pydrake.systems.analysis import Simulator

    hand = dg.load_hand(MODELS / "two_finger_pinch.sdf")
    ball = dg.load_object(sphere_mesh(0.03), name="ball")
    grasp = dg.GraspPlanner(hand).plan(ball, n_fingers=2, num_grasps=1, seed=0).best
    params = VerificationParameters(contact="hydroelastic", gravity=False)
    system = simulate._system(hand, ball, params, 0.5, "hydroelastic")
    run = simulate._Run(system, ball, grasp, params)
    assert np.all(run.pad_depths > 0.3e-3), run.pad_depths
    Simulator(system.diagram, run.context).AdvanceTo(0.2)
    contacts = system.plant.get_contact_results_output_port().Eval(run.plant_context)
    normals = np.asarray(grasp.contact_normals, float)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    commanded = -np.sum(run.squeeze_forces * normals, axis=1)
    pressed = np.zeros(len(commanded))
    object_body = system.object_body.index()
    for k in range(contacts.num_hydroelastic_contacts()):
        info = contacts.hydroelastic_contact_info(k)
        surface = info.contact_surface()
        inspector = system.scene_graph.model_inspector()
        bodies = {
            system.plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index()
            for g in (surface.id_M(), surface.id_N())
        }
        if object_body not in bodies:
            continue
        force = info.F_Ac_W().translational()
        # The force on the object pushes it along -normal at the finger that presses there.
        centroid = surface.centroid()
        i = int(np.argmin(np.linalg.norm(np.asarray(grasp.contact_points) - centroid, axis=1)))
        pressed[i] += abs(float(force @ normals[i]))
    assert pressed == pytest.approx(commanded, rel=0.35), (pressed, commanded)


@pytest.mark.slow
def test_compliant_squeeze_on_an_open_scan_does_not_crash():
    """The squeeze's compliant-depth step must not run point queries on the true mesh: on the
    soup can's open scan Drake raises "FeatureNormalSet: Cannot compute..." for them, and every
    two-finger verification of it failed with that error (a regression of the first version)."""
    hand = dg.load_hand(MODELS / "two_finger_pinch.sdf")
    can = ycb_object("005")
    result = dg.GraspPlanner(hand).plan(can, n_fingers=2, num_grasps=2, seed=0)
    assert result.grasps, result.refinement.message
    verdicts = simulate.verify_result(result, hand, can)
    assert not [v.reason for v in verdicts if "simulation failed" in v.reason]
    assert any(v.passed for v in verdicts), [v.summary() for v in verdicts]


def test_a_phase_not_simulated_fails_with_its_reason_and_no_motion():
    """The one constructor of a phase that did not run (time cap, crash, rejected start)."""
    phase = simulate.DirectionResult.not_simulated(
        "+x", "time cap: +x not simulated", 16, 4, force=[1.0, 0, 0], penetration=0.002
    )
    assert not phase.passed and phase.reason == "time cap: +x not simulated"
    assert math.isnan(phase.translation) and math.isnan(phase.rotation_deg)
    assert phase.initial_penetration == phase.max_penetration == 0.002
    assert phase.trajectory.hand_joints.shape == (0, 16)
    assert phase.trajectory.contacts.shape == (0, 4) and phase.trajectory.root_pose is None
    np.testing.assert_array_equal(phase.force, [1.0, 0.0, 0.0])
    picked = simulate.DirectionResult.not_simulated("lift", "crashed", 16, 4, root_pose=True)
    assert picked.trajectory.root_pose.shape == (0, 7)
    # Through JSON (a time-capped direction in a saved verification failed to load before).
    loaded = simulate.DirectionResult.from_dict(json.loads(json.dumps(picked.to_dict())))
    assert loaded.reason == "crashed" and loaded.trajectory.hand_joints.shape == (0, 16)
    assert loaded.trajectory.contacts.shape == (0, 4)


def test_hold_closing_supports_the_object_until_the_fingers_hold_it(planner, sphere, sphere_plan):
    """The hold mode's closing: the held sphere passes with the fingers closing from the
    pre-grasp, the object barely moving (the ideal support carries it); on a sphere 1 cm
    smaller, which no finger reaches, the support still holds it through the closing (without
    it the object would fall 4 m in those 0.9 s) and it falls once released."""
    params = VerificationParameters(hold_closing=True)
    grasp = sphere_plan.best
    assert len(grasp.pregrasp_joint_positions) == len(planner.hand.joint_names)
    closed = verify_grasp(planner.hand, sphere, grasp, params)
    assert closed.passed, closed.summary()
    assert closed.closing is not None and closed.closing.passed
    assert closed.closing.translation < 0.002 and closed.closing.rotation_deg < 2.0
    # The closing starts open: no finger touches at first, every one at the end.
    contacts = closed.closing.trajectory.contacts
    assert not contacts[0].any() and contacts[-1].all()
    assert closed.closing.trajectory.times[-1] == pytest.approx(
        params.close_time + params.squeeze_time, abs=params.time_step
    )
    again = VerificationResult.from_dict(json.loads(json.dumps(closed.to_dict())))
    assert again.closing.translation == pytest.approx(closed.closing.translation)
    assert "closing" in closed.verdict()

    smaller = dg.load_object(sphere_mesh(0.03), name="smaller_sphere")
    empty = verify_grasp(planner.hand, smaller, grasp, params)
    assert empty.closing.passed and empty.closing.translation < 1e-3, empty.summary()
    assert set(empty.closing.no_contact) == set(grasp.fingers)
    assert not empty.closing.trajectory.contacts.any()
    assert not empty.settle.passed and "slipped while settling" in empty.reason


def test_hold_closing_sees_a_finger_that_sweeps_through_the_object(planner, sphere, sphere_plan):
    """A pre-grasp whose thumb starts 1 cm inside the object (its joints past the grasp by
    the squeeze's travel, several times over) knocks the object during the closing: the
    closing fails with the motion, while the test that starts at the contacts passes."""
    grasp = sphere_plan.best
    thumb = planner.hand.finger(grasp.fingers[0])
    names = list(planner.hand.joint_names)
    q = np.array(grasp.pregrasp_joint_positions, float)
    for joint in thumb.joint_names:
        i = names.index(joint)
        q[i] = grasp.joint_positions[i] + 4.0 * (grasp.joint_positions[i] - q[i])
    lower, upper = planner.hand.joint_lower, planner.hand.joint_upper
    knocking = dataclasses.replace(grasp, pregrasp_joint_positions=np.clip(q, lower, upper))
    at_contacts = verify_grasp(planner.hand, sphere, knocking)
    assert at_contacts.passed, at_contacts.summary()
    swept = verify_grasp(planner.hand, sphere, knocking, VerificationParameters(hold_closing=True))
    assert not swept.passed
    assert not swept.closing.passed and "while closing" in swept.reason, swept.summary()


def test_the_squeeze_cap_is_named_only_where_it_took_away_what_was_wanted():
    """A squeeze raised to the minimum travel and then held back by the effort limits, still
    above what was wanted, is not a squeeze the limits capped (it read "capped the squeeze at
    12.3 N per finger (0.8 N wanted)")."""
    from types import SimpleNamespace

    from drake_grasp.simulate import _squeeze_cap_note

    raised = SimpleNamespace(squeeze_limit="effort", squeeze=12.3, squeeze_wanted=0.8)
    assert _squeeze_cap_note(raised) == ""
    capped = SimpleNamespace(squeeze_limit="effort", squeeze=6.7, squeeze_wanted=17.7)
    assert "effort limits capped the squeeze at 6.7 N per finger (17.7 N wanted)" in (
        _squeeze_cap_note(capped)
    )
    assert _squeeze_cap_note(SimpleNamespace(squeeze_limit="", squeeze=1, squeeze_wanted=2)) == ""
