"""Benchmark: grasps planned on the table, picked up in the Drake simulation (issue 13).

    python benchmarks/pick.py [--quick] [-k 3] [--hands PATH ...] [--objects 013 061]
                              [--fingers 3 4] [--out benchmarks/results/pick] [--resume]

For every hand (by default the shipped human and four-finger hands, models/sdf, and the
Allegro of ../shared/hands), every YCB object of ../shared/objects/ycb (with its measured
mass, benchmarks/ycb_masses.json, as benchmarks/hands.py loads them) resting on the table
z = 0 in its most stable pose (:func:`drake_grasp.scene.resting_scene`), and every n = 3..5
the hand has fingers for, the planner returns up to K grasps in that scene
(:meth:`drake_grasp.GraspPlanner.plan` with ``scene=``: each with its pre-grasp and approach)
and every returned grasp is verified twice: the **pick test** (``mode="pick"``: approach,
close and squeeze, lift 10 cm, hold 1 s, shake along x, y, z) and the **hold test**
(``mode="hold"``: the hand held at the grasp, the object's net force k m g along each of
+-x, +-y, +-z). A grasp whose simulation crashes counts as failed.

Per hand: the objects with at least one returned grasp, the returned grasps, the pick and
hold successes (passed / returned), the median planning time per returned grasp (the plan's
wall time over its returned grasps, median over plans) and pick-simulation time per grasp,
how many picks kept the object's motion during the approach and the closing below 5 mm and
5 degrees (the issue's aim; reported, not a pass criterion), and the pick failures by phase.
The target check: pick success >= 90 % of the returned grasps for every hand.

Writes ``OUT.json`` after every plan (atomically: a temporary file, then ``os.replace``), so
an interrupted run keeps its data and ``--resume`` skips the (hand, object, n) already there;
``OUT.md`` (the table) at the end. ``--quick``: the 3 objects of benchmarks/verify.py's quick
set. Wall times on a shared machine: compare them within one run.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import traceback
from collections import Counter
from pathlib import Path
from typing import Any

from hands import _median, load_hands, write_json_atomically, ycb_paths
from verify import QUICK, ROOT, SHARED, YCB, YCB_MASSES

import drake_grasp as dg
from drake_grasp import simulate
from drake_grasp.scene import resting_scene

FORMAT = "drake_grasp.PickBenchmark/1"
DEFAULT_HANDS = (
    ROOT / "models" / "sdf" / "human_hand.sdf",
    ROOT / "models" / "sdf" / "four_finger_hand.sdf",
    SHARED / "hands" / "allegro_right" / "allegro_rh.sdf",
)
#: The issue's target: at least this fraction of the returned grasps of every hand picked.
TARGET_PICK_RATE = 0.90
#: The issue's aim for the object's motion during the approach and the closing.
QUIET_TRANSLATION, QUIET_ROTATION_DEG = 0.005, 5.0


def _pick_verdict(v: simulate.VerificationResult) -> dict[str, Any]:
    r = v.pick
    keys = (
        "failed_phase",
        "approach_translation",
        "approach_rotation_deg",
        "closing_translation",
        "closing_rotation_deg",
        "lifted",
        "lift_translation",
        "lift_rotation_deg",
        "shake_translation",
        "shake_rotation_deg",
        "shake_acceleration",
        "pregrasp",
        "approach",
    )
    return {
        "passed": bool(v.passed),
        "reason": v.reason,
        "seconds": v.seconds,
        "cpu_seconds": v.cpu_seconds,
        "squeeze_limit": v.squeeze_limit,
        **({k: getattr(r, k) for k in keys} if r is not None else {}),
    }


def run_plan(
    planner: dg.GraspPlanner,
    obj: dg.GraspObject,
    scene: Any,
    n: int,
    k: int,
    seed: int,
    params: simulate.VerificationParameters,
) -> dict[str, Any]:
    """Plan ``k`` grasps with ``n`` fingers in ``scene``, pick-test and hold-test each."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = planner.plan(obj, n_fingers=n, num_grasps=k, seed=seed, scene=scene)
    plan_seconds, plan_cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    picks = simulate.verify_result(result, planner.hand, obj, params, mode="pick")
    holds = simulate.verify_result(result, planner.hand, obj, params, mode="hold")
    grasps = [
        {
            "rank": p.grasp_rank,
            "pick": _pick_verdict(p),
            "hold": {"passed": bool(h.passed), "reason": h.reason, "seconds": h.seconds},
        }
        for p, h in zip(picks, holds, strict=True)
    ]
    return {
        "returned": len(result.grasps),
        "plan_seconds": plan_seconds,
        "plan_cpu": plan_cpu,
        "grasps": grasps,
        "message": "" if result.grasps else result.refinement.message,
        "error": None,
    }


def _quiet(pick: dict[str, Any]) -> bool:
    values = [
        pick.get(k, math.nan)
        for k in (
            "approach_translation",
            "closing_translation",
            "approach_rotation_deg",
            "closing_rotation_deg",
        )
    ]
    if not all(v is not None and math.isfinite(v) for v in values):
        return False
    return max(values[:2]) < QUIET_TRANSLATION and max(values[2:]) < QUIET_ROTATION_DEG


def summarize(
    hand: dict[str, Any], runs: list[dict[str, Any]], objects: list[str]
) -> dict[str, Any]:
    """One hand's row (module docstring)."""
    mine = [r for r in runs if r["hand"] == hand["label"]]
    grasps = [g for r in mine for g in r["grasps"]]
    returned = len(grasps)
    picked = sum(g["pick"]["passed"] for g in grasps)
    held = sum(g["hold"]["passed"] for g in grasps)
    measured = [
        g
        for g in grasps
        if math.isfinite(g["pick"].get("closing_translation", math.nan) or math.nan)
    ]
    failures = Counter(
        g["pick"].get("failed_phase") or "simulation" for g in grasps if not g["pick"]["passed"]
    )
    rate = picked / returned if returned else math.nan
    return {
        "hand": hand["label"],
        "fingers": hand.get("fingers"),
        "error": hand.get("error"),
        "plans": len(mine),
        "objects": len(objects),
        "objects_with_grasp": len({r["object"] for r in mine if r["returned"]}),
        "returned": returned,
        "picked": picked,
        "held": held,
        "pick_rate": rate,
        "hold_rate": held / returned if returned else math.nan,
        "plan_seconds_per_grasp": _median(
            [r["plan_seconds"] / r["returned"] for r in mine if r["returned"]]
        ),
        "pick_seconds_per_grasp": _median([g["pick"]["seconds"] for g in grasps]),
        "quiet": sum(_quiet(g["pick"]) for g in measured),
        "measured": len(measured),
        "failures": dict(failures),
        "plan_errors": sum(r["error"] is not None for r in mine),
        "target_met": hand.get("error") is None and returned > 0 and rate >= TARGET_PICK_RATE,
    }


def table(data: dict[str, Any]) -> str:
    """The markdown table (one row per hand), the failures by phase and the target check."""
    rows = [summarize(h, data["runs"], data["objects"]) for h in data["hands"]]

    def pct(a: int, b: int) -> str:
        return f"{a}/{b} ({100 * a / b:.0f} %)" if b else "-"

    def sec(x: float) -> str:
        return f"{x:.1f}" if math.isfinite(x) else "-"

    lines = [
        "| hand | fingers | objects with a grasp | returned | pick passed | hold passed "
        "| plan s/grasp | pick s/grasp | approach + closing < 5 mm, 5 deg | plans with an "
        "error |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['hand']} | {r['fingers'] if r['fingers'] is not None else '-'} | "
            f"{r['objects_with_grasp']}/{r['objects']} | {r['returned']} | "
            f"{pct(r['picked'], r['returned'])} | {pct(r['held'], r['returned'])} | "
            f"{sec(r['plan_seconds_per_grasp'])} | "
            f"{sec(r['pick_seconds_per_grasp'])} | {pct(r['quiet'], r['measured'])} | "
            f"{r['plan_errors']} |"
        )
    lines += ["", "Pick failures by the phase that failed first:"]
    for r in rows:
        failures = (
            ", ".join(f"{phase} {count}" for phase, count in sorted(r["failures"].items()))
            or "none"
        )
        lines.append(f"- {r['hand']}: {failures}")
    lines += [
        "",
        f"Target: pick success >= {100 * TARGET_PICK_RATE:.0f} % of the returned "
        "grasps for every hand.",
    ]
    for r in rows:
        why = (
            "the hand did not load"
            if r["error"]
            else (f"{pct(r['picked'], r['returned'])} picked" if r["returned"] else "no grasp")
        )
        lines.append(f"- {r['hand']}: {'met' if r['target_met'] else 'not met'}: {why}")
    return "\n".join(lines)


def _header(data: dict[str, Any]) -> str:
    return (
        f"# Pick benchmark\n\n{len(data['objects'])} objects resting on the table in their "
        f"most stable pose, {len(data['hands'])} hands, K = {data['k']}, n = "
        f"{data['fingers'] or '3..5'}, {data['params'].get('contact', 'auto')} contact, "
        f"{sum(data.get('elapsed', [0.0])):.0f} s wall, drake_grasp {dg.__version__}"
        f"{'' if data.get('complete') else ' (incomplete)'}\n"
    )


def write_outputs(data: dict[str, Any], out: Path) -> str:
    """Print and write ``OUT.md`` (the table) and ``OUT.json`` (every run); the table text."""
    text = _header(data) + "\n" + table(data) + "\n"
    print(text)
    write_json_atomically(Path(f"{out}.json"), data)
    Path(f"{out}.md").write_text(text)
    print(f"wrote {out}.md and {out}.json")
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--hands",
        nargs="+",
        type=Path,
        help="hand model files (default: the human and four-finger hands of "
        "models/sdf and the Allegro of ../shared/hands)",
    )
    parser.add_argument(
        "--objects", nargs="+", help="YCB name prefixes, e.g. 013 061 (default: all 20)"
    )
    parser.add_argument("--quick", action="store_true", help=f"objects {' '.join(QUICK)} only")
    parser.add_argument(
        "--fingers",
        nargs="+",
        type=int,
        help="finger counts (default: 3 to each hand's finger count, at most 5)",
    )
    parser.add_argument("-k", "--grasps", type=int, default=3, help="grasps per plan (3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--out",
        type=Path,
        default=ROOT / "benchmarks" / "results" / "pick",
        help="OUT.json and OUT.md (default benchmarks/results/pick)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="keep OUT.json's runs and skip their (hand, object, n)",
    )
    args = parser.parse_args(argv)

    paths = ycb_paths(list(QUICK) if args.quick and not args.objects else args.objects)
    if not paths:
        print(f"no YCB objects found in {YCB}", file=sys.stderr)
        return 2
    out_json = Path(f"{args.out}.json")
    previous: dict[str, Any] = {}
    if args.resume and out_json.exists():
        previous = json.loads(out_json.read_text())
        if previous.get("format") != FORMAT:
            print(f"{out_json} is not a pick benchmark file", file=sys.stderr)
            return 2
        print(f"resuming: {len(previous.get('runs', []))} plans in {out_json}")
    runs: list[dict[str, Any]] = previous.get("runs", [])
    done = {(r["hand"], r["object"], r["n"]) for r in runs}
    hands, planners = load_hands(args.hands or list(DEFAULT_HANDS))
    hands += [h for h in previous.get("hands", []) if h["label"] not in {g["label"] for g in hands}]
    elapsed_before = list(previous.get("elapsed", []))
    params = simulate.VerificationParameters()
    data: dict[str, Any] = {
        "format": FORMAT,
        "hands": hands,
        "objects": sorted({p.stem for p in paths} | set(previous.get("objects", []))),
        "k": args.grasps,
        "fingers": args.fingers,
        "seed": args.seed,
        "params": params.to_dict(),
        "target": f"pick success >= {TARGET_PICK_RATE:.0%}",
        "runs": runs,
        "scenes": previous.get("scenes", {}),
        "elapsed": [],
        "complete": False,
    }
    jobs = [
        (label, obj_path, n)
        for obj_path in paths
        for label, planner in planners.items()
        for n in range(3, min(5, len(planner.hand.fingers)) + 1)
        if (not args.fingers or n in args.fingers) and (label, obj_path.stem, n) not in done
    ]
    start = time.perf_counter()
    write_json_atomically(out_json, data)
    try:
        _run_jobs(jobs, planners, params, args, data, out_json, start, elapsed_before)
    except KeyboardInterrupt:
        print(
            f"interrupted: {len(runs)} plans in {out_json}; rerun with --resume to go on",
            file=sys.stderr,
        )
        return 130
    data["elapsed"] = [*elapsed_before, time.perf_counter() - start]
    data["complete"] = True
    write_outputs(data, args.out)
    return 0


def _run_jobs(
    jobs: list[tuple[str, Path, int]],
    planners: dict[str, dg.GraspPlanner],
    params: simulate.VerificationParameters,
    args: argparse.Namespace,
    data: dict[str, Any],
    out_json: Path,
    start: float,
    elapsed_before: list[float],
) -> None:
    """Plan and verify every (hand, object, n) of ``jobs``, appending to ``data["runs"]`` and
    rewriting ``out_json`` after each. An object and its resting scene are made once."""
    runs = data["runs"]
    objects: dict[Path, tuple[dg.GraspObject, Any]] = {}
    for i, (label, obj_path, n) in enumerate(jobs, start=1):
        run: dict[str, Any] = {"hand": label, "object": obj_path.stem, "n": n}
        try:
            if obj_path not in objects:
                obj = dg.load_object(obj_path, mass=YCB_MASSES.get(obj_path.stem))
                t0 = time.perf_counter()
                scene = resting_scene(obj)
                data["scenes"][obj_path.stem] = {
                    "X_WO": scene.X_WO.tolist(),
                    "seconds": time.perf_counter() - t0,
                }
                objects[obj_path] = (obj, scene)
            obj, scene = objects[obj_path]
            run.update(run_plan(planners[label], obj, scene, n, args.grasps, args.seed, params))
        except Exception as error:  # one failing plan must not stop the benchmark
            run.update(
                {
                    "returned": 0,
                    "plan_seconds": math.nan,
                    "plan_cpu": math.nan,
                    "grasps": [],
                    "message": "",
                    "error": f"{type(error).__name__}: {error}",
                    "traceback": traceback.format_exc(limit=4),
                }
            )
        runs.append(run)
        data["elapsed"] = [*elapsed_before, time.perf_counter() - start]
        write_json_atomically(out_json, data)  # partial results after every plan
        grasps = run["grasps"]
        status = (
            f"error: {run['error']}"
            if run["error"]
            else (
                f"pick {sum(g['pick']['passed'] for g in grasps)}/{len(grasps)}, hold "
                f"{sum(g['hold']['passed'] for g in grasps)}/{len(grasps)}"
            )
        )
        print(
            f"[{i}/{len(jobs)}] {label} {obj_path.stem} n={n}: {status} "
            f"({time.perf_counter() - start:.0f} s)",
            flush=True,
        )


if __name__ == "__main__":
    sys.exit(main())
