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
            couplings.append(JointCoupling(
                follower=name, leader=mimic.get("joint"),
                multiplier=float(mimic.get("multiplier", "1")),
                offset=float(mimic.get("offset", "0")), source="urdf mimic"))
            joint.remove(mimic)
            changed = True
    transmitted = []
    for transmission in root.findall("transmission"):
        for joint in transmission.findall("joint"):
            if joint.get("name"):
                transmitted.append(joint.get("name"))
    if not transmitted:
        notes.append(f"{path.name} has no <transmission> elements (Drake makes no actuators "
                     "from it): every independent joint gets an actuator")
    if zero_effort:
        notes.append(f"joints with a zero or unreadable <limit effort>, read as no limit given: "
                     f"{zero_effort}")
    if couplings:
        notes.append("mimic joints follow their leaders: "
                     + ", ".join(f"{c.follower} = {c.multiplier:g} {c.leader} + {c.offset:g}"
                                 for c in couplings))
    return changed, ModelFacts(effort_limits=efforts, actuated_joints=tuple(transmitted),
                               couplings=tuple(couplings), notes=tuple(notes))
