"""What a hand model file says that Drake's parser does not read, or reads differently.

Each format's patcher (:mod:`drake_grasp.hands.urdf`, :mod:`drake_grasp.hands.mjcf`) reads the
file's own meaning and returns :class:`ModelFacts`;
:func:`drake_grasp.hands.parsing.add_hand_to_plant` then applies them to the parsed plant the
same way for analysis, inverse kinematics and simulation: actuators for independent joints that
have none, effort limits in the file's own meaning, joint couplings (URDF ``<mimic>``, MJCF
joint equalities and two-joint tendons), loop closures (MJCF ``<connect>``) and joint springs
(MJCF ``stiffness``/``springref``, which Drake's MJCF parser ignores). Couplings and
closures are removed from the patched file and owned here, so that every plant gets them from
one place.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class JointCoupling:
    """``q[follower] = multiplier * q[leader] + offset`` (radians or metres).

    Attributes:
        follower: the joint that follows (gets no actuator of its own).
        leader: the joint it follows.
        multiplier, offset: the linear law.
        source: where it came from ("urdf mimic", "mjcf equality", "mjcf tendon <name>").
    """

    follower: str
    leader: str
    multiplier: float = 1.0
    offset: float = 0.0
    source: str = ""


@dataclass(frozen=True)
class LoopClosure:
    """A closed kinematic loop: point ``p_AP`` of ``body_a`` (in its frame) coincides with the
    point of ``body_b`` that is there in the model's reference posture (all joints at zero).

    Attributes:
        body_a, body_b: body names.
        p_AP: (3,) the point in ``body_a``'s frame (m), as a tuple.
        source: e.g. "mjcf connect".
    """

    body_a: str
    body_b: str
    p_AP: tuple[float, float, float] = (0.0, 0.0, 0.0)  # noqa: N815 (monogram notation)
    source: str = ""


@dataclass(frozen=True)
class JointSpring:
    """A spring on one joint: torque (or force) ``-stiffness * (q - reference)``.

    Attributes:
        joint: the joint's name.
        stiffness: N m/rad (revolute) or N/m (prismatic), > 0.
        reference: the spring's rest position (rad or m).
        source: where it came from ("mjcf stiffness").
    """

    joint: str
    stiffness: float
    reference: float = 0.0
    source: str = ""


@dataclass(frozen=True)
class ModelFacts:
    """The file's own meaning of its actuation and couplings.

    Attributes:
        effort_limits: joint name -> effort limit (N m or N) as the file means it (URDF
            ``<limit effort>``, MJCF actuator ``forcerange`` or joint ``actuatorfrcrange``);
            joints not listed have none given.
        actuated_joints: joints the file itself actuates in a way Drake reads (URDF
            ``<transmission>``, MJCF ``<motor>``/``<position>`` on a joint); None when unknown.
        tendon_actuated: joints driven through a tendon actuator Drake ignores (MJCF), which
            therefore need an actuator (the tendon's leader joint).
        controller_gains: joint name -> (kp, kd) the file gives for a joint's position servo
            (MJCF ``<position kp kv>``, also through a tendon); used for the actuators drake_grasp
            adds or fixes.
        couplings: joint couplings (followers get no actuator).
        closures: loop closures.
        springs: joint springs the parser does not make.
        notes: what the patcher changed or found, one sentence each.
    """

    effort_limits: dict[str, float] = field(default_factory=dict)
    actuated_joints: tuple[str, ...] | None = None
    tendon_actuated: tuple[str, ...] = ()
    controller_gains: dict[str, tuple[float, float]] = field(default_factory=dict)
    couplings: tuple[JointCoupling, ...] = ()
    closures: tuple[LoopClosure, ...] = ()
    springs: tuple[JointSpring, ...] = ()
    notes: tuple[str, ...] = ()
