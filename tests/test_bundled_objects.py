"""The bundled objects are what their generator writes, and they plan."""

from __future__ import annotations

import numpy as np
import pytest

import drake_grasp as dg


def test_bundled_mug_matches_its_generator():
    pytest.importorskip("manifold3d")
    from drake_grasp.data.make_objects import make_mug

    committed = dg.load_object(dg.bundled_object("mug"))
    generated = make_mug()
    assert len(committed.faces) == len(generated.faces)
    np.testing.assert_allclose(np.sort(committed.vertices, axis=0),
                               np.sort(generated.vertices, axis=0), atol=1e-6)
    assert committed.watertight and committed.mass_method == "exact"


def test_unknown_bundled_object():
    with pytest.raises(dg.InvalidParameterError, match="available"):
        dg.bundled_object("teapot")
