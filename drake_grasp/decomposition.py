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

A decomposition can run in the background (:func:`start_decomposition`: the child process
starts and the caller goes on); :func:`convex_pieces` for the same mesh and settings then
waits for that child instead of starting a second one. The planner starts it when it loads a
new object and plans against the convex hull meanwhile where the hull is right at a
candidate's contacts (:func:`hull_gaps`, :func:`hull_pieces`; ``drake_grasp.planner``), so
the first plan waits for CoACD only when a candidate needs the pieces. A finished child's
pieces are cached when they are asked for, at the end of each plan and at exit
(:func:`collect_finished`); a child still running when the Python process exits is stopped
(nothing is cached from it); a process killed
outright (SIGKILL) leaves its child to finish on its own, writing only to its temporary
folder (``convex/.coacd-*``).
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import io
import json
import logging
import os
import threading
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
            A decomposition :func:`start_decomposition` started is waited for up to
            ``timeout`` seconds instead (DecompositionTimeoutError leaves it running).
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
    job = _running_job(name) if use_cache else None
    if job is not None:
        # Started by start_decomposition: wait for it (a timeout leaves it running).
        try:
            pieces: tuple[np.ndarray, ...] = job.wait(timeout)
        except DecompositionTimeoutError:
            raise
        except BaseException:  # failed (or Ctrl-C while waiting): a later call starts anew
            with _running_lock:
                _running.pop(name, None)
            job.cancel()
            raise
        with _running_lock:
            _running.pop(name, None)
        method, seconds = "coacd", time.perf_counter() - job.started
    elif is_convex(mesh):
        pieces, method = (np.asarray(mesh.convex_hull.vertices, float),), "convex"
        seconds = time.perf_counter() - start
    else:
        pieces = _run_coacd(mesh, params, timeout, file.parent if use_cache else None)
        method, seconds = "coacd", time.perf_counter() - start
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


def is_convex(mesh: trimesh.Trimesh) -> bool:
    """Whether ``mesh`` is closed and fills its convex hull to within 1 % of the hull's volume
    (it is then its own single piece, without CoACD)."""
    return bool(
        mesh.is_watertight and mesh.volume > 0 and mesh.volume >= 0.99 * mesh.convex_hull.volume
    )


def hull_pieces(mesh: trimesh.Trimesh) -> ConvexDecomposition:
    """The convex hull of ``mesh`` as a one-piece decomposition (method ``"hull"``): what
    the planner's inverse kinematics collides the hand with while, or instead of, waiting
    for the pieces. It contains the object, so a clearance measured against it is a lower
    bound of the clearance to the object."""
    return ConvexDecomposition((np.asarray(mesh.convex_hull.vertices, float),), False, 0.0, "hull")


def hull_gaps(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Distances (m, >= 0) from each of ``points`` (on the true surface, so inside or on the
    convex hull) to the boundary of ``mesh``'s convex hull: how far the hull is from the true
    surface there. For a point inside a convex polytope this is the smallest distance to the
    planes of its facets, -max_k (n_k . p + d_k), with outward unit normals n_k; points
    outside (within round-off) read 0."""
    points = np.atleast_2d(np.asarray(points, float))
    if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
        raise InvalidParameterError(f"hull_gaps needs finite (n, 3) points, got {points.shape}")
    equations = _hull_equations(mesh)
    signed = points @ equations[:, :3].T + equations[:, 3]
    return np.maximum(-signed.max(axis=1), 0.0)


def _hull_equations(mesh: trimesh.Trimesh) -> np.ndarray:
    """The facet planes (n_x, n_y, n_z, d) of ``mesh``'s convex hull, outward unit normals
    (trimesh caches the hull with the mesh and drops it when the mesh changes)."""
    hull = mesh.convex_hull
    normals = np.asarray(hull.face_normals, float)
    return np.column_stack([normals, -np.einsum("ij,ij->i", normals, hull.triangles[:, 0])])


class BackgroundDecomposition:
    """CoACD of one mesh running in a child process (:mod:`._coacd_worker`) while the caller
    goes on. :meth:`wait` returns the pieces (or raises, see there); :meth:`cancel` stops the
    child. The child's files live in a temporary folder under ``work_dir`` (the system's
    temporary directory by default), removed when the result is read or the child stopped."""

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        params: DecompositionParameters,
        work_dir: Path | None = None,
    ) -> None:
        import subprocess
        import sys
        import tempfile

        if work_dir is not None:
            work_dir.mkdir(parents=True, exist_ok=True)
        self.started = time.perf_counter()
        self._lock = threading.Lock()
        self._pieces: tuple[np.ndarray, ...] | None = None
        self._error: BaseException | None = None
        self._folder = Path(tempfile.mkdtemp(prefix=".coacd-", dir=work_dir))
        self._hull = np.asarray(mesh.convex_hull.vertices, float)
        source = self._folder / "in.npz"
        np.savez(
            source,
            vertices=np.asarray(mesh.vertices, float),
            faces=np.asarray(mesh.faces, np.int64),
            params=np.frombuffer(json.dumps(asdict(params)).encode("utf-8"), np.uint8),
        )
        self._errors = (self._folder / "stderr.txt").open("wb")
        self._child = subprocess.Popen(
            [
                sys.executable,
                str(Path(__file__).with_name("_coacd_worker.py")),
                str(source),
                str(self._folder / "out.npz"),
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=self._errors,
        )

    def done(self) -> bool:
        """Whether the child has exited (its result, or its failure, is ready)."""
        return self._pieces is not None or self._error is not None or self._child.poll() is not None

    def wait(self, timeout: float | None = None) -> tuple[np.ndarray, ...]:
        """The pieces, waiting up to ``timeout`` seconds (None: no limit) for the child.
        DecompositionTimeoutError when it has not finished by then (it goes on running);
        RuntimeError when CoACD failed. Several threads may wait at once."""
        import subprocess

        if timeout is not None and timeout <= 0 and not self.done():
            raise DecompositionTimeoutError("no time was left for CoACD")
        deadline = None if timeout is None else time.monotonic() + timeout
        if not self._lock.acquire(timeout=-1 if timeout is None else max(timeout, 0.0)):
            raise DecompositionTimeoutError(f"CoACD did not finish within {timeout:.3g} s")
        try:
            if self._pieces is None and self._error is None:
                # Poll rather than wait() so that Ctrl-C and the deadline are seen at once.
                while self._child.poll() is None:
                    if deadline is not None and time.monotonic() > deadline:
                        raise DecompositionTimeoutError(
                            f"CoACD did not finish within {timeout:.3g} s"
                        )
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        self._child.wait(timeout=0.05)
                try:
                    self._pieces = self._collect()
                except RuntimeError as error:
                    self._error = error
                finally:
                    self._cleanup()
            if self._error is not None:
                raise self._error
            assert self._pieces is not None
            return self._pieces
        finally:
            self._lock.release()

    def cancel(self) -> None:
        """Stop the child (if it still runs) and remove its files."""
        if self._child.poll() is None:
            self._child.kill()
            self._child.wait()
        self._cleanup()

    def _collect(self) -> tuple[np.ndarray, ...]:
        """The finished child's pieces (its hull when it kept none)."""
        self._errors.close()
        if self._child.returncode != 0:
            log = (self._folder / "stderr.txt").read_text(errors="replace")
            tail = log.strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(
                f"the convex decomposition (CoACD) failed with exit status "
                f"{self._child.returncode}: {tail[0]}"
            )
        with np.load(self._folder / "out.npz", allow_pickle=False) as data:
            vertices, offsets = data["vertices"], data["offsets"]
        pieces = (
            [p for p in np.split(vertices, offsets[1:-1]) if len(p) >= 4]
            if len(offsets) > 1
            else []
        )
        return tuple(pieces) if pieces else (self._hull,)

    def _cleanup(self) -> None:
        import shutil

        self._errors.close()
        shutil.rmtree(self._folder, ignore_errors=True)


#: Decompositions start_decomposition started and no convex_pieces call has collected yet,
#: by cache name.
_running: dict[str, BackgroundDecomposition] = {}
_running_lock = threading.Lock()


def _running_job(name: str) -> BackgroundDecomposition | None:
    with _running_lock:
        return _running.get(name)


def start_decomposition(
    mesh: trimesh.Trimesh,
    key: str | None = None,
    params: DecompositionParameters | None = None,
) -> BackgroundDecomposition | None:
    """Start the decomposition of ``mesh`` in the background and return at once: the job,
    or None when there is nothing to start (the pieces are cached or shipped, the mesh is
    convex, or a job for it already runs). :func:`convex_pieces` with the same mesh and
    ``params`` collects the result (waiting for it) and caches it."""
    params = params or DecompositionParameters()
    key = key or mesh_hash(mesh)
    name = cache_name(key, params)
    if name in _memory or (SHIPPED_DIR / f"{name}.npz").is_file():
        return None
    if (_cache_root() / "convex" / f"{name}.npz").is_file() or is_convex(mesh):
        return None
    with _running_lock:
        if name in _running:
            return None
        job = BackgroundDecomposition(mesh, params, _cache_root() / "convex")
        _running[name] = job
    logger.info("decomposing %s in the background", name)
    return job


def decomposition_pending(
    mesh: trimesh.Trimesh, key: str | None = None, params: DecompositionParameters | None = None
) -> bool:
    """Whether a background decomposition of ``mesh`` (with ``params``) is still running."""
    name = cache_name(key or mesh_hash(mesh), params)
    job = _running_job(name)
    return job is not None and not job.done()


def collect_finished() -> int:
    """Cache (memory and disk) the pieces of every background decomposition whose child has
    finished, without waiting for the others; returns how many were cached. A failed child
    is logged and forgotten."""
    with _running_lock:
        finished = [(name, job) for name, job in _running.items() if job.done()]
    cached = 0
    for name, job in finished:
        try:
            pieces = job.wait()
        except RuntimeError as error:
            logger.warning("the background decomposition %s failed: %s", name, error)
        else:
            _memory[name] = pieces
            _write_pieces(_cache_root() / "convex" / f"{name}.npz", pieces)
            cached += 1
        with _running_lock:
            _running.pop(name, None)
    return cached


@atexit.register
def _stop_background_decompositions() -> None:
    """At exit: cache what the finished children computed, stop the others (none outlives
    the interpreter)."""
    collect_finished()
    with _running_lock:
        jobs = list(_running.values())
        _running.clear()
    for job in jobs:
        job.cancel()


def _run_coacd(
    mesh: trimesh.Trimesh,
    params: DecompositionParameters,
    timeout: float | None = None,
    work_dir: Path | None = None,
) -> tuple[np.ndarray, ...]:
    """CoACD's pieces of ``mesh``, computed in a child process (:class:`BackgroundDecomposition`)
    that is killed on Ctrl-C or after ``timeout`` seconds (DecompositionTimeoutError); its files
    live in ``work_dir`` (a temporary directory by default) and are removed in every case."""
    if timeout is not None and timeout <= 0:
        raise DecompositionTimeoutError("no time was left for CoACD")
    job = BackgroundDecomposition(mesh, params, work_dir)
    try:
        return job.wait(timeout)
    finally:
        job.cancel()
