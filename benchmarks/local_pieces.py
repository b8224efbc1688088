"""Local convex pieces (issue 15): CoACD on the part of a scan near a candidate's contacts.

    PYTHONPATH=. python benchmarks/local_pieces.py [--objects 011 065-a 010] [--half 0.03 0.05]

The idea measured: decompose only the mesh near the hand (an axis-aligned box of half-width
``--half`` around a point of the surface, here its highest vertex, where a top grasp's
contacts would be) so that a candidate off the convex hull gets correct geometry in seconds.
The crop is the faces with every vertex in the box (an open surface: the scans are not
watertight, so a capped slice is not available); CoACD runs with the planner's settings
(``DecompositionParameters()``), in this process. Prints the crop's faces, CoACD's seconds and
pieces. ``benchmarks/results/first_plan_latency.md`` has the figures: every crop took longer
than CoACD on the whole scan (its manifold pre-processing of an open crop), so the planner does
not do this.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import trimesh

from drake_grasp._coacd_worker import run_coacd
from drake_grasp.decomposition import DecompositionParameters

YCB = Path("/work/shared/objects/ycb")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["011", "065-a", "010"])
    parser.add_argument("--half", type=float, nargs="+", default=[0.03, 0.05])
    args = parser.parse_args()
    params = asdict(DecompositionParameters())
    for prefix in args.objects:
        path = next(YCB.glob(f"{prefix}*.obj"))
        mesh = trimesh.load(path, force="mesh")
        print(path.stem, len(mesh.faces), "faces, watertight:", mesh.is_watertight, flush=True)
        centre = mesh.vertices[np.argmax(mesh.vertices[:, 2])]
        for half in args.half:
            corners = mesh.vertices[mesh.faces]
            inside = np.all((corners >= centre - half) & (corners <= centre + half), axis=(1, 2))
            crop = mesh.submesh([np.nonzero(inside)[0]], append=True)
            start = time.perf_counter()
            pieces = run_coacd(crop.vertices, crop.faces, params)
            print(
                f"  half-width {half} m: {len(crop.faces)} faces, CoACD "
                f"{time.perf_counter() - start:.1f} s, {len(pieces)} pieces",
                flush=True,
            )


if __name__ == "__main__":
    main()
