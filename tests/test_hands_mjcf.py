"""Tests of drake_grasp.hands.mjcf: Drake reads a patched MJCF hand the way MuJoCo does."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from conftest import HANDS_DIR, require

from drake_grasp.errors import HandModelError
from drake_grasp.hands.mjcf import TINY_MASS, _resolve_defaults, patch_mjcf
from drake_grasp.hands.model_facts import JointCoupling, JointSpring, LoopClosure

SHADOW = HANDS_DIR / "shadow_hand_mjcf" / "right_hand.xml"
ROBOTIQ = HANDS_DIR / "robotiq_2f85_mjcf" / "2f85.xml"
DRAKE = "http://drake.mit.edu"


def patched(text: str) -> tuple[ET.Element, bool, object]:
    root = ET.fromstring(text)
    changed, facts = patch_mjcf(root, Path("hand.xml"))
    return root, changed, facts


def drake_plant(text: str):
    """The finalized MultibodyPlant Drake parses from MJCF text."""
    from pydrake.all import AddMultibodyPlantSceneGraph, DiagramBuilder, Parser

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModelsFromString(text, "xml")
    plant.Finalize()
    return plant


def to_text(root: ET.Element) -> str:
    return ET.tostring(root, encoding="unicode")


def real_file(path: Path) -> ET.Element:
    return ET.parse(require(path)).getroot()


# ---------------------------------------------------------------------------------------------
# Default classes
# ---------------------------------------------------------------------------------------------

NESTED_AXIS = """<mujoco model="m">
  <default>
    <default class="a">
      <joint axis="1 0 0" range="-1 1"/>
      <default class="b"><position kp="1"/></default>
    </default>
  </default>
  <worldbody>
    <body name="base"><geom size="0.1" mass="1"/>
      <body name="link"><joint name="j" class="b"/><geom size="0.1" mass="1"/></body>
    </body>
  </worldbody>
</mujoco>"""


def test_resolve_defaults_inherits_through_nested_classes():
    root = ET.fromstring("""<mujoco><default>
        <joint damping="1"/>
        <default class="a"><joint axis="1 0 0"/><position kp="3" forcerange="-2 2"/>
          <default class="b"><joint damping="2"/><position ctrlrange="0 1"/></default>
        </default>
      </default></mujoco>""")
    defaults = _resolve_defaults(root)
    assert defaults["main"]["joint"] == {"damping": "1"}
    assert defaults["a"]["joint"] == {"damping": "1", "axis": "1 0 0"}
    assert defaults["b"]["joint"] == {"damping": "2", "axis": "1 0 0"}
    # Actuators share one default per class; a <position> kp becomes its gain and bias.
    assert defaults["b"]["actuator"]["forcerange"] == "-2 2"
    assert defaults["b"]["actuator"]["ctrlrange"] == "0 1"
    assert defaults["b"]["actuator"]["gainprm"] == "3"
    assert defaults["b"]["actuator"]["biasprm"] == "0 -3 0"


def test_resolve_defaults_rejects_bad_classes():
    with pytest.raises(HandModelError, match="no class"):
        _resolve_defaults(ET.fromstring("<mujoco><default><default/></default></mujoco>"))
    with pytest.raises(HandModelError, match="twice"):
        _resolve_defaults(
            ET.fromstring(
                '<mujoco><default><default class="a"/><default class="a"/></default></mujoco>'
            )
        )


def test_inherited_axis_written_explicitly_and_drake_reads_it():
    # The bug is real: Drake itself drops the axis inherited through class "b".
    before = drake_plant(NESTED_AXIS).GetJointByName("j")
    np.testing.assert_allclose(before.revolute_axis(), [0, 0, 1])
    root, changed, facts = patched(NESTED_AXIS)
    assert changed
    joint = root.find(".//joint")
    assert joint.get("axis") == "1 0 0" and joint.get("range") == "-1 1"
    assert any("axis" in n and "1 joint" in n for n in facts.notes)
    after = drake_plant(to_text(root)).GetJointByName("j")
    np.testing.assert_allclose(after.revolute_axis(), [1, 0, 0])
    # MuJoCo's default angle unit is degrees, and Drake agrees.
    np.testing.assert_allclose(after.position_upper_limits(), [np.radians(1)])


def test_childclass_and_explicit_attributes():
    root, _, _ = patched("""<mujoco model="m">
      <default><default class="x"><joint axis="0 1 0" damping="0.5"/></default>
        <default class="y"><joint axis="0 0 -1"/></default></default>
      <worldbody><body name="a" childclass="x"><geom size="0.1"/>
        <body name="b"><joint name="j1"/><geom size="0.1"/></body>
        <body name="c"><joint name="j2" class="y"/><geom size="0.1"/></body>
        <body name="d"><joint name="j3" axis="1 0 0"/><geom size="0.1"/></body>
      </body></worldbody></mujoco>""")
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert joints["j1"].get("axis") == "0 1 0" and joints["j1"].get("damping") == "0.5"
    assert joints["j2"].get("axis") == "0 0 -1" and joints["j2"].get("damping") is None
    assert joints["j3"].get("axis") == "1 0 0"  # the joint's own attribute wins


def test_unknown_class_is_an_error():
    with pytest.raises(HandModelError, match="'nope'"):
        patched(
            '<mujoco><worldbody><body name="a"><joint name="j" class="nope"/></body>'
            "</worldbody></mujoco>"
        )


def test_unchanged_file_and_drake_namespace_survive(tmp_path):
    text = f"""<mujoco model="m" xmlns:drake="{DRAKE}">
      <worldbody><body name="a"><geom size="0.1" drake:foo="1">
        <drake:proximity_properties><drake:mu_static value="0.5"/></drake:proximity_properties>
      </geom></body></worldbody></mujoco>"""
    root, changed, facts = patched(text)
    assert not changed and facts.couplings == () and facts.actuated_joints == ()
    out = tmp_path / "out.xml"
    ET.ElementTree(root).write(out, encoding="utf-8", xml_declaration=True)
    written = out.read_text()
    assert f'xmlns:drake="{DRAKE}"' in written and "drake:mu_static" in written
    again = ET.parse(out).getroot()
    geom = again.find(".//geom")
    assert geom.get(f"{{{DRAKE}}}foo") == "1"
    assert geom.find(f"{{{DRAKE}}}proximity_properties/{{{DRAKE}}}mu_static").get("value") == "0.5"


# ---------------------------------------------------------------------------------------------
# Actuators
# ---------------------------------------------------------------------------------------------

ACTUATED = """<mujoco model="m">
  <default><default class="arm"><position forcerange="-7 7" kp="4"/>
    <default class="arm2"><position ctrlrange="-1 1"/></default></default></default>
  <worldbody><body name="base"><geom size="0.1" mass="1"/>
    <body name="l1"><joint name="j1" axis="1 0 0"/><geom size="0.1" mass="1"/>
      <body name="l2"><joint name="j2"/><geom size="0.1" mass="1"/>
        <body name="l3"><joint name="j3" actuatorfrcrange="-3 3"/><geom size="0.1" mass="1"/>
          <body name="l4"><joint name="j4"/><geom size="0.1" mass="1"/></body>
        </body>
      </body>
    </body>
  </body></worldbody>
  <actuator>
    <position joint="j1" ctrlrange="0 1.57" forcerange="-10 10" kv="0.2"/>
    <position joint="j2" class="arm2"/>
    <motor joint="j3" forcerange="-5 8" gear="2"/>
    <general joint="j4" biastype="affine" gainprm="3" biasprm="0 -30 -2" forcerange="-1 2"/>
  </actuator>
</mujoco>"""


def test_actuator_effort_limits_and_gains():
    _, _, facts = patched(ACTUATED)
    # Drake makes actuators of <motor> and <position> only; it ignores <general>.
    assert facts.actuated_joints == ("j1", "j2", "j3")
    assert facts.effort_limits["j1"] == pytest.approx(10)  # not the ctrlrange 1.57
    assert facts.effort_limits["j2"] == pytest.approx(7)  # forcerange from class "arm"
    assert facts.effort_limits["j3"] == pytest.approx(3)  # actuatorfrcrange < gear * 8
    assert facts.effort_limits["j4"] == pytest.approx(2)
    assert facts.controller_gains["j1"] == pytest.approx((1.0, 0.2))  # MuJoCo's default kp
    assert facts.controller_gains["j2"] == pytest.approx((4.0, 0.0))
    assert facts.controller_gains["j4"] == pytest.approx((30.0, 2.0))
    assert "j3" not in facts.controller_gains
    # Drake reads the ctrlrange as the effort limit: what the facts are there to correct.
    plant = drake_plant(ACTUATED)
    actuator = plant.GetJointActuatorByName(
        next(
            plant.get_joint_actuator(i).name()
            for i in plant.GetJointActuatorIndices()
            if plant.get_joint_actuator(i).joint().name() == "j1"
        )
    )
    assert actuator.effort_limit() == pytest.approx(1.57)


def test_forcelimited_false_and_autolimits_off_mean_no_limit():
    _, _, facts = patched("""<mujoco><compiler autolimits="false"/><worldbody>
      <body name="a"><joint name="j"/><geom size="0.1"/></body></worldbody>
      <actuator><motor joint="j" forcerange="-1 1"/></actuator></mujoco>""")
    assert facts.effort_limits == {}
    _, _, facts = patched("""<mujoco><worldbody>
      <body name="a"><joint name="j"/><geom size="0.1"/></body></worldbody>
      <actuator><motor joint="j" forcerange="-1 1" forcelimited="false"/></actuator></mujoco>""")
    assert facts.effort_limits == {}


def test_actuator_on_unknown_joint_is_an_error():
    with pytest.raises(HandModelError, match="'nope'"):
        patched(
            '<mujoco><worldbody><body name="a"><joint name="j"/></body></worldbody>'
            '<actuator><motor joint="nope"/></actuator></mujoco>'
        )


# ---------------------------------------------------------------------------------------------
# Tendons and equalities
# ---------------------------------------------------------------------------------------------


def chain(n: int, extra: str = "") -> str:
    """An MJCF chain of n hinge joints j0..j{n-1} on bodies b0..b{n-1}, plus ``extra``."""
    body = ""
    for i in reversed(range(n)):
        body = (
            f'<body name="b{i}" pos="0 0 0.1"><joint name="j{i}" axis="1 0 0"/>'
            f'<geom size="0.01" mass="0.1"/>{body}</body>'
        )
    return (
        f'<mujoco model="m"><compiler angle="radian"/><worldbody><body name="base">'
        f'<geom size="0.01" mass="1"/>{body}</body></worldbody>{extra}</mujoco>'
    )


def test_two_joint_tendon_is_an_equal_share_coupling():
    root, _, facts = patched(
        chain(
            2,
            """
      <tendon><fixed name="t"><joint joint="j0" coef="2"/><joint joint="j1" coef="1"/></fixed>
      </tendon>
      <actuator><position tendon="t" kp="3" kv="0.1" forcerange="-4 4"/></actuator>""",
        )
    )
    assert facts.couplings == (JointCoupling("j1", "j0", 2.0, 0.0, "mjcf tendon t"),)
    assert facts.tendon_actuated == ("j0",)
    assert facts.actuated_joints == ()
    # k = c_l + m c_f = 2 + 2 * 1 = 4: effort k F, gains k^2 (kp, kv).
    assert facts.effort_limits["j0"] == pytest.approx(16.0)
    assert facts.controller_gains["j0"] == pytest.approx((48.0, 1.6))
    assert root.find("tendon") is not None  # left for Drake, which ignores it


def test_unactuated_tendon_and_long_tendon_are_not_couplings():
    _, _, facts = patched(
        chain(
            3,
            """
      <tendon><fixed name="t"><joint joint="j0" coef="1"/><joint joint="j1" coef="1"/></fixed>
        <fixed name="u"><joint joint="j0" coef="1"/><joint joint="j1" coef="1"/>
          <joint joint="j2" coef="1"/></fixed></tendon>
      <actuator><motor tendon="u"/></actuator>""",
        )
    )
    assert facts.couplings == () and facts.tendon_actuated == ()
    assert any("tendon 'u'" in n for n in facts.notes)


def test_joint_equality_linear_and_removed():
    root, changed, facts = patched(
        chain(
            2,
            """
      <equality><joint joint1="j1" joint2="j0" polycoef="0.1 -0.5 0 0 0"/></equality>""",
        )
    )
    assert changed and root.find("equality/joint") is None
    assert facts.couplings == (JointCoupling("j1", "j0", -0.5, 0.1, "mjcf equality"),)


def test_joint_equality_nonlinear_fixed_and_refs():
    _, _, facts = patched(
        chain(
            3,
            """
      <equality><joint joint1="j1" joint2="j0" polycoef="0 2 0.5 0 0"/>
        <joint joint1="j2" polycoef="0.3"/></equality>""",
        )
    )
    assert facts.couplings == (
        JointCoupling("j1", "j0", 2.0, 0.0, "mjcf equality"),
        JointCoupling("j2", "", 0.0, 0.3, "mjcf equality"),
    )
    assert any("nonlinear" in n for n in facts.notes)
    # q1 - ref1 = c1 (q0 - ref0) with refs in degrees (MuJoCo's default angle unit).
    _, _, facts = patched("""<mujoco><worldbody><body name="a"><joint name="j0" ref="90"/>
      <body name="b"><joint name="j1" ref="0"/></body></body></worldbody>
      <equality><joint joint1="j1" joint2="j0" polycoef="0 2"/></equality></mujoco>""")
    assert facts.couplings[0].offset == pytest.approx(-np.pi)


def test_joint_equality_inverted_when_joint1_is_actuated():
    _, _, facts = patched(
        chain(
            2,
            """
      <equality><joint joint1="j0" joint2="j1" polycoef="0.2 2"/></equality>
      <actuator><motor joint="j0" forcerange="-1 1"/></actuator>""",
        )
    )
    # q0 = 2 q1 + 0.2, and j0 has the actuator: j1 = 0.5 q0 - 0.1 follows it.
    (coupling,) = facts.couplings
    assert (coupling.follower, coupling.leader) == ("j1", "j0")
    assert coupling.multiplier == pytest.approx(0.5) and coupling.offset == pytest.approx(-0.1)


def test_equality_wins_over_tendon_for_the_same_joints():
    _, _, facts = patched(
        chain(
            2,
            """
      <tendon><fixed name="split"><joint joint="j0" coef="0.5"/><joint joint="j1" coef="0.5"/>
      </fixed></tendon>
      <equality><joint joint1="j0" joint2="j1" polycoef="0 1 0 0 0"/></equality>
      <actuator><general tendon="split" forcerange="-5 5" biastype="affine"
        biasprm="0 -100 -10"/></actuator>""",
        )
    )
    assert facts.couplings == (JointCoupling("j1", "j0", 1.0, 0.0, "mjcf equality"),)
    assert facts.tendon_actuated == ("j0",)
    assert facts.effort_limits == {"j0": pytest.approx(5.0)}
    assert facts.controller_gains["j0"] == pytest.approx((100.0, 10.0))


def test_connect_weld_and_inactive():
    root, _, facts = patched(
        chain(
            2,
            """
      <equality><connect body1="b1" body2="base" anchor="0 0.1 0.2"/>
        <connect body1="b0" body2="b1" anchor="0 0 0" active="false"/>
        <weld body1="b0" body2="b1"/></equality>""",
        )
    )
    assert facts.closures == (LoopClosure("b1", "base", (0.0, 0.1, 0.2), "mjcf connect"),)
    assert [e.tag for e in root.find("equality")] == ["weld"]
    assert any("weld" in n for n in facts.notes) and any("inactive" in n for n in facts.notes)
    with pytest.raises(HandModelError, match="'nope'"):
        patched(chain(1, '<equality><connect body1="nope" body2="b0" anchor="0 0 0"/></equality>'))


# ---------------------------------------------------------------------------------------------
# Meshes and masses
# ---------------------------------------------------------------------------------------------


def test_meshes_named_after_their_files():
    root, changed, _ = patched("""<mujoco><asset>
      <mesh file="meshes/base.stl"/><mesh name="keep" file="x.stl"/><mesh file="a.b.obj"/>
      </asset><worldbody/></mujoco>""")
    assert changed
    assert [m.get("name") for m in root.iter("mesh")] == ["base", "keep", "a.b"]


def test_zero_and_missing_masses():
    root, changed, facts = patched("""<mujoco model="m">
      <default><default class="pad"><geom mass="0"/></default></default>
      <worldbody><body name="base"><geom class="pad" size="0.1"/>
        <body name="zero"><joint name="j0"/><inertial pos="0 0 0" mass="0" diaginertia="1 1 1"/>
          <body name="pads"><geom class="pad" size="0.1"/>
            <body name="padded"><inertial pos="0 0 0" mass="0.1" diaginertia="1e-5 1e-5 1e-5"/>
              <geom class="pad" size="0.1"/></body>
            <body name="visual"><geom size="0.1"/></body>
          </body>
        </body>
      </body></worldbody></mujoco>""")
    assert changed
    bodies = {b.get("name"): b for b in root.iter("body")}
    assert float(bodies["zero"].find("inertial").get("mass")) == TINY_MASS
    # Massless through its class, below a joint: gets a tiny inertia.
    assert float(bodies["pads"].find("inertial").get("mass")) == TINY_MASS
    assert bodies["padded"].find("inertial").get("mass") == "0.1"
    assert bodies["visual"].find("inertial") is None  # its geom has density 1000
    assert bodies["base"].find("inertial") is None  # welded to the world: may be massless
    assert sum("mass" in n for n in facts.notes) == 2
    plant = drake_plant(to_text(root))  # Drake would abort on mass="0"
    assert plant.GetBodyByName("pads").default_mass() == pytest.approx(TINY_MASS)


# ---------------------------------------------------------------------------------------------
# Joint springs
# ---------------------------------------------------------------------------------------------

SPRINGS = """<mujoco model="m"><compiler angle="{angle}"/>
  <default><default class="spring"><joint stiffness="0.5" springref="{ref}"/></default></default>
  <worldbody><body name="base"><geom size="0.1" mass="1"/>
    <body name="a"><joint name="hinge" class="spring" axis="1 0 0"/>
      <geom size="0.1" mass="1"/></body>
    <body name="b"><joint name="slide" type="slide" stiffness="20" springref="0.01"/>
      <geom size="0.1" mass="1"/></body>
    <body name="c"><joint name="free" type="hinge"/><geom size="0.1" mass="1"/></body>
  </body></worldbody></mujoco>"""


@pytest.mark.parametrize("angle, ref", [("radian", "1.5"), ("degree", "90")])
def test_joint_springs_read_through_classes_in_radians(angle, ref):
    _, _, facts = patched(SPRINGS.format(angle=angle, ref=ref))
    expected = 1.5 if angle == "radian" else np.pi / 2
    assert facts.springs == (
        JointSpring("hinge", 0.5, pytest.approx(expected), "mjcf stiffness"),
        JointSpring("slide", 20.0, 0.01, "mjcf stiffness"),
    )


def test_joint_springs_become_drake_force_elements():
    """Drake's parser drops stiffness; apply_model_facts adds the spring, and its torque at a
    known angle is MuJoCo's -k (q - springref)."""
    from pydrake.all import (
        AddMultibodyPlantSceneGraph,
        DiagramBuilder,
        ForceElementIndex,
        MultibodyForces,
        Parser,
        PrismaticSpring,
        RevoluteSpring,
    )

    from drake_grasp.hands.parsing import apply_model_facts

    root, _, facts = patched(SPRINGS.format(angle="radian", ref="1.5"))
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    (instance,) = Parser(plant).AddModelsFromString(to_text(root), "xml")
    notes = apply_model_facts(plant, instance, facts)
    plant.Finalize()
    assert any("joint springs" in n and "hinge" in n for n in notes)
    elements = [
        plant.get_force_element(ForceElementIndex(k)) for k in range(plant.num_force_elements())
    ]
    kinds = {type(e).__name__: e for e in elements}
    assert isinstance(kinds["RevoluteSpring"], RevoluteSpring)
    assert isinstance(kinds["PrismaticSpring"], PrismaticSpring)
    context = plant.CreateDefaultContext()
    hinge, slide = plant.GetJointByName("hinge"), plant.GetJointByName("slide")
    hinge.set_angle(context, 0.5)
    slide.set_translation(context, 0.03)
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(context, forces)
    tau = forces.generalized_forces()
    assert tau[hinge.velocity_start()] == pytest.approx(-0.5 * (0.5 - 1.5))
    assert tau[slide.velocity_start()] == pytest.approx(-20.0 * (0.03 - 0.01))


# ---------------------------------------------------------------------------------------------
# The real hands
# ---------------------------------------------------------------------------------------------


def test_shadow_hand():
    root = real_file(SHADOW)
    changed, facts = patch_mjcf(root, SHADOW)
    assert changed
    fingers = ("FF", "MF", "RF", "LF")
    assert {(c.follower, c.leader, c.multiplier) for c in facts.couplings} == {
        (f"rh_{f}J1", f"rh_{f}J2", 1.0) for f in fingers
    }
    assert set(facts.tendon_actuated) == {f"rh_{f}J2" for f in fingers}
    for f in fingers:
        # forcerange -1 1 from class right_hand on each joint of the tendon: 1 + 1 on J2.
        assert facts.effort_limits[f"rh_{f}J2"] == pytest.approx(2.0)
        assert facts.controller_gains[f"rh_{f}J2"] == pytest.approx((2.0, 0.0))
    assert facts.effort_limits["rh_WRJ2"] == pytest.approx(10.0)
    assert facts.effort_limits["rh_THJ4"] == pytest.approx(2.0)
    assert facts.effort_limits["rh_FFJ3"] == pytest.approx(1.0)
    assert len(facts.actuated_joints) == 16
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert joints["rh_THJ4"].get("axis") == "1 0 0"  # class thproximal has none of its own
    assert joints["rh_FFJ4"].get("axis") == "0 -1 0"
    assert all(m.get("name") for m in root.iter("mesh") if m.get("file"))


def test_shadow_hand_parsed_by_drake(tmp_path):
    root = real_file(SHADOW)
    patch_mjcf(root, SHADOW)
    # The copy lives elsewhere: point its mesh directory at the original's.
    compiler = root.find("compiler")
    compiler.set("meshdir", str(SHADOW.parent / compiler.get("meshdir", "")))
    out = tmp_path / "right_hand.xml"
    ET.ElementTree(root).write(out, encoding="utf-8", xml_declaration=True)
    from pydrake.all import AddMultibodyPlantSceneGraph, DiagramBuilder, Parser

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModels(str(out))
    plant.Finalize()
    np.testing.assert_allclose(plant.GetJointByName("rh_THJ4").revolute_axis(), [1, 0, 0])


def test_robotiq_2f85():
    root = real_file(ROBOTIQ)
    changed, facts = patch_mjcf(root, ROBOTIQ)
    assert changed
    assert facts.couplings == (
        JointCoupling("left_driver_joint", "right_driver_joint", 1.0, 0.0, "mjcf equality"),
    )
    assert {(c.body_a, c.body_b) for c in facts.closures} == {
        ("right_follower", "right_coupler"),
        ("left_follower", "left_coupler"),
    }
    assert facts.tendon_actuated == ("right_driver_joint",)
    assert facts.effort_limits == {"right_driver_joint": pytest.approx(5.0)}
    assert facts.controller_gains["right_driver_joint"] == pytest.approx((100.0, 10.0))
    assert facts.actuated_joints == ()
    assert {(s.joint, s.stiffness, s.reference) for s in facts.springs} == {
        ("right_spring_link_joint", 0.05, 2.62),
        ("left_spring_link_joint", 0.05, 2.62),
    }
    assert root.find("equality/joint") is None and root.find("equality/connect") is None
    assert {m.get("name") for m in root.iter("mesh") if m.get("file")} >= {"base", "pad"}
    # The pads' geoms are massless by class, but the pad body has an inertial of its own.
    pad = next(b for b in root.iter("body") if b.get("name") == "right_pad")
    assert len(pad.findall("inertial")) == 1 and pad.find("inertial").get("mass") == "0.0035"
