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
  pair (phalanges, palm) stays point contact. Why "auto" chooses per finger count: a
  two-finger pinch holds a torque about its axis only through the patch's torsion (with point
  contacts the object spins about that axis), while with three or more fingers the
  hydroelastic patches let objects creep and turn under a sustained push, which we do not
  understand yet; the measurements behind both are in ``benchmarks/results``
  (``verify_quick_2_fingers_hydroelastic``, ``verify_ycb_4-5_fingers``).
  :func:`contact_model_in_use` reports what Drake actually produced and the tests check it.
  A compliant tip's penetration is its deformation (1-3 mm at a few newtons).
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
  ``design_friction`` to carry the weight plus a k m g push, more than the net force of
  either test (the hold test's k m g, the pick's m (g + a) for a < k g; the planner's check,
  ``PlannerParameters.squeeze_safety``, uses its design loads' largest net force). It does not
  depend on the simulated friction, so a slippery simulation is a real test. One scale factor
  then brings the whole set up until every fingertip is commanded at least
  ``min_squeeze_travel`` past its contact (a light object's force would otherwise be lost in
  the IK's contact tolerance), then
  down within ``squeeze_effort_fraction`` of every joint's effort limit and within
  ``max_squeeze_travel`` of commanded fingertip travel ("a little past contact"); the result
  records which limit capped it (``squeeze_limit``) and a failure's reason says so. A
  compliant (hydroelastic) fingertip carries its force only once pressed in: each finger's
  command also covers the depth at which Drake's pressure field of its tip geometry pushes back
  with its squeeze force (:func:`drake_grasp.plant.compliant_contact_depth`, measured against a
  plane; about 1.7 mm for the shipped pinch's spheres at 6 N), or the servo's travel is spent
  compressing the pad and the object is held with about a third of the force. The hand's
  own weight is cancelled by feed-forward torques (``gravity_compensation``); optionally
  (``feedforward``) the grasp's optimized contact forces for gravity are added as well.
  Fingers the grasp does not use hold their posture.
* **Protocol** (``mode="hold"``; a plan's scene is not simulated here: the object starts in
  the hand, away from any table): settle for ``settle_time`` from the planned posture
  (gravity on, no disturbance); then, from that same settled state (a cloned context), for
  each direction d in +x, -x, +y, -y, +z, -z, load the object so that its **net external
  force** (gravity plus the applied push) is ``F d``, F = k m g (``force_factor`` = k, 1 by
  default): "gravity turned to each axis", the DexGraspNet validation convention
  (:data:`DISTURBANCE_CONVENTION`, also in every result's JSON as ``disturbance``). The push
  applied at the CoG is therefore ``F d - m g_vec`` (g_vec the gravity vector, zero when
  gravity is off), ramped linearly from zero over ``ramp_time`` and held until
  ``disturb_time``; with k = 1 the six cases are: -z gravity alone (no push), +z a push of
  2 m g up (the object's weight pulling it out of the hand upwards), and +-x, +-y a push of
  m g sideways plus m g up (gravity replaced by a sideways weight). Why not the push alone
  (``F d`` on top of gravity, the convention before issue 13): with k = 1 its +z push exactly
  cancelled gravity, so that direction tested nothing (a slippery grasp, or none at all,
  "passed" it). A direction passes when the object's CoG moved less than
  ``max_translation`` and the object turned less than ``max_rotation_deg`` from the settled
  pose, both measured as maxima over the recorded samples. The grasp passes when the
  settling itself stayed within the thresholds (from the planned pose) and every direction
  passes.
* **Closing** (``VerificationParameters.hold_closing``, the hold mode; issue 12): the test
  above starts with the fingertips at the contacts, so it never sees what closing the hand
  does to the object (DexGraspBench's failures were mostly there: contacts that arrive one
  after another, or slide on the way in, turn the object before any load). With it, the hand
  starts in the grasp's pre-grasp posture (the plan's, else each finger opened
  ``pregrasp_opening`` along its contact normal), the fingers close to the grasp posture over
  ``close_time``, all together, then the squeeze command ramps in over the first half of
  ``squeeze_time`` (the pick test's closing, :class:`_PickMotion`), while an **ideal support**
  carries the object's weight (a force m g up at its CoG; what the table does in a real
  scene, without its friction); the support is released over ``ramp_time`` at the settling's
  start. The closing phase (``VerificationResult.closing``) passes when the object moved less
  than the thresholds from the planned pose; the settling is then measured from the planned
  pose as well, so the closing's drift counts there too.
* **Pick and lift** (``mode="pick"``, issue 13; the default for a plan with a scene): the
  test a robot would run. The plant also holds the scene's table and obstacles (welded
  boxes); the object is a free body resting on the table at the scene's pose (moved along z
  so that its convex pieces, what the plant collides, touch the table); the hand's root is on
  a **driven base** (``build_plant(driven_base=...)``: three prismatic and three revolute
  joints under Drake's PD-controlled actuators, natural frequency ``base_bandwidth`` with the
  hand's mass, critically damped, no effort limit, the hand's weight cancelled by
  feed-forward: a stiff position-controlled arm). Why joints, not a kinematic trajectory or a
  force: a MultibodyPlant has no kinematically prescribed body (a locked joint cannot move),
  and a PD force on the root computed from the state is applied explicitly, one step late, so
  it diverges at stiff gains at the 2 ms step (measured on the Allegro: unstable from a
  100 Hz bandwidth on), while SAP treats PD actuators implicitly (stable at any gain we
  tried, 500 Hz included). The desired base and finger states are set at every time step
  (the target at the step's end). The phases (:data:`PICK_PHASES`):
  **settle** (``settle_time``: the object settles on the table, the hand waits at the
  stand-off, the first approach waypoint, in the pre-grasp posture); **approach** (the root
  follows the grasp's approach waypoints to the grasp pose with a smooth start and stop, mean
  speed ``approach_speed``); **close** (the fingers move from the pre-grasp to the grasp
  posture over ``close_time``, all together, then the squeeze command of the hold mode, the
  same balanced squeeze and gap cover, ramps in over the first half of ``squeeze_time``);
  **lift** (the root rises ``lift_height`` at a mean ``lift_speed``, smooth start and stop,
  then holds ``hold_time``); **shake** (per axis of ``shake_axes``, one ``shake_period`` of
  a (1 - cos w t) / w^2 along it: out and back, peak acceleration a =
  ``shake_acceleration``, reached three times per axis; the palm's measured peak is
  reported). A grasp without a pre-grasp or an approach (plans made before issue 13) gets
  the default ones, and its report says so: each grasp finger opened ``pregrasp_opening``
  along its outward contact normal (first order, through the fingertip Jacobian, clipped to
  the joint limits), and the root moved back ``standoff`` along the palm's approach axis
  (:func:`default_approach`). **Pass**: the object rested while settling, moved less than
  ``max_translation`` and turned less than ``max_rotation_deg`` during the approach (else
  "knocked the object during the approach", with the link that touched it first) and during
  the closing (from its pose at each phase's start, in the world), and during the lift and the
  shake relative to the palm (the root's frame, from its pose in the palm at the lift's start)
  while being off the table at the end of each (no contact with it, its CoG up by more than
  half the lift). The first failing phase ends the simulation and gives the reason ("slipped
  during the lift: the object stayed on the table ...", "dropped in the shake along y after
  0.31 s: ...; index lost contact 0.28 s into the shake (along y)", "...; no contact: thumb
  never touched the object"). The report (:class:`PickReport`) gives per grasp the object's
  largest motion during the approach and during the closing (the issue's aim: below 5 mm
  and 5 degrees; measured, not a pass criterion beyond the thresholds above).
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
the identity; in the pick test too, where the simulated world has the object at
``PickReport.X_WO``: its poses are expressed in that initial object frame, so they line up
with the plan's object-frame poses); ``hand_joints`` (T, nj) the hand's joints in
``joint_names`` order (the root is fixed at ``VerificationResult.X_W_root``; in the pick test
it moves: ``root_pose`` (T, 7), same frame and layout); ``contacts`` (T, n) whether each grasp
finger touches the object.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ._deprecation import moved_to
from ._files import atomic_write
from ._json import jsonable
from .errors import DrakeGraspError, InvalidParameterError, ResultFileError
from .hands import HandDescription, load_hand
from .objects import GraspObject, load_object
from .plant import DRIVEN_BASE_BANDWIDTH, DRIVEN_BASE_LENGTH, HandObjectPlant, build_plant
from .scene import Scene, resting_scene
from .wrench import balanced_squeeze, squeeze_to_hold

VERIFICATION_FORMAT = "drake_grasp.Verification/1"
DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}
GRAVITY = 9.81
#: The verification time step (s): the default; above WARN_TIME_STEP a warning, above
#: MAX_TIME_STEP an error (a point contact between a fingertip and the object is then resolved
#: in too few steps for its stiffness); each phase needs MIN_STEPS_PER_PHASE steps **[ours]**.
DEFAULT_TIME_STEP = 0.002
WARN_TIME_STEP = 0.005
MAX_TIME_STEP = 0.02
MIN_STEPS_PER_PHASE = 10
#: What the hold mode's six disturbance cases are (module docstring), as its results say.
DISTURBANCE_CONVENTION = (
    "net external force F d on the object (gravity plus the applied push) for each d of +x, "
    "-x, +y, -y, +z, -z: gravity turned to each axis (the DexGraspNet validation convention); "
    "the push applied at the CoG is F d - m g_vec, F = k m g (force_mode 'weight') or k m "
    "(force_mode 'mass'); with k = 1 and gravity on: -z is gravity alone, +z a 2 m g push up, "
    "+-x and +-y a push of m g sideways plus m g up"
)
#: The convention of results written before issue 13 (their JSON has no ``disturbance``).
OLD_DISTURBANCE_CONVENTION = "push F d applied on top of gravity (before issue 13)"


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
            is what the planner checks (``PlannerParameters.max_torque_ratio``, the squeeze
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
        standoff, approach_step: the pick test's default approach for a grasp without one:
            from this far back along the palm's approach axis (m), in steps of at most this.
        pregrasp_opening: the default pre-grasp opens each grasp finger this far (m) along
            its contact normal.
        approach_speed: mean speed along the approach (m/s; rotations weigh 0.1 m per rad).
        close_time: seconds to close the fingers from the pre-grasp to the grasp posture.
        squeeze_time: seconds of squeezing before the lift (the command ramps in over the
            first half).
        lift_height, lift_speed, hold_time: the lift (m), its mean speed (m/s), the hold
            after it (s).
        shake_axes, shake_period, shake_acceleration: the shake: the world axes shaken in
            turn (empty: no shake), seconds per axis, peak acceleration (m/s^2).
        base_bandwidth: the driven base's servo frequency (Hz; module docstring).
        hold_closing: the hold mode starts from the grasp's pre-grasp posture and closes the
            fingers (``close_time``, then the squeeze over ``squeeze_time``, as the pick test
            does) while an ideal support carries the object's weight, released over
            ``ramp_time`` at the settling's start (module docstring, "Closing"); False: the
            fingertips start at the contacts.
    """

    time_step: float = DEFAULT_TIME_STEP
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
    # The pick test (mode "pick"; module docstring, "Pick and lift").
    standoff: float = 0.10
    approach_step: float = 0.005
    pregrasp_opening: float = 0.02
    approach_speed: float = 0.10
    close_time: float = 0.5
    squeeze_time: float = 0.4
    lift_height: float = 0.10
    lift_speed: float = 0.10
    hold_time: float = 1.0
    shake_axes: tuple[str, ...] = ("x", "y", "z")
    shake_period: float = 0.5
    shake_acceleration: float = 2.0
    base_bandwidth: float = DRIVEN_BASE_BANDWIDTH
    hold_closing: bool = False

    def __post_init__(self) -> None:
        positive = (
            "time_step",
            "force_factor",
            "max_translation",
            "max_rotation_deg",
            "settle_time",
            "disturb_time",
            "squeeze_safety",
            "design_friction",
            "max_squeeze_travel",
            "min_squeeze_travel",
            "squeeze_effort_fraction",
            "record_rate",
            "max_speed",
            "gain_angle",
            "standoff",
            "approach_step",
            "approach_speed",
            "close_time",
            "squeeze_time",
            "lift_height",
            "lift_speed",
            "shake_period",
            "base_bandwidth",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0 and not math.isnan(value)):
                raise InvalidParameterError(
                    f"VerificationParameters.{name} must be > 0, got {value!r}"
                )
        if not 0 <= self.ramp_time <= self.disturb_time:
            raise InvalidParameterError(
                "VerificationParameters.ramp_time must be in [0, disturb_time]"
            )
        if self.controller_gains not in ("effort", "model"):
            raise InvalidParameterError(
                "VerificationParameters.controller_gains must be "
                f"'effort' or 'model', got {self.controller_gains!r}"
            )
        if self.contact not in ("auto", "point", "hydroelastic"):
            raise InvalidParameterError(
                "VerificationParameters.contact must be 'auto', "
                f"'point' or 'hydroelastic', got {self.contact!r}"
            )
        if self.force_mode not in ("weight", "mass"):
            raise InvalidParameterError(
                "VerificationParameters.force_mode must be 'weight' or "
                f"'mass', got {self.force_mode!r}"
            )
        bad = [d for d in self.directions if d not in DIRECTIONS]
        if bad or not self.directions:
            raise InvalidParameterError(
                f"unknown disturbance directions {bad}; use {list(DIRECTIONS)}"
            )
        if self.friction is not None and not (math.isfinite(self.friction) and self.friction >= 0):
            raise InvalidParameterError("VerificationParameters.friction must be >= 0")
        if self.squeeze_force is not None and not self.squeeze_force >= 0:
            raise InvalidParameterError("VerificationParameters.squeeze_force must be >= 0")
        if self.wall_time_limit is not None and not self.wall_time_limit > 0:
            raise InvalidParameterError("VerificationParameters.wall_time_limit must be > 0")
        for name in ("hold_time", "shake_acceleration", "pregrasp_opening"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InvalidParameterError(
                    f"VerificationParameters.{name} must be >= 0, got {value!r}"
                )
        if any(a not in ("x", "y", "z") for a in self.shake_axes) or len(
            set(self.shake_axes)
        ) != len(self.shake_axes):
            raise InvalidParameterError(
                "VerificationParameters.shake_axes: distinct axes among "
                f"'x', 'y', 'z', got {self.shake_axes!r}"
            )
        self._check_time_step()

    def _check_time_step(self) -> None:
        """Refuse a time step at which the verdict would be the integrator's, not the grasp's:
        above MAX_TIME_STEP, or fewer than MIN_STEPS_PER_PHASE steps in the settling or a
        disturbance; warn above WARN_TIME_STEP."""
        step = self.time_step
        phases = {"settle_time": self.settle_time, "disturb_time": self.disturb_time}
        short = [
            f"{name} {value:g} s"
            for name, value in phases.items()
            if value < MIN_STEPS_PER_PHASE * step
        ]
        if step > MAX_TIME_STEP or short:
            why = (
                f"more than {MAX_TIME_STEP:g} s"
                if step > MAX_TIME_STEP
                else f"fewer than {MIN_STEPS_PER_PHASE} steps in {', '.join(short)}"
            )
            raise InvalidParameterError(
                f"VerificationParameters.time_step {step:g} s is {why}: the contact "
                "simulation would not resolve the grasp and its verdict would mean nothing "
                f"(default {DEFAULT_TIME_STEP:g} s)"
            )
        if step > WARN_TIME_STEP:
            warnings.warn(
                f"verification time step {step:g} s is {step / DEFAULT_TIME_STEP:.0f}x "
                f"the default {DEFAULT_TIME_STEP:g} s: a failure may be the "
                "integrator's, not the grasp's",
                stacklevel=3,
            )

    @classmethod
    def dexgraspbench(cls, **changes: Any) -> VerificationParameters:
        """The DexGraspBench-like mode: 10 x mass newtons, 10 cm, no gravity, rotation not
        bounded (module docstring)."""
        base = dict(
            force_factor=10.0,
            force_mode="mass",
            max_translation=0.10,
            max_rotation_deg=math.inf,
            gravity=False,
        )
        base.update(changes)
        return cls(**base)

    def force_magnitude(self, mass: float) -> float:
        """The disturbance F (N) for an object of ``mass`` kg: the net external force's
        magnitude in each direction."""
        return self.force_factor * mass * (GRAVITY if self.force_mode == "weight" else 1.0)

    def disturbance(self, mass: float, direction: str) -> tuple[np.ndarray, np.ndarray]:
        """(push, net) for ``direction`` (a key of :data:`DIRECTIONS`): the push applied at
        the CoG, F d - m g_vec, and the net external force F d it makes with gravity
        (:data:`DISTURBANCE_CONVENTION`), N, world frame."""
        net = self.force_magnitude(mass) * np.asarray(DIRECTIONS[direction], float)
        g_vec = np.array([0.0, 0.0, -GRAVITY]) if self.gravity else np.zeros(3)
        return net - mass * g_vec, net

    def to_dict(self) -> dict:
        data = asdict(self)
        data["directions"] = list(self.directions)
        data["shake_axes"] = list(self.shake_axes)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> VerificationParameters:
        data = dict(data)
        data["directions"] = tuple(data.get("directions", cls.directions))
        data["shake_axes"] = tuple(data.get("shake_axes", cls.shake_axes))
        return cls(**data)


@dataclass(frozen=True)
class Trajectory:
    """A recorded phase (module docstring): ``times`` (T,), ``object_pose`` (T, 7: w, x, y, z,
    px, py, pz), ``hand_joints`` (T, nj), ``contacts`` (T, n) booleans per grasp finger;
    ``root_pose`` (T, 7) the hand root's pose in the same frame when it moves (the pick
    test), None when it stays at ``VerificationResult.X_W_root``."""

    times: np.ndarray
    object_pose: np.ndarray
    hand_joints: np.ndarray
    contacts: np.ndarray
    root_pose: np.ndarray | None = None

    def to_dict(self) -> dict:
        data = {
            "times": self.times.tolist(),
            "object_pose": self.object_pose.tolist(),
            "hand_joints": self.hand_joints.tolist(),
            "contacts": self.contacts.astype(bool).tolist(),
        }
        if self.root_pose is not None:
            data["root_pose"] = self.root_pose.tolist()
        if not len(self.times):  # an empty list keeps no width: a phase that did not run
            data["widths"] = [self.hand_joints.shape[1], self.contacts.shape[1]]
        return data

    @classmethod
    def from_dict(cls, data: dict) -> Trajectory:
        times = np.asarray(data["times"], float)
        root = data.get("root_pose")
        joints, fingers = data.get("widths", (-1, -1)) if len(times) else data.get("widths", (0, 0))
        return cls(
            times=times,
            object_pose=np.asarray(data["object_pose"], float).reshape(len(times), 7),
            hand_joints=np.asarray(data["hand_joints"], float).reshape(len(times), joints),
            contacts=np.asarray(data["contacts"], bool).reshape(len(times), fingers),
            root_pose=None if root is None else np.asarray(root, float).reshape(len(times), 7),
        )


@dataclass(frozen=True)
class DirectionResult:
    """The outcome of one disturbance direction.

    Attributes:
        direction: "+x", ..., "-z" (or "settle" for the settling phase).
        force: (3,) the push applied at the CoG at full strength (N, world frame).
        net_force: (3,) the net external force on the object at full strength, gravity plus
            ``force`` (N; :data:`DISTURBANCE_CONVENTION`).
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
    net_force: np.ndarray = field(default_factory=lambda: np.zeros(3))

    # The viewer's duck-typed trajectory interface (drake_grasp.viz.viewer).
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
        """``trajectory.hand_joints`` (the root stays at the planned pose), or for a moving
        root (the pick) the hand plant's positions: the root's quaternion and position, then
        the joints."""
        t = self.trajectory
        if t.root_pose is None:
            return t.hand_joints
        return np.hstack([t.root_pose, t.hand_joints])

    @property
    def name(self) -> str:
        """The label the viewer shows: "push +x", ..., "settle", or "pick: approach", ..."""
        if self.direction in DIRECTIONS:
            return f"push {self.direction}"
        return self.direction if self.direction == "settle" else f"pick: {self.direction}"

    def to_dict(self) -> dict:
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data["force"] = self.force.tolist()
        data["net_force"] = np.asarray(self.net_force, float).tolist()
        data["lost_contact"] = list(self.lost_contact)
        data["lost_contact_times"] = list(self.lost_contact_times)
        data["no_contact"] = list(self.no_contact)
        data["trajectory"] = self.trajectory.to_dict()
        return data

    @classmethod
    def not_simulated(
        cls,
        direction: str,
        reason: str,
        n_joints: int,
        n_fingers: int,
        *,
        force: np.ndarray | None = None,
        net_force: np.ndarray | None = None,
        penetration: float = math.nan,
        root_pose: bool = False,
    ) -> DirectionResult:
        """A phase that was not simulated (a time cap, a crash, a rejected start): failed with
        ``reason``, NaN motion, an empty trajectory (with an empty root-pose track when
        ``root_pose``), ``penetration`` as its initial and largest penetration."""
        trajectory = Trajectory(
            np.zeros(0),
            np.zeros((0, 7)),
            np.zeros((0, n_joints)),
            np.zeros((0, n_fingers), bool),
            root_pose=np.zeros((0, 7)) if root_pose else None,
        )
        return cls(
            direction=direction,
            force=np.zeros(3) if force is None else np.asarray(force, float),
            passed=False,
            translation=math.nan,
            rotation_deg=math.nan,
            final_translation=math.nan,
            lost_contact=(),
            lost_contact_times=(),
            no_contact=(),
            initial_penetration=penetration,
            max_penetration=penetration,
            reason=reason,
            trajectory=trajectory,
            net_force=np.zeros(3) if net_force is None else np.asarray(net_force, float),
        )

    @classmethod
    def from_dict(cls, data: dict) -> DirectionResult:
        data = dict(data)
        data["force"] = np.asarray(data["force"], float)
        data["net_force"] = np.asarray(data.get("net_force", np.zeros(3)), float)
        for name in ("lost_contact", "lost_contact_times", "no_contact"):
            data[name] = tuple(data[name])
        data["trajectory"] = Trajectory.from_dict(data["trajectory"])
        return cls(**data)


@dataclass(frozen=True)
class PickReport:
    """What the pick test measured besides its phases (``mode="pick"``; module docstring).

    Attributes:
        X_WO: (4, 4) the object's resting pose in the simulated world (the scene's, lowered
            or raised onto its simulated convex pieces).
        scene: "plan" (the scene given) or "resting" (none given: the object's most stable
            resting pose on the table z = 0, :func:`~drake_grasp.scene.resting_scene`).
        pregrasp, approach: "plan" (the grasp's own) or "default" (the grasp has none: the
            fingers opened ``pregrasp_opening`` along their contact normals; the root moved
            back ``standoff`` along the palm's approach axis in ``approach_step`` steps).
        approach_translation, approach_rotation_deg: the object's largest motion during the
            approach, from its settled pose (m, degrees).
        closing_translation, closing_rotation_deg: during the closing and the squeeze, from
            its pose when the fingers started closing.
        lifted: off the table (no contact with it, its CoG up by more than half the lift) at
            the end of the lift and of the shake (those simulated).
        lift_translation, lift_rotation_deg, shake_translation, shake_rotation_deg: the
            largest motion relative to the palm (the hand's root frame) during the lift and
            hold, and during the shake, from its pose in the palm at the lift's start (NaN
            when not simulated).
        shake_acceleration: the smallest over the shaken axes of the palm's peak acceleration
            along that axis, measured from the root's velocity at every step (m/s^2).
        failed_phase: the first phase that failed ("" when passed).
        hand_touched_table: hand links that touched the table or an obstacle before the lift.
        phase_times: phase name -> [start, end] on the protocol's clock (s).
    """

    X_WO: np.ndarray
    scene: str
    pregrasp: str
    approach: str
    approach_translation: float
    approach_rotation_deg: float
    closing_translation: float
    closing_rotation_deg: float
    lifted: bool
    lift_translation: float
    lift_rotation_deg: float
    shake_translation: float
    shake_rotation_deg: float
    shake_acceleration: float
    failed_phase: str
    hand_touched_table: tuple[str, ...]
    phase_times: dict[str, list[float]]

    def to_dict(self) -> dict:
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data["X_WO"] = np.asarray(self.X_WO, float).tolist()
        data["hand_touched_table"] = list(self.hand_touched_table)
        data["lifted"] = bool(self.lifted)
        return jsonable(data)

    @classmethod
    def from_dict(cls, data: dict) -> PickReport:
        data = dict(data)
        data["X_WO"] = np.asarray(data["X_WO"], float)
        data["hand_touched_table"] = tuple(data.get("hand_touched_table", ()))
        return cls(**data)


@dataclass(frozen=True)
class VerificationResult:
    """The physics verification of one grasp.

    Attributes:
        passed: the settling and every direction (every pick phase) passed.
        reason: one line: "" when passed, else the settling's or the first failing direction's
            reason with the count of failed directions (the pick: the first failing phase's).
        settle: the settling phase (its translation and rotation from the planned pose; the
            pick: the object settling on the table, the hand at the stand-off).
        directions: one :class:`DirectionResult` per disturbance direction; the pick: one per
            phase after the settling, ``direction`` "approach", "close", "lift", "shake"
            (module docstring).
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
        disturbance: what the six directions are (:data:`DISTURBANCE_CONVENTION`).
        mode: "hold" (squeeze, then disturb) or "pick" (pick and lift from the table).
        pick: the pick test's :class:`PickReport` (None in the hold mode).
        closing: the hold mode's closing (``VerificationParameters.hold_closing``; module
            docstring, "Closing"): the object's motion from the planned pose while the fingers
            close from the pre-grasp and squeeze; None when the fingertips started at the
            contacts.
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
    disturbance: str = DISTURBANCE_CONVENTION
    mode: str = "hold"
    pick: PickReport | None = None
    closing: DirectionResult | None = None

    @property
    def passed_directions(self) -> int:
        return sum(d.passed for d in self.directions)

    def summary(self) -> str:
        """A few lines: verdict and one per direction (per pick phase)."""
        limited = f" ({self.squeeze_limit}-limited)" if self.squeeze_limit else ""
        if self.mode == "pick" and self.pick is not None:
            return self._pick_summary(limited)
        closing = (
            f"closing {1000 * self.closing.translation:.1f} mm, "
            f"{self.closing.rotation_deg:.1f} deg; "
            if self.closing is not None
            else ""
        )
        head = (
            f"grasp #{self.grasp_rank}: {'PASS' if self.passed else 'FAIL'} "
            f"({self.passed_directions}/{len(self.directions)} directions; {closing}settle "
            f"{1000 * self.settle.translation:.1f} mm, {self.settle.rotation_deg:.1f} deg; "
            f"penetration {1000 * self.initial_penetration:.2f} mm; squeeze "
            f"{self.squeeze_force:.2f} N{limited}; force {self.force_magnitude:.2f} N)"
        )
        lines = [head + (f": {self.reason}" if self.reason else "")]
        for d in self.directions:
            lost = f", lost {','.join(d.lost_contact)}" if d.lost_contact else ""
            lines.append(
                f"  {d.direction}: {'pass' if d.passed else 'FAIL'} "
                f"{1000 * d.translation:6.1f} mm {d.rotation_deg:5.1f} deg{lost}"
            )
        return "\n".join(lines)

    def _pick_summary(self, limited: str) -> str:
        r = self.pick

        def mm(x: float) -> str:
            return f"{1000 * x:.1f} mm" if math.isfinite(x) else "-"

        def deg(x: float) -> str:
            return f"{x:.1f} deg" if math.isfinite(x) else "-"

        head = (
            f"grasp #{self.grasp_rank}: pick {'PASS' if self.passed else 'FAIL'} (approach "
            f"{mm(r.approach_translation)} {deg(r.approach_rotation_deg)}, closing "
            f"{mm(r.closing_translation)} {deg(r.closing_rotation_deg)}; in the palm: lift "
            f"{mm(r.lift_translation)} {deg(r.lift_rotation_deg)}, shake "
            f"{mm(r.shake_translation)} {deg(r.shake_rotation_deg)}; squeeze "
            f"{self.squeeze_force:.2f} N{limited})"
        )
        lines = [head + (f": {self.reason}" if self.reason else "")]
        for d in (self.settle, *self.directions):
            lost = f", lost {','.join(d.lost_contact)}" if d.lost_contact else ""
            lines.append(
                f"  {d.direction}: {'pass' if d.passed else 'FAIL'} "
                f"{1000 * d.translation:6.1f} mm {d.rotation_deg:5.1f} deg{lost}"
            )
        return "\n".join(lines)

    def verdict(self) -> dict:
        """The verdict without the trajectories (what a plan result stores next to its
        grasp): passed, reason, the settle and per-direction motion, the squeeze, the
        penetration, the contact model and the protocol's parameters."""

        def motion(d: DirectionResult) -> dict:
            return {
                "direction": d.direction,
                "passed": bool(d.passed),
                "translation": float(d.translation),
                "rotation_deg": float(d.rotation_deg),
                "lost_contact": list(d.lost_contact),
            }

        return {
            "passed": bool(self.passed),
            "reason": self.reason,
            "passed_directions": self.passed_directions,
            "settle": motion(self.settle),
            "directions": [motion(d) for d in self.directions],
            "squeeze_force": float(self.squeeze_force),
            "squeeze_limit": self.squeeze_limit,
            "initial_penetration": float(self.initial_penetration),
            "contact_model": self.contact_model,
            "mode": self.mode,
            **({"disturbance": self.disturbance} if self.mode == "hold" else {}),
            **({"pick": self.pick.to_dict()} if self.pick is not None else {}),
            **({"closing": motion(self.closing)} if self.closing is not None else {}),
            "params": dict(self.params),
        }

    def to_dict(self) -> dict:
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data["format"] = VERIFICATION_FORMAT
        data["settle"] = self.settle.to_dict()
        data["directions"] = [d.to_dict() for d in self.directions]
        data["fingers"] = list(self.fingers)
        data["joint_names"] = list(self.joint_names)
        data["X_W_root"] = self.X_W_root.tolist()
        data["squeeze_forces"] = self.squeeze_forces.tolist()
        data["pick"] = self.pick.to_dict() if self.pick is not None else None
        data["closing"] = self.closing.to_dict() if self.closing is not None else None
        return data

    @classmethod
    def from_dict(cls, data: dict) -> VerificationResult:
        data = dict(data)
        data.pop("format", None)
        data.setdefault("squeeze_limit", "")
        data.setdefault("disturbance", OLD_DISTURBANCE_CONVENTION)
        data["squeeze_forces"] = np.asarray(
            data.get("squeeze_forces", np.zeros((0, 3))), float
        ).reshape(-1, 3)
        data["settle"] = DirectionResult.from_dict(data["settle"])
        data["directions"] = tuple(DirectionResult.from_dict(d) for d in data["directions"])
        data["fingers"] = tuple(data["fingers"])
        data["joint_names"] = tuple(data["joint_names"])
        data["X_W_root"] = np.asarray(data["X_W_root"], float)
        data.setdefault("mode", "hold")
        if data.get("pick") is not None:
            data["pick"] = PickReport.from_dict(data["pick"])
        if data.get("closing") is not None:
            data["closing"] = DirectionResult.from_dict(data["closing"])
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


def _plant_key(
    hand: HandDescription,
    obj: GraspObject,
    params: VerificationParameters,
    friction: float,
    contact: str,
) -> tuple:
    """What a cached simulation plant depends on (the hold and the pick plants both)."""
    return (
        str(hand.model_path),
        hand.cache_key,
        obj.mesh_hash,
        obj.com.tobytes(),
        float(obj.mass),
        obj.inertia.tobytes(),
        friction,
        params.time_step,
        params.gravity,
        params.gain_angle,
        params.controller_gains,
        contact,
        params.tip_hydroelastic_modulus,
    )


def _system(
    hand: HandDescription,
    obj: GraspObject,
    params: VerificationParameters,
    friction: float,
    contact: str,
) -> HandObjectPlant:
    key = _plant_key(hand, obj, params, friction, contact)
    if key not in _SYSTEMS:
        if len(_SYSTEMS) > 8:
            _SYSTEMS.pop(next(iter(_SYSTEMS)))
        system = build_plant(
            hand,
            obj,
            time_step=params.time_step,
            friction=friction,
            object_free=True,
            gravity=params.gravity,
            gain_angle=params.gain_angle,
            override_gains=params.controller_gains == "effort",
            hydroelastic_tips=contact == "hydroelastic",
            tip_hydroelastic_modulus=params.tip_hydroelastic_modulus,
        )
        missing = [
            system.plant.get_joint_actuator(i).name()
            for i in system.plant.GetJointActuatorIndices(system.hand_instance)
            if not system.plant.get_joint_actuator(i).has_controller()
        ]
        if missing:
            raise InvalidParameterError(f"hand actuators without PD control: {missing}")
        _SYSTEMS[key] = system
    return _SYSTEMS[key]


@dataclass(frozen=True)
class SqueezeCommand:
    """The squeeze as the position servos command it (:func:`squeeze_command`).

    Attributes:
        forces: (n, 3) the fingertip forces on the object after scaling (N).
        joint_offsets: (na,) commanded actuator positions past the contact posture, tau / Kp.
        scale: the one factor applied to the balanced squeeze (keeps its balance).
        limit: "" (the squeeze as wanted, or raised to the minimum travel), "effort" (capped
            at ``squeeze_effort_fraction`` of an effort limit) or "travel" (capped at
            ``max_squeeze_travel`` of commanded fingertip travel).
    """

    forces: np.ndarray
    joint_offsets: np.ndarray
    scale: float
    limit: str


def squeeze_command(
    jacobians: np.ndarray,
    forces: np.ndarray,
    kp: np.ndarray,
    effort: np.ndarray,
    params: VerificationParameters,
) -> SqueezeCommand:
    """Scale a balanced squeeze ``forces`` (n, 3) to what the hand's position servos can
    command **[ours]** (module docstring, "Squeeze"): with fingertip Jacobians ``jacobians``
    (n, 3, na) over the actuators, torques tau = sum J_i^T f_i, offsets dq = tau / Kp. One
    factor for all fingers (the balance is kept): up until every fingertip is commanded at
    least ``params.min_squeeze_travel`` past its contact, then down within
    ``params.squeeze_effort_fraction`` of every effort limit, then within
    ``params.max_squeeze_travel``. Actuators without a gain (Kp = 0) get no offset; zero
    effort limits are not limits."""
    jacobians = np.asarray(jacobians, float)
    forces = np.asarray(forces, float)
    kp, effort = np.asarray(kp, float), np.asarray(effort, float)
    n = len(forces)
    tau = np.einsum("ijq,ij->q", jacobians, forces)
    limited = effort > 0
    ratio = float(np.max(np.abs(tau[limited]) / effort[limited])) if limited.any() else 0.0
    dq = np.divide(tau, kp, out=np.zeros_like(tau), where=kp > 0)
    travels = np.array([float(np.linalg.norm(jacobians[i] @ dq)) for i in range(n)])
    # A light object asks for so little force that a stiff finger would be commanded a
    # fraction of a millimetre past its contact, less than the IK's contact tolerance: press
    # harder (in balance) until every finger travels at least min_squeeze_travel.
    scale, limit = 1.0, ""
    if travels.size and 0 < travels.min() < params.min_squeeze_travel:
        scale = params.min_squeeze_travel / travels.min()
    if ratio * scale > params.squeeze_effort_fraction:
        scale, limit = params.squeeze_effort_fraction / ratio, "effort"
    travel = float(travels.max()) * scale if travels.size else 0.0
    if travel > params.max_squeeze_travel:
        scale *= params.max_squeeze_travel / travel
        limit = "travel"
    return SqueezeCommand(forces * scale, dq * scale, float(scale), limit)


@dataclass(frozen=True)
class _WorldContacts:
    """A grasp's contacts in the simulation's world (the object at ``X_WO``): points (n, 3),
    normals (n, 3), the planned contact forces (n, 3; zero when the grasp has none) and the
    object's centre of mass."""

    points: np.ndarray
    normals: np.ndarray
    forces: np.ndarray
    com: np.ndarray


def _contacts_in_world(X_WO: np.ndarray, grasp: Any, obj: GraspObject, n: int) -> _WorldContacts:
    """The grasp's contacts, which are in the object frame, in the world that has the object
    at ``X_WO``."""
    R_WO, p_WO = X_WO[:3, :3], X_WO[:3, 3]
    return _WorldContacts(
        points=np.asarray(grasp.contact_points, float) @ R_WO.T + p_WO,
        normals=np.asarray(grasp.contact_normals, float) @ R_WO.T,
        forces=np.asarray(getattr(grasp, "forces", np.zeros((n, 3))), float) @ R_WO.T,
        com=R_WO @ np.asarray(obj.com, float) + p_WO,
    )


def _squeeze_target(obj: GraspObject, grasp: Any, params: VerificationParameters, n: int) -> float:
    """F_sq, the mean normal force the squeeze of an ``n``-finger grasp asks for (module
    docstring): ``params.squeeze_force``, or :func:`~drake_grasp.wrench.squeeze_to_hold`'s
    (covering the grasp's design loads with ``squeeze_covers_design_loads``)."""
    if params.squeeze_force is not None:
        return float(params.squeeze_force)
    return squeeze_to_hold(
        obj.mass,
        max(n, 1),
        params.design_friction,
        push_factor=params.force_magnitude(obj.mass) / (obj.mass * GRAVITY),
        safety=params.squeeze_safety,
        design_normal_forces=getattr(grasp, "finger_max_normal_force", None)
        if params.squeeze_covers_design_loads
        else None,
        g=GRAVITY,
        weight=params.gravity,
    )


def _squeeze_cap_note(run: Any) -> str:
    """The failure reason's note on a squeeze the effort or travel limits held under what it
    wanted ("" when nothing capped it, or when the cap only took back part of the raise to
    ``min_squeeze_travel``: the squeeze is then still above what was wanted)."""
    if not run.squeeze_limit or run.squeeze >= run.squeeze_wanted:
        return ""
    cap = {
        "effort": "the joint effort limits",
        "travel": "max_squeeze_travel with the hand's PD gains",
    }[run.squeeze_limit]
    return (
        f"; {cap} capped the squeeze at {run.squeeze:.1f} N per finger "
        f"({run.squeeze_wanted:.1f} N wanted)"
    )


def _actuator_jacobian(
    J_hand: np.ndarray, in_chain: np.ndarray, B: np.ndarray, columns: list[int | None]
) -> np.ndarray:
    """(3, na) one fingertip's Jacobian per actuator: ``J_hand`` (3, hand joints' velocities)
    with the joints outside the finger's chain (``in_chain`` False) zeroed, through the
    coupling matrix ``B`` (hand joints x independent joints), each actuator's column the
    independent joint it drives (``columns``; None: zero)."""
    J_independent = (J_hand * in_chain[None, :]) @ B
    if not columns:
        return np.zeros((3, 0))
    return np.column_stack([J_independent[:, c] if c is not None else np.zeros(3) for c in columns])


class _Run:
    """One grasp's simulation state: the diagram context, ports and measurement helpers.

    The context starts at the grasp: the object at ``X_WO`` (the identity in the hold mode,
    whose world is the planned object frame), the hand's root at ``X_WO @ grasp.X_W_root``
    with the grasp's joints; the squeeze, the gap cover and the gravity compensation are
    computed there (world-frame contacts). The hold mode locks the floating root; the pick
    mode's plant has a driven base (:func:`drake_grasp.plant.build_plant`'s
    ``driven_base``, its reference the grasp pose, so all zero is the grasp)."""

    def __init__(
        self,
        system: HandObjectPlant,
        obj: GraspObject,
        grasp: Any,
        params: VerificationParameters,
        X_WO: np.ndarray | None = None,
    ) -> None:
        self.system, self.obj, self.params = system, obj, params
        self.plant = system.plant
        self.fingers = tuple(grasp.fingers)
        self.X_WO = np.eye(4) if X_WO is None else np.asarray(X_WO, float)
        self.context, self.plant_context = system.create_context()
        self._place_at_grasp(grasp)
        by_name = {f.name: f for f in system.hand.fingers}
        self._index_bodies(by_name)
        self.actuators = self._hand_actuators()
        squeeze = _squeeze_target(obj, grasp, params, len(self.fingers))
        contacts = _contacts_in_world(self.X_WO, grasp, obj, len(self.fingers))
        self.normals = contacts.normals
        self.jacobians = self._fingertip_jacobians(by_name, contacts.points)
        q_desired = self.q0[self.actuator_q].copy()
        q_desired += self._squeeze_offsets(contacts, squeeze)
        for dq in self._closing_travel(by_name, contacts):  # in finger order, one at a time
            q_desired += dq
        tau_g = self.plant.CalcGravityGeneralizedForces(self.plant_context)
        self._fix_hand_inputs(q_desired, self._hand_feedforward(contacts.forces, tau_g))
        if system.base_instance is not None:
            self._fix_base_inputs(tau_g)
        self._set_force(self.plant_context, np.zeros(3))
        self.hand_q_index = system.hand_position_indices
        self.initial_penetration = self.penetration(self.context)

    def _place_at_grasp(self, grasp: Any) -> None:
        """The posture and lock: the hand at the grasp's joints (the hold mode: its root at
        ``X_WO @ grasp.X_W_root``; the pick mode's driven base is at its reference, the grasp
        pose), the object at ``X_WO``; the hold mode locks the hand's floating root
        (InvalidParameterError when it has none)."""
        system, plant, hand = self.system, self.plant, self.system.hand
        system.set_hand_posture(
            self.plant_context,
            np.asarray(grasp.joint_positions, float),
            None
            if system.base_instance is not None
            else self.X_WO @ np.asarray(grasp.X_W_root, float),
        )
        plant.SetFreeBodyPose(self.plant_context, system.object_body, _rigid(self.X_WO))
        if system.base_instance is None:
            joint = (
                plant.GetJointByName(hand.floating_base_joint or "", system.hand_instance)
                if hand.floating_base_joint
                else None
            )
            if joint is None:
                raise InvalidParameterError("the hand has no floating base joint to hold it")
            joint.Lock(self.plant_context)

    def _index_bodies(self, by_name: dict) -> None:
        """Finger bodies, for contact bookkeeping: per grasp finger the body indices of its
        chain (``finger_bodies``), the object's (``object_index``) and the hand's
        (``hand_bodies``)."""
        plant, instance = self.plant, self.system.hand_instance
        self.finger_bodies = [
            {int(plant.GetBodyByName(b, instance).index()) for b in by_name[name].chain_bodies}
            for name in self.fingers
        ]
        self.object_index = int(self.system.object_body.index())
        self.hand_bodies = {int(i) for i in plant.GetBodyIndices(instance)}

    def _hand_actuators(self) -> list:
        """The hand's actuators, in desired-state order, with their joints' position and
        velocity indices (``actuator_q``, ``actuator_v``), PD gains (``kp``, 0 without a
        controller) and effort limits (``effort``); ``q0``: the plant's positions at the
        grasp."""
        plant = self.plant
        actuators = [
            plant.get_joint_actuator(i)
            for i in plant.GetJointActuatorIndices(self.system.hand_instance)
        ]
        self.actuator_q = np.array([a.joint().position_start() for a in actuators], int)
        self.actuator_v = np.array([a.joint().velocity_start() for a in actuators], int)
        self.kp = np.array(
            [a.get_controller_gains().p if a.has_controller() else 0.0 for a in actuators]
        )
        self.effort = np.array([a.effort_limit() for a in actuators])
        self.q0 = plant.GetPositions(self.plant_context).copy()
        return actuators

    def _fingertip_jacobians(self, by_name: dict, points: np.ndarray) -> np.ndarray:
        """(n, 3, na) fingertip Jacobians per actuator at the grasp's contact ``points``
        (world): a coupled joint (mimic, tendon) moves with its leader, so the leader's column
        is J B (B: hand.coupling_matrix), and each finger only through its own chain's joints
        (:func:`_actuator_jacobian`); a hand with closed linkages by finite differences
        (:meth:`_linkage_jacobians`)."""
        from pydrake.multibody.tree import JacobianWrtVariable

        plant, instance, hand = self.plant, self.system.hand_instance, self.system.hand
        if hand.model_facts.closures:
            return self._linkage_jacobians(hand, by_name, self.actuators, points, self.q0)
        world = plant.world_frame()
        B, _ = hand.coupling_matrix()
        independent = [
            n for n, free in zip(hand.joint_names, hand.independent_joints, strict=True) if free
        ]
        hand_v = np.array(
            [plant.GetJointByName(j, instance).velocity_start() for j in hand.joint_names], int
        )
        column = {n: k for k, n in enumerate(independent)}
        actuator_columns = [column.get(a.joint().name()) for a in self.actuators]
        jacobians = []
        for i, name in enumerate(self.fingers):
            finger = by_name[name]
            tip = plant.GetBodyByName(finger.tip_body, instance)
            p_T = plant.EvalBodyPoseInWorld(self.plant_context, tip).inverse().multiply(points[i])
            J = plant.CalcJacobianTranslationalVelocity(
                self.plant_context, JacobianWrtVariable.kV, tip.body_frame(), p_T, world, world
            )
            chain = set(finger.joint_names)
            in_chain = np.array([n in chain for n in hand.joint_names])
            jacobians.append(_actuator_jacobian(J[:, hand_v], in_chain, B, actuator_columns))
        return np.array(jacobians).reshape(len(self.fingers), 3, len(self.actuators))

    def _squeeze_offsets(self, contacts: _WorldContacts, squeeze: float) -> np.ndarray:
        """The squeeze command's joint offsets (module docstring): balanced internal forces,
        scaled to ``squeeze`` on average (along the normals when the contacts cannot squeeze
        in balance), then down to the effort and travel limits (one scale for all, to keep
        the balance: :func:`squeeze_command`). Records ``squeeze_wanted``, the commanded
        ``squeeze_forces``, their mean normal force ``squeeze`` and what capped them
        (``squeeze_limit``)."""
        normals = contacts.normals
        f_squeeze = balanced_squeeze(
            contacts.points, normals, contacts.com, squeeze, self.params.design_friction
        )
        if f_squeeze is None:  # the contacts cannot squeeze in balance: press along normals
            f_squeeze = -squeeze * normals / np.linalg.norm(normals, axis=1, keepdims=True)
        command = squeeze_command(self.jacobians, f_squeeze, self.kp, self.effort, self.params)
        self.squeeze_limit = command.limit
        self.squeeze_wanted = squeeze
        self.squeeze_forces = command.forces
        self.squeeze = float(np.mean(-np.sum(self.squeeze_forces * normals, axis=1)))
        return command.joint_offsets

    def _closing_travel(self, by_name: dict, contacts: _WorldContacts) -> list[np.ndarray]:
        """Per finger that must travel further, the joint offsets that move its contact that
        far along the inward normal: the gap and the compliant depth (``gaps``,
        ``pad_depths``, recorded). The squeeze offsets must be set first (the depths carry
        ``squeeze_forces``)."""
        # The fingers close until they touch, then squeeze: where a finger's real collision
        # geometry starts short of the object (the planner's contact sphere is an
        # approximation of a mesh fingertip, within the IK's tolerance), its command also
        # covers that gap along the contact normal, so the squeeze is not spent on closing it.
        self.gaps = self._finger_gaps(by_name)
        # A compliant (hydroelastic) fingertip carries its squeeze force only once it is
        # pressed that deep: the command covers the deformation too, or the PD spring's travel
        # is spent compressing the pad and the object is held with a fraction of the force.
        self.pad_depths = self._compliant_depths(by_name, contacts.normals)
        return [
            np.linalg.lstsq(self.jacobians[i], -contacts.normals[i] * travel, rcond=None)[0]
            for i, travel in enumerate(self.gaps + self.pad_depths)
            if travel > 0 and np.any(self.jacobians[i])
        ]

    def _hand_feedforward(self, forces: np.ndarray, tau_g: np.ndarray) -> np.ndarray:
        """The hand actuators' feed-forward torques: the grasp's planned contact ``forces``
        through the Jacobians (``feedforward``), less the gravity forces ``tau_g`` on the
        hand's links (``gravity_compensation``, with gravity on)."""
        params = self.params
        tau_ff = np.zeros(len(self.actuators))
        if params.feedforward:
            tau_ff += np.einsum("ijq,ij->q", self.jacobians, forces[: len(self.fingers)])
        if params.gravity_compensation and params.gravity:
            tau_ff -= tau_g[self.actuator_v]
        return tau_ff

    def _fix_hand_inputs(self, q_desired: np.ndarray, tau_ff: np.ndarray) -> None:
        """Fixes the hand's desired-state port (``q_desired`` clipped into the actuated joints'
        limits ``lower``, ``upper``; zero velocities: ``hand_desired``) and its actuation port
        (``tau_ff``)."""
        plant, instance, actuators = self.plant, self.system.hand_instance, self.actuators
        self.lower = np.array([a.joint().position_lower_limits()[0] for a in actuators])
        self.upper = np.array([a.joint().position_upper_limits()[0] for a in actuators])
        self.q_desired = np.clip(q_desired, self.lower, self.upper)
        self.hand_desired = plant.get_desired_state_input_port(instance).FixValue(
            self.plant_context, np.concatenate([self.q_desired, np.zeros(len(actuators))])
        )
        plant.get_actuation_input_port(instance).FixValue(self.plant_context, tau_ff)

    def _fix_base_inputs(self, tau_g: np.ndarray) -> None:
        """The pick mode's driven base: desired state all zero, the grasp pose
        (``base_desired``), and its gravity forces cancelled by feed-forward."""
        # The driven base carries the hand's weight by feed-forward, as an arm's
        # controller does (its PD then only tracks the motion and the object's load).
        plant, instance = self.plant, self.system.base_instance
        base = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices(instance)]
        base_v = np.array([a.joint().velocity_start() for a in base], int)
        plant.get_actuation_input_port(instance).FixValue(
            self.plant_context, -tau_g[base_v] if self.params.gravity else np.zeros(len(base))
        )
        self.base_desired = plant.get_desired_state_input_port(instance).FixValue(
            self.plant_context, np.zeros(2 * len(base))
        )

    def _linkage_jacobians(
        self,
        hand: HandDescription,
        by_name: dict,
        actuators: list,
        points: np.ndarray,
        q0: np.ndarray,
        eps: float = 1e-5,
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
        p_T = [
            plant.EvalBodyPoseInWorld(scratch, tip).inverse().multiply(points[i])
            for i, tip in enumerate(tips)
        ]

        def contact_points(q: np.ndarray) -> np.ndarray:
            plant.SetPositions(scratch, q)
            return np.array(
                [
                    plant.EvalBodyPoseInWorld(scratch, tip).multiply(p_T[i])
                    for i, tip in enumerate(tips)
                ]
            )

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
        # The object starts at X_WO: its pieces' facet planes (outward unit normals, object
        # frame) give a point's distance outside each piece (exact off the faces, less at
        # edges).
        self._piece_planes = [
            ConvexHull(np.asarray(v, float)).equations for v in self.system.decomposition.pieces
        ]
        X_OW = np.linalg.inv(self.X_WO)
        gaps = []
        for name in self.fingers:
            finger = by_name[name]
            tip = self.plant.GetBodyByName(finger.tip_body, self.system.hand_instance)
            distances = [
                d
                for g in self.plant.GetCollisionGeometriesForBody(tip)
                for d in self._piece_distances(query, g)
            ]
            center = self.plant.EvalBodyPoseInWorld(self.plant_context, tip).multiply(
                finger.sphere_center
            )
            center = X_OW[:3, :3] @ center + X_OW[:3, 3]
            sphere = [float(np.max(eq[:, :3] @ center + eq[:, 3])) for eq in self._piece_planes]
            if not distances or not sphere:
                gaps.append(0.0)
                continue
            sphere_gap = max(0.0, min(sphere) - finger.radius)
            gaps.append(max(0.0, min(distances) - sphere_gap))
        return np.array(gaps)

    def _piece_distances(self, query: Any, geometry: Any) -> list[float]:
        """Signed distances (m) from ``geometry`` to each of the object's convex pieces that
        Drake can answer for."""
        distances = []
        for piece in self.system.piece_geometries:
            with contextlib.suppress(RuntimeError):  # a shape pair Drake cannot do
                distances.append(
                    query.ComputeSignedDistancePairClosestPoints(geometry, piece).distance
                )
        return distances

    def _compliant_depths(self, by_name: dict, normals: np.ndarray) -> np.ndarray:
        """Per grasp finger, how deep (m) its compliant tip geometry nearest the contact must
        be pressed to carry the commanded squeeze normal force
        (:func:`drake_grasp.plant.compliant_contact_depth`); 0 for a rigid (point-contact) tip."""
        from drake_grasp.plant import compliant_contact_depth

        sg_context = self.system.scene_graph.GetMyContextFromRoot(self.context)
        query = self.system.scene_graph.get_query_output_port().Eval(sg_context)
        inspector = query.inspector()
        depths = np.zeros(len(self.fingers))
        if contact_for(self.params, len(self.fingers)) != "hydroelastic":
            return depths  # point contact: rigid tips (their geometry may still carry props)
        for i, name in enumerate(self.fingers):
            tip = self.plant.GetBodyByName(by_name[name].tip_body, self.system.hand_instance)
            compliant = [
                g
                for g in self.plant.GetCollisionGeometriesForBody(tip)
                if inspector.GetProximityProperties(g).HasProperty(
                    "hydroelastic", "hydroelastic_modulus"
                )
            ]
            force = float(-self.squeeze_forces[i] @ normals[i])
            if not compliant or force <= 0:
                continue
            # The compliant geometry that touches the object (nearest to its pieces; a point
            # query would also ask the true mesh, which Drake cannot do for an open scan).
            geometry = min(
                compliant,
                key=lambda g: min(map(abs, self._piece_distances(query, g)), default=np.inf),
            )
            R_GW = query.GetPoseInWorld(geometry).rotation().inverse()
            depths[i] = compliant_contact_depth(
                inspector,
                geometry,
                R_GW.multiply(-normals[i]),
                force,
                max_depth=self.params.max_squeeze_travel,
            )
        return depths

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
        pairs, kind = self.contact_pairs(plant_context)
        touching = np.zeros(len(self.fingers), bool)
        for a, b in pairs:
            other = b if a == self.object_index else a if b == self.object_index else None
            if other is None:
                continue
            for k, bodies in enumerate(self.finger_bodies):
                if other in bodies:
                    touching[k] = True
        return touching, kind

    def scene_contacts(self, plant_context: Any) -> tuple[bool, set[int], set[int]]:
        """Whether the object touches the world (the table or an obstacle, welded to it); the
        hand bodies touching the object; the hand bodies touching the world."""
        pairs, _ = self.contact_pairs(plant_context)
        world = int(self.plant.world_body().index())
        on_support, on_object, on_world = False, set(), set()
        for pair in pairs:
            for a, b in (pair, pair[::-1]):
                if a == self.object_index and b == world:
                    on_support = True
                elif a == self.object_index and b in self.hand_bodies:
                    on_object.add(b)
                elif a == world and b in self.hand_bodies:
                    on_world.add(b)
        return on_support, on_object, on_world

    def contact_pairs(self, plant_context: Any) -> tuple[list[tuple[int, int]], str]:
        """The body-index pairs in contact (point and hydroelastic) and the contact models
        seen ("point", "hydroelastic", "hydroelastic+point" or "none")."""
        results = self.plant.get_contact_results_output_port().Eval(plant_context)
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
        return pairs, "+".join(sorted(kinds)) if kinds else "none"

    def penetration(self, root_context: Any) -> float:
        """Deepest penetration between a hand geometry and an object piece (m), in the diagram
        context ``root_context`` (the table and obstacles are not counted)."""
        sg_context = self.system.scene_graph.GetMyContextFromRoot(root_context)
        query = self.system.scene_graph.get_query_output_port().Eval(sg_context)
        pieces = set(self.system.piece_geometries)
        scene = set(self.system.scene_geometries)
        depth = 0.0
        for pair in query.ComputePointPairPenetration():
            if (
                (pair.id_A in pieces) != (pair.id_B in pieces)
                and pair.id_A not in scene
                and pair.id_B not in scene
            ):
                depth = max(depth, float(pair.depth))
        return depth

    # Phases -----------------------------------------------------------------------------

    def simulate(
        self,
        context: Any,
        duration: float,
        force: np.ndarray,
        label: str,
        deadline: float | None,
        force_from: np.ndarray | None = None,
    ) -> tuple[Trajectory, float, bool, set[str]]:
        """Advance ``context`` by ``duration`` s with the force on the object ramped from
        ``force_from`` (zero when None) to ``force`` over ``ramp_time`` (no ramp when both are
        zero); record samples. Returns the trajectory, the deepest penetration, whether the
        deadline stopped it, and the contact models seen."""
        from pydrake.systems.analysis import Simulator

        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        simulator = Simulator(self.system.diagram, context)
        simulator.Initialize()
        t0 = context.get_time()
        dt_record = 1.0 / self.params.record_rate
        start = np.zeros(3) if force_from is None else np.asarray(force_from, float)
        ramp = self.params.ramp_time if np.any(force) or np.any(start) else 0.0
        samples = _Samples(self, context, t0)
        record = samples.record
        stopped = False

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
                    u = min(1.0, (t_j - t0) / ramp)
                    self._set_force(plant_context, start + (force - start) * u)
                    self._advance(simulator, t_j, label)
            else:
                self._set_force(plant_context, force)
                self._advance(simulator, t_target, label)
            record()
            if deadline is not None and time.perf_counter() > deadline:
                stopped = True
                break
        return samples.trajectory(), samples.max_depth, stopped, samples.kinds

    def _advance(self, simulator: Any, t: float, label: str) -> None:
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as error:
            raise SimulationDivergedError(
                f"the verification simulation failed during {label} at t = "
                f"{simulator.get_context().get_time():.3f} s: {str(error).splitlines()[0]}"
            ) from error
        self.check_state(simulator.get_context(), t, label)

    def check_state(self, root_context: Any, t: float, label: str) -> None:
        """Raise :class:`SimulationDivergedError` when the state is not finite or the object
        moves faster than ``max_speed``."""
        plant_context = self.plant.GetMyContextFromRoot(root_context)
        x = self.plant.GetPositionsAndVelocities(plant_context)
        if not np.all(np.isfinite(x)):
            raise SimulationDivergedError(
                f"the verification simulation diverged during {label} at t = {t:.3f} s "
                "(non-finite state); try a smaller time_step"
            )
        v = self.plant.EvalBodySpatialVelocityInWorld(plant_context, self.system.object_body)
        speed = float(np.linalg.norm(v.translational()))
        if speed > self.params.max_speed:
            raise SimulationDivergedError(
                f"the verification simulation diverged during {label} at t = {t:.3f} s: the "
                f"object moves at {speed:.1f} m/s (> max_speed {self.params.max_speed} m/s); "
                "try a smaller time_step"
            )


class _Samples:
    """A phase's samples of a hold-mode run (object pose, hand joints, grasp-finger
    contacts, times from ``t0``), the deepest penetration seen (from ``depth``) and the
    contact models Drake reported."""

    def __init__(self, run: _Run, context: Any, t0: float, depth: float = 0.0) -> None:
        self.run, self.context, self.t0 = run, context, t0
        self.plant_context = run.plant.GetMyContextFromRoot(context)
        self.times: list[float] = []
        self.poses: list[np.ndarray] = []
        self.joints: list[np.ndarray] = []
        self.touch: list[np.ndarray] = []
        self.max_depth = depth
        self.kinds: set[str] = set()

    def record(self) -> None:
        run, pc = self.run, self.plant_context
        self.times.append(self.context.get_time() - self.t0)
        self.poses.append(run.object_pose(pc))
        self.joints.append(run.plant.GetPositions(pc)[run.hand_q_index].copy())
        touching, kind = run.contacts(pc)
        self.touch.append(touching)
        if kind != "none":
            self.kinds.update(kind.split("+"))
        self.max_depth = max(self.max_depth, run.penetration(self.context))

    def trajectory(self) -> Trajectory:
        return Trajectory(
            np.array(self.times),
            np.array(self.poses),
            np.array(self.joints),
            np.array(self.touch, bool).reshape(len(self.times), len(self.run.fingers)),
        )


def _rigid(X: np.ndarray) -> Any:
    from pydrake.math import RigidTransform

    return RigidTransform(np.asarray(X, float))


def _quat_angle_deg(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angles (degrees) between unit quaternion q0 (4,) and each of q1 (T, 4)."""
    dots = np.clip(np.abs(q1 @ q0), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(dots))


def _phase_result(
    run: _Run,
    label: str,
    force: np.ndarray,
    trajectory: Trajectory,
    start_pose: np.ndarray,
    start_contacts: np.ndarray,
    start_depth: float,
    max_depth: float,
    stopped: bool,
    params: VerificationParameters,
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
    if label in ("settle", "close"):  # nothing touches before the squeeze: every sample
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
        where = {"settle": "while settling", "close": "while closing"}.get(label, f"along {label}")
        parts = []
        if stopped:
            parts.append(f"time cap reached {where}")
        if moved:
            parts.append(f"slipped {where}: moved {1000 * translation:.0f} mm")
        if turned:
            parts.append(
                ("turned" if not moved else "and turned")
                + (f" {where}" if not moved else "")
                + f" {rotation_deg:.0f} deg"
            )
        reason = ", ".join(parts[:1]) + (" " + " ".join(parts[1:]) if parts[1:] else "")
        if lost:
            reason += f"; {_names(lost)} lost contact after {min(lost_times):.2f} s"
        if no_contact:
            reason += f"; no contact: {_names(list(no_contact))} never touched the object"
        if moved and not lost and not no_contact:
            reason += "; every finger kept contact"
    return DirectionResult(
        direction=label,
        force=np.asarray(force, float),
        passed=passed,
        translation=translation,
        rotation_deg=rotation_deg,
        final_translation=float(displacement[-1]),
        lost_contact=tuple(lost),
        lost_contact_times=tuple(lost_times),
        no_contact=no_contact,
        initial_penetration=float(start_depth),
        max_penetration=float(max_depth),
        reason=reason,
        trajectory=trajectory,
    )


def _names(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _check_grasp(grasp: Any, hand: HandDescription) -> None:
    """Raise InvalidParameterError unless ``grasp``'s joint positions (one per hand joint),
    root pose (4x4) and contacts ((n, 3)) are finite: a NaN there would reach Drake's C++
    checks, which end the process rather than raise."""
    n = len(getattr(grasp, "fingers", ()))
    expected = {
        "joint_positions": (len(hand.joint_names),),
        "X_W_root": (4, 4),
        "contact_points": (n, 3),
        "contact_normals": (n, 3),
    }
    for name, shape in expected.items():
        try:
            value = np.asarray(getattr(grasp, name), dtype=float)
        except (AttributeError, TypeError, ValueError) as error:
            raise InvalidParameterError(f"the grasp has no numeric {name}: {error}") from error
        if value.shape != shape:
            raise InvalidParameterError(
                f"the grasp's {name} has shape {value.shape}, "
                f"expected {shape} for this hand and grasp"
            )
        if not np.isfinite(value).all():
            raise InvalidParameterError(
                f"the grasp's {name} is not finite (NaN or inf): it cannot be simulated"
            )


MODES = ("hold", "pick")
#: The pick test's phases, in order (module docstring).
PICK_PHASES = ("settle", "approach", "close", "lift", "shake")


def resolve_mode(mode: str | None, scene: Any) -> str:
    """``mode``, or when None: "pick" when there is a scene (a plan made on a table), else
    "hold". Raises InvalidParameterError for an unknown mode."""
    mode = mode or ("pick" if scene is not None else "hold")
    if mode not in MODES:
        raise InvalidParameterError(f"verification mode must be one of {MODES}, got {mode!r}")
    return mode


def verify_grasp(
    hand: HandDescription | str | Path,
    obj: GraspObject | str | Path,
    grasp: Any,
    params: VerificationParameters | None = None,
    *,
    friction: float | None = None,
    mode: str | None = None,
    scene: Scene | None = None,
) -> VerificationResult:
    """Simulate ``grasp`` (a :class:`~drake_grasp.planner.RefinedGrasp`, or anything with
    ``fingers``, ``joint_positions``, ``X_W_root``, ``X_W_palm``, ``contact_points``,
    ``contact_normals``) on ``obj`` with ``hand`` (module docstring, METHOD part B):
    ``mode="hold"``: the hand held at the planned pose, settle, then disturb along each
    direction from the settled state; ``mode="pick"``: pick the object up from the table of
    ``scene`` (:class:`~drake_grasp.scene.Scene`; without one the object's most stable resting
    pose on the table z = 0) along the grasp's approach, lift and shake it. ``mode=None``:
    "pick" when a scene is given, else "hold". ``friction`` is used when ``params.friction``
    is None (0.5 when both are). Raises :class:`SimulationDivergedError` when the simulation
    blows up."""
    params = params or VerificationParameters()
    hand = hand if isinstance(hand, HandDescription) else load_hand(hand)
    obj = obj if isinstance(obj, GraspObject) else load_object(obj)
    _check_grasp(grasp, hand)
    mu = (
        params.friction
        if params.friction is not None
        else (friction if friction is not None else 0.5)
    )
    if resolve_mode(mode, scene) == "pick":
        return _verify_pick(hand, obj, grasp, params, float(mu), scene)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    deadline = wall0 + params.wall_time_limit if params.wall_time_limit else None
    system = _system(hand, obj, params, float(mu), contact_for(params, len(grasp.fingers)))
    run = _Run(system, obj, grasp, params)
    force_mag = params.force_magnitude(obj.mass)

    planned_pose = run.object_pose(run.plant_context)
    closing, support, kinds, stopped = None, None, set(), False
    if params.hold_closing:
        closing, stopped, kinds = _hold_closing(run, grasp, planned_pose, deadline)
        support = _support_force(obj.mass, params)
    start_contacts, _ = run.contacts(run.plant_context)
    if stopped:
        settle = DirectionResult.not_simulated(
            "settle", "time cap: settle not simulated", len(hand.joint_names), len(run.fingers)
        )
    else:
        traj, depth, stopped, seen = run.simulate(
            run.context, params.settle_time, np.zeros(3), "settle", deadline, force_from=support
        )
        kinds |= seen
        settle = _phase_result(
            run,
            "settle",
            np.zeros(3),
            traj,
            planned_pose,
            start_contacts,
            run.penetration(run.context) if closing is not None else run.initial_penetration,
            depth,
            stopped,
            params,
        )
    settled = run.context.Clone()
    settled_plant = run.plant.GetMyContextFromRoot(settled)
    settled_pose = run.object_pose(settled_plant)
    settled_contacts, _ = run.contacts(settled_plant)
    settled_depth = run.penetration(settled)
    directions = []
    timed_out = stopped
    for label in params.directions:
        force, net = params.disturbance(obj.mass, label)
        if timed_out:
            directions.append(
                dataclasses.replace(
                    DirectionResult.not_simulated(
                        label,
                        f"time cap: {label} not simulated",
                        len(hand.joint_names),
                        len(run.fingers),
                        force=force,
                        net_force=net,
                    ),
                    initial_penetration=settled_depth,
                )
            )
            continue
        context = settled.Clone()
        traj, depth, stopped, seen = run.simulate(
            context, params.disturb_time, force, label, deadline
        )
        kinds |= seen
        directions.append(
            dataclasses.replace(
                _phase_result(
                    run,
                    label,
                    force,
                    traj,
                    settled_pose,
                    settled_contacts,
                    settled_depth,
                    depth,
                    stopped,
                    params,
                ),
                net_force=net,
            )
        )
        timed_out = timed_out or stopped
    failed = [d for d in directions if not d.passed]
    passed = settle.passed and not failed and (closing is None or closing.passed)
    if closing is not None and not closing.passed:
        reason = closing.reason
    elif not settle.passed:
        reason = settle.reason
        if failed:
            reason += f" ({len(failed)}/{len(directions)} directions failed)"
    elif failed:
        reason = failed[0].reason
        if len(failed) > 1:
            reason += f" (+{len(failed) - 1} more: {', '.join(d.direction for d in failed[1:])})"
    else:
        reason = ""
    if reason:
        reason += _squeeze_cap_note(run)
    depths = [
        *([closing.max_penetration] if closing is not None else []),
        settle.max_penetration,
        *(d.max_penetration for d in directions if math.isfinite(d.max_penetration)),
    ]
    return VerificationResult(
        passed=passed,
        reason=reason,
        settle=settle,
        directions=tuple(directions),
        fingers=run.fingers,
        joint_names=tuple(hand.joint_names),
        X_W_root=np.asarray(grasp.X_W_root, float),
        initial_penetration=run.initial_penetration,
        max_penetration=float(max(depths)),
        squeeze_force=run.squeeze,
        force_magnitude=force_mag,
        squeeze_forces=np.asarray(run.squeeze_forces, float),
        squeeze_limit=run.squeeze_limit,
        friction=float(mu),
        contact_model="+".join(sorted(kinds)) if kinds else "none",
        grasp_rank=int(getattr(grasp, "rank", -1)),
        timed_out=timed_out,
        seconds=time.perf_counter() - wall0,
        cpu_seconds=time.process_time() - cpu0,
        params=params.to_dict(),
        closing=closing,
    )


def _support_force(mass: float, params: VerificationParameters) -> np.ndarray:
    """The ideal support's force on the object during the hold mode's closing: its weight
    carried, nothing else (zero with gravity off)."""
    return np.array([0.0, 0.0, mass * GRAVITY]) if params.gravity else np.zeros(3)


def _hold_closing(
    run: _Run, grasp: Any, planned_pose: np.ndarray, deadline: float | None
) -> tuple[DirectionResult, bool, set[str]]:
    """The hold mode's closing (module docstring, "Closing"): the hand from the grasp's
    pre-grasp (the plan's, else the default opening) to its grasp posture over
    ``close_time``, then the squeeze command over the first half of ``squeeze_time``, the
    fingers' desired states set at every time step as the pick test sets them, while the
    ideal support carries the object's weight. Returns the phase (the object's motion from
    the planned pose), whether the wall-time deadline stopped it, and the contact models
    seen; the context is left at the squeeze."""
    from pydrake.systems.analysis import Simulator

    params, plant, pc = run.params, run.plant, run.plant_context
    pregrasp, q_pre = _pregrasp(run, grasp)
    _put_hand_at_pregrasp(run, pregrasp, q_pre)
    start_depth = run.penetration(run.context)
    dt = params.time_step
    steps = max(1, round((params.close_time + params.squeeze_time) / dt))
    motion = _PickMotion(
        (("close", 0.0, steps * dt),),
        np.zeros((1, 6)),
        np.zeros(1),
        q_pre,
        run.q0[run.actuator_q],
        run.q_desired,
        params,
    )
    run._set_force(pc, _support_force(run.obj.mass, params))
    simulator = Simulator(run.system.diagram, run.context)
    simulator.Initialize()
    t0 = run.context.get_time()
    every = max(1, round(1.0 / (params.record_rate * dt)))
    desired = plant.get_desired_state_input_port(run.system.hand_instance)
    samples = _Samples(run, run.context, t0, start_depth)
    stopped = False
    samples.record()
    for step in range(1, steps + 1):
        q_hand, v_hand = motion.fingers(step * dt)
        desired.FixValue(pc, np.concatenate([q_hand, v_hand]))
        run._advance(simulator, t0 + step * dt, "the closing")
        if step % every == 0 or step == steps:
            samples.record()
            if deadline is not None and time.perf_counter() > deadline and step < steps:
                stopped = True
                break
    # The squeeze command from here on, exactly as without the closing.
    desired.FixValue(pc, np.concatenate([run.q_desired, np.zeros(len(run.q_desired))]))
    result = _phase_result(
        run,
        "close",
        np.zeros(3),
        samples.trajectory(),
        planned_pose,
        np.zeros(len(run.fingers), bool),
        start_depth,
        samples.max_depth,
        stopped,
        params,
    )
    return result, stopped, samples.kinds


# ------------------------------------------------------------------------------------------
# The pick test (module docstring, "Pick and lift").


def _smoothstep(u: float) -> tuple[float, float]:
    """sigma(u) = 3 u^2 - 2 u^3 for u clamped to [0, 1], and d sigma / du: a move that starts
    and ends at rest."""
    u = min(max(float(u), 0.0), 1.0)
    return 3.0 * u * u - 2.0 * u**3, 6.0 * u - 6.0 * u * u


def default_approach(grasp: Any, standoff: float = 0.10, step: float = 0.005) -> np.ndarray:
    """(K, 4, 4) root poses X_W_root in the object frame from a stand-off to the grasp: the
    grasp's root moved back ``standoff`` along the palm's approach axis (``X_W_palm``'s z, the
    direction the hand moves to reach the object), then forward in steps of at most ``step``;
    the last is ``grasp.X_W_root``. What the pick test uses for a grasp without an approach."""
    X = np.asarray(grasp.X_W_root, float)
    axis = np.asarray(grasp.X_W_palm, float)[:3, 2]
    count = max(1, math.ceil(standoff / step - 1e-9))
    out = np.repeat(X[None], count + 1, axis=0)
    out[:, :3, 3] -= np.linspace(standoff, 0.0, count + 1)[:, None] * axis
    return out


def _base_coordinates(X_ref: np.ndarray, X: np.ndarray) -> np.ndarray:
    """The driven base's joint positions (:data:`drake_grasp.plant.DRIVEN_BASE_JOINTS`) that
    put the root at ``X`` (world) when all zero puts it at ``X_ref``."""
    from pydrake.math import RollPitchYaw, RotationMatrix

    R = RotationMatrix.ProjectToRotationMatrix(X_ref[:3, :3].T @ X[:3, :3])
    roll, pitch, yaw = RollPitchYaw(R).vector()
    return np.array([*(X[:3, 3] - X_ref[:3, 3]), yaw, pitch, roll])


@dataclass(frozen=True)
class _PickMotion:
    """The commanded motion of the pick test on the protocol's clock: the phases and, at any
    time, the driven base's and the finger actuators' desired positions and velocities
    (module docstring, "Pick and lift")."""

    phases: tuple[tuple[str, float, float], ...]
    path: np.ndarray  # (K, 6) the approach waypoints in base coordinates
    arc: np.ndarray  # (K,) path length along them (m; rotations weighted by DRIVEN_BASE_LENGTH)
    q_pre: np.ndarray
    q_grasp: np.ndarray
    q_squeeze: np.ndarray
    params: VerificationParameters

    @classmethod
    def make(
        cls,
        path: np.ndarray,
        q_pre: np.ndarray,
        q_grasp: np.ndarray,
        q_squeeze: np.ndarray,
        params: VerificationParameters,
    ) -> _PickMotion:
        weights = np.array([1.0, 1.0, 1.0, *[DRIVEN_BASE_LENGTH] * 3])
        steps = np.linalg.norm(np.diff(path, axis=0) * weights, axis=1)
        arc = np.concatenate([[0.0], np.cumsum(steps)])
        durations = [
            ("settle", params.settle_time),
            ("approach", max(arc[-1] / params.approach_speed, 10 * params.time_step)),
            ("close", params.close_time + params.squeeze_time),
            ("lift", params.lift_height / params.lift_speed + params.hold_time),
        ]
        if params.shake_axes:
            durations.append(("shake", len(params.shake_axes) * params.shake_period))
        phases, t = [], 0.0
        for name, duration in durations:
            # On the step grid, so that every phase ends on a simulated sample.
            end = round((t + duration) / params.time_step) * params.time_step
            phases.append((name, t, end))
            t = end
        return cls(
            tuple(phases),
            np.asarray(path, float),
            arc,
            np.asarray(q_pre, float),
            np.asarray(q_grasp, float),
            np.asarray(q_squeeze, float),
            params,
        )

    def span(self, name: str) -> tuple[float, float]:
        for phase, t0, t1 in self.phases:
            if phase == name:
                return t0, t1
        return math.inf, math.inf

    def base(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired base positions and velocities at ``t``: at the stand-off while the object
        settles; along the approach waypoints (a smooth start and stop, mean speed
        ``approach_speed``); at the grasp while the fingers close; up ``lift_height`` (smooth,
        mean ``lift_speed``), held; then per shaken axis one period of
        a (1 - cos w tau) / w^2 (peak acceleration a = ``shake_acceleration``)."""
        p = self.params
        a0, a1 = self.span("approach")
        if t <= a0:
            return self.path[0].copy(), np.zeros(6)
        if t < a1 and self.arc[-1] > 0:
            s, ds = _smoothstep((t - a0) / (a1 - a0))
            x = s * self.arc[-1]
            k = int(np.clip(np.searchsorted(self.arc, x, side="right") - 1, 0, len(self.arc) - 2))
            length = self.arc[k + 1] - self.arc[k]
            slope = (self.path[k + 1] - self.path[k]) / length if length > 0 else np.zeros(6)
            q = self.path[k] + slope * (x - self.arc[k])
            return q, slope * ds * self.arc[-1] / (a1 - a0)
        q, v = self.path[-1].copy(), np.zeros(6)
        l0, _ = self.span("lift")
        if t > l0:
            duration = p.lift_height / p.lift_speed
            s, ds = _smoothstep((t - l0) / duration)
            q[2] += p.lift_height * s
            v[2] += p.lift_height * ds / duration
        s0, s1 = self.span("shake")
        if s0 < t <= s1:
            k = min(int((t - s0) // p.shake_period), len(p.shake_axes) - 1)
            tau = min(t - s0 - k * p.shake_period, p.shake_period)
            w = 2.0 * math.pi / p.shake_period
            amplitude = p.shake_acceleration / w**2
            axis = "xyz".index(p.shake_axes[k])
            q[axis] += amplitude * (1.0 - math.cos(w * tau))
            v[axis] += amplitude * w * math.sin(w * tau)
        return q, v

    def fingers(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired finger actuator positions and velocities at ``t``: the pre-grasp until the
        closing; to the grasp posture over ``close_time`` (all fingers together, smooth); then
        the squeeze command over the first half of ``squeeze_time``, held."""
        p = self.params
        c0, _ = self.span("close")
        if t <= c0:
            return self.q_pre.copy(), np.zeros_like(self.q_pre)
        if t < c0 + p.close_time:
            s, ds = _smoothstep((t - c0) / p.close_time)
            delta = self.q_grasp - self.q_pre
            return self.q_pre + s * delta, delta * ds / p.close_time
        ramp = p.squeeze_time / 2.0
        s, ds = _smoothstep((t - c0 - p.close_time) / ramp)
        delta = self.q_squeeze - self.q_grasp
        return self.q_grasp + s * delta, delta * ds / ramp


@dataclass
class _PickRecord:
    """The samples of a pick simulation (world frame), at ``record_rate`` and at every phase's
    end."""

    times: list = field(default_factory=list)
    X_object: list = field(default_factory=list)
    X_root: list = field(default_factory=list)
    joints: list = field(default_factory=list)
    fingers: list = field(default_factory=list)
    on_support: list = field(default_factory=list)
    on_object: list = field(default_factory=list)
    on_world: list = field(default_factory=list)
    depth: list = field(default_factory=list)
    kinds: set = field(default_factory=set)

    def between(self, t0: float, t1: float) -> np.ndarray:
        times = np.asarray(self.times)
        return np.nonzero((times >= t0 - 1e-9) & (times <= t1 + 1e-9))[0]


class _PickSimulation:
    """Steps a pick: at every time step the driven base's and the fingers' desired states from
    :class:`_PickMotion` (the target at the end of the step: SAP's PD is implicit), samples
    recorded at ``record_rate``."""

    def __init__(self, run: _Run, motion: _PickMotion) -> None:
        from pydrake.systems.analysis import Simulator

        self.run, self.motion = run, motion
        self.simulator = Simulator(run.system.diagram, run.context)
        self.simulator.Initialize()
        self.dt = run.params.time_step
        self.every = max(1, round(1.0 / (run.params.record_rate * self.dt)))
        self.step = 0
        self.root = run.plant.GetBodyByName(run.system.hand.root_body, run.system.hand_instance)
        self.record = _PickRecord()
        #: The root's translational velocity after every step of the shake (t, v), for its
        #: measured acceleration.
        self.shake_velocities: list[tuple[float, np.ndarray]] = []
        self._sample()

    def _sample(self) -> None:
        run, pc, r = self.run, self.run.plant_context, self.record
        r.times.append(self.step * self.dt)
        r.X_object.append(run.plant.EvalBodyPoseInWorld(pc, run.system.object_body).GetAsMatrix4())
        r.X_root.append(run.plant.EvalBodyPoseInWorld(pc, self.root).GetAsMatrix4())
        r.joints.append(run.plant.GetPositions(pc)[run.hand_q_index].copy())
        touching, kind = run.contacts(pc)
        if kind != "none":
            r.kinds.update(kind.split("+"))
        support, on_object, on_world = run.scene_contacts(pc)
        r.fingers.append(touching)
        r.on_support.append(support)
        r.on_object.append(on_object)
        r.on_world.append(on_world)
        r.depth.append(run.penetration(run.context))

    def advance(self, t_end: float, label: str, deadline: float | None) -> bool:
        """Simulate to ``t_end``; True when the wall-time ``deadline`` stopped it first."""
        run, pc = self.run, self.run.plant_context
        plant, system = run.plant, run.system
        last = round(t_end / self.dt)
        while self.step < last:
            self.step += 1
            t = self.step * self.dt
            q_base, v_base = self.motion.base(t)
            q_hand, v_hand = self.motion.fingers(t)
            plant.get_desired_state_input_port(system.base_instance).FixValue(
                pc, np.concatenate([q_base, v_base])
            )
            plant.get_desired_state_input_port(system.hand_instance).FixValue(
                pc, np.concatenate([q_hand, v_hand])
            )
            try:
                self.simulator.AdvanceTo(t)
            except RuntimeError as error:
                raise SimulationDivergedError(
                    f"the pick simulation failed during the {label} at t = {t:.3f} s: "
                    f"{str(error).splitlines()[0]}"
                ) from error
            if label == "shake":
                self.shake_velocities.append(
                    (t, plant.EvalBodySpatialVelocityInWorld(pc, self.root).translational().copy())
                )
            if self.step % self.every == 0 or self.step == last:
                run.check_state(run.context, t, f"the {label}")
                self._sample()
                if deadline is not None and time.perf_counter() > deadline:
                    return True
        return False


def _motion(X: np.ndarray, X0: np.ndarray, com: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For poses ``X`` (T, 4, 4) of the object in some frame and a reference ``X0``: the CoG's
    displacement (T,) (m) and the rotation angle (T,) (degrees) from ``X0``."""
    c = X[:, :3, :3] @ com + X[:, :3, 3]
    c0 = X0[:3, :3] @ com + X0[:3, 3]
    R = np.einsum("ji,tjk->tik", X0[:3, :3], X[:, :3, :3])
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return np.linalg.norm(c - c0, axis=1), np.degrees(np.arccos(cos))


def _pose7(X: np.ndarray) -> np.ndarray:
    """(T, 4, 4) -> (T, 7) quaternion w, x, y, z then position."""
    from pydrake.common.eigen_geometry import Quaternion  # noqa: F401 (the type it returns)
    from pydrake.math import RotationMatrix

    out = np.zeros((len(X), 7))
    for k, M in enumerate(X):
        q = RotationMatrix.ProjectToRotationMatrix(M[:3, :3]).ToQuaternion()
        out[k] = [q.w(), q.x(), q.y(), q.z(), *M[:3, 3]]
    return out


class _PickTest:
    """One grasp's pick test: the run, the commanded motion, the simulation and the phases'
    verdicts (module docstring, "Pick and lift")."""

    def __init__(self, run: _Run, motion: _PickMotion, X_WO: np.ndarray) -> None:
        self.run, self.motion, self.X_WO = run, motion, X_WO
        self.params = run.params
        self.sim = _PickSimulation(run, motion)
        self.com = np.asarray(run.obj.com, float)
        hand, plant = run.system.hand, run.plant
        finger_of = {b: f.name for f in hand.fingers for b in f.chain_bodies}
        self.body_label = {}
        for i in run.hand_bodies:
            name = plant.get_body(_body_index(i)).name()
            self.body_label[i] = f"{finger_of[name]} ({name})" if name in finger_of else name
        self.touched_table: set[str] = set()

    def arrays(self, index: np.ndarray) -> tuple[np.ndarray, ...]:
        r = self.sim.record
        return (
            np.asarray(r.times)[index],
            np.asarray(r.X_object)[index],
            np.asarray(r.X_root)[index],
            np.asarray(r.fingers, bool)[index],
        )

    def trajectory(self, index: np.ndarray, t0: float) -> Trajectory:
        """The samples ``index`` in the planned object frame (the object's initial pose is
        the identity), times from ``t0``."""
        times, X_obj, X_root, fingers = self.arrays(index)
        X_OW = np.linalg.inv(self.X_WO)
        return Trajectory(
            times - t0,
            _pose7(X_OW @ X_obj),
            np.asarray(self.sim.record.joints)[index],
            fingers,
            root_pose=_pose7(X_OW @ X_root),
        )

    def phase(self, name: str, deadline: float | None) -> tuple[DirectionResult, dict]:
        """Simulate phase ``name`` and judge it; its result and the numbers for the report."""
        t0, t1 = self.motion.span(name)
        stopped = self.sim.advance(t1, name, deadline)
        index = self.sim.record.between(t0, t1)
        times, X_obj, X_root, fingers = self.arrays(index)
        r, p = self.sim.record, self.params
        if name in ("settle", "approach", "close"):  # in the world, from the phase's start
            translation, rotation = _motion(X_obj, X_obj[0], self.com)
            for k in index:
                self.touched_table |= {self.body_label[b] for b in r.on_world[k]}
        else:  # relative to the palm, from the lift's start
            start = self.sim.record.between(*self.motion.span("lift"))[0]
            X_in_palm = np.linalg.inv(X_root) @ X_obj
            X0 = np.linalg.inv(r.X_root[start]) @ r.X_object[start]
            translation, rotation = _motion(X_in_palm, X0, self.com)
        extra: dict = {}
        moved = float(translation.max()) >= p.max_translation
        turned = float(rotation.max()) >= p.max_rotation_deg
        passed = not (moved or turned or stopped)
        start_contacts = fingers[0]
        if name == "close":
            start_contacts = fingers.any(axis=0)
        lost, lost_times = _lost_contacts(self.run.fingers, start_contacts, fingers, times - t0)
        no_contact = tuple(n for k, n in enumerate(self.run.fingers) if not start_contacts[k])
        what = f"{1000 * translation.max():.0f} mm and turned {rotation.max():.0f} deg"
        if name in ("settle", "approach"):
            reason = (
                f"the object did not rest on the table: moved {what} while settling"
                if name == "settle"
                else f"knocked the object during the approach: moved {what}"
            )
            touched = [k for k in index if r.on_object[k]]
            if touched:
                first = touched[0]
                labels = sorted(self.body_label[b] for b in r.on_object[first])
                reason += f"; first touched by {_names(labels)} after {r.times[first] - t0:.2f} s"
        elif name == "close":
            reason = f"the closing moved the object {what}"
        else:
            lifted = (
                not r.on_support[index[-1]]
                and (r.X_object[index[-1]] @ [*self.com, 1.0])[2]
                - (self.X_WO @ [*self.com, 1.0])[2]
                > p.lift_height / 2.0
            )
            extra["lifted"] = lifted
            passed = passed and lifted
            relative = f"moved {what} relative to the palm"
            if name == "lift":
                reason = "slipped during the lift: " + (
                    relative if lifted else f"the object stayed on the table ({relative})"
                )
            else:
                over = np.nonzero(
                    (translation >= p.max_translation) | (rotation >= p.max_rotation_deg)
                )[0]
                when = times[over[0]] - t0 if len(over) else times[-1] - t0
                reason = (
                    f"dropped in the shake along {self._shaken_axis(when)} after "
                    f"{when:.2f} s: "
                    + (relative if lifted else f"the object fell on the table ({relative})")
                )
        if lost:
            first = int(np.argmin(lost_times))
            into = (
                f" into the shake (along {self._shaken_axis(lost_times[first])})"
                if name == "shake"
                else f" into the {name}"
            )
            reason += f"; {lost[first]} lost contact {lost_times[first]:.2f} s{into}"
            if len(lost) > 1:
                reason += f" (then {_names([n for n in lost if n != lost[first]])})"
        elif name in ("lift", "shake") and moved and not no_contact:
            reason += "; every finger kept contact"
        if stopped:
            reason = f"time cap reached during the {name}; " + reason
        extra.update(translation=float(translation.max()), rotation=float(rotation.max()))
        if name == "shake":
            extra["acceleration"] = self._shake_acceleration()
        depth = np.asarray(r.depth)[index]
        return DirectionResult(
            direction=name,
            force=np.zeros(3),
            passed=passed,
            translation=float(translation.max()),
            rotation_deg=float(rotation.max()),
            final_translation=float(translation[-1]),
            lost_contact=tuple(lost),
            lost_contact_times=tuple(lost_times),
            no_contact=no_contact,
            initial_penetration=float(depth[0]),
            max_penetration=float(depth.max()),
            reason="" if passed else reason,
            trajectory=self.trajectory(index, t0),
        ), extra

    def _shaken_axis(self, tau: float) -> str:
        """The axis shaken ``tau`` seconds into the shake."""
        p = self.params
        return p.shake_axes[min(int(tau // p.shake_period), len(p.shake_axes) - 1)]

    def _shake_acceleration(self) -> float:
        """The smallest over the shaken axes of the palm's peak acceleration along that axis
        (m/s^2), from the root's velocity after every time step of the shake."""
        p = self.params
        samples = self.sim.shake_velocities
        if len(samples) < 2:
            return math.nan
        times = np.array([t for t, _ in samples])
        velocity = np.array([v for _, v in samples])
        acceleration = np.diff(velocity, axis=0) / np.diff(times)[:, None]
        tau = times[1:] - self.motion.span("shake")[0]
        peaks = []
        for k, axis in enumerate(p.shake_axes):
            inside = (tau > k * p.shake_period) & (tau <= (k + 1) * p.shake_period)
            if inside.any():
                peaks.append(float(np.abs(acceleration[inside, "xyz".index(axis)]).max()))
        return min(peaks) if peaks else math.nan


def _body_index(i: int) -> Any:
    from pydrake.multibody.tree import BodyIndex

    return BodyIndex(int(i))


def _lost_contacts(
    names: Sequence[str], start: np.ndarray, contacts: np.ndarray, times: np.ndarray
) -> tuple[list[str], list[float]]:
    """The fingers touching at the start (``start``) and not at the end of ``contacts``
    (T, n), with the time each lost contact for good."""
    lost, lost_times = [], []
    for k, name in enumerate(names):
        if start[k] and not contacts[-1, k]:
            touching = np.nonzero(contacts[:, k])[0]
            last = int(touching[-1]) if len(touching) else 0
            lost.append(name)
            lost_times.append(float(times[min(last + 1, len(times) - 1)]))
    return lost, lost_times


def _not_simulated(name: str, reason: str, nj: int, n: int) -> DirectionResult:
    """A pick phase that was not simulated (its trajectory has a root-pose track)."""
    return DirectionResult.not_simulated(name, reason, nj, n, root_pose=True)


def _resting_on_pieces(obj: GraspObject, scene: Scene) -> np.ndarray:
    """``scene.X_WO`` moved along z so that the object's simulated collision geometry (its
    convex pieces) touches the table: the scene rests the mesh, the plant collides with the
    pieces (which may reach a little below or above the mesh)."""
    from .decomposition import convex_pieces

    X = np.array(scene.X_WO, float)
    pieces = convex_pieces(obj.mesh, obj.mesh_hash or None, None, use_cache=True).pieces
    low = min(float((np.asarray(v, float) @ X[:3, :3].T + X[:3, 3])[:, 2].min()) for v in pieces)
    X[2, 3] += scene.table_height - low
    return X


def _pick_system(
    hand: HandDescription,
    obj: GraspObject,
    params: VerificationParameters,
    friction: float,
    contact: str,
    scene: Scene,
    X_WO: np.ndarray,
    X_ref: np.ndarray,
) -> HandObjectPlant:
    """The pick test's plant (cached like :func:`_system`): the object free at ``X_WO``, the
    scene's table and obstacles welded, the hand on a driven base whose zero is ``X_ref``."""
    key = (
        "pick",
        *_plant_key(hand, obj, params, friction, contact),
        params.base_bandwidth,
        X_WO.tobytes(),
        X_ref.tobytes(),
        json.dumps(jsonable(scene.to_dict())),
    )
    if key not in _SYSTEMS:
        if len(_SYSTEMS) > 8:
            _SYSTEMS.pop(next(iter(_SYSTEMS)))
        _SYSTEMS[key] = build_plant(
            hand,
            obj,
            time_step=params.time_step,
            friction=friction,
            object_free=True,
            X_WO=X_WO,
            gravity=params.gravity,
            gain_angle=params.gain_angle,
            override_gains=params.controller_gains == "effort",
            hydroelastic_tips=contact == "hydroelastic",
            tip_hydroelastic_modulus=params.tip_hydroelastic_modulus,
            scene=scene.in_world_frame(),
            driven_base=X_ref,
            driven_base_bandwidth=params.base_bandwidth,
        )
    return _SYSTEMS[key]


def _actuator_positions(run: _Run, joints: np.ndarray) -> np.ndarray:
    """The hand actuators' positions for hand joints ``joints`` (``joint_names`` order)."""
    q = run.q0.copy()
    q[run.hand_q_index] = np.asarray(joints, float)
    return q[run.actuator_q]


def _pregrasp(run: _Run, grasp: Any) -> tuple[np.ndarray, np.ndarray]:
    """The grasp's pre-grasp: its hand joints (``joint_names`` order; empty when the plan has
    none) and the actuator positions the closing starts from (those joints', else
    :func:`_default_pregrasp`)."""
    pregrasp = np.asarray(getattr(grasp, "pregrasp_joint_positions", np.zeros(0)), float)
    if len(pregrasp):
        return pregrasp, _actuator_positions(run, pregrasp)
    return pregrasp, _default_pregrasp(run, run.params.pregrasp_opening)


def _put_hand_at_pregrasp(run: _Run, pregrasp: np.ndarray, q_pre: np.ndarray) -> None:
    """The hand at the pre-grasp of :func:`_pregrasp` in the run's context (the plan's joints,
    else the actuator positions with their followers and linkages), every velocity zero."""
    plant = run.plant
    if len(pregrasp):
        q = plant.GetPositions(run.plant_context).copy()
        q[run.hand_q_index] = pregrasp
        plant.SetPositions(run.plant_context, q)
    else:
        _set_hand_from_actuators(run, q_pre)
    plant.SetVelocities(run.plant_context, np.zeros(plant.num_velocities()))


def _default_pregrasp(run: _Run, opening: float) -> np.ndarray:
    """The pre-grasp for a grasp without one, as actuator positions: each grasp finger opened
    by ``opening`` (m) along its outward contact normal, to first order (the least joint
    motion that moves its fingertip contact point there, through the fingertip Jacobian at the
    grasp), clipped to the joint limits; other fingers stay."""
    q = run.q0[run.actuator_q].copy()
    for J, n in zip(run.jacobians, run.normals, strict=True):
        columns = np.any(np.abs(J) > 1e-12, axis=0)
        if columns.any():
            q[columns] += np.linalg.lstsq(J[:, columns], opening * n, rcond=None)[0]
    return np.clip(q, run.lower, run.upper)


def _set_hand_from_actuators(run: _Run, q_actuators: np.ndarray) -> None:
    """Put the hand's joints at actuator positions ``q_actuators`` (followers of couplings
    with their leaders, a linkage's passive joints solved) in the run's context."""
    hand, plant = run.system.hand, run.plant
    q = plant.GetPositions(run.plant_context).copy()
    q[run.actuator_q] = q_actuators
    hand_q = q[run.hand_q_index]
    if hand.couplings:
        B, b = hand.coupling_matrix()
        hand_q = B @ hand_q[hand.independent_joints] + b
    q[run.hand_q_index] = hand_q
    if hand.model_facts.closures:
        from drake_grasp.hands.linkages import LinkageSolver, passive_linkage_joints

        passive = passive_linkage_joints(plant, run.system.hand_instance, hand)
        scratch = plant.CreateDefaultContext()
        q = LinkageSolver(
            plant, scratch, run.system.hand_instance, hand.model_facts.closures, passive
        ).solve(q)
    plant.SetPositions(run.plant_context, q)


def _verify_pick(
    hand: HandDescription,
    obj: GraspObject,
    grasp: Any,
    params: VerificationParameters,
    mu: float,
    scene: Scene | None,
) -> VerificationResult:
    """The pick test of ``grasp`` (module docstring, "Pick and lift")."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    deadline = wall0 + params.wall_time_limit if params.wall_time_limit else None
    scene_source = "plan"
    if scene is None:
        scene, scene_source = resting_scene(obj), "resting"
    if scene.table_height is None:
        raise InvalidParameterError("the pick test needs a scene with a table")
    X_WO = _resting_on_pieces(obj, scene)
    X_ref = X_WO @ np.asarray(grasp.X_W_root, float)
    contact = contact_for(params, len(grasp.fingers))
    system = _pick_system(hand, obj, params, mu, contact, scene, X_WO, X_ref)
    run = _Run(system, obj, grasp, params, X_WO=X_WO)

    approach = np.asarray(getattr(grasp, "approach", np.zeros((0, 4, 4))), float)
    approach_source = "plan" if len(approach) else "default"
    if not len(approach):
        approach = default_approach(grasp, params.standoff, params.approach_step)
    pregrasp, q_pre = _pregrasp(run, grasp)
    pregrasp_source = "plan" if len(pregrasp) else "default"
    path = np.array([_base_coordinates(X_ref, X_WO @ X) for X in approach])
    motion = _PickMotion.make(path, q_pre, run.q0[run.actuator_q], run.q_desired, params)

    # The start: the hand at the stand-off in its pre-grasp, the object resting.
    plant = run.plant
    base = [
        plant.get_joint_actuator(i).joint()
        for i in plant.GetJointActuatorIndices(system.base_instance)
    ]
    q = plant.GetPositions(run.plant_context).copy()
    for joint, value in zip(base, path[0], strict=True):
        q[joint.position_start()] = value
    plant.SetPositions(run.plant_context, q)
    _put_hand_at_pregrasp(run, pregrasp, q_pre)

    test = _PickTest(run, motion, X_WO)
    phases: list[DirectionResult] = []
    numbers: dict[str, dict] = {}
    failed = ""
    nj, n = len(hand.joint_names), len(run.fingers)
    for name, _, _ in motion.phases:
        if failed:
            phases.append(_not_simulated(name, f"not simulated: the {failed} failed", nj, n))
            continue
        result, extra = test.phase(name, deadline)
        phases.append(result)
        numbers[name] = extra
        if not result.passed:
            failed = name
    # A finger that never touched the object from the closing on is named in the reason.
    record = test.sim.record
    closing = record.between(motion.span("close")[0], math.inf)
    never = [
        f
        for k, f in enumerate(run.fingers)
        if closing.size and not np.asarray(record.fingers, bool)[closing, k].any()
    ]
    reason = next((d.reason for d in phases if not d.passed), "")
    if reason and never and failed in ("lift", "shake"):
        reason += f"; no contact: {_names(never)} never touched the object"
    if reason and test.touched_table:
        reason += f"; the hand touched the table ({_names(sorted(test.touched_table))})"
    if reason:
        reason += _squeeze_cap_note(run)

    def number(phase: str, key: str) -> float:
        return float(numbers.get(phase, {}).get(key, math.nan))

    lifted = [numbers[p]["lifted"] for p in ("lift", "shake") if p in numbers]
    report = PickReport(
        X_WO=X_WO,
        scene=scene_source,
        pregrasp=pregrasp_source,
        approach=approach_source,
        approach_translation=number("approach", "translation"),
        approach_rotation_deg=number("approach", "rotation"),
        closing_translation=number("close", "translation"),
        closing_rotation_deg=number("close", "rotation"),
        lifted=bool(lifted) and all(lifted),
        lift_translation=number("lift", "translation"),
        lift_rotation_deg=number("lift", "rotation"),
        shake_translation=number("shake", "translation"),
        shake_rotation_deg=number("shake", "rotation"),
        shake_acceleration=number("shake", "acceleration"),
        failed_phase=failed,
        hand_touched_table=tuple(sorted(test.touched_table)),
        phase_times={name: [t0, t1] for name, t0, t1 in motion.phases},
    )
    depths = [d.max_penetration for d in phases if math.isfinite(d.max_penetration)]
    kinds = record.kinds
    return VerificationResult(
        passed=not failed,
        reason=reason,
        settle=phases[0],
        directions=tuple(phases[1:]),
        fingers=run.fingers,
        joint_names=tuple(hand.joint_names),
        X_W_root=np.asarray(grasp.X_W_root, float),
        initial_penetration=run.initial_penetration,
        max_penetration=float(max(depths)) if depths else math.nan,
        squeeze_force=run.squeeze,
        force_magnitude=0.0,
        squeeze_forces=np.asarray(run.squeeze_forces, float),
        squeeze_limit=run.squeeze_limit,
        friction=float(mu),
        contact_model="+".join(sorted(kinds)) if kinds else "none",
        grasp_rank=int(getattr(grasp, "rank", -1)),
        timed_out=any(d.reason.startswith("time cap") for d in phases),
        seconds=time.perf_counter() - wall0,
        cpu_seconds=time.process_time() - cpu0,
        params=params.to_dict(),
        disturbance="",
        mode="pick",
        pick=report,
    )


def contact_model_in_use(results: Sequence[VerificationResult]) -> str:
    """The contact models Drake produced over ``results`` ("point", "hydroelastic", ...)."""
    kinds = set()
    for r in results:
        if r.contact_model != "none":
            kinds.update(r.contact_model.split("+"))
    return "+".join(sorted(kinds)) if kinds else "none"


# ------------------------------------------------------------------------------------------
# Plans.


def hand_and_object_for(
    result: Any,
    hand: HandDescription | str | Path | None = None,
    obj: GraspObject | str | Path | None = None,
) -> tuple[HandDescription, GraspObject]:
    """The hand and object of a :class:`~drake_grasp.planner.PlanResult`: the given ones, or
    reloaded from ``hand_info["model_path"]`` and ``object_info["source"]`` with the stored
    mass and (overridden) CoG. Raises InvalidParameterError when they cannot be found or the
    object's mesh hash differs from the plan's."""
    info = result.object_info
    if hand is None:
        path = result.hand_info.get("model_path")
        if not path or not Path(path).exists():
            raise InvalidParameterError(
                f"the plan's hand model {path!r} is not available; give --hand"
            )
        hand = path
    hand = hand if isinstance(hand, HandDescription) else load_hand(hand)
    if not isinstance(obj, GraspObject):
        source = obj if obj is not None else info.get("source")
        if not source or not Path(source).exists():
            raise InvalidParameterError(
                f"the plan's object {source!r} is not available; give --object"
            )
        com = info.get("com") if info.get("com_is_override") else None
        obj = load_object(source, mass=info.get("mass"), com=com)
        expected = info.get("mesh_hash")
        if expected and obj.mesh_hash and expected != obj.mesh_hash:
            raise InvalidParameterError(
                f"the object {source} is not the planned one (mesh hash {obj.mesh_hash[:10]} "
                f"differs from {expected[:10]}); pass the same mesh and --scale"
            )
    return hand, obj


def verify_result(
    result: Any,
    hand: HandDescription | str | Path | None = None,
    obj: GraspObject | str | Path | None = None,
    params: VerificationParameters | None = None,
    *,
    grasps: Sequence[Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
    mode: str | None = None,
    scene: Scene | None = None,
) -> list[VerificationResult]:
    """Verify every grasp of a :class:`~drake_grasp.planner.PlanResult` (or ``grasps``, e.g.
    a baseline's), in order: one :class:`VerificationResult` per grasp. A grasp whose
    simulation raises (:data:`SIMULATION_FAILURES`: :class:`SimulationDivergedError`, Drake's
    errors) gets a failed result, reason "simulation failed: <error's first line>"
    (:func:`failed_verification`), and the others are still verified. The simulated friction
    defaults to the plan's. ``result`` may also be a :class:`~drake_grasp.planner.GraspPlanner`
    (its hand and friction are used; give ``obj`` and ``grasps``) or None (give ``hand``,
    ``obj`` and ``grasps``). ``mode``: "hold" or "pick" (module docstring); None: "pick" when
    the plan has a scene (``result.scene``, or ``scene``), else "hold"."""
    friction = None
    scene = scene if scene is not None else getattr(result, "scene", None)
    mode = resolve_mode(mode, scene)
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
            verification = verify_grasp(
                hand, obj, grasp, params, friction=friction, mode=mode, scene=scene
            )
        except SIMULATION_FAILURES as error:
            if isinstance(error, DrakeGraspError) and not isinstance(
                error, SimulationDivergedError
            ):
                raise  # bad input (the hand, the parameters), the same for every grasp
            verification = failed_verification(
                hand,
                obj,
                grasp,
                params,
                f"simulation failed: {_first_line(error)}",
                friction=friction,
                seconds=time.perf_counter() - wall0,
                cpu_seconds=time.process_time() - cpu0,
                mode=mode,
            )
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


def verify(
    result: Any,
    params: VerificationParameters | None = None,
    *,
    hand: HandDescription | str | Path | None = None,
    obj: GraspObject | str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    mode: str | None = None,
) -> list[VerificationResult]:
    """Verify every grasp of a plan result in the Drake simulation (module docstring: the
    protocol): one :class:`VerificationResult` per grasp, in order (:func:`verify_result`).
    The hand and the object default to the ones the result names (its model path and object
    source); pass them when the result was planned on objects built in memory.
    ``result.with_verifications(verdicts)`` is the result with each verdict next to its grasp
    (what ``to_json`` then writes). ``mode``: "pick" (the default for a plan made on a
    table, ``result.scene``) or "hold" (the default without a scene)."""
    if not hasattr(result, "grasps") or hasattr(result, "plan"):
        raise InvalidParameterError("verify: give a PlanResult (GraspPlanner.plan's answer)")
    return verify_result(result, hand, obj, params, progress=progress, mode=mode)


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    line = text.splitlines()[0] if text else ""
    return f"{type(error).__name__}: {line}" if line else type(error).__name__


def failed_verification(
    hand: HandDescription,
    obj: GraspObject,
    grasp: Any,
    params: VerificationParameters | None,
    reason: str,
    *,
    friction: float | None = None,
    seconds: float = 0.0,
    cpu_seconds: float = 0.0,
    mode: str = "hold",
) -> VerificationResult:
    """A failed :class:`VerificationResult` for ``grasp`` of ``hand`` on ``obj`` whose
    simulation could not run (``reason``, e.g. "simulation failed: RuntimeError: ..."): the
    settling and every direction of ``params`` failed with that reason, not simulated (NaN
    motion and penetration, empty trajectories, zero squeeze), the disturbance ``params``
    gives for the object's mass, ``contact_model`` "none", the friction :func:`verify_grasp`
    would have used; ``mode="pick"``: every pick phase failed so (NaN motion in the
    :class:`PickReport`)."""
    params = params or VerificationParameters()
    mu = (
        params.friction
        if params.friction is not None
        else (friction if friction is not None else 0.5)
    )
    fingers = tuple(getattr(grasp, "fingers", ()))
    nj = len(hand.joint_names)

    def not_simulated(label: str, force: np.ndarray) -> DirectionResult:
        return DirectionResult.not_simulated(label, reason, nj, len(fingers), force=force)

    magnitude = params.force_magnitude(obj.mass)
    if mode == "pick":
        phases = [_not_simulated(name, reason, nj, len(fingers)) for name in PICK_PHASES]
        nan = math.nan
        report = PickReport(
            X_WO=np.eye(4),
            scene="",
            pregrasp="",
            approach="",
            approach_translation=nan,
            approach_rotation_deg=nan,
            closing_translation=nan,
            closing_rotation_deg=nan,
            lifted=False,
            lift_translation=nan,
            lift_rotation_deg=nan,
            shake_translation=nan,
            shake_rotation_deg=nan,
            shake_acceleration=nan,
            failed_phase="simulation",
            hand_touched_table=(),
            phase_times={},
        )
        return VerificationResult(
            passed=False,
            reason=reason,
            settle=phases[0],
            directions=tuple(phases[1:]),
            fingers=fingers,
            joint_names=tuple(hand.joint_names),
            X_W_root=np.asarray(getattr(grasp, "X_W_root", np.eye(4)), float),
            initial_penetration=math.nan,
            max_penetration=math.nan,
            squeeze_force=0.0,
            force_magnitude=0.0,
            squeeze_forces=np.zeros((len(fingers), 3)),
            squeeze_limit="",
            friction=float(mu),
            contact_model="none",
            grasp_rank=int(getattr(grasp, "rank", -1)),
            timed_out=False,
            seconds=float(seconds),
            cpu_seconds=float(cpu_seconds),
            params=params.to_dict(),
            disturbance="",
            mode="pick",
            pick=report,
        )
    return VerificationResult(
        passed=False,
        reason=reason,
        settle=not_simulated("settle", np.zeros(3)),
        directions=tuple(
            dataclasses.replace(not_simulated(label, push), net_force=net)
            for label in params.directions
            for push, net in [params.disturbance(obj.mass, label)]
        ),
        fingers=fingers,
        joint_names=tuple(hand.joint_names),
        X_W_root=np.asarray(getattr(grasp, "X_W_root", np.eye(4)), float),
        initial_penetration=math.nan,
        max_penetration=math.nan,
        squeeze_force=0.0,
        force_magnitude=magnitude,
        squeeze_forces=np.zeros((len(fingers), 3)),
        squeeze_limit="",
        friction=float(mu),
        contact_model="none",
        grasp_rank=int(getattr(grasp, "rank", -1)),
        timed_out=False,
        seconds=float(seconds),
        cpu_seconds=float(cpu_seconds),
        params=params.to_dict(),
    )


def verifications_to_json(
    results: Sequence[VerificationResult], path: str | Path | None = None, **extra: Any
) -> str:
    """JSON of a list of verifications (``{"format", "verifications": [...], **extra}``)."""
    text = json.dumps(
        {
            "format": VERIFICATION_FORMAT,
            **extra,
            "verifications": [jsonable(r.to_dict()) for r in results],
        },
        allow_nan=True,
    )
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, text)  # a failed write keeps the previous file
    return text


def load_verifications(path: str | Path) -> list[VerificationResult]:
    """Read the file ``path`` written by :func:`verifications_to_json`. Raises ResultFileError
    for a missing, unreadable or invalid file, naming what is wrong (JSON text given as the
    path too: :func:`verifications_from_json` reads text)."""
    from .result_schema import read_document

    data, label = read_document(path, "verification", "verifications_from_json")
    return _verifications_from_dict(data, label)


def verifications_from_json(text: str) -> list[VerificationResult]:
    """The verifications of the JSON text :func:`verifications_to_json` returned;
    ResultFileError when it is not a valid verification document."""
    from .result_schema import parse_document

    return _verifications_from_dict(parse_document(text, "verification"), "the JSON text")


def _verifications_from_dict(data: Any, label: str) -> list[VerificationResult]:
    """The verifications of a :func:`verifications_to_json` document, validated whole."""
    from .result_schema import VerificationFileSchema, check_format, validate

    what = "drake_grasp verification file"
    check_format(data, VERIFICATION_FORMAT, label, what)
    validate(VerificationFileSchema, data, label, what)
    results = []
    for k, entry in enumerate(data["verifications"]):
        try:
            results.append(VerificationResult.from_dict(entry))
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            raise ResultFileError(
                f"{label} is not a valid {what}: verifications.{k}: {type(error).__name__}: {error}"
            ) from None
    return results


#: The command-line functions that lived here before the CLI layer took them
#: (:mod:`drake_grasp.cli_verify`): still resolved, with a DeprecationWarning.
_MOVED_TO_CLI = (
    "add_verify_arguments",
    "add_verify_command",
    "parameters_from_args",
    "run_verify_command",
    "verify_and_report",
)


__getattr__ = moved_to(__name__, _MOVED_TO_CLI, "drake_grasp.cli_verify")


__all__ = [
    "DIRECTIONS",
    "DISTURBANCE_CONVENTION",
    "MODES",
    "DirectionResult",
    "PickReport",
    "SimulationDivergedError",
    "Trajectory",
    "VerificationParameters",
    "VerificationResult",
    "contact_model_in_use",
    "default_approach",
    "hand_and_object_for",
    "load_verifications",
    "resolve_mode",
    "verifications_from_json",
    "verifications_to_json",
    "verify",
    "verify_grasp",
    "verify_result",
]


if __name__ == "__main__":  # a library module: say where the command is
    sys.exit(
        "drake_grasp.simulate is the simulation library; the command is "
        "'drake-grasp verify RESULT.json' (drake_grasp.cli_verify)"
    )
