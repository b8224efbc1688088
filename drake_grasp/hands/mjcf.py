"""Make Drake read a MuJoCo MJCF hand the way MuJoCo does.

Drake 1.51's MJCF parser reads some files differently from MuJoCo without saying so. This
module patches the parsed XML tree in place, before Drake parses it, and reports what the file
means but Drake does not read as :class:`~drake_grasp.hands.model_facts.ModelFacts`:

* **Default classes.** Every ``<joint>`` gets the MuJoCo-resolved ``axis``, ``range``, ``type``,
  ``pos``, ``damping``, ``limited`` and ``armature`` written on the element itself, because Drake
  drops an inherited joint ``axis`` (and uses z) when the joint's class has no ``<joint>`` default
  of its own.
* **Mesh names.** A ``<mesh file=...>`` without ``name`` gets MuJoCo's implicit name (the file
  name without directory and extension) explicitly, so geoms that refer to it keep working when
  drake_grasp later points the mesh at a converted file with another name.
* **Masses.** A zero-mass ``<inertial>`` (on which Drake aborts the process) and a moving body
  without mass (no ``<inertial>`` and only massless geoms) get a tiny inertia.
* **Equalities.** ``<equality><joint>`` and ``<equality><connect>`` are removed from the tree
  (drake_grasp adds the couplings and loop closures itself, once, for every plant) and reported
  as :class:`JointCoupling` and :class:`LoopClosure`.
* **Actuators and tendons**, which the file keeps unchanged (Drake ignores tendons and tendon
  actuators with a warning, which is harmless), are reported: effort limits in MuJoCo's meaning
  (``forcerange``, ``gear``, joint ``actuatorfrcrange``; Drake uses ``ctrlrange`` instead),
  position-servo gains, and two-joint fixed tendons as couplings.
* **Joint springs.** A joint's ``stiffness`` and ``springref`` (which Drake's MJCF parser
  ignores with a warning; a gripper's spring link relies on it) are reported as
  :class:`JointSpring`, ``springref`` converted to radians under ``<compiler angle="degree">``.

Laws chosen (each is documented where it is computed):

* A two-joint ``<fixed>`` tendon ``L = c_l q_l + c_f q_f`` (the first joint listed is the
  leader) splits its length equally between its joints: ``c_f q_f = c_l q_l``, i.e. the follower
  has multiplier ``c_l / c_f`` and offset 0.
* A tendon actuator's force ``F`` acts on joint ``i`` with moment arm ``dL/dq_i = c_i``. With
  the follower tied to the leader by ``q_f = m q_l + b``, the generalized force on the leader's
  coordinate is ``(c_l + m c_f) F = k F`` (virtual work), so the leader's effort limit is
  ``|k| F_max`` and a tendon position servo ``F = kp (ctrl - L) - kv dL/dt`` is the joint servo
  with gains ``(k^2 kp, k^2 kv)`` on ``q_l`` (set point ``ctrl / k``).
* ``<equality><joint joint1=A joint2=B polycoef=...>`` is MuJoCo's
  ``q_A - ref_A = poly(q_B - ref_B)``: A follows B, linearised at ``q_B = ref_B``. The law is
  inverted (B follows A) when A is driven by the file (a joint actuator or an actuated tendon)
  and B has no joint actuator, because a follower gets no actuator of its own.
"""

from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np

from drake_grasp.errors import HandModelError
from drake_grasp.hands.model_facts import JointCoupling, JointSpring, LoopClosure, ModelFacts

DRAKE_NAMESPACE = "http://drake.mit.edu"
# Registered so that ``drake:`` elements and attributes are written back with their usual
# prefix, and ElementTree declares ``xmlns:drake`` on the root when it writes the tree.
ET.register_namespace("drake", DRAKE_NAMESPACE)

#: Mass (kg) and principal moments of inertia (kg m^2) given to a moving body without mass:
#: positive so the mass matrix is positive definite, small enough (0.1 g, a gyration radius
#: of about 3 mm) not to change a hand's dynamics. The same values as drake_grasp always used.
TINY_MASS = 1e-4
TINY_INERTIA = 1e-9

#: Joint attributes written explicitly on every ``<joint>`` whose default class sets them.
RESOLVED_JOINT_ATTRIBUTES = ("type", "axis", "range", "pos", "damping", "limited", "armature")

#: MuJoCo's actuator elements. In MuJoCo all of them write one shared actuator default per
#: class (``<default><position kp=.../>`` also sets what a ``<general>`` of that class inherits),
#: so their defaults are merged under the key ``"actuator"`` by :func:`_resolve_defaults`.
ACTUATOR_TAGS = frozenset(
    {
        "general",
        "motor",
        "position",
        "velocity",
        "intvelocity",
        "damper",
        "cylinder",
        "muscle",
        "adhesion",
        "plugin",
    }
)
#: Actuators whose ``forcerange`` bounds the force they apply (for effort limits).
_EFFORT_TAGS = frozenset({"general", "motor", "position", "velocity", "intvelocity"})
#: The actuators Drake 1.51 makes a joint actuator of (it ignores the others with a warning).
DRAKE_ACTUATOR_TAGS = frozenset({"motor", "position"})

Defaults = dict[str, dict[str, dict[str, str]]]
"""Default class name -> element tag (``"actuator"`` for every actuator) -> attributes."""


# ----------------------------------------------------------------------------------------------
# Default classes
# ----------------------------------------------------------------------------------------------


def _floats(text: str | None, n: int = 0, *, what: str = "") -> list[float]:
    """The numbers of a whitespace-separated attribute, padded with zeros to length ``n``."""
    if text is None:
        return [0.0] * n
    try:
        values = [float(v) for v in text.split()]
    except ValueError as exc:
        raise HandModelError(
            f"MJCF {what or 'attribute'} {text!r} is not a list of numbers; fix the file"
        ) from exc
    return values + [0.0] * max(0, n - len(values))


def _format(values: list[float]) -> str:
    return " ".join(repr(float(v)) if not float(v).is_integer() else str(int(v)) for v in values)


def _merge_actuator(tag: str, base: dict[str, str], own: dict[str, str]) -> dict[str, str]:
    """Attributes of an actuator element ``tag`` with attributes ``own`` on top of the class's
    shared actuator defaults ``base``, with MuJoCo's shortcut elements translated into the
    ``gainprm``/``biasprm``/``biastype`` they set, so that every actuator reads its gains the
    same way (a ``<position>`` default's kp is what a ``<position>`` of that class inherits,
    because MuJoCo reads a missing kp from the default's ``gainprm[0]``)."""
    merged = {**base, **own}
    gain = _floats(base.get("gainprm"), 3, what="gainprm")
    bias = _floats(base.get("biasprm"), 3, what="biasprm")
    if tag in ("position", "intvelocity"):
        kp = float(own["kp"]) if "kp" in own else (gain[0] if "gainprm" in base else 1.0)
        kv = float(own["kv"]) if "kv" in own else -bias[2]
        merged.update(
            gaintype="fixed",
            biastype="affine",
            gainprm=_format([kp]),
            biasprm=_format([0.0, -kp, -kv]),
        )
    elif tag == "velocity":
        kv = float(own["kv"]) if "kv" in own else (gain[0] if "gainprm" in base else 1.0)
        merged.update(
            gaintype="fixed",
            biastype="affine",
            gainprm=_format([kv]),
            biasprm=_format([0.0, 0.0, -kv]),
        )
    elif tag == "motor":
        merged.update(gaintype="fixed", biastype="none", gainprm="1", biasprm="0 0 0")
    for key in ("kp", "kv"):
        merged.pop(key, None)
    return merged


def _resolve_defaults(root: ET.Element) -> Defaults:
    """The attributes every MuJoCo default class gives each element type.

    The top-level ``<default>`` is class ``"main"``; a nested ``<default class=...>`` starts
    from a copy of its parent's defaults and its own child elements override them attribute by
    attribute (MuJoCo's rule). Actuator elements share one default per class, under
    ``"actuator"`` (see :func:`_merge_actuator`). Raises HandModelError on a nested default
    without a class or a class defined twice, which MuJoCo rejects too.
    """
    resolved: Defaults = {"main": {}}

    def visit(element: ET.Element, name: str, inherited: dict[str, dict[str, str]]) -> None:
        if name in resolved and name != "main":
            raise HandModelError(f"MJCF default class {name!r} is defined twice; rename one")
        own = copy.deepcopy(inherited)
        children = []
        for child in element:
            if not isinstance(child.tag, str):  # comments
                continue
            if child.tag == "default":
                children.append(child)
            elif child.tag in ACTUATOR_TAGS:
                own["actuator"] = _merge_actuator(
                    child.tag, own.get("actuator", {}), dict(child.attrib)
                )
            else:
                own.setdefault(child.tag, {}).update(child.attrib)
        if name == "main" and "main" in resolved:
            # Several top-level <default> sections all add to class "main".
            for tag, attrs in own.items():
                resolved["main"].setdefault(tag, {}).update(attrs)
            own = resolved["main"]
        else:
            resolved[name] = own
        for child in children:
            child_name = child.get("class")
            if not child_name:
                raise HandModelError(
                    'an MJCF nested <default> has no class attribute; give it class="..."'
                )
            visit(child, child_name, own)

    for top in root.findall("default"):
        visit(top, top.get("class", "main"), resolved["main"])
    return resolved


def _attrs(element: ET.Element, cls: str, tag: str, defaults: Defaults) -> dict[str, str]:
    """The attributes of ``element`` as MuJoCo resolves them: the element's own ``class``
    (else ``cls``, the class the element's position gives it) defaults under ``tag``,
    overridden by the element's own attributes."""
    name = element.get("class", cls)
    if name not in defaults:
        raise HandModelError(
            f"MJCF <{element.tag} {_label(element)}> uses default class "
            f"{name!r}, which no <default> defines; fix the class name"
        )
    base = defaults[name].get(tag, {})
    if tag == "actuator":
        return _merge_actuator(element.tag, base, dict(element.attrib))
    return {**base, **element.attrib}


def _label(element: ET.Element) -> str:
    for key in ("name", "joint", "tendon", "file", "body1", "joint1"):
        if element.get(key):
            return f'{key}="{element.get(key)}"'
    return ""


# ----------------------------------------------------------------------------------------------
# The kinematic tree
# ----------------------------------------------------------------------------------------------


@dataclass
class _Tree:
    """What the worldbody holds, with each element's default class."""

    joints: dict[str, dict[str, str]]  # joint name -> resolved attributes
    bodies: set[str]
    sites: dict[str, tuple[str, tuple[float, float, float]]]  # site -> (body, pos in body)


def _walk(
    element: ET.Element, cls: str, body: ET.Element | None, moving: bool
) -> Iterator[tuple[ET.Element, str, ET.Element | None, bool]]:
    """(element, default class, enclosing body, whether that body or an ancestor has a joint)
    for every element below ``element``. A body's or frame's ``childclass`` is the class of
    everything inside it that names none (MuJoCo's rule)."""
    for child in element:
        if not isinstance(child.tag, str):
            continue
        yield child, cls, body, moving
        if child.tag in ("body", "frame", "replicate"):
            child_body = child if child.tag == "body" else body
            child_moving = moving or (
                child.tag == "body" and any(c.tag in ("joint", "freejoint") for c in child)
            )
            yield from _walk(child, child.get("childclass", cls), child_body, child_moving)


def _is_true(value: str | None, default: bool) -> bool:
    if value is None or value == "auto":
        return default
    return value.strip().lower() == "true"


def _limit(
    attrs: dict[str, str], range_key: str, limited_key: str, autolimits: bool
) -> float | None:
    """max(|lo|, |hi|) of a MuJoCo range when it is in force (its ``*limited`` flag true, or
    "auto" with compiler ``autolimits`` and the range given); None when unlimited."""
    if range_key not in attrs:
        return None
    if not _is_true(attrs.get(limited_key), autolimits):
        return None
    lo, hi = _floats(attrs[range_key], 2, what=range_key)[:2]
    return max(abs(lo), abs(hi))


# ----------------------------------------------------------------------------------------------
# The patcher
# ----------------------------------------------------------------------------------------------


def patch_mjcf(root: ET.Element, path: Path) -> tuple[bool, ModelFacts]:
    """Patch the MJCF tree `root` (of file `path`) in place; return (changed, facts).

    ``changed`` says whether the tree was modified (the caller then writes the patched copy);
    ``facts`` is the file's own meaning of its actuation and couplings (see the module
    docstring for the laws); ``facts.actuated_joints`` are the joints with a ``<motor>`` or
    ``<position>`` on them, the only actuators Drake reads, while effort limits and gains also
    come from the actuators Drake ignores (``<general>``, ``<velocity>``, tendons).

    Every element and attribute not named here is kept as it is, including ``drake:``
    namespaced ones. Raises HandModelError when the file refers to a default class, joint,
    body, site or tendon it does not define (MuJoCo would reject it too).
    """
    if root.tag != "mujoco":
        raise HandModelError(
            f"{path} is not an MJCF file: its root element is <{root.tag}>, not <mujoco>"
        )
    notes: list[str] = []
    defaults = _resolve_defaults(root)
    compiler = root.find("compiler")
    autolimits = _is_true(compiler.get("autolimits") if compiler is not None else None, True)
    degrees = (compiler.get("angle", "degree") if compiler is not None else "degree") == "degree"
    inertia_from_geoms = compiler is None or compiler.get("inertiafromgeom", "auto") != "false"
    if root.find(".//include") is not None:
        notes.append(
            f"{path.name} uses <include>, which drake_grasp does not follow: defaults, "
            "bodies and actuators in included files are not patched"
        )

    worldbody = root.find("worldbody")
    tree = _Tree({}, set(), {})
    changed = False
    if worldbody is not None:
        changed |= _patch_tree(worldbody, defaults, tree, inertia_from_geoms, notes)
    changed |= _patch_mesh_names(root, notes)

    actuators = _read_actuators(root, defaults, tree)
    tendons = _read_tendons(root, tree)
    direct = [a.target for a in actuators if a.kind == "joint"]
    driven = set(direct)
    for a in actuators:
        if a.kind == "tendon":
            driven.update(j for j, _ in tendons.get(a.target, []))

    couplings: dict[str, JointCoupling] = {}
    closures: list[LoopClosure] = []
    changed |= _convert_equalities(
        root, defaults, tree, degrees, set(direct), driven, couplings, closures, notes
    )

    efforts: dict[str, list[float | None]] = {}
    gains: dict[str, tuple[float, float]] = {}
    tendon_actuated: list[str] = []
    for a in actuators:
        if a.kind == "joint":
            if a.tag in _EFFORT_TAGS:
                limit = _limit(a.attrs, "forcerange", "forcelimited", autolimits)
                efforts.setdefault(a.target, []).append(
                    None if limit is None else abs(a.gear) * limit
                )
            if a.gains is not None:
                gains.setdefault(a.target, a.gains)
        else:
            _tendon_actuator(
                a, tendons, tree, autolimits, couplings, efforts, gains, tendon_actuated, notes
            )

    effort_limits: dict[str, float] = {}
    for joint, attrs in tree.joints.items():
        joint_limit = _limit(attrs, "actuatorfrcrange", "actuatorfrclimited", autolimits)
        contributions = efforts.get(joint)
        if contributions and all(c is not None for c in contributions):
            # Several actuators on one joint add their forces; actuatorfrcrange clamps the sum.
            total = float(sum(c for c in contributions if c is not None))
            effort_limits[joint] = total if joint_limit is None else min(total, joint_limit)
        elif joint_limit is not None:
            effort_limits[joint] = joint_limit

    springs = _read_springs(tree, degrees, notes)
    if springs:
        # drake_grasp adds the springs itself; Drake would only warn about each attribute.
        for joint in root.iter("joint"):
            for key in ("stiffness", "springref"):
                changed |= joint.attrib.pop(key, None) is not None
    for follower in couplings:
        if follower in direct:
            notes.append(
                f"MJCF joint {follower!r} is coupled to another joint but also has an "
                "actuator of its own; it is treated as a follower"
            )
    facts = ModelFacts(
        effort_limits=effort_limits,
        actuated_joints=tuple(
            dict.fromkeys(
                a.target for a in actuators if a.kind == "joint" and a.tag in DRAKE_ACTUATOR_TAGS
            )
        ),
        tendon_actuated=tuple(dict.fromkeys(tendon_actuated)),
        controller_gains=gains,
        couplings=tuple(couplings.values()),
        closures=tuple(closures),
        springs=springs,
        notes=tuple(notes),
    )
    return changed, facts


def _read_springs(tree: _Tree, degrees: bool, notes: list[str]) -> tuple[JointSpring, ...]:
    """The joints with a positive ``stiffness`` (resolved through the default classes), as
    MuJoCo's passive spring ``-stiffness (q - springref)``. ``springref`` is an angle for a
    hinge (degrees when the compiler says so); free and ball joints have no scalar spring."""
    springs, unsupported = [], []
    for joint, attrs in tree.joints.items():
        stiffness = _floats(attrs.get("stiffness", "0"), 1, what="joint stiffness")[0]
        if stiffness <= 0.0:
            continue
        kind = attrs.get("type", "hinge")
        if kind not in ("hinge", "slide"):
            unsupported.append(joint)
            continue
        reference = _floats(attrs.get("springref", "0"), 1, what="joint springref")[0]
        if kind == "hinge" and degrees:
            reference = math.radians(reference)
        springs.append(JointSpring(joint, stiffness, reference, "mjcf stiffness"))
    if unsupported:
        notes.append(
            f"MJCF joints {unsupported} have a stiffness on a free or ball joint: "
            "ignored (no scalar spring)"
        )
    return tuple(springs)


def _patch_tree(
    worldbody: ET.Element,
    defaults: Defaults,
    tree: _Tree,
    inertia_from_geoms: bool,
    notes: list[str],
) -> bool:
    """Write resolved joint attributes, give massless moving bodies a tiny inertia and record
    joints, bodies and sites in ``tree``."""
    changed = False
    explicit_axes = 0
    body_geoms: dict[ET.Element, list[dict[str, str]]] = {}
    moving_bodies: dict[ET.Element, bool] = {}
    for element, cls, body, moving in _walk(worldbody, "main", None, False):
        tag = element.tag
        if tag == "body":
            tree.bodies.add(element.get("name", ""))
            moving_bodies[element] = moving or any(c.tag in ("joint", "freejoint") for c in element)
            body_geoms.setdefault(element, [])
        elif tag == "joint":
            attrs = _attrs(element, cls, "joint", defaults)
            for key in RESOLVED_JOINT_ATTRIBUTES:
                if key in attrs and key not in element.attrib:
                    element.set(key, attrs[key])
                    changed = True
                    explicit_axes += key == "axis"
            if element.get("name"):
                tree.joints[element.get("name", "")] = attrs
        elif tag == "geom" and body is not None:
            body_geoms.setdefault(body, []).append(_attrs(element, cls, "geom", defaults))
        elif tag == "site" and body is not None and element.get("name"):
            pos = _floats(_attrs(element, cls, "site", defaults).get("pos"), 3, what="site pos")
            tree.sites[element.get("name", "")] = (body.get("name", ""), (pos[0], pos[1], pos[2]))
    if explicit_axes:
        notes.append(
            f"MJCF: wrote the default-class axis explicitly on {explicit_axes} joint(s) "
            "(Drake drops an axis inherited through a class without <joint> defaults)"
        )

    for body, geoms in body_geoms.items():
        name = body.get("name", "<unnamed>")
        inertial = body.find("inertial")
        if inertial is not None:
            mass = _floats(inertial.get("mass", "0"), 1, what="inertial mass")[0]
            if mass <= 0.0:
                # Drake aborts the whole process (not an exception) on a zero mass.
                inertial.set("mass", repr(TINY_MASS))
                inertial.attrib.pop("fullinertia", None)
                inertial.set("diaginertia", " ".join([repr(TINY_INERTIA)] * 3))
                notes.append(
                    f"MJCF body {name!r} has a zero-mass inertial (Drake would abort): "
                    f"patched to {TINY_MASS * 1e3:g} g"
                )
                changed = True
            continue
        massless = not inertia_from_geoms or all(_geom_massless(g) for g in geoms)
        if massless and moving_bodies.get(body, False):
            ET.SubElement(
                body,
                "inertial",
                {
                    "pos": "0 0 0",
                    "mass": repr(TINY_MASS),
                    "diaginertia": " ".join([repr(TINY_INERTIA)] * 3),
                },
            )
            notes.append(f"MJCF body {name!r} moves but has no mass: gave it {TINY_MASS * 1e3:g} g")
            changed = True
    return changed


def _geom_massless(attrs: dict[str, str]) -> bool:
    """Whether a geom (resolved attributes) adds no mass: MuJoCo's ``mass`` overrides
    ``density`` (default 1000 kg/m^3)."""
    if "mass" in attrs:
        return _floats(attrs["mass"], 1, what="geom mass")[0] <= 0.0
    return _floats(attrs.get("density", "1000"), 1, what="geom density")[0] <= 0.0


def _patch_mesh_names(root: ET.Element, notes: list[str]) -> bool:
    """Name every ``<mesh file=...>`` without a name explicitly, by MuJoCo's rule: the file
    name without its directory and its (last) extension."""
    named = 0
    for asset in root.findall("asset"):
        for mesh in asset.findall("mesh"):
            file = mesh.get("file")
            if file and not mesh.get("name"):
                mesh.set("name", PurePosixPath(file.replace("\\", "/")).stem)
                named += 1
    if named:
        notes.append(
            f"MJCF: named {named} mesh(es) after their files explicitly, so geoms "
            "keep finding them when a mesh file is converted"
        )
    return named > 0


# ----------------------------------------------------------------------------------------------
# Actuators, tendons and equalities
# ----------------------------------------------------------------------------------------------


@dataclass
class _Actuator:
    tag: str
    kind: str  # "joint" or "tendon"
    target: str
    attrs: dict[str, str]
    gear: float
    gains: tuple[float, float] | None  # (kp, kd) of a position servo


def _read_actuators(root: ET.Element, defaults: Defaults, tree: _Tree) -> list[_Actuator]:
    """The actuators that drive a joint or a tendon, with resolved attributes."""
    result = []
    for section in root.findall("actuator"):
        for element in section:
            if not isinstance(element.tag, str) or element.tag not in ACTUATOR_TAGS:
                continue
            attrs = _attrs(element, "main", "actuator", defaults)
            joint = attrs.get("joint") or attrs.get("jointinparent")
            if joint:
                if joint not in tree.joints:
                    raise HandModelError(
                        f"MJCF actuator <{element.tag} {_label(element)}> "
                        f"drives joint {joint!r}, which the file does not "
                        "define; fix the joint name"
                    )
                kind, target = "joint", joint
            elif attrs.get("tendon"):
                kind, target = "tendon", attrs["tendon"]
            else:
                continue  # site, body or slider-crank transmissions move no single joint
            gains = None
            gain = _floats(attrs.get("gainprm"), 3, what="gainprm")
            bias = _floats(attrs.get("biasprm"), 3, what="biasprm")
            if element.tag == "position" or (
                element.tag == "general" and attrs.get("biastype") == "affine"
            ):
                # A general affine actuator is kp*(s*ctrl) - kp*q - kd*qdot: the gain s
                # only scales the set point, so the servo's gains are the bias terms.
                gains = (-bias[1], -bias[2]) if element.tag == "general" else (gain[0], -bias[2])
            gear = _floats(attrs.get("gear", "1"), 1, what="gear")[0]
            result.append(_Actuator(element.tag, kind, target, attrs, gear, gains))
    return result


def _read_tendons(root: ET.Element, tree: _Tree) -> dict[str, list[tuple[str, float]]]:
    """Fixed tendon name -> [(joint, coef)]; spatial tendons map to an empty list."""
    tendons: dict[str, list[tuple[str, float]]] = {}
    for section in root.findall("tendon"):
        for element in section:
            if not isinstance(element.tag, str) or not element.get("name"):
                continue
            entries: list[tuple[str, float]] = []
            if element.tag == "fixed":
                for item in element.findall("joint"):
                    joint = item.get("joint", "")
                    if joint not in tree.joints:
                        raise HandModelError(
                            f"MJCF tendon {element.get('name')!r} uses joint "
                            f"{joint!r}, which the file does not define"
                        )
                    entries.append((joint, _floats(item.get("coef"), 1, what="coef")[0]))
            tendons[element.get("name", "")] = entries
    return tendons


def _tendon_actuator(
    a: _Actuator,
    tendons: dict[str, list[tuple[str, float]]],
    tree: _Tree,
    autolimits: bool,
    couplings: dict[str, JointCoupling],
    efforts: dict[str, list[float | None]],
    gains: dict[str, tuple[float, float]],
    tendon_actuated: list[str],
    notes: list[str],
) -> None:
    """Model an actuated fixed tendon of one or two joints as an actuator on its leader joint
    (and a coupling of the other joint, unless an equality already ties them).

    The tendon force ``F`` (``gear`` times the actuator's force) acts on joint ``i`` with
    moment arm ``c_i``; MuJoCo clamps each joint's total with its ``actuatorfrcrange``. With
    ``q_f = m q_l + b`` the leader's generalized force is ``tau_l + m tau_f`` (virtual work),
    which is the effort limit reported; a position servo on the tendon becomes the joint servo
    with gains ``(k^2 kp, k^2 kd)``, ``k = c_l + m c_f`` (see the module docstring).
    """
    if a.target not in tendons:
        raise HandModelError(
            f'MJCF actuator <{a.tag} tendon="{a.target}"> drives a tendon '
            "the file does not define; fix the tendon name"
        )
    entries = tendons[a.target]
    if not 1 <= len(entries) <= 2:
        notes.append(
            f"MJCF actuator on tendon {a.target!r} ignored: only fixed tendons of one "
            "or two joints are modelled (their joints stay uncoupled)"
        )
        return
    (leader, c_l), *rest = entries
    m, c_f, follower = 0.0, 0.0, None
    if rest:
        (other, c_other) = rest[0]
        if other in couplings and couplings[other].leader == leader:
            follower, c_f, m = other, c_other, couplings[other].multiplier
        elif leader in couplings and couplings[leader].leader == other:
            # An equality already makes the first joint follow the second: it leads instead.
            follower, c_f, m = leader, c_l, couplings[leader].multiplier
            leader, c_l = other, c_other
        elif other in couplings or c_other == 0.0:
            notes.append(
                f"MJCF tendon {a.target!r}: joint {other!r} is already coupled "
                "otherwise (or has coef 0); only the leader is actuated"
            )
        else:
            # Equal shares of the tendon length: c_f q_f = c_l q_l.
            follower, c_f, m = other, c_other, c_l / c_other
            couplings[follower] = JointCoupling(follower, leader, m, 0.0, f"mjcf tendon {a.target}")
    tendon_actuated.append(leader)
    k = c_l + m * c_f
    force = (
        _limit(a.attrs, "forcerange", "forcelimited", autolimits) if a.tag in _EFFORT_TAGS else None
    )
    force = None if force is None else abs(a.gear) * force

    def clamped(joint: str, coef: float) -> float | None:
        joint_limit = _limit(
            tree.joints[joint], "actuatorfrcrange", "actuatorfrclimited", autolimits
        )
        limits = [
            v for v in (None if force is None else abs(coef) * force, joint_limit) if v is not None
        ]
        return math.copysign(min(limits), coef) if limits else None

    tau_l = clamped(leader, c_l)
    tau_f = clamped(follower, c_f) if follower is not None else 0.0
    if tau_l is not None and tau_f is not None:
        efforts.setdefault(leader, []).append(abs(tau_l + m * tau_f))
    else:
        efforts.setdefault(leader, []).append(None)
    if a.gains is not None:
        gains.setdefault(leader, (k * k * a.gains[0], k * k * a.gains[1]))


def _convert_equalities(
    root: ET.Element,
    defaults: Defaults,
    tree: _Tree,
    degrees: bool,
    direct: set[str],
    driven: set[str],
    couplings: dict[str, JointCoupling],
    closures: list[LoopClosure],
    notes: list[str],
) -> bool:
    """Turn ``<equality><joint>`` into couplings and ``<connect>`` into loop closures, and
    remove them (and inactive ones, which Drake would add as active) from the tree."""
    changed = False
    for section in root.findall("equality"):
        for element in list(section):
            if not isinstance(element.tag, str):
                continue
            attrs = _attrs(element, "main", "equality", defaults)
            if element.tag == "weld":
                notes.append(
                    f"MJCF <weld {_label(element)}> equality is not supported yet; "
                    "it is left to Drake's parser"
                )
                continue
            if element.tag not in ("joint", "connect"):
                notes.append(f"MJCF <equality><{element.tag}> is not supported; ignored")
                continue
            section.remove(element)
            changed = True
            if not _is_true(attrs.get("active"), True):
                notes.append(
                    f"MJCF inactive <equality><{element.tag} {_label(element)}> "
                    "removed (drake_grasp has no inactive constraints)"
                )
                continue
            if element.tag == "joint":
                coupling = _joint_equality(attrs, tree, degrees, direct, driven, notes)
                if coupling.follower in couplings:
                    notes.append(
                        f"MJCF joint {coupling.follower!r} is coupled twice; the "
                        "second <equality><joint> is ignored"
                    )
                else:
                    couplings[coupling.follower] = coupling
            else:
                closures.append(_connect(attrs, tree))
    return changed


def _joint_equality(
    attrs: dict[str, str],
    tree: _Tree,
    degrees: bool,
    direct: set[str],
    driven: set[str],
    notes: list[str],
) -> JointCoupling:
    """The coupling of ``<equality><joint>``: MuJoCo's ``q1 - ref1 = poly(q2 - ref2)``,
    linearised at ``q2 = ref2`` (slope ``c1``), so ``q1 = c1 q2 + (ref1 + c0 - c1 ref2)``.
    Without joint2, joint1 is held at ``ref1 + c0``: leader ``""`` with multiplier 0. When
    joint1 is driven by the file and joint2 has no actuator of its own, the linear law is
    inverted so that the driven joint leads."""
    joint1, joint2 = attrs.get("joint1", ""), attrs.get("joint2", "")
    for joint in (joint1, joint2):
        if joint and joint not in tree.joints:
            raise HandModelError(
                f"MJCF <equality><joint> uses joint {joint!r}, which the file "
                "does not define; fix the joint name"
            )
    if not joint1:
        raise HandModelError("an MJCF <equality><joint> has no joint1; fix the file")
    c = _floats(attrs.get("polycoef", "0 1 0 0 0"), 5, what="polycoef")

    def ref(joint: str) -> float:
        value = _floats(tree.joints[joint].get("ref"), 1, what="ref")[0]
        hinge = tree.joints[joint].get("type", "hinge") == "hinge"
        return math.radians(value) if degrees and hinge else value

    if not joint2:
        return JointCoupling(joint1, "", 0.0, ref(joint1) + c[0], "mjcf equality")
    if any(v != 0.0 for v in c[2:]):
        notes.append(
            f"MJCF <equality><joint joint1={joint1!r} joint2={joint2!r}> has a "
            "nonlinear polycoef; linearised at the reference posture"
        )
    multiplier = c[1]
    offset = ref(joint1) + c[0] - c[1] * ref(joint2)
    if joint1 in driven and joint2 not in direct and multiplier != 0.0:
        return JointCoupling(
            joint2, joint1, 1.0 / multiplier, -offset / multiplier, "mjcf equality"
        )
    return JointCoupling(joint1, joint2, multiplier, offset, "mjcf equality")


def _connect(attrs: dict[str, str], tree: _Tree) -> LoopClosure:
    """The loop closure of ``<equality><connect>``: ``anchor`` in body1's frame (or site1's
    position in its body); a missing body2 is the world (Drake's body ``"world"``)."""
    if attrs.get("site1"):
        site1, site2 = attrs["site1"], attrs.get("site2", "")
        for site in (site1, site2):
            if site not in tree.sites:
                raise HandModelError(
                    f"MJCF <equality><connect> uses site {site!r}, which the "
                    "file does not define (or it has no name)"
                )
        body_a, p = tree.sites[site1]
        return LoopClosure(body_a, tree.sites[site2][0], p, "mjcf connect")
    body1, body2 = attrs.get("body1", ""), attrs.get("body2", "world")
    for body in (body1, body2):
        if body != "world" and body not in tree.bodies:
            raise HandModelError(
                f"MJCF <equality><connect> uses body {body!r}, which the "
                "file does not define; fix the body name"
            )
    anchor = np.asarray(_floats(attrs.get("anchor"), 3, what="anchor")[:3], dtype=float)
    return LoopClosure(
        body1, body2, (float(anchor[0]), float(anchor[1]), float(anchor[2])), "mjcf connect"
    )
