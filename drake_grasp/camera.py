"""Simulated depth views with Drake's renderer: test data for point-cloud input (issue 16).

An object mesh stands on a table (a box whose top is the world's z = 0) at a known pose X_WO;
a depth camera (Drake's ``RenderEngineVtk``, rendered through ``QueryObject.RenderDepthImage``,
headless) looks at it from a known pose X_WC; the depth image becomes a point cloud in the
world frame with the camera's intrinsics (pinhole: x = (u - c_x) z / f_x, y = (v - c_y) z /
f_y in the camera frame, +z forward, +x right, +y down, Drake's convention). Sensor effects
**[ours]**: Gaussian noise of ``noise_std`` along the depth, pixels whose surface is seen more
obliquely than ``grazing_angle_deg`` dropped (a structured-light or time-of-flight sensor loses
them), and a random ``dropout`` fraction. The cloud is cropped to a cylinder around the object
(``crop_margin`` beyond its footprint), as a segmentation would, so a ring of table remains.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from .errors import InvalidParameterError


@dataclass(frozen=True, kw_only=True)
class CameraParameters:
    """A simulated depth camera (module docstring); lengths in metres."""

    width: int = 640
    height: int = 480
    fov_y_deg: float = 45.0
    near: float = 0.05
    far: float = 3.0
    noise_std: float = 0.0015
    grazing_angle_deg: float = 80.0
    dropout: float = 0.0
    crop_margin: float = 0.05
    seed: int = 0


@dataclass(frozen=True)
class DepthView:
    """One rendered view: ``points`` (N, 3) in the world (the object and the cropped table),
    the camera pose ``X_WC`` and its position ``eye`` (the viewpoint)."""

    points: np.ndarray
    X_WC: np.ndarray
    eye: np.ndarray
    depth: np.ndarray


def look_at(
    eye: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """X_WC (4x4) of a camera at ``eye`` whose +z axis points at ``target`` and whose image
    +y (down) is the world's -``up`` seen from there."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise InvalidParameterError("look_at: the view direction is parallel to up")
    x /= np.linalg.norm(x)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    X[:3, 3] = eye
    return X


def orbit_eyes(
    target: np.ndarray, distance: float, elevation_deg: float, count: int, azimuth0_deg: float = 0.0
) -> list[np.ndarray]:
    """``count`` camera positions on a circle around ``target`` at ``elevation_deg`` above
    the horizontal, ``distance`` away."""
    target = np.asarray(target, float)
    el = math.radians(elevation_deg)
    return [
        target
        + distance
        * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        for az in np.radians(azimuth0_deg + 360.0 * np.arange(count) / count)
    ]


def render_views(
    mesh: str | Path | trimesh.Trimesh,
    X_WO: np.ndarray,
    eyes: list[np.ndarray],
    params: CameraParameters | None = None,
    target: np.ndarray | None = None,
    table: bool = True,
) -> list[DepthView]:
    """Render the object (an .obj path or a mesh) at ``X_WO`` on a table from each eye, looking
    at ``target`` (default: the object's centre), and turn each depth image into a noisy,
    cropped world-frame cloud (module docstring)."""
    from pydrake.geometry import (
        Box,
        ClippingRange,
        DepthRange,
        DepthRenderCamera,
        GeometryInstance,
        MakeRenderEngineVtk,
        Mesh,
        PerceptionProperties,
        RenderCameraCore,
        RenderEngineVtkParams,
        RenderLabel,
        SceneGraph,
    )
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import CameraInfo

    params = params or CameraParameters()
    X_WO = np.asarray(X_WO, float)
    with tempfile.TemporaryDirectory() as folder:
        if not isinstance(mesh, trimesh.Trimesh):
            mesh = trimesh.load(str(mesh), force="mesh", process=False, skip_materials=True)
        # Drake's VTK reader needs vertex normals in the OBJ: write one that has them.
        path = os.path.join(folder, "object.obj")
        Path(path).write_text(
            trimesh.exchange.obj.export_obj(mesh, include_normals=True, include_texture=False)
        )
        world_mesh = mesh.copy().apply_transform(X_WO)
        scene_graph = SceneGraph()
        scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
        source = scene_graph.RegisterSource("camera_views")

        def add(shape: object, X: np.ndarray, label: int, name: str) -> None:
            geometry = scene_graph.RegisterAnchoredGeometry(
                source, GeometryInstance(RigidTransform(X), shape, name)
            )
            props = PerceptionProperties()
            props.AddProperty("label", "id", RenderLabel(label))
            scene_graph.AssignRole(source, geometry, props)

        add(Mesh(path), X_WO, 1, "object")
        if table:
            X_table = np.eye(4)
            X_table[2, 3] = -0.05
            add(Box(2.0, 2.0, 0.1), X_table, 2, "table")
        context = scene_graph.CreateDefaultContext()
        query = scene_graph.get_query_output_port().Eval(context)
        info = CameraInfo(
            width=params.width, height=params.height, fov_y=math.radians(params.fov_y_deg)
        )
        core = RenderCameraCore(
            "vtk", info, ClippingRange(0.01, 2.0 * params.far), RigidTransform()
        )
        camera = DepthRenderCamera(core, DepthRange(params.near, params.far))
        target = world_mesh.bounds.mean(axis=0) if target is None else np.asarray(target)
        rng = np.random.default_rng(params.seed)
        views = []
        for eye in eyes:
            X_WC = look_at(eye, target)
            image = query.RenderDepthImage(
                camera, scene_graph.world_frame_id(), RigidTransform(X_WC)
            )
            depth = np.array(image.data, dtype=float).reshape(params.height, params.width)
            points = depth_to_points(depth, info, X_WC, params, rng)
            views.append(
                DepthView(
                    _crop(points, world_mesh, params.crop_margin),
                    X_WC,
                    np.asarray(eye, float),
                    depth,
                )
            )
    return views


def depth_to_points(
    depth: np.ndarray,
    info: object,
    X_WC: np.ndarray,
    params: CameraParameters,
    rng: np.random.Generator,
) -> np.ndarray:
    """World-frame points of a depth image (metres; 0 or inf where nothing was seen), with
    the sensor effects of ``params``."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    fx, fy = info.focal_x(), info.focal_y()  # type: ignore[attr-defined]
    cx, cy = info.center_x(), info.center_y()  # type: ignore[attr-defined]
    z = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)
    P = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=-1)
    # Surface normals from the organized cloud's neighbours: grazing pixels are lost.
    du = np.full_like(P, np.nan)
    dv = np.full_like(P, np.nan)
    du[:, 1:-1] = P[:, 2:] - P[:, :-2]
    dv[1:-1] = P[2:] - P[:-2]
    normal = np.cross(du, dv)
    ray = P / np.linalg.norm(P, axis=-1, keepdims=True)
    cos = np.abs(np.einsum("hwk,hwk->hw", normal, ray)) / np.maximum(
        np.linalg.norm(normal, axis=-1), 1e-300
    )
    keep = np.isfinite(cos) & (cos >= math.cos(math.radians(params.grazing_angle_deg)))
    if params.dropout > 0:
        keep &= rng.random(keep.shape) >= params.dropout
    points = P[keep]
    if params.noise_std > 0:
        # Depth noise moves a pixel's point along its ray.
        points = (
            points * (1.0 + rng.normal(0.0, params.noise_std, len(points)) / points[:, 2])[:, None]
        )
    return points @ X_WC[:3, :3].T + X_WC[:3, 3]


def _crop(points: np.ndarray, world_mesh: trimesh.Trimesh, margin: float) -> np.ndarray:
    """The points within ``margin`` of the object's footprint circle and below its top plus
    ``margin``, and above the table's underside: a segmentation's crop."""
    lower, upper = world_mesh.bounds
    centre = 0.5 * (lower[:2] + upper[:2])
    radius = 0.5 * float(np.linalg.norm(upper[:2] - lower[:2])) + margin
    keep = (
        (np.linalg.norm(points[:, :2] - centre, axis=1) <= radius)
        & (points[:, 2] <= upper[2] + margin)
        & (points[:, 2] >= -0.01)
    )
    return points[keep]


def resting_pose(mesh: trimesh.Trimesh, xy: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """X_WO of the mesh's most stable resting pose on the table z = 0 (trimesh's stable
    poses with the mesh's own centre of mass), its centre above ``xy``."""
    transforms, probabilities = trimesh.poses.compute_stable_poses(mesh, n_samples=1)
    X = np.array(transforms[int(np.argmax(probabilities))], float)
    vertices = mesh.vertices @ X[:3, :3].T + X[:3, 3]
    centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    X[:3, 3] += np.array([xy[0] - centre[0], xy[1] - centre[1], -vertices[:, 2].min()])
    return X


__all__ = [
    "CameraParameters",
    "DepthView",
    "depth_to_points",
    "look_at",
    "orbit_eyes",
    "render_views",
    "resting_pose",
]
