"""Parsing a (prepared) hand model into a MultibodyPlant, the same way for the analysis, the
inverse kinematics and the simulation: a free-floating root, the model facts applied
(actuators, effort limits, couplings, loop closures), and the kinematic tree of the hand."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HandModelError
from .model_facts import ModelFacts

#: Name of the floating joint added between the world and the hand's root body.
FLOATING_BASE_JOINT = "drake_grasp_floating_base"


#: Effort limit of an actuator drake_grasp adds to a joint whose model gives none (N m; N for
#: a prismatic joint): about what a small servo of a research hand delivers (the Allegro's
#: joints are rated 0.7 N m, Dynamixel XC330 about 0.5 N m). Documented in the hand's notes.
DEFAULT_EFFORT_LIMIT = 0.5
#: Prefix of the actuators drake_grasp adds.
ADDED_ACTUATOR_PREFIX = "drake_grasp_actuator_"


def add_hand_to_plant(
    plant: Any,
    parse_path: Path,
    facts: ModelFacts | None = None,
    *,
    model_path: Path | None = None,
    model_name: str | None = None,
    notes: list[str] | None = None,
) -> Any:
    """Parse a (prepared) hand model into ``plant`` (not finalized), make its root body free
    with a :data:`FLOATING_BASE_JOINT` quaternion floating joint and apply the model's
    ``facts`` (:func:`apply_model_facts`). Returns the model instance; what was done is
    appended to ``notes``. ``model_path`` (the original file) resolves ``package://`` URIs of a
    patched copy. Raises HandModelError when Drake cannot parse the file."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.tree import QuaternionFloatingJoint

    parser = Parser(plant)
    if model_path is not None and Path(model_path).resolve() != Path(parse_path).resolve():
        with contextlib.suppress(Exception):
            parser.package_map().PopulateUpstreamToDrake(str(Path(model_path).resolve()))
    if model_name:
        parser.SetAutoRenaming(True)
    try:
        instances = parser.AddModels(str(parse_path))
    except Exception as exc:  # Drake raises RuntimeError/ValueError with its message
        message = str(exc).strip().splitlines()
        raise HandModelError(
            f"Drake could not parse the hand model {parse_path}: {' '.join(message)[:800]}"
        ) from exc
    if not instances:
        raise HandModelError(f"{parse_path} defines no model")
    if len(instances) > 1:
        raise HandModelError(
            f"{parse_path} defines {len(instances)} models; a hand file must hold one model"
        )
    instance = instances[0]
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
    if not bodies:
        raise HandModelError(f"{parse_path}: the model has no links")
    world = plant.world_body()
    has_parent = set()
    for joint_index in plant.GetJointIndices(instance):
        joint = plant.get_joint(joint_index)
        has_parent.add(joint.child_body().index())
    for joint_index in list(plant.GetJointIndices(instance)):
        joint = plant.get_joint(joint_index)
        if joint.parent_body().index() == world.index() and joint.num_positions() == 0:
            try:
                plant.RemoveJoint(joint)
            except RuntimeError as exc:
                raise HandModelError(
                    f"{parse_path}: cannot free the hand's root from its weld to the world "
                    f"({str(exc).splitlines()[0]}); the model's constraints should have been "
                    "taken out by drake_grasp's patching: please report this model"
                ) from exc
            has_parent.discard(joint.child_body().index())
    roots = [b for b in bodies if b.index() not in has_parent]
    if len(roots) > 1:
        names = ", ".join(b.name() for b in roots)
        raise HandModelError(
            f"{parse_path}: the model falls apart into {len(roots)} unconnected parts (root "
            f"links {names}); a hand must be one kinematic tree"
        )
    if roots:
        root = roots[0]
        plant.AddJoint(
            QuaternionFloatingJoint(FLOATING_BASE_JOINT, world.body_frame(), root.body_frame())
        )
    added = apply_model_facts(plant, instance, facts or ModelFacts())
    if notes is not None:
        notes.extend(added)
    return instance


def hand_joints(plant: Any, instance: Any) -> list[Any]:
    """The hand's movable joints (not the floating base), in position order (in joint-index
    order before the plant is finalized)."""
    joints = [plant.get_joint(i) for i in plant.GetJointIndices(instance)]
    joints = [
        j
        for j in joints
        if j.num_positions() > 0
        and j.name() != FLOATING_BASE_JOINT
        and j.parent_body().index() != plant.world_body().index()
    ]
    if not plant.is_finalized():
        return joints
    return sorted(joints, key=lambda j: j.position_start())


def _add_springs(plant: Any, joints: dict[str, Any], springs: tuple) -> list[str]:
    """Add each :class:`~.model_facts.JointSpring` as a Drake force element; one note."""
    from pydrake.multibody.tree import (
        PrismaticJoint,
        PrismaticSpring,
        RevoluteJoint,
        RevoluteSpring,
    )

    added, ignored = [], []
    for spring in springs:
        joint = joints.get(spring.joint)
        if isinstance(joint, RevoluteJoint):
            plant.AddForceElement(RevoluteSpring(joint, spring.reference, spring.stiffness))
        elif isinstance(joint, PrismaticJoint):
            plant.AddForceElement(PrismaticSpring(joint, spring.reference, spring.stiffness))
        else:
            ignored.append(spring.joint)
            continue
        added.append(f"{spring.joint} k={spring.stiffness:g} at {spring.reference:g}")
    notes = []
    if added:
        notes.append(
            f"joint springs from the model ({springs[0].source}; Drake's parser "
            "ignores them) added: " + ", ".join(added)
        )
    if ignored:
        notes.append(
            f"joint springs on {ignored} ignored: not a revolute or prismatic joint of the hand"
        )
    return notes


def apply_model_facts(plant: Any, instance: Any, facts: ModelFacts) -> list[str]:
    """Apply what the model file means but Drake did not make of it (plant not finalized):

    * **couplings** become coupler constraints (``q_follower = m q_leader + b``); followers get
      no actuator of their own;
    * **loop closures** become ball constraints (the second point where it is in the default
      posture);
    * every independent joint without an actuator gets one (``ADDED_ACTUATOR_PREFIX`` + joint
      name) with the file's effort limit, or :data:`DEFAULT_EFFORT_LIMIT` when it gives none;
    * an existing actuator whose effort limit differs from the file's own meaning (an MJCF
      ``<position>`` actuator's ``forcerange``, which Drake ignores) gets the file's limit;
    * the file's servo gains (MJCF ``<position kp>``, also through a tendon) go to the
      actuators drake_grasp added;
    * **joint springs** (MJCF ``stiffness``) become Drake ``RevoluteSpring`` /
      ``PrismaticSpring`` force elements.

    Returns one note per kind of change."""
    from pydrake.multibody.tree import PdControllerGains

    notes: list[str] = []
    joints = {j.name(): j for j in hand_joints(plant, instance)}
    followers = set()
    for c in facts.couplings:
        if c.follower not in joints or (c.leader and c.leader not in joints):
            notes.append(
                f"coupling {c.follower} = {c.multiplier:g} {c.leader or '1'} + "
                f"{c.offset:g} ({c.source}) names a joint the model does not have: "
                "ignored"
            )
            continue
        if not c.leader:
            notes.append(
                f"joint {c.follower} is fixed at {c.offset:g} by {c.source}: not "
                "supported, the joint stays free"
            )
            continue
        plant.AddCouplerConstraint(joints[c.follower], joints[c.leader], c.multiplier, c.offset)
        followers.add(c.follower)
    for closure in facts.closures:
        if not (
            plant.HasBodyNamed(closure.body_a, instance)
            and plant.HasBodyNamed(closure.body_b, instance)
        ):
            notes.append(
                f"loop closure {closure.body_a} - {closure.body_b} ({closure.source}) "
                "is not between two bodies of the hand: ignored"
            )
            continue
        body_a = plant.GetBodyByName(closure.body_a, instance)
        body_b = plant.GetBodyByName(closure.body_b, instance)
        plant.AddBallConstraint(body_a, np.asarray(closure.p_AP, float), body_b)
    if facts.closures:
        notes.append(
            f"{len(facts.closures)} loop closure(s) ({facts.closures[0].source}) "
            "become ball constraints"
        )
    notes.extend(_add_springs(plant, joints, facts.springs))
    existing = {}
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        if actuator.model_instance() == instance:
            existing[actuator.joint().name()] = actuator
    # A model that actuates some of its joints itself (MJCF actuators, also through tendons;
    # URDF transmissions) means the others to be passive (a linkage's joints, a spring link);
    # a model that actuates none (most hand URDFs) is read as fully actuated.
    file_actuated = set(facts.actuated_joints or ()) | set(facts.tendon_actuated)
    passive = [
        n
        for n in joints
        if file_actuated and n not in file_actuated and n not in existing and n not in followers
    ]
    added, defaulted, fixed = [], [], []
    for name, joint in joints.items():
        if name in passive:
            continue
        effort = facts.effort_limits.get(name)
        if name in existing:
            actuator = existing[name]
            if effort is not None and not np.isclose(actuator.effort_limit(), effort):
                fixed.append(f"{name} {actuator.effort_limit():.3g} -> {effort:.3g}")
                actuator.set_effort_limit(float(effort))
            continue
        if name in followers:
            continue
        if effort is None:
            defaulted.append(name)
            effort = DEFAULT_EFFORT_LIMIT
        actuator = plant.AddJointActuator(ADDED_ACTUATOR_PREFIX + name, joint, float(effort))
        added.append(name)
        if name in facts.controller_gains:
            kp, kd = facts.controller_gains[name]
            actuator.set_controller_gains(PdControllerGains(p=float(kp), d=float(kd)))
    if added:
        notes.append(
            f"the model actuates {len(existing)} of its {len(joints)} joints: added "
            f"actuators to {len(added)} independent joint(s) with the model's effort "
            "limits" + (f" ({len(followers)} coupled joint(s) follow)" if followers else "")
        )
    if passive:
        notes.append(f"joints the model does not actuate stay passive: {passive}")
    if defaulted:
        notes.append(
            f"no effort limit in the model for {defaulted}: used the default "
            f"{DEFAULT_EFFORT_LIMIT} (N m or N)"
        )
    if fixed:
        notes.append(
            "effort limits taken from the model's force ranges (Drake read the "
            "control range): " + ", ".join(fixed)
        )
    return notes


@dataclass
class ParsedHand:
    """A hand parsed alone for the analysis: its diagram, contexts, model instance, and the
    notes of what parsing applied."""

    plant: Any
    scene_graph: Any
    diagram: Any
    context: Any
    plant_context: Any
    instance: Any
    notes: list[str]


def parse_for_analysis(
    parse_path: Path, facts: ModelFacts | None = None, model_path: Path | None = None
) -> ParsedHand:
    """The hand alone in a continuous plant (finalized), with a context, for the analysis."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    notes: list[str] = []
    instance = add_hand_to_plant(plant, parse_path, facts, model_path=model_path, notes=notes)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return ParsedHand(
        plant,
        scene_graph,
        diagram,
        context,
        plant.GetMyMutableContextFromRoot(context),
        instance,
        notes,
    )


def apply_collision_filters(
    plant: Any, scene_graph: Any, instance: Any, pairs: tuple[tuple[str, str], ...]
) -> None:
    """Exclude collisions between the bodies of each pair (names in ``instance``)."""
    from pydrake.geometry import CollisionFilterDeclaration

    manager = scene_graph.collision_filter_manager()
    for a, b in pairs:
        set_a = plant.CollectRegisteredGeometries([plant.GetBodyByName(a, instance)])
        set_b = plant.CollectRegisteredGeometries([plant.GetBodyByName(b, instance)])
        manager.Apply(CollisionFilterDeclaration().ExcludeBetween(set_a, set_b))


# ----------------------------------------------------------------------------------------------
# The analysis
# ----------------------------------------------------------------------------------------------


@dataclass
class KinematicTree:
    parent: dict[str, str]  # body -> parent body (hand bodies only)
    joint: dict[str, Any]  # body -> its inboard joint
    children: dict[str, list[str]]
    has_collision: dict[str, bool]
    root: str


def build_tree(parsed: ParsedHand) -> KinematicTree:
    plant, instance = parsed.plant, parsed.instance
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
    names = {b.index(): b.name() for b in bodies}
    parent: dict[str, str] = {}
    joint: dict[str, Any] = {}
    children: dict[str, list[str]] = {b.name(): [] for b in bodies}
    for joint_index in plant.GetJointIndices(instance):
        j = plant.get_joint(joint_index)
        child, par = j.child_body().index(), j.parent_body().index()
        if child in names and par in names:
            parent[names[child]] = names[par]
            children[names[par]].append(names[child])
        joint[names[child]] = j
    roots = [b.name() for b in bodies if b.name() not in parent]
    has_collision = {b.name(): bool(plant.GetCollisionGeometriesForBody(b)) for b in bodies}
    return KinematicTree(parent, joint, children, has_collision, roots[0])


def path_to_root(tree: KinematicTree, body: str) -> list[str]:
    path = [body]
    while path[-1] in tree.parent:
        path.append(tree.parent[path[-1]])
    return path[::-1]


def is_movable(tree: KinematicTree, body: str) -> bool:
    j = tree.joint.get(body)
    return (
        j is not None
        and j.num_positions() > 0
        and j.name() != FLOATING_BASE_JOINT
        and body in tree.parent
    )
