"""The ``drake-grasp export`` command (issue 12's DexGraspBench input format): the argparse
code lives in the command-line layer, the conversion in :mod:`drake_grasp.mujoco.export`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

#: The one format ``export`` writes (:data:`drake_grasp.mujoco.export.FORMAT`, repeated here so
#: that building the parser imports neither numpy nor the MuJoCo code).
FORMAT = "dexgraspbench"


def add_export_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``drake-grasp export RESULT.json --format dexgraspbench OUT`` to ``subparsers``."""
    parser = subparsers.add_parser(
        "export",
        help="write a plan in another tool's input format (DexGraspBench)",
        description="Write a PlanResult's grasps in DexGraspBench's input format (the Allegro): "
        "one .npy per grasp under OUT/graspdata/<object>/<plan>/, the object's convex pieces "
        "and info under OUT/object/<object>/ (see drake_grasp.mujoco.export).",
    )
    parser.add_argument("result", type=Path, help="PlanResult JSON from 'drake-grasp plan'")
    parser.add_argument("out", type=Path, help="output folder")
    parser.add_argument("--format", choices=(FORMAT,), required=True, help="output format")
    parser.add_argument("--hand", type=Path, help="hand model (default: the plan's)")
    parser.add_argument("--object", type=Path, help="object mesh (default: the plan's)")
    parser.add_argument(
        "--closing",
        choices=("planned", "approach", "scaled"),
        default="planned",
        help="the plan's IK pregrasp and squeeze (default), the approach's open "
        "posture and the IK squeeze, or 0.9 q / 1.1 q",
    )
    parser.set_defaults(handler=run_export_command)
    return parser


def run_export_command(args: argparse.Namespace) -> int:
    """Handler of ``drake-grasp export``: OK, or NO_GRASP when the plan has no grasp."""
    from .cli import ExitStatus
    from .mujoco.export import export_dexgraspbench
    from .planner import PlanResult

    result = PlanResult.load(args.result)
    if not result.grasps:
        print("export: the plan has no grasp")
        return ExitStatus.NO_GRASP
    files = export_dexgraspbench(result, args.out, args.hand, args.object, closing=args.closing)
    print(f"wrote {len(files)} grasp(s) for DexGraspBench under {args.out}")
    return ExitStatus.OK
