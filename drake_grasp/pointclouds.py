"""Point clouds as object input (issue 16): what a robot's depth camera sees.

A segmented cloud (PLY or PCD with or without normals, ``.npy`` / ``.npz``, a Drake
``PointCloud``, an (N, 3) array) becomes a :class:`CloudObject`, a
:class:`~drake_grasp.objects.GraspObject` whose mesh is reconstructed from the points, in these
named steps (:func:`load_point_cloud`):

1. **Read and check** (:func:`read_point_cloud`, :func:`_check_points`): NaN / infinite points,
   too few points, a size that says millimetres: one-line errors, as for meshes.
2. **Table removal** (:func:`detect_support_plane`): a RANSAC plane with the object on one side
   whose inliers reach beyond the object's footprint (so a box's own face is not taken for the
   table) is removed; it becomes the object's support, :meth:`CloudObject.support_scene` the
   :class:`~drake_grasp.scene.Scene` to plan in **[ours]**. A cloud that is (almost) only the
   plane is refused.
3. **Normals** (:func:`estimate_normals`): PCA over the k nearest points, oriented towards the
   viewpoint when it is known, else away from the cloud's centroid and then (full clouds) out of
   the filled volume. A normal is *reliable* where the surface over 3 k points is no rougher
   than twice the cloud's median (its noise floor; not an edge or a corner) and, in a single
   view, not seen at a grazing angle (> ``grazing_angle_deg``) **[ours]**.
4. **Full or partial** (``view="auto"``): a cloud is *full* (a fused, multi-view cloud) when
   its points enclose a volume (a voxel fill of the dilated points has an interior) or, on a
   table, when its normals face all around (their azimuths fill 10 of 12 sectors); otherwise
   it is *partial* (one view; also whenever a viewpoint is given) **[ours]**.
5. **Reconstruction** (:func:`reconstruct_surface`): a watertight surface. ``"surface_nets"``
   (ours, numpy + scipy only, the default): an implicit function, the mean signed distance to
   the tangent planes of the nearest points (Hoppe et al. 1992, Gaussian-weighted), signed by
   a voxel fill of the points, contoured by naive surface nets on a voxel grid;
   ``"convex_hull"``; ``"poisson"`` and ``"ball_pivoting"`` with Open3D (the optional extra
   ``pip install drake_grasp[pointcloud]``). The part touching the table is never seen: on a
   table, the footprint (the near-table points projected onto the plane, closed and filled in
   2-D) is added as a flat bottom, which is assumed geometry.
6. **Partial views** (:func:`complete_partial_view`) **[ours]**: the unseen back is completed
   by a symmetry of the observed points, plus the footprint. The default, ``"symmetric"``:
   the half turn about the vertical axis through an estimated centre, or without a table
   the point reflection through it; exact for shapes with that symmetry (cans, bottles,
   balls, boxes). The centre (:func:`completion_centre`) is the first that applies of: the
   centre of a sphere fitted to the reliable points when it explains them (RMS residual
   within 3.5 noise floors) and rests on the table (a ball, an apple); the area centroid of
   a flat top face that covers the outline seen from above (a prism's: a box, a brick); the
   least-squares meeting point of the reliable normals' lines (:func:`symmetry_centre`: a
   cylinder's axis, standing or lying, a box's centre when two or three sides are seen).
   Why not the normals alone: on a ball's cap they are nearly parallel to the view, and a
   box's sides are seen in part and obliquely, so their meeting point strays 2-3 mm along
   the view, and the completion's back twice that (``benchmarks/pointclouds.py``, the axis
   table). The two thresholds were set on the fits' residuals and top covers of the
   benchmark's views (geometry, not pass rates; the README's point-cloud section): the
   residual separates a ball or an apple from a box or a can, the cover a box's top from a
   can's rimmed lid or a bottle's shoulder. Also ``"mirror"`` (the reflection about the
   vertical plane through the farthest observed point, perpendicular to the view) and
   ``"convex_hull"``. The symmetric completion was chosen by measurement
   (``benchmarks/pointclouds.py``, the completions table): it is nearest the true unseen
   surface and gives the smallest CoG error on the YCB views measured there; the mirror
   doubles a box's or a can's depth whenever the top is seen (its farthest point is the back
   edge of the top), the hull cuts a can's or an apple's back flat. Copies the view contradicts
   or repeats (an observed point within two voxels, or the camera saw through where the copy
   would be) are left out: what was observed overrides what is assumed. The surface nets bridge
   the band between the view and its copy (grazing, unseen) up to a quarter of the object's
   size. The mass and CoG come from the completed shape and are marked uncertain
   (``mass_uncertain``).

   **Contacts** (``contacts="observed_first"``, the default): the contact pipeline first
   places contacts only on observed surface with reliable normals
   (:meth:`CloudObject.on_observed_surface`, read by its "observed" feasibility test and its
   R_G filter; since one view never sees where the line through the CoG leaves the object, a
   thumb region's squeeze line joins it to the observed region that holds a squeeze with it
   nearest the CoG, :func:`~drake_grasp.regions.observed_partners`). A single view of a convex
   object rarely allows force closure that way: its reliable normals lie within the grazing
   angle of the view direction, and a fingertip can push back towards the camera only with a
   normal more than 90 - atan(mu) degrees from it (63 at mu = 0.5). When that pass gives fewer
   grasps than asked, a second pass (:meth:`CloudObject.with_completed_contacts`) also allows
   contacts on the completion's copy of observed, reliable surface
   (:meth:`CloudObject.on_completed_copy`: each such contact is backed by an observed point,
   through the symmetry), never on the unbacked band between them. Its grasps come after the
   observed ones, every contact not on observed surface is flagged
   (:attr:`~drake_grasp.ranking.ContactGrasp.assumed`), and the report says why observed
   surface alone fell short (``PlanReport.observed_only_message``). ``contacts="observed"``
   keeps the first pass only. **The inset** (optional, ``assumed_inset``, 0 by default; measured
   in the README): the copy can be moved inwards along its normals, because the two ways the
   completion can be wrong do not cost the same. A fingertip is commanded to its planned contact
   and a little past it (the squeeze: the servo's spring pressed by a few mm); a true surface
   farther in than planned takes that travel away (less squeeze, none once the gap exceeds it:
   the fingertip never touches), one nearer adds to it (more squeeze, within the effort limits).
   With it, a contact on assumed surface is planned inside the completion by about the
   completion's error (the copy's error is twice the symmetry axis's).

   **The normals' error** (``normal_error_deg``, 5 deg by default) **[ours]**: a partial view's
   normals are estimates (a fingertip disc's normal is off by 3.7-5.9 deg at the 95th
   percentile on the benchmark's views, the README), so the object carries that error
   (:attr:`~drake_grasp.objects.GraspObject.normal_error_deg`) and the planner plans every
   friction cone narrowed by it (:func:`~drake_grasp.quality.narrowed_friction`): a force planned
   in the narrowed cone about the estimated normal is in the true normal's cone. It matters
   most where one view's grasps hold on the last degrees of the cone (the observed-only grasps
   above, at 63-75 deg from the view).

   **The unseen volume** (conservative): the space behind the observed surface, as seen from
   the camera, within ``unseen_margin`` (1 cm, about the 95th percentile of the completion's
   distance from the true unseen surface measured in the benchmark) of the completed shape, is
   marked occupied in the occupancy grid the palm test reads: the palm keeps clear of where the
   object may be larger than its completion. The refinement's collision model (the hand's
   links against the object's convex decomposition) is the completed mesh only.
   :func:`assumed_geometry` says which grasps rely on the completion and why.

Frames: the object frame O is the cloud's own frame (a camera's or a world frame); a detected
table is ``support_plane`` (n, d) with n . p_O = d on the plane and n pointing up, away from the
table. Lengths in metres.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import ConvexHull, cKDTree

from .errors import DrakeGraspError, InvalidParameterError, NonFiniteMeshError, ObjectLoadError
from .objects import (
    DEFAULT_DENSITY,
    GraspObject,
    Occupancy,
    _check_units,
    _com_argument,
    load_object,
)

#: The radius (m) of the fingertip disc over which a cloud's normals are averaged: the disc
#: of the measured normal error (``CloudParameters.normal_error_deg``) and of the contact
#: normals the planner uses on a reconstructed surface (:meth:`CloudObject.fingertip_normals`).
FINGERTIP_DISC_RADIUS = 0.005
#: Fewer object points than this cannot be reconstructed into a graspable surface.
MIN_POINTS = 200
#: File suffixes that are always point clouds (a .ply is one when it has no faces).
CLOUD_SUFFIXES = (".pcd", ".npy", ".npz")

_VIEWS = ("auto", "full", "partial")
_TABLE_MODES = ("auto", "remove", "keep")
_METHODS = ("surface_nets", "convex_hull", "poisson", "ball_pivoting")
_COMPLETIONS = ("symmetric", "mirror", "convex_hull")
_CONTACTS = ("observed_first", "observed")


class PointCloudError(DrakeGraspError, ValueError):
    """A point cloud cannot be used as an object (too few points, only a table, ...)."""


@dataclass(frozen=True, kw_only=True)
class CloudParameters:
    """How a point cloud becomes an object (module docstring).

    Attributes:
        view: "auto" (full when the points enclose a volume), "full" or "partial".
        table: "auto" (remove a support plane when one is found), "remove" (one must be found)
            or "keep" (no plane detection).
        viewpoint: the camera position in the cloud frame, when known (orients the normals,
            finds grazing angles and the unseen volume; without it the view direction is
            estimated from the normals).
        reconstruction: "surface_nets", "convex_hull", "poisson" or "ball_pivoting" (the last
            two need Open3D).
        normal_neighbours: k of the PCA normal estimate.
        grazing_angle_deg: normals seen more obliquely than this are not reliable.
        plane_threshold: RANSAC inlier distance (m); default 3 mm.
        pitch: reconstruction voxel size (m); default from the point spacing and the extent.
        seed: seed of the RANSAC sampling.
        completion: how a partial view's unseen back is completed (module docstring, step 6):
            "symmetric" (the observed points turned 180 degrees about the vertical axis
            through the estimated centre, or reflected through it without a table),
            "mirror" (reflected about the plane through the farthest observed point,
            perpendicular to the view) or "convex_hull" (the hull of the points and the
            footprint).
        contacts: "observed_first" (a partial view's grasps with every contact on observed
            surface first; when they are fewer than asked, grasps with contacts on the
            completion's copy of observed surface follow, marked assumed) or "observed"
            (observed surface only).
        unseen_margin: a partial view's object may reach this far (m) beyond its completion
            in the unseen volume; the palm test keeps out of it (default 1 cm).
        assumed_inset: a symmetric or mirror completion's copy of the observed surface is
            moved this far (m) inwards along its normals (default 0; module docstring,
            step 6, "Contacts"): a fingertip planned on it is then planned inside the true
            object when the completion errs by less.
        normal_error_deg: a partial view's contact normals may be this far (degrees) off the
            true ones; the planner narrows its friction cones by it
            (:func:`~drake_grasp.quality.narrowed_friction`: mu = 0.5 plans as 0.395 at 5 deg).
            The default 5 deg is the measured 95th percentile of a fingertip disc's normal
            error on single views (3.7-5.9 deg: README, "How wrong a single view's normals
            are"). A full view's normals are not narrowed.
    """

    view: str = "auto"
    table: str = "auto"
    viewpoint: tuple[float, float, float] | None = None
    reconstruction: str = "surface_nets"
    normal_neighbours: int = 20
    grazing_angle_deg: float = 75.0
    plane_threshold: float = 0.003
    pitch: float | None = None
    seed: int = 0
    completion: str = "symmetric"
    contacts: str = "observed_first"
    unseen_margin: float = 0.01
    assumed_inset: float = 0.0
    normal_error_deg: float = 5.0

    def __post_init__(self) -> None:
        if self.view not in _VIEWS:
            raise InvalidParameterError(f"view must be one of {_VIEWS}, got {self.view!r}")
        if self.table not in _TABLE_MODES:
            raise InvalidParameterError(f"table must be one of {_TABLE_MODES}, got {self.table!r}")
        if self.reconstruction not in _METHODS:
            raise InvalidParameterError(
                f"reconstruction must be one of {_METHODS}, got {self.reconstruction!r}"
            )
        if self.viewpoint is not None:
            v = np.asarray(self.viewpoint, float).reshape(-1)
            if v.shape != (3,) or not np.isfinite(v).all():
                raise InvalidParameterError(
                    f"viewpoint must be three finite numbers, got {self.viewpoint!r}"
                )
        if not isinstance(self.normal_neighbours, int) or self.normal_neighbours < 5:
            raise InvalidParameterError("normal_neighbours must be an integer >= 5")
        if not 0.0 < self.grazing_angle_deg <= 90.0:
            raise InvalidParameterError("grazing_angle_deg must be in (0, 90]")
        if not self.plane_threshold > 0.0:
            raise InvalidParameterError("plane_threshold must be > 0")
        if self.pitch is not None and not self.pitch > 0.0:
            raise InvalidParameterError("pitch must be > 0")
        if self.completion not in _COMPLETIONS:
            raise InvalidParameterError(
                f"completion must be one of {_COMPLETIONS}, got {self.completion!r}"
            )
        if self.contacts not in _CONTACTS:
            raise InvalidParameterError(
                f"contacts must be one of {_CONTACTS}, got {self.contacts!r}"
            )
        if not (math.isfinite(self.unseen_margin) and self.unseen_margin >= 0.0):
            raise InvalidParameterError("unseen_margin must be a finite length >= 0")
        if not (math.isfinite(self.assumed_inset) and self.assumed_inset >= 0.0):
            raise InvalidParameterError("assumed_inset must be a finite length >= 0")
        if not (math.isfinite(self.normal_error_deg) and 0.0 <= self.normal_error_deg < 45.0):
            raise InvalidParameterError(
                f"normal_error_deg must be an angle in [0, 45) degrees, got "
                f"{self.normal_error_deg!r}"
            )


@dataclass(frozen=True)
class CloudObject(GraspObject):
    """A :class:`~drake_grasp.objects.GraspObject` reconstructed from a point cloud.

    Attributes (besides the GraspObject's; ``mesh`` is the reconstruction, in the cloud frame):
        points, normals: (N, 3) the object's points (the table removed) and outward normals.
        reliable: (N,) points that are observed surface with a reliable normal.
        view: "full" or "partial".
        reconstruction: the method that made ``mesh``.
        support_plane: (4,) (n, d), the detected table n . p = d with n up, or None.
        viewpoint: (3,) the camera position used (given or estimated), or None.
        assumed_faces: (F,) mesh faces not backed by observed points (the footprint on the
            table, a partial view's completion, the unseen back).
        mass_uncertain: the mass properties come from an assumed completion.
        completion: a partial view's completion ("symmetric", "mirror", "convex_hull"), or "".
        symmetry: (4, 4) the completion's map X_OO (an involution: a reflection or a half
            turn) that takes each observed point to its assumed copy, or None (a full view, a
            convex-hull completion).
        contacts: the contact policy, :class:`CloudParameters`' ``contacts``.
        contact_surface: where this object lets contacts be placed: "observed" (observed
            surface with reliable normals) or "completed" (also the completion's copy of it:
            :meth:`with_completed_contacts`, the pipeline's second pass).
        assumed_inset: how far (m) the completion's copy was moved inwards along its normals
            (:class:`CloudParameters`).
    """

    points: np.ndarray | None = None
    normals: np.ndarray | None = None
    reliable: np.ndarray | None = None
    view: str = "full"
    reconstruction: str = ""
    support_plane: np.ndarray | None = None
    viewpoint: np.ndarray | None = None
    assumed_faces: np.ndarray | None = None
    mass_uncertain: bool = False
    completion: str = ""
    symmetry: np.ndarray | None = None
    contacts: str = "observed"
    contact_surface: str = "observed"
    assumed_inset: float = 0.0

    def support_scene(self, obstacles: tuple = ()) -> Any:
        """The :class:`~drake_grasp.scene.Scene` whose table is the detected plane: the world
        has z up along the plane normal, the table at z = 0, and X_WO puts the reconstructed
        surface's lowest point on it (the RANSAC plane is within the noise of it)."""
        from .scene import Scene

        if self.support_plane is None:
            raise InvalidParameterError(
                f"{self.name}: no table plane was detected in the cloud "
                "(plan without a table, or give a Scene)"
            )
        X_WO = table_frame(self.support_plane)
        lowest = float((self.mesh.vertices @ X_WO[:3, :3].T + X_WO[:3, 3])[:, 2].min())
        X_WO[2, 3] -= lowest
        return Scene(X_WO=X_WO, table_height=0.0, obstacles=tuple(obstacles))

    def observed_contacts(
        self, points: np.ndarray, normals: np.ndarray, tolerance: float | None = None
    ) -> np.ndarray:
        """(...) True where a contact (points, normals (..., 3)) may be placed: on observed
        surface with a reliable normal (:meth:`on_observed_surface`), and, when
        ``contact_surface`` is "completed", also on the completion's copy of such surface
        (:meth:`on_completed_copy`; anywhere on a convex-hull completion) [ours]. The
        contact pipeline's "observed" feasibility test and its R_G filter read this."""
        observed = self.on_observed_surface(points, normals, tolerance)
        if self.contact_surface != "completed":
            return observed
        if self.symmetry is None:  # a convex hull: no observed surface backs its cap
            return np.ones_like(observed)
        return observed | self.on_completed_copy(points, normals, tolerance)

    def on_observed_surface(
        self, points: np.ndarray, normals: np.ndarray, tolerance: float | None = None
    ) -> np.ndarray:
        """(...) True where a contact lies on observed surface with a reliable normal: within
        ``tolerance`` (default 4 mm or two occupancy voxels) of a reliable point whose normal
        is within 20 degrees of the contact's, and, with a viewpoint, whose own normal faces
        the camera (a surface turned away from the camera is not what it saw, however close
        to a grazing point it lies) [ours]."""
        good = np.flatnonzero(self.reliable)
        near = _near_oriented(
            _tree(self, "reliable", self.points[good]) if len(good) else None,
            self.normals[good],
            points,
            normals,
            self._tolerance(tolerance),
        )
        if self.viewpoint is None:
            return near
        to_camera = np.asarray(self.viewpoint, float) - np.asarray(points, float)
        return near & (np.einsum("...i,...i->...", np.asarray(normals, float), to_camera) > 0)

    def on_completed_copy(
        self, points: np.ndarray, normals: np.ndarray, tolerance: float | None = None
    ) -> np.ndarray:
        """(...) True where a contact lies on the completion's image of observed surface with
        a reliable normal (the same test as :meth:`on_observed_surface`, against the
        reliable points and normals mapped by ``symmetry``); False without a symmetry."""
        good = np.flatnonzero(self.reliable)
        if self.symmetry is None or not len(good):
            return np.zeros(np.shape(points)[:-1], bool)
        R, t = self.symmetry[:3, :3], self.symmetry[:3, 3]
        copy_normals = self.normals[good] @ R.T
        copies = self.points[good] @ R.T + t - self.assumed_inset * copy_normals
        return _near_oriented(
            _tree(self, "completed", copies),
            copy_normals,
            points,
            normals,
            self._tolerance(tolerance),
        )

    def assumed_contacts(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(...) True for contacts that are not on observed surface with a reliable normal:
        they rely on the completion (or on the reconstruction's guess between points)."""
        return ~self.on_observed_surface(points, normals)

    def fingertip_normals(self, points: np.ndarray, radius: float | None = None) -> np.ndarray:
        """(n, 3) the reconstructed surface's outward normal at each point as a fingertip
        feels it: the area-weighted mean normal of the mesh faces within ``radius`` (default
        :data:`FINGERTIP_DISC_RADIUS`) of the point's nearest surface point, those on its side
        (within 90 degrees of the nearest face's normal) [ours]. Why: the reconstruction's
        facets are artifacts of contouring at the voxel pitch, and a single facet's normal
        scatters around the surface's (README, "the single-view contacts' normals": the
        planned contacts' facet normals 4.7 deg off the true surface's at the median, 18.7 at
        the 95th percentile; the 10 mm disc's mean 3.3 and 11.0). The planner's force program
        reads these at a cloud's contacts (:meth:`GraspPlanner._refine
        <drake_grasp.planner.GraspPlanner._refine>`)."""
        tree = _tree(self, "face_centres", self.mesh.triangles_center)
        return disc_normals(self.mesh, points, radius, tree)

    def observed_normal_spread(self) -> float:
        """The largest angle (degrees) between two reliable observed normals (over at most
        2000 of them, evenly picked): two opposed contacts on observed surface need at least
        180 - 2 atan(mu) degrees."""
        good = self.normals[self.reliable]
        if len(good) < 2:
            return 0.0
        good = good[np.linspace(0, len(good) - 1, min(len(good), 2000)).astype(int)]
        return float(np.degrees(np.arccos(np.clip((good @ good.T).min(), -1.0, 1.0))))

    def with_completed_contacts(self) -> CloudObject | None:
        """This object letting contacts also lie on the completion's copy of observed surface
        (``contact_surface="completed"``), for a partial view whose ``contacts`` policy is
        "observed_first"; None otherwise (nothing to add)."""
        if self.view != "partial" or self.contacts != "observed_first":
            return None
        if self.contact_surface == "completed":
            return None
        return replace(self, contact_surface="completed")

    def assumed_distance(self, points: np.ndarray) -> np.ndarray:
        """(...) distance (m) from ``points`` (..., 3) to the nearest assumed (unobserved)
        surface of the mesh (inf when there is none)."""
        flat = np.asarray(points, float).reshape(-1, 3)
        samples = _assumed_samples(self)
        if not len(samples):
            return np.full(np.shape(points)[:-1], np.inf)
        distance, _ = _tree(self, "assumed", samples).query(flat, k=1)
        return distance.reshape(np.shape(points)[:-1])

    def _tolerance(self, tolerance: float | None) -> float:
        # The reconstruction lies within the noise of the points, the points within their
        # spacing of each other: 4 mm or two occupancy voxels.
        if tolerance is not None:
            return float(tolerance)
        return max(0.004, 2.0 * self.occupancy.pitch)


_TREES: dict[tuple[int, str], cKDTree] = {}


def _tree(obj: CloudObject, kind: str, points: np.ndarray) -> cKDTree:
    """A KD-tree cached per object and kind (the object is frozen, its arrays fixed)."""
    key = (id(obj.points), kind)
    tree = _TREES.get(key)
    if tree is None or tree.n != len(points):
        if len(_TREES) > 64:
            _TREES.clear()
        tree = _TREES[key] = cKDTree(points)
    return tree


def _near_oriented(
    tree: cKDTree | None,
    tree_normals: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    tolerance: float,
) -> np.ndarray:
    """(...) True where a point lies within ``tolerance`` of the tree's nearest point and its
    normal is within 20 degrees of that point's."""
    shape = np.shape(points)[:-1]
    if tree is None or tree.n == 0:
        return np.zeros(shape, bool)
    flat = np.asarray(points, float).reshape(-1, 3)
    distance, index = tree.query(flat, k=1)
    agree = np.einsum(
        "ij,ij->i",
        tree_normals[np.minimum(index, tree.n - 1)],
        np.asarray(normals, float).reshape(-1, 3),
    ) >= math.cos(math.radians(20))
    return ((distance <= tolerance) & agree).reshape(shape)


def _assumed_samples(obj: CloudObject) -> np.ndarray:
    if obj.assumed_faces is None or not obj.assumed_faces.any():
        return np.zeros((0, 3))
    faces = np.flatnonzero(obj.assumed_faces)
    tri = obj.mesh.triangles[faces]
    return np.concatenate([tri.mean(axis=1), tri.reshape(-1, 3)])


# --------------------------------------------------------------------------------------------
# Reading


def disc_normals(
    mesh: trimesh.Trimesh,
    points: np.ndarray,
    radius: float | None = None,
    face_centres: cKDTree | None = None,
) -> np.ndarray:
    """(n, 3) a mesh's outward normal at each point as a fingertip feels it: the
    area-weighted mean normal of the faces whose centroid lies within ``radius`` (default
    :data:`FINGERTIP_DISC_RADIUS`) of the point's nearest surface point, those on its side
    (within 90 degrees of the nearest face's normal: a thin wall's other side is not felt).
    ``face_centres``: a KD-tree of ``mesh.triangles_center``, when already built."""
    radius = FINGERTIP_DISC_RADIUS if radius is None else float(radius)
    points = np.atleast_2d(np.asarray(points, float))
    tree = face_centres if face_centres is not None else cKDTree(mesh.triangles_center)
    closest, _, faces = trimesh.proximity.closest_point(mesh, points)
    out = np.empty_like(points)
    for k, (point, face) in enumerate(zip(closest, faces, strict=True)):
        near = np.asarray(tree.query_ball_point(point, radius), int)
        near = near[mesh.face_normals[near] @ mesh.face_normals[face] > 0.0]
        if not len(near):
            near = np.array([face])
        mean = (mesh.face_normals[near] * mesh.area_faces[near, None]).sum(axis=0)
        out[k] = mean / np.linalg.norm(mean)
    return out


def is_point_cloud(source: object) -> bool:
    """Whether ``source`` is a point cloud this module reads (file by suffix, a PLY without
    faces, an (N, 3) array, a ``trimesh.PointCloud`` or a Drake ``PointCloud``)."""
    if isinstance(source, trimesh.PointCloud | np.ndarray):
        return True
    if hasattr(source, "xyzs") and callable(source.xyzs):
        return True
    if isinstance(source, str | Path):
        path = Path(source)
        suffix = path.suffix.lower()
        if suffix in CLOUD_SUFFIXES:
            return True
        if suffix == ".ply" and path.is_file():
            header = _ply_header(path)
            return header is not None and "element face" not in header.replace("element face 0", "")
    return False


def _ply_header(path: Path) -> str | None:
    with path.open("rb") as handle:
        head = handle.read(4096)
    end = head.find(b"end_header")
    return head[:end].decode("ascii", "replace") if head.startswith(b"ply") and end > 0 else None


def read_point_cloud(source: object) -> tuple[np.ndarray, np.ndarray | None, str]:
    """Points (N, 3), normals (N, 3) or None, and a label for messages, from a cloud file
    (PLY, PCD ascii/binary, .npy (N x 3 or N x 6), .npz with ``points`` [and ``normals``]),
    an array, a ``trimesh.PointCloud`` or a Drake ``PointCloud``. Raises
    :class:`~drake_grasp.errors.ObjectLoadError` for what cannot be read."""
    if hasattr(source, "xyzs") and callable(source.xyzs):
        points = np.asarray(source.xyzs(), float).T
        normals = (
            np.asarray(source.normals(), float).T
            if getattr(source, "has_normals", lambda: False)()
            else None
        )
        return points, normals, "the Drake PointCloud"
    if isinstance(source, trimesh.PointCloud):
        return np.asarray(source.vertices, float), None, "the point cloud"
    if isinstance(source, np.ndarray):
        return _split_columns(source, "the point array")
    path = Path(source)  # type: ignore[arg-type]
    if not path.exists():
        from .errors import ObjectFileNotFoundError

        raise ObjectFileNotFoundError(f"point cloud file not found: {path}")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            return _split_columns(np.load(path, allow_pickle=False), str(path))
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                if "points" not in data:
                    raise ObjectLoadError(
                        f"{path}: an .npz cloud needs an array 'points' (N x 3)"
                        f" and optionally 'normals'; found {list(data)}"
                    )
                points = np.asarray(data["points"], float)
                normals = np.asarray(data["normals"], float) if "normals" in data else None
            _check_shape(points, str(path), "points")
            if normals is not None:
                _check_shape(normals, str(path), "normals", len(points))
            return points, normals, str(path)
        if suffix == ".pcd":
            return (*_read_pcd(path), str(path))
        if suffix == ".ply":
            return (*_read_ply(path), str(path))
    except DrakeGraspError:
        raise
    except Exception as exc:  # numpy and trimesh raise many types on corrupt files
        raise ObjectLoadError(
            f"could not read {path} as a point cloud ({type(exc).__name__}: {exc})"
        ) from exc
    raise ObjectLoadError(
        f"{path}: unsupported point cloud format {suffix!r}; use .ply, .pcd, .npy or .npz"
    )


def _check_shape(array: np.ndarray, label: str, what: str, count: int | None = None) -> None:
    if array.ndim != 2 or array.shape[1] != 3 or (count is not None and len(array) != count):
        want = f"{count} x 3" if count is not None else "N x 3"
        raise ObjectLoadError(f"{label}: {what} must be {want}, got shape {array.shape}")


def _split_columns(array: np.ndarray, label: str) -> tuple[np.ndarray, np.ndarray | None, str]:
    array = np.asarray(array, float)
    if array.ndim != 2 or array.shape[1] not in (3, 6):
        raise ObjectLoadError(
            f"{label}: a point array must be N x 3 (points) or N x 6 (points "
            f"and normals), got shape {array.shape}"
        )
    return array[:, :3], (array[:, 3:] if array.shape[1] == 6 else None), label


def _read_ply(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    loaded = trimesh.load(str(path), process=False)
    if not isinstance(loaded, trimesh.PointCloud | trimesh.Trimesh):
        raise ObjectLoadError(f"{path} holds a {type(loaded).__name__}, not a point cloud")
    points = np.asarray(loaded.vertices, float)
    normals = None
    raw = loaded.metadata.get("_ply_raw", {}).get("vertex", {}).get("data")
    if raw is not None and raw.dtype.names and {"nx", "ny", "nz"} <= set(raw.dtype.names):
        normals = np.column_stack(
            [np.asarray(raw[k], float).reshape(-1) for k in ("nx", "ny", "nz")]
        )
    return points, normals


def _read_pcd(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """The PCD format (PCL): an ascii header, then ascii or binary data (binary_compressed is
    refused with a hint)."""
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    offset = 0
    while True:
        end = raw.find(b"\n", offset)
        if end < 0:
            raise ObjectLoadError(f"{path}: PCD header has no DATA line")
        line = raw[offset:end].decode("ascii", "replace").strip()
        offset = end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        header[key.upper()] = values
        if key.upper() == "DATA":
            break
    names = header.get("FIELDS", [])
    sizes = [int(s) for s in header.get("SIZE", [])]
    types = header.get("TYPE", [])
    counts = [int(c) for c in header.get("COUNT", ["1"] * len(names))]
    n_points = int(header.get("POINTS", header.get("WIDTH", ["0"]))[0])
    if not {"x", "y", "z"} <= set(names) or not (len(names) == len(sizes) == len(types)):
        raise ObjectLoadError(f"{path}: a PCD cloud needs FIELDS x y z with SIZE and TYPE")
    mode = header["DATA"][0].lower()
    if mode == "ascii":
        table = np.loadtxt(raw[offset:].decode("ascii").splitlines(), ndmin=2)
        columns = np.cumsum([0, *counts])
        get = {name: table[:, columns[i]] for i, name in enumerate(names)}
    elif mode == "binary":
        kinds = {"F": "f", "I": "i", "U": "u"}
        dtype = np.dtype(
            [
                (name, f"<{kinds[t]}{s}", (c,)) if c > 1 else (name, f"<{kinds[t]}{s}")
                for name, s, t, c in zip(names, sizes, types, counts, strict=True)
            ]
        )
        data = np.frombuffer(raw, dtype=dtype, count=n_points, offset=offset)
        get = {name: np.asarray(data[name], float).reshape(n_points, -1)[:, 0] for name in names}
    else:
        raise ObjectLoadError(
            f"{path}: PCD DATA {mode} is not supported; save it as ascii or "
            "binary (e.g. pcl_convert_pcd_ascii_binary IN OUT 1)"
        )
    points = np.column_stack([get["x"], get["y"], get["z"]])
    normals = None
    if {"normal_x", "normal_y", "normal_z"} <= set(names):
        normals = np.column_stack([get["normal_x"], get["normal_y"], get["normal_z"]])
    return points, normals


def write_point_cloud(
    path: str | Path, points: np.ndarray, normals: np.ndarray | None = None
) -> Path:
    """Write a cloud as binary PLY (x y z [nx ny nz] as float32), PCD (ascii), .npy (N x 3 or
    N x 6) or .npz (``points``, ``normals``), atomically (a temporary file renamed)."""
    path = Path(path)
    points = np.asarray(points, float)
    data = points if normals is None else np.column_stack([points, normals])
    suffix = path.suffix.lower()
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    try:
        with os.fdopen(handle, "wb") as out:
            if suffix == ".ply":
                names = ["x", "y", "z"] + ([] if normals is None else ["nx", "ny", "nz"])
                head = [
                    "ply",
                    "format binary_little_endian 1.0",
                    f"element vertex {len(points)}",
                    *(f"property float {n}" for n in names),
                    "end_header",
                ]
                out.write(("\n".join(head) + "\n").encode("ascii"))
                out.write(np.ascontiguousarray(data, "<f4").tobytes())
            elif suffix == ".pcd":
                names = ["x", "y", "z"] + (
                    [] if normals is None else ["normal_x", "normal_y", "normal_z"]
                )
                k = len(names)
                head = [
                    "VERSION 0.7",
                    f"FIELDS {' '.join(names)}",
                    f"SIZE {' '.join(['4'] * k)}",
                    f"TYPE {' '.join(['F'] * k)}",
                    f"COUNT {' '.join(['1'] * k)}",
                    f"WIDTH {len(points)}",
                    "HEIGHT 1",
                    "VIEWPOINT 0 0 0 1 0 0 0",
                    f"POINTS {len(points)}",
                    "DATA ascii",
                ]
                out.write(("\n".join(head) + "\n").encode("ascii"))
                np.savetxt(out, data, fmt="%.7g")
            elif suffix == ".npy":
                np.save(out, data)
            elif suffix == ".npz":
                arrays = {"points": points} | ({} if normals is None else {"normals": normals})
                np.savez(out, **arrays)
            else:
                raise InvalidParameterError(f"cannot write a cloud as {suffix!r}")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


# --------------------------------------------------------------------------------------------
# Loading


def load_point_cloud(
    source: object,
    *,
    scale: float | None = None,
    density: float = DEFAULT_DENSITY,
    mass: float | None = None,
    com: Any = None,
    name: str | None = None,
    voxel_resolution: int = 96,
    params: CloudParameters | None = None,
    cog: Any = None,
) -> CloudObject:
    """A :class:`CloudObject` from a point cloud (the module docstring's steps); the mass
    options (``com``, the centre of mass; ``cog``, its deprecated old name) are
    :func:`~drake_grasp.objects.load_object`'s.

    Raises:
        ObjectFileNotFoundError, ObjectLoadError, NonFiniteMeshError, MeshUnitsError,
        PointCloudError, InvalidParameterError.
    """
    com = _com_argument(com, cog, "load_point_cloud")
    params = params or CloudParameters()
    if params.reconstruction in ("poisson", "ball_pivoting"):
        _require_open3d(params.reconstruction)
    points, normals, label = read_point_cloud(source)
    if scale is not None:
        if not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
            raise InvalidParameterError(f"scale must be a finite positive number, got {scale!r}")
        points = points * float(scale)
    points, normals = _check_points(points, normals, label, scale)

    plane = None
    if params.table != "keep":
        plane, on_plane = detect_support_plane(points, params.plane_threshold, params.seed)
        if plane is None and params.table == "remove":
            raise PointCloudError(
                f"{label}: no table plane under the object was found "
                "(table='auto' or 'keep' plans without one)"
            )
        if plane is not None:
            # Noisy table points reach a few thresholds above the plane; the object's lowest
            # part lost with them comes back as the footprint.
            keep = ~on_plane & (points @ plane[:3] - plane[3] > 2.0 * params.plane_threshold)
            if keep.sum() < max(MIN_POINTS, 0.02 * len(points)):
                raise PointCloudError(
                    f"{label} is mostly a table plane ({on_plane.sum()} of {len(points)} points "
                    f"on it, {int(keep.sum())} above it): segment the object or crop the cloud"
                )
            points = points[keep]
            normals = None if normals is None else normals[keep]
    viewpoint = None if params.viewpoint is None else np.asarray(params.viewpoint, float)
    # Work in the table frame T (the plane z = 0, +z up) when there is a table; the mesh goes
    # back to the cloud's frame O at the end.
    X_TO = table_frame(plane) if plane is not None else np.eye(4)
    R, t = X_TO[:3, :3], X_TO[:3, 3]
    floor = plane is not None
    points_T = points @ R.T + t
    viewpoint_T = None if viewpoint is None else R @ viewpoint + t
    spacing = _spacing(points_T)
    extent = float(np.ptp(points_T, axis=0).max())
    pitch = params.pitch or max(2.0 * spacing, extent / 90.0, 0.0015)
    shell_solid = _points_solid(points_T, floor, pitch)
    given_normals = normals is not None
    if normals is None:
        normals_T, _ = estimate_normals(points_T, params.normal_neighbours, viewpoint_T)
    else:
        normals_T = _unit(normals, label) @ R.T
    # Flatness over a wider neighbourhood (over k points the sensor noise dominates), also
    # with given normals: an edge or a corner is no place for a fingertip on a cloud.
    flatness = estimate_normals(points_T, 3 * params.normal_neighbours)[1]
    view = params.view
    if view == "auto":
        # On a table the space under the object is filled anyway: ask whether the object was
        # seen from all around instead.
        closed = _seen_all_around(normals_T) if floor else shell_solid.encloses
        view = "partial" if viewpoint is not None or not closed else "full"
    if viewpoint_T is None and view == "partial":
        viewpoint_T = _estimated_viewpoint(points_T, normals_T, extent)
        if not given_normals:
            normals_T = _orient_towards(points_T, normals_T, viewpoint_T)
    if view == "full" and not given_normals:
        normals_T = shell_solid.orient_outward(points_T, normals_T)
    # Rougher than twice the cloud's typical (noise-floor) roughness, or than 0.5: an edge, a
    # corner, a thin rim.
    roughness = 1.0 - flatness
    reliable = roughness <= min(0.5, max(0.02, 2.0 * float(np.median(roughness))))
    if view == "partial":
        to_camera = viewpoint_T - points_T
        to_camera /= np.linalg.norm(to_camera, axis=1, keepdims=True)
        facing = np.einsum("ij,ij->i", normals_T, to_camera)
        reliable &= facing >= math.cos(math.radians(params.grazing_angle_deg))

    notes = [
        f"point cloud: {len(points)} object points, {view} view, reconstructed by "
        f"{params.reconstruction}"
    ]
    if floor:
        notes.append(
            "a table plane was detected and removed; the space under the object down "
            "to it is assumed filled"
        )
    symmetry_T = None
    method = params.reconstruction
    if view == "partial":
        centre = chosen = None
        if params.completion == "symmetric":
            centre = completion_centre(points_T, normals_T, reliable, floor)
            chosen = completion_map(
                points_T, normals_T, viewpoint_T, floor, reliable, pitch, centre
            )
            notes.append(_map_note(chosen, centre))
        shape_points, shape_normals, symmetry_T = complete_partial_view(
            points_T,
            normals_T,
            viewpoint_T,
            floor,
            params.completion,
            reliable,
            pitch,
            centre,
            params.assumed_inset,
            chosen,
        )
        if params.completion == "convex_hull":
            method = "convex_hull"
        notes.append(
            f"partial view: the unseen back is a {params.completion} completion; mass and CoG "
            "are estimates (uncertain); contacts on observed surface first"
            + (
                ", then on the completion (marked assumed)"
                if params.contacts == "observed_first"
                else " only"
            )
            + (
                f"; friction cones narrowed by {params.normal_error_deg:g} deg for the "
                "normals' error"
                if params.normal_error_deg > 0
                else ""
            )
        )
    else:
        shape_points, shape_normals = points_T, normals_T
    # The band between a view and its completion, at grazing angles and unseen, is up to
    # about a quarter of the object wide: let the reconstruction bridge that.
    gap = 0.25 * extent if view == "partial" else 0.0
    mesh_T = reconstruct_surface(
        shape_points, shape_normals, method, pitch, floor=floor, max_gap=gap
    )
    mesh = mesh_T.apply_transform(np.linalg.inv(X_TO))
    normals = normals_T @ R
    obj = load_object(
        mesh,
        density=density,
        mass=mass,
        com=com,
        name=name or _default_name(source),
        voxel_resolution=voxel_resolution,
    )
    fields_of = {f.name: getattr(obj, f.name) for f in fields(GraspObject)}
    fields_of["notes"] = tuple(notes) + tuple(obj.notes)
    fields_of["source"] = str(source) if isinstance(source, str | Path) else None
    assumed = _assumed_faces(obj.mesh, points, normals, 2.0 * pitch)
    if viewpoint_T is not None:
        viewpoint = R.T @ (viewpoint_T - t)
    if view == "partial":
        fields_of["occupancy"] = _with_unseen_volume(
            # The object may reach unseen_margin beyond the symmetry's copy, which is the
            # inset farther out than the completed mesh.
            obj.occupancy,
            points,
            viewpoint,
            params.unseen_margin + (params.assumed_inset if symmetry_T is not None else 0.0),
        )
        fields_of["mass_method"] = f"{obj.mass_method} of the {params.completion}-completed view"
        fields_of["normal_error_deg"] = float(params.normal_error_deg)
    symmetry = None
    if symmetry_T is not None:  # X_OO = X_OT X_TT X_TO
        symmetry = np.linalg.inv(X_TO) @ symmetry_T @ X_TO
    return CloudObject(
        **fields_of,
        points=points,
        normals=normals,
        reliable=reliable,
        view=view,
        reconstruction=method,
        support_plane=plane,
        viewpoint=viewpoint,
        assumed_faces=assumed,
        mass_uncertain=view == "partial",
        completion=params.completion if view == "partial" else "",
        symmetry=symmetry,
        contacts=params.contacts,
        assumed_inset=params.assumed_inset if symmetry is not None else 0.0,
    )


def _default_name(source: object) -> str:
    return Path(source).stem if isinstance(source, str | Path) else "cloud"


def _check_points(
    points: np.ndarray, normals: np.ndarray | None, label: str, scale: float | None
) -> tuple[np.ndarray, np.ndarray | None]:
    if points.ndim != 2 or points.shape[1] != 3:
        raise ObjectLoadError(f"{label}: points must be N x 3, got shape {points.shape}")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise NonFiniteMeshError(
            f"{label} has {int(bad.sum())} points with NaN or infinite coordinates (first at "
            f"index {int(np.flatnonzero(bad)[0])}): drop them (e.g. a depth camera's missing "
            "pixels) before planning"
        )
    unique = len(np.unique(np.round(points, 9), axis=0))
    if unique < MIN_POINTS:
        raise PointCloudError(
            f"{label} has only {unique} distinct points: a cloud needs at "
            f"least {MIN_POINTS} on the object to be planned on"
        )
    _check_units(points, label, scale)
    if normals is not None:
        if normals.shape != points.shape:
            raise ObjectLoadError(f"{label}: normals must be {points.shape}, got {normals.shape}")
        if not np.isfinite(normals).all():
            raise NonFiniteMeshError(
                f"{label} has NaN or infinite normals: drop them or leave "
                "the normals out (they are then estimated)"
            )
    return points, normals


def _unit(normals: np.ndarray, label: str) -> np.ndarray:
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    if (length < 1e-9).any():
        raise ObjectLoadError(
            f"{label} has {int((length < 1e-9).sum())} zero-length normals: "
            "leave the normals out (they are then estimated)"
        )
    return normals / length


def _spacing(points: np.ndarray) -> float:
    """The median distance of a point to its nearest neighbour."""
    sample = points[np.linspace(0, len(points) - 1, min(len(points), 4000)).astype(int)]
    distance, _ = cKDTree(points).query(sample, k=2)
    return float(np.median(distance[:, 1]))


def _require_open3d(method: str) -> Any:
    try:
        import open3d
    except ImportError as exc:
        raise InvalidParameterError(
            f"reconstruction={method!r} needs Open3D: pip install 'drake_grasp[pointcloud]' "
            "(or use the default 'surface_nets')"
        ) from exc
    return open3d


# --------------------------------------------------------------------------------------------
# The table


def detect_support_plane(
    points: np.ndarray, threshold: float = 0.003, seed: int = 0, iterations: int = 300
) -> tuple[np.ndarray | None, np.ndarray]:
    """RANSAC for a table under the object: the plane (n, d), n . p = d, with the most inliers
    (within ``threshold``) among planes that have at least 5 % of the points, at most 1 % of
    the others more than 2 thresholds below them, and at least a fifth of their inliers
    outside the object's footprint (the projected convex hull of the points above it, grown by
    5 mm), so the object's own flat face is not a table [ours]. Returns (plane or None,
    inlier mask); n points to the object."""
    rng = np.random.default_rng(seed)
    n = len(points)
    best: tuple[int, np.ndarray, np.ndarray] | None = None
    tried: list[np.ndarray] = []
    for _ in range(iterations):
        a, b, c = points[rng.choice(n, 3, replace=False)]
        normal = np.cross(b - a, c - a)
        length = np.linalg.norm(normal)
        if length < 1e-12:
            continue
        normal /= length
        distance = points @ normal - normal @ a
        inliers = np.abs(distance) <= threshold
        count = int(inliers.sum())
        if count < 0.05 * n or (best is not None and count <= best[0]):
            continue
        if any(
            abs(abs(t[:3] @ normal) - 1) < 1e-3 and abs(abs(t[3]) - abs(normal @ a)) < threshold
            for t in tried
        ):
            continue
        plane = _refit(points[inliers], normal)
        distance = points @ plane[:3] - plane[3]
        inliers = np.abs(distance) <= threshold
        rest = ~inliers
        if rest.sum() and np.mean(distance[rest] > 0) < 0.5:
            plane, distance = -plane, -distance
        tried.append(plane)
        # Sensor noise puts some table points just below the plane: only count those deeper.
        if rest.sum() and np.mean(distance[rest] < -2.0 * threshold) > 0.01:
            continue
        above = distance > 2.0 * threshold
        if above.sum() >= 3 and not _reaches_beyond(points, plane, inliers, above):
            continue
        best = (int(inliers.sum()), plane, inliers)
    if best is None:
        return None, np.zeros(n, bool)
    return best[1], best[2]


def _refit(points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    fitted = vt[2] if vt[2] @ normal >= 0 else -vt[2]
    return np.r_[fitted, fitted @ centre]


def _reaches_beyond(
    points: np.ndarray, plane: np.ndarray, inliers: np.ndarray, above: np.ndarray
) -> bool:
    """Whether a fifth of the plane's inliers lie outside the footprint of the points
    ``above`` it (their projection's convex hull grown by 5 mm; noisy table points just above
    the threshold are left out of ``above``)."""
    R = table_frame(plane)[:3, :3]
    flat_in = (points[inliers] @ R.T)[:, :2]
    flat_out = (points[above] @ R.T)[:, :2]
    try:
        hull = ConvexHull(flat_out)
    except Exception:  # collinear: the object is a line, anything reaches beyond it
        return True
    outside = np.any(flat_in @ hull.equations[:, :2].T + hull.equations[:, 2] > 0.005, axis=1)
    return bool(outside.mean() >= 0.2)


def table_frame(plane: np.ndarray) -> np.ndarray:
    """X_WO (4x4) of a world whose z axis is the plane's normal and whose z = 0 is the plane
    (n . p_O = d); the rotation turns n onto +z by the shortest rotation."""
    n = np.asarray(plane[:3], float) / np.linalg.norm(plane[:3])
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(n, z)
    s, c = np.linalg.norm(axis), float(n @ z)
    if s < 1e-12:
        R = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / s
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + s * K + (1 - c) * K @ K
    X = np.eye(4)
    X[:3, :3] = R
    X[2, 3] = -float(plane[3])
    return X


def footprint_points(points: np.ndarray, pitch: float) -> np.ndarray:
    """Points on the table z = 0 filling the object's footprint (table frame): the points
    projected onto it, rasterized at ``pitch``, closed over 3 pixels and filled in 2-D [ours];
    the part an object stands on is never seen, so this flat bottom is assumed."""
    flat = points[:, :2]
    origin = flat.min(axis=0) - 5 * pitch
    index = np.floor((flat - origin) / pitch).astype(int)
    mask = np.zeros(index.max(axis=0) + 6, bool)
    mask[index[:, 0], index[:, 1]] = True
    mask = ndimage.binary_fill_holes(ndimage.binary_closing(mask, iterations=3))
    cells = origin + (np.argwhere(mask) + 0.5) * pitch
    return np.column_stack([cells, np.zeros(len(cells))])


# --------------------------------------------------------------------------------------------
# Normals and the views


def estimate_normals(
    points: np.ndarray, k: int = 20, viewpoint: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """PCA normals over the ``k`` nearest points, oriented towards ``viewpoint`` (else away
    from the centroid), and a flatness in [0, 1] per point (1 - 3 lambda_min / sum lambda:
    1 on a plane, 0 for an isotropic blob)."""
    k = min(k, len(points))
    _, index = cKDTree(points).query(points, k=k)
    neighbours = points[index]
    centred = neighbours - neighbours.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred) / k
    values, vectors = np.linalg.eigh(cov)
    normals = vectors[:, :, 0]
    flatness = 1.0 - 3.0 * values[:, 0] / np.maximum(values.sum(axis=1), 1e-300)
    if viewpoint is not None:
        normals = _orient_towards(points, normals, viewpoint)
    else:
        away = points - points.mean(axis=0)
        normals = np.where((np.einsum("ij,ij->i", normals, away) < 0)[:, None], -normals, normals)
    return normals, flatness


def _orient_towards(points: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray) -> np.ndarray:
    flip = np.einsum("ij,ij->i", normals, viewpoint - points) < 0
    return np.where(flip[:, None], -normals, normals)


def _estimated_viewpoint(points: np.ndarray, normals: np.ndarray, extent: float) -> np.ndarray:
    """A single view's camera, far along the mean normal (a view's normals face it)."""
    direction = normals.mean(axis=0)
    direction /= max(np.linalg.norm(direction), 1e-12)
    return points.mean(axis=0) + 10.0 * extent * direction


@dataclass(frozen=True)
class _PointSolid:
    """The points' voxel shell (with the footprint) and its fill: ``encloses`` when the fill
    has an interior, i.e. the cloud is closed."""

    origin: np.ndarray
    pitch: float
    solid: np.ndarray
    encloses: bool

    def orient_outward(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Flip normals that point into the filled volume (checked 2 voxels either side)."""
        if not self.encloses:
            return normals
        step = 2.0 * self.pitch
        ahead = _lookup(self.solid, self.origin, self.pitch, points + step * normals)
        behind = _lookup(self.solid, self.origin, self.pitch, points - step * normals)
        flip = ahead & ~behind
        return np.where(flip[:, None], -normals, normals)


def _lookup(grid: np.ndarray, origin: np.ndarray, pitch: float, points: np.ndarray) -> np.ndarray:
    index = np.floor((points - origin) / pitch).astype(int)
    inside = np.all((index >= 0) & (index < grid.shape), axis=1)
    out = np.zeros(len(points), bool)
    i = index[inside]
    out[inside] = grid[i[:, 0], i[:, 1], i[:, 2]]
    return out


def _seen_all_around(normals: np.ndarray, bins: int = 12, needed: int = 10) -> bool:
    """Whether the points' outward normals (table frame) face all around: of the normals
    with a horizontal component above 0.5, their azimuths fill at least ``needed`` of ``bins``
    equal sectors (each with 0.2 % of them). One view sees about half the sectors [ours]."""
    horizontal = normals[np.linalg.norm(normals[:, :2], axis=1) > 0.5]
    if len(horizontal) < 20:
        return False
    sector = (
        np.floor(
            (np.arctan2(horizontal[:, 1], horizontal[:, 0]) + math.pi) / (2 * math.pi) * bins
        ).astype(int)
        % bins
    )
    counts = np.bincount(sector, minlength=bins)
    return int((counts >= 0.002 * len(horizontal)).sum()) >= needed


def _points_solid(points: np.ndarray, floor: bool, pitch: float) -> _PointSolid:
    """The voxel shell of the points (table frame), with the columns under it down to z = 0
    when on a table, filled (module docstring, step 4)."""
    origin, shell = _voxel_shell(points, pitch, floor)
    solid, encloses = _fill(shell)
    return _PointSolid(origin, pitch, solid, encloses)


def _voxel_shell(
    points: np.ndarray, pitch: float, floor: bool, margin: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """A voxel grid (origin, cells of side ``pitch``) marking the cells that hold a point and,
    with a ``floor`` (the table z = 0), every cell below a marked one down to the table: the
    object stands there, and the space under it is never seen [ours]."""
    lower = points.min(axis=0)
    if floor:
        lower[2] = 0.0
    origin = lower - margin * pitch
    index = np.floor((points - origin) / pitch).astype(int)
    shape = index.max(axis=0) + margin + 1
    shell = np.zeros(shape, bool)
    shell[index[:, 0], index[:, 1], index[:, 2]] = True
    if floor:
        table = int(np.floor(-origin[2] / pitch))
        has = shell.any(axis=2)
        lowest = np.argmax(shell, axis=2)
        k = np.arange(shape[2])[None, None, :]
        shell |= has[:, :, None] & (k >= table) & (k <= lowest[:, :, None])
    return origin, shell


def _fill(shell: np.ndarray, thickenings: tuple[int, ...] = (1, 2, 3)) -> tuple[np.ndarray, bool]:
    """The shell filled, and whether it enclosed anything: gaps between the points up to about
    6 voxels close when the shell is thickened by up to 3 (and thinned back); a view's open
    back is much wider than that. A partial view's completion is filled with larger
    ``thickenings``: the band between the view and its copy, grazing and unseen, is wider."""
    for thickening in thickenings:
        thick = ndimage.binary_dilation(shell, iterations=thickening)
        filled = ndimage.binary_fill_holes(thick)
        if (filled & ~thick).sum() >= 0.05 * thick.sum():
            return ndimage.binary_erosion(filled, iterations=thickening) | shell, True
    return shell, False


def complete_partial_view(
    points: np.ndarray,
    normals: np.ndarray,
    viewpoint: np.ndarray,
    floor: bool,
    method: str = "symmetric",
    reliable: np.ndarray | None = None,
    pitch: float | None = None,
    centre: CompletionCentre | None = None,
    inset: float = 0.0,
    symmetry: CompletionMap | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """A partial view's completed shape as points and normals, and the completion's map X
    (4x4, an involution; None for "convex_hull") taking each observed point to its assumed
    copy (module docstring, step 6) [ours]:

    * "symmetric": the map of :func:`completion_map` (``symmetry``, when already found): a
      half turn about the vertical axis through the estimated centre on a table (z = 0, z
      up), or the reflection about the vertical plane through a lying axis of revolution
      when the view contradicts that less; without a table the point reflection through the
      centre;
    * "mirror": the reflection about the plane through the farthest observed point (the 99.5th
      percentile of depth), perpendicular to the (horizontal, on a table) view direction;
    * "convex_hull": the observed points alone (the hull closes the back).

    With a voxel ``pitch`` the copies the view contradicts or repeats are left out
    (:func:`_not_contradicted`, within two voxels). ``centre``: the symmetric completion's
    centre when already found (else :func:`completion_centre`). ``inset`` (m): the copies
    kept are then moved that far inwards along their normals (``CloudParameters``'
    ``assumed_inset``); the map X stays the symmetry itself.
    """
    if method not in _COMPLETIONS:
        raise InvalidParameterError(f"completion must be one of {_COMPLETIONS}, got {method!r}")
    if method == "convex_hull":
        return points, normals, None
    direction = points.mean(axis=0) - viewpoint
    if floor:
        direction[2] = 0.0
    direction /= max(np.linalg.norm(direction), 1e-12)
    X = np.eye(4)
    if method == "mirror":
        depth = points @ direction
        far = float(np.percentile(depth, 99.5))
        X[:3, :3] -= 2.0 * np.outer(direction, direction)
        X[:3, 3] = 2.0 * far * direction
    else:
        chosen = symmetry or completion_map(
            points, normals, viewpoint, floor, reliable, pitch, centre
        )
        X = chosen.X
    R, t = X[:3, :3], X[:3, 3]
    copies, copy_normals = points @ R.T + t, normals @ R.T
    if pitch is not None:
        keep = _not_contradicted(copies, points, viewpoint, 2.0 * pitch)
        copies, copy_normals = copies[keep], copy_normals[keep]
    # The view checks the symmetry's copies (above) where it saw them; the inset is where
    # contacts go, so it comes after.
    copies = copies - inset * copy_normals
    return np.concatenate([points, copies]), np.concatenate([normals, copy_normals]), X


def _reliable_or_all(reliable: np.ndarray | None, count: int) -> np.ndarray:
    """(count,) the reliable points' mask, or every point when fewer than 10 are reliable."""
    keep = np.ones(count, bool) if reliable is None else np.asarray(reliable, bool)
    return keep if keep.sum() >= 10 else np.ones(count, bool)


@dataclass(frozen=True)
class RevolutionAxis:
    """The line that the normal lines of a surface of revolution meet (:func:`rotation_axis`).

    Attributes:
        direction: (3,) unit direction of the axis.
        point: (3,) the axis's point nearest the origin.
        rms: RMS distance (m) of the normal lines from the axis (0 for a surface of
            revolution about it).
    """

    direction: np.ndarray
    point: np.ndarray
    rms: float

    def tilt_deg(self) -> float:
        """The axis's angle from the vertical (z), 0 to 90 degrees."""
        return math.degrees(math.acos(min(1.0, abs(float(self.direction[2])))))


def rotation_axis(points: np.ndarray, normals: np.ndarray) -> RevolutionAxis:
    """The axis of the surface of revolution nearest the oriented points (Pottmann and
    Randrup 1998, "Rotational and helical surface approximation for reverse engineering"):
    every normal line of a surface of revolution meets its axis. In Plucker coordinates a
    normal line is (u, p x u) and the axis (a, a_bar); they meet when u . a_bar + (p x u) . a
    = 0, linear in (a, a_bar), so the axis minimises the sum of those squares with |a| = 1
    (a_bar eliminated in closed form, then the smallest eigenvector). Exact for a can, a
    bottle, a pear, a cup, at any tilt; a box's or a ball's normals give a poor or an
    arbitrary axis (``rms`` says how poor)."""
    u = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    moments = np.cross(points, u)
    Z = np.hstack([moments, u])  # the coefficients of (a, a_bar)
    M = Z.T @ Z
    Maa, Mab, Mbb = M[:3, :3], M[:3, 3:], M[3:, 3:]
    Mbb_inv = np.linalg.pinv(Mbb)  # singular only when every normal is parallel
    _, vectors = np.linalg.eigh(Maa - Mab @ Mbb_inv @ Mab.T)
    a = vectors[:, 0]
    a_bar = -Mbb_inv @ Mab.T @ a
    a_bar -= (a_bar @ a) * a  # a line's moment is perpendicular to its direction
    point = np.cross(a, a_bar)
    across = np.cross(u, a)
    norm = np.linalg.norm(across, axis=1)
    offset = points - point
    # A normal line parallel to the axis is as far from it as its point.
    parallel = np.linalg.norm(offset - np.outer(offset @ a, a), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        skew = np.abs(np.einsum("ij,ij->i", offset, across)) / norm
    distance = np.where(norm > 1e-6, skew, parallel)
    return RevolutionAxis(a, point, float(np.sqrt(np.mean(distance**2))))


@dataclass(frozen=True)
class CompletionMap:
    """The symmetry a partial view is completed by (:func:`completion_map`).

    Attributes:
        X: (4, 4) the map, an involution taking each observed point to its assumed copy.
        kind: "half_turn" (about the vertical axis through the centre, on a table),
            "axis_plane" (the reflection about the vertical plane through a lying axis of
            revolution, on a table) or "point" (the point reflection through the centre, no
            table).
        contradicted: when the half turn and the axis plane were compared, per map (by
            kind) the fraction of its new copies that the view contradicts
            (:func:`view_contradiction`); empty otherwise.
        axis: the fitted axis of revolution, when one was tried.
    """

    X: np.ndarray
    kind: str
    contradicted: dict[str, float]
    axis: RevolutionAxis | None = None


#: An axis of revolution more than this far from the vertical is lying (the vertical plane
#: through it is defined); a standing one's vertical plane is not, and its half turn is exact.
LYING_AXIS_DEG = 45.0


def completion_map(
    points: np.ndarray,
    normals: np.ndarray,
    viewpoint: np.ndarray,
    floor: bool,
    reliable: np.ndarray | None = None,
    pitch: float | None = None,
    centre: CompletionCentre | None = None,
) -> CompletionMap:
    """The symmetric completion's map (module docstring, step 6) [ours]:

    * without a table, the point reflection through the centre (:func:`completion_centre`);
    * on a table (z = 0, z up), the half turn about the vertical axis through the centre:
      exact for a ball, a box (the centre is then a fitted sphere's or a prism top's, and
      the half turn is kept) and for a standing can or bottle;
    * when the centre is the normals' meeting point (neither a ball nor a prism), the
      reflection about the vertical plane through the axis of revolution fitted to the
      reliable normals (:func:`rotation_axis`) is tried too when that axis is lying (more
      than :data:`LYING_AXIS_DEG` from vertical), and taken when the view contradicts its
      copies less (:func:`view_contradiction`). Why: a lying solid of revolution (a pear, a
      cup or a bottle on its side) is symmetric about every plane through its axis, but a
      half turn about a vertical line swaps its two ends, which differ (a pear's big and
      small end, a cup's rim and base), and needs the centre's position along the axis,
      which one view fixes poorly. The choice reads only the view (what the camera saw and
      saw through), as Bohg et al. 2011 ("Mind the gap") choose a symmetry plane."""
    found = centre or completion_centre(points, normals, reliable, floor)
    c = found.centre
    if not floor:
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = -np.eye(3), 2.0 * c
        return CompletionMap(X, "point", {})
    turn = np.eye(4)
    turn[:3, :3] = np.diag([-1.0, -1.0, 1.0])
    turn[:2, 3] = 2.0 * c[:2]
    if found.method != "normals":
        return CompletionMap(turn, "half_turn", {})
    keep = _reliable_or_all(reliable, len(points))
    axis = rotation_axis(points[keep], normals[keep])
    if axis.tilt_deg() <= LYING_AXIS_DEG:
        return CompletionMap(turn, "half_turn", {}, axis)
    tolerance = 2.0 * (pitch if pitch is not None else 0.0015)
    tried = {"half_turn": view_contradiction(turn, points, viewpoint, tolerance)}
    across = np.array([-axis.direction[1], axis.direction[0], 0.0])
    across /= np.linalg.norm(across)
    plane = np.eye(4)
    plane[:3, :3] -= 2.0 * np.outer(across, across)
    plane[:3, 3] = 2.0 * (across @ axis.point) * across
    tried["axis_plane"] = view_contradiction(plane, points, viewpoint, tolerance)
    if tried["axis_plane"] < tried["half_turn"]:
        return CompletionMap(plane, "axis_plane", tried, axis)
    return CompletionMap(turn, "half_turn", tried, axis)


def view_contradiction(
    X: np.ndarray, points: np.ndarray, viewpoint: np.ndarray, tolerance: float
) -> float:
    """The fraction of a map's new copies of the observed points (those not within
    ``tolerance`` of an observed point) that the view contradicts [ours]: outside what the
    camera saw of the object (no observed point near its ray: the camera saw past the object
    there, to the table or beyond), or in front of the observed surface along its ray. A true
    symmetry's copies lie behind the observed surface, inside its outline; 1.0 when a map
    makes no new copy (it completes nothing)."""
    repeats, outside, in_front = _copy_status(
        points @ X[:3, :3].T + X[:3, 3], points, viewpoint, tolerance
    )
    if repeats.all():
        return 1.0
    return float((outside | in_front)[~repeats].mean())


def _copy_status(
    copies: np.ndarray, points: np.ndarray, viewpoint: np.ndarray, tolerance: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M,) masks of the completion's copy points: ``repeats`` (an observed point lies within
    ``tolerance``: the surface was seen there), ``outside`` (no observed point near its ray:
    outside the object as the camera saw it) and ``in_front`` (more than ``tolerance`` in
    front of the observed point nearest its ray: the camera saw through it)."""
    near, _ = cKDTree(points).query(copies, k=1, distance_upper_bound=tolerance)
    seen_depth = _depth_along_rays(copies, points, viewpoint)
    depth = np.linalg.norm(copies - viewpoint, axis=1)
    outside = ~np.isfinite(seen_depth)
    return np.isfinite(near), outside, ~outside & (depth < seen_depth - tolerance)


def _not_contradicted(
    copies: np.ndarray, points: np.ndarray, viewpoint: np.ndarray, tolerance: float
) -> np.ndarray:
    """(M,) False for the completion's copy points that the view contradicts or repeats: an
    observed point lies within ``tolerance`` (the surface was seen there), or the camera saw
    through where the copy would be (the copy lies more than ``tolerance`` in front of the
    observed point nearest its ray) [ours]: what was observed overrides what is assumed."""
    repeats, _, in_front = _copy_status(copies, points, viewpoint, tolerance)
    return ~repeats & ~in_front


def _depth_along_rays(queries: np.ndarray, points: np.ndarray, viewpoint: np.ndarray) -> np.ndarray:
    """(M,) the distance from the viewpoint of the observed point whose ray is nearest each
    query's ray, within 2.5 times the rays' wider (90th-percentile) angular spacing; inf
    where none is (outside what the camera saw)."""
    rays = points - viewpoint
    depth = np.linalg.norm(rays, axis=1)
    rays /= depth[:, None]
    tree = cKDTree(rays)
    # Seen obliquely, the rays crowd together: their 90th-percentile spacing is the gap
    # between them where the camera looks straight on.
    gaps, _ = tree.query(rays[:: max(1, len(rays) // 4000)], k=2)
    tolerance = 2.5 * float(np.percentile(gaps[:, 1], 90))
    to_query = queries - viewpoint
    distance, index = tree.query(
        to_query / np.linalg.norm(to_query, axis=1, keepdims=True),
        k=1,
        distance_upper_bound=tolerance,
    )
    out = np.full(len(queries), np.inf)
    seen = np.isfinite(distance)
    out[seen] = depth[index[seen]]
    return out


@dataclass(frozen=True)
class CompletionCentre:
    """The centre a symmetric completion turns about (:func:`completion_centre`).

    Attributes:
        centre: (3,) the centre (its vertical line is the half turn's axis on a table).
        method: "sphere" (the centre of a sphere fitted to the observed points), "top" (the
            area centroid of a flat top face that covers the object's outline: a prism's) or
            "normals" (:func:`symmetry_centre`, the meeting point of the normals' lines).
        sphere_radius, sphere_rms: the fitted sphere's radius and RMS residual (m).
        top_cover: the flat top face's area over the observed outline's (0 without one).
        noise_floor: the cloud's noise floor (m, :func:`noise_floor`).
    """

    centre: np.ndarray
    method: str
    sphere_radius: float
    sphere_rms: float
    top_cover: float
    noise_floor: float


def _map_note(chosen: CompletionMap, centre: CompletionCentre) -> str:
    """The notes' sentence on a symmetric completion's map."""
    if chosen.kind == "axis_plane":
        tilt = chosen.axis.tilt_deg() if chosen.axis is not None else float("nan")
        return (
            "symmetric completion by the reflection about the vertical plane through the "
            f"lying axis of revolution fitted to the normals ({tilt:.0f} deg from vertical): "
            f"the view contradicts {100 * chosen.contradicted['axis_plane']:.0f} % of its "
            f"copies against {100 * chosen.contradicted['half_turn']:.0f} % of the half turn's"
        )
    return f"symmetric completion about the {_CENTRE_NOTES[centre.method]}"


_CENTRE_NOTES = {
    "sphere": "centre of a sphere fitted to the view",
    "top": "centroid of the flat top face (a prism's)",
    "normals": "meeting point of the observed normals",
}
#: A sphere is taken for the observed surface when its fit's RMS residual is within this many
#: noise floors (module docstring, step 6).
SPHERE_RESIDUAL_FLOORS = 3.5
#: On a table, a fitted sphere's bottom must be within this fraction of its radius of the
#: table (it rests there).
SPHERE_REST_FRACTION = 0.2
#: A flat top face whose area is at least this fraction of the observed outline's (both seen
#: from above) is a prism's top: its cross-section, so on every half-turn axis.
PRISM_TOP_COVER = 0.8


def completion_centre(
    points: np.ndarray,
    normals: np.ndarray,
    reliable: np.ndarray | None = None,
    floor: bool = False,
) -> CompletionCentre:
    """The symmetric completion's centre [ours], the first that applies of:

    1. **a sphere** fitted to the reliable points (:func:`fit_sphere`) that explains them,
       its RMS residual within :data:`SPHERE_RESIDUAL_FLOORS` times the cloud's
       :func:`noise_floor`, and on a table rests on it (its bottom within
       :data:`SPHERE_REST_FRACTION` of its radius from the table): its centre. Why: one
       view sees a ball's cap, whose normals are nearly parallel to the view direction, so
       their lines meet poorly along it (the completion's back lands several mm too far or
       too near), while the points' positions fix the sphere along it too.
    2. on a table (``floor``, z up), **a prism's flat top** (:func:`_top_face`): a flat face
       at the top, seen whole from any camera above it, covering at least
       :data:`PRISM_TOP_COVER` of the observed outline seen from above (a box, a brick, a
       flat-topped can): a prism's top is its cross-section, so a half turn that maps the
       prism onto itself maps the top onto itself and its axis passes through the top's area
       centroid. Why: a box's sides are seen obliquely and in part (their lower edge lost
       with the table, the grazing side dropped), which moves their normals' meeting point
       by a few mm; the top's outline is seen to its edges.
    3. else the normals' meeting point (:func:`symmetry_centre`; a can with a rim, a
       bottle)."""
    keep = _reliable_or_all(reliable, len(points))
    floor_noise = noise_floor(points)
    centre, radius, rms = fit_sphere(points[keep])
    facts = {"sphere_radius": radius, "sphere_rms": rms, "noise_floor": floor_noise}
    # On a table a ball rests on it: the sphere's bottom is at the table, or below it by a
    # little for a ball flattened where it stands (an apple); a sphere reaching far below
    # the table (fitted to a cup's or a can's cap) or floating above it is not the object.
    rests = not floor or abs(centre[2] - radius) <= SPHERE_REST_FRACTION * radius
    if rms <= SPHERE_RESIDUAL_FLOORS * floor_noise and rests:
        return CompletionCentre(centre, "sphere", top_cover=0.0, **facts)
    top = _top_face(points, normals, keep, floor_noise) if floor else None
    cover = 0.0
    if top is not None:
        top_centre, top_area = _area_centroid(points[top, :2])
        cover = top_area / _area_centroid(points[:, :2])[1]
        if cover >= PRISM_TOP_COVER:
            middle = symmetry_centre(points, normals, reliable)
            return CompletionCentre(
                np.append(top_centre, middle[2]), "top", top_cover=cover, **facts
            )
    return CompletionCentre(
        symmetry_centre(points, normals, reliable), "normals", top_cover=cover, **facts
    )


def _top_face(
    points: np.ndarray, normals: np.ndarray, reliable: np.ndarray, noise: float
) -> np.ndarray | None:
    """(N,) the points of the flat face at the top (z up), or None without one (fewer than
    20 reliable upward points): the level of the highest reliable points whose normal is
    within 15 degrees of up (the 99th percentile of their height, less three noise floors
    and 2 mm), then every point within that band of the level with a normal within 30
    degrees of up (the face's rim points too, whose normals are rough, so that its outline
    reaches its edges)."""
    up = reliable & (normals[:, 2] > math.cos(math.radians(15)))
    if up.sum() < 20:
        return None
    band = 3.0 * noise + 0.002
    high = up & (points[:, 2] >= np.percentile(points[up, 2], 99) - band)
    level = float(np.median(points[high, 2]))
    top = (normals[:, 2] > math.cos(math.radians(30))) & (np.abs(points[:, 2] - level) < band)
    return top if top.sum() >= 20 else None


def _area_centroid(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """The area centroid (2,) and area of the convex hull of 2-D points (its area, not its
    points': a perspective view samples the near side more densely)."""
    hull = xy[ConvexHull(xy).vertices]
    x, y = hull[:, 0], hull[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = 0.5 * float(cross.sum())
    centroid = np.array([((x + x1) * cross).sum(), ((y + y1) * cross).sum()]) / (6.0 * area)
    return centroid, abs(area)


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The sphere nearest the points: centre (3,), radius and RMS distance (m). Algebraic
    least squares (|p|^2 = 2 p . c + r^2 - |c|^2, linear in c), then the geometric distance
    | |p - c| - r | minimised with a soft-L1 loss at 2 mm (a few outliers, a stem, do not pull
    it)."""
    from scipy.optimize import least_squares

    A = np.column_stack([2.0 * points, np.ones(len(points))])
    x, *_ = np.linalg.lstsq(A, (points**2).sum(axis=1), rcond=None)
    start = np.append(x[:3], math.sqrt(max(x[3] + x[:3] @ x[:3], 1e-12)))

    def residuals(q: np.ndarray) -> np.ndarray:
        return np.linalg.norm(points - q[:3], axis=1) - q[3]

    q = least_squares(residuals, start, loss="soft_l1", f_scale=0.002).x
    return q[:3], float(abs(q[3])), float(np.sqrt(np.mean(residuals(q) ** 2)))


def noise_floor(points: np.ndarray, k: int = 20) -> float:
    """The cloud's noise floor (m): the median RMS distance of a point's ``k`` nearest
    neighbours from their PCA plane (the sensor's depth noise seen along the normal, where the
    surface is smooth)."""
    k = min(k, len(points))
    _, index = cKDTree(points).query(points, k=k)
    centred = points[index] - points[index].mean(axis=1, keepdims=True)
    smallest = np.linalg.eigvalsh(np.einsum("nki,nkj->nij", centred, centred) / k)[:, 0]
    return float(math.sqrt(max(float(np.median(smallest)), 0.0)))


def symmetry_centre(
    points: np.ndarray,
    normals: np.ndarray,
    reliable: np.ndarray | None = None,
    degenerate: float = 0.05,
) -> np.ndarray:
    """The point nearest, in least squares, to the lines along the (reliable) normals [ours]:
    the centre of a sphere, a point on the axis of a cylinder or a solid of revolution (lying
    or standing), the centre of a box when three of its sides are seen (each side's lines pass
    through its middle). Along a direction the lines do not constrain (their normal matrix's
    eigenvalue below ``degenerate`` times the largest: a cylinder's axis, one flat side seen),
    the centre is the middle of the points' extent along it."""
    keep = _reliable_or_all(reliable, len(points))
    p = points[keep]
    u = normals[keep] / np.maximum(np.linalg.norm(normals[keep], axis=1, keepdims=True), 1e-12)
    projector = np.eye(3)[None] - u[:, :, None] * u[:, None, :]
    A = projector.sum(axis=0)
    b = np.einsum("nij,nj->i", projector, p)
    values, vectors = np.linalg.eigh(A)
    centre = np.zeros(3)
    for value, vector in zip(values, vectors.T, strict=True):
        if value >= degenerate * values[-1]:
            centre += vector * (vector @ b / value)
        else:
            span = p @ vector
            centre += vector * 0.5 * (span.min() + span.max())
    return centre


def _assumed_faces(
    mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray, tolerance: float
) -> np.ndarray:
    """Faces whose centroid is farther than ``tolerance`` from every observed point, or whose
    normal disagrees (> 45 degrees) with the nearest point's."""
    distance, index = cKDTree(points).query(mesh.triangles_center, k=1)
    agree = np.einsum("ij,ij->i", mesh.face_normals, normals[index]) >= math.cos(math.pi / 4)
    return (distance > tolerance) | ~agree


def _with_unseen_volume(
    occupancy: Occupancy, points: np.ndarray, viewpoint: np.ndarray, margin: float
) -> Occupancy:
    """The occupancy grid with the unseen volume marked solid (and core): every voxel within
    ``margin`` of the completed shape that lies behind the observed surface as seen from the
    viewpoint (more than 1.5 voxels farther along its ray than the observed point nearest that
    ray, within 2.5 times the rays' wider angular spacing): the object may be up to that much
    larger than its completion where the camera did not see it, and the palm test keeps out
    [ours]. Voxels are tested against the rays, not rays marched through voxels, so the
    pixels' spreading apart behind the object leaves no holes."""
    solid = occupancy.solid.copy()
    voxels = math.ceil(margin / occupancy.pitch - 1e-9)
    if voxels <= 0:
        return occupancy
    near = ndimage.binary_dilation(occupancy.solid, iterations=voxels) & ~occupancy.solid
    # The grid's outer layer stays empty (Occupancy.contains reads clipped points there).
    near[[0, -1], :, :] = near[:, [0, -1], :] = near[:, :, [0, -1]] = False
    cells = np.argwhere(near)
    if not len(cells):
        return occupancy
    seen_depth = _depth_along_rays(occupancy.origin + occupancy.pitch * cells, points, viewpoint)
    cell_depth = np.linalg.norm(occupancy.origin + occupancy.pitch * cells - viewpoint, axis=1)
    behind = np.isfinite(seen_depth) & (cell_depth > seen_depth + 1.5 * occupancy.pitch)
    unseen = np.zeros_like(solid)
    unseen[tuple(cells[behind].T)] = True
    return replace(occupancy, solid=solid | unseen, core=occupancy.core | unseen)


# --------------------------------------------------------------------------------------------
# Reconstruction


def reconstruct_surface(
    points: np.ndarray,
    normals: np.ndarray,
    method: str = "surface_nets",
    pitch: float | None = None,
    floor: bool = False,
    max_gap: float = 0.0,
) -> trimesh.Trimesh:
    """A closed surface through oriented points (module docstring, step 5). With ``floor``
    the points stand on the table z = 0: the space under them down to it is filled and the
    surface kept above it. ``max_gap`` (m): surface nets bridge gaps between the points up to
    about this wide (at least 6 voxels; a partial view's completion leaves a band between the
    view and its copy)."""
    if method not in _METHODS:
        raise InvalidParameterError(f"reconstruction must be one of {_METHODS}, got {method!r}")
    pitch = pitch or max(_spacing(points) * 2.0, float(np.ptp(points, axis=0).max()) / 90.0)
    if method == "surface_nets":
        # A thickening by k voxels bridges gaps up to about 2 k voxels.
        wider = [k for k in (4, 6, 8, 11, 16) if 2 * k * pitch <= 1.5 * max_gap]
        thickenings = (1, 2, 3, *wider)
        mesh = _surface_nets_reconstruction(points, normals, pitch, floor, thickenings)
    else:
        if floor:  # the other methods get the footprint as points, facing down
            cap = footprint_points(points, pitch)
            points = np.concatenate([points, cap])
            normals = np.concatenate([normals, np.tile([0.0, 0.0, -1.0], (len(cap), 1))])
        if method == "convex_hull":
            mesh = trimesh.convex.convex_hull(points)
        else:
            mesh = _open3d_reconstruction(points, normals, method, pitch)
    if floor:
        # Interpolation leaves the flat bottom within a voxel of the table: snap it onto it,
        # so the object rests on the plane and does not reach through it.
        vertices = mesh.vertices.copy()
        vertices[:, 2] = np.maximum(vertices[:, 2], 0.0)
        vertices[vertices[:, 2] < 0.5 * pitch, 2] = 0.0
        mesh = trimesh.Trimesh(vertices, mesh.faces, process=False)
    if len(mesh.faces) == 0:
        raise PointCloudError(
            "the reconstruction produced no surface: the cloud is too sparse "
            "or too thin for the voxel size"
        )
    return mesh


def _surface_nets_reconstruction(
    points: np.ndarray,
    normals: np.ndarray,
    pitch: float,
    floor: bool,
    thickenings: tuple[int, ...] = (1, 2, 3),
) -> trimesh.Trimesh:
    """Hoppe's signed distance (Gaussian-weighted over 8 neighbours) near the points, the sign
    of the points' voxel fill (:func:`_voxel_shell`, :func:`_fill`) away from them, contoured by
    naive surface nets [ours]."""
    origin, shell = _voxel_shell(points, pitch, floor)
    filled, _ = _fill(shell, thickenings)
    shape = np.array(shell.shape) + 1  # nodes: the cells' corners
    grid = np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), axis=-1)
    grid = grid.reshape(-1, 3)
    nodes = origin + pitch * grid
    k = min(8, len(points))
    distance, nearest = cKDTree(points).query(nodes, k=k, distance_upper_bound=3.0 * pitch)
    near = np.isfinite(distance[:, 0])
    value = np.empty(len(nodes))
    cell = np.minimum(grid, np.array(shell.shape) - 1)
    inside_far = filled[cell[:, 0], cell[:, 1], cell[:, 2]]
    value[~near] = np.where(inside_far[~near], -3.0 * pitch, 3.0 * pitch)
    idx = np.flatnonzero(near)
    d, nn = distance[idx], nearest[idx]
    valid = np.isfinite(d)
    nn = np.where(valid, nn, 0)
    weight = np.where(valid, np.exp(-((d / pitch) ** 2)), 0.0)
    offset = np.einsum("nkj,nkj->nk", nodes[idx][:, None, :] - points[nn], normals[nn])
    value[idx] = (weight * offset).sum(axis=1) / np.maximum(weight.sum(axis=1), 1e-300)
    if floor:
        value[nodes[:, 2] < -0.25 * pitch] = pitch  # nothing below the table
    field = value.reshape(shape)
    field[[0, -1], :, :] = field[:, [0, -1], :] = field[:, :, [0, -1]] = pitch
    vertices, faces = surface_nets(field, origin, pitch)
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    # Keep the largest piece: noise can leave small closed bubbles.
    pieces = mesh.split(only_watertight=False)
    if len(pieces) > 1:
        mesh = max(pieces, key=lambda m: m.area)
    return mesh


def surface_nets(
    field: np.ndarray, origin: np.ndarray, pitch: float
) -> tuple[np.ndarray, np.ndarray]:
    """Naive surface nets on a scalar grid (negative inside): one vertex per cell that the
    zero level crosses, at the mean of its edge crossings; two triangles per grid edge with a
    sign change, joining the four cells around it, wound so the normals point outwards. The
    grid's outer layer must be positive; the surface is then closed."""
    inside = field < 0
    nx, ny, nz = field.shape
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    cell_shape = (nx - 1, ny - 1, nz - 1)
    count_inside = sum(
        inside[i : nx - 1 + i, j : ny - 1 + j, k : nz - 1 + k].astype(np.int8)
        for i, j, k in corners
    )
    active = np.argwhere((count_inside > 0) & (count_inside < 8))
    cell_vertex = -np.ones(cell_shape, np.int64)
    cell_vertex[tuple(active.T)] = np.arange(len(active))
    total = np.zeros((len(active), 3))
    count = np.zeros(len(active))
    for a in range(3):
        for c in corners[corners[:, a] == 0]:
            p0 = active + c
            p1 = p0.copy()
            p1[:, a] += 1
            f0, f1 = field[tuple(p0.T)], field[tuple(p1.T)]
            cross = (f0 < 0) != (f1 < 0)
            t = np.where(cross, f0 / np.where(cross, f0 - f1, 1.0), 0.0)
            point = p0 + t[:, None] * (p1 - p0)
            total[cross] += point[cross]
            count[cross] += 1
    vertices = origin + pitch * total / np.maximum(count, 1)[:, None]
    faces = []
    for a in range(3):
        u, v = (a + 1) % 3, (a + 2) % 3
        lower = inside[
            tuple(slice(0, s - 1) if d == a else slice(None) for d, s in enumerate(field.shape))
        ]
        upper = inside[
            tuple(slice(1, None) if d == a else slice(None) for d, s in enumerate(field.shape))
        ]
        edges = np.argwhere(lower != upper)
        eu, ev = np.eye(3, dtype=int)[u], np.eye(3, dtype=int)[v]
        ok = (
            (edges[:, u] >= 1)
            & (edges[:, v] >= 1)
            & (edges[:, u] < field.shape[u] - 1)
            & (edges[:, v] < field.shape[v] - 1)
        )
        edges = edges[ok]
        quad = np.stack(
            [
                cell_vertex[tuple((edges - eu - ev).T)],
                cell_vertex[tuple((edges - ev).T)],
                cell_vertex[tuple(edges.T)],
                cell_vertex[tuple((edges - eu).T)],
            ],
            axis=1,
        )
        outward_positive = lower[tuple(edges.T)]  # inside below: the normal points along +a
        quad = np.where(outward_positive[:, None], quad, quad[:, ::-1])
        faces.append(np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]]))
    faces = np.concatenate(faces) if faces else np.zeros((0, 3), np.int64)
    faces = faces[np.all(faces >= 0, axis=1)]
    return vertices, faces


def _open3d_reconstruction(
    points: np.ndarray, normals: np.ndarray, method: str, pitch: float
) -> trimesh.Trimesh:
    o3d = _require_open3d(method)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.normals = o3d.utility.Vector3dVector(normals)
    if method == "poisson":
        extent = float(np.ptp(points, axis=0).max())
        depth = int(np.clip(math.ceil(math.log2(extent / pitch * 1.1)), 5, 9))
        mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            cloud, depth=depth, scale=1.1, linear_fit=False
        )
    else:
        radii = o3d.utility.DoubleVector([1.0 * pitch, 2.0 * pitch, 4.0 * pitch])
        mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(cloud, radii)
    result = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles), process=True)
    pieces = result.split(only_watertight=False)
    if len(pieces) > 1:
        result = max(pieces, key=lambda m: m.area)
    return result


# --------------------------------------------------------------------------------------------
# Fidelity and the grasps' reliance on assumed geometry


def surface_distances(
    mesh: trimesh.Trimesh, reference: trimesh.Trimesh, samples: int = 20000, seed: int = 0
) -> dict[str, float]:
    """Symmetric Chamfer (the mean of both directions' mean nearest-point distances) and
    Hausdorff (the largest) distances between two surfaces, from ``samples`` area-uniform
    points on each, in metres."""
    a = trimesh.sample.sample_surface(mesh, samples, seed=seed)[0]
    b = trimesh.sample.sample_surface(reference, samples, seed=seed + 1)[0]
    ab, _ = cKDTree(b).query(a, k=1)
    ba, _ = cKDTree(a).query(b, k=1)
    return {
        "chamfer": float(0.5 * (ab.mean() + ba.mean())),
        "hausdorff": float(max(ab.max(), ba.max())),
        "p95": float(max(np.percentile(ab, 95), np.percentile(ba, 95))),
    }


def assumed_geometry(
    obj: GraspObject,
    contact_points: np.ndarray,
    fingertip_radius: float,
    assumed: Any = None,
) -> list[str]:
    """For each contact set (G, n, 3) on ``obj``, "" when nothing it relies on is assumed,
    else why: contacts on assumed surface (``assumed`` (G, n), the contact pipeline's
    :attr:`~drake_grasp.ranking.ContactGrasp.assumed` flags: the completion of a partial
    view), other fingertips within their radius of assumed (unobserved) surface, and a mass
    and CoG from a completed partial view."""
    points = np.asarray(contact_points, float)
    if not isinstance(obj, CloudObject) or not len(points):  # a plan with no grasp: []
        return [""] * len(points)
    near = obj.assumed_distance(points) < fingertip_radius
    flags = np.zeros(near.shape, bool)
    if assumed is not None:
        for row, values in zip(flags, assumed, strict=True):
            if len(values):
                row[:] = np.asarray(values, bool)
    out = []
    for on, close in zip(flags, near & ~flags, strict=True):
        reasons = []
        if on.any():
            which = ", ".join(str(i) for i in np.flatnonzero(on))
            reasons.append(
                f"contact(s) {which} on assumed surface (the {obj.completion} completion)"
            )
        if close.any():
            reasons.append(f"{int(close.sum())} fingertip(s) within r_f of assumed surface")
        if obj.mass_uncertain:
            reasons.append("CoG from the completed view")
        out.append("; ".join(reasons))
    return out


__all__ = [
    "CloudObject",
    "CloudParameters",
    "CompletionCentre",
    "CompletionMap",
    "PointCloudError",
    "RevolutionAxis",
    "assumed_geometry",
    "complete_partial_view",
    "completion_centre",
    "completion_map",
    "detect_support_plane",
    "disc_normals",
    "estimate_normals",
    "fit_sphere",
    "footprint_points",
    "is_point_cloud",
    "load_point_cloud",
    "noise_floor",
    "read_point_cloud",
    "reconstruct_surface",
    "rotation_axis",
    "surface_distances",
    "surface_nets",
    "symmetry_centre",
    "table_frame",
    "view_contradiction",
    "write_point_cloud",
]
