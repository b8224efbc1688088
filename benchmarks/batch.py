"""Batch planning benchmark (issue 15): YCB objects x the shipped hands, n = 3, 4, on Dask.

    PYTHONPATH=. python benchmarks/batch.py [--objects 005 013 ...] [--hands four_finger_hand
        ...] [--fingers 3 4] [-k 1] [--workers 1 2] [--out benchmarks/results/batch]
    PYTHONPATH=. python benchmarks/batch.py --replay DATASET/   # the stop rule on a dataset

Measures, each in its own table:

* wall time of the same batch with 1 and 2 worker processes (a LocalCluster; the hand and
  decomposition caches warm, each run in a fresh dataset folder), the speed-up, and grasps
  per hour;
* first-plan latency per object and option (``--latency-options``: ``pieces``, every
  candidate against the convex pieces, ``hull-first``, the hull's own candidates first, or
  ``hull-tips``, the default, the off-hull ones against the hull too): cold (an empty
  cache: the decomposition starts in the background with the plan) and warm (cached; a new
  planner, so the plants are built again), whether both gave the same grasps, what the IK
  and the simulation see at the contacts, and with ``--verify`` the verified pass rate;
* time to "no" on the objects and hands that get no grasp, and on a too-heavy (0.73 kg wood
  block) and a too-big (40 cm) box.

``--replay`` reads a dataset planned with ``fast_no`` (PlanResult JSONs with the
refinement's failure lists, K = 1) and tells, per task, after how many candidates the stop
rule of :mod:`drake_grasp.reach` fires, and for the tasks that found a grasp whether it would
have fired before the first one: the check that the objects that get grasps still get them.

The machine is shared with other engineers' jobs: times are wall times under that load, which
changes during a run; the figures say so next to them.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import drake_grasp as dg  # noqa: E402
from drake_grasp import batch, reach  # noqa: E402
from drake_grasp.planner import RefinementReport  # noqa: E402

YCB = REPO.parent / "shared" / "objects" / "ycb"
MASSES = json.loads((REPO / "benchmarks" / "ycb_masses.json").read_text())["masses"]
QUICK = ["005", "013", "061", "077"]


def _load() -> str:
    return "load average " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def ycb_paths(prefixes: list[str]) -> list[Path]:
    return [next(YCB.glob(f"{p}*.obj")) for p in prefixes]


def throughput(
    objects: list[Path], hands: list[str], fingers: list[int], k: int, workers: list[int]
) -> list[dict]:
    rows = []
    for count in workers:
        out = Path(tempfile.mkdtemp(prefix=f"dg-batch-{count}w-"))
        load = _load()
        start = time.perf_counter()
        summary = batch.BatchSummary()
        result = batch.plan_many(
            objects,
            hands,
            fingers=fingers,
            grasps=k,
            out=out,
            workers=count,
            masses=MASSES,
            progress=False,
            summary=summary,
        )
        wall = time.perf_counter() - start
        grasps = sum(r["grasps"] for r in result)
        rows.append(
            {
                "workers": count,
                "tasks": len(result),
                "grasps": grasps,
                "wall_s": wall,
                "task_s": sum(r["seconds"].get("total", 0) for r in result),
                "grasps_per_hour": 3600 * grasps / wall,
                "load_before": load,
                "load_after": _load(),
                "errors": sum(r["error"] is not None for r in result),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
        shutil.rmtree(out, ignore_errors=True)
    return rows


LATENCY_OPTIONS = {
    # PlannerParameters.hull_first: every candidate against the pieces (main's order: the
    # plan waits for the decomposition before the first IK), or the hull's candidates first.
    "pieces": {"hull_first": False},
    "hull-first": {"hull_first": True, "hull_tips_on_surface": False},
    # PlannerParameters.hull_tips_on_surface: the off-hull candidates against the hull too,
    # fingertips on the true surface, before any wait for the pieces.
    "hull-tips": {"hull_first": True, "hull_tips_on_surface": True},
}


def _fresh_cache(label: str) -> Path:
    """A new, empty $DRAKE_GRASP_CACHE (and an empty decomposition memory cache)."""
    from drake_grasp import decomposition

    folder = Path(tempfile.mkdtemp(prefix=f"dg-latency-{label}-"))
    os.environ["DRAKE_GRASP_CACHE"] = str(folder)
    decomposition._memory.clear()
    return folder


def _contact_measures(obj: dg.GraspObject, result: dg.PlanResult) -> dict:
    """What the IK and the simulation see at the returned grasps: the IK's largest
    penetration; the fingertip spheres' largest penetration into the true mesh (radius minus
    the signed distance of the centre, > 0 inside); the largest |signed distance| of the
    union of the convex pieces (the simulation's collision geometry) at the contacts, which
    lie on the true mesh (mm)."""
    import numpy as np
    import trimesh

    from drake_grasp import decomposition

    pieces = decomposition.convex_pieces(obj.mesh, obj.mesh_hash).pieces
    hulls = [trimesh.Trimesh(v).convex_hull for v in pieces]
    tip_pen, gap = 0.0, 0.0
    hand = dg.load_hand(result.hand_info["model_path"])
    for g in result.grasps:
        radii = np.array([hand.finger(f).radius for f in g.fingers])
        outside = -trimesh.proximity.signed_distance(obj.mesh, g.sphere_centers)
        tip_pen = max(tip_pen, float(np.max(radii - outside)))
        union = np.max([trimesh.proximity.signed_distance(h, g.contact_points) for h in hulls], 0)
        gap = max(gap, float(np.max(np.abs(union))))
    return {
        "ik_pen_mm": 1000 * max((g.max_penetration for g in result.grasps), default=0.0),
        "tip_pen_mm": 1000 * tip_pen,
        "gap_mm": 1000 * gap,
    }


def first_plan_latency(
    objects: list[Path], hand: str, n: int, k: int, options: list[str], verify: bool
) -> list[dict]:
    """Per object and option (LATENCY_OPTIONS), back to back: the first plan with an empty
    cache (cold: CoACD has not run; a new process state for the decomposition), then, once
    the pieces are cached, the same plan with a new planner (warm: the plants are built
    again); whether both returned the same grasps; what the IK and the simulation see; and,
    with ``verify``, how many of the returned grasps pass the physics verification."""
    import numpy as np

    from drake_grasp import decomposition

    rows = []
    previous = os.environ.get("DRAKE_GRASP_CACHE")
    try:
        for path in objects:
            obj = dg.load_object(path, mass=MASSES.get(path.stem))
            for option in options:
                cache = _fresh_cache(option)
                config = dg.PlannerParameters(**LATENCY_OPTIONS[option])
                row: dict = {"object": path.stem, "option": option, "hand": hand, "n": n}
                results = {}
                for label in ("cold", "warm"):
                    if label == "warm":  # the pieces cached (the wait is not timed)
                        decomposition.convex_pieces(obj.mesh, obj.mesh_hash)
                    row[f"load_{label}"] = _load()
                    planner = dg.GraspPlanner(dg.bundled_hand(hand), config)
                    start = time.perf_counter()
                    result = planner.plan(obj, n_fingers=n, num_grasps=k)
                    row[label] = time.perf_counter() - start
                    seconds = result.refinement.seconds
                    row[f"{label}_wait"] = seconds.get("decomposition_wait", 0.0)
                    results[label] = result
                cold, warm = results["cold"], results["warm"]
                row["grasps"] = len(cold.grasps)
                row["hull_grasps"] = cold.refinement.hull_refined
                row["tips_grasps"] = cold.refinement.hull_tips_refined
                row["same"] = [g.contact.rank for g in cold.grasps] == [
                    g.contact.rank for g in warm.grasps
                ] and all(
                    np.allclose(a.joint_positions, b.joint_positions, atol=1e-6)
                    for a, b in zip(cold.grasps, warm.grasps, strict=True)
                )
                row["ranks"] = [g.contact.rank for g in cold.grasps]
                row.update(_contact_measures(obj, cold))
                if verify and cold.grasps:
                    verdicts = dg.verify(cold, obj=obj)
                    row["passed"] = sum(v.passed for v in verdicts)
                row["extra_s"] = row["cold"] - row["warm"]
                rows.append(row)
                print(json.dumps(row), flush=True)
                shutil.rmtree(cache, ignore_errors=True)
    finally:
        if previous is None:
            os.environ.pop("DRAKE_GRASP_CACHE", None)
        else:
            os.environ["DRAKE_GRASP_CACHE"] = previous
    return rows


def time_to_no(hand: str, fingers: list[int]) -> list[dict]:
    import trimesh

    rows = []
    cases = {
        "wood block 0.1 m, 0.73 kg": ((0.1, 0.1, 0.1), 0.73),
        "box 0.4 m, 0.3 kg": ((0.4, 0.4, 0.4), 0.3),
    }
    planner = dg.GraspPlanner(dg.bundled_hand(hand))
    off = dg.GraspPlanner(planner.hand, dg.PlannerParameters(fast_no=False))
    for name, (extents, mass) in cases.items():
        mesh = trimesh.creation.box(extents=extents)
        for _ in range(3):
            mesh = mesh.subdivide()
        obj = dg.load_object(mesh, mass=mass, name=name)
        planner.plan(obj, n_fingers=fingers[0], num_grasps=1)  # warm: plant built
        for n in fingers:
            row = {"object": name, "hand": hand, "n": n}
            for label, p in (("fast_no", planner), ("without", off)):
                start = time.perf_counter()
                result = p.plan(obj, n_fingers=n, num_grasps=5)
                row[f"{label}_s"] = time.perf_counter() - start
                row[f"{label}_grasps"] = len(result.grasps)
                row[f"{label}_refined"] = result.refinement.refined
                if label == "fast_no":
                    row["reason"] = result.refinement.message
            row["load"] = _load()
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


_RANK = re.compile(r"^candidate (\d+): ")


def replay(dataset: Path) -> list[dict]:
    """Per task of ``dataset``: the outcome sequence in refinement order rebuilt from its
    PlanResult, and where the stop rule fires (module docstring)."""
    rows = []
    for entry in dg.load_dataset(dataset):
        r = entry.result.refinement
        outcome: dict[int, str] = {}
        for kind, failures in (
            ("ik", r.ik_failures),
            ("wrench", r.wrench_failures),
            ("torque", r.torque_failures),
            ("approach", r.approach_failures),
            ("screened", r.screen_failures),
        ):
            for text in failures:
                match = _RANK.match(text)
                if match:
                    outcome[int(match.group(1))] = f"{kind}\0{text}"
        for grasp in entry.result.grasps:
            outcome[grasp.contact.rank] = "accepted\0"
        sequence = [outcome[k] for k in sorted(outcome)]
        obj = dg.load_object(entry.row["object_path"], mass=entry.row["mass"])
        planner = dg.GraspPlanner(entry.row["hand_path"])
        screen = reach.Screen(planner, obj, entry.row["n_fingers"])
        report = RefinementReport()
        fires = None
        first_accept = None
        for index, item in enumerate(sequence, 1):
            kind, text = item.split("\0")
            report.refined += 1
            if kind == "accepted":
                first_accept = first_accept or index
                break
            if kind == "ik":
                report.ik_failed += 1
            elif kind == "wrench":
                report.wrench_failed += 1
            elif kind == "torque":
                report.torque_rejected += 1
                report.torque_failures.append(text)
            elif kind == "approach":
                report.approach_rejected += 1
            elif kind == "screened":
                report.screened += 1
            if screen.should_stop(report, 0):
                fires = index
                break
        rows.append(
            {
                "task": entry.row["task"],
                "grasps": entry.row["grasps"],
                "refined": r.refined,
                "stopped": bool(r.stopped),
                "first_accept": first_accept,
                "rule_fires_at": fires,
                "would_lose_grasp": bool(fires and entry.row["grasps"]),
                "seconds": entry.row["seconds"].get("total"),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def _table(rows: list[dict], keys: list[str]) -> str:
    def cell(v):
        return f"{v:.1f}" if isinstance(v, float) else str(v)

    return "\n".join(
        ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
        + ["| " + " | ".join(cell(r.get(k, "")) for k in keys) + " |" for r in rows]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=QUICK)
    parser.add_argument("--hands", nargs="+", default=["four_finger_hand", "human_hand"])
    parser.add_argument("--fingers", type=int, nargs="+", default=[3, 4])
    parser.add_argument("-k", type=int, default=1)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument(
        "--parts",
        nargs="+",
        default=["throughput", "latency", "no"],
        choices=["throughput", "latency", "no"],
    )
    parser.add_argument(
        "--latency-options", nargs="+", default=list(LATENCY_OPTIONS), choices=LATENCY_OPTIONS
    )
    parser.add_argument(
        "--verify", action="store_true", help="latency: verify the cold plans' grasps"
    )
    parser.add_argument("--replay", type=Path, help="replay the stop rule on a dataset")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    report: dict[str, list[dict]] = {}
    if args.replay:
        report["replay"] = replay(args.replay)
    else:
        objects = ycb_paths(args.objects)
        if "throughput" in args.parts:
            report["throughput"] = throughput(
                objects, args.hands, args.fingers, args.k, args.workers
            )
        if "latency" in args.parts:
            report["latency"] = first_plan_latency(
                objects,
                args.hands[0],
                args.fingers[-1],
                args.k,
                args.latency_options,
                args.verify,
            )
        if "no" in args.parts:
            report["no"] = time_to_no(args.hands[0], args.fingers)
    keys = {
        "throughput": [
            "workers",
            "tasks",
            "grasps",
            "wall_s",
            "task_s",
            "grasps_per_hour",
            "errors",
            "load_before",
            "load_after",
        ],
        "latency": [
            "object",
            "option",
            "cold",
            "warm",
            "extra_s",
            "cold_wait",
            "grasps",
            "hull_grasps",
            "tips_grasps",
            "same",
            "passed",
            "ik_pen_mm",
            "tip_pen_mm",
            "gap_mm",
            "load_cold",
        ],
        "no": [
            "object",
            "hand",
            "n",
            "fast_no_s",
            "fast_no_refined",
            "without_s",
            "without_refined",
            "without_grasps",
            "load",
        ],
        "replay": [
            "task",
            "grasps",
            "refined",
            "first_accept",
            "rule_fires_at",
            "would_lose_grasp",
            "seconds",
        ],
    }
    text = "\n\n".join(f"## {part}\n\n{_table(rows, keys[part])}" for part, rows in report.items())
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".json").write_text(json.dumps(report, indent=1))
        args.out.with_suffix(".md").write_text(
            "# Batch benchmark (benchmarks/batch.py)\n\nWall times on a shared 2-core machine "
            f"loaded by other jobs (the load average is in each row).\n\n{text}\n"
        )


if __name__ == "__main__":
    main()
