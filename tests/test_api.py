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


def test_import_does_not_load_drake():
    code = "import sys, drake_grasp; print('pydrake' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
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
    assert [d["direction"] for d in stored[0]["directions"]] == \
        [d.direction for d in verdicts[0].directions]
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
