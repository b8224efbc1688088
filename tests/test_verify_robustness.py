"""A verification crash is that grasp's failure, not the command's (drake_grasp.simulate
.verify_result, ``plan --verify``, ``drake-grasp verify``): one grasp's simulation raising
(Drake's RuntimeError, SimulationDivergedError, a ValueError) gives that grasp a failed
VerificationResult with the reason, the other grasps are still verified, and the exit status
follows drake_grasp.cli.ExitStatus. Bugs (TypeError, ...) and bad input still propagate."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS

import drake_grasp as dg
from drake_grasp import simulate
from drake_grasp.cli import ExitStatus, main
from drake_grasp.simulate import SimulationDivergedError, VerificationResult

MUG = dg.bundled_object("mug")
THREE_FINGER = MODELS / "three_finger_hand.sdf"


@pytest.fixture(scope="module")
def planner() -> dg.GraspPlanner:
    return dg.GraspPlanner(THREE_FINGER)


@pytest.fixture(scope="module")
def mug() -> dg.GraspObject:
    return dg.load_object(MUG)


@pytest.fixture(scope="module")
def plan(planner, mug) -> dg.PlanResult:
    """Two grasps of the bundled mug with the shipped three-finger hand."""
    result = planner.plan(mug, n_fingers=3, num_grasps=2)
    assert len(result.grasps) == 2, result.refinement.message
    return result


@pytest.fixture(scope="module")
def plan_path(plan, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("robust") / "mug.json"
    plan.to_json(path)
    return path


def _crash_on(monkeypatch, ranks: set[int], error: BaseException) -> list[int]:
    """Make ``simulate.verify_grasp`` raise ``error`` for the grasps of ``ranks`` (the others
    are simulated); returns the list of the ranks it was called for."""
    real = simulate.verify_grasp
    calls: list[int] = []

    def verify_grasp(hand, obj, grasp, params=None, *, friction=None, **options):
        calls.append(grasp.rank)
        if grasp.rank in ranks:
            raise error
        return real(hand, obj, grasp, params, friction=friction, **options)

    monkeypatch.setattr(simulate, "verify_grasp", verify_grasp)
    return calls


@pytest.mark.parametrize(
    "error, first_line",
    [
        (
            RuntimeError("The mass matrix is not positive-definite.\nDetails: ..."),
            "RuntimeError: The mass matrix is not positive-definite.",
        ),
        (
            ValueError("Cannot instantiate plane from normal n = (0, 0, 0)"),
            "ValueError: Cannot instantiate plane from normal n = (0, 0, 0)",
        ),
        (
            SimulationDivergedError(
                "the verification simulation diverged during settle at t = 0.1 s"
            ),
            "SimulationDivergedError: the verification simulation diverged during settle",
        ),
    ],
)
def test_a_crashing_grasp_fails_and_the_others_are_verified(
    monkeypatch, plan, planner, mug, error, first_line
):
    calls = _crash_on(monkeypatch, {0}, error)
    crashed, verified = simulate.verify_result(plan, planner.hand, mug)
    assert calls == [0, 1]
    assert not crashed.passed
    assert crashed.reason.startswith("simulation failed: " + first_line), crashed.reason
    assert "Details" not in crashed.reason  # the first line only
    assert crashed.grasp_rank == 0 and crashed.contact_model == "none"
    assert crashed.fingers == tuple(plan.grasps[0].fingers)
    assert [d.direction for d in crashed.directions] == list(simulate.DIRECTIONS)
    assert not any(d.passed for d in crashed.directions) and not crashed.settle.passed
    assert math.isnan(crashed.settle.translation)
    assert crashed.friction == pytest.approx(plan.config.pipeline.friction)
    assert crashed.force_magnitude == pytest.approx(mug.mass * simulate.GRAVITY)
    np.testing.assert_allclose(crashed.X_W_root, plan.grasps[0].X_W_root)
    # The other grasp was really simulated.
    assert verified.grasp_rank == 1 and verified.contact_model != "none"
    assert all(math.isfinite(d.translation) for d in verified.directions)
    assert "FAIL" in crashed.summary()


def test_a_failed_verification_is_written_as_json(monkeypatch, plan, planner, mug, tmp_path):
    _crash_on(monkeypatch, {0, 1}, RuntimeError("boom"))
    results = simulate.verify_result(plan, planner.hand, mug)
    assert [r.reason for r in results] == ["simulation failed: RuntimeError: boom"] * 2
    text = simulate.verifications_to_json(results, tmp_path / "v.json")
    assert text.count("simulation failed: RuntimeError: boom") >= 2


def test_a_failed_verification_round_trips_through_json(monkeypatch, plan, planner, mug):
    _crash_on(monkeypatch, {0, 1}, RuntimeError("boom"))
    results = simulate.verify_result(plan, planner.hand, mug)
    again = simulate.verifications_from_json(simulate.verifications_to_json(results))
    assert [r.reason for r in again] == [r.reason for r in results]
    assert all(isinstance(r, VerificationResult) and not r.passed for r in again)
    assert again[0].squeeze_forces.shape == (3, 3)


def test_bugs_and_bad_input_still_propagate(monkeypatch, plan, planner, mug):
    _crash_on(monkeypatch, {0}, TypeError("unsupported operand"))
    with pytest.raises(TypeError):
        simulate.verify_result(plan, planner.hand, mug)
    _crash_on(monkeypatch, {0}, dg.InvalidParameterError("hand actuators without PD control"))
    with pytest.raises(dg.InvalidParameterError):
        simulate.verify_result(plan, planner.hand, mug)


def test_verify_command_goes_on_after_a_crash(monkeypatch, plan_path, capsys):
    """One grasp crashes, the other passes: exit 0 (at least one passed), the crash reported."""
    calls = _crash_on(monkeypatch, {0}, RuntimeError("The mass matrix is not positive-definite."))
    status = main(["verify", str(plan_path), "--no-progress"])
    out = capsys.readouterr().out
    assert calls == [0, 1]
    assert "simulation failed: RuntimeError: The mass matrix" in out
    assert "verified: 1/2 grasps passed" in out, out
    assert status == ExitStatus.OK


def test_every_grasp_crashing_is_not_verified(monkeypatch, plan_path, capsys):
    _crash_on(monkeypatch, {0, 1}, SimulationDivergedError("diverged"))
    assert main(["verify", str(plan_path), "--no-progress"]) == ExitStatus.NOT_VERIFIED
    out = capsys.readouterr().out
    assert "verified: 0/2 grasps passed" in out
    assert "the simulation of 2 grasp(s) failed" in out


def test_plan_verify_goes_on_after_a_crash(monkeypatch, capsys):
    _crash_on(monkeypatch, {0}, RuntimeError("Cannot instantiate plane from normal"))
    status = main(
        [
            "plan",
            str(MUG),
            "--hand",
            str(THREE_FINGER),
            "-n",
            "3",
            "-k",
            "2",
            "--verify",
            "--no-progress",
        ]
    )
    out = capsys.readouterr().out
    assert "simulation failed: RuntimeError: Cannot instantiate plane" in out
    assert "verified: 1/2 grasps passed" in out, out
    assert status == ExitStatus.OK


def test_a_bug_in_the_verification_is_an_internal_error(monkeypatch, plan_path, capsys):
    _crash_on(monkeypatch, {1}, AttributeError("'NoneType' object has no attribute 'x'"))
    assert main(["verify", str(plan_path), "--no-progress"]) == ExitStatus.INTERNAL_ERROR
    err = capsys.readouterr().err
    assert "internal error" in err and "Traceback" not in err
