"""Convex decomposition of an object mesh for Drake's distance queries, cached by mesh hash.

Drake treats a non-convex ``Mesh`` as its convex hull in pairwise signed distances, penetration
queries and inverse-kinematics collision constraints: a fingertip in a mug's opening or a torus's
hole reads as penetrating. :func:`convex_pieces` splits the object into approximately convex
pieces with CoACD (Wei et al., SIGGRAPH 2022; ``pip install coacd``) whose union approximates the
mesh within ``threshold`` (CoACD's concavity metric, relative to the object's size). A mesh that
is already convex (volume within 1 % of its hull's) is one piece without running CoACD.

The pieces (vertex arrays; Drake takes the convex hull of each) are cached on disk in
``$DRAKE_GRASP_CACHE/convex/<mesh hash>_<parameter hash>.npz`` (default cache directory
``~/.cache/drake_grasp``) and in memory, so a second plant for the same object costs nothing.
The bundled objects' pieces ship with the package (``drake_grasp/data/convex/``, the same file
names, written by ``python -m drake_grasp.data.make_objects``), so their first plan does not
wait for CoACD either.
The defaults keep a 16k-face YCB scan at a few seconds on two cores **[ours]**.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from ._atomic import temp_path
from .errors import InvalidParameterError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class DecompositionParameters:
    """CoACD settings (see the CoACD documentation).

    Attributes:
        threshold: concavity tolerance, relative to the object size (smaller: more pieces).
        max_pieces: merge down to at most this many pieces (-1: no limit).
        resolution: surface sampling resolution of the concavity metric.
        preprocess_resolution: voxel resolution of the manifold pre-processing (scanned meshes
            are not manifold).
        mcts_iterations, mcts_nodes, mcts_max_depth: the cutting-plane tree search.
        max_piece_vertices: vertices per piece hull.
        seed: random seed (the result is deterministic for a seed).
    """

    threshold: float = 0.06
    max_pieces: int = 32
    resolution: int = 1000
    preprocess_resolution: int = 40
    mcts_iterations: int = 80
    mcts_nodes: int = 12
    mcts_max_depth: int = 3
    max_piece_vertices: int = 128
    seed: int = 0

    def key(self) -> str:
        return hashlib.sha1(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:10]


@dataclass(frozen=True)
class ConvexDecomposition:
    """The pieces (each an (n_i, 3) vertex array in the mesh frame), whether they came from
    the cache, and the seconds CoACD took (0 when cached or convex)."""

    pieces: tuple[np.ndarray, ...]
    from_cache: bool
    seconds: float
    method: str


_memory: dict[str, tuple[np.ndarray, ...]] = {}

#: The bundled objects' pieces, named like the disk cache's files.
SHIPPED_DIR = Path(__file__).resolve().parent / "data" / "convex"


def _cache_root() -> Path:
    return Path(os.environ.get("DRAKE_GRASP_CACHE", Path.home() / ".cache" / "drake_grasp"))


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """SHA-1 of a mesh's vertices and faces (the same key as ``GraspObject.mesh_hash``)."""
    digest = hashlib.sha1()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


def convex_pieces(mesh: trimesh.Trimesh, key: str | None = None,
                  params: DecompositionParameters | None = None, *, use_cache: bool = True
                  ) -> ConvexDecomposition:
    """Approximately convex pieces covering ``mesh`` (see the module docstring).

    Args:
        mesh: the object mesh (metres).
        key: the mesh's hash (``GraspObject.mesh_hash``); computed when not given.
        params: CoACD settings.
        use_cache: read and write the disk and memory caches.
    """
    import time

    params = params or DecompositionParameters()
    if params.threshold <= 0 or params.threshold >= 1:
        raise InvalidParameterError(f"decomposition threshold must be in (0, 1), got "
                                    f"{params.threshold}")
    key = key or mesh_hash(mesh)
    name = cache_name(key, params)
    file = _cache_root() / "convex" / f"{name}.npz"
    if use_cache:
        if name in _memory:
            return ConvexDecomposition(_memory[name], True, 0.0, "cache")
        for source, method in ((SHIPPED_DIR / f"{name}.npz", "shipped"), (file, "cache")):
            if not source.exists():
                continue
            try:
                pieces = read_pieces(source)
                _memory[name] = pieces
                return ConvexDecomposition(pieces, True, 0.0, method)
            except (OSError, KeyError, ValueError) as exc:
                logger.warning("ignoring unreadable decomposition cache %s: %s", source, exc)
    start = time.perf_counter()
    hull = mesh.convex_hull
    if mesh.is_watertight and mesh.volume > 0 and mesh.volume >= 0.99 * hull.volume:
        pieces: tuple[np.ndarray, ...] = (np.asarray(hull.vertices, float),)
        method = "convex"
    else:
        pieces = _run_coacd(mesh, params)
        method = "coacd"
    seconds = time.perf_counter() - start
    if use_cache:
        _memory[name] = pieces
        try:
            write_pieces(file, pieces)
        except OSError as exc:
            logger.warning("could not write the decomposition cache %s: %s", file, exc)
    return ConvexDecomposition(pieces, False, seconds, method)


def cache_name(key: str, params: DecompositionParameters | None = None) -> str:
    """The file stem of a mesh's pieces in the caches: ``<mesh hash>_<parameter hash>``."""
    return f"{key}_{(params or DecompositionParameters()).key()}"


def read_pieces(file: Path) -> tuple[np.ndarray, ...]:
    """The pieces stored in ``file`` by :func:`write_pieces`."""
    with np.load(file) as data:
        vertices, offsets = data["vertices"], data["offsets"]
    return tuple(np.split(vertices, offsets[1:-1]))


def write_pieces(file: Path, pieces: tuple[np.ndarray, ...]) -> None:
    """Store ``pieces`` in ``file`` (.npz: the stacked vertices and the offsets), atomically:
    a temporary name unique per process and thread, then a rename, so concurrent workers
    never share a temporary file and readers never see a partial one."""
    file.parent.mkdir(parents=True, exist_ok=True)
    offsets = np.cumsum([0] + [len(p) for p in pieces])
    tmp = temp_path(file, ".npz")
    try:
        np.savez(tmp, vertices=np.vstack(pieces), offsets=offsets)
        os.replace(tmp, file)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _run_coacd(mesh: trimesh.Trimesh, params: DecompositionParameters) -> tuple[np.ndarray, ...]:
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)),
        threshold=params.threshold,
        max_convex_hull=params.max_pieces,
        preprocess_mode="auto",
        preprocess_resolution=params.preprocess_resolution,
        resolution=params.resolution,
        mcts_nodes=params.mcts_nodes,
        mcts_iterations=params.mcts_iterations,
        mcts_max_depth=params.mcts_max_depth,
        max_ch_vertex=params.max_piece_vertices,
        seed=params.seed,
    )
    pieces = []
    for vertices, _faces in parts:
        v = np.asarray(vertices, float)
        if len(v) >= 4 and np.linalg.matrix_rank(v - v.mean(axis=0), tol=1e-9) == 3:
            pieces.append(v)
    if not pieces:
        pieces = [np.asarray(mesh.convex_hull.vertices, float)]
    return tuple(pieces)
