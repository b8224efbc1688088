"""The hand-plus-object Drake plant (MultibodyPlant + SceneGraph).

:func:`build_plant` parses the hand's model again (the file its description came from, patched
if needed), gives its root the same floating joint as :func:`drake_grasp.hands.load_hand`
(:data:`~drake_grasp.hands.FLOATING_BASE_JOINT`), adds the description's self-collision filters,
and adds the object as one rigid body with the object's mass properties (a user's CoG override
included):

* collision geometry: the object's approximately convex pieces (:mod:`drake_grasp.decomposition`,
  cached by mesh hash), so that pairwise signed distances and inverse-kinematics
  ``MinimumDistance`` constraints see the real non-convex shape (Drake uses the convex hull of a
  ``Mesh`` for those), or the pieces the caller gives (``pieces=``: the planner's hull-first
  IK gives the convex hull);
* the true mesh, registered too with the proximity role but filtered against every other
  geometry, for ``ComputeSignedDistanceToPoint`` (which uses the true non-convex mesh), and with
  the illustration role for visuals.

The object is welded to the world at ``X_WO`` for planning (``object_free=False``, a continuous
plant by default, which is what inverse kinematics needs) or a free body starting at ``X_WO`` for
simulation (``object_free=True`` with ``time_step > 0``: a discrete plant with the lagged SAP
contact approximation, which Drake's PD-controlled actuators require). Every contact geometry gets
Coulomb friction ``friction`` (static = dynamic).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from .decomposition import ConvexDecomposition, DecompositionParameters, convex_pieces
from .errors import InvalidParameterError
from .hands import FLOATING_BASE_JOINT, HandDescription, add_hand_to_plant, apply_collision_filters
from .objects import GraspObject
from .scene import TABLE_BOX_SIZE, SceneGeometry

#: A PD gain for actuators the model gives none: full effort at this position error (rad).
DEFAULT_GAIN_ANGLE = 0.35
#: The driven base (``build_plant(driven_base=...)``): its model instance, its joints in
#: order (translations along the world's x, y, z; rotations about the reference frame's z, y,
#: x: R_WRoot = R_WF Rz Ry Rx), its servo frequency (Hz) and the length (m) that turns the
#: translational gains into rotational ones (Kp_rot = Kp L^2: a hand about 10 cm across).
DRIVEN_BASE_INSTANCE = "drake_grasp_driven_base"
DRIVEN_BASE_JOINTS = ("base_x", "base_y", "base_z", "base_rz", "base_ry", "base_rx")
DRIVEN_BASE_BANDWIDTH = 50.0
DRIVEN_BASE_LENGTH = 0.1


@dataclass
class HandObjectPlant:
    """A built hand-plus-object diagram and the handles into it.

    Attributes:
        diagram: the Diagram holding ``plant`` and ``scene_graph``.
        plant, scene_graph: the MultibodyPlant (finalized) and its SceneGraph.
        hand: the description the hand came from.
        hand_instance, object_instance: model instances.
        object_body: the object's RigidBody.
        piece_geometries: GeometryIds of the object's convex pieces (proximity role).
        mesh_geometry: GeometryId of the true object mesh (proximity role, filtered against
            everything; use it for point queries), or None.
        fingertip_geometries: per finger name, the collision GeometryIds of its tip body.
        decomposition: the convex pieces and how long they took.
        hand_position_indices: for each of ``hand.joint_names``, its index in the plant's
            position vector.
        floating_base_position_start: index of the hand's floating-base quaternion (w first).
        time_step: 0 for a continuous plant.
        object_free: whether the object is a free body.
        scene_geometries: GeometryIds of the table and obstacle boxes (proximity role).
        scene: the table and obstacles the plant was built with (in its world frame), or None.
        base_instance: the driven base's model instance (``build_plant(driven_base=...)``:
            joints :data:`DRIVEN_BASE_JOINTS` in that order), or None (a floating root).
    """

    diagram: Any
    plant: Any
    scene_graph: Any
    hand: HandDescription
    hand_instance: Any
    object_instance: Any
    object_body: Any
    piece_geometries: tuple[Any, ...]
    mesh_geometry: Any
    fingertip_geometries: dict[str, tuple[Any, ...]]
    decomposition: ConvexDecomposition
    hand_position_indices: np.ndarray
    floating_base_position_start: int
    time_step: float
    object_free: bool
    notes: tuple[str, ...] = field(default_factory=tuple)
    scene_geometries: tuple[Any, ...] = ()
    scene: SceneGeometry | None = None
    base_instance: Any = None

    def create_context(self) -> tuple[Any, Any]:
        """A new diagram context and the plant's context inside it."""
        context = self.diagram.CreateDefaultContext()
        return context, self.plant.GetMyMutableContextFromRoot(context)

    def set_hand_posture(
        self, plant_context: Any, joints: np.ndarray, X_WPalm: np.ndarray | None = None
    ) -> None:
        """Set the hand's joints (in ``hand.joint_names`` order) and, if given, the pose of its
        root body in the world (4x4)."""
        from pydrake.math import RigidTransform

        q = self.plant.GetPositions(plant_context).copy()
        q[self.hand_position_indices] = np.asarray(joints, float)
        self.plant.SetPositions(plant_context, q)
        if X_WPalm is not None:
            root = self.plant.GetBodyByName(self.hand.root_body, self.hand_instance)
            self.plant.SetFreeBodyPose(plant_context, root, RigidTransform(np.asarray(X_WPalm)))


def _sanitize(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", name) or "object"


def _resolution_hint(shape: Any) -> float:
    """Half the smallest size of a primitive (m): a tetrahedral mesh that resolves its curvature
    for compliant hydroelastic contact; 5 mm for other shapes (Drake ignores it for convex
    hulls)."""
    from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere

    if isinstance(shape, (Sphere, Capsule, Cylinder)):
        return 0.5 * shape.radius()
    if isinstance(shape, Box):
        return 0.5 * float(min(shape.width(), shape.depth(), shape.height()))
    if isinstance(shape, Ellipsoid):
        return 0.5 * float(min(shape.a(), shape.b(), shape.c()))
    return 0.005


def build_plant(
    hand: HandDescription,
    obj: GraspObject,
    *,
    time_step: float = 0.0,
    friction: float = 0.5,
    object_free: bool = False,
    X_WO: np.ndarray | None = None,
    decomposition: DecompositionParameters | None = None,
    include_true_mesh: bool = True,
    gravity: bool = True,
    use_cache: bool = True,
    gain_angle: float = DEFAULT_GAIN_ANGLE,
    override_gains: bool = False,
    hydroelastic_tips: bool = False,
    tip_hydroelastic_modulus: float = 1.0e6,
    tip_dissipation: float = 5.0,
    scene: SceneGeometry | None = None,
    driven_base: np.ndarray | None = None,
    driven_base_bandwidth: float = DRIVEN_BASE_BANDWIDTH,
    pieces: ConvexDecomposition | None = None,
) -> HandObjectPlant:
    """Build the MultibodyPlant + SceneGraph diagram of ``hand`` and ``obj``.

    Args:
        hand: from :func:`drake_grasp.hands.load_hand`.
        obj: from :func:`drake_grasp.objects.load_object`.
        time_step: 0 for a continuous plant (inverse kinematics), > 0 for a discrete plant
            (simulation with PD-controlled actuators).
        friction: Coulomb friction coefficient of every hand and object contact geometry.
        object_free: a free object body (simulation) instead of a weld to the world.
        X_WO: 4x4 pose of the object's mesh frame in the world (identity by default).
        decomposition: CoACD settings for the object's convex pieces.
        include_true_mesh: also register the true mesh for point queries (filtered).
        gravity: False turns gravity off.
        use_cache: use the convex-decomposition cache.
        override_gains: give every hand actuator the ``gain_angle`` rule, also those whose
            model gives gains (see ``VerificationParameters.controller_gains`` for why).
        gain_angle: actuators without PD gains get p = effort limit / gain_angle (full effort
            at this joint error, rad) and d = 0.01 p.
        hydroelastic_tips: give the fingertip bodies' collision geometry compliant
            hydroelastic properties
            (modulus ``tip_hydroelastic_modulus`` Pa, Hunt-Crossley dissipation
            ``tip_dissipation`` s/m) and the convex pieces rigid ones, so that a fingertip
            touches the object through a pressure patch (which resists torsion about the
            normal, like a soft fingertip); every other pair stays point contact (Drake's
            hydroelastic-with-fallback model). **[ours]**
        scene: the table and obstacles (:class:`~drake_grasp.scene.SceneGeometry`, in this
            plant's world frame: :meth:`Scene.in_object_frame` for planning with the object
            at the origin, :meth:`Scene.in_world_frame` with ``X_WO`` for a pick), welded to
            the world as boxes (the table a large thin box whose top is its plane) with
            friction ``friction``.
        driven_base: a 4x4 pose X_WF: the hand's root is moved by a robot-arm-like driven
            base instead of the free floating joint (:func:`_add_driven_base`: three prismatic
            joints along the world's axes, then three revolute joints about F's z, y, x axes,
            PD-actuated in their own model instance ``DRIVEN_BASE_INSTANCE``; all zero puts
            the root at X_WF), for a simulation that moves the hand (the pick test). A
            discrete plant only (the base is PD-controlled).
        driven_base_bandwidth: the driven base's PD servo natural frequency (Hz) with the
            hand's mass, critically damped.
        pieces: the object's collision pieces to use instead of its decomposition (e.g.
            :func:`~drake_grasp.decomposition.hull_pieces`, the convex hull the planner's
            inverse kinematics uses while the decomposition runs); ``decomposition`` and
            ``use_cache`` are then not used.
    """
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, DiscreteContactApproximation
    from pydrake.systems.framework import DiagramBuilder

    if not (isinstance(friction, (int, float)) and np.isfinite(friction) and friction >= 0):
        raise InvalidParameterError(f"friction must be a finite number >= 0, got {friction!r}")
    if not (isinstance(time_step, (int, float)) and np.isfinite(time_step) and time_step >= 0):
        raise InvalidParameterError(f"time_step must be >= 0, got {time_step!r}")
    X = RigidTransform() if X_WO is None else RigidTransform(np.asarray(X_WO, float))
    notes: list[str] = []

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, float(time_step))
    if time_step > 0:
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kLagged)
    hand_instance = add_hand_to_plant(
        plant, hand.parse_path, hand.model_facts, model_path=hand.model_path
    )
    base_instance = None
    if driven_base is not None:
        if not time_step > 0:
            raise InvalidParameterError("a driven base needs a discrete plant (time_step > 0)")
        base_instance = _add_driven_base(
            plant, hand, hand_instance, np.asarray(driven_base), driven_base_bandwidth
        )
    tip_bodies = (
        {hand.finger(f).tip_body for f in hand.finger_names} if hydroelastic_tips else set()
    )
    _set_hand_contact_properties(
        plant,
        scene_graph,
        hand_instance,
        friction,
        tip_bodies,
        tip_hydroelastic_modulus,
        tip_dissipation,
    )
    if time_step > 0:  # continuous plants ignore PD gains
        notes += _set_default_gains(plant, hand_instance, gain_angle, override_gains)
    if pieces is None:
        pieces = convex_pieces(obj.mesh, obj.mesh_hash or None, decomposition, use_cache=use_cache)
    elif not (
        isinstance(pieces, ConvexDecomposition)
        and pieces.pieces
        and all(np.shape(v)[1:] == (3,) and len(v) >= 4 for v in pieces.pieces)
    ):
        raise InvalidParameterError(
            "pieces must be a ConvexDecomposition of (n >= 4, 3) vertex arrays"
        )
    added = _add_object(plant, obj, friction, pieces, include_true_mesh, hydroelastic_tips)
    scene_ids = _add_scene(plant, scene, friction) if scene is not None else ()
    if object_free:
        plant.SetDefaultFloatingBaseBodyPose(added.body, X)
    else:
        plant.WeldFrames(plant.world_frame(), added.body.body_frame(), X)
    if not gravity:
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    apply_collision_filters(plant, scene_graph, hand_instance, hand.collision_filter_pairs)
    if added.mesh_geometry is not None:
        _filter_against_everything(scene_graph, added.mesh_geometry)
    diagram = builder.Build()
    return HandObjectPlant(
        diagram=diagram,
        plant=plant,
        scene_graph=scene_graph,
        hand=hand,
        hand_instance=hand_instance,
        object_instance=added.instance,
        object_body=added.body,
        piece_geometries=added.piece_geometries,
        mesh_geometry=added.mesh_geometry,
        fingertip_geometries=_fingertip_geometries(plant, hand, hand_instance),
        decomposition=added.decomposition,
        scene_geometries=scene_ids,
        scene=scene,
        hand_position_indices=np.array(
            [plant.GetJointByName(n, hand_instance).position_start() for n in hand.joint_names],
            dtype=int,
        ),
        floating_base_position_start=_floating_base_start(plant, hand_instance),
        time_step=float(time_step),
        object_free=object_free,
        notes=tuple(notes),
        base_instance=base_instance,
    )


def _set_hand_contact_properties(
    plant: Any,
    scene_graph: Any,
    hand_instance: Any,
    friction: float,
    tip_bodies: set[str],
    modulus: float,
    dissipation: float,
) -> None:
    """Coulomb friction ``friction`` on every hand collision geometry; the bodies named in
    ``tip_bodies`` become compliant hydroelastic (modulus, Hunt-Crossley dissipation)."""
    from pydrake.geometry import AddCompliantHydroelasticProperties, ProximityProperties, RoleAssign
    from pydrake.multibody.plant import CoulombFriction

    coulomb = CoulombFriction(float(friction), float(friction))
    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    for body_index in plant.GetBodyIndices(hand_instance):
        body = plant.get_body(body_index)
        for gid in plant.GetCollisionGeometriesForBody(body):
            props = ProximityProperties(inspector.GetProximityProperties(gid))
            if props.HasProperty("material", "coulomb_friction"):
                props.UpdateProperty("material", "coulomb_friction", coulomb)
            else:
                props.AddProperty("material", "coulomb_friction", coulomb)
            if body.name() in tip_bodies:
                # The whole tip body is compliant: a rigid phalanx next to a soft sphere
                # would take over the load as soon as the pad compresses.
                for group, key in (
                    ("hydroelastic", "resolution_hint"),
                    ("hydroelastic", "hydroelastic_modulus"),
                    ("hydroelastic", "compliance_type"),
                    ("hydroelastic", "slab_thickness"),
                    ("material", "hunt_crossley_dissipation"),
                ):
                    if props.HasProperty(group, key):
                        props.RemoveProperty(group, key)
                AddCompliantHydroelasticProperties(
                    _resolution_hint(inspector.GetShape(gid)), float(modulus), props
                )
                props.AddProperty("material", "hunt_crossley_dissipation", float(dissipation))
            scene_graph.AssignRole(source, gid, props, RoleAssign.kReplace)


def compliant_contact_depth(
    inspector: Any, geometry: Any, direction_G: np.ndarray, force: float, max_depth: float = 0.01
) -> float:
    """How deep (m) a rigid plane must press into the compliant hydroelastic geometry
    ``geometry`` (a GeometryId of ``inspector``'s SceneGraph with compliant hydroelastic
    properties), moving along ``-direction_G`` (the geometry's frame G: the plane's normal points
    out of the geometry along ``direction_G``), for Drake's pressure field to push back with
    ``force`` (N): the deformation a compliant fingertip needs to carry a contact force.

    Measured with Drake itself (the same shape, pose and properties in a one-pair SceneGraph
    against a rigid half-space, the contact surface's pressure integrated over its polygons),
    by bisection from the shape's support point along ``direction_G``; ``max_depth`` (at most
    half the shape's thickness along ``direction_G``) when even that depth carries less. 0 for
    a geometry without a hydroelastic modulus **[ours]**."""
    from pydrake.geometry import (
        AddCompliantHydroelasticProperties,
        AddRigidHydroelasticProperties,
        FramePoseVector,
        GeometryFrame,
        GeometryInstance,
        HalfSpace,
        HydroelasticContactRepresentation,
        ProximityProperties,
        SceneGraph,
    )
    from pydrake.math import RigidTransform, RotationMatrix

    props = inspector.GetProximityProperties(geometry)
    if force <= 0 or props is None or not props.HasProperty("hydroelastic", "hydroelastic_modulus"):
        return 0.0
    # Fresh compliant properties from the geometry's own modulus and mesh resolution (its
    # compliance type is not readable from Python, and a copy of an "undefined" one would
    # make the probe's query fail).
    probe = ProximityProperties()
    hint = (
        float(props.GetProperty("hydroelastic", "resolution_hint"))
        if props.HasProperty("hydroelastic", "resolution_hint")
        else _resolution_hint(inspector.GetShape(geometry))
    )
    AddCompliantHydroelasticProperties(
        hint, float(props.GetProperty("hydroelastic", "hydroelastic_modulus")), probe
    )
    u = np.asarray(direction_G, float)
    u = u / np.linalg.norm(u)
    shape = inspector.GetShape(geometry)
    along = _support_vertices(shape) @ u
    support = float(np.max(along))
    # Past half its thickness the plane would cut the shape's far side, not press its pad.
    max_depth = min(max_depth, 0.5 * float(np.max(along) - np.min(along)))
    scene_graph = SceneGraph()
    source = scene_graph.RegisterSource("compliant_contact_depth")
    tip_frame = scene_graph.RegisterFrame(source, GeometryFrame("tip"))
    plane_frame = scene_graph.RegisterFrame(source, GeometryFrame("plane"))
    tip = scene_graph.RegisterGeometry(
        source, tip_frame, GeometryInstance(RigidTransform(), shape.Clone(), "tip")
    )
    scene_graph.AssignRole(source, tip, probe)
    plane = scene_graph.RegisterGeometry(
        source, plane_frame, GeometryInstance(RigidTransform(), HalfSpace(), "plane")
    )
    rigid = ProximityProperties()
    AddRigidHydroelasticProperties(rigid)
    scene_graph.AssignRole(source, plane, rigid)
    context = scene_graph.CreateDefaultContext()
    # A HalfSpace is z <= 0 of its frame: its z axis points out of the plane, into the tip.
    R_GP = RotationMatrix.MakeFromOneVector(-u, 2)

    def pushed_back(depth: float) -> float:
        poses = FramePoseVector()
        poses.set_value(tip_frame, RigidTransform())
        poses.set_value(plane_frame, RigidTransform(R_GP, (support - depth) * u))
        scene_graph.get_source_pose_port(source).FixValue(context, poses)
        query = scene_graph.get_query_output_port().Eval(context)
        total = 0.0
        for surface in query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon):
            mesh, pressure = surface.poly_mesh_W(), surface.poly_e_MN()
            for face in range(mesh.num_faces()):
                total += mesh.area(face) * pressure.EvaluateCartesian(
                    face, mesh.element_centroid(face)
                )
        return total

    if pushed_back(max_depth) < force:
        return max_depth
    low, high = 0.0, max_depth
    for _ in range(20):  # max_depth / 2^20: well below a micrometre
        middle = 0.5 * (low + high)
        low, high = (middle, high) if pushed_back(middle) < force else (low, middle)
    return high


def _support_vertices(shape: Any) -> np.ndarray:
    """Points of ``shape`` (its own frame) whose convex hull is the shape, or close enough for
    a support point: the sphere, box, capsule, cylinder and ellipsoid sampled or exact; a
    mesh's or convex's hull vertices."""
    from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere

    if isinstance(shape, Box):
        half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    sphere = trimesh.creation.icosphere(subdivisions=4).vertices
    if isinstance(shape, Sphere):
        return sphere * shape.radius()
    if isinstance(shape, Ellipsoid):
        return sphere * np.array([shape.a(), shape.b(), shape.c()])
    if isinstance(shape, Capsule):
        ends = np.array([[0, 0, -0.5 * shape.length()], [0, 0, 0.5 * shape.length()]])
        return np.concatenate([sphere * shape.radius() + e for e in ends])
    if isinstance(shape, Cylinder):
        angles = np.linspace(0, 2 * np.pi, 256, endpoint=False)
        ring = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
        ring *= shape.radius()
        ends = np.array([[0, 0, -0.5 * shape.length()], [0, 0, 0.5 * shape.length()]])
        return np.concatenate([ring + e for e in ends])
    hull = shape.GetConvexHull()
    return np.array([hull.vertex(i) for i in range(hull.num_vertices())])


def _set_default_gains(
    plant: Any, hand_instance: Any, gain_angle: float, override_gains: bool
) -> list[str]:
    """PD gains p = effort / error, d = 0.01 p for the hand's actuators that have none (all of
    them with ``override_gains``); the error is ``gain_angle`` (rad), or a tenth of it read as
    metres for a prismatic joint. Returns one note per actuator set."""
    from pydrake.multibody.tree import PdControllerGains

    notes = []
    # Before Finalize, the per-instance GetJointActuatorIndices(instance) answers nothing:
    # filter the full list.
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        if actuator.model_instance() != hand_instance or (
            actuator.has_controller() and not override_gains
        ):
            continue
        effort = actuator.effort_limit()
        # A prismatic joint (a gripper's jaw) reaches full effort at a tenth of the angle
        # read as metres (0.1 rad -> 1 cm).
        prismatic = hasattr(actuator.joint(), "translation_axis")
        error = gain_angle / 10.0 if prismatic else gain_angle
        kp = effort / error if np.isfinite(effort) else 1.0
        actuator.set_controller_gains(PdControllerGains(p=kp, d=0.01 * kp))
        notes.append(f"actuator {actuator.name()}: default PD gains p={kp:.3g}")
    return notes


@dataclass
class _AddedObject:
    instance: Any
    body: Any
    piece_geometries: tuple[Any, ...]
    mesh_geometry: Any
    decomposition: ConvexDecomposition


def _add_object(
    plant: Any,
    obj: GraspObject,
    friction: float,
    pieces: ConvexDecomposition,
    include_true_mesh: bool,
    hydroelastic: bool,
) -> _AddedObject:
    """The object as one rigid body with its mass properties: its convex ``pieces`` as collision
    geometry (rigid hydroelastic when ``hydroelastic``), the true mesh as visual geometry
    and, with ``include_true_mesh``, as a proximity geometry for point queries."""
    from pydrake.common import MemoryFile
    from pydrake.geometry import (
        AddRigidHydroelasticProperties,
        Convex,
        InMemoryMesh,
        Mesh,
        ProximityProperties,
    )
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import CoulombFriction
    from pydrake.multibody.tree import RotationalInertia, SpatialInertia

    coulomb = CoulombFriction(float(friction), float(friction))
    name = _sanitize(obj.name)
    instance = plant.AddModelInstance(f"object_{name}")
    inertia = np.asarray(obj.inertia, float)
    spatial = SpatialInertia.MakeFromCentralInertia(
        float(obj.mass),
        np.asarray(obj.com, float),
        RotationalInertia(
            inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]
        ),
    )
    body = plant.AddRigidBody(name, instance, spatial)
    piece_ids = []
    for k, vertices in enumerate(pieces.pieces):
        shape = Convex(np.ascontiguousarray(vertices.T), f"{name}_piece_{k}")
        props = ProximityProperties()
        props.AddProperty("material", "coulomb_friction", coulomb)
        if hydroelastic:
            AddRigidHydroelasticProperties(props)
        piece_ids.append(
            plant.RegisterCollisionGeometry(
                body, RigidTransform(), shape, f"{name}_piece_{k}", props
            )
        )
    obj_text = trimesh.exchange.obj.export_obj(
        obj.mesh, include_normals=False, include_color=False, include_texture=False
    )
    in_memory = InMemoryMesh(mesh_file=MemoryFile(obj_text, ".obj", f"{name}.obj"))
    plant.RegisterVisualGeometry(
        body, RigidTransform(), Mesh(in_memory), f"{name}_visual", np.array([0.55, 0.62, 0.75, 1.0])
    )
    mesh_id = None
    if include_true_mesh:
        mesh_id = plant.RegisterCollisionGeometry(
            body, RigidTransform(), Mesh(in_memory), f"{name}_mesh", coulomb
        )
    return _AddedObject(instance, body, tuple(piece_ids), mesh_id, pieces)


def _add_scene(plant: Any, scene: SceneGeometry, friction: float) -> tuple[Any, ...]:
    """The table plane(s) and obstacle boxes of ``scene`` welded to the world, with collision
    (friction ``friction``) and visual geometry; their GeometryIds."""
    from pydrake.geometry import Box, ProximityProperties
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.plant import CoulombFriction

    world = plant.world_body()
    coulomb = CoulombFriction(float(friction), float(friction))
    shapes = []
    for k, (normal, offset) in enumerate(zip(scene.planes[:, :3], scene.planes[:, 3], strict=True)):
        n = normal / np.linalg.norm(normal)
        size = np.array(TABLE_BOX_SIZE, float)
        centre = n * offset - n * size[2] / 2.0
        shapes.append(
            (
                f"scene_plane_{k}",
                size,
                RigidTransform(RotationMatrix.MakeFromOneVector(n, 2), centre),
            )
        )
    for k, (size, X_FB) in enumerate(scene.boxes):
        shapes.append((f"scene_box_{k}", np.asarray(size, float), RigidTransform(X_FB)))
    ids = []
    for name, size, X in shapes:
        box = Box(*size)
        props = ProximityProperties()
        props.AddProperty("material", "coulomb_friction", coulomb)
        ids.append(plant.RegisterCollisionGeometry(world, X, box, name, props))
        plant.RegisterVisualGeometry(
            world, X, box, f"{name}_visual", np.array([0.6, 0.5, 0.4, 0.6])
        )
    return tuple(ids)


def _add_driven_base(
    plant: Any, hand: HandDescription, hand_instance: Any, X_WF: np.ndarray, bandwidth: float
) -> Any:
    """Replace the hand's free floating joint by a driven base (``build_plant``'s
    ``driven_base``) and return its model instance. Why joints and not a force on the root:
    Drake's discrete SAP solver treats a PD-controlled actuator implicitly (stable at any
    gain at the 2 ms step), while a spatial force computed from the state is applied
    explicitly, one step late. Gains: Kp = m w^2, Kd = 2 m w (w = 2 pi ``bandwidth``, m the
    hand's mass), the rotational ones times :data:`DRIVEN_BASE_LENGTH` squared; no effort
    limit (a robot arm is much stronger than the fingers)."""
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.tree import (
        PdControllerGains,
        PrismaticJoint,
        RevoluteJoint,
        RotationalInertia,
        SpatialInertia,
    )

    plant.RemoveJoint(plant.GetJointByName(FLOATING_BASE_JOINT, hand_instance))
    mass = sum(plant.get_body(i).default_mass() for i in plant.GetBodyIndices(hand_instance))
    instance = plant.AddModelInstance(DRIVEN_BASE_INSTANCE)
    # Light links between the joints (the hand outboard carries the inertia).
    tiny = SpatialInertia.MakeFromCentralInertia(
        1e-3, np.zeros(3), RotationalInertia(1e-7, 1e-7, 1e-7)
    )
    X_WF = RigidTransform(np.asarray(X_WF, float))
    parent = plant.world_frame()
    X_PF = RigidTransform(X_WF.translation())  # the translations start at F's origin
    omega = 2.0 * np.pi * float(bandwidth)
    kp, kd = mass * omega**2, 2.0 * mass * omega
    axes = np.eye(3)
    for k, name in enumerate(DRIVEN_BASE_JOINTS):
        body = plant.AddRigidBody(f"{name}_link", instance, tiny)
        frame = plant.AddFrame(_fixed_frame(f"{name}_parent", parent, X_PF))
        if k < 3:
            joint = plant.AddJoint(PrismaticJoint(name, frame, body.body_frame(), axes[k]))
            gains = PdControllerGains(p=kp, d=kd)
        else:
            joint = plant.AddJoint(
                RevoluteJoint(name, frame, body.body_frame(), axes[5 - k])
            )  # z, y, x
            scale = DRIVEN_BASE_LENGTH**2
            gains = PdControllerGains(p=kp * scale, d=kd * scale)
        plant.AddJointActuator(f"{name}_actuator", joint).set_controller_gains(gains)
        parent = body.body_frame()
        # After the translations, the rotations are about the reference frame's axes.
        X_PF = RigidTransform(X_WF.rotation()) if k == 2 else RigidTransform()
    root = plant.GetBodyByName(hand.root_body, hand_instance)
    plant.WeldFrames(parent, root.body_frame(), RigidTransform(RotationMatrix()))
    return instance


def _fixed_frame(name: str, parent: Any, X_PF: Any) -> Any:
    from pydrake.multibody.tree import FixedOffsetFrame

    return FixedOffsetFrame(name, parent, X_PF)


def _filter_against_everything(scene_graph: Any, geometry: Any) -> None:
    """Exclude ``geometry`` from collision with every proximity geometry (the true mesh is
    there for point queries only)."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role

    inspector = scene_graph.model_inspector()
    everything = GeometrySet(
        list(inspector.GetGeometryIds(GeometrySet(inspector.GetAllGeometryIds()), Role.kProximity))
    )
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(GeometrySet(geometry), everything)
    )


def _fingertip_geometries(
    plant: Any, hand: HandDescription, hand_instance: Any
) -> dict[str, tuple[Any, ...]]:
    """Per finger name, the collision geometries of its tip body."""
    return {
        f.name: tuple(
            plant.GetCollisionGeometriesForBody(plant.GetBodyByName(f.tip_body, hand_instance))
        )
        for f in hand.fingers
    }


def _floating_base_start(plant: Any, hand_instance: Any) -> int:
    """Position index of the hand's floating-base quaternion, or -1 without one."""
    if not plant.HasJointNamed(FLOATING_BASE_JOINT, hand_instance):
        return -1
    return plant.GetJointByName(FLOATING_BASE_JOINT, hand_instance).position_start()
