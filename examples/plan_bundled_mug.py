"""Plan refined 3-finger grasps on the bundled mug with the shipped human hand.

python examples/plan_bundled_mug.py [out.json]
"""

import sys
from pathlib import Path

import drake_grasp as dg

ROOT = Path(__file__).resolve().parents[1]

planner = dg.GraspPlanner(ROOT / "models" / "sdf" / "human_hand.sdf")
result = planner.plan(dg.bundled_object("mug"), n_fingers=3, num_grasps=3, seed=0)
print(result.summary())
best = result.best
if best is not None:
    print("fingers:", best.fingers)
    print("palm pose in the object frame:\n", best.X_W_palm.round(4))
    print("contact forces against gravity (N):\n", best.forces.round(3))
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/mug_plan.json")
result.to_json(out)
print("wrote", out)
