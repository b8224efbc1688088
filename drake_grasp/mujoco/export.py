"""Plans in DexGraspBench's input format, so that users can run the benchmark itself.

    drake-grasp export RESULT.json --format dexgraspbench OUT/

**The format** (read from DexGraspBench's main branch: ``src/util/hand_util.py``'s ``MjHO``,
``src/task/eval_func/base.py``, ``src/task/convert_format.py``; the benchmark's own files are not
part of drake_grasp). One grasp per file, ``OUT/graspdata/<object>/<plan>/<k>.npy``, a pickled
dictionary (``np.save`` of a dict; ``np.load(f, allow_pickle=True).item()`` reads it):

* ``pregrasp_qpos``, ``grasp_qpos``, ``squeeze_qpos``: (23,) the hand's MuJoCo qpos for a mocap
  hand: the position and quaternion (w, x, y, z) of the hand model's root frame (the frame of
  Menagerie's ``wonik_allegro/right_hand.xml`` worldbody, which DexGraspBench attaches to its
  mocap body), then the 16 joints in that file's order: ``ffj0..3`` (index), ``mfj0..3``,
  ``rfj0..3``, ``thj0..3``;
* ``obj_path``: the object's folder (absolute), ``obj_pose``: (7,) its pose (position,
  quaternion w x y z; the identity: poses are in the object's frame), ``obj_scale``: 1.0;
* ``grasp_rank``: the grasp's rank in its plan (extra; the benchmark ignores it).

The object folder is what the benchmark reads from an object processed by its MeshProcess:
``urdf/meshes/convex_piece_<k>.obj`` (the convex pieces drake_grasp's plant uses; MjHO makes a
collision geom of every file there), ``info/simplified.json`` with ``mass``, ``density`` and
``scale`` (the benchmark derives the density that gives its own object mass from
``mass / (density scale^3)``, the volume: written as the object's mass, mass / the pieces'
volume, 1.0), and ``mesh/simplified.obj`` (the object mesh).

**The Allegro.** DexGraspBench's Allegro is Menagerie's ``wonik_allegro`` (MJCF); drake_grasp's
is Drake's Allegro SDFormat (links ``algr_rh_*``, as renamed by FRoGGeR). Both come from the same
Allegro URDF: the joints are the same (same axes, zero positions and ranges), and the frames
differ by fixed transforms: Menagerie's ``palm`` body sits 0.095 m along Drake's palm z (at the
finger bases; Drake's palm frame is at the wrist) with the same axes, and is turned by the
quaternion (0, 1, 0, 1)/sqrt(2) (w first: a half turn about (x + z)/sqrt(2)) in its root
frame. Checked by forward
kinematics against that file's kinematics (distal links agree to 1e-3 mm; the README's table).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._deprecation import moved_to
from ..errors import InvalidParameterError
from ..hands import HandDescription

FORMAT = "dexgraspbench"


@dataclass(frozen=True)
class BenchmarkHand:
    """How one of DexGraspBench's hands relates to a drake_grasp hand.

    Attributes:
        name: the benchmark's hand name (its ``config/hand/<name>.yaml``).
        joints: drake_grasp's joint name for each of the benchmark model's joints, in its
            qpos order.
        X_root_palm: 4x4 pose of drake_grasp's root body in the benchmark model's root frame.
    """

    name: str
    joints: tuple[str, ...]
    X_root_palm: np.ndarray


def _allegro_root_palm() -> np.ndarray:
    # Menagerie's palm in its root frame: quaternion w, x, y, z = (0, 1, 0, 1)/sqrt(2), a half
    # turn about (x + z)/sqrt(2).
    R_root_menpalm = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    X_root_menpalm = np.eye(4)
    X_root_menpalm[:3, :3] = R_root_menpalm
    # Drake's palm frame is 0.095 m below Menagerie's palm along z, same axes.
    X_menpalm_palm = np.eye(4)
    X_menpalm_palm[2, 3] = -0.095
    return X_root_menpalm @ X_menpalm_palm


ALLEGRO = BenchmarkHand(
    name="allegro",
    joints=(
        *(f"algr_rh_{f}_{j}" for f in ("if", "mf", "rf") for j in ("axl", "mcp", "pip", "dip")),
        "algr_rh_th_cmc",
        "algr_rh_th_axl",
        "algr_rh_th_mcp",
        "algr_rh_th_ipl",
    ),
    X_root_palm=_allegro_root_palm(),
)
BENCHMARK_HANDS = (ALLEGRO,)


def benchmark_hand(hand: HandDescription) -> BenchmarkHand:
    """The benchmark hand ``hand`` is (by its joint names and root body), or
    InvalidParameterError naming the hands the export supports."""
    for candidate in BENCHMARK_HANDS:
        if set(candidate.joints) == set(hand.joint_names) and hand.root_body == "algr_rh_palm":
            return candidate
    raise InvalidParameterError(
        f"DexGraspBench export supports {[h.name for h in BENCHMARK_HANDS]} (Drake's Allegro "
        f"SDFormat, ../shared/hands/allegro_right/allegro_rh.sdf); {hand.model_path} is not "
        "one of them"
    )


def _quat(R: np.ndarray) -> np.ndarray:
    from .model import _quat as quat

    return quat(R)


def drake_to_benchmark(
    hand: HandDescription, joints: np.ndarray, X_W_root: np.ndarray
) -> np.ndarray:
    """The benchmark's (7 + nj,) qpos of drake_grasp's hand posture (``hand.joint_names``
    order) with its root body at ``X_W_root``."""
    target = benchmark_hand(hand)
    X_W_broot = np.asarray(X_W_root, float) @ np.linalg.inv(target.X_root_palm)
    by_name = dict(zip(hand.joint_names, np.asarray(joints, float), strict=True))
    return np.concatenate(
        [X_W_broot[:3, 3], _quat(X_W_broot[:3, :3]), [by_name[n] for n in target.joints]]
    )


def benchmark_to_drake(hand: HandDescription, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`drake_to_benchmark`: (joints in ``hand.joint_names`` order,
    X_W_root)."""
    from .model import matrix

    target = benchmark_hand(hand)
    qpos = np.asarray(qpos, float)
    if qpos.shape != (7 + len(target.joints),):
        raise InvalidParameterError(
            f"a {target.name} qpos has {7 + len(target.joints)} numbers, got shape {qpos.shape}"
        )
    X_W_root = matrix(qpos[:7]) @ target.X_root_palm
    by_name = dict(zip(target.joints, qpos[7:], strict=True))
    return np.array([by_name[n] for n in hand.joint_names]), X_W_root


def _write_atomic(path: Path, write: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    write(tmp)
    tmp.replace(path)


def export_dexgraspbench(
    result: Any,
    out: str | Path,
    hand: Any = None,
    obj: Any = None,
    *,
    closing: str = "planned",
    tag: str | None = None,
) -> list[Path]:
    """Write ``result``'s grasps (a :class:`~drake_grasp.planner.PlanResult`) in DexGraspBench's
    input format (module docstring) under ``out``; returns the grasp files. ``closing`` is as
    :func:`drake_grasp.mujoco.closing_configurations`: "planned" (the plan's IK pregrasp and
    squeeze), "approach" or "scaled" (0.9 q / 1.1 q, the benchmark's converter). ``tag``
    names the plan's folder (default: ``n<fingers>_seed<seed>``). Every file
    is written atomically."""
    import trimesh

    from ..decomposition import convex_pieces
    from ..simulate import hand_and_object_for
    from .protocol import MujocoParameters, closing_configurations

    hand, obj = hand_and_object_for(result, hand, obj)
    benchmark_hand(hand)
    params = MujocoParameters(closing=closing)
    out = Path(out)
    name = "".join(c if c.isalnum() or c in "-_" else "_" for c in obj.name) or "object"
    folder = (out / "object" / name).resolve()
    pieces = convex_pieces(obj.mesh, obj.mesh_hash or None).pieces
    volume = 0.0
    for k, vertices in enumerate(pieces):
        hull = trimesh.convex.convex_hull(np.asarray(vertices, float))
        volume += float(hull.volume)
        _write_atomic(
            folder / "urdf" / "meshes" / f"convex_piece_{k}.obj",
            lambda p, h=hull: h.export(str(p), file_type="obj"),
        )
    info = {"mass": float(obj.mass), "density": float(obj.mass) / volume, "scale": 1.0}
    _write_atomic(
        folder / "info" / "simplified.json", lambda p: p.write_text(json.dumps(info, indent=1))
    )
    _write_atomic(
        folder / "mesh" / "simplified.obj", lambda p: obj.mesh.export(str(p), file_type="obj")
    )
    tag = tag or f"n{result.n_fingers}_seed{result.seed}"
    files = []
    for k, grasp in enumerate(result.grasps):
        pregrasp, q, squeeze = closing_configurations(grasp, params)
        record = {
            "obj_path": str(folder),
            "obj_pose": np.array([0.0, 0, 0, 1, 0, 0, 0]),
            "obj_scale": 1.0,
            "grasp_rank": int(grasp.rank),
            **{
                f"{stage}_qpos": drake_to_benchmark(hand, joints, grasp.X_W_root)
                for stage, joints in (("pregrasp", pregrasp), ("grasp", q), ("squeeze", squeeze))
            },
        }
        path = out / "graspdata" / name / tag / f"{k}.npy"
        _write_atomic(path, lambda p, r=record: np.save(p, r, allow_pickle=True))
        files.append(path)
    return files


def load_dexgraspbench(path: str | Path) -> dict:
    """One grasp file of :func:`export_dexgraspbench` (or of DexGraspBench) as a dict."""
    data = np.load(Path(path), allow_pickle=True)
    return data.item() if data.shape == () else dict(data)


#: The command-line functions that moved to :mod:`drake_grasp.cli_export`.
_MOVED_TO_CLI = ("add_export_command", "run_export_command")


__getattr__ = moved_to(__name__, _MOVED_TO_CLI, "drake_grasp.cli_export")


__all__ = [
    "ALLEGRO",
    "BenchmarkHand",
    "benchmark_hand",
    "benchmark_to_drake",
    "drake_to_benchmark",
    "export_dexgraspbench",
    "load_dexgraspbench",
]
