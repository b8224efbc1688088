"""Benchmark of refinement (METHOD part B): contact pipeline + IK + contact-wrench program.

    python benchmarks/refine.py [--objects 003 006] [--hands four_finger_hand allegro]
                                [--fingers 3 4] [--grasps 5] [--runs 3] [--out table.md]

For each YCB object in ../shared, hand and finger count: plan ``--grasps`` refined grasps
``--runs`` times (the object's plant is built once per hand and object, outside the timing:
its convex decomposition is cached on disk) and report the median time per refined grasp
(wall time of the whole plan divided by the grasps it returned), the IK success rate over the
candidates refined, the largest penetration, the median Ferrari-Canny epsilon and wrench margin.
The target of issue 4: a median of at most 0.3 s per refined grasp for the four-finger hand.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import drake_grasp as dg

ROOT = Path(__file__).resolve().parents[1]
YCB = ROOT.parent / "shared" / "objects" / "ycb"
HANDS = {
    "human_hand": ROOT / "models" / "sdf" / "human_hand.sdf",
    "four_finger_hand": ROOT / "models" / "sdf" / "four_finger_hand.sdf",
    "three_finger_hand": ROOT / "models" / "sdf" / "three_finger_hand.sdf",
    "two_finger_pinch": ROOT / "models" / "sdf" / "two_finger_pinch.sdf",
    "allegro": ROOT.parent / "shared" / "hands" / "allegro_right" / "allegro_rh.sdf",
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", nargs="*", help="YCB file-name prefixes (default: all)")
    parser.add_argument(
        "--hands", nargs="*", default=["four_finger_hand", "allegro"], choices=sorted(HANDS)
    )
    parser.add_argument("--fingers", nargs="*", type=int, default=[3, 4])
    parser.add_argument("--grasps", type=int, default=5)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    paths = sorted(YCB.glob("*.obj"))
    if args.objects:
        paths = [p for p in paths if any(p.name.startswith(o) for o in args.objects)]
    rows = [
        "| hand | object | n | s / grasp | grasps | IK success | max pen. mm | "
        "epsilon | margin | contacts s | IK s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    per_hand: dict[str, list[float]] = {}
    for hand_name in args.hands:
        planner = dg.GraspPlanner(HANDS[hand_name])
        for path in paths:
            obj = dg.load_object(path)
            planner._system(obj)  # build (and cache) the plant outside the timing
            for n in args.fingers:
                if n > planner.hand.num_fingers:
                    continue
                per_grasp, results = [], []
                for _ in range(args.runs):
                    start = time.perf_counter()
                    result = planner.plan(obj, n_fingers=n, num_grasps=args.grasps)
                    elapsed = time.perf_counter() - start
                    results.append(result)
                    if result.grasps:
                        per_grasp.append(elapsed / len(result.grasps))
                last = results[-1]
                refined = sum(r.refinement.refined for r in results)
                ik_ok = sum(r.refinement.refined - r.refinement.ik_failed for r in results)
                grasps = last.grasps
                epsilon = np.median([g.epsilon for g in grasps]) if grasps else float("nan")
                margin = np.median([g.wrench_margin for g in grasps]) if grasps else float("nan")
                median = statistics.median(per_grasp) if per_grasp else float("nan")
                per_hand.setdefault(hand_name, []).extend(per_grasp)
                rows.append(
                    f"| {hand_name} | {path.stem} | {n} | {median:.3f} | {len(grasps)} | "
                    f"{ik_ok}/{refined} | "
                    f"{1000 * max((g.max_penetration for g in grasps), default=0):.2f} | "
                    f"{epsilon:.4f} | {margin:.2f} | "
                    f"{last.refinement.seconds.get('contacts', 0):.2f} | "
                    f"{last.refinement.seconds.get('refinement', 0):.2f} |"
                )
                print(rows[-1], file=sys.stderr)
    rows.append("")
    for hand_name, values in per_hand.items():
        rows.append(
            f"{hand_name}: median {statistics.median(values):.3f} s per refined grasp "
            f"over {len(values)} plans"
            if values
            else f"{hand_name}: no grasps"
        )
    text = "\n".join(rows)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
