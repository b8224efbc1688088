"""Generator of the hand models shipped in ``models/sdf/`` (and of test copies in other formats).

Every shipped hand is written from a small geometric specification (:class:`HandSpec`): palm box,
finger bases, link lengths and radii, joint axes, limits, efforts, damping and PD gains. The
SDFormat files in ``models/sdf/`` are this module's output, committed so that they can be read
without running Python; ``tests/test_hand_models.py`` checks that they equal what :func:`main`
writes. Regenerate them with::

    python -m drake_grasp.hands.shipped_models            # writes models/sdf/*.sdf
    python -m drake_grasp.hands.shipped_models --check    # exit 1 if a committed file differs

Conventions of every generated hand (a right hand):

* The palm body ``palm`` has its origin at the wrist; +z points from the wrist towards the
  fingers, +x out of the palm's grasping face (the palm normal), +y across the palm towards the
  thumb. A frame ``palm_frame`` sits on the centre of the grasping face with the same axes.
* A finger ``f`` is the chain ``palm -> f_knuckle -> f_proximal -> f_middle -> f_distal`` with
  joints ``f_abduction`` (about the palm normal), ``f_mcp``, ``f_pip``, ``f_dip`` (flexion,
  positive curls the finger towards the palm). The thumb is ``palm -> thumb_base ->
  thumb_metacarpal -> thumb_proximal -> thumb_distal`` with ``thumb_cmc_abduction`` (palmar
  abduction, lifts the thumb in front of the palm), ``thumb_cmc_rotation`` (axial rotation of
  the metacarpal, turns the thumb pad towards the fingers' pads: opposition) or, for a
  specification without ``thumb_twist``, ``thumb_cmc_flexion`` (swings it across the palm),
  ``thumb_mcp`` and ``thumb_ip``. A finger's MCP joint may sit ``knuckle_length`` beyond its
  abduction axis.
* Collision geometry: a box palm, capsule phalanges, and a sphere ``<f>_fingertip`` on each
  distal link; a frame ``<f>_tip`` marks the fingertip sphere's centre. Visual geometry repeats
  the primitives with colours.
* Every joint has an actuator (SDFormat ``<effort>`` limit) with ``<drake:controller_gains>`` for
  Drake's PD-controlled actuators (discrete plants with the SAP or lagged contact solver).

Nothing in :mod:`drake_grasp.hand` relies on these names or conventions: the hand description
is derived from the geometry and kinematics alone, as it is for third-party hands.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Density of the phalanges and palm (kg/m^3), about that of a human hand.
TISSUE_DENSITY = 1100.0
REPO_ROOT = Path(__file__).resolve().parents[2]
MODEL_DIR = REPO_ROOT / "models" / "sdf"
TEST_DATA_DIR = REPO_ROOT / "tests" / "data"

_SKIN = "0.87 0.72 0.62 1"
_TIP = "0.80 0.45 0.40 1"
_PALM = "0.75 0.62 0.55 1"


@dataclass(frozen=True)
class JointSpec:
    """A revolute joint: axis in the child link frame (= joint frame), limits in radians, effort
    limit in N m, viscous damping in N m s/rad, PD gains (N m/rad, N m s/rad)."""

    name: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    damping: float
    kp: float
    kd: float
    velocity: float = 6.0


@dataclass(frozen=True)
class LinkSpec:
    """A link: its pose in the parent link (translation, roll-pitch-yaw), the joint that connects
    it to its parent, a capsule along +z of the link frame (from z=0 to z=length) and an optional
    fingertip sphere on the +z axis."""

    name: str
    parent: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    joint: JointSpec
    length: float = 0.0
    radius: float = 0.0
    tip_radius: float = 0.0
    tip_z: float = 0.0


@dataclass(frozen=True)
class FingerSpec:
    """A finger (or the thumb) as the generator builds it.

    ``base`` is the position of its first joint in the palm frame, ``tilt`` the angle (rad) about
    the palm normal between +z and the finger's straight direction (towards +y is positive),
    ``lengths`` the three phalanx lengths (joint to joint, the last to the fingertip's far end),
    ``radii`` the capsule radii, ``tip_radius`` the fingertip sphere radius. ``limits`` are
    (lower, upper) for the four joints, ``efforts`` their effort limits. ``knuckle_length`` (a
    finger) is the distance from the abduction axis to the MCP joint along the finger (the
    knuckle link, without collision geometry). ``thumb_twist`` (the thumb) makes its second joint
    an axial rotation of the metacarpal (about the straight thumb's axis, which turns the pad
    towards the fingers: opposition) instead of a flexion across the palm."""

    name: str
    base: tuple[float, float, float]
    tilt: float
    lengths: tuple[float, float, float]
    radii: tuple[float, float, float]
    tip_radius: float
    limits: tuple[tuple[float, float], ...]
    efforts: tuple[float, float, float, float]
    damping: float = 0.02
    is_thumb: bool = False
    knuckle_length: float = 0.0
    thumb_twist: bool = False


@dataclass(frozen=True)
class HandSpec:
    """A generated hand: a palm box (thickness along x, width along y, length along z; the box
    spans z in [0, length]) centred at ``palm_center_y`` across, and its fingers."""

    name: str
    description: str
    palm_size: tuple[float, float, float]
    fingers: tuple[FingerSpec, ...]
    palm_center_y: float = 0.0
    palm_mass: float = 0.0
    gain_angle: float = 0.1
    notes: tuple[str, ...] = field(default_factory=tuple)

    def links(self) -> list[LinkSpec]:
        """The links below the palm, in tree order."""
        out: list[LinkSpec] = []
        for finger in self.fingers:
            out.extend(_finger_links(finger, self.gain_angle))
        return out


DEG = math.pi / 180.0

# Human-sized fingers (lengths: proximal, middle, distal phalanx to the fingertip).
_HUMAN_FINGER_LIMITS = ((-0.35, 0.35), (0.0, 90 * DEG), (0.0, 100 * DEG), (0.0, 80 * DEG))
# Thumb: CMC palmar abduction 11-80 deg, axial rotation (pronation in opposition) -6..69 deg,
# MCP flexion 0-60 deg, IP flexion 0-80 deg.
_HUMAN_THUMB_LIMITS = ((0.2, 1.4), (-0.1, 1.2), (0.0, 60 * DEG), (0.0, 80 * DEG))
#: The unabducted thumb lies in the palm plane, 60 degrees from the fingers' direction.
_THUMB_TILT = 60 * DEG
#: Fingers splay outwards as a hand's fingers spread around a ball.
_HUMAN_SPLAY = 6 * DEG


def _reach(finger: FingerSpec) -> float:
    """Distance from a straight finger's first joint to its fingertip sphere's centre."""
    return finger.knuckle_length + sum(finger.lengths) - finger.tip_radius


def _balanced(fingers: tuple[FingerSpec, ...], name: str) -> tuple[FingerSpec, ...]:
    """``fingers`` with finger ``name``'s tilt set so that the straight non-thumb fingers'
    tips, seen from their bases, have no net sideways offset: their mean direction (which
    :mod:`drake_grasp.hand` takes as the forward axis) stays +z however the others splay."""
    from dataclasses import replace

    others = [f for f in fingers if not f.is_thumb and f.name != name]
    target = next(f for f in fingers if f.name == name)
    offset = sum(_reach(f) * math.sin(f.tilt) for f in others)
    tilt = -math.asin(offset / _reach(target))
    return tuple(replace(f, tilt=tilt) if f.name == name else f for f in fingers)


def _human_finger(
    name: str, y: float, lengths: tuple[float, float, float], tilt: float = 0.0, scale: float = 1.0
) -> FingerSpec:
    return FingerSpec(
        name=name,
        base=(0.0, y, 0.090 * scale),
        tilt=tilt,
        lengths=tuple(round(v * scale, 5) for v in lengths),
        radii=tuple(round(v * scale, 5) for v in (0.0085, 0.0080, 0.0075)),
        tip_radius=round(0.0090 * scale, 5),
        limits=_HUMAN_FINGER_LIMITS,
        efforts=(0.6, 1.5, 1.0, 0.5),
    )


def _human_thumb(y: float = 0.026, scale: float = 1.0) -> FingerSpec:
    return FingerSpec(
        name="thumb",
        base=(0.004, y, 0.022 * scale),
        tilt=_THUMB_TILT,
        lengths=tuple(round(v * scale, 5) for v in (0.046, 0.032, 0.028)),
        radii=tuple(round(v * scale, 5) for v in (0.0110, 0.0095, 0.0085)),
        tip_radius=round(0.0095 * scale, 5),
        limits=_HUMAN_THUMB_LIMITS,
        efforts=(2.0, 2.0, 1.2, 0.6),
        is_thumb=True,
        thumb_twist=True,
    )


HUMAN_HAND = HandSpec(
    name="human_hand",
    description="Anthropomorphic right hand of adult human size: thumb and four fingers, 20 "
    "revolute joints.",
    palm_size=(0.030, 0.088, 0.090),
    palm_mass=0.25,
    fingers=_balanced(
        (
            _human_thumb(),
            _human_finger("index", 0.033, (0.045, 0.025, 0.020), _HUMAN_SPLAY),
            _human_finger("middle", 0.011, (0.050, 0.030, 0.022)),
            _human_finger("ring", -0.011, (0.047, 0.028, 0.021), -_HUMAN_SPLAY / 2),
            _human_finger("little", -0.033, (0.037, 0.020, 0.019), -_HUMAN_SPLAY),
        ),
        "middle",
    ),
)

_ALLEGRO_LIMITS = ((-0.47, 0.47), (0.0, 1.61), (0.0, 1.709), (0.0, 1.618))
# Thumb: palmar abduction (swings the thumb from the palm's side out in front of it), axial
# rotation of the metacarpal (turns the pad towards the fingers), MCP and IP flexion.
_ALLEGRO_THUMB_LIMITS = ((0.263, 1.396), (-0.105, 1.163), (0.0, 1.644), (0.0, 1.719))
#: Fingers of the four-finger hand: 38 mm apart, the outer two splayed 10 degrees outwards (a
#: spherical grasp spreads the fingertips; their pads can then face a ball's surface).
_FOUR_FINGER_SPACING = 0.038
_FOUR_FINGER_SPLAY = 10 * DEG


def _allegro_finger(name: str, y: float, tilt: float = 0.0, z: float = 0.089) -> FingerSpec:
    # The abduction axis sits 11 mm under the palm face, 16.4 mm before the MCP joint.
    return FingerSpec(
        name=name,
        base=(0.009, y, z),
        tilt=tilt,
        lengths=(0.054, 0.0384, 0.0387),
        radii=(0.0100, 0.0100, 0.0100),
        tip_radius=0.012,
        limits=_ALLEGRO_LIMITS,
        efforts=(0.7, 0.7, 0.7, 0.7),
        damping=0.015,
        knuckle_length=0.0164,
    )


FOUR_FINGER_HAND = HandSpec(
    name="four_finger_hand",
    description="Four-finger right hand of Allegro size (thumb and three fingers, 16 revolute "
    "joints, 12 mm fingertip spheres); an original design, not the Allegro model.",
    palm_size=(0.0408, 0.113, 0.105),
    palm_mass=0.40,
    fingers=(
        # The thumb leaves the palm at its side near the wrist, pointing sideways (5 degrees
        # towards the wrist) when not abducted, as on the Allegro hand.
        FingerSpec(
            name="thumb",
            base=(-0.006, 0.017, 0.022),
            tilt=95 * DEG,
            lengths=(0.0577, 0.0514, 0.0543),
            radii=(0.0120, 0.0100, 0.0100),
            tip_radius=0.012,
            limits=_ALLEGRO_THUMB_LIMITS,
            efforts=(0.7, 0.7, 0.7, 0.7),
            damping=0.015,
            is_thumb=True,
            thumb_twist=True,
        ),
        _allegro_finger("index", _FOUR_FINGER_SPACING, _FOUR_FINGER_SPLAY),
        _allegro_finger("middle", 0.0, 0.0, 0.0912),
        _allegro_finger("ring", -_FOUR_FINGER_SPACING, -_FOUR_FINGER_SPLAY),
    ),
)

THREE_FINGER_HAND = HandSpec(
    name="three_finger_hand",
    description="Three-finger right hand of human size (thumb, index and middle finger, 12 "
    "revolute joints).",
    palm_size=(0.030, 0.066, 0.090),
    palm_center_y=0.010,
    palm_mass=0.20,
    fingers=_balanced(
        (
            _human_thumb(y=0.026),
            _human_finger("index", 0.028, (0.045, 0.025, 0.020), _HUMAN_SPLAY),
            _human_finger("middle", 0.002, (0.050, 0.030, 0.022)),
        ),
        "middle",
    ),
)

TWO_FINGER_PINCH = HandSpec(
    name="two_finger_pinch",
    description="Two-finger pinch hand of human size (thumb and index finger, 8 revolute joints).",
    palm_size=(0.030, 0.050, 0.090),
    palm_center_y=0.012,
    palm_mass=0.15,
    fingers=(
        _human_thumb(y=0.026),
        _human_finger("index", 0.022, (0.045, 0.025, 0.020)),
    ),
)

#: Every shipped hand, by file stem.
SHIPPED_HANDS: dict[str, HandSpec] = {
    spec.name: spec for spec in (HUMAN_HAND, FOUR_FINGER_HAND, THREE_FINGER_HAND, TWO_FINGER_PINCH)
}
#: The hand whose URDF and MJCF copies are written to tests/data.
TEST_FORMAT_HAND = THREE_FINGER_HAND


def _gain(effort: float, angle: float) -> tuple[float, float]:
    kp = round(effort / angle, 3)
    return kp, round(0.01 * kp, 4)


def _finger_links(finger: FingerSpec, gain_angle: float) -> list[LinkSpec]:
    f = finger.name
    lengths, radii = finger.lengths, finger.radii
    gains = [_gain(e, gain_angle) for e in finger.efforts]

    def joint(i: int, suffix: str, axis: tuple[float, float, float]) -> JointSpec:
        lo, hi = finger.limits[i]
        return JointSpec(
            f"{f}_{suffix}",
            axis,
            round(lo, 6),
            round(hi, 6),
            finger.efforts[i],
            finger.damping,
            *gains[i],
        )

    tip_z = round(lengths[2] - finger.tip_radius, 6)
    x_axis, y_axis = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    if finger.is_thumb:
        # The thumb frame: z along the straight thumb (tilted by `tilt` from +z towards +y in the
        # palm plane), x the palm normal, y = z cross x, the palmar abduction axis.
        names = ("base", "metacarpal", "proximal", "distal")
        if finger.thumb_twist:
            suffixes = ("cmc_abduction", "cmc_rotation", "mcp", "ip")
            axes = (y_axis, (0.0, 0.0, 1.0), x_axis, x_axis)
        else:
            suffixes = ("cmc_abduction", "cmc_flexion", "mcp", "ip")
            axes = (y_axis, x_axis, x_axis, x_axis)
        rpy = (-finger.tilt, 0.0, 0.0)
    else:
        names = ("knuckle", "proximal", "middle", "distal")
        suffixes = ("abduction", "mcp", "pip", "dip")
        axes = (x_axis, y_axis, y_axis, y_axis)
        rpy = (-finger.tilt, 0.0, 0.0)
    links = [
        LinkSpec(f"{f}_{names[0]}", "palm", finger.base, rpy, joint(0, suffixes[0], axes[0])),
        LinkSpec(
            f"{f}_{names[1]}",
            f"{f}_{names[0]}",
            (0.0, 0.0, finger.knuckle_length),
            (0.0, 0.0, 0.0),
            joint(1, suffixes[1], axes[1]),
            lengths[0],
            radii[0],
        ),
        LinkSpec(
            f"{f}_{names[2]}",
            f"{f}_{names[1]}",
            (0.0, 0.0, lengths[0]),
            (0.0, 0.0, 0.0),
            joint(2, suffixes[2], axes[2]),
            lengths[1],
            radii[1],
        ),
        LinkSpec(
            f"{f}_{names[3]}",
            f"{f}_{names[2]}",
            (0.0, 0.0, lengths[1]),
            (0.0, 0.0, 0.0),
            joint(3, suffixes[3], axes[3]),
            tip_z,
            radii[2],
            finger.tip_radius,
            tip_z,
        ),
    ]
    return links


def _capsule_inertia(
    length: float, radius: float
) -> tuple[float, tuple[float, float, float], tuple[float, float, float]]:
    """Mass, centre of mass and principal moments of a solid capsule segment from z=0 to z=length
    (approximated as a cylinder of length + radius), or of a small knuckle when length is 0."""
    if length <= 0.0:
        mass = 0.005
        moment = 2.0 / 5.0 * mass * 0.006**2
        return mass, (0.0, 0.0, 0.0), (moment, moment, moment)
    effective = length + radius
    mass = TISSUE_DENSITY * math.pi * radius**2 * effective
    ixx = mass * (3 * radius**2 + effective**2) / 12.0
    izz = mass * radius**2 / 2.0
    return mass, (0.0, 0.0, length / 2.0), (ixx, ixx, izz)


def _box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    x, y, z = size
    return (
        mass * (y * y + z * z) / 12.0,
        mass * (x * x + z * z) / 12.0,
        mass * (x * x + y * y) / 12.0,
    )


def _link_mass(
    link: LinkSpec,
) -> tuple[float, tuple[float, float, float], tuple[float, float, float]]:
    mass, com, moments = _capsule_inertia(link.length, link.radius)
    if link.tip_radius > 0:
        tip_mass = TISSUE_DENSITY * 4.0 / 3.0 * math.pi * link.tip_radius**3
        total = mass + tip_mass
        com_z = (mass * com[2] + tip_mass * link.tip_z) / total
        ixx = (
            moments[0]
            + mass * (com[2] - com_z) ** 2
            + 0.4 * tip_mass * link.tip_radius**2
            + tip_mass * (link.tip_z - com_z) ** 2
        )
        izz = moments[2] + 0.4 * tip_mass * link.tip_radius**2
        return total, (0.0, 0.0, com_z), (ixx, ixx, izz)
    return mass, com, moments


def _f(value: float) -> str:
    text = f"{value:.6g}"
    return "0" if text in ("-0", "0") else text


def _v(values: tuple[float, ...] | list[float] | np.ndarray) -> str:
    return " ".join(_f(float(v)) for v in values)


def palm_face_center(spec: HandSpec) -> tuple[float, float, float]:
    """The centre of the palm's grasping face (+x side of the palm box) in the palm frame."""
    return (spec.palm_size[0] / 2.0, spec.palm_center_y, spec.palm_size[2] / 2.0)


# ----------------------------------------------------------------------------------------------
# SDFormat
# ----------------------------------------------------------------------------------------------


def _sdf_inertial(
    mass: float, com: tuple[float, float, float], moments: tuple[float, float, float], indent: str
) -> list[str]:
    return [
        f"{indent}<inertial>",
        f"{indent}  <pose>{_v(com)} 0 0 0</pose>",
        f"{indent}  <mass>{_f(mass)}</mass>",
        f"{indent}  <inertia>",
        f"{indent}    <ixx>{_f(moments[0])}</ixx><iyy>{_f(moments[1])}</iyy>"
        f"<izz>{_f(moments[2])}</izz>",
        f"{indent}    <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz>",
        f"{indent}  </inertia>",
        f"{indent}</inertial>",
    ]


def _sdf_geometry(
    kind: str, name: str, pose: tuple[float, ...], shape: str, color: str, indent: str
) -> list[str]:
    lines = [
        f'{indent}<{kind} name="{name}">',
        f"{indent}  <pose>{_v(pose)}</pose>",
        f"{indent}  <geometry>{shape}</geometry>",
    ]
    if kind == "visual":
        lines.append(f"{indent}  <material><diffuse>{color}</diffuse></material>")
    lines.append(f"{indent}</{kind}>")
    return lines


def to_sdf(spec: HandSpec) -> str:
    """The SDFormat 1.9 text of a generated hand."""
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by drake_grasp/hands/shipped_models.py; do not edit by hand: change the",
        "     specification there and run `python -m drake_grasp.hands.shipped_models`. -->",
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
        f'  <model name="{spec.name}">',
        f"    <!-- {spec.description} -->",
        '    <link name="palm">',
    ]
    size = spec.palm_size
    centre = (0.0, spec.palm_center_y, size[2] / 2.0)
    out += _sdf_inertial(spec.palm_mass, centre, _box_inertia(spec.palm_mass, size), "      ")
    box = f"<box><size>{_v(size)}</size></box>"
    out += _sdf_geometry("collision", "palm_collision", (*centre, 0, 0, 0), box, "", "      ")
    out += _sdf_geometry("visual", "palm_visual", (*centre, 0, 0, 0), box, _PALM, "      ")
    out.append("    </link>")
    out.append('    <frame name="palm_frame" attached_to="palm">')
    out.append(f"      <pose>{_v(palm_face_center(spec))} 0 0 0</pose>")
    out.append("    </frame>")
    for link in spec.links():
        out.append(f'    <link name="{link.name}">')
        out.append(f'      <pose relative_to="{link.parent}">{_v(link.xyz)} {_v(link.rpy)}</pose>')
        out += _sdf_inertial(*_link_mass(link), "      ")
        if link.length > 0:
            capsule = (
                f"<capsule><radius>{_f(link.radius)}</radius>"
                f"<length>{_f(link.length)}</length></capsule>"
            )
            pose = (0, 0, link.length / 2.0, 0, 0, 0)
            out += _sdf_geometry("collision", f"{link.name}_collision", pose, capsule, "", "      ")
            out += _sdf_geometry("visual", f"{link.name}_visual", pose, capsule, _SKIN, "      ")
        if link.tip_radius > 0:
            finger = link.name.rsplit("_", 1)[0]
            sphere = f"<sphere><radius>{_f(link.tip_radius)}</radius></sphere>"
            pose = (0, 0, link.tip_z, 0, 0, 0)
            out += _sdf_geometry("collision", f"{finger}_fingertip", pose, sphere, "", "      ")
            out += _sdf_geometry(
                "visual", f"{finger}_fingertip_visual", pose, sphere, _TIP, "      "
            )
        out.append("    </link>")
        j = link.joint
        out += [
            f'    <joint name="{j.name}" type="revolute">',
            f"      <parent>{link.parent}</parent>",
            f"      <child>{link.name}</child>",
            "      <axis>",
            f"        <xyz>{_v(j.axis)}</xyz>",
            f"        <limit><lower>{_f(j.lower)}</lower><upper>{_f(j.upper)}</upper>"
            f"<effort>{_f(j.effort)}</effort><velocity>{_f(j.velocity)}</velocity></limit>",
            f"        <dynamics><damping>{_f(j.damping)}</damping></dynamics>",
            "      </axis>",
            f'      <drake:controller_gains p="{_f(j.kp)}" d="{_f(j.kd)}"/>',
            "    </joint>",
        ]
        if link.tip_radius > 0:
            finger = link.name.rsplit("_", 1)[0]
            out += [
                f'    <frame name="{finger}_tip" attached_to="{link.name}">',
                f"      <pose>0 0 {_f(link.tip_z)} 0 0 0</pose>",
                "    </frame>",
            ]
    out += ["  </model>", "</sdf>", ""]
    return "\n".join(out)


# ----------------------------------------------------------------------------------------------
# URDF and MJCF copies (tests/data), same kinematics and geometry
# ----------------------------------------------------------------------------------------------


def to_urdf(spec: HandSpec) -> str:
    """The URDF text of a generated hand (Drake's URDF parser reads ``<capsule>``)."""
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by drake_grasp/hands/shipped_models.py (URDF copy of a shipped hand). -->",
        f'<robot name="{spec.name}" xmlns:drake="http://drake.mit.edu">',
    ]

    def inertial(mass: float, com: tuple[float, ...], moments: tuple[float, ...]) -> list[str]:
        return [
            "    <inertial>",
            f'      <origin xyz="{_v(com)}" rpy="0 0 0"/>',
            f'      <mass value="{_f(mass)}"/>',
            f'      <inertia ixx="{_f(moments[0])}" iyy="{_f(moments[1])}" '
            f'izz="{_f(moments[2])}" ixy="0" ixz="0" iyz="0"/>',
            "    </inertial>",
        ]

    def geometry(kind: str, name: str, xyz: tuple[float, ...], shape: str, color: str) -> list[str]:
        lines = [
            f'    <{kind} name="{name}">',
            f'      <origin xyz="{_v(xyz)}" rpy="0 0 0"/>',
            f"      <geometry>{shape}</geometry>",
        ]
        if kind == "visual":
            lines.append(f'      <material name="{name}_color"><color rgba="{color}"/></material>')
        lines.append(f"    </{kind}>")
        return lines

    size = spec.palm_size
    centre = (0.0, spec.palm_center_y, size[2] / 2.0)
    out.append('  <link name="palm">')
    out += inertial(spec.palm_mass, centre, _box_inertia(spec.palm_mass, size))
    box = f'<box size="{_v(size)}"/>'
    out += geometry("collision", "palm_collision", centre, box, "")
    out += geometry("visual", "palm_visual", centre, box, _PALM)
    out.append("  </link>")
    for link in spec.links():
        out.append(f'  <link name="{link.name}">')
        out += inertial(*_link_mass(link))
        if link.length > 0:
            capsule = f'<capsule radius="{_f(link.radius)}" length="{_f(link.length)}"/>'
            out += geometry(
                "collision", f"{link.name}_collision", (0, 0, link.length / 2), capsule, ""
            )
            out += geometry(
                "visual", f"{link.name}_visual", (0, 0, link.length / 2), capsule, _SKIN
            )
        if link.tip_radius > 0:
            finger = link.name.rsplit("_", 1)[0]
            sphere = f'<sphere radius="{_f(link.tip_radius)}"/>'
            out += geometry("collision", f"{finger}_fingertip", (0, 0, link.tip_z), sphere, "")
            out += geometry(
                "visual", f"{finger}_fingertip_visual", (0, 0, link.tip_z), sphere, _TIP
            )
        out.append("  </link>")
        j = link.joint
        out += [
            f'  <joint name="{j.name}" type="revolute">',
            f'    <parent link="{link.parent}"/>',
            f'    <child link="{link.name}"/>',
            f'    <origin xyz="{_v(link.xyz)}" rpy="{_v(link.rpy)}"/>',
            f'    <axis xyz="{_v(j.axis)}"/>',
            f'    <limit lower="{_f(j.lower)}" upper="{_f(j.upper)}" effort="{_f(j.effort)}" '
            f'velocity="{_f(j.velocity)}"/>',
            f'    <dynamics damping="{_f(j.damping)}"/>',
            "  </joint>",
            f'  <transmission name="{j.name}_transmission">',
            "    <type>transmission_interface/SimpleTransmission</type>",
            f'    <joint name="{j.name}"/>',
            f'    <actuator name="{j.name}"><mechanicalReduction>1</mechanicalReduction>'
            f'<drake:controller_gains p="{_f(j.kp)}" d="{_f(j.kd)}"/></actuator>',
            "  </transmission>",
        ]
    out += ["</robot>", ""]
    return "\n".join(out)


def _quat_from_rpy(rpy: tuple[float, float, float]) -> tuple[float, float, float, float]:
    r, p, y = (a / 2.0 for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def to_mjcf(spec: HandSpec) -> str:
    """The MuJoCo MJCF text of a generated hand (radians, explicit inertials, motors)."""
    children: dict[str, list[LinkSpec]] = {}
    for link in spec.links():
        children.setdefault(link.parent, []).append(link)
    size = spec.palm_size
    centre = (0.0, spec.palm_center_y, size[2] / 2.0)
    out = [
        "<!-- Generated by drake_grasp/hands/shipped_models.py (MJCF copy of a shipped hand). -->",
        f'<mujoco model="{spec.name}">',
        '  <compiler angle="radian"/>',
        "  <worldbody>",
        '    <body name="palm" pos="0 0 0">',
        f'      <inertial pos="{_v(centre)}" mass="{_f(spec.palm_mass)}" '
        f'diaginertia="{_v(_box_inertia(spec.palm_mass, size))}"/>',
        f'      <geom name="palm_collision" type="box" pos="{_v(centre)}" '
        f'size="{_v(tuple(s / 2 for s in size))}" rgba="{_PALM}"/>',
    ]

    def body(link: LinkSpec, indent: str) -> None:
        j = link.joint
        mass, com, moments = _link_mass(link)
        out.append(
            f'{indent}<body name="{link.name}" pos="{_v(link.xyz)}" '
            f'quat="{_v(_quat_from_rpy(link.rpy))}">'
        )
        out.append(
            f'{indent}  <inertial pos="{_v(com)}" mass="{_f(mass)}" diaginertia="{_v(moments)}"/>'
        )
        out.append(
            f'{indent}  <joint name="{j.name}" type="hinge" axis="{_v(j.axis)}" '
            f'range="{_f(j.lower)} {_f(j.upper)}" limited="true" '
            f'damping="{_f(j.damping)}"/>'
        )
        if link.length > 0:
            out.append(
                f'{indent}  <geom name="{link.name}_collision" type="capsule" '
                f'fromto="0 0 0 0 0 {_f(link.length)}" size="{_f(link.radius)}" '
                f'rgba="{_SKIN}"/>'
            )
        if link.tip_radius > 0:
            finger = link.name.rsplit("_", 1)[0]
            out.append(
                f'{indent}  <geom name="{finger}_fingertip" type="sphere" '
                f'pos="0 0 {_f(link.tip_z)}" size="{_f(link.tip_radius)}" '
                f'rgba="{_TIP}"/>'
            )
        for child in children.get(link.name, []):
            body(child, indent + "  ")
        out.append(f"{indent}</body>")

    for link in children.get("palm", []):
        body(link, "      ")
    out += ["    </body>", "  </worldbody>", "  <actuator>"]
    for link in spec.links():
        j = link.joint
        out.append(
            f'    <motor name="{j.name}" joint="{j.name}" ctrllimited="true" '
            f'ctrlrange="{_f(-j.effort)} {_f(j.effort)}"/>'
        )
    out += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(out)


def generated_files() -> dict[Path, str]:
    """Every generated file (path -> text): models/sdf/<hand>.sdf for each shipped hand, and the
    URDF and MJCF copies of :data:`TEST_FORMAT_HAND` in tests/data."""
    files = {MODEL_DIR / f"{name}.sdf": to_sdf(spec) for name, spec in SHIPPED_HANDS.items()}
    files[TEST_DATA_DIR / f"{TEST_FORMAT_HAND.name}.urdf"] = to_urdf(TEST_FORMAT_HAND)
    files[TEST_DATA_DIR / f"{TEST_FORMAT_HAND.name}.xml"] = to_mjcf(TEST_FORMAT_HAND)
    return files


def main(argv: list[str] | None = None) -> int:
    """Write (or with ``--check`` compare) every generated hand file; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--check",
        action="store_true",
        help="do not write; exit 1 if a committed file differs from the output",
    )
    args = parser.parse_args(argv)
    stale = []
    for path, text in generated_files().items():
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(path)
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        print(f"wrote {path.relative_to(REPO_ROOT)}")
    if stale:
        for path in stale:
            print(f"out of date: {path.relative_to(REPO_ROOT)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
