"""How far a fingertip's collision geometry reaches beyond its contact sphere (issue 10 note).

    python benchmarks/pad_protrusion.py HAND_MODEL [HAND_MODEL ...]

For each finger of each hand: the support of the tip body's collision geometry beyond the
planner's contact sphere (mm), along the pad normal, then for rings of directions at 10..60 deg
from the pad normal the median / largest over the ring. A plane touching the sphere in such a
direction would be pierced by the real tip by that much: a flat pad (LEAP) reaches several mm
beyond the sphere a few degrees off its axis; a sphere tip reaches only where its link does.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import drake_grasp as dg
from drake_grasp.hands.analysis import shape_points
from drake_grasp.hands.parsing import add_hand_to_plant

RINGS_DEG = (10, 20, 30, 40, 50, 60)


def directions(count: int = 2000) -> np.ndarray:
    """Unit vectors spread evenly on the sphere (a Fibonacci lattice)."""
    i = np.arange(count) + 0.5
    phi = np.arccos(1 - 2 * i / count)
    theta = np.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


def protrusion_table(model: str) -> list[str]:
    """One line per finger: tip geometry, sphere radius, protrusion along the normal and per
    ring (median/max, mm)."""
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.plant import MultibodyPlant

    hand = dg.load_hand(model)
    plant, scene_graph = MultibodyPlant(0.0), SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    instance = add_hand_to_plant(plant, Path(hand.model_path), hand.model_facts)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    dirs = directions()
    lines = []
    for finger in hand.fingers:
        body = plant.GetBodyByName(finger.tip_body, instance)
        points = np.vstack(
            [
                shape_points(inspector.GetShape(g), inspector.GetPoseInFrame(g))[1]
                for g in plant.GetCollisionGeometriesForBody(body)
            ]
        )
        c, r, n = finger.sphere_center, finger.radius, finger.pad_normal

        def beyond(d: np.ndarray, points=points, c=c, r=r) -> float:
            return 1000.0 * float((points @ d).max() - (c @ d + r))

        rings = []
        for angle in RINGS_DEG:
            cos = dirs @ n
            ring = dirs[
                (cos > np.cos(np.radians(angle + 5)))
                & (cos <= np.cos(np.radians(max(angle - 5, 0))))
            ]
            values = np.array([beyond(d) for d in ring])
            rings.append(f"{angle}:{np.median(values):.1f}/{values.max():.1f}")
        lines.append(
            f"{finger.name:8s} {finger.tip_geometry:8s} r {1000 * r:.1f} mm, along the "
            f"normal {beyond(n):.1f} mm; deg:median/max mm " + " ".join(rings)
        )
    return lines


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    for model in argv:
        print(model)
        for line in protrusion_table(model):
            print("  " + line)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
