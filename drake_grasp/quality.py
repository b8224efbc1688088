"""Stage 5, quality indices of a contact set (METHOD A5): pure functions, batched over candidates.

Conventions: ``points`` and ``normals`` are (..., n, 3) arrays (any leading batch shape), normals
point out of the object, contact forces push into it. ``com`` is the centre of gravity c and
``length`` a characteristic length L of the object (its largest vertex distance from c) that turns
torques into forces so that forces and torques weigh alike. The thumb is contact 0.

Which parts are the article's and which are ours is said in each docstring.
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .errors import InvalidParameterError
from .regions import CURVATURE_WEIGHTS

#: Below this ratio V / A^1.5 a contact polyhedron is "nearly planar" for I_E [ours].
PLANAR_POLYHEDRON_RATIO = 0.05


def skew(vectors: np.ndarray) -> np.ndarray:
    """(..., 3, 3) cross-product matrices [v]_x with [v]_x w = v x w."""
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    zero = np.zeros_like(x)
    return np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)],
        axis=-2,
    )


def grasp_matrix(points: np.ndarray, com: np.ndarray, length: float) -> np.ndarray:
    """Grasp matrix G (..., 6, 3n) of point contacts with friction, in the world frame.

    Column block i maps contact force f_i to the object wrench [f_i; (p_i - c) x f_i / L]
    (the scaling by L is ours, so that I_G does not depend on the unit of length).
    """
    points = np.asarray(points, dtype=float)
    n = points.shape[-2]
    blocks = np.zeros((*points.shape[:-2], n, 6, 3))
    blocks[..., :3, :] = np.eye(3)
    blocks[..., 3:, :] = skew((points - com) / length)
    # (..., n, 6, 3) -> (..., 6, n, 3) -> (..., 6, 3n)
    return np.moveaxis(blocks, -3, -2).reshape(*points.shape[:-2], 6, 3 * n)


def isotropy_index(points: np.ndarray, com: np.ndarray, length: float) -> np.ndarray:
    """I_G = sigma_min(G) / sigma_max(G) (METHOD A5; from the article): 1 for an isotropic
    grasp, 0 for a singular one. Point contacts cannot resist a torque about the line through
    two contacts, so every 2-finger grasp has I_G = 0."""
    singular = np.linalg.svd(grasp_matrix(points, com, length), compute_uv=False)
    return singular[..., -1] / np.maximum(singular[..., 0], 1e-300)


def distribution_index(
    points: np.ndarray, normals: np.ndarray, com: np.ndarray, length: float
) -> np.ndarray:
    """I_D in [0, 1], lower is better: angular distribution and minimal inertia (METHOD A5).

    The article names the two criteria; the formula is ours:
    I_D = (Q_angle + Q_com) / 2 with

    * Q_angle = sum_i |alpha_i - 2 pi / n| / (4 pi (n - 1) / n), where alpha_i are the angles
      between consecutive contacts seen from their centroid in their best-fit plane (0 when the
      contacts are evenly spread, 1 when they coincide; always 0 for n = 2);
    * Q_com = min(1, mean_i d_i / L), d_i the distance from c to the line of action of contact
      i (through p_i along n_i): 0 when every force points at the CoG.
    """
    points = np.asarray(points, dtype=float)
    normals = np.asarray(normals, dtype=float)
    n = points.shape[-2]
    centred = points - points.mean(axis=-2, keepdims=True)
    if n >= 3:
        _, _, vt = np.linalg.svd(centred)
        planar = np.einsum("...nk,...jk->...nj", centred, vt[..., :2, :])
        angle = np.sort(np.arctan2(planar[..., 1], planar[..., 0]), axis=-1)
        gaps = np.diff(angle, axis=-1, append=angle[..., :1] + 2.0 * math.pi)
        q_angle = np.abs(gaps - 2.0 * math.pi / n).sum(axis=-1) / (4.0 * math.pi * (n - 1) / n)
    else:
        q_angle = np.zeros(points.shape[:-2])
    to_com = com - points
    distance = np.linalg.norm(np.cross(to_com, normals), axis=-1)
    q_com = np.minimum(1.0, distance.mean(axis=-1) / length)
    return 0.5 * (q_angle + q_com)


def extension_index(points: np.ndarray) -> np.ndarray:
    """I_E, larger is better (METHOD A5, from the article): the contact distance (n = 2), the
    contact triangle's area (n = 3), the volume V of the contacts' convex hull (n >= 4).

    When the polyhedron is nearly planar, V < kappa A^1.5 with A the area of the contact polygon
    and kappa = 0.05, the article scores its area instead; we return kappa A^1.5 so that both
    cases share the unit of a volume and rank together [ours]."""
    points = np.asarray(points, dtype=float)
    n = points.shape[-2]
    if n == 2:
        return np.linalg.norm(points[..., 1, :] - points[..., 0, :], axis=-1)
    if n == 3:
        return 0.5 * np.linalg.norm(
            np.cross(points[..., 1, :] - points[..., 0, :], points[..., 2, :] - points[..., 0, :]),
            axis=-1,
        )
    volume = hull_volume(points)
    area = polygon_area(points)
    return np.maximum(volume, PLANAR_POLYHEDRON_RATIO * area**1.5)


def hull_volume(points: np.ndarray) -> np.ndarray:
    """Volume of the convex hull of a few points (..., n, 3), n >= 4, batched: a triangle is a
    hull facet when all other points lie strictly on one side of it, and the volume is the sum
    of the cones from the centroid over the facets. Coplanar or coincident points (a square
    face, two contacts snapped onto one region) would make facets ambiguous: every point is
    first moved by a fixed, tiny offset (1e-9 of the set's size) that breaks such ties without
    changing the volume measurably."""
    points = np.asarray(points, dtype=float)
    n = points.shape[-2]
    batch_shape = points.shape[:-2]
    flat = points.reshape(-1, n, 3)
    centroid = flat.mean(axis=1)
    scale = np.linalg.norm(flat - centroid[:, None, :], axis=-1).max(axis=-1) + 1e-300
    flat = flat + 1e-9 * scale[:, None, None] * _TIE_BREAK[:n]
    total = np.zeros(len(flat))
    for i, j, k in combinations(range(n), 3):
        a, b, c = flat[:, i], flat[:, j], flat[:, k]
        normal = np.cross(b - a, c - a)
        others = [m for m in range(n) if m not in (i, j, k)]
        side = np.einsum("bmk,bk->bm", flat[:, others] - a[:, None, :], normal)
        facet = np.all(side > 0, axis=-1) | np.all(side < 0, axis=-1)
        cone = np.abs(np.einsum("bk,bk->b", a - centroid, normal)) / 6.0
        total += np.where(facet, cone, 0.0)
    return total.reshape(batch_shape)


# Fixed, generic offsets (no three collinear, no four coplanar) for hull_volume's tie-breaking.
_TIE_BREAK = np.random.default_rng(20151201).normal(size=(16, 3))


def polygon_area(points: np.ndarray) -> np.ndarray:
    """Area of the polygon of the contacts projected on their best-fit plane, the vertices
    taken in angular order about their centroid (the hull area when they are in convex
    position)."""
    centred = points - points.mean(axis=-2, keepdims=True)
    _, _, vt = np.linalg.svd(centred)
    planar = np.einsum("...nk,...jk->...nj", centred, vt[..., :2, :])
    order = np.argsort(np.arctan2(planar[..., 1], planar[..., 0]), axis=-1)
    ordered = np.take_along_axis(planar, order[..., None], axis=-2)
    x, y = ordered[..., 0], ordered[..., 1]
    return 0.5 * np.abs((x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y).sum(axis=-1))


def curvature_index(curvature_class: np.ndarray) -> np.ndarray:
    """I_C = sum over contacts of the class weights 10 (concave-angular), 5 (convex-angular),
    2 (convex), 1 (planar), 0 (concave); lower is better (METHOD A5, from the article)."""
    return CURVATURE_WEIGHTS[np.asarray(curvature_class)].sum(axis=-1)


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (..., 3) completing each normal to a right-handed frame."""
    helper = np.where(np.abs(normals[..., [0]]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    t1 = np.cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    t2 = np.cross(normals, t1)
    return t1, t2


def primitive_wrenches(
    points: np.ndarray,
    normals: np.ndarray,
    com: np.ndarray,
    length: float,
    friction: float,
    cone_edges: int = 8,
    torsional_friction: float = 0.0,
) -> np.ndarray:
    """Primitive wrenches (n * k, 6) of the linearized friction cones of one contact set.

    Edge j of contact i is the force f_ij = -n_i + mu (cos b_j t1_i + sin b_j t2_i),
    b_j = 2 pi j / m, of unit normal component (the L1 convention of Ferrari and Canny), and its
    wrench is [f_ij; (p_i - c) x f_ij / L]. With a soft-finger model (torsional_friction gamma
    > 0, in metres) each contact adds the two wrenches of a unit normal force with a moment
    +-gamma about its normal, [-n_i; ((p_i - c) x -n_i +- gamma n_i) / L] [ours: inner
    approximation of the soft-finger cone]."""
    points = np.asarray(points, dtype=float)
    normals = np.asarray(normals, dtype=float)
    t1, t2 = tangent_basis(normals)
    beta = 2.0 * math.pi * np.arange(cone_edges) / cone_edges
    forces = -normals[:, None, :] + friction * (
        np.cos(beta)[None, :, None] * t1[:, None, :] + np.sin(beta)[None, :, None] * t2[:, None, :]
    )
    arm = (points - com)[:, None, :]
    wrenches = [np.concatenate([forces, np.cross(arm, forces) / length], axis=-1)]
    if torsional_friction > 0:
        push = -normals
        moment = np.cross(points - com, push)
        for sign in (1.0, -1.0):
            torsion = moment + sign * torsional_friction * normals
            wrenches.append(np.concatenate([push, torsion / length], axis=-1)[:, None, :])
    return np.concatenate(wrenches, axis=1).reshape(-1, 6)


def ferrari_canny_epsilon(wrenches: np.ndarray) -> float:
    """Ferrari-Canny epsilon (L1) of a set of primitive wrenches (METHOD A5).

    epsilon = min over the facets of conv(wrenches) of the facet plane's distance from the
    origin, with a sign: positive when the origin is strictly inside the hull (force closure),
    zero or negative otherwise. Wrenches that span less than 6 dimensions (e.g. two hard
    contacts) have an empty interior and give 0. The hull is computed by qhull (scipy)."""
    wrenches = np.asarray(wrenches, dtype=float)
    if len(wrenches) < 7:
        return 0.0
    spread = wrenches - wrenches.mean(axis=0)
    if np.linalg.matrix_rank(spread, tol=1e-9 * max(1.0, float(np.abs(spread).max()))) < 6:
        return 0.0
    try:
        hull = ConvexHull(wrenches)
    except QhullError:
        return 0.0
    # qhull's facet equations are [unit normal, offset] with normal . x + offset <= 0 inside.
    return float(np.min(-hull.equations[:, -1]))


def force_closure_epsilon(
    points: np.ndarray,
    normals: np.ndarray,
    com: np.ndarray,
    length: float,
    friction: float,
    cone_edges: int = 8,
    torsional_friction: float = 0.0,
) -> float:
    """Ferrari-Canny epsilon (L1) of one contact set: :func:`ferrari_canny_epsilon` of its
    :func:`primitive_wrenches`."""
    return ferrari_canny_epsilon(
        primitive_wrenches(points, normals, com, length, friction, cone_edges, torsional_friction)
    )


def narrowed_friction(friction: float, normal_error_deg: float = 0.0) -> float:
    """The friction coefficient to plan with when the contact normals may be off by up to
    ``normal_error_deg`` degrees **[ours]**: tan(atan(mu) - delta), the cone of every
    normal within delta of the estimated one contains this narrower cone about the
    estimate, so a force planned in it lies in the true cone. delta = 0 gives mu back; a
    delta at or beyond the cone's half-angle atan(mu) leaves no cone (an error)."""
    mu = float(friction)
    if not (math.isfinite(mu) and mu > 0.0):
        raise InvalidParameterError(f"friction must be finite and > 0, got {friction!r}")
    delta = float(normal_error_deg)
    if not (math.isfinite(delta) and delta >= 0.0):
        raise InvalidParameterError(
            f"normal_error_deg must be finite and >= 0 degrees, got {normal_error_deg!r}"
        )
    if delta == 0.0:
        return mu
    half_angle = math.degrees(math.atan(mu))
    if delta >= half_angle:
        raise InvalidParameterError(
            f"a normal error of {delta:g} deg leaves no friction cone at mu = {mu:g} (its "
            f"half-angle is {half_angle:.1f} deg): give a larger friction or a smaller "
            "normal_error_deg"
        )
    return math.tan(math.radians(half_angle - delta))
