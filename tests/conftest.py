"""Shared fixtures: analytic test objects and the paths of the shared data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

import drake_grasp as dg

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
YCB_DIR = SHARED / "objects" / "ycb"
YCB_OBJECTS = sorted(YCB_DIR.glob("*.obj"))


def require(path: Path) -> Path:
    """``path``, or skip the test with a reason when it is not there (the YCB scans and the
    published hands live in ../shared, which a user's clone does not have)."""
    if not path.exists():
        pytest.skip(f"{path} not found: ../shared (YCB scans, published hands) is not beside "
                    "this clone")
    return path


def ycb(prefix: str) -> Path:
    """Path of the YCB object whose file name starts with ``prefix`` (e.g. "006")."""
    matches = [p for p in YCB_OBJECTS if p.name.startswith(prefix)]
    if not matches:
        pytest.skip(f"YCB object {prefix} not found in {YCB_DIR}")
    return matches[0]


YCB_MASSES: dict[str, float] = json.loads(
    (REPO / "benchmarks" / "ycb_masses.json").read_text())["masses"]


def ycb_object(prefix: str, **kwargs) -> dg.GraspObject:
    """The YCB object ``prefix`` loaded with its measured mass (benchmarks/ycb_masses.json)."""
    path = ycb(prefix)
    return dg.load_object(path, mass=YCB_MASSES.get(path.stem), **kwargs)


def rotation_taking(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation about a x b taking unit vector ``a`` to unit vector ``b`` (Rodrigues)."""
    v, c = np.cross(a, b), float(a @ b)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def sphere_mesh(radius: float = 0.04, subdivisions: int = 4) -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)


def box_mesh(extents=(0.06, 0.08, 0.10), subdivisions: int = 4) -> trimesh.Trimesh:
    """A box with its faces subdivided (so patches are smaller than a face)."""
    mesh = trimesh.creation.box(extents=extents)
    for _ in range(subdivisions):
        mesh = mesh.subdivide()
    return mesh


def cylinder_mesh(radius: float = 0.03, height: float = 0.10) -> trimesh.Trimesh:
    """A closed cylinder whose side is split into rings, so side patches stay small."""
    profile = np.array([[0.0, -height / 2]]
                       + [[radius, z] for z in np.linspace(-height / 2, height / 2, 21)]
                       + [[0.0, height / 2]])
    mesh = trimesh.creation.revolve(profile, sections=64)
    # Fan triangles on the caps: subdivide so cap patches are fingertip-sized too.
    return mesh.subdivide_to_size(0.006)


@pytest.fixture(scope="session")
def sphere_object() -> dg.GraspObject:
    return dg.load_object(sphere_mesh(), name="sphere")


@pytest.fixture(scope="session")
def box_object() -> dg.GraspObject:
    return dg.load_object(box_mesh(), name="box")


@pytest.fixture(scope="session")
def mug_object() -> dg.GraspObject:
    return dg.load_object(dg.bundled_object("mug"))
