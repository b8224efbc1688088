"""URDF quirks: what a URDF hand means that Drake's parser does not make of it.

* **No ``<transmission>``** (the usual case for published hand URDFs): Drake creates no
  actuators, so the fingers would be limp in a simulation and the torque check would be off.
  The facts record which joints the file actuates (none) and every joint's ``<limit effort>``;
  :func:`drake_grasp.hands.parsing.add_hand_to_plant` then gives every independent joint an
  actuator with that limit.
* **``<mimic>``** joints become :class:`~.model_facts.JointCoupling` facts and are removed from
  the patched copy: drake_grasp adds the coupler constraints itself, once, for every plant (Drake
  adds them only to discrete plants, ignores them in inverse kinematics, and refuses to remove
  the world weld of a model that has them).
* ``<limit effort="0">`` is read as "no limit given" (a zero limit would make the joint unable
  to move), with a note.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from .model_facts import JointCoupling, ModelFacts

_MOVABLE = ("revolute", "continuous", "prismatic")
#: Mass (kg) and principal moment of inertia (kg m^2) given to links without an <inertial>:
#: about a 1 g, 1 cm body, negligible against any hand link and enough for a positive-definite
#: mass matrix.
TINY_MASS = 1e-3
TINY_INERTIA = 1e-7


def patch_urdf(root: ET.Element, path: Path) -> tuple[bool, ModelFacts]:
    """Patch the URDF tree ``root`` of ``path`` in place (mimic elements removed); return
    whether it changed and the file's :class:`~.model_facts.ModelFacts`."""
    notes: list[str] = []
    efforts: dict[str, float] = {}
    couplings: list[JointCoupling] = []
    zero_effort: list[str] = []
    changed = False
    for joint in root.findall("joint"):
        name = joint.get("name", "")
        if joint.get("type") not in _MOVABLE:
            continue
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            try:
                effort = float(limit.get("effort"))
            except ValueError:
                effort = math.nan
            if math.isfinite(effort) and effort > 0:
                efforts[name] = effort
            else:
                zero_effort.append(name)
        mimic = joint.find("mimic")
        if mimic is not None and mimic.get("joint"):
            couplings.append(
                JointCoupling(
                    follower=name,
                    leader=mimic.get("joint"),
                    multiplier=float(mimic.get("multiplier", "1")),
                    offset=float(mimic.get("offset", "0")),
                    source="urdf mimic",
                )
            )
            joint.remove(mimic)
            changed = True
    massless = _give_massless_links_inertia(root)
    if massless:
        changed = True
        notes.append(
            f"links without <inertial> (Drake makes them massless, and a massless "
            f"moving link makes the simulation's mass matrix singular) got "
            f"{TINY_MASS * 1000:g} g: {massless}"
        )
    transmitted = []
    for transmission in root.findall("transmission"):
        for joint in transmission.findall("joint"):
            if joint.get("name"):
                transmitted.append(joint.get("name"))
    if not transmitted:
        notes.append(
            f"{path.name} has no <transmission> elements (Drake makes no actuators "
            "from it): every independent joint gets an actuator"
        )
    if zero_effort:
        notes.append(
            f"joints with a zero or unreadable <limit effort>, read as no limit given: "
            f"{zero_effort}"
        )
    if couplings:
        notes.append(
            "mimic joints follow their leaders: "
            + ", ".join(
                f"{c.follower} = {c.multiplier:g} {c.leader} + {c.offset:g}" for c in couplings
            )
        )
    return changed, ModelFacts(
        effort_limits=efforts,
        actuated_joints=tuple(transmitted),
        couplings=tuple(couplings),
        notes=tuple(notes),
    )


def _give_massless_links_inertia(root: ET.Element) -> list[str]:
    """Give every link without an ``<inertial>`` (other than a ``world`` link) a tiny one;
    returns their names."""
    named = []
    for link in root.findall("link"):
        name = link.get("name", "")
        if name == "world" or link.find("inertial") is not None:
            continue
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
        ET.SubElement(inertial, "mass", {"value": f"{TINY_MASS:g}"})
        ET.SubElement(
            inertial,
            "inertia",
            {
                "ixx": f"{TINY_INERTIA:g}",
                "iyy": f"{TINY_INERTIA:g}",
                "izz": f"{TINY_INERTIA:g}",
                "ixy": "0",
                "ixz": "0",
                "iyz": "0",
            },
        )
        named.append(name)
    return named
