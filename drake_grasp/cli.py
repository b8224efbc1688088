"""The ``drake-grasp`` command line.

    drake-grasp contacts OBJECT --fingers N [--cog X Y Z] [--json OUT]
    drake-grasp plan OBJECT [--hand HAND] [--fingers N] [--grasps K] [--verify] [--out OUT]
                     [--no-table | --object-pose X Y Z R P Y] [--obstacle box:S,S,S@X,Y,Z]
    drake-grasp verify RESULT.json [--hand HAND] [--object OBJECT] [--grasp I] [--engine mujoco]
    drake-grasp export RESULT.json --format dexgraspbench OUT
    drake-grasp batch OBJECTS... --hand H [--hand H2] --fingers 3 4 --grasps K [--verify]
                      --out DATASET/ [--workers N | --scheduler ADDRESS]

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

``--debug`` (before or after the command) prints the traceback of codes 2 and 4. ``batch``
exits 0 when every task ran without an error, 1 when none found a grasp, 2 when some task
recorded an error (the dataset's index says which) or on bad arguments.

Start-up: the parser is built for the command given (:func:`main`): the heavy modules (trimesh,
the planner, the simulation) are imported only by a command that needs them, so ``--help``,
``--version`` and the help of ``contacts`` and ``batch`` stay light.
"""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
import traceback
import warnings
from collections.abc import Sequence
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from ._files import atomic_write, check_output_path, same_file
from ._version import __version__
from .errors import DrakeGraspError, InvalidParameterError
from .parameters import DEFAULT_DENSITY, HandParameters, PipelineParameters

if TYPE_CHECKING:
    from .objects import GraspObject
    from .scene import BoxObstacle, Scene

#: The commands, in the order of ``--help``.
COMMANDS = ("contacts", "plan", "verify", "batch", "export")
#: ``verify``'s line in the top-level help (:func:`~drake_grasp.cli_verify.add_verify_command`
#: uses it too), so ``--help`` need not import the simulation.
VERIFY_HELP = "verify planned grasps in a Drake physics simulation (squeeze, then disturb)"
#: ``export``'s line (what :func:`~drake_grasp.mujoco.export.add_export_command` says).
EXPORT_HELP = "write a plan in another tool's input format (DexGraspBench)"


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
LARGEST_BODY_HELP = (
    "when the mesh holds several separate bodies, plan on the largest (default: refuse such a mesh)"
)


def exit_status_epilog() -> str:
    """The ``--help`` epilog: the exit-status table, one entry per code, wrapped at 79."""
    lines = [EPILOG_TITLE]
    for code, text in EXIT_STATUS_MEANING.items():
        lines += textwrap.wrap(
            text, 79, initial_indent=f"  {int(code):>3}  ", subsequent_indent=" " * 7
        )
    return "\n".join(lines)


class _HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter (descriptions re-wrapped) that keeps the exit-status epilog's
    lines as they are."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith(EPILOG_TITLE):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


class _ArgumentParser(argparse.ArgumentParser):
    """argparse's parser whose usage errors are one line on stderr (exit status 2), like
    every other bad input, instead of the usage text and the error."""

    def error(self, message: str) -> NoReturn:
        self.exit(
            ExitStatus.BAD_INPUT,
            f"drake-grasp: error: {self.prog}: {message} (see {self.prog} --help)\n",
        )


def _add_debug_argument(parser: argparse.ArgumentParser, *, top_level: bool) -> None:
    """``--debug`` on the top-level parser (default False) and on each command (no default,
    so the command's parser does not reset a ``--debug`` given before the command)."""
    parser.add_argument(
        "--debug",
        action="store_true",
        default=False if top_level else argparse.SUPPRESS,
        help="print the traceback of an error (exit status 2 and 4)",
    )


def _build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``drake-grasp`` parser. ``command``: the command being run (its options complete,
    the other commands' heavy options, those of :mod:`~drake_grasp.cli_verify` and the
    viewer, left out so nothing heavy is imported); None builds every option of every
    command."""
    full = command is None
    parser = _ArgumentParser(
        prog="drake-grasp",
        description="Grasp planning for multi-fingered hands (grasping regions, cone-sampled "
        "candidates, hierarchical ranking, force closure).",
        epilog=exit_status_epilog(),
        formatter_class=_HelpFormatter,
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
        epilog=exit_status_epilog(),
        formatter_class=_HelpFormatter,
    )
    contacts.add_argument(
        "object",
        type=Path,
        help="object mesh (STL, OBJ, PLY) or point cloud (PLY, PCD, .npy, .npz) in metres",
    )
    contacts.add_argument(
        "--fingers",
        "-n",
        type=int,
        default=3,
        help="number of fingers, thumb included, 2..5 (default 3)",
    )
    contacts.add_argument(
        "--grasps", "-k", type=int, default=5, help="force-closure grasps wanted (default 5)"
    )
    contacts.add_argument(
        "--cog",
        "--com",
        dest="com",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="override the centre of mass (metres, mesh frame)",
    )
    contacts.add_argument(
        "--scale", type=float, help="multiply the mesh coordinates by this (0.001 for millimetres)"
    )
    contacts.add_argument(
        "--density",
        type=float,
        default=DEFAULT_DENSITY,
        help=f"density in kg/m^3 (default {DEFAULT_DENSITY:g})",
    )
    contacts.add_argument("--mass", type=float, help="total mass in kg (overrides --density)")
    contacts.add_argument("--largest-body", action="store_true", help=LARGEST_BODY_HELP)
    contacts.add_argument(
        "--friction",
        type=float,
        default=PipelineParameters.friction,
        help=f"friction coefficient mu (default {PipelineParameters.friction})",
    )
    contacts.add_argument(
        "--fingertip-radius",
        type=float,
        default=HandParameters.fingertip_radius,
        help=f"fingertip radius in metres (default {HandParameters.fingertip_radius})",
    )
    contacts.add_argument(
        "--max-aperture",
        type=float,
        default=HandParameters.max_aperture,
        help=f"largest thumb-to-finger distance in metres (default {HandParameters.max_aperture})",
    )
    contacts.add_argument(
        "--seed", type=int, default=0, help="seed of the directrix phase (default 0)"
    )
    contacts.add_argument(
        "--ray-backend",
        choices=("auto", "embree", "python"),
        default="auto",
        help="ray casting engine (default: embree when installed)",
    )
    contacts.add_argument(
        "--json", type=Path, metavar="OUT", help="write the grasps and the report as JSON"
    )
    _add_cloud_arguments(contacts)
    _add_debug_argument(contacts, top_level=False)
    contacts.set_defaults(handler=_contacts)

    plan = sub.add_parser(
        "plan",
        help="plan refined grasps with a hand model (contacts + IK + contact forces)",
        description="Run the contact pipeline with the hand's own parameters, then refine the "
        "best candidates on a Drake hand-plus-object plant: inverse kinematics for a "
        "collision-free hand posture, a friction-cone program for the contact forces, joint "
        "torques, kinematic indices. Writes the PlanResult as JSON (see the README).",
        epilog=exit_status_epilog(),
        formatter_class=_HelpFormatter,
    )
    plan.add_argument(
        "object",
        type=Path,
        help="object mesh (STL, OBJ, PLY) or point cloud (PLY, PCD, .npy, .npz) in metres",
    )
    plan.add_argument(
        "--hand",
        type=Path,
        default=_default_hand(),
        help="hand model (SDFormat, URDF or MJCF); default: the shipped human "
        "hand, models/sdf/human_hand.sdf",
    )
    plan.add_argument(
        "--fingers", "-n", type=int, default=3, help="number of fingers, thumb included (default 3)"
    )
    plan.add_argument(
        "--grasps", "-k", type=int, default=5, help="refined grasps wanted (default 5)"
    )
    plan.add_argument("--out", "-o", type=Path, help="write the PlanResult JSON here")
    plan.add_argument(
        "--cog",
        "--com",
        dest="com",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="override the centre of mass (metres, mesh frame)",
    )
    plan.add_argument("--scale", type=float, help="multiply the mesh coordinates by this")
    plan.add_argument("--mass", type=float, help="object mass in kg (default: from density)")
    plan.add_argument("--largest-body", action="store_true", help=LARGEST_BODY_HELP)
    plan.add_argument(
        "--friction",
        type=float,
        default=PipelineParameters.friction,
        help=f"friction coefficient (default {PipelineParameters.friction})",
    )
    plan.add_argument(
        "--max-finger-force",
        type=float,
        default=10.0,
        help="per-finger normal-force limit for the wrench margin, N (default 10)",
    )
    plan.add_argument(
        "--time-budget",
        type=float,
        help="seconds allowed for the whole plan: contact pipeline, convex "
        "decomposition and refinement (default: no limit)",
    )
    plan.add_argument(
        "--aperture-fraction",
        type=float,
        default=None,
        help="fraction of the hand's derived maximum aperture the contact "
        "pipeline uses (default: 1.0 for a gripper, whose derived aperture is its "
        "jaws' stroke; 0.6 for other hands, whose is the span with the fingers "
        "spread flat)",
    )
    plan.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    table = plan.add_mutually_exclusive_group()
    table.add_argument(
        "--table",
        dest="table",
        action="store_true",
        default=True,
        help="plan with the object resting on a table, the plane z = 0 "
        "(the default): no fingertip, link or approach through the table",
    )
    table.add_argument(
        "--no-table",
        dest="table",
        action="store_false",
        help="plan with the object floating free (the earlier behaviour)",
    )
    plan.add_argument(
        "--object-pose",
        type=float,
        nargs=6,
        metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
        help="the object's pose on the table (metres; degrees, roll-pitch-yaw "
        "about fixed x, y, z); checked to rest on it. Default: its most stable "
        "resting pose",
    )
    plan.add_argument(
        "--obstacle",
        action="append",
        default=[],
        type=_obstacle,
        metavar="box:SX,SY,SZ@X,Y,Z",
        help="a box obstacle (full sizes, then its centre, metres, world frame); repeat for more",
    )
    _add_cloud_arguments(plan)
    plan.add_argument("--no-progress", action="store_true", help="no progress bar")
    if full or command == "plan":
        from .viz.meshcat_cli import add_arguments as add_meshcat_arguments

        add_meshcat_arguments(plan)  # --meshcat, --html PATH, --meshcat-host/-port, ...
        from .cli_verify import add_verify_arguments

        plan.add_argument(
            "--verify",
            action="store_true",
            help="verify every returned grasp in a Drake simulation (see 'verify')",
        )
        add_verify_arguments(plan, standalone=False)  # --time-step, --sim-friction, ...
    _add_debug_argument(plan, top_level=False)
    plan.set_defaults(handler=_plan)
    if full or command == "verify":
        from .cli_verify import add_verify_command

        verify = add_verify_command(sub)  # drake-grasp verify RESULT.json [--hand H] ...
        verify.epilog, verify.formatter_class = exit_status_epilog(), _HelpFormatter
        _add_debug_argument(verify, top_level=False)
    else:  # its line in the top-level help only
        sub.add_parser("verify", help=VERIFY_HELP)
    _add_batch_command(sub)
    if full or command == "export":
        from .cli_export import add_export_command

        export = add_export_command(sub)  # drake-grasp export RESULT.json --format ... OUT
        export.epilog, export.formatter_class = exit_status_epilog(), _HelpFormatter
        _add_debug_argument(export, top_level=False)
    else:  # its line in the top-level help only
        sub.add_parser("export", help=EXPORT_HELP)
    return parser


def _add_cloud_arguments(parser: argparse.ArgumentParser) -> None:
    """Options for an object given as a point cloud (PLY/PCD without faces, .npy, .npz)."""
    group = parser.add_argument_group("point-cloud objects (drake_grasp.pointclouds)")
    group.add_argument(
        "--view",
        choices=("auto", "full", "partial"),
        default="auto",
        help="a fused cloud from all around (full) or one camera view (partial); "
        "default: decided from the cloud",
    )
    group.add_argument(
        "--viewpoint",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="the camera position in the cloud's frame (a single view)",
    )
    group.add_argument(
        "--reconstruction",
        default="surface_nets",
        choices=("surface_nets", "convex_hull", "poisson", "ball_pivoting"),
        help="surface reconstruction (poisson, ball_pivoting: pip install "
        "drake_grasp[pointcloud]); default surface_nets",
    )
    group.add_argument(
        "--cloud-table",
        choices=("auto", "remove", "keep"),
        default="auto",
        help="remove a table plane under the object (auto: when one is found)",
    )
    group.add_argument(
        "--completion",
        choices=("symmetric", "mirror", "convex_hull"),
        default="symmetric",
        help="how a single view's unseen back is completed (default symmetric: a half turn "
        "about a vertical axis through pointclouds.completion_centre: a fitted ball's "
        "centre, a flat top's centroid, or where the normals point; or the reflection about "
        "the vertical plane through a lying axis of revolution when the view contradicts "
        "that less)",
    )
    group.add_argument(
        "--cloud-contacts",
        choices=("observed_first", "observed"),
        default="observed_first",
        help="a single view: grasps on observed surface first, then with contacts on the "
        "completion, marked assumed (default), or observed surface only",
    )
    group.add_argument(
        "--normal-error",
        type=float,
        default=None,
        metavar="DEG",
        help="a single view: its normals may be this far off, and the plan narrows its "
        "friction cones by it (default CloudParameters.normal_error_deg, 5: the measured "
        "95th percentile over a fingertip's disc; 0 plans with the full cone)",
    )


def _cloud_parameters(args: argparse.Namespace) -> object:
    from .pointclouds import CloudParameters

    return CloudParameters(
        view=args.view,
        table=args.cloud_table,
        viewpoint=tuple(args.viewpoint) if args.viewpoint else None,
        reconstruction=args.reconstruction,
        completion=args.completion,
        contacts=args.cloud_contacts,
        # None: the parameters' own default, so the CLI does not keep a copy of it.
        **({} if args.normal_error is None else {"normal_error_deg": args.normal_error}),
    )


def _print_assumed_geometry(
    obj: GraspObject, contact_points: list, radius: float, assumed: list
) -> None:
    """For an object from a point cloud: which grasps rely on assumed geometry."""
    from .pointclouds import CloudObject, assumed_geometry

    if not isinstance(obj, CloudObject) or not contact_points:
        return
    import numpy as np

    reasons = assumed_geometry(obj, np.asarray(contact_points, float), radius, assumed)
    print(f"point cloud ({obj.view} view): grasps relying on assumed geometry:")
    for rank, why in enumerate(reasons):
        print(f"  grasp {rank}: {why or 'none (observed surface only)'}")


def _add_batch_command(sub: Any) -> None:
    """``drake-grasp batch OBJECTS... --hand H ... --out DATASET/``."""
    batch = sub.add_parser(
        "batch",
        help="plan every (object, hand, finger count) on Dask and write a dataset",
        description="Plan grasps for many objects with one or more hands and finger counts on "
        "Dask distributed (a LocalCluster of worker processes on this machine, or the "
        "cluster at --scheduler), one PlanResult JSON per task in DATASET/results/ and one "
        "JSON Lines row per task in DATASET/index.jsonl. A rerun skips the tasks already "
        "done; a task that fails or times out is recorded and the batch goes on; Ctrl-C "
        "stops with the index consistent. Needs the extra: pip install 'drake_grasp[batch]'.",
        epilog=exit_status_epilog(),
        formatter_class=_HelpFormatter,
    )
    batch.add_argument(
        "objects",
        type=Path,
        nargs="+",
        metavar="OBJECTS",
        help="mesh files, directories of meshes, or text lists (.txt: one mesh "
        "path per line, optionally followed by its mass in kg)",
    )
    batch.add_argument(
        "--hand",
        action="append",
        required=True,
        metavar="HAND",
        help="hand model file or bundled hand name (repeat for more hands)",
    )
    batch.add_argument(
        "--fingers",
        "-n",
        type=int,
        nargs="+",
        default=[3],
        help="finger counts, thumb included (default 3); a hand with fewer "
        "fingers gets no such task",
    )
    batch.add_argument(
        "--grasps", "-k", type=int, default=5, help="refined grasps wanted per task (default 5)"
    )
    batch.add_argument(
        "--verify", action="store_true", help="verify every grasp in the Drake simulation"
    )
    batch.add_argument(
        "--out",
        "-o",
        type=Path,
        required=True,
        metavar="DATASET",
        help="the dataset folder (shared with the workers)",
    )
    where = batch.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        help="worker processes of the local cluster (default: the core count)",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="the scheduler of an existing Dask cluster (tcp://host:8786)",
    )
    batch.add_argument(
        "--masses",
        type=Path,
        metavar="JSON",
        help="object masses in kg by file stem ({stem: kg} or "
        '{"masses": {stem: kg}}); default: from the density',
    )
    batch.add_argument("--seed", type=int, default=0, help="planner seed (default 0)")
    batch.add_argument(
        "--timeout", type=float, help="seconds a task may run before it is recorded as timed out"
    )
    batch.add_argument(
        "--time-budget",
        type=float,
        help="seconds allowed for each task's refinement (default: no limit)",
    )
    batch.add_argument(
        "--retry-errors", action="store_true", help="run again the tasks whose row has an error"
    )
    batch.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_debug_argument(batch, top_level=False)
    batch.set_defaults(handler=_batch, dataset_out=True)  # --out is a folder (check_outputs)


def _batch(args: argparse.Namespace) -> int:
    """``drake-grasp batch``: OK when every task ran without an error, NO_GRASP when none
    found a grasp, BAD_INPUT when some task recorded an error."""
    from . import batch

    masses = None
    if args.masses is not None:
        try:
            data = json.loads(args.masses.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise InvalidParameterError(f"--masses {args.masses}: {error}") from error
        data = data.get("masses", data) if isinstance(data, dict) else None
        if not isinstance(data, dict) or not all(
            isinstance(v, (int, float)) and v > 0 for v in data.values()
        ):
            raise InvalidParameterError(f"--masses {args.masses}: expected {{stem: kg > 0}}")
        masses = {str(k): float(v) for k, v in data.items()}
    client = None
    if args.scheduler:
        client = batch._distributed().Client(args.scheduler)
    summary = batch.BatchSummary()
    try:
        rows = batch.plan_many(
            args.objects,
            args.hand,
            fingers=args.fingers,
            grasps=args.grasps,
            verify=args.verify,
            out=args.out,
            client=client,
            workers=args.workers,
            seed=args.seed,
            masses=masses,
            timeout=args.timeout,
            time_budget=args.time_budget,
            retry_errors=args.retry_errors,
            progress=not args.no_progress,
            summary=summary,
        )
    except KeyboardInterrupt:
        print(
            f"drake-grasp batch: interrupted after {summary.ran} new tasks; the index "
            f"{args.out / batch.INDEX_NAME} is consistent: rerun to resume",
            file=sys.stderr,
        )
        raise
    finally:
        if client is not None:
            client.close()
    errors = [r for r in rows if r["error"] is not None]
    grasps = sum(r["grasps"] for r in rows)
    print(
        f"{len(rows)} tasks ({summary.skipped} done before, {summary.ran} now, "
        f"{len(errors)} with an error), {grasps} grasps in {summary.seconds:.1f} s; index "
        f"{args.out / batch.INDEX_NAME}"
    )
    for row in errors[:10]:
        print(f"  {row['task']}: {row['error_kind']}: {row['error']}", file=sys.stderr)
    if errors:
        return ExitStatus.BAD_INPUT
    return ExitStatus.OK if grasps or not rows else ExitStatus.NO_GRASP


def _obstacle(text: str) -> BoxObstacle:
    """``box:SX,SY,SZ@X,Y,Z`` as a :class:`~drake_grasp.scene.BoxObstacle` (argparse type)."""
    import numpy as np

    from .scene import BoxObstacle

    kind, _, rest = text.partition(":")
    sizes, _, centre = rest.partition("@")
    try:
        if kind != "box":
            raise ValueError
        size = [float(v) for v in sizes.split(",")]
        position = [float(v) for v in centre.split(",")]
        if len(size) != 3 or len(position) != 3:
            raise ValueError
        X = np.eye(4)
        X[:3, 3] = position
        return BoxObstacle(np.array(size), X)
    except (ValueError, DrakeGraspError):
        raise argparse.ArgumentTypeError(
            f"{text!r}: an obstacle is box:SX,SY,SZ@X,Y,Z (three sizes > 0, a centre; metres)"
        ) from None


def _scene(args: argparse.Namespace, obj: GraspObject) -> Scene | None:
    """The plan's scene from ``--table/--no-table``, ``--object-pose``, ``--obstacle``."""
    import numpy as np

    from .scene import Scene, resting_scene

    if not args.table:
        if args.object_pose is not None or args.obstacle:
            raise InvalidParameterError(
                "--object-pose and --obstacle need the table (drop --no-table)"
            )
        return None
    if args.object_pose is None:
        if getattr(obj, "support_plane", None) is not None:  # a point cloud's detected table
            return obj.support_scene(obstacles=tuple(args.obstacle))
        return resting_scene(obj, obstacles=tuple(args.obstacle))
    x, y, z, roll, pitch, yaw = args.object_pose
    from scipy.spatial.transform import Rotation

    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("xyz", [roll, pitch, yaw], degrees=True).as_matrix()
    X[:3, 3] = [x, y, z]
    return Scene(X_WO=X, table_height=0.0, obstacles=tuple(args.obstacle))


def _default_hand() -> Path:
    return Path(__file__).resolve().parent / "models" / "sdf" / "human_hand.sdf"


def _plan(args: argparse.Namespace) -> int:
    """``drake-grasp plan``: OK when grasps were found (and, with ``--verify``, at least one
    passed), NO_GRASP when none, NOT_VERIFIED when every returned grasp failed."""
    from .objects import load_object
    from .planner import GraspPlanner, PlannerParameters

    obj = load_object(
        args.object,
        scale=args.scale,
        mass=args.mass,
        com=args.com,
        cloud=_cloud_parameters(args),
        largest_body=args.largest_body,
    )
    scene = _scene(args, obj)
    if scene is not None:
        scene.check_resting(obj)  # a clear error before any planning
    config = PlannerParameters(
        pipeline=PipelineParameters(friction=args.friction),
        max_finger_force=args.max_finger_force,
        time_budget=args.time_budget,
        aperture_fraction=args.aperture_fraction,
    )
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
        result = planner.plan(
            obj,
            n_fingers=args.fingers,
            num_grasps=args.grasps,
            seed=args.seed,
            progress=progress,
            scene=scene,
        )
    finally:
        if bar is not None:
            bar.close()
    print(result.summary())
    _print_assumed_geometry(
        obj,
        [g.contact_points for g in result.grasps],
        planner.hand_parameters(args.fingers).fingertip_radius,
        [g.contact.assumed for g in result.grasps],
    )
    if args.out:
        result.to_json(args.out)
        print(f"wrote {args.out}")
    status = ExitStatus.OK if result.grasps else ExitStatus.NO_GRASP
    if not result.grasps:
        print(
            f"drake-grasp: no {args.fingers}-finger grasp found (the report above says why)",
            file=sys.stderr,
        )
    verifications: list | None = None
    if args.verify and result.grasps:
        from .cli_verify import parameters_from_args, verify_and_report

        verifications = []
        # OK when at least one grasp passed, else NOT_VERIFIED; --mode, or by default the
        # pick test when the plan has a scene (a table), else the hold test.
        status = verify_and_report(
            result,
            planner.hand,
            obj,
            parameters_from_args(args),
            out=args.verify_out,
            progress=not args.no_progress,
            collect=verifications,
            mode=args.mode,
        )
        if args.out:  # the verdicts next to their grasps
            result = result.with_verifications(verifications)
            result.to_json(args.out)
            print(f"wrote {args.out} (with the verdicts)")
    from .viz.meshcat_cli import run_viewers

    # Writes --html (with the verification's recorded motion when --verify ran), then serves
    # --meshcat until Ctrl-C.
    run_viewers(args, planner, obj, result, verification=verifications)
    return status


def _contacts(args: argparse.Namespace) -> int:
    """``drake-grasp contacts``: OK when force-closure contact sets were found, else NO_GRASP."""
    from .objects import load_object
    from .pipeline import ContactPlanner

    obj = load_object(
        args.object,
        scale=args.scale,
        density=args.density,
        mass=args.mass,
        com=args.com,
        cloud=_cloud_parameters(args),
        largest_body=args.largest_body,
    )
    hand = HandParameters(fingertip_radius=args.fingertip_radius, max_aperture=args.max_aperture)
    params = PipelineParameters(friction=args.friction, num_grasps=args.grasps)
    planner = ContactPlanner(obj, hand, params, ray_backend=args.ray_backend)
    plan = planner.plan(args.fingers, seed=args.seed)
    print(plan.report.summary())
    _print_assumed_geometry(
        obj,
        [g.points for g in plan.grasps],
        hand.fingertip_radius,
        [g.assumed for g in plan.grasps],
    )
    if plan.grasps:
        print(f"{'rank':>4} {'I_D':>6} {'I_E':>10} {'I_C':>4} {'I_G':>6} {'epsilon':>8}  classes")
        for g in plan.grasps:
            print(
                f"{g.rank:>4} {g.distribution:6.3f} {g.extension:10.3g} {g.curvature:4.0f} "
                f"{g.isotropy:6.3f} {g.epsilon:8.4f}  {', '.join(g.curvature_classes)}"
            )
    if args.json:
        atomic_write(args.json, json.dumps(plan.to_dict(hand, params), indent=1))
        print(f"wrote {args.json}")
    if not plan.grasps:
        print(
            f"drake-grasp: no {args.fingers}-finger grasp found (the report above says why)",
            file=sys.stderr,
        )
    return ExitStatus.OK if plan.grasps else ExitStatus.NO_GRASP


#: The output options of every command (argparse destination -> option), and the inputs an
#: output must not overwrite.
_OUTPUT_OPTIONS = {"out": "--out", "json": "--json", "html": "--html", "verify_out": "--verify-out"}
_INPUT_OPTIONS = {"object": "the object file", "result": "the plan result", "hand": "--hand"}


def check_outputs(args: argparse.Namespace) -> None:
    """Check, before any work, that every output option names a file that can be written
    (:func:`~drake_grasp._files.check_output_path`), that no two outputs are the same file and
    that no output is one of the command's input files (it would be overwritten).
    Raises :class:`~drake_grasp.errors.OutputPathError`."""
    from .errors import OutputPathError

    if getattr(args, "dataset_out", False):  # batch: --out is the dataset folder
        _check_dataset_folder(args.out)
        return
    outputs = [
        (flag, getattr(args, name))
        for name, flag in _OUTPUT_OPTIONS.items()
        if getattr(args, name, None) is not None
    ]
    if getattr(args, "verify_out", None) is not None and not getattr(args, "verify", True):
        raise OutputPathError("--verify-out needs --verify (nothing would be written)")
    for flag, path in outputs:
        check_output_path(path, flag)
    for k, (flag, path) in enumerate(outputs):
        for other_flag, other in outputs[k + 1 :]:
            if same_file(path, other):
                raise OutputPathError(
                    f"{flag} and {other_flag} are the same file {path}: "
                    "one would overwrite the other"
                )
        for name, what in _INPUT_OPTIONS.items():
            source = getattr(args, name, None)
            if source is not None and Path(source).exists() and same_file(source, path):
                raise OutputPathError(
                    f"{flag} {path} is {what}: writing it would destroy "
                    "the input; give another path"
                )


def _check_dataset_folder(folder: Path) -> None:
    """``batch --out``: a folder (made when missing) in which files can be written, else
    :class:`~drake_grasp.errors.OutputPathError`."""
    from .errors import OutputPathError

    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f"--out {folder} is a file: a dataset is a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputPathError(
            f"--out {folder}: cannot make the dataset folder ({error})"
        ) from error
    check_output_path(folder / "index.jsonl", "--out")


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
    argv = sys.argv[1:] if argv is None else list(argv)
    # The parser of the command given (the first word that names one; none for --help).
    parser = _build_parser(next((a for a in argv if a in COMMANDS), ""))
    args = parser.parse_args(argv)  # argparse's own usage errors exit with 2 (BAD_INPUT)
    debug = bool(getattr(args, "debug", False))
    with warnings.catch_warnings():
        # A warning is one line on stderr, like an error (not Python's file:line + source).
        warnings.showwarning = _show_warning
        return _run(args, debug)


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    print(f"drake-grasp: warning: {message}", file=sys.stderr)


def _run(args: argparse.Namespace, debug: bool) -> int:
    """Run the command of ``args`` and map its outcome to the exit status (see :func:`main`)."""
    try:
        check_outputs(args)  # an unwritable output costs one line, not a plan
        return int(args.handler(args))
    except KeyboardInterrupt:
        print("drake-grasp: interrupted", file=sys.stderr)
        return ExitStatus.INTERRUPTED
    except Exception as error:  # the exit-status table: nothing escapes as a traceback
        missing_dependency = isinstance(error, ModuleNotFoundError) and not (
            error.name or ""
        ).startswith(__package__ or "drake_grasp")
        if debug:
            traceback.print_exc()
        if isinstance(error, DrakeGraspError) and not _simulation_failure(error):
            print(f"drake-grasp: error: {error}", file=sys.stderr)
            return ExitStatus.BAD_INPUT
        if isinstance(error, OSError):
            print(f"drake-grasp: error: {error}", file=sys.stderr)
            return ExitStatus.BAD_INPUT
        if missing_dependency:
            print(
                f"drake-grasp: error: {error} (install the package with its dependencies: "
                "pip install drake_grasp)",
                file=sys.stderr,
            )
            return ExitStatus.BAD_INPUT
        hint = "" if debug else "; rerun with --debug for the traceback"
        print(
            f"drake-grasp: internal error: {type(error).__name__}: {_first_line(error)}{hint}",
            file=sys.stderr,
        )
        return ExitStatus.INTERNAL_ERROR


if __name__ == "__main__":
    sys.exit(main())
