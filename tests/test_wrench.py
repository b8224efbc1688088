"""Contact-wrench optimization (METHOD B): known answers derived by hand, infeasibility as a
result with its reason, the margin, the time cap, input errors, joint torques."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_grasp.errors import InvalidParameterError
from drake_grasp.wrench import (
    DisturbanceSet,
    WrenchResult,
    _build,
    _prepare,
    _solve_clarabel,
    balanced_squeeze,
    disturbance_set,
    gravity_load_cases,
    held_load_set,
    internal_forces,
    joint_torques,
    largest_load_force,
    optimize_contact_forces,
    squeeze_force_needed,
    squeeze_to_hold,
    wrench_margin,
)

M = 0.5  # kg
G = 9.81
W = M * G
R = 0.04  # sphere radius
ORIGIN = np.zeros(3)
DOWN = gravity_load_cases(M, directions="down")


def equator(angles_deg, radius=R):
    """Contacts on the equator of a sphere at the origin, with outward normals."""
    a = np.radians(angles_deg)
    normals = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    return radius * normals, normals


def antipodal():
    return equator([0.0, 180.0])


def check_solution(result: WrenchResult, points, normals, com, loads, mu, gamma=0.0):
    """Every held load case satisfies equilibrium and its friction cones."""
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    for k, held in enumerate(result.load_feasible):
        if not held:
            assert np.all(np.isnan(result.forces[k]))
            continue
        f = result.forces[k]
        m = result.torsional_moments[k]
        w = loads.wrenches[k]
        scale = np.abs(w).max()
        force = f.sum(axis=0) + w[:3]
        torque = np.cross(points - com, f).sum(axis=0) + (m[:, None] * normals).sum(0) + w[3:]
        assert np.allclose(force, 0.0, atol=1e-6 * scale)
        assert np.allclose(torque, 0.0, atol=1e-6 * scale)
        fn = -(f * normals).sum(axis=1)
        assert np.allclose(fn, result.normal_forces[k], atol=1e-6 * scale)
        tangential = np.linalg.norm(f + fn[:, None] * normals, axis=1)
        assert np.all(fn >= -1e-7 * scale)
        assert np.all(tangential <= mu * fn + 1e-6 * scale)
        assert np.all(np.abs(m) <= gamma * fn + 1e-6 * scale)


# ------------------------------------------------------------------------------ known answers


@pytest.mark.parametrize("mu", [0.2, 0.5, 1.0])
def test_antipodal_sphere_needs_mg_over_2mu(mu):
    """Two fingertips on +-x, gravity -z: the fingers squeeze with equal normal forces f_n (x
    balance) and each carries half the weight by friction (torque about y forces equal shares),
    so f_n >= (m g / 2) / mu."""
    points, normals = antipodal()
    result = optimize_contact_forces(points, normals, M, ORIGIN, mu, loads=DOWN)
    assert result.feasible and result.status == "optimal"
    assert result.max_normal_force == pytest.approx(W / (2 * mu), rel=0.01)
    assert np.allclose(result.finger_max_normal_force, W / (2 * mu), rtol=0.01)
    assert result.margin is None
    assert result.solver == "Clarabel"
    check_solution(result, points, normals, ORIGIN, DOWN, mu)


def test_three_contacts_at_120_degrees_need_mg_over_3mu():
    """Three contacts 120 deg apart on the equator, gravity -z: the vertical friction forces sum
    to m g, so the largest is >= m g / 3 and f_n >= m g / (3 mu); equal normal forces balance
    in the plane and the torques r_i x e_z cancel because sum n_i = 0."""
    mu = 0.4
    points, normals = equator([90.0, 210.0, 330.0])
    result = optimize_contact_forces(points, normals, M, ORIGIN, mu, loads=DOWN)
    assert result.feasible
    assert result.max_normal_force == pytest.approx(W / (3 * mu), rel=0.01)
    assert np.allclose(result.normal_forces[0], W / (3 * mu), rtol=0.01)
    check_solution(result, points, normals, ORIGIN, DOWN, mu)


def test_box_pinched_on_opposite_faces_off_centre():
    """A box (half-width a = 0.03 along x) pinched at (+-a, 0, z0), off the face centres by
    z0 = 0.025: the line of contact passes above the CoG, the weight's line of action crosses
    it, and the moment equations (y: a (f2z - f1z) = 0, z: a (f1y - f2y) = 0) give the same
    answer as the antipodal sphere, m g / (2 mu)."""
    mu = 0.5
    a, z0 = 0.03, 0.025
    points = np.array([[a, 0.0, z0], [-a, 0.0, z0]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    result = optimize_contact_forces(points, normals, M, ORIGIN, mu, loads=DOWN)
    assert result.feasible
    assert result.max_normal_force == pytest.approx(W / (2 * mu), rel=0.01)
    check_solution(result, points, normals, ORIGIN, DOWN, mu)


def test_box_pinched_beside_the_com_needs_torsional_friction():
    """Pinched at (+-a, y0, 0): the weight makes a moment y0 m g about the pinch axis x. Point
    contacts cannot resist it (infeasible); with torsional friction |m_i| <= gamma f_n the two
    fingers need 2 gamma f_n >= y0 m g, so t* = max(m g / (2 mu), y0 m g / (2 gamma))."""
    mu, a, y0 = 0.5, 0.03, 0.01
    points = np.array([[a, y0, 0.0], [-a, y0, 0.0]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    point = optimize_contact_forces(points, normals, M, ORIGIN, mu, loads=DOWN)
    assert not point.feasible and point.status == "infeasible"
    assert "gravity -z" in point.reason and "torque" in point.reason
    for gamma in (0.002, 0.02):
        soft = optimize_contact_forces(
            points, normals, M, ORIGIN, mu, loads=DOWN, torsional_friction=gamma
        )
        assert soft.feasible
        expected = max(W / (2 * mu), y0 * W / (2 * gamma))
        assert soft.max_normal_force == pytest.approx(expected, rel=0.01)
        check_solution(soft, points, normals, ORIGIN, DOWN, mu, gamma)


@pytest.mark.parametrize("mu", [0.3, 1.0])
def test_antipodal_all_six_gravity_directions(mu):
    """Antipodal pinch on +-x with gravity along each of the six directions. Along +-y, +-z the
    weight is carried by friction: m g / (2 mu). Along +-x it is along the pinch axis, where the
    tangent planes give nothing: one finger pushes m g more than the other, f_n1 = f_n2 + m g,
    so the best is f_n2 = 0 and f_n1 = m g. Over all six: max(m g, m g / (2 mu))."""
    points, normals = antipodal()
    loads = gravity_load_cases(M)
    result = optimize_contact_forces(points, normals, M, ORIGIN, mu)
    assert result.feasible and len(result.labels) == 6
    assert result.max_normal_force == pytest.approx(max(W, W / (2 * mu)), rel=0.01)
    per_case = dict(zip(result.labels, result.normal_forces.max(axis=1), strict=True))
    # Each case on its own may be solved with up to t* (the joint program only bounds it), so
    # check the axial cases need at least m g and the friction cases at least m g / (2 mu).
    assert per_case["gravity +x"] >= W * 0.99 and per_case["gravity -x"] >= W * 0.99
    assert per_case["gravity -z"] >= W / (2 * mu) * 0.99
    check_solution(result, points, normals, ORIGIN, loads, mu)


# ----------------------------------------------------------------------------- infeasibility


def test_mu_zero_with_coplanar_contacts_is_infeasible_with_a_reason():
    """mu = 0: forces only along normals, all horizontal, so neither gravity +z nor -z can be
    held; the horizontal cases can (three normals at 120 deg positively span the plane)."""
    points, normals = equator([90.0, 210.0, 330.0])
    result = optimize_contact_forces(points, normals, M, ORIGIN, 0.0, max_normal_force=10.0)
    assert isinstance(result, WrenchResult)
    assert not result.feasible and result.status == "infeasible"
    assert result.infeasible_loads == ("gravity +z", "gravity -z")
    assert "cannot hold gravity +z" in result.reason and "cannot hold gravity -z" in result.reason
    assert "mu = 0" in result.reason and "perpendicular to z" in result.reason
    assert "gravity +x" not in result.reason
    assert math.isinf(result.max_normal_force)
    assert result.margin == 0.0
    check_solution(result, points, normals, ORIGIN, gravity_load_cases(M), 0.0)
    assert np.all(np.isfinite(result.finger_max_normal_force))


def test_contacts_all_on_one_side_cannot_hold_the_weight():
    """Two fingertips on the upper cap (normals 30 deg from +z) push down; with mu = 0.5 the
    most upward force in either cone is still 30 + 90 - 26.6 > 90 deg from +z."""
    tilt = np.radians(30.0)
    normals = np.array([[np.sin(tilt), 0.0, np.cos(tilt)], [-np.sin(tilt), 0.0, np.cos(tilt)]])
    points = R * normals
    result = optimize_contact_forces(points, normals, M, ORIGIN, 0.5, loads=DOWN)
    assert not result.feasible and result.status == "infeasible"
    assert result.infeasible_loads == ("gravity -z",)
    assert "one side" in result.reason and "+z" in result.reason


def test_infeasible_is_a_result_for_scs_too():
    points, normals = equator([90.0, 210.0, 330.0])
    result = optimize_contact_forces(points, normals, M, ORIGIN, 0.0, solver="scs")
    assert not result.feasible and result.solver == "SCS"
    assert result.infeasible_loads == ("gravity +z", "gravity -z")


# ------------------------------------------------------------------------------------ margin


@pytest.mark.parametrize("limit", [2.0, 20.0])
def test_margin_of_the_antipodal_pinch(limit):
    """Gravity -z, normal forces <= F: s m g needs f_n = s m g / (2 mu) <= F, so
    s = 2 mu F / (m g)."""
    mu = 0.4
    points, normals = antipodal()
    expected = 2 * mu * limit / W
    socp = wrench_margin(points, normals, M, ORIGIN, mu, max_normal_force=limit, loads=DOWN)
    assert socp.status == "optimal"
    assert socp.margin == pytest.approx(expected, rel=0.01)
    assert float(socp) == socp.margin
    assert np.abs(-(socp.forces * normals).sum(-1)).max() <= limit * (1 + 1e-6)
    result = optimize_contact_forces(
        points, normals, M, ORIGIN, mu, loads=DOWN, max_normal_force=limit
    )
    assert result.margin == pytest.approx(expected, rel=0.01)
    assert result.force_limit == limit


def test_disturbance_set_too_large_for_mu_gives_a_finite_margin_below_one():
    """Antipodal pinch, mu = 0.2, all six gravity directions: t* = m g / (2 mu) = 2.5 m g; with
    a limit F = 2 m g the margin is F / t* = 0.8 < 1."""
    points, normals = antipodal()
    mu, limit = 0.2, 2 * W
    socp = wrench_margin(points, normals, M, ORIGIN, mu, max_normal_force=limit)
    assert math.isfinite(socp.margin)
    assert socp.margin == pytest.approx(0.8, rel=0.01)
    result = optimize_contact_forces(points, normals, M, ORIGIN, mu, max_normal_force=limit)
    assert result.feasible and result.margin == pytest.approx(0.8, rel=0.01)
    assert "too low" in result.reason


def test_margin_with_the_full_disturbance_set_matches_the_force_optimum():
    """Four contacts 90 deg apart, alternately 30 deg above and below the equator, and the
    12-case disturbance set: the SOCP maximizing s agrees with F / t* (homogeneity), and is
    finite and below 1 for a small mu and long torque arm."""
    a = np.radians([0.0, 90.0, 180.0, 270.0])
    e = np.radians([30.0, -30.0, 30.0, -30.0])
    normals = np.stack([np.cos(a) * np.cos(e), np.sin(a) * np.cos(e), np.sin(e)], axis=1)
    points = R * normals
    loads = disturbance_set(M, torque_arm=0.05)
    limit = 5.0
    result = optimize_contact_forces(
        points, normals, M, ORIGIN, 0.3, loads=loads, max_normal_force=limit
    )
    assert result.feasible and len(result.labels) == 12
    check_solution(result, points, normals, ORIGIN, loads, 0.3)
    socp = wrench_margin(points, normals, M, ORIGIN, 0.3, max_normal_force=limit, loads=loads)
    assert 0.0 < socp.margin < 1.0
    assert socp.margin == pytest.approx(limit / result.max_normal_force, rel=0.01)
    assert result.margin == pytest.approx(socp.margin, rel=0.01)


def test_margin_is_zero_when_a_case_cannot_be_held():
    points, normals = antipodal()
    socp = wrench_margin(points, normals, M, ORIGIN, 0.0, max_normal_force=10.0, loads=DOWN)
    assert socp.status == "optimal"
    assert socp.margin == pytest.approx(0.0, abs=1e-6)


# ---------------------------------------------------------------------------------- time cap


def test_time_limit_is_honoured():
    """A tiny time limit on a larger program (40 contacts x 12 cases) returns a result that says
    the limit stopped it, not an exception (benchmarks/timing.py measures how soon)."""
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(40, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    points = R * normals
    loads = disturbance_set(M)
    result = optimize_contact_forces(points, normals, M, ORIGIN, 0.5, loads=loads, time_limit=1e-4)
    assert not result.feasible and result.status == "time limit"
    assert "time_limit" in result.reason
    assert np.all(np.isnan(result.forces)) and math.isnan(result.max_normal_force)
    margin = wrench_margin(
        points, normals, M, ORIGIN, 0.5, max_normal_force=10.0, loads=loads, time_limit=1e-4
    )
    assert margin.status == "time limit" and math.isnan(margin.margin)
    # The same program solves with the default limit.
    assert optimize_contact_forces(points, normals, M, ORIGIN, 0.5, loads=loads).feasible


def test_clarabel_time_limit_option_is_passed_to_the_solver():
    rng = np.random.default_rng(1)
    normals = rng.normal(size=(40, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    contacts = _prepare(R * normals, normals, ORIGIN, 0.5, 0.0)
    prog, _, _ = _build(contacts, disturbance_set(M).wrenches / W, mode="min_force")
    outcome = _solve_clarabel(prog, 1e-7)
    assert outcome.kind == "time limit" and "MaxTime" in outcome.detail


def test_small_program_reports_its_times():
    """4 contacts x 6 gravity cases: solved, and the result says how long the solver and the
    whole call took (benchmarks/timing.py measures how long that is)."""
    points, normals = equator([0.0, 90.0, 180.0, 270.0])
    result = optimize_contact_forces(points, normals, M, ORIGIN, 0.5)
    assert result.feasible
    assert 0.0 < result.solve_time <= result.total_time


# -------------------------------------------------------------------------------- load cases


def test_gravity_load_cases_and_disturbance_set():
    loads = gravity_load_cases(2.0, g=10.0)
    assert loads.labels == (
        "gravity +x", "gravity -x", "gravity +y", "gravity -y", "gravity +z", "gravity -z"
    )  # fmt: skip
    assert np.allclose(loads.wrenches[5], [0, 0, -20.0, 0, 0, 0])
    assert np.allclose(np.abs(loads.wrenches[:, :3]).sum(axis=1), 20.0)
    assert np.all(loads.wrenches[:, 3:] == 0)
    down = gravity_load_cases(2.0, g=10.0, directions="down")
    assert len(down) == 1 and down.labels == ("gravity -z",)
    dist = disturbance_set(2.0, g=10.0, torque_arm=0.05)
    assert len(dist) == 12 and dist.labels[6] == "torque +x"
    assert np.allclose(dist.wrenches[7], [0, 0, 0, -1.0, 0, 0])
    assert not dist.wrenches.flags.writeable
    assert len(down + dist) == 13
    assert np.allclose(down.scaled(2.0).wrenches, 2 * down.wrenches)


def test_loads_as_plain_array_and_per_contact_friction():
    points, normals = antipodal()
    result = optimize_contact_forces(
        points,
        3.0 * normals,
        M,
        ORIGIN,
        np.array([0.4, 0.4]),
        loads=np.array([[0, 0, -W, 0, 0, 0]]),
    )
    assert result.labels == ("load 0",)
    assert result.max_normal_force == pytest.approx(W / 0.8, rel=0.01)
    assert not result.forces.flags.writeable


def test_scs_gives_the_same_answer():
    points, normals = antipodal()
    result = optimize_contact_forces(points, normals, M, ORIGIN, 0.4, loads=DOWN, solver="scs")
    assert result.solver == "SCS" and result.feasible
    assert result.max_normal_force == pytest.approx(W / 0.8, rel=0.01)


# ------------------------------------------------------------------------------- input errors


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"points": np.zeros((2, 2))}, "points must have shape"),
        ({"normals": np.ones((3, 3))}, r"normals must have shape \(2, 3\)"),
        ({"points": np.array([[0.04, 0, 0], [np.nan, 0, 0]])}, "points contains NaN"),
        ({"normals": np.array([[1.0, 0, 0], [0, 0, 0]])}, r"normals \[1\] are zero"),
        ({"friction": -0.1}, "mu must be finite and >= 0"),
        ({"friction": [0.3, 0.3, 0.3]}, "one coefficient per contact"),
        ({"mass": 0.0}, "mass must be finite and > 0"),
        ({"mass": -1.0}, "mass must be finite and > 0"),
        ({"com": np.zeros(2)}, "com must have shape"),
        ({"loads": np.zeros((2, 5))}, r"\(K, 6\)"),
        ({"loads": np.zeros((1, 6))}, "zero wrench"),
        ({"torsional_friction": -1.0}, "torsional_friction"),
        ({"max_normal_force": 0.0}, "max_normal_force"),
        ({"time_limit": 0.0}, "time_limit"),
        ({"solver": "snopt"}, "solver must be one of"),
    ],
)
def test_invalid_input_raises(kwargs, message):
    points, normals = antipodal()
    args = {"points": points, "normals": normals, "mass": M, "com": ORIGIN, "friction": 0.5}
    args.update(kwargs)
    keywords = {
        k: args.pop(k)
        for k in list(args)
        if k not in ("points", "normals", "mass", "com", "friction")
    }
    with pytest.raises(InvalidParameterError, match=message):
        optimize_contact_forces(
            args["points"], args["normals"], args["mass"], args["com"], args["friction"],
            **keywords,
        )  # fmt: skip


def test_invalid_load_set_and_margin_arguments():
    with pytest.raises(InvalidParameterError, match="directions"):
        gravity_load_cases(1.0, directions="up")
    with pytest.raises(InvalidParameterError, match="labels"):
        DisturbanceSet(np.ones((2, 6)), ("one",))
    with pytest.raises(InvalidParameterError, match="torque_arm"):
        disturbance_set(1.0, torque_arm=0.0)
    points, normals = antipodal()
    with pytest.raises(InvalidParameterError, match="max_normal_force"):
        wrench_margin(points, normals, M, ORIGIN, 0.5, max_normal_force=-1.0)


# ------------------------------------------------------------------------------ joint torques


def test_joint_torques_by_hand():
    """tau = J1^T f1 + J2^T f2 with J1 = [[1, 0, 2], [0, 1, 0], [0, 0, 0]] (3 joints) and
    J2 = [[0, 0, 0], [0, 0, 1], [1, 0, 0]]; f1 = (1, 2, 3), f2 = (4, 5, 6):
    J1^T f1 = (1, 2, 2), J2^T f2 = (6, 0, 5), tau = (7, 2, 7)."""
    J1 = np.array([[1.0, 0, 2], [0, 1, 0], [0, 0, 0]])
    J2 = np.array([[0.0, 0, 0], [0, 0, 1], [1, 0, 0]])
    forces = np.array([[1.0, 2, 3], [4, 5, 6]])
    assert np.allclose(joint_torques([J1, J2], forces), [7.0, 2.0, 7.0])
    batch = joint_torques(np.stack([J1, J2]), np.stack([forces, -forces]))
    assert batch.shape == (2, 3) and np.allclose(batch, [[7, 2, 7], [-7, -2, -7]])
    with pytest.raises(InvalidParameterError, match="forces must have shape"):
        joint_torques([J1, J2], forces[:1])
    with pytest.raises(InvalidParameterError, match="jacobians"):
        joint_torques(np.zeros((2, 6, 3)), forces)


def _thumb_and_three(offset=0.03):
    """A thumb at -y on a slab, three fingers at +y spread along x (normals outward)."""
    points = np.array(
        [[0.0, -0.02, 0.0], [-offset, 0.02, 0.0], [0.0, 0.02, 0.0], [offset, 0.02, 0.0]]
    )
    normals = np.array([[0.0, -1.0, 0.0]] + [[0.0, 1.0, 0.0]] * 3)
    return points, normals


def test_internal_forces_balance_a_thumb_against_three_fingers_three_to_one():
    points, normals = _thumb_and_three()
    forces = internal_forces(points, normals, ORIGIN, 0.3)
    assert forces is not None
    np.testing.assert_allclose(forces.sum(axis=0), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.cross(points, forces).sum(axis=0), 0.0, atol=1e-6)
    normal = -np.sum(forces * normals, axis=1)
    # min normal 1 on the fingers, the thumb carries all three: 3 N, nothing tangential.
    np.testing.assert_allclose(normal, [3.0, 1.0, 1.0, 1.0], atol=1e-4)


def test_internal_forces_none_when_every_contact_is_on_one_side():
    points, normals = _thumb_and_three()
    assert internal_forces(points[1:], normals[1:], ORIGIN, 0.5) is None


def test_balanced_squeeze_scales_to_the_mean_normal_force():
    points, normals = equator([0.0, 180.0])
    forces = balanced_squeeze(points, normals, ORIGIN, 4.0, 0.5)
    np.testing.assert_allclose(forces, [[-4.0, 0, 0], [4.0, 0, 0]], atol=1e-4)


def test_squeeze_force_needed_is_safety_times_weight_plus_push_over_mu_n():
    assert squeeze_force_needed(0.5, 4, 0.5, push_factor=1.0, safety=1.5) == pytest.approx(
        1.5 * 2 * 0.5 * 9.81 / (0.5 * 4), rel=1e-9
    )
    with pytest.raises(InvalidParameterError):
        squeeze_force_needed(0.5, 0, 0.5)


def test_squeeze_force_for_a_net_force_is_safety_times_it_over_mu_n():
    # a 0.5 kg object held by 4 fingers against a net 6 N, friction 0.5, safety 1.5
    assert squeeze_force_needed(0.5, 4, 0.5, safety=1.5, net_force=6.0) == pytest.approx(4.5)
    with pytest.raises(InvalidParameterError, match="net_force"):
        squeeze_force_needed(0.5, 4, 0.5, net_force=float("nan"))


def test_the_largest_load_force_is_the_net_k_m_g_or_the_lift_m_g_plus_a():
    mass, g = 0.2, 9.81
    assert largest_load_force(held_load_set(mass, 1.0, cases="net")) == pytest.approx(mass * g)
    assert largest_load_force(held_load_set(mass, 0.5, cases="net")) == pytest.approx(mass * g)
    # the old convention's weight plus an upward-cancelled push reaches (1 + k) m g downward
    assert largest_load_force(held_load_set(mass, 1.0, cases="weight_plus_push")) == pytest.approx(
        2 * mass * g
    )
    # the pick test's shake: the weight plus m a along +z is m (g + a)
    assert largest_load_force(held_load_set(mass, 1.0, cases="net", shake=2.0)) == pytest.approx(
        mass * (g + 2.0)
    )


def test_squeeze_to_hold_covers_the_design_loads_normal_forces():
    friction_formula = squeeze_force_needed(0.5, 2, 0.5, safety=1.25)  # 12.26 N
    assert squeeze_to_hold(0.5, 2, 0.5, safety=1.25) == pytest.approx(friction_formula)
    # a pinch whose design loads need 20 and 30 N at its two fingers must preload 25 N ...
    assert squeeze_to_hold(
        0.5, 2, 0.5, safety=1.25, design_normal_forces=[20.0, 30.0]
    ) == pytest.approx(25.0)
    # ... but loads lighter than the friction formula do not lower it, and a missing or
    # non-finite set is ignored
    assert squeeze_to_hold(
        0.5, 2, 0.5, safety=1.25, design_normal_forces=[1.0, 2.0]
    ) == pytest.approx(friction_formula)
    assert squeeze_to_hold(
        0.5, 2, 0.5, safety=1.25, design_normal_forces=[np.nan, 40.0]
    ) == pytest.approx(friction_formula)


def _antipodal_pinch_across_x(cases: str):
    """The contact forces of an antipodal pinch across x (mu = 1) for ``held_load_set``'s
    ``cases`` (k = 1)."""
    points, normals = equator([0.0, 180.0])
    return optimize_contact_forces(
        points,
        normals,
        M,
        ORIGIN,
        1.0,
        loads=held_load_set(M, 1.0, torque_arm=0.01, cases=cases),
        torsional_friction=0.02,
    )


def test_held_load_set_net_is_gravity_turned_to_each_axis():
    """The hold test's cases: the weight, a net k m g along each axis (the -z one is the
    weight when k = 1, not repeated), the weight plus each torque; +z pulls up with m g."""
    loads = held_load_set(2.0, push_factor=1.0, g=10.0, torque_arm=0.05)
    assert len(loads) == 12 and loads.labels[0] == "gravity -z"
    net = dict(zip(loads.labels, loads.wrenches, strict=True))
    np.testing.assert_allclose(net["net +z"], [0, 0, 20, 0, 0, 0])
    np.testing.assert_allclose(net["net -x"], [-20, 0, 0, 0, 0, 0])
    assert "net -z" not in net
    np.testing.assert_allclose(net["gravity -z + torque +x"], [0, 0, -20, 1, 0, 0])
    assert len(held_load_set(2.0, push_factor=0.5)) == 13  # -z at half the weight is new
    # The antipodal pinch across x (mu = 1): net m g along the pinch axis is carried by one
    # contact alone, m g; net m g up needs m g / (2 mu) per contact by friction; so the worst
    # case is m g, along x (the weight plus a push needed 1.5 m g, below).
    result = _antipodal_pinch_across_x("net")
    assert result.feasible
    assert result.max_normal_force == pytest.approx(M * G, rel=1e-3)
    worst = result.labels[int(np.argmax(result.normal_forces.max(axis=1)))]
    assert worst in ("net +x", "net -x")
    with pytest.raises(InvalidParameterError):
        held_load_set(1.0, cases="push")


def test_held_load_set_shake_adds_the_weight_plus_m_a_along_each_shaken_axis():
    """The pick test's lift and shake (a scene's design loads): the weight plus m a along
    +-x, +-y, +-z of the shake, given in the object frame, on top of the net cases."""
    loads = held_load_set(2.0, push_factor=1.0, g=10.0, torque_arm=0.05, shake=2.0)
    assert len(loads) == 12 + 6
    case = dict(zip(loads.labels, loads.wrenches, strict=True))
    np.testing.assert_allclose(case["gravity -z + shake +x"], [4, 0, -20, 0, 0, 0])
    np.testing.assert_allclose(case["gravity -z + shake -z"], [0, 0, -24, 0, 0, 0])
    np.testing.assert_allclose(case["net +z"], [0, 0, 20, 0, 0, 0])  # the hold test's pull
    # An object turned 90 degrees about z in the world: the world's x is the object's -y.
    turned = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # R_WO
    rotated = held_load_set(2.0, g=10.0, shake=2.0, shake_axes=turned)
    case = dict(zip(rotated.labels, rotated.wrenches, strict=True))
    np.testing.assert_allclose(case["gravity -z + shake +x"], [0, -4, -20, 0, 0, 0])
    assert len(held_load_set(2.0, shake=0.0)) == 12
    for bad in ({"shake": -1.0}, {"shake": np.nan}, {"shake": 1.0, "shake_axes": np.eye(2)}):
        with pytest.raises(InvalidParameterError):
            held_load_set(1.0, **bad)
    # The antipodal pinch across x (mu = 1) shaken with a = 8 m/s^2 along x: one contact
    # carries m a more while each carries half the weight by friction: m (a + g / 2), more
    # than the net cases' m g.
    points, normals = equator([0.0, 180.0])
    shaken = optimize_contact_forces(
        points,
        normals,
        M,
        ORIGIN,
        1.0,
        loads=held_load_set(M, 1.0, torque_arm=0.01, shake=8.0),
        torsional_friction=0.02,
    )
    assert shaken.feasible
    assert shaken.max_normal_force == pytest.approx(M * (8.0 + G / 2), rel=1e-3)
    worst = shaken.labels[int(np.argmax(shaken.normal_forces.max(axis=1)))]
    assert worst in ("gravity -z + shake +x", "gravity -z + shake -x")


def test_held_load_set_is_the_weight_plus_pushes_and_torques():
    loads = held_load_set(2.0, push_factor=0.5, g=10.0, torque_arm=0.05, cases="weight_plus_push")
    assert len(loads) == 13 and loads.labels[0] == "gravity -z"
    np.testing.assert_allclose(loads.wrenches[0], [0, 0, -20, 0, 0, 0])
    push = dict(zip(loads.labels, loads.wrenches, strict=True))
    np.testing.assert_allclose(push["gravity -z + push +x"], [10, 0, -20, 0, 0, 0])
    np.testing.assert_allclose(push["gravity -z + push +z"], [0, 0, -10, 0, 0, 0])
    np.testing.assert_allclose(push["gravity -z + torque -y"], [0, 0, -20, 0, -1, 0])
    # With k = 1 the upward push cancels the weight: nothing to hold, the case is left out.
    assert (
        "gravity -z + push +z"
        not in held_load_set(2.0, push_factor=1.0, cases="weight_plus_push").labels
    )
    # An antipodal pinch across x: a push along the pinch axis loads one contact with k m g
    # more while each still carries half the weight by friction (torque balance), so the worst
    # case is k m g + m g / (2 mu) = 1.5 m g for k = mu = 1 (the -z push only needs
    # (1 + k) m g / (2 mu) = m g).
    result = _antipodal_pinch_across_x("weight_plus_push")
    assert result.feasible
    assert result.max_normal_force == pytest.approx(1.5 * M * G, rel=1e-3)
    worst = result.labels[int(np.argmax(result.normal_forces.max(axis=1)))]
    assert worst in ("gravity -z + push +x", "gravity -z + push -x")
