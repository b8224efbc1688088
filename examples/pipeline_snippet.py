"""Using a PlanResult in a manipulation pipeline: the hand posture and where the arm must put
the hand, in the world, for an object whose pose the perception system measured.

    python examples/pipeline_snippet.py result.json
"""

import sys

import numpy as np

import drake_grasp as dg

result = dg.PlanResult.load(sys.argv[1] if len(sys.argv) > 1 else "out/mug_plan.json")
grasp = result.best
if grasp is None:
    sys.exit(result.refinement.message)

# The object's pose in the robot's world frame, e.g. from perception (here: 60 cm ahead, turned).
angle = np.radians(30.0)
X_world_object = np.array(
    [
        [np.cos(angle), -np.sin(angle), 0.0, 0.6],
        [np.sin(angle), np.cos(angle), 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.75],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
# Grasp poses are in the object's frame: compose to get the hand root's target in the world.
X_world_root = X_world_object @ grasp.X_W_root
X_world_palm = X_world_object @ grasp.X_W_palm
pregrasp = X_world_palm.copy()
pregrasp[:3, 3] -= 0.08 * X_world_palm[:3, 2]  # back off 8 cm along the approach axis

print("arm target for the hand root:\n", X_world_root.round(4))
print("pre-grasp palm pose:\n", pregrasp.round(4))
print("finger joint targets:")
for name, value in zip(grasp.joint_names, grasp.joint_positions, strict=True):
    print(f"  {name:32s} {value:+.4f}")
print("expected joint torques (N m), worst load case:", grasp.joint_torques.round(3))
# The balanced squeeze the planner checked against the effort limits, in the world frame: a
# force-controlled hand presses each fingertip with these (zero net wrench on the object).
for name, force in zip(grasp.fingers, grasp.squeeze_forces, strict=True):
    print(f"  squeeze {name:10s} {(X_world_object[:3, :3] @ force).round(2)} N")
