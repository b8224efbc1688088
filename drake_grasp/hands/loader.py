"""Loading a hand: :func:`load_hand` prepares the model file, parses it, and derives the
:class:`~.description.HandDescription` in named steps (:func:`_describe`)."""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HandModelError
from ..parameters import FINGER_NAMES
from .analysis import (
    base_position,
    collision_filters,
    common_ancestor,
    find_chains,
    fingertip_sphere,
    flat_pad,
    floating_joint_name,
    identify_thumb,
    merge_linkages,
    orient_pads,
    pad_normal,
    palm_face_center,
    sample_postures,
    tip_points,
)
from .cache import _memory_cache, drake_version, read_cache, write_cache
from .description import Finger, FingerWorkspace, HandDescription
from .hand_parameters import derive_parameters
from .linkages import LinkageSolver
from .model_facts import ModelFacts
from .model_files import PreparedModel, prepare_model
from .overrides import read_overrides, unit_vector
from .parsing import (
    KinematicTree,
    ParsedHand,
    build_tree,
    hand_joints,
    is_movable,
    parse_for_analysis,
    path_to_root,
)

#: Bump when the derivation changes: invalidates cached descriptions.
ALGORITHM_VERSION = 11
#: Forward-kinematics samples per finger.
DEFAULT_SAMPLES = 1200
#: Bodies closer than this at rest (palm-finger or same-chain pairs) get a collision filter (m).
DEFAULT_FILTER_MARGIN = 0.003


def load_hand(
    path: str | os.PathLike,
    overrides: dict | str | os.PathLike | None = None,
    *,
    num_fingers: int | None = None,
    samples: int = DEFAULT_SAMPLES,
    filter_margin: float = DEFAULT_FILTER_MARGIN,
    use_cache: bool = True,
) -> HandDescription:
    """Load a hand model (.sdf, .urdf or MJCF .xml) and derive its description.

    Args:
        path: the model file.
        overrides: a dict or a TOML file path fixing parts of the automatic analysis (keys:
            palm, thumb, fingers, ignore_bodies, names, palm_normal, forward_axis, tips; see
            :meth:`HandDescription.overrides_toml`). By default ``<model stem>.hand.toml`` next
            to the model is used if it exists.
        num_fingers: if given, the hand must have at least this many fingers (HandModelError
            otherwise) and ``parameters`` describes the thumb and the first num_fingers - 1.
        samples: forward-kinematics samples per finger.
        filter_margin: bodies closer than this at rest get a collision filter (palm-finger and
            same-chain pairs).
        use_cache: read and write the analysis cache.

    Raises:
        HandModelError: unreadable or unsupported model, no finger chains, fewer fingers than
            asked for, meshes that cannot be converted, a bad override.
    """
    model = Path(path).expanduser()
    prepared = prepare_model(model)
    data, override_source = read_overrides(model, overrides)
    key_source = json.dumps(
        {
            "model": hashlib.sha256(model.read_bytes()).hexdigest(),
            "overrides": data,
            "samples": samples,
            "margin": filter_margin,
            "version": ALGORITHM_VERSION,
            "drake": drake_version(),
        },
        sort_keys=True,
        default=str,
    )
    key = hashlib.sha256(key_source.encode()).hexdigest()[:24]
    hand = _memory_cache.get(key) if use_cache else None
    if hand is None and use_cache:
        hand = read_cache(key)
    if hand is None:
        hand = _describe(model, prepared, data, override_source, samples, filter_margin, key)
        if use_cache:
            write_cache(key, hand)
    if use_cache:
        _memory_cache[key] = hand
    hand = replace(hand, model_path=model, parse_path=prepared.path)
    if num_fingers is not None:
        hand.select_fingers(num_fingers)
        if num_fingers != hand.num_fingers:
            hand = replace(hand, parameters=hand.parameters_for(num_fingers))
    return hand


def _with_couplings(
    q: np.ndarray, couplings: list, index_of: dict[str, int], lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """``q`` (over the hand's joints) with every coupling's follower set from its leader
    (repeated so chains of couplings resolve), clipped into the joint limits."""
    q = np.array(q, float)
    for _ in range(max(1, len(couplings))):
        for c in couplings:
            k = index_of[c.follower]
            q[k] = np.clip(c.multiplier * q[index_of[c.leader]] + c.offset, lower[k], upper[k])
    return q


@dataclass(frozen=True)
class _Joints:
    """The hand's movable joints (not the floating base), in position order, with the limits
    they are sampled within, effort limits (inf: no actuator), damping, the couplings among
    them, and the rest and relaxed postures (couplings applied)."""

    joints: list
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    damping: np.ndarray
    index_of: dict[str, int]
    couplings: list
    rest: np.ndarray
    relaxed: np.ndarray

    def coupled(self, q: np.ndarray) -> np.ndarray:
        """``q`` with the couplings' followers set from their leaders (:func:`_with_couplings`)."""
        return _with_couplings(q, self.couplings, self.index_of, self.lower, self.upper)


@dataclass(frozen=True)
class _Chains:
    """The palm body and the finger chains below it (tip body -> the chain's bodies, the palm
    excluded); ``linkage``: each closed linkage's other chain (its leaf) -> the finger it
    drives; ``all_chains``: every chain found, the linkages' included (empty with a fingers
    override)."""

    palm: str
    chains: dict[str, list[str]]
    linkage: dict[str, str]
    all_chains: dict[str, list[str]]

    def linkage_bodies(self, tip: str) -> tuple[str, ...]:
        """The bodies of the closed linkages that drive the finger ``tip``."""
        return tuple(
            b for leaf, owner in self.linkage.items() if owner == tip for b in self.all_chains[leaf]
        )


@dataclass(frozen=True)
class _RestPads:
    """The chains at the rest posture, in the palm frame: fingertip sphere centres, pad
    normals, and the finger bases (the chains' first movable joints)."""

    centers: dict[str, np.ndarray]
    normals: dict[str, np.ndarray]
    bases: dict[str, np.ndarray]


def _describe(
    model: Path,
    prepared: PreparedModel,
    data: dict,
    override_source: str,
    samples: int,
    filter_margin: float,
    key: str,
) -> HandDescription:
    """The description of the prepared ``model`` with the overrides ``data``, step by step;
    ``notes`` and ``detection`` collect what each step found and how."""
    notes = list(prepared.notes)
    detection: dict[str, str] = {}
    parsed = parse_for_analysis(prepared.path, prepared.facts, model)
    notes += parsed.notes
    plant, instance = parsed.plant, parsed.instance
    tree = build_tree(parsed)
    joints = _hand_joints(parsed, prepared.facts, model, notes)
    chains = _finger_chains(tree, prepared.facts, data, model, notes, detection)
    q_rest = _set_rest_posture(parsed, joints)
    raw, ambiguous = _fingertips(parsed, tree, chains, data.get("tips", {}), model, notes)
    workspaces = _sample_workspaces(
        parsed, prepared.facts, joints, chains.palm, raw, q_rest, samples
    )
    _choose_pad_sides(workspaces, raw, ambiguous, notes)
    _find_flat_pads(parsed, raw, notes)
    thumb = _thumb(parsed, tree, chains.palm, raw, workspaces, data, notes, detection)
    others = [t for t in raw if t != thumb]
    rest = _rest_pads(parsed, tree, chains.palm, raw)
    forward, palm_normal = _palm_axes(rest, thumb, others, data, model, notes, detection)
    palm_center = palm_face_center(parsed, chains.palm, palm_normal, notes)
    others = _across_palm(rest.bases, thumb, others, np.cross(palm_normal, forward))
    if "fingers" in data:
        others = [t for t in data["fingers"] if t != thumb]
    names = _finger_names(thumb, others, data.get("names", {}))
    fingers = _fingers(raw, names, [thumb, *others], thumb, rest.bases)
    workspaces_by_name = {names[t]: w for t, w in workspaces.items()}
    params, apertures = derive_parameters(
        fingers, workspaces_by_name, palm_center, palm_normal, forward
    )
    filters, touching = _collision_filters(parsed, tree, chains, joints, filter_margin, notes)
    if override_source:
        notes.append(f"overrides from {override_source}")
    return HandDescription(
        model_path=model,
        parse_path=prepared.path,
        model_format=prepared.model_format,
        model_name=plant.GetModelInstanceName(instance),
        floating_base_joint=floating_joint_name(plant, tree),
        root_body=tree.root,
        fingers=fingers,
        palm_body=chains.palm,
        palm_center=palm_center,
        palm_normal=palm_normal,
        approach_axis=palm_normal.copy(),
        forward_axis=forward,
        X_palm_frame=_palm_frame(forward, palm_normal, palm_center),
        joint_names=tuple(j.name() for j in joints.joints),
        joint_lower=joints.lower,
        joint_upper=joints.upper,
        effort_limits=joints.effort,
        damping=joints.damping,
        rest_posture=joints.rest,
        relaxed_posture=joints.relaxed,
        collision_filter_pairs=filters,
        touching_at_rest=touching,
        parameters=params,
        workspaces=workspaces_by_name,
        apertures=apertures,
        detection=detection,
        notes=tuple(notes),
        cache_key=key,
        model_facts=replace(prepared.facts, closures=_closures_in(plant, instance, prepared.facts)),
    )


def _hand_joints(parsed: ParsedHand, facts: ModelFacts, model: Path, notes: list[str]) -> _Joints:
    """Movable joints of the hand (not the floating base), in position order: each has one
    degree of freedom (HandModelError otherwise); a joint without limits is sampled over
    [-pi, pi] (noted); the effort limits are the actuators'; the couplings are the model's
    among these joints."""
    plant, instance = parsed.plant, parsed.instance
    joints = hand_joints(plant, instance)
    multi = [j.name() for j in joints if j.num_positions() != 1]
    if multi:
        raise HandModelError(
            f"{model}: joints {multi} have several degrees of freedom; "
            "drake_grasp supports revolute and prismatic finger joints"
        )
    lower = np.array([j.position_lower_limits()[0] for j in joints])
    upper = np.array([j.position_upper_limits()[0] for j in joints])
    unbounded = [
        j.name()
        for j, lo, hi in zip(joints, lower, upper, strict=True)
        if not (np.isfinite(lo) and np.isfinite(hi))
    ]
    if unbounded:
        notes.append(f"joints without limits sampled over [-pi, pi]: {unbounded}")
    lower, upper = _sampling_limits(lower, upper)
    effort = np.full(len(joints), np.inf)
    index_of = {j.name(): k for k, j in enumerate(joints)}
    for a_index in plant.GetJointActuatorIndices(instance):
        actuator = plant.get_joint_actuator(a_index)
        if actuator.joint().name() in index_of:
            effort[index_of[actuator.joint().name()]] = actuator.effort_limit()
    damping = np.array([float(j.default_damping_vector()[0]) for j in joints])
    couplings = [c for c in facts.couplings if c.follower in index_of and c.leader in index_of]
    return _Joints(
        joints=joints,
        lower=lower,
        upper=upper,
        effort=effort,
        damping=damping,
        index_of=index_of,
        couplings=couplings,
        rest=_with_couplings(np.clip(0.0, lower, upper), couplings, index_of, lower, upper),
        relaxed=_with_couplings(0.5 * (lower + upper), couplings, index_of, lower, upper),
    )


def _sampling_limits(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The joint limits to sample within: an infinite lower limit becomes -pi, an infinite
    upper limit pi."""
    return np.where(np.isfinite(lower), lower, -math.pi), np.where(
        np.isfinite(upper), upper, math.pi
    )


def _override_tips(tree: KinematicTree, data: dict) -> list[str]:
    """Checks that the bodies the override names exist (HandModelError otherwise) and returns
    its fingertips: the thumb first when it is not among the fingers; [] when the override
    names neither."""
    ignore = set(data.get("ignore_bodies", []))
    body_names = set(tree.parent) | {tree.root}
    for name in ignore | ({data["palm"]} if "palm" in data else set()):
        if name not in body_names:
            raise HandModelError(
                f"override names body {name!r}, which the model does not "
                f"have; its bodies: {sorted(body_names)}"
            )
    tips: list[str] = []
    if "fingers" in data or "thumb" in data:
        tips = list(data.get("fingers", []))
        if "thumb" in data and data["thumb"] not in tips:
            tips = [data["thumb"], *tips]
        for t in tips:
            if t not in body_names:
                raise HandModelError(
                    f"override names fingertip body {t!r}, which the model "
                    f"does not have; its bodies: {sorted(body_names)}"
                )
        if "fingers" in data and len(tips) < 2:
            raise HandModelError(
                f"override names {len(tips)} fingertip(s) ({tips}): a grasp needs at least two "
                "fingers, the thumb included; list every fingertip body under 'fingers'"
            )
    return tips


def _finger_chains(
    tree: KinematicTree,
    facts: ModelFacts,
    data: dict,
    model: Path,
    notes: list[str],
    detection: dict[str, str],
) -> _Chains:
    """The palm and the finger chains: the override's fingertips below its palm (or their
    common ancestor), else the chains found in the tree (a closed linkage's chains merged
    into the finger they drive), only those below an override palm."""
    tips = _override_tips(tree, data)
    if "fingers" in data:
        palm = data.get("palm") or common_ancestor(tree, tips)
        chains = {}
        for t in tips:
            path = path_to_root(tree, t)
            if palm not in path:
                raise HandModelError(f"override: fingertip {t!r} is not below palm {palm!r}")
            chains[t] = path[path.index(palm) + 1 :]
        detection["chains"] = "override"
        found = _Chains(palm=palm, chains=chains, linkage={}, all_chains={})
    else:
        found = _found_chains(tree, facts, data, model, notes)
        detection["chains"] = "auto"
    detection["palm"] = "override" if "palm" in data else "auto"
    if len(found.chains) > 5:
        notes.append(f"{len(found.chains)} finger chains found; HandParameters covers at most 5")
    return found


def _found_chains(
    tree: KinematicTree, facts: ModelFacts, data: dict, model: Path, notes: list[str]
) -> _Chains:
    """The palm and chains found in the tree (:func:`~.analysis.find_chains`, the override's
    ignored bodies left out), closed linkages merged (noted), below the override's palm if
    it names one."""
    palm, found = find_chains(tree, set(data.get("ignore_bodies", [])), model)
    all_chains = dict(found)
    chains, linkage = merge_linkages(all_chains, facts.closures)
    if linkage:
        notes.append(
            "closed linkages: "
            + ", ".join(
                f"{leaf!r} is a link of {owner!r}'s linkage, not a finger"
                for leaf, owner in linkage.items()
            )
        )
    if "palm" in data:
        palm = data["palm"]
        chains = {
            t: (p := path_to_root(tree, t))[p.index(palm) + 1 :]
            for t in chains
            if palm in path_to_root(tree, t)
        }
    return _Chains(palm=palm, chains=chains, linkage=linkage, all_chains=all_chains)


def _set_rest_posture(parsed: ParsedHand, joints: _Joints) -> np.ndarray:
    """Puts the plant at the hand's rest posture; returns its full position vector."""
    plant, ctx = parsed.plant, parsed.plant_context
    q_full = plant.GetPositions(ctx).copy()
    for j, q in zip(joints.joints, joints.rest, strict=True):
        q_full[j.position_start()] = q
    plant.SetPositions(ctx, q_full)
    return q_full


def _fingertips(
    parsed: ParsedHand,
    tree: KinematicTree,
    chains: _Chains,
    tip_override: dict,
    model: Path,
    notes: list[str],
) -> tuple[dict[str, dict[str, Any]], set[str]]:
    """Fingertip spheres and pads at the rest posture: per chain, its bodies and joints (a
    closed linkage's that drive it included), the fingertip sphere (centre in the tip body's
    frame, radius), the pad normal and the tip geometry's kind, with the ``tips`` override;
    and the chains whose last joint does not say which way the finger flexes (prismatic, or a
    symmetric range)."""
    ambiguous: set[str] = set()
    raw: dict[str, dict[str, Any]] = {}
    for tip, bodies in chains.chains.items():
        movable = [b for b in bodies if is_movable(tree, b)]
        if not movable:
            raise HandModelError(f"{model}: chain to {tip!r} has no movable joint")
        last_joint = tree.joint[movable[-1]]
        center, radius, o, axis_T, kind = fingertip_sphere(parsed, tip, movable[-1], tree)
        normal, note = pad_normal(last_joint, center, o, axis_T)
        if note:
            notes.append(note)
        lo, hi = last_joint.position_lower_limits()[0], last_joint.position_upper_limits()[0]
        if not hasattr(last_joint, "revolute_axis") or abs(lo + hi) < 1e-9:
            ambiguous.add(tip)
        if tip in tip_override:
            t = tip_override[tip]
            center = np.asarray(t.get("center", center), float)
            radius = float(t.get("radius", radius))
            if "normal" in t:
                normal = unit_vector(t["normal"], f"tips.{tip}.normal")
                ambiguous.discard(tip)
            kind = "override"
        # A closed linkage's other links (a gripper's driver and coupler) drive this finger.
        linkage = chains.linkage_bodies(tip)
        links = [b for b in linkage if is_movable(tree, b)]
        raw[tip] = {
            "bodies": tuple(bodies) + linkage,
            "joints": tuple(tree.joint[b].name() for b in [*links, *movable]),
            "center": center,
            "radius": radius,
            "normal": normal,
            "kind": kind,
        }
    return raw, ambiguous


def _closures_in(plant: Any, instance: Any, facts: ModelFacts) -> tuple:
    """The model's loop closures between bodies of the hand's model instance."""
    return tuple(
        c
        for c in facts.closures
        if plant.HasBodyNamed(c.body_a, instance) and plant.HasBodyNamed(c.body_b, instance)
    )


def _linkage_solver(plant: Any, instance: Any, facts: ModelFacts, joints: _Joints) -> LinkageSolver:
    """Solves the closed linkages' passive joints (no actuator, no coupling leader) so that
    the loops stay closed."""
    passive = [
        j.name()
        for j, e in zip(joints.joints, joints.effort, strict=True)
        if not np.isfinite(e) and j.name() not in {c.follower for c in joints.couplings}
    ]
    closures = _closures_in(plant, instance, facts)
    return LinkageSolver(plant, plant.CreateDefaultContext(), instance, closures, passive)


def _sample_workspaces(
    parsed: ParsedHand,
    facts: ModelFacts,
    joints: _Joints,
    palm: str,
    raw: dict[str, dict[str, Any]],
    q_rest: np.ndarray,
    samples: int,
) -> dict[str, FingerWorkspace]:
    """Forward-kinematics sampling of every chain at once (chains are independent): per
    chain, ``samples`` postures of its joints (seeded; the couplings' followers with their
    leaders, the closed linkages solved) and where its fingertip sphere's centre, pad normal
    and contact point are in the palm frame. Leaves the plant at ``q_rest``."""
    plant, ctx, instance = parsed.plant, parsed.plant_context, parsed.instance
    palm_frame = plant.GetBodyByName(palm, instance).body_frame()
    rng = np.random.default_rng(0)
    chain_q = {}
    for tip, info in raw.items():
        idx = [joints.index_of[n] for n in info["joints"]]
        chain_q[tip] = (idx, sample_postures(joints.lower[idx], joints.upper[idx], samples, rng))
    centers = {t: np.zeros((samples, 3)) for t in raw}
    normals = {t: np.zeros((samples, 3)) for t in raw}
    rotations = {t: np.zeros((samples, 3, 3)) for t in raw}
    tip_frames = {t: plant.GetBodyByName(t, instance).body_frame() for t in raw}
    starts = np.array([j.position_start() for j in joints.joints], dtype=int)
    hand_q = q_rest[starts].copy()
    linkages = _linkage_solver(plant, instance, facts, joints)
    for s in range(samples):
        for idx, qs in chain_q.values():
            hand_q[idx] = qs[s]
        q = q_rest.copy()
        q[starts] = joints.coupled(hand_q)
        if linkages.active:
            q = linkages.solve(q, guess=q_rest)
        plant.SetPositions(ctx, q)
        for t, frame in tip_frames.items():
            X = plant.CalcRelativeTransform(ctx, palm_frame, frame)
            R = X.rotation().matrix()
            centers[t][s] = X.translation() + R @ raw[t]["center"]
            normals[t][s] = R @ raw[t]["normal"]
            rotations[t][s] = R
    plant.SetPositions(ctx, q_rest)
    return {
        t: FingerWorkspace(
            centers[t], normals[t], centers[t] + raw[t]["radius"] * normals[t], rotations[t]
        )
        for t in raw
    }


def _choose_pad_sides(
    workspaces: dict[str, FingerWorkspace],
    raw: dict[str, dict[str, Any]],
    ambiguous: set[str],
    notes: list[str],
) -> None:
    """Turns the pads :func:`~.analysis.orient_pads` chooses to flip (it updates
    ``workspaces``; this the chains' rest pad normals in ``raw``), with a note each."""
    for tip in orient_pads(workspaces, {t: raw[t]["radius"] for t in raw}, ambiguous):
        raw[tip]["normal"] = -raw[tip]["normal"]
        notes.append(
            f"pad of {tip!r} is on the side that faces the other fingers (its joint "
            "range does not say which way it flexes)"
        )


def _find_flat_pads(parsed: ParsedHand, raw: dict[str, dict[str, Any]], notes: list[str]) -> None:
    """Each chain's flat pad face (:func:`~.analysis.flat_pad`) into ``raw``, with a note when
    any tip has one; none for a tip whose sphere an override gives."""
    flat = []
    for tip, info in raw.items():
        info["pad_face"] = (
            None
            if info["kind"] in ("sphere", "capsule", "override")
            else flat_pad(tip_points(parsed, tip), info["normal"], info["center"], info["radius"])
        )
        if info["pad_face"] is not None:
            flat.append(tip)
    if flat:
        notes.append(
            f"flat fingertip pads on {flat}: the inverse kinematics lays each flat on the "
            "surface (the fingertip sphere is not where a flat face touches once tilted), "
            "except on a finger with a passive joint, whose linkage orients its pad"
        )


def _thumb(
    parsed: ParsedHand,
    tree: KinematicTree,
    palm: str,
    raw: dict[str, dict[str, Any]],
    workspaces: dict[str, FingerWorkspace],
    data: dict,
    notes: list[str],
    detection: dict[str, str],
) -> str:
    """The thumb's tip body: the override's (it must be a fingertip), else
    :func:`~.analysis.identify_thumb`'s."""
    radii = {t: raw[t]["radius"] for t in raw}
    if "thumb" in data:
        thumb = data["thumb"]
        if thumb not in raw:
            raise HandModelError(
                f"override thumb {thumb!r} is not a fingertip body; the "
                f"fingertips are {sorted(raw)}"
            )
        detection["thumb"] = "override"
        return thumb
    thumb, detection["thumb"] = identify_thumb(raw, workspaces, radii, tree, parsed, palm, notes)
    return thumb


def _rest_pads(
    parsed: ParsedHand, tree: KinematicTree, palm: str, raw: dict[str, dict[str, Any]]
) -> _RestPads:
    """Where the chains' fingertip spheres, pad normals and bases are in the palm frame at the
    rest posture (the plant is at it)."""
    plant, ctx, instance = parsed.plant, parsed.plant_context, parsed.instance
    palm_frame = plant.GetBodyByName(palm, instance).body_frame()
    centers, normals = {}, {}
    for t in raw:
        X = plant.CalcRelativeTransform(
            ctx, palm_frame, plant.GetBodyByName(t, instance).body_frame()
        )
        centers[t] = X.multiply(raw[t]["center"])
        normals[t] = X.rotation().matrix() @ raw[t]["normal"]
    bases = {t: base_position(plant, ctx, palm_frame, tree, raw[t], instance) for t in raw}
    return _RestPads(centers=centers, normals=normals, bases=bases)


def _palm_axes(
    rest: _RestPads,
    thumb: str,
    others: list[str],
    data: dict,
    model: Path,
    notes: list[str],
    detection: dict[str, str],
) -> tuple[np.ndarray, np.ndarray]:
    """Palm axes, (forward, normal) in the palm frame, orthonormal: forward from the rest
    posture's fingers (base to fingertip, the thumb left out), normal from their pads; a
    gripper's (:func:`_jaw_line`) along its fingers (:func:`_gripper_axes`); either from the
    override. HandModelError when the normal is undefined (along the forward axis)."""
    if "forward_axis" in data:
        forward = unit_vector(data["forward_axis"], "forward_axis")
        detection["forward_axis"] = "override"
    else:
        forward = np.mean([rest.centers[t] - rest.bases[t] for t in others], axis=0)
        forward /= np.linalg.norm(forward)
        detection["forward_axis"] = "auto"
    jaw = _jaw_line(rest.centers, rest.normals, thumb)
    if "palm_normal" in data:
        palm_normal = unit_vector(data["palm_normal"], "palm_normal")
        detection["palm_normal"] = "override"
    elif jaw is not None and "forward_axis" not in data:
        forward, palm_normal = _gripper_axes(forward, jaw)
        detection["palm_normal"] = "gripper"
        notes.append(
            "the fingers' pads face each other along the line between them (a "
            "gripper): the approach axis is along the fingers"
        )
    else:
        palm_normal = np.mean([rest.normals[t] for t in others], axis=0)
        detection["palm_normal"] = "auto"
    palm_normal = palm_normal - np.dot(palm_normal, forward) * forward
    if np.linalg.norm(palm_normal) < 1e-6:
        raise HandModelError(
            f"{model}: the palm normal is undefined (finger pads point along "
            "the fingers); give palm_normal in an override"
        )
    palm_normal /= np.linalg.norm(palm_normal)
    return forward, palm_normal


def _jaw_line(
    rest_centers: dict[str, np.ndarray], rest_normals: dict[str, np.ndarray], thumb: str
) -> np.ndarray | None:
    """The unit thumb-to-finger line of a two-finger hand whose pads face each other along it
    at rest (within 45 degrees: a gripper's jaws), else None."""
    if len(rest_centers) != 2:
        return None
    other = next(t for t in rest_centers if t != thumb)
    line = rest_centers[other] - rest_centers[thumb]
    if np.linalg.norm(line) < 1e-9:
        return None
    line = line / np.linalg.norm(line)
    cos45 = math.cos(math.radians(45.0))
    if rest_normals[thumb] @ line >= cos45 and rest_normals[other] @ -line >= cos45:
        return line
    return None


def _gripper_axes(forward: np.ndarray, jaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A gripper's (forward, normal): the jaws' pads face each other across the line between
    them, so the hand approaches along its fingers. The palm frame's normal (the approach
    axis) is the fingers' direction ``forward`` less its part along the unit ``jaw`` line (not
    normalized here), the forward axis ``jaw`` x that normal (unit): normal to both."""
    palm_normal = forward - np.dot(forward, jaw) * jaw
    return np.cross(jaw, palm_normal / np.linalg.norm(palm_normal)), palm_normal


def _across_palm(
    bases: dict[str, np.ndarray], thumb: str, others: list[str], lateral: np.ndarray
) -> list[str]:
    """Finger order across the palm from the thumb side: ``others`` by their bases' position
    along ``lateral``, starting from the side the thumb's base is on."""
    thumb_side = (
        np.sign(np.dot(bases[thumb] - np.mean([bases[t] for t in others], axis=0), lateral)) or 1.0
    )
    return sorted(others, key=lambda t: -thumb_side * float(np.dot(bases[t], lateral)))


def _finger_names(thumb: str, others: list[str], override: dict[str, str]) -> dict[str, str]:
    """Tip body -> finger name: "thumb", then the others in order "index", "middle", "ring",
    "little" (three others: no little finger), "finger_5" and on past four; the override's
    names replace these. HandModelError when two fingers get the same name."""
    default_names = (
        list(FINGER_NAMES[1:]) if len(others) >= 4 else list(FINGER_NAMES[1 : 1 + len(others)])
    )
    default_names += [f"finger_{k}" for k in range(len(default_names) + 1, len(others) + 1)]
    names = {thumb: "thumb", **dict(zip(others, default_names, strict=False))}
    names.update(override)
    if len(set(names.values())) != len(names):
        raise HandModelError(f"finger names must be unique, got {names}")
    return names


def _fingers(
    raw: dict[str, dict[str, Any]],
    names: dict[str, str],
    order: list[str],
    thumb: str,
    bases: dict[str, np.ndarray],
) -> tuple[Finger, ...]:
    """The :class:`~.description.Finger` of each tip body in ``order``."""
    return tuple(
        Finger(
            name=names[t],
            tip_body=t,
            chain_bodies=raw[t]["bodies"],
            joint_names=raw[t]["joints"],
            sphere_center=raw[t]["center"],
            radius=raw[t]["radius"],
            pad_normal=raw[t]["normal"],
            contact_point=raw[t]["center"] + raw[t]["radius"] * raw[t]["normal"],
            is_thumb=t == thumb,
            base_position=bases[t],
            tip_geometry=raw[t]["kind"],
            pad_face=raw[t].get("pad_face"),
        )
        for t in order
    )


def _collision_filters(
    parsed: ParsedHand,
    tree: KinematicTree,
    chains: _Chains,
    joints: _Joints,
    filter_margin: float,
    notes: list[str],
) -> tuple[tuple[tuple[str, str], ...], tuple[tuple[str, str], ...]]:
    """The body pairs to filter and those of different fingers touching at rest (noted):
    :func:`~.analysis.collision_filters`."""
    filters, touching = collision_filters(
        parsed, tree, chains.palm, chains.chains, joints.joints, joints.rest, filter_margin
    )
    if touching:
        notes.append(
            f"bodies of different fingers closer than {filter_margin * 1000:.1f} mm at "
            f"rest (not filtered): {touching}"
        )
    return filters, touching


def _palm_frame(forward: np.ndarray, normal: np.ndarray, center: np.ndarray) -> np.ndarray:
    """The 4x4 palm frame in the palm body's frame: x forward, y = normal x forward, z the
    palm normal, origin at the palm face's centre."""
    X = np.eye(4)
    X[:3, 0] = forward
    X[:3, 1] = np.cross(normal, forward)
    X[:3, 2] = normal
    X[:3, 3] = center
    return X
