"""Stage 7, inverse kinematics on the hand-plus-object plant (METHOD part B)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ALLEGRO, MODELS, box_mesh, require, sphere_mesh, ycb_object

import drake_grasp as dg
from drake_grasp.pipeline import ContactPlanner
from drake_grasp.plant import build_plant
from drake_grasp.ranking import ContactGrasp
from drake_grasp.refine import HandIK, IKParameters, kinematic_indices


@pytest.fixture(scope="module")
def human_hand():
    return dg.load_hand(MODELS / "human_hand.sdf")


def _refine(hand, obj, n, count=4, params=None):
    planner = dg.GraspPlanner(hand)
    contacts = ContactPlanner(
        obj, planner.hand_parameters(n), planner.config.pipeline.replace(num_grasps=count)
    ).plan(n)
    system = build_plant(hand, obj)
    ik = HandIK(system, obj, params or IKParameters())
    return contacts, ik, [ik.solve(g) for g in contacts.grasps]


@pytest.mark.parametrize(("shape", "n"), [("sphere", 2), ("sphere", 3), ("box", 3), ("box", 4)])
def test_human_hand_touches_sphere_and_box_contacts(human_hand, shape, n):
    mesh = sphere_mesh(radius=0.04) if shape == "sphere" else box_mesh(extents=(0.05, 0.07, 0.09))
    obj = dg.load_object(mesh, name=shape)
    # The palm clearance is an upper statistic of the hand's reach (hand_parameters), so the
    # palm test admits four-finger box grasps the hand cannot all reach: two postures among
    # the best six candidates there, among the best four elsewhere.
    _, ik, results = _refine(human_hand, obj, n, count=6 if (shape, n) == ("box", 4) else 4)
    solved = [r for r in results if r.success]
    assert len(solved) >= 2, [r.reason for r in results]
    for result in solved:
        assert result.contact_residuals.max() < 1e-3
        assert result.max_penetration < 1e-3
        assert result.min_clearance > 0.0
        assert np.all(result.pad_angles_deg <= ik.params.pad_angle_deg + 1.0)
        assert result.fingers[0] == "thumb"
        assert set(result.fingers) == set(human_hand.finger_names[:n])
        # Each sphere centre sits one radius out along the achieved normal.
        radii = np.array([human_hand.finger(f).radius for f in result.fingers])
        expected = result.contact_points + radii[:, None] * result.contact_normals
        np.testing.assert_allclose(result.sphere_centers, expected, atol=1e-3)
        # The pose is a proper rigid transform.
        R = result.X_W_palm[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)


def test_allegro_from_a_file_touches_a_sphere():
    hand = dg.load_hand(require(ALLEGRO))
    obj = dg.load_object(sphere_mesh(radius=0.045), name="ball")
    _, _, results = _refine(hand, obj, 4)
    solved = [r for r in results if r.success]
    assert solved, [r.reason for r in results]
    assert all(r.max_penetration < 1e-3 and r.contact_residuals.max() < 1e-3 for r in solved)


def test_contact_spheres_touch_the_convex_pieces_the_simulation_collides_with():
    """The can's convex pieces bulge up to ~2 mm beyond the scanned surface; a sphere placed on
    the true surface would start 2 mm inside them in the simulation. Checked independently with
    trimesh's signed distance to each piece's hull."""
    import trimesh

    hand = dg.load_hand(MODELS / "four_finger_hand.sdf")
    obj = ycb_object("002")
    _, ik, results = _refine(hand, obj, 3, count=3)
    solved = [r for r in results if r.success]
    assert solved, [r.reason for r in results]
    hulls = [trimesh.convex.convex_hull(v) for v in ik.system.decomposition.pieces]
    for result in solved:
        radii = np.array([hand.finger(f).radius for f in result.fingers])
        for hull in hulls:
            # trimesh: positive inside. The sphere may not overlap any piece by > 0.5 mm.
            depth = trimesh.proximity.signed_distance(hull, result.sphere_centers)
            assert np.all(-depth >= radii - 5e-4), -depth - radii
        assert result.contact_residuals.max() < 1e-3


def test_kinematic_indices(human_hand):
    obj = dg.load_object(sphere_mesh(radius=0.04), name="sphere")
    _, ik, results = _refine(human_hand, obj, 3, count=2)
    result = next(r for r in results if r.success)
    indices = kinematic_indices(ik, result)
    assert indices.jacobians.shape == (3, 3, len(human_hand.joint_names))
    assert indices.manipulability > 0
    assert 0.0 <= indices.joint_limit_index <= 1.0
    # A Jacobian column of a joint outside a finger's chain is zero.
    thumb_joints = set(human_hand.finger("thumb").joint_names)
    other = [k for k, j in enumerate(human_hand.joint_names) if j not in thumb_joints]
    np.testing.assert_allclose(indices.jacobians[0][:, other], 0.0, atol=1e-12)


def test_an_unreachable_contact_set_fails_with_a_reason(human_hand):
    obj = dg.load_object(sphere_mesh(radius=0.04), name="sphere")
    contacts, ik, _ = _refine(human_hand, obj, 2, count=1)
    grasp = contacts.grasps[0]
    # Contacts 40 cm apart: no human hand spans that.
    far = ContactGrasp.from_dict(
        {**grasp.to_dict(), "points": (grasp.points * [[1, 1, 1], [5, 5, 5]]).tolist()}
    )
    result = ik.solve(far)
    assert not result.success
    assert result.reason


class _RecordingSolver:
    """Stands in for the IK's IPOPT: solves with it and keeps IPOPT's own exit status."""

    def __init__(self, solver):
        self.solver, self.statuses = solver, []

    def Solve(self, program, guess, options):  # noqa: N802 (the pydrake name)
        result = self.solver.Solve(program, guess, options)
        self.statuses.append(result.get_solver_details().ConvertStatusToString())
        return result


def test_ipopt_time_cap_is_honoured(human_hand):
    """IPOPT stops at the time cap, by its own account (its CPU-time status, not our clock:
    benchmarks/timing.py measures the wall time), and the IK reports the grasp as failed. With
    100000 iterations allowed and 5 ms per solve, nothing else stops it first."""
    obj = dg.load_object(box_mesh(extents=(0.05, 0.07, 0.09)), name="box")
    params = IKParameters(solver="ipopt", time_limit=0.005, max_iterations=100000, attempts=1)
    contacts, ik, _ = _refine(human_hand, obj, 4, count=2, params=params)
    ik._ipopt = _RecordingSolver(ik._ipopt)
    for grasp in contacts.grasps:
        result = ik.solve(grasp)
        assert not result.success and "IPOPT" in result.reason, result.reason
    assert ik._ipopt.statuses and set(ik._ipopt.statuses) == {"CPU time exceeded"}


def _rosenbrock():
    """Rosenbrock's valley from (-1.2, 1): SNOPT needs 30-40 major iterations to its minimum
    at (1, 1)."""
    from pydrake.solvers import MathematicalProgram

    program = MathematicalProgram()
    x = program.NewContinuousVariables(2)
    program.AddCost(lambda v: (1 - v[0]) ** 2 + 100 * (v[1] - v[0] ** 2) ** 2, x)
    program.SetInitialGuess(x, [-1.2, 1.0])
    return program, x


def test_snopt_is_restarted_from_its_last_iterate_at_the_iteration_cap():
    """A program SNOPT cannot finish within the cap is solved by the one restart from where
    it stopped (ik.py, solving); too small a cap fails with SNOPT's status and, IPOPT being
    opt-in, no IPOPT run; with ``ipopt_fallback`` IPOPT runs after the restart."""
    sphere = dg.load_object(sphere_mesh(radius=0.04), name="sphere")
    system = build_plant(dg.load_hand(MODELS / "two_finger_pinch.sdf"), sphere)
    ik = HandIK(system, sphere, IKParameters(max_iterations=25))
    guesses = []
    snopt = ik._snopt

    class Recording:
        def Solve(self, program, guess, options):  # noqa: N802 (the pydrake name)
            guesses.append(guess)
            return snopt.Solve(program, guess, options)

    ik._snopt = Recording()
    solution, name, message = ik._run(*_rosenbrock())
    assert name == "SNOPT" and message == ""
    np.testing.assert_allclose(solution, [1.0, 1.0], atol=1e-4)
    assert len(guesses) == 2 and guesses[0] is None and guesses[1] is not None

    ik.params = IKParameters(max_iterations=5)
    solution, _, message = ik._run(*_rosenbrock())
    assert solution is None and message == "SNOPT kIterationLimit", message
    ik.params = IKParameters(max_iterations=5, ipopt_fallback=True)
    solution, _, message = ik._run(*_rosenbrock())
    assert solution is None and message.startswith("SNOPT kIterationLimit, IPOPT"), message


def test_ik_parameter_errors():
    with pytest.raises(dg.InvalidParameterError, match="solver"):
        IKParameters(solver="gurobi")
    with pytest.raises(dg.InvalidParameterError, match="influence_distance"):
        IKParameters(min_distance=0.02, influence_distance=0.01)


def test_piece_distance_is_exact_below_its_bound(human_hand):
    """The IK's distance to the nearest convex piece skips pieces by their face planes' lower
    bound: against trimesh's signed distance to every piece's hull (brute force), it is exact
    wherever the nearest piece is nearer than ``within``, and at least ``within`` elsewhere;
    its direction points away from the nearest piece (the distance grows along it)."""
    import trimesh

    mug = dg.load_object(dg.bundled_object("mug"))
    ik = HandIK(build_plant(human_hand, mug), mug, IKParameters())
    hulls = [trimesh.convex.convex_hull(v) for v in ik.system.decomposition.pieces]
    assert len(hulls) > 1
    rng = np.random.default_rng(0)
    low, high = mug.mesh.bounds
    points = rng.uniform(low - 0.02, high + 0.02, size=(200, 3))
    # trimesh: positive inside
    truth = -np.max([trimesh.proximity.signed_distance(h, points) for h in hulls], axis=0)
    for within in (np.inf, 0.01):
        for point, expected in zip(points, truth, strict=True):
            distance, direction = ik._piece_distance(point, within=within)
            if expected < within:
                assert abs(distance - expected) < 1e-6
                step = ik._piece_distance(point + 1e-4 * direction)[0]
                assert step > distance
            else:
                assert distance >= within - 1e-9
