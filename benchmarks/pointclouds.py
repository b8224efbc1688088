"""Benchmark: grasps planned on point clouds, verified against the TRUE mesh (issue 16).

    python benchmarks/pointclouds.py [--objects 005 013 061] [--hands three_finger_hand
                                     human_hand] [-k 2] [--out benchmarks/results/pointclouds]

For each YCB object (../shared/objects/ycb; default a quick subset of 3), resting on a table in
its most stable pose X_WO, Drake's renderer (:mod:`drake_grasp.camera`, 320 x 240, 45 degree
field of view, 1.5 mm depth noise, grazing pixels dropped) takes 6 views around it at 35 degrees
elevation, 0.6 m away. Three inputs are planned, each with its table as the scene:

* ``mesh``: the true mesh in the world frame (the reference);
* ``fused``: the 6 views' clouds together (the table removed by RANSAC, surface nets);
* ``single``: the first view alone, its camera position given (a partial view).

Every input gets the object's measured mass (benchmarks/ycb_masses.json); the grasps (object
frame = the world frame of the clouds) are verified in Drake
(:func:`drake_grasp.simulate.verify_result`) on the TRUE mesh with that mass, so an error in the
reconstruction or in a partial view's CoG estimate shows up as a failed grasp. Printed and
written (``OUT.json``, ``OUT.md``, atomically): per object and input, the reconstruction's
Chamfer and Hausdorff distances to the true surface (mm), the CoG error (mm), the grasps
returned and passed, and how many relied on assumed geometry. With Open3D installed the fused
clouds' Poisson reconstruction is measured too (fidelity only).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

import drake_grasp as dg
from drake_grasp import simulate
from drake_grasp.camera import CameraParameters, orbit_eyes, render_views, resting_pose
from drake_grasp.pointclouds import CloudParameters, assumed_geometry, surface_distances
from drake_grasp.scene import Scene

ROOT = Path(__file__).resolve().parents[1]
YCB = ROOT.parent / "shared" / "objects" / "ycb"
MASSES: dict[str, float] = json.loads((ROOT / "benchmarks" / "ycb_masses.json").read_text())[
    "masses"
]
QUICK = ("005", "013", "061")
INPUTS = ("mesh", "fused", "single")


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(handle, "w") as out:
        out.write(text)
    os.replace(tmp, path)


def inputs_for(path: Path, mass: float) -> tuple[dg.GraspObject, dict]:
    """The true object in the world and the three inputs (object, scene, cloud facts)."""
    true = dg.load_object(path, mass=mass)
    X_WO = resting_pose(true.mesh)
    world = dg.load_object(true.mesh.copy().apply_transform(X_WO), mass=mass, name=path.stem)
    eyes = orbit_eyes(world.mesh.bounds.mean(axis=0), 0.6, 35.0, 6)
    views = render_views(path, X_WO, eyes, CameraParameters(width=320, height=240))
    fused = np.concatenate([v.points for v in views])
    out = {"mesh": (world, Scene(X_WO=np.eye(4), table_height=0.0), {})}
    for label, points, params in (
        ("fused", fused, CloudParameters()),
        ("single", views[0].points, CloudParameters(viewpoint=tuple(views[0].eye))),
    ):
        start = time.perf_counter()
        obj = dg.load_object(points, mass=mass, name=f"{path.stem}_{label}", cloud=params)
        facts = {
            "points": len(points),
            "object_points": len(obj.points),
            "view": obj.view,
            "load_seconds": time.perf_counter() - start,
            "com_error_mm": 1000 * float(np.linalg.norm(obj.com - world.com)),
            "assumed_area": float(obj.mesh.area_faces[obj.assumed_faces].sum() / obj.mesh.area),
            **{f"{k}_mm": 1000 * v for k, v in surface_distances(obj.mesh, world.mesh).items()},
        }
        if label == "fused":
            try:
                poisson = dg.load_object(
                    points, mass=mass, cloud=CloudParameters(reconstruction="poisson")
                )
                facts["poisson"] = {
                    f"{k}_mm": 1000 * v
                    for k, v in surface_distances(poisson.mesh, world.mesh).items()
                }
            except dg.InvalidParameterError:  # no Open3D
                pass
        out[label] = (obj, obj.support_scene(), facts)
    return world, out


def run(args: argparse.Namespace) -> list[dict]:
    rows = []
    for prefix in args.objects:
        (path,) = [p for p in sorted(YCB.glob("*.obj")) if p.name.startswith(prefix)]
        world, inputs = inputs_for(path, MASSES[path.stem])
        for hand_name in args.hands:
            planner = dg.GraspPlanner(
                dg.bundled_hand(hand_name), dg.PlannerParameters(time_budget=args.time_budget)
            )
            radius = planner.hand_parameters(args.fingers).fingertip_radius
            for label in INPUTS:
                obj, scene, facts = inputs[label]
                row = {"object": path.stem, "hand": hand_name, "input": label, **facts}
                try:
                    start = time.perf_counter()
                    result = planner.plan(
                        obj, n_fingers=args.fingers, num_grasps=args.k, scene=scene
                    )
                    row["plan_seconds"] = time.perf_counter() - start
                    verdicts = simulate.verify_result(result, planner.hand, obj=world)
                    reasons = assumed_geometry(
                        obj, np.array([g.contact_points for g in result.grasps]), radius
                    )
                    row.update(
                        returned=len(result.grasps),
                        passed=sum(v.passed for v in verdicts),
                        assumed=sum(bool(r) and "fingertip" in r for r in reasons),
                        assumed_passed=sum(
                            v.passed
                            for v, r in zip(verdicts, reasons, strict=True)
                            if "fingertip" in r
                        ),
                        reasons=[v.reason for v in verdicts],
                        message=(result.refinement.message if not result.grasps else ""),
                    )
                except Exception as error:  # a benchmark row, not a crash of the whole run
                    row.update(
                        returned=0,
                        passed=0,
                        assumed=0,
                        assumed_passed=0,
                        error=f"{type(error).__name__}: {error}",
                    )
                    traceback.print_exc()
                rows.append(row)
                print(_line(row), flush=True)
    return rows


def _line(row: dict) -> str:
    fid = (
        f"{row['chamfer_mm']:6.2f} {row['hausdorff_mm']:6.1f} {row['com_error_mm']:6.1f}"
        if "chamfer_mm" in row
        else f"{'-':>6} {'-':>6} {'-':>6}"
    )
    rate = f"{row['passed'] / row['returned']:.0%}" if row["returned"] else "-"
    return (
        f"| {row['object']:<22} | {row['hand']:<17} | {row['input']:<6} | {fid} | "
        f"{row['returned']:>3} | {row['passed']:>3} | {rate:>4} | {row['assumed']:>3} "
        f"({row['assumed_passed']}) |"
    )


HEADER = (
    "| object | hand | input | Chamfer mm | Hausdorff mm | CoG err mm | returned | "
    "passed | rate | assumed (passed) |\n|---|---|---|---|---|---|---|---|---|---|"
)


def summary(rows: list[dict]) -> str:
    lines = [
        HEADER.replace(
            "| Chamfer mm | Hausdorff mm | CoG err mm |",
            "| Chamfer mm | Hausdorff mm | CoG err mm |",
        ),
        *(_line(r) for r in rows),
        "",
    ]
    for label in INPUTS:
        chosen = [r for r in rows if r["input"] == label]
        returned = sum(r["returned"] for r in chosen)
        passed = sum(r["passed"] for r in chosen)
        with_grasp = sum(r["returned"] > 0 for r in chosen)
        lines.append(
            f"- {label}: {with_grasp}/{len(chosen)} object-hand pairs with a grasp, "
            f"{passed}/{returned} returned grasps pass against the true mesh"
            + (f" ({passed / returned:.0%})" if returned else "")
        )
    poisson = [
        (r["object"], r["poisson"])
        for r in rows
        if r["input"] == "fused" and "poisson" in r and r["hand"] == rows[0]["hand"]
    ]
    for name, p in poisson:
        lines.append(
            f"- {name} fused, Open3D Poisson: Chamfer {p['chamfer_mm']:.2f} mm, "
            f"Hausdorff {p['hausdorff_mm']:.1f} mm"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=list(QUICK))
    parser.add_argument("--hands", nargs="+", default=["three_finger_hand", "human_hand"])
    parser.add_argument("--fingers", "-n", type=int, default=3)
    parser.add_argument("-k", type=int, default=2, help="grasps per input (default 2)")
    parser.add_argument("--time-budget", type=float, default=120.0)
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "pointclouds_quick"
    )
    args = parser.parse_args(argv)
    if not YCB.exists():
        print(f"{YCB} not found: the YCB meshes live in ../shared", file=sys.stderr)
        return 2
    print(HEADER)
    rows = run(args)
    text = summary(rows)
    print(text)
    atomic_write(args.out.with_suffix(".json"), json.dumps(rows, indent=1, default=float))
    atomic_write(
        args.out.with_suffix(".md"),
        "# Point-cloud benchmark (issue 16)\n\n"
        f"`python benchmarks/pointclouds.py {' '.join(argv or sys.argv[1:])}`\n\n" + text + "\n",
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
