"""Stage 1, objects: load, validate and repair a triangle mesh; mass properties (METHOD A1).

The object is a rigid body given by a triangle mesh in metres. Loading checks the input
(missing file, unreadable file, empty mesh, NaN/inf coordinates, all-degenerate faces, a size
that says millimetres) and repairs what can be repaired (duplicate vertices, degenerate and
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage

from .errors import (
    DegenerateMeshError,
    EmptyMeshError,
    InvalidParameterError,
    MeshUnitsError,
    NonFiniteMeshError,
    ObjectFileNotFoundError,
    ObjectLoadError,
)

#: Objects whose largest extent is above this are taken to be in millimetres (or centimetres).
MAX_PLAUSIBLE_EXTENT_M = 2.0
#: Objects whose largest extent is below this are too small for fingertips (or in other units).
MIN_PLAUSIBLE_EXTENT_M = 0.005
#: Default density (kg/m^3): household objects (packaging, fruit, plastic) are lighter than water.
DEFAULT_DENSITY = 500.0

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


@dataclass(frozen=True)
class GraspObject:
    """A rigid object ready for grasp planning (METHOD A1); lengths in metres, frame = mesh frame.

    Attributes:
        name: a short name (the file stem by default).
        mesh: the repaired triangle mesh (trimesh), used for ray casting and point queries.
        mass: kg.
        com: centre of gravity c (3,), the user's override when ``com_is_override``.
        inertia: rotational inertia about ``com`` (3, 3), kg m^2.
        mass_method: "exact", "voxel_fill" or "convex_hull" (see the module docstring).
        watertight: whether the repaired mesh is closed and consistently wound.
        occupancy: solid voxel grid for inside/outside tests.
        characteristic_length: largest vertex distance from ``com``; scales torques into forces.
        repair: what loading repaired.
        notes: sentences for the report (fallbacks used, repairs made).
        mesh_hash: SHA-1 of the repaired vertices and faces, a cache key.
        source: the file it came from, if any.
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

    @property
    def vertices(self) -> np.ndarray:
        return self.mesh.vertices

    @property
    def faces(self) -> np.ndarray:
        return self.mesh.faces

    @property
    def extents(self) -> np.ndarray:
        return self.mesh.extents

    def with_cog(self, cog: np.ndarray | list[float] | tuple[float, ...]) -> GraspObject:
        """The same object with its centre of gravity moved to ``cog`` (the article's
        half-filled bottle); the inertia is shifted with the parallel-axis theorem."""
        new_com = _validate_cog(cog, self.mesh)
        inertia = _shift_inertia(self.inertia, self.mass, self.com, new_com)
        return _replace(self, com=new_com, inertia=inertia, com_is_override=True,
                        characteristic_length=_characteristic_length(self.mesh, new_com))


def _replace(obj: GraspObject, **changes: object) -> GraspObject:
    from dataclasses import replace

    return replace(obj, **changes)


def load_object(
    source: str | Path | trimesh.Trimesh,
    *,
    scale: float | None = None,
    density: float = DEFAULT_DENSITY,
    mass: float | None = None,
    cog: np.ndarray | list[float] | tuple[float, ...] | None = None,
    name: str | None = None,
    voxel_resolution: int = 96,
) -> GraspObject:
    """Load, validate and repair an object mesh and compute its mass properties (METHOD A1).

    Args:
        source: a mesh file (STL, OBJ, PLY, OFF, glTF) or a ``trimesh.Trimesh``.
        scale: multiply coordinates by this (e.g. 0.001 for a mesh in millimetres). Without it,
            a mesh larger than 2 m or smaller than 5 mm is refused with a suggested scale.
        density: kg/m^3, used unless ``mass`` is given.
        mass: total mass in kg; overrides ``density``.
        cog: a centre of gravity that overrides the computed one (metres, mesh frame).
        name: defaults to the file stem.
        voxel_resolution: voxels along the largest extent of the occupancy grid.

    Raises:
        ObjectFileNotFoundError, ObjectLoadError, EmptyMeshError, NonFiniteMeshError,
        DegenerateMeshError, MeshUnitsError, InvalidParameterError.
    """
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
    notes: list[str] = []
    if repair.merged_vertices:
        notes.append(f"merged {repair.merged_vertices} duplicate vertices")
    if repair.removed_degenerate_faces or repair.removed_duplicate_faces:
        notes.append(
            f"removed {repair.removed_degenerate_faces} degenerate and "
            f"{repair.removed_duplicate_faces} duplicate faces"
        )
    if repair.fixed_winding:
        notes.append("made the face winding consistent")
    if repair.filled_holes:
        notes.append("filled small holes to close the mesh")

    watertight = bool(mesh.is_watertight and mesh.is_winding_consistent)
    occupancy = _occupancy(mesh, voxel_resolution)
    mass_value, com, inertia, method = _mass_properties(mesh, watertight, occupancy, density)
    if method == "voxel_fill":
        notes.append(
            f"the mesh is not watertight: mass properties from a voxel fill "
            f"(pitch {occupancy.pitch * 1000:.1f} mm)"
        )
    elif method == "convex_hull":
        notes.append(
            "the mesh is not watertight and its holes are too large to fill: mass properties "
            "from its convex hull (overestimates the volume); pass cog= and mass= if known"
        )
    if mass is not None:
        inertia = inertia * (float(mass) / mass_value)
        mass_value = float(mass)
    obj = GraspObject(
        name=name or default_name,
        mesh=mesh,
        mass=float(mass_value),
        com=com,
        inertia=inertia,
        density=float(mass_value) / _volume_for(method, mesh, occupancy),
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
    if cog is not None:
        obj = obj.with_cog(cog)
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
        return np.asarray(loaded.vertices, dtype=float), np.asarray(loaded.faces, dtype=np.int64)
    if isinstance(loaded, trimesh.Scene) and not loaded.geometry:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    if isinstance(loaded, trimesh.PointCloud):
        return np.asarray(loaded.vertices, dtype=float), np.zeros((0, 3), dtype=np.int64)
    raise ObjectLoadError(
        f"{path} holds a {type(loaded).__name__}, not a triangle mesh"
    )


def _check_units(vertices: np.ndarray, label: str, scale: float | None) -> None:
    extent = float((vertices.max(axis=0) - vertices.min(axis=0)).max())
    if extent > MAX_PLAUSIBLE_EXTENT_M:
        if extent / 1000.0 >= MIN_PLAUSIBLE_EXTENT_M and extent / 1000.0 <= 0.5:
            hint = "it looks like millimetres: pass scale=0.001 (CLI: --scale 0.001)"
        elif extent / 100.0 <= 0.5:
            hint = "it looks like centimetres: pass scale=0.01 (CLI: --scale 0.01)"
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
    )


def _occupancy(mesh: trimesh.Trimesh, resolution: int) -> Occupancy:
    """Rasterize the surface into voxels (dense deterministic surface samples) and fill the
    enclosed cells [ours]."""
    lower, upper = mesh.bounds
    pitch = float((upper - lower).max()) / resolution
    origin = lower - pitch  # one empty voxel of margin around the object
    shape = np.ceil((upper - lower) / pitch).astype(int) + 3
    points = _surface_samples(mesh, spacing=pitch / 2.0)
    index = np.rint((points - origin) / pitch).astype(np.int64)
    index = np.clip(index, 0, shape - 1)
    shell = np.zeros(shape, dtype=bool)
    shell[index[:, 0], index[:, 1], index[:, 2]] = True
    solid = ndimage.binary_fill_holes(shell)
    # A hole wider than a voxel lets the fill leak: close the shell by one voxel and retry.
    filled = int(solid.sum()) > 1.02 * int(shell.sum())
    if not filled:
        closed = ndimage.binary_closing(shell, iterations=2)
        solid = ndimage.binary_fill_holes(closed) | shell
        filled = int(solid.sum()) > 1.02 * int(closed.sum())
    core = ndimage.binary_erosion(solid, iterations=2) if filled else shell
    return Occupancy(origin=origin, pitch=pitch, solid=solid, filled=filled, core=core)


def _surface_samples(mesh: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """Points on every face, at most ``spacing`` apart along each edge (barycentric grid)."""
    triangles = mesh.triangles
    edge = np.linalg.norm(triangles - np.roll(triangles, 1, axis=1), axis=2).max(axis=1)
    steps = np.maximum(1, np.ceil(edge / spacing).astype(int))
    points = [triangles.mean(axis=1), triangles.reshape(-1, 3)]
    for k in np.unique(steps):
        if k <= 1:
            continue
        tri = triangles[steps == k]
        a, b = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = a + b <= k
        u = (a[keep] / k)[:, None]
        v = (b[keep] / k)[:, None]
        w = 1.0 - u - v
        grid = (tri[:, None, 0] * w + tri[:, None, 1] * u + tri[:, None, 2] * v)
        points.append(grid.reshape(-1, 3))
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
        voxel_mass = density * occupancy.pitch**3
        total = voxel_mass * len(centres)
        com = centres.mean(axis=0)
        rel = centres - com
        second = rel.T @ rel * voxel_mass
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


def _volume_for(method: str, mesh: trimesh.Trimesh, occupancy: Occupancy) -> float:
    if method == "exact":
        return float(mesh.volume)
    if method == "voxel_fill":
        return float(occupancy.solid.sum()) * occupancy.pitch**3
    return float(mesh.convex_hull.volume)


def _validate_cog(cog: object, mesh: trimesh.Trimesh) -> np.ndarray:
    try:
        value = np.asarray(cog, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"cog must be three numbers (x, y, z), got {cog!r}") from exc
    if value.shape != (3,) or not np.isfinite(value).all():
        raise InvalidParameterError(f"cog must be three finite numbers (x, y, z), got {cog!r}")
    lower, upper = mesh.bounds
    tolerance = 1e-3
    if np.any(value < lower - tolerance) or np.any(value > upper + tolerance):
        raise InvalidParameterError(
            f"cog {value.tolist()} lies outside the object's bounding box "
            f"{lower.round(4).tolist()} .. {upper.round(4).tolist()}: a centre of gravity must "
            "be within the object (same frame and units as the mesh, metres)"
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
