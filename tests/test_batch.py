"""Batch planning (drake_grasp.batch): the index, resuming, errors recorded, the caches shared
by concurrent writers, and real batches on a Dask LocalCluster compared with the
single-process planner."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import trimesh

import drake_grasp as dg
from drake_grasp import batch
from drake_grasp.planner import PlanResult

HANDS = ("three_finger_hand", "two_finger_pinch")


def _write_objects(folder: Path, names: tuple[str, ...] = ("sphere", "box")) -> list[Path]:
    """Small generated objects as OBJ files (fast to plan: a few candidates each)."""
    meshes = {
        "sphere": trimesh.creation.icosphere(subdivisions=3, radius=0.03),
        "box": trimesh.creation.box(extents=(0.04, 0.05, 0.06)),
        "cylinder": trimesh.creation.cylinder(radius=0.025, height=0.08, sections=32),
    }
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names:
        if name == "mug":
            paths.append(dg.bundled_object("mug"))
            continue
        path = folder / f"{name}.obj"
        meshes[name].export(path)
        paths.append(path)
    return paths


def _broken(folder: Path) -> Path:
    path = folder / "broken.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nf 1 2 3\n")  # a face naming a vertex that is not there
    return path


def _same_grasps(row: dict, out: Path) -> None:
    """The batch's result for ``row`` equals the single-process planner's with the same seed."""
    planner = dg.GraspPlanner(dg.bundled_hand(row["hand"]))
    direct = planner.plan(
        dg.load_object(row["object_path"]),
        n_fingers=row["n_fingers"],
        num_grasps=row["grasps_wanted"],
        seed=row["seed"],
    )
    stored = PlanResult.load(out / row["result"])
    assert len(stored.grasps) == len(direct.grasps) == row["grasps"] >= 1, row["task"]
    for a, b in zip(stored.grasps, direct.grasps, strict=True):
        np.testing.assert_allclose(a.joint_positions, b.joint_positions, atol=1e-9)
        np.testing.assert_allclose(a.contact_points, b.contact_points, atol=1e-9)


def _index_lines(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / batch.INDEX_NAME).read_text().splitlines()]


# ---- without a cluster ---------------------------------------------------------------------


def test_objects_from_files_folders_and_lists(tmp_path):
    paths = _write_objects(tmp_path / "objs")
    listing = tmp_path / "list.txt"
    listing.write_text("# name  mass\nobjs/sphere.obj 0.2\n\nobjs/box.obj\n")
    found = batch.collect_objects([listing, tmp_path / "objs", paths[0]], masses={"box": 0.3})
    assert [(p.name, m) for p, m in found] == [
        ("sphere.obj", 0.2),
        ("box.obj", 0.3),
        ("box.obj", 0.3),
        ("sphere.obj", None),
        ("sphere.obj", None),
    ]
    with pytest.raises(dg.InvalidParameterError, match="not found"):
        batch.collect_objects([tmp_path / "nope.obj"])
    listing.write_text("objs/box.obj heavy\n")
    with pytest.raises(dg.InvalidParameterError, match="MESH"):
        batch.collect_objects([listing])


def test_tasks_skip_hands_with_too_few_fingers_and_identify_the_content(tmp_path):
    objects = batch.collect_objects(_write_objects(tmp_path))
    tasks, notes = batch.make_tasks(objects, HANDS, [2, 3], 1)
    assert len(tasks) == 2 * 3 and len({t.task for t in tasks}) == 6
    assert notes == ["two_finger_pinch has 2 fingers: no 3-finger tasks"]
    again, _ = batch.make_tasks(objects, HANDS, [2, 3], 1)
    assert [t.task for t in again] == [t.task for t in tasks]
    other, _ = batch.make_tasks(objects, HANDS, [2, 3], 2)  # another K: other tasks
    assert not {t.task for t in other} & {t.task for t in tasks}


def test_a_broken_mesh_is_an_error_row_not_an_exception(tmp_path):
    (task,), _ = batch.make_tasks(
        batch.collect_objects([_broken(tmp_path)]), ["two_finger_pinch"], [2], 1
    )
    row = batch.run_task(task, str(tmp_path / "ds"))
    assert row["error_kind"] == "ObjectLoadError" and "broken.obj" in row["error"]
    assert row["result"] is None and row["grasps"] == 0
    assert set(row) == set(batch.INDEX_FIELDS)


def test_index_drops_torn_lines_and_repeats_and_load_dataset_filters(tmp_path):
    out = tmp_path / "ds"
    (out / "results").mkdir(parents=True)
    plan = dg.GraspPlanner(dg.bundled_hand("two_finger_pinch")).plan(
        dg.load_object(trimesh.creation.box(extents=(0.04, 0.05, 0.06)), name="box"),
        n_fingers=2,
        num_grasps=1,
    )
    plan.to_json(out / "results" / "a.json")
    good = {
        **{k: None for k in batch.INDEX_FIELDS},
        "task": "a",
        "object": "box",
        "hand": "two_finger_pinch",
        "n_fingers": 2,
        "result": "results/a.json",
        "grasps": 1,
    }
    bad = {**good, "task": "b", "error": "boom", "result": None, "grasps": 0}
    (out / "index.jsonl").write_text(
        json.dumps(bad)
        + "\n"
        + json.dumps(good)
        + "\n"
        + json.dumps(good)
        + "\n"
        + '{"task": "c", "obj'
    )
    rows, dirty = batch.read_index(out)
    assert set(rows) == {"a", "b"} and dirty
    entries = dg.load_dataset(out)
    assert [e.row["task"] for e in entries] == ["a"] and len(entries[0].grasps) == 1
    assert dg.load_dataset(out, hand="other") == []
    assert dg.load_dataset(out, n_fingers=3) == []
    assert dg.load_dataset(out, verified=True)[0].grasps == []  # planned without verify
    assert {e.row["task"]: e.result for e in dg.load_dataset(out, with_errors=True)}["b"] is None
    with pytest.raises(dg.InvalidParameterError, match="not a drake_grasp dataset"):
        dg.load_dataset(tmp_path)


def test_cli_batch_checks_its_dataset_folder_before_planning(tmp_path, capsys):
    """``--out`` is a folder (made when missing; a file there is refused in one line), and
    several ``--hand`` are accepted by the output checks every command runs."""
    from drake_grasp import cli

    parser = cli._build_parser("batch")
    args = parser.parse_args(
        ["batch", "x.obj", "--hand", "a", "--hand", "b", "--out", str(tmp_path / "new" / "ds")]
    )
    cli.check_outputs(args)
    assert (tmp_path / "new" / "ds").is_dir()
    (tmp_path / "file").write_text("")
    status = cli.main(
        [
            "batch",
            str(tmp_path / "file"),
            "--hand",
            "two_finger_pinch",
            "--out",
            str(tmp_path / "file"),
        ]
    )
    assert status == 2 and "a dataset is a folder" in capsys.readouterr().err


def test_without_dask_the_error_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ImportError, match=r"drake_grasp\[batch\]"):
        batch.plan_many([_broken(tmp_path)], ["two_finger_pinch"], fingers=[2], out=tmp_path)


def test_concurrent_cache_writers_never_collide(tmp_path, monkeypatch, caplog):
    """Threads of one worker (and processes) writing the same hand and decomposition cache
    entries at once: no writer fails, and the file read back is whole."""
    from drake_grasp import decomposition
    from drake_grasp.hands import cache

    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    hand = dg.load_hand(dg.bundled_hand("two_finger_pinch"))
    mesh = trimesh.creation.box(extents=(0.04, 0.05, 0.06))
    errors: list[BaseException] = []

    def write() -> None:
        try:
            for _ in range(20):
                cache.write_cache("same-key", hand)
                decomposition.convex_pieces(mesh, key="same-mesh", use_cache=True)
                decomposition._memory.clear()
        except BaseException as error:  # collected for the assertion
            errors.append(error)

    with caplog.at_level(logging.WARNING):
        threads = [threading.Thread(target=write) for _ in range(6)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert not errors
    assert not [r for r in caplog.records if "could not write" in r.getMessage()]
    assert cache.read_cache("same-key").finger_names == hand.finger_names
    assert not list((tmp_path / "hands").glob("*tmp*"))


# ---- on a Dask LocalCluster ----------------------------------------------------------------


def test_batch_on_two_workers_matches_the_planner_records_errors_and_resumes(tmp_path):
    """The one real batch of the default run: 2 objects and a broken mesh, the pinch gripper,
    2 worker processes; then a rerun that does nothing."""
    pytest.importorskip("distributed")
    objects = [*_write_objects(tmp_path / "objs"), _broken(tmp_path / "objs")]
    out = tmp_path / "ds"
    rows = batch.plan_many(
        objects, ["two_finger_pinch"], fingers=[2], grasps=1, out=out, workers=2, progress=False
    )
    assert len(rows) == 3 and len(_index_lines(out)) == 3
    failed = [r for r in rows if r["error"] is not None]
    assert [r["object"] for r in failed] == ["broken"]
    assert failed[0]["error_kind"] == "ObjectLoadError"
    for row in rows:
        if row["error"] is None:
            assert row["mesh_hash"] and row["seconds"]["total"] > 0
            assert str(os.getpid()) not in row["worker"]  # planned in a worker process
            _same_grasps(row, out)
    before = (out / batch.INDEX_NAME).read_bytes()
    summary = batch.BatchSummary()
    again = batch.plan_many(
        objects,
        ["two_finger_pinch"],
        fingers=[2],
        grasps=1,
        out=out,
        progress=False,
        summary=summary,
    )
    assert (summary.skipped, summary.ran) == (3, 0) and again == rows
    assert (out / batch.INDEX_NAME).read_bytes() == before
    assert not list((out / "results").glob(".*tmp*"))


def test_workers_run_this_checkout(tmp_path):
    distributed = pytest.importorskip("distributed")
    with batch.local_cluster(1) as cluster, distributed.Client(cluster) as client:
        files = client.run(lambda: __import__("drake_grasp").__file__)
    assert list(files.values()) == [dg.__file__]


@pytest.mark.slow
def test_full_batch_4_objects_2_hands_2_finger_counts(tmp_path):
    pytest.importorskip("distributed")
    objects = _write_objects(tmp_path / "objs", ("sphere", "box", "cylinder", "mug"))
    out = tmp_path / "ds"
    rows = batch.plan_many(
        objects, HANDS, fingers=[2, 3], grasps=1, out=out, workers=2, progress=False
    )
    assert len(rows) == 4 * 3 and all(r["error"] is None for r in rows)
    for row in rows:
        _same_grasps(row, out)
    summary = batch.BatchSummary()
    batch.plan_many(
        objects, HANDS, fingers=[2, 3], grasps=1, out=out, progress=False, summary=summary
    )
    assert summary.ran == 0 and len(_index_lines(out)) == 12


@pytest.mark.slow
def test_killing_a_worker_mid_batch_loses_and_duplicates_no_row(tmp_path):
    distributed = pytest.importorskip("distributed")
    objects = _write_objects(tmp_path / "objs", ("sphere", "box", "cylinder"))
    out = tmp_path / "ds"
    killed: list[int] = []
    with batch.local_cluster(2) as cluster, distributed.Client(cluster) as client:

        def kill_one(row: dict) -> None:
            if not killed:  # after the first row, kill the worker busy with another task
                busy = [w for w, keys in client.processing().items() if keys]
                pids = client.run(os.getpid, workers=busy[:1] or None)
                pid = next(iter(pids.values()))
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        rows = batch.plan_many(
            objects,
            HANDS,
            fingers=[2, 3],
            grasps=1,
            out=out,
            client=client,
            progress=False,
            on_row=kill_one,
        )
    assert killed
    lines = _index_lines(out)
    assert len(lines) == len(rows) == 3 * 3
    assert len({r["task"] for r in lines}) == len(lines)
    assert all(r["error"] is None and r["grasps"] == 1 for r in rows), rows


@pytest.mark.slow
def test_cli_batch_exit_status_and_rerun(tmp_path):
    pytest.importorskip("distributed")
    objects = tmp_path / "objs"
    _write_objects(objects, ("box",))
    _broken(objects)
    command = [
        sys.executable,
        "-m",
        "drake_grasp.cli",
        "batch",
        str(objects),
        "--hand",
        "two_finger_pinch",
        "--fingers",
        "2",
        "--grasps",
        "1",
        "--out",
        str(tmp_path / "ds"),
        "--workers",
        "1",
        "--no-progress",
    ]
    first = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert first.returncode == 2, first.stderr
    assert "broken" in first.stderr and "1 with an error" in first.stdout
    second = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert "2 done before, 0 now" in second.stdout


@pytest.mark.slow
def test_a_task_over_the_timeout_is_recorded_and_the_batch_goes_on(tmp_path):
    pytest.importorskip("distributed")
    objects = _write_objects(tmp_path / "objs", ("sphere", "box"))
    out = tmp_path / "ds"
    summary = batch.BatchSummary()
    rows = batch.plan_many(
        objects,
        ["three_finger_hand"],
        fingers=[3],
        grasps=3,
        out=out,
        workers=1,
        timeout=0.3,
        progress=False,
        summary=summary,
    )
    assert len(rows) == 2 and summary.timed_out == 2
    assert all(r["error_kind"] == "Timeout" and "0.3 s" in r["error"] for r in rows)
    assert len(_index_lines(out)) == 2
    again = batch.plan_many(
        objects,
        ["three_finger_hand"],
        fingers=[3],
        grasps=3,
        out=out,
        workers=1,
        progress=False,
        retry_errors=True,
    )
    assert all(r["error"] is None and r["grasps"] == 3 for r in again)
    assert len(_index_lines(out)) == 2  # the error rows were replaced, not repeated


def test_cli_batch_on_an_existing_scheduler(tmp_path, capsys):
    """The CLI end to end in the default run (one worker, one small task): --scheduler, the
    output checks, the exit status, the dataset."""
    distributed = pytest.importorskip("distributed")
    from drake_grasp.cli import main

    objects = _write_objects(tmp_path / "objs", ("box",))
    with batch.local_cluster(1) as cluster:
        status = main(
            [
                "batch",
                *map(str, objects),
                "--hand",
                "two_finger_pinch",
                "--fingers",
                "2",
                "--grasps",
                "1",
                "--out",
                str(tmp_path / "ds"),
                "--scheduler",
                cluster.scheduler_address,
                "--no-progress",
            ]
        )
        with distributed.Client(cluster) as client:  # the cluster is still up: not ours to close
            assert len(client.scheduler_info()["workers"]) == 1
    assert status == 0, capsys.readouterr().err
    (row,) = dg.load_dataset(tmp_path / "ds")
    assert row.row["object"] == "box" and len(row.grasps) == 1
