"""Contact-wrench optimization (METHOD part B): contact forces in Lorentz friction cones that hold
the object against gravity and a set of disturbance wrenches, with the smallest largest normal
force, and the largest disturbance scale a force limit allows.

A pure module: it takes contact points, outward normals, friction, the object's mass and CoG and
knows nothing of hands or plants. Everything here is ours (METHOD B, "Contact-wrench
optimization"); the article (part A) only tests force closure.

Conventions (world frame throughout):

* ``points`` (n, 3) contact points p_i, ``normals`` (n, 3) **outward** unit normals n_i of the
  object; a finger pushes into the object, i.e. along -n_i.
* A contact force f_i is the force the finger applies to the object. Its normal part is
  f_n,i = -n_i . f_i >= 0 and its tangential part f_t,i = f_i + f_n,i n_i must satisfy the
  Lorentz (second-order) friction cone ||f_t,i|| <= mu_i f_n,i. Optionally (soft fingers) a
  torsional moment m_i n_i about the normal with |m_i| <= gamma f_n,i, gamma =
  ``torsional_friction`` in metres.
* An external wrench w_k = [force; torque] (6,) acts on the object, expressed at the CoG c. The
  contact forces hold it when

      sum_i [f_i; (p_i - c) x f_i + m_i n_i] + w_k = 0.

  Gravity along direction d is w = [m g d; 0].

The program (one joint second-order-cone program over all K load cases, solved by Clarabel
through Drake's MathematicalProgram, SCS as fallback): variables f_{k,i} for every load case k
and contact i, equilibrium for every k, a friction cone for every (k, i), and minimize t subject
to f_n,{k,i} <= t. Its optimum t* is the smallest force limit with which every load case can be
held (each on its own, not all at once).

Infeasibility, time-outs and numerical failures are results (:class:`WrenchResult` with
``feasible=False`` and a plain-language ``reason``), never exceptions; invalid input raises
:class:`~drake_grasp.errors.InvalidParameterError`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    MathematicalProgramResult,
    ScsSolver,
    SolutionResult,
    SolverOptions,
)

from .errors import InvalidParameterError

#: Standard gravity [m/s^2].
STANDARD_GRAVITY = 9.81

#: Default lever arm [m] that turns the weight m g into the disturbance torques m g * arm.
DEFAULT_TORQUE_ARM = 0.02

SOLVERS: tuple[str, ...] = ("clarabel", "scs")

_AXES = ("x", "y", "z")


# ----------------------------------------------------------------------------------------------
# Load cases
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DisturbanceSet:
    """K external wrenches on the object, each a load case held on its own.

    Attributes:
        wrenches: (K, 6) [force; torque] at the object's CoG in the world frame, in N and N m.
            Contact forces f_i at points p_i hold case k when
            sum_i [f_i; (p_i - c) x f_i] + wrenches[k] = 0.
        labels: K names, e.g. ``"gravity -z"`` (gravity pointing along -z) or ``"torque +x"``.
    """

    wrenches: np.ndarray
    labels: tuple[str, ...]

    def __post_init__(self) -> None:
        wrenches = np.array(self.wrenches, dtype=float)
        if wrenches.ndim == 1 and wrenches.shape == (6,):
            wrenches = wrenches[None, :]
        if wrenches.ndim != 2 or wrenches.shape[1] != 6 or wrenches.shape[0] == 0:
            raise InvalidParameterError(
                f"load wrenches must be a (K, 6) array [force; torque] with K >= 1, "
                f"got shape {np.shape(self.wrenches)}"
            )
        if not np.all(np.isfinite(wrenches)):
            raise InvalidParameterError("load wrenches contain NaN or infinite values")
        zero = np.flatnonzero(np.abs(wrenches).max(axis=1) == 0.0)
        if zero.size:
            raise InvalidParameterError(
                f"load case(s) {zero.tolist()} are zero wrenches (always held): remove them"
            )
        labels = tuple(str(label) for label in self.labels)
        if len(labels) != wrenches.shape[0]:
            raise InvalidParameterError(
                f"{wrenches.shape[0]} load wrenches but {len(labels)} labels"
            )
        wrenches.setflags(write=False)
        object.__setattr__(self, "wrenches", wrenches)
        object.__setattr__(self, "labels", labels)

    @classmethod
    def from_wrenches(
        cls, wrenches: np.ndarray, labels: Sequence[str] | None = None
    ) -> DisturbanceSet:
        """A set from a (K, 6) array; labels default to ``"load 0"``, ``"load 1"``, ..."""
        wrenches = np.atleast_2d(np.asarray(wrenches, dtype=float))
        if labels is None:
            labels = [f"load {k}" for k in range(wrenches.shape[0])]
        return cls(wrenches, tuple(labels))

    def __len__(self) -> int:
        return int(self.wrenches.shape[0])

    def __add__(self, other: DisturbanceSet) -> DisturbanceSet:
        """The union of two sets (rows of ``self`` first)."""
        if not isinstance(other, DisturbanceSet):
            return NotImplemented
        return DisturbanceSet(
            np.vstack([self.wrenches, other.wrenches]), self.labels + other.labels
        )

    def scaled(self, factor: float) -> DisturbanceSet:
        """Every wrench multiplied by ``factor`` > 0."""
        if not (math.isfinite(factor) and factor > 0):
            raise InvalidParameterError(f"scale factor must be finite and > 0, got {factor}")
        return DisturbanceSet(self.wrenches * factor, self.labels)


#: Alias: a set of load cases.
LoadCases = DisturbanceSet


def _check_positive(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name} must be a number, got {value!r}") from exc
    if not (math.isfinite(value) and value > 0):
        raise InvalidParameterError(f"{name} must be finite and > 0, got {value}")
    return value


def _directions(directions: str) -> list[tuple[str, np.ndarray]]:
    if directions == "all6":
        out = []
        for axis, name in enumerate(_AXES):
            for sign, symbol in ((1.0, "+"), (-1.0, "-")):
                d = np.zeros(3)
                d[axis] = sign
                out.append((f"{symbol}{name}", d))
        return out
    if directions == "down":
        return [("-z", np.array([0.0, 0.0, -1.0]))]
    raise InvalidParameterError(f"directions must be 'all6' or 'down', got {directions!r}")


def gravity_load_cases(
    mass: float, g: float = STANDARD_GRAVITY, directions: str = "all6"
) -> DisturbanceSet:
    """Gravity m g along each of +x, -x, +y, -y, +z, -z (``"all6"``) or only -z (``"down"``).

    Case "gravity d" is the wrench [m g d; 0] at the CoG: the object's weight if gravity pointed
    along d (equivalently, the hand holding the object in any of six orientations).
    """
    mass = _check_positive("mass", mass)
    g = _check_positive("g", g)
    cases = _directions(directions)
    wrenches = np.array([np.concatenate([mass * g * d, np.zeros(3)]) for _, d in cases])
    return DisturbanceSet(wrenches, tuple(f"gravity {name}" for name, _ in cases))


def disturbance_set(
    mass: float,
    g: float = STANDARD_GRAVITY,
    torque_arm: float = DEFAULT_TORQUE_ARM,
    directions: str = "all6",
) -> DisturbanceSet:
    """The gravity load cases plus six pure torques +-m g ``torque_arm`` about x, y and z.

    Each torque case is the wrench [0; +-m g a e_axis] (the weight acting ``torque_arm`` = a
    metres off the CoG, without the force), held on its own like every other case.
    """
    torque_arm = _check_positive("torque_arm", torque_arm)
    gravity = gravity_load_cases(mass, g, directions)
    moment = float(mass) * float(g) * torque_arm
    wrenches, labels = [], []
    for name, d in _directions("all6"):
        wrenches.append(np.concatenate([np.zeros(3), moment * d]))
        labels.append(f"torque {name}")
    return gravity + DisturbanceSet(np.array(wrenches), tuple(labels))


def held_load_set(
    mass: float,
    push_factor: float = 1.0,
    g: float = STANDARD_GRAVITY,
    torque_arm: float = DEFAULT_TORQUE_ARM,
    down: Sequence[float] = (0.0, 0.0, -1.0),
    cases: str = "net",
    shake: float = 0.0,
    shake_axes: Sequence[Sequence[float]] | None = None,
) -> DisturbanceSet:
    """The loads of the physics verification **[ours]**: the weight m g along ``down`` (the
    object frame's -z by default; the world's -z seen from the object when it rests in a
    scene) alone; then, with ``cases="net"`` (the hold test's convention,
    :data:`drake_grasp.simulate.DISTURBANCE_CONVENTION`: gravity turned to each axis), a net
    force of ``push_factor`` m g along each of +x, -x, +y, -y, +z, -z; with
    ``cases="weight_plus_push"``, the weight plus a push of ``push_factor`` m g along each
    axis (a case where the push cancels the weight is left out: nothing to hold); in both, the
    weight plus each of the six torques +-m g ``torque_arm``. With ``shake`` > 0 (m/s^2), also
    the weight plus m ``shake`` along each of +-``shake_axes`` (rows: the shake's x, y, z
    directions in the object frame; by default the object's axes): the pick test's lift and
    shake, which accelerate the object along the world's axes with gravity kept down. A case
    equal to the weight is not repeated.

    Why "net" for the hold test: with the weight plus a push, no case pulls the object up
    out of the hand (the +z push cancels the weight), which the hold test's +z case does with
    m g (measured: three-finger grasps of the four-finger hand on a light cup, contacts on a
    horizontal ring of its wall, turned 36-67 degrees along +z and the sideways cases, whose
    net force m g sideways is the weight plus m g up). A plan in a scene is checked by both
    tests, so the planner gives it "net" plus the shake (issue 13): the weight plus a push
    would ask for 2 m g along -z, which neither test applies, and leave out the +z pull.
    """
    mass = _check_positive("mass", mass)
    g = _check_positive("g", g)
    torque_arm = _check_positive("torque_arm", torque_arm)
    if not (math.isfinite(push_factor) and push_factor >= 0):
        raise InvalidParameterError(f"push_factor must be finite and >= 0, got {push_factor}")
    if cases not in ("net", "weight_plus_push"):
        raise InvalidParameterError(f"cases must be 'net' or 'weight_plus_push', got {cases!r}")
    if not (math.isfinite(shake) and shake >= 0):
        raise InvalidParameterError(f"shake must be finite and >= 0 m/s^2, got {shake}")
    axes = np.eye(3) if shake_axes is None else np.asarray(shake_axes, float)
    if axes.shape != (3, 3) or not np.all(np.isfinite(axes)):
        raise InvalidParameterError(
            f"shake_axes must be 3 x 3 (x, y, z directions), got {axes.shape}"
        )
    if np.any(np.linalg.norm(axes, axis=1) == 0):
        raise InvalidParameterError("shake_axes must be non-zero directions")
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    down = np.asarray(down, float).reshape(3)
    if not (np.all(np.isfinite(down)) and np.linalg.norm(down) > 0):
        raise InvalidParameterError(f"down must be a non-zero direction, got {down}")
    weight = np.concatenate([mass * g * down / np.linalg.norm(down), np.zeros(3)])
    wrenches, labels = [weight], ["gravity -z"]
    for name, d in _directions("all6"):
        push = np.concatenate([push_factor * mass * g * d, np.zeros(3)])
        wrench = push if cases == "net" else weight + push
        if np.abs(wrench).max() <= 1e-12 * mass * g:  # a push cancelling the weight is held
            continue
        if np.allclose(wrench, weight, rtol=0.0, atol=1e-12 * mass * g):
            continue  # the weight again
        wrenches.append(wrench)
        labels.append(f"net {name}" if cases == "net" else f"gravity -z + push {name}")
    if shake > 0:
        for axis, name in zip(axes, _AXES, strict=True):
            for sign, symbol in ((1.0, "+"), (-1.0, "-")):
                wrench = weight + np.concatenate([sign * mass * shake * axis, np.zeros(3)])
                wrenches.append(wrench)
                labels.append(f"gravity -z + shake {symbol}{name}")
    for name, d in _directions("all6"):
        wrenches.append(weight + np.concatenate([np.zeros(3), mass * g * torque_arm * d]))
        labels.append(f"gravity -z + torque {name}")
    return DisturbanceSet(np.array(wrenches), tuple(labels))


# ----------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WrenchResult:
    """Outcome of :func:`optimize_contact_forces`.

    Attributes:
        feasible: every load case can be held with finite contact forces (and the solver
            proved it).
        status: ``"optimal"``, ``"infeasible"``, ``"unbounded"``, ``"time limit"`` or
            ``"numerical failure"``.
        reason: plain language; for infeasible results, which load case(s) cannot be held and
            why; for feasible ones, a one-line summary.
        labels: (K,) load-case labels.
        load_feasible: (K,) whether each load case can be held (all True when feasible; after an
            infeasible joint program, from solving the cases one by one).
        forces: (K, n, 3) contact force f_{k,i} applied by finger i to the object in case k, N
            (NaN for cases that cannot be held or were not solved).
        normal_forces: (K, n) f_n,{k,i} = -n_i . f_{k,i} >= 0.
        torsional_moments: (K, n) m_{k,i} about n_i (zeros without torsional friction).
        max_normal_force: the optimum t* = the largest normal force over every case and finger
            (inf if some case cannot be held, NaN after a time-out or numerical failure).
        finger_max_normal_force: (n,) each finger's largest normal force over the cases it holds.
        margin: the largest s >= 0 such that s times every load case is held with every normal
            force <= ``force_limit``; None without a limit. s = force_limit / t* (the program
            is positively homogeneous); 0 if some case cannot be held.
        force_limit: the limit the margin refers to (None without one).
        solver: the solver that produced the answer (``"Clarabel"`` or ``"SCS"``).
        solve_time: seconds spent in solver calls (wall clock, all calls).
        total_time: seconds for the whole call, building and diagnosis included.
    """

    feasible: bool
    status: str
    reason: str
    labels: tuple[str, ...]
    load_feasible: tuple[bool, ...]
    forces: np.ndarray
    normal_forces: np.ndarray
    torsional_moments: np.ndarray
    max_normal_force: float
    finger_max_normal_force: np.ndarray
    margin: float | None
    force_limit: float | None
    solver: str
    solve_time: float
    total_time: float = field(default=0.0)

    @property
    def infeasible_loads(self) -> tuple[str, ...]:
        """Labels of the load cases that cannot be held."""
        return tuple(lab for lab, ok in zip(self.labels, self.load_feasible, strict=True) if not ok)


@dataclass(frozen=True)
class MarginResult:
    """Outcome of :func:`wrench_margin`.

    Attributes:
        margin: the largest scale s >= 0 such that s times every load case can be held with every
            normal force <= ``force_limit`` (finite; s >= 1: the whole set is held within the
            limit; 0: some case cannot be held at all). NaN after a time-out or numerical
            failure.
        status, reason, solver, solve_time: as in :class:`WrenchResult`.
        forces: (K, n, 3) contact forces holding s times each load case.
        force_limit: the limit used.
    """

    margin: float
    status: str
    reason: str
    forces: np.ndarray
    force_limit: float
    solver: str
    solve_time: float

    def __float__(self) -> float:
        return float(self.margin)


# ----------------------------------------------------------------------------------------------
# Input
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Contacts:
    """Validated contacts with tangent bases, in scaled units (see :func:`_prepare`)."""

    points: np.ndarray  # (n, 3)
    normals: np.ndarray  # (n, 3) unit, outward
    tangents: np.ndarray  # (n, 2, 3)
    mu: np.ndarray  # (n,)
    com: np.ndarray  # (3,)
    gamma: float  # torsional friction [m]
    length: float  # torque rows are divided by this [m]

    @property
    def n(self) -> int:
        return int(self.points.shape[0])

    @property
    def nz(self) -> int:
        """Variables per contact and load case: [f_n, b1, b2(, m')]."""
        return 4 if self.gamma > 0 else 3


def _array(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name} must be numeric, got {value!r}") from exc
    if arr.ndim != len(shape) or any(
        s is not None and a != s for a, s in zip(arr.shape, shape, strict=True)
    ):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise InvalidParameterError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(f"{name} contains NaN or infinite values")
    return arr


def _prepare(
    points: np.ndarray,
    normals: np.ndarray,
    com: np.ndarray,
    friction: float | np.ndarray,
    torsional_friction: float,
) -> _Contacts:
    points = _array("points", points, (None, 3))
    n = points.shape[0]
    if n == 0:
        raise InvalidParameterError("points must hold at least one contact, got none")
    normals = _array("normals", normals, (n, 3))
    com = _array("com", com, (3,))
    norms = np.linalg.norm(normals, axis=1)
    bad = np.flatnonzero(norms < 1e-9)
    if bad.size:
        raise InvalidParameterError(f"normals {bad.tolist()} are zero vectors")
    normals = normals / norms[:, None]
    mu = np.asarray(friction, dtype=float)
    if mu.ndim == 0:
        mu = np.full(n, float(mu))
    if mu.shape != (n,):
        raise InvalidParameterError(
            f"friction must be a scalar or one coefficient per contact ({n}), got shape {mu.shape}"
        )
    if not np.all(np.isfinite(mu)) or np.any(mu < 0):
        raise InvalidParameterError(f"friction coefficient mu must be finite and >= 0, got {mu}")
    gamma = float(torsional_friction)
    if not (math.isfinite(gamma) and gamma >= 0):
        raise InvalidParameterError(
            f"torsional_friction must be finite and >= 0 (metres), got {torsional_friction}"
        )
    # Tangent basis: t1 perpendicular to n and to the axis least aligned with it, t2 = n x t1.
    axis = np.eye(3)[np.argmin(np.abs(normals), axis=1)]
    t1 = np.cross(normals, axis)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(normals, t1)
    arms = points - com
    length = float(max(np.linalg.norm(arms, axis=1).max(), 1e-3))
    return _Contacts(points, normals, np.stack([t1, t2], axis=1), mu, com, gamma, length)


def _loads(loads: DisturbanceSet | np.ndarray | None, mass: float) -> DisturbanceSet:
    if loads is None:
        return gravity_load_cases(mass)
    if isinstance(loads, DisturbanceSet):
        return loads
    return DisturbanceSet.from_wrenches(loads)


def _check_solver(solver: str) -> str:
    solver = str(solver).lower()
    if solver not in SOLVERS:
        raise InvalidParameterError(f"solver must be one of {SOLVERS}, got {solver!r}")
    return solver


# ----------------------------------------------------------------------------------------------
# Program
# ----------------------------------------------------------------------------------------------


def _grasp_block(c: _Contacts, torque: bool = True) -> np.ndarray:
    """(6, n nz) map from the per-contact variables [f_n, b1, b2(, m')] to the scaled wrench
    [f; tau / L]: f = -f_n n + mu (b1 t1 + b2 t2), tau = r x f + L m' n. With ||b|| <= f_n the
    cone is ||f_t|| <= mu f_n, and |m'| <= (gamma / L) f_n the torsional limit."""
    n, nz = c.n, c.nz
    dirs = np.zeros((n, nz, 3))
    dirs[:, 0] = -c.normals
    dirs[:, 1] = c.mu[:, None] * c.tangents[:, 0]
    dirs[:, 2] = c.mu[:, None] * c.tangents[:, 1]
    block = np.zeros((6, n, nz))
    block[:3] = np.moveaxis(dirs, -1, 0)
    arms = (c.points - c.com) / c.length
    block[3:] = np.moveaxis(np.cross(arms[:, None, :], dirs), -1, 0)
    if nz == 4:
        block[:3, :, 3] = 0.0
        block[3:, :, 3] = c.normals.T
    block = block.reshape(6, n * nz)
    return block if torque else block[:3]


def _csc(
    rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, shape: tuple[int, int]
) -> sp.csc_matrix:
    """A sparse matrix from triplets (zeros dropped)."""
    keep = vals != 0
    return sp.csc_matrix((vals[keep], (rows[keep], cols[keep])), shape=shape)


def _build(
    c: _Contacts,
    wrenches: np.ndarray,
    *,
    mode: str,
    limit: float | None = None,
    torque: bool = True,
) -> tuple[MathematicalProgram, np.ndarray, object]:
    """The joint program over the (scaled) load cases ``wrenches`` (K, 6).

    mode ``"min_force"``: minimize t with f_n <= t; mode ``"max_scale"``: maximize s with
    f_n <= ``limit`` and s w_k on the right-hand side. ``torque=False`` drops the moment
    equations (used to diagnose infeasibility).
    """
    K, n, nz = wrenches.shape[0], c.n, c.nz
    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(K * n * nz, "z")
    extra = prog.NewContinuousVariables(1, "t" if mode == "min_force" else "s")
    Z = z.reshape(K, n, nz)  # object array, for building only
    block = _grasp_block(c, torque)
    rows = block.shape[0]
    scaled = wrenches.copy()
    scaled[:, 3:] /= c.length
    rhs = -scaled[:, :rows].ravel()
    count = K * n
    nvar = count * nz
    # Block-diagonal equilibrium matrix: load case k uses rows k*rows.. and columns k*n*nz..
    kk, rr, cc = np.meshgrid(np.arange(K), np.arange(rows), np.arange(n * nz), indexing="ij")
    eq_rows, eq_cols = (kk * rows + rr).ravel(), (kk * n * nz + cc).ravel()
    eq_vals = np.broadcast_to(block, (K, rows, n * nz)).ravel()
    if mode == "min_force":
        A = _csc(eq_rows, eq_cols, eq_vals, (K * rows, nvar))
        prog.AddLinearEqualityConstraint(A, rhs, z)
    else:
        # [G, w] [z; s] = 0
        A = _csc(
            np.concatenate([eq_rows, np.arange(K * rows)]),
            np.concatenate([eq_cols, np.full(K * rows, nvar)]),
            np.concatenate([eq_vals, -rhs]),
            (K * rows, nvar + 1),
        )
        prog.AddLinearEqualityConstraint(A, np.zeros(K * rows), np.concatenate([z, extra]))
    eye = np.eye(3)
    zero = np.zeros(3)
    for k in range(K):
        for i in range(n):
            prog.AddLorentzConeConstraint(eye, zero, Z[k, i, :3])
    fn = Z[:, :, 0].ravel()
    idx = np.arange(count)
    if nz == 4:
        # |m'| <= (gamma / L) f_n  <=>  (gamma / L) f_n - m' >= 0 and (gamma / L) f_n + m' >= 0.
        g = c.gamma / c.length
        m = Z[:, :, 3].ravel()
        A_t = _csc(
            np.concatenate([idx, idx, idx + count, idx + count]),
            np.concatenate([idx, idx + count, idx, idx + count]),
            np.concatenate([np.full(count, g), -np.ones(count), np.full(count, g), np.ones(count)]),
            (2 * count, 2 * count),
        )
        prog.AddLinearConstraint(
            A_t, np.zeros(2 * count), np.full(2 * count, np.inf), np.concatenate([fn, m])
        )
    if mode == "min_force":
        # t - f_n >= 0 for every (k, i)
        A_t = _csc(
            np.concatenate([idx, idx]),
            np.concatenate([np.zeros(count, int), idx + 1]),
            np.concatenate([np.ones(count), -np.ones(count)]),
            (count, count + 1),
        )
        prog.AddLinearConstraint(
            A_t, np.zeros(count), np.full(count, np.inf), np.concatenate([extra, fn])
        )
        prog.AddLinearCost(np.array([1.0]), 0.0, extra)
    else:
        prog.AddBoundingBoxConstraint(0.0, float(limit), fn)
        prog.AddBoundingBoxConstraint(0.0, np.inf, extra)
        prog.AddLinearCost(np.array([-1.0]), 0.0, extra)
    return prog, z, extra


def _values(result: MathematicalProgramResult, z: np.ndarray, c: _Contacts) -> np.ndarray:
    """(K, n, nz) solution values of the flat variable vector ``z``."""
    return np.asarray(result.GetSolution(z)).reshape(-1, c.n, c.nz)


@dataclass
class _Outcome:
    kind: str  # optimal | infeasible | unbounded | time limit | numerical failure
    solver: str
    seconds: float
    result: MathematicalProgramResult | None
    detail: str = ""


_CLARABEL_KIND = {
    "Solved": "optimal",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded",
    "MaxTime": "time limit",
    "MaxIterations": "numerical failure",
}


def _solve_clarabel(prog: MathematicalProgram, seconds: float) -> _Outcome:
    options = SolverOptions()
    options.SetOption(ClarabelSolver.id(), "time_limit", float(seconds))
    start = time.perf_counter()
    result = ClarabelSolver().Solve(prog, None, options)
    elapsed = time.perf_counter() - start
    status = result.get_solver_details().status
    kind = _CLARABEL_KIND.get(status, "numerical failure")
    if kind == "numerical failure" and status == "AlmostSolved":
        kind = "almost"
    return _Outcome(kind, "Clarabel", elapsed, result, f"Clarabel status {status}")


def _solve_scs(prog: MathematicalProgram, seconds: float) -> _Outcome:
    options = SolverOptions()
    options.SetOption(ScsSolver.id(), "time_limit_secs", float(seconds))
    start = time.perf_counter()
    result = ScsSolver().Solve(prog, None, options)
    elapsed = time.perf_counter() - start
    code = result.get_solution_result()
    scs_status = result.get_solver_details().scs_status
    if code == SolutionResult.kSolutionFound:
        kind = "optimal"
        if scs_status != 1:  # 2 = SCS_SOLVED_INACCURATE
            scs_status = f"{scs_status} (solved inaccurate)"
    elif code == SolutionResult.kInfeasibleConstraints:
        kind = "infeasible"
    elif code in (SolutionResult.kUnbounded, SolutionResult.kDualInfeasible):
        kind = "unbounded"
    elif time.perf_counter() - start >= seconds:
        kind = "time limit"
    else:
        kind = "numerical failure"
    return _Outcome(kind, "SCS", elapsed, result, f"SCS status code {scs_status}")


def _solve(prog: MathematicalProgram, solver: str, deadline: float) -> _Outcome:
    """Solve with Clarabel (SCS if Clarabel is unavailable or fails numerically), within the
    time left before ``deadline``; never raises for solver trouble."""
    remaining = deadline - time.perf_counter()
    if remaining <= 0:
        return _Outcome("time limit", solver, 0.0, None, "no time left before solving")
    use_clarabel = solver == "clarabel" and ClarabelSolver().available()
    if use_clarabel:
        first = _solve_clarabel(prog, remaining)
        if first.kind not in ("numerical failure", "almost"):
            return first
        remaining = deadline - time.perf_counter()
        if remaining <= 0 or not ScsSolver().available():
            if first.kind == "almost":
                first.kind = "optimal"
            return first
        second = _solve_scs(prog, remaining)
        second.seconds += first.seconds
        if second.kind in ("optimal", "infeasible", "unbounded"):
            second.detail = f"{first.detail}; SCS fallback: {second.detail}"
            return second
        if first.kind == "almost":
            first.kind = "optimal"
            first.seconds = second.seconds
            first.detail += " (reduced accuracy)"
            return first
        second.detail = f"{first.detail}; SCS fallback: {second.detail}"
        return second
    return _solve_scs(prog, remaining)


def _forces(c: _Contacts, values: np.ndarray, scale: float) -> tuple[np.ndarray, ...]:
    """(K, n, nz) variable values -> forces (K, n, 3), normal forces, torsional moments."""
    fn = values[..., 0]
    b = values[..., 1:3] * c.mu[None, :, None]
    forces = -fn[..., None] * c.normals + np.einsum("kij,ijx->kix", b, c.tangents)
    moments = values[..., 3] * c.length if c.nz == 4 else np.zeros_like(fn)
    return forces * scale, fn * scale, moments * scale


# ----------------------------------------------------------------------------------------------
# Diagnosis
# ----------------------------------------------------------------------------------------------


def _direction_name(d: np.ndarray) -> str:
    d = d / np.linalg.norm(d)
    axis = int(np.argmax(np.abs(d)))
    if abs(d[axis]) > 1.0 - 1e-9:
        return ("+" if d[axis] > 0 else "-") + _AXES[axis]
    return "(" + ", ".join(f"{v:.2f}" for v in d) + ")"


def _axis_name(d: np.ndarray) -> str:
    """An undirected line's direction: ``"x"`` or a unit vector with its sign fixed."""
    d = d / np.linalg.norm(d)
    axis = int(np.argmax(np.abs(d)))
    if abs(d[axis]) > 1.0 - 1e-9:
        return _AXES[axis]
    return _direction_name(d if d[axis] > 0 else -d)


def _why(
    c: _Contacts,
    wrench: np.ndarray,
    label: str,
    solver: str,
    deadline: float,
    spent: list[float],
) -> str:
    """Plain-language reason why load case ``wrench`` (6,, scaled) cannot be held; seconds
    spent in the solver are appended to ``spent``."""
    force = -wrench[:3]  # the net force the contacts must produce
    fnorm = float(np.linalg.norm(force))
    no_friction = bool(np.all(c.mu == 0))
    if fnorm > 0:
        d = force / fnorm
        along = -c.normals @ d  # how much each push is along d
        tangential = np.linalg.norm(d - (c.normals @ d)[:, None] * c.normals, axis=1)
        best = along + c.mu * tangential  # the cone's largest component along d, per unit f_n
        need = f"a net force along {_direction_name(d)}"
        if no_friction and np.all(np.abs(along) < 1e-6):
            return (
                f"cannot hold {label}: with mu = 0 every force is along a normal and all "
                f"normals are perpendicular to {_axis_name(d)}, so no force can oppose "
                f"the load"
            )
        if np.all(best <= 1e-9):
            return (
                f"cannot hold {label}: it needs {need}, but every contact's friction cone "
                f"points away from it (the contacts are all on one side)"
            )
        prog, _, _ = _build(c, wrench[None, :], mode="min_force", torque=False)
        outcome = _solve(prog, solver, deadline)
        spent.append(outcome.seconds)
        if outcome.kind == "infeasible":
            what = "with mu = 0 the normal pushes" if no_friction else "the friction cones"
            return f"cannot hold {label}: {what} cannot add up to {need}"
        if outcome.kind != "optimal":
            return f"cannot hold {label} (diagnosis stopped: {outcome.kind})"
    arms = c.points - c.com
    if c.gamma == 0 and c.n >= 2:
        spread = arms - arms[0]
        _, sv, vt = np.linalg.svd(spread)
        axis = vt[0]
        # The load's moment about the line through the contacts, which they cannot oppose.
        moment = axis @ (wrench[3:] + np.cross(c.com - c.points[0], wrench[:3]))
        line = sv[1] <= 1e-9 * max(sv[0], 1e-12) and sv[0] > 0
        if line and abs(moment) > 1e-9 * max(np.abs(wrench).max(), 1e-12):
            return (
                f"cannot hold {label}: point contacts on one line (no torsional friction) "
                f"cannot resist the torque about the line through the contacts "
                f"(along {_axis_name(axis)})"
            )
    return (
        f"cannot hold {label}: the contact forces can balance its force but not its "
        f"torque about the CoG"
    )


# ----------------------------------------------------------------------------------------------
# Public functions
# ----------------------------------------------------------------------------------------------


def optimize_contact_forces(
    points: np.ndarray,
    normals: np.ndarray,
    mass: float,
    com: np.ndarray,
    friction: float | np.ndarray,
    *,
    loads: DisturbanceSet | np.ndarray | None = None,
    torsional_friction: float = 0.0,
    max_normal_force: float | None = None,
    time_limit: float = 1.0,
    solver: str = "clarabel",
) -> WrenchResult:
    """Contact forces that hold every load case with the smallest largest normal force
    (METHOD B, contact-wrench optimization).

    Solves one joint second-order-cone program over all K load cases: variables f_{k,i} (and
    torsional moments m_{k,i} if ``torsional_friction`` > 0), equilibrium
    sum_i [f_{k,i}; (p_i - c) x f_{k,i} + m_{k,i} n_i] + w_k = 0 for every k, Lorentz friction
    cones ||f_t|| <= mu f_n with f_n = -n_i . f_{k,i} >= 0, |m| <= gamma f_n, and minimizes t
    subject to f_n,{k,i} <= t. Clarabel solves it (SCS if Clarabel is unavailable or fails
    numerically). When the joint program is infeasible, the cases are solved one by one to name
    the culprits and say why.

    Args:
        points: (n, 3) contact points [m].
        normals: (n, 3) OUTWARD normals of the object (normalized here; must be non-zero).
        mass: object mass [kg] > 0 (for the default loads).
        com: (3,) the object's CoG c.
        friction: Coulomb mu >= 0, a scalar or one per contact.
        loads: the load cases; default ``gravity_load_cases(mass, directions="all6")``.
        torsional_friction: gamma [m] >= 0, soft-finger torsional limit |m| <= gamma f_n.
        max_normal_force: a per-finger normal-force limit [N]; when given, ``margin`` =
            max_normal_force / t*, the largest scale of the whole set held within the limit
            (equal to :func:`wrench_margin`). Without it ``margin`` is None: there is no
            hand-independent force limit to default to.
        time_limit: seconds for the whole call (every solve gets what is left); a time-out is a
            result with status ``"time limit"``.
        solver: ``"clarabel"`` (SCS fallback) or ``"scs"``.

    Returns:
        A :class:`WrenchResult`; infeasible, unbounded, timed-out and failed programs are
        results with a reason, never exceptions.

    Raises:
        InvalidParameterError: bad shapes, NaN, zero normals, mu < 0, mass <= 0, ...
    """
    start = time.perf_counter()
    mass = _check_positive("mass", mass)
    time_limit = _check_positive("time_limit", time_limit)
    solver = _check_solver(solver)
    limit = (
        None if max_normal_force is None else _check_positive("max_normal_force", max_normal_force)
    )
    c = _prepare(points, normals, com, friction, torsional_friction)
    cases = _loads(loads, mass)
    K, n = len(cases), c.n
    deadline = start + time_limit
    # Scale the wrenches to O(1) for the solver; the program is homogeneous.
    scale = float(np.abs(cases.wrenches).max())
    wrenches = cases.wrenches / scale

    prog, Z, _ = _build(c, wrenches, mode="min_force")
    outcome = _solve(prog, solver, deadline)
    solve_time = outcome.seconds
    nan3 = np.full((K, n, 3), np.nan)
    nan2 = np.full((K, n), np.nan)

    def finish(**kw: object) -> WrenchResult:
        for key in ("forces", "normal_forces", "torsional_moments", "finger_max_normal_force"):
            np.asarray(kw[key]).setflags(write=False)
        return WrenchResult(
            labels=cases.labels,
            force_limit=limit,
            solver=outcome.solver,
            solve_time=solve_time,
            total_time=time.perf_counter() - start,
            **kw,
        )

    if outcome.kind == "optimal":
        forces, fn, moments = _forces(c, _values(outcome.result, Z, c), scale)
        fn = np.maximum(fn, 0.0)
        t_star = float(fn.max())
        per_case = fn.max(axis=1)
        worst = int(np.argmax(per_case))
        reason = (
            f"holds all {K} load case(s); largest normal force {t_star:.4g} N "
            f"({cases.labels[worst]})"
        )
        margin = None
        if limit is not None:
            margin = limit / t_star if t_star > 0 else math.inf
            reason += f"; margin {margin:.3g} at a {limit:.4g} N limit"
            if margin < 1:
                reason += " (the limit is too low for the whole set)"
        detail = (
            "" if outcome.detail.startswith("Clarabel status Solved") else (f" [{outcome.detail}]")
        )
        return finish(
            feasible=True,
            status="optimal",
            reason=reason + detail,
            load_feasible=(True,) * K,
            forces=forces,
            normal_forces=fn,
            torsional_moments=moments,
            max_normal_force=t_star,
            finger_max_normal_force=fn.max(axis=0),
            margin=margin,
        )

    if outcome.kind != "infeasible":
        why = {
            "time limit": f"the solver did not finish within time_limit = {time_limit:g} s",
            "unbounded": "the solver reports the program unbounded (it should not be: check "
            "the input)",
            "numerical failure": "the solver failed numerically",
        }[outcome.kind]
        return finish(
            feasible=False,
            status=outcome.kind,
            reason=f"{why} ({outcome.detail})",
            load_feasible=(False,) * K,
            forces=nan3,
            normal_forces=nan2,
            torsional_moments=nan2.copy(),
            max_normal_force=math.nan,
            finger_max_normal_force=np.full(n, np.nan),
            margin=None if limit is None else math.nan,
        )

    # Infeasible: find the culprits by solving the load cases one by one.
    forces, fn, moments = nan3.copy(), nan2.copy(), nan2.copy()
    ok: list[bool] = []
    reasons: list[str] = []
    unknown: list[str] = []
    for k in range(K):
        prog_k, Z_k, _ = _build(c, wrenches[k : k + 1], mode="min_force")
        single = _solve(prog_k, solver, deadline)
        solve_time += single.seconds
        if single.kind == "optimal":
            f, f_n, m = _forces(c, _values(single.result, Z_k, c), scale)
            forces[k], fn[k], moments[k] = f[0], np.maximum(f_n[0], 0.0), m[0]
            ok.append(True)
        elif single.kind == "infeasible":
            ok.append(False)
            spent: list[float] = []
            reasons.append(_why(c, wrenches[k], cases.labels[k], solver, deadline, spent))
            solve_time += sum(spent)
        else:
            ok.append(False)
            unknown.append(f"{cases.labels[k]} ({single.kind})")
    if reasons:
        reason = "; ".join(reasons)
    else:
        reason = (
            "the joint program is infeasible but no single load case was proven "
            "infeasible (numerical trouble)"
        )
    if unknown:
        reason += "; not decided: " + ", ".join(unknown)
    held = np.array(ok)
    finger = fn[held].max(axis=0) if held.any() else np.full(n, np.nan)
    return finish(
        feasible=False,
        status="infeasible",
        reason=reason,
        load_feasible=tuple(ok),
        forces=forces,
        normal_forces=fn,
        torsional_moments=moments,
        max_normal_force=math.inf,
        finger_max_normal_force=finger,
        margin=None if limit is None else 0.0,
    )


def wrench_margin(
    points: np.ndarray,
    normals: np.ndarray,
    mass: float,
    com: np.ndarray,
    friction: float | np.ndarray,
    *,
    max_normal_force: float,
    loads: DisturbanceSet | np.ndarray | None = None,
    torsional_friction: float = 0.0,
    time_limit: float = 1.0,
    solver: str = "clarabel",
) -> MarginResult:
    """The largest scale s >= 0 such that s times every load case can be held with every normal
    force <= ``max_normal_force`` (METHOD B): an SOCP maximizing s subject to
    sum_i [f_{k,i}; (p_i - c) x f_{k,i} + m_{k,i} n_i] + s w_k = 0, the friction cones of
    :func:`optimize_contact_forces` and 0 <= f_n,{k,i} <= max_normal_force.

    s is finite (the forces are bounded and no load case is zero); s >= 1 means the whole set is
    held within the limit, s = 0 that some case cannot be held at all. Because the program is
    positively homogeneous, s = max_normal_force / t* with t* the optimum of
    :func:`optimize_contact_forces` (which reports this value as its ``margin`` without a second
    solve when given ``max_normal_force``). The force limit is required: there is no
    hand-independent default. Arguments as in :func:`optimize_contact_forces`.
    """
    mass = _check_positive("mass", mass)
    limit = _check_positive("max_normal_force", max_normal_force)
    time_limit = _check_positive("time_limit", time_limit)
    solver = _check_solver(solver)
    c = _prepare(points, normals, com, friction, torsional_friction)
    cases = _loads(loads, mass)
    K, n = len(cases), c.n
    deadline = time.perf_counter() + time_limit
    scale = float(np.abs(cases.wrenches).max())
    prog, Z, s = _build(c, cases.wrenches / scale, mode="max_scale", limit=limit / scale)
    outcome = _solve(prog, solver, deadline)
    if outcome.kind == "optimal":
        value = max(float(outcome.result.GetSolution(s)[0]), 0.0)
        forces, _, _ = _forces(c, _values(outcome.result, Z, c), scale)
        reason = (
            f"the whole set is held up to {value:.4g} times its size within "
            f"{limit:.4g} N per finger"
        )
        if value <= 1e-9:
            reason = "some load case cannot be held at any force: margin 0"
        forces.setflags(write=False)
        return MarginResult(
            value, "optimal", reason, forces, limit, outcome.solver, outcome.seconds
        )
    why = {
        "infeasible": "the solver reports the program infeasible (s = 0 is always feasible: "
        "numerical trouble)",
        "unbounded": "the solver reports the program unbounded (check the input)",
        "time limit": f"the solver did not finish within time_limit = {time_limit:g} s",
        "numerical failure": "the solver failed numerically",
    }[outcome.kind]
    forces = np.full((K, n, 3), np.nan)
    forces.setflags(write=False)
    return MarginResult(
        math.nan,
        outcome.kind,
        f"{why} ({outcome.detail})",
        forces,
        limit,
        outcome.solver,
        outcome.seconds,
    )


def internal_forces(
    points: np.ndarray,
    normals: np.ndarray,
    com: np.ndarray,
    friction: float | np.ndarray,
    *,
    min_normal_force: float = 1.0,
    time_limit: float = 1.0,
    solver: str = "clarabel",
) -> np.ndarray | None:
    """Balanced squeeze forces: contact forces with zero net force and torque on the object,
    every normal force at least ``min_normal_force``, in the friction cones, with the smallest
    largest normal force (an SOCP like :func:`optimize_contact_forces` with a zero load)
    **[ours]**: what a hand must press with so that the squeeze alone does not push the object.

    A thumb opposing three fingers, for example, presses three times as hard as each of them.
    Returns (n, 3) forces the fingertips apply to the object (N), or None when no such forces
    exist (the contacts cannot squeeze the object, e.g. all on one side) or the solver fails.
    """
    minimum = _check_positive("min_normal_force", min_normal_force)
    c = _prepare(points, normals, com, friction, 0.0)
    prog, z, _ = _build(c, np.zeros((1, 6)), mode="min_force")
    prog.AddBoundingBoxConstraint(1.0, np.inf, z.reshape(c.n, c.nz)[:, 0])
    outcome = _solve(
        prog, _check_solver(solver), time.perf_counter() + _check_positive("time_limit", time_limit)
    )
    if outcome.kind != "optimal":
        return None
    forces, _, _ = _forces(c, _values(outcome.result, z, c), minimum)
    return forces[0]


def squeeze_force_needed(
    mass: float,
    n_fingers: int,
    friction: float,
    push_factor: float = 1.0,
    safety: float = 1.0,
    g: float = STANDARD_GRAVITY,
    weight: bool = True,
    net_force: float | None = None,
) -> float:
    """Mean normal force per finger (N) for friction ``friction`` to carry a net external
    force F on the object: ``safety F / (mu n)`` **[ours]**. F is ``net_force`` (N) when
    given (the largest force of a load set, :func:`largest_load_force`); otherwise the weight
    (unless ``weight`` is False: gravity off) plus a ``push_factor`` m g push,
    F = (1 + k) m g."""
    mass = _check_positive("mass", mass)
    mu = _check_positive("friction", friction)
    if not (isinstance(n_fingers, int) and n_fingers >= 1):
        raise InvalidParameterError(f"n_fingers must be an int >= 1, got {n_fingers!r}")
    if net_force is not None:
        if not (math.isfinite(net_force) and net_force >= 0):
            raise InvalidParameterError(f"net_force must be finite and >= 0 N, got {net_force}")
        return safety * net_force / (mu * n_fingers)
    return safety * ((1.0 if weight else 0.0) + push_factor) * mass * g / (mu * n_fingers)


def largest_load_force(loads: DisturbanceSet) -> float:
    """The largest force (N) among a load set's wrenches: the net external force the fingers'
    friction must carry in its worst case (a net k m g for the hold test's cases; the weight
    plus m a, up to m (g + a), for the pick test's lift and shake)."""
    return float(np.max(np.linalg.norm(loads.wrenches[:, :3], axis=1)))


def squeeze_to_hold(
    mass: float,
    n_fingers: int,
    friction: float,
    push_factor: float = 1.0,
    safety: float = 1.0,
    design_normal_forces: Sequence[float] | None = None,
    g: float = STANDARD_GRAVITY,
    weight: bool = True,
    net_force: float | None = None,
) -> float:
    """Mean normal force per finger (N) a squeeze needs to hold the object **[ours]**: the
    friction formula :func:`squeeze_force_needed`, and at least the mean of
    ``design_normal_forces`` (the per-finger largest normal forces the contact-force program
    needs for the design loads, when given and finite). A fingertip grasp held by a
    position-controlled hand carries a load through its preload: a squeeze smaller than the
    normal forces the loads need cannot hold them (a two-finger pinch resisting a torque
    about its axis needs several times the friction formula's force). The planner checks this
    squeeze against the effort limits (with ``net_force`` the largest force of its design
    loads); the verification squeezes by the same rule with its own, larger safety factor and
    a design friction, capped at the effort limits (:mod:`drake_grasp.simulate`)."""
    needed = squeeze_force_needed(
        mass, n_fingers, friction, push_factor, safety, g, weight, net_force
    )
    if design_normal_forces is not None:
        design = np.asarray(design_normal_forces, float)
        if design.size and np.isfinite(design).all():
            needed = max(needed, float(design.mean()))
    return needed


def balanced_squeeze(
    points: np.ndarray,
    normals: np.ndarray,
    com: np.ndarray,
    mean_normal_force: float,
    friction: float,
) -> np.ndarray | None:
    """Squeeze forces (n, 3) the fingertips apply to the object, in balance (zero net wrench),
    mostly along the normals, scaled to ``mean_normal_force`` on average **[ours]**:
    :func:`internal_forces` with half of ``friction``, then all of it. None when the contacts
    cannot squeeze the object in balance."""
    normals = np.asarray(normals, float)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    for mu in (0.5 * friction, friction):
        forces = internal_forces(points, normals, com, mu, time_limit=0.5)
        if forces is not None:
            mean = float(np.mean(-np.sum(forces * normals, axis=1)))
            return forces * (mean_normal_force / mean)
    return None


def joint_torques(jacobians: np.ndarray | Sequence[np.ndarray], forces: np.ndarray) -> np.ndarray:
    """Joint torques tau = sum_i J_i^T f_i that make the fingertips apply forces f_i.

    Args:
        jacobians: (n, 3, nq) translational Jacobians J_i of the contact points (world frame,
            d p_i / d q), or a sequence of n (3, nq) arrays.
        forces: (..., n, 3) forces the fingertips apply to the object (e.g. one load case of
            ``WrenchResult.forces``, or all of them: (K, n, 3) gives (K, nq)).

    Returns:
        (..., nq) the quasi-static joint torques (gravity and the hand's own dynamics not
        included).
    """
    J = np.asarray(jacobians, dtype=float)
    f = np.asarray(forces, dtype=float)
    if J.ndim != 3 or J.shape[1] != 3:
        raise InvalidParameterError(f"jacobians must have shape (n, 3, nq), got {J.shape}")
    if f.ndim < 2 or f.shape[-2:] != (J.shape[0], 3):
        raise InvalidParameterError(
            f"forces must have shape (..., {J.shape[0]}, 3) to match {J.shape[0]} Jacobians, "
            f"got {f.shape}"
        )
    return np.einsum("ijq,...ij->...q", J, f)
