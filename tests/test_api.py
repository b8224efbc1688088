"""The task-level API: what ``import drake_grasp`` offers, and verify() keeping the verdicts
next to their grasps."""

from __future__ import annotations

import subprocess
import sys

import pytest

import drake_grasp as dg
from drake_grasp.planner import PlanResult


def test_every_public_name_resolves_and_the_api_is_small():
    for name in dg.__all__:
        assert getattr(dg, name) is not None, name
    assert len(dg.__all__) <= 26


def test_names_that_left_the_api_warn_with_their_new_home():
    with pytest.warns(DeprecationWarning, match=r"drake_grasp\.parameters"):
        from_top = dg.__getattr__("HandParameters")
    from drake_grasp.parameters import HandParameters

    assert from_top is HandParameters
    with pytest.raises(AttributeError):
        dg.__getattr__("no_such_name")


def test_every_settings_class_ends_in_parameters_and_the_old_names_still_work():
    """One suffix for settings classes (issue 11): no class of the package is named
    ``...Config``; PlannerConfig and ReachConfig, the old names, are the same classes."""
    import re
    from pathlib import Path

    from drake_grasp import reach

    package = Path(dg.__file__).parent
    configs = [
        f"{path.relative_to(package)}: {name}"
        for path in package.rglob("*.py")
        for name in re.findall(r"^class (\w+Config)\b", path.read_text(), re.M)
    ]
    assert configs == []
    assert dg.PlannerConfig is dg.PlannerParameters and "PlannerParameters" in dg.__all__
    from drake_grasp import PlannerConfig

    assert PlannerConfig is dg.PlannerParameters
    assert reach.ReachConfig is reach.ReachParameters
    assert dg.PlannerConfig(time_budget=2.0) == dg.PlannerParameters(time_budget=2.0)


def test_the_two_planners_say_which_is_which_first():
    """ContactPlanner (contact sets only) and GraspPlanner (refined with a hand's model): each
    docstring's summary says which it is and names the other."""
    from drake_grasp.pipeline import ContactPlanner

    contact = " ".join(ContactPlanner.__doc__.split("\n\n")[0].split())
    grasp = " ".join(dg.GraspPlanner.__doc__.split("\n\n")[0].split())
    assert contact.startswith("Contact sets only") and "GraspPlanner" in contact
    assert "hand's model" in grasp and "ContactPlanner` gives the contact sets only" in grasp


def test_import_does_not_load_drake():
    code = "import sys, drake_grasp; print('pydrake' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert out == "False"


def test_old_viewer_module_is_the_new_one():
    from drake_grasp import viewer
    from drake_grasp.viz import viewer as new

    assert viewer is new and dg.show is new.show


@pytest.fixture(scope="module")
def pinch_plan() -> PlanResult:
    planner = dg.GraspPlanner(dg.bundled_hand("two_finger_pinch"))
    return planner.plan(dg.load_object(dg.bundled_object("mug")), n_fingers=2, num_grasps=1)


def test_verdicts_are_stored_next_to_their_grasps_and_json_keeps_them(pinch_plan, tmp_path):
    assert pinch_plan.grasps, pinch_plan.summary()
    assert pinch_plan.verifications is None
    verdicts = dg.verify(pinch_plan)
    assert len(verdicts) == len(pinch_plan.grasps)
    verified = pinch_plan.with_verifications(verdicts)
    stored = verified.verifications
    assert [v["passed"] for v in stored] == [v.passed for v in verdicts]
    assert [d["direction"] for d in stored[0]["directions"]] == [
        d.direction for d in verdicts[0].directions
    ]
    assert stored[0]["reason"] == verdicts[0].reason
    path = tmp_path / "plan.json"
    verified.to_json(path)
    again = PlanResult.load(path)
    assert again.verifications == stored
    assert "trajectory" not in path.read_text()  # verdicts, not the recorded motion
    with pytest.raises(dg.InvalidParameterError, match="1 grasps"):
        pinch_plan.with_verifications(verdicts * 2)


def test_verify_refuses_what_is_not_a_plan_result():
    with pytest.raises(dg.InvalidParameterError, match="PlanResult"):
        dg.verify([1, 2, 3])
