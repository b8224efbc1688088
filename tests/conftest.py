"""Shared fixtures: analytic test objects, a private cache, and the test data found once.

The YCB scans and the published hands (the Allegro among them) live in ``../shared`` beside the
clone, or where ``$DRAKE_GRASP_SHARED`` points; a user's clone has neither. Every path into it
is built here and nowhere else: a test that needs one goes through :func:`require`,
:func:`shared_hand`, :func:`ycb` or :func:`ycb_params`, which skip with the reason when it is
absent. Everything else runs on what the clone bundles (``drake_grasp/data``, ``models/sdf``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

import drake_grasp as dg

REPO = Path(__file__).resolve().parents[1]
#: The shipped hand models (``dg.bundled_hand`` reads the same folder).
MODELS = REPO / "models" / "sdf"
SHARED = Path(os.environ.get("DRAKE_GRASP_SHARED") or REPO.parent / "shared")
YCB_DIR = SHARED / "objects" / "ycb"
YCB_OBJECTS = sorted(YCB_DIR.glob("*.obj"))
HANDS_DIR = SHARED / "hands"
ALLEGRO = HANDS_DIR / "allegro_right" / "allegro_rh.sdf"
_ABSENT = (
    f"not found: the shared test data (YCB scans, published hands) is not at {SHARED} "
    "(put ../shared beside the clone, or set DRAKE_GRASP_SHARED, to run this test)"
)


def require(path: Path) -> Path:
    """``path``, or skip the test with the reason when it is not there."""
    if not path.exists():
        pytest.skip(f"{path} {_ABSENT}")
    return path


def shared_hand(relative: str) -> Path:
    """A published hand model in ../shared/hands (e.g. ``"allegro_right/allegro_rh.sdf"``), or
    skip."""
    return require(HANDS_DIR / relative)


def ycb_params() -> list:
    """The YCB scans as ``parametrize`` values: one skipped case with the reason when absent
    (pytest's own note for an empty list does not say why it is empty)."""
    if YCB_OBJECTS:
        return YCB_OBJECTS
    return [pytest.param(None, id="ycb", marks=pytest.mark.skip(reason=f"{YCB_DIR} {_ABSENT}"))]


def ycb(prefix: str) -> Path:
    """Path of the YCB object whose file name starts with ``prefix`` (e.g. "006")."""
    require(YCB_DIR)
    matches = [p for p in YCB_OBJECTS if p.name.startswith(prefix)]
    if not matches:
        pytest.skip(f"YCB object {prefix} not found in {YCB_DIR}")
    return matches[0]


YCB_MASSES: dict[str, float] = json.loads((REPO / "benchmarks" / "ycb_masses.json").read_text())[
    "masses"
]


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
    profile = np.array(
        [[0.0, -height / 2]]
        + [[radius, z] for z in np.linspace(-height / 2, height / 2, 21)]
        + [[0.0, height / 2]]
    )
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


# ------------------------------------------------------------------------------------------
# The environment: the hand and decomposition caches live under $DRAKE_GRASP_CACHE.

_OURS = "DRAKE_GRASP"


def _our_environment() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k.startswith(_OURS)}


_ENVIRONMENT_AT_START = _our_environment()


@pytest.fixture(scope="module", autouse=True)
def _environment_is_restored(request):
    """Fails a module (an error at its last teardown) that leaves a DRAKE_GRASP_* variable
    changed for the modules after it, also through a session-scoped fixture of its own."""
    yield
    assert _our_environment() == _ENVIRONMENT_AT_START, (
        f"{request.module.__name__} leaked its environment to the modules after it"
    )


@pytest.fixture(scope="module")
def private_cache(tmp_path_factory) -> Path:
    """A fresh, empty $DRAKE_GRASP_CACHE for the module's tests and module fixtures (list it
    before them), restored when the module ends."""
    with pytest.MonkeyPatch.context() as patch:
        path = tmp_path_factory.mktemp("cache")
        patch.setenv("DRAKE_GRASP_CACHE", str(path))
        yield path
