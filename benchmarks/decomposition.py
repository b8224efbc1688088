"""Convex-decomposition options for the first plan on a new scan (issue 15): time per 16k-face
YCB scan, pieces, and what the IK and the simulation see at the planned contacts.

    PYTHONPATH=. python benchmarks/decomposition.py [--objects 005 065-a 011 006] \
        [--hand four_finger_hand] [-n 4] [-k 2] [--verify] [--out benchmarks/results/...]

For each object and option: the decomposition is computed cold (no cache), then the planner
plans with those pieces (put in the decomposition's memory cache under the default key, so
the plant, the IK and the verification all use them) and each returned grasp is measured:

* ``gap at contacts``: the signed distance of the union of the pieces at the grasp's contact
  points, which lie on the true mesh: > 0 means the pieces bulge out past the true surface
  there (the simulation, which collides with the pieces, sees the fingertip penetrate by that
  much), < 0 that they fall short (the fingertip floats above them). The table gives the
  largest |value| over the grasps' contacts, in mm.
* ``IK pen``: the largest ``max_penetration`` the IK reports (every hand geometry against the
  pieces, the fingertip spheres against the true mesh).
* grasps returned, and with ``--verify`` passed / returned.

Options: ``coacd`` (the package's defaults), ``coacd-fast`` (fewer tree-search iterations,
coarser sampling, a larger threshold), ``coacd-decimated`` (CoACD on the scan decimated to
3000 faces, fast-simplification), ``vhacd`` (V-HACD 4 through vhacdx, 100k voxels),
``vhacd-fine`` (400k voxels), ``hull`` (one
piece), ``hull-if-right`` (the hull when the hull's signed distance at the contact
pipeline's candidate contacts is within 1 mm of the true surface's, else CoACD: the
decision costs a contact-pipeline run, which the plan makes anyway).

The machine these numbers come from is shared and loaded: times are wall times under load.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import drake_grasp as dg  # noqa: E402
from drake_grasp import decomposition as dec  # noqa: E402

YCB = REPO.parent / "shared" / "objects" / "ycb"
MASSES = json.loads((REPO / "benchmarks" / "ycb_masses.json").read_text())["masses"]
FAST = dec.DecompositionParameters(
    threshold=0.1,
    mcts_iterations=30,
    mcts_nodes=10,
    mcts_max_depth=2,
    resolution=500,
    preprocess_resolution=30,
)


def _coacd(mesh: trimesh.Trimesh, obj: dg.GraspObject) -> tuple[np.ndarray, ...]:
    return dec._run_coacd(mesh, dec.DecompositionParameters())


def _coacd_fast(mesh: trimesh.Trimesh, obj: dg.GraspObject) -> tuple[np.ndarray, ...]:
    return dec._run_coacd(mesh, FAST)


def _coacd_decimated(mesh: trimesh.Trimesh, obj: dg.GraspObject) -> tuple[np.ndarray, ...]:
    import fast_simplification

    ratio = max(0.0, 1.0 - 3000 / len(mesh.faces))
    v, f = fast_simplification.simplify(
        np.asarray(mesh.vertices, np.float32),
        np.asarray(mesh.faces, np.int32),
        target_reduction=ratio,
    )
    return dec._run_coacd(trimesh.Trimesh(v, f, process=False), dec.DecompositionParameters())


def _vhacd(
    mesh: trimesh.Trimesh, obj: dg.GraspObject, resolution: int = 100_000
) -> tuple[np.ndarray, ...]:
    import vhacdx

    parts = vhacdx.compute_vhacd(
        np.asarray(mesh.vertices, float),
        np.asarray(mesh.faces, np.uint32),
        maxConvexHulls=32,
        resolution=resolution,
        maxNumVerticesPerCH=64,
        asyncACD=False,
    )
    return tuple(np.asarray(v, float) for v, _ in parts if len(v) >= 4)


def _vhacd_fine(mesh: trimesh.Trimesh, obj: dg.GraspObject) -> tuple[np.ndarray, ...]:
    return _vhacd(mesh, obj, resolution=400_000)


def _hull(mesh: trimesh.Trimesh, obj: dg.GraspObject) -> tuple[np.ndarray, ...]:
    return (np.asarray(mesh.convex_hull.vertices, float),)


def hull_error_at_candidates(
    obj: dg.GraspObject, hand_planner: dg.GraspPlanner, n_fingers: int, count: int = 30
) -> float:
    """Largest signed distance of the hull at the contact pipeline's first ``count``
    candidates' contact points (on the true surface: 0 where the hull is right), m."""
    from drake_grasp.pipeline import ContactPlanner

    params = hand_planner.hand_parameters(n_fingers)
    plan = ContactPlanner(
        obj, params, hand_planner.config.pipeline.replace(max_grasps_per_thumb_region=2)
    ).plan(n_fingers, num_grasps=count)
    if not plan.grasps:
        return 0.0
    points = np.vstack([g.points for g in plan.grasps])
    return float(np.max(trimesh.proximity.signed_distance(obj.mesh.convex_hull, points)))


def _union_signed_distance(pieces: tuple[np.ndarray, ...], points: np.ndarray) -> np.ndarray:
    """Signed distance (> 0 inside) of the union of the pieces' hulls at ``points``."""
    values = np.full(len(points), -np.inf)
    for piece in pieces:
        hull = trimesh.Trimesh(piece).convex_hull
        values = np.maximum(values, trimesh.proximity.signed_distance(hull, points))
    return values


def measure(prefix: str, options: list[str], hand: str, n: int, k: int, verify: bool) -> list[dict]:
    path = next(YCB.glob(f"{prefix}*.obj"))
    obj = dg.load_object(path, mass=MASSES.get(path.stem))
    # Every candidate against the option's pieces (the hull-first pass would bypass them).
    planner = dg.GraspPlanner(dg.bundled_hand(hand), dg.PlannerParameters(hull_first=False))
    name = f"{obj.mesh_hash}_{dec.DecompositionParameters().key()}"
    rows = []
    coacd: tuple[tuple[np.ndarray, ...], float] | None = None
    for option in options:
        start = time.perf_counter()
        note = ""
        if option == "hull-if-right":
            error = hull_error_at_candidates(obj, planner, n)
            use_hull = error <= 0.001
            note = f"hull error {1000 * error:.1f} mm -> {'hull' if use_hull else 'coacd'}"
            if use_hull:
                pieces = _hull(obj.mesh, obj)
            elif coacd is not None:  # measured above: its pieces, its time added
                pieces = coacd[0]
                start -= coacd[1]
            else:  # the disk cache (or computed and timed now)
                dec._memory.pop(name, None)  # holds the previous option's pieces
                got = dec.convex_pieces(obj.mesh, obj.mesh_hash)
                pieces = got.pieces
                note += "" if not got.from_cache else " (pieces from the cache: time excluded)"
        else:
            pieces = FUNCTIONS[option](obj.mesh, obj)
        seconds = time.perf_counter() - start
        if option == "coacd":
            coacd = (pieces, seconds)
        dec._memory[name] = pieces
        planner._systems.clear()
        plan_start = time.perf_counter()
        result = planner.plan(obj, n_fingers=n, num_grasps=k)
        plan_seconds = time.perf_counter() - plan_start
        gaps = [_union_signed_distance(pieces, g.contact_points) for g in result.grasps]
        gap = max((float(np.max(np.abs(g))) for g in gaps), default=float("nan"))
        row = {
            "object": path.stem,
            "option": option,
            "seconds": seconds,
            "pieces": len(pieces),
            "grasps": len(result.grasps),
            "plan_seconds": plan_seconds,
            "gap_mm": 1000 * gap,
            "ik_penetration_mm": 1000
            * max((g.max_penetration for g in result.grasps), default=float("nan")),
            "note": note,
        }
        if verify and result.grasps:
            verdicts = dg.verify(result, obj=obj)
            row["passed"] = sum(v.passed for v in verdicts)
        rows.append(row)
        print(json.dumps(row), flush=True)
    dec._memory.pop(name, None)
    return rows


FUNCTIONS = {
    "coacd": _coacd,
    "coacd-fast": _coacd_fast,
    "coacd-decimated": _coacd_decimated,
    "vhacd": _vhacd,
    "vhacd-fine": _vhacd_fine,
    "hull": _hull,
}


def table(rows: list[dict]) -> str:
    lines = [
        "| object | option | seconds | pieces | grasps | passed | max gap at contacts mm "
        "| IK pen mm | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['object']} | {r['option']} | {r['seconds']:.1f} | {r['pieces']} | "
            f"{r['grasps']} | {r.get('passed', '-')} | {r['gap_mm']:.2f} | "
            f"{r['ik_penetration_mm']:.2f} | {r['note']} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["005", "065-a", "011", "006"])
    parser.add_argument(
        "--options",
        nargs="+",
        default=["coacd", "coacd-fast", "coacd-decimated", "vhacd", "hull", "hull-if-right"],
    )
    parser.add_argument("--hand", default="four_finger_hand")
    parser.add_argument("-n", type=int, default=4)
    parser.add_argument("-k", type=int, default=2)
    parser.add_argument("--verify", action="store_true")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    rows = [
        r
        for prefix in args.objects
        for r in measure(prefix, args.options, args.hand, args.n, args.k, args.verify)
    ]
    text = table(rows)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
        args.out.with_suffix(".md").write_text(
            "# Convex decomposition options (benchmarks/decomposition.py)\n\n"
            f"hand {args.hand}, n = {args.n}, K = {args.k}; wall times on a shared, loaded "
            "2-core machine\n\n" + text + "\n"
        )


if __name__ == "__main__":
    main()
