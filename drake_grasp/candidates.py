"""Stage 3, candidates: thumb on each grasping region, fingers by cone sampling (METHOD A3).

For each grasping region (contact point p_c, normal n_c) the thumb is placed at p_c and:

* **n = 2**: the opposite contact p_o is where the line from p_c through the CoG leaves S
  (``opposite_mode="cog"``, the default) or where the inward normal leaves S
  (``opposite_mode="normal"``) **[ours]**.
* **n = 3**: a cone with apex p_c, axis p_c -> p_o and half-angle phi_F / 2; each directrix
  sample theta and its opposite theta + pi give two rays, whose far-side hits are the index and
  middle contacts.
* **n = 4**: the middle finger at p_o; index and ring from the cone of half-angle phi_F.
* **n = 5**: as n = 4, plus the little finger from a cone of half-angle 2 phi_F, beside the
  ring finger; each directrix sample gives two configurations (index and ring swapped, so the
  little finger is on either side).

With ``adaptive_finger_angle`` (default) phi is widened, per thumb, where the axis is so short
that phi_F would put adjacent fingers closer than the hand's minimum spacing (a thin object:
a banana, a screwdriver handle) **[ours]**; phi_F stays the smallest angle used.

Directrix samples cover [0, pi) at ``directrix_step_deg`` (a sample and its opposite form one
pair), starting at a phase that the seed chooses (seed 0: phase 0). A ray's contact is its first
exit from the object beyond the plane perpendicular to the axis halfway between p_c and the CoG
(so the fingers land on the far side, across a cup's cavity rather than on its near wall)
**[ours]**. A ray
yields no contact when it hits nothing, exits in the thumb's own region, or leaves the object
at p_c. A contact within ``snap_distance_factor * r_f`` of a grasping region's contact
point, with a normal within 15 degrees of the region's, is snapped onto that region.

Contacts are ordered thumb, index, middle, ring, little (the first n of them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ._deprecation import renamed
from .errors import InvalidParameterError
from .objects import GraspObject
from .parameters import FINGER_NAMES, HandParameters, PipelineParameters
from .raycast import RayCaster
from .regions import RegionSet

_RAY_START_OFFSET = 1e-5
_SNAP_NORMAL_COS = math.cos(math.radians(15.0))


@dataclass(frozen=True)
class CandidateSet:
    """C_n, the candidate contact sets for n fingers (METHOD A3).

    Attributes:
        n_fingers: n.
        points: (N, n, 3) contact points, thumb first.
        normals: (N, n, 3) outward unit normals at the contacts.
        region_ids: (N, n) R_C patch of each contact.
        curvature_class: (N, n) class of each contact's patch.
        thumb_region: (N,) the thumb's grasping region.
        directrix_angle: (N,) directrix sample angle (radians; 0 for n = 2).
        rays_cast, rays_missed, rays_own_region, rays_leaving_at_thumb: ray statistics.
        thumbs: grasping regions tried as thumb positions (|R_G|).
        snapped: contacts snapped onto a grasping region.
        through_com: (N,) True for candidates whose axis is the CoG line ("cog" mode), False
            for the inward-normal option (``through_cog``: its old name, deprecated).
    """

    n_fingers: int
    points: np.ndarray
    normals: np.ndarray
    region_ids: np.ndarray
    curvature_class: np.ndarray
    thumb_region: np.ndarray
    directrix_angle: np.ndarray
    rays_cast: int
    rays_missed: int
    rays_own_region: int
    rays_leaving_at_thumb: int
    thumbs: int
    snapped: int
    through_com: np.ndarray

    through_cog = renamed("through_cog", "through_com")

    @property
    def size(self) -> int:
        return len(self.points)

    @property
    def finger_names(self) -> tuple[str, ...]:
        return FINGER_NAMES[: self.n_fingers]


@dataclass(frozen=True)
class _Contacts:
    """Ray hits turned into contacts, ``valid`` False where a ray gave none."""

    point: np.ndarray
    normal: np.ndarray
    region: np.ndarray
    valid: np.ndarray


def generate_candidates(
    obj: GraspObject,
    regions: RegionSet,
    n_fingers: int,
    hand: HandParameters,
    params: PipelineParameters,
    caster: RayCaster,
    seed: int = 0,
    mode: str | None = None,
) -> CandidateSet:
    """Generate C_n by cone sampling from every grasping region (METHOD A3, module docstring).

    ``mode`` ("cog" or "normal", default ``params.opposite_mode``) chooses the opposite point
    p_o; with "normal" the thumbs are the fingertip-sized patches whose inward normal line holds
    a squeeze (``regions.antipodal_ids``) instead of R_G [ours]."""
    if n_fingers not in (2, 3, 4, 5):
        raise InvalidParameterError(f"n_fingers must be 2, 3, 4 or 5, got {n_fingers!r}")
    mode = params.opposite_mode if mode is None else mode
    if mode not in ("cog", "normal"):
        raise InvalidParameterError(f"mode must be 'cog' or 'normal', got {mode!r}")
    stats = {"cast": 0, "missed": 0, "own": 0, "outside": 0, "snapped": 0}
    snapper = _Snapper(regions, params.snap_distance_factor * hand.fingertip_radius)
    if mode == "cog":
        thumb_ids = regions.grasping_ids
        opposite, opposite_face = regions.opposite_point, regions.opposite_face
    else:
        thumb_ids = regions.antipodal_ids
        opposite, opposite_face = regions.normal_opposite_point, regions.normal_opposite_face
    p_c = regions.point[thumb_ids]
    n_c = regions.normal[thumb_ids]
    # The regions stage already cast the axis rays: reuse their far-side hits.
    stats["cast"] += len(thumb_ids)
    axis_contacts = _contacts_from_hits(
        obj, regions, snapper, opposite[thumb_ids], opposite_face[thumb_ids], thumb_ids, stats
    )
    axis = axis_contacts.point - p_c
    axis /= np.maximum(np.linalg.norm(axis, axis=1), 1e-12)[:, None]
    # Cone contacts are the first exits beyond half the CoG's depth along the axis: far enough
    # to cross a cup's cavity, near enough for the wide little-finger cone to land on a ball.
    com_depth = 0.5 * np.maximum(0.0, np.einsum("ij,ij->i", obj.com - p_c, axis))

    step = math.radians(params.directrix_step_deg)
    n_samples = max(1, math.floor(math.pi / step + 1e-9))
    phase = 0.0 if seed == 0 else float(np.random.default_rng(seed).uniform(0.0, step))
    theta = phase + step * np.arange(n_samples)
    phi = np.full(len(thumb_ids), math.radians(hand.finger_angle_deg))
    if params.adaptive_finger_angle and n_fingers >= 3:
        phi = np.maximum(phi, _spacing_angle(axis_contacts.point - p_c, n_fingers, hand))
    e1, e2 = _perpendicular_basis(axis)

    def cone(half_angle: np.ndarray, angles: np.ndarray) -> _Contacts:
        # (T, S, 3) ray directions on the cone of each thumb.
        cos_h, sin_h = np.cos(half_angle)[:, None, None], np.sin(half_angle)[:, None, None]
        direction = cos_h * axis[:, None, :] + sin_h * (
            np.cos(angles)[None, :, None] * e1[:, None, :]
            + np.sin(angles)[None, :, None] * e2[:, None, :]
        )
        origin = np.broadcast_to(p_c[:, None, :], direction.shape)
        owner = np.broadcast_to(thumb_ids[:, None], direction.shape[:2])
        leaves_at_thumb = np.einsum("tsk,tk->ts", direction, n_c) >= 0.0
        depth = np.broadcast_to(
            com_depth[:, None] / np.maximum(cos_h[:, :, 0], 1e-6), direction.shape[:2]
        )
        flat = _cast(
            obj,
            regions,
            caster,
            snapper,
            origin.reshape(-1, 3),
            direction.reshape(-1, 3),
            owner.reshape(-1),
            depth.reshape(-1),
            leaves_at_thumb.reshape(-1),
            stats,
        )
        shape = direction.shape[:2]
        return _Contacts(
            flat.point.reshape(*shape, 3),
            flat.normal.reshape(*shape, 3),
            flat.region.reshape(shape),
            flat.valid.reshape(shape),
        )

    thumb = _Contacts(p_c, n_c, thumb_ids, np.ones(len(thumb_ids), dtype=bool))
    if n_fingers == 2:
        fingers = [_expand(thumb, 1), _expand(axis_contacts, 1)]
        angle = np.zeros((len(thumb_ids), 1))
    elif n_fingers == 3:
        first = cone(phi / 2.0, theta)
        second = cone(phi / 2.0, theta + math.pi)
        fingers = [_expand(thumb, n_samples), first, second]
        angle = np.broadcast_to(theta, (len(thumb_ids), n_samples))
    else:
        side_a = cone(phi, theta)
        side_b = cone(phi, theta + math.pi)
        middle = _expand(axis_contacts, n_samples)
        if n_fingers == 4:
            fingers = [_expand(thumb, n_samples), side_a, middle, side_b]
            angle = np.broadcast_to(theta, (len(thumb_ids), n_samples))
        else:
            little_b = cone(2.0 * phi, theta + math.pi)
            little_a = cone(2.0 * phi, theta)
            # Configuration A: index on side a, little beside the ring on side b; B mirrored.
            fingers = [
                _concat(_expand(thumb, n_samples), _expand(thumb, n_samples)),
                _concat(side_a, side_b),
                _concat(middle, middle),
                _concat(side_b, side_a),
                _concat(little_b, little_a),
            ]
            angle = np.concatenate(
                [np.broadcast_to(theta, (len(thumb_ids), n_samples))] * 2, axis=1
            )

    valid = np.ones(fingers[0].valid.shape, dtype=bool)
    for contact in fingers:
        valid &= contact.valid
    points = np.stack([c.point[valid] for c in fingers], axis=1)
    normals = np.stack([c.normal[valid] for c in fingers], axis=1)
    region_ids = np.stack([c.region[valid] for c in fingers], axis=1)
    thumb_region = np.broadcast_to(thumb_ids[:, None], valid.shape)[valid]
    return CandidateSet(
        n_fingers=n_fingers,
        points=points,
        normals=normals,
        region_ids=region_ids,
        curvature_class=regions.curvature_class[region_ids],
        thumb_region=thumb_region,
        directrix_angle=np.asarray(angle)[valid],
        rays_cast=stats["cast"],
        rays_missed=stats["missed"],
        rays_own_region=stats["own"],
        rays_leaving_at_thumb=stats["outside"],
        thumbs=len(thumb_ids),
        snapped=stats["snapped"],
        through_com=np.full(len(points), mode == "cog"),
    )


def concatenate_candidates(first: CandidateSet, second: CandidateSet) -> CandidateSet:
    """One candidate set holding both (same n): the second's candidates follow the first's."""
    if first.n_fingers != second.n_fingers:
        raise InvalidParameterError("cannot join candidate sets of different finger counts")
    return CandidateSet(
        n_fingers=first.n_fingers,
        points=np.concatenate([first.points, second.points]),
        normals=np.concatenate([first.normals, second.normals]),
        region_ids=np.concatenate([first.region_ids, second.region_ids]),
        curvature_class=np.concatenate([first.curvature_class, second.curvature_class]),
        thumb_region=np.concatenate([first.thumb_region, second.thumb_region]),
        directrix_angle=np.concatenate([first.directrix_angle, second.directrix_angle]),
        rays_cast=first.rays_cast + second.rays_cast,
        rays_missed=first.rays_missed + second.rays_missed,
        rays_own_region=first.rays_own_region + second.rays_own_region,
        rays_leaving_at_thumb=first.rays_leaving_at_thumb + second.rays_leaving_at_thumb,
        thumbs=first.thumbs + second.thumbs,
        snapped=first.snapped + second.snapped,
        through_com=np.concatenate([first.through_com, second.through_com]),
    )


class _Snapper:
    """Snaps contacts near a grasping region onto its contact point and normal."""

    def __init__(self, regions: RegionSet, distance: float) -> None:
        self._ids = regions.grasping_ids
        self._point = regions.point[self._ids]
        self._normal = regions.normal[self._ids]
        self._distance = distance
        self._tree = cKDTree(self._point) if len(self._ids) and distance > 0 else None

    def snap(self, point: np.ndarray, normal: np.ndarray, region: np.ndarray) -> int:
        """Snap in place; returns how many contacts moved."""
        if self._tree is None or not len(point):
            return 0
        distance, nearest = self._tree.query(point, k=1, distance_upper_bound=self._distance)
        near = np.isfinite(distance)
        nearest = np.where(near, nearest, 0)
        near &= np.einsum("ij,ij->i", self._normal[nearest], normal) >= _SNAP_NORMAL_COS
        point[near] = self._point[nearest[near]]
        normal[near] = self._normal[nearest[near]]
        region[near] = self._ids[nearest[near]]
        return int(near.sum())


def _cast(
    obj: GraspObject,
    regions: RegionSet,
    caster: RayCaster,
    snapper: _Snapper,
    origin: np.ndarray,
    direction: np.ndarray,
    owner: np.ndarray,
    min_distance: np.ndarray,
    leaves_at_thumb: np.ndarray,
    stats: dict[str, int],
) -> _Contacts:
    """Cast rays from the thumb contact into the object; their first exits beyond
    ``min_distance`` become contacts. Rays that leave the object at the thumb give none."""
    hits = caster.first_exits(origin + _RAY_START_OFFSET * direction, direction, min_distance)
    stats["cast"] += len(origin)
    stats["outside"] += int(leaves_at_thumb.sum())
    face = np.where(leaves_at_thumb, -1, hits.face)
    stats["missed"] -= int(leaves_at_thumb.sum())  # counted as leaving, not as missing
    return _contacts_from_hits(obj, regions, snapper, hits.point, face, owner, stats)


def _contacts_from_hits(
    obj: GraspObject,
    regions: RegionSet,
    snapper: _Snapper,
    point: np.ndarray,
    face: np.ndarray,
    owner: np.ndarray,
    stats: dict[str, int],
) -> _Contacts:
    hit = face >= 0
    safe_face = np.where(hit, face, 0)
    normal = obj.mesh.face_normals[safe_face].copy()
    region = regions.patch_of_face[safe_face].copy()
    own = hit & (region == owner)
    valid = hit & ~own
    stats["missed"] += int((~hit).sum())
    stats["own"] += int(own.sum())
    point = np.where(valid[:, None], point, np.nan)
    idx = np.flatnonzero(valid)
    p, nrm, reg = point[idx], normal[idx], region[idx]
    stats["snapped"] += snapper.snap(p, nrm, reg)
    point[idx], normal[idx], region[idx] = p, nrm, reg
    return _Contacts(point, normal, region, valid)


def _spacing_angle(axis_vector: np.ndarray, n_fingers: int, hand: HandParameters) -> np.ndarray:
    """Per thumb, the finger angle phi that puts adjacent fingers 1.2 x ``min_spacing`` apart
    on a flat far side at the axis length d: 2 atan(1.2 s / 2d) for n = 3 (the pair straddles
    the axis), atan(1.2 s / d) for n >= 4 (neighbours beside the middle finger), at most 40
    degrees [ours]."""
    d = np.maximum(np.linalg.norm(axis_vector, axis=1), 1e-6)
    s = 1.2 * hand.min_spacing
    angle = 2.0 * np.arctan(s / (2.0 * d)) if n_fingers == 3 else np.arctan(s / d)
    return np.minimum(angle, math.radians(40.0))


def _perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing each row of ``axis`` to a right-handed orthonormal frame."""
    helper = np.where(np.abs(axis[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(axis, e1)
    return e1, e2


def _expand(contacts: _Contacts, count: int) -> _Contacts:
    """Repeat per-thumb contacts over ``count`` directrix samples: (T, ...) -> (T, S, ...)."""
    return _Contacts(
        np.repeat(contacts.point[:, None, :], count, axis=1),
        np.repeat(contacts.normal[:, None, :], count, axis=1),
        np.repeat(contacts.region[:, None], count, axis=1),
        np.repeat(contacts.valid[:, None], count, axis=1),
    )


def _concat(a: _Contacts, b: _Contacts) -> _Contacts:
    return _Contacts(
        np.concatenate([a.point, b.point], axis=1),
        np.concatenate([a.normal, b.normal], axis=1),
        np.concatenate([a.region, b.region], axis=1),
        np.concatenate([a.valid, b.valid], axis=1),
    )
