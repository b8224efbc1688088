"""Hands: any SDFormat, URDF or MuJoCo MJCF hand model turned into a hand description.

:func:`load_hand` parses a hand model with Drake and derives, from the model's kinematics and
collision geometry alone (no contact-point files, no naming conventions), what the planner needs:

* the **finger chains**: the paths from the palm to every collision-bearing leaf body that moves
  relative to the palm. The **palm** is the deepest body common to all of them;
* each **fingertip**: the contact sphere (centre and radius, in the tip body's frame) from the
  tip body's most distal collision geometry (a sphere as is; a capsule's distal cap; for a box,
  cylinder or mesh the largest sphere that fits its distal end), and the **pad normal**: the
  direction in which the fingertip moves when its last joint flexes (flexion is the side of the
  joint's range that is larger);
* the **thumb**: the chain whose pad can be made to face the pads of the most other fingers
  (sampled forward kinematics); ties (a two-finger hand) are broken by a name containing
  "thumb" or "th", then by the chain whose base is nearest the palm's origin (the wrist);
* the **palm normal** (the side the fingers curl towards), the **forward axis** (wrist to
  fingers), the **approach axis** (= the palm normal: the hand moves along it, in its palm frame,
  to reach an object) and the palm frame (origin on the grasping face of the palm geometry);
* the :class:`~drake_grasp.parameters.HandParameters` of the contact pipeline by sampling
  forward kinematics over the joint ranges (see :func:`derive_parameters`);
* **self-collision filters** Drake does not add (it filters only a body and its parent): pairs
  that are closer than ``filter_margin`` in the rest posture and are the palm and a finger body,
  or two bodies of one chain. Touching pairs of different fingers are not filtered but reported.

Floating base: the hand's root body is made a free body with an explicit
``QuaternionFloatingJoint`` named :data:`FLOATING_BASE_JOINT` (7 positions: unit quaternion
w, x, y, z then position x, y, z of the root in the world), the first positions of the hand's
model instance; a weld of the root to the world (URDF ``world`` link, MJCF body without a joint)
is removed. A root that already has a joint to the world (e.g. an MJCF ``<freejoint>``) keeps it.

An optional override (a dictionary, or a TOML file ``<model stem>.hand.toml`` next to the model)
fixes what the automatic analysis gets wrong; ``python -m drake_grasp.hand MODEL`` prints the
automatic answer in that format. The expensive part (forward-kinematics sampling and the
rest-posture distance queries) is cached on disk under ``$DRAKE_GRASP_CACHE`` (default
``~/.cache/drake_grasp``) keyed by the model file's content, the override and this module's
algorithm version, and in memory.

The parameter derivations are this project's own **[ours]**; METHOD A1 only says they are to be
derived from the model.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import logging
import math
import os
import pickle
import re
import sys
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import HandModelError
from .parameters import FINGER_NAMES, HandParameters

logger = logging.getLogger(__name__)

#: Name of the floating joint added between the world and the hand's root body.
FLOATING_BASE_JOINT = "drake_grasp_floating_base"
#: Bump when the derivation changes: invalidates cached descriptions.
ALGORITHM_VERSION = 3
#: Forward-kinematics samples per finger.
DEFAULT_SAMPLES = 1200
#: Bodies closer than this at rest (palm-finger or same-chain pairs) get a collision filter (m).
DEFAULT_FILTER_MARGIN = 0.003
#: Two pads "face each other" when each normal is within this angle of the line to the other.
FACING_ANGLE_DEG = 45.0
#: For the aperture, each pad may be at most this far from facing the other contact.
APERTURE_FACING_LIMIT_DEG = 95.0

_SUFFIX_FORMAT = {".sdf": "sdf", ".urdf": "urdf", ".xml": "mjcf", ".mjcf": "mjcf"}
_CONVERTIBLE_MESHES = (".stl", ".ply")
_DRAKE_MESHES = (".obj", ".gltf", ".glb", ".vtk")
_OVERRIDE_KEYS = {"palm", "thumb", "fingers", "ignore_bodies", "names", "palm_normal",
                  "forward_axis", "tips"}


def cache_dir() -> Path:
    """The drake_grasp cache directory: ``$DRAKE_GRASP_CACHE`` or ``~/.cache/drake_grasp``."""
    return Path(os.environ.get("DRAKE_GRASP_CACHE", Path.home() / ".cache" / "drake_grasp"))


# ----------------------------------------------------------------------------------------------
# The description
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Finger:
    """One finger chain of a hand (the thumb included).

    Attributes:
        name: "thumb", "index", "middle", "ring", "little" (non-thumb fingers ordered across the
            palm from the thumb side), or "finger_<k>" beyond four fingers, or an override's name.
        tip_body: the body carrying the fingertip contact sphere.
        chain_bodies: bodies from the palm (excluded) to ``tip_body`` (included).
        joint_names: the movable joints of the chain, palm to tip.
        sphere_center: centre of the fingertip contact sphere in the tip body frame (3,), m.
        radius: radius of that sphere, m.
        pad_normal: unit outward normal of the finger pad in the tip body frame (3,).
        contact_point: nominal pad contact point, ``sphere_center + radius * pad_normal``.
        is_thumb: whether this is the thumb.
        base_position: the chain's first movable joint in the palm body frame, rest posture.
        tip_geometry: the kind of collision shape the sphere came from ("sphere", "capsule",
            "box", "cylinder", "mesh", ..., or "override").
    """

    name: str
    tip_body: str
    chain_bodies: tuple[str, ...]
    joint_names: tuple[str, ...]
    sphere_center: np.ndarray
    radius: float
    pad_normal: np.ndarray
    contact_point: np.ndarray
    is_thumb: bool
    base_position: np.ndarray
    tip_geometry: str


@dataclass(frozen=True)
class FingerWorkspace:
    """Forward-kinematics samples of one finger, in the palm body frame: fingertip sphere
    centres (N, 3), pad normals (N, 3) and pad contact points (N, 3)."""

    centers: np.ndarray
    normals: np.ndarray
    points: np.ndarray


@dataclass(frozen=True)
class HandDescription:
    """Everything the planner knows about a hand, derived from its model file.

    Vectors are numpy arrays in the palm body frame unless said otherwise; joint arrays follow
    ``joint_names`` (the hand's movable joints other than the floating base, in Drake's position
    order).

    Attributes:
        model_path: the model file given to :func:`load_hand`.
        parse_path: the file Drake parses (a patched copy in the cache when the model needed it:
            MJCF zero masses, STL meshes converted to OBJ).
        model_format: "sdf", "urdf" or "mjcf".
        model_name: the Drake model instance name.
        floating_base_joint: name of the joint between the world and the root body.
        root_body: the hand's root body (the palm, or a forearm above it).
        fingers: thumb first, then the other fingers across the palm from the thumb side.
        palm_body: the body the fingers branch from.
        palm_center: centre of the palm's grasping face.
        palm_normal: unit normal of the palm's grasping face (the side the fingers curl to).
        approach_axis: the direction the hand moves along to reach an object (= palm_normal).
        forward_axis: unit vector from the wrist towards the extended fingers, normal to
            palm_normal.
        X_palm_frame: 4x4 pose of the palm frame H in the palm body: origin palm_center,
            z = approach axis, x = forward axis, y = z x x.
        joint_names, joint_lower, joint_upper, effort_limits, damping: the movable joints.
        rest_posture: zero clipped into the joint limits (the model's reference posture, in which
            the collision filters are computed).
        relaxed_posture: middle of every joint range (a good inverse-kinematics seed).
        collision_filter_pairs: body-name pairs this module filters (besides Drake's own).
        touching_at_rest: body-name pairs of different fingers closer than the margin at rest
            (not filtered; a minimum-distance constraint is infeasible at rest while they are).
        parameters: the contact pipeline's hand parameters, all fingers.
        workspaces: forward-kinematics samples per finger name.
        apertures: thumb-to-finger maximum aperture per finger name (m).
        detection: how each item was found ("auto", "override", "name", ...).
        notes: what loading patched, assumed or found ambiguous.
        cache_key: key of the cached analysis.
    """

    model_path: Path
    parse_path: Path
    model_format: str
    model_name: str
    floating_base_joint: str
    root_body: str
    fingers: tuple[Finger, ...]
    palm_body: str
    palm_center: np.ndarray
    palm_normal: np.ndarray
    approach_axis: np.ndarray
    forward_axis: np.ndarray
    X_palm_frame: np.ndarray
    joint_names: tuple[str, ...]
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    effort_limits: np.ndarray
    damping: np.ndarray
    rest_posture: np.ndarray
    relaxed_posture: np.ndarray
    collision_filter_pairs: tuple[tuple[str, str], ...]
    touching_at_rest: tuple[tuple[str, str], ...]
    parameters: HandParameters
    workspaces: dict[str, FingerWorkspace] = field(repr=False)
    apertures: dict[str, float] = field(default_factory=dict)
    detection: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    cache_key: str = ""

    @property
    def num_fingers(self) -> int:
        return len(self.fingers)

    @property
    def thumb(self) -> Finger:
        return self.fingers[0]

    @property
    def finger_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fingers)

    def finger(self, name: str) -> Finger:
        """The finger called ``name`` (KeyError if there is none)."""
        for finger in self.fingers:
            if finger.name == name:
                return finger
        raise KeyError(f"hand has no finger {name!r}; it has {list(self.finger_names)}")

    def select_fingers(self, num_fingers: int) -> tuple[Finger, ...]:
        """The fingers used for an n-finger grasp: the thumb and the first n-1 others (index,
        middle, ...). Raises HandModelError if the hand has fewer fingers."""
        if not isinstance(num_fingers, int) or num_fingers < 2:
            raise HandModelError(f"a grasp needs at least 2 fingers, got {num_fingers!r}")
        if num_fingers > self.num_fingers:
            raise HandModelError(
                f"{self.model_path.name} has {self.num_fingers} fingers "
                f"({', '.join(self.finger_names)}), fewer than the {num_fingers} asked for: use "
                f"a hand with at least {num_fingers} fingers (models/sdf/ has hands for 2..5) "
                f"or ask for at most {self.num_fingers}."
            )
        return self.fingers[:num_fingers]

    def parameters_for(self, num_fingers: int) -> HandParameters:
        """The HandParameters of the thumb plus the first ``num_fingers - 1`` fingers."""
        fingers = self.select_fingers(num_fingers)
        params, _ = derive_parameters(fingers, self.workspaces, self.palm_center,
                                      self.palm_normal, self.forward_axis)
        return params

    def summary(self) -> str:
        """A human-readable multi-line summary of the description."""
        p = self.parameters
        lines = [
            f"hand {self.model_name} ({self.model_path}): {self.num_fingers} fingers, "
            f"{len(self.joint_names)} joints, palm body {self.palm_body!r}",
            f"  palm normal {np.round(self.palm_normal, 3).tolist()}, forward "
            f"{np.round(self.forward_axis, 3).tolist()}, palm centre "
            f"{np.round(self.palm_center, 4).tolist()} (palm body frame)",
        ]
        for f in self.fingers:
            aperture = self.apertures.get(f.name)
            extra = f", aperture {aperture * 1000:.1f} mm" if aperture else ""
            lines.append(
                f"  {f.name:7s} tip {f.tip_body!r}: r = {f.radius * 1000:.1f} mm at "
                f"{np.round(f.sphere_center, 4).tolist()}, pad "
                f"{np.round(f.pad_normal, 3).tolist()} ({f.tip_geometry}), "
                f"{len(f.joint_names)} joints{extra}"
            )
        lines.append(
            f"  parameters: r_f {p.fingertip_radius * 1000:.1f} mm, max aperture "
            f"{p.max_aperture * 1000:.1f} mm, spacing {p.min_spacing * 1000:.1f}.."
            f"{p.max_spacing * 1000:.1f} mm, palm clearance {p.palm_clearance * 1000:.1f} mm, "
            f"phi_F {p.finger_angle_deg:.1f} deg"
        )
        lines.append(f"  collision filters added: {len(self.collision_filter_pairs)}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def overrides_toml(self) -> str:
        """The automatic answer written as an override file (``<model>.hand.toml``)."""
        lines = ["# drake_grasp hand override: the automatic answer; edit what is wrong.",
                 f'palm = "{self.palm_body}"', f'thumb = "{self.thumb.tip_body}"',
                 "fingers = [" + ", ".join(f'"{f.tip_body}"' for f in self.fingers[1:]) + "]",
                 f"palm_normal = {_toml_vector(self.palm_normal)}",
                 f"forward_axis = {_toml_vector(self.forward_axis)}", "", "[names]"]
        lines += [f'{f.tip_body} = "{f.name}"' for f in self.fingers]
        for f in self.fingers:
            lines += ["", f"[tips.{f.tip_body}]", f"center = {_toml_vector(f.sphere_center)}",
                      f"radius = {f.radius:.6g}", f"normal = {_toml_vector(f.pad_normal)}"]
        return "\n".join(lines) + "\n"


def _toml_vector(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"


# ----------------------------------------------------------------------------------------------
# Preparing the model file: MJCF zero masses, meshes Drake cannot read
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PreparedModel:
    """The file to parse (the model itself or a patched copy) and what patching did."""

    path: Path
    model_format: str
    notes: tuple[str, ...]


def model_format(path: Path) -> str:
    """"sdf", "urdf" or "mjcf" from the file suffix (HandModelError otherwise)."""
    fmt = _SUFFIX_FORMAT.get(path.suffix.lower())
    if fmt is None:
        raise HandModelError(
            f"{path}: unknown hand model format {path.suffix!r}; give an SDFormat (.sdf), URDF "
            "(.urdf) or MuJoCo MJCF (.xml) file"
        )
    return fmt


def prepare_model(path: str | os.PathLike) -> PreparedModel:
    """Check a hand model file and patch what would make Drake fail: an MJCF ``<inertial>`` with
    zero mass (Drake aborts the process on it) gets 1e-4 kg, a massless MJCF body gets an
    inertial, and STL/PLY meshes (Drake reads OBJ, glTF and VTK) are converted to OBJ. A patched
    copy is written to the cache with absolute mesh paths; an unpatched model is used as is."""
    path = Path(path).expanduser()
    if not path.exists():
        raise HandModelError(f"hand model not found: {path} (resolved against {Path.cwd()})")
    if not path.is_file():
        raise HandModelError(f"{path} is not a file; give the hand's .sdf, .urdf or .xml file")
    fmt = model_format(path)
    data = path.read_bytes()
    root = _parse_xml(data, path)
    expected = {"sdf": "sdf", "urdf": "robot", "mjcf": "mujoco"}[fmt]
    if root.tag != expected:
        raise HandModelError(
            f"{path} is a .{path.suffix.lstrip('.')} file but its root element is "
            f"<{root.tag}>, not <{expected}>: it is not a {fmt.upper()} model"
        )
    notes: list[str] = []
    changed = _patch_meshes(root, path, fmt, notes)
    if fmt == "mjcf":
        changed |= _patch_mjcf_masses(root, notes)
    if not changed:
        return PreparedModel(path.resolve(), fmt, ())
    digest = hashlib.sha1(data).hexdigest()[:16]
    out_dir = cache_dir() / "models" / digest
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / path.name
    ET.ElementTree(root).write(out, encoding="utf-8", xml_declaration=True)
    return PreparedModel(out, fmt, tuple(notes))


def _parse_xml(data: bytes, path: Path) -> ET.Element:
    """The XML tree of a model; a ``drake:`` prefix without its namespace declaration (which
    Drake's parser tolerates) is declared before parsing."""
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        if b"drake:" in data and b"xmlns:drake" not in data:
            text = data.decode("utf-8", errors="replace")
            match = re.search(r"<(sdf|robot|mujoco)(\s|>)", text)
            if match:
                start = match.start() + 1 + len(match.group(1))
                fixed = text[:start] + ' xmlns:drake="http://drake.mit.edu"' + text[start:]
                try:
                    return ET.fromstring(fixed.encode("utf-8"))
                except ET.ParseError:
                    pass
        raise HandModelError(
            f"cannot read {path}: it is not well-formed XML ({exc}); check the file"
        ) from exc


def _mesh_elements(root: ET.Element, fmt: str) -> list[tuple[ET.Element, str | None]]:
    """(element, attribute) pairs holding mesh file names; attribute None means element text."""
    if fmt == "mjcf":
        return [(e, "file") for e in root.iter("mesh") if e.get("file")]
    if fmt == "urdf":
        return [(e, "filename") for e in root.iter("mesh") if e.get("filename")]
    return [(uri, None) for mesh in root.iter("mesh") for uri in mesh.findall("uri")]


def _patch_meshes(root: ET.Element, path: Path, fmt: str, notes: list[str]) -> bool:
    base = path.resolve().parent
    if fmt == "mjcf":
        compiler = root.find("compiler")
        meshdir = ""
        if compiler is not None:
            meshdir = compiler.get("meshdir") or compiler.get("assetdir") or ""
        base = base / meshdir
    entries = _mesh_elements(root, fmt)
    needs_copy = False
    resolved: list[tuple[ET.Element, str | None, Path | None]] = []
    for element, attr in entries:
        name = (element.get(attr) if attr else element.text or "").strip()
        if name.startswith("package://") or name.startswith("model://"):
            if Path(name).suffix.lower() in _CONVERTIBLE_MESHES:
                raise HandModelError(
                    f"{path}: mesh {name} is {Path(name).suffix} which Drake cannot read and "
                    "drake_grasp cannot resolve package:// URIs to convert it: convert it to "
                    "OBJ (e.g. python -c \"import trimesh; trimesh.load('x.stl').export('x.obj')\")"
                    " and point the model at the .obj"
                )
            resolved.append((element, attr, None))
            continue
        if name.startswith("file://"):
            name = name[len("file://"):]
        mesh_path = Path(name) if Path(name).is_absolute() else base / name
        resolved.append((element, attr, mesh_path))
        suffix = mesh_path.suffix.lower()
        if suffix in _CONVERTIBLE_MESHES:
            needs_copy = True
        elif suffix not in _DRAKE_MESHES:
            raise HandModelError(
                f"{path}: mesh {name} has format {suffix!r}, which Drake cannot read (it reads "
                ".obj, .gltf/.glb and .vtk): convert it to OBJ, e.g. with Blender or "
                "trimesh (trimesh.load(file).export('mesh.obj')), and refer to the .obj"
            )
    if not needs_copy:
        return False
    # The patched copy lives in the cache: every relative mesh path becomes absolute.
    converted = 0
    for element, attr, mesh_path in resolved:
        if mesh_path is None:
            continue
        if mesh_path.suffix.lower() in _CONVERTIBLE_MESHES:
            mesh_path = _convert_mesh(mesh_path, path)
            converted += 1
        if attr:
            element.set(attr, str(mesh_path))
        else:
            element.text = str(mesh_path)
    if fmt == "mjcf":
        compiler = root.find("compiler")
        if compiler is not None:
            compiler.attrib.pop("meshdir", None)
            compiler.attrib.pop("assetdir", None)
    notes.append(f"converted {converted} STL/PLY mesh(es) to OBJ (Drake reads only OBJ, glTF and "
                 "VTK meshes)")
    return True


def _convert_mesh(mesh_path: Path, model: Path) -> Path:
    if not mesh_path.exists():
        raise HandModelError(f"{model}: mesh file not found: {mesh_path}")
    digest = hashlib.sha1(mesh_path.read_bytes()).hexdigest()[:16]
    out = cache_dir() / "meshes" / f"{mesh_path.stem}_{digest}.obj"
    if out.exists():
        return out
    import trimesh

    try:
        mesh = trimesh.load(str(mesh_path), force="mesh", process=False)
        if len(mesh.faces) == 0:
            raise ValueError("no faces")
    except Exception as exc:
        raise HandModelError(
            f"{model}: could not convert mesh {mesh_path} to OBJ ({exc}); convert it yourself "
            "(e.g. in Blender or MeshLab) and refer to the .obj"
        ) from exc
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".{os.getpid()}.tmp.obj")
    mesh.export(str(tmp))
    tmp.replace(out)
    return out


def _patch_mjcf_masses(root: ET.Element, notes: list[str]) -> bool:
    changed = False
    worldbody = root.find("worldbody")
    if worldbody is None:
        return False
    for body in worldbody.iter("body"):
        name = body.get("name", "<unnamed>")
        inertial = body.find("inertial")
        if inertial is not None:
            try:
                mass = float(inertial.get("mass", "0"))
            except ValueError:
                mass = 0.0
            if mass <= 0.0:
                inertial.set("mass", "0.0001")
                for key in ("diaginertia", "fullinertia"):
                    inertial.attrib.pop(key, None)
                inertial.set("diaginertia", "1e-09 1e-09 1e-09")
                notes.append(f"MJCF body {name!r} has a zero-mass inertial (Drake would abort): "
                             "patched to 0.1 g")
                changed = True
            continue
        geoms = body.findall("geom")
        massless = not geoms or all((g.get("mass") is not None and float(g.get("mass")) <= 0)
                                    or (g.get("density") is not None
                                    and float(g.get("density")) <= 0) for g in geoms)
        if massless and body.find("joint") is not None:
            ET.SubElement(body, "inertial", {"pos": "0 0 0", "mass": "0.0001",
                                             "diaginertia": "1e-09 1e-09 1e-09"})
            notes.append(f"MJCF body {name!r} has no mass: gave it 0.1 g")
            changed = True
    return changed


# ----------------------------------------------------------------------------------------------
# Parsing into a plant (shared with drake_grasp.plant)
# ----------------------------------------------------------------------------------------------

def add_hand_to_plant(plant: Any, parse_path: Path, *, model_name: str | None = None) -> Any:
    """Parse a (prepared) hand model into ``plant`` (not finalized) and make its root body
    free with a :data:`FLOATING_BASE_JOINT` quaternion floating joint. Returns the model
    instance. Raises HandModelError when Drake cannot parse the file."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.tree import QuaternionFloatingJoint

    parser = Parser(plant)
    if model_name:
        parser.SetAutoRenaming(True)
    try:
        instances = parser.AddModels(str(parse_path))
    except Exception as exc:  # Drake raises RuntimeError/ValueError with its message
        message = str(exc).strip().splitlines()
        raise HandModelError(
            f"Drake could not parse the hand model {parse_path}: "
            f"{' '.join(message)[:800]}"
        ) from exc
    if not instances:
        raise HandModelError(f"{parse_path} defines no model")
    if len(instances) > 1:
        raise HandModelError(
            f"{parse_path} defines {len(instances)} models; a hand file must hold one model"
        )
    instance = instances[0]
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
    if not bodies:
        raise HandModelError(f"{parse_path}: the model has no links")
    world = plant.world_body()
    has_parent = set()
    for joint_index in plant.GetJointIndices(instance):
        joint = plant.get_joint(joint_index)
        has_parent.add(joint.child_body().index())
    for joint_index in list(plant.GetJointIndices(instance)):
        joint = plant.get_joint(joint_index)
        if joint.parent_body().index() == world.index() and joint.num_positions() == 0:
            plant.RemoveJoint(joint)
            has_parent.discard(joint.child_body().index())
    roots = [b for b in bodies if b.index() not in has_parent]
    if len(roots) > 1:
        names = ", ".join(b.name() for b in roots)
        raise HandModelError(
            f"{parse_path}: the model falls apart into {len(roots)} unconnected parts (root "
            f"links {names}); a hand must be one kinematic tree"
        )
    if roots:
        root = roots[0]
        plant.AddJoint(QuaternionFloatingJoint(FLOATING_BASE_JOINT, world.body_frame(),
                                               root.body_frame()))
    return instance


@dataclass
class _Parsed:
    plant: Any
    scene_graph: Any
    diagram: Any
    context: Any
    plant_context: Any
    instance: Any


def _parse_for_analysis(parse_path: Path) -> _Parsed:
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    instance = add_hand_to_plant(plant, parse_path)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return _Parsed(plant, scene_graph, diagram, context,
                   plant.GetMyMutableContextFromRoot(context), instance)


def apply_collision_filters(plant: Any, scene_graph: Any, instance: Any,
                            pairs: tuple[tuple[str, str], ...]) -> None:
    """Exclude collisions between the bodies of each pair (names in ``instance``)."""
    from pydrake.geometry import CollisionFilterDeclaration

    manager = scene_graph.collision_filter_manager()
    for a, b in pairs:
        set_a = plant.CollectRegisteredGeometries([plant.GetBodyByName(a, instance)])
        set_b = plant.CollectRegisteredGeometries([plant.GetBodyByName(b, instance)])
        manager.Apply(CollisionFilterDeclaration().ExcludeBetween(set_a, set_b))


# ----------------------------------------------------------------------------------------------
# The analysis
# ----------------------------------------------------------------------------------------------

@dataclass
class _Tree:
    parent: dict[str, str]                # body -> parent body (hand bodies only)
    joint: dict[str, Any]                 # body -> its inboard joint
    children: dict[str, list[str]]
    has_collision: dict[str, bool]
    root: str


def _build_tree(parsed: _Parsed) -> _Tree:
    plant, instance = parsed.plant, parsed.instance
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
    names = {b.index(): b.name() for b in bodies}
    parent: dict[str, str] = {}
    joint: dict[str, Any] = {}
    children: dict[str, list[str]] = {b.name(): [] for b in bodies}
    for joint_index in plant.GetJointIndices(instance):
        j = plant.get_joint(joint_index)
        child, par = j.child_body().index(), j.parent_body().index()
        if child in names and par in names:
            parent[names[child]] = names[par]
            children[names[par]].append(names[child])
        joint[names[child]] = j
    roots = [b.name() for b in bodies if b.name() not in parent]
    has_collision = {b.name(): bool(plant.GetCollisionGeometriesForBody(b)) for b in bodies}
    return _Tree(parent, joint, children, has_collision, roots[0])


def _path_to_root(tree: _Tree, body: str) -> list[str]:
    path = [body]
    while path[-1] in tree.parent:
        path.append(tree.parent[path[-1]])
    return path[::-1]


def _movable(tree: _Tree, body: str) -> bool:
    j = tree.joint.get(body)
    return j is not None and j.num_positions() > 0 and j.name() != FLOATING_BASE_JOINT \
        and body in tree.parent


def _find_chains(tree: _Tree, ignore: set[str], model: Path
                 ) -> tuple[str, dict[str, list[str]]]:
    """The palm and the chains (tip body -> bodies palm-excluded to tip)."""

    def descendants_with_collision(body: str) -> bool:
        return any(tree.has_collision[c] or descendants_with_collision(c)
                   for c in tree.children[body] if c not in ignore)

    leaves = [b for b, has in tree.has_collision.items()
              if has and b not in ignore and not descendants_with_collision(b)]
    leaves = [b for b in leaves if any(_movable(tree, x) for x in _path_to_root(tree, b))]
    palm = tree.root
    for _ in range(10):
        if len(leaves) < 2:
            break
        paths = [_path_to_root(tree, b) for b in leaves]
        common = 0
        while all(len(p) > common and p[common] == paths[0][common] for p in paths):
            common += 1
        palm = paths[0][common - 1]
        kept = [b for b, p in zip(leaves, paths, strict=True)
                if any(_movable(tree, x) for x in p[common:])]
        if kept == leaves:
            break
        leaves = kept
    if len(leaves) < 2:
        found = f"found {len(leaves)} ({', '.join(leaves)})" if leaves else "found none"
        raise HandModelError(
            f"{model}: no recognisable finger chains: a hand needs at least two chains of "
            "movable joints from a palm to a link with collision geometry, "
            f"{found}. Check that the fingertip links have <collision> elements and revolute or "
            "prismatic joints (or name the fingertip links in an override: fingers = [...])"
        )
    chains = {}
    for leaf in leaves:
        path = _path_to_root(tree, leaf)
        chains[leaf] = path[path.index(palm) + 1:]
    return palm, chains


def _shape_points(shape: Any, X_BG: Any) -> tuple[str, np.ndarray]:
    """A shape's kind and points on it (body frame) for extremity and size computations."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere

    kind = type(shape).__name__.lower()
    if isinstance(shape, Sphere):
        r = shape.radius()
        local = _sphere_dirs() * r
    elif isinstance(shape, Capsule):
        r, h = shape.radius(), shape.length()
        d = _sphere_dirs() * r
        offset = np.array([0.0, 0.0, h / 2])
        local = np.vstack([d + offset, d - offset])
    elif isinstance(shape, Ellipsoid):
        local = _sphere_dirs() * [shape.a(), shape.b(), shape.c()]
    elif isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        grid = np.linspace(-1, 1, 5)
        g = np.array(np.meshgrid(grid, grid, grid)).reshape(3, -1).T
        local = g[np.any(np.abs(g) == 1, axis=1)] * half
    elif isinstance(shape, Cylinder):
        r, h = shape.radius(), shape.length()
        t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t)], axis=1)
        offset = np.array([0.0, 0.0, h / 2])
        local = np.vstack([ring + offset, ring - offset])
    elif isinstance(shape, (Mesh, Convex)):
        local = _mesh_vertices(shape)
    else:
        return kind, np.zeros((0, 3))
    R, p = X_BG.rotation().matrix(), X_BG.translation()
    return kind, local @ R.T + p


def _sphere_dirs() -> np.ndarray:
    n = 200
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


def _mesh_vertices(shape: Any) -> np.ndarray:
    try:
        hull = shape.GetConvexHull()  # in the shape's frame, scale applied
        return np.array([hull.vertex(i) for i in range(hull.num_vertices())], dtype=float)
    except Exception as exc:
        logger.warning("could not read the vertices of a mesh shape: %s", exc)
        return np.zeros((0, 3))


def _fingertip_sphere(parsed: _Parsed, tip: str, joint_body: str, tree: _Tree
                      ) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, str]:
    """Sphere centre, radius, last-joint axis point and axis, and shape kind, in the tip frame."""
    from pydrake.geometry import Capsule, Sphere

    plant, ctx = parsed.plant, parsed.plant_context
    inspector = parsed.scene_graph.model_inspector()
    instance = parsed.instance
    tip_body = plant.GetBodyByName(tip, instance)
    joint = tree.joint[joint_body]
    X_TJ = plant.CalcRelativeTransform(ctx, tip_body.body_frame(), joint.frame_on_child())
    o = X_TJ.translation()
    axis = _joint_axis(joint)
    axis_T = X_TJ.rotation().matrix() @ axis if axis is not None else None
    geoms = []
    for gid in plant.GetCollisionGeometriesForBody(tip_body):
        shape = inspector.GetShape(gid)
        X_BG = inspector.GetPoseInFrame(gid)
        kind, pts = _shape_points(shape, X_BG)
        if len(pts):
            geoms.append((gid, shape, X_BG, kind, pts))
    if not geoms:
        raise HandModelError(f"fingertip link {tip!r} has no usable collision geometry")
    all_pts = np.vstack([g[4] for g in geoms])
    u = all_pts.mean(axis=0) - o
    if axis_T is not None:
        u = u - np.dot(u, axis_T) * axis_T
    if np.linalg.norm(u) < 1e-6:
        X_TP = plant.CalcRelativeTransform(ctx, tip_body.body_frame(),
                                           tree.joint[joint_body].frame_on_parent())
        u = o - X_TP.translation() if np.linalg.norm(o - X_TP.translation()) > 1e-6 else \
            np.array([0.0, 0.0, 1.0])
    u = u / np.linalg.norm(u)
    reach = [float(((g[4] - o) @ u).max()) for g in geoms]
    best = int(np.argmax(reach))
    # Prefer a sphere or capsule whose extremity is within 1 mm of the most distal one.
    for i in np.argsort(reach)[::-1]:
        if reach[best] - reach[i] <= 1e-3 and isinstance(geoms[i][1], (Sphere, Capsule)):
            best = int(i)
            break
    _, shape, X_BG, kind, pts = geoms[best]
    if isinstance(shape, Sphere):
        center, radius = X_BG.translation(), shape.radius()
    elif isinstance(shape, Capsule):
        ends = [X_BG.multiply(np.array([0.0, 0.0, s * shape.length() / 2])) for s in (1, -1)]
        center = max(ends, key=lambda e: float(np.dot(e - o, u)))
        radius = shape.radius()
    else:
        # The largest sphere in the distal end: half the smallest lateral width.
        e1 = np.cross(u, [1.0, 0, 0] if abs(u[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        rel = pts - o
        widths = [np.ptp(rel @ e1), np.ptp(rel @ e2)]
        radius = 0.5 * float(min(widths))
        lateral = (0.5 * ((rel @ e1).max() + (rel @ e1).min()) * e1
                   + 0.5 * ((rel @ e2).max() + (rel @ e2).min()) * e2)
        center = o + lateral + (reach[best] - radius) * u
    return np.asarray(center, float), float(radius), o, axis_T, kind


def _joint_axis(joint: Any) -> np.ndarray | None:
    for getter in ("revolute_axis", "translation_axis"):
        if hasattr(joint, getter):
            return np.asarray(getattr(joint, getter)(), float)
    return None


def _pad_normal(joint: Any, center: np.ndarray, o: np.ndarray, axis: np.ndarray | None
                ) -> tuple[np.ndarray, str]:
    lower = float(joint.position_lower_limits()[0]) if joint.num_positions() == 1 else -1.0
    upper = float(joint.position_upper_limits()[0]) if joint.num_positions() == 1 else 1.0
    lower = max(lower, -math.pi)
    upper = min(upper, math.pi)
    sign = 1.0 if (lower + upper) >= 0 else -1.0
    note = ""
    if abs(lower + upper) < 1e-9:
        note = f"joint {joint.name()}'s range is symmetric: assumed positive flexion"
    if axis is None:
        return np.array([1.0, 0.0, 0.0]), f"joint {joint.name()} has no axis: pad normal guessed"
    revolute = hasattr(joint, "revolute_axis")
    n = sign * np.cross(axis, center - o) if revolute else sign * axis
    norm = np.linalg.norm(n)
    if norm < 1e-9:
        return np.array([1.0, 0.0, 0.0]), f"fingertip on joint {joint.name()}'s axis"
    return n / norm, note


def _sample_postures(lower: np.ndarray, upper: np.ndarray, n: int, rng: np.random.Generator
                     ) -> np.ndarray:
    """n postures: the grid of {lower, middle, upper} per joint (up to 5 joints), then uniform."""
    k = len(lower)
    levels = np.stack([lower, (lower + upper) / 2, upper], axis=1)
    grid = np.zeros((0, k))
    if k <= 5:
        index = np.array(np.meshgrid(*[range(3)] * k, indexing="ij")).reshape(k, -1).T
        grid = levels[np.arange(k), index]
    rest = max(0, n - len(grid))
    uniform = lower + (upper - lower) * rng.random((rest, k))
    return np.vstack([grid, uniform])[:n]


def _pairwise_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)


def _facing(pa: np.ndarray, na: np.ndarray, pb: np.ndarray, nb: np.ndarray, cos_limit: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Distance matrix and mask of sample pairs whose pads face each other within the limit."""
    d = pb[None, :, :] - pa[:, None, :]
    dist = np.linalg.norm(d, axis=2)
    u = d / np.maximum(dist, 1e-12)[..., None]
    ok = (np.einsum("ik,ijk->ij", na, u) >= cos_limit) & \
         (np.einsum("jk,ijk->ij", nb, -u) >= cos_limit)
    return dist, ok


def _subsample(n: int, m: int) -> np.ndarray:
    return np.arange(n) if n <= m else np.linspace(0, n - 1, m).astype(int)


def derive_parameters(fingers: tuple[Finger, ...], workspaces: dict[str, FingerWorkspace],
                      palm_center: np.ndarray, palm_normal: np.ndarray,
                      forward_axis: np.ndarray) -> tuple[HandParameters, dict[str, float]]:
    """HandParameters of ``fingers`` (thumb first) from their sampled workspaces [ours]:

    * fingertip_radius: the mean fingertip sphere radius;
    * max_aperture: the largest distance between the thumb's and a finger's pad contact points
      over the sampled postures in which neither pad faces away from the other contact (each
      pad normal within 95 degrees of the line to the other contact): an upper bound on the
      object width the hand can span, as METHOD A4 test 1 needs;
    * min_spacing / max_spacing: over adjacent non-thumb fingers, the smallest distance between
      the fingertip sphere centres that do not overlap, and the largest pad-point distance with
      the two pads within 60 degrees of each other (both pushing the same way, as opposed
      fingers do) and the contacts side by side across the palm (their line within 30 degrees
      of the lateral axis, palm_normal x forward_axis);
    * palm_clearance: the median height above the palm face of the midpoint of thumb-finger
      chords whose pads face each other within 45 degrees;
    * finger_angle_deg (phi_F): the median, over thumb and adjacent-finger sample triples with
      both fingers facing the thumb, of the angle at the thumb's contact between the two
      fingers' contacts.

    For two fingers (no adjacent pair) the spacing is [2 r_f, max_aperture] and phi_F is the
    HandParameters default; neither is used for n = 2. Returns the parameters and the aperture
    per finger name."""
    thumb, others = fingers[0], fingers[1:]
    wt = workspaces[thumb.name]
    lateral = np.cross(palm_normal, forward_axis)
    cos_aperture = math.cos(math.radians(APERTURE_FACING_LIMIT_DEG))
    cos_facing = math.cos(math.radians(FACING_ANGLE_DEG))
    it = _subsample(len(wt.points), 700)
    apertures: dict[str, float] = {}
    heights: list[np.ndarray] = []
    for f in others:
        wf = workspaces[f.name]
        jf = _subsample(len(wf.points), 700)
        dist, ok = _facing(wt.points[it], wt.normals[it], wf.points[jf], wf.normals[jf],
                           cos_aperture)
        apertures[f.name] = float(dist[ok].max()) if ok.any() else float(dist.max())
        _, strict = _facing(wt.points[it], wt.normals[it], wf.points[jf], wf.normals[jf],
                            cos_facing)
        if strict.any():
            mid = 0.5 * (wt.points[it][:, None, :] + wf.points[jf][None, :, :])
            h = (mid - palm_center) @ palm_normal
            heights.append(h[strict])
    radius = float(np.mean([f.radius for f in fingers]))
    max_aperture = max(apertures.values())
    h_all = np.concatenate(heights) if heights else np.zeros(0)
    h_all = h_all[h_all > 0]
    palm_clearance = float(np.median(h_all)) if len(h_all) else 0.5 * max_aperture
    if len(others) < 2:
        min_spacing, max_spacing = 2 * radius, max(2 * radius, max_aperture)
        phi = HandParameters.finger_angle_deg
    else:
        mins, maxs, angles = [], [], []
        for a, b in itertools.pairwise(others):
            wa, wb = workspaces[a.name], workspaces[b.name]
            ia, ib = _subsample(len(wa.points), 600), _subsample(len(wb.points), 600)
            dc = _pairwise_distance(wa.centers[ia], wb.centers[ib])
            apart = dc >= a.radius + b.radius
            mins.append(float(dc[apart].min()) if apart.any() else a.radius + b.radius)
            d = wb.points[ib][None, :, :] - wa.points[ia][:, None, :]
            dp = np.linalg.norm(d, axis=2)
            across = np.abs(d @ lateral) >= math.cos(math.radians(30.0)) * dp
            same_way = ((wa.normals[ia] @ wb.normals[ib].T) >= 0.5) & across
            maxs.append(float(dp[same_way].max()) if same_way.any() else float(dp.max()))
            angles.append(_finger_angle(wt, wa, wb, cos_facing))
        min_spacing, max_spacing = min(mins), max(maxs)
        valid = [a for a in angles if a is not None]
        phi = float(np.median(valid)) if valid else HandParameters.finger_angle_deg
        phi = float(np.clip(phi, 5.0, 55.0))
    params = HandParameters(
        num_fingers=len(fingers),
        fingertip_radius=round(radius, 6),
        max_aperture=round(max_aperture, 6),
        min_spacing=round(min_spacing, 6),
        max_spacing=round(max(max_spacing, min_spacing), 6),
        palm_clearance=round(palm_clearance, 6),
        finger_angle_deg=round(phi, 3),
    )
    return params, apertures


def _finger_angle(wt: FingerWorkspace, wa: FingerWorkspace, wb: FingerWorkspace,
                  cos_facing: float) -> float | None:
    """Median angle (deg) at the thumb contact between two adjacent fingers' contacts, over the
    samples (thumb sample i, finger samples i) where both fingers face the thumb."""
    n = min(len(wt.points), len(wa.points), len(wb.points))
    rng = np.random.default_rng(1)
    i = np.arange(n)
    angles = []
    for shift in range(8):
        j = np.roll(i, shift * 37)
        k = rng.permutation(n)
        pt, nt = wt.points[i], wt.normals[i]
        va, vb = wa.points[j] - pt, wb.points[k] - pt
        la, lb = np.linalg.norm(va, axis=1), np.linalg.norm(vb, axis=1)
        ua, ub = va / la[:, None], vb / lb[:, None]
        ok = ((np.einsum("ij,ij->i", nt, ua) >= cos_facing)
              & (np.einsum("ij,ij->i", nt, ub) >= cos_facing)
              & (np.einsum("ij,ij->i", wa.normals[j], -ua) >= cos_facing)
              & (np.einsum("ij,ij->i", wb.normals[k], -ub) >= cos_facing))
        cosang = np.clip(np.einsum("ij,ij->i", ua, ub), -1, 1)
        angles.append(np.degrees(np.arccos(cosang[ok])))
    all_angles = np.concatenate(angles)
    return float(np.median(all_angles)) if len(all_angles) else None


def _opposition(workspaces: dict[str, FingerWorkspace], radii: dict[str, float]
                ) -> dict[str, float]:
    """For each chain, the summed fraction of sample pairs in which its pad and another chain's
    pad face each other (within 45 degrees) without the fingertip spheres overlapping."""
    names = list(workspaces)
    cos_facing = math.cos(math.radians(FACING_ANGLE_DEG))
    score = dict.fromkeys(names, 0.0)
    for a_i, a in enumerate(names):
        for b in names[a_i + 1:]:
            wa, wb = workspaces[a], workspaces[b]
            ia, ib = _subsample(len(wa.points), 500), _subsample(len(wb.points), 500)
            _, ok = _facing(wa.centers[ia], wa.normals[ia], wb.centers[ib], wb.normals[ib],
                            cos_facing)
            dc = _pairwise_distance(wa.centers[ia], wb.centers[ib])
            ok &= dc >= radii[a] + radii[b]
            frac = float(ok.mean())
            score[a] += frac
            score[b] += frac
    return score


_THUMB_NAME = re.compile(r"(thumb|(^|[_\-.])th([_\-.]|\d|$))", re.IGNORECASE)


def _read_overrides(model: Path, overrides: dict | str | os.PathLike | None
                    ) -> tuple[dict, str]:
    if overrides is None:
        side = model.with_suffix(".hand.toml")
        if not side.exists():
            return {}, ""
        overrides = side
    if isinstance(overrides, (str, os.PathLike)):
        override_path = Path(overrides)
        try:
            data = tomllib.loads(override_path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise HandModelError(f"cannot read the hand override {override_path}: {exc}") from exc
        source = str(override_path)
    elif isinstance(overrides, dict):
        data, source = dict(overrides), "dict"
    else:
        raise HandModelError(f"overrides must be a dict or a TOML file path, got "
                             f"{type(overrides).__name__}")
    unknown = set(data) - _OVERRIDE_KEYS
    if unknown:
        raise HandModelError(f"unknown hand override key(s) {sorted(unknown)}; valid keys: "
                             f"{sorted(_OVERRIDE_KEYS)}")
    return data, source


def _unit(v: Any, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all() or np.linalg.norm(a) < 1e-9:
        raise HandModelError(f"override {what} must be a non-zero 3-vector, got {v!r}")
    return a / np.linalg.norm(a)


_memory_cache: dict[str, HandDescription] = {}


def load_hand(path: str | os.PathLike, overrides: dict | str | os.PathLike | None = None, *,
              num_fingers: int | None = None, samples: int = DEFAULT_SAMPLES,
              filter_margin: float = DEFAULT_FILTER_MARGIN, use_cache: bool = True
              ) -> HandDescription:
    """Load a hand model (.sdf, .urdf or MJCF .xml) and derive its description.

    Args:
        path: the model file.
        overrides: a dict or a TOML file path fixing parts of the automatic analysis (keys:
            palm, thumb, fingers, ignore_bodies, names, palm_normal, forward_axis, tips; see
            :meth:`HandDescription.overrides_toml`). By default ``<model stem>.hand.toml`` next
            to the model is used if it exists.
        num_fingers: if given, the hand must have at least this many fingers (HandModelError
            otherwise) and ``parameters`` describes the thumb and the first num_fingers - 1.
        samples: forward-kinematics samples per finger.
        filter_margin: bodies closer than this at rest get a collision filter (palm-finger and
            same-chain pairs).
        use_cache: read and write the analysis cache.

    Raises:
        HandModelError: unreadable or unsupported model, no finger chains, fewer fingers than
            asked for, meshes that cannot be converted, a bad override.
    """
    model = Path(path).expanduser()
    prepared = prepare_model(model)
    data, override_source = _read_overrides(model, overrides)
    key_source = json.dumps({
        "model": hashlib.sha256(model.read_bytes()).hexdigest(),
        "overrides": data, "samples": samples, "margin": filter_margin,
        "version": ALGORITHM_VERSION, "drake": _drake_version(),
    }, sort_keys=True, default=str)
    key = hashlib.sha256(key_source.encode()).hexdigest()[:24]
    hand = _memory_cache.get(key) if use_cache else None
    if hand is None and use_cache:
        hand = _read_cache(key)
    if hand is None:
        hand = _describe(model, prepared, data, override_source, samples, filter_margin, key)
        if use_cache:
            _write_cache(key, hand)
    if use_cache:
        _memory_cache[key] = hand
    hand = replace(hand, model_path=model, parse_path=prepared.path)
    if num_fingers is not None:
        hand.select_fingers(num_fingers)
        if num_fingers != hand.num_fingers:
            hand = replace(hand, parameters=hand.parameters_for(num_fingers))
    return hand


def _drake_version() -> str:
    try:
        from importlib.metadata import version

        return version("drake")
    except Exception:
        return "unknown"


def _cache_file(key: str) -> Path:
    return cache_dir() / "hands" / f"{key}.pkl"


def _read_cache(key: str) -> HandDescription | None:
    file = _cache_file(key)
    if not file.exists():
        return None
    try:
        with file.open("rb") as stream:
            hand = pickle.load(stream)
        return hand if isinstance(hand, HandDescription) else None
    except Exception:
        return None


def _write_cache(key: str, hand: HandDescription) -> None:
    file = _cache_file(key)
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        tmp = file.with_suffix(f".{os.getpid()}.tmp")
        with tmp.open("wb") as stream:
            pickle.dump(hand, stream, protocol=pickle.HIGHEST_PROTOCOL)
        tmp.replace(file)
    except OSError as exc:
        logger.warning("could not write the hand cache %s: %s", file, exc)


def _describe(model: Path, prepared: PreparedModel, data: dict, override_source: str,
              samples: int, filter_margin: float, key: str) -> HandDescription:
    notes = list(prepared.notes)
    detection: dict[str, str] = {}
    parsed = _parse_for_analysis(prepared.path)
    plant, ctx, instance = parsed.plant, parsed.plant_context, parsed.instance
    tree = _build_tree(parsed)

    # Movable joints of the hand (not the floating base), in position order.
    joints = [plant.get_joint(i) for i in plant.GetJointIndices(instance)]
    joints = [j for j in joints if j.num_positions() > 0 and j.name() != FLOATING_BASE_JOINT
              and j.parent_body().index() != plant.world_body().index()]
    joints.sort(key=lambda j: j.position_start())
    multi = [j.name() for j in joints if j.num_positions() != 1]
    if multi:
        raise HandModelError(f"{model}: joints {multi} have several degrees of freedom; "
                             "drake_grasp supports revolute and prismatic finger joints")
    lower = np.array([j.position_lower_limits()[0] for j in joints])
    upper = np.array([j.position_upper_limits()[0] for j in joints])
    unbounded = [j.name() for j, lo, hi in zip(joints, lower, upper, strict=True)
                 if not (np.isfinite(lo) and np.isfinite(hi))]
    if unbounded:
        notes.append(f"joints without limits sampled over [-pi, pi]: {unbounded}")
    lower = np.where(np.isfinite(lower), lower, -math.pi)
    upper = np.where(np.isfinite(upper), upper, math.pi)
    effort = np.full(len(joints), np.inf)
    index_of = {j.name(): k for k, j in enumerate(joints)}
    for a_index in plant.GetJointActuatorIndices(instance):
        actuator = plant.get_joint_actuator(a_index)
        if actuator.joint().name() in index_of:
            effort[index_of[actuator.joint().name()]] = actuator.effort_limit()
    damping = np.array([float(j.default_damping_vector()[0]) for j in joints])
    rest = np.clip(0.0, lower, upper)
    relaxed = 0.5 * (lower + upper)

    ignore = set(data.get("ignore_bodies", []))
    body_names = set(tree.parent) | {tree.root}
    for name in ignore | ({data["palm"]} if "palm" in data else set()):
        if name not in body_names:
            raise HandModelError(f"override names body {name!r}, which the model does not "
                                 f"have; its bodies: {sorted(body_names)}")
    if "fingers" in data or "thumb" in data:
        tips = list(data.get("fingers", []))
        if "thumb" in data and data["thumb"] not in tips:
            tips = [data["thumb"], *tips]
        for t in tips:
            if t not in body_names:
                raise HandModelError(f"override names fingertip body {t!r}, which the model "
                                     f"does not have; its bodies: {sorted(body_names)}")
    if "fingers" in data:
        palm = data.get("palm") or _common_ancestor(tree, tips)
        chains = {}
        for t in tips:
            path = _path_to_root(tree, t)
            if palm not in path:
                raise HandModelError(f"override: fingertip {t!r} is not below palm {palm!r}")
            chains[t] = path[path.index(palm) + 1:]
        detection["chains"] = "override"
    else:
        palm, chains = _find_chains(tree, ignore, model)
        detection["chains"] = "auto"
        if "palm" in data:
            palm = data["palm"]
            chains = {t: (p := _path_to_root(tree, t))[p.index(palm) + 1:]
                      for t in chains if palm in _path_to_root(tree, t)}
    detection["palm"] = "override" if "palm" in data else "auto"
    if len(chains) > 5:
        notes.append(f"{len(chains)} finger chains found; HandParameters covers at most 5")

    # Fingertip spheres and pads at the rest posture.
    q_full = plant.GetPositions(ctx).copy()
    for j, q in zip(joints, rest, strict=True):
        q_full[j.position_start()] = q
    plant.SetPositions(ctx, q_full)
    tip_override = data.get("tips", {})
    raw: dict[str, dict[str, Any]] = {}
    for tip, bodies in chains.items():
        movable = [b for b in bodies if _movable(tree, b)]
        if not movable:
            raise HandModelError(f"{model}: chain to {tip!r} has no movable joint")
        last_joint = tree.joint[movable[-1]]
        center, radius, o, axis_T, kind = _fingertip_sphere(parsed, tip, movable[-1], tree)
        normal, note = _pad_normal(last_joint, center, o, axis_T)
        if note:
            notes.append(note)
        if tip in tip_override:
            t = tip_override[tip]
            center = np.asarray(t.get("center", center), float)
            radius = float(t.get("radius", radius))
            if "normal" in t:
                normal = _unit(t["normal"], f"tips.{tip}.normal")
            kind = "override"
        raw[tip] = {"bodies": tuple(bodies), "joints": tuple(tree.joint[b].name()
                                                             for b in movable),
                    "center": center, "radius": radius, "normal": normal, "kind": kind}

    # Forward-kinematics sampling of every chain at once (chains are independent).
    palm_frame = plant.GetBodyByName(palm, instance).body_frame()
    rng = np.random.default_rng(0)
    chain_q = {}
    for tip, info in raw.items():
        idx = [index_of[n] for n in info["joints"]]
        chain_q[tip] = (idx, _sample_postures(lower[idx], upper[idx], samples, rng))
    centers = {t: np.zeros((samples, 3)) for t in raw}
    normals = {t: np.zeros((samples, 3)) for t in raw}
    tip_frames = {t: plant.GetBodyByName(t, instance).body_frame() for t in raw}
    starts = np.array([j.position_start() for j in joints], dtype=int)
    for s in range(samples):
        q = q_full.copy()
        for idx, qs in chain_q.values():
            q[starts[idx]] = qs[s]
        plant.SetPositions(ctx, q)
        for t, frame in tip_frames.items():
            X = plant.CalcRelativeTransform(ctx, palm_frame, frame)
            R = X.rotation().matrix()
            centers[t][s] = X.translation() + R @ raw[t]["center"]
            normals[t][s] = R @ raw[t]["normal"]
    plant.SetPositions(ctx, q_full)
    workspaces = {t: FingerWorkspace(centers[t], normals[t],
                                     centers[t] + raw[t]["radius"] * normals[t]) for t in raw}

    # The thumb.
    radii = {t: raw[t]["radius"] for t in raw}
    if "thumb" in data:
        thumb = data["thumb"]
        if thumb not in raw:
            raise HandModelError(f"override thumb {thumb!r} is not a fingertip body; the "
                                 f"fingertips are {sorted(raw)}")
        detection["thumb"] = "override"
    else:
        thumb, detection["thumb"] = _identify_thumb(raw, workspaces, radii, tree, parsed, palm,
                                                    notes)
    others = [t for t in raw if t != thumb]

    # Palm axes: forward from the rest-posture fingers, normal from their pads.
    rest_center = {t: plant.CalcRelativeTransform(ctx, palm_frame, tip_frames[t]).multiply(
        raw[t]["center"]) for t in raw}
    base = {t: _base_position(plant, ctx, palm_frame, tree, raw[t], instance) for t in raw}
    if "forward_axis" in data:
        forward = _unit(data["forward_axis"], "forward_axis")
        detection["forward_axis"] = "override"
    else:
        forward = np.mean([rest_center[t] - base[t] for t in others], axis=0)
        forward /= np.linalg.norm(forward)
        detection["forward_axis"] = "auto"
    if "palm_normal" in data:
        palm_normal = _unit(data["palm_normal"], "palm_normal")
        detection["palm_normal"] = "override"
    else:
        rest_normals = [plant.CalcRelativeTransform(ctx, palm_frame, tip_frames[t]).rotation()
                        .matrix() @ raw[t]["normal"] for t in others]
        palm_normal = np.mean(rest_normals, axis=0)
        detection["palm_normal"] = "auto"
    palm_normal = palm_normal - np.dot(palm_normal, forward) * forward
    if np.linalg.norm(palm_normal) < 1e-6:
        raise HandModelError(f"{model}: the palm normal is undefined (finger pads point along "
                             "the fingers); give palm_normal in an override")
    palm_normal /= np.linalg.norm(palm_normal)
    lateral = np.cross(palm_normal, forward)
    palm_center = _palm_face_center(parsed, palm, palm_normal, notes)

    # Finger order across the palm from the thumb side, and names.
    thumb_side = np.sign(np.dot(base[thumb] - np.mean([base[t] for t in others], axis=0),
                                lateral)) or 1.0
    others.sort(key=lambda t: -thumb_side * float(np.dot(base[t], lateral)))
    if "fingers" in data:
        others = [t for t in data["fingers"] if t != thumb]
    default_names = list(FINGER_NAMES[1:]) if len(others) >= 4 else \
        list(FINGER_NAMES[1:1 + len(others)])
    default_names += [f"finger_{k}" for k in range(len(default_names) + 1, len(others) + 1)]
    names = {thumb: "thumb", **dict(zip(others, default_names, strict=False))}
    names.update(data.get("names", {}))
    if len(set(names.values())) != len(names):
        raise HandModelError(f"finger names must be unique, got {names}")
    fingers = tuple(
        Finger(name=names[t], tip_body=t, chain_bodies=raw[t]["bodies"],
               joint_names=raw[t]["joints"], sphere_center=raw[t]["center"],
               radius=raw[t]["radius"], pad_normal=raw[t]["normal"],
               contact_point=raw[t]["center"] + raw[t]["radius"] * raw[t]["normal"],
               is_thumb=t == thumb, base_position=base[t], tip_geometry=raw[t]["kind"])
        for t in [thumb, *others]
    )
    workspaces_by_name = {names[t]: w for t, w in workspaces.items()}
    params, apertures = derive_parameters(fingers, workspaces_by_name, palm_center, palm_normal,
                                           forward)

    filters, touching = _collision_filters(parsed, tree, palm, chains, joints, rest,
                                           filter_margin)
    if touching:
        notes.append(f"bodies of different fingers closer than {filter_margin * 1000:.1f} mm at "
                     f"rest (not filtered): {touching}")
    X_palm_frame = np.eye(4)
    X_palm_frame[:3, 0] = forward
    X_palm_frame[:3, 1] = np.cross(palm_normal, forward)
    X_palm_frame[:3, 2] = palm_normal
    X_palm_frame[:3, 3] = palm_center
    if override_source:
        notes.append(f"overrides from {override_source}")
    return HandDescription(
        model_path=model, parse_path=prepared.path, model_format=prepared.model_format,
        model_name=plant.GetModelInstanceName(instance),
        floating_base_joint=_floating_joint_name(plant, tree),
        root_body=tree.root, fingers=fingers, palm_body=palm, palm_center=palm_center,
        palm_normal=palm_normal, approach_axis=palm_normal.copy(), forward_axis=forward,
        X_palm_frame=X_palm_frame, joint_names=tuple(j.name() for j in joints),
        joint_lower=lower, joint_upper=upper, effort_limits=effort, damping=damping,
        rest_posture=rest, relaxed_posture=relaxed, collision_filter_pairs=filters,
        touching_at_rest=touching, parameters=params, workspaces=workspaces_by_name,
        apertures=apertures, detection=detection, notes=tuple(notes), cache_key=key,
    )


def _floating_joint_name(plant: Any, tree: _Tree) -> str:
    joint = tree.joint.get(tree.root)
    return joint.name() if joint is not None else ""


def _common_ancestor(tree: _Tree, bodies: list[str]) -> str:
    paths = [_path_to_root(tree, b) for b in bodies]
    common = 0
    while all(len(p) > common and p[common] == paths[0][common] for p in paths):
        common += 1
    return paths[0][max(common - 1, 0)]


def _base_position(plant: Any, ctx: Any, palm_frame: Any, tree: _Tree, info: dict,
                   instance: Any) -> np.ndarray:
    first = next(b for b in info["bodies"] if _movable(tree, b))
    frame = tree.joint[first].frame_on_child()
    return plant.CalcRelativeTransform(ctx, palm_frame, frame).translation().copy()


def _identify_thumb(raw: dict, workspaces: dict[str, FingerWorkspace], radii: dict[str, float],
                    tree: _Tree, parsed: _Parsed, palm: str, notes: list[str]
                    ) -> tuple[str, str]:
    score = _opposition(workspaces, radii)
    ranked = sorted(score, key=score.get, reverse=True)
    best, second = ranked[0], ranked[1]
    if score[best] > 0 and score[best] >= 1.25 * score[second] and len(raw) > 2:
        return best, "opposition"
    tied = [t for t in ranked if score[t] >= score[best] / 1.25]
    by_name = [t for t in tied if any(_THUMB_NAME.search(b) for b in (t, *raw[t]["bodies"]))]
    if len(by_name) == 1:
        notes.append(f"thumb: pads of {tied} oppose the others equally; chose {by_name[0]!r} by "
                     "its name")
        return by_name[0], "name"
    plant, ctx, instance = parsed.plant, parsed.plant_context, parsed.instance
    palm_frame = plant.GetBodyByName(palm, instance).body_frame()
    dist = {t: float(np.linalg.norm(_base_position(plant, ctx, palm_frame, tree, raw[t],
                                                   instance))) for t in tied}
    thumb = min(dist, key=dist.get)
    notes.append(f"thumb: pads of {tied} oppose the others equally and no name says thumb; chose "
                 f"{thumb!r}, whose base is nearest the palm origin (override thumb = ... if "
                 "wrong)")
    logger.warning("thumb of the hand is ambiguous; chose %s. Automatic answer:\n%s", thumb,
                   "\n".join(f"thumb candidate {t}: opposition {score[t]:.3f}" for t in tied))
    return thumb, "base_nearest_wrist"


def _palm_face_center(parsed: _Parsed, palm: str, normal: np.ndarray, notes: list[str]
                      ) -> np.ndarray:
    plant, instance = parsed.plant, parsed.instance
    inspector = parsed.scene_graph.model_inspector()
    body = plant.GetBodyByName(palm, instance)
    points = []
    for gid in plant.GetCollisionGeometriesForBody(body):
        _, pts = _shape_points(inspector.GetShape(gid), inspector.GetPoseInFrame(gid))
        points.append(pts)
    if not points or not sum(len(p) for p in points):
        notes.append(f"palm body {palm!r} has no collision geometry: palm centre at its origin")
        return np.zeros(3)
    pts = np.vstack(points)
    center = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
    height = float(((pts - center) @ normal).max())
    return center + height * normal


def _collision_filters(parsed: _Parsed, tree: _Tree, palm: str, chains: dict[str, list[str]],
                       joints: list, rest: np.ndarray, margin: float
                       ) -> tuple[tuple[tuple[str, str], ...], tuple[tuple[str, str], ...]]:
    """Pairs to filter (palm-finger, same chain) and pairs of different chains that are closer
    than ``margin`` at rest."""
    plant, scene_graph, ctx = parsed.plant, parsed.scene_graph, parsed.plant_context
    q = plant.GetPositions(ctx).copy()
    for j, value in zip(joints, rest, strict=True):
        q[j.position_start()] = value
    plant.SetPositions(ctx, q)
    chain_of = {b: tip for tip, bodies in chains.items() for b in bodies}
    sg_context = scene_graph.GetMyContextFromRoot(parsed.context)
    query = scene_graph.get_query_output_port().Eval(sg_context)
    inspector = query.inspector()
    close = set()
    try:
        results = query.ComputeSignedDistancePairwiseClosestPoints(margin)
        for r in results:
            close.add((r.id_A, r.id_B))
    except RuntimeError:
        for r in query.ComputePointPairPenetration():
            close.add((r.id_A, r.id_B))
    filters, touching = set(), set()
    for id_a, id_b in close:
        a = plant.GetBodyFromFrameId(inspector.GetFrameId(id_a)).name()
        b = plant.GetBodyFromFrameId(inspector.GetFrameId(id_b)).name()
        if a == b:
            continue
        pair = tuple(sorted((a, b)))
        same_chain = a in chain_of and b in chain_of and chain_of[a] == chain_of[b]
        palm_side = palm in (a, b) or a not in chain_of or b not in chain_of
        if same_chain or palm_side:
            filters.add(pair)
        else:
            touching.add(pair)
    apply_collision_filters(plant, scene_graph, parsed.instance, tuple(sorted(filters)))
    return tuple(sorted(filters)), tuple(sorted(touching))


def main(argv: list[str] | None = None) -> int:
    """Print a hand model's description and its automatic answer as an override file."""
    parser = argparse.ArgumentParser(description="Describe a hand model (drake_grasp).")
    parser.add_argument("model", help=".sdf, .urdf or MJCF .xml hand model")
    parser.add_argument("--override", help="override TOML file", default=None)
    parser.add_argument("--no-cache", action="store_true")
    args = parser.parse_args(argv)
    try:
        hand = load_hand(args.model, args.override, use_cache=not args.no_cache)
    except HandModelError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(hand.summary())
    for a, b in hand.collision_filter_pairs:
        print(f"  filtered: {a} - {b}")
    print()
    print(hand.overrides_toml())
    return 0


if __name__ == "__main__":
    sys.exit(main())
