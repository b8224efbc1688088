"""Benchmark of the contact pipeline (METHOD part A) on the YCB objects in ../shared.

    python benchmarks/contacts.py [--runs 5] [--objects 003 006] [--out table.md]

Prints two markdown tables:

1. per YCB object and finger count n: median wall time over ``--runs`` runs of each stage
   (object load and regions are per object; candidates, feasibility, quality and ranking per
   n), |R|, |R_C|, |R_G|, candidates, feasible candidates and force-closure grasps;
2. time against mesh size: one object decimated (or subdivided) to about 1k, 4k, 16k and 64k
   faces, median time of the per-object and per-n stages.

The target of issue 2 is <= 0.3 s per n on a 16k-face scan and linear or better growth with
the face count. Decimation needs ``pip install fast-simplification``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

import drake_grasp as dg
from drake_grasp.pipeline import ContactPlanner, PlanReport

YCB = Path(__file__).resolve().parents[1].parent / "shared" / "objects" / "ycb"
PER_N = ("candidates", "feasibility", "quality", "ranking")


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def object_table(paths: list[Path], runs: int) -> list[str]:
    rows = [
        "| object | n | load ms | regions ms | cand. ms | feas. ms | quality ms | rank+FC ms "
        "| per-n ms | |R| | |R_C| | |R_G| | candidates | feasible | FC grasps |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    per_n_all: dict[int, list[float]] = {n: [] for n in (2, 3, 4, 5)}
    object_all: list[float] = []
    for path in paths:
        timings: dict[int, dict[str, list[float]]] = {n: {} for n in (2, 3, 4, 5)}
        load, regions = [], []
        last: dict[int, PlanReport] = {}
        for _ in range(runs):
            start = time.perf_counter()
            obj = dg.load_object(path)
            load.append(time.perf_counter() - start)
            planner = ContactPlanner(obj)
            regions.append(planner.region_seconds)
            for n in (2, 3, 4, 5):
                report = planner.plan(n).report
                last[n] = report
                for stage in PER_N:
                    timings[n].setdefault(stage, []).append(report.seconds.get(stage, 0.0))
                timings[n].setdefault("per_n", []).append(
                    sum(report.seconds.get(stage, 0.0) for stage in PER_N)
                )
        object_all.append(_median(load) + _median(regions))
        for n in (2, 3, 4, 5):
            r = last[n]
            med = {k: 1000 * _median(v) for k, v in timings[n].items()}
            per_n_all[n].append(med["per_n"] / 1000)
            first = n == 2
            rows.append(
                f"| {path.stem if first else ''} | {n} | "
                f"{f'{1000 * _median(load):.0f}' if first else ''} | "
                f"{f'{1000 * _median(regions):.0f}' if first else ''} | "
                f"{med['candidates']:.0f} | {med['feasibility']:.0f} | {med['quality']:.0f} | "
                f"{med['ranking']:.0f} | **{med['per_n']:.0f}** | {r.num_elements} | "
                f"{r.num_patches} | {r.num_grasping_regions} | {r.candidates} | {r.feasible} | "
                f"{r.grasps} |"
            )
        print(f"  {path.stem} done", file=sys.stderr)
    rows.append("")
    rows.append(
        "Medians over the objects: load + regions (once per object) "
        f"{1000 * _median(object_all):.0f} ms; per n: "
        + ", ".join(
            f"n = {n}: {1000 * _median(v):.0f} ms (max {1000 * max(v):.0f})"
            for n, v in per_n_all.items()
        )
        + "."
    )
    return rows


def _resized(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    current = mesh
    while len(current.faces) < 0.75 * faces:
        current = current.subdivide()
    if len(current.faces) > 1.25 * faces:
        import fast_simplification

        reduction = 1.0 - faces / len(current.faces)
        vertices, triangles = fast_simplification.simplify(
            np.asarray(current.vertices, dtype=np.float32),
            np.asarray(current.faces),
            target_reduction=reduction,
        )
        current = trimesh.Trimesh(vertices, triangles)
    return current


def scaling_table(path: Path, runs: int) -> list[str]:
    source = trimesh.load(path, force="mesh")
    source = trimesh.Trimesh(source.vertices, source.faces)  # merges the scan's vertices
    rows = [
        f"Time against mesh size ({path.stem}; medians of {runs} runs):",
        "",
        "| faces | load ms | regions ms | n=2 ms | n=3 ms | n=4 ms | n=5 ms | |R_C| | |R_G| |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for target in (1000, 4000, 16000, 64000):
        mesh = _resized(source, target)
        load, regions = [], []
        per_n: dict[int, list[float]] = {n: [] for n in (2, 3, 4, 5)}
        for _ in range(runs):
            start = time.perf_counter()
            obj = dg.load_object(mesh, name=path.stem)
            load.append(time.perf_counter() - start)
            planner = ContactPlanner(obj)
            regions.append(planner.region_seconds)
            for n in per_n:
                seconds = planner.plan(n).report.seconds
                per_n[n].append(sum(seconds.get(stage, 0.0) for stage in PER_N))
        rows.append(
            f"| {len(obj.faces)} | {1000 * _median(load):.0f} | {1000 * _median(regions):.0f} | "
            + " | ".join(f"{1000 * _median(v):.0f}" for v in per_n.values())
            + f" | {planner.regions.num_patches} | {planner.regions.num_grasping} |"
        )
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--objects", nargs="*", help="file name prefixes, e.g. 003 006")
    parser.add_argument("--scaling-object", default="006")
    parser.add_argument("--out", type=Path, help="also write the tables to this file")
    args = parser.parse_args()
    paths = sorted(YCB.glob("*.obj"))
    if args.objects:
        paths = [p for p in paths if any(p.name.startswith(o) for o in args.objects)]
    if not paths:
        print(f"no YCB objects found in {YCB}", file=sys.stderr)
        return 1
    scaling_path = next(
        p for p in sorted(YCB.glob("*.obj")) if p.name.startswith(args.scaling_object)
    )
    lines = [
        f"Contact pipeline, drake_grasp {dg.__version__}, ray backend "
        f"{ContactPlanner(dg.bundled_object('mug')).caster.backend}, "
        f"medians of {args.runs} runs",
        "",
    ]
    lines += object_table(paths, args.runs)
    lines += ["", *scaling_table(scaling_path, args.runs)]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
