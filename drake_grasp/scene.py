"""The scene a grasp is planned in: the object's pose on a support (a table) and obstacles.

A :class:`Scene` is given in the world frame W: the table is the plane z = ``table_height``
(its free side up, +z), the object's mesh frame O sits at ``X_WO`` on it, and obstacles are
boxes (a size and a pose) or half-spaces (a plane: points with n . p >= offset are free).
:func:`resting_scene` puts an object in its most stable resting pose on the table
(``trimesh.poses.compute_stable_poses`` with the object's real centre of mass) **[ours]**;
:meth:`Scene.check_resting` refuses a pose that floats above or sinks into the table, or
whose centre of mass is not over the contact patch.

The planner works in the object frame (the object welded at the origin), so the scene is
used through :meth:`Scene.in_object_frame`: the same table and obstacles expressed in O (a
:class:`SceneGeometry`), with :meth:`SceneGeometry.signed_distance` (m, negative inside a
blocked region) for the contact pipeline's scene test and the palm test; the Drake plant
gets the same geometry as welded boxes (the table a large thin box under its plane).
``scene=None`` everywhere is the free-floating object of the earlier releases.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh

from .errors import InvalidParameterError
from .objects import GraspObject

#: A pose is resting when the object's lowest point is within this of the table (m).
REST_TOLERANCE = 1e-3
#: The table as a box in the Drake plant: this wide and this thick (m), its top the plane.
TABLE_BOX_SIZE = (2.0, 2.0, 0.1)


@dataclass(frozen=True)
class BoxObstacle:
    """A box obstacle: full ``size`` (3,) m, pose ``X_WB`` (4x4) of its centre in the world."""

    size: np.ndarray
    X_WB: np.ndarray

    def __post_init__(self) -> None:
        size = np.asarray(self.size, float).reshape(-1)
        X = np.asarray(self.X_WB, float)
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise InvalidParameterError(f"a box obstacle needs three sizes > 0, got {self.size}")
        if X.shape != (4, 4) or not np.all(np.isfinite(X)):
            raise InvalidParameterError("a box obstacle's pose must be a finite 4x4 transform")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "X_WB", X)

    def to_dict(self) -> dict:
        return {"kind": "box", "size": self.size.tolist(), "X_WB": self.X_WB.tolist()}


@dataclass(frozen=True)
class SceneGeometry:
    """A scene's table and obstacles expressed in one frame F: the object frame O for the
    planner (:meth:`Scene.in_object_frame`), the world for a simulation of the pick
    (:meth:`Scene.in_world_frame`).

    Attributes:
        planes: (P, 4) half-spaces: rows (n, offset), free where n . p >= offset (the table
            first when there is one).
        boxes: box obstacles as (size (3,), X_FB (4x4)) pairs.
        up: (3,) the world's +z in F (the direction away from the table).
    """

    planes: np.ndarray
    boxes: tuple[tuple[np.ndarray, np.ndarray], ...]
    up: np.ndarray

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (m) of ``points`` (..., 3) in F to the nearest blocked region (the
        table's underside, inside an obstacle box): positive in free space, negative inside;
        +inf for an empty scene."""
        points = np.asarray(points, float)
        distance = np.full(points.shape[:-1], np.inf)
        for n, offset in zip(self.planes[:, :3], self.planes[:, 3], strict=True):
            distance = np.minimum(distance, points @ n - offset)
        for size, X_FB in self.boxes:
            local = (points - X_FB[:3, 3]) @ X_FB[:3, :3]
            q = np.abs(local) - size / 2.0
            outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
            inside = np.minimum(np.max(q, axis=-1), 0.0)
            distance = np.minimum(distance, outside + inside)
        return distance

    @property
    def empty(self) -> bool:
        return not len(self.planes) and not self.boxes


@dataclass(frozen=True)
class Scene:
    """The object on a table, with optional obstacles (module docstring).

    Attributes:
        X_WO: (4, 4) the object's mesh frame in the world.
        table_height: z of the table's top in the world, or None for no table.
        obstacles: box obstacles (:class:`BoxObstacle`).
        gravity: (3,) the world's gravity (m/s^2).
    """

    X_WO: np.ndarray = field(default_factory=lambda: np.eye(4))
    table_height: float | None = 0.0
    obstacles: tuple[BoxObstacle, ...] = ()
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))

    def __post_init__(self) -> None:
        X = np.asarray(self.X_WO, float)
        if X.shape != (4, 4) or not np.all(np.isfinite(X)):
            raise InvalidParameterError("Scene.X_WO must be a finite 4x4 transform")
        R = X[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise InvalidParameterError("Scene.X_WO's rotation is not a rotation matrix")
        if self.table_height is not None and not math.isfinite(self.table_height):
            raise InvalidParameterError("Scene.table_height must be finite or None")
        object.__setattr__(self, "X_WO", X)
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "gravity", np.asarray(self.gravity, float).reshape(3))

    def in_object_frame(self) -> SceneGeometry:
        """The table and the obstacles expressed in the object frame O."""
        R, p = self.X_WO[:3, :3], self.X_WO[:3, 3]
        up = R.T @ np.array([0.0, 0.0, 1.0])
        planes = []
        if self.table_height is not None:
            # z_W(p_O) = (R p_O + p)_z >= h  <=>  up . p_O >= h - p_z
            planes.append([*up, self.table_height - p[2]])
        X_OW = np.linalg.inv(self.X_WO)
        boxes = tuple((b.size, X_OW @ b.X_WB) for b in self.obstacles)
        return SceneGeometry(np.array(planes, float).reshape(-1, 4), boxes, up)

    def in_world_frame(self) -> SceneGeometry:
        """The table and the obstacles in the world frame."""
        planes = [[0.0, 0.0, 1.0, self.table_height]] if self.table_height is not None else []
        return SceneGeometry(
            np.array(planes, float).reshape(-1, 4),
            tuple((b.size, b.X_WB) for b in self.obstacles),
            np.array([0.0, 0.0, 1.0]),
        )

    def check_resting(self, obj: GraspObject, tolerance: float = REST_TOLERANCE) -> None:
        """Raise :class:`InvalidParameterError` unless the object rests on the table at
        ``X_WO``: its lowest point within ``tolerance`` of the table (not floating, not sunk)
        and its centre of mass over the convex hull of the points touching the table."""
        if self.table_height is None:
            return
        vertices = obj.mesh.vertices @ self.X_WO[:3, :3].T + self.X_WO[:3, 3]
        low = float(vertices[:, 2].min()) - self.table_height
        if low > tolerance:
            raise InvalidParameterError(
                f"the object floats {1000 * low:.1f} mm above the table at the given pose; "
                "lower it (or leave the pose out for its most stable resting pose)"
            )
        if low < -tolerance:
            raise InvalidParameterError(
                f"the object sinks {-1000 * low:.1f} mm into the table at the given pose; "
                "raise it (or leave the pose out for its most stable resting pose)"
            )
        touching = vertices[vertices[:, 2] <= self.table_height + low + tolerance, :2]
        com = self.X_WO[:3, :3] @ np.asarray(obj.com, float) + self.X_WO[:3, 3]
        if not _over_patch(com[:2], touching):
            estimated = not obj.com_is_override and obj.mass_method != "exact"
            raise InvalidParameterError(
                "the object would tip over at the given pose: its centre of mass is not over "
                "the part that touches the table"
                + (
                    f"; that centre of mass is an estimate ({obj.mass_method}): if the object "
                    "does rest like this, give its centre of mass (com=..., CLI --com)"
                    if estimated
                    else ""
                )
            )

    def to_dict(self) -> dict:
        return {
            "X_WO": self.X_WO.tolist(),
            "table_height": self.table_height,
            "obstacles": [b.to_dict() for b in self.obstacles],
            "gravity": self.gravity.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> Scene:
        obstacles = []
        for o in data.get("obstacles", []):
            if o.get("kind") != "box":
                raise InvalidParameterError(f"unknown obstacle kind {o.get('kind')!r}")
            obstacles.append(BoxObstacle(o["size"], o["X_WB"]))
        return cls(
            X_WO=np.asarray(data["X_WO"], float),
            table_height=data.get("table_height"),
            obstacles=tuple(obstacles),
            gravity=np.asarray(data.get("gravity", [0.0, 0.0, -9.81]), float),
        )


def _over_patch(point: np.ndarray, patch: np.ndarray, tolerance: float = 1e-4) -> bool:
    """Whether a 2-D ``point`` lies in the convex hull of ``patch`` (K, 2), up to a
    tolerance (a single point or a segment of contact counts within ``tolerance``)."""
    if len(patch) == 0:
        return False
    if len(patch) >= 3:
        try:
            from scipy.spatial import ConvexHull

            hull = ConvexHull(patch)
            return bool(np.all(hull.equations[:, :2] @ point + hull.equations[:, 2] <= tolerance))
        except Exception:  # collinear or coincident points: fall through to the segment
            pass
    a, b = patch.min(axis=0), patch.max(axis=0)
    if np.linalg.norm(b - a) < 1e-12:
        return bool(np.linalg.norm(point - a) <= tolerance)
    t = np.clip((point - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return bool(np.linalg.norm(a + t * (b - a) - point) <= tolerance)


def resting_scene(
    obj: GraspObject,
    table_height: float = 0.0,
    obstacles: tuple[BoxObstacle, ...] = (),
    xy: tuple[float, float] = (0.0, 0.0),
    pose_index: int = 0,
) -> Scene:
    """The object resting on the table in its ``pose_index``-th most probable stable pose
    (trimesh's quasi-static stable poses with the object's centre of mass), its centre of
    mass above ``xy``; checked with :meth:`Scene.check_resting`."""
    transforms, probabilities = trimesh.poses.compute_stable_poses(
        obj.mesh, center_mass=np.asarray(obj.com, float), n_samples=1
    )
    if not len(transforms):
        raise InvalidParameterError(f"{obj.name}: no stable resting pose found")
    if not 0 <= pose_index < len(transforms):
        raise InvalidParameterError(
            f"pose_index {pose_index} out of range: {obj.name} has {len(transforms)} stable poses"
        )
    order = np.argsort(-np.asarray(probabilities), kind="stable")
    X = np.array(transforms[order[pose_index]], float)
    vertices = obj.mesh.vertices @ X[:3, :3].T + X[:3, 3]
    com = X[:3, :3] @ np.asarray(obj.com, float) + X[:3, 3]
    X[:3, 3] += np.array(
        [xy[0] - com[0], xy[1] - com[1], table_height - float(vertices[:, 2].min())]
    )
    scene = Scene(X_WO=X, table_height=table_height, obstacles=tuple(obstacles))
    scene.check_resting(obj)
    return scene


__all__ = ["BoxObstacle", "Scene", "SceneGeometry", "resting_scene"]
