"""Wall-clock timings that used to be asserts in the unit tests (which now check behaviour: the
cache is hit, the solver stops at its cap), measured here as medians over several runs.

    python benchmarks/timing.py [--runs 5] [--out table.md]

Each row: what is timed, the median, fastest and slowest wall time of ``--runs`` runs, the
median CPU time of this process (what the load of a shared machine does not inflate), and the
bound the unit test used to assert on the wall clock (a target on an idle two-core machine,
not a pass mark). The YCB row needs ../shared (or
``$DRAKE_GRASP_SHARED``); it is left out when the scans are not there.

- hand description: the four-finger hand analysed afresh, read from the disk cache, from the
  memory cache (tests/test_hand.py ``test_second_load_is_cached``);
- plant build without the decomposition cache: the bundled mug and YCB 006 with the human hand
  (tests/test_plant.py, formerly ``test_ycb_plant_build_time``);
- one IK solve with IPOPT capped at 20 ms per stage, human hand, four fingers on a box
  (tests/test_refine.py ``test_ipopt_time_cap_is_honoured``);
- the contact-wrench program: 40 contacts x 12 cases with ``time_limit=1e-4`` returning, and
  4 contacts x 6 cases solving (tests/test_wrench.py).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

import drake_grasp as dg
from drake_grasp.hands import cache as hand_cache
from drake_grasp.hands import load_hand
from drake_grasp.pipeline import ContactPlanner
from drake_grasp.plant import build_plant
from drake_grasp.refine import HandIK, IKParameters
from drake_grasp.wrench import disturbance_set, optimize_contact_forces

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("DRAKE_GRASP_SHARED") or ROOT.parent / "shared")
MUSTARD = SHARED / "objects" / "ycb" / "006_mustard_bottle.obj"


Row = tuple[str, list[float], list[float] | None, float | None]  # label, wall, CPU, bound


def timed(
    run: Callable[[], object], runs: int, prepare: Callable[[], object] | None = None
) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds of ``run()`` over ``runs`` runs, ``prepare()`` (untimed) before
    each."""
    wall, cpu = [], []
    for _ in range(runs):
        if prepare is not None:
            prepare()
        start, start_cpu = time.perf_counter(), time.process_time()
        run()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return wall, cpu


def hand_rows(runs: int) -> list[Row]:
    path = dg.bundled_hand("four_finger_hand")
    load_hand(path)  # written to the disk cache
    return [
        (
            "hand description, analysed afresh (four-finger hand)",
            *timed(lambda: load_hand(path, use_cache=False), runs),
            None,
        ),
        (
            "hand description, from the disk cache",
            *timed(lambda: load_hand(path), runs, hand_cache._memory_cache.clear),
            0.5,
        ),
        ("hand description, from the memory cache", *timed(lambda: load_hand(path), runs), None),
    ]


def plant_rows(runs: int) -> list[Row]:
    hand = load_hand(dg.bundled_hand("human_hand"))
    objects = [("bundled mug", dg.load_object(dg.bundled_object("mug")))]
    if MUSTARD.exists():
        objects.append(("YCB 006 mustard bottle", dg.load_object(MUSTARD)))
    return [
        (
            f"plant build without the decomposition cache, {name} (human hand)",
            *timed(lambda obj=obj: build_plant(hand, obj, use_cache=False), runs),
            15.0 if name.startswith("YCB") else None,
        )
        for name, obj in objects
    ]


def ik_rows(runs: int) -> list[Row]:
    hand = load_hand(dg.bundled_hand("human_hand"))
    box = trimesh.creation.box(extents=(0.05, 0.07, 0.09))
    for _ in range(4):
        box = box.subdivide()
    obj = dg.load_object(box, name="box")
    planner = dg.GraspPlanner(hand)
    contacts = ContactPlanner(
        obj, planner.hand_parameters(4), planner.config.pipeline.replace(num_grasps=1)
    ).plan(4)
    ik = HandIK(
        build_plant(hand, obj),
        obj,
        IKParameters(solver="ipopt", time_limit=0.02, max_iterations=100000, attempts=1),
    )
    grasp = contacts.grasps[0]
    return [
        (
            "IK solve, IPOPT capped at 20 ms per stage (human hand, n = 4, box)",
            *timed(lambda: ik.solve(grasp), runs),
            0.5,
        )
    ]


def wrench_rows(runs: int) -> list[Row]:
    mass, radius, origin = 0.5, 0.04, np.zeros(3)
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(40, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    loads = disturbance_set(mass)
    a = np.radians([0.0, 90.0, 180.0, 270.0])
    small_normals = np.stack([np.cos(a), np.sin(a), np.zeros(4)], axis=1)
    small_points = radius * small_normals
    optimize_contact_forces(small_points, small_normals, mass, origin, 0.5)  # warm-up
    small = [
        optimize_contact_forces(small_points, small_normals, mass, origin, 0.5) for _ in range(runs)
    ]
    return [
        (
            "wrench program, 40 contacts x 12 cases, time_limit 1e-4 s: returns",
            *timed(
                lambda: optimize_contact_forces(
                    radius * normals, normals, mass, origin, 0.5, loads=loads, time_limit=1e-4
                ),
                runs,
            ),
            0.5,
        ),
        (
            "wrench program, 4 contacts x 6 cases: solver time (its own clock)",
            [r.solve_time for r in small],
            None,
            0.05,
        ),
        (
            "wrench program, 4 contacts x 6 cases: whole call (its own clock)",
            [r.total_time for r in small],
            None,
            0.1,
        ),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    rows = [
        "| timed | runs | median s | fastest s | slowest s | median CPU s | former test bound s |",
        "|---|---|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as cache:
        os.environ["DRAKE_GRASP_CACHE"] = cache  # this process only: cold caches
        for measure in (hand_rows, plant_rows, ik_rows, wrench_rows):
            for label, wall, cpu, bound in measure(args.runs):
                rows.append(
                    f"| {label} | {len(wall)} | {statistics.median(wall):.4f} | "
                    f"{min(wall):.4f} | {max(wall):.4f} | "
                    f"{'' if cpu is None else f'{statistics.median(cpu):.4f}'} | "
                    f"{'' if bound is None else f'{bound:g}'} |"
                )
                print(rows[-1], file=sys.stderr)
    text = "\n".join(rows)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
