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
The defaults keep a 16k-face YCB scan at a few seconds on two cores **[ours]**.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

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
    name = f"{key}_{params.key()}"
    file = _cache_root() / "convex" / f"{name}.npz"
    if use_cache:
        if name in _memory:
            return ConvexDecomposition(_memory[name], True, 0.0, "cache")
        cached = _read_pieces(file)
        if cached is not None:
            _memory[name] = cached
            return ConvexDecomposition(cached, True, 0.0, "cache")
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
        _write_pieces(file, pieces)
    return ConvexDecomposition(pieces, False, seconds, method)


def _read_pieces(file: Path) -> tuple[np.ndarray, ...] | None:
    """The pieces cached in ``file`` (``vertices`` (N, 3) finite floats, ``offsets`` from 0
    to N, at least 4 vertices a piece; read without pickle), or None when there is no entry.
    An entry that does not read back so (truncated, corrupt, edited) is logged and deleted,
    so it is recomputed once rather than failing every later run."""
    if not file.is_file():
        return None
    try:
        with np.load(file, allow_pickle=False) as data:
            vertices, offsets = data["vertices"], data["offsets"]
        if vertices.dtype.kind != "f" or vertices.ndim != 2 or vertices.shape[1] != 3 \
                or not np.isfinite(vertices).all():
            raise ValueError("vertices are not finite (N, 3) floats")
        if offsets.dtype.kind not in "iu" or offsets.ndim != 1 or len(offsets) < 2 \
                or offsets[0] != 0 or offsets[-1] != len(vertices) \
                or np.any(np.diff(offsets) < 4):
            raise ValueError("offsets do not split the vertices into pieces of >= 4")
        return tuple(np.split(vertices, offsets[1:-1]))
    except Exception as exc:  # any failure to read is a bad entry
        logger.warning("discarding the unreadable decomposition cache %s (%s: %s); it is "
                       "recomputed", file, type(exc).__name__, exc)
        with contextlib.suppress(OSError):
            file.unlink()
        return None


def _write_pieces(file: Path, pieces: tuple[np.ndarray, ...]) -> None:
    """Cache ``pieces`` in ``file`` atomically (a failure is logged, not raised)."""
    from ._files import atomic_write

    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        buffer = io.BytesIO()
        np.savez(buffer, vertices=np.vstack(pieces).astype(float),
                 offsets=np.cumsum([0] + [len(p) for p in pieces]).astype(np.int64))
        atomic_write(file, buffer.getvalue())
    except OSError as exc:
        logger.warning("could not write the decomposition cache %s: %s", file, exc)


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
