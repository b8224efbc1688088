"""The hand description: what the planner knows about a hand, derived from its model file.

Frames: vectors are in the palm body frame unless said otherwise; joint arrays follow
``HandDescription.joint_names``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import HandModelError
from ..parameters import HandParameters
from .model_facts import ModelFacts


@dataclass(frozen=True)
class PadFace:
    """The flat face of a fingertip pad (a box or flat mesh tip), in the tip body frame.

    Against a flat face the fingertip sphere is not where the tip touches: tilted by an angle
    a, the face's edge reaches ``half_extent * sin(a)`` beyond its centre, millimetres past the
    sphere at a few degrees, so the inverse kinematics puts such a pad flat on the surface
    instead (:mod:`drake_grasp.ik`). The face is the rectangle ``center + s axes[0] + t
    axes[1]``, ``|s| <= half_extents[0]``, ``|t| <= half_extents[1]``, inscribed in the flat
    part of the tip's collision hull.

    Attributes:
        center: a point of the face (3,), m.
        normal: the face's outward unit normal (3,).
        axes: (2, 3) unit axes in the face, orthogonal to each other and to ``normal``.
        half_extents: (2,) half sides of the rectangle along ``axes``, m.
    """

    center: np.ndarray
    normal: np.ndarray
    axes: np.ndarray
    half_extents: np.ndarray

    def max_tilt_deg(self, tolerance: float) -> float:
        """The largest tilt (degrees) at which the face's farthest edge stays within
        ``tolerance`` of the plane it should lie flat on: asin(tolerance / half diagonal)."""
        reach = float(np.linalg.norm(self.half_extents))
        return float(np.degrees(np.arcsin(min(1.0, tolerance / max(reach, 1e-12)))))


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
        pad_face: the flat face of the pad when the tip has one (:class:`PadFace`), else None
            (a sphere, capsule or rounded tip: the sphere is where it touches).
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
    pad_face: PadFace | None = None


@dataclass(frozen=True)
class FingerWorkspace:
    """Forward-kinematics samples of one finger, in the palm body frame: fingertip sphere
    centres (N, 3), pad normals (N, 3), pad contact points (N, 3) and the tip body's
    orientations (N, 3, 3; None when not sampled)."""

    centers: np.ndarray
    normals: np.ndarray
    points: np.ndarray
    rotations: np.ndarray | None = None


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
        model_facts: what the model file means that Drake does not read (actuation, effort
            limits, couplings, loop closures), applied to every plant the hand goes into.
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
    model_facts: ModelFacts = field(default_factory=ModelFacts)

    @property
    def couplings(self) -> tuple:
        """The joint couplings among ``joint_names`` (followers move with their leaders)."""
        names = set(self.joint_names)
        return tuple(
            c for c in self.model_facts.couplings if c.follower in names and c.leader in names
        )

    @property
    def independent_joints(self) -> np.ndarray:
        """Boolean mask over ``joint_names``: the joints that are no coupling's follower."""
        followers = {c.follower for c in self.couplings}
        return np.array([n not in followers for n in self.joint_names], bool)

    @property
    def passive_joints(self) -> tuple[str, ...]:
        """The joints with no actuator that follow no coupling: a linkage's or a spring link's,
        moved by the mechanism rather than commanded (the plant's own rule,
        :func:`~drake_grasp.hands.linkages.passive_linkage_joints`)."""
        followers = {c.follower for c in self.couplings}
        return tuple(
            n
            for n, effort in zip(self.joint_names, self.effort_limits, strict=True)
            if not np.isfinite(effort) and n not in followers
        )

    def laid_flat_pads(self) -> dict[str, PadFace]:
        """Finger name -> pad face of every finger whose flat pad the inverse kinematics lays
        flat (``IKParameters.flat_pads``): a tip with a flat face on a finger with no passive
        joint. A passive joint's linkage orients its pad, so that finger keeps the sphere."""
        passive = set(self.passive_joints)
        return {
            f.name: f.pad_face
            for f in self.fingers
            if f.pad_face is not None and not passive & set(f.joint_names)
        }

    def coupling_matrix(self) -> tuple[np.ndarray, np.ndarray]:
        """(B, b) with q = B q_independent + b for every posture that respects the couplings
        (B is nj x ni over ``joint_names`` and the independent joints in order). A joint torque
        vector tau is carried by the independent joints' actuators as B^T tau."""
        names = list(self.joint_names)
        independent = [n for n, free in zip(names, self.independent_joints, strict=True) if free]
        B = np.zeros((len(names), len(independent)))
        b = np.zeros(len(names))
        for k, n in enumerate(independent):
            B[names.index(n), k] = 1.0
        for _ in self.couplings:  # repeated so that chains of couplings resolve
            for c in self.couplings:
                row, lead = names.index(c.follower), names.index(c.leader)
                B[row] = c.multiplier * B[lead]
                b[row] = c.multiplier * b[lead] + c.offset
        return B, b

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
        if isinstance(num_fingers, bool) or not isinstance(num_fingers, (int, np.integer)):
            raise HandModelError(
                f"the number of fingers must be an integer, got "
                f"{num_fingers!r} ({type(num_fingers).__name__})"
            )
        num_fingers = int(num_fingers)
        if num_fingers < 2:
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
        from .hand_parameters import derive_parameters

        fingers = self.select_fingers(num_fingers)
        params, _ = derive_parameters(
            fingers, self.workspaces, self.palm_center, self.palm_normal, self.forward_axis
        )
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
                f"{np.round(f.pad_normal, 3).tolist()} ({f.tip_geometry}"
                + (
                    f", flat pad {2000 * f.pad_face.half_extents[0]:.0f} x "
                    f"{2000 * f.pad_face.half_extents[1]:.0f} mm"
                    if f.pad_face is not None
                    else ""
                )
                + f"), {len(f.joint_names)} joints{extra}"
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
        lines = [
            "# drake_grasp hand override: the automatic answer; edit what is wrong.",
            f'palm = "{self.palm_body}"',
            f'thumb = "{self.thumb.tip_body}"',
            "fingers = [" + ", ".join(f'"{f.tip_body}"' for f in self.fingers[1:]) + "]",
            f"palm_normal = {_toml_vector(self.palm_normal)}",
            f"forward_axis = {_toml_vector(self.forward_axis)}",
            "",
            "[names]",
        ]
        lines += [f'{f.tip_body} = "{f.name}"' for f in self.fingers]
        for f in self.fingers:
            lines += [
                "",
                f"[tips.{f.tip_body}]",
                f"center = {_toml_vector(f.sphere_center)}",
                f"radius = {f.radius:.6g}",
                f"normal = {_toml_vector(f.pad_normal)}",
            ]
        return "\n".join(lines) + "\n"


def _toml_vector(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"
