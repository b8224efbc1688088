"""Each class of published-hand problem on a small model written by the test
(drake_grasp.hands: model facts, actuation, couplings, grippers, closed linkages)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS

import drake_grasp as dg
from drake_grasp.hands import load_hand
from drake_grasp.hands.parsing import ADDED_ACTUATOR_PREFIX, DEFAULT_EFFORT_LIMIT
from drake_grasp.plant import build_plant

_LINK = """  <link name="{name}">
    <inertial><mass value="{mass}"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0"
      iyz="0"/></inertial>
    <collision><origin xyz="{xyz}"/><geometry><box size="{size}"/></geometry></collision>
  </link>
"""


def gripper_urdf(*, mimic: bool = True, efforts: tuple[str, str] = ("40", "40")) -> str:
    """A parallel-jaw gripper as hand URDFs are published: a palm box, two box jaws on
    prismatic joints opening outwards (+y for the left, -y for the right, range 0..4 cm), the
    right one mimicking the left, and no <transmission>."""
    right_limit = f'<limit lower="0" upper="0.04" effort="{efforts[1]}" velocity="0.1"/>'
    mimic_tag = '<mimic joint="left_joint" multiplier="1" offset="0"/>' if mimic else ""
    return f"""<?xml version="1.0"?>
<robot name="test_gripper">
{_LINK.format(name="palm", mass=0.5, xyz="0 0 0.01", size="0.04 0.12 0.02")}
{_LINK.format(name="left_jaw", mass=0.05, xyz="0 0.005 0.04", size="0.02 0.01 0.05")}
{_LINK.format(name="right_jaw", mass=0.05, xyz="0 -0.005 0.04", size="0.02 0.01 0.05")}
  <link name="tcp"/>
  <joint name="tcp_joint" type="fixed"><parent link="palm"/><child link="tcp"/>
    <origin xyz="0 0 0.08"/></joint>
  <joint name="left_joint" type="prismatic"><parent link="palm"/><child link="left_jaw"/>
    <origin xyz="0 0.006 0.02"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="{efforts[0]}" velocity="0.1"/></joint>
  <joint name="right_joint" type="prismatic"><parent link="palm"/><child link="right_jaw"/>
    <origin xyz="0 -0.006 0.02"/><axis xyz="0 -1 0"/>
    {right_limit}{mimic_tag}</joint>
</robot>
"""


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_urdf_without_transmissions_gets_actuators_with_its_effort_limits(tmp_path, private_cache):
    hand = load_hand(write(tmp_path, "g.urdf", gripper_urdf(mimic=False, efforts=("40", "0"))))
    # Both jaws actuated: the URDF's 40 N for the left, the documented default for a zero.
    by_name = dict(zip(hand.joint_names, hand.effort_limits, strict=True))
    assert by_name == {"left_joint": 40.0, "right_joint": DEFAULT_EFFORT_LIMIT}
    assert any("no <transmission>" in n for n in hand.notes)
    assert any("default" in n and "right_joint" in n for n in hand.notes)
    system = build_plant(hand, dg.load_object(dg.bundled_object("mug")), time_step=0.002)
    actuators = [
        system.plant.get_joint_actuator(i)
        for i in system.plant.GetJointActuatorIndices(system.hand_instance)
    ]
    assert sorted(a.name() for a in actuators) == sorted(
        ADDED_ACTUATOR_PREFIX + j for j in ("left_joint", "right_joint")
    )
    assert all(a.has_controller() and a.get_controller_gains().p > 0 for a in actuators)


def test_mimic_joint_follows_and_has_no_actuator(tmp_path, private_cache):
    hand = load_hand(write(tmp_path, "g.urdf", gripper_urdf()))
    assert [(c.follower, c.leader, c.multiplier) for c in hand.couplings] == [
        ("right_joint", "left_joint", 1.0)
    ]
    assert list(hand.independent_joints) == [True, False]
    B, b = hand.coupling_matrix()
    np.testing.assert_allclose(B, [[1.0], [1.0]])
    np.testing.assert_allclose(b, 0.0)
    # Sampled with the coupling: both jaws always open by the same amount.
    left, right = hand.workspaces["thumb"], hand.workspaces["index"]
    np.testing.assert_allclose(left.centers[:, 1] + right.centers[:, 1], 0.0, atol=1e-9)
    system = build_plant(hand, dg.load_object(dg.bundled_object("mug")), time_step=0.002)
    actuated = [
        system.plant.get_joint_actuator(i).joint().name()
        for i in system.plant.GetJointActuatorIndices(system.hand_instance)
    ]
    assert actuated == ["left_joint"]
    assert system.plant.num_constraints() == 1  # the coupler, added once


def test_prismatic_gripper_pads_face_each_other(tmp_path, private_cache):
    hand = load_hand(write(tmp_path, "g.urdf", gripper_urdf()))
    assert hand.num_fingers == 2
    left = hand.finger("thumb") if hand.thumb.tip_body == "left_jaw" else hand.finger("index")
    right = hand.finger("index") if left.name == "thumb" else hand.finger("thumb")
    # Each jaw's pad points at the other jaw (the joints' ranges open them outwards).
    np.testing.assert_allclose(left.pad_normal, [0, -1, 0], atol=1e-6)
    np.testing.assert_allclose(right.pad_normal, [0, 1, 0], atol=1e-6)
    # A gripper approaches along its fingers (+z here), not across the jaws.
    np.testing.assert_allclose(hand.approach_axis, [0, 0, 1], atol=1e-6)
    # The aperture is the jaws' real stroke, pad face to pad face: 2 x (6 mm + 4 cm).
    assert hand.parameters.max_aperture == pytest.approx(2 * (0.006 + 0.04), abs=1e-3)


_CLOSED_CHAIN_MJCF = """<mujoco model="linkage_gripper">
  <compiler angle="radian"/>
  <default>
    <joint axis="1 0 0" range="-0.6 0.6"/>
    <geom type="box" density="1000"/>
  </default>
  <worldbody>
    <body name="base">
      <geom size="0.02 0.05 0.01"/>
{jaws}
    </body>
  </worldbody>
  <equality>
    <connect body1="left_pad" body2="left_link2" anchor="0 -0.01 0"/>
    <connect body1="right_pad" body2="right_link2" anchor="0 0.01 0"/>
    <joint joint1="right_j1" joint2="left_j1" polycoef="0 -1 0 0 0"/>
  </equality>
  <actuator>
    <position name="drive" joint="left_j1" kp="20" ctrlrange="-0.6 0.6" forcerange="-3 3"/>
  </actuator>
</mujoco>
"""
# A parallelogram jaw per side (hinges about x): link1 (driven) carries the pad; link2
# (passive), 1 cm further in, is pinned to the pad by a connect: the pad stays parallel.
_JAW = """      <body name="{side}_link1" pos="0 {y} 0.01">
        <joint name="{side}_j1"/>
        <geom size="0.003 0.003 0.02" pos="0 0 0.02"/>
        <body name="{side}_pad" pos="0 0 0.04">
          <joint name="{side}_j2"/>
          <geom size="0.01 0.004 0.015" pos="0 {pad} 0.015"/>
        </body>
      </body>
      <body name="{side}_link2" pos="0 {y2} 0.01">
        <joint name="{side}_j3"/>
        <geom size="0.002 0.002 0.02" pos="0 0 0.02"/>
      </body>"""


def test_closed_chain_gripper_loads(tmp_path, private_cache):
    jaws = "\n".join(
        _JAW.format(side=side, y=y, y2=y2, pad=pad)
        for side, y, y2, pad in (("left", 0.03, 0.02, -0.005), ("right", -0.03, -0.02, 0.005))
    )
    text = _CLOSED_CHAIN_MJCF.format(jaws=jaws)
    hand = load_hand(write(tmp_path, "linkage.xml", text))
    assert hand.num_fingers == 2
    assert {f.tip_body for f in hand.fingers} == {"left_pad", "right_pad"}
    assert len(hand.model_facts.closures) == 2
    assert any("loop closure" in n for n in hand.notes)
    # Only the file's actuated joint is driven; the linkage's other joints stay passive.
    assert np.isfinite(hand.effort_limits).sum() == 1
    assert hand.effort_limits[hand.joint_names.index("left_j1")] == pytest.approx(3.0)
    system = build_plant(hand, dg.load_object(dg.bundled_object("mug")), time_step=0.002)
    assert system.plant.num_constraints() == 3  # two ball constraints and one coupler


def test_a_linkage_finger_keeps_the_normal_squeeze_posture(tmp_path, private_cache):
    """The balanced squeeze posture assumes a servo on every joint of the finger; a linkage's
    passive joints have none, so its fingers get the normal (1 cm along the normal) one."""
    from types import SimpleNamespace

    from drake_grasp.ik import HandIK, _balanced_squeeze_posture

    jaws = "\n".join(
        _JAW.format(side=side, y=y, y2=y2, pad=pad)
        for side, y, y2, pad in (("left", 0.03, 0.02, -0.005), ("right", -0.03, -0.02, 0.005))
    )
    hand = load_hand(write(tmp_path, "linkage.xml", _CLOSED_CHAIN_MJCF.format(jaws=jaws)))
    mug = dg.load_object(dg.bundled_object("mug"))
    system = build_plant(hand, mug)
    ik = HandIK(system, mug, dg.IKParameters())
    q0 = system.plant.GetPositions(system.plant.CreateDefaultContext())
    grasp = SimpleNamespace(
        fingers=tuple(f.name for f in hand.fingers),
        squeeze_forces=np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]),
    )
    assert _balanced_squeeze_posture(ik, grasp, q0, np.ones(len(q0), bool)) is None


def test_gripper_keeps_its_whole_stroke_in_the_contact_pipeline(tmp_path, private_cache):
    hand = load_hand(write(tmp_path, "g.urdf", gripper_urdf()))
    assert hand.detection["palm_normal"] == "gripper"
    planner = dg.GraspPlanner(hand)
    assert planner.aperture_fraction == 1.0
    params = planner.hand_parameters(2)
    assert params.max_aperture == pytest.approx(hand.parameters.max_aperture)
    # Its palm test is the jaws' U, and its flat pads hold a chord out to the faces' far edge:
    # the jaw boxes end at z = 6.5 cm of their frames (aligned with the palm normal, +z), past
    # the pad point the sphere was fitted at.
    assert params.palm_shape == "jaws"
    reach = 0.065 - hand.thumb.contact_point[2]
    assert reach > 0.001
    assert params.palm_clearance == pytest.approx(hand.parameters.palm_clearance + reach, abs=1e-6)
    spheres = dg.GraspPlanner(hand, dg.PlannerParameters(ik=dg.IKParameters(flat_pads=False)))
    assert spheres.hand_parameters(2).palm_clearance == pytest.approx(
        hand.parameters.palm_clearance
    )
    # A dexterous hand's derived span (fingers spread flat) is cut; an explicit fraction wins.
    shipped = dg.GraspPlanner(MODELS / "three_finger_hand.sdf")
    assert shipped.aperture_fraction == 0.6
    assert shipped.hand_parameters(3).palm_shape == "ellipse"
    forced = dg.GraspPlanner(hand, dg.PlannerParameters(aperture_fraction=0.5))
    assert forced.hand_parameters(2).max_aperture == pytest.approx(
        0.5 * hand.parameters.max_aperture
    )
