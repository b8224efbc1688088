"""Stage 7, inverse kinematics: a contact set turned into a hand posture (METHOD part B).

Each ranked :class:`~drake_grasp.ranking.ContactGrasp` seeds a Drake ``InverseKinematics``
program on the hand-plus-object plant (object welded at the world origin, so world = object
frame):

* **Finger assignment**: the thumb takes the thumb contact p_c; the opposed contacts, ordered by
  their angle about the grasp axis as seen from the palm, go to the hand's other fingers in
  their order across the palm (index, middle, ...).
* **Constraints**: each fingertip's contact-sphere centre at p_i + r_i n_i, pushed out until
  it is r_i from the true surface and from the convex pieces the simulation collides with
  (within ``position_tolerance``); the finger pad
  facing the surface (angle between the pad normal and -n_i at most ``pad_angle_deg``); a
  minimum distance ``min_distance`` between every unfiltered pair of hand and object
  geometries (the object's convex pieces), except the contacting tip bodies: their spheres
  touch by design, and their other geometry (distal phalanx) must only stay out of the object,
  pair by pair; the hand's own collision filters; joint limits.
* **Flat pads** **[ours]**: a fingertip whose collision geometry has a flat face that reaches
  more than 1 mm past its fitted sphere (a box or flat mesh pad: the LEAP's, a parallel jaw's;
  :class:`~drake_grasp.hands.PadFace`) touches with that face, not with the sphere: tilted by
  an angle a, the face's edge digs a half-diagonal times sin(a) into the surface (11 mm for
  the LEAP pad at the 60 degree sphere limit). Such a pad is laid flat instead: the contact
  point anywhere on its face rectangle (the object touches a flat face where the surface is,
  so the contact slides on the pad), its normal within asin(``contact_tolerance`` /
  half-diagonal) of -n_i, and all of the tip's geometry kept out of the object, pair by pair.
  A finger with a passive joint keeps the sphere model (its linkage, not a servo, orients the
  pad). ``flat_pads=False`` keeps the sphere model everywhere.
* **The table after the first solve** **[ours]**: with a scene, the first solve's posture
  (without the distance constraint) is moved above each table plane: a few points of every
  hand geometry (a box's corners, a sphere's or capsule's centres with their radius, extreme
  vertices of a mesh's convex hull; :func:`support_points`) at least ``min_distance`` above
  it. An active set: when the first solve leaves a point closer than that, the points within
  ``influence_distance`` of the table are constrained and the program solved again from its
  solution, for a few rounds while points come that low. Those points lie on the geometry, so
  this is implied by the second solve's distance constraint; it only starts the second solve
  out of the table (started in it, that solve mostly ran to its iteration and time caps).
  Where it fails, the second solve starts from the first solve's posture, as without a table.
* **The table in the second solve** **[ours]**: a hand geometry whose support points are
  exact (a box's corners, a sphere's centre, a capsule's end centres, every vertex of a
  mesh's convex hull, which is what Drake's distance queries see of a mesh; a cylinder's rims
  by 32 points, within 0.5 % of its radius) is above a plane exactly when those points are.
  Those geometries leave the distance constraint's table pairs (SceneGraph's distance from
  every link to the table box at every evaluation; measured on four Allegro table plans, the
  second programs took 16 % less CPU without them and solved 27 of 39 rather than 25) and
  their support points are held ``min_distance`` above the table instead, an active set: the points
  within ``influence_distance`` of it at the start, then, while the solution leaves a point
  lower than ``min_distance``, the lowest of those near it, solved again from the solution
  (a few rounds). Where the rounds do not settle, the program is solved with the table in
  the distance constraint, as for the other shapes (an ellipsoid) always.
* **Cost**: squared distance of the hand joints from the relaxed posture (mid-range).
* **Solving**: the palm is seeded on the side the palm test found free, facing the grasp, with
  the relaxed fingertips' centroid on the targets' centroid; a first solve without the distance
  constraint, then a second with it seeded by the first; a few restarts (palm direction turned
  about the grasp axis, then flipped); SNOPT with an iteration cap, restarted once from its
  last iterate where it stops short of a solution without finding the constraints locally
  infeasible **[ours: seeds and restarts]**. Measured on the programs SNOPT failed in 14
  Allegro plans (7 YCB objects, n = 3, on the table and free-floating; each failed program
  solved both ways, a throw-away script): the restart solved 79 of 199 (28.4 s of CPU; on the
  table 52 of 136), IPOPT from the seed (capped by ``time_limit``; the fallback before) 29
  (41.1 s); after the restart, IPOPT would solve 3 of the 120 left for 25.4 s. IPOPT
  after SNOPT is therefore opt-in (``IKParameters.ipopt_fallback``); it is the solver where
  SNOPT is not available.
* **Tips on the true surface** (``solve(..., tips_on_surface=True)``, issue 15): the contacting
  tip bodies leave the convex pieces altogether; their spheres are placed (``tips_standoff``
  beyond touching), and their residuals and penetration measured, against the true surface
  alone, and their other geometry (a
  distal phalanx: boxes, capsules, cylinders, spheres) is measured afterwards against the
  true mesh's vertices near it (:meth:`HandIK._tip_penetration`; a tip shape of another kind
  keeps its constraint against the pieces). Every other link keeps its constraints against
  the pieces. With the convex hull as the one piece (the planner's pass for candidates whose
  contacts lie off the hull) this is a posture for the true object: the fingertips against
  the true surface, every other clearance measured to the hull, which contains the object.
  The vertex measure misses what pokes between vertices (at most about the mesh's edge
  length deep); the verification, against the convex pieces, is the check of record.
* **Measured afterwards** with SceneGraph in a context without the fingertip exclusion: the
  contact residual of each finger (|distance from the sphere centre to the nearer of the true
  surface and the convex pieces - r|),
  the largest penetration of any hand geometry into the object, the smallest clearance of the
  links that should not touch, the achieved contact points and normals on the true mesh.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from .errors import InvalidParameterError
from .hands import Finger, PadFace
from .hands.linkages import closure_points, passive_linkage_joints
from .objects import GraspObject
from .plant import HandObjectPlant
from .ranking import ContactGrasp

#: The reason of a seed the time budget stopped (HandIK.deadline).
TIME_BUDGET_REASON = "not solved: the time budget ran out"


@dataclass(frozen=True)
class IKParameters:
    """Knobs of the inverse-kinematics stage (METHOD part B) **[ours]**.

    Attributes:
        position_tolerance: half-width of the box around each sphere-centre target (m).
        pad_angle_deg: largest angle between a finger pad's normal and the inward surface normal.
        min_distance: clearance kept between hand and object geometries that should not touch,
            and between non-adjacent hand links (m).
        influence_distance: pairs farther apart than this are ignored by the distance
            constraint (m).
        posture_weight: weight of the squared joint distance from the relaxed posture.
        spring_weight: weight of the squared distance of a spring-loaded passive joint (an
            underactuated gripper's spring link, MJCF ``stiffness``) from its spring's rest
            position clipped to its limits: where the spring holds the linkage before any
            contact, so the planned posture is the one the gripper closes into.
        attempts: seeds tried per contact set (each a two-stage solve).
        max_iterations: SNOPT major iterations / IPOPT iterations per solve.
        time_limit: seconds per solve. IPOPT honours it (max_cpu_time); SNOPT's own "Time
            limit" is passed too but not reliable (its clock misses sub-millisecond function
            evaluations), so SNOPT is bounded by ``max_iterations``.
        solver: "snopt", "ipopt" or "auto" (= "snopt" when available, else "ipopt").
        ipopt_fallback: with SNOPT, also run IPOPT (capped by ``time_limit``) where SNOPT
            and its restart fail (module docstring, solving: measured, it solved 3 of 120
            such programs for 25 s of CPU, so it is off).
        contact_tolerance: largest contact residual (m) for a posture to count as achieved.
        penetration_tolerance: largest penetration (m) for a posture to count as achieved.
        idle_posture: posture of the fingers a grasp does not use: "rest" (the model's zero
            posture, extended for most hands), "relaxed" (mid-range) or "curled" (upper
            limits).
        pregrasp_distance: the IK pregrasp posture backs each contacting fingertip off by
            this much along its contact's outward normal (m; :func:`closing_postures`).
        squeeze_distance: the squeeze posture pushes the contacting fingertips up to this far
            into the object along their normals (m): the set point a position-controlled hand
            is commanded to, so that it presses on the surface.
        squeeze_posture: "balanced" (the joints move by a multiple of J^T f_sq, the grasp's
            balanced squeeze: under servos of one stiffness the fingers then press with
            forces proportional to f_sq, which put no net force or torque on the object; the
            deepest fingertip goes ``squeeze_distance`` in) or "normal" (every fingertip
            ``squeeze_distance`` in along its normal, whatever force that makes: a thumb
            opposing three fingers is outpushed three to one and the object moves).
        flat_pads: lay a flat fingertip pad flat on the surface (module docstring); False
            models every tip by its fitted sphere (the flat pad's edge then digs into the
            object at the tilts the sphere allows).
        tips_standoff: with ``solve(..., tips_on_surface=True)`` the sphere centres are aimed
            this far (m) beyond one radius from the true surface: the convex pieces the
            simulation collides with bulge beyond the true surface by a fraction of a
            millimetre at most contacts, and a sphere placed on the true surface would start
            inside them (what the pieces' own IK avoids by pushing it out of them); within the
            contact tolerance of the true surface with the position box.
    """

    position_tolerance: float = 1e-4
    pad_angle_deg: float = 60.0
    min_distance: float = 0.002
    influence_distance: float = 0.01
    posture_weight: float = 0.01
    spring_weight: float = 1.0
    attempts: int = 3
    max_iterations: int = 60
    time_limit: float = 0.25
    solver: str = "auto"
    ipopt_fallback: bool = False
    contact_tolerance: float = 1e-3
    penetration_tolerance: float = 1e-3
    idle_posture: str = "rest"
    pregrasp_distance: float = 0.01
    squeeze_distance: float = 0.01
    squeeze_posture: str = "balanced"
    flat_pads: bool = True
    tips_standoff: float = 4e-4

    def __post_init__(self) -> None:
        if self.squeeze_posture not in ("balanced", "normal"):
            raise InvalidParameterError(
                "IKParameters.squeeze_posture must be 'balanced' or 'normal', got "
                f"{self.squeeze_posture!r}"
            )
        for name in ("pregrasp_distance", "squeeze_distance", "tips_standoff"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InvalidParameterError(f"IKParameters.{name} must be >= 0, got {value!r}")
        for name in (
            "position_tolerance",
            "pad_angle_deg",
            "influence_distance",
            "time_limit",
            "contact_tolerance",
            "penetration_tolerance",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidParameterError(f"IKParameters.{name} must be > 0, got {value!r}")
        if not (math.isfinite(self.min_distance) and self.min_distance >= 0):
            raise InvalidParameterError("IKParameters.min_distance must be >= 0")
        if self.min_distance >= self.influence_distance:
            raise InvalidParameterError("IKParameters.influence_distance must exceed min_distance")
        if not (isinstance(self.attempts, int) and self.attempts >= 1):
            raise InvalidParameterError("IKParameters.attempts must be an integer >= 1")
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 1):
            raise InvalidParameterError("IKParameters.max_iterations must be an integer >= 1")
        if self.idle_posture not in ("rest", "relaxed", "curled"):
            raise InvalidParameterError(
                "IKParameters.idle_posture must be 'rest', 'relaxed' or 'curled'"
            )
        if self.solver not in ("auto", "snopt", "ipopt"):
            raise InvalidParameterError(
                f"IKParameters.solver must be 'auto', 'snopt' or 'ipopt', got {self.solver!r}"
            )


@dataclass(frozen=True)
class IKResult:
    """A hand posture for one contact set, and how well it realizes it.

    Attributes:
        success: a posture within the contact and penetration tolerances was found.
        reason: why not, when not.
        fingers: the hand's finger assigned to each contact (contact order: thumb first).
        q: (nq,) the plant's positions (floating base then joints).
        joint_positions: hand joints in ``hand.joint_names`` order.
        X_W_root, X_W_palm: 4x4 poses of the hand's root body and palm frame in the object frame.
        sphere_centers: (n, 3) achieved fingertip sphere centres.
        contact_points, contact_normals: (n, 3) nearest points of the true surface to the
            sphere centres, and the outward normals there.
        contact_residuals: (n,) |distance(centre, surface) - r| per finger (m).
        pad_angles_deg: (n,) angle between each pad normal and the inward normal.
        max_penetration: largest penetration of any hand geometry into the object (m, >= 0).
        min_clearance: smallest distance from a non-contact hand geometry to the object (m).
        solver: the solver of the accepted solve; attempts: seeds tried; seconds: wall time.
    """

    success: bool
    reason: str
    fingers: tuple[str, ...]
    q: np.ndarray
    joint_positions: np.ndarray
    X_W_root: np.ndarray
    X_W_palm: np.ndarray
    sphere_centers: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    contact_residuals: np.ndarray
    pad_angles_deg: np.ndarray
    max_penetration: float
    min_clearance: float
    solver: str
    attempts: int
    seconds: float
    attempt_log: tuple[str, ...] = field(default_factory=tuple)


class HandIK:
    """Inverse kinematics for one hand-plus-object plant (object welded), reused across
    contact sets: the plant, the relaxed-posture fingertip geometry and the solvers are set up
    once."""

    def __init__(
        self, system: HandObjectPlant, obj: GraspObject, params: IKParameters | None = None
    ) -> None:
        from pydrake.geometry import Role, Sphere
        from pydrake.math import RigidTransform
        from pydrake.solvers import IpoptSolver, SnoptSolver

        if system.object_free:
            raise InvalidParameterError("inverse kinematics needs a plant with the object welded")
        self.system = system
        #: time.perf_counter() value after which solve() starts no new program (the plan's
        #: time budget; None: no limit). A program already running finishes: each is bounded
        #: by IKParameters.max_iterations (SNOPT) and time_limit (IPOPT).
        self.deadline: float | None = None
        self._object_mesh = obj.mesh
        self.params = params or IKParameters()
        self.hand = system.hand
        plant = system.plant
        self._context, self._plant_context = system.create_context()
        self._sg_context = system.scene_graph.GetMyMutableContextFromRoot(self._context)
        snopt, ipopt = SnoptSolver(), IpoptSolver()
        self._snopt = snopt if snopt.available() and snopt.enabled() else None
        self._ipopt = ipopt if ipopt.available() and ipopt.enabled() else None
        if self._snopt is None and self._ipopt is None:
            raise InvalidParameterError("neither SNOPT nor IPOPT is available in this pydrake")

        instance = system.hand_instance
        self._root = plant.GetBodyByName(self.hand.root_body, instance)
        self._palm = plant.GetBodyByName(self.hand.palm_body, instance)
        self._tip_body = {
            f.name: plant.GetBodyByName(f.tip_body, instance) for f in self.hand.fingers
        }
        # The relaxed posture with the root at the origin: where the fingertips sit in the palm
        # frame H, used to place the palm for a seed.
        self._q_relaxed = plant.GetPositions(self._plant_context).copy()
        self._q_relaxed[system.hand_position_indices] = self.hand.relaxed_posture
        plant.SetPositions(self._plant_context, self._q_relaxed)
        X_W_root = plant.EvalBodyPoseInWorld(self._plant_context, self._root)
        X_W_H = plant.EvalBodyPoseInWorld(self._plant_context, self._palm).multiply(
            RigidTransform(self.hand.X_palm_frame)
        )
        self._X_H_root = X_W_H.inverse().multiply(X_W_root)
        self._X_root_H = self._X_H_root.inverse()
        self._relaxed_tips_H = {}
        for finger in self.hand.fingers:
            X_W_tip = plant.EvalBodyPoseInWorld(self._plant_context, self._tip_body[finger.name])
            self._relaxed_tips_H[finger.name] = X_W_H.inverse().multiply(
                X_W_tip.multiply(finger.sphere_center)
            )
        self._table_planes = (
            np.asarray(system.scene.planes, float) if system.scene is not None else np.zeros((0, 4))
        )
        self._supports = support_points(system) if len(self._table_planes) else []
        # The hand geometries held above the table by their support points in the second
        # solve, and the table planes' geometries they leave the distance constraint with.
        self._exact_supports = exactly_supported_geometries(system) if self._supports else ()
        self._table_geometries = tuple(system.scene_geometries[: len(self._table_planes)])
        self._without_scene = False  # solve(..., without_scene=True) while it runs
        inspector = system.scene_graph.model_inspector()
        not_hand = {*system.piece_geometries, system.mesh_geometry, *system.scene_geometries}
        self._hand_geometries = tuple(
            g for g in inspector.GetAllGeometryIds(Role.kProximity) if g not in not_hand
        )
        # The fingertip spheres touch the object by design; the tip bodies' other geometry
        # (distal phalanx capsules, boxes) must keep clear like every other link.
        self._contact_geometries = {
            name: tuple(g for g in geometries if isinstance(inspector.GetShape(g), Sphere))
            or geometries
            for name, geometries in system.fingertip_geometries.items()
        }
        self._posture_weights = np.zeros(plant.num_positions())
        self._posture_weights[system.hand_position_indices] = self.params.posture_weight
        self._spring_rest = self._spring_loaded_passive_joints()
        for position, rest in self._spring_rest.items():
            self._posture_weights[position] = self.params.spring_weight
            self._q_relaxed[position] = rest
        self._tip_shapes = _tip_shapes(system, self._contact_geometries)
        self._piece_hulls = [
            trimesh.convex.convex_hull(np.asarray(v, float)) for v in system.decomposition.pieces
        ]
        # Each hull's face planes n . p = d: max(n . p - d) is a lower bound on the signed
        # distance from p (exact inside), which spares the exact query of far pieces.
        self._piece_planes = [
            (h.face_normals, np.einsum("ij,ij->i", h.face_normals, h.triangles[:, 0]))
            for h in self._piece_hulls
        ]
        # Couplings (mimic joints, coupled finger joints) and loop closures are constraints of
        # the plant that inverse kinematics does not see: they become constraints of the
        # program (q_follower = m q_leader + b; the closure points coincide).
        index = dict(zip(self.hand.joint_names, system.hand_position_indices, strict=True))
        self._couplings = [
            (int(index[c.follower]), int(index[c.leader]), c.multiplier, c.offset)
            for c in self.hand.couplings
        ]
        self._closures = closure_points(plant, instance, self.hand.model_facts.closures)
        # A flat pad is laid flat where the joints that orient it are commanded; a finger with
        # a passive joint (a linkage's, a spring link's) has its pad oriented by the linkage,
        # and keeps the sphere model (its spring rest is the posture target instead).
        self._flat_pads = self.hand.laid_flat_pads() if self.params.flat_pads else {}

    def _spring_loaded_passive_joints(self) -> dict[int, float]:
        """Plant position index -> rest position (the spring's reference clipped to the joint
        limits) of every passive joint (not actuated, not a coupling's follower) that carries a
        model spring. Without a load the spring holds such a joint at (or against the limit
        nearest) its reference, so that is the posture target, not the mid-range."""
        from .hands.linkages import passive_linkage_joints

        plant, instance = self.system.plant, self.system.hand_instance
        passive = set(passive_linkage_joints(plant, instance, self.hand))
        rest = {}
        for spring in self.hand.model_facts.springs:
            if spring.joint not in passive:
                continue
            joint = plant.GetJointByName(spring.joint, instance)
            rest[joint.position_start()] = float(
                np.clip(
                    spring.reference,
                    joint.position_lower_limits()[0],
                    joint.position_upper_limits()[0],
                )
            )
        return rest

    @property
    def relaxed_fingertips(self) -> dict[str, np.ndarray]:
        """Each finger's contact-sphere centre (3,) in the palm frame H with the hand relaxed
        (what the seeds place on the contacts)."""
        return {name: p.copy() for name, p in self._relaxed_tips_H.items()}

    def _posture_target(self, fingers: tuple[Finger, ...]) -> np.ndarray:
        """The posture cost's target (and the seed's joints): the relaxed posture for the
        contacting fingers, ``idle_posture`` for the others."""
        q = self._q_relaxed.copy()
        used = {j for f in fingers for j in f.joint_names}
        idle = {
            "rest": self.hand.rest_posture,
            "relaxed": self.hand.relaxed_posture,
            "curled": self.hand.joint_upper,
        }[self.params.idle_posture]
        for k, name in enumerate(self.hand.joint_names):
            if name not in used:
                q[self.system.hand_position_indices[k]] = idle[k]
        return q

    # Seeds -------------------------------------------------------------------------------

    def _assign(
        self, grasp: ContactGrasp, fingers: tuple[Finger, ...], R_WH: np.ndarray
    ) -> list[int]:
        """Contact index for each finger: thumb to contact 0; the others by their position
        across the palm, matched to the opposed contacts' positions along the same direction."""
        thumb = self._relaxed_tips_H[fingers[0].name]
        across_H = np.array([self._relaxed_tips_H[f.name] - thumb for f in fingers[1:]])
        across_axis = np.cross([0.0, 0.0, 1.0], _unit(across_H.mean(axis=0) * [1, 1, 0]))
        finger_order = np.argsort(across_H @ across_axis)
        contact_order = np.argsort((grasp.points[1:] - grasp.points[0]) @ (R_WH @ across_axis))
        assignment = [0] * len(fingers)
        for finger_rank, contact_rank in zip(finger_order, contact_order, strict=True):
            assignment[1 + finger_rank] = 1 + int(contact_rank)
        return assignment

    def _seed(
        self,
        grasp: ContactGrasp,
        fingers: tuple[Finger, ...],
        palm_direction: np.ndarray,
        tips_on_surface: bool = False,
    ) -> tuple[np.ndarray, list[int], np.ndarray]:
        """Positions that put the palm on ``palm_direction``'s side facing the grasp, the relaxed
        fingertips' centroid on the targets' centroid; and the finger-to-contact assignment
        (``tips_on_surface``: :meth:`solve`)."""
        from pydrake.math import RigidTransform, RotationMatrix

        thumb = self._relaxed_tips_H[fingers[0].name]
        others = np.mean([self._relaxed_tips_H[f.name] for f in fingers[1:]], axis=0)
        grasp_axis_H = _unit((others - thumb) * [1, 1, 0])
        z_H = np.array([0.0, 0.0, 1.0])
        z_W = -_unit(palm_direction)
        grasp_axis_W = grasp.points[1:].mean(axis=0) - grasp.points[0]
        grasp_axis_W = _unit(grasp_axis_W - (grasp_axis_W @ z_W) * z_W)
        B_H = np.column_stack([grasp_axis_H, np.cross(z_H, grasp_axis_H), z_H])
        B_W = np.column_stack([grasp_axis_W, np.cross(z_W, grasp_axis_W), z_W])
        R_WH = B_W @ B_H.T
        assignment = self._assign(grasp, fingers, R_WH)
        radii = np.array([f.radius for f in fingers])
        targets = self._touching_centres(
            grasp.points[assignment], grasp.normals[assignment], radii, tips_on_surface
        )
        relaxed = np.array([self._relaxed_tips_H[f.name] for f in fingers])
        X_W_H = RigidTransform(
            RotationMatrix(_orthonormalize(R_WH)),
            targets.mean(axis=0) - R_WH @ relaxed.mean(axis=0),
        )
        q = self._posture_target(fingers)
        self.system.plant.SetPositions(self._plant_context, q)
        self.system.plant.SetFreeBodyPose(
            self._plant_context, self._root, X_W_H.multiply(self._X_H_root)
        )
        return self.system.plant.GetPositions(self._plant_context).copy(), assignment, targets

    def _touching_centres(
        self,
        points: np.ndarray,
        normals: np.ndarray,
        radii: np.ndarray,
        tips_on_surface: bool = False,
    ) -> np.ndarray:
        """Sphere centres that touch the object near each contact: start one radius out along
        the normal, then push out of every nearer surface, the true one (a contact near a
        convex edge would otherwise put the sphere through the neighbouring face) and the
        convex pieces the simulation collides with (they bulge a little beyond the true
        surface; a sphere placed on the true surface would start inside them), unless
        ``tips_on_surface`` (:meth:`solve`: the pieces are a cover, the hull, that the
        spheres may enter; they aim ``tips_standoff`` beyond touching instead, where the true
        pieces would be)."""
        if tips_on_surface:
            radii = radii + self.params.tips_standoff
        centres = points + radii[:, None] * normals
        for _ in range(4):
            closest, distance, _ = self._object_mesh.nearest.on_surface(centres)
            short = distance < radii - 1e-6
            away = (centres - closest) / np.maximum(distance, 1e-12)[:, None]
            centres[short] = closest[short] + radii[short, None] * away[short]
            pushed = False
            for k, centre in enumerate(centres if not tips_on_surface else ()):
                piece_distance, gradient = self._piece_distance(centre, within=radii[k])
                if piece_distance < radii[k] - 1e-6:
                    centres[k] = centre + (radii[k] - piece_distance) * gradient
                    pushed = True
            if not short.any() and not pushed:
                break
        return centres

    def _piece_distance(
        self, point: np.ndarray, within: float = math.inf
    ) -> tuple[float, np.ndarray]:
        """Signed distance from ``point`` to the nearest convex piece (negative inside) and the
        unit direction that increases it (inf and zero when there are no pieces). Computed on
        the pieces' hulls with trimesh: SceneGraph's point query refuses the whole scene when
        the true mesh is not closed. Exact when below ``within``; otherwise some value at
        least ``within`` (the caller only needs to know the pieces are that far), with a zero
        direction when no piece was queried."""
        bounds = np.array(
            [float(np.max(n @ point - d)) for n, d in self._piece_planes] or [math.inf]
        )
        best, gradient = math.inf, np.zeros(3)
        for index in np.argsort(bounds):
            # A piece's plane bound never exceeds its distance: none further on is nearer.
            if bounds[index] >= min(best, within):
                return min(best, float(bounds[index])), gradient
            hull = self._piece_hulls[index]
            closest, distance, _ = hull.nearest.on_surface(point[None])
            inside = bool(
                np.all(
                    np.einsum("ij,ij->i", hull.face_normals, point - hull.triangles[:, 0]) <= 0.0
                )
            )
            signed = -float(distance[0]) if inside else float(distance[0])
            if signed < best:
                away = point - closest[0]
                norm = float(np.linalg.norm(away))
                best = signed
                gradient = (-away if inside else away) / norm if norm > 0 else np.zeros(3)
        return best, gradient

    # Solving -----------------------------------------------------------------------------

    def solve(
        self, grasp: ContactGrasp, *, tips_on_surface: bool = False, without_scene: bool = False
    ) -> IKResult:
        """A collision-free hand posture that puts the hand's fingertips on ``grasp``'s
        contacts (module docstring), or a failed result that says why.

        ``tips_on_surface``: the fingertip spheres touch the true surface and are measured
        against it alone (the module docstring's "tips on the true surface"); the rest of the
        hand keeps clear of the pieces as always. ``without_scene``: the same programs with
        the table and obstacles taken out of them (a diagnosis: whether the scene is what
        keeps a posture from being found; such a posture is not one to execute)."""
        self._without_scene = without_scene and bool(self.system.scene_geometries)
        try:
            return self._solve(grasp, tips_on_surface)
        finally:
            self._without_scene = False

    def _solve(self, grasp: ContactGrasp, tips_on_surface: bool) -> IKResult:
        start = time.perf_counter()
        n = grasp.n_fingers
        fingers = self.hand.select_fingers(n)
        directions = _palm_directions(grasp, self.params.attempts)
        log: list[str] = []
        best: IKResult | None = None
        for attempt, direction in enumerate(directions, start=1):
            if self._out_of_time():
                log.append(f"seed {attempt}: {TIME_BUDGET_REASON}")
                break
            q_seed, assignment, targets = self._seed(grasp, fingers, direction, tips_on_surface)
            normals = grasp.normals[assignment]
            q, solver, message = self._two_stage(fingers, targets, normals, q_seed, tips_on_surface)
            if q is None:
                log.append(f"seed {attempt}: {message}")
                continue
            result = self._measure(
                grasp, fingers, assignment, q, solver, attempt, start, log, tips_on_surface
            )
            if result.success:
                return result
            log.append(f"seed {attempt}: {result.reason}")
            if best is None or result.max_penetration + result.contact_residuals.max() < (
                best.max_penetration + best.contact_residuals.max()
            ):
                best = result
        reason = "no seed converged: " + "; ".join(log) if best is None else best.reason
        if best is not None:
            return _replace_result(
                best,
                reason=f"best of {len(directions)} seeds: {reason}",
                seconds=time.perf_counter() - start,
                attempt_log=tuple(log),
            )
        return self._failed(fingers, reason, len(directions), start, log)

    def _out_of_time(self) -> bool:
        return self.deadline is not None and time.perf_counter() > self.deadline

    def _two_stage(
        self,
        fingers: tuple[Finger, ...],
        targets: np.ndarray,
        normals: np.ndarray,
        q_seed: np.ndarray,
        tips_on_surface: bool = False,
    ) -> tuple[np.ndarray | None, str, str]:
        q1, solver, message = self._solve_program(fingers, targets, normals, q_seed, False)
        if q1 is None:
            return None, solver, f"without collision constraints: {message}"
        if self._without_scene:
            q2, solver, message = self._solve_program(
                fingers, targets, normals, q1, True, tips_on_surface
            )
            return q2, solver, "" if q2 is not None else f"with collision constraints: {message}"
        # A start above the table for the second solve; where none is found from here, the
        # second solve starts from the first one's posture as it would without a table.
        above = self._above_table(fingers, targets, normals, q1)[0]
        q1 = q1 if above is None else above
        if self._out_of_time():
            return None, solver, f"with collision constraints: {TIME_BUDGET_REASON}"
        q2, solver, message = self._solve_clear_of_table(
            fingers, targets, normals, q1, tips_on_surface
        )
        if q2 is None:
            return None, solver, f"with collision constraints: {message}"
        return q2, solver, ""

    def _solve_clear_of_table(
        self,
        fingers: tuple[Finger, ...],
        targets: np.ndarray,
        normals: np.ndarray,
        q: np.ndarray,
        tips_on_surface: bool,
    ) -> tuple[np.ndarray | None, str, str]:
        """The second program from ``q`` with the table's pairs of the exactly supported
        geometries replaced by their support points (module docstring, the table in the
        second solve); without a table, or where the rounds do not settle, the program with
        the table in the distance constraint."""
        if not self._exact_supports:
            return self._solve_program(fingers, targets, normals, q, True, tips_on_surface)
        start = q
        active = self._low_supports(q, set(), self.params.influence_distance)
        for _ in range(_TABLE_ROUNDS):
            solved, solver, message = self._solve_program(
                fingers,
                targets,
                normals,
                q,
                True,
                tips_on_surface,
                table_points=sorted(active),
                table_pairs=False,
            )
            if solved is None:
                return None, solver, message
            # SNOPT's feasibility tolerance, not a clearance: a point this far under
            # min_distance is held by the constraint it already has.
            low = self._low_supports(solved, active, self.params.min_distance - 1e-6)
            if not low:
                return solved, solver, message
            active |= low
            q = solved
        return self._solve_program(fingers, targets, normals, start, True, tips_on_surface)

    def _above_table(
        self,
        fingers: tuple[Finger, ...],
        targets: np.ndarray,
        normals: np.ndarray,
        q: np.ndarray,
    ) -> tuple[np.ndarray | None, str, str]:
        """The first solve's posture ``q`` moved above the table (module docstring), an active
        set: while a support point is closer than ``min_distance`` to a table plane (or in
        it), the lowest points within ``influence_distance`` of it (:meth:`_low_supports`)
        are held ``min_distance`` above it and the first program solved again from there (a
        few rounds: each moves the hand little). ``q`` itself when there is no table or
        nothing is that low; None when a program fails."""
        active: set[tuple[int, int, int]] = set()
        solver, message = "", ""
        for _ in range(_TABLE_ROUNDS):
            low = self._low_supports(q, active, self.params.min_distance)
            if not low:
                break  # nothing in the table or closer than min_distance: a fine start
            if self._out_of_time():
                break
            active |= low
            # SNOPT alone: the lift is a warm start, not worth IPOPT's time cap.
            q, solver, message = self._solve_program(
                fingers, targets, normals, q, False, table_points=sorted(active), fallback=False
            )
            if q is None:
                break
        return q, solver, message

    def _solve_program(
        self,
        fingers: tuple[Finger, ...],
        targets: np.ndarray,
        normals: np.ndarray,
        q_seed: np.ndarray,
        collisions: bool,
        tips_on_surface: bool = False,
        table_points: list[tuple[int, int, int]] | None = None,
        fallback: bool = True,
        table_pairs: bool = True,
    ) -> tuple[np.ndarray | None, str, str]:
        """One IK program (module docstring); ``table_points``: (support body, point, plane)
        index triples held at least ``min_distance`` above their table plane; ``fallback``:
        IPOPT where SNOPT fails; ``table_pairs`` False: the exactly supported geometries'
        pairs with the table planes leave the distance constraint (their ``table_points``
        hold them)."""
        from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
        from pydrake.multibody.inverse_kinematics import InverseKinematics

        plant, p = self.system.plant, self.params
        pieces = list(self.system.piece_geometries)
        # The whole contacting tip bodies leave the shared distance constraint: their spheres
        # touch by design, and their other geometry (the distal phalanx) only has to stay out
        # of the object (distance >= -tolerance, pair by pair), not 2 mm away from it.
        tips = [g for f in fingers for g in self.system.fingertip_geometries[f.name]]
        # A flat pad's own geometry is what touches: all of it stays out of the object.
        distal = [
            g
            for f in fingers
            for g in self.system.fingertip_geometries[f.name]
            if f.name in self._flat_pads or g not in self._contact_geometries[f.name]
        ]
        if tips_on_surface:
            # The whole tip bodies leave the pieces (the hull, where the true surface is
            # inside it); the shapes _tip_penetration cannot measure keep their constraint.
            distal = [g for g in distal if g not in self._tip_shapes]
        filtered = [(tips, pieces)]
        if self._without_scene:
            filtered.append((list(self._hand_geometries), list(self.system.scene_geometries)))
        elif not table_pairs and self._table_geometries:
            filtered.append((list(self._exact_supports), list(self._table_geometries)))
        manager = self.system.scene_graph.collision_filter_manager(self._sg_context)
        if collisions:
            for a, b in filtered:
                manager.Apply(
                    CollisionFilterDeclaration().ExcludeBetween(GeometrySet(a), GeometrySet(b))
                )
        try:
            ik = InverseKinematics(plant, self._plant_context, with_joint_limits=True)
            tolerance = np.full(3, p.position_tolerance)
            for finger, target, normal in zip(fingers, targets, normals, strict=True):
                frame = self._tip_body[finger.name].body_frame()
                if finger.name in self._flat_pads:
                    self._add_flat_pad(ik, finger, target - finger.radius * normal, normal)
                    continue
                ik.AddPositionConstraint(
                    frame,
                    finger.sphere_center,
                    plant.world_frame(),
                    target - tolerance,
                    target + tolerance,
                )
                ik.AddAngleBetweenVectorsConstraint(
                    plant.world_frame(),
                    -normal,
                    frame,
                    finger.pad_normal,
                    0.0,
                    math.radians(p.pad_angle_deg),
                )
            q = ik.q()
            for follower, leader, multiplier, offset in self._couplings:
                ik.get_mutable_prog().AddLinearEqualityConstraint(
                    np.array([[1.0, -multiplier]]), np.array([offset]), [q[follower], q[leader]]
                )
            for frame_a, p_AP, frame_b, p_BQ in self._closures:
                ik.AddPositionConstraint(frame_b, p_BQ, frame_a, p_AP - 1e-4, p_AP + 1e-4)
            if table_points:
                self._add_table_supports(ik, table_points)
            if collisions:
                ik.AddMinimumDistanceLowerBoundConstraint(p.min_distance, p.influence_distance)
                for geometry in distal:
                    for piece in pieces:
                        ik.AddDistanceConstraint(
                            (geometry, piece), -0.5 * p.penetration_tolerance, math.inf
                        )
            program = ik.get_mutable_prog()
            program.AddQuadraticErrorCost(
                np.diag(self._posture_weights), self._posture_target(fingers), ik.q()
            )
            program.SetInitialGuess(ik.q(), q_seed)
            return self._run(program, ik.q(), fallback)
        finally:
            if collisions:
                for a, b in filtered:
                    manager.Apply(
                        CollisionFilterDeclaration().AllowBetween(GeometrySet(a), GeometrySet(b))
                    )

    def _plane_frame(self, plane: int) -> Any:
        """X_WA of a frame A on table plane ``plane`` with z along its normal (p_AQ.z is a
        point's height above the plane)."""
        from pydrake.math import RigidTransform, RotationMatrix

        normal, offset = self._table_planes[plane, :3], self._table_planes[plane, 3]
        return RigidTransform(RotationMatrix.MakeFromOneVector(normal, 2), offset * normal)

    def _support_heights(self, q: np.ndarray) -> dict[tuple[int, int, int], float]:
        """(support body, point, plane) -> height (m) of that support point of posture ``q``
        above that table plane, less its radius, for the points less than
        ``influence_distance`` above it (none without a table)."""
        plant = self.system.plant
        plant.SetPositions(self._plant_context, q)
        heights: dict[tuple[int, int, int], float] = {}
        for body, (frame, points, radii) in enumerate(self._supports):
            X = frame.CalcPoseInWorld(self._plant_context)
            p_W = points @ X.rotation().matrix().T + X.translation()
            h = p_W @ self._table_planes[:, :3].T - self._table_planes[:, 3] - radii[:, None]
            for k, j in zip(*np.nonzero(h < self.params.influence_distance), strict=True):
                heights[(body, int(k), int(j))] = float(h[k, j])
        return heights

    def _low_supports(
        self, q: np.ndarray, active: set[tuple[int, int, int]], below: float
    ) -> set[tuple[int, int, int]]:
        """The support points to add to ``active`` at posture ``q``: none when no point
        outside it is lower than ``below`` above a table plane; else, for each (body, plane)
        near the table, its ``_TABLE_POINTS_PER_BODY`` lowest points within
        ``influence_distance`` (a mesh's hull can have thousands of vertices near a
        table; the rounds add the next ones where the solution brings them down)."""
        heights = {k: h for k, h in self._support_heights(q).items() if k not in active}
        if not any(h < below for h in heights.values()):
            return set()
        by_body: dict[tuple[int, int], list[tuple[float, tuple[int, int, int]]]] = {}
        for key, h in heights.items():
            by_body.setdefault((key[0], key[2]), []).append((h, key))
        return {
            key for near in by_body.values() for _, key in sorted(near)[:_TABLE_POINTS_PER_BODY]
        }

    def _add_table_supports(self, ik: Any, table_points: list[tuple[int, int, int]]) -> None:
        """The support points ``table_points`` (:meth:`_support_heights` triples) at least
        ``min_distance`` plus their radius above their table plane (module docstring, the
        table after the first solve)."""
        world = self.system.plant.world_frame()
        frames = {plane: self._plane_frame(plane) for _, _, plane in table_points}
        for body, point, plane in table_points:
            frame, points, radii = self._supports[body]
            ik.AddPositionConstraint(
                frame,
                points[point],
                world,
                frames[plane],
                np.array([-np.inf, -np.inf, self.params.min_distance + radii[point]]),
                np.full(3, np.inf),
            )

    def flat_pad_tilt_deg(self, finger: Finger) -> float:
        """The largest angle (degrees) between a flat pad's normal and the inward surface
        normal: ``pad_angle_deg``, or less where the pad's farthest edge would otherwise rise
        more than ``contact_tolerance`` off a flat surface (:meth:`PadFace.max_tilt_deg`)."""
        return pad_tilt_deg(self._flat_pads.get(finger.name), self.params)

    def _add_flat_pad(self, ik: Any, finger: Finger, point: np.ndarray, normal: np.ndarray) -> None:
        """A flat pad laid on the surface point ``point`` (outward ``normal``): the point on the
        pad's face rectangle (within ``position_tolerance`` of its plane), the pad's normal
        within :meth:`flat_pad_tilt_deg` of -normal. Where on the pad the object touches is
        free: a flat face touches where the surface is, not at a point fixed on the finger."""
        from pydrake.math import RigidTransform, RotationMatrix

        face = self._flat_pads[finger.name]
        frame = self._tip_body[finger.name].body_frame()
        R_T_pad = _pad_rotation(face)
        half = np.asarray(face.half_extents, float)
        tol = self.params.position_tolerance
        ik.AddPositionConstraint(
            self.system.plant.world_frame(),
            point,
            frame,
            RigidTransform(RotationMatrix(R_T_pad), np.asarray(face.center, float)),
            np.array([-half[0], -half[1], -tol]),
            np.array([half[0], half[1], tol]),
        )
        ik.AddAngleBetweenVectorsConstraint(
            self.system.plant.world_frame(),
            -normal,
            frame,
            np.asarray(face.normal, float),
            0.0,
            math.radians(self.flat_pad_tilt_deg(finger)),
        )

    def _run(
        self, program: Any, variables: Any, fallback: bool = True
    ) -> tuple[np.ndarray | None, str, str]:
        """Solve ``program`` with SNOPT, restarted once from its last iterate where it stops
        short of a solution without finding the constraints infeasible, then IPOPT where
        ``ipopt_fallback`` asks for it (``fallback=False``: never IPOPT after SNOPT); IPOPT
        alone with ``solver="ipopt"`` or without SNOPT (module docstring, solving)."""
        from pydrake.solvers import IpoptSolver, SnoptSolver, SolutionResult, SolverOptions

        p = self.params
        order = []
        if p.solver in ("auto", "snopt") and self._snopt is not None:
            order.append(self._snopt)
            if p.ipopt_fallback and fallback and self._ipopt is not None:
                order.append(self._ipopt)
        elif self._ipopt is not None:
            order.append(self._ipopt)
        messages = []
        for solver in order:
            if solver is self._ipopt and messages and "InfeasibleConstraints" in messages[-1]:
                # SNOPT found the constraints locally infeasible; IPOPT from the same seed
                # almost never disagrees and can spend its whole time cap finding that out.
                break
            options = SolverOptions()
            if solver is self._snopt:
                options.SetOption(SnoptSolver.id(), "Major iterations limit", p.max_iterations)
                options.SetOption(SnoptSolver.id(), "Time limit", float(p.time_limit))
                name = "SNOPT"
            else:
                options.SetOption(IpoptSolver.id(), "max_iter", p.max_iterations)
                options.SetOption(IpoptSolver.id(), "max_cpu_time", float(p.time_limit))
                options.SetOption(IpoptSolver.id(), "print_level", 0)
                name = "IPOPT"
            result = solver.Solve(program, None, options)
            if solver is self._snopt and result.get_solution_result() in (
                SolutionResult.kIterationLimit,
                SolutionResult.kSolverSpecificError,
            ):
                # Mostly still converging at the iteration cap: a restart from its last
                # iterate (a fresh Hessian estimate) solved 79 of 199 such programs where
                # IPOPT from the seed solved 29, in less CPU (module docstring).
                result = solver.Solve(program, result.get_x_val(), options)
            if result.is_success():
                return result.GetSolution(variables), name, ""
            messages.append(f"{name} {result.get_solution_result().name}")
        return None, "", ", ".join(messages) or "no solver"

    # Measuring ---------------------------------------------------------------------------

    def _measure(
        self,
        grasp: ContactGrasp,
        fingers: tuple[Finger, ...],
        assignment: list[int],
        q: np.ndarray,
        solver: str,
        attempt: int,
        start: float,
        log: list[str],
        tips_on_surface: bool = False,
    ) -> IKResult:
        plant, system, p = self.system.plant, self.system, self.params
        plant.SetPositions(self._plant_context, q)
        query = system.scene_graph.get_query_output_port().Eval(self._sg_context)
        pieces = set(system.piece_geometries)
        # Contact spheres are measured against the true surface below; the rest of the tip
        # bodies counts for penetration but not for the clearance of non-contact links.
        tip_geometries = {
            g
            for f in fingers
            if f.name not in self._flat_pads
            for g in self._contact_geometries[f.name]
        }
        tip_bodies = {g for f in fingers for g in system.fingertip_geometries[f.name]}
        # With tips_on_surface the tip shapes are measured against the true mesh instead.
        measured_apart = set(self._tip_shapes) & tip_bodies if tips_on_surface else set()
        penetration, clearance = 0.0, math.inf
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(p.influence_distance + 0.04):
            ids = {pair.id_A, pair.id_B}
            if not ids & pieces:
                continue
            if not ids & (tip_geometries | measured_apart):
                penetration = max(penetration, -pair.distance)
            if not ids & tip_bodies:
                clearance = min(clearance, pair.distance)

        centers, points, normals, residuals, angles = [], [], [], [], []
        contacts = np.asarray(assignment)
        for finger, index in zip(fingers, contacts, strict=True):
            X_W_tip = plant.EvalBodyPoseInWorld(self._plant_context, self._tip_body[finger.name])
            center = X_W_tip.multiply(finger.sphere_center)
            centers.append(center)
            face = self._flat_pads.get(finger.name)
            if face is not None:
                # Where the object meets the flat pad: the candidate's point, on the pad's
                # face; measured from there to the true surface (and the pieces).
                probe = X_W_tip.multiply(
                    _on_pad_face(face, X_W_tip.inverse().multiply(grasp.points[index]))
                )
                distance, point, normal = self._surface_distance(query, probe)
                if not tips_on_surface:
                    distance = min(distance, self._piece_distance(probe, within=distance)[0])
                residuals.append(abs(distance))
                penetration = max(penetration, -distance)
                pad_normal = face.normal
            else:
                distance, point, normal = self._surface_distance(query, center)
                # The simulation collides with the convex pieces: the sphere touches whichever
                # of them and the true surface is nearer (with tips_on_surface the pieces are
                # a cover the sphere may enter: only the true surface counts).
                if not tips_on_surface:
                    distance = min(distance, self._piece_distance(center, within=distance)[0])
                residuals.append(abs(distance - finger.radius))
                penetration = max(penetration, finger.radius - distance)
                pad_normal = finger.pad_normal
            points.append(point)
            normals.append(normal)
            pad_W = X_W_tip.rotation().multiply(pad_normal)
            angles.append(math.degrees(math.acos(np.clip(pad_W @ -grasp.normals[index], -1, 1))))
        residuals_array = np.array(residuals)
        if measured_apart:
            penetration = max(penetration, self._tip_penetration(measured_apart))
        penetration = max(0.0, penetration)
        problems = []
        if residuals_array.max() > p.contact_tolerance:
            worst = int(np.argmax(residuals_array))
            problems.append(
                f"{fingers[worst].name} is {residuals_array[worst] * 1000:.1f} mm off its contact"
            )
        if penetration > p.penetration_tolerance:
            problems.append(f"the hand penetrates the object by {penetration * 1000:.1f} mm")
        X_W_root = plant.EvalBodyPoseInWorld(self._plant_context, self._root)
        # Report contacts in the candidate's order (thumb first, then its opposed contacts).
        order = np.argsort(contacts)
        return IKResult(
            success=not problems,
            reason="; ".join(problems),
            fingers=tuple(fingers[k].name for k in order),
            q=q.copy(),
            joint_positions=q[system.hand_position_indices].copy(),
            X_W_root=X_W_root.GetAsMatrix4(),
            X_W_palm=X_W_root.multiply(self._X_root_H).GetAsMatrix4(),
            sphere_centers=np.array(centers)[order],
            contact_points=np.array(points)[order],
            contact_normals=np.array(normals)[order],
            contact_residuals=residuals_array[order],
            pad_angles_deg=np.array(angles)[order],
            max_penetration=float(penetration),
            min_clearance=float(clearance),
            solver=solver,
            attempts=attempt,
            seconds=time.perf_counter() - start,
            attempt_log=tuple(log),
        )

    def _tip_penetration(self, geometries: set[Any]) -> float:
        """The deepest true-mesh vertex inside any of the tip shapes ``geometries`` (m, 0 when
        none is inside), at the plant context's posture: the tips-on-surface measure of a
        tip body's geometry other than its contact sphere (module docstring)."""
        plant = self.system.plant
        vertices = self._object_mesh.vertices
        tree = self._object_mesh.kdtree
        deepest = 0.0
        for geometry in geometries:
            body, X_BG, kind, size = self._tip_shapes[geometry]
            X_WG = plant.EvalBodyPoseInWorld(self._plant_context, body).GetAsMatrix4() @ X_BG
            near = tree.query_ball_point(X_WG[:3, 3], float(np.linalg.norm(size)) + 1e-3)
            if not near:
                continue
            p = (vertices[near] - X_WG[:3, 3]) @ X_WG[:3, :3]  # in the shape's frame
            deepest = max(deepest, float(np.max(_inside_depth(kind, size, p), initial=0.0)))
        return deepest

    def _surface_distance(
        self, query: Any, center: np.ndarray
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """Signed distance from ``center`` to the true object surface, its nearest point and
        the outward normal there (SceneGraph point query on the true mesh; trimesh where Drake
        cannot answer, e.g. an open mesh)."""
        mesh_id = self.system.mesh_geometry
        if mesh_id is not None:
            try:
                for d in query.ComputeSignedDistanceToPoint(center, 1.0):
                    if d.id_G == mesh_id:
                        return float(d.distance), np.asarray(d.p_GN), np.asarray(d.grad_W)
            except RuntimeError:
                pass
        mesh = self._object_mesh
        closest, distance, face = mesh.nearest.on_surface(center[None])
        normal = mesh.face_normals[face[0]]
        sign = 1.0 if (center - closest[0]) @ normal >= 0 else -1.0
        return sign * float(distance[0]), closest[0], normal

    def _failed(
        self, fingers: tuple[Finger, ...], reason: str, attempts: int, start: float, log: list[str]
    ) -> IKResult:
        n = len(fingers)
        nan3 = np.full((n, 3), np.nan)
        return IKResult(
            False,
            reason,
            tuple(f.name for f in fingers),
            np.full(self.system.plant.num_positions(), np.nan),
            np.full(len(self.hand.joint_names), np.nan),
            np.full((4, 4), np.nan),
            np.full((4, 4), np.nan),
            nan3,
            nan3,
            nan3,
            np.full(n, np.nan),
            np.full(n, np.nan),
            math.nan,
            math.nan,
            "",
            attempts,
            time.perf_counter() - start,
            tuple(log),
        )


#: Rounds of the table active sets (:meth:`HandIK._above_table`,
#: :meth:`HandIK._solve_clear_of_table`).
_TABLE_ROUNDS = 3
#: Support points a round adds per (body, table plane) (:meth:`HandIK._low_supports`).
_TABLE_POINTS_PER_BODY = 8
#: Points per rim of a cylinder's support points: the lowest rim point is missed by at most
#: r (1 - cos(pi / 32)) = 0.5 % of the radius.
_CYLINDER_RIM_POINTS = 32


def support_points(system: Any) -> list[tuple[Any, np.ndarray, np.ndarray]]:
    """For every hand body with collision geometry, (its frame, points (k, 3) in that frame,
    radii (k,)): points of the geometry's surface at which a plane below the hand is met first
    (a box's eight corners; a sphere's centre and a capsule's two end centres, with their
    radius; 32 points on each rim of a cylinder; every vertex of a mesh's convex hull, which
    Drake's distance queries use for a mesh; an ellipsoid's six axis ends). A geometry of
    :func:`exactly_supported_geometries` is above a plane exactly when its points are (a
    cylinder within 0.5 % of its radius); for the others, that is necessary, not sufficient."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere

    plant, inspector = system.plant, system.scene_graph.model_inspector()
    supports = []
    for index in plant.GetBodyIndices(system.hand_instance):
        body = plant.get_body(index)
        points, radii = [], []
        for geometry in plant.GetCollisionGeometriesForBody(body):
            shape = inspector.GetShape(geometry)
            X_BG = inspector.GetPoseInFrame(geometry)
            radius = 0.0
            if isinstance(shape, Box):
                half = np.array([shape.width(), shape.depth(), shape.height()]) / 2.0
                local = half * np.array(
                    [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float
                )
            elif isinstance(shape, Sphere):
                local, radius = np.zeros((1, 3)), shape.radius()
            elif isinstance(shape, Capsule):
                local = np.array([[0, 0, -1], [0, 0, 1]]) * shape.length() / 2.0
                radius = shape.radius()
            elif isinstance(shape, Cylinder):
                angles = np.arange(_CYLINDER_RIM_POINTS) * 2.0 * np.pi / _CYLINDER_RIM_POINTS
                rim = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(len(angles))])
                local = np.vstack(
                    [rim * shape.radius() + [0, 0, z * shape.length() / 2.0] for z in (-1.0, 1.0)]
                )
            elif isinstance(shape, Ellipsoid):
                local = np.diag([shape.a(), shape.b(), shape.c()])
                local = np.vstack([local, -local])
            elif isinstance(shape, (Mesh, Convex)):
                hull = shape.GetConvexHull()
                local = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
            else:
                continue
            points.append(local @ X_BG.rotation().matrix().T + X_BG.translation())
            radii.append(np.full(len(local), radius))
        if points:
            supports.append((body.body_frame(), np.vstack(points), np.concatenate(radii)))
    return supports


def exactly_supported_geometries(system: Any) -> tuple[Any, ...]:
    """The hand's collision geometries (GeometryIds) whose :func:`support_points` are exact
    against a plane: boxes, spheres, capsules, meshes and convex meshes (their hulls), and
    cylinders (within 0.5 % of the radius)."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, Sphere

    plant, inspector = system.plant, system.scene_graph.model_inspector()
    return tuple(
        geometry
        for index in plant.GetBodyIndices(system.hand_instance)
        for geometry in plant.GetCollisionGeometriesForBody(plant.get_body(index))
        if isinstance(inspector.GetShape(geometry), (Box, Sphere, Capsule, Cylinder, Mesh, Convex))
    )


def pad_tilt_deg(face: PadFace | None, params: IKParameters) -> float:
    """The largest tilt (degrees) the inverse kinematics allows a pad ``face`` off the inward
    surface normal: ``pad_angle_deg``, or less where the face's farthest edge would rise more
    than ``contact_tolerance`` off a flat surface; ``pad_angle_deg`` for a sphere (None)."""
    if face is None:
        return params.pad_angle_deg
    return min(params.pad_angle_deg, face.max_tilt_deg(params.contact_tolerance))


def _pad_rotation(face: PadFace) -> np.ndarray:
    """The rotation from a pad face's frame (x, y along its axes, z its outward normal) to the
    tip body frame, right-handed."""
    R = np.column_stack([face.axes[0], face.axes[1], face.normal]).astype(float)
    if np.linalg.det(R) < 0:
        R[:, 1] = -R[:, 1]
    return R


def _on_pad_face(face: PadFace, p_T: np.ndarray) -> np.ndarray:
    """The point of the pad's face rectangle nearest the tip-frame point ``p_T``."""
    R = _pad_rotation(face)
    local = R.T @ (np.asarray(p_T, float) - face.center)
    half = np.asarray(face.half_extents, float)
    local = np.array([*np.clip(local[:2], -half, half), 0.0])
    return face.center + R @ local


def _tip_shapes(
    system: HandObjectPlant, contact_geometries: dict[str, tuple[Any, ...]]
) -> dict[Any, tuple[Any, np.ndarray, str, np.ndarray]]:
    """Per tip-body geometry other than the contact spheres, of a shape
    :func:`_inside_depth` knows: (body, X_BG 4x4, kind, size: half-extents for a box;
    (radius, half-length) for a capsule or cylinder; (radius,) for a sphere)."""
    from pydrake.geometry import Box, Capsule, Cylinder, Sphere

    plant, inspector = system.plant, system.scene_graph.model_inspector()
    shapes = {}
    for name, geometries in system.fingertip_geometries.items():
        for geometry in geometries:
            if geometry in contact_geometries[name]:
                continue
            shape = inspector.GetShape(geometry)
            if isinstance(shape, Box):
                kind, size = "box", 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
            elif isinstance(shape, Capsule | Cylinder):
                kind = "capsule" if isinstance(shape, Capsule) else "cylinder"
                size = np.array([shape.radius(), 0.5 * shape.length()])
            elif isinstance(shape, Sphere):
                kind, size = "sphere", np.array([shape.radius()])
            else:
                continue
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
            X_BG = inspector.GetPoseInFrame(geometry).GetAsMatrix4()
            shapes[geometry] = (body, X_BG, kind, size)
    return shapes


def _inside_depth(kind: str, size: np.ndarray, p: np.ndarray) -> np.ndarray:
    """How deep each point ``p`` (k, 3), in a shape's frame (Drake's: centred, a capsule's
    or cylinder's axis z), lies inside the shape (> 0 inside, the distance to its surface)."""
    if kind == "box":
        return np.min(size - np.abs(p), axis=1)
    if kind == "sphere":
        return size[0] - np.linalg.norm(p, axis=1)
    radial = np.linalg.norm(p[:, :2], axis=1)
    if kind == "cylinder":
        return np.minimum(size[0] - radial, size[1] - np.abs(p[:, 2]))
    along = np.clip(p[:, 2], -size[1], size[1])  # capsule: distance to its segment
    return size[0] - np.hypot(radial, p[:, 2] - along)


def _replace_result(result: IKResult, **changes: Any) -> IKResult:
    from dataclasses import replace

    return replace(result, **changes)


def _palm_directions(grasp: ContactGrasp, count: int) -> list[np.ndarray]:
    """Palm directions to seed from: the palm test's direction, turned +-30 degrees about the
    grasp axis, then the opposite side."""
    axis = _unit(grasp.points[1:].mean(axis=0) - grasp.points[0])
    v = grasp.palm_direction
    if not np.all(np.isfinite(v)):
        helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        v = np.cross(axis, helper)
    v = _unit(v - (v @ axis) * axis)
    w = np.cross(axis, v)
    turns = [0.0, 30.0, -30.0, 180.0, 60.0, -60.0, 150.0, -150.0]
    return [math.cos(math.radians(t)) * v + math.sin(math.radians(t)) * w for t in turns[:count]]


def _unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v, float) / max(float(np.linalg.norm(v)), 1e-12)


def _orthonormalize(R: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(R)
    return u @ vt


@dataclass(frozen=True)
class KinematicIndices:
    """Hand and task kinematic indices of a posture (METHOD A5, last item).

    Attributes:
        jacobians: (n, 3, nj) translational Jacobians of the contact points (on the fingertips)
            with respect to the hand joints (``hand.joint_names`` order).
        manipulability: geometric mean over the contacting fingers of Yoshikawa's
            sqrt(det(J_i J_i^T)), J_i the fingertip's Jacobian over its own chain (m^3).
        joint_limit_index: over the joints of the contacting fingers, the smallest
            1 - |q - mid| / (half range): 1 at mid-range, 0 at a limit.
    """

    jacobians: np.ndarray
    manipulability: float
    joint_limit_index: float


def kinematic_indices(ik: HandIK, result: IKResult) -> KinematicIndices:
    """Contact Jacobians, manipulability and distance from joint limits of a solved posture."""
    hand = ik.hand
    ik.system.plant.SetPositions(ik._plant_context, result.q)
    jacobians = _contact_jacobians(ik, result.fingers, result.contact_points)
    column = {name: k for k, name in enumerate(hand.joint_names)}
    volumes, limit_index = [], []
    for name, J in zip(result.fingers, jacobians, strict=True):
        finger = hand.finger(name)
        chain = [column[j] for j in finger.joint_names if j in column]
        J_chain = J[:, chain]
        volumes.append(math.sqrt(max(0.0, float(np.linalg.det(J_chain @ J_chain.T)))))
        lower, upper = hand.joint_lower[chain], hand.joint_upper[chain]
        q = result.joint_positions[chain]
        half = np.maximum((upper - lower) / 2.0, 1e-9)
        limit_index.append(float(np.min(1.0 - np.abs(q - (lower + upper) / 2.0) / half)))
    manipulability = float(np.exp(np.mean(np.log(np.maximum(volumes, 1e-300)))))
    return KinematicIndices(jacobians, manipulability, float(np.clip(min(limit_index), 0.0, 1.0)))


def _contact_jacobians(ik: HandIK, fingers: Any, points: np.ndarray) -> np.ndarray:
    """(n, 3, nj) translational Jacobians (world frame, over ``hand.joint_names``) of the
    world points ``points`` fixed to the fingers' tip bodies, at the posture in ``ik``'s plant
    context."""
    from pydrake.multibody.tree import JacobianWrtVariable

    plant, context = ik.system.plant, ik._plant_context
    instance = ik.system.hand_instance
    velocity_index = np.array(
        [plant.GetJointByName(name, instance).velocity_start() for name in ik.hand.joint_names]
    )
    jacobians = []
    for name, point in zip(fingers, np.asarray(points, float), strict=True):
        frame = ik._tip_body[name].body_frame()
        p_B = plant.EvalBodyPoseInWorld(context, frame.body()).inverse().multiply(point)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, frame, p_B, plant.world_frame(), plant.world_frame()
        )
        jacobians.append(J[:, velocity_index])
    return np.array(jacobians)


@dataclass(frozen=True)
class ClosingPostures:
    """The postures a hand closes through onto a grasp (:func:`closing_postures`).

    Attributes:
        pregrasp, squeeze: hand joints (``hand.joint_names`` order).
        offsets: (n, 2) how far each contacting fingertip's sphere centre moved along its
            contact's outward normal from the grasp posture: the pregrasp's (> 0, out) and the
            squeeze's (< 0, in), m; short of the asked distance where a joint limit stops it.
    """

    pregrasp: np.ndarray
    squeeze: np.ndarray
    offsets: np.ndarray


def closing_postures(ik: HandIK, grasp: Any) -> ClosingPostures:
    """Pregrasp and squeeze postures of a solved grasp (``joint_positions``, ``X_W_root``,
    ``fingers``, ``sphere_centers``, ``contact_normals``) by inverse kinematics on ``ik``'s
    plant: the root and every finger not in the grasp stay where they are, and the contacting
    fingers' joints (within their limits and couplings) move as little as they can (least
    squared joint change) while each fingertip sphere centre goes to its centre at the grasp
    plus ``pregrasp_distance`` (or minus ``squeeze_distance``) times the contact's outward
    normal (within ``position_tolerance``); where the limits do not allow it, they minimise the
    fingertips' squared distance from those targets instead. No
    collision constraints: the pregrasp only backs off, and the squeeze is inside the object by
    design (what a position-controlled hand is commanded to so that it presses). Where the
    solver fails, the grasp posture is returned (its offsets read 0). With
    ``squeeze_posture`` "balanced" (the default) the squeeze is instead the posture of
    :func:`_balanced_squeeze_posture` (the servos press with the grasp's balanced squeeze),
    where the grasp has one and no contacting finger has a passive joint."""
    from pydrake.multibody.inverse_kinematics import InverseKinematics

    system, hand, p = ik.system, ik.hand, ik.params
    plant = system.plant
    q0 = plant.GetPositions(ik._plant_context).copy()
    q0[system.hand_position_indices] = np.asarray(grasp.joint_positions, float)
    plant.SetPositions(ik._plant_context, q0)
    root = plant.GetBodyByName(hand.root_body, system.hand_instance)
    from pydrake.math import RigidTransform

    plant.SetFreeBodyPose(
        ik._plant_context, root, RigidTransform(np.asarray(grasp.X_W_root, float))
    )
    q0 = plant.GetPositions(ik._plant_context).copy()
    fingers = [hand.finger(name) for name in grasp.fingers]
    free = np.zeros(len(q0), bool)
    index = dict(zip(hand.joint_names, system.hand_position_indices, strict=True))
    for finger in fingers:
        for joint in finger.joint_names:
            if joint in index:
                free[index[joint]] = True
    centers = np.asarray(grasp.sphere_centers, float)
    normals = np.asarray(grasp.contact_normals, float)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)

    def solve(distance: float, exact: bool) -> np.ndarray | None:
        program_ik = InverseKinematics(plant, ik._plant_context, with_joint_limits=True)
        q = program_ik.q()
        prog = program_ik.get_mutable_prog()
        fixed = np.nonzero(~free)[0]
        prog.AddBoundingBoxConstraint(q0[fixed], q0[fixed], q[fixed])
        for finger, center, normal in zip(fingers, centers, normals, strict=True):
            frame = ik._tip_body[finger.name].body_frame()
            target = center + distance * normal
            if exact:
                tolerance = np.full(3, p.position_tolerance)
                program_ik.AddPositionConstraint(
                    frame,
                    finger.sphere_center,
                    plant.world_frame(),
                    target - tolerance,
                    target + tolerance,
                )
            else:
                program_ik.AddPositionCost(
                    plant.world_frame(), target, frame, finger.sphere_center, np.eye(3) * 1.0e4
                )
        for follower, leader, multiplier, offset in ik._couplings:
            prog.AddLinearEqualityConstraint(
                np.array([[1.0, -multiplier]]), np.array([offset]), [q[follower], q[leader]]
            )
        for frame_a, p_AP, frame_b, p_BQ in ik._closures:
            program_ik.AddPositionConstraint(frame_b, p_BQ, frame_a, p_AP - 1e-4, p_AP + 1e-4)
        weights = np.where(free, 1.0 if exact else p.posture_weight, 0.0)
        prog.AddQuadraticErrorCost(np.diag(weights), q0, q)
        prog.SetInitialGuess(q, q0)
        return ik._run(prog, q)[0]

    postures, offsets = [], []
    balanced = (
        _balanced_squeeze_posture(ik, grasp, q0, free) if p.squeeze_posture == "balanced" else None
    )
    for distance in (p.pregrasp_distance, -p.squeeze_distance):
        if distance < 0 and balanced is not None:
            q = balanced
        else:
            # The smallest joint motion that puts every fingertip on its target; where the
            # joint limits do not allow that, the nearest the fingertips can get.
            q = solve(distance, exact=True)
            if q is None:
                q = solve(distance, exact=False)
            if q is None:  # the limits and couplings still hold at the grasp posture
                q = q0.copy()
        joints = q[system.hand_position_indices].copy()
        postures.append(joints)
        offsets.append(fingertip_offsets(ik, grasp, joints))
    return ClosingPostures(
        pregrasp=postures[0],
        squeeze=postures[1],
        offsets=np.array(offsets).T.reshape(len(fingers), 2),
    )


def fingertip_offsets(ik: HandIK, grasp: Any, joint_positions: np.ndarray) -> np.ndarray:
    """(n,) how far each of ``grasp``'s contacting fingertip sphere centres is from its centre
    at the grasp along the contact's outward normal (m) with the hand at ``joint_positions``
    (``hand.joint_names`` order) and the grasp's root pose: the first column of
    :attr:`ClosingPostures.offsets` for a pre-grasp made elsewhere."""
    system, hand = ik.system, ik.hand
    system.set_hand_posture(
        ik._plant_context,
        np.asarray(joint_positions, float),
        np.asarray(grasp.X_W_root, float),
    )
    normals = np.asarray(grasp.contact_normals, float)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    out = []
    for name, center, normal in zip(
        grasp.fingers, np.asarray(grasp.sphere_centers, float), normals, strict=True
    ):
        finger = hand.finger(name)
        X = system.plant.EvalBodyPoseInWorld(ik._plant_context, ik._tip_body[name])
        out.append(float((X.multiply(finger.sphere_center) - center) @ normal))
    return np.array(out)


def _balanced_squeeze_posture(
    ik: HandIK, grasp: Any, q0: np.ndarray, free: np.ndarray
) -> np.ndarray | None:
    """The squeeze posture of ``IKParameters.squeeze_posture`` "balanced" (plant positions),
    or None when the grasp has no squeeze (``squeeze_forces`` zero or missing) or it moves no
    fingertip inward.

    A position servo of stiffness k holding a finger blocked at the contact presses with the
    joint torque k (q_cmd - q); commanded dq = s B B^T J^T f_sq (B: the couplings, whose
    leaders' actuators carry B^T tau), the servos of one stiffness apply k s J^T f_sq and the
    fingertips press with k s f_sq: the balanced squeeze (zero net force and torque), whatever
    k is **[ours]**. s makes the deepest commanded fingertip travel along its inward normal
    ``squeeze_distance``; the result is clipped to the joint limits. None too when a contacting
    finger has a passive joint (a linkage's, a spring link's: no servo holds it, so J^T f is
    not what the actuators apply; the "normal" posture is used)."""
    forces = np.asarray(getattr(grasp, "squeeze_forces", np.zeros(0)), float)
    if forces.size == 0 or not np.any(forces) or ik.params.squeeze_distance == 0:
        return None
    system, hand = ik.system, ik.hand
    passive = set(passive_linkage_joints(system.plant, system.hand_instance, hand))
    if any(j in passive for name in grasp.fingers for j in hand.finger(name).joint_names):
        return None
    system.plant.SetPositions(ik._plant_context, q0)
    positions = np.asarray(system.hand_position_indices)
    moving = free[positions]
    normals = np.asarray(grasp.contact_normals, float)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    jacobians = np.where(moving, _contact_jacobians(ik, grasp.fingers, grasp.sphere_centers), 0.0)
    B, _ = hand.coupling_matrix()
    direction = B @ (B.T @ np.einsum("nij,ni->j", jacobians, forces))
    direction = np.where(moving, direction, 0.0)
    inward = -np.einsum("ni,nij,j->n", normals, jacobians, direction)
    if not np.max(inward) > 0:
        return None
    joints = q0[positions] + direction * (ik.params.squeeze_distance / np.max(inward))
    q = q0.copy()
    q[positions] = np.clip(joints, hand.joint_lower, hand.joint_upper)
    return q
