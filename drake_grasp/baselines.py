"""Baseline contact-set generators for the benchmark, refined exactly like the planner's own
candidates (METHOD part B: the same inverse kinematics, contact-wrench optimization, indices,
final ranking and, in ``benchmarks/verify.py``, the same physics verification).

Both baselines replace only METHOD part A (grasping regions, cone-sampled candidates,
feasibility tests, hierarchical ranking) **[ours]**:

* :func:`random_pose_candidates` (any n): a palm direction d uniform on the sphere, a roll
  about it uniform in [0, 2 pi), and a position that puts the centroid of the hand's relaxed
  fingertip-sphere centres (for the n fingers the planner would use) at the object's CoG plus a
  Gaussian offset (``offset_sigma``, m). Each fingertip's contact is the surface point nearest
  to its sphere centre in that pose, with the face normal there; the palm direction given to
  inverse kinematics is d. No feasibility or force-closure filter: the refinement is the only
  test, as for a "random poses as seeds" baseline.
* :func:`surface_approach_candidates` (any n): the DexGraspNet-style initialisation. The
  palm is placed outside the object, facing it: a point q on the object's convex hull
  (area-uniform sample) with the hull's outward normal n_q, the palm direction d = n_q
  turned by a random angle of at most ``max_tilt_deg``, a random roll about d, and the hand
  posed so that the relaxed fingertip-sphere centres' centroid sits ``standoff`` (m) beyond q
  along d. Each fingertip's contact is the surface point nearest to its sphere centre, with
  the face normal there. As for the random poses, no feasibility or force-closure filter.
* :func:`surface_closure_candidates` (any n): the same surface-approach poses with the
  GraspIt!/DexGraspNet-style quality filter before the expensive refinement. ``samples`` poses
  are drawn as above; each contact set's Ferrari-Canny epsilon is computed with the planner's
  own :func:`~drake_grasp.quality.force_closure_epsilon` (its friction, cone edges, torsional
  friction, the object's CoG and characteristic length); the sets with epsilon at least the
  planner's ``min_epsilon`` (force closure, as the planner accepts it) are kept, sorted by
  epsilon, largest first (ties in sample order), and the first ``count`` are returned.
* :func:`antipodal_candidates` (n = 2): the usual parallel-jaw heuristic. A surface point p1
  (area-uniform sample, outward face normal n1), a ray from just inside p1 along -n1 to where it
  leaves the object (p2, n2); kept when the jaw width |p2 - p1| is within the hand's aperture
  and the line p1-p2 lies inside both friction cones (angle to -n1 and to n2 at most
  atan(mu)). The palm direction is a random direction perpendicular to the jaw axis.

:func:`refine_candidates` runs any list of candidates through a
:class:`~drake_grasp.planner.GraspPlanner`'s refinement (its public ``refine``); the random
poses use the planner's public ``inverse_kinematics(obj).relaxed_fingertips``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .errors import InvalidParameterError
from .objects import GraspObject
from .quality import force_closure_epsilon
from .ranking import ContactGrasp
from .raycast import RayCaster


def _contact_grasp(
    rank: int,
    fingers: Sequence[str],
    points: np.ndarray,
    normals: np.ndarray,
    palm_direction: np.ndarray,
) -> ContactGrasp:
    n = len(fingers)
    return ContactGrasp(
        rank=rank,
        fingers=tuple(fingers),
        points=np.asarray(points, float),
        normals=np.asarray(normals, float),
        region_ids=np.full(n, -1, dtype=int),
        curvature_classes=("unknown",) * n,
        distribution=math.nan,
        extension=math.nan,
        curvature=math.nan,
        isotropy=math.nan,
        epsilon=math.nan,
        palm_direction=np.asarray(palm_direction, float),
        com_distance=math.nan,
        candidate_index=rank,
        through_com=False,
    )


def _random_rotation_about(d: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A rotation whose z axis is -d (the palm faces along -d), rolled uniformly."""
    z = -d / np.linalg.norm(d)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    roll = rng.uniform(0.0, 2.0 * math.pi)
    xr = math.cos(roll) * x + math.sin(roll) * y
    return np.column_stack([xr, np.cross(z, xr), z])


def random_pose_candidates(
    planner: Any,
    obj: GraspObject,
    n_fingers: int,
    count: int,
    seed: int = 0,
    offset_sigma: float = 0.01,
) -> list[ContactGrasp]:
    """``count`` contact sets from random palm poses around ``obj`` (module docstring).

    Args:
        planner: the :class:`~drake_grasp.planner.GraspPlanner` whose hand and IK are used.
        obj: the object.
        n_fingers: fingers per grasp (the planner's finger selection, thumb first).
        count: candidates to generate.
        seed: random seed (deterministic).
        offset_sigma: standard deviation of the fingertip centroid's offset from the CoG (m).
    """
    if count < 1:
        raise InvalidParameterError(f"count must be >= 1, got {count}")
    fingers = planner.hand.select_fingers(n_fingers)
    relaxed = planner.inverse_kinematics(obj).relaxed_fingertips
    tips_H = np.array([relaxed[f.name] for f in fingers])
    centroid_H = tips_H.mean(axis=0)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        R = _random_rotation_about(d, rng)
        target = np.asarray(obj.com, float) + rng.normal(scale=offset_sigma, size=3)
        centres = (tips_H - centroid_H) @ R.T + target
        closest, _, faces = obj.mesh.nearest.on_surface(centres)
        normals = obj.mesh.face_normals[faces]
        out.append(_contact_grasp(k, [f.name for f in fingers], closest, normals, d))
    return out


def surface_approach_candidates(
    planner: Any,
    obj: GraspObject,
    n_fingers: int,
    count: int,
    seed: int = 0,
    standoff: float = 0.0,
    max_tilt_deg: float = 30.0,
) -> list[ContactGrasp]:
    """``count`` contact sets from palm poses on the object's convex hull, facing it (module
    docstring; the DexGraspNet-style initialisation), deterministic in ``seed``."""
    if count < 1:
        raise InvalidParameterError(f"count must be >= 1, got {count}")
    if not 0.0 <= max_tilt_deg < 90.0:
        raise InvalidParameterError(f"max_tilt_deg must be in [0, 90), got {max_tilt_deg}")
    fingers = planner.hand.select_fingers(n_fingers)
    relaxed = planner.inverse_kinematics(obj).relaxed_fingertips
    tips_H = np.array([relaxed[f.name] for f in fingers])
    centroid_H = tips_H.mean(axis=0)
    hull = obj.mesh.convex_hull
    rng = np.random.default_rng(seed)
    areas = hull.area_faces
    out = []
    for k in range(count):
        face = int(rng.choice(len(areas), p=areas / areas.sum()))
        a, b = rng.random(2)
        if a + b > 1:
            a, b = 1 - a, 1 - b
        tri = hull.triangles[face]
        q = tri[0] + a * (tri[1] - tri[0]) + b * (tri[2] - tri[0])
        normal = hull.face_normals[face]
        # d: the hull normal tilted by an angle uniform in [0, max_tilt] about a random axis
        axis = np.cross(normal, rng.normal(size=3))
        axis /= max(np.linalg.norm(axis), 1e-12)
        tilt = math.radians(rng.uniform(0.0, max_tilt_deg))
        d = math.cos(tilt) * normal + math.sin(tilt) * np.cross(axis, normal)
        d /= np.linalg.norm(d)
        R = _random_rotation_about(d, rng)
        centres = (tips_H - centroid_H) @ R.T + q + standoff * d
        closest, _, faces = obj.mesh.nearest.on_surface(centres)
        normals = obj.mesh.face_normals[faces]
        out.append(_contact_grasp(k, [f.name for f in fingers], closest, normals, d))
    return out


def surface_closure_candidates(
    planner: Any,
    obj: GraspObject,
    n_fingers: int,
    count: int,
    seed: int = 0,
    samples: int | None = None,
    standoff: float = 0.0,
    max_tilt_deg: float = 30.0,
) -> list[ContactGrasp]:
    """Up to ``count`` force-closure contact sets from surface-approach poses, largest
    Ferrari-Canny epsilon first (module docstring), deterministic in ``seed``.

    Args:
        planner: the :class:`~drake_grasp.planner.GraspPlanner` whose hand, IK and force-closure
            parameters (``config.pipeline``: friction, cone edges, torsional friction,
            ``min_epsilon``) are used.
        obj: the object.
        n_fingers: fingers per grasp.
        count: largest number of candidates returned (fewer when fewer sets are force closure).
        seed: random seed of the pose samples.
        samples: surface-approach poses drawn and scored (default ``20 * count``); the first
            ``count`` of them are exactly ``surface_approach_candidates(..., count, seed)``'s.
        standoff, max_tilt_deg: as for :func:`surface_approach_candidates`.

    Returns:
        The kept sets with ``epsilon`` set to their score and ``rank`` / ``candidate_index``
        their position in the returned list.
    """
    if count < 1:
        raise InvalidParameterError(f"count must be >= 1, got {count}")
    samples = 20 * count if samples is None else samples
    if samples < count:
        raise InvalidParameterError(f"samples must be >= count ({count}), got {samples}")
    params = planner.config.pipeline
    pool = surface_approach_candidates(
        planner, obj, n_fingers, samples, seed=seed, standoff=standoff, max_tilt_deg=max_tilt_deg
    )
    scores = np.array(
        [
            force_closure_epsilon(
                c.points,
                c.normals,
                obj.com,
                obj.characteristic_length,
                params.friction,
                params.cone_edges,
                params.torsional_friction,
            )
            for c in pool
        ]
    )
    kept = [i for i in np.argsort(-scores, kind="stable") if scores[i] >= params.min_epsilon]
    return [
        dataclasses.replace(pool[i], rank=r, candidate_index=r, epsilon=float(scores[i]))
        for r, i in enumerate(kept[:count])
    ]


def antipodal_candidates(
    planner: Any,
    obj: GraspObject,
    count: int,
    seed: int = 0,
    friction: float | None = None,
    max_samples: int = 4000,
) -> list[ContactGrasp]:
    """Up to ``count`` antipodal two-finger contact pairs on ``obj`` (module docstring), from at
    most ``max_samples`` surface samples; the jaw width limit is the planner's aperture for
    n = 2 and ``friction`` defaults to the planner's."""
    if count < 1:
        raise InvalidParameterError(f"count must be >= 1, got {count}")
    fingers = [f.name for f in planner.hand.select_fingers(2)]
    mu = planner.config.pipeline.friction if friction is None else friction
    params = planner.hand_parameters(2)
    max_width = params.max_aperture
    min_width = 2.0 * params.fingertip_radius
    cone = math.atan(mu)
    rng = np.random.default_rng(seed)
    points, faces = _sample_surface(obj, max_samples, rng)
    normals = obj.mesh.face_normals[faces]
    caster = RayCaster(obj.mesh)
    hits = caster.first_exits(points - 1e-4 * normals, -normals, min_distance=1e-3)
    out: list[ContactGrasp] = []
    for i in np.nonzero(hits.hit)[0]:
        p1, n1 = points[i], normals[i]
        p2, n2 = hits.point[i], obj.mesh.face_normals[hits.face[i]]
        axis = p2 - p1
        width = float(np.linalg.norm(axis))
        if not min_width <= width <= max_width:
            continue
        axis /= width
        if np.dot(-n1, axis) < math.cos(cone) or np.dot(n2, axis) < math.cos(cone):
            continue
        helper = rng.normal(size=3)
        perp = helper - (helper @ axis) * axis
        perp /= np.linalg.norm(perp)
        out.append(_contact_grasp(len(out), fingers, np.array([p1, p2]), np.array([n1, n2]), perp))
        if len(out) >= count:
            break
    return out


def _sample_surface(
    obj: GraspObject, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform surface samples (points and face indices), deterministic in ``rng``."""
    mesh = obj.mesh
    areas = mesh.area_faces
    faces = rng.choice(len(areas), size=count, p=areas / areas.sum())
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    tri = mesh.triangles[faces]
    points = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0])
    return points, faces


def refine_candidates(
    planner: Any,
    obj: GraspObject,
    candidates: Sequence[ContactGrasp],
    n_fingers: int,
    num_grasps: int,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    method: str = "baseline",
) -> Any:
    """Refine ``candidates`` in order with ``planner`` until ``num_grasps`` are accepted (the
    same IK, wrench program, indices and final ranking as
    :meth:`~drake_grasp.planner.GraspPlanner.plan`) and return a
    :class:`~drake_grasp.planner.PlanResult`; its contact report names ``method``."""
    from .pipeline import PlanReport

    contact_report = PlanReport.for_given_candidates(obj, n_fingers, len(candidates), method)
    return planner.refine(
        obj,
        list(candidates),
        n_fingers,
        num_grasps,
        seed=seed,
        progress=progress,
        contact_report=contact_report,
    )


__all__ = [
    "antipodal_candidates",
    "random_pose_candidates",
    "refine_candidates",
    "surface_approach_candidates",
    "surface_closure_candidates",
]
