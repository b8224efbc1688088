"""The GraspPlanner end to end: refined grasps on YCB objects with shipped and third-party
hands, the PlanResult JSON round trip, determinism, budgets and errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ALLEGRO, MODELS, require, sphere_mesh, ycb_object

import drake_grasp as dg
from drake_grasp.cli import main
from drake_grasp.errors import ResultFileError

# Boxes, bottle, banana, apple, brick at their measured masses. (The 411 g cracker box 003 is
# too heavy for these hands' fingertips against a 1 m g push: see the torque-rejection test.)
END_TO_END = ("008", "006", "011", "013", "061")


@pytest.fixture(scope="module")
def human():
    return dg.GraspPlanner(MODELS / "human_hand.sdf")


@pytest.fixture(scope="module")
def allegro():
    return dg.GraspPlanner(require(ALLEGRO))


def _check(result: dg.PlanResult, n: int) -> None:
    assert result.grasps, result.refinement.message
    for grasp in result.grasps:
        assert grasp.n_fingers == n
        assert grasp.contact_residuals.max() < 1e-3
        assert grasp.max_penetration < 1e-3
        assert grasp.max_normal_force > 0 and grasp.wrench_margin > 0
        assert grasp.epsilon > 0
        # Every returned grasp can hold the design loads and squeeze within the effort limits.
        assert grasp.torque_ratio <= 1.0
        # The squeeze it was checked with is balanced and presses on every contact.
        f = grasp.squeeze_forces
        np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-4 * np.abs(f).max())
        np.testing.assert_allclose(
            np.cross(grasp.contact_points - result.object_info["com"], f).sum(axis=0),
            0.0,
            atol=1e-4 * np.abs(f).max(),
        )
        assert np.all(-np.sum(f * grasp.contact_normals, axis=1) > 0)
        # Its mean normal force: friction 0.5 carrying the largest net design load, m g (the
        # hold test's k = 1), with safety 1.25, or the design loads' own normal forces.
        mass = result.object_info["mass"]
        assert np.mean(-np.sum(f * grasp.contact_normals, axis=1)) == pytest.approx(
            max(1.25 * mass * 9.81 / (0.5 * n), np.mean(grasp.finger_max_normal_force)),
            rel=1e-6,
        )
        # The forces hold the object against gravity along -z: they sum to m g up.
        np.testing.assert_allclose(grasp.forces.sum(axis=0), [0, 0, 9.81 * mass], atol=1e-4)
    scores = [g.score for g in result.grasps if g.torques_within_limits]
    assert scores == sorted(scores, reverse=True)


@pytest.mark.parametrize("prefix", END_TO_END)
@pytest.mark.parametrize("n", [3, 4])
def test_human_hand_on_ycb(human, prefix, n):
    _check(human.plan(ycb_object(prefix), n_fingers=n, num_grasps=1), n)


@pytest.mark.parametrize("prefix", END_TO_END)
def test_allegro_from_a_file_on_ycb(allegro, prefix):
    _check(allegro.plan(ycb_object(prefix), n_fingers=4, num_grasps=1), 4)


@pytest.mark.parametrize("hand", ["four_finger_hand", "three_finger_hand"])
@pytest.mark.parametrize("prefix", END_TO_END)
def test_other_shipped_hands_on_ycb(hand, prefix, request):
    if (hand, prefix) == ("four_finger_hand", "006"):
        request.applymarker(
            pytest.mark.xfail(
                reason="measured (benchmarks/results/hands): with the 90th-percentile palm "
                "clearance every 4-finger candidate on the mustard bottle fails IK or needs "
                "more than the 0.7 N m joints give",
                strict=True,
                raises=AssertionError,
            )
        )
    planner = dg.GraspPlanner(MODELS / f"{hand}.sdf")
    n = min(4, planner.hand.num_fingers)
    _check(planner.plan(ycb_object(prefix), n_fingers=n, num_grasps=1), n)


def test_result_json_round_trip_is_exact(human, tmp_path):
    result = human.plan(dg.bundled_object("mug"), n_fingers=3, num_grasps=2)
    path = tmp_path / "result.json"
    text = result.to_json(path)
    again = dg.PlanResult.load(path)
    assert again.to_json() == text
    # load reads a file only, from_json text only (issue 11: no guessing from a leading "{").
    assert dg.PlanResult.load(str(path)).to_json() == text
    assert dg.PlanResult.from_json(text).to_json() == text
    with pytest.raises(
        ResultFileError,
        match=r"looks like JSON text; use "
        r"PlanResult\.from_json\(text\)",
    ):
        dg.PlanResult.load(text)
    with pytest.raises(ResultFileError, match="the JSON text is not valid JSON"):
        dg.PlanResult.from_json(str(path))
    assert len(again.grasps) == len(result.grasps)
    for a, b in zip(result.grasps, again.grasps, strict=True):
        np.testing.assert_array_equal(a.joint_positions, b.joint_positions)
        np.testing.assert_array_equal(a.X_W_palm, b.X_W_palm)
        np.testing.assert_array_equal(a.load_forces, b.load_forces)
        assert a.contact.epsilon == b.contact.epsilon
    assert again.config == result.config
    assert again.contact_report == result.contact_report
    assert json.loads(text)["format"] == "drake_grasp.PlanResult/1"


def test_same_seed_same_result(human):
    obj = dg.load_object(sphere_mesh(radius=0.04), name="ball")
    a = human.plan(obj, n_fingers=3, num_grasps=2, seed=5)
    b = human.plan(obj, n_fingers=3, num_grasps=2, seed=5)
    strip = [{k: v for k, v in g.to_dict().items() if k != "seconds"} for g in a.grasps]
    assert strip == [{k: v for k, v in g.to_dict().items() if k != "seconds"} for g in b.grasps]


def test_time_budget_stops_refinement():
    config = dg.PlannerParameters(time_budget=1e-6)
    planner = dg.GraspPlanner(MODELS / "human_hand.sdf", config)
    result = planner.plan(dg.bundled_object("mug"), n_fingers=3, num_grasps=5)
    assert result.refinement.budget_exhausted
    assert result.refinement.refined <= 1
    assert "time budget" in result.refinement.message


def test_too_many_fingers_for_the_hand(allegro):
    with pytest.raises(dg.HandModelError, match="fewer than the 5 asked for"):
        allegro.plan(dg.bundled_object("mug"), n_fingers=5)


def test_bad_result_file(tmp_path):
    with pytest.raises(dg.InvalidParameterError, match="not found"):
        dg.PlanResult.load(tmp_path / "none.json")
    (tmp_path / "other.json").write_text('{"format": "something else"}')
    with pytest.raises(dg.InvalidParameterError, match="not a drake_grasp plan result"):
        dg.PlanResult.load(tmp_path / "other.json")
    with pytest.raises(
        ResultFileError,
        match="looks like JSON text; use "
        r"PlanResult\.from_json",
    ):
        dg.PlanResult.load('{"format": "something else"}')
    with pytest.raises(ResultFileError, match="not a drake_grasp plan result"):
        dg.PlanResult.from_json('{"format": "something else"}')


def test_cli_plan_writes_a_loadable_result(tmp_path, capsys):
    out = tmp_path / "plan.json"
    status = main(
        [
            "plan",
            str(dg.bundled_object("mug")),
            "--hand",
            str(require(ALLEGRO)),
            "--fingers",
            "3",
            "--grasps",
            "1",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert status == 0, capsys.readouterr()
    result = dg.PlanResult.load(out)
    assert result.hand_info["model_name"] and result.n_fingers == 3
    assert len(result.best.joint_positions) == len(result.hand_info["joint_names"])


def test_cli_plan_reports_a_bad_hand_file(tmp_path, capsys):
    status = main(["plan", str(dg.bundled_object("mug")), "--hand", str(tmp_path / "no.sdf")])
    assert status == 2
    assert "error" in capsys.readouterr().err


def test_too_heavy_object_gets_no_grasp_and_the_joint_that_is_too_weak(allegro):
    """A 3 kg ball: the Allegro's 0.7 N m joints cannot squeeze it hard enough for friction
    to carry its weight and a 1 m g push, so the planner returns nothing and says which joint
    needs how much; with the check off, the grasps come back marked torque-limited."""
    heavy = dg.load_object(sphere_mesh(0.04), name="heavy sphere", mass=3.0)
    result = allegro.plan(heavy, n_fingers=3, num_grasps=1)
    assert not result.grasps
    assert (
        result.refinement.torque_rejected
        == result.refinement.refined - result.refinement.ik_failed - result.refinement.wrench_failed
        > 0
    )
    message = result.refinement.message
    assert "need more joint torque than the hand's effort limits" in message
    assert "N m" in message and "algr_rh_" in message, message
    kept = dg.GraspPlanner(allegro.hand, dg.PlannerParameters(max_torque_ratio=None)).plan(
        heavy, n_fingers=3, num_grasps=1
    )
    assert kept.grasps and not kept.grasps[0].torques_within_limits
    assert kept.grasps[0].torque_ratio > 1.0


def test_design_loads_are_the_verifications_loads():
    """A free-floating plan is designed for the hold test's cases (a net m g along each axis:
    +z pulls the object up out of the hand); a plan in a scene for those and the pick test's
    lift and shake (the weight plus m a along each world axis), with no 2 m g downward case
    that neither test applies."""
    from drake_grasp.scene import resting_scene

    planner = dg.GraspPlanner(MODELS / "three_finger_hand.sdf")
    obj = dg.load_object(sphere_mesh(0.03), name="sphere", mass=0.1)
    free = dict(zip(*(lambda s: (s.labels, s.wrenches))(planner._loads(obj, None)), strict=True))
    np.testing.assert_allclose(free["net +z"][:3], [0.0, 0.0, 0.1 * 9.81], rtol=1e-3)
    assert not any("push" in label for label in free)
    scene = resting_scene(obj)
    table = dict(zip(*(lambda s: (s.labels, s.wrenches))(planner._loads(obj, scene)), strict=True))
    assert "net +z" in table and not any("push" in label for label in table)
    down = scene.X_WO[:3, :3].T @ scene.gravity
    np.testing.assert_allclose(table["gravity -z"][:3], 0.1 * down, rtol=1e-9)
    world_x = scene.X_WO[:3, :3].T @ [1.0, 0.0, 0.0]
    np.testing.assert_allclose(
        table["gravity -z + shake +x"][:3], 0.1 * (down + 2.0 * world_x), rtol=1e-9
    )
    heaviest = max(np.linalg.norm(w[:3]) for w in table.values())
    assert heaviest == pytest.approx(0.1 * (9.81 + 2.0), rel=1e-3)


def _friction_use(grasp) -> float:
    """The largest tangential / normal force ratio over a grasp's load-case contact forces."""
    normals = grasp.contact_normals[None]
    forces = np.asarray(grasp.load_forces)
    normal = -np.sum(forces * normals, axis=2)
    tangential = np.linalg.norm(forces + normal[..., None] * normals, axis=2)
    return float(np.max(tangential / np.maximum(normal, 1e-12)))


def test_an_objects_normal_error_narrows_every_friction_cone(human):
    """An object whose normals may be 10 deg off (a single view's, ``normal_error_deg``) is
    planned with mu = tan(atan 0.5 - 10 deg) = 0.297: its contact forces use no more friction
    than that, where the same sphere with exact normals uses the full 0.5 (the force program
    minimises the normal forces, so it leans on friction as far as the cone allows), and the
    squeeze grows as 1/mu. The result keeps the physical mu: the verification simulates it."""
    import dataclasses

    from drake_grasp.quality import narrowed_friction

    ball = dg.load_object(sphere_mesh(0.04), name="ball", mass=0.3)
    exact = human.plan(ball, 3, num_grasps=2)
    doubtful = human.plan(dataclasses.replace(ball, normal_error_deg=10.0), 3, num_grasps=2)
    narrowed = narrowed_friction(0.5, 10.0)
    assert narrowed == pytest.approx(0.2974, abs=1e-4)
    assert exact.grasps and doubtful.grasps
    assert max(_friction_use(g) for g in exact.grasps) == pytest.approx(0.5, abs=1e-3)
    for grasp in doubtful.grasps:
        assert _friction_use(grasp) <= narrowed + 1e-6
        squeeze = np.mean(-np.sum(grasp.squeeze_forces * grasp.contact_normals, axis=1))
        assert squeeze == pytest.approx(
            max(1.25 * 0.3 * 9.81 / (narrowed * 3), np.mean(grasp.finger_max_normal_force)),
            rel=1e-6,
        )
    assert doubtful.config.pipeline.friction == exact.config.pipeline.friction == 0.5


def test_a_no_from_narrowed_cones_says_so(human):
    """A 1.5 kg ball whose normals may be 10 deg off needs more torque than the human hand
    has with its cones narrowed to mu = 0.297: the no-grasp message names the narrowing, the
    larger squeeze it asks for (0.5 / 0.297 = 1.68 times) and how to plan with the full cone;
    an exact ball's message does not."""
    import dataclasses

    ball = dg.load_object(sphere_mesh(0.04), name="ball", mass=1.5)
    doubtful = human.plan(dataclasses.replace(ball, normal_error_deg=10.0), 3, num_grasps=2)
    assert not doubtful.grasps and doubtful.refinement.torque_rejected > 0
    message = doubtful.refinement.message
    assert "narrowed to mu = 0.297" in message and "1.68 times" in message
    assert "--normal-error 0" in message
    assert "narrowed" not in human.plan(ball, 3, num_grasps=2).refinement.message
