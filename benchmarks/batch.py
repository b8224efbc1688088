"""Batch planning benchmark (issue 15): YCB objects x the shipped hands, n = 3, 4, on Dask.

    PYTHONPATH=. python benchmarks/batch.py [--objects 005 013 ...] [--hands four_finger_hand
        ...] [--fingers 3 4] [-k 1] [--workers 1 2] [--out benchmarks/results/batch]
    PYTHONPATH=. python benchmarks/batch.py --replay DATASET/   # the stop rule on a dataset

Measures, each in its own table:

* wall time of the same batch with 1 and 2 worker processes (a LocalCluster; the hand and
  decomposition caches warm, each run in a fresh dataset folder), the speed-up, and grasps
  per hour;
* first-plan latency per object: cold (the object's convex decomposition not cached) and warm
  (cached; a new planner, so the plant is built again), in this process;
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


def first_plan_latency(objects: list[Path], hand: str, n: int, k: int) -> list[dict]:
    from drake_grasp import decomposition

    rows = []
    for path in objects:
        obj = dg.load_object(path, mass=MASSES.get(path.stem))
        name = f"{obj.mesh_hash}_{decomposition.DecompositionParameters().key()}"
        decomposition._memory.pop(name, None)
        (decomposition._cache_root() / "convex" / f"{name}.npz").unlink(missing_ok=True)
        times = {}
        for label in ("cold", "warm"):
            planner = dg.GraspPlanner(dg.bundled_hand(hand))
            start = time.perf_counter()
            result = planner.plan(obj, n_fingers=n, num_grasps=k)
            times[label] = time.perf_counter() - start
            times[f"{label}_plant"] = result.refinement.seconds.get("plant", 0.0)
        rows.append({"object": path.stem, "hand": hand, "n": n, **times, "load": _load()})
        print(json.dumps(rows[-1]), flush=True)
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
            report["latency"] = first_plan_latency(objects, args.hands[0], args.fingers[-1], args.k)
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
        "latency": ["object", "hand", "n", "cold", "warm", "cold_plant", "warm_plant", "load"],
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
