"""The fast "no": what a hand cannot reach or hold, found before (or instead of) inverse
kinematics **[ours]**.

Three checks, each with its reason sentence, called from :meth:`GraspPlanner.plan
<drake_grasp.planner.GraspPlanner.plan>` through :class:`Screen`:

1. **The object is too big** (before the contact pipeline): a fingertip grasp of a convex
   object puts its contacts on both sides of it, so the object's narrowest width must fit
   between thumb and fingers. The narrowest width of the convex hull is bounded from below
   (widths along sampled directions, less the sampling error: w(u) is Lipschitz with the
   diameter D, so min w >= min over samples - D * spacing); when that bound is larger than the
   aperture the pipeline allows (:meth:`GraspPlanner.hand_parameters`), no candidate can pass
   the aperture test. Objects that are far from convex (volume below ``convex_fraction`` of
   the hull's: a pot with a handle) are left to the pipeline.
2. **A candidate is out of reach** (before its inverse kinematics): the fingertip sphere
   centres c_i = p_i + r n_i of a contact set must be as far apart as the two fingers' sphere
   centres can be. The largest centre-to-centre distance of every finger pair is computed once
   per hand from the forward-kinematics samples of the hand description
   (:class:`~drake_grasp.hands.FingerWorkspace`, palm frame, so the palm-to-contact distances
   and link lengths are in it). The finger a contact goes to is decided by the IK, so a pair of
   contacts is compared with the largest distance over the finger pairs it could go to: the
   thumb with any used finger, two fingers with any two used fingers. A margin (``margin``,
   metres, plus ``margin_fraction``) covers the sampling.
3. **The rest will fail the same way** (during refinement), while no candidate has passed:
   (a) after ``min_evidence`` refined candidates, at least half of them reached (their IK
   succeeded), when the load failures (joint torque beyond the effort limits, contact forces
   that cannot hold the design loads) are at least ``dominant_fraction`` of the reached ones
   and every torque rejection needed at least ``torque_factor`` times the limit (an IK
   failure says nothing about the loads: counted against the rule, a hand that cannot reach
   a quarter of the candidates never got its "no"; where fewer than half are reached the
   rule waits, which keeps the Allegro's n = 4 grasp of the YCB mustard bottle: 3 of its
   first 14 candidates reached, all needing 2.4x the limits, and candidate 31 passes);
   (b) after ``patience`` refined candidates, when the hand could not reach some (IK
   failures) and the load failures are at least ``dominant_fraction`` of the ones it
   reached, ``min_torque_rejections`` of them torque rejections. Refinement stops: the
   object is too heavy for the hand's fingertip grasps. The sentence gives the counts, the smallest
   torque factor seen and the first rejection. Rule (b) is off by default (``patience=None``):
   on the YCB potted meat can (0.37 kg, four-finger hand, n = 3) the first 12 candidates are
   all torque-limited at 1.07 to 1.5 times the limits and candidate 41 passes, so close calls
   cannot be cut without losing grasps; rule (a) waits for a clear margin.

Everything here is a necessary condition of what the planner checks later, so a check can
only save time; the margins are chosen so that the 20 YCB objects that get grasps with the
shipped hands still get them (benchmarks/batch.py measures it).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from .hands import HandDescription
from .objects import GraspObject


@dataclass(frozen=True)
class ReachParameters:
    """Settings of the fast "no" (module docstring). ``enabled=False`` turns it off.
    ``ReachConfig`` is its old name."""

    enabled: bool = True
    margin: float = 0.005
    margin_fraction: float = 0.05
    convex_fraction: float = 0.9
    min_evidence: int = 6
    dominant_fraction: float = 0.75
    torque_factor: float = 1.5
    patience: int | None = None
    min_torque_rejections: int = 3


#: The old name of :class:`ReachParameters` (before issue 11); the same class.
ReachConfig = ReachParameters


_PAIR_CACHE: dict[str, dict[tuple[str, str], float]] = {}


def finger_pair_reach(hand: HandDescription) -> dict[tuple[str, str], float]:
    """The largest distance (m) between the fingertip sphere centres of each pair of fingers
    (both orders as keys) over the hand description's workspace samples; computed once per
    hand (by its cache key)."""
    key = hand.cache_key or str(id(hand))
    if key in _PAIR_CACHE:
        return _PAIR_CACHE[key]
    names = list(hand.finger_names)
    reach: dict[tuple[str, str], float] = {}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            A = hand.workspaces[a].centers
            B = hand.workspaces[b].centers
            # max |a - b| over the two clouds: the farthest point of B from each point of A
            # lies on B's hull; the clouds are 1-2 thousand points, so the direct way is fine.
            d2 = np.sum(A * A, 1)[:, None] + np.sum(B * B, 1)[None, :] - 2.0 * A @ B.T
            reach[(a, b)] = reach[(b, a)] = float(math.sqrt(max(d2.max(), 0.0)))
    _PAIR_CACHE[key] = reach
    return reach


#: Directions per block in :func:`_widths` (a few MB of projections at a time).
_WIDTH_BLOCK = 128


def _widths(points: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The point set's width along each unit row of ``directions``, in blocks: the whole
    (points x directions) product of a 16k-face scan's hull (4,374 vertices; 4,000 sampled
    directions and its 8,744 face normals) is 440 MB, whose first allocation in a process
    cost 3-4 s of CPU (measured on the YCB apple: 4.8 s, then 0.3 s for the same call)."""
    widths = np.empty(len(directions))
    for start in range(0, len(directions), _WIDTH_BLOCK):
        projections = points @ directions[start : start + _WIDTH_BLOCK].T
        widths[start : start + _WIDTH_BLOCK] = projections.max(axis=0) - projections.min(axis=0)
    return widths


def narrowest_width(
    points: np.ndarray, directions: int = 4000, extra: np.ndarray | None = None
) -> tuple[float, float]:
    """A lower bound of the narrowest width of a point set's convex hull, and the smallest
    width found (m): widths along ``directions`` near-uniform unit vectors (a Fibonacci
    sphere, half of it: w(u) = w(-u)), less the diameter times the largest angle from any
    direction to its nearest sample; the smallest width also over the ``extra`` unit
    directions (the hull's face normals, where a box's narrowest width is)."""
    points = np.asarray(points, float)
    k = np.arange(directions) + 0.5
    z = k / directions  # the upper hemisphere
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z * z)
    U = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    widths = _widths(points, U)
    best = float(widths.min())
    found = best
    if extra is not None and len(extra):
        found = min(best, float(_widths(points, np.asarray(extra, float)).min()))
    diameter = float(np.max(widths))  # a lower bound of the diameter; use the bounding box's
    diameter = max(diameter, float(np.linalg.norm(points.max(0) - points.min(0))))
    # Covering radius of N Fibonacci points on the hemisphere (area 2 pi): about
    # sqrt(2 pi / N) * 0.8; taken as sqrt(2 pi / N) to be safe.
    spacing = math.sqrt(2.0 * math.pi / directions)
    return max(best - diameter * spacing, 0.0), found


class Screen:
    """The fast "no" for one plan: the object checks (:meth:`refusal`), the candidate reach
    check (:meth:`rejects`) and the stop rule (:meth:`should_stop`); module docstring."""

    def __init__(
        self,
        planner: Any,
        obj: GraspObject,
        n_fingers: int,
        config: ReachParameters | None = None,
        *,
        in_scene: bool = False,
    ) -> None:
        self.config = config or ReachParameters()
        # On a table the candidates are the ones it leaves (the top and sides): a stop there
        # says the object is too heavy for those, not for every grasp of the hand.
        self.in_scene = in_scene
        self.hand: HandDescription = planner.hand
        self.obj = obj
        self.n_fingers = n_fingers
        self.params = planner.hand_parameters(n_fingers)
        self.fingers = [f.name for f in self.hand.select_fingers(n_fingers)]
        self.radius = {f.name: f.radius for f in self.hand.select_fingers(n_fingers)}
        self._reach = finger_pair_reach(self.hand) if self.config.enabled else {}
        thumb, others = self.fingers[0], self.fingers[1:]
        self.thumb_reach = max((self._reach[(thumb, o)] for o in others), default=0.0)
        pairs = [self._reach[(a, b)] for i, a in enumerate(others) for b in others[i + 1 :]]
        self.finger_reach = max(pairs, default=0.0)

    # ---- 1. the object --------------------------------------------------------------------

    def refusal(self) -> str | None:
        """Why no fingertip grasp of this hand can hold the object, before any planning, or
        None."""
        if not self.config.enabled:
            return None
        mesh = self.obj.mesh
        hull = mesh.convex_hull
        convex = (
            mesh.is_watertight
            and hull.volume > 0
            and mesh.volume >= self.config.convex_fraction * hull.volume
        )
        if not convex:
            return None
        lower, _ = narrowest_width(np.asarray(hull.vertices), extra=hull.face_normals)
        aperture = self.params.max_aperture
        if lower > aperture:
            return (
                f"The object is too big for a {self.n_fingers}-finger fingertip grasp of "
                f"this hand: its narrowest width is at least {100 * lower:.1f} cm, more "
                f"than the hand's maximum aperture ({100 * aperture:.1f} cm, the span "
                "from thumb to fingers the contact pipeline allows), so no contact set "
                "can go around it."
            )
        return None

    # ---- 2. one candidate -----------------------------------------------------------------

    def unreachable(self, candidate: Any) -> str | None:
        """Why the fingertips cannot be put on ``candidate``'s contacts at once (two sphere
        centres farther apart than the fingers they could go to can be), or None."""
        if not self.config.enabled or not self._reach:
            return None
        points = np.asarray(candidate.points, float)
        normals = np.asarray(candidate.normals, float)
        radius = np.array(
            [self.radius.get(f, self.params.fingertip_radius) for f in candidate.fingers]
        )
        centers = points + radius[:, None] * normals
        cfg = self.config
        for i in range(len(centers)):
            for j in range(i + 1, len(centers)):
                limit = self.thumb_reach if i == 0 else self.finger_reach
                distance = float(np.linalg.norm(centers[i] - centers[j]))
                if distance > limit * (1.0 + cfg.margin_fraction) + cfg.margin:
                    who = "thumb" if i == 0 else "finger"
                    return (
                        f"out of reach: fingertip centres {i} and {j} would be "
                        f"{1000 * distance:.0f} mm apart, more than the {1000 * limit:.0f} "
                        f"mm the hand's {who} and finger can span"
                    )
        return None

    # ---- 3. the stop rule -----------------------------------------------------------------

    def should_stop(self, report: Any, accepted: int) -> str | None:
        """The reason to stop refining (the candidates so far all failed the same way), or
        None to go on."""
        cfg = self.config
        if not cfg.enabled or accepted > 0:
            return None
        refined = report.refined - getattr(report, "screened", 0)
        load = report.torque_rejected + report.wrench_failed
        factors = torque_factors(report.torque_failures)
        if not factors:
            return None
        least = min(factors)
        # IK failures say nothing about the loads: the fraction is of the reached candidates.
        reached = refined - report.ik_failed
        if (
            refined >= cfg.min_evidence
            and 2 * reached >= refined
            and load >= cfg.dominant_fraction * reached
            and least >= cfg.torque_factor
        ):
            some = "them" if reached == refined else f"the {reached} the hand reached"
            why = (
                f"{load} of {some} failed on the loads ({report.torque_rejected} need at least "
                f"{least:.1f} times a joint's effort limit, {report.wrench_failed} cannot "
                "hold the design loads with the contact forces)"
            )
        elif (
            cfg.patience is not None
            and refined >= cfg.patience
            and report.torque_rejected >= cfg.min_torque_rejections
            and load >= cfg.dominant_fraction * (refined - report.ik_failed)
        ):
            why = (
                f"the hand could not reach {report.ik_failed} of them (inverse kinematics) "
                f"and {load} of the {refined - report.ik_failed} it reached failed on the "
                f"loads ({report.torque_rejected} need {least:.2f} times a joint's effort "
                f"limit or more, {report.wrench_failed} cannot hold the design loads with "
                "the contact forces)"
            )
        else:
            return None
        return (
            f"Stopped after {refined} refined candidates, none accepted: {why}, so the rest "
            f"would fail the same way: the object ({self.obj.mass:.3g} kg) is too heavy "
            f"for {self.n_fingers}-finger fingertip grasps of this hand"
            + (
                " that the table and obstacles leave (its top and sides; free-floating, or "
                "moved, other grasps may hold it)"
                if self.in_scene
                else ""
            )
            + f". First torque rejection: {report.torque_failures[0]}"
        )


_NEEDS = re.compile(r"needs ([0-9.]+) N m .*? of its ([0-9.]+) N m limit")


def torque_factors(failures: list[str]) -> list[float]:
    """Needed torque / effort limit of each torque rejection (the planner's sentences:
    "<joint> needs X N m ..., more than P% of its Y N m limit")."""
    factors = []
    for text in failures:
        match = _NEEDS.search(text)
        if match and float(match.group(2)) > 0:
            factors.append(float(match.group(1)) / float(match.group(2)))
    return factors
