"""Loading a hand: :func:`load_hand` prepares the model file, parses it, and derives the
:class:`~.description.HandDescription` in named steps (:func:`_describe`)."""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import replace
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
    floating_joint_name,
    identify_thumb,
    merge_linkages,
    orient_pads,
    pad_normal,
    palm_face_center,
    sample_postures,
)
from .cache import _memory_cache, drake_version, read_cache, write_cache
from .description import Finger, FingerWorkspace, HandDescription
from .hand_parameters import derive_parameters
from .linkages import LinkageSolver
from .model_files import PreparedModel, prepare_model
from .overrides import read_overrides, unit_vector
from .parsing import (
    build_tree,
    hand_joints,
    is_movable,
    parse_for_analysis,
    path_to_root,
)

#: Bump when the derivation changes: invalidates cached descriptions.
ALGORITHM_VERSION = 8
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


def _describe(
    model: Path,
    prepared: PreparedModel,
    data: dict,
    override_source: str,
    samples: int,
    filter_margin: float,
    key: str,
) -> HandDescription:
    notes = list(prepared.notes)
    detection: dict[str, str] = {}
    parsed = parse_for_analysis(prepared.path, prepared.facts, model)
    notes += parsed.notes
    plant, ctx, instance = parsed.plant, parsed.plant_context, parsed.instance
    tree = build_tree(parsed)

    # Movable joints of the hand (not the floating base), in position order.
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
    lower = np.where(np.isfinite(lower), lower, -math.pi)
    upper = np.where(np.isfinite(upper), upper, math.pi)
    effort = np.full(len(joints), np.inf)
    index_of = {j.name(): k for k, j in enumerate(joints)}
    for a_index in plant.GetJointActuatorIndices(instance):
        actuator = plant.get_joint_actuator(a_index)
        if actuator.joint().name() in index_of:
            effort[index_of[actuator.joint().name()]] = actuator.effort_limit()
    damping = np.array([float(j.default_damping_vector()[0]) for j in joints])
    couplings = [
        c for c in prepared.facts.couplings if c.follower in index_of and c.leader in index_of
    ]
    rest = _with_couplings(np.clip(0.0, lower, upper), couplings, index_of, lower, upper)
    relaxed = _with_couplings(0.5 * (lower + upper), couplings, index_of, lower, upper)

    ignore = set(data.get("ignore_bodies", []))
    body_names = set(tree.parent) | {tree.root}
    for name in ignore | ({data["palm"]} if "palm" in data else set()):
        if name not in body_names:
            raise HandModelError(
                f"override names body {name!r}, which the model does not "
                f"have; its bodies: {sorted(body_names)}"
            )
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
    linkage: dict[str, str] = {}
    all_chains: dict[str, list[str]] = {}
    if "fingers" in data:
        palm = data.get("palm") or common_ancestor(tree, tips)
        chains = {}
        for t in tips:
            path = path_to_root(tree, t)
            if palm not in path:
                raise HandModelError(f"override: fingertip {t!r} is not below palm {palm!r}")
            chains[t] = path[path.index(palm) + 1 :]
        detection["chains"] = "override"
    else:
        palm, found = find_chains(tree, ignore, model)
        all_chains.update(found)
        chains, linkage = merge_linkages(all_chains, prepared.facts.closures)
        if linkage:
            notes.append(
                "closed linkages: "
                + ", ".join(
                    f"{leaf!r} is a link of {owner!r}'s linkage, not a finger"
                    for leaf, owner in linkage.items()
                )
            )
        detection["chains"] = "auto"
        if "palm" in data:
            palm = data["palm"]
            chains = {
                t: (p := path_to_root(tree, t))[p.index(palm) + 1 :]
                for t in chains
                if palm in path_to_root(tree, t)
            }
    detection["palm"] = "override" if "palm" in data else "auto"
    if len(chains) > 5:
        notes.append(f"{len(chains)} finger chains found; HandParameters covers at most 5")

    # Fingertip spheres and pads at the rest posture.
    q_full = plant.GetPositions(ctx).copy()
    for j, q in zip(joints, rest, strict=True):
        q_full[j.position_start()] = q
    plant.SetPositions(ctx, q_full)
    tip_override = data.get("tips", {})
    ambiguous: set[str] = set()
    raw: dict[str, dict[str, Any]] = {}
    for tip, bodies in chains.items():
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
        links = [
            b
            for leaf, owner in linkage.items()
            if owner == tip
            for b in all_chains[leaf]
            if is_movable(tree, b)
        ]
        raw[tip] = {
            "bodies": tuple(bodies)
            + tuple(b for leaf, owner in linkage.items() if owner == tip for b in all_chains[leaf]),
            "joints": tuple(tree.joint[b].name() for b in [*links, *movable]),
            "center": center,
            "radius": radius,
            "normal": normal,
            "kind": kind,
        }

    # Forward-kinematics sampling of every chain at once (chains are independent).
    palm_frame = plant.GetBodyByName(palm, instance).body_frame()
    rng = np.random.default_rng(0)
    chain_q = {}
    for tip, info in raw.items():
        idx = [index_of[n] for n in info["joints"]]
        chain_q[tip] = (idx, sample_postures(lower[idx], upper[idx], samples, rng))
    centers = {t: np.zeros((samples, 3)) for t in raw}
    normals = {t: np.zeros((samples, 3)) for t in raw}
    tip_frames = {t: plant.GetBodyByName(t, instance).body_frame() for t in raw}
    starts = np.array([j.position_start() for j in joints], dtype=int)
    hand_q = q_full[starts].copy()
    passive = [
        j.name()
        for j, e in zip(joints, effort, strict=True)
        if not np.isfinite(e) and j.name() not in {c.follower for c in couplings}
    ]
    closures = tuple(
        c
        for c in prepared.facts.closures
        if plant.HasBodyNamed(c.body_a, instance) and plant.HasBodyNamed(c.body_b, instance)
    )
    linkages = LinkageSolver(plant, plant.CreateDefaultContext(), instance, closures, passive)
    for s in range(samples):
        for idx, qs in chain_q.values():
            hand_q[idx] = qs[s]
        q = q_full.copy()
        q[starts] = _with_couplings(hand_q, couplings, index_of, lower, upper)
        if linkages.active:
            q = linkages.solve(q, guess=q_full)
        plant.SetPositions(ctx, q)
        for t, frame in tip_frames.items():
            X = plant.CalcRelativeTransform(ctx, palm_frame, frame)
            R = X.rotation().matrix()
            centers[t][s] = X.translation() + R @ raw[t]["center"]
            normals[t][s] = R @ raw[t]["normal"]
    plant.SetPositions(ctx, q_full)
    workspaces = {
        t: FingerWorkspace(centers[t], normals[t], centers[t] + raw[t]["radius"] * normals[t])
        for t in raw
    }
    for tip in orient_pads(workspaces, {t: raw[t]["radius"] for t in raw}, ambiguous):
        raw[tip]["normal"] = -raw[tip]["normal"]
        notes.append(
            f"pad of {tip!r} is on the side that faces the other fingers (its joint "
            "range does not say which way it flexes)"
        )

    # The thumb.
    radii = {t: raw[t]["radius"] for t in raw}
    if "thumb" in data:
        thumb = data["thumb"]
        if thumb not in raw:
            raise HandModelError(
                f"override thumb {thumb!r} is not a fingertip body; the "
                f"fingertips are {sorted(raw)}"
            )
        detection["thumb"] = "override"
    else:
        thumb, detection["thumb"] = identify_thumb(
            raw, workspaces, radii, tree, parsed, palm, notes
        )
    others = [t for t in raw if t != thumb]

    # Palm axes: forward from the rest-posture fingers, normal from their pads.
    rest_center = {
        t: plant.CalcRelativeTransform(ctx, palm_frame, tip_frames[t]).multiply(raw[t]["center"])
        for t in raw
    }
    base = {t: base_position(plant, ctx, palm_frame, tree, raw[t], instance) for t in raw}
    if "forward_axis" in data:
        forward = unit_vector(data["forward_axis"], "forward_axis")
        detection["forward_axis"] = "override"
    else:
        forward = np.mean([rest_center[t] - base[t] for t in others], axis=0)
        forward /= np.linalg.norm(forward)
        detection["forward_axis"] = "auto"
    jaw = _jaw_line(
        rest_center,
        {
            t: plant.CalcRelativeTransform(ctx, palm_frame, tip_frames[t]).rotation().matrix()
            @ raw[t]["normal"]
            for t in raw
        },
        thumb,
    )
    if "palm_normal" in data:
        palm_normal = unit_vector(data["palm_normal"], "palm_normal")
        detection["palm_normal"] = "override"
    elif jaw is not None and "forward_axis" not in data:
        # A gripper: the jaws' pads face each other across the line between them, so the
        # hand approaches along its fingers. The palm frame's normal (the approach axis) is
        # the fingers' direction, its forward axis normal to the jaw line.
        palm_normal = forward - np.dot(forward, jaw) * jaw
        forward = np.cross(jaw, palm_normal / np.linalg.norm(palm_normal))
        detection["palm_normal"] = "gripper"
        notes.append(
            "the fingers' pads face each other along the line between them (a "
            "gripper): the approach axis is along the fingers"
        )
    else:
        rest_normals = [
            plant.CalcRelativeTransform(ctx, palm_frame, tip_frames[t]).rotation().matrix()
            @ raw[t]["normal"]
            for t in others
        ]
        palm_normal = np.mean(rest_normals, axis=0)
        detection["palm_normal"] = "auto"
    palm_normal = palm_normal - np.dot(palm_normal, forward) * forward
    if np.linalg.norm(palm_normal) < 1e-6:
        raise HandModelError(
            f"{model}: the palm normal is undefined (finger pads point along "
            "the fingers); give palm_normal in an override"
        )
    palm_normal /= np.linalg.norm(palm_normal)
    lateral = np.cross(palm_normal, forward)
    palm_center = palm_face_center(parsed, palm, palm_normal, notes)

    # Finger order across the palm from the thumb side, and names.
    thumb_side = (
        np.sign(np.dot(base[thumb] - np.mean([base[t] for t in others], axis=0), lateral)) or 1.0
    )
    others.sort(key=lambda t: -thumb_side * float(np.dot(base[t], lateral)))
    if "fingers" in data:
        others = [t for t in data["fingers"] if t != thumb]
    default_names = (
        list(FINGER_NAMES[1:]) if len(others) >= 4 else list(FINGER_NAMES[1 : 1 + len(others)])
    )
    default_names += [f"finger_{k}" for k in range(len(default_names) + 1, len(others) + 1)]
    names = {thumb: "thumb", **dict(zip(others, default_names, strict=False))}
    names.update(data.get("names", {}))
    if len(set(names.values())) != len(names):
        raise HandModelError(f"finger names must be unique, got {names}")
    fingers = tuple(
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
            base_position=base[t],
            tip_geometry=raw[t]["kind"],
        )
        for t in [thumb, *others]
    )
    workspaces_by_name = {names[t]: w for t, w in workspaces.items()}
    params, apertures = derive_parameters(
        fingers, workspaces_by_name, palm_center, palm_normal, forward
    )

    filters, touching = collision_filters(parsed, tree, palm, chains, joints, rest, filter_margin)
    if touching:
        notes.append(
            f"bodies of different fingers closer than {filter_margin * 1000:.1f} mm at "
            f"rest (not filtered): {touching}"
        )
    X_palm_frame = np.eye(4)
    X_palm_frame[:3, 0] = forward
    X_palm_frame[:3, 1] = np.cross(palm_normal, forward)
    X_palm_frame[:3, 2] = palm_normal
    X_palm_frame[:3, 3] = palm_center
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
        palm_body=palm,
        palm_center=palm_center,
        palm_normal=palm_normal,
        approach_axis=palm_normal.copy(),
        forward_axis=forward,
        X_palm_frame=X_palm_frame,
        joint_names=tuple(j.name() for j in joints),
        joint_lower=lower,
        joint_upper=upper,
        effort_limits=effort,
        damping=damping,
        rest_posture=rest,
        relaxed_posture=relaxed,
        collision_filter_pairs=filters,
        touching_at_rest=touching,
        parameters=params,
        workspaces=workspaces_by_name,
        apertures=apertures,
        detection=detection,
        notes=tuple(notes),
        cache_key=key,
        model_facts=replace(
            prepared.facts,
            closures=tuple(
                c
                for c in prepared.facts.closures
                if plant.HasBodyNamed(c.body_a, instance) and plant.HasBodyNamed(c.body_b, instance)
            ),
        ),
    )
