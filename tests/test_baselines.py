"""The force-closure-filtered surface baseline (drake_grasp.baselines.surface_closure_candidates)
on spheres, with the shipped three-finger hand, so it runs on a clone alone.

Independent checker: on a sphere the contact normals are radial. If every normal of a set lies
within an angle alpha of one unit axis a and alpha + atan(mu) < 90 degrees, every force in every
friction cone has a positive component along -a, so no positive combination of them is zero and
the set cannot be force closure (whatever the torque). Such sets must be dropped."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from conftest import sphere_mesh

import drake_grasp as dg
from drake_grasp import baselines
from drake_grasp.quality import force_closure_epsilon


@pytest.fixture(scope="module")
def planner() -> dg.GraspPlanner:
    return dg.GraspPlanner(dg.bundled_hand("three_finger_hand"))


def _epsilon(planner: dg.GraspPlanner, obj: dg.GraspObject, c) -> float:
    p = planner.config.pipeline
    return force_closure_epsilon(
        c.points,
        c.normals,
        obj.com,
        obj.characteristic_length,
        p.friction,
        p.cone_edges,
        p.torsional_friction,
    )


def _in_one_narrow_cap(normals: np.ndarray, friction: float) -> bool:
    """True when all normals are within alpha of their mean direction, alpha + atan(mu) < 90 deg
    (the module docstring's sufficient condition for *not* force closure)."""
    axis = normals.mean(axis=0)
    axis /= np.linalg.norm(axis)
    alpha = max(math.acos(float(np.clip(n @ axis, -1.0, 1.0))) for n in normals)
    return alpha + math.atan(friction) < math.pi / 2


def test_sets_in_one_narrow_cap_are_dropped(planner):
    # An apple-size sphere: the relaxed hand placed at a hull point touches one side only.
    sphere = dg.load_object(sphere_mesh(0.04), name="sphere")
    pool = baselines.surface_approach_candidates(planner, sphere, 3, 100, seed=0)
    friction = planner.config.pipeline.friction
    capped = [c for c in pool if _in_one_narrow_cap(c.normals, friction)]
    assert capped, "the test needs sets that are provably not force closure"
    assert all(_epsilon(planner, sphere, c) <= 0 for c in capped)
    kept = baselines.surface_closure_candidates(planner, sphere, 3, 10, seed=0, samples=100)
    kept_points = [c.points for c in kept]
    for c in capped:
        assert not any(np.array_equal(c.points, k) for k in kept_points)


def test_kept_sets_are_force_closure_ranked_by_epsilon_and_deterministic(planner):
    sphere = dg.load_object(sphere_mesh(0.02), name="small sphere")
    min_epsilon = planner.config.pipeline.min_epsilon
    assert min_epsilon > 0
    pool = baselines.surface_approach_candidates(planner, sphere, 3, 200, seed=3)
    scores = np.array([_epsilon(planner, sphere, c) for c in pool])
    closure = np.flatnonzero(scores >= min_epsilon)
    assert len(closure) > 5 and len(closure) < len(pool), "the pool must mix both kinds"
    kept = baselines.surface_closure_candidates(planner, sphere, 3, 5, seed=3, samples=200)
    assert len(kept) == 5
    best = closure[np.argsort(-scores[closure], kind="stable")][:5]
    for r, (c, i) in enumerate(zip(kept, best, strict=True)):
        np.testing.assert_array_equal(c.points, pool[i].points)
        np.testing.assert_array_equal(c.palm_direction, pool[i].palm_direction)
        assert c.epsilon == pytest.approx(scores[i]) and c.epsilon > 0
        assert c.rank == r and c.candidate_index == r
        assert not _in_one_narrow_cap(c.normals, planner.config.pipeline.friction)
    assert all(a.epsilon >= b.epsilon for a, b in itertools.pairwise(kept))
    # the whole force-closure part of the pool when the count allows it, nothing else
    everything = baselines.surface_closure_candidates(planner, sphere, 3, 200, seed=3, samples=200)
    assert len(everything) == len(closure)
    again = baselines.surface_closure_candidates(planner, sphere, 3, 5, seed=3, samples=200)
    for a, b in zip(kept, again, strict=True):
        np.testing.assert_array_equal(a.points, b.points)


def test_surface_closure_rejects_bad_counts(planner):
    sphere = dg.load_object(sphere_mesh(0.02), name="small sphere")
    with pytest.raises(dg.InvalidParameterError):
        baselines.surface_closure_candidates(planner, sphere, 3, 0)
    with pytest.raises(dg.InvalidParameterError):
        baselines.surface_closure_candidates(planner, sphere, 3, 10, samples=5)
