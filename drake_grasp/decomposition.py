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

import contextlib
import hashlib
import io
import json
import logging
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from ._files import atomic_write
from .errors import DrakeGraspError, InvalidParameterError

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


def convex_pieces(
    mesh: trimesh.Trimesh,
    key: str | None = None,
    params: DecompositionParameters | None = None,
    *,
    use_cache: bool = True,
    timeout: float | None = None,
) -> ConvexDecomposition:
    """Approximately convex pieces covering ``mesh`` (see the module docstring).

    Args:
        mesh: the object mesh (metres).
        key: the mesh's hash (``GraspObject.mesh_hash``); computed when not given.
        params: CoACD settings.
        use_cache: read and write the disk and memory caches.
        timeout: seconds CoACD may take (None: no limit); CoACD runs in a child process
            that Ctrl-C or the timeout stops at once (DecompositionTimeoutError), caching nothing.
    """
    params = params or DecompositionParameters()
    if params.threshold <= 0 or params.threshold >= 1:
        raise InvalidParameterError(
            f"decomposition threshold must be in (0, 1), got {params.threshold}"
        )
    key = key or mesh_hash(mesh)
    name = cache_name(key, params)
    file = _cache_root() / "convex" / f"{name}.npz"
    if use_cache:
        if name in _memory:
            return ConvexDecomposition(_memory[name], True, 0.0, "cache")
        for source, method in ((SHIPPED_DIR / f"{name}.npz", "shipped"), (file, "cache")):
            cached = _read_pieces(source)
            if cached is not None:
                _memory[name] = cached
                return ConvexDecomposition(cached, True, 0.0, method)
    start = time.perf_counter()
    hull = mesh.convex_hull
    if mesh.is_watertight and mesh.volume > 0 and mesh.volume >= 0.99 * hull.volume:
        pieces: tuple[np.ndarray, ...] = (np.asarray(hull.vertices, float),)
        method = "convex"
    else:
        pieces = _run_coacd(mesh, params, timeout, file.parent if use_cache else None)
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
        if (
            vertices.dtype.kind != "f"
            or vertices.ndim != 2
            or vertices.shape[1] != 3
            or not np.isfinite(vertices).all()
        ):
            raise ValueError("vertices are not finite (N, 3) floats")
        if (
            offsets.dtype.kind not in "iu"
            or offsets.ndim != 1
            or len(offsets) < 2
            or offsets[0] != 0
            or offsets[-1] != len(vertices)
            or np.any(np.diff(offsets) < 4)
        ):
            raise ValueError("offsets do not split the vertices into pieces of >= 4")
        return tuple(np.split(vertices, offsets[1:-1]))
    except Exception as exc:  # any failure to read is a bad entry
        logger.warning(
            "discarding the unreadable decomposition cache %s (%s: %s); it is recomputed",
            file,
            type(exc).__name__,
            exc,
        )
        with contextlib.suppress(OSError):
            file.unlink()
        return None


def cache_name(key: str, params: DecompositionParameters | None = None) -> str:
    """The file stem of a mesh's pieces in the caches: ``<mesh hash>_<parameter hash>``."""
    return f"{key}_{(params or DecompositionParameters()).key()}"


def read_pieces(file: Path) -> tuple[np.ndarray, ...]:
    """The pieces stored in ``file`` by :func:`write_pieces` (read without pickle; an
    unreadable file raises)."""
    with np.load(file, allow_pickle=False) as data:
        vertices, offsets = data["vertices"], data["offsets"]
    return tuple(np.split(vertices, offsets[1:-1]))


def write_pieces(file: Path, pieces: tuple[np.ndarray, ...]) -> None:
    """Store ``pieces`` in ``file`` (.npz: the stacked vertices and the offsets), atomically
    (a unique temporary file beside it, then a rename)."""
    file.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    np.savez(
        buffer,
        vertices=np.vstack(pieces).astype(float),
        offsets=np.cumsum([0] + [len(p) for p in pieces]).astype(np.int64),
    )
    atomic_write(file, buffer.getvalue())


def _write_pieces(file: Path, pieces: tuple[np.ndarray, ...]) -> None:
    """Cache ``pieces`` in ``file`` (:func:`write_pieces`; a failure is logged, not raised)."""
    try:
        write_pieces(file, pieces)
    except OSError as exc:
        logger.warning("could not write the decomposition cache %s: %s", file, exc)


class DecompositionTimeoutError(DrakeGraspError, TimeoutError):
    """CoACD did not finish within the time it was given (the child process was stopped;
    nothing was cached)."""


def _run_coacd(
    mesh: trimesh.Trimesh,
    params: DecompositionParameters,
    timeout: float | None = None,
    work_dir: Path | None = None,
) -> tuple[np.ndarray, ...]:
    """CoACD's pieces of ``mesh``, computed in a child process (:mod:`._coacd_worker`) that
    is killed on Ctrl-C or after ``timeout`` seconds (DecompositionTimeoutError); its files live
    in ``work_dir`` (a temporary directory by default) and are removed in every case."""
    import subprocess
    import sys
    import tempfile

    if timeout is not None and timeout <= 0:
        raise DecompositionTimeoutError("no time was left for CoACD")
    worker = Path(__file__).with_name("_coacd_worker.py")
    if work_dir is not None:
        work_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".coacd-", dir=work_dir) as folder:
        source, target = Path(folder) / "in.npz", Path(folder) / "out.npz"
        log = Path(folder) / "stderr.txt"
        np.savez(
            source,
            vertices=np.asarray(mesh.vertices, float),
            faces=np.asarray(mesh.faces, np.int64),
            params=np.frombuffer(json.dumps(asdict(params)).encode("utf-8"), np.uint8),
        )
        deadline = None if timeout is None else time.monotonic() + max(timeout, 0.0)
        with log.open("wb") as errors:
            child = subprocess.Popen(
                [sys.executable, str(worker), str(source), str(target)],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=errors,
            )
            try:
                # Poll rather than wait() so that Ctrl-C and the deadline are seen at once.
                while child.poll() is None:
                    if deadline is not None and time.monotonic() > deadline:
                        raise DecompositionTimeoutError(
                            f"CoACD did not finish within {timeout:.3g} s"
                        )
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        child.wait(timeout=0.05)
            finally:
                if child.poll() is None:
                    child.kill()
                    child.wait()
        if child.returncode != 0:
            tail = log.read_text(errors="replace").strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(
                f"the convex decomposition (CoACD) failed with exit status "
                f"{child.returncode}: {tail[0]}"
            )
        with np.load(target, allow_pickle=False) as data:
            vertices, offsets = data["vertices"], data["offsets"]
    pieces = (
        [p for p in np.split(vertices, offsets[1:-1]) if len(p) >= 4] if len(offsets) > 1 else []
    )
    if not pieces:
        pieces = [np.asarray(mesh.convex_hull.vertices, float)]
    return tuple(pieces)
