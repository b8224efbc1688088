"""The MuJoCo scene of a hand and an object, built the way DexGraspBench builds it.

Conventions: poses are 4x4 homogeneous matrices in the object's mesh frame (the world of both
engines: the object starts at the identity, as in the plans); MuJoCo quaternions are w, x, y, z.

**The hand from its own file.** MuJoCo reads MJCF and URDF, so an MJCF hand (the Shadow hand,
the Robotiq gripper) and a URDF hand (LEAP, Panda) are loaded from the file the user gave, with
MuJoCo's own reading of it: an independent check of drake_grasp's parsing (the forward
kinematics of the two engines are compared in the tests). MuJoCo cannot read SDFormat: an
SDFormat hand (the shipped ``models/sdf`` hands, Drake's Allegro) is converted from the plant
drake_grasp parses (:func:`mjcf_twin`: bodies, joints, limits, damping, inertias, collision
shapes, couplings, collision filters), written to the cache as an MJCF file that can also be used
on its own. A hand the conversion cannot express (a closed linkage, a ball joint, a glTF mesh)
raises :class:`~drake_grasp.errors.HandModelError` asking for a URDF or MJCF twin (pass it as
``hand_model``).

**Actuation.** Hand joints under MuJoCo position servos (DexGraspBench's hands use Menagerie's
``<position>`` actuators). An MJCF hand keeps its own actuators (also on tendons); URDF and
converted hands get a ``<position>`` servo on every joint Drake actuates, with ``ctrlrange`` the
joint range and no force limit (as Menagerie's Allegro). Pure position servos (gain = -bias, as
every ``<position>``) get ``kp = MujocoParameters.hand_kp`` (the benchmark sets one kp for its
hands; on a slide joint ``kp / slide_lever**2`` N/m, ours: the benchmark has no gripper);
other position-like actuators (the Robotiq's ``<general>`` with ctrl in 0..255) keep the
model's gains, and their set point is scaled from the joint target by their own gain ratio.
Actuators that are not position servos (``<motor>``) are refused. A servoed joint the 4 ms step
cannot integrate stably (kp h^2 >= 4 I + 2 h b: a light link with neither damping nor armature,
as in the LEAP URDF) gets the armature that halves that ratio, and the scene's notes say so
(:func:`_stabilize_servos`); every other joint keeps the model's dynamics.

**Scene** (DexGraspBench's ``MjHO``): the hand's worldbody attached under a body with a free
joint, welded by an equality to a mocap body (the arm: solimp 0.9 0.95 0.001 0.5 2); hand geoms
with the stiffer contact solref 0.005 1 and solimp 0.5 0.99 0.0001; the object a free body whose
geoms are the object's convex pieces (:func:`drake_grasp.decomposition.convex_pieces`, the pieces
Drake's plant collides with) at a uniform density that gives it ``object_mass``; every geom
condim 4 with sliding and torsional friction from the parameters; elliptic cones, 2 noslip
iterations, impratio 10, the implicitfast integrator, gravity off. The hand's collision filters
as drake_grasp uses them (Drake's, the model's own exclusions and the description's pairs) become
``<exclude>`` pairs, so the start check does not count links that touch at rest by design.
"""

from __future__ import annotations

import hashlib
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DrakeGraspError, HandModelError
from ..hands import FLOATING_BASE_JOINT, HandDescription, cache_dir

#: Version of the MJCF conversion (part of the twin's cache key).
TWIN_VERSION = "1"
#: Prefix of the hand's elements in the scene (DexGraspBench uses "child-").
HAND_PREFIX = "hand/"
#: Mass (kg) and principal moments (kg m^2) given to a massless moving body of a converted hand:
#: MuJoCo needs positive inertia on every moving body (the same values as the MJCF patcher).
TINY_MASS = 1e-4
TINY_INERTIA = 1e-9
#: DexGraspBench's contact parameters of the hand geoms ("from the Shadow Hand xml": stiffer,
#: less penetration) and of the mocap weld.
HAND_SOLREF = (0.005, 1.0)
HAND_SOLIMP = (0.5, 0.99, 0.0001)
WELD_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)


class MissingDependencyError(DrakeGraspError, ImportError):
    """An optional dependency (the ``mujoco`` package) is not installed."""


def require_mujoco() -> Any:
    """The ``mujoco`` module, or :class:`MissingDependencyError` saying how to install it."""
    try:
        import mujoco
    except ImportError as error:
        raise MissingDependencyError(
            "the MuJoCo verification needs the 'mujoco' package, which is not installed: "
            "pip install 'drake_grasp[mujoco]' (or pip install mujoco)"
        ) from error
    return mujoco


# ------------------------------------------------------------------------------------------
# The MJCF twin of an SDFormat hand, converted from Drake's plant.


def mjcf_twin(hand: HandDescription) -> Path:
    """An MJCF file with the kinematics, inertias, collision geometry, couplings and collision
    filters of ``hand`` as Drake parses it (module docstring), written atomically to
    ``<cache>/mujoco/<key>/<model>.xml`` once per hand version. Raises HandModelError for what
    MJCF conversion does not support."""
    key = hashlib.sha1(f"{TWIN_VERSION}:{hand.cache_key}:{hand.model_path}".encode()).hexdigest()[
        :16
    ]
    out = cache_dir() / "mujoco" / key / f"{Path(hand.model_path).stem}.xml"
    if out.exists():
        return out
    text = twin_text(hand)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    tmp.replace(out)
    return out


def _needs_twin(hand: HandDescription, what: str) -> HandModelError:
    return HandModelError(
        f"{hand.model_path}: MuJoCo cannot read SDFormat and drake_grasp cannot convert this "
        f"hand to MJCF ({what}): it needs a URDF or MJCF twin with the same link and joint "
        "names (pass it as hand_model=..., or --mujoco-hand on the command line)"
    )


def _fmt(values: Any) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.atleast_1d(np.asarray(values, float)))


def _quat(R: np.ndarray) -> np.ndarray:
    from pydrake.math import RotationMatrix

    q = RotationMatrix(np.asarray(R, float)).ToQuaternion()
    return np.array([q.w(), q.x(), q.y(), q.z()])


def twin_text(hand: HandDescription) -> str:
    """The MJCF text of :func:`mjcf_twin` (not written)."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere

    from ..hands.parsing import parse_for_analysis

    if hand.model_facts.closures:
        raise _needs_twin(hand, "it has closed kinematic loops")
    parsed = parse_for_analysis(hand.parse_path, hand.model_facts, hand.model_path)
    plant, sg, instance = parsed.plant, parsed.scene_graph, parsed.instance
    inspector = sg.model_inspector()
    inboard: dict[str, Any] = {}
    children: dict[str, list[str]] = {}
    for index in plant.GetJointIndices(instance):
        joint = plant.get_joint(index)
        if joint.name() == FLOATING_BASE_JOINT:
            continue
        inboard[joint.child_body().name()] = joint
        children.setdefault(joint.parent_body().name(), []).append(joint.child_body().name())
    meshes: dict[str, str] = {}
    root = ET.Element("mujoco", model=plant.GetModelInstanceName(instance))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    asset = ET.SubElement(root, "asset")
    world = ET.SubElement(root, "worldbody")

    def add_geoms(element: ET.Element, body: Any) -> None:
        for k, gid in enumerate(plant.GetCollisionGeometriesForBody(body)):
            shape = inspector.GetShape(gid)
            X_BG = inspector.GetPoseInFrame(gid)
            attrs = {
                "name": f"{body.name()}_collision_{k}",
                "pos": _fmt(X_BG.translation()),
                "quat": _fmt(_quat(X_BG.rotation().matrix())),
            }
            if isinstance(shape, Sphere):
                attrs.update(type="sphere", size=_fmt(shape.radius()))
            elif isinstance(shape, Box):
                attrs.update(
                    type="box",
                    size=_fmt(0.5 * np.array([shape.width(), shape.depth(), shape.height()])),
                )
            elif isinstance(shape, Capsule):
                attrs.update(type="capsule", size=_fmt([shape.radius(), 0.5 * shape.length()]))
            elif isinstance(shape, Cylinder):
                attrs.update(type="cylinder", size=_fmt([shape.radius(), 0.5 * shape.length()]))
            elif isinstance(shape, Ellipsoid):
                attrs.update(type="ellipsoid", size=_fmt([shape.a(), shape.b(), shape.c()]))
            elif isinstance(shape, (Mesh, Convex)):
                path = (
                    Path(shape.source().path())
                    if hasattr(shape, "source")
                    else Path(shape.filename())
                )
                if path.suffix.lower() not in (".obj", ".stl"):
                    raise _needs_twin(hand, f"collision mesh {path.name} is not OBJ or STL")
                scale = np.asarray(
                    shape.scale3() if hasattr(shape, "scale3") else [shape.scale()] * 3, float
                )
                name = f"mesh_{len(meshes)}"
                meshes[name] = str(path)
                ET.SubElement(asset, "mesh", name=name, file=str(path.resolve()), scale=_fmt(scale))
                attrs.update(type="mesh", mesh=name)
            else:
                raise _needs_twin(hand, f"collision shape {type(shape).__name__} of {body.name()}")
            ET.SubElement(element, "geom", attrs)

    def add_inertial(element: ET.Element, body: Any) -> None:
        mass = float(body.default_mass())
        com = np.asarray(body.default_com(), float)
        I_Bo = body.default_rotational_inertia().CopyToFullMatrix3()
        I_cm = I_Bo - mass * (float(com @ com) * np.eye(3) - np.outer(com, com))
        if not (mass > 0 and np.all(np.linalg.eigvalsh(I_cm) > 0)):
            mass, I_cm = TINY_MASS, TINY_INERTIA * np.eye(3)
        ET.SubElement(
            element,
            "inertial",
            pos=_fmt(com),
            mass=f"{mass:.9g}",
            fullinertia=_fmt(
                [I_cm[0, 0], I_cm[1, 1], I_cm[2, 2], I_cm[0, 1], I_cm[0, 2], I_cm[1, 2]]
            ),
        )

    def add_body(parent: ET.Element, name: str) -> None:
        body = plant.GetBodyByName(name, instance)
        joint = inboard.get(name)
        if joint is None:  # the root
            X_PC = np.eye(4)
        else:
            X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
            X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame()
            kind = joint.type_name()
            if kind == "weld":
                X_PC = X_PF.multiply(joint.X_FM()).multiply(X_CM.inverse()).GetAsMatrix4()
            elif kind in ("revolute", "prismatic"):
                X_PC = X_PF.multiply(X_CM.inverse()).GetAsMatrix4()
            else:
                raise _needs_twin(hand, f"joint {joint.name()} is a {kind} joint")
        element = ET.SubElement(
            parent, "body", name=name, pos=_fmt(X_PC[:3, 3]), quat=_fmt(_quat(X_PC[:3, :3]))
        )
        add_inertial(element, body)
        if joint is not None and joint.type_name() in ("revolute", "prismatic"):
            X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame()
            axis_M = (
                joint.revolute_axis()
                if joint.type_name() == "revolute"
                else joint.translation_axis()
            )
            lower, upper = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
            attrs = {
                "name": joint.name(),
                "type": "hinge" if joint.type_name() == "revolute" else "slide",
                "pos": _fmt(X_CM.translation()),
                "axis": _fmt(X_CM.rotation().matrix() @ np.asarray(axis_M, float)),
                "damping": f"{float(joint.default_damping_vector()[0]):.9g}",
            }
            if np.isfinite(lower) and np.isfinite(upper):
                attrs.update(range=_fmt([lower, upper]), limited="true")
            ET.SubElement(element, "joint", attrs)
        add_geoms(element, body)
        for child in children.get(name, []):
            add_body(element, child)

    add_body(world, hand.root_body)
    # Collision filters: every pair of bodies Drake filters entirely (parent-child, welded
    # groups, the description's pairs), except parent-child, which MuJoCo filters itself.
    from ..hands import apply_collision_filters

    apply_collision_filters(plant, sg, instance, hand.collision_filter_pairs)
    contact = ET.SubElement(root, "contact")
    parent_of = {c: j.parent_body().name() for c, j in inboard.items()}
    for a, b in filtered_body_pairs(plant, inspector, instance):
        if parent_of.get(a) != b and parent_of.get(b) != a:
            ET.SubElement(contact, "exclude", body1=a, body2=b)
    equality = ET.SubElement(root, "equality")
    for c in hand.couplings:
        ET.SubElement(
            equality,
            "joint",
            joint1=c.follower,
            joint2=c.leader,
            polycoef=_fmt([c.offset, c.multiplier, 0, 0, 0]),
        )
    actuator = ET.SubElement(root, "actuator")
    for index in plant.GetJointActuatorIndices(instance):
        joint = plant.get_joint_actuator(index).joint()
        lower, upper = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        attrs = {"name": f"{joint.name()}_servo", "joint": joint.name(), "kp": "5"}
        if np.isfinite(lower) and np.isfinite(upper):
            attrs.update(ctrlrange=_fmt([lower, upper]), ctrllimited="true")
        ET.SubElement(actuator, "position", attrs)
    ET.indent(root)
    header = (
        f"<!-- MJCF twin of {hand.model_path}, converted from Drake's plant by "
        "drake_grasp.mujoco.mjcf_twin: collision geometry only. -->\n"
    )
    return header + ET.tostring(root, encoding="unicode") + "\n"


def filtered_body_pairs(plant: Any, inspector: Any, instance: Any) -> list[tuple[str, str]]:
    """Pairs of bodies of ``instance`` (both with collision geometry) whose every geometry pair
    Drake's collision filter excludes."""
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
    geoms = {b.name(): plant.GetCollisionGeometriesForBody(b) for b in bodies}
    names = [n for n, g in geoms.items() if g]
    pairs = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if all(inspector.CollisionFiltered(ga, gb) for ga in geoms[a] for gb in geoms[b]):
                pairs.append((a, b))
    return pairs


# ------------------------------------------------------------------------------------------
# The hand's MuJoCo spec.


@dataclass(frozen=True)
class HandSource:
    """Which file MuJoCo reads for a hand: ``path`` and its ``kind`` ("mjcf", "urdf", or
    "twin" for :func:`mjcf_twin`)."""

    path: Path
    kind: str


def hand_source(hand: HandDescription, hand_model: str | os.PathLike | None = None) -> HandSource:
    """The model MuJoCo loads for ``hand``: ``hand_model`` when given (a URDF or MJCF twin),
    else the hand's own file (MJCF, URDF), else for SDFormat the converted twin."""
    if hand_model is not None:
        path = Path(hand_model).expanduser()
        if not path.is_file():
            raise HandModelError(f"MuJoCo hand model not found: {path}")
        kind = {".xml": "mjcf", ".mjcf": "mjcf", ".urdf": "urdf"}.get(path.suffix.lower())
        if kind is None:
            raise HandModelError(f"{path}: MuJoCo reads MJCF (.xml) and URDF (.urdf) files")
        return HandSource(path.resolve(), kind)
    if hand.model_format in ("mjcf", "urdf"):
        return HandSource(Path(hand.model_path).resolve(), hand.model_format)
    return HandSource(mjcf_twin(hand), "twin")


def _absolute_asset_paths(mujoco: Any, spec: Any, path: Path) -> None:
    """Mesh and texture files relative to the model become absolute: the hand's assets move
    into the scene's spec, which resolves relative paths against another directory."""
    base = path.parent
    for items, folder in ((spec.meshes, spec.meshdir), (spec.textures, spec.texturedir)):
        for item in items:
            if item.file and not Path(item.file).is_absolute():
                item.file = str((base / (folder or "") / item.file).resolve())
    spec.meshdir = ""
    spec.texturedir = ""


def load_hand_spec(mujoco: Any, hand: HandDescription, source: HandSource) -> Any:
    """MuJoCo's spec of the hand (not compiled): its file as MuJoCo reads it, static bodies
    kept (so every body Drake names exists), asset paths absolute, position servos added to a
    URDF's actuated joints, the description's collision filters as excludes."""
    try:
        spec = mujoco.MjSpec.from_file(str(source.path))
    except Exception as error:
        raise HandModelError(
            f"MuJoCo could not read the hand model {source.path}: "
            f"{str(error).strip().splitlines()[0]}"
        ) from error
    spec.compiler.fusestatic = False
    _absolute_asset_paths(mujoco, spec, source.path)
    if source.kind == "urdf":
        _add_servos(mujoco, spec, hand)
    names = {b.name for b in spec.bodies}
    for a, b in hand.collision_filter_pairs:
        if a in names and b in names:
            spec.add_exclude(bodyname1=a, bodyname2=b)
    return spec


def _add_servos(mujoco: Any, spec: Any, hand: HandDescription) -> None:
    """A ``<position>`` servo (kp set later) on every independent joint of the hand with the
    joint range as ctrlrange (a URDF has no actuators MuJoCo reads)."""
    joints = {j.name: j for j in spec.joints}
    for name, free, lower, upper in zip(
        hand.joint_names, hand.independent_joints, hand.joint_lower, hand.joint_upper, strict=True
    ):
        if not free or name not in joints:
            continue
        actuator = spec.add_actuator(
            name=f"{name}_servo", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        actuator.set_to_position(kp=5.0)
        if np.isfinite(lower) and np.isfinite(upper):
            actuator.ctrlrange = [float(lower), float(upper)]
            actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE


# ------------------------------------------------------------------------------------------
# The scene.


@dataclass
class Scene:
    """A compiled hand-and-object MuJoCo model and the indices into it.

    Attributes:
        model: the MjModel.
        source: the hand file MuJoCo read.
        hand_qpos: for each of ``hand.joint_names``, its qpos address (-1 when MuJoCo's model
            has no such joint).
        hand_dofs: the hand joints' dof addresses (same order, -1 when absent).
        root_qpos: qpos address of the hand's free joint (7: position, quaternion w x y z).
        object_qpos: qpos address of the object's free joint.
        object_body, mocap_id: body id of the object; mocap index of the arm.
        X_wrapper_root: 4x4 pose of the hand's root body in the frame the free joint moves
            (the file's placement of its top body, e.g. Menagerie's Allegro palm turned 90
            degrees).
        ctrl_of_qpos: (nu, nq_hand) the servo set points of hand joint targets (MuJoCo's
            actuator moments at the reference posture, scaled by each actuator's gain ratio).
        hand_bodies: body ids of the hand (the free wrapper's subtree).
        tip_bodies: body id per finger name.
        object_mass: the object's simulated mass (kg).
        notes: what building the scene assumed.
    """

    model: Any
    source: HandSource
    hand_qpos: np.ndarray
    hand_dofs: np.ndarray
    root_qpos: int
    object_qpos: int
    object_body: int
    mocap_id: int
    X_wrapper_root: np.ndarray
    ctrl_of_qpos: np.ndarray
    hand_bodies: frozenset[int]
    tip_bodies: dict[str, int]
    object_mass: float
    notes: tuple[str, ...] = field(default_factory=tuple)


def _set_servo_gains(
    mujoco: Any, spec: Any, kp: float | None, slide_lever: float, notes: list[str]
) -> None:
    """Check every hand actuator is a position servo and give the pure ones ``kp`` (N m/rad);
    a servo on a slide joint gets ``kp / slide_lever**2`` N/m, the fingertip stiffness of a
    revolute servo with that lever (**[ours]**: the benchmark's hands have revolute joints
    only, and 5 N/m on a gripper's jaw would squeeze with 0.05 N)."""
    bad, kept = [], []
    slides = {j.name for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_SLIDE}
    for actuator in spec.actuators:
        position_like = (
            actuator.gaintype == mujoco.mjtGain.mjGAIN_FIXED
            and actuator.biastype == mujoco.mjtBias.mjBIAS_AFFINE
            and actuator.biasprm[1] < 0
        )
        if not position_like:
            bad.append(actuator.name)
            continue
        pure = math.isclose(actuator.gainprm[0], -actuator.biasprm[1], rel_tol=1e-9)
        if kp is not None and pure:
            on_slide = actuator.trntype == mujoco.mjtTrn.mjTRN_JOINT and actuator.target in slides
            gain = float(kp) / slide_lever**2 if on_slide else float(kp)
            actuator.gainprm[0] = gain
            actuator.biasprm[1] = -gain
        elif kp is not None:
            kept.append(actuator.name)
    if bad:
        raise HandModelError(
            "the DexGraspBench protocol drives the hand with position servos; these actuators "
            f"of the hand model are not: {bad} (give a model with <position> actuators)"
        )
    if kept:
        notes.append(
            f"actuators {kept} are position servos with their own gain scaling: "
            "kept the model's gains"
        )


def _stabilize_servos(mujoco: Any, spec: Any, model: Any, notes: list[str]) -> list[str]:
    """Give armature to the servoed hand joints the time step cannot integrate stably; return
    their names. **[ours]**

    A position servo of gain kp on a joint of effective inertia I (``1 / dof_invweight0``) and
    damping b, integrated by implicitfast (the servo's spring explicit, the joint damping
    implicit) with step h, is stable only if kp h^2 < 4 I + 2 h b (the Jury condition of the
    semi-implicit Euler step). A model that gives a light link (the LEAP's 16 g fingertip, 2.5e-6
    kg m^2 about its joint) neither damping nor armature breaks it at the benchmark's 4 ms and
    kp = 5: the fingers oscillate with a growing amplitude and throw the object within 40 ms,
    before any contact force, which no physical hand does. Such joints get the armature A that
    halves the ratio (kp h^2 = (4 (I + A) + 2 h b) / 2): a stand-in for the reflected rotor
    inertia of a geared servo, which the model does not give (a Dynamixel's is ~1e-2 kg m^2, far
    more than A). Joints within the limit keep the model's dynamics untouched."""
    h = float(model.opt.timestep)
    changed = []
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        joint = int(model.actuator_trnid[a, 0])
        dof = int(model.jnt_dofadr[joint])
        kp = float(model.actuator_gainprm[a, 0])
        inertia = 1.0 / max(float(model.dof_invweight0[dof]), 1e-300)
        damping = float(model.dof_damping[dof])
        if kp <= 0 or kp * h * h < 4.0 * inertia + 2.0 * h * damping:
            continue
        armature = (2.0 * kp * h * h - 2.0 * h * damping) / 4.0 - inertia
        name = model.joint(joint).name
        element = spec.joint(name)
        element.armature = float(element.armature) + armature
        changed.append(f"{name.removeprefix(HAND_PREFIX)} ({armature:.1e})")
    if changed:
        notes.append(
            f"joints the {h * 1000:g} ms step cannot integrate stably under their servo "
            f"(kp h^2 >= 4 I + 2 h b: no damping or armature on a light link) got armature "
            f"(kg m^2): {', '.join(changed)}"
        )
    return changed


def build_scene(
    hand: HandDescription,
    pieces: tuple[np.ndarray, ...],
    params: Any,
    object_mass: float,
    hand_model: str | os.PathLike | None = None,
) -> Scene:
    """Compile the scene (module docstring) for ``hand`` and an object made of the convex
    ``pieces`` (vertex arrays in the object frame) of ``object_mass`` kg, with the contact,
    solver and actuation settings of ``params`` (:class:`~drake_grasp.mujoco.MujocoParameters`)."""
    mujoco = require_mujoco()
    notes: list[str] = []
    source = hand_source(hand, hand_model)
    child = load_hand_spec(mujoco, hand, source)
    _set_servo_gains(mujoco, child, params.hand_kp, params.slide_lever, notes)
    for geom in child.geoms:
        geom.solref[:2] = HAND_SOLREF
        geom.solimp[:3] = HAND_SOLIMP
    top = [b.name for b in child.worldbody.bodies]

    scene = mujoco.MjSpec()
    scene.option.timestep = float(params.time_step)
    scene.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if not params.gravity:
        scene.option.disableflags = int(mujoco.mjtDisableBit.mjDSBL_GRAVITY)
    scene.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    scene.option.noslip_iterations = int(params.noslip_iterations)
    scene.option.impratio = float(params.impratio)
    frame = scene.worldbody.add_frame()
    wrapper = frame.attach_body(child.worldbody, HAND_PREFIX, "")
    wrapper.add_freejoint(name="hand_freejoint")
    scene.worldbody.add_body(name="mocap_body", mocap=True)
    scene.add_equality(
        type=mujoco.mjtEq.mjEQ_WELD,
        name1="mocap_body",
        name2=f"{HAND_PREFIX}world",
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        solimp=list(WELD_SOLIMP),
        data=_weld_data(mujoco),
    )

    body = scene.worldbody.add_body(name="object")
    body.add_freejoint(name="object_freejoint")
    for k, vertices in enumerate(pieces):
        scene.add_mesh(
            name=f"object_piece_{k}",
            uservert=np.ascontiguousarray(vertices, float).ravel().tolist(),
        )
        body.add_geom(
            name=f"object_collision_{k}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"object_piece_{k}",
            density=1000.0,
        )
    for geom in scene.geoms:
        geom.friction[:2] = [float(params.friction), float(params.torsional_friction)]
        geom.condim = 4
    try:
        model = scene.compile()
    except Exception as error:
        raise HandModelError(
            f"MuJoCo could not compile the scene of {source.path}: "
            f"{str(error).strip().splitlines()[0]}"
        ) from error

    # The object's mass: uniform density over its pieces (DexGraspBench sets the density that
    # gives its fixed mass). Compiled again with that density, so that every quantity MuJoCo
    # derives from the masses (the constraints' regularization among them) agrees.
    object_body = model.body("object").id
    density = 1000.0 * float(object_mass) / float(model.body_mass[object_body])
    for geom in body.geoms:
        geom.density = density
    model = scene.compile()
    if _stabilize_servos(mujoco, scene, model, notes):
        model = scene.compile()

    def address(name: str, kind: str) -> int:
        try:
            j = model.joint(f"{HAND_PREFIX}{name}").id
        except KeyError:
            return -1
        return int(model.jnt_qposadr[j] if kind == "q" else model.jnt_dofadr[j])

    hand_qpos = np.array([address(n, "q") for n in hand.joint_names], int)
    hand_dofs = np.array([address(n, "v") for n in hand.joint_names], int)
    if np.any(hand_qpos < 0):
        missing = [n for n, a in zip(hand.joint_names, hand_qpos, strict=True) if a < 0]
        raise HandModelError(
            f"the MuJoCo model {source.path} has no joints {missing} of the "
            "hand Drake parsed: a twin must keep the joint names"
        )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    wrapper_id = model.body(f"{HAND_PREFIX}world").id
    root_name = f"{HAND_PREFIX}{hand.root_body}"
    try:
        root_id = model.body(root_name).id
    except KeyError as error:
        raise HandModelError(
            f"the MuJoCo model {source.path} has no body {hand.root_body!r}, "
            "the hand's root in Drake"
        ) from error
    if hand.root_body not in top:
        raise HandModelError(
            f"{source.path}: the hand's root body {hand.root_body!r} is not a "
            "top-level body in MuJoCo's reading of the file"
        )
    X_wrapper_root = _pose(data, root_id) @ np.linalg.inv(_pose(data, wrapper_id))
    tips = {}
    for finger in hand.fingers:
        try:
            tips[finger.name] = model.body(f"{HAND_PREFIX}{finger.tip_body}").id
        except KeyError as error:
            raise HandModelError(
                f"the MuJoCo model {source.path} has no body "
                f"{finger.tip_body!r} (the {finger.name}'s tip)"
            ) from error
    hand_bodies = frozenset(b for b in range(model.nbody) if _is_descendant(model, b, wrapper_id))
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(
        moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
    )
    gain = model.actuator_gainprm[:, 0]
    scale = np.where(gain > 0, -model.actuator_biasprm[:, 1] / np.where(gain > 0, gain, 1), 1.0)
    ctrl_of_qpos = scale[:, None] * moment[:, hand_dofs]
    return Scene(
        model=model,
        source=source,
        hand_qpos=hand_qpos,
        hand_dofs=hand_dofs,
        root_qpos=int(model.jnt_qposadr[model.joint("hand_freejoint").id]),
        object_qpos=int(model.jnt_qposadr[model.joint("object_freejoint").id]),
        object_body=object_body,
        mocap_id=int(model.body_mocapid[model.body("mocap_body").id]),
        X_wrapper_root=X_wrapper_root,
        ctrl_of_qpos=ctrl_of_qpos,
        hand_bodies=hand_bodies,
        tip_bodies=tips,
        object_mass=float(object_mass),
        notes=tuple(notes),
    )


def _weld_data(mujoco: Any) -> list[float]:
    """DexGraspBench's weld data: anchor 0, relative pose all zeros (MuJoCo then takes the
    bodies' relative pose at the reference posture: the hand's root on the mocap body),
    torque scale 1; padded to this MuJoCo's length."""
    data = [0.0] * 10 + [1.0]
    return data + [0.0] * (int(mujoco.mjNEQDATA) - len(data))


def _is_descendant(model: Any, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = int(model.body_parentid[body])
    return False


def _pose(data: Any, body: int) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = data.xmat[body].reshape(3, 3)
    X[:3, 3] = data.xpos[body]
    return X


def pose7(X: np.ndarray) -> np.ndarray:
    """A 4x4 pose as MuJoCo's 7 numbers: position, then quaternion w, x, y, z."""
    return np.concatenate([np.asarray(X, float)[:3, 3], _quat(np.asarray(X, float)[:3, :3])])


def matrix(pose: np.ndarray) -> np.ndarray:
    """MuJoCo's 7 numbers (position, quaternion w x y z) as a 4x4 pose."""
    w, x, y, z = np.asarray(pose[3:7], float) / np.linalg.norm(pose[3:7])
    X = np.eye(4)
    X[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    X[:3, 3] = pose[:3]
    return X


def set_hand(scene: Scene, data: Any, joints: np.ndarray, X_W_root: np.ndarray) -> None:
    """Put the hand's joints (``hand.joint_names`` order) and its root body at ``X_W_root``
    (the free joint and the mocap body both)."""
    X_W_wrapper = np.asarray(X_W_root, float) @ np.linalg.inv(scene.X_wrapper_root)
    p = pose7(X_W_wrapper)
    data.qpos[scene.root_qpos : scene.root_qpos + 7] = p
    data.qpos[scene.hand_qpos] = np.asarray(joints, float)
    data.mocap_pos[scene.mocap_id] = p[:3]
    data.mocap_quat[scene.mocap_id] = p[3:]


def tip_positions(scene: Scene, data: Any, hand: HandDescription) -> dict[str, np.ndarray]:
    """Each finger's contact-sphere centre in the world (after a kinematics pass)."""
    out = {}
    for finger in hand.fingers:
        b = scene.tip_bodies[finger.name]
        out[finger.name] = data.xpos[b] + data.xmat[b].reshape(3, 3) @ finger.sphere_center
    return out


__all__ = [
    "HandSource",
    "MissingDependencyError",
    "Scene",
    "build_scene",
    "hand_source",
    "load_hand_spec",
    "mjcf_twin",
    "require_mujoco",
    "set_hand",
    "tip_positions",
    "twin_text",
]
