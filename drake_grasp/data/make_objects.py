"""Writes the objects bundled with drake_grasp (run from the repository root):

    python -m drake_grasp.data.make_objects

* ``mug.obj``: a mug of 8 cm diameter and 10 cm height with a handle; watertight, metres,
  origin at the centre of its base. Concave inside (the cavity), convex outside, sharp rim.

Needs ``manifold3d`` (``pip install manifold3d``) for the boolean union; only this script needs
it, the committed file is what the package ships. ``tests/test_bundled_objects.py`` checks that
the committed file matches this script's output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent


def make_mug() -> trimesh.Trimesh:
    """The bundled mug (see the module docstring)."""
    radius, height, wall, bottom = 0.04, 0.10, 0.004, 0.006
    profile = np.array([[0.0, 0.0], [radius, 0.0], [radius, height], [radius - wall, height],
                        [radius - wall, bottom], [0.0, bottom]])
    cup = trimesh.creation.revolve(profile, sections=96)
    handle = trimesh.creation.torus(0.026, 0.006, major_sections=48, minor_sections=16)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([radius + 0.004, 0.0, 0.052])
    body = trimesh.creation.cylinder(radius=radius - 0.001, height=0.3)
    outer_handle = trimesh.boolean.difference([handle, body], engine="manifold")
    mug = trimesh.boolean.union([cup, outer_handle], engine="manifold")
    mug.vertices = np.round(mug.vertices, 7)  # stable text output across platforms
    return mug


def main() -> None:
    mesh = make_mug()
    mesh.export(HERE / "mug.obj", include_normals=False, include_texture=False)
    print(f"wrote {HERE / 'mug.obj'}: {len(mesh.faces)} faces, watertight {mesh.is_watertight}")


if __name__ == "__main__":
    main()
