"""Physics verification of refined grasps in a Drake simulation (METHOD part B: "squeeze, then
disturb; did the object stay?").

What is simulated (every choice below is **[ours]**; METHOD B only names the test):

* **Plant**: :func:`drake_grasp.plant.build_plant` with ``object_free=True``: a discrete
  MultibodyPlant (time step ``VerificationParameters.time_step``, Drake's default SAP solver with
  the lagged contact approximation that PD-controlled actuators need), the object a free body
  with the object's mass, CoG (a user's override included) and rotational inertia, its collision
  geometry the object's convex pieces, Coulomb friction ``friction`` on every hand and object
  geometry.
* **Contact model** (``contact``), where each works: **"auto"** (the default) simulates
  two-finger grasps with hydroelastic fingertips and every other grasp with point contact.
  **Point contact**: no hand or object geometry carries hydroelastic properties, so every
  pair falls back to point contact (penalty stiffness from Drake's default penetration
  allowance, SAP's dissipation). **Hydroelastic fingertips**: the fingertip bodies get
  compliant hydroelastic properties (modulus ``tip_hydroelastic_modulus``, 1 MPa, about a
  rubber pad; Hunt-Crossley dissipation 5 s/m) and the object's convex pieces rigid ones, so
  each fingertip touches through a pressure patch that also resists torsion about the normal
  (the soft-finger model the planner's force closure and wrench program assume); every other
  pair (phalanges, palm) stays point contact. Measured on the benchmark
  (``benchmarks/results``): two-finger pinches need the patch's torsion, they spin about
  their axis with point contacts (n = 2, five hands, three objects: 19/22 pass hydroelastic,
  4/22 point); multi-finger grasps do better with point contacts (4-5-finger hands on the 20
  YCB objects: 121/132 point, 50/86 hydroelastic over the first 56 plans: objects creep and
  turn under the sustained push, which we do not understand yet). :func:`contact_model_in_use`
  reports what Drake actually produced and the tests check it. A compliant tip's penetration
  is its deformation (1-3 mm at a few newtons).
* **The hand**: its root body at the planned pose, **welded** by locking its floating-base
  joint (``Joint.Lock``; SAP removes locked degrees of freedom, so the palm does not move at
  all, as if bolted to a rigid arm). The hand joints are driven by the model's actuators under
  Drake's implicit PD control (the model's gains, or the plant module's default rule
  Kp = effort / angle with ``gain_angle`` = 0.1 rad instead of its 0.35), torques clamped to
  the effort limits.
* **Squeeze**: the contacting fingers are commanded past their contacts by joint offsets
  dq = Kp^-1 J^T f_sq (the joint-space spring then presses each fingertip on the surface with
  f_sq when it is blocked there). The squeeze forces f_sq are **balanced**: zero net force and
  torque on the object (:func:`drake_grasp.wrench.balanced_squeeze`, an SOCP; a
  thumb opposing three fingers presses three times as hard as each), so the squeeze alone does
  not push the object; their mean normal force is F_sq = ``squeeze_force`` or, by default,
  ``squeeze_safety * (k + 1) m g / (design_friction * n)``: enough for friction
  ``design_friction`` to carry gravity plus the disturbance (it does not depend on the
  simulated friction, so a slippery simulation is a real test). One scale factor then brings
  the whole set up until every fingertip is commanded at least ``min_squeeze_travel`` past its
  contact (a light object's force would otherwise be lost in the IK's contact tolerance), then
  down within ``squeeze_effort_fraction`` of every joint's effort limit and within
  ``max_squeeze_travel`` of commanded fingertip travel ("a little past contact"); the result
  records which limit capped it (``squeeze_limit``) and a failure's reason says so. The hand's
  own weight is cancelled by feed-forward torques (``gravity_compensation``); optionally
  (``feedforward``) the grasp's optimized contact forces for gravity are added as well.
  Fingers the grasp does not use hold their posture.
* **Protocol**: settle for ``settle_time`` from the planned posture (gravity on, no
  disturbance); then, from that same settled state (a cloned context), for each direction
  d in +x, -x, +y, -y, +z, -z, apply an external force ``F d`` at the object's CoG, ramped
  linearly over ``ramp_time`` and held until ``disturb_time``, with F = k m g
  (``force_factor`` = k, 1 by default). A direction passes when the object's CoG moved less
  than ``max_translation`` and the object turned less than ``max_rotation_deg`` from the
  settled pose, both measured as maxima over the recorded samples. The grasp passes when the
  settling itself stayed within the thresholds (from the planned pose) and every direction
  passes.
* **DexGraspBench-like mode** (:meth:`VerificationParameters.dexgraspbench`): the issue's
  description of that benchmark's protocol: a force of 10 x mass (N per kg, about 1 g), a
  10 cm translation threshold; we also turn gravity off and do not bound the rotation, which is
  our reading of it, not a verified reproduction.
* **Reports**: per direction pass/fail, translation, rotation, the fingers that lost contact
  with the object (in contact when the disturbance started, not at the end; with the time the
  contact was lost for good), the penetration at the start of the disturbance and the largest
  during it, a one-line reason ("slipped along -z: moved 31 mm; index and ring lost contact
  after 0.21 s"). Deterministic (no randomness; Drake's simulator is deterministic); a wall-clock
  cap per grasp (``wall_time_limit``: remaining directions fail with the reason "time cap");
  :class:`SimulationDivergedError` when the state becomes non-finite, the object exceeds
  ``max_speed``, or Drake's solver fails.

Recorded trajectories (:class:`Trajectory`, for an animated Meshcat view): sampled at
``record_rate`` Hz (50 by default) from the start of each phase; ``times`` (T,) seconds from the
phase's start; ``object_pose`` (T, 7) the object's mesh frame in the world as quaternion
w, x, y, z then position x, y, z (the world is the planned object frame: the object starts at
the identity); ``hand_joints`` (T, nj) the hand's joints in ``joint_names`` order (the root is
fixed at ``VerificationResult.X_W_root``); ``contacts`` (T, n) whether each grasp finger
touches the object.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ._json import jsonable
from .errors import DrakeGraspError, InvalidParameterError
from .hands import HandDescription, load_hand
from .objects import GraspObject, load_object
from .plant import HandObjectPlant, build_plant
from .wrench import balanced_squeeze, squeeze_force_needed

VERIFICATION_FORMAT = "drake_grasp.Verification/1"
DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0), "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0),
}
GRAVITY = 9.81


class SimulationDivergedError(DrakeGraspError, RuntimeError):
    """The verification simulation blew up (non-finite state, runaway speed, solver failure)."""


@dataclass(frozen=True)
class VerificationParameters:
    """Knobs of the physics verification (module docstring) **[ours]**.

    Attributes:
        time_step: discrete plant step (s).
        friction: Coulomb friction of every contact in the simulation; None: the planner's
            friction stored in the plan (0.5 when unknown).
        force_factor: k, the disturbance is k m g (``force_mode="weight"``) or k m newtons
            (``force_mode="mass"``, the DexGraspBench-like mode with k = 10).
        force_mode: "weight" or "mass".
        directions: the disturbance directions (keys of :data:`DIRECTIONS`).
        max_translation: pass threshold on the CoG displacement (m).
        max_rotation_deg: pass threshold on the rotation (degrees; inf: not tested).
        settle_time: seconds of settling before the disturbances.
        ramp_time: the disturbance ramps from 0 to full over this time (s).
        disturb_time: seconds of each disturbance run (ramp included).
        squeeze_force: per-finger squeeze normal force F_sq (N); None: automatic.
        squeeze_safety, design_friction: the automatic F_sq = safety (k + 1) m g /
            (design_friction n).
        max_squeeze_travel: largest commanded fingertip travel past the contact (m).
        min_squeeze_travel: the squeeze is scaled up (in balance, within the caps) until every
            fingertip is commanded at least this far past its contact (m): a light object's
            squeeze would otherwise stay within the IK's contact tolerance.
        squeeze_effort_fraction: the squeeze uses at most this fraction of any joint's effort
            limit (the rest is left to the PD controller to resist the disturbance).
        feedforward: add the grasp's optimized gravity forces as feed-forward torques.
        gravity_compensation: feed-forward torques that cancel gravity on the hand's own links
            (as a real hand controller does).
        gravity: gravity on (the DexGraspBench-like mode turns it off).
        record_rate: trajectory samples per second.
        wall_time_limit: seconds of wall time per grasp (None: no cap).
        max_speed: object speed (m/s) above which the simulation counts as diverged.
        gain_angle: PD gain of the joints' servos: full effort at this joint error (rad),
            i.e. Kp = effort limit / gain_angle, Kd = 0.01 Kp (prismatic joints: full effort at
            ``gain_angle / 10`` m); see ``controller_gains``.
        controller_gains: "effort" (the default): every hand actuator gets the gain rule
            above, whatever the model says; "model": the model's own servo gains where it gives
            them (the rule only for the others). Why "effort": the position gains in a
            simulation model are a tuning of that simulator (MuJoCo Menagerie's Allegro has
            kp = 1, its LEAP kp = 3, the Shadow hand 0.5-2), chosen for stability at its time
            step, not a property of the hand; on hardware the user's controller sets them.
            What the hand physically can do is press up to its joints' effort limits, and that
            is what the planner checks (``PlannerConfig.max_torque_ratio``, the squeeze
            included: a grasp whose squeeze needs more than the effort limits is rejected
            there, with the joint named) and what this test lets the fingers do. With "model"
            gains a soft servo may not reach the squeeze within ``max_squeeze_travel``; the
            result then says that the travel capped the squeeze (the planner does not model
            the servo gains).
        squeeze_covers_design_loads: the squeeze's mean normal force is at least the mean of
            the planner's per-finger largest normal forces over its design loads
            (``RefinedGrasp.finger_max_normal_force``), when the grasp has them. A fingertip
            grasp held by a position-controlled hand carries a load through its preload: a
            squeeze smaller than the normal forces the contact-force program found necessary
            cannot hold those loads (a two-finger pinch that must resist a torque about its
            axis needs several times the friction formula's force).
        contact: "point" (every pair), "hydroelastic" (compliant hydroelastic fingertip
            bodies, modulus ``tip_hydroelastic_modulus`` Pa, against rigid hydroelastic convex
            pieces: pressure patches that resist torsion; every other pair stays point
            contact), or "auto": hydroelastic for two-finger grasps, point contact otherwise,
            where each measured better (module docstring).
    """

    time_step: float = 0.002
    friction: float | None = None
    force_factor: float = 1.0
    force_mode: str = "weight"
    directions: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")
    max_translation: float = 0.02
    max_rotation_deg: float = 15.0
    settle_time: float = 0.3
    ramp_time: float = 0.05
    disturb_time: float = 0.5
    squeeze_force: float | None = None
    squeeze_safety: float = 3.0
    design_friction: float = 0.5
    max_squeeze_travel: float = 0.02
    min_squeeze_travel: float = 0.001
    squeeze_effort_fraction: float = 0.9
    feedforward: bool = False
    gravity_compensation: bool = True
    gravity: bool = True
    record_rate: float = 50.0
    wall_time_limit: float | None = 120.0
    max_speed: float = 50.0
    gain_angle: float = 0.1
    controller_gains: str = "effort"
    squeeze_covers_design_loads: bool = True
    contact: str = "auto"
    tip_hydroelastic_modulus: float = 1.0e6

    def __post_init__(self) -> None:
        positive = ("time_step", "force_factor", "max_translation", "max_rotation_deg",
                    "settle_time", "disturb_time", "squeeze_safety", "design_friction",
                    "max_squeeze_travel", "min_squeeze_travel", "squeeze_effort_fraction",
                    "record_rate",
                    "max_speed", "gain_angle")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0 and not math.isnan(value)):
                raise InvalidParameterError(
                    f"VerificationParameters.{name} must be > 0, got {value!r}")
        if not 0 <= self.ramp_time <= self.disturb_time:
            raise InvalidParameterError("VerificationParameters.ramp_time must be in "
                                        "[0, disturb_time]")
        if self.controller_gains not in ("effort", "model"):
            raise InvalidParameterError("VerificationParameters.controller_gains must be "
                                        f"'effort' or 'model', got {self.controller_gains!r}")
        if self.contact not in ("auto", "point", "hydroelastic"):
            raise InvalidParameterError("VerificationParameters.contact must be 'auto', "
                                        f"'point' or 'hydroelastic', got {self.contact!r}")
        if self.force_mode not in ("weight", "mass"):
            raise InvalidParameterError("VerificationParameters.force_mode must be 'weight' or "
                                        f"'mass', got {self.force_mode!r}")
        bad = [d for d in self.directions if d not in DIRECTIONS]
        if bad or not self.directions:
            raise InvalidParameterError(f"unknown disturbance directions {bad}; use "
                                        f"{list(DIRECTIONS)}")
        if self.friction is not None and not (math.isfinite(self.friction)
                                              and self.friction >= 0):
            raise InvalidParameterError("VerificationParameters.friction must be >= 0")
        if self.squeeze_force is not None and not self.squeeze_force >= 0:
            raise InvalidParameterError("VerificationParameters.squeeze_force must be >= 0")
        if self.wall_time_limit is not None and not self.wall_time_limit > 0:
            raise InvalidParameterError("VerificationParameters.wall_time_limit must be > 0")

    @classmethod
    def dexgraspbench(cls, **changes: Any) -> VerificationParameters:
        """The DexGraspBench-like mode: 10 x mass newtons, 10 cm, no gravity, rotation not
        bounded (module docstring)."""
        base = dict(force_factor=10.0, force_mode="mass", max_translation=0.10,
                    max_rotation_deg=math.inf, gravity=False)
        base.update(changes)
        return cls(**base)

    def force_magnitude(self, mass: float) -> float:
        """The disturbance force (N) for an object of ``mass`` kg."""
        return self.force_factor * mass * (GRAVITY if self.force_mode == "weight" else 1.0)

    def to_dict(self) -> dict:
        data = asdict(self)
        data["directions"] = list(self.directions)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> VerificationParameters:
        data = dict(data)
        data["directions"] = tuple(data.get("directions", cls.directions))
        return cls(**data)


@dataclass(frozen=True)
class Trajectory:
    """A recorded phase (module docstring): ``times`` (T,), ``object_pose`` (T, 7: w, x, y, z,
    px, py, pz), ``hand_joints`` (T, nj), ``contacts`` (T, n) booleans per grasp finger."""

    times: np.ndarray
    object_pose: np.ndarray
    hand_joints: np.ndarray
    contacts: np.ndarray

    def to_dict(self) -> dict:
        return {"times": self.times.tolist(), "object_pose": self.object_pose.tolist(),
                "hand_joints": self.hand_joints.tolist(),
                "contacts": self.contacts.astype(bool).tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> Trajectory:
        times = np.asarray(data["times"], float)
        return cls(times=times,
                   object_pose=np.asarray(data["object_pose"], float).reshape(len(times), 7),
                   hand_joints=np.asarray(data["hand_joints"], float).reshape(len(times), -1),
                   contacts=np.asarray(data["contacts"], bool).reshape(len(times), -1))


@dataclass(frozen=True)
class DirectionResult:
    """The outcome of one disturbance direction.

    Attributes:
        direction: "+x", ..., "-z" (or "settle" for the settling phase).
        force: (3,) the applied force at full strength (N, world frame).
        passed: translation and rotation within the thresholds.
        translation: largest CoG displacement from the phase's start (m).
        rotation_deg: largest rotation from the phase's start (degrees).
        final_translation: CoG displacement at the end (m).
        lost_contact: grasp fingers in contact at the start and not at the end.
        lost_contact_times: for each, seconds after the phase's start when it lost contact for
            good.
        no_contact: grasp fingers not touching the object at the start of the phase.
        initial_penetration: deepest hand-object penetration at the phase's start (m).
        max_penetration: deepest penetration during the phase (m).
        reason: one line, "" when passed.
        trajectory: the recorded :class:`Trajectory`.
    """

    direction: str
    force: np.ndarray
    passed: bool
    translation: float
    rotation_deg: float
    final_translation: float
    lost_contact: tuple[str, ...]
    lost_contact_times: tuple[float, ...]
    no_contact: tuple[str, ...]
    initial_penetration: float
    max_penetration: float
    reason: str
    trajectory: Trajectory

    # The viewer's duck-typed trajectory interface (drake_grasp.viewer).
    @property
    def times(self) -> np.ndarray:
        """``trajectory.times``."""
        return self.trajectory.times

    @property
    def object_poses(self) -> np.ndarray:
        """``trajectory.object_pose``: (T, 7) quaternion w, x, y, z then position."""
        return self.trajectory.object_pose

    @property
    def hand_q(self) -> np.ndarray:
        """``trajectory.hand_joints`` (the root stays at the planned pose)."""
        return self.trajectory.hand_joints

    def to_dict(self) -> dict:
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data["force"] = self.force.tolist()
        data["lost_contact"] = list(self.lost_contact)
        data["lost_contact_times"] = list(self.lost_contact_times)
        data["no_contact"] = list(self.no_contact)
        data["trajectory"] = self.trajectory.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> DirectionResult:
        data = dict(data)
        data["force"] = np.asarray(data["force"], float)
        for name in ("lost_contact", "lost_contact_times", "no_contact"):
            data[name] = tuple(data[name])
        data["trajectory"] = Trajectory.from_dict(data["trajectory"])
        return cls(**data)


@dataclass(frozen=True)
class VerificationResult:
    """The physics verification of one grasp.

    Attributes:
        passed: the settling and every direction passed.
        reason: one line: "" when passed, else the settling's or the first failing direction's
            reason with the count of failed directions.
        settle: the settling phase (its translation and rotation from the planned pose).
        directions: one :class:`DirectionResult` per disturbance direction.
        fingers, joint_names: the grasp's fingers, the hand joints of ``hand_joints``.
        X_W_root: 4x4 fixed pose of the hand's root (the world is the planned object frame).
        initial_penetration: deepest hand-object penetration of the planned posture (m).
        max_penetration: deepest penetration in any phase (m).
        squeeze_force: F_sq used (N, mean normal force of the balanced squeeze);
            force_magnitude: the disturbance (N).
        squeeze_forces: (n, 3) the balanced squeeze forces commanded on the fingertips (N,
            what each fingertip applies to the object; zero net force and torque).
        squeeze_limit: "" when the squeeze got the force it asked for, else what capped it:
            "effort" (the joints' effort limits) or "travel" (``max_squeeze_travel`` with the
            hand's PD gains).
        friction: simulated friction; contact_model: "point" or "hydroelastic" as Drake
            reported it ("none" when nothing touched).
        grasp_rank: the grasp's rank in its plan (-1 when unknown).
        timed_out: the wall-time cap stopped it.
        seconds, cpu_seconds: wall and CPU time of the verification.
        params: the :class:`VerificationParameters` as a dictionary.
    """

    passed: bool
    reason: str
    settle: DirectionResult
    directions: tuple[DirectionResult, ...]
    fingers: tuple[str, ...]
    joint_names: tuple[str, ...]
    X_W_root: np.ndarray
    initial_penetration: float
    max_penetration: float
    squeeze_force: float
    force_magnitude: float
    squeeze_forces: np.ndarray
    squeeze_limit: str
    friction: float
    contact_model: str
    grasp_rank: int
    timed_out: bool
    seconds: float
    cpu_seconds: float
    params: dict = field(default_factory=dict)

    @property
    def passed_directions(self) -> int:
        return sum(d.passed for d in self.directions)

    def summary(self) -> str:
        """A few lines: verdict and one per direction."""
        limited = f" ({self.squeeze_limit}-limited)" if self.squeeze_limit else ""
        head = (f"grasp #{self.grasp_rank}: {'PASS' if self.passed else 'FAIL'} "
                f"({self.passed_directions}/{len(self.directions)} directions; settle "
                f"{1000 * self.settle.translation:.1f} mm, {self.settle.rotation_deg:.1f} deg; "
                f"penetration {1000 * self.initial_penetration:.2f} mm; squeeze "
                f"{self.squeeze_force:.2f} N{limited}; force {self.force_magnitude:.2f} N)")
        lines = [head + (f": {self.reason}" if self.reason else "")]
        for d in self.directions:
            lost = f", lost {','.join(d.lost_contact)}" if d.lost_contact else ""
            lines.append(f"  {d.direction}: {'pass' if d.passed else 'FAIL'} "
                         f"{1000 * d.translation:6.1f} mm {d.rotation_deg:5.1f} deg{lost}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data["format"] = VERIFICATION_FORMAT
        data["settle"] = self.settle.to_dict()
        data["directions"] = [d.to_dict() for d in self.directions]
        data["fingers"] = list(self.fingers)
        data["joint_names"] = list(self.joint_names)
        data["X_W_root"] = self.X_W_root.tolist()
        data["squeeze_forces"] = self.squeeze_forces.tolist()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> VerificationResult:
        data = dict(data)
        data.pop("format", None)
        data.setdefault("squeeze_limit", "")
        data["squeeze_forces"] = np.asarray(data.get("squeeze_forces", np.zeros((0, 3))),
                                            float).reshape(-1, 3)
        data["settle"] = DirectionResult.from_dict(data["settle"])
        data["directions"] = tuple(DirectionResult.from_dict(d) for d in data["directions"])
        data["fingers"] = tuple(data["fingers"])
        data["joint_names"] = tuple(data["joint_names"])
        data["X_W_root"] = np.asarray(data["X_W_root"], float)
        return cls(**data)


# ------------------------------------------------------------------------------------------
# The simulation.

_SYSTEMS: dict[tuple, HandObjectPlant] = {}


def contact_for(params: VerificationParameters, n_fingers: int) -> str:
    """The contact model a grasp with ``n_fingers`` is simulated with: ``params.contact``, or
    for "auto", "hydroelastic" when n = 2 and "point" otherwise (module docstring)."""
    if params.contact != "auto":
        return params.contact
    return "hydroelastic" if n_fingers == 2 else "point"


def _system(hand: HandDescription, obj: GraspObject, params: VerificationParameters,
            friction: float, contact: str) -> HandObjectPlant:
    key = (str(hand.model_path), hand.cache_key, obj.mesh_hash, obj.com.tobytes(),
           float(obj.mass), obj.inertia.tobytes(), friction, params.time_step, params.gravity,
           params.gain_angle, params.controller_gains, contact,
           params.tip_hydroelastic_modulus)
    if key not in _SYSTEMS:
        if len(_SYSTEMS) > 8:
            _SYSTEMS.pop(next(iter(_SYSTEMS)))
        system = build_plant(hand, obj, time_step=params.time_step, friction=friction,
                             object_free=True, gravity=params.gravity,
                             gain_angle=params.gain_angle,
                             override_gains=params.controller_gains == "effort",
                             hydroelastic_tips=contact == "hydroelastic",
                             tip_hydroelastic_modulus=params.tip_hydroelastic_modulus)
        missing = [system.plant.get_joint_actuator(i).name()
                   for i in system.plant.GetJointActuatorIndices(system.hand_instance)
                   if not system.plant.get_joint_actuator(i).has_controller()]
        if missing:
            raise InvalidParameterError(f"hand actuators without PD control: {missing}")
        _SYSTEMS[key] = system
    return _SYSTEMS[key]


class _Run:
    """One grasp's simulation state: the diagram context, ports and measurement helpers."""

    def __init__(self, system: HandObjectPlant, obj: GraspObject, grasp: Any,
                 params: VerificationParameters) -> None:
        from pydrake.multibody.tree import JacobianWrtVariable

        self.system, self.obj, self.params = system, obj, params
        plant = system.plant
        self.plant = plant
        hand = system.hand
        self.fingers = tuple(grasp.fingers)
        self.context, self.plant_context = system.create_context()
        self.system.set_hand_posture(self.plant_context, np.asarray(grasp.joint_positions, float),
                                     np.asarray(grasp.X_W_root, float))
        plant.SetFreeBodyPose(self.plant_context, system.object_body,
                              _rigid(np.eye(4)))
        joint = plant.GetJointByName(hand.floating_base_joint or "", system.hand_instance) \
            if hand.floating_base_joint else None
        if joint is None:
            raise InvalidParameterError("the hand has no floating base joint to hold it")
        joint.Lock(self.plant_context)

        # Finger bodies, for contact bookkeeping.
        by_name = {f.name: f for f in hand.fingers}
        self.finger_bodies = []
        for name in self.fingers:
            finger = by_name[name]
            self.finger_bodies.append({int(plant.GetBodyByName(b, system.hand_instance).index())
                                       for b in finger.chain_bodies})
        self.object_index = int(system.object_body.index())
        hand_bodies = {int(i) for i in plant.GetBodyIndices(system.hand_instance)}
        self.hand_bodies = hand_bodies

        # Actuators: desired-state order and gains.
        actuators = [plant.get_joint_actuator(i)
                     for i in plant.GetJointActuatorIndices(system.hand_instance)]
        self.actuator_q = np.array([a.joint().position_start() for a in actuators], int)
        self.actuator_v = np.array([a.joint().velocity_start() for a in actuators], int)
        self.kp = np.array([a.get_controller_gains().p if a.has_controller() else 0.0
                            for a in actuators])
        self.effort = np.array([a.effort_limit() for a in actuators])
        q0 = plant.GetPositions(self.plant_context).copy()
        self.q0 = q0
        q_desired = q0[self.actuator_q].copy()

        # Squeeze (module docstring): balanced internal forces, scaled to F_sq on average,
        # then down to the effort and travel limits (one scale for all, to keep the balance).
        n = len(self.fingers)
        if params.squeeze_force is not None:
            squeeze = float(params.squeeze_force)
        else:
            squeeze = squeeze_force_needed(
                obj.mass, max(n, 1), params.design_friction,
                push_factor=params.force_magnitude(obj.mass) / (obj.mass * GRAVITY),
                safety=params.squeeze_safety, g=GRAVITY, weight=params.gravity)
            planned = np.asarray(getattr(grasp, "finger_max_normal_force", ()), float)
            if params.squeeze_covers_design_loads and planned.size and np.isfinite(planned).all():
                squeeze = max(squeeze, float(planned.mean()))
        world = plant.world_frame()
        points = np.asarray(grasp.contact_points, float)
        normals = np.asarray(grasp.contact_normals, float)
        forces = np.asarray(getattr(grasp, "forces", np.zeros((n, 3))), float)
        # Fingertip Jacobians per actuator: a coupled joint (mimic, tendon) moves with its
        # leader, so the leader's column is J B (B: hand.coupling_matrix), and each finger only
        # through its own chain's joints.
        B, _ = hand.coupling_matrix()
        independent = [n for n, free in zip(hand.joint_names, hand.independent_joints,
                                            strict=True) if free]
        hand_v = np.array([plant.GetJointByName(j, system.hand_instance).velocity_start()
                           for j in hand.joint_names], int)
        column = {n: k for k, n in enumerate(independent)}
        actuator_columns = [column.get(a.joint().name()) for a in actuators]
        jacobians = []
        for name in self.fingers:
            finger = by_name[name]
            tip = plant.GetBodyByName(finger.tip_body, system.hand_instance)
            X_WT = plant.EvalBodyPoseInWorld(self.plant_context, tip)
            p_T = X_WT.inverse().multiply(points[len(jacobians)])
            J = plant.CalcJacobianTranslationalVelocity(
                self.plant_context, JacobianWrtVariable.kV, tip.body_frame(), p_T, world, world)
            chain = set(finger.joint_names)
            J_hand = J[:, hand_v] * np.array([n in chain for n in hand.joint_names])[None, :]
            J_independent = J_hand @ B
            jacobians.append(np.column_stack(
                [J_independent[:, c] if c is not None else np.zeros(3)
                 for c in actuator_columns]) if actuators else np.zeros((3, 0)))
        jacobians = np.array(jacobians).reshape(n, 3, len(actuators))
        if hand.model_facts.closures:
            jacobians = self._linkage_jacobians(hand, by_name, actuators, points, q0)
        f_squeeze = balanced_squeeze(points, normals, obj.com, squeeze, params.design_friction)
        if f_squeeze is None:  # the contacts cannot squeeze in balance: press along normals
            f_squeeze = -squeeze * normals / np.linalg.norm(normals, axis=1, keepdims=True)
        tau = np.einsum("ijq,ij->q", jacobians, f_squeeze)
        limited = self.effort > 0
        ratio = np.max(np.abs(tau[limited]) / self.effort[limited]) if limited.any() else 0.0
        dq = np.divide(tau, self.kp, out=np.zeros_like(tau), where=self.kp > 0)
        travels = np.array([float(np.linalg.norm(jacobians[i] @ dq)) for i in range(n)])
        # A light object asks for so little force that a stiff finger would be commanded a
        # fraction of a millimetre past its contact, less than the IK's contact tolerance:
        # press harder (in balance) until every finger travels at least min_squeeze_travel.
        scale, self.squeeze_limit = 1.0, ""
        if travels.min() > 0 and travels.min() < params.min_squeeze_travel:
            scale = params.min_squeeze_travel / travels.min()
        if ratio * scale > params.squeeze_effort_fraction:
            scale, self.squeeze_limit = params.squeeze_effort_fraction / ratio, "effort"
        travel = float(travels.max()) * scale
        if travel > params.max_squeeze_travel:
            scale *= params.max_squeeze_travel / travel
            self.squeeze_limit = "travel"
        self.squeeze_wanted = squeeze
        self.squeeze_forces = f_squeeze * scale
        self.squeeze = float(np.mean(-np.sum(self.squeeze_forces * normals, axis=1)))
        q_desired += dq * scale
        # The fingers close until they touch, then squeeze: where a finger's real collision
        # geometry starts short of the object (the planner's contact sphere is an
        # approximation of a mesh fingertip, within the IK's tolerance), its command also
        # covers that gap along the contact normal, so the squeeze is not spent on closing it.
        self.gaps = self._finger_gaps(by_name)
        for i, gap in enumerate(self.gaps):
            if gap > 0 and np.any(jacobians[i]):
                q_desired += np.linalg.lstsq(jacobians[i], -normals[i] * gap, rcond=None)[0]
        tau_ff = np.zeros(len(actuators))
        if params.feedforward:
            tau_ff += np.einsum("ijq,ij->q", jacobians, forces[:n])
        if params.gravity_compensation and params.gravity:
            tau_g = plant.CalcGravityGeneralizedForces(self.plant_context)
            tau_ff -= tau_g[self.actuator_v]
        lower = np.array([a.joint().position_lower_limits()[0] for a in actuators])
        upper = np.array([a.joint().position_upper_limits()[0] for a in actuators])
        q_desired = np.clip(q_desired, lower, upper)
        self.q_desired = q_desired
        plant.get_desired_state_input_port(system.hand_instance).FixValue(
            self.plant_context, np.concatenate([q_desired, np.zeros(len(actuators))]))
        plant.get_actuation_input_port(system.hand_instance).FixValue(self.plant_context, tau_ff)
        self._set_force(self.plant_context, np.zeros(3))
        self.hand_q_index = system.hand_position_indices
        self.initial_penetration = self.penetration(self.context)

    def _linkage_jacobians(self, hand: HandDescription, by_name: dict, actuators: list,
                           points: np.ndarray, q0: np.ndarray, eps: float = 1e-5
                           ) -> np.ndarray:
        """(n, 3, na): how each grasp finger's contact point moves per actuated joint when the
        hand has closed linkages (a four-bar gripper): each actuated joint is moved by
        ``eps``, its followers with it, the linkages' passive joints solved to keep the loop
        closures (:class:`~drake_grasp.hands.linkages.LinkageSolver`), by finite
        differences."""
        from drake_grasp.hands.linkages import LinkageSolver

        plant, instance = self.plant, self.system.hand_instance
        actuated = {a.joint().name() for a in actuators}
        followers = {c.follower for c in hand.couplings}
        passive = [j for j in hand.joint_names if j not in actuated and j not in followers]
        scratch = plant.CreateDefaultContext()
        solver = LinkageSolver(plant, scratch, instance, hand.model_facts.closures, passive)
        index = {j: plant.GetJointByName(j, instance).position_start() for j in hand.joint_names}
        hand_q = np.array([index[j] for j in hand.joint_names], int)
        B, b = hand.coupling_matrix()
        independent = hand.independent_joints
        tips = [plant.GetBodyByName(by_name[f].tip_body, instance) for f in self.fingers]
        plant.SetPositions(scratch, q0)
        p_T = [plant.EvalBodyPoseInWorld(scratch, tip).inverse().multiply(points[i])
               for i, tip in enumerate(tips)]

        def contact_points(q: np.ndarray) -> np.ndarray:
            plant.SetPositions(scratch, q)
            return np.array([plant.EvalBodyPoseInWorld(scratch, tip).multiply(p_T[i])
                             for i, tip in enumerate(tips)])

        base = contact_points(solver.solve(q0))
        J = np.zeros((len(self.fingers), 3, len(actuators)))
        for k, actuator in enumerate(actuators):
            q = q0.copy()
            q[index[actuator.joint().name()]] += eps
            q[hand_q] = B @ q[hand_q][independent] + b  # the followers with their leaders
            J[:, :, k] = (contact_points(solver.solve(q, guess=q0)) - base) / eps
        return J

    def _finger_gaps(self, by_name: dict) -> np.ndarray:
        """Per grasp finger, how far (m, >= 0) its tip body's real collision geometry starts
        short of the object beyond where the planner's contact sphere is: the part of the gap
        that the sphere model of a mesh or box fingertip hides. A finger that is really off
        the object (its sphere too) gets no help."""
        from scipy.spatial import ConvexHull

        sg_context = self.system.scene_graph.GetMyContextFromRoot(self.context)
        query = self.system.scene_graph.get_query_output_port().Eval(sg_context)
        # The object starts at the identity: its pieces' facet planes (outward unit normals)
        # give a point's distance outside each piece (exact off the faces, less at edges).
        self._piece_planes = [ConvexHull(np.asarray(v, float)).equations
                              for v in self.system.decomposition.pieces]
        gaps = []
        for name in self.fingers:
            finger = by_name[name]
            tip = self.plant.GetBodyByName(finger.tip_body, self.system.hand_instance)
            distances = []
            for g in self.plant.GetCollisionGeometriesForBody(tip):
                for piece in self.system.piece_geometries:
                    with contextlib.suppress(RuntimeError):  # a shape pair Drake cannot do
                        distances.append(
                            query.ComputeSignedDistancePairClosestPoints(g, piece).distance)
            center = self.plant.EvalBodyPoseInWorld(self.plant_context, tip).multiply(
                finger.sphere_center)
            sphere = [float(np.max(eq[:, :3] @ center + eq[:, 3])) for eq in self._piece_planes]
            if not distances or not sphere:
                gaps.append(0.0)
                continue
            sphere_gap = max(0.0, min(sphere) - finger.radius)
            gaps.append(max(0.0, min(distances) - sphere_gap))
        return np.array(gaps)

    # Inputs and measurements ------------------------------------------------------------

    def _set_force(self, plant_context: Any, force: np.ndarray) -> None:
        from pydrake.multibody.math import SpatialForce
        from pydrake.multibody.plant import ExternallyAppliedSpatialForce

        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self.system.object_body.index()
        applied.p_BoBq_B = np.asarray(self.obj.com, float)
        applied.F_Bq_W = SpatialForce(np.zeros(3), np.asarray(force, float))
        self.plant.get_applied_spatial_force_input_port().FixValue(plant_context, [applied])

    def object_pose(self, plant_context: Any) -> np.ndarray:
        X = self.plant.EvalBodyPoseInWorld(plant_context, self.system.object_body)
        quat = X.rotation().ToQuaternion()
        return np.array([quat.w(), quat.x(), quat.y(), quat.z(), *X.translation()])

    def contacts(self, plant_context: Any) -> tuple[np.ndarray, str]:
        """Per grasp finger, whether it touches the object; and the contact model seen."""
        results = self.plant.get_contact_results_output_port().Eval(plant_context)
        touching = np.zeros(len(self.fingers), bool)
        kinds = set()
        pairs = []
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pairs.append((int(info.bodyA_index()), int(info.bodyB_index())))
            kinds.add("point")
        if results.num_hydroelastic_contacts():
            inspector = self.system.scene_graph.model_inspector()
            for i in range(results.num_hydroelastic_contacts()):
                surface = results.hydroelastic_contact_info(i).contact_surface()
                a = self.plant.GetBodyFromFrameId(inspector.GetFrameId(surface.id_M()))
                b = self.plant.GetBodyFromFrameId(inspector.GetFrameId(surface.id_N()))
                pairs.append((int(a.index()), int(b.index())))
                kinds.add("hydroelastic")
        for a, b in pairs:
            other = b if a == self.object_index else a if b == self.object_index else None
            if other is None:
                continue
            for k, bodies in enumerate(self.finger_bodies):
                if other in bodies:
                    touching[k] = True
        return touching, "+".join(sorted(kinds)) if kinds else "none"

    def penetration(self, root_context: Any) -> float:
        """Deepest penetration between a hand geometry and an object piece (m), in the diagram
        context ``root_context``."""
        sg_context = self.system.scene_graph.GetMyContextFromRoot(root_context)
        query = self.system.scene_graph.get_query_output_port().Eval(sg_context)
        pieces = set(self.system.piece_geometries)
        depth = 0.0
        for pair in query.ComputePointPairPenetration():
            if (pair.id_A in pieces) != (pair.id_B in pieces):
                depth = max(depth, float(pair.depth))
        return depth

    # Phases -----------------------------------------------------------------------------

    def simulate(self, context: Any, duration: float, force: np.ndarray, label: str,
                 deadline: float | None) -> tuple[Trajectory, float, bool, set[str]]:
        """Advance ``context`` by ``duration`` s with the disturbance ``force`` ramped in over
        ``ramp_time`` (no ramp when zero); record samples. Returns the trajectory, the deepest
        penetration, whether the deadline stopped it, and the contact models seen."""
        from pydrake.systems.analysis import Simulator

        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        simulator = Simulator(self.system.diagram, context)
        simulator.Initialize()
        t0 = context.get_time()
        dt_record = 1.0 / self.params.record_rate
        ramp = self.params.ramp_time if np.any(force) else 0.0
        times, poses, joints, touch = [], [], [], []
        max_depth = 0.0
        kinds: set[str] = set()
        stopped = False

        def record() -> None:
            nonlocal max_depth
            times.append(context.get_time() - t0)
            poses.append(self.object_pose(plant_context))
            joints.append(self.plant.GetPositions(plant_context)[self.hand_q_index].copy())
            c, kind = self.contacts(plant_context)
            touch.append(c)
            if kind != "none":
                kinds.update(kind.split("+"))
            max_depth = max(max_depth, self.penetration(context))

        record()
        steps = max(1, round(duration / dt_record))
        for s in range(1, steps + 1):
            t_target = t0 + min(s * dt_record, duration)
            if ramp > 0 and (t_target - t0) <= ramp + dt_record:
                # Sub-steps through the ramp so the force rises smoothly.
                sub = max(1, math.ceil(dt_record / self.params.time_step))
                t_start = context.get_time()
                for j in range(1, sub + 1):
                    t_j = t_start + (t_target - t_start) * j / sub
                    self._set_force(plant_context, force * min(1.0, (t_j - t0) / ramp))
                    self._advance(simulator, t_j, label)
            else:
                self._set_force(plant_context, force)
                self._advance(simulator, t_target, label)
            record()
            if deadline is not None and time.perf_counter() > deadline:
                stopped = True
                break
        trajectory = Trajectory(np.array(times), np.array(poses), np.array(joints),
                                np.array(touch, bool).reshape(len(times), len(self.fingers)))
        return trajectory, max_depth, stopped, kinds

    def _advance(self, simulator: Any, t: float, label: str) -> None:
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as error:
            raise SimulationDivergedError(
                f"the verification simulation failed during {label} at t = "
                f"{simulator.get_context().get_time():.3f} s: {str(error).splitlines()[0]}"
            ) from error
        plant_context = self.plant.GetMyContextFromRoot(simulator.get_context())
        x = self.plant.GetPositionsAndVelocities(plant_context)
        if not np.all(np.isfinite(x)):
            raise SimulationDivergedError(
                f"the verification simulation diverged during {label} at t = {t:.3f} s "
                "(non-finite state); try a smaller time_step")
        v = self.plant.EvalBodySpatialVelocityInWorld(plant_context, self.system.object_body)
        speed = float(np.linalg.norm(v.translational()))
        if speed > self.params.max_speed:
            raise SimulationDivergedError(
                f"the verification simulation diverged during {label} at t = {t:.3f} s: the "
                f"object moves at {speed:.1f} m/s (> max_speed {self.params.max_speed} m/s); "
                "try a smaller time_step")


def _rigid(X: np.ndarray) -> Any:
    from pydrake.math import RigidTransform

    return RigidTransform(np.asarray(X, float))


def _quat_angle_deg(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angles (degrees) between unit quaternion q0 (4,) and each of q1 (T, 4)."""
    dots = np.clip(np.abs(q1 @ q0), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(dots))


def _phase_result(run: _Run, label: str, force: np.ndarray, trajectory: Trajectory,
                  start_pose: np.ndarray, start_contacts: np.ndarray, start_depth: float,
                  max_depth: float, stopped: bool, params: VerificationParameters
                  ) -> DirectionResult:
    com = np.asarray(run.obj.com, float)

    def com_world(pose: np.ndarray) -> np.ndarray:
        from pydrake.common.eigen_geometry import Quaternion
        from pydrake.math import RotationMatrix

        R = RotationMatrix(Quaternion(pose[:4] / np.linalg.norm(pose[:4]))).matrix()
        return pose[4:] + R @ com

    c0 = com_world(start_pose)
    displacement = np.array([np.linalg.norm(com_world(p) - c0) for p in trajectory.object_pose])
    rotation = _quat_angle_deg(start_pose[:4], trajectory.object_pose[:, :4])
    translation, rotation_deg = float(displacement.max()), float(rotation.max())
    if label == "settle":  # nothing touches before the squeeze: use every sample
        start_contacts = trajectory.contacts.any(axis=0)
    end_contacts = trajectory.contacts[-1]
    lost, lost_times = [], []
    for k, name in enumerate(run.fingers):
        if start_contacts[k] and not end_contacts[k]:
            touching = np.nonzero(trajectory.contacts[:, k])[0]
            last = int(touching[-1]) if len(touching) else 0
            lost.append(name)
            lost_times.append(float(trajectory.times[min(last + 1, len(trajectory.times) - 1)]))
    no_contact = tuple(n for k, n in enumerate(run.fingers) if not start_contacts[k])
    moved = translation >= params.max_translation
    turned = rotation_deg >= params.max_rotation_deg
    passed = not (moved or turned or stopped)
    reason = ""
    if not passed:
        where = "while settling" if label == "settle" else f"along {label}"
        parts = []
        if stopped:
            parts.append(f"time cap reached {where}")
        if moved:
            parts.append(f"slipped {where}: moved {1000 * translation:.0f} mm")
        if turned:
            parts.append(("turned" if not moved else "and turned") +
                         (f" {where}" if not moved else "") + f" {rotation_deg:.0f} deg")
        reason = (", ".join(parts[:1]) + (" " + " ".join(parts[1:]) if parts[1:] else ""))
        if lost:
            reason += (f"; {_names(lost)} lost contact after {min(lost_times):.2f} s")
        if no_contact:
            reason += f"; no contact: {_names(list(no_contact))} never touched the object"
        if moved and not lost and not no_contact:
            reason += "; every finger kept contact"
    return DirectionResult(
        direction=label, force=np.asarray(force, float), passed=passed, translation=translation,
        rotation_deg=rotation_deg, final_translation=float(displacement[-1]),
        lost_contact=tuple(lost), lost_contact_times=tuple(lost_times), no_contact=no_contact,
        initial_penetration=float(start_depth), max_penetration=float(max_depth), reason=reason,
        trajectory=trajectory)


def _names(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def verify_grasp(hand: HandDescription | str | Path, obj: GraspObject | str | Path, grasp: Any,
                 params: VerificationParameters | None = None, *,
                 friction: float | None = None) -> VerificationResult:
    """Simulate ``grasp`` (a :class:`~drake_grasp.planner.RefinedGrasp`, or anything with
    ``fingers``, ``joint_positions``, ``X_W_root``, ``contact_points``, ``contact_normals``)
    held by ``hand`` on ``obj``: settle, then disturb along each direction from the settled
    state (module docstring, METHOD part B). ``friction`` is used when ``params.friction`` is
    None (0.5 when both are). Raises :class:`SimulationDivergedError` when the simulation
    blows up."""
    params = params or VerificationParameters()
    hand = hand if isinstance(hand, HandDescription) else load_hand(hand)
    obj = obj if isinstance(obj, GraspObject) else load_object(obj)
    mu = params.friction if params.friction is not None else (
        friction if friction is not None else 0.5)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    deadline = wall0 + params.wall_time_limit if params.wall_time_limit else None
    system = _system(hand, obj, params, float(mu), contact_for(params, len(grasp.fingers)))
    run = _Run(system, obj, grasp, params)
    force_mag = params.force_magnitude(obj.mass)

    planned_pose = run.object_pose(run.plant_context)
    start_contacts, _ = run.contacts(run.plant_context)
    traj, depth, stopped, kinds = run.simulate(run.context, params.settle_time, np.zeros(3),
                                               "settle", deadline)
    settle = _phase_result(run, "settle", np.zeros(3), traj, planned_pose, start_contacts,
                           run.initial_penetration, depth, stopped, params)
    settled = run.context.Clone()
    settled_plant = run.plant.GetMyContextFromRoot(settled)
    settled_pose = run.object_pose(settled_plant)
    settled_contacts, _ = run.contacts(settled_plant)
    settled_depth = run.penetration(settled)
    directions = []
    timed_out = stopped
    for label in params.directions:
        force = force_mag * np.asarray(DIRECTIONS[label])
        if timed_out:
            directions.append(DirectionResult(
                direction=label, force=force, passed=False, translation=math.nan,
                rotation_deg=math.nan, final_translation=math.nan, lost_contact=(),
                lost_contact_times=(), no_contact=(), initial_penetration=settled_depth,
                max_penetration=math.nan, reason=f"time cap: {label} not simulated",
                trajectory=Trajectory(np.zeros(0), np.zeros((0, 7)),
                                      np.zeros((0, len(hand.joint_names))),
                                      np.zeros((0, len(run.fingers)), bool))))
            continue
        context = settled.Clone()
        traj, depth, stopped, seen = run.simulate(context, params.disturb_time, force, label,
                                                  deadline)
        kinds |= seen
        directions.append(_phase_result(run, label, force, traj, settled_pose,
                                        settled_contacts, settled_depth, depth, stopped,
                                        params))
        timed_out = timed_out or stopped
    failed = [d for d in directions if not d.passed]
    passed = settle.passed and not failed
    if not settle.passed:
        reason = settle.reason
        if failed:
            reason += f" ({len(failed)}/{len(directions)} directions failed)"
    elif failed:
        reason = failed[0].reason
        if len(failed) > 1:
            reason += f" (+{len(failed) - 1} more: {', '.join(d.direction for d in failed[1:])})"
    else:
        reason = ""
    if reason and run.squeeze_limit:
        cap = {"effort": "the joint effort limits",
               "travel": "max_squeeze_travel with the hand's PD gains"}[run.squeeze_limit]
        reason += (f"; {cap} capped the squeeze at {run.squeeze:.1f} N per finger "
                   f"({run.squeeze_wanted:.1f} N wanted)")
    depths = [settle.max_penetration, *(d.max_penetration for d in directions
                                        if math.isfinite(d.max_penetration))]
    return VerificationResult(
        passed=passed, reason=reason, settle=settle, directions=tuple(directions),
        fingers=run.fingers, joint_names=tuple(hand.joint_names),
        X_W_root=np.asarray(grasp.X_W_root, float), initial_penetration=run.initial_penetration,
        max_penetration=float(max(depths)), squeeze_force=run.squeeze,
        force_magnitude=force_mag, squeeze_forces=np.asarray(run.squeeze_forces, float),
        squeeze_limit=run.squeeze_limit, friction=float(mu),
        contact_model="+".join(sorted(kinds)) if kinds else "none",
        grasp_rank=int(getattr(grasp, "rank", -1)), timed_out=timed_out,
        seconds=time.perf_counter() - wall0, cpu_seconds=time.process_time() - cpu0,
        params=params.to_dict())


def contact_model_in_use(results: Sequence[VerificationResult]) -> str:
    """The contact models Drake produced over ``results`` ("point", "hydroelastic", ...)."""
    kinds = set()
    for r in results:
        if r.contact_model != "none":
            kinds.update(r.contact_model.split("+"))
    return "+".join(sorted(kinds)) if kinds else "none"


# ------------------------------------------------------------------------------------------
# Plans.

def hand_and_object_for(result: Any, hand: HandDescription | str | Path | None = None,
                        obj: GraspObject | str | Path | None = None
                        ) -> tuple[HandDescription, GraspObject]:
    """The hand and object of a :class:`~drake_grasp.planner.PlanResult`: the given ones, or
    reloaded from ``hand_info["model_path"]`` and ``object_info["source"]`` with the stored
    mass and (overridden) CoG. Raises InvalidParameterError when they cannot be found or the
    object's mesh hash differs from the plan's."""
    info = result.object_info
    if hand is None:
        path = result.hand_info.get("model_path")
        if not path or not Path(path).exists():
            raise InvalidParameterError(f"the plan's hand model {path!r} is not available; give "
                                        "--hand")
        hand = path
    hand = hand if isinstance(hand, HandDescription) else load_hand(hand)
    if not isinstance(obj, GraspObject):
        source = obj if obj is not None else info.get("source")
        if not source or not Path(source).exists():
            raise InvalidParameterError(f"the plan's object {source!r} is not available; give "
                                        "--object")
        cog = info.get("com") if info.get("com_is_override") else None
        obj = load_object(source, mass=info.get("mass"), cog=cog)
        expected = info.get("mesh_hash")
        if expected and obj.mesh_hash and expected != obj.mesh_hash:
            raise InvalidParameterError(
                f"the object {source} is not the planned one (mesh hash {obj.mesh_hash[:10]} "
                f"differs from {expected[:10]}); pass the same mesh and --scale")
    return hand, obj


def verify_result(result: Any, hand: HandDescription | str | Path | None = None,
                  obj: GraspObject | str | Path | None = None,
                  params: VerificationParameters | None = None, *,
                  grasps: Sequence[Any] | None = None,
                  progress: Callable[[int, int], None] | None = None
                  ) -> list[VerificationResult]:
    """Verify every grasp of a :class:`~drake_grasp.planner.PlanResult` (or ``grasps``, e.g.
    a baseline's), in order: one :class:`VerificationResult` per grasp. A grasp whose
    simulation raises (:data:`SIMULATION_FAILURES`: :class:`SimulationDivergedError`, Drake's
    errors) gets a failed result, reason "simulation failed: <error's first line>"
    (:func:`failed_verification`), and the others are still verified. The simulated friction
    defaults to the plan's. ``result`` may also be a :class:`~drake_grasp.planner.GraspPlanner`
    (its hand and friction are used; give ``obj`` and ``grasps``) or None (give ``hand``,
    ``obj`` and ``grasps``)."""
    friction = None
    if result is None or hasattr(result, "plan"):
        if result is not None:
            hand = hand or result.hand
            friction = float(result.config.pipeline.friction)
        if hand is None or obj is None or grasps is None:
            raise InvalidParameterError("without a PlanResult, give hand, obj and grasps")
        hand = hand if isinstance(hand, HandDescription) else load_hand(hand)
        obj = obj if isinstance(obj, GraspObject) else load_object(obj)
    else:
        hand, obj = hand_and_object_for(result, hand, obj)
        with contextlib.suppress(AttributeError):
            friction = float(result.config.pipeline.friction)
    todo = list(result.grasps if grasps is None else grasps)
    out = []
    for k, grasp in enumerate(todo, start=1):
        wall0, cpu0 = time.perf_counter(), time.process_time()
        try:
            verification = verify_grasp(hand, obj, grasp, params, friction=friction)
        except SIMULATION_FAILURES as error:
            if isinstance(error, DrakeGraspError) and \
                    not isinstance(error, SimulationDivergedError):
                raise  # bad input (the hand, the parameters), the same for every grasp
            verification = failed_verification(
                hand, obj, grasp, params, f"simulation failed: {_first_line(error)}",
                friction=friction, seconds=time.perf_counter() - wall0,
                cpu_seconds=time.process_time() - cpu0)
        out.append(verification)
        if progress is not None:
            progress(k, len(todo))
    return out


#: The exceptions of one grasp's simulation that :func:`verify_result` records as that grasp's
#: failure (``SimulationDivergedError``; Drake's errors, which pydrake raises as RuntimeError,
#: or ValueError for ``std::invalid_argument``, e.g. "mass matrix not positive-definite",
#: "Cannot instantiate plane from normal"; numerical failures). Other DrakeGraspErrors (bad
#: input) and programming errors (TypeError, AttributeError, ...) propagate.
SIMULATION_FAILURES: tuple[type[Exception], ...] = (RuntimeError, ValueError, ArithmeticError)


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    line = text.splitlines()[0] if text else ""
    return f"{type(error).__name__}: {line}" if line else type(error).__name__


def failed_verification(hand: HandDescription, obj: GraspObject, grasp: Any,
                        params: VerificationParameters | None, reason: str, *,
                        friction: float | None = None, seconds: float = 0.0,
                        cpu_seconds: float = 0.0) -> VerificationResult:
    """A failed :class:`VerificationResult` for ``grasp`` of ``hand`` on ``obj`` whose
    simulation could not run (``reason``, e.g. "simulation failed: RuntimeError: ..."): the
    settling and every direction of ``params`` failed with that reason, not simulated (NaN
    motion and penetration, empty trajectories, zero squeeze), the disturbance ``params``
    gives for the object's mass, ``contact_model`` "none", the friction :func:`verify_grasp`
    would have used."""
    params = params or VerificationParameters()
    mu = params.friction if params.friction is not None else (
        friction if friction is not None else 0.5)
    fingers = tuple(getattr(grasp, "fingers", ()))
    nj = len(hand.joint_names)

    def not_simulated(label: str, force: np.ndarray) -> DirectionResult:
        empty = Trajectory(np.zeros(0), np.zeros((0, 7)), np.zeros((0, nj)),
                           np.zeros((0, len(fingers)), bool))
        return DirectionResult(
            direction=label, force=force, passed=False, translation=math.nan,
            rotation_deg=math.nan, final_translation=math.nan, lost_contact=(),
            lost_contact_times=(), no_contact=(), initial_penetration=math.nan,
            max_penetration=math.nan, reason=reason, trajectory=empty)

    magnitude = params.force_magnitude(obj.mass)
    return VerificationResult(
        passed=False, reason=reason, settle=not_simulated("settle", np.zeros(3)),
        directions=tuple(not_simulated(label, magnitude * np.asarray(DIRECTIONS[label]))
                         for label in params.directions),
        fingers=fingers, joint_names=tuple(hand.joint_names),
        X_W_root=np.asarray(getattr(grasp, "X_W_root", np.eye(4)), float),
        initial_penetration=math.nan, max_penetration=math.nan, squeeze_force=0.0,
        force_magnitude=magnitude, squeeze_forces=np.zeros((len(fingers), 3)),
        squeeze_limit="", friction=float(mu), contact_model="none",
        grasp_rank=int(getattr(grasp, "rank", -1)), timed_out=False, seconds=float(seconds),
        cpu_seconds=float(cpu_seconds), params=params.to_dict())


def verifications_to_json(results: Sequence[VerificationResult], path: str | Path | None = None,
                          **extra: Any) -> str:
    """JSON of a list of verifications (``{"format", "verifications": [...], **extra}``)."""
    text = json.dumps({"format": VERIFICATION_FORMAT, **extra,
                       "verifications": [jsonable(r.to_dict()) for r in results]},
                      allow_nan=True)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text)
    return text


def load_verifications(source: str | Path) -> list[VerificationResult]:
    """Read :func:`verifications_to_json` output (a path or the text)."""
    text = str(source)
    if not text.lstrip().startswith("{"):
        text = Path(source).read_text()
    data = json.loads(text)
    if data.get("format") != VERIFICATION_FORMAT:
        raise InvalidParameterError(f"not a drake_grasp verification file ({data.get('format')})")
    return [VerificationResult.from_dict(d) for d in data["verifications"]]




# ------------------------------------------------------------------------------------------
# Command line.

def add_verify_arguments(parser: argparse.ArgumentParser, *, standalone: bool = True) -> None:
    """The verification options (shared by ``verify`` and ``plan --verify``)."""
    defaults = VerificationParameters()
    if standalone:
        parser.add_argument("result", type=Path, help="PlanResult JSON from 'drake-grasp plan'")
        parser.add_argument("--hand", type=Path,
                            help="hand model (default: the plan's hand_info model_path)")
        parser.add_argument("--object", type=Path,
                            help="object mesh (default: the plan's object source)")
        parser.add_argument("--grasp", type=int, action="append",
                            help="verify only this grasp index (repeatable)")
        parser.add_argument("--engine", choices=("drake", "mujoco"), default="drake",
                            help="drake (default): drake_grasp's own test; mujoco: the "
                            "DexGraspBench protocol in MuJoCo, with that benchmark's settings "
                            "(pip install 'drake_grasp[mujoco]'; of the options below only "
                            "--sim-friction and --verify-out apply)")
        parser.add_argument("--bodex-paper", action="store_true",
                            help="with --engine mujoco: the BODex paper's older settings "
                            "(30 g object, servo kp 2)")
        parser.add_argument("--closing", choices=("planned", "scaled"), default="planned",
                            help="with --engine mujoco: the plan's pregrasp and squeeze "
                            "(default) or DexGraspBench's 0.9 q / 1.1 q recipe")
        parser.add_argument("--mujoco-hand", type=Path, metavar="MODEL",
                            help="with --engine mujoco: a URDF or MJCF twin of the hand for "
                            "MuJoCo (default: the hand's own file; SDFormat is converted)")
    parser.add_argument("--sim-friction", type=float,
                        help="friction in the simulation (default: the plan's)")
    parser.add_argument("--force-factor", type=float, default=defaults.force_factor,
                        help="disturbance k x m g (default 1)")
    parser.add_argument("--time-step", type=float, default=defaults.time_step,
                        help=f"simulation time step, s (default {defaults.time_step})")
    parser.add_argument("--max-translation", type=float, default=defaults.max_translation,
                        help="pass threshold, m (default 0.02)")
    parser.add_argument("--max-rotation", type=float, default=defaults.max_rotation_deg,
                        help="pass threshold, degrees (default 15)")
    parser.add_argument("--dexgraspbench", action="store_true",
                        help="DexGraspBench-like mode: 10 x mass N, 10 cm, no gravity")
    parser.add_argument("--contact", choices=("auto", "point", "hydroelastic"),
                        default=defaults.contact,
                        help="auto (default): hydroelastic fingertip pads for two-finger grasps "
                        "(they resist torsion), point contact otherwise; or one for all")
    parser.add_argument("--feedforward", action="store_true",
                        help="add the optimized contact forces as feed-forward torques")
    parser.add_argument("--verify-out", type=Path, metavar="OUT",
                        help="write the verifications (with trajectories) as JSON")


def parameters_from_args(args: argparse.Namespace) -> VerificationParameters:
    """:class:`VerificationParameters` from :func:`add_verify_arguments`'s options."""
    common = dict(time_step=args.time_step, friction=args.sim_friction,
                  feedforward=args.feedforward, contact=args.contact)
    if args.dexgraspbench:
        return VerificationParameters.dexgraspbench(**common)
    return VerificationParameters(force_factor=args.force_factor,
                                  max_translation=args.max_translation,
                                  max_rotation_deg=args.max_rotation, **common)


def add_verify_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``drake-grasp verify RESULT.json [--hand H] [--object O] ...`` to ``subparsers``
    (from ``ArgumentParser.add_subparsers``); its handler is :func:`run_verify_command`."""
    parser = subparsers.add_parser(
        "verify",
        help="verify planned grasps in a Drake physics simulation (squeeze, then disturb)",
        description="Load a PlanResult, hold each grasp's hand at its planned palm pose, "
        "squeeze, then push the object with k x m g along +-x, +-y, +-z from the settled "
        "state; a grasp passes when the object stays within the thresholds in every "
        "direction. The exit status is in the table below (0: at least one grasp passed, 3: "
        "none did, 1: the plan has no grasp).")
    add_verify_arguments(parser, standalone=True)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run_verify_command)
    return parser


def run_verify_command(args: argparse.Namespace) -> int:
    """Handler of ``drake-grasp verify``: the exit status of :func:`verify_and_report`
    (:class:`drake_grasp.cli.ExitStatus`). A file that is not a PlanResult, a hand or object
    that cannot be found and a grasp index out of range raise InvalidParameterError (the
    command line's BAD_INPUT)."""
    from .planner import PlanResult

    try:
        result = PlanResult.load(args.result)
    except (KeyError, TypeError, ValueError) as error:
        if isinstance(error, DrakeGraspError):
            raise
        raise InvalidParameterError(f"{args.result} is not a drake_grasp PlanResult (from "
                                    f"'drake-grasp plan --out'): {_first_line(error)}"
                                    ) from error
    hand, obj = hand_and_object_for(result, args.hand, args.object)
    grasps = result.grasps
    if args.grasp:
        bad = [i for i in args.grasp if not 0 <= i < len(grasps)]
        if bad:
            raise InvalidParameterError(f"grasp index {bad} out of range (the plan has "
                                        f"{len(grasps)} grasps)")
        grasps = [grasps[i] for i in args.grasp]
    if getattr(args, "engine", "drake") == "mujoco":
        from .mujoco import mujoco_parameters_from_args, verify_mujoco

        return verify_and_report(
            result, hand, obj, mujoco_parameters_from_args(args), grasps=grasps,
            out=args.verify_out, progress=not args.no_progress,
            verify=lambda *a, **k: verify_mujoco(*a, hand_model=args.mujoco_hand, **k))
    return verify_and_report(result, hand, obj, parameters_from_args(args), grasps=grasps,
                             out=args.verify_out, progress=not args.no_progress)


def verify_and_report(result: Any, hand: HandDescription, obj: GraspObject,
                      params: Any, *, grasps: Sequence[Any] | None = None,
                      out: Path | None = None, progress: bool = True,
                      collect: list | None = None,
                      verify: Callable[..., list[VerificationResult]] | None = None) -> int:
    """Verify (:func:`verify_result`: a grasp whose simulation crashes is a failed grasp),
    print one summary per grasp and the count passed, optionally write JSON. Returns the exit
    status (:class:`drake_grasp.cli.ExitStatus`): OK when at least one grasp passed,
    NOT_VERIFIED when every grasp failed, NO_GRASP when there was no grasp to verify. What
    ``plan --verify`` calls; the verifications are appended to ``collect`` when given (for the
    viewer's animation). ``verify`` replaces :func:`verify_result` (same signature; e.g.
    :func:`drake_grasp.mujoco.verify_mujoco`) and ``params`` are then its parameters."""
    from .cli import ExitStatus

    todo = list(result.grasps if grasps is None else grasps)
    if not todo:
        print("verified: the plan has no grasp to verify")
        return ExitStatus.NO_GRASP
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="verifying", unit="grasp", leave=False,
                   file=sys.stderr)
    try:
        verifications = (verify or verify_result)(
            result, hand, obj, params, grasps=todo,
            progress=(lambda d, t: bar.update(1)) if bar else None)
    finally:
        if bar is not None:
            bar.close()
    if collect is not None:
        collect.extend(verifications)
    for v in verifications:
        print(v.summary())
    passed = sum(v.passed for v in verifications)
    print(f"verified: {passed}/{len(verifications)} grasps passed "
          f"({contact_model_in_use(verifications)} contact, friction "
          f"{verifications[0].friction if verifications else float('nan'):.2f})")
    if out is not None:
        verifications_to_json(verifications, out, params=params.to_dict())
        print(f"wrote {out}")
    crashed = sum(v.reason.startswith("simulation failed") for v in verifications)
    if crashed:
        print(f"verified: the simulation of {crashed} grasp(s) failed (counted as failed)")
    return ExitStatus.OK if passed else ExitStatus.NOT_VERIFIED


__all__ = [
    "DIRECTIONS",
    "DirectionResult",
    "SimulationDivergedError",
    "Trajectory",
    "VerificationParameters",
    "VerificationResult",
    "add_verify_arguments",
    "add_verify_command",
    "contact_model_in_use",
    "hand_and_object_for",
    "load_verifications",
    "parameters_from_args",
    "run_verify_command",
    "verifications_to_json",
    "verify_and_report",
    "verify_grasp",
    "verify_result",
]
