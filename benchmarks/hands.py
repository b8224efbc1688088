"""Benchmark: physics-verified grasps per hand, on the 20 YCB objects.

    python benchmarks/hands.py [--quick] [-k 3] [--hands PATH ...] [--objects 013 061]
                               [--fingers 2 3] [--out benchmarks/results/hands] [--resume]
    python benchmarks/hands.py --merge A.json B.json --out C

For every hand (the shipped ``models/sdf/*.sdf`` and the published hands of ``../shared/hands``,
or ``--hands``), every YCB object of ``../shared/objects/ycb`` (loaded with its measured mass,
``benchmarks/ycb_masses.json``, as ``benchmarks/verify.py`` does) and every n = 2..the hand's
finger count, the planner (:meth:`drake_grasp.GraspPlanner.plan`) returns up to K grasps and
each is verified in the Drake simulation (:func:`drake_grasp.simulate.verify_result`: k = 1,
six directions; a grasp whose simulation crashes counts as failed).

Per hand: the objects with at least one verified grasp, the returned grasps, how many passed,
the pass rate, the median planning time per returned grasp (the plan's wall time over its
returned grasps, median over plans) and verification time per grasp, and the plans that failed
with an error. A hand that cannot be loaded is a row with its error. At the end, the target
check per hand: verified grasps on at least 15 of the 20 objects (scaled to the objects run,
ceil(0.75 N)) and >= 85 % of the returned grasps passing.

Writes ``OUT.json`` after every plan (atomically: a temporary file, then ``os.replace``), so an
interrupted run leaves its data and ``--resume`` skips the (hand, object, n) already there;
``OUT.md`` (the table) at the end. ``--merge`` combines the JSON of runs made in parallel (one
process per core, e.g. split by ``--hands``) into ``OUT.json`` and ``OUT.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np
from verify import QUICK, ROOT, SHARED, YCB, YCB_MASSES

import drake_grasp as dg
from drake_grasp import simulate

FORMAT = "drake_grasp.HandsBenchmark/1"
#: The published hands in ../shared/hands (one model file each).
PUBLISHED_HANDS = (
    "allegro_right/allegro_rh.sdf",
    "leap_hand_urdf/leap_hand_right.urdf",
    "panda_gripper_urdf/panda_gripper_glb.urdf",
    "shadow_hand_mjcf/right_hand.xml",
    "robotiq_2f85_mjcf/2f85.xml",
)
#: The target: verified grasps on at least this fraction of the objects (15 of 20) ...
TARGET_OBJECT_FRACTION = 0.75
#: ... and at least this fraction of the returned grasps passing.
TARGET_PASS_RATE = 0.85
TARGET_TEXT = (
    "every hand gets verified grasps on at least 15 of the 20 objects, and >= 85 % "
    "of the returned grasps of every hand pass"
)


def default_hands() -> list[Path]:
    """The shipped hands (models/sdf/*.sdf), then the published ones (PUBLISHED_HANDS)."""
    return sorted((ROOT / "models" / "sdf").glob("*.sdf")) + [
        SHARED / "hands" / name for name in PUBLISHED_HANDS
    ]


def hand_label(path: Path) -> str:
    """A short name: the folder's name for a published hand (their files are called e.g.
    right_hand.xml), else the file's stem."""
    path = Path(path).resolve()
    if path.parent.parent == (SHARED / "hands").resolve():
        return path.parent.name
    return path.stem


def ycb_paths(prefixes: list[str] | None) -> list[Path]:
    """The YCB meshes whose names start with one of ``prefixes`` (all when None)."""
    paths = sorted(YCB.glob("*.obj"))
    if prefixes:
        paths = [p for p in paths if any(p.name.startswith(x) for x in prefixes)]
    return paths


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def write_json_atomically(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace`` (a reader, or an
    interruption, never sees half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_jsonable))
    os.replace(tmp, path)


def run_plan(
    planner: dg.GraspPlanner,
    obj: dg.GraspObject,
    n: int,
    k: int,
    seed: int,
    params: simulate.VerificationParameters,
) -> dict[str, Any]:
    """Plan ``k`` grasps with ``n`` fingers and verify each returned one: counts, the plan's
    wall and CPU seconds, and per grasp the verdict, reason and verification seconds."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = planner.plan(obj, n_fingers=n, num_grasps=k, seed=seed)
    plan_seconds, plan_cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    verifications = simulate.verify_result(result, planner.hand, obj, params)
    verdicts = [
        {
            "rank": v.grasp_rank,
            "passed": bool(v.passed),
            "reason": v.reason,
            "seconds": v.seconds,
            "cpu_seconds": v.cpu_seconds,
            "contact_model": v.contact_model,
        }
        for v in verifications
    ]
    return {
        "returned": len(result.grasps),
        "passed": sum(v["passed"] for v in verdicts),
        "plan_seconds": plan_seconds,
        "plan_cpu": plan_cpu,
        "verdicts": verdicts,
        "message": "" if result.grasps else result.refinement.message,
        "error": None,
    }


def _median(values: list[float]) -> float:
    values = [v for v in values if math.isfinite(v)]
    return statistics.median(values) if values else math.nan


def summarize(
    hand: dict[str, Any], runs: list[dict[str, Any]], objects: list[str]
) -> dict[str, Any]:
    """One hand's row: objects with >= 1 verified grasp (of ``objects``), returned, passed,
    pass rate, median plan seconds per returned grasp and verification seconds per grasp,
    plans that errored, and whether it meets the target."""
    mine = [r for r in runs if r["hand"] == hand["label"]]
    returned = sum(r["returned"] for r in mine)
    passed = sum(r["passed"] for r in mine)
    verified_objects = sorted({r["object"] for r in mine if r["passed"] > 0})
    need = math.ceil(TARGET_OBJECT_FRACTION * len(objects))
    rate = passed / returned if returned else math.nan
    met = (
        hand.get("error") is None
        and len(verified_objects) >= need
        and returned > 0
        and rate >= TARGET_PASS_RATE
    )
    return {
        "hand": hand["label"],
        "fingers": hand.get("fingers"),
        "error": hand.get("error"),
        "plans": len(mine),
        "objects_verified": len(verified_objects),
        "objects": len(objects),
        "objects_needed": need,
        "returned": returned,
        "passed": passed,
        "pass_rate": rate,
        "plan_seconds_per_grasp": _median(
            [r["plan_seconds"] / r["returned"] for r in mine if r["returned"]]
        ),
        "verify_seconds_per_grasp": _median([v["seconds"] for r in mine for v in r["verdicts"]]),
        "plan_errors": sum(r["error"] is not None for r in mine),
        "target_met": met,
    }


def table(data: dict[str, Any]) -> str:
    """The markdown table (one row per hand) and the target check."""
    objects = data["objects"]
    rows = [summarize(h, data["runs"], objects) for h in data["hands"]]
    lines = [
        "| hand | fingers | objects with a verified grasp | returned | passed | pass rate "
        "| plan s/grasp | verify s/grasp | plans with an error | note |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rate = f"{100 * r['pass_rate']:.0f} %" if r["returned"] else "-"

        def sec(x: float) -> str:
            return f"{x:.1f}" if math.isfinite(x) else "-"

        note = f"load error: {r['error']}" if r["error"] else ""
        lines.append(
            f"| {r['hand']} | {r['fingers'] if r['fingers'] is not None else '-'} | "
            f"{r['objects_verified']}/{r['objects']} | {r['returned']} | "
            f"{r['passed']} | {rate} | {sec(r['plan_seconds_per_grasp'])} | "
            f"{sec(r['verify_seconds_per_grasp'])} | {r['plan_errors']} | {note} |"
        )
    need = math.ceil(TARGET_OBJECT_FRACTION * len(objects))
    scaled = (
        ""
        if len(objects) == 20
        else f" (run on {len(objects)} objects: at least {need} of {len(objects)})"
    )
    lines += ["", f"Target: {TARGET_TEXT}{scaled}."]
    for r in rows:
        if r["error"]:
            why = "the hand did not load"
        else:
            rate = f"{100 * r['pass_rate']:.0f} %" if r["returned"] else "no grasp"
            why = (
                f"verified grasps on {r['objects_verified']}/{r['objects']} objects "
                f"(need {r['objects_needed']}), {rate} of {r['returned']} returned grasps "
                "pass (need 85 %)"
            )
        lines.append(f"- {r['hand']}: {'met' if r['target_met'] else 'not met'}: {why}")
    lines += ["", per_finger_count_table(data)]
    return "\n".join(lines)


def per_finger_count_table(data: dict[str, Any]) -> str:
    """The markdown table per (hand, n): objects with a verified grasp, passed / returned,
    pass rate."""
    lines = [
        "Per finger count:",
        "",
        "| hand | n | objects with a verified grasp | passed / returned | pass rate |",
        "|---|---|---|---|---|",
    ]
    for hand in data["hands"]:
        mine = [r for r in data["runs"] if r["hand"] == hand["label"]]
        for n in sorted({r["n"] for r in mine}):
            at_n = [r for r in mine if r["n"] == n]
            returned = sum(r["returned"] for r in at_n)
            passed = sum(r["passed"] for r in at_n)
            objects = len({r["object"] for r in at_n if r["passed"] > 0})
            rate = f"{100 * passed / returned:.0f} %" if returned else "-"
            lines.append(
                f"| {hand['label']} | {n} | {objects}/{len(data['objects'])} | "
                f"{passed}/{returned} | {rate} |"
            )
    return "\n".join(lines)


def _header(data: dict[str, Any]) -> str:
    parts = data.get("merged_from")
    origin = f", merged from {len(parts)} runs" if parts else ""
    options = data.get("planner_options") or {}
    if options:
        origin += ", planner " + ", ".join(f"{k} = {v}" for k, v in sorted(options.items()))
    return (
        f"# Hands benchmark\n\n{len(data['objects'])} objects, {len(data['hands'])} hands, "
        f"K = {data['k']}, n = {data['fingers'] or '2..fingers'}, "
        f"{data['params'].get('contact', 'auto')} contact{origin}, "
        f"{sum(data.get('elapsed', [0.0])):.0f} s wall, drake_grasp {dg.__version__}\n"
    )


def write_outputs(data: dict[str, Any], out: Path) -> str:
    """Print and write ``OUT.md`` (the table) and ``OUT.json`` (every run); the table text."""
    text = _header(data) + "\n" + table(data) + "\n"
    print(text)
    write_json_atomically(Path(f"{out}.json"), data)
    Path(f"{out}.md").write_text(text)
    print(f"wrote {out}.md and {out}.json")
    return text


def merge(paths: list[Path], out: Path) -> int:
    """Combine benchmark JSON files (``--merge``): the union of their runs (a later file's run
    of the same hand, object and n wins), hands and objects."""
    datas = [json.loads(Path(p).read_text()) for p in paths]
    runs: dict[tuple, dict[str, Any]] = {}
    hands: dict[str, dict[str, Any]] = {}
    for d in datas:
        if d.get("format") != FORMAT:
            print(f"{d.get('format')!r} is not a hands benchmark file", file=sys.stderr)
            return 2
        for r in d["runs"]:
            runs[(r["hand"], r["object"], r["n"])] = r
        for h in d["hands"]:
            hands[h["label"]] = h
    if len({json.dumps(d.get("planner_options") or {}, sort_keys=True) for d in datas}) > 1:
        print("the runs were made with different --planner-option settings", file=sys.stderr)
        return 2
    data = {
        **datas[0],
        "hands": list(hands.values()),
        "runs": list(runs.values()),
        "objects": sorted({o for d in datas for o in d["objects"]}),
        "elapsed": [e for d in datas for e in d.get("elapsed", [])],
        "merged_from": [str(p) for p in paths],
        "complete": all(d.get("complete", False) for d in datas),
    }
    write_outputs(data, out)
    return 0


def load_hands(
    paths: list[Path], planner_options: dict[str, Any] | None = None
) -> tuple[list[dict[str, Any]], dict[str, dg.GraspPlanner]]:
    """A planner per hand that loads (with ``planner_options``, PlannerParameters fields);
    every hand's entry (label, path, fingers or error)."""
    hands, planners = [], {}
    for path in paths:
        label = hand_label(path)
        while any(h["label"] == label for h in hands):  # two files with the same name
            label += "'"
        entry: dict[str, Any] = {"label": label, "path": str(path), "fingers": None, "error": None}
        try:
            planner = dg.GraspPlanner(path, dg.PlannerParameters(**(planner_options or {})))
            planners[label] = planner
            entry["fingers"] = len(planner.hand.fingers)
        except Exception as error:  # a hand that fails to load is a row, not a crash
            entry["error"] = (
                f"{type(error).__name__}: {str(error).strip().splitlines()[0]}"
                if str(error).strip()
                else type(error).__name__
            )
            print(f"hand {label}: {entry['error']}", file=sys.stderr)
        hands.append(entry)
    return hands, planners


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--hands",
        nargs="+",
        type=Path,
        help="hand model files (default: models/sdf/*.sdf and the published "
        "hands in ../shared/hands)",
    )
    parser.add_argument(
        "--objects", nargs="+", help="YCB name prefixes, e.g. 013 061 (default: all 20)"
    )
    parser.add_argument("--quick", action="store_true", help=f"objects {' '.join(QUICK)} only")
    parser.add_argument(
        "--fingers",
        nargs="+",
        type=int,
        help="finger counts (default: 2 to each hand's finger count)",
    )
    parser.add_argument("-k", "--grasps", type=int, default=3, help="grasps per plan (3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--out",
        type=Path,
        default=ROOT / "benchmarks" / "results" / "hands",
        help="OUT.json and OUT.md (default benchmarks/results/hands)",
    )
    parser.add_argument(
        "--wall-time-limit",
        type=float,
        default=simulate.VerificationParameters().wall_time_limit,
        metavar="S",
        help="wall-time cap per verified grasp, s (the simulation's default); a machine "
        "loaded by parallel runs needs more for the same simulation",
    )
    parser.add_argument(
        "--planner-option",
        nargs="+",
        default=[],
        metavar="NAME=VALUE",
        help="PlannerParameters fields (VALUE as JSON: true, 0.5), e.g. hull_tips_on_surface=true",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="keep OUT.json's runs and skip their (hand, object, n)",
    )
    parser.add_argument(
        "--merge",
        nargs="+",
        type=Path,
        metavar="JSON",
        help="only combine the JSON of runs made in parallel into OUT",
    )
    args = parser.parse_args(argv)
    if args.merge:
        return merge(args.merge, args.out)

    paths = ycb_paths(list(QUICK) if args.quick and not args.objects else args.objects)
    if not paths:
        print(f"no YCB objects found in {YCB}", file=sys.stderr)
        return 2
    out_json = Path(f"{args.out}.json")
    previous: dict[str, Any] = {}
    if args.resume and out_json.exists():
        previous = json.loads(out_json.read_text())
        print(f"resuming: {len(previous.get('runs', []))} plans in {out_json}")
    runs: list[dict[str, Any]] = previous.get("runs", [])
    done = {(r["hand"], r["object"], r["n"]) for r in runs}
    planner_options = {
        name: json.loads(value)
        for name, value in (option.split("=", 1) for option in args.planner_option)
    }
    hands, planners = load_hands(args.hands or default_hands(), planner_options)
    # Hands of the interrupted run that are not given again keep their rows.
    hands += [h for h in previous.get("hands", []) if h["label"] not in {g["label"] for g in hands}]
    elapsed_before = list(previous.get("elapsed", []))
    params = simulate.VerificationParameters(wall_time_limit=args.wall_time_limit)
    data: dict[str, Any] = {
        "format": FORMAT,
        "hands": hands,
        "objects": sorted({p.stem for p in paths} | set(previous.get("objects", []))),
        "k": args.grasps,
        "fingers": args.fingers,
        "seed": args.seed,
        "params": params.to_dict(),
        "planner_options": planner_options,
        "target": TARGET_TEXT,
        "runs": runs,
        "elapsed": [],
        "complete": False,
    }
    jobs = [
        (label, obj_path, n)
        for label, planner in planners.items()
        for obj_path in paths
        for n in range(2, len(planner.hand.fingers) + 1)
        if (not args.fingers or n in args.fingers) and (label, obj_path.stem, n) not in done
    ]
    start = time.perf_counter()
    objects: dict[Path, dg.GraspObject] = {}
    write_json_atomically(out_json, data)
    try:
        _run_jobs(jobs, planners, objects, params, args, data, out_json, start, elapsed_before)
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
    objects: dict[Path, dg.GraspObject],
    params: simulate.VerificationParameters,
    args: argparse.Namespace,
    data: dict[str, Any],
    out_json: Path,
    start: float,
    elapsed_before: list[float],
) -> None:
    """Plan and verify every (hand, object, n) of ``jobs``, appending to ``data["runs"]`` and
    rewriting ``out_json`` after each."""
    runs = data["runs"]
    for i, (label, obj_path, n) in enumerate(jobs, start=1):
        run: dict[str, Any] = {"hand": label, "object": obj_path.stem, "n": n}
        try:
            if obj_path not in objects:
                objects[obj_path] = dg.load_object(obj_path, mass=YCB_MASSES.get(obj_path.stem))
            run.update(
                run_plan(planners[label], objects[obj_path], n, args.grasps, args.seed, params)
            )
        except Exception as error:  # one failing plan must not stop the benchmark
            run.update(
                {
                    "returned": 0,
                    "passed": 0,
                    "plan_seconds": math.nan,
                    "plan_cpu": math.nan,
                    "verdicts": [],
                    "message": "",
                    "error": f"{type(error).__name__}: {error}",
                    "traceback": traceback.format_exc(limit=4),
                }
            )
        runs.append(run)
        data["elapsed"] = [*elapsed_before, time.perf_counter() - start]
        write_json_atomically(out_json, data)  # partial results after every plan
        status = (
            f"error: {run['error']}"
            if run["error"]
            else f"{run['passed']}/{run['returned']} passed"
        )
        print(
            f"[{i}/{len(jobs)}] {label} {obj_path.stem} n={n}: {status} "
            f"({time.perf_counter() - start:.0f} s)",
            flush=True,
        )


if __name__ == "__main__":
    sys.exit(main())
