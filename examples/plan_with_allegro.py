"""Plan 4-finger grasps with a hand the planner was not written for: the Allegro hand's own
SDFormat file (fingers, thumb, fingertip spheres and hand parameters are derived from it).

    python examples/plan_with_allegro.py [path/to/allegro_rh.sdf] [object.obj]
"""

import sys
from pathlib import Path

import drake_grasp as dg

ROOT = Path(__file__).resolve().parents[1]
hand_path = (
    Path(sys.argv[1])
    if len(sys.argv) > 1
    else (ROOT.parent / "shared" / "hands" / "allegro_right" / "allegro_rh.sdf")
)
object_path = sys.argv[2] if len(sys.argv) > 2 else dg.bundled_object("mug")

hand = dg.load_hand(hand_path)
print(hand.summary())  # what was found automatically
result = dg.GraspPlanner(hand).plan(object_path, n_fingers=4, num_grasps=3)
print(result.summary())
