"""The committed hand model files are exactly what drake_grasp.hand_models writes."""

from __future__ import annotations

import pytest

from drake_grasp.hands import shipped_models as hand_models


@pytest.mark.parametrize("path", sorted(hand_models.generated_files()), ids=lambda p: p.name)
def test_committed_file_matches_generator(path):
    expected = hand_models.generated_files()[path]
    assert path.exists(), f"{path} missing: run python -m drake_grasp.hands.shipped_models"
    assert path.read_text() == expected, (
        f"{path} is stale: run python -m drake_grasp.hands.shipped_models"
    )


def test_every_finger_count_has_a_shipped_hand():
    counts = sorted(len(spec.fingers) for spec in hand_models.SHIPPED_HANDS.values())
    assert counts == [2, 3, 4, 5]


def test_human_hand_has_20_revolute_joints_with_gains():
    pytest.importorskip("pydrake")
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(hand_models.MODEL_DIR / "human_hand.sdf"))
    plant.Finalize()
    assert plant.num_actuators() == 20
    assert plant.num_positions() == 7 + 20
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        assert actuator.has_controller() and actuator.get_controller_gains().p > 0
        assert actuator.effort_limit() > 0
        joint = actuator.joint()
        assert joint.position_upper_limits()[0] > joint.position_lower_limits()[0]
        assert joint.default_damping_vector()[0] > 0


def test_check_mode_reports_a_stale_file(tmp_path, monkeypatch):
    fake = {tmp_path / "x.sdf": "new"}
    (tmp_path / "x.sdf").write_text("old")
    monkeypatch.setattr(hand_models, "generated_files", lambda: fake)
    monkeypatch.setattr(hand_models, "REPO_ROOT", tmp_path)
    assert hand_models.main(["--check"]) == 1
    (tmp_path / "x.sdf").write_text("new")
    assert hand_models.main(["--check"]) == 0
