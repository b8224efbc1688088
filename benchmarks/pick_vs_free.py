"""Benchmark: what the table costs the planner (issue 13's second and third targets).

    python benchmarks/pick_vs_free.py PICK.json [--out benchmarks/results/pick_vs_free]

Reads a run of ``benchmarks/pick.py`` (its hands, objects, finger counts, K and seed) and plans
every one of its (hand, object, n) again **free-floating** (``scene=None``: no table, the
object alone, as ``benchmarks/hands.py`` plans), with the same planner settings and the same
warm caches (the object's convex pieces and the hand analysis are loaded once before the
timing; the first plan of each hand is repeated so no plan pays for the plant build alone).
No simulation: only what the planner returns and how long it takes.

Per hand: the objects with a grasp free-floating and on the table, the objects the
free-floating planner grasps that get no grasp on the table, with the table-planner's reason
sentence (the report says whether the table is the cause), and the median planning seconds
per returned grasp of both, with their ratio. Targets: every object the free-floating planner
grasps still gets a grasp on the table unless the table truly blocks it; planning time per
grasp at most 1.5x the free-floating planner's.

Wall times on a shared machine: the two columns are measured in different runs, so the
ratio is only as good as the load was even; the plan CPU seconds are given next to them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from hands import _median, write_json_atomically
from verify import ROOT, YCB, YCB_MASSES

import drake_grasp as dg

FORMAT = "drake_grasp.PickVsFree/1"
TARGET_TIME_RATIO = 1.5


def plan_free(
    planner: dg.GraspPlanner, obj: dg.GraspObject, n: int, k: int, seed: int
) -> dict[str, Any]:
    """Plan free-floating: returned count, wall and CPU seconds, the no-grasp message."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = planner.plan(obj, n_fingers=n, num_grasps=k, seed=seed)
    return {
        "returned": len(result.grasps),
        "plan_seconds": time.perf_counter() - wall0,
        "plan_cpu": time.process_time() - cpu0,
        "message": "" if result.grasps else result.refinement.message,
    }


def compare(pick: dict[str, Any], free: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per hand (module docstring)."""
    rows = []
    for hand in pick["hands"]:
        label = hand["label"]
        table_runs = {(r["object"], r["n"]): r for r in pick["runs"] if r["hand"] == label}
        free_runs = {(r["object"], r["n"]): r for r in free if r["hand"] == label}
        free_objects = {o for (o, _), r in free_runs.items() if r["returned"]}
        table_objects = {o for (o, _), r in table_runs.items() if r["returned"]}
        lost = sorted(free_objects - table_objects)

        def per_grasp(runs: dict, key: str) -> float:
            return _median(
                [
                    r[key] / r["returned"]
                    for r in runs.values()
                    if r["returned"] and math.isfinite(r.get(key, math.nan))
                ]
            )

        t_free, t_table = (
            per_grasp(free_runs, "plan_seconds"),
            per_grasp(table_runs, "plan_seconds"),
        )
        rows.append(
            {
                "hand": label,
                "free_objects": len(free_objects),
                "table_objects": len(table_objects),
                "objects": len(pick["objects"]),
                "lost": {
                    o: next(
                        (
                            r["message"]
                            for (obj, _), r in table_runs.items()
                            if obj == o and r.get("message")
                        ),
                        "",
                    )
                    for o in lost
                },
                "gained": sorted(table_objects - free_objects),
                "free_seconds": t_free,
                "table_seconds": t_table,
                "free_cpu": per_grasp(free_runs, "plan_cpu"),
                "table_cpu": per_grasp(table_runs, "plan_cpu"),
                "ratio": t_table / t_free if t_free and math.isfinite(t_free) else math.nan,
            }
        )
    return rows


def markdown(rows: list[dict[str, Any]], pick_path: Path) -> str:
    def sec(x: float) -> str:
        return f"{x:.1f}" if math.isfinite(x) else "-"

    lines = [
        f"# Table vs free-floating planning\n\nPick run: `{pick_path}`; the same (hand, "
        "object, n), K and seed planned without the table.\n",
        "| hand | objects with a grasp: free | on the table | lost on the table | plan "
        "s/grasp free (CPU) | on the table (CPU) | ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['hand']} | {r['free_objects']}/{r['objects']} | "
            f"{r['table_objects']}/{r['objects']} | {len(r['lost'])} | "
            f"{sec(r['free_seconds'])} ({sec(r['free_cpu'])}) | "
            f"{sec(r['table_seconds'])} ({sec(r['table_cpu'])}) | {sec(r['ratio'])} |"
        )
    lines.append(
        "\nObjects grasped free-floating but not on the table, with the table planner's reason:"
    )
    for r in rows:
        for obj, message in r["lost"].items():
            first = message.strip().splitlines()[0] if message.strip() else "?"
            lines.append(f"- {r['hand']} {obj}: {first}")
        if r["gained"]:
            lines.append(f"- {r['hand']}: grasped on the table only: {', '.join(r['gained'])}")
    lines.append(
        f"\nTarget: planning time per grasp on the table <= {TARGET_TIME_RATIO}x free-floating."
    )
    for r in rows:
        ok = math.isfinite(r["ratio"]) and r["ratio"] <= TARGET_TIME_RATIO
        lines.append(f"- {r['hand']}: {'met' if ok else 'not met'}: {sec(r['ratio'])}x")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("pick", type=Path, help="a benchmarks/pick.py OUT.json")
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "pick_vs_free"
    )
    args = parser.parse_args(argv)
    pick = json.loads(args.pick.read_text())
    planners = {
        h["label"]: dg.GraspPlanner(h["path"]) for h in pick["hands"] if h.get("error") is None
    }
    objects: dict[str, dg.GraspObject] = {}
    free: list[dict[str, Any]] = []
    warmed: set[str] = set()
    jobs = sorted({(r["hand"], r["object"], r["n"]) for r in pick["runs"] if r["hand"] in planners})
    for i, (label, name, n) in enumerate(jobs, start=1):
        path = YCB / f"{name}.obj"
        if name not in objects:
            objects[name] = dg.load_object(path, mass=YCB_MASSES.get(name))
        if label not in warmed:  # the plant build and the hand analysis, outside the timing
            plan_free(planners[label], objects[name], n, pick["k"], pick["seed"])
            warmed.add(label)
        run = {
            "hand": label,
            "object": name,
            "n": n,
            **plan_free(planners[label], objects[name], n, pick["k"], pick["seed"]),
        }
        free.append(run)
        print(
            f"[{i}/{len(jobs)}] {label} {name} n={n}: {run['returned']} free-floating "
            f"({run['plan_seconds']:.0f} s)",
            flush=True,
        )
        write_json_atomically(
            Path(f"{args.out}.json"), {"format": FORMAT, "pick": str(args.pick), "free": free}
        )
    rows = compare(pick, free)
    text = markdown(rows, args.pick)
    print(text)
    write_json_atomically(
        Path(f"{args.out}.json"),
        {"format": FORMAT, "pick": str(args.pick), "free": free, "rows": rows},
    )
    Path(f"{args.out}.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
