"""The contact pipeline, METHOD part A end to end: object -> regions -> candidates ->
feasibility -> quality -> hierarchical ranking with force closure, and the report of it.

:class:`ContactPlanner` holds what does not depend on the finger count (the object, its regions,
the ray caster), so planning for n = 2..5 computes the regions once; :func:`plan_contacts` is
the one-call form.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import trimesh

from ._deprecation import renamed
from ._validate import require_int, require_seed
from .candidates import CandidateSet, concatenate_candidates, generate_candidates
from .errors import InvalidParameterError
from .feasibility import (
    FEASIBILITY_TESTS,
    FeasibilityResult,
    check_feasibility,
    concatenate_feasibility,
)
from .objects import GraspObject, load_object
from .parameters import HandParameters, PipelineParameters
from .quality import narrowed_friction
from .ranking import ContactGrasp, ForceClosureStats, quality_table, select_force_closure
from .raycast import RayCaster
from .regions import RegionSet, compute_regions
from .scene import SceneGeometry

#: PlanReport fields whose JSON key is their name before issue 11 (the centre of mass was
#: "cog"), kept so that files written before and after read the same.
_REPORT_JSON_KEYS = {"candidates_through_com": "candidates_through_cog"}


@dataclass
class PlanReport:
    """How the contact pipeline got to its result, stage by stage (for people and logs).

    ``rejected`` counts the candidates rejected by each feasibility test (in test order);
    ``seconds`` the wall time of each stage; ``message`` is one sentence, and says why when
    no grasp was found. For a partial point-cloud view whose observed surface gave fewer
    grasps than asked (:meth:`ContactPlanner.plan`), ``observed_only_message`` says why, and
    ``assumed_grasps`` counts the grasps with a contact on the completion (the counts above
    then cover both passes).
    """

    object_name: str
    n_fingers: int
    num_elements: int
    num_patches: int
    num_grasping_regions: int
    class_counts: dict[str, int]
    regions_too_small: int
    regions_not_minimal_inertia: int
    mass_method: str
    object_notes: list[str]
    ray_backend: str
    rays_cast: int = 0
    rays_missed: int = 0
    rays_own_region: int = 0
    rays_leaving_at_thumb: int = 0
    snapped_contacts: int = 0
    candidates: int = 0
    candidates_through_com: int = 0
    fallback_used: bool = False
    rejected: dict[str, int] = field(default_factory=dict)
    scene_blocked: int = 0
    scene_only: int = 0
    feasible: int = 0
    force_closure_evaluated: int = 0
    force_closure_passed: int = 0
    force_closure_failed: int = 0
    duplicates_skipped: int = 0
    grasps: int = 0
    seconds: dict[str, float] = field(default_factory=dict)
    message: str = ""
    assumed_grasps: int = 0
    observed_only_message: str = ""

    candidates_through_cog = renamed("candidates_through_cog", "candidates_through_com")

    def to_dict(self) -> dict:
        return {_REPORT_JSON_KEYS.get(k, k): v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> PlanReport:
        """Inverse of :meth:`to_dict`."""
        field_of = {key: name for name, key in _REPORT_JSON_KEYS.items()}
        return cls(**{field_of.get(k, k): v for k, v in data.items()})

    @classmethod
    def for_given_candidates(
        cls, obj: GraspObject, n_fingers: int, count: int, source: str = "given"
    ) -> PlanReport:
        """The report of candidates that did not come from this pipeline (a baseline's, or a
        caller's own): no regions, every candidate counted as a grasp."""
        return cls(
            object_name=obj.name,
            n_fingers=n_fingers,
            num_elements=0,
            num_patches=0,
            num_grasping_regions=0,
            class_counts={},
            regions_too_small=0,
            regions_not_minimal_inertia=0,
            mass_method=obj.mass_method,
            object_notes=list(obj.notes),
            ray_backend="",
            candidates=count,
            grasps=count,
            message=f"{count} {source} candidates",
        )

    def summary(self) -> str:
        """A few human-readable lines."""
        rejected = ", ".join(f"{k} {v}" for k, v in self.rejected.items())
        timing = ", ".join(f"{k} {1000 * v:.0f} ms" for k, v in self.seconds.items())
        return (
            f"{self.object_name}, n = {self.n_fingers}: |R| = {self.num_elements}, "
            f"|R_C| = {self.num_patches}, |R_G| = {self.num_grasping_regions}; "
            f"{self.candidates} candidates, rejected: {rejected}; {self.feasible} feasible; "
            f"force closure {self.force_closure_passed}/{self.force_closure_evaluated}; "
            f"{self.grasps} grasps.\n{self.message}\nTime: {timing}."
        )


@dataclass(frozen=True)
class ContactPlan:
    """The result of the contact pipeline for one finger count: ranked grasps (best first)
    and the report; the object, regions, candidates and feasibility are kept for inspection."""

    grasps: list[ContactGrasp]
    report: PlanReport
    object: GraspObject
    regions: RegionSet
    candidates: CandidateSet
    feasibility: FeasibilityResult

    @property
    def best(self) -> ContactGrasp | None:
        return self.grasps[0] if self.grasps else None

    def to_dict(
        self, hand: HandParameters | None = None, params: PipelineParameters | None = None
    ) -> dict:
        """JSON-ready summary: the object's mass properties, the grasps and the report."""
        obj = self.object
        data = {
            "object": {
                "name": obj.name,
                "source": obj.source,
                "mass": obj.mass,
                "com": obj.com.tolist(),
                "com_is_override": obj.com_is_override,
                "inertia": obj.inertia.tolist(),
                "mass_method": obj.mass_method,
                "watertight": obj.watertight,
                "extents": obj.extents.tolist(),
                "mesh_hash": obj.mesh_hash,
            },
            "grasps": [g.to_dict() for g in self.grasps],
            "report": self.report.to_dict(),
        }
        if hand is not None:
            data["hand"] = hand.to_dict()
        if params is not None:
            data["parameters"] = params.to_dict()
        return data


class ContactPlanner:
    """Contact sets only (METHOD part A): no hand model; :class:`~drake_grasp.GraspPlanner`
    refines them into a hand's postures.

    Plans contact sets on one object for any finger count: fingertip points and normals with
    their quality indices, from hand parameters alone (fingertip radius, aperture, palm size);
    no kinematics. For postures of a real hand (inverse kinematics, contact forces, torques)
    use :class:`drake_grasp.GraspPlanner`, which starts from these contact sets.

    Args:
        obj: a :class:`GraspObject`, a mesh path or a ``trimesh.Trimesh`` (loaded with
            :func:`load_object` defaults; pass a GraspObject for scale, mass or CoG options).
        hand: hand parameters (defaults: a human hand).
        params: pipeline parameters.
        ray_backend: "auto", "embree" or "python".
        scene: the table and obstacles in the object frame
            (:meth:`drake_grasp.scene.Scene.in_object_frame`), or None (free-floating).
    """

    def __init__(
        self,
        obj: GraspObject | str | Path | trimesh.Trimesh,
        hand: HandParameters | None = None,
        params: PipelineParameters | None = None,
        ray_backend: str = "auto",
        scene: SceneGeometry | None = None,
    ) -> None:
        start = time.perf_counter()
        self.object = obj if isinstance(obj, GraspObject) else load_object(obj)
        # Only a load done here is timed; a GraspObject passed in was loaded by the caller.
        self.load_seconds = None if isinstance(obj, GraspObject) else time.perf_counter() - start
        self.hand = hand or HandParameters()
        self.params = params or PipelineParameters()
        self.scene = scene
        if not isinstance(self.hand, HandParameters):
            raise InvalidParameterError(
                f"hand must be a HandParameters, got {type(self.hand).__name__}"
            )
        if not isinstance(self.params, PipelineParameters):
            raise InvalidParameterError(
                f"params must be a PipelineParameters, got {type(self.params).__name__}"
            )
        # The cones every stage plans with: mu narrowed by the object's normal error (a single
        # view's; quality.narrowed_friction); self.params keeps the physical mu.
        self._cones = self.params.replace(
            friction=narrowed_friction(self.params.friction, self.object.normal_error_deg)
        )
        start = time.perf_counter()
        self.caster = RayCaster(self.object.mesh, ray_backend)
        self.regions = compute_regions(self.object, self.hand, self._cones, self.caster)
        self.region_seconds = time.perf_counter() - start
        # A partial view's second pass (:meth:`_completed_pass`): object, regions, seconds.
        self._completed: tuple[GraspObject, RegionSet, float] | None = None

    def plan(self, n_fingers: int = 3, seed: int = 0, num_grasps: int | None = None) -> ContactPlan:
        """Ranked force-closure contact sets for ``n_fingers`` fingers (METHOD A3-A6)."""
        if (
            isinstance(n_fingers, bool)
            or not isinstance(n_fingers, (int, np.integer))
            or not 2 <= n_fingers <= 5
        ):
            raise InvalidParameterError(
                f"n_fingers must be an integer from 2 to 5 (a thumb and 1 to 4 opposed fingers), "
                f"got {n_fingers!r}"
            )
        n_fingers = int(n_fingers)
        if n_fingers > self.hand.num_fingers:
            raise InvalidParameterError(
                f"the hand has {self.hand.num_fingers} fingers, so it cannot make a "
                f"{n_fingers}-finger grasp: ask for n_fingers <= {self.hand.num_fingers} or use a "
                "hand with more fingers"
            )
        seed = require_seed(seed)
        if num_grasps is not None:
            num_grasps = require_int("num_grasps", num_grasps, 1)
        params = self._cones if num_grasps is None else self._cones.replace(num_grasps=num_grasps)
        obj, regions = self.object, self.regions
        report = PlanReport(
            object_name=obj.name,
            n_fingers=n_fingers,
            num_elements=regions.num_elements,
            num_patches=regions.num_patches,
            num_grasping_regions=regions.num_grasping,
            class_counts=regions.class_counts(),
            regions_too_small=regions.too_small,
            regions_not_minimal_inertia=regions.not_minimal_inertia,
            mass_method=obj.mass_method,
            object_notes=list(obj.notes),
            ray_backend=self.caster.backend,
        )
        if self.load_seconds is not None:
            report.seconds["load"] = self.load_seconds
        report.seconds["regions"] = self.region_seconds

        candidates, feasibility, grasps, stats = self._passes(
            obj, regions, n_fingers, int(seed), params, report, None, []
        )
        completed = self._completed_pass()
        if completed is not None and len(grasps) < params.num_grasps:
            # A partial view: too few grasps on observed surface alone. Say why, then let
            # contacts lie on the completion's copy of it too, after the observed grasps.
            self._fill(report, candidates, feasibility, grasps, stats)
            report.observed_only_message = _explain(report, stats, self.hand, params)
            spread = getattr(obj, "observed_normal_spread", None)
            if spread is not None:
                need = 180.0 - 2.0 * math.degrees(math.atan(params.friction))
                span = spread()
                report.observed_only_message += (
                    f" (One view: its reliable normals span at most {span:.0f} degrees; "
                    f"two opposed contacts need {need:.0f} at mu = {params.friction:.3g}"
                    + (
                        f" ({self.params.friction:g} with its cone narrowed by "
                        f"{obj.normal_error_deg:g} deg for the normals' error)"
                        if obj.normal_error_deg > 0
                        else ""
                    )
                    + (
                        ", so no two observed contacts can squeeze against each other.)"
                        if span < need
                        else ": the directions allow a squeeze, the observed patches' "
                        "positions and the CoG did not.)"
                    )
                )
            observed = len(grasps)
            candidates, feasibility, grasps, more = self._passes(
                *completed, n_fingers, int(seed), params, report, (candidates, feasibility), grasps
            )
            stats = stats.merged(more)
            report.assumed_grasps = len(grasps) - observed
            report.seconds["regions_completed"] = self._completed[2]
            regions = completed[1]
        assumed = getattr(obj, "assumed_contacts", None)
        if assumed is not None:
            grasps = [
                replace(g, assumed=tuple(bool(a) for a in assumed(g.points, g.normals)))
                for g in grasps
            ]
        self._fill(report, candidates, feasibility, grasps, stats)
        report.message = _explain(report, stats, self.hand, params)
        if report.observed_only_message:
            report.message += (
                f" Observed surface alone: {report.observed_only_message} "
                f"{report.assumed_grasps} grasp(s) rely on the partial view's completion "
                "(a contact on assumed surface; ranked after the observed ones)."
            )
        return ContactPlan(grasps, report, obj, regions, candidates, feasibility)

    def _completed_pass(self) -> tuple[GraspObject, RegionSet] | None:
        """The object letting contacts lie on a partial view's completion too, and its regions
        (computed once), or None (a mesh, a full view, the "observed" contact policy)."""
        relax = getattr(self.object, "with_completed_contacts", None)
        completed = relax() if relax is not None else None
        if completed is None:
            return None
        if self._completed is None:
            start = time.perf_counter()
            regions = compute_regions(completed, self.hand, self._cones, self.caster)
            self._completed = (completed, regions, time.perf_counter() - start)
        return self._completed[:2]

    def _passes(
        self,
        obj: GraspObject,
        regions: RegionSet,
        n_fingers: int,
        seed: int,
        params: PipelineParameters,
        report: PlanReport,
        earlier: tuple[CandidateSet, FeasibilityResult] | None,
        accepted: list[ContactGrasp],
    ) -> tuple[CandidateSet, FeasibilityResult, list[ContactGrasp], ForceClosureStats]:
        """The CoG-line candidates, then (when too few grasps) the normal-line fallback."""
        candidates, feasibility, grasps, stats = self._run(
            obj,
            regions,
            params.opposite_mode,
            n_fingers,
            seed,
            params,
            report.seconds,
            earlier,
            accepted,
        )
        if (
            params.opposite_mode == "cog"
            and params.normal_fallback
            and (len(grasps) < params.num_grasps)
        ):
            candidates, feasibility, grasps, fallback_stats = self._run(
                obj,
                regions,
                "normal",
                n_fingers,
                seed,
                params,
                report.seconds,
                (candidates, feasibility),
                grasps,
            )
            report.fallback_used = True
            stats = stats.merged(fallback_stats)
        return candidates, feasibility, grasps, stats

    @staticmethod
    def _fill(
        report: PlanReport,
        candidates: CandidateSet,
        feasibility: FeasibilityResult,
        grasps: list[ContactGrasp],
        stats: ForceClosureStats,
    ) -> None:
        """The report's candidate, feasibility and force-closure counts."""
        report.candidates = candidates.size
        report.candidates_through_com = int(candidates.through_com.sum())
        report.rays_cast = candidates.rays_cast
        report.rays_missed = candidates.rays_missed
        report.rays_own_region = candidates.rays_own_region
        report.rays_leaving_at_thumb = candidates.rays_leaving_at_thumb
        report.snapped_contacts = candidates.snapped
        report.rejected = dict(feasibility.rejected)
        report.scene_blocked = feasibility.scene_blocked
        report.scene_only = feasibility.scene_only
        report.feasible = feasibility.num_feasible
        report.force_closure_evaluated = stats.evaluated
        report.force_closure_passed = stats.passed
        report.force_closure_failed = stats.failed
        report.duplicates_skipped = stats.duplicates_skipped
        report.grasps = len(grasps)

    def _run(
        self,
        obj: GraspObject,
        regions: RegionSet,
        mode: str,
        n_fingers: int,
        seed: int,
        params: PipelineParameters,
        seconds: dict[str, float],
        earlier: tuple[CandidateSet, FeasibilityResult] | None,
        accepted: list[ContactGrasp],
    ) -> tuple[CandidateSet, FeasibilityResult, list[ContactGrasp], ForceClosureStats]:
        """Candidates, feasibility, quality and ranking on ``obj`` and its ``regions`` for one
        opposite-point mode, appended to the ``earlier`` mode's candidates; stage times add up
        in ``seconds``."""

        def timed(stage: str, start: float) -> None:
            seconds[stage] = seconds.get(stage, 0.0) + time.perf_counter() - start

        start = time.perf_counter()
        candidates = generate_candidates(
            obj,
            regions,
            n_fingers,
            self.hand,
            params,
            self.caster,
            seed=seed,
            mode=mode,
        )
        timed("candidates", start)
        start = time.perf_counter()
        feasibility = check_feasibility(obj, candidates, self.hand, params, self.scene)
        timed("feasibility", start)
        offset = 0
        if earlier is not None:
            offset = earlier[0].size
            candidates = concatenate_candidates(earlier[0], candidates)
            feasibility = concatenate_feasibility(earlier[1], feasibility)
        start = time.perf_counter()
        feasible = np.flatnonzero(feasibility.feasible[offset:]) + offset
        table = quality_table(obj, candidates, feasible)
        timed("quality", start)
        start = time.perf_counter()
        grasps, stats = select_force_closure(
            obj,
            candidates,
            feasibility.palm_direction,
            feasible,
            table,
            self.hand,
            params,
            accepted,
        )
        timed("ranking", start)
        return candidates, feasibility, grasps, stats


def plan_contacts(
    obj: GraspObject | str | Path | trimesh.Trimesh,
    n_fingers: int = 3,
    hand: HandParameters | None = None,
    params: PipelineParameters | None = None,
    seed: int = 0,
    num_grasps: int | None = None,
) -> ContactPlan:
    """Ranked force-closure contact sets for one object and finger count (METHOD part A).

    >>> plan = plan_contacts("mug.obj", n_fingers=3)   # doctest: +SKIP
    >>> plan.best.points, plan.report.summary()        # doctest: +SKIP
    """
    return ContactPlanner(obj, hand, params).plan(n_fingers, seed=seed, num_grasps=num_grasps)


def _explain(
    report: PlanReport, stats: ForceClosureStats, hand: HandParameters, params: PipelineParameters
) -> str:
    n = report.n_fingers
    if report.grasps:
        text = (
            f"Found {report.grasps} force-closure {n}-finger grasp(s) after evaluating "
            f"{stats.evaluated} ranked candidate(s)."
        )
        if report.grasps < params.num_grasps:
            text += f" Fewer than the {params.num_grasps} asked for: " + _shortfall(report, stats)
        return text
    if report.num_grasping_regions == 0 and report.candidates == 0:
        return (
            f"No {n}-finger grasp: none of the {report.num_patches} surface patches is a "
            f"grasping region ({report.regions_too_small} are smaller than a fingertip, "
            f"{report.regions_not_minimal_inertia} have no line through the CoG that leaves the "
            f"object within the friction cone at mu = {params.friction}). Try a larger friction "
            "coefficient, a smaller fingertip radius, or check the CoG and the mesh normals."
        )
    if report.candidates == 0:
        return (
            f"No {n}-finger grasp: no ray from the {report.num_grasping_regions} thumb positions "
            f"found a far-side contact ({report.rays_missed} rays missed the object, "
            f"{report.rays_own_region} hit the thumb's own region, {report.rays_leaving_at_thumb} "
            "left the object at the thumb). The object may be too thin or too small for the "
            f"finger angle phi_F = {hand.finger_angle_deg} degrees."
        )
    if report.feasible == 0 and report.scene_only:
        one = report.scene_only == 1
        which = (
            f"the one candidate of the {report.candidates} that passes every other feasibility "
            "test puts"
            if one
            else f"the {report.scene_only} of the {report.candidates} candidates that pass "
            "every other feasibility test each put"
        )
        return (
            f"No {n}-finger grasp: the table or an obstacle is the reason: {which} a fingertip "
            "(its radius plus the scene clearance) into the table or an obstacle, or "
            f"{'has' if one else 'have'} the palm's way blocked by it (with the scene: "
            f"{_rejections(report)}). An object lying flat offers only its top and sides: "
            "move the object or the obstacle, or plan without the table."
        )
    if report.feasible == 0:
        worst = max(report.rejected, key=report.rejected.get)
        return (
            f"No {n}-finger grasp: all {report.candidates} candidates failed the feasibility "
            f"tests ({_rejections(report)}); the {worst} test rejected most. "
            + _advice(worst, hand)
            + _scene_share(report, worst)
        )
    return f"No {n}-finger grasp: " + _shortfall(report, stats)


def _shortfall(report: PlanReport, stats: ForceClosureStats) -> str:
    if stats.budget_exhausted:
        return (
            f"the force-closure budget of {stats.evaluated} evaluations ran out "
            f"({stats.failed} failed); raise max_force_closure_evaluations."
        )
    best = (
        ""
        if stats.best_failed_epsilon == float("-inf")
        else (f", best epsilon {stats.best_failed_epsilon:.2g}")
    )
    return (
        f"of {report.feasible} feasible candidates, {stats.failed} failed force closure"
        f"{best} and {stats.duplicates_skipped} were near-duplicates of accepted grasps."
    )


def _scene_share(report: PlanReport, worst: str) -> str:
    """What the table and obstacles alone cost, when another test is counted first: tests run
    in order, so a candidate the table blocks can be counted by an earlier test. Called when
    no candidate passes and none would without the scene either (``scene_only`` is 0: the
    scene is not the reason, the sentence before it names the test that is)."""
    if worst == "scene" or report.scene_blocked == 0 or not report.candidates:
        return ""
    share = report.scene_blocked / report.candidates
    return (
        f" On its own the scene test rejects {report.scene_blocked} of the {report.candidates} "
        f"candidates ({100 * share:.0f} %), but without the table and obstacles none would "
        "pass either."
    )


def _rejections(report: PlanReport) -> str:
    """Each test's rejections in test order; the tests that run only for some objects or
    hands (a point cloud's "observed", flat pads' "pads") only where they ran."""
    optional = ("observed", "pads")
    return ", ".join(
        f"{name} {report.rejected.get(name, 0)}"
        for name in FEASIBILITY_TESTS
        if name in report.rejected or name not in optional
    )


def _advice(test: str, hand: HandParameters) -> str:
    return {
        "observed": "Every candidate puts a fingertip on surface the camera did not see (or "
        "saw at a grazing angle): a point cloud from more viewpoints, or a view of "
        "two opposite sides, gives the fingers observed surface.",
        "aperture": f"The object is wider than the hand's maximum aperture "
        f"({hand.max_aperture * 100:.1f} cm) along every candidate line.",
        "pads": "The hand's flat pads cannot lie on both contacts of any candidate: its "
        f"pads face each other within {hand.max_pad_misalignment_deg or 180:.0f} degrees and "
        f"{100 * (hand.max_pad_offset or 0):.1f} cm across, and the object offers no pair of "
        "surface points that opposed (a parallel gripper needs two nearly parallel faces, "
        "across from each other).",
        "spacing": f"Adjacent fingers land closer than {hand.min_spacing * 100:.1f} cm or farther "
        f"than {hand.max_spacing * 100:.1f} cm apart: the object is too small or too "
        "large for this many fingers.",
        "scene": "The table or an obstacle blocks the fingertips: every candidate puts a "
        "fingertip into it (an object lying flat offers only its top and sides; "
        "move the object or the obstacle, or plan without the table).",
        "palm": f"The palm cannot clear the object: it bulges more than the palm clearance "
        f"({hand.palm_clearance * 100:.1f} cm) beyond every contact chord, or the "
        "table or an obstacle is in the palm's way on every side.",
    }[test]
