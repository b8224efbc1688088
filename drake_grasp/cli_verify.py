"""The command line of the physics verification: ``drake-grasp verify RESULT.json ...`` and the
options of ``drake-grasp plan --verify``.

The simulation itself is :mod:`drake_grasp.simulate` (the Drake judge) and
:mod:`drake_grasp.mujoco` (the MuJoCo judge); this module only turns the options into their
parameters, runs :func:`~drake_grasp.simulate.verify_result` (or
:func:`~drake_grasp.mujoco.verify_mujoco`), prints the verdicts and maps them to the exit status
(:class:`drake_grasp.cli.ExitStatus`). It imports the simulation (numpy, Drake), so
:mod:`drake_grasp.cli` imports it only for the commands that need it (``plan``, ``verify``),
keeping ``drake-grasp --help`` light.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .cli import VERIFY_HELP, ExitStatus
from .errors import InvalidParameterError
from .simulate import (
    MODES,
    VerificationParameters,
    VerificationResult,
    contact_model_in_use,
    hand_and_object_for,
    verifications_to_json,
    verify_result,
)

if TYPE_CHECKING:
    from .hands import HandDescription
    from .mujoco import MujocoParameters
    from .objects import GraspObject


def add_verify_arguments(parser: argparse.ArgumentParser, *, standalone: bool = True) -> None:
    """The verification options (shared by ``verify`` and ``plan --verify``); ``standalone``
    adds those of ``verify`` alone (the result file, the hand and object, the engine)."""
    defaults = VerificationParameters()
    if standalone:
        parser.add_argument("result", type=Path, help="PlanResult JSON from 'drake-grasp plan'")
        parser.add_argument(
            "--hand", type=Path, help="hand model (default: the plan's hand_info model_path)"
        )
        parser.add_argument(
            "--object", type=Path, help="object mesh (default: the plan's object source)"
        )
        parser.add_argument(
            "--grasp", type=int, action="append", help="verify only this grasp index (repeatable)"
        )
        parser.add_argument(
            "--engine",
            choices=("drake", "mujoco"),
            default="drake",
            help="drake (default): drake_grasp's own test; mujoco: the "
            "DexGraspBench protocol in MuJoCo, with that benchmark's settings "
            "(pip install 'drake_grasp[mujoco]'; of the options below only "
            "--sim-friction and --verify-out apply)",
        )
        parser.add_argument(
            "--bodex-paper",
            action="store_true",
            help="with --engine mujoco: the BODex paper's older settings (30 g object, servo kp 2)",
        )
        parser.add_argument(
            "--closing",
            choices=("planned", "approach", "scaled"),
            default="planned",
            help="with --engine mujoco: the plan's IK pregrasp and squeeze "
            "(default), the approach's open posture and the IK squeeze, or "
            "DexGraspBench's 0.9 q / 1.1 q recipe",
        )
        parser.add_argument(
            "--mujoco-hand",
            type=Path,
            metavar="MODEL",
            help="with --engine mujoco: a URDF or MJCF twin of the hand for "
            "MuJoCo (default: the hand's own file; SDFormat is converted)",
        )
    parser.add_argument(
        "--mode",
        choices=MODES,
        default=None,
        help="pick: pick the object up from its table along the grasp's "
        "approach, lift 10 cm, shake; hold: the hand held at the grasp, push "
        "in six directions (default: pick when the plan has a scene, i.e. was "
        "planned on a table, else hold)",
    )
    parser.add_argument(
        "--sim-friction", type=float, help="friction in the simulation (default: the plan's)"
    )
    parser.add_argument(
        "--force-factor",
        type=float,
        default=defaults.force_factor,
        help="hold mode: the net force on the object (gravity plus the push) "
        "is k x m g along each of +-x, +-y, +-z (default 1)",
    )
    parser.add_argument(
        "--time-step",
        type=float,
        default=defaults.time_step,
        help=f"simulation time step, s (default {defaults.time_step})",
    )
    parser.add_argument(
        "--max-translation",
        type=float,
        default=defaults.max_translation,
        help="pass threshold, m (default 0.02)",
    )
    parser.add_argument(
        "--max-rotation",
        type=float,
        default=defaults.max_rotation_deg,
        help="pass threshold, degrees (default 15)",
    )
    parser.add_argument(
        "--hold-closing",
        action="store_true",
        help="hold mode: start from the grasp's pre-grasp and close the fingers "
        "(the object's weight on an ideal support until the settling), so the "
        "test sees what the closing does to the object",
    )
    parser.add_argument(
        "--dexgraspbench",
        action="store_true",
        help="DexGraspBench-like mode: 10 x mass N, 10 cm, no gravity",
    )
    parser.add_argument(
        "--contact",
        choices=("auto", "point", "hydroelastic"),
        default=defaults.contact,
        help="auto (default): hydroelastic fingertip pads for two-finger grasps "
        "(they resist torsion), point contact otherwise; or one for all",
    )
    parser.add_argument(
        "--feedforward",
        action="store_true",
        help="add the optimized contact forces as feed-forward torques",
    )
    parser.add_argument(
        "--verify-out",
        type=Path,
        metavar="OUT",
        help="write the verifications (with trajectories) as JSON",
    )


def parameters_from_args(args: argparse.Namespace) -> VerificationParameters:
    """:class:`~drake_grasp.simulate.VerificationParameters` from :func:`add_verify_arguments`'s
    options."""
    common = dict(
        time_step=args.time_step,
        friction=args.sim_friction,
        feedforward=args.feedforward,
        contact=args.contact,
        hold_closing=bool(getattr(args, "hold_closing", False)),
    )
    if args.dexgraspbench:
        return VerificationParameters.dexgraspbench(**common)
    return VerificationParameters(
        force_factor=args.force_factor,
        max_translation=args.max_translation,
        max_rotation_deg=args.max_rotation,
        **common,
    )


def mujoco_parameters_from_args(args: argparse.Namespace) -> MujocoParameters:
    """:class:`~drake_grasp.mujoco.MujocoParameters` from ``drake-grasp verify --engine
    mujoco``'s options: the main settings or ``--bodex-paper``, ``--closing``, and
    ``--sim-friction`` when given."""
    from .mujoco import MujocoParameters

    changes: dict[str, Any] = {"closing": getattr(args, "closing", "planned")}
    if getattr(args, "sim_friction", None) is not None:
        changes["friction"] = float(args.sim_friction)
    if getattr(args, "bodex_paper", False):
        return MujocoParameters.bodex_paper(**changes)
    return MujocoParameters(**changes)


def add_verify_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``drake-grasp verify RESULT.json [--hand H] [--object O] ...`` to ``subparsers``
    (from ``ArgumentParser.add_subparsers``); its handler is :func:`run_verify_command`."""
    parser = subparsers.add_parser(
        "verify",
        help=VERIFY_HELP,
        description="Load a PlanResult, hold each grasp's hand at its planned palm pose, "
        "squeeze, then load the object so that its net force (gravity plus the push) is "
        "k x m g along +-x, +-y, +-z in turn (gravity turned to each axis) from the settled "
        "state; a grasp passes when the object stays within the thresholds in every "
        "direction. The exit status is in the table below (0: at least one grasp passed, 3: "
        "none did, 1: the plan has no grasp).",
    )
    add_verify_arguments(parser, standalone=True)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run_verify_command)
    return parser


def run_verify_command(args: argparse.Namespace) -> int:
    """Handler of ``drake-grasp verify``: the exit status of :func:`verify_and_report`. A file
    that is not a PlanResult, a hand or object that cannot be found and a grasp index out of
    range raise InvalidParameterError (the command line's BAD_INPUT)."""
    from .planner import PlanResult

    result = PlanResult.load(args.result)  # validated whole: ResultFileError names the field
    hand, obj = hand_and_object_for(result, args.hand, args.object)
    grasps = result.grasps
    if args.grasp:
        bad = [i for i in args.grasp if not 0 <= i < len(grasps)]
        if bad:
            raise InvalidParameterError(
                f"grasp index {bad} out of range (the plan has {len(grasps)} grasps)"
            )
        grasps = [grasps[i] for i in args.grasp]
    if getattr(args, "engine", "drake") == "mujoco":
        from .mujoco import verify_mujoco

        return verify_and_report(
            result,
            hand,
            obj,
            mujoco_parameters_from_args(args),
            grasps=grasps,
            out=args.verify_out,
            progress=not args.no_progress,
            verify=lambda *a, **k: verify_mujoco(*a, hand_model=args.mujoco_hand, **k),
        )
    return verify_and_report(
        result,
        hand,
        obj,
        parameters_from_args(args),
        grasps=grasps,
        out=args.verify_out,
        progress=not args.no_progress,
        mode=args.mode,
    )


def verify_and_report(
    result: Any,
    hand: HandDescription,
    obj: GraspObject,
    params: Any,
    *,
    grasps: Sequence[Any] | None = None,
    out: Path | None = None,
    progress: bool = True,
    collect: list | None = None,
    mode: str | None = None,
    verify: Callable[..., list[VerificationResult]] | None = None,
) -> int:
    """Verify (:func:`~drake_grasp.simulate.verify_result`: a grasp whose simulation crashes
    is a failed grasp), print one summary per grasp and the count passed, optionally write
    JSON. Returns the exit status (:class:`~drake_grasp.cli.ExitStatus`): OK when at least one
    grasp passed, NOT_VERIFIED when every grasp failed, NO_GRASP when there was no grasp to
    verify. What ``plan --verify`` calls; the verifications are appended to ``collect`` when
    given (for the viewer's animation). ``mode``: as ``verify_result`` (None: "pick" for a
    plan with a scene). ``verify`` replaces ``verify_result`` (the same positional arguments,
    ``grasps`` and ``progress``; e.g. :func:`drake_grasp.mujoco.verify_mujoco`, which has no
    ``mode``) and ``params`` are then its parameters."""
    todo = list(result.grasps if grasps is None else grasps)
    if not todo:
        print("verified: the plan has no grasp to verify")
        return ExitStatus.NO_GRASP
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="verifying", unit="grasp", leave=False, file=sys.stderr)
    try:
        bar_update = (lambda d, t: bar.update(1)) if bar else None
        if verify is not None:
            verifications = verify(result, hand, obj, params, grasps=todo, progress=bar_update)
        else:
            verifications = verify_result(
                result, hand, obj, params, grasps=todo, progress=bar_update, mode=mode
            )
    finally:
        if bar is not None:
            bar.close()
    if collect is not None:
        collect.extend(verifications)
    for v in verifications:
        print(v.summary())
    passed = sum(v.passed for v in verifications)
    test = verifications[0].mode if verifications else "hold"
    print(
        f"verified: {passed}/{len(verifications)} grasps passed the {test} test "
        f"({contact_model_in_use(verifications)} contact, friction "
        f"{verifications[0].friction if verifications else float('nan'):.2f})"
    )
    if out is not None:
        verifications_to_json(verifications, out, params=params.to_dict())
        print(f"wrote {out}")
    crashed = sum(v.reason.startswith("simulation failed") for v in verifications)
    if crashed:
        print(f"verified: the simulation of {crashed} grasp(s) failed (counted as failed)")
    return ExitStatus.OK if passed else ExitStatus.NOT_VERIFIED


__all__ = [
    "add_verify_arguments",
    "add_verify_command",
    "mujoco_parameters_from_args",
    "parameters_from_args",
    "run_verify_command",
    "verify_and_report",
]
