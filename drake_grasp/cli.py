"""The ``drake-grasp`` command line.

    drake-grasp contacts OBJECT --fingers N [--cog X Y Z] [--json OUT]
    drake-grasp plan OBJECT [--hand HAND] [--fingers N] [--grasps K] [--verify] [--out OUT]
    drake-grasp verify RESULT.json [--hand HAND] [--object OBJECT] [--grasp I] [--engine mujoco]
    drake-grasp export RESULT.json --format dexgraspbench OUT

Exit status (:class:`ExitStatus`; the same for every command, listed in ``--help``):

====  ==============  ====================================================================
code  name            meaning
====  ==============  ====================================================================
0     OK              grasps found; with ``--verify`` / ``verify``: at least one passed
1     NO_GRASP        no grasp found (the report on stdout says why); ``verify``: the plan
                      has no grasp to verify
2     BAD_INPUT       bad input or environment (a missing or unreadable file, a mesh in
                      millimetres, an invalid option, a file that cannot be written, a
                      missing dependency): one line on stderr, no traceback
3     NOT_VERIFIED    grasps found, but none passed the physics verification (``--verify``,
                      ``verify``; a grasp whose simulation crashed counts as failed)
4     INTERNAL_ERROR  an unexpected exception (a bug): one line on stderr with "internal
                      error"; ``--debug`` prints the traceback
130   INTERRUPTED     stopped with Ctrl-C
====  ==============  ====================================================================

``--debug`` (before or after the command) prints the traceback of codes 2 and 4.
"""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
import traceback
from collections.abc import Sequence
from enum import IntEnum
from pathlib import Path

from ._version import __version__
from .errors import DrakeGraspError
from .objects import DEFAULT_DENSITY, load_object
from .parameters import HandParameters, PipelineParameters
from .pipeline import ContactPlanner


class ExitStatus(IntEnum):
    """The exit status of every ``drake-grasp`` command (module docstring)."""

    OK = 0
    NO_GRASP = 1
    BAD_INPUT = 2
    NOT_VERIFIED = 3
    INTERNAL_ERROR = 4
    INTERRUPTED = 130


#: One line per exit status, for ``--help`` (the module docstring has the same table).
EXIT_STATUS_MEANING: dict[ExitStatus, str] = {
    ExitStatus.OK: "grasps found; with --verify or 'verify': at least one passed",
    ExitStatus.NO_GRASP: "no grasp found (the report says why); 'verify': the plan has none",
    ExitStatus.BAD_INPUT: "bad input or environment (missing file, mm mesh, invalid option, "
                          "unwritable output, missing dependency): one line on stderr",
    ExitStatus.NOT_VERIFIED: "grasps found, but none passed the physics verification",
    ExitStatus.INTERNAL_ERROR: "internal error (an unexpected exception): one line; rerun "
                               "with --debug for the traceback",
    ExitStatus.INTERRUPTED: "interrupted (Ctrl-C)",
}

EPILOG_TITLE = "exit status:"


def exit_status_epilog() -> str:
    """The ``--help`` epilog: the exit-status table, one entry per code, wrapped at 79."""
    lines = [EPILOG_TITLE]
    for code, text in EXIT_STATUS_MEANING.items():
        lines += textwrap.wrap(text, 79, initial_indent=f"  {int(code):>3}  ",
                               subsequent_indent=" " * 7)
    return "\n".join(lines)


class _HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter (descriptions re-wrapped) that keeps the exit-status epilog's
    lines as they are."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith(EPILOG_TITLE):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def _add_debug_argument(parser: argparse.ArgumentParser, *, top_level: bool) -> None:
    """``--debug`` on the top-level parser (default False) and on each command (no default,
    so the command's parser does not reset a ``--debug`` given before the command)."""
    parser.add_argument("--debug", action="store_true",
                        default=False if top_level else argparse.SUPPRESS,
                        help="print the traceback of an error (exit status 2 and 4)")


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-grasp",
        description="Grasp planning for multi-fingered hands (grasping regions, cone-sampled "
        "candidates, hierarchical ranking, force closure).",
        epilog=exit_status_epilog(), formatter_class=_HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"drake-grasp {__version__}")
    _add_debug_argument(parser, top_level=True)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    contacts = sub.add_parser(
        "contacts",
        help="rank n-finger contact sets on an object (METHOD part A)",
        description="Load an object mesh, split it into grasping regions, sample candidates "
        "with cones from every thumb region, test feasibility, rank them and keep the best "
        "force-closure grasps. Prints the report and the grasps; --json writes them.",
        epilog=exit_status_epilog(), formatter_class=_HelpFormatter,
    )
    contacts.add_argument("object", type=Path, help="object mesh (STL, OBJ, PLY) in metres")
    contacts.add_argument("--fingers", "-n", type=int, default=3,
                          help="number of fingers, thumb included, 2..5 (default 3)")
    contacts.add_argument("--grasps", "-k", type=int, default=5,
                          help="force-closure grasps wanted (default 5)")
    contacts.add_argument("--cog", type=float, nargs=3, metavar=("X", "Y", "Z"),
                          help="override the centre of gravity (metres, mesh frame)")
    contacts.add_argument("--scale", type=float,
                          help="multiply the mesh coordinates by this (0.001 for millimetres)")
    contacts.add_argument("--density", type=float, default=DEFAULT_DENSITY,
                          help=f"density in kg/m^3 (default {DEFAULT_DENSITY:g})")
    contacts.add_argument("--mass", type=float, help="total mass in kg (overrides --density)")
    contacts.add_argument("--friction", type=float, default=PipelineParameters.friction,
                          help=f"friction coefficient mu (default {PipelineParameters.friction})")
    contacts.add_argument("--fingertip-radius", type=float,
                          default=HandParameters.fingertip_radius,
                          help="fingertip radius in metres "
                          f"(default {HandParameters.fingertip_radius})")
    contacts.add_argument("--max-aperture", type=float, default=HandParameters.max_aperture,
                          help="largest thumb-to-finger distance in metres "
                          f"(default {HandParameters.max_aperture})")
    contacts.add_argument("--seed", type=int, default=0,
                          help="seed of the directrix phase (default 0)")
    contacts.add_argument("--ray-backend", choices=("auto", "embree", "python"), default="auto",
                          help="ray casting engine (default: embree when installed)")
    contacts.add_argument("--json", type=Path, metavar="OUT",
                          help="write the grasps and the report as JSON")
    _add_debug_argument(contacts, top_level=False)
    contacts.set_defaults(handler=_contacts)

    plan = sub.add_parser(
        "plan",
        help="plan refined grasps with a hand model (contacts + IK + contact forces)",
        description="Run the contact pipeline with the hand's own parameters, then refine the "
        "best candidates on a Drake hand-plus-object plant: inverse kinematics for a "
        "collision-free hand posture, a friction-cone program for the contact forces, joint "
        "torques, kinematic indices. Writes the PlanResult as JSON (see the README).",
        epilog=exit_status_epilog(), formatter_class=_HelpFormatter,
    )
    plan.add_argument("object", type=Path, help="object mesh (STL, OBJ, PLY) in metres")
    plan.add_argument("--hand", type=Path, default=_default_hand(),
                      help="hand model (SDFormat, URDF or MJCF); default: the shipped human "
                      "hand, models/sdf/human_hand.sdf")
    plan.add_argument("--fingers", "-n", type=int, default=3,
                      help="number of fingers, thumb included (default 3)")
    plan.add_argument("--grasps", "-k", type=int, default=5,
                      help="refined grasps wanted (default 5)")
    plan.add_argument("--out", "-o", type=Path, help="write the PlanResult JSON here")
    plan.add_argument("--cog", type=float, nargs=3, metavar=("X", "Y", "Z"),
                      help="override the centre of gravity (metres, mesh frame)")
    plan.add_argument("--scale", type=float, help="multiply the mesh coordinates by this")
    plan.add_argument("--mass", type=float, help="object mass in kg (default: from density)")
    plan.add_argument("--friction", type=float, default=PipelineParameters.friction,
                      help=f"friction coefficient (default {PipelineParameters.friction})")
    plan.add_argument("--max-finger-force", type=float, default=10.0,
                      help="per-finger normal-force limit for the wrench margin, N (default 10)")
    plan.add_argument("--time-budget", type=float,
                      help="seconds allowed for refinement (default: no limit)")
    plan.add_argument("--aperture-fraction", type=float, default=None,
                      help="fraction of the hand's derived maximum aperture the contact "
                      "pipeline uses (default: 1.0 for a gripper, whose derived aperture is its "
                      "jaws' stroke; 0.6 for other hands, whose is the span with the fingers "
                      "spread flat)")
    plan.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    plan.add_argument("--no-progress", action="store_true", help="no progress bar")
    from .meshcat_cli import add_arguments as add_meshcat_arguments

    add_meshcat_arguments(plan)  # --meshcat, --html PATH, --meshcat-host/-port, --browse-fingers
    from .simulate import add_verify_arguments, add_verify_command

    plan.add_argument("--verify", action="store_true",
                      help="verify every returned grasp in a Drake simulation (see 'verify')")
    add_verify_arguments(plan, standalone=False)  # --time-step, --sim-friction, --verify-out...
    _add_debug_argument(plan, top_level=False)
    plan.set_defaults(handler=_plan)
    verify = add_verify_command(sub)  # drake-grasp verify RESULT.json [--hand H] ...
    verify.epilog, verify.formatter_class = exit_status_epilog(), _HelpFormatter
    _add_debug_argument(verify, top_level=False)
    from .mujoco.export import add_export_command

    export = add_export_command(sub)  # drake-grasp export RESULT.json --format dexgraspbench OUT
    export.epilog, export.formatter_class = exit_status_epilog(), _HelpFormatter
    _add_debug_argument(export, top_level=False)
    return parser


def _default_hand() -> Path:
    return Path(__file__).resolve().parent / "models" / "sdf" / "human_hand.sdf"


def _plan(args: argparse.Namespace) -> int:
    """``drake-grasp plan``: OK when grasps were found (and, with ``--verify``, at least one
    passed), NO_GRASP when none, NOT_VERIFIED when every returned grasp failed."""
    from .planner import GraspPlanner, PlannerConfig

    obj = load_object(args.object, scale=args.scale, mass=args.mass, cog=args.cog)
    config = PlannerConfig(pipeline=PipelineParameters(friction=args.friction),
                           max_finger_force=args.max_finger_force, time_budget=args.time_budget,
                           aperture_fraction=args.aperture_fraction)
    planner = GraspPlanner(args.hand, config)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=0, desc="refining", unit="candidate", leave=False, file=sys.stderr)

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.update(done - bar.n)

    try:
        result = planner.plan(obj, n_fingers=args.fingers, num_grasps=args.grasps,
                              seed=args.seed, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    print(result.summary())
    if args.out:
        result.to_json(args.out)
        print(f"wrote {args.out}")
    status = ExitStatus.OK if result.grasps else ExitStatus.NO_GRASP
    if not result.grasps:
        print(f"drake-grasp: no {args.fingers}-finger grasp found (the report above says why)",
              file=sys.stderr)
    verifications: list | None = None
    if args.verify and result.grasps:
        from .simulate import parameters_from_args, verify_and_report

        verifications = []
        # OK when at least one grasp passed, else NOT_VERIFIED.
        status = verify_and_report(
            result, planner.hand, obj, parameters_from_args(args), out=args.verify_out,
            progress=not args.no_progress, collect=verifications)
    from .meshcat_cli import run_viewers

    # Writes --html (with the verification's recorded motion when --verify ran), then serves
    # --meshcat until Ctrl-C.
    run_viewers(args, planner, obj, result, verification=verifications)
    return status


def _contacts(args: argparse.Namespace) -> int:
    """``drake-grasp contacts``: OK when force-closure contact sets were found, else NO_GRASP."""
    obj = load_object(args.object, scale=args.scale, density=args.density, mass=args.mass,
                      cog=args.cog)
    hand = HandParameters(fingertip_radius=args.fingertip_radius,
                          max_aperture=args.max_aperture)
    params = PipelineParameters(friction=args.friction, num_grasps=args.grasps)
    planner = ContactPlanner(obj, hand, params, ray_backend=args.ray_backend)
    plan = planner.plan(args.fingers, seed=args.seed)
    print(plan.report.summary())
    if plan.grasps:
        print(f"{'rank':>4} {'I_D':>6} {'I_E':>10} {'I_C':>4} {'I_G':>6} {'epsilon':>8}  classes")
        for g in plan.grasps:
            print(f"{g.rank:>4} {g.distribution:6.3f} {g.extension:10.3g} {g.curvature:4.0f} "
                  f"{g.isotropy:6.3f} {g.epsilon:8.4f}  {', '.join(g.curvature_classes)}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(plan.to_dict(hand, params), indent=1))
        print(f"wrote {args.json}")
    if not plan.grasps:
        print(f"drake-grasp: no {args.fingers}-finger grasp found (the report above says why)",
              file=sys.stderr)
    return ExitStatus.OK if plan.grasps else ExitStatus.NO_GRASP


def _simulation_failure(error: BaseException) -> bool:
    """Whether ``error`` is the verification's SimulationDivergedError (a DrakeGraspError that
    is not bad input). The simulation module is only consulted when it was imported."""
    simulate = sys.modules.get(f"{__package__}.simulate")
    return simulate is not None and isinstance(error, simulate.SimulationDivergedError)


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``drake-grasp`` console script; returns the exit status
    (:class:`ExitStatus`). No exception escapes: bad input is BAD_INPUT with one line on
    stderr, anything unexpected INTERNAL_ERROR with one line (tracebacks with ``--debug``)."""
    parser = _build_parser()
    args = parser.parse_args(argv)  # argparse's own usage errors exit with 2 (BAD_INPUT)
    debug = bool(getattr(args, "debug", False))
    try:
        return int(args.handler(args))
    except KeyboardInterrupt:
        print("drake-grasp: interrupted", file=sys.stderr)
        return ExitStatus.INTERRUPTED
    except Exception as error:  # the exit-status table: nothing escapes as a traceback
        missing_dependency = (isinstance(error, ModuleNotFoundError)
                              and not (error.name or "").startswith(__package__ or "drake_grasp"))
        if debug:
            traceback.print_exc()
        if isinstance(error, DrakeGraspError) and not _simulation_failure(error):
            print(f"drake-grasp: error: {error}", file=sys.stderr)
            return ExitStatus.BAD_INPUT
        if isinstance(error, OSError):
            print(f"drake-grasp: error: {error}", file=sys.stderr)
            return ExitStatus.BAD_INPUT
        if missing_dependency:
            print(f"drake-grasp: error: {error} (install the package with its dependencies: "
                  "pip install drake_grasp)", file=sys.stderr)
            return ExitStatus.BAD_INPUT
        hint = "" if debug else "; rerun with --debug for the traceback"
        print(f"drake-grasp: internal error: {type(error).__name__}: {_first_line(error)}"
              f"{hint}", file=sys.stderr)
        return ExitStatus.INTERNAL_ERROR


if __name__ == "__main__":
    sys.exit(main())
