"""Parameters of the contact pipeline (METHOD A1-A6).

Two small dataclasses: :class:`HandParameters`, the numbers of the hand the contact pipeline
needs (METHOD A1; derived from a kinematic model by :mod:`drake_grasp.hands`), and
:class:`PipelineParameters`, the method's own knobs, most of them the project's choices where
the article is silent (marked **[ours]** in METHOD.md). Lengths are in metres, angles in degrees.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from .errors import InvalidParameterError

FINGER_NAMES: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")
#: Default object density (kg/m^3; :func:`drake_grasp.load_object`): household objects
#: (packaging, fruit, plastic) are lighter than water. Here so the CLI needs no trimesh.
DEFAULT_DENSITY = 500.0


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise InvalidParameterError(message)


def _require_finite_positive(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        _require(
            isinstance(value, (int, float)) and math.isfinite(value) and value > 0,
            f"{type(obj).__name__}.{name} must be a finite positive number, got {value!r}",
        )


@dataclass(frozen=True)
class HandParameters:
    """What the contact pipeline needs to know about a hand (METHOD A1, A4).

    The defaults describe an adult human hand used for precision grasps; a kinematic hand model
    gives its own values through :func:`drake_grasp.hands.load_hand` **[ours]**.

    Attributes:
        num_fingers: fingers of the hand, thumb included (2..5).
        fingertip_radius: r_f, radius of the fingertip pad sphere (m).
        max_aperture: largest thumb-to-finger contact distance (m), METHOD A4 test 1.
        min_spacing: smallest distance between the contacts of two adjacent opposed fingers (m).
        max_spacing: largest such distance (m), METHOD A4 test 2.
        palm_clearance: semi-minor axis of the palm test's semi-elliptical curves (m): how far
            the palm side of the hand bulges out from a thumb-to-finger chord, METHOD A4 test 3.
        finger_angle_deg: phi_F, the angle between adjacent opposed fingers seen from the
            thumb (degrees), METHOD A3.
        max_pad_misalignment_deg: the largest angle between a thumb contact's outward normal
            and a finger contact's inward one that flat pads can touch (0: antipodal normals;
            a parallel gripper's few degrees), or None for no limit (rounded tips) [ours].
        max_pad_offset: the largest distance of a finger contact from the line along the
            thumb contact's normal that flat pads allow (m), or None for no limit [ours].
            Both come from :func:`drake_grasp.hands.hand_parameters.pad_alignment_limits`.
        palm_shape: the palm test's envelope: "ellipse" (METHOD A4) or "jaws", a parallel
            gripper's straight jaws and flat palm [ours].
    """

    num_fingers: int = 5
    fingertip_radius: float = 0.010
    max_aperture: float = 0.16
    min_spacing: float = 0.015
    max_spacing: float = 0.07
    palm_clearance: float = 0.06
    finger_angle_deg: float = 25.0
    max_pad_misalignment_deg: float | None = None
    max_pad_offset: float | None = None
    palm_shape: str = "ellipse"

    def __post_init__(self) -> None:
        _require(
            isinstance(self.num_fingers, int) and 2 <= self.num_fingers <= 5,
            f"HandParameters.num_fingers must be an integer in 2..5, got {self.num_fingers!r}",
        )
        _require_finite_positive(
            self,
            (
                "fingertip_radius",
                "max_aperture",
                "min_spacing",
                "max_spacing",
                "palm_clearance",
                "finger_angle_deg",
            ),
        )
        _require(
            self.min_spacing <= self.max_spacing,
            f"HandParameters.min_spacing ({self.min_spacing}) must not exceed max_spacing "
            f"({self.max_spacing})",
        )
        _require(
            self.palm_shape in ("ellipse", "jaws"),
            f"HandParameters.palm_shape must be 'ellipse' or 'jaws', got {self.palm_shape!r}",
        )
        for name in ("max_pad_misalignment_deg", "max_pad_offset"):
            value = getattr(self, name)
            _require(
                value is None
                or (isinstance(value, (int, float)) and math.isfinite(value) and value > 0),
                f"HandParameters.{name} must be a positive number or None, got {value!r}",
            )
        _require(
            self.finger_angle_deg < 60.0,
            "HandParameters.finger_angle_deg must be below 60 degrees (the little finger's cone "
            f"has half-angle 2 phi_F), got {self.finger_angle_deg}",
        )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class PipelineParameters:
    """Knobs of the contact pipeline, grouped by stage (METHOD A2-A6).

    Lengths that scale with the fingertip are given as factors of r_f.

    Regions (A2):
        patch_diameter_factor: R_C patches have a diameter of about this times 2 r_f.
        sharp_edge_angle_deg: a mesh edge whose dihedral angle exceeds this is sharp [ours].
        min_sharp_length_factor: a patch is "angular" when its sharp edges add up to at least
            this times r_f (so that scan noise does not make every patch angular) [ours].
        planar_curvature: |mean curvature| (1/m) below which a patch is planar [ours].
        min_region_area_factor: a grasping region needs at least this times pi r_f^2 of area.
    Candidates (A3):
        directrix_step_deg: angular step of the cone directrix samples.
        snap_distance_factor: a contact within this times r_f of a grasping region's contact
            point is snapped onto it.
        adaptive_finger_angle: widen phi per thumb where the axis is too short for phi_F to
            keep adjacent fingers ``min_spacing`` apart (thin objects) [ours].
        opposite_mode: "cog" (the line from p_c through the CoG, the default) or "normal"
            (along the inward normal) for the opposite point p_o [ours]. The value "cog" names
            METHOD's CoG line and is what result files store, so it kept its spelling when the
            code's centre of mass became ``com``.
        normal_fallback: when the CoG lines give fewer than ``num_grasps`` grasps, add
            candidates on inward-normal lines (thumbs on every fingertip-sized patch whose
            normal line holds a squeeze), ranked after the CoG-line grasps [ours]. Large boxes
            need it: a pinch through the CoG of a big face leaves no room for the palm.
    Feasibility (A4):
        palm_rotation_step_deg: step of the palm curves' plane rotation about the grasp axis.
        scene_clearance: with a scene (a table, obstacles), each fingertip sphere (radius r_f
            on its contact) must stay this far from them, and the palm curves out of them
            [ours].
    Quality (A5):
        friction: Coulomb friction coefficient mu.
        cone_edges: m, edges of each linearized friction cone.
        torsional_friction: soft-finger torsion coefficient (m): the contact can resist a moment
            about its normal of up to this times the normal force [ours]; 0 gives hard point
            contacts, for which no 2-finger grasp is force closure.
    Ranking (A6):
        band_distribution: absolute tolerance band on I_D (I_D is in [0, 1]).
        band_extension: relative tolerance band on I_E (0.2 keeps candidates >= 80 % of best).
        band_curvature: absolute tolerance band on I_C.
        num_grasps: k, force-closure grasps wanted.
        max_force_closure_evaluations: cap on epsilon computations (the expensive test).
        min_epsilon: smallest Ferrari-Canny epsilon accepted as force closure.
        min_grasp_separation_factor: two returned grasps differ by at least this times r_f in
            some contact (0 returns near-duplicates) [ours].
        max_grasps_per_thumb_region: at most this many returned grasps share a thumb region
            (0: no limit), for variety when the grasps feed a slower stage [ours].
    """

    patch_diameter_factor: float = 1.0
    sharp_edge_angle_deg: float = 35.0
    min_sharp_length_factor: float = 0.5
    planar_curvature: float = 4.0
    min_region_area_factor: float = 0.25
    directrix_step_deg: float = 15.0
    snap_distance_factor: float = 0.5
    adaptive_finger_angle: bool = True
    opposite_mode: str = "cog"
    normal_fallback: bool = True
    palm_rotation_step_deg: float = 30.0
    scene_clearance: float = 0.003
    friction: float = 0.5
    cone_edges: int = 8
    torsional_friction: float = 0.002
    band_distribution: float = 0.05
    band_extension: float = 0.2
    band_curvature: float = 1.0
    num_grasps: int = 5
    max_force_closure_evaluations: int = 400
    min_epsilon: float = 1e-4
    min_grasp_separation_factor: float = 1.0
    max_grasps_per_thumb_region: int = 0

    def __post_init__(self) -> None:
        _require_finite_positive(
            self,
            (
                "patch_diameter_factor",
                "sharp_edge_angle_deg",
                "planar_curvature",
                "directrix_step_deg",
                "palm_rotation_step_deg",
                "friction",
            ),
        )
        for name in (
            "min_sharp_length_factor",
            "min_region_area_factor",
            "snap_distance_factor",
            "torsional_friction",
            "band_distribution",
            "band_extension",
            "band_curvature",
            "min_epsilon",
            "min_grasp_separation_factor",
            "scene_clearance",
        ):
            value = getattr(self, name)
            _require(
                isinstance(value, (int, float)) and math.isfinite(value) and value >= 0,
                f"PipelineParameters.{name} must be a finite number >= 0, got {value!r}",
            )
        _require(
            self.opposite_mode in ("cog", "normal"),
            f"PipelineParameters.opposite_mode must be 'cog' or 'normal', got "
            f"{self.opposite_mode!r}",
        )
        _require(
            isinstance(self.cone_edges, int) and self.cone_edges >= 3,
            f"PipelineParameters.cone_edges must be an integer >= 3, got {self.cone_edges!r}",
        )
        _require(
            isinstance(self.num_grasps, int) and self.num_grasps >= 1,
            f"PipelineParameters.num_grasps must be an integer >= 1, got {self.num_grasps!r}",
        )
        _require(
            isinstance(self.max_force_closure_evaluations, int)
            and self.max_force_closure_evaluations >= 1,
            "PipelineParameters.max_force_closure_evaluations must be an integer >= 1",
        )
        _require(
            isinstance(self.max_grasps_per_thumb_region, int)
            and self.max_grasps_per_thumb_region >= 0,
            "PipelineParameters.max_grasps_per_thumb_region must be an integer >= 0",
        )
        _require(
            self.directrix_step_deg <= 90.0,
            "PipelineParameters.directrix_step_deg must be at most 90 degrees",
        )

    def replace(self, **changes: object) -> PipelineParameters:
        known = {f.name for f in fields(self)}
        unknown = set(changes) - known
        _require(not unknown, f"unknown PipelineParameters field(s): {sorted(unknown)}")
        return PipelineParameters(**{**asdict(self), **changes})

    def to_dict(self) -> dict:
        return asdict(self)
