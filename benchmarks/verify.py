"""Benchmark: physics-verified grasps of the cone-sampled planner against two baselines
(METHOD part B; issue 5).

    python benchmarks/verify.py [--quick] [-k 3] [--objects 013 061] [--hands PATH ...]
                                [--out benchmarks/results/verify]

For each YCB object in ../shared/objects/ycb, each hand (the shipped models/sdf/*.sdf and the
third-party hands in ../shared/hands/*/*.sdf), each n = 2..5 the hand has fingers for, three
methods plan K grasps through the same refinement (IK, contact-wrench program, indices,
ranking) and every returned grasp is verified in the Drake simulation
(:mod:`drake_grasp.simulate`, k = 1, 6 directions):

* ``cone``: the planner (METHOD part A candidates, :meth:`GraspPlanner.plan`);
* ``random``: random palm poses as seeds (:func:`drake_grasp.baselines.random_pose_candidates`);
* ``surface``: palm poses on the convex hull facing the object, the DexGraspNet-style
  initialisation (:func:`drake_grasp.baselines.surface_approach_candidates`);
* ``surface_closure``: the same poses with a force-closure filter before refinement
  (:func:`drake_grasp.baselines.surface_closure_candidates`: 20 x 60 poses scored with the
  planner's own epsilon, the force-closure ones refined largest epsilon first);
* ``antipodal`` (n = 2 only): antipodal point pairs (:func:`antipodal_candidates`).

The same budget for every method: each refines candidates in order until K grasps are
accepted or ``PlannerParameters.max_candidates`` (60) candidates were refined (the planner grows
its batch up to that ceiling; a baseline gets all 60 up front), and every method starts with
the same warm cache (the object's plant and IK are built before any method is timed).
``surface_closure`` scores more poses than it refines, as the cone method samples and filters
more candidates than it refines; both pay for that in their "contacts" CPU time, and both
refine at most the same 60. Besides
the per-CPU-second figure, the table gives verified grasps per refined candidate.

Printed per object and overall, per method: verified success rate (passed / returned),
verified grasps per CPU-second (passed / CPU seconds of planning plus verification; and of
planning alone), median time per stage, median Ferrari-Canny epsilon, largest penetration (the
IK's measure and the simulation's initial one). Writes ``OUT.json`` (every run, every grasp's
verdict and reason; no trajectories) and ``OUT.md`` (the tables). ``--quick``: 3 objects.
CPU time is ``time.process_time()`` of this process.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

import drake_grasp as dg
from drake_grasp import baselines, simulate

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
YCB = SHARED / "objects" / "ycb"
QUICK = ("013", "006", "061")
METHODS = ("cone", "random", "surface", "surface_closure", "antipodal")
#: Measured masses (kg) published with the YCB set (benchmarks/ycb_masses.json). The meshes'
#: volume times the loader's default density is off by up to 2.6x for these (hollow boxes,
#: liquid-filled bottles), and the physics test is only as honest as the mass.
YCB_MASSES: dict[str, float] = json.loads((ROOT / "benchmarks" / "ycb_masses.json").read_text())[
    "masses"
]


def _median(values: list[float]) -> float:
    values = [v for v in values if v == v]
    return statistics.median(values) if values else float("nan")


def _default_hands() -> list[Path]:
    return sorted((ROOT / "models" / "sdf").glob("*.sdf")) + sorted(SHARED.glob("hands/*/*.sdf"))


def run_method(
    method: str,
    planner: dg.GraspPlanner,
    obj: dg.GraspObject,
    n: int,
    k: int,
    seed: int,
    params: simulate.VerificationParameters,
) -> dict[str, Any]:
    """Plan with ``method``, verify every returned grasp; timings and verdicts."""
    planner.inverse_kinematics(obj)  # the same warm cache for every method (built once)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    budget = planner.config.max_candidates
    if method == "cone":
        result = planner.plan(obj, n_fingers=n, num_grasps=k, seed=seed)
        candidate_cpu = None
    else:
        c0 = time.process_time()
        if method == "random":
            candidates = baselines.random_pose_candidates(planner, obj, n, budget, seed=seed)
        elif method == "surface":
            candidates = baselines.surface_approach_candidates(planner, obj, n, budget, seed=seed)
        elif method == "surface_closure":
            candidates = baselines.surface_closure_candidates(planner, obj, n, budget, seed=seed)
        else:
            candidates = baselines.antipodal_candidates(planner, obj, budget, seed=seed)
        candidate_cpu = time.process_time() - c0
        result = baselines.refine_candidates(
            planner, obj, candidates, n, k, seed=seed, method=method
        )
    plan_cpu, plan_wall = time.process_time() - cpu0, time.perf_counter() - wall0
    seconds = dict(result.refinement.seconds)
    if method == "cone":
        seconds["contacts"] = seconds.get("contacts", 0.0)
    else:
        seconds["contacts"] = candidate_cpu or 0.0
    verdicts = []
    v_cpu = 0.0
    for grasp in result.grasps:
        try:
            v = simulate.verify_grasp(
                planner.hand, obj, grasp, params, friction=planner.config.pipeline.friction
            )
            v_cpu += v.cpu_seconds
            verdicts.append(
                {
                    "passed": v.passed,
                    "reason": v.reason,
                    "directions_passed": v.passed_directions,
                    "initial_penetration": v.initial_penetration,
                    "sim_max_penetration": v.max_penetration,
                    "seconds": v.seconds,
                    "cpu_seconds": v.cpu_seconds,
                    "settle_translation": v.settle.translation,
                    "contact_model": v.contact_model,
                }
            )
        except simulate.SimulationDivergedError as error:
            verdicts.append(
                {
                    "passed": False,
                    "reason": f"diverged: {error}",
                    "directions_passed": 0,
                    "initial_penetration": float("nan"),
                    "sim_max_penetration": float("nan"),
                    "seconds": float("nan"),
                    "cpu_seconds": float("nan"),
                    "settle_translation": float("nan"),
                    "contact_model": "none",
                }
            )
    return {
        "method": method,
        "returned": len(result.grasps),
        "refined": int(result.refinement.refined),
        "passed": sum(v["passed"] for v in verdicts),
        "plan_cpu": plan_cpu,
        "plan_wall": plan_wall,
        "verify_cpu": v_cpu,
        "seconds": seconds,
        "epsilon": [g.epsilon for g in result.grasps],
        "ik_penetration": [g.max_penetration for g in result.grasps],
        "verdicts": verdicts,
        "message": result.refinement.message,
    }


def aggregate(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Totals and medians of a set of runs of one method."""
    returned = sum(r["returned"] for r in runs)
    passed = sum(r["passed"] for r in runs)
    plan_cpu = sum(r["plan_cpu"] for r in runs)
    cpu = plan_cpu + sum(r["verify_cpu"] for r in runs)
    verdicts = [v for r in runs for v in r["verdicts"]]
    pen = [p for r in runs for p in r["ik_penetration"]] + [
        v["initial_penetration"] for v in verdicts
    ]
    pen = [p for p in pen if p == p]
    stages = {}
    for stage in ("contacts", "ik", "wrench", "indices"):
        stages[stage] = _median([r["seconds"].get(stage, float("nan")) for r in runs])
    stages["verify_per_grasp"] = _median([v["seconds"] for v in verdicts])
    return {
        "runs": len(runs),
        "returned": returned,
        "passed": passed,
        "success_rate": passed / returned if returned else float("nan"),
        "per_cpu_second": passed / cpu if cpu > 0 else float("nan"),
        "refined": sum(r.get("refined", 0) for r in runs),
        "per_refined_candidate": passed / max(sum(r.get("refined", 0) for r in runs), 1),
        "per_planning_cpu_second": passed / plan_cpu if plan_cpu > 0 else float("nan"),
        "cpu": cpu,
        "plan_cpu": plan_cpu,
        "stages": stages,
        "epsilon_median": _median([e for r in runs for e in r["epsilon"]]),
        "max_penetration": max(pen) if pen else float("nan"),
    }


def _row(label: str, method: str, a: dict[str, Any]) -> str:
    s = a["stages"]

    def ms(x: float) -> str:
        return f"{1000 * x:.0f}" if x == x else "-"

    rate = f"{100 * a['success_rate']:.0f}%" if a["returned"] else "-"
    return (
        f"| {label} | {method} | {a['passed']}/{a['returned']} | {rate} | "
        f"{a['per_cpu_second']:.3f} | {a['per_planning_cpu_second']:.3f} | "
        f"{a['passed']}/{a['refined']} | "
        f"{ms(s['contacts'])} | {ms(s['ik'])} | {ms(s['wrench'])} | "
        f"{ms(s['verify_per_grasp'])} | {a['epsilon_median']:.4f} | "
        f"{1000 * a['max_penetration']:.2f} |"
    )


HEADER = (
    "| group | method | passed/returned | success | verified/CPU-s | verified/plan-CPU-s "
    "| verified/refined candidates "
    "| contacts ms | IK ms | wrench ms | verify ms/grasp | eps median | max pen mm |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def tables(runs: list[dict[str, Any]]) -> str:
    """The markdown tables: per object, per hand, per n, 4-5-finger hands, overall."""
    lines = [HEADER]
    groups: list[tuple[str, Any]] = []
    for obj in sorted({r["object"] for r in runs}):
        groups.append((obj, lambda r, o=obj: r["object"] == o))
    for hand in sorted({r["hand"] for r in runs}):
        groups.append((f"hand {hand}", lambda r, h=hand: r["hand"] == h))
    for n in sorted({r["n"] for r in runs}):
        groups.append((f"n = {n}", lambda r, n=n: r["n"] == n))
    groups.append(("4-5 finger hands", lambda r: r["hand_fingers"] >= 4))
    groups.append(("**overall**", lambda r: True))
    summary = {}
    for label, keep in groups:
        for method in METHODS:
            selected = [r for r in runs if keep(r) and r["method"] == method]
            if selected:
                a = aggregate(selected)
                lines.append(_row(label, method, a))
                summary[(label, method)] = a
    overall = {m: summary.get(("**overall**", m)) for m in METHODS}
    for baseline in ("random", "surface", "surface_closure"):
        if not (overall["cone"] and overall.get(baseline)):
            continue
        c, r = overall["cone"], overall[baseline]

        def ratio(key: str, c: dict = c, r: dict = r) -> float:
            return c[key] / r[key] if r[key] else float("inf")

        lines.append("")
        lines.append(
            f"cone / {baseline}: verified grasps per CPU-second "
            f"{ratio('per_cpu_second'):.2f}x (planning + verification), "
            f"{ratio('per_planning_cpu_second'):.2f}x (planning only); per refined "
            f"candidate {ratio('per_refined_candidate'):.2f}x"
        )
    return "\n".join(lines)


def merge(paths: list[Path], out: Path) -> int:
    """Combine benchmark JSON files into one table (``--merge``)."""
    datas = [json.loads(Path(p).read_text()) for p in paths]
    runs = [r for d in datas for r in d["runs"]]
    objects = sorted({o for d in datas for o in d["objects"]})
    hands = sorted({h for d in datas for h in d["hands"]})
    walls = ", ".join(f"{d['elapsed']:.0f}" for d in datas)
    header = (
        f"# Verification benchmark\n\n{len(objects)} objects, {len(hands)} hands, "
        f"K = {datas[0]['k']}, k = 1, merged from {len(paths)} runs "
        f"({walls} s wall), "
        f"{datas[0]['params'].get('contact', 'point')} contact, "
        f"drake_grasp {dg.__version__}\n"
    )
    text = tables(runs)
    print(header)
    print(text)
    out.parent.mkdir(parents=True, exist_ok=True)
    Path(f"{out}.md").write_text(header + "\n" + text + "\n")
    Path(f"{out}.json").write_text(
        json.dumps(
            {
                "objects": objects,
                "hands": hands,
                "k": datas[0]["k"],
                "params": datas[0]["params"],
                "runs": runs,
                "elapsed": [d["elapsed"] for d in datas],
            },
            indent=1,
        )
    )
    print(f"\nwrote {out}.md and {out}.json")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help=f"objects {QUICK} only")
    parser.add_argument("--objects", nargs="*", help="YCB name prefixes (default: all 20)")
    parser.add_argument("--hands", nargs="*", type=Path, help="hand models (default: all)")
    parser.add_argument("--fingers", nargs="*", type=int, default=[2, 3, 4, 5])
    parser.add_argument("-k", "--grasps", type=int, default=3, help="grasps per plan")
    parser.add_argument("--methods", nargs="*", default=list(METHODS), choices=METHODS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-step", type=float, default=0.002)
    parser.add_argument(
        "--contact",
        choices=("auto", "point", "hydroelastic"),
        default="auto",
        help="fingertip contact model of the simulation",
    )
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "verify")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument(
        "--merge",
        nargs="+",
        type=Path,
        metavar="JSON",
        help="only combine the JSON of runs made in parallel (e.g. one process "
        "per hand on a 2-core machine) into OUT.md and OUT.json",
    )
    args = parser.parse_args(argv)
    if args.merge:
        return merge(args.merge, args.out)

    prefixes = QUICK if args.quick and not args.objects else args.objects
    paths = sorted(YCB.glob("*.obj"))
    if prefixes:
        paths = [p for p in paths if any(p.name.startswith(x) for x in prefixes)]
    if not paths:
        print(f"no YCB objects found in {YCB}", file=sys.stderr)
        return 2
    hands = args.hands or _default_hands()
    params = simulate.VerificationParameters(time_step=args.time_step, contact=args.contact)
    planners = {}
    for path in hands:
        try:
            planners[path] = dg.GraspPlanner(path)
        except dg.DrakeGraspError as error:
            print(f"skipping hand {path}: {error}", file=sys.stderr)
    jobs = []
    for obj_path in paths:
        for path, planner in planners.items():
            for n in args.fingers:
                if 2 <= n <= len(planner.hand.fingers):
                    for method in args.methods:
                        if method != "antipodal" or n == 2:
                            jobs.append((obj_path, path, n, method))
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="verify benchmark", unit="plan", file=sys.stderr)
    runs = []
    objects: dict[Path, dg.GraspObject] = {}
    start = time.perf_counter()
    for obj_path, hand_path, n, method in jobs:
        if obj_path not in objects:
            objects[obj_path] = dg.load_object(obj_path, mass=YCB_MASSES.get(Path(obj_path).stem))
        planner = planners[hand_path]
        label = {
            "object": obj_path.stem,
            "hand": hand_path.stem,
            "n": n,
            "method": method,
            "hand_fingers": len(planner.hand.fingers),
        }
        try:
            run = run_method(method, planner, objects[obj_path], n, args.grasps, args.seed, params)
        except Exception as error:  # a failing hand or object must not stop the benchmark
            run = {
                "method": method,
                "returned": 0,
                "passed": 0,
                "plan_cpu": 0.0,
                "plan_wall": 0.0,
                "verify_cpu": 0.0,
                "seconds": {},
                "epsilon": [],
                "ik_penetration": [],
                "verdicts": [],
                "message": f"error: {type(error).__name__}: {error}",
                "traceback": traceback.format_exc(limit=3),
            }
        runs.append({**label, **run})
        # Partial results after every plan: a long run that is stopped still leaves its data.
        args.out.parent.mkdir(parents=True, exist_ok=True)
        Path(f"{args.out}.partial.json").write_text(
            json.dumps(
                {"runs": runs},
                default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o),
            )
        )
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{obj_path.stem[:12]} {hand_path.stem[:10]} n={n} {method}")
    if bar is not None:
        bar.close()
    text = tables(runs)
    elapsed = time.perf_counter() - start
    header = (
        f"# Verification benchmark\n\n{len(paths)} objects, {len(planners)} hands, "
        f"K = {args.grasps}, k = 1, time step {args.time_step} s, {args.contact} contact, "
        f"{elapsed:.0f} s wall, drake_grasp {dg.__version__}\n"
    )
    print(header)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    Path(f"{args.out}.md").write_text(header + "\n" + text + "\n")
    Path(f"{args.out}.json").write_text(
        json.dumps(
            {
                "objects": [p.stem for p in paths],
                "hands": [str(h) for h in planners],
                "k": args.grasps,
                "params": params.to_dict(),
                "runs": runs,
                "elapsed": elapsed,
            },
            indent=1,
            default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o),
        )
    )
    print(f"\nwrote {args.out}.md and {args.out}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
