"""A corpus of bad inputs for the command line, made here (no file is shipped).

:data:`FILES` builds each input file into a directory; :data:`CASES` lists the command lines
that use them (``{name}`` is replaced by the path of file ``name``, ``{dir}`` by the directory)
with the exit status and a piece of the one-line message each must give. Every case is run in
a subprocess by ``test_cli_corpus.py``.
"""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
import trimesh

import drake_grasp as dg
from drake_grasp import decomposition
from drake_grasp.hands import cache as hand_cache

REPO = Path(__file__).resolve().parents[2]
MUG = dg.bundled_object("mug")
THREE_FINGER = dg.bundled_hand("three_finger_hand")
BAD_INPUT, NO_GRASP, OK = 2, 1, 0


class Case(NamedTuple):
    """One command line, its exit status and a piece of its stderr (or stdout for status
    0/1), case-insensitive."""

    id: str
    argv: tuple[str, ...]
    status: int
    message: str


def use_private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """The body of a ``private_cache`` fixture: an empty cache directory for the test, the
    in-memory caches emptied meanwhile (``yield from`` it)."""
    root = tmp_path / "cache"
    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(root))
    saved_hands, saved_pieces = dict(hand_cache._memory_cache), dict(decomposition._memory)
    hand_cache._memory_cache.clear()
    decomposition._memory.clear()
    yield root
    hand_cache._memory_cache.clear()
    hand_cache._memory_cache.update(saved_hands)
    decomposition._memory.clear()
    decomposition._memory.update(saved_pieces)


def run_cli(
    argv: list[str], env_extra: dict[str, str] | None = None, **kwargs: Any
) -> subprocess.CompletedProcess:
    """``python -m drake_grasp.cli *argv`` in a subprocess, this checkout first on the path
    (the code under test, not an installed copy)."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
        **(env_extra or {}),
    }
    return subprocess.run(
        [sys.executable, "-m", "drake_grasp.cli", *argv],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        **kwargs,
    )


def _box(extents: tuple[float, float, float] = (0.06, 0.06, 0.06)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents)


def _export(mesh: trimesh.Trimesh, suffix: str) -> Callable[[Path], None]:
    return lambda path: mesh.export(path, file_type=suffix)


def _bytes(data: bytes) -> Callable[[Path], None]:
    return lambda path: path.write_bytes(data)


def _text(text: str) -> Callable[[Path], None]:
    return lambda path: path.write_text(text)


_SQUARE = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], float)
_BOX_OBJ = trimesh.exchange.obj.export_obj(_box())


def _nan_obj() -> str:
    lines = _BOX_OBJ.splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("v "))
    lines[first] = "v nan 0 0"
    return "\n".join(lines) + "\n"


def _inf_obj() -> str:
    return _nan_obj().replace("v nan 0 0", "v inf 0 0")


#: Input files: name -> (file name, builder). Plans derived from the real plan are made by
#: :func:`plan_variants`.
FILES: dict[str, tuple[str, Callable[[Path], None]]] = {
    "empty_stl": ("empty.stl", _bytes(b"")),
    "empty_obj": ("empty.obj", _text("# nothing here\n")),
    "txt": ("mesh.txt", _export(_box(), "obj")),
    "garbage_obj": ("garbage.obj", _bytes(bytes(range(256)) * 16)),
    "garbage_stl": ("garbage.stl", _bytes(bytes(range(256)) * 16)),
    "garbage_ply": ("garbage.ply", _bytes(b"\x13\x37" * 900)),
    "truncated_stl": (
        "truncated.stl",
        _text(
            "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nendloop\nendfacet\nendsolid\n"
        ),
    ),
    "bad_index": ("bad_index.obj", _text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 9\n")),
    "nan_vertex": ("nan_vertex.obj", _text(_nan_obj())),
    "inf_vertex": ("inf_vertex.obj", _text(_inf_obj())),
    "sheet": ("sheet.obj", _export(trimesh.Trimesh(_SQUARE, [[0, 1, 2], [0, 2, 3]]), "obj")),
    "triangle": ("triangle.obj", _export(trimesh.Trimesh(_SQUARE[:3], [[0, 1, 2]]), "obj")),
    "collinear": ("collinear.obj", _text("v 0 0 0\nv 0.05 0 0\nv 0.1 0 0\nf 1 2 3\n")),
    "point_cloud": ("points.obj", _text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n")),
    "box_mm": ("box_mm.stl", _export(_box((60.0, 80.0, 100.0)), "stl")),
    "box_cm": ("box_cm.stl", _export(_box((6.0, 6.0, 8.0)), "stl")),
    "box_tiny": ("box_tiny.stl", _export(_box((0.001, 0.001, 0.001)), "stl")),
    "box_km": ("box_km.stl", _export(_box((5000.0, 5000.0, 5000.0)), "stl")),
    "two_bodies": (
        "two_bodies.stl",
        _export(
            trimesh.util.concatenate([_box(), _box().apply_translation([0.2, 0.0, 0.0])]), "stl"
        ),
    ),
    "ball": ("ball.stl", _export(trimesh.creation.icosphere(3, radius=0.04), "stl")),
    "latin1_obj": ("latin1.obj", _bytes(b"# caf\xe9 (Latin-1)\n" + _BOX_OBJ.encode())),
    "hand_garbage": ("hand.urdf", _bytes(b"\x00\x01garbage")),
    "hand_obj": ("hand.obj", _export(_box(), "obj")),
    "hand_not_xml": ("hand.sdf", _text("<sdf><model name='x'>")),
    "hand_wrong_root": ("hand.xml", _text("<robot name='x'/>")),
    "not_json": ("not_json.json", _text("{this is not json")),
    "null_json": ("null.json", _text("null")),
    "list_json": ("list.json", _text("[1, 2, 3]")),
    "hello_json": ("hello.json", _text('{"hello": 1}')),
    "binary_json": ("binary.json", _bytes(b"\xff\xfe\x00\x01" * 64)),
    "deep_json": ("deep.json", _text("[" * 100000 + "]" * 100000)),
}


def _mutate(plan: dict, change: Callable[[dict], Any]) -> dict:
    data = copy.deepcopy(plan)
    change(data)
    return data


def _grasp(data: dict) -> dict:
    return data["grasps"][0]


#: Changed copies of a real plan: name -> change (in place).
PLAN_VARIANTS: dict[str, Callable[[dict], Any]] = {
    "plan_nan_joint": lambda d: _grasp(d)["joint_positions"].__setitem__(1, math.nan),
    "plan_inf_pose": lambda d: _grasp(d)["X_W_root"][0].__setitem__(3, math.inf),
    "plan_null_joints": lambda d: _grasp(d).__setitem__("joint_positions", None),
    "plan_no_q": lambda d: _grasp(d).pop("q"),
    "plan_q_disagrees": lambda d: _grasp(d)["q"].__setitem__(8, _grasp(d)["q"][8] + 0.3),
    "plan_short_points": lambda d: _grasp(d)["contact_points"].pop(),
    "plan_string_number": lambda d: _grasp(d)["contact_points"][0].__setitem__(0, "0.1"),
    "plan_bad_rotation": lambda d: _grasp(d)["X_W_palm"][0].__setitem__(0, 3.0),
    "plan_negative_mass": lambda d: d["object"].__setitem__("mass", -1.0),
    "plan_no_grasps_key": lambda d: d.pop("grasps"),
    "plan_bad_config": lambda d: d["config"].__setitem__("max_candidates", 0),
    "plan_empty": lambda d: d.__setitem__("grasps", []),
    "plan_object_gone": lambda d: d["object"].__setitem__("source", "/nonexistent/mug.obj"),
}


def build(directory: Path, plan_path: Path) -> dict[str, Path]:
    """Write every input of the corpus into ``directory``; returns name -> path (also
    ``plan``: the valid plan, and the :data:`PLAN_VARIANTS`)."""
    paths: dict[str, Path] = {"plan": plan_path, "mug": MUG, "hand": THREE_FINGER}
    for name, (file_name, make) in FILES.items():
        path = directory / file_name
        make(path)
        paths[name] = path
    plan = json.loads(plan_path.read_text())
    for name, change in PLAN_VARIANTS.items():
        path = directory / f"{name}.json"
        path.write_text(json.dumps(_mutate(plan, change)))
        paths[name] = path
    (directory / "a_directory").mkdir()
    paths["a_directory"] = directory / "a_directory"
    blocker = directory / "blocker"
    blocker.write_text("a file where a directory is expected")
    paths["blocker"] = blocker
    return paths


def _contacts(*args: str) -> tuple[str, ...]:
    return ("contacts", *args)


def _plan(*args: str) -> tuple[str, ...]:
    return ("plan", *args, "--hand", "{hand}", "--no-progress")


def _verify(*args: str) -> tuple[str, ...]:
    return ("verify", *args, "--no-progress")


CASES: list[Case] = [
    # Object files.
    Case("missing_object", _contacts("{dir}/missing.obj"), BAD_INPUT, "not found"),
    Case("object_is_directory", _contacts("{a_directory}"), BAD_INPUT, "is a directory"),
    Case("empty_stl", _contacts("{empty_stl}"), BAD_INPUT, "0 faces"),
    Case("empty_obj", _contacts("{empty_obj}"), BAD_INPUT, "0 faces"),
    Case("unsupported_suffix", _contacts("{txt}"), BAD_INPUT, "unsupported mesh format"),
    Case("binary_garbage_obj", _contacts("{garbage_obj}"), BAD_INPUT, "binary data"),
    Case("binary_garbage_stl", _contacts("{garbage_stl}"), BAD_INPUT, "no triangle could"),
    Case("binary_garbage_ply", _contacts("{garbage_ply}"), BAD_INPUT, "could not read"),
    Case("truncated_ascii_stl", _contacts("{truncated_stl}"), BAD_INPUT, "could not read"),
    Case("face_index_out_of_range", _contacts("{bad_index}"), BAD_INPUT, "could not read"),
    Case("nan_vertex", _contacts("{nan_vertex}"), BAD_INPUT, "NaN or infinite"),
    Case("inf_vertex", _contacts("{inf_vertex}"), BAD_INPUT, "NaN or infinite"),
    Case("flat_sheet", _contacts("{sheet}"), BAD_INPUT, "is flat"),
    Case("single_triangle", _contacts("{triangle}"), BAD_INPUT, "is flat"),
    Case("collinear_triangle", _contacts("{collinear}"), BAD_INPUT, "degenerate"),
    Case("point_cloud", _contacts("{point_cloud}"), BAD_INPUT, "point cloud"),
    Case("no_command", (), BAD_INPUT, "the following arguments are required"),
    Case(
        "unknown_option",
        _contacts("{ball}", "--no-such-option"),
        BAD_INPUT,
        "unrecognized arguments",
    ),
    Case("millimetres", _contacts("{box_mm}"), BAD_INPUT, "--scale 0.001"),
    Case("centimetres", _contacts("{box_cm}"), BAD_INPUT, "--scale 0.01"),
    Case("too_small", _contacts("{box_tiny}"), BAD_INPUT, "too small"),
    Case("kilometres", _contacts("{box_km}"), BAD_INPUT, "pass scale="),
    Case("two_bodies", _contacts("{two_bodies}"), BAD_INPUT, "2 separate bodies"),
    Case("two_bodies_largest", _contacts("{two_bodies}", "--largest-body"), OK, "grasps"),
    Case("latin1_comment_obj", _contacts("{latin1_obj}", "-k", "1"), OK, "grasps"),
    # Object options.
    Case(
        "cog_outside_hull",
        _contacts("{ball}", "--cog", "0.035", "0.035", "0"),
        BAD_INPUT,
        "convex hull",
    ),
    Case("cog_outside_box", _contacts("{ball}", "--cog", "1", "0", "0"), BAD_INPUT, "bounding box"),
    Case("cog_nan", _contacts("{ball}", "--cog", "nan", "0", "0"), BAD_INPUT, "finite"),
    Case("scale_zero", _contacts("{box_mm}", "--scale", "0"), BAD_INPUT, "scale"),
    Case("scale_negative", _contacts("{box_mm}", "--scale", "-0.001"), BAD_INPUT, "scale"),
    Case("scale_nan", _contacts("{box_mm}", "--scale", "nan"), BAD_INPUT, "scale"),
    Case("density_zero", _contacts("{ball}", "--density", "0"), BAD_INPUT, "density"),
    Case("mass_negative", _contacts("{ball}", "--mass", "-1"), BAD_INPUT, "mass"),
    Case("mass_inf", _contacts("{ball}", "--mass", "inf"), BAD_INPUT, "mass"),
    # Planning options.
    Case("one_finger", _contacts("{ball}", "--fingers", "1"), BAD_INPUT, "from 2 to 5"),
    Case("nine_fingers", _contacts("{ball}", "--fingers", "9"), BAD_INPUT, "from 2 to 5"),
    Case(
        "fingers_not_a_number",
        _contacts("{ball}", "--fingers", "three"),
        BAD_INPUT,
        "invalid int value",
    ),
    Case(
        "seed_negative_contacts",
        _contacts("{ball}", "--seed", "-1"),
        BAD_INPUT,
        "seed must be an integer from 0",
    ),
    Case(
        "seed_negative_plan",
        _plan("{mug}", "--seed", "-1"),
        BAD_INPUT,
        "seed must be an integer from 0",
    ),
    Case("seed_huge", _plan("{mug}", "--seed", str(2**40)), BAD_INPUT, "seed"),
    Case("grasps_zero", _contacts("{ball}", "--grasps", "0"), BAD_INPUT, "num_grasps"),
    Case("friction_negative", _contacts("{ball}", "--friction", "-0.5"), BAD_INPUT, "friction"),
    Case("friction_nan", _contacts("{ball}", "--friction", "nan"), BAD_INPUT, "friction"),
    Case(
        "fingertip_radius_zero",
        _contacts("{ball}", "--fingertip-radius", "0"),
        BAD_INPUT,
        "fingertip_radius",
    ),
    Case("time_budget_zero", _plan("{mug}", "--time-budget", "0"), BAD_INPUT, "time_budget"),
    Case("time_budget_nan", _plan("{mug}", "--time-budget", "nan"), BAD_INPUT, "time_budget"),
    Case(
        "max_finger_force_zero",
        _plan("{mug}", "--max-finger-force", "0"),
        BAD_INPUT,
        "max_finger_force",
    ),
    Case(
        "aperture_fraction_two",
        _plan("{mug}", "--aperture-fraction", "2"),
        BAD_INPUT,
        "aperture_fraction",
    ),
    # Hand models.
    Case(
        "hand_missing",
        ("plan", "{mug}", "--hand", "{dir}/none.urdf", "--no-progress"),
        BAD_INPUT,
        "not found",
    ),
    Case(
        "hand_is_directory",
        ("plan", "{mug}", "--hand", "{a_directory}", "--no-progress"),
        BAD_INPUT,
        "not a file",
    ),
    Case(
        "hand_binary",
        ("plan", "{mug}", "--hand", "{hand_garbage}", "--no-progress"),
        BAD_INPUT,
        "hand",
    ),
    Case(
        "hand_wrong_format",
        ("plan", "{mug}", "--hand", "{hand_obj}", "--no-progress"),
        BAD_INPUT,
        ".obj",
    ),
    Case(
        "hand_broken_xml",
        ("plan", "{mug}", "--hand", "{hand_not_xml}", "--no-progress"),
        BAD_INPUT,
        "hand.sdf",
    ),
    Case(
        "hand_wrong_root",
        ("plan", "{mug}", "--hand", "{hand_wrong_root}", "--no-progress"),
        BAD_INPUT,
        "root element",
    ),
    # Outputs (checked before any work).
    Case(
        "json_is_directory",
        _contacts("{ball}", "--json", "{a_directory}"),
        BAD_INPUT,
        "is a directory",
    ),
    Case(
        "json_dev_full", _contacts("{ball}", "--json", "/dev/full"), BAD_INPUT, "not a regular file"
    ),
    Case(
        "json_parent_under_a_file",
        _contacts("{ball}", "--json", "{blocker}/no/such/out.json"),
        BAD_INPUT,
        "is not a directory",
    ),
    Case(
        "json_parent_is_file",
        _contacts("{ball}", "--json", "{blocker}/out.json"),
        BAD_INPUT,
        "is not a directory",
    ),
    Case(
        "json_overwrites_object",
        _contacts("{ball}", "--json", "{ball}"),
        BAD_INPUT,
        "destroy the input",
    ),
    Case(
        "out_equals_html",
        _plan("{mug}", "--out", "{dir}/x.json", "--html", "{dir}/x.json"),
        BAD_INPUT,
        "same file",
    ),
    Case("out_is_directory", _plan("{mug}", "--out", "{a_directory}"), BAD_INPUT, "is a directory"),
    Case(
        "verify_out_without_verify",
        _plan("{mug}", "--verify-out", "{dir}/v.json"),
        BAD_INPUT,
        "needs --verify",
    ),
    Case(
        "verify_out_overwrites_plan",
        _verify("{plan}", "--verify-out", "{plan}"),
        BAD_INPUT,
        "destroy the input",
    ),
    # Result files given to 'verify'.
    Case("verify_missing", _verify("{dir}/none.json"), BAD_INPUT, "not found"),
    Case("verify_directory", _verify("{a_directory}"), BAD_INPUT, "is a directory"),
    Case("verify_not_json", _verify("{not_json}"), BAD_INPUT, "not valid JSON"),
    Case("verify_null", _verify("{null_json}"), BAD_INPUT, "the document is null"),
    Case("verify_list", _verify("{list_json}"), BAD_INPUT, "the document is a list"),
    Case("verify_other_json", _verify("{hello_json}"), BAD_INPUT, "not a drake_grasp plan result"),
    Case("verify_binary", _verify("{binary_json}"), BAD_INPUT, "not UTF-8"),
    Case("verify_deeply_nested", _verify("{deep_json}"), BAD_INPUT, "not valid JSON"),
    Case(
        "verify_nan_joint",
        _verify("{plan_nan_joint}"),
        BAD_INPUT,
        "grasps.0.joint_positions.1: input should be a finite number",
    ),
    Case("verify_inf_pose", _verify("{plan_inf_pose}"), BAD_INPUT, "grasps.0.X_W_root"),
    Case(
        "verify_null_joints", _verify("{plan_null_joints}"), BAD_INPUT, "grasps.0.joint_positions"
    ),
    Case("verify_no_q", _verify("{plan_no_q}"), BAD_INPUT, "grasps.0.q: field required"),
    Case(
        "verify_q_disagrees",
        _verify("{plan_q_disagrees}"),
        BAD_INPUT,
        "q disagrees with joint_positions",
    ),
    Case(
        "verify_short_points",
        _verify("{plan_short_points}"),
        BAD_INPUT,
        "contact_points has 2 entries",
    ),
    Case(
        "verify_string_number",
        _verify("{plan_string_number}"),
        BAD_INPUT,
        "grasps.0.contact_points.0.0",
    ),
    Case("verify_bad_rotation", _verify("{plan_bad_rotation}"), BAD_INPUT, "not a rotation matrix"),
    Case("verify_negative_mass", _verify("{plan_negative_mass}"), BAD_INPUT, "object.mass"),
    Case(
        "verify_no_grasps_key", _verify("{plan_no_grasps_key}"), BAD_INPUT, "grasps: field required"
    ),
    Case(
        "verify_bad_config",
        _verify("{plan_bad_config}"),
        BAD_INPUT,
        "config: InvalidParameterError",
    ),
    Case("verify_empty_plan", _verify("{plan_empty}"), NO_GRASP, "no grasp to verify"),
    Case("verify_object_gone", _verify("{plan_object_gone}"), BAD_INPUT, "not available"),
    Case("verify_grasp_out_of_range", _verify("{plan}", "--grasp", "7"), BAD_INPUT, "out of range"),
    Case(
        "verify_time_step_250x",
        _verify("{plan}", "--time-step", "0.5"),
        BAD_INPUT,
        "time_step 0.5 s",
    ),
    Case("verify_time_step_zero", _verify("{plan}", "--time-step", "0"), BAD_INPUT, "time_step"),
    Case(
        "verify_sim_friction_negative",
        _verify("{plan}", "--sim-friction", "-1"),
        BAD_INPUT,
        "friction",
    ),
    Case(
        "verify_hand_missing", _verify("{plan}", "--hand", "{dir}/none.sdf"), BAD_INPUT, "not found"
    ),
]
