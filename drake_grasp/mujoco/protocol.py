"""The DexGraspBench grasp test in MuJoCo: a second judge, independent of drake_grasp's own Drake
simulation (:mod:`drake_grasp.simulate`).

The protocol, as DexGraspBench's main branch runs it (``src/task/eval_func``, force-closure
setting with a mocap hand), every number a :class:`MujocoParameters` default:

* the scene of :mod:`drake_grasp.mujoco.model`: 4 ms steps, implicitfast, gravity off, elliptic
  cones, 2 noslip iterations, impratio 10, condim 4, friction 0.6 sliding and 0.02 torsional,
  the hand's root on a mocap weld, hand joints under position servos (kp 5), the object a free
  body of its convex pieces with mass 0.1 kg;
* input per grasp: the pregrasp, grasp and squeeze configurations (the root pose is the
  grasp's in all three). ``closing="planned"`` takes the planner's (fingertips backed off and
  pushed in along their contact normals by inverse kinematics,
  :func:`drake_grasp.ik.closing_postures`); ``closing="approach"`` starts from the approach's
  wider open posture (:mod:`drake_grasp.approach`) instead;
  ``closing="scaled"`` is DexGraspBench's converter for other planners' grasps: pregrasp =
  0.9 q, squeeze = 1.1 q (every hand joint);
* **start check**: reset to the pregrasp (object at the identity); the grasp is rejected when a
  hand geometry penetrates the object, or another hand geometry, deeper than 1 cm;
* for each of -x, +x, -y, +y, -z, +z: reset, move pregrasp -> grasp -> squeeze (each stage
  interpolated linearly in 10 set points of the servos, 10 steps each), then apply a force of
  10 x mass newtons (1 N) at the object's centre of mass along the direction for 2 s, checking
  every 0.2 s; the direction passes when at every check the object's frame is within 5 cm and 15
  degrees of its **initial** pose (so motion during the closing counts).

The grasp passes when the start check and every direction pass (DexGraspBench stops at the first
failing check; the verdict is the same). The closing is identical in every direction (MuJoCo is
deterministic and every direction starts from the same reset), so it is simulated once and each
direction continues from a copy of the closed state. :meth:`MujocoParameters.bodex_paper` is
the older setting of the BODex paper as the issue reports it (30 g object, kp 2).

Results are :class:`drake_grasp.simulate.VerificationResult`: ``settle`` is the closing phase
(its motion from the initial pose at the end of the closing), ``directions`` the holds (the
largest motion from the initial pose over the checks), ``initial_penetration`` the deepest
hand-object penetration at the pregrasp, ``squeeze_forces`` the contact forces each grasp finger
applies to the object at the end of the closing (N, world frame; ``squeeze_force`` their mean
magnitude), ``contact_model`` "mujoco", ``params`` these parameters with ``"engine": "mujoco"``.
Trajectories hold one sample per servo set point of the closing and one per check of a hold.
Motion is that of the object's frame (MuJoCo's free-joint position, as DexGraspBench measures
it), rotation the angle of the relative rotation.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DrakeGraspError, InvalidParameterError
from ..hands import HandDescription, load_hand
from ..objects import GraspObject, load_object
from ..simulate import DIRECTIONS, DirectionResult, Trajectory, VerificationResult
from .model import Scene, build_scene, require_mujoco, set_hand

#: Where the closing's pregrasp and squeeze come from (:func:`closing_configurations`).
CLOSINGS = ("planned", "approach", "scaled")
#: ``VerificationResult.disturbance`` of this protocol's results.
DISTURBANCE = (
    "push of force_factor x object mass N at the object's centre of mass along each "
    "d, gravity off (DexGraspBench), motion measured from the initial pose"
)
#: ``VerificationResult.mode`` of this protocol's results.
MODE = "dexgraspbench"
#: DexGraspBench's order of the disturbance directions.
BENCHMARK_DIRECTIONS = ("-x", "+x", "-y", "+y", "-z", "+z")


@dataclass(frozen=True, kw_only=True)
class MujocoParameters:
    """The DexGraspBench protocol's settings (module docstring); the defaults are its main
    branch's.

    Attributes:
        time_step: MuJoCo time step (s).
        friction, torsional_friction: of every geom (MuJoCo takes the larger of two geoms').
        noslip_iterations, impratio: MuJoCo solver options.
        gravity: gravity on (the benchmark's force-closure test has none).
        object_mass: the object's simulated mass (kg); None: the object's own mass.
        hand_kp: stiffness of the hand's position servos (N m/rad); None: the model's.
        slide_lever: servos on slide joints (a gripper's jaws) get hand_kp / slide_lever**2
            N/m, the fingertip stiffness of a revolute servo with this lever (m) **[ours]**:
            the benchmark's hands have revolute joints only.
        force_factor: the disturbance is force_factor x object mass newtons.
        hold_time: seconds each disturbance is held.
        check_interval: seconds between checks of the object's pose during a hold.
        interpolation_steps: servo set points per closing stage (pregrasp -> grasp, grasp ->
            squeeze).
        steps_per_set_point: simulation steps per set point.
        max_start_penetration: the start check's limit (m).
        max_translation: a check passes below this displacement from the initial pose (m).
        max_rotation_deg: ... and below this rotation (degrees).
        directions: the disturbance directions (keys of :data:`drake_grasp.simulate.DIRECTIONS`).
        closing: "planned" (the plan's IK pregrasp and squeeze), "approach" (the approach's
            open posture and the IK squeeze) or "scaled" (pregrasp_scale q, squeeze_scale q).
        pregrasp_scale, squeeze_scale: the "scaled" recipe's factors.
    """

    time_step: float = 0.004
    friction: float = 0.6
    torsional_friction: float = 0.02
    noslip_iterations: int = 2
    impratio: float = 10.0
    gravity: bool = False
    object_mass: float | None = 0.1
    hand_kp: float | None = 5.0
    slide_lever: float = 0.1
    force_factor: float = 10.0
    hold_time: float = 2.0
    check_interval: float = 0.2
    interpolation_steps: int = 10
    steps_per_set_point: int = 10
    max_start_penetration: float = 0.01
    max_translation: float = 0.05
    max_rotation_deg: float = 15.0
    directions: tuple[str, ...] = BENCHMARK_DIRECTIONS
    closing: str = "planned"
    pregrasp_scale: float = 0.9
    squeeze_scale: float = 1.1

    def __post_init__(self) -> None:
        for name in (
            "time_step",
            "force_factor",
            "hold_time",
            "check_interval",
            "impratio",
            "slide_lever",
            "max_start_penetration",
            "max_translation",
            "max_rotation_deg",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0 and not math.isnan(value)):
                raise InvalidParameterError(f"MujocoParameters.{name} must be > 0, got {value!r}")
        for name in ("friction", "torsional_friction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InvalidParameterError(f"MujocoParameters.{name} must be >= 0")
        for name in ("object_mass", "hand_kp"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise InvalidParameterError(f"MujocoParameters.{name} must be > 0 or None")
        for name in ("interpolation_steps", "steps_per_set_point", "noslip_iterations"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= (0 if name == "noslip_iterations" else 1)):
                raise InvalidParameterError(f"MujocoParameters.{name} must be a positive integer")
        if self.check_interval > self.hold_time:
            raise InvalidParameterError("MujocoParameters.check_interval must be <= hold_time")
        bad = [d for d in self.directions if d not in DIRECTIONS]
        if bad or not self.directions:
            raise InvalidParameterError(
                f"unknown disturbance directions {bad}; use {list(DIRECTIONS)}"
            )
        if self.closing not in CLOSINGS:
            raise InvalidParameterError(
                f"MujocoParameters.closing must be one of {CLOSINGS}, got {self.closing!r}"
            )

    @classmethod
    def bodex_paper(cls, **changes: Any) -> MujocoParameters:
        """The BODex paper's older setting as the issue reports it: a 30 g object and servo
        kp 2 (DexGraspBench's README says the main branch raised the mass from 30 g to 100 g
        and the kp "from 1 to 5"; its stored Allegro model has kp 2), everything else as the
        main branch."""
        return cls(**{"object_mass": 0.03, "hand_kp": 2.0, **changes})

    @property
    def checks(self) -> int:
        """Checks per hold."""
        return max(1, round(self.hold_time / self.check_interval))

    @property
    def steps_per_check(self) -> int:
        return max(1, round(self.check_interval / self.time_step))

    def to_dict(self) -> dict:
        data = asdict(self)
        data["directions"] = list(self.directions)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> MujocoParameters:
        data = {k: v for k, v in data.items() if k != "engine"}
        data["directions"] = tuple(data.get("directions", BENCHMARK_DIRECTIONS))
        return cls(**data)


# ------------------------------------------------------------------------------------------
# Configurations.


def closing_configurations(
    grasp: Any, params: MujocoParameters
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (pregrasp, grasp, squeeze) hand joints of ``grasp`` for ``params.closing``:
    "planned", the plan's IK pregrasp and squeeze (``ik_pregrasp_joint_positions``,
    ``squeeze_joint_positions``); "approach", the approach's open posture
    (``pregrasp_joint_positions``, :mod:`drake_grasp.approach`) and the IK squeeze; "scaled",
    0.9 q and 1.1 q."""
    q = np.asarray(grasp.joint_positions, float)
    if params.closing == "scaled":
        return params.pregrasp_scale * q, q, params.squeeze_scale * q
    squeeze = getattr(grasp, "squeeze_joint_positions", None)
    if params.closing == "approach":
        pregrasp = getattr(grasp, "pregrasp_joint_positions", None)
        if pregrasp is not None and len(pregrasp) == 0:
            pregrasp = None
    else:
        pregrasp = getattr(grasp, "ik_pregrasp_joint_positions", None)
    if pregrasp is None or squeeze is None:
        raise InvalidParameterError(
            f"the grasp has no {'approach' if params.closing == 'approach' else 'IK'} "
            "pregrasp or no squeeze posture (a plan made before they were added, or without "
            "an approach): re-plan, or use closing='scaled' (--closing scaled), "
            "DexGraspBench's 0.9 q / 1.1 q recipe"
        )
    return np.asarray(pregrasp, float), q, np.asarray(squeeze, float)


# ------------------------------------------------------------------------------------------
# The simulation.

_SCENES: dict[tuple, Scene] = {}


def scene_for(
    hand: HandDescription,
    obj: GraspObject,
    params: MujocoParameters,
    hand_model: str | Path | None = None,
) -> Scene:
    """The compiled scene for ``hand`` and ``obj`` (cached: a few per process)."""
    from ..decomposition import convex_pieces

    mass = float(params.object_mass if params.object_mass is not None else obj.mass)
    key = (
        str(hand.model_path),
        hand.cache_key,
        str(hand_model),
        obj.mesh_hash,
        obj.mesh.vertices.tobytes() if not obj.mesh_hash else b"",
        mass,
        params.time_step,
        params.friction,
        params.torsional_friction,
        params.noslip_iterations,
        params.impratio,
        params.gravity,
        params.hand_kp,
        params.slide_lever,
    )
    if key not in _SCENES:
        if len(_SCENES) > 8:
            _SCENES.pop(next(iter(_SCENES)))
        pieces = convex_pieces(obj.mesh, obj.mesh_hash or None).pieces
        _SCENES[key] = build_scene(hand, pieces, params, mass, hand_model=hand_model)
    return _SCENES[key]


class _Run:
    """One grasp's MuJoCo state and measurements."""

    def __init__(self, mujoco: Any, scene: Scene, hand: HandDescription, grasp: Any) -> None:
        self.mj, self.scene, self.hand = mujoco, scene, hand
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.fingers = tuple(grasp.fingers)
        self.X_W_root = np.asarray(grasp.X_W_root, float)
        prefix = "hand/"
        self.finger_bodies = []
        for name in self.fingers:
            ids = set()
            for body in hand.finger(name).chain_bodies:
                try:
                    ids.add(self.model.body(prefix + body).id)
                except KeyError:
                    continue
            self.finger_bodies.append(ids)
        self.geom_body = self.model.geom_bodyid

    def ctrl(self, joints: np.ndarray) -> np.ndarray:
        return self.scene.ctrl_of_qpos @ np.asarray(joints, float)

    def reset(self, joints: np.ndarray) -> None:
        """The keyframe DexGraspBench resets to: hand at ``joints``, root and mocap at the
        grasp's pose, object at the identity, servos holding ``joints``, at rest."""
        mj, data, scene = self.mj, self.data, self.scene
        mj.mj_resetData(self.model, data)
        set_hand(scene, data, joints, self.X_W_root)
        data.qpos[scene.object_qpos : scene.object_qpos + 7] = [0, 0, 0, 1, 0, 0, 0]
        data.ctrl[:] = self.ctrl(joints)
        mj.mj_forward(self.model, data)

    def penetrations(self, data: Any) -> tuple[float, float]:
        """Deepest hand-object and hand-hand penetration (m, >= 0) of the detected contacts."""
        hand, obj = self.scene.hand_bodies, self.scene.object_body
        ho = hh = 0.0
        for c in data.contact[: data.ncon]:
            a, b = int(self.geom_body[c.geom1]), int(self.geom_body[c.geom2])
            if (a in hand and b == obj) or (b in hand and a == obj):
                ho = max(ho, -float(c.dist))
            elif a in hand and b in hand:
                hh = max(hh, -float(c.dist))
        return ho, hh

    def finger_contacts(self, data: Any) -> tuple[np.ndarray, np.ndarray]:
        """Per grasp finger: whether it touches the object, and the force (3,) it applies to
        the object (N, world)."""
        touching = np.zeros(len(self.fingers), bool)
        forces = np.zeros((len(self.fingers), 3))
        obj = self.scene.object_body
        wrench = np.zeros(6)
        for i in range(data.ncon):
            c = data.contact[i]
            a, b = int(self.geom_body[c.geom1]), int(self.geom_body[c.geom2])
            if obj not in (a, b):
                continue
            other = b if a == obj else a
            for k, bodies in enumerate(self.finger_bodies):
                if other in bodies:
                    touching[k] = True
                    self.mj.mj_contactForce(self.model, data, i, wrench)
                    # The contact force in its frame (normal first) acts on geom2 along +x.
                    f = c.frame.reshape(3, 3).T @ wrench[:3]
                    forces[k] += f if b == obj else -f
        return touching, forces

    def object_pose(self, data: Any) -> np.ndarray:
        """Quaternion w, x, y, z then position (the Trajectory layout)."""
        q = data.qpos[self.scene.object_qpos : self.scene.object_qpos + 7]
        return np.concatenate([q[3:7], q[:3]])

    def sample(self, data: Any, t: float, record: list) -> None:
        touching, _ = self.finger_contacts(data)
        record.append((t, self.object_pose(data), data.qpos[self.scene.hand_qpos].copy(), touching))

    def step(self, data: Any, n: int) -> None:
        for _ in range(n):
            self.mj.mj_step(self.model, data)
        if not np.all(np.isfinite(data.qpos)):
            from ..simulate import SimulationDivergedError

            raise SimulationDivergedError("the MuJoCo simulation diverged (non-finite state)")


def _motion(pose: np.ndarray) -> tuple[float, float]:
    """Displacement (m) and rotation (degrees) of an object pose (w, x, y, z, position) from
    the identity, DexGraspBench's measure."""
    w = min(1.0, abs(float(pose[0]) / max(float(np.linalg.norm(pose[:4])), 1e-12)))
    return float(np.linalg.norm(pose[4:])), math.degrees(2.0 * math.acos(w))


def _trajectory(samples: list, n_fingers: int, nj: int) -> Trajectory:
    if not samples:
        return Trajectory(
            np.zeros(0), np.zeros((0, 7)), np.zeros((0, nj)), np.zeros((0, n_fingers), bool)
        )
    t, poses, joints, touch = zip(*samples, strict=True)
    return Trajectory(
        np.array(t),
        np.array(poses),
        np.array(joints),
        np.array(touch, bool).reshape(len(t), n_fingers),
    )


def _names(names: Sequence[str]) -> str:
    names = list(names)
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def verify_mujoco_grasp(
    hand: HandDescription | str | Path,
    obj: GraspObject | str | Path,
    grasp: Any,
    params: MujocoParameters | None = None,
    *,
    hand_model: str | Path | None = None,
) -> VerificationResult:
    """Run the DexGraspBench protocol (module docstring) on ``grasp`` (a
    :class:`~drake_grasp.planner.RefinedGrasp`, or anything with ``fingers``,
    ``joint_positions``, ``X_W_root`` and, for ``closing="planned"``,
    ``pregrasp_joint_positions`` and ``squeeze_joint_positions``) of ``hand`` on ``obj``.
    ``hand_model`` is a URDF or MJCF twin MuJoCo loads instead of the hand's own file."""
    mujoco = require_mujoco()
    params = params or MujocoParameters()
    hand = hand if isinstance(hand, HandDescription) else load_hand(hand)
    obj = obj if isinstance(obj, GraspObject) else load_object(obj)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    pregrasp, q_grasp, squeeze = closing_configurations(grasp, params)
    scene = scene_for(hand, obj, params, hand_model)
    run = _Run(mujoco, scene, hand, grasp)
    mass = scene.object_mass
    magnitude = params.force_factor * mass
    n, nj = len(run.fingers), len(hand.joint_names)

    run.reset(pregrasp)
    start_ho, start_hh = run.penetrations(run.data)
    common = dict(
        fingers=run.fingers,
        joint_names=tuple(hand.joint_names),
        X_W_root=run.X_W_root,
        initial_penetration=start_ho,
        friction=params.friction,
        contact_model="mujoco",
        grasp_rank=int(getattr(grasp, "rank", -1)),
        timed_out=False,
        force_magnitude=magnitude,
        squeeze_limit="",
        params={"engine": "mujoco", **params.to_dict()},
        mode=MODE,
        disturbance=DISTURBANCE,
    )
    if max(start_ho, start_hh) > params.max_start_penetration:
        what = "the object" if start_ho >= start_hh else "another hand link"
        reason = (
            f"start check: at the pregrasp the hand is {1000 * max(start_ho, start_hh):.1f}"
            f" mm inside {what} (> {1000 * params.max_start_penetration:.0f} mm)"
        )

        def rejected(label: str, force: np.ndarray) -> DirectionResult:
            return DirectionResult.not_simulated(
                label, reason, nj, n, force=force, penetration=start_ho
            )

        return VerificationResult(
            passed=False,
            reason=reason,
            settle=rejected("close", np.zeros(3)),
            directions=tuple(
                rejected(d, magnitude * np.asarray(DIRECTIONS[d])) for d in params.directions
            ),
            max_penetration=start_ho,
            squeeze_force=0.0,
            squeeze_forces=np.zeros((n, 3)),
            seconds=time.perf_counter() - wall0,
            cpu_seconds=time.process_time() - cpu0,
            **common,
        )

    # The closing: pregrasp -> grasp -> squeeze, each stage linear in the servos' set points.
    data, samples = run.data, []
    run.sample(data, 0.0, samples)
    max_depth = start_ho
    for a, b in ((pregrasp, q_grasp), (q_grasp, squeeze)):
        set_points = np.linspace(run.ctrl(a), run.ctrl(b), params.interpolation_steps + 1)[1:]
        for ctrl in set_points:
            data.ctrl[:] = ctrl
            mujoco.mj_forward(run.model, data)
            run.step(data, params.steps_per_set_point)
            run.sample(data, data.time, samples)
            max_depth = max(max_depth, run.penetrations(data)[0])
    close_traj = _trajectory(samples, n, nj)
    closed_pose = run.object_pose(data)
    close_translation, close_rotation = _motion(closed_pose)
    closed_contacts, squeeze_forces = run.finger_contacts(data)
    closed_depth = run.penetrations(data)[0]
    close_ok = (
        close_translation < params.max_translation and close_rotation < params.max_rotation_deg
    )
    never = tuple(f for f, c in zip(run.fingers, closed_contacts, strict=True) if not c)
    close_reason = ""
    if not close_ok:
        close_reason = (
            f"the closing moved the object {1000 * close_translation:.0f} mm and "
            f"turned it {close_rotation:.0f} deg"
        )
    settle = DirectionResult(
        direction="close",
        force=np.zeros(3),
        passed=close_ok,
        translation=close_translation,
        rotation_deg=close_rotation,
        final_translation=close_translation,
        lost_contact=(),
        lost_contact_times=(),
        no_contact=never,
        initial_penetration=start_ho,
        max_penetration=max_depth,
        reason=close_reason,
        trajectory=close_traj,
    )

    directions = []
    for label in params.directions:
        force = magnitude * np.asarray(DIRECTIONS[label], float)
        d = mujoco.MjData(run.model)
        mujoco.mj_copyData(d, run.model, data)
        d.xfrc_applied[scene.object_body, :3] = force
        t0, hold, depth = d.time, [], closed_depth
        for _ in range(params.checks):
            run.step(d, params.steps_per_check)
            run.sample(d, d.time - t0, hold)
            depth = max(depth, run.penetrations(d)[0])
        traj = _trajectory(hold, n, nj)
        motion = np.array([_motion(p) for p in traj.object_pose])
        ok = bool(
            np.all(
                (motion[:, 0] < params.max_translation) & (motion[:, 1] < params.max_rotation_deg)
            )
        )
        lost, lost_times = [], []
        for k, name in enumerate(run.fingers):
            if closed_contacts[k] and not traj.contacts[-1, k]:
                touching = np.nonzero(traj.contacts[:, k])[0]
                lost.append(name)
                lost_times.append(
                    float(traj.times[touching[-1] + 1] if len(touching) else traj.times[0])
                )
        reason = ""
        if not ok:
            bad = int(
                np.argmax(
                    (motion[:, 0] >= params.max_translation)
                    | (motion[:, 1] >= params.max_rotation_deg)
                )
            )
            reason = (
                f"along {label}: after {traj.times[bad]:.1f} s the object had moved "
                f"{1000 * motion[bad, 0]:.0f} mm and turned {motion[bad, 1]:.0f} deg "
                "from its initial pose"
            )
            if not close_ok:
                reason += f" ({close_reason})"
            if lost:
                reason += f"; {_names(lost)} lost contact"
            if never:
                reason += f"; {_names(never)} never touched it"
        directions.append(
            DirectionResult(
                direction=label,
                force=force,
                passed=ok,
                translation=float(motion[:, 0].max()),
                rotation_deg=float(motion[:, 1].max()),
                final_translation=float(motion[-1, 0]),
                lost_contact=tuple(lost),
                lost_contact_times=tuple(lost_times),
                no_contact=never,
                initial_penetration=closed_depth,
                max_penetration=depth,
                reason=reason,
                trajectory=traj,
            )
        )
    failed = [d for d in directions if not d.passed]
    reason = ""
    if failed:
        reason = failed[0].reason
        if len(failed) > 1:
            reason += f" (+{len(failed) - 1} more: {', '.join(d.direction for d in failed[1:])})"
    grasp_forces = squeeze_forces[closed_contacts] if closed_contacts.any() else np.zeros((1, 3))
    return VerificationResult(
        passed=not failed,
        reason=reason,
        settle=settle,
        directions=tuple(directions),
        max_penetration=float(max([max_depth, *(d.max_penetration for d in directions)])),
        squeeze_force=float(np.mean(np.linalg.norm(grasp_forces, axis=1))),
        squeeze_forces=squeeze_forces,
        seconds=time.perf_counter() - wall0,
        cpu_seconds=time.process_time() - cpu0,
        **common,
    )


def verify_mujoco(
    result: Any,
    hand: HandDescription | str | Path | None = None,
    obj: GraspObject | str | Path | None = None,
    params: MujocoParameters | None = None,
    *,
    grasps: Sequence[Any] | None = None,
    hand_model: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[VerificationResult]:
    """Run the DexGraspBench protocol on every grasp of a
    :class:`~drake_grasp.planner.PlanResult` (or ``grasps``), in order: one
    :class:`~drake_grasp.simulate.VerificationResult` per grasp. The hand and object are the
    plan's (:func:`drake_grasp.simulate.hand_and_object_for`) unless given. A grasp whose
    simulation fails numerically gets a failed result ("simulation failed: ..."); bad input
    (a hand MuJoCo cannot load, missing configurations) raises."""
    from ..simulate import (
        SIMULATION_FAILURES,
        SimulationDivergedError,
        _first_line,
        hand_and_object_for,
    )

    params = params or MujocoParameters()
    require_mujoco()
    if result is not None:
        hand, obj = hand_and_object_for(result, hand, obj)
    elif hand is None or obj is None or grasps is None:
        raise InvalidParameterError("without a PlanResult, give hand, obj and grasps")
    hand = hand if isinstance(hand, HandDescription) else load_hand(hand)
    obj = obj if isinstance(obj, GraspObject) else load_object(obj)
    todo = list(result.grasps if grasps is None else grasps)
    out = []
    for k, grasp in enumerate(todo, start=1):
        wall0 = time.perf_counter()
        try:
            out.append(verify_mujoco_grasp(hand, obj, grasp, params, hand_model=hand_model))
        except SIMULATION_FAILURES as error:
            if isinstance(error, DrakeGraspError) and not isinstance(
                error, SimulationDivergedError
            ):
                raise
            out.append(
                _failed(
                    hand,
                    grasp,
                    params,
                    f"simulation failed: {_first_line(error)}",
                    time.perf_counter() - wall0,
                )
            )
        if progress is not None:
            progress(k, len(todo))
    return out


def _failed(
    hand: HandDescription, grasp: Any, params: MujocoParameters, reason: str, seconds: float
) -> VerificationResult:
    """A failed result for a grasp whose simulation could not run (``reason``)."""
    n, nj = len(grasp.fingers), len(hand.joint_names)

    def phase(label: str) -> DirectionResult:
        return DirectionResult.not_simulated(label, reason, nj, n)

    return VerificationResult(
        passed=False,
        reason=reason,
        settle=phase("close"),
        directions=tuple(phase(d) for d in params.directions),
        fingers=tuple(grasp.fingers),
        joint_names=tuple(hand.joint_names),
        X_W_root=np.asarray(grasp.X_W_root, float),
        initial_penetration=math.nan,
        max_penetration=math.nan,
        squeeze_force=0.0,
        force_magnitude=math.nan,
        squeeze_forces=np.zeros((n, 3)),
        squeeze_limit="",
        friction=params.friction,
        contact_model="none",
        grasp_rank=int(getattr(grasp, "rank", -1)),
        timed_out=False,
        seconds=seconds,
        cpu_seconds=0.0,
        params={"engine": "mujoco", **params.to_dict()},
        mode=MODE,
        disturbance=DISTURBANCE,
    )
