"""Stage 1, objects: load, validate and repair a triangle mesh; mass properties (METHOD A1).

The object is a rigid body given by a triangle mesh in metres. Loading checks the input
(missing file, unreadable or binary file, empty mesh, NaN/inf coordinates, all-degenerate
faces, a flat mesh with no volume, a size that says millimetres or centimetres, several
separate bodies) and repairs what can be repaired (duplicate vertices, degenerate and
duplicate faces, inconsistent winding, small holes). Scanned meshes are often not watertight;
their mass properties then come from a documented fallback, reported in ``mass_method``:

* ``"exact"``: the mesh is watertight (possibly after hole filling); volume integrals of the
  closed surface.
* ``"voxel_fill"``: the surface is rasterized into a voxel grid whose enclosed cells are filled
  (holes smaller than a voxel do not leak); mass properties of the filled voxels **[ours]**.
* ``"convex_hull"``: the voxel fill leaked (large holes); the convex hull's mass properties,
  which overestimate the volume of non-convex objects **[ours]**.

The same solid voxel grid (:class:`Occupancy`) serves the palm test of METHOD A4.
"""

from __future__ import annotations

import hashlib
import logging
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from ._validate import require_int
from .errors import (
    DegenerateMeshError,
    DisconnectedMeshError,
    EmptyMeshError,
    InvalidParameterError,
    MeshUnitsError,
    NonFiniteMeshError,
    ObjectFileNotFoundError,
    ObjectLoadError,
)
from .parameters import DEFAULT_DENSITY

#: Objects whose largest extent is above this are taken to be in millimetres (or centimetres).
MAX_PLAUSIBLE_EXTENT_M = 2.0
#: Objects whose largest extent is below this are too small for fingertips (or in other units).
MIN_PLAUSIBLE_EXTENT_M = 0.005
#: The occupancy grid's resolution (voxels along the largest extent): default and bounds (a
#: grid of 384 is ~60 M voxels per layer; more would need gigabytes).
DEFAULT_VOXEL_RESOLUTION = 96
VOXEL_RESOLUTION_RANGE = (8, 384)
#: A hand-sized object's largest extent (m): the units hint suggests the scale closest to it.
HAND_SIZED_EXTENT_M = 0.1
#: Scales the units hint considers (name, factor to metres).
_UNIT_SCALES = (("millimetres", 0.001), ("centimetres", 0.01))
#: A separate body smaller than this fraction of the occupied volume is ignored (a fragment).
MIN_BODY_FRACTION = 0.005

_SUPPORTED_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf")


@dataclass(frozen=True)
class Occupancy:
    """A solid voxel grid of the object: ``solid[i, j, k]`` covers the cube of side ``pitch``
    centred at ``origin + pitch * (i, j, k)``. ``filled`` is False when the interior could not be
    filled (large holes) and only the surface shell is marked. ``core`` is ``solid`` eroded by
    two voxels (the shell itself when unfilled): points in it are surely inside the object."""

    origin: np.ndarray
    pitch: float
    solid: np.ndarray
    filled: bool
    core: np.ndarray
    shell: np.ndarray

    def contains(self, points: np.ndarray, deep: bool = False) -> np.ndarray:
        """True for points (..., 3) in an occupied voxel (``deep``: in a ``core`` voxel);
        points outside the grid are outside the object."""
        grid = self.core if deep else self.solid
        # The grid's outer layer is empty, so clipping a point outside onto it reads "outside".
        index = np.rint((points - self.origin) * (1.0 / self.pitch)).astype(np.int32)
        shape = grid.shape
        np.clip(index, 0, np.array(shape, dtype=np.int32) - 1, out=index)
        flat = (index[..., 0] * shape[1] + index[..., 1]) * shape[2] + index[..., 2]
        return grid.reshape(-1)[flat]


@dataclass(frozen=True)
class RepairLog:
    """What loading changed in the mesh."""

    merged_vertices: int = 0
    removed_degenerate_faces: int = 0
    removed_duplicate_faces: int = 0
    removed_unreferenced_vertices: int = 0
    fixed_winding: bool = False
    filled_holes: bool = False
    removed_fragments: int = 0


@dataclass(frozen=True)
class GraspObject:
    """A rigid object ready for grasp planning (METHOD A1); lengths in metres, frame = mesh frame.

    Attributes:
        name: a short name (the file stem by default).
        mesh: the repaired triangle mesh (trimesh), used for ray casting and point queries.
        mass: kg.
        com: centre of mass c (3,) (the article's centre of gravity, CoG), the user's
            override when ``com_is_override``.
        inertia: rotational inertia about ``com`` (3, 3), kg m^2.
        mass_method: "exact", "voxel_fill" or "convex_hull" (see the module docstring).
        watertight: whether the repaired mesh is closed and consistently wound.
        occupancy: solid voxel grid for inside/outside tests.
        characteristic_length: largest vertex distance from ``com``; scales torques into forces.
        repair: what loading repaired.
        notes: sentences for the report (fallbacks used, repairs made).
        mesh_hash: SHA-1 of the repaired vertices and faces, a cache key.
        source: the file it came from, if any.
        normal_error_deg: how far (degrees) the surface normals may be off the true ones;
            the planner narrows its friction cones by it (:func:`~drake_grasp.quality.
            narrowed_friction`). 0 for a mesh; a single view's estimate otherwise
            (:class:`~drake_grasp.pointclouds.CloudParameters`' ``normal_error_deg``).
    """

    name: str
    mesh: trimesh.Trimesh
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    density: float
    mass_method: str
    watertight: bool
    com_is_override: bool
    occupancy: Occupancy
    characteristic_length: float
    repair: RepairLog
    notes: tuple[str, ...] = field(default_factory=tuple)
    mesh_hash: str = ""
    source: str | None = None
    normal_error_deg: float = 0.0

    @property
    def vertices(self) -> np.ndarray:
        return self.mesh.vertices

    @property
    def faces(self) -> np.ndarray:
        return self.mesh.faces

    @property
    def extents(self) -> np.ndarray:
        return self.mesh.extents

    def with_com(self, com: np.ndarray | list[float] | tuple[float, ...]) -> GraspObject:
        """The same object with its centre of mass moved to ``com`` (the article's half-filled
        bottle); the inertia is shifted with the parallel-axis theorem."""
        new_com = _validate_com(com, self.mesh)
        inertia = _shift_inertia(self.inertia, self.mass, self.com, new_com)
        return _replace(
            self,
            com=new_com,
            inertia=inertia,
            com_is_override=True,
            characteristic_length=_characteristic_length(self.mesh, new_com),
        )

    def with_cog(self, cog: np.ndarray | list[float] | tuple[float, ...]) -> GraspObject:
        """The old name of :meth:`with_com` (deprecated)."""
        warnings.warn(
            "GraspObject.with_cog is deprecated: use with_com (the centre of mass)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.with_com(cog)


def _com_argument(com: Any, cog: Any, where: str) -> Any:
    """The centre-of-mass override given as ``com=`` or, the old keyword, ``cog=`` (with a
    DeprecationWarning); InvalidParameterError when both are given."""
    if cog is None:
        return com
    warnings.warn(
        f"{where}(cog=...) is deprecated: use com= (the centre of mass)",
        DeprecationWarning,
        stacklevel=3,
    )
    if com is not None:
        raise InvalidParameterError(f"{where}: give com= or cog= (its old name), not both")
    return cog


def _replace(obj: GraspObject, **changes: object) -> GraspObject:
    from dataclasses import replace

    return replace(obj, **changes)


def load_object(
    source: str | Path | trimesh.Trimesh,
    *,
    scale: float | None = None,
    density: float = DEFAULT_DENSITY,
    mass: float | None = None,
    com: np.ndarray | list[float] | tuple[float, ...] | None = None,
    name: str | None = None,
    voxel_resolution: int = DEFAULT_VOXEL_RESOLUTION,
    cloud: Any = None,
    largest_body: bool = False,
    cog: np.ndarray | list[float] | tuple[float, ...] | None = None,
) -> GraspObject:
    """Load, validate and repair an object mesh and compute its mass properties (METHOD A1).

    Args:
        source: a mesh file (STL, OBJ, PLY, OFF, glTF) or a ``trimesh.Trimesh``.
        scale: multiply coordinates by this (e.g. 0.001 for a mesh in millimetres). Without it,
            a mesh larger than 2 m or smaller than 5 mm is refused with a suggested scale.
        density: kg/m^3, used unless ``mass`` is given.
        mass: total mass in kg; overrides ``density``.
        com: a centre of mass that overrides the computed one (metres, mesh frame).
        name: defaults to the file stem.
        voxel_resolution: voxels along the largest extent of the occupancy grid (an integer
            in :data:`VOXEL_RESOLUTION_RANGE`).
        largest_body: when the mesh holds several separate bodies (more than a voxel apart),
            plan on the largest (by volume) and say so in ``notes``; without it such a mesh is
            refused (DisconnectedMeshError), since one rigid object with its centre of gravity
            between the bodies would be a silently wrong answer.
        cloud: for a point cloud (PLY/PCD without faces, .npy, .npz, an array, a Drake
            PointCloud), its :class:`~drake_grasp.pointclouds.CloudParameters`.
        cog: the old name of ``com`` (deprecated: a DeprecationWarning).

    Raises:
        ObjectFileNotFoundError, ObjectLoadError, EmptyMeshError, NonFiniteMeshError,
        DegenerateMeshError (also a flat mesh: no volume), DisconnectedMeshError,
        MeshUnitsError, InvalidParameterError.
    """
    from .pointclouds import is_point_cloud, load_point_cloud  # point clouds: issue 16

    com_override = _com_argument(com, cog, "load_object")
    if is_point_cloud(source):
        return load_point_cloud(
            source,
            scale=scale,
            density=density,
            mass=mass,
            com=com_override,
            name=name,
            voxel_resolution=voxel_resolution,
            params=cloud,
        )
    path: str | None = None
    if isinstance(source, trimesh.Trimesh):
        vertices = np.asarray(source.vertices, dtype=float)
        faces = np.asarray(source.faces, dtype=np.int64)
        default_name = "mesh"
    elif isinstance(source, (str, Path)):
        path = str(source)
        vertices, faces = _read_mesh_file(Path(source))
        default_name = Path(source).stem
    else:
        raise InvalidParameterError(
            f"load_object expects a file path or a trimesh.Trimesh, got {type(source).__name__}"
        )
    label = path or "the mesh"
    voxel_resolution = require_int("voxel_resolution", voxel_resolution, *VOXEL_RESOLUTION_RANGE)
    _check_positive("density", density)
    if mass is not None:
        _check_positive("mass", mass)
    if scale is not None:
        _check_positive("scale", scale)

    if len(vertices) == 0 or len(faces) == 0:
        raise EmptyMeshError(
            f"{label} has {len(vertices)} vertices and {len(faces)} faces: an object needs a "
            "triangle mesh with at least one face (a point cloud or an empty file cannot be "
            "planned on)."
        )
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ObjectLoadError(f"{label}: faces must be triangles, got shape {faces.shape}")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ObjectLoadError(f"{label}: a face refers to a vertex that does not exist")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise NonFiniteMeshError(
            f"{label} has {int(bad.sum())} vertices with NaN or infinite coordinates "
            f"(first at index {int(np.flatnonzero(bad)[0])}): fix or remove them in the mesh "
            "file before planning."
        )
    if scale is not None:
        vertices = vertices * float(scale)
    _check_units(vertices[np.unique(faces)], label, scale)

    mesh, repair = _repair(vertices, faces, label)
    _check_solid(mesh, label)
    notes: list[str] = []
    occupancy = _occupancy(mesh, voxel_resolution)
    bodies = _separate_bodies(mesh, occupancy)
    if len(bodies) > 1:
        fractions = ", ".join(f"{100 * fraction:.0f} %" for _, fraction in bodies)
        if not largest_body:
            raise DisconnectedMeshError(
                f"{label} holds {len(bodies)} separate bodies (volume shares {fractions}), "
                "more than a voxel apart: drake_grasp plans on one rigid object; give a file "
                "with one body, or plan on the largest with largest_body=True (CLI: "
                "--largest-body)"
            )
        mesh, repair = _repair(mesh.vertices, mesh.faces[bodies[0][0]], label)
        occupancy = _occupancy(mesh, voxel_resolution)
        notes.append(
            f"planned on the largest of {len(bodies)} separate bodies (volume shares {fractions})"
        )
    if repair.merged_vertices:
        notes.append(f"merged {repair.merged_vertices} duplicate vertices")
    if repair.removed_degenerate_faces or repair.removed_duplicate_faces:
        notes.append(
            f"removed {repair.removed_degenerate_faces} degenerate and "
            f"{repair.removed_duplicate_faces} duplicate faces"
        )
    if repair.removed_fragments:
        notes.append(f"removed {repair.removed_fragments} stray fragments (< 0.5 % of the area)")
    if repair.fixed_winding:
        notes.append("made the face winding consistent")
    if repair.filled_holes:
        notes.append("filled small holes to close the mesh")

    watertight = bool(mesh.is_watertight and mesh.is_winding_consistent)
    mass_value, com, inertia, method = _mass_properties(mesh, watertight, occupancy, density)
    if method == "voxel_fill":
        notes.append(
            f"the mesh is not watertight: mass properties from a voxel fill "
            f"(pitch {occupancy.pitch * 1000:.1f} mm)"
        )
    elif method == "convex_hull":
        notes.append(
            "the mesh is not watertight and its holes are too large to fill: mass properties "
            "from its convex hull (overestimates the volume); pass com= and mass= if known"
        )
    if not (math.isfinite(mass_value) and mass_value > 0):
        raise DegenerateMeshError(
            f"{label} encloses no volume (a flat or inside-out surface): "
            "a rigid object to grasp needs a solid"
        )
    volume = mass_value / density
    if mass is not None:
        inertia = inertia * (float(mass) / mass_value)
        mass_value = float(mass)
    obj = GraspObject(
        name=name or default_name,
        mesh=mesh,
        mass=float(mass_value),
        com=com,
        inertia=inertia,
        density=float(mass_value) / volume,
        mass_method=method,
        watertight=watertight,
        com_is_override=False,
        occupancy=occupancy,
        characteristic_length=_characteristic_length(mesh, com),
        repair=repair,
        notes=tuple(notes),
        mesh_hash=_mesh_hash(mesh),
        source=path,
    )
    if com_override is not None:
        obj = obj.with_com(com_override)
    return obj


def _check_positive(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InvalidParameterError(f"{name} must be a finite positive number, got {value!r}")


def _read_mesh_file(path: Path) -> tuple[np.ndarray, np.ndarray]:
    if not path.exists():
        raise ObjectFileNotFoundError(
            f"object file not found: {path} (check the path; it is resolved against the current "
            f"directory {Path.cwd()})"
        )
    if path.is_dir():
        raise ObjectLoadError(f"{path} is a directory, not a mesh file")
    suffix = path.suffix.lower()
    if suffix not in _SUPPORTED_SUFFIXES:
        raise ObjectLoadError(
            f"{path}: unsupported mesh format {suffix!r}; use one of "
            f"{', '.join(_SUPPORTED_SUFFIXES)}"
        )
    # trimesh logs warnings for a missing .mtl; materials are irrelevant to grasping.
    trimesh_logger = logging.getLogger("trimesh")
    level = trimesh_logger.level
    trimesh_logger.setLevel(logging.ERROR)
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False, skip_materials=True)
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise ObjectLoadError(
            f"could not read {path} as a triangle mesh ({type(exc).__name__}: {exc}); check that "
            "the file is a valid STL/OBJ/PLY mesh"
        ) from exc
    finally:
        trimesh_logger.setLevel(level)
    if isinstance(loaded, trimesh.Trimesh):
        vertices = np.asarray(loaded.vertices, dtype=float)
        faces = np.asarray(loaded.faces, dtype=np.int64)
    elif isinstance(loaded, trimesh.Scene) and not loaded.geometry:
        vertices, faces = np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    elif isinstance(loaded, trimesh.PointCloud):
        vertices = np.asarray(loaded.vertices, dtype=float)
        faces = np.zeros((0, 3), dtype=np.int64)
    else:
        raise ObjectLoadError(f"{path} holds a {type(loaded).__name__}, not a triangle mesh")
    if len(faces) == 0:
        _explain_no_faces(path, len(vertices))
    return vertices, faces


def _explain_no_faces(path: Path, n_vertices: int) -> None:
    """Raise ObjectLoadError when a file that read as no faces is not an empty mesh but not a
    mesh at all (binary data in a text format, or bytes no face could be read from); return
    for a genuinely empty mesh or a point cloud (EmptyMeshError follows)."""
    size = path.stat().st_size
    with path.open("rb") as stream:
        head = stream.read(4096)
    text_format = path.suffix.lower() in (".obj", ".off", ".gltf")
    if text_format and b"\0" in head:
        raise ObjectLoadError(
            f"{path} is not a {path.suffix.lower()} mesh: it holds binary data ({size} bytes), "
            "not text; check that it is the right file"
        )
    vertices_only = path.suffix.lower() == ".obj" and re.search(rb"^v\s", head, re.M)
    if (
        size > 0
        and n_vertices == 0
        and not vertices_only
        and not head.strip().startswith((b"#", b"solid"))
    ):
        raise ObjectLoadError(
            f"no triangle could be read from {path} ({size} bytes): it is corrupt or not a "
            f"{path.suffix.lower()} file"
        )


def _check_units(vertices: np.ndarray, label: str, scale: float | None) -> None:
    extent = float((vertices.max(axis=0) - vertices.min(axis=0)).max())
    if extent > MAX_PLAUSIBLE_EXTENT_M:
        # The unit that makes the object closest to hand-sized (in ratio), among those that
        # give a plausible size at all.
        plausible = [
            (unit, factor)
            for unit, factor in _UNIT_SCALES
            if MIN_PLAUSIBLE_EXTENT_M <= extent * factor <= MAX_PLAUSIBLE_EXTENT_M
        ]
        if plausible:
            unit, factor = min(
                plausible, key=lambda u: abs(math.log(extent * u[1] / HAND_SIZED_EXTENT_M))
            )
            hint = (
                f"it looks like {unit} ({extent * factor:.3g} m across): pass "
                f"scale={factor:g} (CLI: --scale {factor:g})"
            )
        else:
            hint = "pass scale= to convert it to metres"
        given = f" after scale={scale}" if scale is not None else ""
        raise MeshUnitsError(
            f"{label} is {extent:.4g} units across{given}; drake_grasp expects metres and a "
            f"hand-sized object (<= {MAX_PLAUSIBLE_EXTENT_M} m): {hint}."
        )
    if extent < MIN_PLAUSIBLE_EXTENT_M:
        raise MeshUnitsError(
            f"{label} is only {extent:.4g} m across, too small for fingertips; if it is not in "
            "metres pass scale= (e.g. scale=1000 for kilometres), else it cannot be grasped."
        )


def _repair(
    vertices: np.ndarray, faces: np.ndarray, label: str
) -> tuple[trimesh.Trimesh, RepairLog]:
    n_vertices_in = len(vertices)
    mesh = trimesh.Trimesh(vertices, faces, process=False, validate=False)
    mesh.merge_vertices()
    merged = n_vertices_in - len(mesh.vertices)

    # Zero-area faces (collapsed edges or collinear vertices) have no normal.
    scale = float(mesh.extents.max())
    nondegenerate = mesh.nondegenerate_faces(height=1e-9 * scale)
    n_degenerate = int((~nondegenerate).sum())
    if not nondegenerate.any():
        raise DegenerateMeshError(
            f"all {len(faces)} faces of {label} are degenerate (zero area): the mesh has no "
            "surface to grasp; check the export (collapsed vertices, a 2-D outline)."
        )
    mesh.update_faces(nondegenerate)
    unique = mesh.unique_faces()
    n_duplicate = int(len(mesh.faces) - unique.sum())
    mesh.update_faces(unique)
    # Scans carry stray fragments (a lone triangle, a sliver) that make the whole mesh open:
    # drop connected pieces with less than 0.5 % of the surface area [ours].
    pieces = trimesh.graph.connected_component_labels(mesh.face_adjacency, len(mesh.faces))
    piece_area = np.bincount(pieces, weights=mesh.area_faces)
    stray = piece_area < 0.005 * piece_area.sum()
    n_fragments = int(stray.sum())
    if n_fragments:
        mesh.update_faces(~stray[pieces])
    n_vertices = len(mesh.vertices)
    mesh.remove_unreferenced_vertices()
    unreferenced = n_vertices - len(mesh.vertices)

    was_consistent = bool(mesh.is_winding_consistent)
    trimesh.repair.fix_normals(mesh, multibody=True)
    fixed_winding = not was_consistent and bool(mesh.is_winding_consistent)
    filled = False
    if not mesh.is_watertight:
        filled = bool(trimesh.repair.fill_holes(mesh)) and bool(mesh.is_watertight)
        if filled:
            trimesh.repair.fix_normals(mesh, multibody=True)
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
    if float(mesh.area) <= 0.0:
        raise DegenerateMeshError(f"{label} has no surface area after repair")
    return mesh, RepairLog(
        merged_vertices=merged,
        removed_degenerate_faces=n_degenerate,
        removed_duplicate_faces=n_duplicate,
        removed_unreferenced_vertices=unreferenced,
        fixed_winding=fixed_winding,
        filled_holes=filled,
        removed_fragments=n_fragments,
    )


def _check_solid(mesh: trimesh.Trimesh, label: str) -> None:
    """Raise DegenerateMeshError when the mesh spans no volume: its vertices lie in a plane
    (a sheet, a single triangle) or the plane's thickness is below a millionth of its size."""
    points = np.asarray(mesh.vertices, float)
    size = float(mesh.extents.max())
    thickness = 0.0
    if len(points) >= 4:
        # The smallest singular value of the centred points: their spread off the best plane.
        thickness = float(
            np.linalg.svd(points - points.mean(axis=0), compute_uv=False)[-1]
            / math.sqrt(len(points))
        )
    if thickness <= 1e-6 * size:
        raise DegenerateMeshError(
            f"{label} is flat ({len(mesh.faces)} faces in one plane): it has no volume, so it "
            "is not a solid object to grasp; export the object's closed surface"
        )
    try:
        ConvexHull(points)
    except QhullError as error:
        raise DegenerateMeshError(
            f"{label} spans no volume (its convex hull cannot be "
            f"built: {str(error).splitlines()[0]})"
        ) from error


def _separate_bodies(mesh: trimesh.Trimesh, occupancy: Occupancy) -> list[tuple[np.ndarray, float]]:
    """The separate bodies of the mesh, largest first: (face mask, share of the occupied
    volume) for each group of faces whose occupied voxels touch (26-connected), ignoring
    groups below MIN_BODY_FRACTION. One entry for one body (nested shells, such as a hollow
    part's inner wall, are one body: the fill joins them)."""
    grid = occupancy.solid
    labels, count = ndimage.label(grid, structure=np.ones((3, 3, 3), bool))
    if count <= 1:
        return [(np.ones(len(mesh.faces), bool), 1.0)]
    sizes = np.bincount(labels.reshape(-1))[1:].astype(float)
    share = sizes / sizes.sum()
    # Each face goes with the body of the voxel at its centroid (a surface voxel: occupied).
    index = np.rint((mesh.triangles_center - occupancy.origin) / occupancy.pitch).astype(int)
    index = np.clip(index, 0, np.array(grid.shape) - 1)
    face_label = labels[index[:, 0], index[:, 1], index[:, 2]]
    bodies = [
        (face_label == k + 1, float(share[k]))
        for k in np.argsort(-share)
        if share[k] >= MIN_BODY_FRACTION
    ]
    bodies = [(mask, fraction) for mask, fraction in bodies if mask.any()]
    return bodies or [(np.ones(len(mesh.faces), bool), 1.0)]


def _occupancy(mesh: trimesh.Trimesh, resolution: int) -> Occupancy:
    """Rasterize the surface into voxels (dense deterministic surface samples) and fill the
    enclosed cells [ours].

    A watertight surface encloses its interior exactly. An open scan's interior leaks through
    holes wider than a voxel, so its shell is thickened by 0, 1, 2, 4, then 8 voxels, filled and
    thinned back; the first fill whose volume is within 15 % of the surface's
    divergence-theorem volume (a fair estimate when the holes are small) is kept. When none is,
    ``filled`` is False and only the shell is marked.
    """
    lower, upper = mesh.bounds
    pitch = float((upper - lower).max()) / resolution
    margin = 10  # empty voxels around the object, room for thickening the shell
    origin = lower - margin * pitch
    shape = np.ceil((upper - lower) / pitch).astype(int) + 2 * margin + 1
    points = _surface_samples(mesh, spacing=pitch / 2.0)
    index = np.rint((points - origin) / pitch).astype(np.int64)
    index = np.clip(index, 0, shape - 1)
    shell = np.zeros(shape, dtype=bool)
    shell[index[:, 0], index[:, 1], index[:, 2]] = True
    if mesh.is_watertight:
        solid = ndimage.binary_fill_holes(shell)
        filled = True
    else:
        expected = abs(float(mesh.volume)) / pitch**3
        filled = False
        solid = shell
        for thickening in (0, 1, 2, 4, 8):
            # A shell thickened by k voxels covers holes up to about 2k voxels wide; the
            # filled solid is then thinned back by k.
            thick = ndimage.binary_dilation(shell, iterations=thickening) if thickening else shell
            candidate = ndimage.binary_fill_holes(thick)
            if thickening:
                candidate = ndimage.binary_erosion(candidate, iterations=thickening)
            candidate |= shell
            if 0.85 * expected <= candidate.sum() <= 1.15 * expected:
                solid, filled = candidate, True
                break
    core = ndimage.binary_erosion(solid, iterations=2) if filled else shell
    return Occupancy(origin=origin, pitch=pitch, solid=solid, filled=filled, core=core, shell=shell)


def _surface_samples(mesh: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """Points covering every face with gaps of at most about ``spacing``: a grid of
    k1 x k2 steps along two edges of each triangle (long thin faces get few points across),
    plus samples along the third edge."""
    triangles = mesh.triangles
    # Grid along the longest and shortest edges: start at the vertex opposite the middle one,
    # so a thin wedge gets few points across it.
    opposite = np.linalg.norm(
        np.roll(triangles, -1, axis=1) - np.roll(triangles, -2, axis=1), axis=2
    )
    start = np.argsort(opposite, axis=1)[:, 1]
    order = (start[:, None] + np.arange(3)[None, :]) % 3
    triangles = np.take_along_axis(triangles, order[:, :, None], axis=1)
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    k1 = np.clip(np.ceil(np.linalg.norm(b - a, axis=1) / spacing), 1, 2000).astype(np.int64)
    k2 = np.clip(np.ceil(np.linalg.norm(c - a, axis=1) / spacing), 1, 2000).astype(np.int64)
    k3 = np.clip(np.ceil(np.linalg.norm(c - b, axis=1) / spacing), 1, 2000).astype(np.int64)
    points = [triangles.reshape(-1, 3)]
    pairs, group = np.unique(np.column_stack([k1, k2]), axis=0, return_inverse=True)
    group = group.reshape(-1)
    for g, (n1, n2) in enumerate(pairs):
        members = group == g
        i, j = np.meshgrid(np.arange(n1 + 1) / n1, np.arange(n2 + 1) / n2, indexing="ij")
        keep = i + j <= 1.0 + 1e-12
        u, v = i[keep], j[keep]
        base = a[members]
        grid = (
            base[:, None, :]
            + u[None, :, None] * (b[members] - base)[:, None, :]
            + v[None, :, None] * (c[members] - base)[:, None, :]
        )
        points.append(grid.reshape(-1, 3))
    for n3 in np.unique(k3):
        members = k3 == n3
        t = np.arange(n3 + 1) / n3
        edge = b[members][:, None, :] + t[None, :, None] * (c[members] - b[members])[:, None, :]
        points.append(edge.reshape(-1, 3))
    return np.concatenate(points)


def _mass_properties(
    mesh: trimesh.Trimesh, watertight: bool, occupancy: Occupancy, density: float
) -> tuple[float, np.ndarray, np.ndarray, str]:
    if watertight and mesh.volume > 0:
        props = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).mass_properties
        volume = float(props["volume"])
        com = np.asarray(props["center_mass"], dtype=float)
        inertia = np.asarray(props["inertia"], dtype=float) * density
        return volume * density, com, inertia, "exact"
    if occupancy.filled:
        index = np.argwhere(occupancy.solid)
        centres = occupancy.origin + occupancy.pitch * index
        # The surface runs through the shell voxels: count each as half inside.
        weight = np.where(occupancy.shell[tuple(index.T)], 0.5, 1.0)
        voxel_mass = density * occupancy.pitch**3
        total = voxel_mass * float(weight.sum())
        com = (weight[:, None] * centres).sum(axis=0) / weight.sum()
        rel = centres - com
        second = (weight[:, None] * rel).T @ rel * voxel_mass
        inertia = np.trace(second) * np.eye(3) - second
        inertia += np.eye(3) * total * occupancy.pitch**2 / 6.0  # each voxel's own inertia
        return total, com, inertia, "voxel_fill"
    hull = mesh.convex_hull
    props = hull.mass_properties
    return (
        float(props["volume"]) * density,
        np.asarray(props["center_mass"], dtype=float),
        np.asarray(props["inertia"], dtype=float) * density,
        "convex_hull",
    )


def _validate_com(com: object, mesh: trimesh.Trimesh) -> np.ndarray:
    what = "the centre of mass override (com)"
    try:
        value = np.asarray(com, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{what} must be three numbers (x, y, z), got {com!r}") from exc
    if value.shape != (3,) or not np.isfinite(value).all():
        raise InvalidParameterError(f"{what} must be three finite numbers (x, y, z), got {com!r}")
    lower, upper = mesh.bounds
    tolerance = 1e-3
    if np.any(value < lower - tolerance) or np.any(value > upper + tolerance):
        raise InvalidParameterError(
            f"{what} {value.tolist()} lies outside the object's bounding box "
            f"{lower.round(4).tolist()} .. {upper.round(4).tolist()}: a centre of mass must "
            "be within the object (same frame and units as the mesh, metres)"
        )
    # The centre of mass of any mass distribution in the object lies in its convex hull (not
    # necessarily in its material: a mug's or a ring's is in the hollow), so the hull is the
    # test; a bounding-box corner of a ball is not a possible centre of mass.
    hull = ConvexHull(np.asarray(mesh.vertices, float))
    distance = float(np.max(hull.equations[:, :3] @ value + hull.equations[:, 3]))
    if distance > tolerance:
        raise InvalidParameterError(
            f"{what} {value.tolist()} lies {1000 * distance:.1f} mm outside the object's "
            "convex hull: no distribution of the object's mass has its centre there (same "
            "frame and units as the mesh, metres)"
        )
    return value


def _shift_inertia(
    inertia: np.ndarray, mass: float, old: np.ndarray, new: np.ndarray
) -> np.ndarray:
    """Inertia about ``new`` of a body whose inertia about its centre ``old`` is given; used
    when the user moves the CoG (the mass is redistributed, the inertia about the new point is
    what the body resists with)."""
    d = new - old
    return inertia + mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))


def _characteristic_length(mesh: trimesh.Trimesh, com: np.ndarray) -> float:
    return float(np.linalg.norm(mesh.vertices - com, axis=1).max())


def _mesh_hash(mesh: trimesh.Trimesh) -> str:
    digest = hashlib.sha1()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()
