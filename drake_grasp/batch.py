"""Grasp datasets: every (object, hand, finger count) planned on Dask distributed, written as
one PlanResult JSON per task and a JSON Lines index, resumable, read back with filters.

    rows = dg.batch.plan_many(["objects/"], ["three_finger_hand"], fingers=(2, 3),
                              grasps=5, out="dataset/")          # a LocalCluster of processes
    rows = dg.batch.plan_many(objs, hands, out="dataset/", client=my_client)  # your cluster
    entries = dg.load_dataset("dataset/", hand="three_finger_hand", n_fingers=3)

The dataset folder (it must be on a file system the workers share with the caller):

* ``results/<task>.json``: one :class:`~drake_grasp.planner.PlanResult` per task, written by
  the worker that planned it, atomically (temporary file + ``os.replace``): a file that is
  there is whole.
* ``index.jsonl``: one row per task (:data:`INDEX_FIELDS`), appended and fsynced by the
  calling process alone, as each task ends. A rerun reads it and skips the tasks that have a
  row (a row with an error too, unless ``retry_errors``), so a batch stopped by Ctrl-C or a
  crash resumes where it was. A torn last line (a crash mid-write) or a repeated task is
  dropped by rewriting the index atomically before the batch starts.

A task is identified by the object file's content, the hand model file's content, the finger
count, the number of grasps wanted, the seed and whether it is verified, so a changed mesh is
planned again and the same mesh under another path is not. A task that raises is recorded
with its error (the batch goes on); one that runs longer than ``timeout`` is cancelled, its
worker restarted, and recorded as timed out. A worker that dies (killed, out of memory) has
its tasks rerun elsewhere by Dask; a task that kills workers repeatedly is recorded with
Dask's KilledWorker error. Workers share the hand and decomposition caches
(``$DRAKE_GRASP_CACHE``), whose writes are atomic and unique per process and thread.

Needs the optional extra ``pip install 'drake_grasp[batch]'`` (``dask[distributed]``);
reading a dataset does not.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import json
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ._files import atomic_write
from .errors import InvalidParameterError

#: The index row's fields, in order.
INDEX_FIELDS = (
    "task",
    "object",
    "object_path",
    "file_sha1",
    "mesh_hash",
    "mass",
    "hand",
    "hand_path",
    "n_fingers",
    "grasps_wanted",
    "seed",
    "grasps",
    "verify",
    "verified",
    "seconds",
    "error",
    "error_kind",
    "message",
    "result",
    "worker",
    "finished",
)

#: Mesh file suffixes a directory given as OBJECTS is searched for.
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")

INDEX_NAME = "index.jsonl"
RESULTS_DIR = "results"
RUNNING_DIR = ".running"


class MissingBatchDependencyError(InvalidParameterError, ModuleNotFoundError):
    """``dask[distributed]`` is not installed (the ``batch`` extra)."""


def _distributed() -> Any:
    """The ``distributed`` module, or a clear error naming the extra to install."""
    try:
        import distributed
    except ImportError as error:
        raise MissingBatchDependencyError(
            "batch planning needs Dask distributed, the optional extra 'batch': pip install "
            "'drake_grasp[batch]' (or pip install 'dask[distributed]')"
        ) from error
    return distributed


@dataclass(frozen=True)
class BatchTask:
    """One (object, hand, finger count) of a batch, as shipped to a worker."""

    task: str
    object_path: str
    object_name: str
    file_sha1: str
    mass: float | None
    hand_path: str
    hand_name: str
    n_fingers: int
    grasps_wanted: int
    seed: int
    verify: bool
    config: Any = None  # a PlannerParameters, or None for the default

    @property
    def result(self) -> str:
        """The result file, relative to the dataset folder."""
        return f"{RESULTS_DIR}/{self.task}.json"


@dataclass
class BatchSummary:
    """What :func:`plan_many` did: tasks in the batch, skipped as done, run now, failed,
    timed out; the rows written now; the wall time."""

    total: int = 0
    skipped: int = 0
    ran: int = 0
    failed: int = 0
    timed_out: int = 0
    interrupted: bool = False
    seconds: float = 0.0
    rows: list[dict] = field(default_factory=list)


def _sha1_file(path: Path) -> str:
    digest = hashlib.sha1()
    with path.open("rb") as stream:
        for chunk in iter(lambda: stream.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def collect_objects(
    sources: Iterable[str | Path | tuple[str | Path, float]], masses: dict[str, float] | None = None
) -> list[tuple[Path, float | None]]:
    """The object files named by ``sources`` with their masses (kg, None: from the density).

    A source is a mesh file, a directory (its mesh files, :data:`MESH_SUFFIXES`, sorted, not
    recursive), a text list (``.txt``/``.lst``: one mesh path per line, relative to the list's
    folder, optionally followed by the mass in kg; ``#`` starts a comment), or a
    ``(path, mass)`` pair. ``masses`` maps a file stem to its mass (a list's mass wins).
    Raises InvalidParameterError for a source that does not exist or names nothing."""
    masses = masses or {}
    found: list[tuple[Path, float | None]] = []
    for source in sources:
        mass: float | None = None
        if isinstance(source, tuple):
            source, mass = source
        path = Path(source)
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
            if not files:
                raise InvalidParameterError(f"{path}: no mesh files ({', '.join(MESH_SUFFIXES)})")
            found += [(p, masses.get(p.stem)) for p in files]
        elif path.suffix.lower() in (".txt", ".lst"):
            if not path.exists():
                raise InvalidParameterError(f"object list not found: {path}")
            for number, line in enumerate(path.read_text().splitlines(), 1):
                words = line.split("#", 1)[0].split()
                if not words:
                    continue
                file = Path(words[0]) if Path(words[0]).is_absolute() else path.parent / words[0]
                try:
                    listed = float(words[1]) if len(words) > 1 else masses.get(file.stem)
                except ValueError:
                    raise InvalidParameterError(
                        f"{path}:{number}: expected 'MESH [MASS_KG]', got {line.strip()!r}"
                    ) from None
                found.append((file, listed))
        else:
            found.append((path, mass if mass is not None else masses.get(path.stem)))
    missing = [str(p) for p, _ in found if not p.is_file()]
    if missing:
        raise InvalidParameterError(
            f"object file(s) not found: {', '.join(missing[:5])}"
            + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
        )
    return found


def _hand_path(hand: str | Path) -> Path:
    """A hand model file, or the bundled hand of that name."""
    path = Path(hand)
    if path.is_file():
        return path.resolve()
    if path.suffix == "" and os.sep not in str(hand):
        from . import bundled_hand

        return bundled_hand(str(hand)).resolve()
    raise InvalidParameterError(f"hand model not found: {hand}")


def make_tasks(
    objects: Sequence[tuple[Path, float | None]],
    hands: Sequence[str | Path],
    fingers: Sequence[int],
    grasps: int,
    *,
    seed: int = 0,
    verify: bool = False,
    config: Any = None,
) -> tuple[list[BatchTask], list[str]]:
    """Every (object, hand, n) task, and a note per (hand, n) skipped because the hand has
    fewer than n fingers. A task's name carries a hash of everything it depends on: the
    object and hand files' content, n, the grasps wanted, the seed, verify, the mass and the
    planner configuration."""
    from ._json import jsonable
    from .hands import load_hand
    from .planner import PlannerParameters

    if config is not None and not isinstance(config, PlannerParameters):
        raise InvalidParameterError(f"config must be a PlannerParameters, got {type(config)}")
    settings = jsonable(config.to_dict()) if config is not None else None

    if not isinstance(grasps, int) or grasps < 1:
        raise InvalidParameterError(f"grasps must be an integer >= 1, got {grasps!r}")
    if not fingers or any(not isinstance(n, int) or n < 2 for n in fingers):
        raise InvalidParameterError(f"fingers must be integers >= 2, got {list(fingers)!r}")
    tasks, notes = [], []
    object_hashes = {p: _sha1_file(p) for p, _ in objects}
    for hand in hands:
        hand_path = _hand_path(hand)
        hand_sha1 = _sha1_file(hand_path)
        count = load_hand(hand_path).num_fingers  # cached analysis: fast after the first
        for n in sorted(set(fingers)):
            if n > count:
                notes.append(f"{hand_path.stem} has {count} fingers: no {n}-finger tasks")
                continue
            for path, mass in objects:
                identity = json.dumps(
                    [object_hashes[path], hand_sha1, n, grasps, seed, bool(verify), mass]
                    + ([settings] if settings else [])
                )
                digest = hashlib.sha1(identity.encode()).hexdigest()[:10]
                name = f"{path.stem}__{hand_path.stem}__n{n}__{digest}"
                tasks.append(
                    BatchTask(
                        task=name,
                        object_path=str(path.resolve()),
                        object_name=path.stem,
                        file_sha1=object_hashes[path],
                        mass=mass,
                        hand_path=str(hand_path),
                        hand_name=hand_path.stem,
                        n_fingers=n,
                        grasps_wanted=grasps,
                        seed=seed,
                        verify=bool(verify),
                        config=config,
                    )
                )
    names = [t.task for t in tasks]
    if len(set(names)) != len(names):  # the same file listed twice
        seen: set[str] = set()
        tasks = [t for t in tasks if not (t.task in seen or seen.add(t.task))]
    return tasks, notes


# ---- the index ----------------------------------------------------------------------------


def read_index(out: str | Path) -> tuple[dict[str, dict], bool]:
    """The index's rows by task (the last row of a task wins) and whether the file needs a
    rewrite (a torn or unreadable line, a repeated task)."""
    file = Path(out) / INDEX_NAME
    rows: dict[str, dict] = {}
    dirty = False
    if not file.exists():
        return rows, False
    for line in file.read_text().splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            task = row["task"]
        except (json.JSONDecodeError, KeyError, TypeError):
            dirty = True
            continue
        dirty |= task in rows
        rows[task] = row
    return rows, dirty


def _rewrite_index(out: Path, rows: Iterable[dict]) -> None:
    text = "".join(json.dumps(r, allow_nan=True) + "\n" for r in rows)
    atomic_write(out / INDEX_NAME, text)


class _IndexWriter:
    """Appends whole rows to the index, each flushed and fsynced before the next."""

    def __init__(self, out: Path) -> None:
        self.file = (out / INDEX_NAME).open("a", encoding="utf-8")

    def append(self, row: dict) -> None:
        self.file.write(json.dumps(row, allow_nan=True) + "\n")
        self.file.flush()
        os.fsync(self.file.fileno())

    def close(self) -> None:
        self.file.close()


# ---- the worker side ----------------------------------------------------------------------

_local = threading.local()


def _planner(hand_path: str, config: Any) -> Any:
    """This worker thread's GraspPlanner for a hand and configuration (plants are built per
    object; the hand description comes from the shared cache)."""
    from .planner import GraspPlanner

    planners = getattr(_local, "planners", None)
    if planners is None:
        planners = _local.planners = {}
    key = (hand_path, repr(config))
    if key not in planners:
        planners[key] = GraspPlanner(hand_path, config)
    return planners[key]


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def base_row(task: BatchTask) -> dict:
    """An index row for ``task`` with nothing planned yet."""
    return {
        "task": task.task,
        "object": task.object_name,
        "object_path": task.object_path,
        "file_sha1": task.file_sha1,
        "mesh_hash": None,
        "mass": task.mass,
        "hand": task.hand_name,
        "hand_path": task.hand_path,
        "n_fingers": task.n_fingers,
        "grasps_wanted": task.grasps_wanted,
        "seed": task.seed,
        "grasps": 0,
        "verify": task.verify,
        "verified": None,
        "seconds": {},
        "error": None,
        "error_kind": None,
        "message": "",
        "result": None,
        "worker": None,
        "finished": None,
    }


def run_task(task: BatchTask, out: str) -> dict:
    """Plan one task on this worker: the PlanResult JSON written atomically to
    ``out/results/<task>.json``, and the index row returned. Never raises for a planning
    error: it is the row's ``error`` (``error_kind`` its exception type)."""
    from .objects import load_object

    start = time.perf_counter()
    row = base_row(task)
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    marker = Path(out) / RUNNING_DIR / task.task
    with contextlib.suppress(OSError):
        marker.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(marker, json.dumps({"worker": _worker_address(), "start": time.time()}))
    try:
        obj = load_object(task.object_path, mass=task.mass)
        row["mesh_hash"], row["mass"] = obj.mesh_hash, obj.mass
        planner = _planner(task.hand_path, task.config)
        try:
            result = planner.plan(
                obj, n_fingers=task.n_fingers, num_grasps=task.grasps_wanted, seed=task.seed
            )
        finally:
            planner._systems.clear()  # one object per task: do not keep its plant
        seconds = {
            k: float(v)
            for k, v in result.refinement.seconds.items()
            if k in ("load", "contacts", "plant", "refinement")
        }
        if task.verify and result.grasps:
            from .simulate import verify

            verify_start = time.perf_counter()
            result = result.with_verifications(verify(result, hand=planner.hand, obj=obj))
            seconds["verify"] = time.perf_counter() - verify_start
            row["verified"] = sum(bool(v["passed"]) for v in result.verifications)
        elif task.verify:
            row["verified"] = 0
        (Path(out) / RESULTS_DIR).mkdir(parents=True, exist_ok=True)
        atomic_write(Path(out) / task.result, result.to_json(indent=None))
        row.update(
            grasps=len(result.grasps),
            message=result.refinement.message,
            result=task.result,
            seconds=seconds,
        )
    except Exception as error:  # recorded; the batch goes on
        row["error"] = str(error).strip().splitlines()[0] if str(error).strip() else ""
        row["error_kind"] = type(error).__name__
    finally:
        with contextlib.suppress(OSError):
            marker.unlink()
    row["seconds"]["total"] = time.perf_counter() - start
    row["finished"] = _now()
    return row


def _worker_address() -> str | None:
    try:
        from distributed import get_worker

        return get_worker().address
    except Exception:  # not on a Dask worker (a direct call)
        return None


# ---- the caller side ----------------------------------------------------------------------


def _worker_env() -> dict[str, str]:
    """The environment LocalCluster workers get: this process's drake_grasp first on the
    path (a worktree's code, not an installed copy) and the same cache directory."""
    from .hands.cache import cache_dir

    root = str(Path(__file__).resolve().parents[1])
    path = os.environ.get("PYTHONPATH", "")
    parts = [root] + [p for p in path.split(os.pathsep) if p and p != root]
    return {"PYTHONPATH": os.pathsep.join(parts), "DRAKE_GRASP_CACHE": str(cache_dir())}


def local_cluster(workers: int | None = None) -> Any:
    """A Dask LocalCluster of ``workers`` single-threaded worker processes (default: the core
    count), without a dashboard, whose workers import this drake_grasp."""
    distributed = _distributed()
    import logging

    workers = workers or os.cpu_count() or 1
    if not isinstance(workers, int) or workers < 1:
        raise InvalidParameterError(f"workers must be an integer >= 1, got {workers!r}")
    return distributed.LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
        env=_worker_env(),
    )


def plan_many(
    objects: Iterable[str | Path | tuple[str | Path, float]],
    hands: Sequence[str | Path],
    fingers: Sequence[int] = (3,),
    grasps: int = 5,
    verify: bool = False,
    out: str | Path = "dataset",
    client: Any = None,
    *,
    workers: int | None = None,
    seed: int = 0,
    masses: dict[str, float] | None = None,
    timeout: float | None = None,
    time_budget: float | None = None,
    config: Any = None,
    retry_errors: bool = False,
    progress: bool = True,
    on_row: Callable[[dict], None] | None = None,
    summary: BatchSummary | None = None,
) -> list[dict]:
    """Plan every (object, hand, n) on Dask and write the dataset ``out`` (module docstring).

    Args:
        objects: mesh files, directories, text lists, or (path, mass) pairs
            (:func:`collect_objects`).
        hands: hand model files or bundled hand names ("three_finger_hand").
        fingers: finger counts; a hand with fewer fingers gets no such task.
        grasps: grasps wanted per task (``num_grasps``).
        verify: verify each grasp in the Drake simulation.
        out: the dataset folder.
        client: a ``dask.distributed.Client``; None starts a LocalCluster of ``workers``
            processes for this call.
        seed: the planner's seed (the same for every task).
        masses: object mass (kg) by file stem.
        timeout: seconds a task may run before it is cancelled and recorded as timed out
            (its worker is restarted); None: no limit.
        time_budget: the planner's refinement budget per task (``PlannerParameters.time_budget``,
            replacing ``config``'s).
        config: the :class:`~drake_grasp.planner.PlannerParameters` of every task (default: the
            planner's defaults).
        retry_errors: run again the tasks whose row has an error.
        progress: a tqdm bar on stderr (tasks, throughput, grasps per hour).
        on_row: called with each new row, after it is in the index.
        summary: filled with the counts when given.

    Returns:
        The index rows of every task of this batch (done before, and done now), in task order.
        Ctrl-C cancels the tasks not finished (the index keeps the finished ones) and raises
        KeyboardInterrupt.
    """
    distributed = _distributed()
    start = time.perf_counter()
    summary = summary if summary is not None else BatchSummary()
    if timeout is not None and not timeout > 0:
        raise InvalidParameterError("timeout must be > 0 or None")
    if isinstance(hands, (str, Path)):
        hands = [hands]
    if time_budget is not None:
        from dataclasses import replace

        from .planner import PlannerParameters

        config = replace(config or PlannerParameters(), time_budget=time_budget)
    tasks, notes = make_tasks(
        collect_objects(objects, masses),
        hands,
        list(fingers),
        grasps,
        seed=seed,
        verify=verify,
        config=config,
    )
    out = Path(out)
    (out / RESULTS_DIR).mkdir(parents=True, exist_ok=True)
    (out / RUNNING_DIR).mkdir(exist_ok=True)
    rows, dirty = read_index(out)
    stale = [
        t
        for t, r in rows.items()
        if (retry_errors and r.get("error") is not None)
        or (r.get("error") is None and not (out / str(r.get("result"))).is_file())
    ]
    for task in stale:
        del rows[task]
    if dirty or stale:
        _rewrite_index(out, rows.values())
    todo = [t for t in tasks if t.task not in rows]
    summary.total, summary.skipped = len(tasks), len(tasks) - len(todo)
    for note in notes:
        print(f"drake-grasp batch: {note}", file=sys.stderr)
    own = client is None and bool(todo)
    cluster = None
    writer = _IndexWriter(out)
    bar = None
    try:
        if own:
            cluster = local_cluster(workers)
            client = distributed.Client(cluster, set_as_default=False)
        if progress:
            from tqdm import tqdm

            bar = tqdm(
                total=len(tasks),
                initial=summary.skipped,
                desc="planning",
                unit="task",
                file=sys.stderr,
                dynamic_ncols=True,
            )
        if todo:
            _run(client, todo, out, writer, summary, timeout, bar, on_row)
    except KeyboardInterrupt:
        summary.interrupted = True
        raise
    finally:
        writer.close()
        if bar is not None:
            bar.close()
        if own and client is not None:
            with contextlib.suppress(Exception):
                client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()
        _remove_temporaries(out)
        summary.seconds = time.perf_counter() - start
    final, _ = read_index(out)
    return [final[t.task] for t in tasks if t.task in final]


def _run(
    client: Any,
    todo: list[BatchTask],
    out: Path,
    writer: _IndexWriter,
    summary: BatchSummary,
    timeout: float | None,
    bar: Any,
    on_row: Callable[[dict], None] | None,
) -> None:
    """Submit ``todo``, write each row as its task ends, cancel the ones over ``timeout``."""
    # pure=False: a rerun of the same task in this client is a new computation, not the
    # cached old future; retries=0: a task error is a recorded row, and a dead worker's
    # tasks are rescheduled by the scheduler anyway.
    futures = {
        client.submit(
            run_task, task, str(out), key=f"dg-{task.task}-{time.time_ns()}", pure=False
        ): task
        for task in todo
    }
    pending = set(futures)
    finished = threading.Event()  # set from the client's thread as each future ends
    for future in futures:
        future.add_done_callback(lambda _: finished.set())
    started = time.perf_counter()
    grasps = 0
    try:
        while pending:
            # Wake at least once a second: for the timeouts, and so Ctrl-C is seen at once.
            finished.wait(1.0)
            finished.clear()
            for future in [f for f in pending if f.done()]:
                task = futures[future]
                pending.discard(future)
                row = _row_of(future, task)
                writer.append(row)
                summary.ran += 1
                summary.failed += row["error"] is not None
                summary.rows.append(row)
                grasps += row["grasps"]
                if bar is not None:
                    hours = (time.perf_counter() - started) / 3600
                    bar.set_postfix_str(
                        f"{grasps / hours:.0f} grasps/h, {summary.failed} failed", refresh=False
                    )
                    bar.update(1)
                if on_row is not None:
                    on_row(row)
            if timeout is not None:
                _cancel_overdue(
                    client, futures, pending, out, timeout, writer, summary, bar, on_row
                )
    except BaseException:
        client.cancel(list(pending), force=True)
        raise


def _row_of(future: Any, task: BatchTask) -> dict:
    """The row a finished future stands for: its result, or the error that ended it (a
    worker that kept dying, a cancelled task)."""
    try:
        return future.result()
    except Exception as error:
        row = base_row(task)
        row["error"] = str(error).strip().splitlines()[0] if str(error).strip() else ""
        row["error_kind"] = type(error).__name__
        row["finished"] = _now()
        return row


def _cancel_overdue(
    client: Any,
    futures: dict,
    pending: set,
    out: Path,
    timeout: float,
    writer: _IndexWriter,
    summary: BatchSummary,
    bar: Any,
    on_row: Callable[[dict], None] | None,
) -> None:
    """Cancel the pending tasks whose start marker is older than ``timeout``, record them as
    timed out and restart their workers (a running Python task cannot be stopped otherwise)."""
    now = time.time()
    for future in list(pending):
        task = futures[future]
        marker = out / RUNNING_DIR / task.task
        try:
            info = json.loads(marker.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if now - float(info["start"]) <= timeout:
            continue
        pending.discard(future)
        future.cancel(force=True)
        if info.get("worker"):
            with contextlib.suppress(Exception):
                client.restart_workers([info["worker"]], raise_for_error=False)
        marker.unlink(missing_ok=True)
        row = base_row(task)
        row.update(error=f"timed out after {timeout:g} s", error_kind="Timeout", finished=_now())
        row["seconds"]["total"] = now - float(info["start"])
        writer.append(row)
        summary.ran += 1
        summary.failed += 1
        summary.timed_out += 1
        summary.rows.append(row)
        if bar is not None:
            bar.update(1)
        if on_row is not None:
            on_row(row)


def _remove_temporaries(out: Path) -> None:
    """Temporary result files of tasks whose worker died mid-write, and stale markers."""
    for tmp in (out / RESULTS_DIR).glob(".*.tmp*"):
        with contextlib.suppress(OSError):
            tmp.unlink()
    for marker in (out / RUNNING_DIR).glob("*"):
        with contextlib.suppress(OSError):
            marker.unlink()


# ---- reading a dataset back ---------------------------------------------------------------


@dataclass(frozen=True)
class DatasetEntry:
    """One task of a dataset: its index row, its PlanResult, and the grasps kept by the
    filter (all of them, or only those whose verification passed)."""

    row: dict
    result: Any
    grasps: list

    def to_dict(self) -> dict:
        return asdict(self)


def load_dataset(
    path: str | Path,
    *,
    object: str | None = None,
    hand: str | None = None,
    n_fingers: int | None = None,
    verified: bool | None = None,
    with_errors: bool = False,
) -> list[DatasetEntry]:
    """The tasks of the dataset at ``path`` (:func:`plan_many`'s folder) with their results.

    Filters: ``object`` (file stem), ``hand`` (model stem, e.g. "three_finger_hand"),
    ``n_fingers``; ``verified=True`` keeps only the grasps whose verification passed (tasks
    planned without ``verify`` then keep none), False only those that failed it. Tasks with
    an error have no result: they are left out unless ``with_errors`` (then ``result`` is
    None). Raises InvalidParameterError when ``path`` has no index."""
    from .planner import PlanResult

    folder = Path(path)
    if not (folder / INDEX_NAME).is_file():
        raise InvalidParameterError(f"{folder} is not a drake_grasp dataset (no {INDEX_NAME})")
    rows, _ = read_index(folder)
    entries = []
    for row in rows.values():
        if (
            (object is not None and row.get("object") != object)
            or (hand is not None and row.get("hand") != hand)
            or (n_fingers is not None and row.get("n_fingers") != n_fingers)
        ):
            continue
        if row.get("error") is not None or not row.get("result"):
            if with_errors:
                entries.append(DatasetEntry(row, None, []))
            continue
        result = PlanResult.load(folder / row["result"])
        grasps = list(result.grasps)
        if verified is not None:
            verdicts = result.verifications or [None] * len(grasps)
            grasps = [
                g
                for g, v in zip(grasps, verdicts, strict=True)
                if v is not None and bool(v["passed"]) == verified
            ]
        entries.append(DatasetEntry(row, result, grasps))
    return entries
