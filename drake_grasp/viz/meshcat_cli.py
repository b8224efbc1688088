"""The ``--meshcat`` and ``--html PATH`` options of ``drake-grasp plan``.

:func:`add_arguments` adds the options to the ``plan`` subparser; after planning, the CLI calls
:func:`run_viewers`, which writes the standalone page (``--html``) and then, with
``--meshcat``, serves a live session on localhost until Ctrl-C. ``--browse-fingers`` also plans
every other finger count the hand allows (2 up to its fingers) so the session and the page
browse n = 2..5. The regions and candidates are recomputed from the loaded object (see
:mod:`drake_grasp.viewer`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..objects import GraspObject
from ..planner import GraspPlanner, PlanResult


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--meshcat``, ``--html``, ``--meshcat-host``, ``--meshcat-port`` and
    ``--browse-fingers`` to the ``plan`` subparser."""
    group = parser.add_argument_group("inspection in Meshcat")
    group.add_argument(
        "--meshcat",
        action="store_true",
        help="open a live Meshcat session (prints its URL; Ctrl-C ends it)",
    )
    group.add_argument(
        "--html",
        type=Path,
        metavar="PATH",
        help="write a standalone HTML page of the result (opens offline)",
    )
    group.add_argument(
        "--meshcat-host",
        default="localhost",
        help="interface the live session binds to (default localhost; '*' for all interfaces)",
    )
    group.add_argument(
        "--meshcat-port",
        type=int,
        default=None,
        help="port of the live session (the next free one when busy; default: "
        "the first free port from 7000)",
    )
    group.add_argument(
        "--browse-fingers",
        action="store_true",
        help="also plan every other finger count of the hand (2..its fingers) "
        "to browse them in Meshcat",
    )


def wants_viewer(args: argparse.Namespace) -> bool:
    """Whether ``args`` ask for Meshcat or an HTML page."""
    return bool(getattr(args, "meshcat", False) or getattr(args, "html", None))


def collect_plans(
    args: argparse.Namespace, planner: GraspPlanner, obj: GraspObject, result: PlanResult
) -> dict[int, PlanResult]:
    """The results to browse: ``result``, plus (``--browse-fingers``) one per other finger
    count from 2 to the hand's fingers, with the same number of grasps and seed."""
    plans = {result.n_fingers: result}
    if getattr(args, "browse_fingers", False):
        for n in range(2, planner.hand.num_fingers + 1):
            if n not in plans:
                print(f"planning n = {n} for browsing ...", file=sys.stderr, flush=True)
                plans[n] = planner.plan(obj, n_fingers=n, num_grasps=args.grasps, seed=args.seed)
    return plans


def run_viewers(
    args: argparse.Namespace,
    planner: GraspPlanner,
    obj: GraspObject,
    result: PlanResult,
    *,
    verification: Any = None,
    serve_kwargs: dict[str, Any] | None = None,
) -> None:
    """Write ``--html`` and/or serve ``--meshcat`` for ``result`` (nothing when neither was
    asked). Blocks with ``--meshcat`` until Ctrl-C."""
    if not wants_viewer(args):
        return
    from .viewer import serve, write_html

    plans = collect_plans(args, planner, obj, result)
    common = {"obj": obj, "hand": planner.hand, "verification": verification}
    if args.html:
        path = write_html(plans, args.html, **common)
        print(f"wrote {path}")
    if args.meshcat:
        serve(
            plans, host=args.meshcat_host, port=args.meshcat_port, **common, **(serve_kwargs or {})
        )
