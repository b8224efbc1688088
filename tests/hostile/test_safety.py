"""Output and cache safety: a failed write keeps the old result, an unwritable output is found
before any work, a crafted cache entry runs no code, a corrupt one is recomputed, and the
Python API refuses what the command line refuses, with the package's own errors."""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import pickle
import resource
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hostile_corpus import MUG, REPO, THREE_FINGER, run_cli, use_private_cache

import drake_grasp as dg
from drake_grasp import decomposition
from drake_grasp.errors import (
    DegenerateMeshError,
    DisconnectedMeshError,
    MeshUnitsError,
    ResultFileError,
)
from drake_grasp.hands import cache as hand_cache
from drake_grasp.simulate import VerificationParameters, verify_grasp

BALL = trimesh.creation.icosphere(3, radius=0.04)


@pytest.fixture
def private_cache(tmp_path, monkeypatch) -> Iterator[Path]:
    yield from use_private_cache(tmp_path, monkeypatch)


@pytest.fixture
def ball_file(tmp_path) -> Path:
    path = tmp_path / "ball.stl"
    BALL.export(path)
    return path


def _limit_file_size(limit: int):
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


# --------------------------------------------------------------------------------------------
# Atomic writes and the output check.


def test_a_failed_write_keeps_the_old_result(tmp_path, ball_file):
    """--json under a file-size limit smaller than the result: exit 2 in one line, the old
    result byte for byte, no temporary file left."""
    out = tmp_path / "result.json"
    first = run_cli(["contacts", str(ball_file), "-k", "5", "--json", str(out)])
    assert first.returncode == 0, first.stderr
    good = out.read_bytes()
    assert len(good) > 4000
    done = run_cli(
        ["contacts", str(ball_file), "-k", "5", "--json", str(out)],
        preexec_fn=_limit_file_size(2000),
    )
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert "File too large" in done.stderr
    assert out.read_bytes() == good
    json.loads(out.read_text())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ball.stl", "result.json"]


def test_plan_result_to_json_is_atomic(tmp_path):
    """The API's PlanResult.to_json under the same limit: OSError, the old file intact."""
    result = dg.GraspPlanner(THREE_FINGER).plan(
        dg.load_object(MUG), n_fingers=3, num_grasps=1, seed=0
    )
    path = tmp_path / "plan.json"
    result.to_json(path)
    good = path.read_bytes()
    code = (
        "import sys, drake_grasp as dg\n"
        "r = dg.PlanResult.load(sys.argv[1])\n"
        "try:\n    r.to_json(sys.argv[1], indent=4)\n"
        "except OSError as e:\n    print(e.errno); sys.exit(7)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run(
        [sys.executable, "-c", code, str(path)],
        capture_output=True,
        text=True,
        env=env,
        preexec_fn=_limit_file_size(len(good) // 2),
        timeout=120,
    )
    assert done.returncode == 7, done.stderr
    assert path.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]


@contextlib.contextmanager
def _read_only_directory(path: Path):
    """``path`` as a read-only directory: a read-only tmpfs mount as root (root ignores
    permission bits), chmod 555 otherwise; skips when neither can be had."""
    path.mkdir()
    if os.geteuid() != 0:
        path.chmod(0o555)
        try:
            yield path
        finally:
            path.chmod(0o755)
        return
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(path)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a read-only file system as root: {mounted.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=False)


def test_a_read_only_directory_is_refused_before_planning(tmp_path, ball_file):
    with _read_only_directory(tmp_path / "ro") as directory:
        done = run_cli(
            [
                "plan",
                str(ball_file),
                "--hand",
                str(THREE_FINGER),
                "--no-progress",
                "--out",
                str(directory / "plan.json"),
            ]
        )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot create a file in {directory}" in lines[0], lines
    assert done.stdout == ""  # nothing was planned


# --------------------------------------------------------------------------------------------
# Caches.


class _Payload:
    """Unpickling it creates the file ``marker``: code run from a cache entry."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_a_crafted_hand_cache_entry_runs_no_code(private_cache, tmp_path, caplog):
    hand = dg.load_hand(THREE_FINGER)
    entry = hand_cache.cache_file(hand.cache_key)
    assert entry.is_file()
    marker = tmp_path / "code_ran"
    # An npz whose entries are pickles, and a pickle where the old cache kept its entries.
    np.savez(
        entry,
        __meta__=np.array([_Payload(marker)], dtype=object),
        a0=np.array([_Payload(marker)], dtype=object),
    )
    entry.with_suffix(".pkl").write_bytes(pickle.dumps(_Payload(marker)))
    hand_cache._memory_cache.clear()
    with caplog.at_level(logging.WARNING, logger="drake_grasp.hands.cache"):
        again = dg.load_hand(THREE_FINGER)
    assert not marker.exists()
    assert "discarding the unreadable hand cache entry" in caplog.text
    assert again.joint_names == hand.joint_names
    with np.load(entry, allow_pickle=False) as data:  # rewritten, data only
        assert "__meta__" in data.files


def test_a_corrupt_hand_cache_entry_is_recomputed_once(private_cache, caplog):
    hand = dg.load_hand(THREE_FINGER)
    entry = hand_cache.cache_file(hand.cache_key)
    whole = entry.read_bytes()
    for broken in (whole[: len(whole) // 2], b"", b"PK\x03\x04 truncated"):
        entry.write_bytes(broken)
        hand_cache._memory_cache.clear()
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="drake_grasp.hands.cache"):
            again = dg.load_hand(THREE_FINGER)
        assert "discarding" in caplog.text
        assert np.array_equal(again.joint_lower, hand.joint_lower)
        assert entry.read_bytes() == whole  # recomputed and stored again
    hand_cache._memory_cache.clear()
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="drake_grasp.hands.cache"):
        dg.load_hand(THREE_FINGER)
    assert caplog.text == ""  # the next run reads the good entry


def test_a_hand_cache_entry_of_another_key_or_shape_is_refused(private_cache, caplog):
    hand = dg.load_hand(THREE_FINGER)
    other = "0" * 24
    hand_cache.write_cache(other, hand)  # stored under another key than its own ...
    hand_cache.cache_file(other).rename(hand_cache.cache_file(hand.cache_key + "x"))
    assert hand_cache.read_cache(hand.cache_key + "x") is None  # ... is not taken for it
    hand_cache.write_cache("bad", replace(hand, joint_lower=hand.joint_lower[:-1]))
    assert hand_cache.read_cache("bad") is None
    assert not hand_cache.cache_file("bad").exists()


def test_a_corrupt_decomposition_cache_entry_is_recomputed(private_cache, caplog, monkeypatch):
    obj = dg.load_object(MUG)
    # the bundled mug's pieces also ship with the package: look past them to the cache
    monkeypatch.setattr(decomposition, "SHIPPED_DIR", private_cache / "no-shipped-pieces")
    decomposition._memory.clear()
    first = decomposition.convex_pieces(obj.mesh, obj.mesh_hash)
    assert not first.from_cache and len(first.pieces) > 1
    entry = next((private_cache / "convex").glob("*.npz"))
    whole = entry.read_bytes()
    for broken in (whole[: len(whole) // 3], b"\x00" * 64):
        entry.write_bytes(broken)
        decomposition._memory.clear()
        with caplog.at_level(logging.WARNING, logger="drake_grasp.decomposition"):
            again = decomposition.convex_pieces(obj.mesh, obj.mesh_hash)
        assert "discarding the unreadable decomposition cache" in caplog.text
        assert not again.from_cache and len(again.pieces) == len(first.pieces)
    decomposition._memory.clear()
    assert decomposition.convex_pieces(obj.mesh, obj.mesh_hash).from_cache
    # An entry with pieces of fewer than 4 vertices is refused too.
    np.savez(entry, vertices=np.zeros((6, 3)), offsets=np.array([0, 3, 6]))
    decomposition._memory.clear()
    assert not decomposition.convex_pieces(obj.mesh, obj.mesh_hash).from_cache
    assert [p.name for p in entry.parent.iterdir()] == [entry.name]  # no temporary files


def test_patched_urdf_keeps_drake_elements(tmp_path, private_cache):
    """An STL mesh makes the URDF patched (converted to OBJ); the copy Drake parses keeps
    the drake: collision filter group and proximity properties under their namespace."""
    trimesh.creation.box(extents=(0.01, 0.01, 0.01)).export(tmp_path / "tip.stl")
    text = (REPO / "tests" / "data" / "three_finger_hand.urdf").read_text()
    text = text.replace(
        "</robot>",
        """
  <link name="extra">
    <collision name="extra_collision"><geometry><mesh filename="tip.stl"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="0.7"/></drake:proximity_properties>
    </collision>
  </link>
  <joint name="extra_weld" type="fixed"><parent link="palm"/><child link="extra"/></joint>
  <drake:collision_filter_group name="palm_group">
    <drake:member link="palm"/><drake:member link="extra"/>
    <drake:ignored_collision_filter_group name="palm_group"/>
  </drake:collision_filter_group>
</robot>""",
    )
    model = tmp_path / "hand.urdf"
    model.write_text(text)
    from drake_grasp.hands.model_files import prepare_model

    prepared = prepare_model(model)
    assert prepared.path != model.resolve()
    written = prepared.path.read_text()
    assert 'xmlns:drake="http://drake.mit.edu"' in written
    assert '<drake:collision_filter_group name="palm_group">' in written
    assert '<drake:member link="extra" />' in written
    assert '<drake:mu_dynamic value="0.7" />' in written
    assert "tip.stl" not in written


# --------------------------------------------------------------------------------------------
# The Python API.


@pytest.mark.parametrize("resolution", [0, -5, 10**6, 2.5, True])
def test_voxel_resolution_is_checked(resolution):
    with pytest.raises(dg.InvalidParameterError, match="voxel_resolution"):
        dg.load_object(BALL, voxel_resolution=resolution)


def test_flat_and_separate_meshes_raise_package_errors():
    square = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], float)
    with pytest.raises(DegenerateMeshError, match="flat"):
        dg.load_object(trimesh.Trimesh(square, [[0, 1, 2], [0, 2, 3]]))
    two = trimesh.util.concatenate([BALL, BALL.copy().apply_translation([0.0, 0.0, 0.15])])
    with pytest.raises(DisconnectedMeshError, match="2 separate bodies"):
        dg.load_object(two)
    big = trimesh.creation.icosphere(3, radius=0.05).apply_translation([0.0, 0.0, 0.15])
    largest = dg.load_object(trimesh.util.concatenate([BALL, big]), largest_body=True)
    assert np.allclose(largest.com, [0.0, 0.0, 0.15], atol=1e-3)
    assert any("largest of 2 separate bodies" in note for note in largest.notes)


def test_a_hollow_or_nested_body_is_one_body():
    """A mug (its cavity open) and a ball inside a larger shell stay one object each."""
    dg.load_object(MUG)
    shell = trimesh.util.concatenate(
        [trimesh.creation.icosphere(3, radius=0.05), trimesh.creation.icosphere(3, radius=0.045)]
    )
    assert dg.load_object(shell).mass > 0


def test_com_must_lie_in_the_convex_hull():
    with pytest.raises(dg.InvalidParameterError, match="convex hull"):
        dg.load_object(BALL, com=(0.035, 0.035, 0.0))  # inside the bounding box
    ring = trimesh.creation.annulus(r_min=0.02, r_max=0.04, height=0.02)
    assert np.allclose(dg.load_object(ring, com=(0.0, 0.0, 0.0)).com, 0.0)  # in the hole


def test_the_units_hint_makes_the_object_hand_sized():
    for extents, scale in (
        ((6.0, 6.0, 8.0), "0.01"),
        ((60.0, 60.0, 80.0), "0.001"),
        ((30.0, 30.0, 30.0), "0.01"),
        ((300.0, 250.0, 200.0), "0.001"),
    ):
        with pytest.raises(MeshUnitsError, match=f"scale={scale} "):
            dg.load_object(trimesh.creation.box(extents=extents))


def test_seeds_and_counts_must_be_integers():
    planner = dg.GraspPlanner(THREE_FINGER)
    obj = dg.load_object(MUG)
    for kwargs, match in (
        ({"n_fingers": 3.0}, "must be an integer, got 3.0"),
        ({"seed": -1}, "seed must be an integer from 0"),
        ({"seed": 1.5}, "seed must be an integer"),
        ({"num_grasps": True}, "num_grasps must be an integer"),
    ):
        with pytest.raises(dg.DrakeGraspError, match=match):
            planner.plan(obj, **kwargs)
    with pytest.raises(dg.InvalidParameterError, match="seed"):
        dg.plan_contacts(obj, 3, seed=-1)


def test_an_empty_config_is_an_error_not_the_defaults():
    with pytest.raises(dg.InvalidParameterError, match="config must be a PlannerParameters"):
        dg.GraspPlanner(THREE_FINGER, config={})


@pytest.fixture(scope="module")
def mug_result() -> dg.PlanResult:
    result = dg.GraspPlanner(THREE_FINGER).plan(dg.load_object(MUG), n_fingers=3, num_grasps=1)
    assert result.grasps
    return result


def test_plan_result_load_names_the_field(mug_result, tmp_path):
    data = mug_result.to_dict()
    data["grasps"][0]["joint_positions"][0] = math.nan
    with pytest.raises(ResultFileError, match=r"grasps\.0\.joint_positions\.0"):
        dg.PlanResult.from_json(json.dumps(data))
    with pytest.raises(ResultFileError, match="is a directory"):
        dg.PlanResult.load(tmp_path)
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(ResultFileError, match="not UTF-8"):
        dg.PlanResult.load(binary)
    with pytest.raises(ResultFileError, match="null"):
        dg.PlanResult.from_dict(None)
    assert dg.PlanResult.from_json(mug_result.to_json()).to_json() == mug_result.to_json()


def test_nan_joint_positions_never_reach_drake(mug_result):
    """A NaN posture given to verify_grasp in memory is the package's error, not Drake's
    C++ check (which surfaces as SystemExit and kills a host program)."""
    grasp = mug_result.grasps[0]
    bad = replace(grasp, joint_positions=np.full_like(grasp.joint_positions, np.nan))
    try:
        with pytest.raises(dg.InvalidParameterError, match="joint_positions is not finite"):
            verify_grasp(THREE_FINGER, MUG, bad)
    except SystemExit as exit_:  # pragma: no cover - the defect this test guards against
        pytest.fail(f"SystemExit({exit_.code}) from verify_grasp")
    with pytest.raises(dg.InvalidParameterError, match="X_W_root has shape"):
        verify_grasp(THREE_FINGER, MUG, replace(grasp, X_W_root=np.eye(3)))


def test_meaningless_simulation_settings():
    with pytest.raises(dg.InvalidParameterError, match=r"time_step 0\.5 s"):
        VerificationParameters(time_step=0.5)  # 250 x the default
    with pytest.raises(dg.InvalidParameterError, match="fewer than 10 steps"):
        VerificationParameters(time_step=0.01, settle_time=0.05)
    with pytest.warns(UserWarning, match="5x the default"):
        VerificationParameters(time_step=0.01)
