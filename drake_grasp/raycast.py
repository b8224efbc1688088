"""Ray casting against the object mesh (used by METHOD A2 minimal-inertia regions and A3).

A thin wrapper over trimesh's ray engines so the pipeline sees one function with one answer:
Intel Embree (``embreex``) when it is installed, trimesh's pure-Python engine otherwise. Both
return the first hit along each ray; hits are reported as (face index, distance, point) with the
point recomputed in float64 from the distance, so the engines agree to within Embree's float32
precision (about 1e-6 of the object's size).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from trimesh.ray import ray_triangle

from .errors import InvalidParameterError

try:  # embreex is optional; without it trimesh's pure-Python engine is used.
    from trimesh.ray import ray_pyembree

    EMBREE_AVAILABLE = bool(trimesh.ray.has_embree)
except ImportError:  # pragma: no cover - depends on the platform
    ray_pyembree = None
    EMBREE_AVAILABLE = False


@dataclass(frozen=True)
class RayHits:
    """First hits of a batch of rays; ``face[i] == -1`` where ray i hit nothing."""

    face: np.ndarray
    distance: np.ndarray
    point: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.face >= 0


class RayCaster:
    """First-hit ray queries on one mesh, with the backend chosen once.

    Args:
        mesh: the object mesh.
        backend: "auto" (Embree when installed), "embree" or "python".
    """

    def __init__(self, mesh: trimesh.Trimesh, backend: str = "auto") -> None:
        if backend not in ("auto", "embree", "python"):
            raise InvalidParameterError(
                f"ray backend must be 'auto', 'embree' or 'python', got {backend!r}"
            )
        if backend == "embree" and not EMBREE_AVAILABLE:
            raise InvalidParameterError(
                "the embree ray backend needs the embreex package: pip install embreex"
            )
        use_embree = backend == "embree" or (backend == "auto" and EMBREE_AVAILABLE)
        self.backend = "embree" if use_embree else "python"
        self._mesh = mesh
        if use_embree:
            self._intersector = ray_pyembree.RayMeshIntersector(mesh, scale_to_box=False)
        else:
            self._intersector = ray_triangle.RayMeshIntersector(mesh)

    def first_hits(self, origins: np.ndarray, directions: np.ndarray) -> RayHits:
        """First intersection of each ray ``origins[i] + t directions[i]``, t > 0, with the mesh.

        ``directions`` must be unit vectors; ``distance`` is then t in metres.
        """
        origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
        count = len(origins)
        face = np.full(count, -1, dtype=np.int64)
        distance = np.full(count, np.inf)
        point = np.full((count, 3), np.nan)
        if count == 0:
            return RayHits(face, distance, point)
        if self.backend == "embree":
            first = self._intersector.intersects_first(origins, directions)
            face[:] = first
        else:
            tri, ray, _ = self._intersector.intersects_id(
                origins, directions, multiple_hits=True, return_locations=True
            )
            if len(tri):
                # The engine returns every hit, including some just behind the origin (within
                # its tolerance); keep the nearest one ahead of the origin per ray.
                hit_t = _plane_distance(self._mesh, tri, origins[ray], directions[ray])
                ahead = hit_t > 1e-9
                tri, ray, hit_t = tri[ahead], ray[ahead], hit_t[ahead]
                order = np.lexsort((hit_t, ray))
                ray_sorted = ray[order]
                first_of_ray = np.r_[True, ray_sorted[1:] != ray_sorted[:-1]]
                chosen = order[first_of_ray]
                face[ray[chosen]] = tri[chosen]
        hit = face >= 0
        if hit.any():
            distance[hit] = _plane_distance(self._mesh, face[hit], origins[hit], directions[hit])
            point[hit] = origins[hit] + distance[hit, None] * directions[hit]
        return RayHits(face, distance, point)

    def first_exits(
        self,
        origins: np.ndarray,
        directions: np.ndarray,
        min_distance: np.ndarray | float = 0.0,
        max_casts: int = 4,
    ) -> RayHits:
        """First hit of each ray where it leaves the object (the face normal points along the
        ray) at a distance of at least ``min_distance``: entries and exits before that are
        passed by re-casting from just beyond them, up to ``max_casts`` casts per ray."""
        origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
        count = len(origins)
        minimum = np.broadcast_to(np.asarray(min_distance, dtype=float), (count,))
        face = np.full(count, -1, dtype=np.int64)
        distance = np.full(count, np.inf)
        travelled = np.zeros(count)
        todo = np.arange(count)
        start = origins.copy()
        for _ in range(max_casts):
            if not len(todo):
                break
            hits = self.first_hits(start[todo], directions[todo])
            hit = hits.hit
            total = travelled[todo] + np.where(hit, hits.distance, 0.0)
            leaving = np.zeros(len(todo), dtype=bool)
            leaving[hit] = (
                np.einsum(
                    "ij,ij->i", self._mesh.face_normals[hits.face[hit]], directions[todo][hit]
                )
                > 0.0
            )
            done = hit & leaving & (total >= minimum[todo])
            face[todo[done]] = hits.face[done]
            distance[todo[done]] = total[done]
            again = hit & ~done
            step = hits.distance[again] + _RECAST_OFFSET
            travelled[todo[again]] += step
            start[todo[again]] += step[:, None] * directions[todo[again]]
            todo = todo[again]
        found = face >= 0
        point = np.full((count, 3), np.nan)
        point[found] = origins[found] + distance[found, None] * directions[found]
        return RayHits(face, distance, point)


_RECAST_OFFSET = 1e-6


def _plane_distance(
    mesh: trimesh.Trimesh, faces: np.ndarray, origins: np.ndarray, directions: np.ndarray
) -> np.ndarray:
    """Distance along each ray to the plane of its hit face, in float64."""
    normal = mesh.face_normals[faces]
    anchor = mesh.vertices[mesh.faces[faces, 0]]
    denominator = np.einsum("ij,ij->i", directions, normal)
    denominator = np.where(np.abs(denominator) < 1e-12, 1e-12, denominator)
    return np.einsum("ij,ij->i", anchor - origins, normal) / denominator
