"""Pre-grasp and approach: how the hand gets to a refined grasp (issue 13) **[ours]**.

For a solved grasp posture (joints q_g, root pose X_g, in the object frame of the planning
plant, the scene's table and obstacles welded in it):

* **Pre-grasp**: the contacting fingers open. Each of their independent joints moves towards
  the limit that takes its fingertip away from the object (the sign of the fingertip
  Jacobian column along the contact's outward normal), all by the same fraction of the way,
  the smallest fraction (in tenths) at which every contacting fingertip has backed off at
  least ``open_distance`` along its normal, or all the way to the limits; coupled joints
  follow their leaders and closed linkages are solved again. The fingers the grasp does not
  use keep their posture.
* **Approach**: the palm, fingers at the pre-grasp, moves along its approach axis (the palm
  frame's z, towards the object) from ``standoff`` back to the grasp pose in steps of at most
  ``step``. Every sample must be collision-free: no hand geometry inside the object's convex
  pieces, the table or an obstacle (signed distance >= ``-tolerance``).
* **Closing**: the joints move from the pre-grasp to the grasp posture in ``closing_steps``
  equal steps; every link except the contacting fingertips must stay out of the object and
  the scene, the fingertips out of the scene and within ``tolerance`` of the object (they
  touch at the end).

A grasp for which any of these fails has no way in: :func:`plan_approach` says where.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InvalidParameterError
from .hands import HandDescription
from .plant import HandObjectPlant


@dataclass(frozen=True)
class ApproachParameters:
    """Knobs of the pre-grasp and approach (module docstring) **[ours]**.

    Attributes:
        standoff: distance (m) of the approach's first pose from the grasp pose, along the
            palm's approach axis.
        step: largest distance (m) between approach samples.
        open_distance: how far (m) each contacting fingertip backs off along its contact
            normal in the pre-grasp (less when the joint limits stop it).
        closing_steps: samples of the closing motion.
        tolerance: penetration (m) tolerated at a sample (the IK's own contact tolerance).
    """

    standoff: float = 0.10
    step: float = 0.005
    open_distance: float = 0.02
    closing_steps: int = 10
    tolerance: float = 0.001

    def __post_init__(self) -> None:
        for name in ("standoff", "step", "open_distance", "tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidParameterError(f"ApproachParameters.{name} must be > 0, got {value!r}")
        if not isinstance(self.closing_steps, int) or self.closing_steps < 1:
            raise InvalidParameterError("ApproachParameters.closing_steps must be an int >= 1")


@dataclass(frozen=True)
class Approach:
    """The way in to one grasp (:func:`plan_approach`).

    Attributes:
        pregrasp_joint_positions: (nj,) the open posture, ``hand.joint_names`` order.
        waypoints: (K, 4, 4) root poses X_W_root (object frame) from the stand-off to the
            grasp pose (the last one), fingers at the pre-grasp.
        closing: (M, nj) joint positions from the pre-grasp to the grasp posture.
        opened: (n,) how far each contacting fingertip backed off in the pre-grasp (m).
        clearance: the smallest signed distance of the hand from the object and the scene
            along the approach (m).
        reason: "" when the approach is collision-free, else what blocked it.
    """

    pregrasp_joint_positions: np.ndarray
    waypoints: np.ndarray
    closing: np.ndarray
    opened: np.ndarray
    clearance: float
    reason: str

    @property
    def ok(self) -> bool:
        return not self.reason


def plan_approach(
    system: HandObjectPlant,
    joint_positions: np.ndarray,
    X_W_root: np.ndarray,
    X_W_palm: np.ndarray,
    fingers: tuple[str, ...],
    contact_points: np.ndarray,
    contact_normals: np.ndarray,
    params: ApproachParameters | None = None,
    context: tuple[Any, Any] | None = None,
) -> Approach:
    """The pre-grasp, approach and closing of one grasp (module docstring), checked with
    SceneGraph signed distances on ``system`` (a planning plant: the object welded at the
    origin, the scene in it).

    ``context``: a (diagram context, plant context) pair of ``system`` to reuse from grasp to
    grasp (a new one costs about as much as the whole check of an easy grasp); its positions
    are reset to the plant's defaults first, so the answer is the one a new context gives.
    """
    p = params or ApproachParameters()
    clearance = _Clearance.of(system, fingers, context, p.step)
    plant_context, deepest = clearance.plant_context, clearance.deepest
    q_grasp = np.asarray(joint_positions, float)
    X_W_root = np.asarray(X_W_root, float)
    normals = np.asarray(contact_normals, float)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)

    pregrasp, opened = _open_fingers(
        system, q_grasp, X_W_root, fingers, contact_points, normals, p, plant_context
    )
    axis = np.asarray(X_W_palm, float)[:3, 2]
    count = max(1, math.ceil(p.standoff / p.step))
    waypoints = []
    for k in range(count + 1):
        X = X_W_root.copy()
        X[:3, 3] -= axis * p.standoff * (1.0 - k / count)
        waypoints.append(X)
    waypoints = np.array(waypoints)
    closing = np.array(
        [
            pregrasp + (q_grasp - pregrasp) * (k / p.closing_steps)
            for k in range(1, p.closing_steps + 1)
        ]
    )
    clearance, reason = math.inf, ""
    for k, X in enumerate(waypoints):
        distance, what = deepest(pregrasp, X, tips_may_touch=False)
        clearance = min(clearance, distance)
        if distance < -p.tolerance:
            reason = (
                f"the approach is blocked {1000 * p.standoff * (1 - k / count):.0f} mm "
                f"before the grasp: {what} overlap by {-1000 * distance:.1f} mm"
            )
            break
    if not reason:
        reason = _closing_reason(deepest, closing, X_W_root, p)
    return Approach(pregrasp, waypoints, closing, opened, float(clearance), reason)


def closing_blocked(
    system: HandObjectPlant,
    pregrasp: np.ndarray,
    joint_positions: np.ndarray,
    X_W_root: np.ndarray,
    fingers: tuple[str, ...],
    params: ApproachParameters | None = None,
    context: tuple[Any, Any] | None = None,
) -> str:
    """Why the hand cannot close from ``pregrasp`` to the grasp posture ``joint_positions``
    at the root pose ``X_W_root`` (object frame of ``system``), or "": the pre-grasp itself
    must keep every hand geometry, the contacting fingertips included, out of the object and
    the scene, and the closing (the approach's check, module docstring) every link but the
    contacting fingertips. For a pre-grasp made elsewhere (the IK's of
    :func:`drake_grasp.ik.closing_postures`), checked as the approach's is."""
    p = params or ApproachParameters()
    clearance = _Clearance.of(system, fingers, context, p.step)
    pregrasp = np.asarray(pregrasp, float)
    X_W_root = np.asarray(X_W_root, float)
    distance, what = clearance.deepest(pregrasp, X_W_root, tips_may_touch=False)
    if distance < -p.tolerance:
        return f"the pre-grasp collides: {what} overlap by {-1000 * distance:.1f} mm"
    q_grasp = np.asarray(joint_positions, float)
    closing = np.array(
        [
            pregrasp + (q_grasp - pregrasp) * (k / p.closing_steps)
            for k in range(1, p.closing_steps + 1)
        ]
    )
    return _closing_reason(clearance.deepest, closing, X_W_root, p)


def _closing_reason(
    deepest: Any, closing: np.ndarray, X_W_root: np.ndarray, p: ApproachParameters
) -> str:
    """The closing check (module docstring): the first sample of ``closing`` (the last, the
    grasp, is checked by the IK) where a link other than a contacting fingertip overlaps the
    object or the scene, as a reason, or ""."""
    for k, q in enumerate(closing[:-1], start=1):
        distance, what = deepest(q, X_W_root, tips_may_touch=True)
        if distance < -p.tolerance:
            return (
                f"the fingers collide while closing ({k}/{p.closing_steps} of the "
                f"way): {what} overlap by {-1000 * distance:.1f} mm"
            )
    return ""


class _Clearance:
    """Signed distances of the hand of ``system`` from the object's convex pieces and the
    scene, by SceneGraph queries within ``horizon`` (m)."""

    def __init__(
        self,
        system: HandObjectPlant,
        fingers: tuple[str, ...],
        plant_context: Any,
        sg_context: Any,
        query_port: Any,
        horizon: float,
    ) -> None:
        self.system, self.plant_context = system, plant_context
        self.sg_context, self.query_port, self.horizon = sg_context, query_port, horizon
        self.blockers = set(system.piece_geometries) | set(system.scene_geometries)
        self.scene_ids = set(system.scene_geometries)
        self.tips = {g for f in fingers for g in system.fingertip_geometries[f]}
        self.names: dict[Any, str] = {}
        self.inspector = system.scene_graph.model_inspector()

    @classmethod
    def of(
        cls,
        system: HandObjectPlant,
        fingers: tuple[str, ...],
        context: tuple[Any, Any] | None,
        horizon: float,
    ) -> _Clearance:
        """The checker on ``context`` (a (diagram, plant) context pair of ``system``, its
        positions reset to the plant's defaults so the answer is a new context's), or on a
        new context when None."""
        if context is None:
            context, plant_context = system.create_context()
        else:
            context, plant_context = context
            system.plant.SetPositions(plant_context, system.plant.GetDefaultPositions())
        return cls(
            system,
            fingers,
            plant_context,
            system.scene_graph.GetMyContextFromRoot(context),
            system.scene_graph.get_query_output_port(),
            horizon,
        )

    def name_of(self, geometry: object) -> str:
        if geometry not in self.names:
            frame = self.inspector.GetFrameId(geometry)
            body = self.system.plant.GetBodyFromFrameId(frame)
            self.names[geometry] = (
                body.name() if body is not None else self.inspector.GetName(geometry)
            )
        return self.names[geometry]

    def deepest(self, q: np.ndarray, X: np.ndarray, tips_may_touch: bool) -> tuple[float, str]:
        """The smallest signed distance of the hand from the object and the scene, and what
        it is (tips against the object are allowed ``tolerance`` when they may touch)."""
        self.system.set_hand_posture(self.plant_context, q, X)
        query = self.query_port.Eval(self.sg_context)
        worst, what = math.inf, ""
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(self.horizon):
            ids = {pair.id_A, pair.id_B}
            other = ids & self.blockers
            if not other or len(other) == 2:
                continue
            (hand_geometry,) = ids - self.blockers
            if hand_geometry in self.tips and tips_may_touch and not (other & self.scene_ids):
                continue  # a contacting fingertip touches the object by design
            if pair.distance < worst:
                (blocker,) = other
                worst = float(pair.distance)
                what = (
                    f"{self.name_of(hand_geometry)} and "
                    f"{'the table or an obstacle' if blocker in self.scene_ids else 'the object'}"
                )
        return worst, what


def _open_fingers(
    system: HandObjectPlant,
    q_grasp: np.ndarray,
    X_W_root: np.ndarray,
    fingers: tuple[str, ...],
    points: np.ndarray,
    normals: np.ndarray,
    p: ApproachParameters,
    plant_context: object,
) -> tuple[np.ndarray, np.ndarray]:
    """The pre-grasp joints and how far each contacting fingertip backed off (module
    docstring)."""
    from pydrake.multibody.tree import JacobianWrtVariable

    hand: HandDescription = system.hand
    plant = system.plant
    instance = system.hand_instance
    B, b = hand.coupling_matrix()
    independent = np.flatnonzero(hand.independent_joints)
    q_ind = q_grasp[independent]
    system.set_hand_posture(plant_context, q_grasp, X_W_root)
    world = plant.world_frame()
    velocity = np.array(
        [plant.GetJointByName(n, instance).velocity_start() for n in hand.joint_names]
    )
    lower, upper = hand.joint_lower[independent], hand.joint_upper[independent]
    target = q_ind.copy()
    tips = []
    for name, point, normal in zip(fingers, points, normals, strict=True):
        finger = hand.finger(name)
        body = plant.GetBodyByName(finger.tip_body, instance)
        X_WT = plant.EvalBodyPoseInWorld(plant_context, body)
        p_T = X_WT.inverse().multiply(point)
        J = plant.CalcJacobianTranslationalVelocity(
            plant_context, JacobianWrtVariable.kV, body.body_frame(), p_T, world, world
        )
        J_ind = J[:, velocity] @ B
        chain = {hand.joint_names.index(j) for j in finger.joint_names}
        for k, joint in enumerate(independent):
            if joint not in chain:
                continue
            outward = float(normal @ J_ind[:, k])
            if abs(outward) > 1e-9:
                target[k] = upper[k] if outward > 0 else lower[k]
        tips.append((body, p_T, point, normal))

    def backed_off(q_ind_now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = _solve_linkages(system, B @ q_ind_now + b, X_W_root, plant_context)
        system.set_hand_posture(plant_context, q, X_W_root)
        return q, np.array(
            [
                float(
                    (plant.EvalBodyPoseInWorld(plant_context, body).multiply(p_T) - point) @ normal
                )
                for body, p_T, point, normal in tips
            ]
        )

    q, opened = backed_off(target)
    for fraction in np.linspace(0.1, 1.0, 10):
        q_try, opened_try = backed_off(q_ind + fraction * (target - q_ind))
        if np.all(opened_try >= p.open_distance):
            q, opened = q_try, opened_try
            break
    return q, opened


def _solve_linkages(
    system: HandObjectPlant, q: np.ndarray, X_W_root: np.ndarray, plant_context: object
) -> np.ndarray:
    """``q`` with a closed linkage's passive joints solved again (unchanged without one)."""
    hand = system.hand
    if not hand.model_facts.closures:
        return q
    from .hands.linkages import LinkageSolver, passive_linkage_joints

    plant = system.plant
    passive = passive_linkage_joints(plant, system.hand_instance, hand)
    system.set_hand_posture(plant_context, q, X_W_root)
    solver = LinkageSolver(
        plant, plant_context, system.hand_instance, hand.model_facts.closures, passive
    )
    if not solver.active:
        return q
    full = solver.solve(plant.GetPositions(plant_context).copy())
    return full[system.hand_position_indices]


__all__ = ["Approach", "ApproachParameters", "plan_approach"]
