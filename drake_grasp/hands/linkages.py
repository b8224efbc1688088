"""Closed linkages (a four-bar gripper finger): the passive joints that keep every loop
closure (:class:`~.model_facts.LoopClosure`) satisfied when the driven joints move.

Drake's simulation enforces a closure as a ball constraint, and the inverse kinematics adds it
as a constraint (:mod:`drake_grasp.ik`); forward kinematics does not know it. This module
solves the passive joints by least squares on the closure residuals (scipy), from a given
guess, so the hand analysis can sample a closed finger's workspace and the simulation can
compute how a fingertip moves per driven joint **[ours]**.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def closure_points(plant: Any, instance: Any, closures: tuple) -> list[tuple]:
    """For each loop closure, (frame A, p_AP, frame B, p_BQ): the point Q of body B that
    coincides with P in the model's default posture (where Drake's ball constraint puts it)."""
    default = plant.CreateDefaultContext()
    out = []
    for closure in closures:
        body_a = plant.GetBodyByName(closure.body_a, instance)
        body_b = plant.GetBodyByName(closure.body_b, instance)
        p_AP = np.asarray(closure.p_AP, float)
        X_WA = plant.EvalBodyPoseInWorld(default, body_a)
        X_WB = plant.EvalBodyPoseInWorld(default, body_b)
        out.append(
            (
                body_a.body_frame(),
                p_AP,
                body_b.body_frame(),
                X_WB.inverse().multiply(X_WA.multiply(p_AP)),
            )
        )
    return out


def passive_linkage_joints(plant: Any, instance: Any, hand: Any) -> list[str]:
    """The hand joints a :class:`LinkageSolver` may move: neither actuated in ``plant`` nor a
    coupling's follower (``hand``: its HandDescription)."""
    actuated = {
        plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(instance)
    }
    followers = {c.follower for c in hand.couplings}
    return [j for j in hand.joint_names if j not in actuated and j not in followers]


class LinkageSolver:
    """Passive-joint solver for one plant and context (positions are the plant's full
    vector).

    Args:
        plant: a finalized MultibodyPlant holding the hand.
        context: a plant context (used as scratch space: its positions are changed).
        instance: the hand's model instance.
        closures: the hand's loop closures.
        passive_joints: names of the joints the solver may move (the linkages' unactuated
            joints).
    """

    def __init__(
        self, plant: Any, context: Any, instance: Any, closures: tuple, passive_joints: list[str]
    ) -> None:
        self.plant, self.context = plant, context
        self._closures = closure_points(plant, instance, closures)
        joints = [plant.GetJointByName(n, instance) for n in passive_joints]
        self._index = np.array([j.position_start() for j in joints], int)
        self._lower = np.array([j.position_lower_limits()[0] for j in joints])
        self._upper = np.array([j.position_upper_limits()[0] for j in joints])

    @property
    def active(self) -> bool:
        """Whether there is anything to solve."""
        return bool(self._closures) and len(self._index) > 0

    def residual(self, q: np.ndarray) -> np.ndarray:
        """The closure gaps (3 per closure, m) at positions ``q``."""
        self.plant.SetPositions(self.context, q)
        out = []
        for frame_a, p_AP, frame_b, p_BQ in self._closures:
            p_WP = self.plant.CalcPointsPositions(
                self.context, frame_a, p_AP, self.plant.world_frame()
            )[:, 0]
            p_WQ = self.plant.CalcPointsPositions(
                self.context, frame_b, p_BQ, self.plant.world_frame()
            )[:, 0]
            out.append(p_WP - p_WQ)
        return np.concatenate(out) if out else np.zeros(0)

    def solve(self, q: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
        """``q`` with the passive joints moved (within their limits, starting from ``guess``'s
        values or ``q``'s) so that the closures hold as well as they can."""
        from scipy.optimize import least_squares

        q = np.array(q, float)
        if not self.active:
            return q
        start = np.array(guess if guess is not None else q, float)[self._index]
        start = np.clip(start, self._lower + 1e-9, self._upper - 1e-9)

        def gaps(x: np.ndarray) -> np.ndarray:
            trial = q.copy()
            trial[self._index] = x
            return self.residual(trial)

        fit = least_squares(
            gaps, start, bounds=(self._lower, self._upper), xtol=1e-10, ftol=1e-10, max_nfev=200
        )
        q[self._index] = fit.x
        return q
