"""The second judge (drake_grasp.mujoco): the DexGraspBench protocol in MuJoCo. The two engines
see the same hand (forward kinematics agree), the protocol's settings are the benchmark's, and
its verdicts have known answers: a sphere held by a good three-finger grasp passes, the same
grasp with friction 0.01 fails, fingers 1 cm off fail, a hand started inside the object fails
the start check."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, SHARED, require, sphere_mesh

import drake_grasp as dg
from drake_grasp.errors import HandModelError, InvalidParameterError

mujoco = pytest.importorskip(
    "mujoco", reason="the MuJoCo judge needs pip install 'drake_grasp[mujoco]'"
)

from drake_grasp.mujoco import (  # noqa: E402 (after the skip)
    MissingDependencyError,
    MujocoParameters,
    hand_source,
    verify_mujoco,
    verify_mujoco_grasp,
)
from drake_grasp.mujoco.model import set_hand, tip_positions  # noqa: E402
from drake_grasp.mujoco.protocol import scene_for  # noqa: E402
from drake_grasp.simulate import VerificationResult, load_verifications  # noqa: E402

SHIPPED = sorted((REPO / "models" / "sdf").glob("*.sdf"))
DEV_HANDS = {
    "leap": "leap_hand_urdf/leap_hand_right.urdf",
    "panda": "panda_gripper_urdf/panda_gripper_glb.urdf",
    "shadow": "shadow_hand_mjcf/right_hand.xml",
    "robotiq": "robotiq_2f85_mjcf/2f85.xml",
    "allegro": "allegro_right/allegro_rh.sdf",
}
ALLEGRO = SHARED / "hands" / DEV_HANDS["allegro"]


@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> dg.GraspObject:
    """A 4 cm ball, from a file so that the command line can load the same mesh."""
    path = tmp_path_factory.mktemp("mujoco") / "sphere.obj"
    sphere_mesh(0.04).export(path)
    return dg.load_object(path)


def _fk_error(hand: dg.HandDescription, sphere: dg.GraspObject, samples: int = 20) -> float:
    """Largest distance (m) between Drake's and MuJoCo's fingertip sphere centres over random
    joint values within the limits and random root poses."""
    from pydrake.math import RigidTransform, RollPitchYaw

    from drake_grasp.hands.parsing import parse_for_analysis

    scene = scene_for(hand, sphere, MujocoParameters())
    data = mujoco.MjData(scene.model)
    parsed = parse_for_analysis(hand.parse_path, hand.model_facts, hand.model_path)
    plant, context, instance = parsed.plant, parsed.plant_context, parsed.instance
    index = [plant.GetJointByName(n, instance).position_start() for n in hand.joint_names]
    root = plant.GetBodyByName(hand.root_body, instance)
    lower = np.where(np.isfinite(hand.joint_lower), hand.joint_lower, -1.0)
    upper = np.where(np.isfinite(hand.joint_upper), hand.joint_upper, 1.0)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(samples):
        q = rng.uniform(lower, upper)
        X = RigidTransform(RollPitchYaw(rng.uniform(-3, 3, 3)), rng.uniform(-0.2, 0.2, 3))
        positions = plant.GetPositions(context).copy()
        positions[index] = q
        plant.SetPositions(context, positions)
        plant.SetFreeBodyPose(context, root, X)
        set_hand(scene, data, q, X.GetAsMatrix4())
        mujoco.mj_kinematics(scene.model, data)
        tips = tip_positions(scene, data, hand)
        for finger in hand.fingers:
            body = plant.GetBodyByName(finger.tip_body, instance)
            p = plant.EvalBodyPoseInWorld(context, body).multiply(finger.sphere_center)
            worst = max(worst, float(np.linalg.norm(p - tips[finger.name])))
    return worst


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_hands_have_the_same_kinematics_in_both_engines(path, sphere):
    hand = dg.load_hand(path)
    assert hand_source(hand).kind == "twin"  # SDFormat: converted from Drake's plant
    assert _fk_error(hand, sphere) < 1e-4


@pytest.mark.parametrize("name", list(DEV_HANDS))
def test_published_hands_have_the_same_kinematics_in_both_engines(name, sphere):
    """MuJoCo reads the MJCF and URDF files itself (an independent reading of the file);
    Drake's Allegro SDFormat goes through the twin."""
    hand = dg.load_hand(require(SHARED / "hands" / DEV_HANDS[name]))
    expected = {
        "leap": "urdf",
        "panda": "urdf",
        "shadow": "mjcf",
        "robotiq": "mjcf",
        "allegro": "twin",
    }[name]
    assert hand_source(hand).kind == expected
    assert _fk_error(hand, sphere) < 1e-4


def test_parameters_are_the_benchmarks():
    p = MujocoParameters()
    assert (
        p.time_step,
        p.friction,
        p.torsional_friction,
        p.noslip_iterations,
        p.impratio,
        p.gravity,
    ) == (0.004, 0.6, 0.02, 2, 10.0, False)
    assert (p.object_mass, p.hand_kp, p.force_factor) == (0.1, 5.0, 10.0)
    assert (p.hold_time, p.check_interval, p.checks, p.steps_per_check) == (2.0, 0.2, 10, 50)
    assert (p.interpolation_steps, p.steps_per_set_point) == (10, 10)
    assert (p.max_start_penetration, p.max_translation, p.max_rotation_deg) == (0.01, 0.05, 15.0)
    assert set(p.directions) == {"+x", "-x", "+y", "-y", "+z", "-z"}
    paper = MujocoParameters.bodex_paper()
    assert (paper.object_mass, paper.hand_kp) == (0.03, 2.0)
    assert dataclasses.replace(paper, object_mass=0.1, hand_kp=5.0) == p
    assert MujocoParameters.from_dict({"engine": "mujoco", **paper.to_dict()}) == paper
    for bad in (
        {"friction": -1},
        {"time_step": 0},
        {"closing": "x"},
        {"directions": ("up",)},
        {"object_mass": 0.0},
        {"check_interval": 3.0},
    ):
        with pytest.raises(InvalidParameterError):
            MujocoParameters(**bad)


def test_scene_follows_the_protocol(sphere):
    hand = dg.load_hand(require(ALLEGRO))
    scene = scene_for(hand, sphere, MujocoParameters())
    m = scene.model
    assert m.opt.timestep == 0.004 and m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.noslip_iterations == 2 and m.opt.impratio == 10
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY
    assert np.all(m.geom_condim == 4)
    np.testing.assert_allclose(m.geom_friction[:, :2], [[0.6, 0.02]] * m.ngeom)
    assert m.body_mass[scene.object_body] == pytest.approx(0.1)
    # A uniform sphere: its inertia is 2/5 m r^2 (the 642-vertex icosphere a little less).
    np.testing.assert_allclose(m.body_inertia[scene.object_body], 0.4 * 0.1 * 0.04**2, rtol=0.02)
    hand_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in scene.hand_bodies]
    np.testing.assert_allclose(m.geom_solref[hand_geoms], [[0.005, 1.0]] * len(hand_geoms))
    assert m.nu == 16 and np.all(m.actuator_gainprm[:, 0] == 5.0)
    np.testing.assert_allclose(scene.ctrl_of_qpos, np.eye(16))  # a servo per joint
    paper = scene_for(hand, sphere, MujocoParameters.bodex_paper())
    assert paper.model.body_mass[paper.object_body] == pytest.approx(0.03)
    assert np.all(paper.model.actuator_gainprm[:, 0] == 2.0)


@pytest.fixture(scope="module")
def allegro_plan(sphere) -> tuple[dg.GraspPlanner, dg.PlanResult]:
    planner = dg.GraspPlanner(require(ALLEGRO))
    plan = planner.plan(sphere, n_fingers=3, num_grasps=1)
    assert plan.grasps, plan.refinement.message
    return planner, plan


SCALED = MujocoParameters(closing="scaled")


def test_sphere_held_by_three_fingers_passes(allegro_plan, sphere):
    planner, plan = allegro_plan
    (v,) = verify_mujoco(plan, planner.hand, sphere, SCALED)
    assert isinstance(v, VerificationResult)
    assert v.passed, v.summary()
    assert v.contact_model == "mujoco" and v.params["engine"] == "mujoco"
    assert v.mode == "dexgraspbench"
    assert v.force_magnitude == pytest.approx(1.0)  # 10 x 0.1 kg
    assert [d.direction for d in v.directions] == ["-x", "+x", "-y", "+y", "-z", "+z"]
    for d in v.directions:
        assert d.passed and d.translation < 0.05 and d.rotation_deg < 15
        assert len(d.trajectory.times) == 10  # a check every 0.2 s for 2 s
        np.testing.assert_allclose(d.trajectory.times[-1], 2.0)
        assert not d.lost_contact and not d.no_contact
    assert len(v.settle.trajectory.times) == 21  # the reset and 2 x 10 set points
    assert v.settle.trajectory.contacts[-1].all()  # every finger touches after the squeeze
    # The fingers press on the sphere: the contact forces point into it and nearly balance.
    f = v.squeeze_forces
    assert np.all(np.sum(f * plan.best.contact_normals, axis=1) < -0.5)
    assert np.linalg.norm(f.sum(axis=0)) < 0.2 * np.abs(f).sum()


def test_slippery_sphere_fails(allegro_plan, sphere):
    planner, plan = allegro_plan
    (v,) = verify_mujoco(plan, planner.hand, sphere, dataclasses.replace(SCALED, friction=0.01))
    assert not v.passed and "along" in v.reason, v.summary()


@pytest.mark.parametrize("offset", [0.01, -0.01])
def test_fingers_one_centimetre_off_fail(allegro_plan, sphere, offset):
    """The hand moved 1 cm along its approach axis: the fingers close 1 cm too deep or too
    short, and the grasp fails (at the start check or in a hold)."""
    planner, plan = allegro_plan
    g = plan.best
    X = g.X_W_root.copy()
    X[:3, 3] += offset * g.X_W_palm[:3, 2]
    v = verify_mujoco_grasp(planner.hand, sphere, dataclasses.replace(g, X_W_root=X), SCALED)
    assert not v.passed, v.summary()
    assert v.reason.startswith("start check") or "along" in v.reason


def test_hand_started_inside_the_object_fails_the_start_check(allegro_plan, sphere):
    planner, plan = allegro_plan
    g = plan.best
    X = g.X_W_root.copy()
    X[:3, 3] -= 0.03 * g.contact_normals[0]  # the thumb's contact normal: 3 cm into the ball
    v = verify_mujoco_grasp(planner.hand, sphere, dataclasses.replace(g, X_W_root=X), SCALED)
    assert not v.passed and v.reason.startswith("start check"), v.reason
    assert v.initial_penetration > 0.01
    assert all(not d.passed and math.isnan(d.translation) for d in v.directions)
    # The planned posture itself starts clear of the ball.
    ok = verify_mujoco_grasp(planner.hand, sphere, g, SCALED)
    assert ok.initial_penetration < 0.01 and not ok.reason.startswith("start check")


def test_planned_and_scaled_closing(allegro_plan, sphere):
    """closing="planned" uses the plan's IK postures, "scaled" 0.9 q and 1.1 q; a plan without
    the postures asks for "scaled"."""
    from drake_grasp.mujoco import closing_configurations

    planner, plan = allegro_plan
    g = plan.best
    pre, _, squeeze = closing_configurations(g, MujocoParameters())
    np.testing.assert_array_equal(pre, g.ik_pregrasp_joint_positions)
    np.testing.assert_array_equal(squeeze, g.squeeze_joint_positions)
    pre, _, squeeze = closing_configurations(g, SCALED)
    np.testing.assert_allclose(pre, 0.9 * g.joint_positions)
    np.testing.assert_allclose(squeeze, 1.1 * g.joint_positions)
    if len(g.pregrasp_joint_positions):  # the approach's open posture, when planned
        pre, _, squeeze = closing_configurations(g, MujocoParameters(closing="approach"))
        np.testing.assert_array_equal(pre, g.pregrasp_joint_positions)
        np.testing.assert_array_equal(squeeze, g.squeeze_joint_positions)
    old = dataclasses.replace(g, ik_pregrasp_joint_positions=None, squeeze_joint_positions=None)
    with pytest.raises(InvalidParameterError, match="scaled"):
        verify_mujoco_grasp(planner.hand, sphere, old, MujocoParameters())
    # Deterministic: the same grasp gives the same motion.
    a = verify_mujoco_grasp(planner.hand, sphere, g, MujocoParameters.bodex_paper())
    b = verify_mujoco_grasp(planner.hand, sphere, g, MujocoParameters.bodex_paper())
    assert [d.translation for d in a.directions] == [d.translation for d in b.directions]


def test_sdformat_hand_that_cannot_be_converted_asks_for_a_twin(sphere):
    """A closed linkage has no SDFormat-to-MJCF conversion here: the error names the way out."""
    hand = dg.load_hand(require(SHARED / "hands" / DEV_HANDS["robotiq"]))
    as_sdf = dataclasses.replace(hand, model_format="sdf")
    with pytest.raises(HandModelError, match="URDF or MJCF twin"):
        hand_source(as_sdf)
    # With a twin given, it is used.
    assert hand_source(as_sdf, hand.model_path).kind == "mjcf"


def test_motor_actuated_hand_is_refused(sphere):
    """The protocol drives position servos; an MJCF hand with torque motors is refused."""
    hand = dg.load_hand(REPO / "tests" / "data" / "three_finger_hand.xml")
    with pytest.raises(HandModelError, match="position servos"):
        scene_for(hand, sphere, MujocoParameters())


def test_missing_mujoco_names_the_install_command(monkeypatch):
    from drake_grasp.mujoco import require_mujoco

    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'drake_grasp\[mujoco\]'"):
        require_mujoco()


def test_cli_verify_with_the_mujoco_engine(allegro_plan, sphere, tmp_path):
    _, plan = allegro_plan
    mesh = sphere.source
    plan_file = tmp_path / "plan.json"
    plan.to_json(plan_file)
    out = tmp_path / "mujoco.json"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "drake_grasp.cli",
            "verify",
            str(plan_file),
            "--object",
            str(mesh),
            "--hand",
            str(ALLEGRO),
            "--engine",
            "mujoco",
            "--closing",
            "scaled",
            "--no-progress",
            "--verify-out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    assert (
        "verified: 1/1 grasps passed the dexgraspbench test (mujoco contact, friction 0.60)"
    ) in run.stdout
    (v,) = load_verifications(out)
    assert v.passed and v.params["closing"] == "scaled"
    assert json.loads(out.read_text())["params"]["object_mass"] == 0.1
    # --bodex-paper and --sim-friction reach the parameters.
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "drake_grasp.cli",
            "verify",
            str(plan_file),
            "--object",
            str(mesh),
            "--hand",
            str(ALLEGRO),
            "--engine",
            "mujoco",
            "--closing",
            "scaled",
            "--sim-friction",
            "0.01",
            "--bodex-paper",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 3, run.stdout + run.stderr  # NOT_VERIFIED
    assert "friction 0.01" in run.stdout


def test_free_object_under_the_disturbance_moves_as_newton_says(allegro_plan, sphere):
    """With the hand 1 m away nothing touches the ball: the 10 x 0.1 kg = 1 N push accelerates
    it at 10 m/s^2, so at the first check (0.2 s) it has moved a t^2 / 2 = 0.2 m along the
    push (semi-implicit Euler over 50 steps: a dt^2 50 x 51 / 2 = 0.204 m), and the grasp
    fails in every direction; the BODex-paper 0.3 N on 30 g gives the same acceleration."""
    planner, plan = allegro_plan
    g = plan.best
    X = g.X_W_root.copy()
    X[:3, 3] += [1.0, 0.0, 0.0]
    far = dataclasses.replace(g, X_W_root=X)
    for params in (SCALED, MujocoParameters.bodex_paper(closing="scaled")):
        v = verify_mujoco_grasp(planner.hand, sphere, far, params)
        assert not v.passed and v.settle.translation == 0.0
        assert v.initial_penetration == 0.0
        for d in v.directions:
            assert not d.passed
            np.testing.assert_allclose(
                d.trajectory.object_pose[0, 4:],
                0.204 * np.asarray(dg.simulate.DIRECTIONS[d.direction]),
                atol=1e-6,
            )
            assert d.trajectory.contacts.sum() == 0


def test_dexgraspbench_export_round_trip(allegro_plan, sphere, tmp_path):
    """export writes one file per grasp in the benchmark's layout; reading it back gives the
    plan's joints and root pose for the three stages, and the object's pieces and volume."""
    import trimesh

    from drake_grasp.decomposition import convex_pieces
    from drake_grasp.mujoco.export import ALLEGRO as BENCHMARK_ALLEGRO
    from drake_grasp.mujoco.export import (
        benchmark_to_drake,
        drake_to_benchmark,
        export_dexgraspbench,
        load_dexgraspbench,
    )

    planner, plan = allegro_plan
    hand = planner.hand
    g = plan.best
    plan_file = tmp_path / "plan.json"
    plan.to_json(plan_file)
    out = tmp_path / "bench"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "drake_grasp.cli",
            "export",
            str(plan_file),
            "--format",
            "dexgraspbench",
            str(out),
            "--hand",
            str(ALLEGRO),
            "--object",
            str(sphere.source),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    files = sorted(out.glob("graspdata/*/*/*.npy"))  # the benchmark's three levels
    assert len(files) == len(plan.grasps)
    record = load_dexgraspbench(files[0])
    for stage, joints in (
        ("pregrasp", g.ik_pregrasp_joint_positions),
        ("grasp", g.joint_positions),
        ("squeeze", g.squeeze_joint_positions),
    ):
        qpos = record[f"{stage}_qpos"]
        assert qpos.shape == (23,)
        assert np.linalg.norm(qpos[3:7]) == pytest.approx(1.0)
        back, X = benchmark_to_drake(hand, qpos)
        np.testing.assert_allclose(back, joints, atol=1e-12)
        np.testing.assert_allclose(X, g.X_W_root, atol=1e-12)
    # The benchmark's joint order: index (ff), middle, ring, then the thumb.
    by_name = dict(zip(hand.joint_names, g.joint_positions, strict=True))
    np.testing.assert_allclose(
        record["grasp_qpos"][7:11],
        [by_name[f"algr_rh_if_{j}"] for j in ("axl", "mcp", "pip", "dip")],
    )
    np.testing.assert_allclose(
        record["grasp_qpos"][-4:], [by_name[n] for n in BENCHMARK_ALLEGRO.joints[-4:]]
    )
    # The root frame (at Menagerie's palm origin) is 9.5 cm up Drake's palm z, turned half
    # about (x + z).
    qpos = drake_to_benchmark(hand, g.joint_positions, np.eye(4))
    np.testing.assert_allclose(qpos[:3], [0.0, 0.0, 0.095], atol=1e-12)
    np.testing.assert_allclose(
        np.abs(qpos[3:7]), [0, 1 / np.sqrt(2), 0, 1 / np.sqrt(2)], atol=1e-12
    )
    np.testing.assert_allclose(record["obj_pose"], [0, 0, 0, 1, 0, 0, 0])
    folder = Path(record["obj_path"])
    assert folder.is_absolute() and record["obj_scale"] == 1.0
    pieces = convex_pieces(sphere.mesh, sphere.mesh_hash).pieces
    files = sorted((folder / "urdf" / "meshes").glob("convex_piece_*.obj"))
    assert len(files) == len(pieces)
    info = json.loads((folder / "info" / "simplified.json").read_text())
    volume = sum(trimesh.load(f).volume for f in files)
    assert info["mass"] / (info["density"] * info["scale"] ** 3) == pytest.approx(volume)
    assert info["mass"] == pytest.approx(sphere.mass)
    with pytest.raises(InvalidParameterError, match="supports"):
        export_dexgraspbench(plan, tmp_path / "x", dg.load_hand(SHIPPED[0]), sphere)


def test_gripper_jaw_servos_get_the_lever_equivalent_gain(sphere):
    """A slide joint's servo: kp / lever^2 = 5 / 0.1^2 = 500 N/m (a revolute servo's
    fingertip stiffness with a 10 cm lever); with hand_kp None, the model's gains."""
    hand = dg.load_hand(require(SHARED / "hands" / DEV_HANDS["panda"]))
    scene = scene_for(hand, sphere, MujocoParameters())
    np.testing.assert_allclose(scene.model.actuator_gainprm[:, 0], [500.0])
    np.testing.assert_allclose(scene.model.actuator_biasprm[:, 1], [-500.0])
    paper = scene_for(hand, sphere, MujocoParameters.bodex_paper())
    np.testing.assert_allclose(paper.model.actuator_gainprm[:, 0], [200.0])


def test_export_command_lives_in_the_cli_layer():
    """The export command's argparse code is in drake_grasp.cli_export (issue 11: argparse out
    of the stages); the old names in drake_grasp.mujoco.export still work, with a warning."""
    import warnings

    from drake_grasp import cli_export
    from drake_grasp.mujoco import export

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert export.add_export_command is cli_export.add_export_command
    assert any(issubclass(w.category, DeprecationWarning) for w in caught)
    assert cli_export.FORMAT == export.FORMAT


def _one_servo_spec(damping: float) -> object:
    """A 16 g rod on a hinge (the LEAP fingertip's inertia about its joint, ~2.5e-6 kg m^2)
    under a kp = 5 position servo at the benchmark's 4 ms step, gravity off."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.004
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags = int(mujoco.mjtDisableBit.mjDSBL_GRAVITY)
    body = spec.worldbody.add_body(name="tip")
    body.add_joint(name="j", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], damping=damping)
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.005, 0, 0], pos=[0.0125, 0, 0], mass=0.016
    )
    actuator = spec.add_actuator(name="servo", target="j", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    actuator.set_to_position(kp=5.0)
    return spec


def _swing(model) -> float:
    """The largest |angle| (rad) over 1 s after a 0.1 rad offset with the set point at 0."""
    data = mujoco.MjData(model)
    data.qpos[0] = 0.1
    worst = 0.0
    for _ in range(250):
        mujoco.mj_step(model, data)
        worst = max(worst, abs(float(data.qpos[0])))
        if not math.isfinite(worst):
            return math.inf
    return worst


def test_servo_the_time_step_cannot_integrate_gets_armature():
    """Known answer (Jury condition of the semi-implicit step): kp h^2 = 8e-5 >= 4 I = 1e-5, so
    the undamped servo's swing grows; the stabilized joint gets the armature that halves the
    ratio, (2 kp h^2 - 2 h b) / 4 - I, and a 0.1 rad offset then never grows. A joint the model
    damps enough (2 h b > kp h^2) is left as it is."""
    from drake_grasp.mujoco.model import _stabilize_servos

    spec = _one_servo_spec(damping=0.0)
    model = spec.compile()
    inertia = 1.0 / model.dof_invweight0[0]
    assert 4 * inertia <= 5.0 * 0.004**2  # the premise: unstable as given
    assert _swing(model) > 1.0  # it blows up
    notes: list[str] = []
    assert _stabilize_servos(mujoco, spec, model, notes) == [f"j ({2 * 8e-5 / 4 - inertia:.1e})"]
    stable = spec.compile()
    np.testing.assert_allclose(stable.dof_armature[0], 2 * 8e-5 / 4 - inertia, rtol=1e-9)
    assert _swing(stable) <= 0.1 + 1e-9
    assert "armature" in notes[0]

    damped = _one_servo_spec(damping=0.02)  # 2 h b = 1.6e-4 > kp h^2
    model = damped.compile()
    assert _stabilize_servos(mujoco, damped, model, []) == []
    assert _swing(model) <= 0.1 + 1e-9


def test_leap_hand_holds_still_under_the_benchmark_servos(sphere):
    """The LEAP URDF has no damping or armature: at 4 ms and kp = 5 its fingertips would swing
    apart within 40 ms. Its scene says what it gave, and the hand held at its rest posture by
    its servos stays there (within 1 mrad over 0.4 s)."""
    from drake_grasp.mujoco.protocol import _Run

    hand = dg.load_hand(require(SHARED / "hands" / DEV_HANDS["leap"]))
    scene = scene_for(hand, sphere, MujocoParameters())
    assert any("armature" in note for note in scene.notes)
    grasp = dataclasses.make_dataclass("G", ["fingers", "X_W_root"])(
        tuple(f.name for f in hand.fingers), np.eye(4)
    )
    grasp.X_W_root[:3, 3] = [0.0, 0.0, 0.5]  # far from the ball
    run = _Run(mujoco, scene, hand, grasp)
    rest = np.asarray(hand.relaxed_posture, float)
    run.reset(rest)
    run.step(run.data, 100)
    assert np.abs(run.data.qpos[scene.hand_qpos] - rest).max() < 1e-3
