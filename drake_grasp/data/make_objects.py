"""Writes the objects bundled with drake_grasp (run from the repository root):

    python -m drake_grasp.data.make_objects

* ``mug.obj``: a mug of 8 cm diameter and 10 cm height with a handle; watertight, metres,
  origin at the centre of its base. Concave inside (the cavity), convex outside, sharp rim.
* ``convex/<mesh hash>_<parameter hash>.npz``: each bundled object's convex pieces with the
  default CoACD settings (:mod:`drake_grasp.decomposition`), so a first plan on a bundled object
  does not wait for CoACD. ``python -m drake_grasp.data.make_objects --convex`` writes only
  these (after a change of the decomposition defaults).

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
    profile = np.array(
        [
            [0.0, 0.0],
            [radius, 0.0],
            [radius, height],
            [radius - wall, height],
            [radius - wall, bottom],
            [0.0, bottom],
        ]
    )
    cup = trimesh.creation.revolve(profile, sections=96)
    handle = trimesh.creation.torus(0.026, 0.006, major_sections=48, minor_sections=16)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([radius + 0.004, 0.0, 0.052])
    body = trimesh.creation.cylinder(radius=radius - 0.001, height=0.3)
    outer_handle = trimesh.boolean.difference([handle, body], engine="manifold")
    mug = trimesh.boolean.union([cup, outer_handle], engine="manifold")
    mug.vertices = np.round(mug.vertices, 7)  # stable text output across platforms
    return mug


def write_convex_pieces() -> list[Path]:
    """Decompose every bundled object with the default settings into ``convex/``."""
    from drake_grasp import decomposition, load_object

    written = []
    for path in sorted(HERE.glob("*.obj")):
        obj = load_object(path)
        pieces = decomposition.convex_pieces(obj.mesh, obj.mesh_hash, use_cache=False).pieces
        file = HERE / "convex" / f"{decomposition.cache_name(obj.mesh_hash)}.npz"
        for stale in (HERE / "convex").glob(f"{obj.mesh_hash}_*.npz"):
            stale.unlink()
        decomposition.write_pieces(file, pieces)
        written.append(file)
        print(f"wrote {file}: {len(pieces)} pieces")
    return written


def main() -> None:
    import sys

    if "--convex" not in sys.argv[1:]:
        mesh = make_mug()
        mesh.export(HERE / "mug.obj", include_normals=False, include_texture=False)
        print(f"wrote {HERE / 'mug.obj'}: {len(mesh.faces)} faces, watertight {mesh.is_watertight}")
    write_convex_pieces()


if __name__ == "__main__":
    main()
