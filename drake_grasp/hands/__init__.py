"""Hands: any SDFormat, URDF or MuJoCo MJCF hand model, as its makers publish it, turned into a
hand description.

:func:`load_hand` parses a hand model with Drake and derives, from the model's kinematics and
collision geometry alone (no contact-point files, no naming conventions), what the planner needs:

* the **finger chains**: the paths from the palm to every collision-bearing leaf body that moves
  relative to the palm. The **palm** is the deepest body common to all of them;
* each **fingertip**: the contact sphere (centre and radius, in the tip body's frame) from the
  tip body's most distal collision geometry (a sphere as is; a capsule's distal cap; for a box,
  cylinder or mesh the largest sphere that fits its distal end), and the **pad normal**: the
  direction in which the fingertip moves when its chain flexes (the side of the joint range that
  moves the pad towards the other fingers' pads);
* the **thumb**: the chain whose pad can be made to face the pads of the most other fingers
  (sampled forward kinematics);
* the **palm normal** (the side the fingers curl towards), the **forward axis** (wrist to
  fingers), the **approach axis** (= the palm normal) and the palm frame (origin on the grasping
  face of the palm geometry);
* the :class:`~drake_grasp.parameters.HandParameters` of the contact pipeline by sampling
  forward kinematics over the joint ranges (:mod:`.hand_parameters`);
* **self-collision filters** Drake does not add (it filters only a body and its parent).

Model files are used as published: each format's quirks are patched before Drake parses the
file (:mod:`.model_files`, :mod:`.urdf`, :mod:`.mjcf`), and what the file means that Drake does
not read (actuators, effort limits, couplings, loop closures: :mod:`.model_facts`) is applied to
every plant the hand goes into (:mod:`.parsing`).

Floating base: the hand's root body is made a free body with an explicit
``QuaternionFloatingJoint`` named :data:`FLOATING_BASE_JOINT` (7 positions: unit quaternion
w, x, y, z then position x, y, z of the root in the world); a weld of the root to the world
(URDF ``world`` link, MJCF body without a joint) is removed.

An optional override (a dictionary, or a TOML file ``<model stem>.hand.toml`` next to the model)
fixes what the automatic analysis gets wrong; ``python -m drake_grasp.hands MODEL`` prints the
automatic answer in that format. The analysis is cached (:mod:`.cache`).

The derivations are this project's own **[ours]**; METHOD A1 only says they are to be derived
from the model.
"""

from .cache import cache_dir
from .description import Finger, FingerWorkspace, HandDescription, PadFace
from .hand_parameters import derive_parameters
from .loader import ALGORITHM_VERSION, DEFAULT_FILTER_MARGIN, DEFAULT_SAMPLES, load_hand
from .model_facts import JointCoupling, JointSpring, LoopClosure, ModelFacts
from .model_files import PreparedModel, model_format, prepare_model
from .parsing import FLOATING_BASE_JOINT, add_hand_to_plant, apply_collision_filters

__all__ = [
    "ALGORITHM_VERSION",
    "DEFAULT_FILTER_MARGIN",
    "DEFAULT_SAMPLES",
    "FLOATING_BASE_JOINT",
    "Finger",
    "FingerWorkspace",
    "HandDescription",
    "JointCoupling",
    "JointSpring",
    "LoopClosure",
    "ModelFacts",
    "PadFace",
    "PreparedModel",
    "add_hand_to_plant",
    "apply_collision_filters",
    "cache_dir",
    "derive_parameters",
    "load_hand",
    "model_format",
    "prepare_model",
]
