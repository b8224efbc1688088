"""Stage 4, feasibility: the cheap accessibility tests of METHOD A4, in order, each counted.

1. **Aperture**: every thumb-to-finger distance |p_c - p_oi| <= ``max_aperture``.
1b. **Pads** (hands with flat pads, e.g. a parallel gripper's jaws) **[ours]**: every
   thumb-finger pair of contacts must be alignable by the pads: the angle between the thumb's
   outward normal and the finger's inward normal at most ``max_pad_misalignment_deg``, and
   the finger contact at most ``max_pad_offset`` from the line along the thumb's normal
   (:func:`pad_test`; no limit when the hand parameters give none). A parallel gripper cannot
   hold a pair its flat jaws cannot both lie on, however good its force closure.
2. **Spacing**: every pair of adjacent opposed fingers (index-middle, middle-ring, ring-little)
   has |p_oi - p_oj| within [``min_spacing``, ``max_spacing``].
3. **Palm**: a hand pose must exist whose palm does not touch the object. From the thumb to
   each opposed contact runs a semi-elliptical curve in a plane through the chord, with the
   chord as major axis and the palm clearance as the other semi-axis; the planes share one
   "palm direction" v, perpendicular to the grasp axis (thumb to the centroid of the opposed
   contacts), which is rotated about that axis in steps of ``palm_rotation_step_deg``. The
   candidate passes at the first rotation for which every curve stays outside the object
   **[ours: sampling and steps]**. The rotations are tried starting from the palm direction
   that points from the CoG towards the contacts' centroid, then alternately on either side of
   it, so most candidates pass at the first try. Curves are sampled every 2 voxels of the
   object's occupancy
   grid and a sample blocks only when it lies more than two voxels deep inside the object (the
   grid's ``core``), so a curve may graze the surface; samples within 2 r_f of either end are
   skipped, since the fingertip itself touches the surface there.

With a scene (a table, obstacles: :class:`~drake_grasp.scene.SceneGeometry` in the object
frame) **[ours]**, a **scene** test runs between spacing and palm: every fingertip sphere
(radius r_f, centred r_f out along its contact's normal) must keep ``scene_clearance`` from the
table and the obstacles; and the palm test's curves are blocked by the scene as by the object,
so the palm turns to a free side (a grasp from under the table has none).

For an object reconstructed from a point cloud (:class:`~drake_grasp.pointclouds.CloudObject`)
an **observed** test runs first: every contact must lie on observed surface with a reliable
normal (:func:`observed_surface_test`), not on the reconstruction's assumed parts **[ours]**
(in a partial view's second pass also on the completion's copy of observed surface:
:mod:`drake_grasp.pointclouds`, step 6).
A partial view's unseen volume is already in the occupancy grid the palm test reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .candidates import CandidateSet
from .objects import GraspObject
from .parameters import HandParameters, PipelineParameters
from .scene import SceneGeometry

FEASIBILITY_TESTS: tuple[str, ...] = ("observed", "aperture", "pads", "spacing", "scene", "palm")

_MAX_CURVE_SAMPLES = 48


@dataclass(frozen=True)
class FeasibilityResult:
    """Outcome of METHOD A4 on a candidate set.

    Attributes:
        feasible: (N,) True for candidates that passed every test.
        rejected: candidates rejected by each test, in test order (a candidate counts once,
            at the first test it fails).
        palm_direction: (N, 3) the palm direction v that passed the palm test (NaN otherwise).
        scene_blocked: candidates the scene test alone rejects, whichever test comes first
            (0 without a scene): what the table and obstacles cost, for the report.
        scene_only: when no candidate passes with the scene, the candidates that pass every
            test with the scene left out (the scene test and the palm test's scene check):
            the ones the table and obstacles alone remove, so the report can say the scene
            is the reason. 0 without a scene or when some candidate passes (not computed:
            the report explains only the case with none).
    """

    feasible: np.ndarray
    rejected: dict[str, int]
    palm_direction: np.ndarray
    scene_blocked: int = 0
    scene_only: int = 0

    @property
    def num_feasible(self) -> int:
        return int(self.feasible.sum())


def concatenate_feasibility(
    first: FeasibilityResult, second: FeasibilityResult
) -> FeasibilityResult:
    """Results of two candidate sets joined in the order of
    :func:`drake_grasp.candidates.concatenate_candidates`; rejections add up."""
    return FeasibilityResult(
        feasible=np.concatenate([first.feasible, second.feasible]),
        rejected={
            k: first.rejected.get(k, 0) + second.rejected.get(k, 0)
            for k in FEASIBILITY_TESTS
            if k in first.rejected or k in second.rejected
        },
        palm_direction=np.concatenate([first.palm_direction, second.palm_direction]),
        scene_blocked=first.scene_blocked + second.scene_blocked,
        scene_only=first.scene_only + second.scene_only,
    )


def check_feasibility(
    obj: GraspObject,
    candidates: CandidateSet,
    hand: HandParameters,
    params: PipelineParameters,
    scene: SceneGeometry | None = None,
) -> FeasibilityResult:
    """Apply the observed (a point cloud), aperture, pads (a hand with flat pads), spacing,
    scene (with a ``scene``) and palm tests in that order (METHOD A4)."""
    points = candidates.points
    n_candidates = candidates.size
    alive = np.ones(n_candidates, dtype=bool)
    rejected: dict[str, int] = {}

    if hasattr(obj, "observed_contacts"):  # a point cloud's object (counted only there)
        observed_ok = observed_surface_test(obj, points, candidates.normals)
        rejected["observed"] = int((alive & ~observed_ok).sum())
        alive &= observed_ok

    aperture_ok = aperture_test(points, hand.max_aperture)
    rejected["aperture"] = int((alive & ~aperture_ok).sum())
    alive &= aperture_ok

    if hand.max_pad_misalignment_deg is not None or hand.max_pad_offset is not None:
        pads_ok = pad_test(
            points, candidates.normals, hand.max_pad_misalignment_deg, hand.max_pad_offset
        )
        rejected["pads"] = int((alive & ~pads_ok).sum())
        alive &= pads_ok

    spacing_ok = spacing_test(points, hand.min_spacing, hand.max_spacing)
    rejected["spacing"] = int((alive & ~spacing_ok).sum())
    alive &= spacing_ok

    scene_ok = np.ones(n_candidates, dtype=bool)
    if scene is not None and not scene.empty:
        scene_ok = scene_test(
            points, candidates.normals, hand.fingertip_radius, params.scene_clearance, scene
        )
    rejected["scene"] = int((alive & ~scene_ok).sum())
    alive &= scene_ok

    palm_direction = np.full((n_candidates, 3), np.nan)
    idx = np.flatnonzero(alive)
    palm_ok_sub, direction_sub = palm_test(
        obj,
        points[idx],
        hand.palm_clearance,
        hand.fingertip_radius,
        params.palm_rotation_step_deg,
        scene=scene,
        shape=hand.palm_shape,
    )
    palm_ok = np.zeros(n_candidates, dtype=bool)
    palm_ok[idx] = palm_ok_sub
    palm_direction[idx] = direction_sub
    rejected["palm"] = int((alive & ~palm_ok).sum())
    alive &= palm_ok
    scene_only = 0
    if scene is not None and not scene.empty and n_candidates and not alive.any():
        # Tests run in order, so the counts above can name an earlier test although the
        # scene removed the only candidates the others leave; the same tests without the
        # scene tell (paid only when nothing passes, the case the report has to explain).
        scene_only = check_feasibility(obj, candidates, hand, params, None).num_feasible
    return FeasibilityResult(
        feasible=alive,
        rejected=rejected,
        palm_direction=palm_direction,
        scene_blocked=int((~scene_ok).sum()),
        scene_only=scene_only,
    )


def observed_surface_test(obj: GraspObject, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(N,) True where every contact lies on observed surface with a reliable normal (a point
    cloud's :meth:`~drake_grasp.pointclouds.CloudObject.observed_contacts`); True for a mesh."""
    observed = getattr(obj, "observed_contacts", None)
    if observed is None or not len(points):
        return np.ones(len(points), dtype=bool)
    return np.all(observed(points, normals), axis=1)


def aperture_test(points: np.ndarray, max_aperture: float) -> np.ndarray:
    """(N,) True where every thumb-to-finger distance is at most ``max_aperture`` (A4.1)."""
    distance = np.linalg.norm(points[:, 1:] - points[:, :1], axis=2)
    return np.all(distance <= max_aperture, axis=1)


def pad_test(
    points: np.ndarray,
    normals: np.ndarray,
    max_misalignment_deg: float | None,
    max_offset: float | None,
) -> np.ndarray:
    """(N,) True where every finger contact can face the thumb's with flat pads (test 1b): its
    inward normal within ``max_misalignment_deg`` of the thumb's outward normal and its point
    within ``max_offset`` of the line along that normal (None: no limit)."""
    ok = np.ones(len(points), dtype=bool)
    if not len(points):
        return ok
    normals = np.asarray(normals, float)
    normals = normals / np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
    thumb = normals[:, :1]
    if max_misalignment_deg is not None:
        cos = np.einsum("nkj,nkj->nk", thumb, -normals[:, 1:])
        ok &= np.all(cos >= math.cos(math.radians(max_misalignment_deg)), axis=1)
    if max_offset is not None:
        d = np.asarray(points, float)[:, 1:] - np.asarray(points, float)[:, :1]
        along = np.einsum("nkj,nkj->nk", d, np.broadcast_to(thumb, d.shape))
        across = np.sqrt(np.maximum(np.einsum("nkj,nkj->nk", d, d) - along**2, 0.0))
        ok &= np.all(across <= max_offset, axis=1)
    return ok


def spacing_test(points: np.ndarray, min_spacing: float, max_spacing: float) -> np.ndarray:
    """(N,) True where adjacent opposed fingers are between the spacing limits (A4.2)."""
    if points.shape[1] < 3:
        return np.ones(len(points), dtype=bool)
    gap = np.linalg.norm(points[:, 2:] - points[:, 1:-1], axis=2)
    return np.all((gap >= min_spacing) & (gap <= max_spacing), axis=1)


def scene_test(
    points: np.ndarray,
    normals: np.ndarray,
    fingertip_radius: float,
    clearance: float,
    scene: SceneGeometry,
) -> np.ndarray:
    """(N,) True where every fingertip sphere (radius r_f on its contact, centre r_f out
    along the outward normal) keeps ``clearance`` from the scene's table and obstacles."""
    normals = np.asarray(normals, float)
    normals = normals / np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
    centres = np.asarray(points, float) + fingertip_radius * normals
    distance = scene.signed_distance(centres)
    return np.all(distance >= fingertip_radius + clearance, axis=1)


def palm_test(
    obj: GraspObject,
    points: np.ndarray,
    palm_clearance: float,
    fingertip_radius: float,
    rotation_step_deg: float,
    scene: SceneGeometry | None = None,
    shape: str = "ellipse",
) -> tuple[np.ndarray, np.ndarray]:
    """Semi-elliptical palm curves (A4.3): (N,) pass flags and the (N, 3) palm direction used.

    ``shape="jaws"`` **[ours]**: a parallel gripper's envelope instead of the ellipse: straight
    jaws from each contact along the palm direction to the clearance, and the palm across
    between them there (a gripper's jaws slide along a box's faces; the ellipse would cross
    the box wherever it extends past the chord toward the palm).

    The candidates are tested rotation by rotation; a candidate leaves the loop at its first
    passing rotation, so objects that are easy to reach cost one rotation.
    """
    n_candidates = len(points)
    passed = np.zeros(n_candidates, dtype=bool)
    direction_used = np.full((n_candidates, 3), np.nan)
    if n_candidates == 0:
        return passed, direction_used
    thumb = points[:, 0]
    fingers = points[:, 1:]
    axis = fingers.mean(axis=1) - thumb
    axis /= np.maximum(np.linalg.norm(axis, axis=1), 1e-12)[:, None]
    helper = np.where(np.abs(axis[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(axis, e1)

    chord = fingers - thumb[:, None, :]
    half_length = 0.5 * np.linalg.norm(chord, axis=2)
    u = chord / np.maximum(2.0 * half_length, 1e-12)[..., None]
    middle = thumb[:, None, :] + 0.5 * chord
    pitch = obj.occupancy.pitch
    longest = float(max(half_length.max(), palm_clearance))
    n_samples = int(min(_MAX_CURVE_SAMPLES, max(8, math.ceil(math.pi * longest / (2.0 * pitch)))))
    theta = np.linspace(0.0, math.pi, n_samples + 2)[1:-1]
    a = half_length[..., None]
    # Each curve sample is middle + X u + H w: X along the chord, H towards the palm.
    if shape == "jaws":
        # Along the U from the finger's contact: up its jaw, across the palm, down the thumb's.
        s = theta / math.pi * (2.0 * palm_clearance + 2.0 * a)
        across = s - palm_clearance
        X = np.where(s < palm_clearance, a, np.where(across < 2.0 * a, a - across, -a))
        H = np.where(
            s < palm_clearance,
            s,
            np.where(across < 2.0 * a, palm_clearance, 2.0 * palm_clearance + 2.0 * a - s),
        )
    elif shape == "ellipse":
        X = a * np.cos(theta)
        H = np.broadcast_to(palm_clearance * np.sin(theta), X.shape)
    else:
        raise ValueError(f"palm_test: shape must be 'ellipse' or 'jaws', got {shape!r}")
    # The distance of a curve sample from the nearer chord end does not depend on the rotation.
    from_finger = np.hypot(a - X, H)
    from_thumb = np.hypot(a + X, H)
    checked = np.minimum(from_finger, from_thumb) >= 2.0 * fingertip_radius

    # Start with the palm on the side of the contacts away from the CoG.
    outward = points.mean(axis=1) - obj.com
    start = np.arctan2(np.einsum("ij,ij->i", outward, e2), np.einsum("ij,ij->i", outward, e1))
    step = math.radians(rotation_step_deg)
    count = max(1, round(2.0 * math.pi / step))
    offsets = [0.0]
    for k in range(1, count):
        offsets.append(((k + 1) // 2) * step * (1 if k % 2 else -1))
    coarse = np.arange(len(theta)) % 4 == 2  # a cheap first look at every 4th sample

    def clear(todo: np.ndarray, w: np.ndarray, samples: np.ndarray) -> np.ndarray:
        curve = (
            middle[todo][:, :, None, :]
            + X[todo][:, :, samples, None] * u[todo][:, :, None, :]
            + H[todo][:, :, samples, None] * w[:, :, None, :]
        )
        blocked = obj.occupancy.contains(curve, deep=True)
        if scene is not None and not scene.empty:
            blocked |= scene.signed_distance(curve) < 0.0
        blocked &= checked[todo][:, :, samples]
        return ~blocked.any(axis=(1, 2))

    for offset in offsets[:count]:
        todo = np.flatnonzero(~passed)
        if not len(todo):
            break
        psi = start[todo] + offset
        v = np.cos(psi)[:, None] * e1[todo] + np.sin(psi)[:, None] * e2[todo]
        # w: the palm direction made perpendicular to each chord, in the chord's plane.
        w = v[:, None, :] - np.einsum("tfk,tk->tf", u[todo], v)[..., None] * u[todo]
        w_norm = np.linalg.norm(w, axis=2)
        ok = np.all(w_norm > 1e-6, axis=1)
        w /= np.maximum(w_norm, 1e-12)[..., None]
        ok[ok] = clear(todo[ok], w[ok], coarse)
        ok[ok] = clear(todo[ok], w[ok], ~coarse)
        passed[todo[ok]] = True
        direction_used[todo[ok]] = v[ok]
    return passed, direction_used
