"""The bundled objects are what their generator writes, and they plan."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import drake_grasp as dg


def test_bundled_mug_matches_its_generator():
    # The same solid, compared as geometry: the boolean library's triangulation (its face
    # count) changes between releases.
    pytest.importorskip("manifold3d")
    from drake_grasp.data.make_objects import make_mug

    committed = dg.load_object(dg.bundled_object("mug"))
    generated = make_mug()
    assert committed.watertight and committed.mass_method == "exact"
    np.testing.assert_allclose(committed.mesh.bounds, generated.bounds, atol=1e-5)
    assert committed.mesh.volume == pytest.approx(generated.volume, rel=1e-3)
    # Every committed vertex lies on the generated surface, and the other way round.
    _, distance, _ = trimesh.proximity.closest_point(generated, committed.mesh.vertices)
    assert distance.max() < 5e-4
    _, distance, _ = trimesh.proximity.closest_point(committed.mesh, generated.vertices)
    assert distance.max() < 5e-4


def test_unknown_bundled_object():
    with pytest.raises(dg.InvalidParameterError, match="available"):
        dg.bundled_object("teapot")


def test_bundled_objects_ship_their_convex_pieces(tmp_path, monkeypatch):
    """The mug's pieces come with the package for the current mesh and decomposition
    defaults (regenerate with ``python -m drake_grasp.data.make_objects --convex``), so its
    first plan runs no CoACD; they lie on the mug's surface."""
    from drake_grasp import decomposition

    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))  # an empty cache
    monkeypatch.setattr(decomposition, "_memory", {})
    obj = dg.load_object(dg.bundled_object("mug"))
    got = decomposition.convex_pieces(obj.mesh, obj.mesh_hash)
    assert got.method == "shipped" and got.from_cache and len(got.pieces) > 1
    assert not (tmp_path / "convex").exists()
    _, distance, _ = trimesh.proximity.closest_point(obj.mesh, np.vstack(got.pieces))
    assert distance.max() < 0.003
