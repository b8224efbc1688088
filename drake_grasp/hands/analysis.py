"""Finger, thumb and palm analysis of a parsed hand: finger chains, fingertip spheres and pad
normals, the thumb by opposition, the palm face, self-collision filters **[ours]**."""

from __future__ import annotations

import itertools
import logging
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HandModelError
from .description import FingerWorkspace, PadFace
from .hand_parameters import FACING_ANGLE_DEG, facing_pairs, pairwise_distance, subsample
from .parsing import (
    KinematicTree,
    ParsedHand,
    apply_collision_filters,
    is_movable,
    path_to_root,
)

logger = logging.getLogger(__name__)


def find_chains(
    tree: KinematicTree, ignore: set[str], model: Path
) -> tuple[str, dict[str, list[str]]]:
    """The palm and the chains (tip body -> bodies palm-excluded to tip)."""

    def descendants_with_collision(body: str) -> bool:
        return any(
            tree.has_collision[c] or descendants_with_collision(c)
            for c in tree.children[body]
            if c not in ignore
        )

    leaves = [
        b
        for b, has in tree.has_collision.items()
        if has and b not in ignore and not descendants_with_collision(b)
    ]
    leaves = [b for b in leaves if any(is_movable(tree, x) for x in path_to_root(tree, b))]
    palm = tree.root
    for _ in range(10):
        if len(leaves) < 2:
            break
        paths = [path_to_root(tree, b) for b in leaves]
        common = 0
        while all(len(p) > common and p[common] == paths[0][common] for p in paths):
            common += 1
        palm = paths[0][common - 1]
        kept = [
            b
            for b, p in zip(leaves, paths, strict=True)
            if any(is_movable(tree, x) for x in p[common:])
        ]
        if kept == leaves:
            break
        leaves = kept
    if len(leaves) < 2:
        found = f"found {len(leaves)} ({', '.join(leaves)})" if leaves else "found none"
        raise HandModelError(
            f"{model}: no recognisable finger chains: a hand needs at least two chains of "
            "movable joints from a palm to a link with collision geometry, "
            f"{found}. Check that the fingertip links have <collision> elements and revolute or "
            "prismatic joints (or name the fingertip links in an override: fingers = [...])"
        )
    chains = {}
    for leaf in leaves:
        path = path_to_root(tree, leaf)
        chains[leaf] = path[path.index(palm) + 1 :]
    return palm, chains


def merge_linkages(
    chains: dict[str, list[str]], closures: tuple
) -> tuple[dict[str, list[str]], dict[str, str]]:
    """Two chains joined by a loop closure are one finger's linkage (a four-bar gripper's
    coupler and the link that carries the pad): the shorter chain is a link of the longer
    one's finger, not a finger of its own; drop it. Returns the remaining chains and, per
    dropped leaf, the finger it belongs to **[ours]**."""
    chain_of = {b: tip for tip, bodies in chains.items() for b in bodies}
    owner_of: dict[str, str] = {}
    for closure in closures:
        a, b = chain_of.get(closure.body_a), chain_of.get(closure.body_b)
        if a is None or b is None or a == b or len(chains[a]) == len(chains[b]):
            continue
        link, finger = (a, b) if len(chains[a]) < len(chains[b]) else (b, a)
        if finger not in owner_of:
            owner_of[link] = finger
    kept = {t: b for t, b in chains.items() if t not in owner_of}
    return (kept, owner_of) if len(kept) >= 2 else (chains, {})


def shape_points(shape: Any, X_BG: Any) -> tuple[str, np.ndarray]:
    """A shape's kind and points on it (body frame) for extremity and size computations."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere

    kind = type(shape).__name__.lower()
    if isinstance(shape, Sphere):
        r = shape.radius()
        local = _sphere_dirs() * r
    elif isinstance(shape, Capsule):
        r, h = shape.radius(), shape.length()
        d = _sphere_dirs() * r
        offset = np.array([0.0, 0.0, h / 2])
        local = np.vstack([d + offset, d - offset])
    elif isinstance(shape, Ellipsoid):
        local = _sphere_dirs() * [shape.a(), shape.b(), shape.c()]
    elif isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        grid = np.linspace(-1, 1, 5)
        g = np.array(np.meshgrid(grid, grid, grid)).reshape(3, -1).T
        local = g[np.any(np.abs(g) == 1, axis=1)] * half
    elif isinstance(shape, Cylinder):
        r, h = shape.radius(), shape.length()
        t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t)], axis=1)
        offset = np.array([0.0, 0.0, h / 2])
        local = np.vstack([ring + offset, ring - offset])
    elif isinstance(shape, (Mesh, Convex)):
        local = _mesh_vertices(shape)
    else:
        return kind, np.zeros((0, 3))
    R, p = X_BG.rotation().matrix(), X_BG.translation()
    return kind, local @ R.T + p


def _sphere_dirs() -> np.ndarray:
    n = 200
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


def _mesh_vertices(shape: Any) -> np.ndarray:
    try:
        hull = shape.GetConvexHull()  # in the shape's frame, scale applied
        return np.array([hull.vertex(i) for i in range(hull.num_vertices())], dtype=float)
    except Exception as exc:
        logger.warning("could not read the vertices of a mesh shape: %s", exc)
        return np.zeros((0, 3))


def fingertip_sphere(
    parsed: ParsedHand, tip: str, joint_body: str, tree: KinematicTree
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, str]:
    """Sphere centre, radius, last-joint axis point and axis, and shape kind, in the tip frame."""
    from pydrake.geometry import Capsule, Sphere

    plant, ctx = parsed.plant, parsed.plant_context
    inspector = parsed.scene_graph.model_inspector()
    instance = parsed.instance
    tip_body = plant.GetBodyByName(tip, instance)
    joint = tree.joint[joint_body]
    X_TJ = plant.CalcRelativeTransform(ctx, tip_body.body_frame(), joint.frame_on_child())
    o = X_TJ.translation()
    axis = joint_axis(joint)
    axis_T = X_TJ.rotation().matrix() @ axis if axis is not None else None
    geoms = []
    for gid in plant.GetCollisionGeometriesForBody(tip_body):
        shape = inspector.GetShape(gid)
        X_BG = inspector.GetPoseInFrame(gid)
        kind, pts = shape_points(shape, X_BG)
        if len(pts):
            geoms.append((gid, shape, X_BG, kind, pts))
    if not geoms:
        raise HandModelError(f"fingertip link {tip!r} has no usable collision geometry")
    all_pts = np.vstack([g[4] for g in geoms])
    u = all_pts.mean(axis=0) - o
    if axis_T is not None:
        u = u - np.dot(u, axis_T) * axis_T
    if np.linalg.norm(u) < 1e-6:
        X_TP = plant.CalcRelativeTransform(
            ctx, tip_body.body_frame(), tree.joint[joint_body].frame_on_parent()
        )
        u = (
            o - X_TP.translation()
            if np.linalg.norm(o - X_TP.translation()) > 1e-6
            else np.array([0.0, 0.0, 1.0])
        )
    u = u / np.linalg.norm(u)
    reach = [float(((g[4] - o) @ u).max()) for g in geoms]
    best = int(np.argmax(reach))
    # Prefer a sphere or capsule whose extremity is within 1 mm of the most distal one.
    for i in np.argsort(reach)[::-1]:
        if reach[best] - reach[i] <= 1e-3 and isinstance(geoms[i][1], (Sphere, Capsule)):
            best = int(i)
            break
    _, shape, X_BG, kind, pts = geoms[best]
    if isinstance(shape, Sphere):
        center, radius = X_BG.translation(), shape.radius()
    elif isinstance(shape, Capsule):
        ends = [X_BG.multiply(np.array([0.0, 0.0, s * shape.length() / 2])) for s in (1, -1)]
        center = max(ends, key=lambda e: float(np.dot(e - o, u)))
        radius = shape.radius()
    else:
        # The largest sphere in the distal end: half the smallest lateral width.
        e1 = np.cross(u, [1.0, 0, 0] if abs(u[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        rel = pts - o
        widths = [np.ptp(rel @ e1), np.ptp(rel @ e2)]
        radius = 0.5 * float(min(widths))
        lateral = (
            0.5 * ((rel @ e1).max() + (rel @ e1).min()) * e1
            + 0.5 * ((rel @ e2).max() + (rel @ e2).min()) * e2
        )
        center = o + lateral + (reach[best] - radius) * u
    return np.asarray(center, float), float(radius), o, axis_T, kind


def tip_points(parsed: ParsedHand, tip: str) -> np.ndarray:
    """Points of every collision geometry of body ``tip`` (its frame), for its hull."""
    plant, inspector = parsed.plant, parsed.scene_graph.model_inspector()
    body = plant.GetBodyByName(tip, parsed.instance)
    points = [
        shape_points(inspector.GetShape(g), inspector.GetPoseInFrame(g))[1]
        for g in plant.GetCollisionGeometriesForBody(body)
    ]
    return np.vstack([p for p in points if len(p)] or [np.zeros((0, 3))])


#: Hull faces within this angle of each other (and 0.2 mm of one plane) form one flat face.
PAD_FACE_ANGLE_DEG = 2.0
#: The flat face is looked for within this angle of the pad normal the joints give.
PAD_FACE_SEARCH_DEG = 30.0
#: A flat face matters when some point of it lies this far outside the fingertip sphere
#: (the inverse kinematics' default contact tolerance, ``IKParameters.contact_tolerance``):
#: tilted, the face touches there first; a face inside this margin is the sphere's own patch.
PAD_FACE_PROTRUSION = 1e-3


def flat_pad(
    points: np.ndarray, normal: np.ndarray, center: np.ndarray, radius: float
) -> PadFace | None:
    """The flat face of a fingertip whose collision geometry has ``points`` (tip frame), on
    the side of the pad ``normal``: of the hull's planar faces (coplanar facets, within
    :data:`PAD_FACE_ANGLE_DEG`) facing within :data:`PAD_FACE_SEARCH_DEG` of ``normal``, the
    one nearest the sphere's contact point ``center + radius normal`` (closer than
    ``radius``); in its convex polygon the largest rectangle along the polygon's principal axes
    about their bounding box's centre. None when the tip has no such face, or when every point
    of the face is within :data:`PAD_FACE_PROTRUSION` of the fingertip sphere (``center``,
    ``radius``): tilted by any angle, the face then reaches at most sqrt(a^2 + r^2) - r past
    the sphere, a its farthest point from the sphere's contact point, and the sphere is a fair
    model of where it touches **[ours]**."""
    from scipy.spatial import ConvexHull, QhullError

    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    if len(points) < 4:
        return None
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return None
    triangles = points[hull.simplices]
    areas = 0.5 * np.linalg.norm(
        np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1
    )
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]
    facing = np.nonzero(normals @ normal >= math.cos(math.radians(PAD_FACE_SEARCH_DEG)))[0]
    cos_same = math.cos(math.radians(PAD_FACE_ANGLE_DEG))
    # The pad's face is the planar face nearest the sphere's contact point (within one radius):
    # a flat part elsewhere on the phalanx is not where the tip touches.
    touch = np.asarray(center, float) + radius * normal
    best, best_key = None, (math.inf, 0.0)
    seen: set[int] = set()
    for seed in facing[np.argsort(-areas[facing])]:
        if int(seed) in seen:
            continue
        group = facing[
            (normals[facing] @ normals[seed] >= cos_same)
            & (np.abs(offsets[facing] - offsets[seed]) <= 2e-4)
        ]
        seen.update(int(g) for g in group)
        face = _face_polygon(points, hull.simplices[group], normals[group].mean(axis=0))
        if face is None:
            continue
        face_normal, basis, polygon, _ = face
        offset = float(touch @ face_normal - (points @ face_normal).max())
        outside = max(
            0.0, float(np.max(polygon.equations[:, :2] @ (basis @ touch) + polygon.equations[:, 2]))
        )
        distance = math.hypot(offset, outside)
        key = (round(distance, 4), -float(areas[group].sum()))
        if distance < radius and key < best_key:
            best, best_key = (face, group), key
    if best is None:
        return None
    (normal, basis, polygon, planar), group = best
    extent = float((points @ normal).max())
    vertices = points[np.unique(hull.simplices[group])]
    corners = planar[polygon.vertices]
    centroid = corners.mean(axis=0)
    _, _, vt = np.linalg.svd(corners - centroid)
    axes2 = vt  # rows: the polygon's principal directions in (e1, e2)
    local = (corners - centroid) @ axes2.T
    half = 0.5 * (local.max(axis=0) - local.min(axis=0))
    offset = 0.5 * (local.max(axis=0) + local.min(axis=0))
    centroid = centroid + offset @ axes2
    # Shrink the bounding rectangle about its centre until its corners are inside the polygon
    # (its half-planes A x + b <= 0 in the plane's coordinates).
    signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], float)
    for scale in np.linspace(1.0, 0.05, 96):
        rectangle = centroid + (signs * half * scale) @ axes2
        if np.all(rectangle @ polygon.equations[:, :2].T + polygon.equations[:, 2] <= 1e-9):
            half = half * scale
            break
    else:
        return None
    protrusion = np.linalg.norm(vertices - np.asarray(center, float), axis=1).max() - radius
    if protrusion <= PAD_FACE_PROTRUSION:
        return None
    axes = axes2 @ basis
    center = centroid @ basis + extent * normal
    return PadFace(
        center=center,
        normal=normal,
        axes=axes / np.linalg.norm(axes, axis=1)[:, None],
        half_extents=half,
    )


def _face_polygon(
    points: np.ndarray, simplices: np.ndarray, normal: np.ndarray
) -> tuple[np.ndarray, np.ndarray, Any, np.ndarray] | None:
    """A planar hull face's unit normal, in-plane basis (2, 3), 2-D convex hull (scipy) and
    its vertices' plane coordinates; None when degenerate."""
    from scipy.spatial import ConvexHull, QhullError

    normal = normal / np.linalg.norm(normal)
    e1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    basis = np.vstack([e1, np.cross(normal, e1)])
    planar = points[np.unique(simplices)] @ basis.T
    if len(planar) < 3:
        return None
    try:
        return normal, basis, ConvexHull(planar), planar
    except (QhullError, ValueError):
        return None


def joint_axis(joint: Any) -> np.ndarray | None:
    for getter in ("revolute_axis", "translation_axis"):
        if hasattr(joint, getter):
            return np.asarray(getattr(joint, getter)(), float)
    return None


def pad_normal(
    joint: Any, center: np.ndarray, o: np.ndarray, axis: np.ndarray | None
) -> tuple[np.ndarray, str]:
    lower = float(joint.position_lower_limits()[0]) if joint.num_positions() == 1 else -1.0
    upper = float(joint.position_upper_limits()[0]) if joint.num_positions() == 1 else 1.0
    lower = max(lower, -math.pi)
    upper = min(upper, math.pi)
    sign = 1.0 if (lower + upper) >= 0 else -1.0
    note = ""
    if abs(lower + upper) < 1e-9:
        note = (
            f"joint {joint.name()}'s range is symmetric: the pad side is the one facing "
            "the other fingers"
        )
    if axis is None:
        return np.array([1.0, 0.0, 0.0]), f"joint {joint.name()} has no axis: pad normal guessed"
    revolute = hasattr(joint, "revolute_axis")
    n = sign * np.cross(axis, center - o) if revolute else sign * axis
    norm = np.linalg.norm(n)
    if norm < 1e-9:
        return np.array([1.0, 0.0, 0.0]), f"fingertip on joint {joint.name()}'s axis"
    return n / norm, note


def sample_postures(
    lower: np.ndarray, upper: np.ndarray, n: int, rng: np.random.Generator
) -> np.ndarray:
    """n postures: the grid of {lower, middle, upper} per joint (up to 5 joints), then uniform."""
    k = len(lower)
    levels = np.stack([lower, (lower + upper) / 2, upper], axis=1)
    grid = np.zeros((0, k))
    if k <= 5:
        index = np.array(np.meshgrid(*[range(3)] * k, indexing="ij")).reshape(k, -1).T
        grid = levels[np.arange(k), index]
    rest = max(0, n - len(grid))
    uniform = lower + (upper - lower) * rng.random((rest, k))
    return np.vstack([grid, uniform])[:n]


def opposition_matrix(
    workspaces: dict[str, FingerWorkspace], radii: dict[str, float]
) -> np.ndarray:
    """M[a, b]: the fraction of sample pairs in which the pads of chains a and b (in the order
    of ``workspaces``) face each other (within 45 degrees) without the fingertip spheres
    overlapping. Symmetric, zero diagonal."""
    names = list(workspaces)
    cos_facing = math.cos(math.radians(FACING_ANGLE_DEG))
    M = np.zeros((len(names), len(names)))
    for a_i, a in enumerate(names):
        for b_i in range(a_i + 1, len(names)):
            b = names[b_i]
            wa, wb = workspaces[a], workspaces[b]
            ia, ib = subsample(len(wa.points), 500), subsample(len(wb.points), 500)
            _, ok = facing_pairs(
                wa.centers[ia], wa.normals[ia], wb.centers[ib], wb.normals[ib], cos_facing
            )
            ok &= pairwise_distance(wa.centers[ia], wb.centers[ib]) >= radii[a] + radii[b]
            M[a_i, b_i] = M[b_i, a_i] = float(ok.mean())
    return M


def opposition_scores(
    workspaces: dict[str, FingerWorkspace], radii: dict[str, float]
) -> dict[str, float]:
    """For each chain, the summed opposition fraction with every other chain
    (:func:`opposition_matrix`)."""
    M = opposition_matrix(workspaces, radii)
    return {name: float(M[k].sum()) for k, name in enumerate(workspaces)}


def flipped(workspace: FingerWorkspace, radius: float) -> FingerWorkspace:
    """The workspace with the pad on the other side of the fingertip sphere."""
    return FingerWorkspace(
        workspace.centers,
        -workspace.normals,
        workspace.centers - radius * workspace.normals,
        workspace.rotations,
    )


def orient_pads(
    workspaces: dict[str, FingerWorkspace], radii: dict[str, float], ambiguous: set[str]
) -> list[str]:
    """Choose the pad side of the chains whose joint range does not say which way the finger
    flexes (a prismatic jaw, a symmetric range), and of every chain when no two pads face each
    other at all: the side from which the pad faces the other chains' pads more often (a
    gripper's jaws close towards each other). ``workspaces`` is updated; returns the chains
    whose pad was flipped **[ours]**."""
    names = list(workspaces)
    if not opposition_matrix(workspaces, radii).any():
        ambiguous = set(names)
    candidates = [n for n in names if n in ambiguous][:6]
    best_total, best_subset = opposition_matrix(workspaces, radii).sum(), ()
    current = best_total
    # Every combination of sides (a pair of jaws only faces when both flip together).
    for size in range(1, len(candidates) + 1):
        for subset in itertools.combinations(candidates, size):
            trial = {n: flipped(w, radii[n]) if n in subset else w for n, w in workspaces.items()}
            total = opposition_matrix(trial, radii).sum()
            if total > best_total:
                best_total, best_subset = total, subset
    if best_total > 1.5 * current and best_total > 0:
        for name in best_subset:
            workspaces[name] = flipped(workspaces[name], radii[name])
        return list(best_subset)
    return []


_THUMB_NAME = re.compile(r"(thumb|(^|[_\-.])th([_\-.]|\d|$))", re.IGNORECASE)


def floating_joint_name(plant: Any, tree: KinematicTree) -> str:
    joint = tree.joint.get(tree.root)
    return joint.name() if joint is not None else ""


def common_ancestor(tree: KinematicTree, bodies: list[str]) -> str:
    paths = [path_to_root(tree, b) for b in bodies]
    common = 0
    while all(len(p) > common and p[common] == paths[0][common] for p in paths):
        common += 1
    return paths[0][max(common - 1, 0)]


def base_position(
    plant: Any, ctx: Any, palm_frame: Any, tree: KinematicTree, info: dict, instance: Any
) -> np.ndarray:
    first = next(b for b in info["bodies"] if is_movable(tree, b))
    frame = tree.joint[first].frame_on_child()
    return plant.CalcRelativeTransform(ctx, palm_frame, frame).translation().copy()


def identify_thumb(
    raw: dict,
    workspaces: dict[str, FingerWorkspace],
    radii: dict[str, float],
    tree: KinematicTree,
    parsed: ParsedHand,
    palm: str,
    notes: list[str],
) -> tuple[str, str]:
    # The thumb opposes every other finger: rank by the weakest opposition to another finger
    # (a Barrett's fixed finger opposes both others; each of those faces the other one less),
    # then by the summed opposition.
    M = opposition_matrix(workspaces, radii)
    names = list(workspaces)
    weakest = {t: float(np.delete(M[k], k).min()) for k, t in enumerate(names)}
    by_weakest = sorted(weakest, key=weakest.get, reverse=True)
    if (
        len(raw) > 2
        and weakest[by_weakest[0]] > 0
        and weakest[by_weakest[0]] >= 1.25 * weakest[by_weakest[1]]
    ):
        return by_weakest[0], "opposition"
    score = {t: float(M[k].sum()) for k, t in enumerate(names)}
    ranked = sorted(score, key=score.get, reverse=True)
    best, second = ranked[0], ranked[1]
    if score[best] > 0 and score[best] >= 1.25 * score[second] and len(raw) > 2:
        return best, "opposition"
    if len(raw) == 2 and score[best] > 0:
        # Two chains that face each other: either can be the thumb (a gripper's jaws).
        by_name = [t for t in ranked if any(_THUMB_NAME.search(b) for b in (t, *raw[t]["bodies"]))]
        if len(by_name) == 1:
            return by_name[0], "name"
        notes.append(
            f"thumb: the two fingers oppose each other symmetrically; {ranked[0]!r} "
            "is called the thumb"
        )
        return ranked[0], "symmetric"
    tied = [t for t in ranked if score[t] >= score[best] / 1.25]
    by_name = [t for t in tied if any(_THUMB_NAME.search(b) for b in (t, *raw[t]["bodies"]))]
    if len(by_name) == 1:
        notes.append(
            f"thumb: pads of {tied} oppose the others equally; chose {by_name[0]!r} by its name"
        )
        return by_name[0], "name"
    plant, ctx, instance = parsed.plant, parsed.plant_context, parsed.instance
    palm_frame = plant.GetBodyByName(palm, instance).body_frame()
    dist = {
        t: float(np.linalg.norm(base_position(plant, ctx, palm_frame, tree, raw[t], instance)))
        for t in tied
    }
    thumb = min(dist, key=dist.get)
    notes.append(
        f"thumb: pads of {tied} oppose the others equally and no name says thumb; chose "
        f"{thumb!r}, whose base is nearest the palm origin (override thumb = ... if "
        "wrong)"
    )
    logger.warning(
        "thumb of the hand is ambiguous; chose %s. Automatic answer:\n%s",
        thumb,
        "\n".join(f"thumb candidate {t}: opposition {score[t]:.3f}" for t in tied),
    )
    return thumb, "base_nearest_wrist"


def palm_face_center(
    parsed: ParsedHand, palm: str, normal: np.ndarray, notes: list[str]
) -> np.ndarray:
    plant, instance = parsed.plant, parsed.instance
    inspector = parsed.scene_graph.model_inspector()
    body = plant.GetBodyByName(palm, instance)
    points = []
    for gid in plant.GetCollisionGeometriesForBody(body):
        _, pts = shape_points(inspector.GetShape(gid), inspector.GetPoseInFrame(gid))
        points.append(pts)
    if not points or not sum(len(p) for p in points):
        notes.append(f"palm body {palm!r} has no collision geometry: palm centre at its origin")
        return np.zeros(3)
    pts = np.vstack(points)
    center = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
    height = float(((pts - center) @ normal).max())
    return center + height * normal


def collision_filters(
    parsed: ParsedHand,
    tree: KinematicTree,
    palm: str,
    chains: dict[str, list[str]],
    joints: list,
    rest: np.ndarray,
    margin: float,
) -> tuple[tuple[tuple[str, str], ...], tuple[tuple[str, str], ...]]:
    """Pairs to filter (palm-finger, same chain) and pairs of different chains that are closer
    than ``margin`` at rest."""
    plant, scene_graph, ctx = parsed.plant, parsed.scene_graph, parsed.plant_context
    q = plant.GetPositions(ctx).copy()
    for j, value in zip(joints, rest, strict=True):
        q[j.position_start()] = value
    plant.SetPositions(ctx, q)
    chain_of = {b: tip for tip, bodies in chains.items() for b in bodies}
    sg_context = scene_graph.GetMyContextFromRoot(parsed.context)
    query = scene_graph.get_query_output_port().Eval(sg_context)
    inspector = query.inspector()
    close = set()
    try:
        results = query.ComputeSignedDistancePairwiseClosestPoints(margin)
        for r in results:
            close.add((r.id_A, r.id_B))
    except RuntimeError:
        for r in query.ComputePointPairPenetration():
            close.add((r.id_A, r.id_B))
    filters, touching = set(), set()
    for id_a, id_b in close:
        a = plant.GetBodyFromFrameId(inspector.GetFrameId(id_a)).name()
        b = plant.GetBodyFromFrameId(inspector.GetFrameId(id_b)).name()
        if a == b:
            continue
        pair = tuple(sorted((a, b)))
        same_chain = a in chain_of and b in chain_of and chain_of[a] == chain_of[b]
        palm_side = palm in (a, b) or a not in chain_of or b not in chain_of
        if same_chain or palm_side:
            filters.add(pair)
        else:
            touching.add(pair)
    apply_collision_filters(plant, scene_graph, parsed.instance, tuple(sorted(filters)))
    return tuple(sorted(filters)), tuple(sorted(touching))
