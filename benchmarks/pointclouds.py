"""Benchmark: grasps planned on point clouds, verified against the TRUE mesh (issue 16).

    python benchmarks/pointclouds.py [--objects 005 013 061] [--hands three_finger_hand
                                     human_hand] [-n 3 4] [-k 2] [--elevations 35 55 |
                                     --views 35 55 45@120] [--normal-error 5] [--resume]
                                     [--out benchmarks/results/pointclouds_single]

For each YCB object (../shared/objects/ycb; default a quick subset of 3), resting on a table in
its most stable pose X_WO, Drake's renderer (:mod:`drake_grasp.camera`, 320 x 240, 45 degree
field of view, 1.5 mm depth noise, grazing pixels dropped) takes 6 views around it at 35 degrees
elevation, 0.6 m away, and one single view per ``--elevations`` angle (the first azimuth, 0.6 m
away; a robot's camera looks down at 30-60 degrees), or per ``--views`` item (ELEVATION or
ELEVATION@AZIMUTH, degrees: ``45@120`` looks from 120 degrees round the object). The inputs
planned, each with its table as the scene, with every ``-n`` finger count:

* ``mesh``: the true mesh in the world frame (the reference);
* ``fused``: the 6 views' clouds together (the table removed by RANSAC, surface nets);
* ``single35``, ``single55``, ``single45@120``, ...: one view, its camera position given (a
  partial view, the default symmetric completion, contacts on observed surface first, then on
  the completion; the friction cones narrowed by ``--normal-error`` degrees,
  ``CloudParameters.normal_error_deg``).

Every input gets the object's measured mass (benchmarks/ycb_masses.json); the grasps (object
frame = the world frame of the clouds) are verified in Drake
(:func:`drake_grasp.simulate.verify_result`) on the TRUE mesh with that mass, so an error in the
reconstruction or in a partial view's CoG estimate shows up as a failed grasp. Printed and
written (``OUT.json``, ``OUT.md``, atomically): per object and input, the reconstruction's
Chamfer and Hausdorff distances to the true surface (mm), the CoG error (mm), the grasps
returned and passed, how many have a contact on assumed surface (and how many of those passed),
and the largest distance of the returned grasps' observed and assumed contacts from the true
surface (mm). For each single view, the three completions (symmetric, mirror, convex hull) are
compared on their fidelity alone: the mean and 95th-percentile distance from the true surface
the camera did not see (true-surface samples more than 5 mm from every view point, above the
table) to the completed surface, and the CoG error. With Open3D installed the fused clouds'
Poisson reconstruction is measured too (fidelity only). ``OUT.json`` is rewritten after every
row; ``--resume`` keeps its rows and plans only the (object, hand, input, n) it lacks.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np
import trimesh
from scipy.optimize import minimize
from scipy.spatial import cKDTree

import drake_grasp as dg
from drake_grasp import simulate
from drake_grasp.camera import CameraParameters, orbit_eyes, render_views, resting_pose
from drake_grasp.pointclouds import (
    CloudParameters,
    assumed_geometry,
    disc_normals,
    surface_distances,
)
from drake_grasp.scene import Scene

ROOT = Path(__file__).resolve().parents[1]
YCB = ROOT.parent / "shared" / "objects" / "ycb"
MASSES: dict[str, float] = json.loads((ROOT / "benchmarks" / "ycb_masses.json").read_text())[
    "masses"
]
QUICK = ("005", "013", "061")
INPUT_KINDS = ("mesh", "fused", "single")
COMPLETIONS = ("symmetric", "mirror", "convex_hull")


def git_commit() -> str:
    """The checkout's commit (short hash, "+ changes" when the tree differs from it)."""

    def run_git(*arguments: str) -> str:
        return subprocess.run(
            ["git", *arguments], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        dirty = run_git("status", "--porcelain", "--untracked-files=no")
        return run_git("rev-parse", "--short", "HEAD") + (" + changes" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(handle, "w") as out:
        out.write(text)
    os.replace(tmp, path)


def parse_view(text: str) -> tuple[float, float]:
    """A ``--views`` item: "ELEVATION" or "ELEVATION@AZIMUTH" (degrees)."""
    elevation, _, azimuth = text.partition("@")
    try:
        return float(elevation), float(azimuth or 0.0)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"a view is ELEVATION or ELEVATION@AZIMUTH in degrees, got {text!r}"
        ) from None


def view_label(elevation: float, azimuth: float) -> str:
    """``single35`` (azimuth 0, the labels of earlier runs) or ``single45@120``."""
    return f"single{elevation:g}" + (f"@{azimuth:g}" if azimuth else "")


def inputs_for(
    path: Path,
    mass: float,
    views: list[tuple[float, float]],
    kinds: tuple[str, ...] = INPUT_KINDS,
    inset_mm: float = 0.0,
    normal_error_deg: float = CloudParameters.normal_error_deg,
) -> tuple[dg.GraspObject, dict[str, tuple]]:
    """The true object in the world and the inputs (object, scene, cloud facts) by label,
    those of ``kinds`` ("mesh", "fused", "single") only; single views from each (elevation,
    azimuth) of ``views``, with ``assumed_inset`` = ``inset_mm`` and ``normal_error_deg``."""
    true = dg.load_object(path, mass=mass)
    X_WO = resting_pose(true.mesh)
    world = dg.load_object(true.mesh.copy().apply_transform(X_WO), mass=mass, name=path.stem)
    centre = world.mesh.bounds.mean(axis=0)
    camera = CameraParameters(width=320, height=240)
    clouds = []
    if "fused" in kinds:
        views = render_views(path, X_WO, orbit_eyes(centre, 0.6, 35.0, 6), camera)
        clouds.append(("fused", np.concatenate([v.points for v in views]), None))
    for elevation, azimuth in views if "single" in kinds else ():
        (view,) = render_views(path, X_WO, orbit_eyes(centre, 0.6, elevation, 1, azimuth), camera)
        clouds.append((view_label(elevation, azimuth), view.points, view.eye))
    out: dict[str, tuple] = {}
    if "mesh" in kinds:
        out["mesh"] = (world, Scene(X_WO=np.eye(4), table_height=0.0), {})
    for label, points, eye in clouds:
        params = (
            CloudParameters()
            if eye is None
            else CloudParameters(
                viewpoint=tuple(eye),
                assumed_inset=inset_mm / 1000,
                normal_error_deg=normal_error_deg,
            )
        )
        start = time.perf_counter()
        obj = dg.load_object(points, mass=mass, name=f"{path.stem}_{label}", cloud=params)
        facts = {
            "points": len(points),
            "object_points": len(obj.points),
            "view": obj.view,
            "load_seconds": time.perf_counter() - start,
            "com_error_mm": 1000 * float(np.linalg.norm(obj.com - world.com)),
            "assumed_area": float(obj.mesh.area_faces[obj.assumed_faces].sum() / obj.mesh.area),
            **{f"{k}_mm": 1000 * v for k, v in surface_distances(obj.mesh, world.mesh).items()},
        }
        if eye is None:
            try:
                poisson = dg.load_object(
                    points, mass=mass, cloud=CloudParameters(reconstruction="poisson")
                )
                facts["poisson"] = {
                    f"{k}_mm": 1000 * v
                    for k, v in surface_distances(poisson.mesh, world.mesh).items()
                }
            except dg.InvalidParameterError:  # no Open3D
                pass
        else:
            facts["completions"] = completion_fidelity(points, eye, mass, world)
            facts["centre"] = centre_error(obj, world, eye)
        out[label] = (obj, obj.support_scene(), facts)
    return world, out


def completion_fidelity(
    points: np.ndarray, eye: np.ndarray, mass: float, world: dg.GraspObject
) -> dict[str, dict[str, float]]:
    """Per completion: the mean and 95th-percentile distance (mm) from the true surface the
    camera did not see (true-surface samples above the table more than 5 mm from every view
    point) to the completed surface, and the CoG error (mm)."""
    samples = trimesh.sample.sample_surface(world.mesh, 20000, seed=0)[0]
    samples = samples[samples[:, 2] > 0.003]  # the face on the table is never seen
    unseen = samples[cKDTree(points).query(samples)[0] > 0.005]
    out = {}
    for completion in COMPLETIONS:
        obj = dg.load_object(
            points, mass=mass, cloud=CloudParameters(viewpoint=tuple(eye), completion=completion)
        )
        surface = trimesh.sample.sample_surface(obj.mesh, 20000, seed=1)[0]
        distance = cKDTree(surface).query(unseen)[0]
        out[completion] = {
            "unseen_mean_mm": 1000 * float(distance.mean()),
            "unseen_p95_mm": 1000 * float(np.percentile(distance, 95)),
            "com_error_mm": 1000 * float(np.linalg.norm(obj.com - world.com)),
        }
    return out


def true_half_turn_centre(world: dg.GraspObject) -> np.ndarray:
    """(2,) the vertical axis (x, y in the world) about which a half turn maps the true
    surface nearest onto itself (mean nearest distance of the turned surface samples, Nelder-
    Mead from the area centroid): what the symmetric completion's axis should be."""
    samples = trimesh.sample.sample_surface(world.mesh, 6000, seed=2)[0]
    samples = samples[samples[:, 2] > 0.003]
    tree = cKDTree(samples)

    def cost(c: np.ndarray) -> float:
        turned = samples.copy()
        turned[:, :2] = 2.0 * c - samples[:, :2]
        return float(tree.query(turned)[0].mean())

    start = samples[:, :2].mean(axis=0)
    return minimize(cost, start, method="Nelder-Mead", options={"xatol": 1e-5}).x


def centre_error(obj: dg.GraspObject, world: dg.GraspObject, eye: np.ndarray) -> dict:
    """The symmetric completion's axis against :func:`true_half_turn_centre`: the error (mm)
    along the horizontal view direction (+ farther from the camera) and across it."""
    if getattr(obj, "symmetry", None) is None:
        return {}
    R, t = obj.symmetry[:3, :3], obj.symmetry[:3, 3]
    # A half turn about a vertical axis through c: t = c - R c = 2 c (x, y).
    axis = 0.5 * t[:2] if np.allclose(R[:2, :2], -np.eye(2), atol=0.05) else np.full(2, np.nan)
    truth = true_half_turn_centre(world)
    view = truth - np.asarray(eye, float)[:2]
    view /= np.linalg.norm(view)
    error = axis - truth
    return {
        "along_view_mm": 1000 * float(error @ view),
        "across_view_mm": 1000 * float(error @ np.array([-view[1], view[0]])),
    }


def grasp_diagnostics(
    result: dg.PlanResult, verdicts: list, world: dg.GraspObject, obj: dg.GraspObject
) -> list[dict]:
    """Per returned grasp, why it may fail against the true mesh: each contact's signed gap
    along its outward normal from the true surface (mm; + the planned contact lies outside
    the true object, the fingertip stops short of it; - inside, it penetrates), whether it
    is assumed, how far its planned normal is from the true surface's (degrees,
    :func:`true_normal_errors`), the planned contacts themselves (object frame), the planned
    posture's initial penetration of the true mesh (mm), the CoG error (mm), the squeeze (N
    per finger, what capped it) and the verdict."""
    out = []
    for grasp, verdict in zip(result.grasps, verdicts, strict=True):
        points = np.asarray(grasp.contact_points, float)
        normals = np.asarray(grasp.contact_normals, float)
        closest, _, _ = trimesh.proximity.closest_point(world.mesh, points)
        gaps = np.einsum("ij,ij->i", points - closest, normals)
        flags = grasp.contact.assumed or [False] * len(points)
        out.append(
            {
                "gaps_mm": [1000 * float(g) for g in gaps],
                "assumed": [bool(f) for f in flags],
                "normal_error_deg": true_normal_errors(world.mesh, points, normals),
                "points": points.tolist(),
                "normals": normals.tolist(),
                "initial_penetration_mm": 1000 * float(verdict.initial_penetration),
                "com_error_mm": 1000 * float(np.linalg.norm(obj.com - world.com)),
                "squeeze_N": float(verdict.squeeze_force),
                "squeeze_limit": verdict.squeeze_limit,
                "passed": bool(verdict.passed),
                "reason": verdict.reason,
            }
        )
    return out


def true_normal_errors(
    mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray
) -> list[float]:
    """Per contact, the angle (degrees) between its planned normal and the true surface's
    normal as a fingertip feels it (:func:`drake_grasp.pointclouds.disc_normals`: the 10 mm
    disc's area-weighted mean at the contact's nearest true point)."""
    true = disc_normals(mesh, points)
    return [
        float(a)
        for a in np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", true, normals), -1, 1)))
    ]


def contact_errors(
    result: dg.PlanResult, world: dg.GraspObject
) -> tuple[float | None, float | None]:
    """The largest distance (mm) of the returned grasps' observed and assumed contacts (the
    contact pipeline's flags) from the true surface; None where there is none."""
    observed, assumed = [], []
    for grasp in result.grasps:
        flags = np.asarray(grasp.contact.assumed or [False] * len(grasp.contact_points), bool)
        _, distance, _ = trimesh.proximity.closest_point(world.mesh, grasp.contact_points)
        observed.extend(distance[~flags])
        assumed.extend(distance[flags])
    return tuple(1000 * float(max(d)) if d else None for d in (observed, assumed))


def _key(row: dict) -> tuple:
    return row["object"], row["hand"], row["input"], row.get("n", 3)


def run(args: argparse.Namespace, rows: list[dict] | None = None) -> list[dict]:
    """Plan and verify every (object, hand, input, n) not already in ``rows`` (``--resume``),
    appending to ``rows`` and rewriting ``OUT.json`` after each."""
    rows = [] if rows is None else rows
    done = {_key(r) for r in rows if "returned" in r}
    views = args.views or [(e, 0.0) for e in args.elevations]
    for prefix in args.objects:
        (path,) = [p for p in sorted(YCB.glob("*.obj")) if p.name.startswith(prefix)]
        labels = ["mesh"] * ("mesh" in args.inputs) + ["fused"] * ("fused" in args.inputs)
        labels += [view_label(*v) for v in views] * ("single" in args.inputs)
        wanted = [
            (path.stem, h, label, n) for h in args.hands for label in labels for n in args.fingers
        ]
        if not args.fidelity_only and all(key in done for key in wanted):
            continue
        world, inputs = inputs_for(
            path,
            MASSES[path.stem],
            views,
            tuple(args.inputs),
            args.assumed_inset,
            args.normal_error,
        )
        if args.fidelity_only:  # the reconstructions and completions, no planning
            rows += [
                {"object": path.stem, "hand": "-", "input": label, **facts}
                for label, (_, _, facts) in inputs.items()
            ]
            continue
        for hand_name in args.hands:
            # A shipped hand's name, or a model file (the Allegro of ../shared).
            model = Path(hand_name) if Path(hand_name).suffix else dg.bundled_hand(hand_name)
            planner = dg.GraspPlanner(model, dg.PlannerParameters(time_budget=args.time_budget))
            for label, (obj, scene, facts), n in (
                (label, entry, n) for label, entry in inputs.items() for n in args.fingers
            ):
                row = {"object": path.stem, "hand": hand_name, "input": label, "n": n, **facts}
                if _key(row) in done or n > len(planner.hand.fingers):
                    continue
                try:
                    radius = planner.hand_parameters(n).fingertip_radius
                    start = time.perf_counter()
                    result = planner.plan(obj, n_fingers=n, num_grasps=args.k, scene=scene)
                    row["plan_seconds"] = time.perf_counter() - start
                    verdicts = simulate.verify_result(result, planner.hand, obj=world)
                    relies = [g.contact.relies_on_assumed for g in result.grasps]
                    observed_error, assumed_error = contact_errors(result, world)
                    row.update(
                        returned=len(result.grasps),
                        passed=sum(v.passed for v in verdicts),
                        assumed=sum(relies),
                        assumed_passed=sum(
                            v.passed for v, r in zip(verdicts, relies, strict=True) if r
                        ),
                        observed_contact_error_mm=observed_error,
                        assumed_contact_error_mm=assumed_error,
                        why=assumed_geometry(
                            obj,
                            np.array([g.contact_points for g in result.grasps]),
                            radius,
                            [g.contact.assumed for g in result.grasps],
                        ),
                        reasons=[v.reason for v in verdicts],
                        grasps=grasp_diagnostics(result, verdicts, world, obj),
                        observed_only=result.contact_report.observed_only_message,
                        message=(result.refinement.message if not result.grasps else ""),
                    )
                except Exception as error:  # a benchmark row, not a crash of the whole run
                    row.update(
                        returned=0,
                        passed=0,
                        assumed=0,
                        assumed_passed=0,
                        error=f"{type(error).__name__}: {error}",
                    )
                    traceback.print_exc()
                rows.append(row)
                print(_line(row), flush=True)
                atomic_write(
                    args.out.with_suffix(".json"), json.dumps(rows, indent=1, default=float)
                )
    return rows


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def _line(row: dict) -> str:
    fid = (
        f"{row['chamfer_mm']:6.2f} | {row['hausdorff_mm']:6.1f} | {row['com_error_mm']:6.1f}"
        if "chamfer_mm" in row
        else f"{'-':>6} | {'-':>6} | {'-':>6}"
    )
    rate = f"{row['passed'] / row['returned']:.0%}" if row["returned"] else "-"
    return (
        f"| {row['object']:<22} | {row['hand']:<17} | {row.get('n', 3)} | "
        f"{row['input']:<8} | {fid} | "
        f"{row['returned']:>3} | {row['passed']:>3} | {rate:>4} | {row['assumed']:>3} "
        f"({row['assumed_passed']}) | {_mm(row.get('observed_contact_error_mm'))} | "
        f"{_mm(row.get('assumed_contact_error_mm'))} |"
    )


HEADER = (
    "| object | hand | n | input | Chamfer mm | Hausdorff mm | CoG err mm | returned | "
    "passed | rate | assumed (passed) | observed contacts: max mm off | assumed contacts: "
    "max mm off |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


#: The first phrase of a failed verification's reason that names what happened.
FAILURE_KINDS = (
    ("stayed on the table", "the object stayed on the table in the lift"),
    ("slipped during the lift", "slipped in the lift (moved or turned in the palm)"),
    ("in the shake", "dropped or moved in the shake"),
    ("closing", "moved by the closing"),
    ("approach", "knocked during the approach"),
)


def failure_kinds(rows: list[dict]) -> str:
    """The failed grasps of the single views counted by what happened (``FAILURE_KINDS``,
    the first that matches the reason), and how many had a contact on the completion."""
    counts: dict[str, list[int]] = {}
    for row in rows:
        if not row["input"].startswith("single"):
            continue
        for grasp in row.get("grasps", []):
            if grasp.get("passed"):
                continue
            reason = grasp.get("reason", "")
            kind = next((k for key, k in FAILURE_KINDS if key in reason), "other")
            entry = counts.setdefault(kind, [0, 0])
            entry[0] += 1
            entry[1] += any(grasp.get("assumed", []))
    total = sum(c[0] for c in counts.values())
    return f"Failed single-view grasps ({total}), by what happened:\n" + "\n".join(
        f"- {kind}: {c[0]} ({c[1]} with a contact on the completion)"
        for kind, c in sorted(counts.items(), key=lambda item: -item[1][0])
    )


def summary(rows: list[dict]) -> str:
    planned = [r for r in rows if "returned" in r]
    lines = [HEADER, *(_line(r) for r in planned), ""] if planned else []
    counts = sorted({r.get("n", 3) for r in planned})
    groups = [(label, None) for label in dict.fromkeys(r["input"] for r in planned)]
    if len(counts) > 1:
        groups += [(label, n) for label, _ in list(groups) for n in counts]
    if any(r["input"].startswith("single") for r in planned):
        groups += [
            ("all single views", n) for n in ([None, *counts] if len(counts) > 1 else [None])
        ]
    for label, n in groups:
        chosen = [
            r
            for r in planned
            if (
                r["input"] == label
                or (label == "all single views" and r["input"].startswith("single"))
            )
            and (n is None or r.get("n", 3) == n)
        ]
        label = label if n is None else f"{label}, n = {n}"
        returned = sum(r["returned"] for r in chosen)
        passed = sum(r["passed"] for r in chosen)
        assumed = sum(r["assumed"] for r in chosen)
        assumed_passed = sum(r["assumed_passed"] for r in chosen)
        with_grasp = sum(r["returned"] > 0 for r in chosen)
        text = (
            f"- {label}: {with_grasp}/{len(chosen)} object-hand pairs with a grasp, "
            f"{passed}/{returned} returned grasps pass against the true mesh"
            + (f" ({passed / returned:.0%})" if returned else "")
        )
        if label.startswith(("single", "all single")):
            text += (
                f"; {returned - assumed} with every contact on observed surface "
                f"({passed - assumed_passed} passed), {assumed} with a contact on the "
                f"completion ({assumed_passed} passed)"
            )
        lines.append(text)
    first = rows[0]["hand"], rows[0].get("n", 3)
    poisson = [
        (r["object"], r["poisson"])
        for r in rows
        if r["input"] == "fused" and "poisson" in r and (r["hand"], r.get("n", 3)) == first
    ]
    for name, p in poisson:
        lines.append(
            f"- {name} fused, Open3D Poisson: Chamfer {p['chamfer_mm']:.2f} mm, "
            f"Hausdorff {p['hausdorff_mm']:.1f} mm"
        )
    singles = [r for r in rows if "completions" in r and (r["hand"], r.get("n", 3)) == first]
    if singles:
        lines += [
            "",
            "Completions of the single views (fidelity only: distance from the true surface the "
            "camera did not see to the completed surface, mean / 95th percentile, and CoG "
            "error, mm):",
            "",
            "| object | input | " + " | ".join(COMPLETIONS) + " |",
            "|---|---|" + "---|" * len(COMPLETIONS),
        ]
        for r in singles:
            cells = [
                f"{c['unseen_mean_mm']:.1f} / {c['unseen_p95_mm']:.1f}, CoG {c['com_error_mm']:.1f}"
                for c in (r["completions"][k] for k in COMPLETIONS)
            ]
            lines.append(f"| {r['object']} | {r['input']} | " + " | ".join(cells) + " |")
        means = {
            k: [
                np.mean([r["completions"][k][m] for r in singles])
                for m in ("unseen_mean_mm", "unseen_p95_mm", "com_error_mm")
            ]
            for k in COMPLETIONS
        }
        lines.append(
            "| mean | | "
            + " | ".join(f"{a:.1f} / {b:.1f}, CoG {c:.1f}" for a, b, c in means.values())
            + " |"
        )
    lines += diagnosis(rows)
    observed_only = [
        (r["object"], r["hand"], r["input"], r["observed_only"])
        for r in rows
        if r.get("observed_only")
    ]
    if observed_only:
        lines += ["", "Why observed surface alone gave too few grasps (the contact pipeline):", ""]
        lines += [f"- {o} / {h} / {i}: {m}" for o, h, i, m in observed_only]
    return "\n".join(lines)


def diagnosis(rows: list[dict]) -> list[str]:
    """Markdown lines: the symmetric completion's axis error per single view, and per
    single-view grasp its contacts' signed gaps from the true surface (:func:`grasp_diagnostics`;
    * marks an assumed contact), penetration, CoG error, squeeze and verdict."""
    singles = [r for r in rows if r["input"].startswith("single") and "centre" in r]
    lines = []
    if singles:
        lines += [
            "",
            "Symmetric completion's axis against the true surface's best half-turn axis (mm, "
            "+ along the view: farther from the camera, the completion too deep):",
            "",
            "| object | input | along view | across view |",
            "|---|---|---|---|",
        ]
        seen = set()
        for r in singles:
            if (r["object"], r["input"]) in seen or not r["centre"]:
                continue
            seen.add((r["object"], r["input"]))
            c = r["centre"]
            lines.append(
                f"| {r['object']} | {r['input']} | {c['along_view_mm']:+.1f} | "
                f"{c['across_view_mm']:+.1f} |"
            )
    graded = [r for r in rows if r["input"].startswith("single") and r.get("grasps")]
    if graded:
        lines += [
            "",
            "Single-view grasps against the true mesh (contact gaps mm along the outward "
            "normal, + outside the true object, * assumed; initial penetration mm; CoG error "
            "mm; squeeze N per finger):",
            "",
            "| object | hand | input | # | passed | contact gaps | penetration | CoG err | "
            "squeeze | reason |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in graded:
            for i, g in enumerate(r["grasps"]):
                gaps = " ".join(
                    f"{d:+.1f}{'*' if a else ''}"
                    for d, a in zip(g["gaps_mm"], g["assumed"], strict=True)
                )
                squeeze = f"{g['squeeze_N']:.1f}" + (
                    f" ({g['squeeze_limit']})" if g["squeeze_limit"] else ""
                )
                lines.append(
                    f"| {r['object']} | {r['hand']} | {r['input']} | {i} | "
                    f"{'yes' if g['passed'] else 'no'} | {gaps} | "
                    f"{g['initial_penetration_mm']:.1f} | {g['com_error_mm']:.1f} | {squeeze} | "
                    f"{g['reason'][:90]} |"
                )
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=list(QUICK))
    parser.add_argument(
        "--hands",
        nargs="+",
        default=["three_finger_hand", "human_hand"],
        help="shipped hand names or model files",
    )
    parser.add_argument("--fingers", "-n", type=int, nargs="+", default=[3])
    parser.add_argument("-k", type=int, default=2, help="grasps per input (default 2)")
    parser.add_argument("--time-budget", type=float, default=120.0)
    parser.add_argument(
        "--elevations",
        nargs="+",
        type=float,
        default=[35.0, 55.0],
        help="single views: camera elevations (degrees above the table), at azimuth 0",
    )
    parser.add_argument(
        "--views",
        nargs="+",
        type=parse_view,
        help="single views as ELEVATION or ELEVATION@AZIMUTH (degrees; replaces --elevations)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="keep the rows of OUT.json and plan only the missing ones",
    )
    parser.add_argument(
        "--assumed-inset",
        type=float,
        default=0.0,
        help="single views: CloudParameters.assumed_inset in mm (default 0)",
    )
    parser.add_argument(
        "--normal-error",
        type=float,
        default=CloudParameters.normal_error_deg,
        metavar="DEG",
        help="single views: the friction cones' narrowing for the normals' error "
        f"(CloudParameters.normal_error_deg, default {CloudParameters.normal_error_deg:g})",
    )
    parser.add_argument(
        "--fidelity-only",
        action="store_true",
        help="reconstruct and complete the inputs, no planning (the fidelity tables only)",
    )
    parser.add_argument(
        "--inputs",
        nargs="+",
        choices=INPUT_KINDS,
        default=list(INPUT_KINDS),
        help="which inputs to plan on (default all)",
    )
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "pointclouds_single"
    )
    parser.add_argument(
        "--summarize",
        nargs="+",
        type=Path,
        metavar="OUT.json",
        help="print the summary of these runs' rows together (and the failures by kind); "
        "no planning",
    )
    args = parser.parse_args(argv)
    if args.summarize:
        rows = [row for path in args.summarize for row in json.loads(path.read_text())]
        print(summary(rows))
        print(failure_kinds(rows))
        return 0
    if not YCB.exists():
        print(f"{YCB} not found: the YCB meshes live in ../shared", file=sys.stderr)
        return 2
    commit = git_commit()
    previous = []
    if args.resume and args.out.with_suffix(".json").exists():
        previous = json.loads(args.out.with_suffix(".json").read_text())
    print(HEADER)
    rows = run(args, previous)
    text = summary(rows)
    print(text)
    atomic_write(args.out.with_suffix(".json"), json.dumps(rows, indent=1, default=float))
    atomic_write(
        args.out.with_suffix(".md"),
        "# Point-cloud benchmark (issue 16)\n\n"
        f"`python benchmarks/pointclouds.py {' '.join(argv or sys.argv[1:])}`\n\n"
        f"Run at commit {commit}.\n\n" + text + "\n",
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
