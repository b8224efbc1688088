"""The grasp planner: the contact pipeline's ranked candidates refined by Drake programs
(METHOD part B): inverse kinematics for a hand posture, then the contact-wrench optimization
for the contact forces, then the final choice.

    planner = GraspPlanner("models/sdf/human_hand.sdf")
    result = planner.plan("mug.obj", n_fingers=3, num_grasps=5, seed=0)
    result.grasps[0].joint_positions, result.grasps[0].X_W_palm, result.grasps[0].forces

For each candidate, best first: IK (:mod:`drake_grasp.ik`); at the achieved contacts the
friction-cone SOCP over the design loads (the weight; a net k m g along each axis direction,
the hold test's cases; in a scene also the weight plus m a along each world axis, what the
pick test's lift and shake meet; the weight plus a torque:
:func:`~drake_grasp.wrench.held_load_set`), its margin against the per-finger force limit,
the joint torques
tau = J^T f against the hand's effort limits (a grasp that needs more than
``max_torque_ratio`` of them is rejected: the hand could not hold the object); the
Ferrari-Canny epsilon at the achieved contacts; the kinematic indices. Candidates are refined
until ``num_grasps`` pass, and the passed grasps are ordered by a score that combines epsilon,
the wrench margin, the manipulability and the distance from joint limits **[ours]**: the
geometric mean of each index divided by its best value among the refined grasps (the
joint-limit index as is), with torque-limited grasps (when kept) last.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from ._files import atomic_write
from ._json import jsonable
from ._validate import require_int, require_seed
from ._version import __version__ as _version
from .approach import Approach, ApproachParameters, closing_blocked, plan_approach
from .decomposition import (
    DecompositionTimeoutError,
    collect_finished,
    convex_pieces,
    hull_gaps,
    hull_pieces,
    is_convex,
    start_decomposition,
)
from .errors import InvalidParameterError, ResultFileError
from .hands import HandDescription, load_hand
from .hands.hand_parameters import pad_alignment_limits, pad_reach_beyond_contact
from .ik import (
    HandIK,
    IKParameters,
    IKResult,
    KinematicIndices,
    closing_postures,
    fingertip_offsets,
    kinematic_indices,
    pad_tilt_deg,
)
from .objects import GraspObject, load_object
from .parameters import HandParameters, PipelineParameters
from .pipeline import ContactPlanner, PlanReport
from .plant import HandObjectPlant, build_plant
from .quality import force_closure_epsilon, narrowed_friction
from .ranking import ContactGrasp
from .reach import Screen
from .scene import Scene
from .wrench import (
    WrenchResult,
    balanced_squeeze,
    held_load_set,
    joint_torques,
    largest_load_force,
    optimize_contact_forces,
    squeeze_to_hold,
)

RESULT_FORMAT = "drake_grasp.PlanResult/1"


@dataclass(frozen=True)
class PlannerParameters:
    """The parameters of :class:`GraspPlanner` **[ours]** (``PlannerConfig`` is its old name,
    still accepted).

    Attributes:
        pipeline: the contact pipeline's parameters (friction, bands, ...); its ``num_grasps``
            is replaced by ``num_grasps * candidates_per_grasp`` when planning, and at most 2
            candidates per thumb region are taken unless it sets another limit.
        ik: inverse-kinematics parameters.
        candidates_per_grasp: contact candidates taken from the pipeline per wanted grasp.
        max_candidates: when too few of those refine, more are taken, up to this many.
        max_finger_force: per-finger normal-force limit (N) for the wrench margin.
        torque_arm: lever arm (m) of the disturbance torques m g * arm.
        push_factor: k of the design loads: the contact forces must hold a net k m g along
            each axis direction (the hold test's cases) and the weight plus the torques
            (:func:`~drake_grasp.wrench.held_load_set`), the loads the physics verification
            applies with the same k.
        pick_acceleration: in a scene, the design loads also hold the weight plus m a along
            each of the world's +-x, +-y, +-z with a this acceleration (m/s^2): the pick
            test's lift and shake (``VerificationParameters.shake_acceleration``, 2 m/s^2).
        max_torque_ratio: a grasp whose joint torques exceed this fraction of the hand's
            effort limits, for the design loads or for its squeeze, is rejected (the hand
            could not hold the object); None keeps such grasps, ranked after the others.
        squeeze_safety: the squeeze checked against the effort limits: balanced forces
            (:func:`~drake_grasp.wrench.balanced_squeeze`) with the mean normal force of
            :func:`~drake_grasp.wrench.squeeze_to_hold`: at least squeeze_safety F / (mu n),
            what friction mu needs to carry F, the largest net force of the design loads
            (k m g free-floating; in a scene also the weight plus m a, up to m (g + a)), with
            this safety factor, and at least the mean of the per-finger largest normal forces the
            contact-force program needs for the design loads. A fingertip grasp held by a
            position-controlled hand carries a load through its preload, so the hand must be
            able to press this hard in balance.
        spacing_clearance: added to 2 r_f as the smallest spacing of adjacent fingertips, so
            neighbouring fingertip spheres keep the IK's minimum distance.
        aperture_fraction: the contact pipeline uses this fraction of the hand's derived
            maximum aperture: the derived value is the span with the fingers spread flat,
            where no fingertip grasp is comfortable. None (the default): 0.6, or 1.0 for a
            gripper (``hand.detection["palm_normal"] == "gripper"``), whose derived aperture is
            its jaws' real stroke, pad face to pad face.
        time_budget: seconds for one :meth:`GraspPlanner.plan` call, decomposition and
            refinement included (None: no limit); :meth:`GraspPlanner.refine` counts it from
            the start of refinement.
        approach: the pre-grasp and approach every returned grasp gets
            (:mod:`drake_grasp.approach`); a grasp without a collision-free way in is rejected.
            None skips them.
        fast_no: the fast "no" of :mod:`drake_grasp.reach`: an object too big for the hand
            refused before planning, candidates out of the fingers' reach skipped before IK,
            refinement stopped when the failures say the rest will fail the same way.
        hull_first: a candidate whose contacts all lie within ``ik.contact_tolerance -
            sqrt(3) ik.position_tolerance`` of the object's convex hull is refined against the
            hull (:func:`~drake_grasp.decomposition.hull_pieces`), which needs no
            decomposition: each fingertip sphere's centre is placed one radius from the hull
            within the IK's position box (half-width ``position_tolerance`` per axis, so
            sqrt(3) times that in distance), so the sphere is within ``contact_tolerance`` of
            the true surface, and every other clearance is measured to the hull, which
            contains the object. The candidates whose contacts the hull
            misses, and those the hull's IK or approach rejects (the hull may be what blocks
            them), are refined against the convex pieces, whose decomposition starts in the
            background when the plan starts. The choice depends on the candidate only, not on
            what is cached, so a first plan and a warm one return the same grasps. False:
            every candidate against the pieces (the plan waits for the decomposition before
            the first IK).
        hull_tips_on_surface: with ``hull_first``, the candidates whose contacts lie off the
            hull (a banana's inner curve, a cup's rim, a scan's bumps) are refined against the
            hull too, after the hull's own candidates and before any waits for the pieces,
            with the fingertip spheres placed on and measured against the true surface
            (:meth:`HandIK.solve <drake_grasp.ik.HandIK.solve>`'s ``tips_on_surface``): the
            spheres touch the true object, every other clearance is measured to the hull,
            which contains it (issue 15). Those the hull's IK or approach rejects (a finger
            inside the hull, where the object is not) go on to the pieces, as above; a
            rejection by the loads is final, so an object too heavy for the hand gets its
            "no" without waiting for the decomposition. False (the default): they go to the
            pieces directly. Off by default until the hands benchmark has measured it: it
            returns other grasps than the pieces would (the first hull candidates that pass),
            and where CoACD's pieces lie farther than ``IKParameters.tips_standoff`` off the
            true surface at the contacts the simulation, which collides with the pieces, can
            fail them (the master chef can: ``benchmarks/results/first_plan_latency.md``).
    """

    pipeline: PipelineParameters = field(default_factory=PipelineParameters)
    ik: IKParameters = field(default_factory=IKParameters)
    candidates_per_grasp: int = 6
    max_finger_force: float = 10.0
    torque_arm: float = 0.02
    push_factor: float = 1.0
    pick_acceleration: float = 2.0
    max_torque_ratio: float | None = 1.0
    squeeze_safety: float = 1.25
    spacing_clearance: float = 0.004
    aperture_fraction: float | None = None
    max_candidates: int = 60
    time_budget: float | None = None
    approach: ApproachParameters | None = field(default_factory=ApproachParameters)
    fast_no: bool = True
    hull_first: bool = True
    hull_tips_on_surface: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.max_candidates, int) or self.max_candidates < 1:
            raise InvalidParameterError("PlannerParameters.max_candidates must be an int >= 1")
        if not isinstance(self.candidates_per_grasp, int) or self.candidates_per_grasp < 1:
            raise InvalidParameterError(
                "PlannerParameters.candidates_per_grasp must be an int >= 1"
            )
        for name in ("max_finger_force", "torque_arm", "squeeze_safety"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidParameterError(f"PlannerParameters.{name} must be > 0, got {value!r}")
        if not (
            isinstance(self.push_factor, (int, float))
            and math.isfinite(self.push_factor)
            and self.push_factor >= 0
        ):
            raise InvalidParameterError("PlannerParameters.push_factor must be >= 0")
        if not (
            isinstance(self.pick_acceleration, (int, float))
            and math.isfinite(self.pick_acceleration)
            and self.pick_acceleration >= 0
        ):
            raise InvalidParameterError(
                "PlannerParameters.pick_acceleration must be >= 0 m/s^2, got "
                f"{self.pick_acceleration!r}"
            )
        if self.max_torque_ratio is not None and not self.max_torque_ratio > 0:
            raise InvalidParameterError("PlannerParameters.max_torque_ratio must be > 0 or None")
        if self.aperture_fraction is not None and not 0 < self.aperture_fraction <= 1:
            raise InvalidParameterError("PlannerParameters.aperture_fraction must be in (0, 1]")
        if not (math.isfinite(self.spacing_clearance) and self.spacing_clearance >= 0):
            raise InvalidParameterError("PlannerParameters.spacing_clearance must be >= 0")
        if self.time_budget is not None and not self.time_budget > 0:
            raise InvalidParameterError("PlannerParameters.time_budget must be > 0 or None")

    def to_dict(self) -> dict:
        data = asdict(self)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> PlannerParameters:
        data = dict(data)
        data["pipeline"] = PipelineParameters(**data["pipeline"])
        data["ik"] = IKParameters(**data["ik"])
        if data.get("approach") is not None:
            data["approach"] = ApproachParameters(**data["approach"])
        return cls(**data)


#: The old name of :class:`PlannerParameters` (before issue 11 gave every settings class the one
#: suffix ``Parameters``); the same class, kept so existing code runs unchanged.
PlannerConfig = PlannerParameters


@dataclass(frozen=True)
class RefinedGrasp:
    """One refined grasp: a hand posture, its contacts and forces, and every index.

    Poses are 4x4 homogeneous matrices in the object's mesh frame (the plant's world frame
    during planning, the object welded at the origin).

    Attributes:
        rank: 0 for the best.
        fingers: the hand finger at each contact (thumb first).
        joint_names, joint_positions: the hand's joints and their values (rad or m).
        X_W_root: pose of the hand's root body (what a robot arm holds).
        X_W_palm: pose of the hand's palm frame (z = approach axis, x = forward axis).
        q: the plant's full position vector (floating-base quaternion w, x, y, z, position, then
            the joints), for :func:`drake_grasp.plant.build_plant` plants of this hand.
        contact_points, contact_normals: (n, 3) achieved contacts on the true surface.
        sphere_centers: (n, 3) fingertip sphere centres.
        contact_residuals: (n,) |distance to the surface - r| per finger (m).
        pad_angles_deg: (n,) pad normal vs inward surface normal.
        max_penetration: m; min_clearance: of the links that should not touch, m.
        forces: (n, 3) contact forces holding the object against gravity along -z (N).
        load_labels: the load cases of ``load_forces``.
        load_forces: (K, n, 3) contact forces for every load case.
        squeeze_forces: (n, 3) the balanced squeeze checked against the effort limits (zero
            net wrench on the object, mean normal force
            :func:`~drake_grasp.wrench.squeeze_to_hold`, N): what a hand controller should
            press with; zeros when the contacts cannot
            squeeze in balance.
        max_normal_force: the SOCP's optimum, the largest normal force over the load cases (N).
        finger_max_normal_force: (n,) per finger.
        wrench_margin: largest scale of the whole load set held with forces <= the limit.
        joint_torques: (nj,) largest |tau| per joint over the load cases (N m).
        torque_ratio: max over joints of |tau| / effort limit (<= 1: within limits).
        epsilon: Ferrari-Canny epsilon (L1) at the achieved contacts.
        manipulability, joint_limit_index: kinematic indices (see :mod:`drake_grasp.ik`).
        score: the final-choice score (module docstring).
        contact: the contact-pipeline candidate that seeded it.
        ik_solver, ik_attempts: solver and seeds used.
        seconds: time per refinement stage ("ik", "wrench", "indices").
        pregrasp_joint_positions: (nj,) the open posture the fingers approach in and close
            from (:mod:`drake_grasp.approach`); empty when not computed.
        approach: (K, 4, 4) root poses X_W_root (object frame) from the stand-off to the
            grasp pose, the fingers at the pre-grasp; empty when not computed.
        ik_pregrasp_joint_positions, squeeze_joint_positions: the postures the hand closes
            through in the DexGraspBench protocol (:func:`drake_grasp.ik.closing_postures`,
            the root fixed: each contacting fingertip backed off along its contact normal by
            ``IKParameters.pregrasp_distance`` with the least joint motion, or the approach's
            ``pregrasp_joint_positions`` where that posture or the closing from it collides
            with the object; the squeeze
            pressing in balance, the deepest fingertip ``squeeze_distance`` in, per
            ``IKParameters.squeeze_posture``); None in plans made before they existed.
        closing_offsets: (n, 2) the achieved fingertip offsets along the normals of those two
            postures (m; short of the asked distance where a joint limit stops a finger).
    """

    rank: int
    fingers: tuple[str, ...]
    joint_names: tuple[str, ...]
    joint_positions: np.ndarray
    X_W_root: np.ndarray
    X_W_palm: np.ndarray
    q: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    sphere_centers: np.ndarray
    contact_residuals: np.ndarray
    pad_angles_deg: np.ndarray
    max_penetration: float
    min_clearance: float
    forces: np.ndarray
    load_labels: tuple[str, ...]
    load_forces: np.ndarray
    squeeze_forces: np.ndarray
    max_normal_force: float
    finger_max_normal_force: np.ndarray
    wrench_margin: float
    joint_torques: np.ndarray
    torque_ratio: float
    epsilon: float
    manipulability: float
    joint_limit_index: float
    score: float
    contact: ContactGrasp
    ik_solver: str
    ik_attempts: int
    seconds: dict[str, float]
    pregrasp_joint_positions: np.ndarray = field(default_factory=lambda: np.zeros(0))
    approach: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    ik_pregrasp_joint_positions: np.ndarray | None = None
    squeeze_joint_positions: np.ndarray | None = None
    closing_offsets: np.ndarray | None = None

    @property
    def n_fingers(self) -> int:
        return len(self.fingers)

    def approach_in_world(self, X_WO: np.ndarray) -> np.ndarray:
        """The approach's root poses (K, 4, 4) in a world where the object sits at ``X_WO``
        (the grasp's own poses are in the object frame)."""
        return np.asarray(X_WO, float) @ self.approach

    @property
    def torques_within_limits(self) -> bool:
        return self.torque_ratio <= 1.0

    def to_dict(self) -> dict:
        data = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "contact":
                value = value.to_dict()
            data[f.name] = jsonable(value)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> RefinedGrasp:
        kwargs: dict[str, Any] = {}
        for f in fields(cls):
            if f.name == "squeeze_forces" and f.name not in data:  # older files
                data = {**data, f.name: np.zeros((len(data["fingers"]), 3))}
            if f.name == "pregrasp_joint_positions" and f.name not in data:  # older files
                data = {**data, f.name: np.zeros(0)}
            if f.name in _OPTIONAL_FIELDS and data.get(f.name) is None:  # older files
                continue
            if f.name == "approach":
                kwargs[f.name] = np.asarray(data.get(f.name, np.zeros((0, 4, 4))), float).reshape(
                    -1, 4, 4
                )
                continue
            value = data[f.name]
            if f.name == "contact":
                value = ContactGrasp.from_dict(value)
            elif f.name in _ARRAY_FIELDS:
                value = np.asarray(value, dtype=float)
            elif f.name in ("fingers", "joint_names", "load_labels"):
                value = tuple(value)
            elif f.name == "seconds":
                value = dict(value)
            kwargs[f.name] = value
        return cls(**kwargs)


_ARRAY_FIELDS = {
    "joint_positions",
    "X_W_root",
    "X_W_palm",
    "q",
    "contact_points",
    "contact_normals",
    "sphere_centers",
    "contact_residuals",
    "pad_angles_deg",
    "forces",
    "load_forces",
    "squeeze_forces",
    "finger_max_normal_force",
    "joint_torques",
    "pregrasp_joint_positions",
    "ik_pregrasp_joint_positions",
    "squeeze_joint_positions",
    "closing_offsets",
}
#: Fields that older plan files do not have (None then).
_OPTIONAL_FIELDS = {"ik_pregrasp_joint_positions", "squeeze_joint_positions", "closing_offsets"}


@dataclass
class RefinementReport:
    """What refinement did with the candidates, and why it dropped them."""

    candidates: int = 0
    refined: int = 0
    ik_failed: int = 0
    wrench_failed: int = 0
    accepted: int = 0
    torque_limited: int = 0
    torque_rejected: int = 0
    approach_rejected: int = 0
    approach_failures: list[str] = field(default_factory=list)
    ik_failures: list[str] = field(default_factory=list)
    wrench_failures: list[str] = field(default_factory=list)
    torque_failures: list[str] = field(default_factory=list)
    budget_exhausted: bool = False
    seconds: dict[str, float] = field(default_factory=dict)
    message: str = ""
    coupled: bool = False
    screened: int = 0  # the fast "no" (drake_grasp.reach): skipped before IK, out of reach
    screen_failures: list[str] = field(default_factory=list)
    stopped: str = ""  # why refinement stopped early (drake_grasp.reach), or ""
    # PlannerParameters.hull_first: candidates refined against the convex hull (those with
    # the tips on the true surface, hull_tips_on_surface, counted in both), and those of
    # them the hull's IK or approach rejected that were refined again against the pieces.
    hull_refined: int = 0
    hull_retried: int = 0
    hull_tips_refined: int = 0
    # In a scene, when no grasp is found: the first IK failures with collision constraints
    # solved again without the table and obstacles, and how many found a posture then.
    scene_ik_checked: int = 0
    scene_ik_blocked: int = 0

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> RefinementReport:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


@dataclass(frozen=True)
class PlanResult:
    """The planner's answer for one object, hand and finger count.

    Attributes:
        grasps: refined grasps, best first.
        contact_report: the contact pipeline's :class:`~drake_grasp.pipeline.PlanReport`.
        refinement: the :class:`RefinementReport`.
        object_info: the object's name, source, mass properties, mesh hash.
        hand_info: the hand's model path, name, fingers, joints and derived parameters.
        n_fingers, seed: as asked.
        config: the :class:`PlannerParameters` used.
        version: drake_grasp's version.
        verifications: each grasp's verdict (aligned with ``grasps``; a JSON-ready summary:
            passed, reason, per-direction motion, squeeze, protocol parameters; no
            trajectories) when the result came from :meth:`with_verifications`, else None.
        scene: the :class:`~drake_grasp.scene.Scene` planned in (the object on its table,
            the obstacles), or None for the free-floating object. Grasp poses stay in the
            object frame; ``scene.X_WO`` takes them to the world.
    """

    grasps: list[RefinedGrasp]
    contact_report: PlanReport
    refinement: RefinementReport
    object_info: dict
    hand_info: dict
    n_fingers: int
    seed: int
    config: PlannerParameters
    version: str = _version
    verifications: list[dict] | None = None
    scene: Scene | None = None

    @property
    def best(self) -> RefinedGrasp | None:
        return self.grasps[0] if self.grasps else None

    def with_verifications(self, verifications: Sequence[Any]) -> PlanResult:
        """This result with each grasp's verdict stored next to it (``verifications``: the
        :func:`drake_grasp.verify` results, one per grasp, in order)."""
        if len(verifications) != len(self.grasps):
            raise InvalidParameterError(
                f"{len(verifications)} verifications for {len(self.grasps)} grasps"
            )
        return replace(self, verifications=[v.verdict() for v in verifications])

    def summary(self) -> str:
        lines = [self.contact_report.summary(), self.refinement.message]
        for g in self.grasps:
            lines.append(
                f"  #{g.rank}: score {g.score:.3f}, epsilon {g.epsilon:.4f}, margin "
                f"{g.wrench_margin:.2f}, max force {g.max_normal_force:.2f} N, torque ratio "
                f"{g.torque_ratio:.2f}, residual {1000 * g.contact_residuals.max():.2f} mm, "
                f"penetration {1000 * g.max_penetration:.2f} mm"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "format": RESULT_FORMAT,
            "version": self.version,
            "n_fingers": self.n_fingers,
            "seed": self.seed,
            "object": jsonable(self.object_info),
            "hand": jsonable(self.hand_info),
            "config": jsonable(self.config.to_dict()),
            "grasps": [g.to_dict() for g in self.grasps],
            "contact_report": jsonable(self.contact_report.to_dict()),
            "refinement": jsonable(self.refinement.to_dict()),
            **(
                {"verifications": jsonable(self.verifications)}
                if self.verifications is not None
                else {}
            ),
            **({"scene": jsonable(self.scene.to_dict())} if self.scene is not None else {}),
        }

    def to_json(self, path: str | Path | None = None, indent: int | None = 1) -> str:
        """The result as JSON (written to ``path`` when given). :meth:`load` (the file) and
        :meth:`from_json` (the text) read it back exactly: floats are written with Python's
        shortest round-trip repr."""
        text = json.dumps(self.to_dict(), indent=indent, allow_nan=True)
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, text)  # a failed write keeps the previous file
        return text

    @classmethod
    def from_dict(cls, data: dict, *, label: str = "the plan result") -> PlanResult:
        """The result of a :meth:`to_dict` document, validated whole first
        (:mod:`drake_grasp.result_schema`). Raises ResultFileError naming the first wrong
        field (``label`` names the document in the message)."""
        from .result_schema import PlanResultSchema, check_format, validate

        what = "drake_grasp PlanResult"
        check_format(data, RESULT_FORMAT, label, "drake_grasp plan result")
        validate(PlanResultSchema, data, label, what)
        parts: dict[str, Any] = {}
        # The report and configuration sections are the dataclasses' own fields: their
        # constructors check them; name the section when they refuse.
        for section, build in (
            ("contact_report", PlanReport.from_dict),
            ("refinement", RefinementReport.from_dict),
            ("config", PlannerParameters.from_dict),
            ("scene", lambda d: Scene.from_dict(d) if d else None),
        ):
            try:
                parts[section] = build(data.get(section))
            except (KeyError, TypeError, ValueError, AttributeError) as error:
                raise ResultFileError(
                    f"{label} is not a valid {what}: {section}: {type(error).__name__}: {error}"
                ) from None
        return cls(
            grasps=[RefinedGrasp.from_dict(g) for g in data["grasps"]],
            contact_report=parts["contact_report"],
            refinement=parts["refinement"],
            object_info=data["object"],
            hand_info=data["hand"],
            n_fingers=int(data["n_fingers"]),
            seed=int(data["seed"]),
            config=parts["config"],
            version=data["version"],
            verifications=data.get("verifications"),
            scene=parts["scene"],
        )

    @classmethod
    def load(cls, path: str | Path) -> PlanResult:
        """Read the file ``path`` written by :meth:`to_json`, validated (:meth:`from_dict`).
        Raises ResultFileError for a missing, unreadable or invalid file, naming what is
        wrong (JSON text given as the path too: :meth:`from_json` reads text)."""
        from .result_schema import read_document

        data, label = read_document(path, "plan result", "PlanResult.from_json")
        return cls.from_dict(data, label=label)

    @classmethod
    def from_json(cls, text: str) -> PlanResult:
        """The result of the JSON text :meth:`to_json` returned, validated
        (:meth:`from_dict`); ResultFileError when it is not a valid plan result."""
        from .result_schema import parse_document

        return cls.from_dict(parse_document(text, "plan result"), label="the JSON text")


@dataclass
class _Refined:
    """One candidate that came through the refinement (:meth:`GraspPlanner._refine`), before
    the final ranking turns it into a :class:`RefinedGrasp`: the IK posture, the contact
    forces, the kinematic indices, the joint torques (largest over the loads), the torque
    ratio (loads and squeeze), the balanced squeeze, epsilon at the achieved contacts, the
    index of the gravity-alone load case, and the seconds per stage."""

    solution: IKResult
    wrench: WrenchResult
    indices: KinematicIndices
    candidate: ContactGrasp
    torques: np.ndarray
    torque_ratio: float
    squeeze: np.ndarray
    epsilon: float
    gravity_case: int
    seconds: dict[str, float]
    approach: Approach | None = None


class GraspPlanner:
    """Contact sets refined with one hand's model (METHOD parts A and B): postures, forces,
    torques; :class:`~drake_grasp.pipeline.ContactPlanner` gives the contact sets only.

    Plans grasps one real hand can make: the contact sets of
    :class:`~drake_grasp.pipeline.ContactPlanner` (part A), each turned into a hand posture
    by inverse kinematics on the hand's model, with contact forces in friction cones and
    joint torques within the hand's effort limits (part B).

    Args:
        hand: a :class:`~drake_grasp.hands.HandDescription` or a hand model path (SDFormat,
            URDF, MJCF).
        config: planner configuration.

    Plants are built once per object (by mesh hash) and reused across calls.
    """

    def __init__(
        self, hand: HandDescription | str | Path, config: PlannerParameters | None = None
    ) -> None:
        self.hand = hand if isinstance(hand, HandDescription) else load_hand(hand)
        # ``config or PlannerParameters()`` would turn a wrong but empty config ({}) into defaults.
        self.config = PlannerParameters() if config is None else config
        if not isinstance(self.config, PlannerParameters):
            raise InvalidParameterError(
                f"config must be a PlannerParameters, got {type(self.config).__name__}"
            )
        self._systems: dict[str, _ObjectSystems] = {}
        # During a plan in a scene: the candidates whose IK failed past the program without
        # collision constraints, by rank, with the IK and tips setting of that failure
        # (what :meth:`_diagnose_scene` solves again without the scene).
        self._scene_ik_failures: dict[int, tuple[ContactGrasp, HandIK, bool]] = {}
        self._hand_parameters: dict[tuple[int, float, float], HandParameters] = {}

    @property
    def aperture_fraction(self) -> float:
        """The fraction of the derived aperture the contact pipeline uses
        (``PlannerParameters.aperture_fraction``; automatic when None)."""
        if self.config.aperture_fraction is not None:
            return float(self.config.aperture_fraction)
        return 1.0 if self.hand.detection.get("palm_normal") == "gripper" else 0.6

    def hand_parameters(self, n_fingers: int) -> HandParameters:
        """The contact pipeline's hand parameters for ``n_fingers`` fingers of this hand, with
        the fingertip spacing widened so neighbouring spheres keep the IK clearance, the
        aperture cut to ``aperture_fraction`` of the span, a gripper's palm test on its jaws'
        envelope (clearance to its flat pads' far edge) and, with flat pads, the pads'
        alignment limits (:func:`~drake_grasp.hands.hand_parameters.pad_alignment_limits`)."""
        # Derived from the finger workspaces (a few tenths of a second): once per finger count
        # and the settings it depends on.
        key = (int(n_fingers), self.aperture_fraction, self.config.spacing_clearance)
        if key in self._hand_parameters:
            return self._hand_parameters[key]
        params = self.hand.parameters_for(n_fingers)
        fingers = self.hand.select_fingers(n_fingers)
        pads = self.hand.laid_flat_pads() if self.config.ik.flat_pads else {}
        params = replace(params, max_aperture=params.max_aperture * self.aperture_fraction)
        min_spacing = max(
            params.min_spacing, 2.0 * params.fingertip_radius + self.config.spacing_clearance
        )
        params = replace(
            params, min_spacing=min_spacing, max_spacing=max(params.max_spacing, min_spacing)
        )
        if self.hand.detection.get("palm_normal") == "gripper":
            # A parallel gripper's jaws are straight and its palm flat: the palm test's
            # envelope is the U they make, and with flat pads a contact may sit anywhere on
            # the face, so the chord can be held as far out as the faces reach.
            reach = pad_reach_beyond_contact(
                fingers, self.hand.workspaces, pads, self.hand.palm_normal
            )
            params = replace(
                params, palm_shape="jaws", palm_clearance=params.palm_clearance + reach
            )
        if pads:
            # Flat pads laid flat touch only where their faces can: contact pairs they cannot
            # align with fail the inverse kinematics, so the contact pipeline leaves them out.
            misalignment, offset = pad_alignment_limits(
                fingers,
                self.hand.workspaces,
                pads,
                {name: pad_tilt_deg(face, self.config.ik) for name, face in pads.items()},
                params.max_aperture,
            )
            params = replace(params, max_pad_misalignment_deg=misalignment, max_pad_offset=offset)
        self._hand_parameters[key] = params
        return params

    def _object_systems(self, obj: GraspObject, scene: Scene | None = None) -> _ObjectSystems:
        """The plants and IKs of ``obj`` in ``scene`` (one :class:`_ObjectSystems` per object
        and scene; nothing is built until it is asked for)."""
        geometry = scene.in_object_frame() if scene is not None else None
        key = f"{obj.mesh_hash}:{obj.com.tobytes().hex()}:{obj.mass}"
        if geometry is not None:
            key += (
                ":"
                + geometry.planes.tobytes().hex()
                + "".join(size.tobytes().hex() + X.tobytes().hex() for size, X in geometry.boxes)
            )
        if key not in self._systems:
            self._systems[key] = _ObjectSystems(self, obj, geometry)
        return self._systems[key]

    def _system(
        self, obj: GraspObject, scene: Scene | None = None, deadline: float | None = None
    ) -> tuple[HandObjectPlant, HandIK, float]:
        """The plant and IK of ``obj`` in ``scene`` against its convex pieces (built once per
        object and scene), and the seconds building them took now. The convex decomposition
        is stopped at ``deadline`` (perf_counter time; DecompositionTimeoutError)."""
        systems = self._object_systems(obj, scene)
        before = systems.seconds
        system, ik = systems.pieces(deadline)
        return system, ik, systems.seconds - before

    def inverse_kinematics(self, obj: GraspObject, scene: Scene | None = None) -> HandIK:
        """The planner's :class:`~drake_grasp.ik.HandIK` for ``obj`` (in ``scene``; built
        once per object and scene and cached; what :meth:`plan` and :meth:`refine` use)."""
        return self._system(obj, scene)[1]

    def plan(
        self,
        obj: GraspObject | str | Path | trimesh.Trimesh,
        n_fingers: int = 3,
        num_grasps: int = 5,
        seed: int = 0,
        progress: Callable[[int, int], None] | None = None,
        scene: Scene | None = None,
    ) -> PlanResult:
        """Refined grasps for ``obj`` with ``n_fingers`` fingers of the hand (module docstring).

        ``scene``: the object on a table, with obstacles (:class:`~drake_grasp.scene.Scene`;
        :func:`~drake_grasp.scene.resting_scene` puts it in its most stable resting pose),
        or None for the free-floating object. The contact pipeline, the inverse kinematics
        and the approach keep clear of the table and the obstacles, and the design loads
        use the scene's gravity. ``progress(done, total)`` is called after each candidate
        is refined.
        ``PlannerParameters.time_budget`` covers the whole call (loading, the contact pipeline,
        the convex decomposition, refinement): the decomposition is stopped when the budget
        runs out, and refinement starts no new solver program after it (the overrun is at
        most one bounded IK program, or a contact-pipeline stage); the report says when the
        budget cut the search short.
        """
        if scene is not None and not isinstance(scene, Scene):
            raise InvalidParameterError(
                f"scene must be a drake_grasp.scene.Scene or None, got {type(scene).__name__}"
            )
        plan_start = time.perf_counter()
        budget = self.config.time_budget
        deadline = None if budget is None else plan_start + budget
        num_grasps = require_int("num_grasps", num_grasps, 1)
        seed = require_seed(seed)
        self.hand.select_fingers(n_fingers)  # clear error for too few fingers
        n_fingers = int(n_fingers)
        start = time.perf_counter()
        obj = obj if isinstance(obj, GraspObject) else load_object(obj)
        seconds = {"load": time.perf_counter() - start}
        if scene is not None:
            scene.check_resting(obj)
        geometry = scene.in_object_frame() if scene is not None else None
        config = self.config
        hand_params = self.hand_parameters(n_fingers)
        screen = (  # drake_grasp.reach
            Screen(self, obj, n_fingers, in_scene=scene is not None) if config.fast_no else None
        )
        refusal = screen.refusal() if screen is not None else None
        if refusal is not None:
            return self._refused(obj, n_fingers, num_grasps, seed, seconds, refusal, scene)
        if obj.mesh_hash:
            # Runs beside the contact pipeline and the hull's IK; collected when a candidate
            # needs the pieces (or by the verification), stopped at exit otherwise.
            start_decomposition(obj.mesh, obj.mesh_hash)
        start = time.perf_counter()
        contacts = ContactPlanner(
            obj,
            hand_params,
            config.pipeline.replace(
                max_grasps_per_thumb_region=config.pipeline.max_grasps_per_thumb_region or 2
            ),
            scene=geometry,
        )
        seconds["contacts"] = time.perf_counter() - start

        def out_of_time(stage: str) -> PlanResult:
            return self._out_of_time_result(
                obj, n_fingers, num_grasps, seed, seconds, plan_start, stage
            )

        if _past(deadline):
            return out_of_time("the contact pipeline's regions")
        systems = self._object_systems(obj, scene)
        plant_before = systems.seconds
        if not systems.hull_first:
            try:
                systems.pieces(deadline)
            except DecompositionTimeoutError:
                return out_of_time("the object's convex decomposition")
        seconds["plant"] = systems.seconds - plant_before
        if _past(deadline):
            return out_of_time("the plant's construction")

        loads = self._loads(obj, scene)
        report = RefinementReport(coupled=bool(self.hand.couplings))
        accepted: list[_Refined] = []
        refine_start = time.perf_counter()
        # Candidates come in growing batches: the first num_grasps * candidates_per_grasp, then,
        # while too few refine, up to max_candidates (the pipeline's order is deterministic, so
        # a larger batch starts with the smaller one).
        batch = num_grasps * config.candidates_per_grasp
        tried = 0
        while True:
            start = time.perf_counter()
            contact_plan = contacts.plan(n_fingers, seed=seed, num_grasps=batch)
            seconds["contacts"] += time.perf_counter() - start
            report.candidates = len(contact_plan.grasps)
            self._refine_in_order(
                obj,
                systems,
                loads,
                contact_plan.grasps[tried:],
                num_grasps,
                report,
                accepted,
                refine_start,
                progress,
                len(contact_plan.grasps),
                screen,
                deadline=deadline,
            )
            tried = report.refined
            if (
                len(accepted) >= num_grasps
                or report.budget_exhausted
                or report.stopped
                or len(contact_plan.grasps) < batch
                or batch >= config.max_candidates
            ):
                break
            batch = min(config.max_candidates, 4 * batch)
        if not accepted and not report.budget_exhausted and not report.stopped:
            # (a stop by the fast "no" already says why: the loads, not the postures)
            self._diagnose_scene(report)
        self._scene_ik_failures = {}
        seconds["plant"] = systems.seconds - plant_before
        seconds["decomposition_wait"] = systems.waited
        return self._result(
            obj,
            n_fingers,
            num_grasps,
            seed,
            report,
            accepted,
            seconds,
            refine_start,
            contact_plan.report,
            scene,
        )

    def _diagnose_scene(self, report: RefinementReport) -> None:
        """With no grasp in a scene: the first :data:`SCENE_DIAGNOSIS` candidates whose IK
        failed with collision constraints solved again from their first seed with the table
        and obstacles taken out (``HandIK.solve(..., without_scene=True)``; 6.6 s of the
        plan's 34 s wall on the YCB clamp with the human hand, n = 3, on the loaded 2-core
        machine), counted in ``report``: the no-grasp
        sentence then says whether the scene is what blocks them (issue 13: an object the
        free-floating planner grasps loses its grasps on the table only where the table
        truly blocks them, and the report says so)."""
        start = time.perf_counter()
        failures = [self._scene_ik_failures[k] for k in sorted(self._scene_ik_failures)]
        for candidate, ik, tips in failures[:SCENE_DIAGNOSIS]:
            report.scene_ik_checked += 1
            params, ik.params = ik.params, replace(ik.params, attempts=1)  # the first seed
            try:
                report.scene_ik_blocked += ik.solve(
                    candidate, tips_on_surface=tips, without_scene=True
                ).success
            finally:
                ik.params = params
        if failures:
            report.seconds["scene_diagnosis"] = time.perf_counter() - start

    def _refused(
        self,
        obj: GraspObject,
        n_fingers: int,
        num_grasps: int,
        seed: int,
        seconds: dict[str, float],
        reason: str,
        scene: Scene | None,
    ) -> PlanResult:
        """The answer for an object the fast "no" refused: no grasp, ``reason`` as the
        message."""
        report = RefinementReport(coupled=bool(self.hand.couplings), stopped=reason)
        contacts = replace(
            PlanReport.for_given_candidates(obj, n_fingers, 0),
            message="The contact pipeline did not run: the object was refused before it (below).",
        )
        result = self._result(
            obj,
            n_fingers,
            num_grasps,
            seed,
            report,
            [],
            seconds,
            time.perf_counter(),
            contacts,
            scene,
        )
        result.refinement.message = f"No refined {n_fingers}-finger grasp: {reason}"
        return result

    def _loads(self, obj: GraspObject, scene: Scene | None) -> Any:
        """The design loads (:func:`~drake_grasp.wrench.held_load_set`): the hold test's
        cases (a net k m g along each axis of the object frame) and the weight plus the
        torques; in a scene the weight is along the scene's gravity as seen from the object,
        and the pick test's lift and shake are added (the weight plus m a along each world
        axis, a = ``pick_acceleration``): the two tests a grasp in a scene gets."""
        config = self.config
        if scene is None:
            return held_load_set(
                obj.mass, config.push_factor, torque_arm=config.torque_arm, cases="net"
            )
        R_WO = scene.X_WO[:3, :3]
        down = R_WO.T @ scene.gravity
        return held_load_set(
            obj.mass,
            config.push_factor,
            g=float(np.linalg.norm(down)),
            torque_arm=config.torque_arm,
            down=down,
            cases="net",
            shake=config.pick_acceleration,
            shake_axes=R_WO,  # its row i: the world's axis i in the object frame
        )

    def _refine_in_order(
        self,
        obj: GraspObject,
        ik: HandIK | _ObjectSystems,
        loads: Any,
        candidates: list[ContactGrasp],
        num_grasps: int,
        report: RefinementReport,
        accepted: list[_Refined],
        refine_start: float,
        progress: Callable[[int, int], None] | None,
        total: int,
        screen: Screen | None = None,
        *,
        deadline: float | None = None,
    ) -> None:
        """Refine ``candidates`` in order into ``accepted`` until ``num_grasps`` are there or
        the time budget is spent (counted in ``report``): at ``deadline`` (perf_counter
        time), or ``time_budget`` after ``refine_start`` when no deadline is given.
        ``screen``: the fast "no" skips the candidates out of reach and stops when the rest
        would fail the same way. ``ik``: one IK for every candidate, or the object's systems
        (``PlannerParameters.hull_first``): then the candidates whose contacts lie on the
        convex hull come first, in order, against the hull; then (``hull_tips_on_surface``)
        the others, in order, against the hull with the fingertips on the true surface; and
        the rest, with those the hull's IK or approach rejected, after them, in order, against
        the convex pieces, so that the decomposition is waited for only when the hull's
        passes give too few grasps (or too little evidence for the stop rule)."""
        budget = self.config.time_budget
        if deadline is None and budget is not None:
            deadline = refine_start + budget
        systems = ik if isinstance(ik, _ObjectSystems) else None
        on_hull = (
            [systems.hull_fits(c) for c in candidates] if systems else [False] * len(candidates)
        )
        retried: list[int] = []
        tips_pass = systems is not None and systems.hull_first and systems.hull_tips_on_surface

        def visits() -> Iterator[tuple[int, str]]:
            # Every pass goes in the pipeline's order; what a candidate is refined against
            # depends on the candidate alone (its hull gaps, what the hull rejected), never on
            # the cache, so a first plan and a warm one visit the same candidates the same way.
            yield from ((k, "hull") for k in range(len(candidates)) if on_hull[k])
            rest = [k for k in range(len(candidates)) if not on_hull[k]]
            if tips_pass:
                yield from ((k, "hull-tips") for k in rest)
                rest = []
            yield from ((k, "pieces") for k in sorted(rest + retried))

        # The stop rule judges the candidates in the pipeline's order: the outcomes of the
        # longest run of decided candidates from the first (``prefix``), so that the order
        # the hull-first pass refines them in does not change when it fires. With the tips
        # pass nearly every candidate is decided against the hull, out of that order only
        # where the hull blocked one (retried against the pieces, last): the rule judges
        # every candidate decided so far, so that an object too heavy for the hand gets its
        # "no" without waiting for the pieces of the few the hull blocked. Either way the
        # visit order depends on the candidates alone, so cold and warm stop alike.
        prefix = RefinementReport(refined=report.refined)
        _add_counts(prefix, report)
        decided: dict[int, RefinementReport] = {}
        next_in_order = 0
        ik.deadline = deadline  # the IK starts no new program after it
        try:
            for index, against in visits():
                candidate = candidates[index]
                if len(accepted) >= num_grasps:
                    break
                if deadline is not None and time.perf_counter() > deadline:
                    report.budget_exhausted = True
                    break
                trial, entry, retry = RefinementReport(), None, False
                again = index in retried
                reason = screen.unreachable(candidate) if screen and not again else None
                if reason is not None:
                    trial.screened = 1
                    trial.screen_failures.append(f"candidate {candidate.rank}: {reason}")
                elif systems is None:
                    entry = self._refine(obj, ik, candidate, loads, trial)  # type: ignore[arg-type]
                else:
                    entry, retry = self._refine_against(
                        obj, systems, candidate, against, loads, trial, deadline
                    )
                for stage, value in trial.seconds.items():
                    report.seconds[stage] = report.seconds.get(stage, 0.0) + value
                report.budget_exhausted |= trial.budget_exhausted
                if retry:
                    report.hull_retried += 1
                    retried.append(index)
                    continue
                report.refined += 1
                _add_counts(report, trial)
                if entry is not None:
                    accepted.append(entry)
                if progress is not None:
                    progress(report.refined, total)
                decided[index] = trial
                while next_in_order in decided:
                    prefix.refined += 1
                    _add_counts(prefix, decided.pop(next_in_order))
                    next_in_order += 1
                evidence = report if tips_pass else prefix
                if screen is not None and (stop := screen.should_stop(evidence, len(accepted))):
                    report.stopped = stop
                    break
            if (
                deadline is not None
                and time.perf_counter() > deadline
                and len(accepted) < num_grasps
            ):
                report.budget_exhausted = True
        finally:
            ik.deadline = None
            _in_rank_order(report)

    def _early_result(
        self,
        obj: GraspObject,
        n_fingers: int,
        num_grasps: int,
        seed: int,
        seconds: dict[str, float],
        message: str,
        stage: str,
        *,
        budget: bool = False,
    ) -> PlanResult:
        """The result of a plan that stopped in ``stage`` before refinement, ``message``
        saying why (``budget``: the time budget stopped it)."""
        report = RefinementReport(coupled=bool(self.hand.couplings), budget_exhausted=budget)
        contact_report = PlanReport.for_given_candidates(obj, n_fingers, 0, "refined")
        contact_report.message = f"not reached: the plan stopped at {stage}"
        result = self._result(
            obj,
            n_fingers,
            num_grasps,
            seed,
            report,
            [],
            seconds,
            time.perf_counter(),
            contact_report,
        )
        result.refinement.message = message
        return result

    def _out_of_time_result(
        self,
        obj: GraspObject,
        n_fingers: int,
        num_grasps: int,
        seed: int,
        seconds: dict[str, float],
        plan_start: float,
        stage: str,
    ) -> PlanResult:
        """The result of a plan whose time budget ran out in ``stage``, before refinement."""
        return self._early_result(
            obj,
            n_fingers,
            num_grasps,
            seed,
            seconds,
            f"No refined {n_fingers}-finger grasp: the time budget ran out during {stage} "
            f"({self.config.time_budget:g} s; stopped after "
            f"{time.perf_counter() - plan_start:.1f} s); give a larger time budget, or plan once "
            "without one: the decomposition is cached when it finishes.",
            stage,
            budget=True,
        )

    def _result(
        self,
        obj: GraspObject,
        n_fingers: int,
        num_grasps: int,
        seed: int,
        report: RefinementReport,
        accepted: list[_Refined],
        seconds: dict[str, float],
        refine_start: float,
        contact_report: PlanReport,
        scene: Scene | None = None,
    ) -> PlanResult:
        """Rank the accepted grasps, finish the report and assemble the PlanResult."""
        collect_finished()  # a background decomposition that has finished is cached now
        for stage in ("ik", "wrench", "indices"):
            seconds[stage] = sum(e.seconds.get(stage, 0.0) for e in accepted) + report.seconds.get(
                f"{stage}_failed", 0.0
            )
        seconds["refinement"] = time.perf_counter() - refine_start
        report.seconds.update(seconds)
        grasps = _rank(accepted, self.hand)
        if grasps:
            systems = self._object_systems(obj, scene)
            collision_ik = systems.collision_ik()
            grasps = _with_closing_postures(
                systems.any_ik(),
                grasps,
                collision_ik,
                self.config.approach,
                systems.approach_context(collision_ik.system),
            )
        report.accepted = len(grasps)
        report.torque_limited = sum(not g.torques_within_limits for g in grasps)
        report.message = _explain(
            report,
            contact_report,
            num_grasps,
            n_fingers,
            friction=self.config.pipeline.friction,
            normal_error_deg=obj.normal_error_deg,
        )
        return PlanResult(
            grasps=grasps,
            contact_report=contact_report,
            refinement=report,
            object_info=_object_info(obj),
            hand_info=_hand_info(self.hand, self.hand_parameters(n_fingers)),
            n_fingers=n_fingers,
            seed=seed,
            config=self.config,
            scene=scene,
        )

    def refine(
        self,
        obj: GraspObject,
        candidates: list[ContactGrasp],
        n_fingers: int,
        num_grasps: int,
        seed: int = 0,
        progress: Callable[[int, int], None] | None = None,
        contact_report: PlanReport | None = None,
    ) -> PlanResult:
        """Refine given contact candidates (e.g. a baseline's) in order, with the same IK,
        wrench program, indices and final ranking as :meth:`plan`."""
        _, ik, plant_seconds = self._system(obj)
        loads = self._loads(obj, None)
        report = RefinementReport(candidates=len(candidates), coupled=bool(self.hand.couplings))
        accepted: list[_Refined] = []
        start = time.perf_counter()
        self._refine_in_order(
            obj,
            ik,
            loads,
            list(candidates),
            num_grasps,
            report,
            accepted,
            start,
            progress,
            len(candidates),
        )
        self._scene_ik_failures = {}  # plan()'s diagnosis only
        if contact_report is None:
            contact_report = PlanReport.for_given_candidates(obj, n_fingers, len(candidates))
        return self._result(
            obj,
            n_fingers,
            num_grasps,
            seed,
            report,
            accepted,
            {"plant": plant_seconds},
            start,
            contact_report,
        )

    def _refine_against(
        self,
        obj: GraspObject,
        systems: _ObjectSystems,
        candidate: ContactGrasp,
        against: str,
        loads: Any,
        trial: RefinementReport,
        deadline: float | None,
    ) -> tuple[_Refined | None, bool]:
        """Refine ``candidate`` against the convex hull (``against`` "hull"; "hull-tips": with
        the fingertips on the true surface, PlannerParameters.hull_tips_on_surface) or the
        convex pieces ("pieces": waiting for their decomposition until ``deadline``; when it
        runs out ``trial`` says the budget is exhausted), counting in ``trial``. Returns the
        refined grasp or None, and whether the hull's IK or approach rejected it: then the
        pieces may not, it is to be refined again against them, and ``trial``'s counts are
        not its outcome. A rejection by the contacts' wrench or torques is: the pieces would
        not change it (the same contacts within the IK's tolerances); so is an IK failure in
        which no seed got past the program without collision constraints (:func:`_unreachable`:
        the joint limits, not the geometry, keep the fingertips off the contacts, whose
        targets move by less than the hull's gap between the two)."""
        if against != "pieces":
            ik = systems.hull()[1]
            tips = against == "hull-tips"
            entry = self._refine(
                obj,
                ik,
                candidate,
                loads,
                trial,
                systems.approach_context(ik.system),
                tips_on_surface=tips,
            )
            blocked = trial.ik_failed and not _unreachable(trial.ik_failures[-1])
            if entry is None and (blocked or trial.approach_rejected):
                return None, True
            trial.hull_refined = 1
            trial.hull_tips_refined = int(tips)
            return entry, False
        try:
            _, ik = systems.pieces(deadline)
        except DecompositionTimeoutError:
            trial.budget_exhausted = True
            return None, False
        return self._refine(
            obj, ik, candidate, loads, trial, systems.approach_context(ik.system)
        ), False

    def _refine(
        self,
        obj: GraspObject,
        ik: HandIK,
        candidate: ContactGrasp,
        loads: Any,
        report: RefinementReport,
        approach_context: tuple[Any, Any] | None = None,
        *,
        tips_on_surface: bool = False,
    ) -> _Refined | None:
        """Refine one candidate with ``ik`` (IK, contact forces, torques, approach), counting
        in ``report``; ``approach_context``: the approach check's context of ``ik.system``, to
        reuse (:func:`~drake_grasp.approach.plan_approach`); ``tips_on_surface``:
        :meth:`HandIK.solve <drake_grasp.ik.HandIK.solve>`'s. The friction cones are narrowed
        by the object's normal error (:func:`~drake_grasp.quality.narrowed_friction`); on a
        point cloud the achieved contacts' normals are its fingertip normals
        (:meth:`~drake_grasp.pointclouds.CloudObject.fingertip_normals`)."""
        config = self.config
        friction = narrowed_friction(config.pipeline.friction, obj.normal_error_deg)
        start = time.perf_counter()
        solution: IKResult = ik.solve(candidate, tips_on_surface=tips_on_surface)
        ik_seconds = time.perf_counter() - start
        self._scene_ik_failures.pop(candidate.rank, None)
        if not solution.success:
            if ik.system.scene_geometries and not _unreachable(solution.reason):
                self._scene_ik_failures[candidate.rank] = (candidate, ik, tips_on_surface)
            report.ik_failed += 1
            report.ik_failures.append(f"candidate {candidate.rank}: {solution.reason}")
            report.seconds["ik_failed"] = report.seconds.get("ik_failed", 0.0) + ik_seconds
            return None
        fingertip_normals = getattr(obj, "fingertip_normals", None)
        if fingertip_normals is not None:
            # A point cloud's surface is a reconstruction whose facets scatter around the
            # surface's normal: the forces, epsilon and squeeze read the fingertip disc's
            # mean normal instead (CloudObject.fingertip_normals).
            solution = replace(solution, contact_normals=fingertip_normals(solution.contact_points))
        start = time.perf_counter()
        wrench = optimize_contact_forces(
            solution.contact_points,
            solution.contact_normals,
            obj.mass,
            obj.com,
            friction,
            loads=loads,
            torsional_friction=config.pipeline.torsional_friction,
            max_normal_force=config.max_finger_force,
        )
        wrench_seconds = time.perf_counter() - start
        if not wrench.feasible:
            report.wrench_failed += 1
            report.wrench_failures.append(f"candidate {candidate.rank}: {wrench.reason}")
            report.seconds["wrench_failed"] = (
                report.seconds.get("wrench_failed", 0.0) + wrench_seconds
            )
            report.seconds["ik_failed"] = report.seconds.get("ik_failed", 0.0) + ik_seconds
            return None
        start = time.perf_counter()
        indices = kinematic_indices(ik, solution)
        # Joint torques as the actuators carry them: a coupled joint's torque is carried by its
        # leader's actuator (B^T tau, B from the couplings); the rest are the joints' own.
        B, _ = self.hand.coupling_matrix()
        independent = self.hand.independent_joints
        per_joint = np.array([joint_torques(indices.jacobians, f) for f in wrench.forces])
        torques = per_joint @ B
        worst = np.max(np.abs(torques), axis=0)
        limits = self.hand.effort_limits[independent]
        effort = np.where(np.isfinite(limits) & (limits > 0), limits, np.inf)
        actuated_names = [
            n for n, free in zip(self.hand.joint_names, independent, strict=True) if free
        ]
        epsilon = force_closure_epsilon(
            solution.contact_points,
            solution.contact_normals,
            obj.com,
            obj.characteristic_length,
            friction,
            config.pipeline.cone_edges,
            config.pipeline.torsional_friction,
        )
        squeeze = balanced_squeeze(
            solution.contact_points,
            solution.contact_normals,
            obj.com,
            squeeze_to_hold(
                obj.mass,
                len(solution.fingers),
                friction,
                config.push_factor,
                config.squeeze_safety,
                wrench.finger_max_normal_force,
                net_force=largest_load_force(loads),
            ),
            friction,
        )
        squeeze_torques = (
            np.abs(B.T @ joint_torques(indices.jacobians, squeeze))
            if squeeze is not None
            else np.zeros_like(worst)
        )
        ratio = float(max(np.max(worst / effort), np.max(squeeze_torques / effort)))
        if config.max_torque_ratio is not None and ratio > config.max_torque_ratio:
            if np.max(squeeze_torques / effort) >= np.max(worst / effort):
                joint = int(np.argmax(squeeze_torques / effort))
                need, case = squeeze_torques[joint], "to squeeze"
            else:
                joint = int(np.argmax(worst / effort))
                need = worst[joint]
                case = f"for {wrench.labels[int(np.argmax(np.abs(torques[:, joint])))]}"
            report.torque_rejected += 1
            report.torque_failures.append(
                f"candidate {candidate.rank}: {actuated_names[joint]} needs "
                f"{need:.2f} N m {case}, more than {config.max_torque_ratio:.0%} of its "
                f"{effort[joint]:.2f} N m limit"
            )
            for stage, value in (("ik", ik_seconds), ("wrench", wrench_seconds)):
                report.seconds[f"{stage}_failed"] = (
                    report.seconds.get(f"{stage}_failed", 0.0) + value
                )
            return None
        approach = None
        if config.approach is not None:
            approach_start = time.perf_counter()
            approach = plan_approach(
                ik.system,
                solution.joint_positions,
                solution.X_W_root,
                solution.X_W_palm,
                solution.fingers,
                solution.contact_points,
                solution.contact_normals,
                config.approach,
                approach_context,
            )
            report.seconds["approach"] = (
                report.seconds.get("approach", 0.0) + time.perf_counter() - approach_start
            )
            if not approach.ok:
                report.approach_rejected += 1
                report.approach_failures.append(f"candidate {candidate.rank}: {approach.reason}")
                for stage, value in (("ik", ik_seconds), ("wrench", wrench_seconds)):
                    report.seconds[f"{stage}_failed"] = (
                        report.seconds.get(f"{stage}_failed", 0.0) + value
                    )
                return None
        down = wrench.labels.index("gravity -z") if "gravity -z" in wrench.labels else 0
        return _Refined(
            solution=solution,
            wrench=wrench,
            indices=indices,
            candidate=candidate,
            torques=np.max(np.abs(per_joint), axis=0),
            torque_ratio=ratio,
            squeeze=squeeze if squeeze is not None else np.zeros((len(solution.fingers), 3)),
            epsilon=epsilon,
            gravity_case=down,
            approach=approach,
            seconds={
                "ik": ik_seconds,
                "wrench": wrench_seconds,
                "indices": time.perf_counter() - start,
            },
        )


class _ObjectSystems:
    """The inverse-kinematics systems of one object in one scene for one planner: against
    the convex hull (:func:`~drake_grasp.decomposition.hull_pieces`) and against the convex
    pieces, each built when first asked for. ``seconds``: time spent building them;
    ``waited``: time spent waiting for the decomposition."""

    def __init__(self, planner: GraspPlanner, obj: GraspObject, geometry: Any) -> None:
        self._planner, self._obj, self._geometry = planner, obj, geometry
        self._hull: tuple[HandObjectPlant, HandIK] | None = None
        self._pieces: tuple[HandObjectPlant, HandIK] | None = None
        self._deadline: float | None = None
        self.seconds = 0.0
        self.waited = 0.0
        # One approach-check context per built system (plan_approach resets its positions),
        # keyed by the system's id next to the system it belongs to.
        self._approach_contexts: dict[int, tuple[HandObjectPlant, tuple[Any, Any]]] = {}
        config = planner.config
        # A convex object is its own hull: one system, the pieces'.
        self.hull_first = bool(config.hull_first) and not is_convex(obj.mesh)
        self.hull_tips_on_surface = bool(config.hull_tips_on_surface)
        # The sphere is placed within the position box (sqrt(3) half-widths in distance) of
        # touching the hull; the hull this far from the true surface keeps it within the
        # contact tolerance of the true surface (PlannerParameters.hull_first).
        ik = config.ik
        self.hull_tolerance = ik.contact_tolerance - math.sqrt(3.0) * ik.position_tolerance

    @property
    def deadline(self) -> float | None:
        """The IK deadline (HandIK.deadline) of both systems."""
        return self._deadline

    @deadline.setter
    def deadline(self, value: float | None) -> None:
        self._deadline = value
        for built in (self._hull, self._pieces):
            if built is not None:
                built[1].deadline = value

    def hull_fits(self, candidate: ContactGrasp) -> bool:
        """Whether every contact of ``candidate`` is within ``hull_tolerance`` of the hull
        (always False without ``hull_first``)."""
        if not self.hull_first:
            return False
        return bool(hull_gaps(self._obj.mesh, candidate.points).max() <= self.hull_tolerance)

    def hull(self) -> tuple[HandObjectPlant, HandIK]:
        """The plant and IK against the convex hull."""
        if self._hull is None:
            self._hull = self._build(hull_pieces(self._obj.mesh))
        return self._hull

    def pieces(self, deadline: float | None = None) -> tuple[HandObjectPlant, HandIK]:
        """The plant and IK against the convex pieces, waiting for the decomposition until
        ``deadline`` (perf_counter time; DecompositionTimeoutError)."""
        if self._pieces is None:
            obj = self._obj
            start = time.perf_counter()
            try:
                pieces = convex_pieces(
                    obj.mesh,
                    obj.mesh_hash or None,
                    timeout=None if deadline is None else max(deadline - start, 0.0),
                )
            finally:
                self.waited += time.perf_counter() - start
            self._pieces = self._build(pieces)
        return self._pieces

    def approach_context(self, system: HandObjectPlant) -> tuple[Any, Any]:
        """A (diagram, plant) context pair of ``system`` for the approach checks, made once."""
        entry = self._approach_contexts.get(id(system))
        if entry is None or entry[0] is not system:
            entry = (system, system.create_context())
            self._approach_contexts[id(system)] = entry
        return entry[1]

    def collision_ik(self) -> HandIK:
        """The pieces' IK when built, else the hull's when built, else the pieces'."""
        built = self._pieces or self._hull
        return built[1] if built is not None else self.pieces()[1]

    def any_ik(self) -> HandIK:
        """An IK already built (hull or pieces: the same kinematics), else the pieces'."""
        built = self._hull or self._pieces
        return built[1] if built is not None else self.pieces()[1]

    def _build(self, pieces: Any) -> tuple[HandObjectPlant, HandIK]:
        start = time.perf_counter()
        planner = self._planner
        system = build_plant(
            planner.hand,
            self._obj,
            friction=planner.config.pipeline.friction,
            scene=self._geometry,
            pieces=pieces,
        )
        ik = HandIK(system, self._obj, planner.config.ik)
        ik.deadline = self._deadline
        self.seconds += time.perf_counter() - start
        return system, ik


#: IK failures :meth:`GraspPlanner._diagnose_scene` solves again without the scene.
SCENE_DIAGNOSIS = 3


def _unreachable(failure: str) -> bool:
    """Whether an IK failure sentence says every seed failed before the collision
    constraints (HandIK's first program): the fingertips cannot be put on the contacts with
    the joint limits alone, whatever the object's collision geometry."""
    return (
        "with collision constraints" not in failure and "without collision constraints" in failure
    )


def _add_counts(report: RefinementReport, trial: RefinementReport) -> None:
    """Add ``trial``'s outcome counts and failure lists to ``report`` (not ``refined``, the
    seconds or the flags)."""
    for name in (
        "ik_failed",
        "wrench_failed",
        "torque_rejected",
        "approach_rejected",
        "screened",
        "hull_refined",
        "hull_tips_refined",
    ):
        setattr(report, name, getattr(report, name) + getattr(trial, name))
    for name in _FAILURE_LISTS:
        getattr(report, name).extend(getattr(trial, name))


_FAILURE_LISTS = (
    "ik_failures",
    "wrench_failures",
    "torque_failures",
    "approach_failures",
    "screen_failures",
)


def _in_rank_order(report: RefinementReport) -> None:
    """Sort ``report``'s failure lists ("candidate {rank}: ...") by candidate rank: the
    hull-first passes visit candidates out of the pipeline's order, and the sentences that
    name the first failure of a kind (the stop rule's, the no-grasp sentence) should name
    the same candidate whatever the visit order was."""
    for name in _FAILURE_LISTS:
        getattr(report, name).sort(key=_failure_rank)


def _failure_rank(failure: str) -> int:
    head = failure.split(":", 1)[0].split()
    return int(head[1]) if len(head) == 2 and head[1].isdigit() else -1


def _past(deadline: float | None) -> bool:
    """Whether the perf_counter ``deadline`` (None: none) has passed."""
    return deadline is not None and time.perf_counter() > deadline


def _rank(entries: list[_Refined], hand: HandDescription) -> list[RefinedGrasp]:
    """Order refined grasps by the final-choice score (module docstring)."""
    if not entries:
        return []

    def normalized(key: Callable[[_Refined], float]) -> np.ndarray:
        values = np.array([max(key(e), 0.0) for e in entries])
        best = values.max()
        return values / best if best > 0 else np.ones_like(values)

    epsilon = normalized(lambda e: e.epsilon)
    margin = normalized(lambda e: e.wrench.margin or 0.0)
    manipulability = normalized(lambda e: e.indices.manipulability)
    limits = np.array([e.indices.joint_limit_index for e in entries])
    stacked = np.maximum(np.stack([epsilon, margin, manipulability, limits]), 1e-3)
    score = np.exp(np.mean(np.log(stacked), axis=0))
    within = np.array([e.torque_ratio <= 1.0 for e in entries])
    # A point cloud's grasps on observed surface before those relying on assumed surface.
    assumed = [e.candidate.relies_on_assumed for e in entries]
    order = sorted(range(len(entries)), key=lambda i: (assumed[i], not within[i], -score[i], i))
    grasps = []
    for rank, i in enumerate(order):
        e = entries[i]
        s, w, k = e.solution, e.wrench, e.indices
        grasps.append(
            RefinedGrasp(
                rank=rank,
                fingers=s.fingers,
                joint_names=hand.joint_names,
                joint_positions=s.joint_positions,
                X_W_root=s.X_W_root,
                X_W_palm=s.X_W_palm,
                q=s.q,
                contact_points=s.contact_points,
                contact_normals=s.contact_normals,
                sphere_centers=s.sphere_centers,
                contact_residuals=s.contact_residuals,
                pad_angles_deg=s.pad_angles_deg,
                max_penetration=s.max_penetration,
                min_clearance=s.min_clearance,
                forces=w.forces[e.gravity_case],
                load_labels=w.labels,
                load_forces=w.forces,
                squeeze_forces=e.squeeze,
                max_normal_force=w.max_normal_force,
                finger_max_normal_force=w.finger_max_normal_force,
                wrench_margin=float(w.margin or 0.0),
                joint_torques=e.torques,
                torque_ratio=e.torque_ratio,
                epsilon=e.epsilon,
                manipulability=k.manipulability,
                joint_limit_index=k.joint_limit_index,
                score=float(score[i]),
                contact=e.candidate,
                ik_solver=s.solver,
                ik_attempts=s.attempts,
                seconds=e.seconds,
                pregrasp_joint_positions=(
                    e.approach.pregrasp_joint_positions if e.approach else np.zeros(0)
                ),
                approach=e.approach.waypoints if e.approach else np.zeros((0, 4, 4)),
            )
        )
    return grasps


def _with_closing_postures(
    ik: HandIK,
    grasps: list[RefinedGrasp],
    collision_ik: HandIK,
    approach: ApproachParameters | None,
    context: tuple[Any, Any],
) -> list[RefinedGrasp]:
    """``grasps`` with their IK pregrasp and squeeze postures
    (:func:`drake_grasp.ik.closing_postures`, kinematics only, on ``ik``). The IK pregrasp
    moves the contacting fingertips out with the least joint motion, which can swing another
    link of the finger into the object (measured: the Allegro on the YCB pudding box, where
    MuJoCo's closing from it pushed the box 9-13 cm); where it or the closing from it
    collides (:func:`drake_grasp.approach.closing_blocked` on ``collision_ik``'s plant, the
    pieces' when built, else the hull's, which contains the object; on ``context``, the
    approach checks' context of that system), the grasp's own pre-grasp from the approach
    check is used instead, which passed that check."""
    out = []
    for g in grasps:
        closing = closing_postures(ik, g)
        pregrasp, offsets = closing.pregrasp, closing.offsets
        if approach is not None and len(g.pregrasp_joint_positions):
            blocked = closing_blocked(
                collision_ik.system,
                pregrasp,
                g.joint_positions,
                g.X_W_root,
                g.fingers,
                approach,
                context,
            )
            if blocked:
                pregrasp = np.asarray(g.pregrasp_joint_positions, float).copy()
                offsets = offsets.copy()
                offsets[:, 0] = fingertip_offsets(ik, g, pregrasp)
        out.append(
            replace(
                g,
                ik_pregrasp_joint_positions=pregrasp,
                squeeze_joint_positions=closing.squeeze,
                closing_offsets=offsets,
            )
        )
    return out


def _explain(
    report: RefinementReport,
    contacts: PlanReport,
    wanted: int,
    n: int,
    *,
    friction: float,
    normal_error_deg: float,
) -> str:
    if report.candidates == 0:
        return f"No refined {n}-finger grasp: the contact pipeline found none. {contacts.message}"
    text = (
        f"Refined {report.refined} of {report.candidates} candidates: {report.accepted} "
        f"accepted, {report.ik_failed} failed inverse kinematics, {report.wrench_failed} "
        "failed the contact-wrench optimization"
    )
    if report.torque_rejected:
        text += (
            f", {report.torque_rejected} need more joint torque than the hand's effort "
            "limits to hold the design loads"
        )
    if report.torque_limited:
        text += f"; {report.torque_limited} need more joint torque than the hand's limits"
    if report.approach_rejected:
        text += (
            f", {report.approach_rejected} have no collision-free approach (pre-grasp, "
            "approach along the palm axis, closing)"
        )
    if report.screened:
        text += (
            f", {report.screened} are out of the fingers' reach (skipped before IK; "
            f"first: {report.screen_failures[0]})"
        )
    text += "."
    if report.stopped:
        text += f" {report.stopped}"
    unreachable = [f for f in report.ik_failures if _unreachable(f)]
    if unreachable:
        text += (
            f" {len(unreachable)} of the IK failures are unreachable even with collisions "
            "ignored: the fingertips cannot be put on those contacts with the hand's "
            "joint limits" + (" and joint couplings" if report.coupled else "") + "."
        )
    if report.scene_ik_checked:
        checked, blocked = report.scene_ik_checked, report.scene_ik_blocked
        first = "the IK failure" if checked == 1 else f"the first {checked} IK failures"
        if blocked == checked:
            text += (
                f" The table or an obstacle is what blocks {first}: "
                f"{'it finds a posture' if checked == 1 else 'each finds a posture'} "
                "with them taken out (checked again from the first seed without the scene)."
            )
        elif blocked:
            text += (
                f" The table or an obstacle blocks {blocked} of {first}: those find a "
                "posture with them taken out (checked again from the first seed without the "
                "scene); the rest do not."
            )
        else:
            text += (
                f" The scene is not what blocks {first}: "
                f"{'it does not find' if checked == 1 else 'none finds'} a posture with the table "
                "and obstacles taken out either."
            )
    if report.accepted < wanted:
        if report.budget_exhausted:
            text += " The time budget ran out."
        if report.ik_failures:
            text += f" First IK failure: {report.ik_failures[0]}"
        if report.wrench_failures:
            text += f" First wrench failure: {report.wrench_failures[0]}"
        if report.torque_failures:
            text += f" First torque rejection: {report.torque_failures[0]}"
        if report.approach_failures:
            text += f" First approach rejection: {report.approach_failures[0]}"
        if report.torque_rejected and normal_error_deg > 0:
            narrowed = narrowed_friction(friction, normal_error_deg)
            text = (
                text.rstrip(". ")
                + "."
                + (
                    f" The object's normals may be {normal_error_deg:g} deg off (a single view's "
                    f"estimate), so its friction cones were narrowed to mu = {narrowed:.3g}, "
                    f"which asks for a squeeze {friction / narrowed:.2f} times the one at mu = "
                    f"{friction:g}; normal_error_deg=0 (CLI --normal-error 0) plans with the "
                    "full cone, at the risk of grasps the normals' error takes."
                )
            )
    return text


def _object_info(obj: GraspObject) -> dict:
    source = str(Path(obj.source).resolve()) if obj.source else None
    return {
        "name": obj.name,
        "source": source,
        "mass": obj.mass,
        "com": obj.com.tolist(),
        "com_is_override": obj.com_is_override,
        "inertia": obj.inertia.tolist(),
        "mass_method": obj.mass_method,
        "watertight": obj.watertight,
        "extents": obj.extents.tolist(),
        "mesh_hash": obj.mesh_hash,
    }


def _hand_info(hand: HandDescription, params: HandParameters) -> dict:
    return {
        "model_path": str(Path(hand.model_path).resolve()),
        "model_name": hand.model_name,
        "fingers": list(hand.finger_names),
        "joint_names": list(hand.joint_names),
        "root_body": hand.root_body,
        "palm_body": hand.palm_body,
        "floating_base_joint": hand.floating_base_joint,
        "parameters": params.to_dict(),
    }
