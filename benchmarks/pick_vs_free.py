"""Benchmark: what the table costs the planner (issue 13's second and third targets).

    python benchmarks/pick_vs_free.py PICK.json [--out benchmarks/results/pick_vs_free]
    python benchmarks/pick_vs_free.py --plan-both [--hands PATH ...] [--objects 013 061]
                                      [--fingers 3] [-k 3] [--seed 0] --out OUT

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

``--plan-both`` measures the time ratio without the pick run's simulation: every (hand,
object, n) is planned on the table (:func:`drake_grasp.scene.resting_scene`) and free-floating
in the same process, one right after the other (which one first alternates from object to
object, so neither always meets the warmer caches; each plan gets a freshly loaded object),
after one untimed plan per hand each way (on the first object). The
ratio is then also given on CPU seconds and over the objects both grasp (the sum of the
table plans' CPU seconds over their grasps against the same for the free plans), and every
returned grasp's fingers, joints and root pose are saved (``grasps``), so two runs of
different code can be compared grasp for grasp (same seed, same grasps). ``--stages`` adds
each plan's CPU seconds per planning stage (:data:`STAGES`: the stage functions wrapped by a
timer for the run, nothing else changed) and the per-hand table of them, table against free;
``--compare-to EARLIER.json`` says whether every plan returned the same grasps as there.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from hands import _median, load_hands, write_json_atomically, ycb_paths
from pick import DEFAULT_HANDS
from verify import ROOT, YCB, YCB_MASSES

import drake_grasp as dg
from drake_grasp.scene import resting_scene

FORMAT = "drake_grasp.PickVsFree/1"
TARGET_TIME_RATIO = 1.5
#: ``--stages``: (module, attribute, stage) of the functions timed. The IK's programs are
#: split by their ``collisions`` argument (the second stage keeps the hand off the object
#: and the scene); a nested call counts in its own stage and in its caller's.
STAGES = (
    ("drake_grasp.planner", "ContactPlanner", "contact pipeline: regions"),
    ("drake_grasp.pipeline.ContactPlanner", "plan", "contact pipeline: candidates to ranking"),
    ("drake_grasp.reach.Screen", "refusal", "fast no: the object check"),
    ("drake_grasp.planner._ObjectSystems", "_build", "plant and IK build"),
    ("drake_grasp.ik.HandIK", "_solve_program", "IK program"),
    ("drake_grasp.ik.HandIK", "_touching_centres", "IK seeds: sphere centres"),
    ("drake_grasp.ik.HandIK", "_measure", "IK solution check"),
    ("drake_grasp.planner", "optimize_contact_forces", "contact forces"),
    ("drake_grasp.planner", "kinematic_indices", "torques, epsilon, squeeze"),
    ("drake_grasp.planner", "force_closure_epsilon", "torques, epsilon, squeeze"),
    ("drake_grasp.planner", "balanced_squeeze", "torques, epsilon, squeeze"),
    ("drake_grasp.planner", "plan_approach", "pre-grasp, approach, closing checks"),
)


class StageTimer:
    """CPU seconds and calls per stage (:data:`STAGES`) while installed (``--stages``)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def install(self) -> None:
        import functools
        import importlib

        for where, name, stage in STAGES:
            parts = where.split(".")
            try:
                target: Any = importlib.import_module(where)
            except ImportError:
                target = getattr(importlib.import_module(".".join(parts[:-1])), parts[-1])
            function = getattr(target, name)

            def timed(*a: Any, _f: Any = function, _stage: str = stage, **k: Any) -> Any:
                key = _stage
                if _f.__name__ == "_solve_program":
                    collisions = a[5] if len(a) > 5 else k.get("collisions")
                    key += " with collision constraints" if collisions else " (first stage)"
                start = time.process_time()
                try:
                    return _f(*a, **k)
                finally:
                    self.seconds[key] = self.seconds.get(key, 0.0) + time.process_time() - start
                    self.calls[key] = self.calls.get(key, 0) + 1

            setattr(target, name, functools.wraps(function)(timed))

    def take(self) -> dict[str, Any]:
        """The seconds and calls since the last take."""
        out = {"seconds": dict(self.seconds), "calls": dict(self.calls)}
        self.seconds.clear()
        self.calls.clear()
        return out


def plan_free(
    planner: dg.GraspPlanner,
    obj: dg.GraspObject,
    n: int,
    k: int,
    seed: int,
    scene: Any = None,
) -> dict[str, Any]:
    """Plan free-floating (or in ``scene``): returned count, wall and CPU seconds, the
    no-grasp message, and each grasp's fingers, joints and root pose."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = planner.plan(obj, n_fingers=n, num_grasps=k, seed=seed, scene=scene)
    return {
        "returned": len(result.grasps),
        "plan_seconds": time.perf_counter() - wall0,
        "plan_cpu": time.process_time() - cpu0,
        "message": "" if result.grasps else result.refinement.message,
        "refinement": {
            k: getattr(result.refinement, k)
            for k in (
                "refined",
                "ik_failed",
                "wrench_failed",
                "torque_rejected",
                "approach_rejected",
                "hull_retried",
            )
        },
        "grasps": [
            {
                "fingers": list(g.fingers),
                "joint_positions": g.joint_positions.tolist(),
                "X_W_root": g.X_W_root.tolist(),
            }
            for g in result.grasps
        ],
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
                **_paired(table_runs, free_runs),
            }
        )
    return rows


def _paired(table_runs: dict, free_runs: dict) -> dict[str, Any]:
    """The CPU ratio over the (object, n) both planners grasp: the table plans' CPU seconds
    per grasp (summed over those objects) over the free plans'."""
    both = [
        key
        for key, r in table_runs.items()
        if r["returned"] and key in free_runs and free_runs[key]["returned"]
    ]

    def per_grasp(runs: dict) -> float:
        cpu = [runs[key].get("plan_cpu", math.nan) for key in both]
        if not both or not all(math.isfinite(c) for c in cpu):
            return math.nan
        return sum(cpu) / sum(runs[key]["returned"] for key in both)

    table, free = per_grasp(table_runs), per_grasp(free_runs)
    return {
        "both_objects": len(both),
        "both_table_cpu": table,
        "both_free_cpu": free,
        "both_cpu_ratio": table / free if free and math.isfinite(free) else math.nan,
    }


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
    if any("both_objects" in r for r in rows):
        lines += [
            "\nCPU seconds per grasp over the (object, n) both planners grasp (sum of CPU "
            "seconds over sum of grasps):\n",
            "| hand | objects | free | on the table | ratio | ratio of the medians (CPU) |",
            "|---|---|---|---|---|---|",
        ]
        for r in rows:
            medians = (
                r["table_cpu"] / r["free_cpu"]
                if r["free_cpu"] and math.isfinite(r["free_cpu"])
                else math.nan
            )
            lines.append(
                f"| {r['hand']} | {r['both_objects']} | {r['both_free_cpu']:.2f} | "
                f"{r['both_table_cpu']:.2f} | {r['both_cpu_ratio']:.2f} | {medians:.2f} |"
            )
    return "\n".join(lines) + "\n"


def stage_table(data: dict[str, Any]) -> str:
    """Per hand: CPU seconds per stage summed over the plans, free and on the table, and the
    refinement counts (``--stages``)."""
    lines = []
    for hand in data["hands"]:
        label = hand["label"]
        runs = {
            where: [r for r in data[key] if r["hand"] == label and "stages" in r]
            for where, key in (("free", "free"), ("table", "runs"))
        }
        if not runs["free"] and not runs["table"]:
            continue
        stages = sorted(
            {s for rs in runs.values() for r in rs for s in r["stages"]["seconds"]},
            key=lambda s: -sum(r["stages"]["seconds"].get(s, 0.0) for r in runs["table"]),
        )
        lines += [
            f"\n{label}: CPU seconds per stage over {len(runs['table'])} objects (calls in "
            "brackets; nested stages count in their callers too):\n",
            "| stage | free | on the table |",
            "|---|---|---|",
        ]
        for stage in stages:
            cells = [
                f"{sum(r['stages']['seconds'].get(stage, 0.0) for r in rs):.1f} "
                f"({sum(r['stages']['calls'].get(stage, 0) for r in rs)})"
                for rs in (runs["free"], runs["table"])
            ]
            lines.append(f"| {stage} | {cells[0]} | {cells[1]} |")
        lines.append(
            f"| whole plans | {sum(r['plan_cpu'] for r in runs['free']):.1f} | "
            f"{sum(r['plan_cpu'] for r in runs['table']):.1f} |"
        )
        for count in ("refined", "ik_failed", "wrench_failed", "torque_rejected"):
            lines.append(
                f"| candidates {count.replace('_', ' ')} | "
                + " | ".join(str(sum(r["refinement"][count] for r in runs[w])) for w in runs)
                + " |"
            )
        for count in ("approach_rejected", "hull_retried"):
            lines.append(
                f"| candidates {count.replace('_', ' ')} | "
                + " | ".join(str(sum(r["refinement"][count] for r in runs[w])) for w in runs)
                + " |"
            )
    return "\n".join(lines) + "\n"


def same_grasps(data: dict[str, Any], other: dict[str, Any], atol: float = 1e-9) -> str:
    """Whether two ``--plan-both`` runs returned the same grasps for every (hand, object, n)
    both planned, each way (fingers, joints and root pose within ``atol``): a sentence."""
    import numpy as np

    def grasps(d: dict[str, Any]) -> dict[tuple, list]:
        return {
            (where, r["hand"], r["object"], r["n"]): r["grasps"]
            for where, key in (("free", "free"), ("table", "runs"))
            for r in d[key]
        }

    mine, theirs = grasps(data), grasps(other)
    common = sorted(set(mine) & set(theirs))
    differ = []
    for key in common:
        a, b = mine[key], theirs[key]
        same = len(a) == len(b) and all(
            g["fingers"] == h["fingers"]
            and np.allclose(g["joint_positions"], h["joint_positions"], atol=atol, rtol=0)
            and np.allclose(g["X_W_root"], h["X_W_root"], atol=atol, rtol=0)
            for g, h in zip(a, b, strict=False)
        )
        if not same:
            differ.append(f"{key[1]} {key[2]} n={key[3]} {key[0]}")
    head = (
        f"\nGrasps against `{other.get('command', '?')}` (commit {other.get('commit', '?')}): "
        f"{len(common) - len(differ)} of {len(common)} plans returned the same grasps "
        f"(fingers, joints and root pose within {atol:g})"
    )
    return head + (": different in " + ", ".join(differ) + ".\n" if differ else ".\n")


def plan_both(args: argparse.Namespace) -> int:
    """``--plan-both`` (module docstring): OUT.json in the pick run's layout (``runs``: the
    table plans) with ``free`` beside it, OUT.md the comparison."""
    paths = ycb_paths(args.objects)
    hands, planners = load_hands(args.hands or list(DEFAULT_HANDS))
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
        capture_output=True,
        text=True,
        check=False,
    ).stdout.strip()
    data: dict[str, Any] = {
        "format": FORMAT,
        "command": " ".join(["python", *sys.argv]),
        "commit": commit,
        "hands": hands,
        "objects": [p.stem for p in paths],
        "k": args.grasps,
        "seed": args.seed,
        "runs": [],
        "free": [],
    }
    out_json = Path(f"{args.out}.json")
    timer = StageTimer() if args.stages else None
    if timer is not None:
        timer.install()
    for label, planner in planners.items():
        counts = args.fingers or range(3, min(5, len(planner.hand.fingers)) + 1)
        for i, path in enumerate(paths):
            scene = resting_scene(dg.load_object(path, mass=YCB_MASSES.get(path.stem)))
            for n in counts:
                if i == 0:  # the hand analysis, outside the timing; both ways, since the
                    # planner keeps each (object, scene)'s plant: neither starts warm.
                    for where in (None, scene):
                        obj = dg.load_object(path, mass=YCB_MASSES.get(path.stem))
                        plan_free(planner, obj, n, args.grasps, args.seed, where)
                order = (None, scene) if (i + n) % 2 == 0 else (scene, None)
                for where in order:
                    # A fresh object for each plan: what the mesh computes once and keeps
                    # (its hull, its occupancy grid) is paid by each plan, not by the first.
                    obj = dg.load_object(path, mass=YCB_MASSES.get(path.stem))
                    if timer is not None:
                        timer.take()
                    run = {
                        "hand": label,
                        "object": path.stem,
                        "n": n,
                        **plan_free(planner, obj, n, args.grasps, args.seed, where),
                    }
                    if timer is not None:
                        run["stages"] = timer.take()
                    data["runs" if where is not None else "free"].append(run)
                    print(
                        f"{label} {path.stem} n={n} {'table' if where else 'free'}: "
                        f"{run['returned']} ({run['plan_cpu']:.1f} s CPU)",
                        flush=True,
                    )
                write_json_atomically(out_json, data)
    rows = compare(data, data["free"])
    text = markdown(rows, out_json).replace(
        "Pick run: ", f"`{data['command']}` at commit {commit}; table plans: "
    )
    if timer is not None:
        text += stage_table(data)
    if args.compare_to is not None:
        text += same_grasps(data, json.loads(args.compare_to.read_text()))
    print(text)
    write_json_atomically(out_json, {**data, "rows": rows})
    Path(f"{args.out}.md").write_text(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("pick", type=Path, nargs="?", help="a benchmarks/pick.py OUT.json")
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "pick_vs_free"
    )
    parser.add_argument(
        "--plan-both",
        action="store_true",
        help="plan on the table and free-floating here, no pick run (module docstring)",
    )
    parser.add_argument("--hands", nargs="+", type=Path, help="with --plan-both")
    parser.add_argument("--objects", nargs="+", help="with --plan-both: YCB name prefixes")
    parser.add_argument("--fingers", nargs="+", type=int, help="with --plan-both")
    parser.add_argument("-k", "--grasps", type=int, default=3, help="with --plan-both (3)")
    parser.add_argument("--seed", type=int, default=0, help="with --plan-both")
    parser.add_argument(
        "--stages", action="store_true", help="with --plan-both: CPU seconds per stage"
    )
    parser.add_argument(
        "--compare-to",
        type=Path,
        help="with --plan-both: an earlier --plan-both OUT.json whose grasps must be the same",
    )
    args = parser.parse_args(argv)
    if args.plan_both:
        return plan_both(args)
    if args.pick is None:
        parser.error("give a pick run's JSON, or --plan-both")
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
