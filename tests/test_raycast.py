"""Ray casting: both engines give the same first hits and far-side exits."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import sphere_mesh

import drake_grasp as dg
from drake_grasp.parameters import HandParameters
from drake_grasp.pipeline import ContactPlanner
from drake_grasp.raycast import EMBREE_AVAILABLE, RayCaster


def _rays(count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    origins = rng.uniform(-0.06, 0.06, size=(count, 3))
    directions = rng.normal(size=(count, 3))
    return origins, directions / np.linalg.norm(directions, axis=1)[:, None]


def test_python_engine_hits_a_sphere_where_geometry_says():
    caster = RayCaster(sphere_mesh(radius=0.04, subdivisions=5), backend="python")
    origins = np.zeros((50, 3))
    _, directions = _rays(50)
    hits = caster.first_hits(origins, directions)
    assert hits.hit.all()
    np.testing.assert_allclose(hits.distance, 0.04, atol=1e-4)
    outside = caster.first_hits(np.array([[0.1, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    assert not outside.hit[0] and np.isinf(outside.distance[0])


@pytest.mark.skipif(not EMBREE_AVAILABLE, reason="embreex is not installed")
def test_embree_and_python_engines_agree(mug_object):
    mesh = mug_object.mesh
    embree, python = RayCaster(mesh, "embree"), RayCaster(mesh, "python")
    origins, directions = _rays(400)
    a, b = embree.first_hits(origins, directions), python.first_hits(origins, directions)
    assert a.hit.sum() > 100
    np.testing.assert_array_equal(a.hit, b.hit)
    np.testing.assert_allclose(a.distance[a.hit], b.distance[b.hit], atol=1e-6)
    # Faces can differ only on an edge shared by two faces (same point).
    np.testing.assert_allclose(a.point[a.hit], b.point[b.hit], atol=1e-6)
    c = embree.first_exits(origins, directions, 0.01)
    d = python.first_exits(origins, directions, 0.01)
    np.testing.assert_array_equal(c.hit, d.hit)
    np.testing.assert_allclose(c.point[c.hit], d.point[d.hit], atol=1e-6)


@pytest.mark.skipif(not EMBREE_AVAILABLE, reason="embreex is not installed")
def test_the_pipeline_gives_the_same_grasps_with_either_engine(mug_object):
    hand, params = HandParameters(), dg.PipelineParameters()
    a = ContactPlanner(mug_object, hand, params, ray_backend="embree").plan(3)
    b = ContactPlanner(mug_object, hand, params, ray_backend="python").plan(3)
    assert a.report.ray_backend == "embree" and b.report.ray_backend == "python"
    assert len(a.grasps) == len(b.grasps) > 0
    for x, y in zip(a.grasps, b.grasps, strict=True):
        np.testing.assert_allclose(x.points, y.points, atol=1e-6)


def test_first_exit_crosses_a_cavity(mug_object):
    """From the outer wall through the axis, the first exit beyond the axis is the far outer
    wall, not the near inner wall."""
    caster = RayCaster(mug_object.mesh)
    origin = np.array([[-0.04 - 1e-4, 0.0, 0.07]])
    direction = np.array([[1.0, 0.0, 0.0]])
    first = caster.first_hits(origin, direction)
    assert first.distance[0] == pytest.approx(1e-4, abs=1e-5)  # enters at the outer wall
    near_exit = caster.first_exits(origin, direction, 0.0)
    assert near_exit.point[0, 0] == pytest.approx(-0.036, abs=1e-3)  # inner wall, near side
    far_exit = caster.first_exits(origin, direction, 0.04)
    assert far_exit.point[0, 0] == pytest.approx(0.04, abs=1e-3)  # outer wall, far side


def test_unknown_backend_is_refused(sphere_object):
    with pytest.raises(dg.InvalidParameterError, match="ray backend"):
        RayCaster(sphere_object.mesh, "optix")
