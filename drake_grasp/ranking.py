"""Stage 6, hierarchical ranking and force closure (METHOD A6).

The feasible candidates are ordered serially by the cheap indices: among the remaining
candidates, those within ``band_distribution`` of the best (lowest) I_D are kept; among them,
those within the relative band ``band_extension`` of the best (largest) I_E; among them, those
within ``band_curvature`` of the best (lowest) I_C; these are emitted best I_G first, removed, and
the selection starts again on the rest **[ours: band widths]**. From the top of that order down,
the expensive Ferrari-Canny test discards candidates until ``num_grasps`` pass it (or
``max_force_closure_evaluations`` were spent). Candidates whose every contact lies within
``min_grasp_separation_factor * r_f`` of the same finger's contact in an already accepted grasp
are skipped as near-duplicates, and so are candidates whose thumb region already has
``max_grasps_per_thumb_region`` accepted grasps (when that is set) **[ours]**.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from ._deprecation import renamed
from .candidates import CandidateSet
from .objects import GraspObject
from .parameters import HandParameters, PipelineParameters
from .quality import (
    curvature_index,
    distribution_index,
    extension_index,
    force_closure_epsilon,
    isotropy_index,
)
from .regions import CurvatureClass


@dataclass(frozen=True)
class QualityTable:
    """The cheap indices (METHOD A5) of a set of candidates, one entry per candidate."""

    distribution: np.ndarray
    extension: np.ndarray
    curvature: np.ndarray
    isotropy: np.ndarray


@dataclass(frozen=True)
class ContactGrasp:
    """One ranked n-finger contact set and every index computed for it.

    Attributes:
        rank: 0 for the best grasp.
        fingers: finger names, thumb first.
        points, normals: (n, 3) contact points and outward normals.
        region_ids: (n,) R_C patch of each contact.
        curvature_classes: class label of each contact.
        distribution, extension, curvature, isotropy, epsilon: I_D, I_E, I_C, I_G and the
            Ferrari-Canny epsilon (L1).
        palm_direction: (3,) the palm direction that passed the palm test (METHOD A4).
        com_distance: distance from the centre of mass (the article's CoG) to the grasp's
            force line (the line from the thumb contact through the centroid of the opposed
            contacts).
        candidate_index: index in the candidate set C_n.
        through_com: whether the candidate's axis is the CoG line (else the inward normal).
        assumed: (n,) for an object from a point cloud, True for each contact that is not on
            observed surface with a reliable normal (it relies on the completion:
            :meth:`~drake_grasp.pointclouds.CloudObject.assumed_contacts`); empty for a mesh.

    ``cog_distance`` and ``through_cog`` are the old names of ``com_distance`` and
    ``through_com`` (deprecated; still the JSON keys).
    """

    rank: int
    fingers: tuple[str, ...]
    points: np.ndarray
    normals: np.ndarray
    region_ids: np.ndarray
    curvature_classes: tuple[str, ...]
    distribution: float
    extension: float
    curvature: float
    isotropy: float
    epsilon: float
    palm_direction: np.ndarray
    com_distance: float
    candidate_index: int
    through_com: bool
    assumed: tuple[bool, ...] = ()

    cog_distance = renamed("cog_distance", "com_distance")
    through_cog = renamed("through_cog", "through_com")

    @property
    def n_fingers(self) -> int:
        return len(self.fingers)

    @property
    def relies_on_assumed(self) -> bool:
        """Whether any contact lies on assumed (unobserved) surface of a point cloud."""
        return any(self.assumed)

    @property
    def force_line(self) -> tuple[np.ndarray, np.ndarray]:
        """(point, unit direction) of the grasp's force line."""
        return force_line(self.points)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (arrays as nested lists)."""
        return {
            "rank": self.rank,
            "fingers": list(self.fingers),
            "points": self.points.tolist(),
            "normals": self.normals.tolist(),
            "region_ids": [int(r) for r in self.region_ids],
            "curvature_classes": list(self.curvature_classes),
            "distribution": self.distribution,
            "extension": self.extension,
            "curvature": self.curvature,
            "isotropy": self.isotropy,
            "epsilon": self.epsilon,
            "palm_direction": self.palm_direction.tolist(),
            # The JSON keys keep their first names (files written before and after issue 11
            # read the same); the fields say com.
            "cog_distance": self.com_distance,
            "candidate_index": self.candidate_index,
            "through_cog": self.through_com,
            "assumed": [bool(a) for a in self.assumed],
        }

    @classmethod
    def from_dict(cls, data: dict) -> ContactGrasp:
        """Inverse of :meth:`to_dict`."""
        return cls(
            rank=int(data["rank"]),
            fingers=tuple(data["fingers"]),
            points=np.asarray(data["points"], dtype=float),
            normals=np.asarray(data["normals"], dtype=float),
            region_ids=np.asarray(data["region_ids"], dtype=np.int64),
            curvature_classes=tuple(data["curvature_classes"]),
            distribution=float(data["distribution"]),
            extension=float(data["extension"]),
            curvature=float(data["curvature"]),
            isotropy=float(data["isotropy"]),
            epsilon=float(data["epsilon"]),
            palm_direction=np.asarray(data["palm_direction"], dtype=float),
            com_distance=float(data["cog_distance"]),
            candidate_index=int(data["candidate_index"]),
            through_com=bool(data["through_cog"]),
            assumed=tuple(bool(a) for a in data.get("assumed", ())),  # older files: none
        )


@dataclass
class ForceClosureStats:
    """What the expensive stage did."""

    evaluated: int = 0
    passed: int = 0
    failed: int = 0
    duplicates_skipped: int = 0
    best_failed_epsilon: float = float("-inf")
    budget_exhausted: bool = False
    epsilons: list[float] = field(default_factory=list)

    def merged(self, other: ForceClosureStats) -> ForceClosureStats:
        """The two stages' statistics added up."""
        return ForceClosureStats(
            evaluated=self.evaluated + other.evaluated,
            passed=self.passed + other.passed,
            failed=self.failed + other.failed,
            duplicates_skipped=self.duplicates_skipped + other.duplicates_skipped,
            best_failed_epsilon=max(self.best_failed_epsilon, other.best_failed_epsilon),
            budget_exhausted=self.budget_exhausted or other.budget_exhausted,
            epsilons=self.epsilons + other.epsilons,
        )


def quality_table(
    obj: GraspObject, candidates: CandidateSet, selection: np.ndarray
) -> QualityTable:
    """I_D, I_E, I_C, I_G of the selected candidates."""
    points = candidates.points[selection]
    normals = candidates.normals[selection]
    length = obj.characteristic_length
    return QualityTable(
        distribution=distribution_index(points, normals, obj.com, length),
        extension=extension_index(points),
        curvature=curvature_index(candidates.curvature_class[selection]).astype(float),
        isotropy=isotropy_index(points, obj.com, length),
    )


def hierarchical_order(table: QualityTable, params: PipelineParameters) -> Iterator[int]:
    """Candidate positions (into ``table``) best first, by the banded serial rule of A6."""
    remaining = np.arange(len(table.distribution))
    while len(remaining):
        d = table.distribution[remaining]
        band = remaining[d <= d.min() + params.band_distribution]
        e = table.extension[band]
        band = band[e >= (1.0 - params.band_extension) * e.max()]
        c = table.curvature[band]
        band = band[c <= c.min() + params.band_curvature]
        # Best isotropy first; the candidate position breaks ties, so the order is total.
        band = band[np.lexsort((band, -table.isotropy[band]))]
        yield from (int(i) for i in band)
        remaining = np.setdiff1d(remaining, band, assume_unique=True)


def select_force_closure(
    obj: GraspObject,
    candidates: CandidateSet,
    palm_direction: np.ndarray,
    feasible: np.ndarray,
    table: QualityTable,
    hand: HandParameters,
    params: PipelineParameters,
    accepted: list[ContactGrasp] | None = None,
) -> tuple[list[ContactGrasp], ForceClosureStats]:
    """Walk the hierarchical order and keep force-closure grasps until there are
    ``num_grasps``, counting the ``accepted`` grasps found before (returned first)."""
    stats = ForceClosureStats()
    grasps: list[ContactGrasp] = list(accepted or [])
    separation = params.min_grasp_separation_factor * hand.fingertip_radius
    names = candidates.finger_names
    for position in hierarchical_order(table, params):
        if len(grasps) >= params.num_grasps:
            break
        index = int(feasible[position])
        points = candidates.points[index]
        if separation > 0 and any(
            np.all(np.linalg.norm(points - g.points, axis=1) < separation) for g in grasps
        ):
            stats.duplicates_skipped += 1
            continue
        thumb = candidates.region_ids[index, 0]
        if (
            params.max_grasps_per_thumb_region
            and sum(g.region_ids[0] == thumb for g in grasps) >= params.max_grasps_per_thumb_region
        ):
            stats.duplicates_skipped += 1
            continue
        if stats.evaluated >= params.max_force_closure_evaluations:
            stats.budget_exhausted = True
            break
        normals = candidates.normals[index]
        epsilon = force_closure_epsilon(
            points,
            normals,
            obj.com,
            obj.characteristic_length,
            params.friction,
            params.cone_edges,
            params.torsional_friction,
        )
        stats.evaluated += 1
        stats.epsilons.append(epsilon)
        if epsilon < params.min_epsilon:
            stats.failed += 1
            stats.best_failed_epsilon = max(stats.best_failed_epsilon, epsilon)
            continue
        stats.passed += 1
        regions = candidates.region_ids[index]
        grasps.append(
            ContactGrasp(
                rank=len(grasps),
                fingers=names,
                points=points.copy(),
                normals=normals.copy(),
                region_ids=regions.copy(),
                curvature_classes=tuple(
                    CurvatureClass(int(c)).label for c in candidates.curvature_class[index]
                ),
                distribution=float(table.distribution[position]),
                extension=float(table.extension[position]),
                curvature=float(table.curvature[position]),
                isotropy=float(table.isotropy[position]),
                epsilon=epsilon,
                palm_direction=palm_direction[index].copy(),
                com_distance=line_distance(obj.com, *force_line(points)),
                candidate_index=index,
                through_com=bool(candidates.through_com[index]),
            )
        )
    return grasps, stats


def force_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The line from the thumb contact through the centroid of the opposed contacts."""
    start = points[0]
    direction = points[1:].mean(axis=0) - start
    return start, direction / max(float(np.linalg.norm(direction)), 1e-12)


def line_distance(point: np.ndarray, start: np.ndarray, direction: np.ndarray) -> float:
    """Distance from ``point`` to the line through ``start`` along unit ``direction``."""
    return float(np.linalg.norm(np.cross(point - start, direction)))
