"""Stage 2, grasping regions: R, R_C with curvature classes, R_G (METHOD A2).

* **R** is the set of mesh faces (the elementary surface elements); |R| grows linearly with
  the mesh resolution.
* **R_C** partitions the faces into connected, fingertip-sized patches (diameter about 2 r_f)
  and labels each with a curvature class. The partition is a geodesic Voronoi diagram on the
  face-adjacency graph: seeds are placed one per cell of a grid of pitch 2.5 r_f (and per
  axis-aligned normal direction, so the two sides of a thin object get their own seeds), with
  extra seeds on sharp edges so that an edge lies inside a patch instead of on a patch border;
  every face joins the seed nearest along the surface (multi-source Dijkstra) **[ours]**.
  Because the seed spacing depends on r_f only, |R_C| levels off as the resolution grows.
* Classes **[ours: thresholds]**: a patch whose sharp edges (dihedral angle above
  ``sharp_edge_angle_deg``) add up to ``min_sharp_length_factor * r_f`` is *angular*, convex or
  concave by the sign of its sharp edges' summed turning; otherwise its mean curvature
  H = sum_e |e| theta_e / (2 A) (theta_e the signed exterior dihedral angle) classes it as
  *planar* (|H| < ``planar_curvature``), *convex* (H > 0) or *concave* (H < 0).
* **R_G** keeps the patches that can hold a fingertip (area >= ``min_region_area_factor`` pi
  r_f^2) and are *minimal-inertia* regions: the line from the patch's contact point through the
  CoG leaves the object again at a point whose normal lies inside the friction cone about that
  line, and lies inside the friction cone at the patch itself, so a squeeze along the line holds
  the object with no moment about its CoG **[ours: the article's definition was not
  recovered; the check at the patch is ours]**. "Leaves again" means the first exit beyond the
  CoG, so that a cup's line crosses its cavity to the far wall. On an object from a point
  cloud, R_G also needs the patch's contact point on observed surface (:func:`observed_patches`),
  and on a single view the squeeze line joins two observed patches (:func:`observed_partners`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from .objects import GraspObject
from .parameters import HandParameters, PipelineParameters
from .raycast import RayCaster


class CurvatureClass(IntEnum):
    """Curvature class of a patch (METHOD A2)."""

    PLANAR = 0
    CONVEX = 1
    CONCAVE = 2
    CONVEX_ANGULAR = 3
    CONCAVE_ANGULAR = 4

    @property
    def label(self) -> str:
        return self.name.lower().replace("_", "-")


#: I_C weight of each class (METHOD A5, from the article): lower is better.
CURVATURE_WEIGHT = {
    CurvatureClass.CONCAVE_ANGULAR: 10,
    CurvatureClass.CONVEX_ANGULAR: 5,
    CurvatureClass.CONVEX: 2,
    CurvatureClass.PLANAR: 1,
    CurvatureClass.CONCAVE: 0,
}
CURVATURE_WEIGHTS = np.array([CURVATURE_WEIGHT[c] for c in CurvatureClass], dtype=float)

# Rays start this far along their direction from the surface point, past the point's own face.
_RAY_START_OFFSET = 1e-5


@dataclass(frozen=True)
class RegionSet:
    """The three nested region sets of METHOD A2.

    Per face (|R| entries): ``patch_of_face``. Per patch (|R_C| entries): ``point`` (a contact
    point on S, the face centroid nearest the patch's area centroid), ``normal`` (area-weighted
    outward normal), ``curvature_class`` (a :class:`CurvatureClass` value), ``area``,
    ``mean_curvature`` (1/m), ``sharp_length`` (m), ``is_grasping`` (membership of R_G) and
    ``opposite_point`` and ``opposite_face`` (where the CoG line leaves the object beyond the
    CoG; NaN and -1 where it does not hold a squeeze). ``grasping_ids`` lists R_G as patch
    indices. For the inward-normal option of METHOD A3, ``normal_opposite_point`` and
    ``normal_opposite_face`` are where the inward normal line leaves the object beyond the CoG's
    projection, and ``antipodal_ids`` lists the fingertip-sized patches whose normal line holds a
    squeeze (within the friction cone at both ends) [ours].
    """

    patch_of_face: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    curvature_class: np.ndarray
    area: np.ndarray
    mean_curvature: np.ndarray
    sharp_length: np.ndarray
    is_grasping: np.ndarray
    opposite_point: np.ndarray
    opposite_face: np.ndarray
    normal_opposite_point: np.ndarray
    normal_opposite_face: np.ndarray
    antipodal_ids: np.ndarray
    grasping_ids: np.ndarray
    too_small: int
    not_minimal_inertia: int

    @property
    def num_elements(self) -> int:
        """|R|."""
        return len(self.patch_of_face)

    @property
    def num_patches(self) -> int:
        """|R_C|."""
        return len(self.point)

    @property
    def num_grasping(self) -> int:
        """|R_G|."""
        return len(self.grasping_ids)

    def class_counts(self) -> dict[str, int]:
        counts = np.bincount(self.curvature_class, minlength=len(CurvatureClass))
        return {c.label: int(counts[c]) for c in CurvatureClass}


def compute_regions(
    obj: GraspObject,
    hand: HandParameters,
    params: PipelineParameters,
    caster: RayCaster,
) -> RegionSet:
    """Split the object's surface into R, R_C and R_G (METHOD A2; see the module docstring)."""
    mesh = obj.mesh
    r_f = hand.fingertip_radius
    # A seed grid of pitch 2.5 r_f gives patches of mean area about pi r_f^2 (diameter ~2 r_f):
    # each seed owns a little less than one grid cell's worth of surface.
    cell = 2.5 * r_f * params.patch_diameter_factor
    centroids = mesh.triangles_center
    normals = mesh.face_normals
    areas = mesh.area_faces
    n_faces = len(mesh.faces)

    adjacency = mesh.face_adjacency
    edge_vertices = mesh.face_adjacency_edges
    edge_length = np.linalg.norm(
        mesh.vertices[edge_vertices[:, 0]] - mesh.vertices[edge_vertices[:, 1]], axis=1
    )
    signed_angle = np.where(mesh.face_adjacency_convex, 1.0, -1.0) * mesh.face_adjacency_angles
    sharp = np.abs(signed_angle) > math.radians(params.sharp_edge_angle_deg)

    seeds = _seed_faces(centroids, normals, adjacency, edge_vertices, mesh.vertices, sharp, cell)
    patch_of_face = _geodesic_voronoi(centroids, adjacency, seeds, n_faces, cell)
    n_patches = int(patch_of_face.max()) + 1

    area = np.bincount(patch_of_face, weights=areas, minlength=n_patches)
    weighted_normal = np.stack(
        [
            np.bincount(patch_of_face, weights=areas * normals[:, k], minlength=n_patches)
            for k in range(3)
        ],
        axis=1,
    )
    normal = weighted_normal / np.maximum(np.linalg.norm(weighted_normal, axis=1), 1e-300)[:, None]
    area_centroid = (
        np.stack(
            [
                np.bincount(patch_of_face, weights=areas * centroids[:, k], minlength=n_patches)
                for k in range(3)
            ],
            axis=1,
        )
        / area[:, None]
    )
    offset = np.linalg.norm(centroids - area_centroid[patch_of_face], axis=1)
    order = np.lexsort((offset, patch_of_face))
    first = np.r_[True, patch_of_face[order][1:] != patch_of_face[order][:-1]]
    representative_face = order[first]
    point = centroids[representative_face]

    # Each edge adds half its turning to the patch of each of its faces: an inner edge counts
    # whole, an edge between two patches half for each.
    label_a = patch_of_face[adjacency[:, 0]]
    label_b = patch_of_face[adjacency[:, 1]]
    half_length = 0.5 * edge_length
    turning = half_length * signed_angle
    total_turning = np.bincount(label_a, weights=turning, minlength=n_patches) + np.bincount(
        label_b, weights=turning, minlength=n_patches
    )
    mean_curvature = total_turning / (2.0 * area)
    sharp_weight = np.where(sharp, half_length, 0.0)
    sharp_turning = np.where(sharp, turning, 0.0)
    sharp_length = np.bincount(label_a, weights=sharp_weight, minlength=n_patches) + np.bincount(
        label_b, weights=sharp_weight, minlength=n_patches
    )
    sharp_sign = np.bincount(label_a, weights=sharp_turning, minlength=n_patches) + np.bincount(
        label_b, weights=sharp_turning, minlength=n_patches
    )

    angular = sharp_length >= params.min_sharp_length_factor * r_f
    curvature_class = np.where(
        angular,
        np.where(sharp_sign >= 0, CurvatureClass.CONVEX_ANGULAR, CurvatureClass.CONCAVE_ANGULAR),
        np.where(
            np.abs(mean_curvature) < params.planar_curvature,
            CurvatureClass.PLANAR,
            np.where(mean_curvature > 0, CurvatureClass.CONVEX, CurvatureClass.CONCAVE),
        ),
    ).astype(np.int64)

    big_enough = area >= params.min_region_area_factor * math.pi * r_f**2
    to_com = obj.com - point
    com_distance = np.linalg.norm(to_com, axis=1)
    minimal_inertia, opposite_point, opposite_face = _squeeze_line(
        point,
        normal,
        to_com / np.maximum(com_distance, 1e-12)[:, None],
        com_distance,
        patch_of_face,
        params.friction,
        caster,
    )
    antipodal, normal_opposite_point, normal_opposite_face = _squeeze_line(
        point,
        normal,
        -normal,
        np.maximum(0.0, np.einsum("ij,ij->i", to_com, -normal)),
        patch_of_face,
        params.friction,
        caster,
    )
    observed = observed_patches(obj, point, normal)
    partners = observed_partners(
        obj, point, normal, representative_face, big_enough & observed, params.friction
    )
    if partners is not None:  # a single view: the CoG line's far end is never observed
        minimal_inertia, opposite_point, opposite_face = partners
    is_grasping = big_enough & minimal_inertia & observed
    return RegionSet(
        patch_of_face=patch_of_face,
        point=point,
        normal=normal,
        curvature_class=curvature_class,
        area=area,
        mean_curvature=mean_curvature,
        sharp_length=sharp_length,
        is_grasping=is_grasping,
        opposite_point=opposite_point,
        opposite_face=opposite_face,
        normal_opposite_point=normal_opposite_point,
        normal_opposite_face=normal_opposite_face,
        antipodal_ids=np.flatnonzero(big_enough & antipodal),
        grasping_ids=np.flatnonzero(is_grasping),
        too_small=int((~big_enough).sum()),
        not_minimal_inertia=int((big_enough & ~minimal_inertia).sum()),
    )


def observed_patches(obj: GraspObject, point: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(P,) True for patches whose contact point is observed surface with a reliable normal
    (a point cloud's :meth:`~drake_grasp.pointclouds.CloudObject.observed_contacts`; every
    patch of a mesh): only those can be grasping regions [ours]."""
    observed = getattr(obj, "observed_contacts", None)
    return np.ones(len(point), dtype=bool) if observed is None else observed(point, normal)


def observed_partners(
    obj: GraspObject,
    point: np.ndarray,
    normal: np.ndarray,
    representative_face: np.ndarray,
    eligible: np.ndarray,
    friction: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """For a partial view (:class:`~drake_grasp.pointclouds.CloudObject` with ``view ==
    "partial"``; None otherwise), the minimal-inertia test among observed patches only: each
    eligible patch's partner is the eligible patch whose connecting line lies inside the
    friction cone at both ends and passes nearest the CoG [ours: one view never sees where the
    line through the CoG leaves the object]. Returns the test, the partners' points and their
    representative faces (NaN and -1 where none)."""
    if getattr(obj, "view", None) != "partial":
        return None
    n = len(point)
    ok = np.zeros(n, dtype=bool)
    opposite_point = np.full((n, 3), np.nan)
    opposite_face = np.full(n, -1, dtype=np.int64)
    ids = np.flatnonzero(eligible)
    if len(ids) < 2:
        return ok, opposite_point, opposite_face
    p, nrm = point[ids], normal[ids]
    chord = p[None, :, :] - p[:, None, :]  # (i, j): from i to j
    length = np.linalg.norm(chord, axis=2)
    unit = chord / np.maximum(length, 1e-12)[..., None]
    cos_cone = math.cos(math.atan(friction))
    holds = (
        (np.einsum("ijk,ik->ij", unit, -nrm) >= cos_cone)
        & (np.einsum("ijk,jk->ij", unit, nrm) >= cos_cone)
        & (length > 1e-6)
    )
    to_com = obj.com - p
    along = np.einsum("ijk,ik->ij", unit, to_com)
    offset = np.linalg.norm(to_com[:, None, :] - along[..., None] * unit, axis=2)
    offset = np.where(holds, offset, np.inf)
    best = np.argmin(offset, axis=1)
    found = np.isfinite(offset[np.arange(len(ids)), best])
    ok[ids[found]] = True
    opposite_point[ids[found]] = p[best[found]]
    opposite_face[ids[found]] = representative_face[ids[best[found]]]
    return ok, opposite_point, opposite_face


def _seed_faces(
    centroids: np.ndarray,
    normals: np.ndarray,
    adjacency: np.ndarray,
    edge_vertices: np.ndarray,
    vertices: np.ndarray,
    sharp: np.ndarray,
    cell: float,
) -> np.ndarray:
    """Seed faces: one per grid cell along sharp edges, then one per (grid cell, dominant normal
    direction) among the faces at least half a cell away from every sharp seed [ours]."""
    seeds: list[np.ndarray] = []
    sharp_points = np.zeros((0, 3))
    if sharp.any():
        midpoints = vertices[edge_vertices[sharp]].mean(axis=1)
        keys = np.floor(midpoints / cell).astype(np.int64)
        chosen = _one_per_key(keys, midpoints)
        sharp_points = midpoints[chosen]
        seeds.append(adjacency[np.flatnonzero(sharp)[chosen], 0])
    candidates = np.arange(len(centroids))
    if len(sharp_points):
        distance, _ = cKDTree(sharp_points).query(centroids, k=1)
        candidates = candidates[distance >= 0.5 * cell]
    if len(candidates):
        direction = np.argmax(np.abs(normals[candidates]), axis=1)
        sign = np.take_along_axis(normals[candidates], direction[:, None], axis=1)[:, 0] > 0
        normal_bin = 2 * direction + sign
        keys = np.column_stack(
            [np.floor(centroids[candidates] / cell).astype(np.int64), normal_bin]
        )
        seeds.append(candidates[_one_per_key(keys, centroids[candidates])])
    return np.unique(np.concatenate(seeds)) if seeds else np.zeros(0, dtype=np.int64)


def _one_per_key(keys: np.ndarray, points: np.ndarray) -> np.ndarray:
    """For each distinct key row, the index of the point nearest the mean of its group."""
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.reshape(-1)
    n_groups = int(group.max()) + 1
    counts = np.bincount(group, minlength=n_groups)
    mean = (
        np.stack(
            [np.bincount(group, weights=points[:, k], minlength=n_groups) for k in range(3)], axis=1
        )
        / counts[:, None]
    )
    offset = np.linalg.norm(points - mean[group], axis=1)
    order = np.lexsort((offset, group))
    first = np.r_[True, group[order][1:] != group[order][:-1]]
    return order[first]


def _geodesic_voronoi(
    centroids: np.ndarray, adjacency: np.ndarray, seeds: np.ndarray, n_faces: int, cell: float
) -> np.ndarray:
    """Label each face with the seed nearest along the face-adjacency graph; faces of
    components without a seed get seeds of their own. Labels are renumbered 0..P-1 in order of
    their seed face, so the result does not depend on scipy's traversal order."""
    weight = np.linalg.norm(centroids[adjacency[:, 0]] - centroids[adjacency[:, 1]], axis=1)
    weight = np.maximum(weight, 1e-12)  # csgraph drops explicit zeros
    graph = sparse.coo_matrix(
        (
            np.r_[weight, weight],
            (np.r_[adjacency[:, 0], adjacency[:, 1]], np.r_[adjacency[:, 1], adjacency[:, 0]]),
        ),
        shape=(n_faces, n_faces),
    ).tocsr()
    source = np.full(n_faces, -1, dtype=np.int64)
    pending = np.asarray(seeds, dtype=np.int64)
    while True:
        if len(pending):
            _, _, reached_from = csgraph.dijkstra(
                graph, directed=False, indices=pending, min_only=True, return_predecessors=True
            )
            reached = (reached_from >= 0) & (source < 0)
            source[reached] = reached_from[reached]
        unreached = np.flatnonzero(source < 0)
        if not len(unreached):
            break
        # Faces no seed reaches (small separate pieces of a scan): one seed per grid cell.
        keys = np.floor(centroids[unreached] / cell).astype(np.int64)
        pending = unreached[_one_per_key(keys, centroids[unreached])]
    _, labels = np.unique(source, return_inverse=True)
    return labels.reshape(-1).astype(np.int64)


def _squeeze_line(
    point: np.ndarray,
    normal: np.ndarray,
    direction: np.ndarray,
    min_distance: np.ndarray,
    patch_of_face: np.ndarray,
    friction: float,
    caster: RayCaster,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each patch, whether a squeeze from its contact point along ``direction`` holds: the
    line lies inside the friction cone at the patch and leaves the object, beyond
    ``min_distance``, in another patch whose normal lies inside the friction cone about the line.
    Returns the test and the exit points and faces (NaN and -1 where it fails)."""
    cos_cone = math.cos(math.atan(friction))
    enters = np.einsum("ij,ij->i", direction, -normal) >= cos_cone
    hits = caster.first_exits(point + _RAY_START_OFFSET * direction, direction, min_distance)
    ok = enters & hits.hit
    exit_patch = patch_of_face[np.maximum(hits.face, 0)]
    ok &= exit_patch != np.arange(len(point))
    ok &= np.einsum("ij,ij->i", normal[exit_patch], direction) >= cos_cone
    return ok, np.where(ok[:, None], hits.point, np.nan), np.where(ok, hits.face, -1)
