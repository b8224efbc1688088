"""CoACD in a child process: ``python _coacd_worker.py IN.npz OUT.npz``.

:func:`drake_grasp.decomposition.convex_pieces` runs CoACD here rather than in its own process
because CoACD's C++ loop cannot be interrupted: in a child it can be stopped at once (Ctrl-C,
the plan's time budget) by killing the child, and a stopped run leaves nothing behind. This
file imports only numpy and coacd (not drake_grasp, whose import loads Drake), so the child
starts quickly; it is run as a script, by path.

IN.npz holds ``vertices`` (N, 3), ``faces`` (M, 3) and ``params`` (UTF-8 JSON of
``DecompositionParameters`` as a uint8 array); OUT.npz gets ``vertices`` (the pieces stacked)
and ``offsets`` (piece k is ``vertices[offsets[k]:offsets[k + 1]]``). Both are read without
pickle.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def run_coacd(vertices: np.ndarray, faces: np.ndarray, params: dict) -> list[np.ndarray]:
    """CoACD's pieces of the mesh (vertex arrays; pieces with fewer than 4 vertices or no
    volume dropped; the convex hull's vertices are the caller's fallback when none is left).
    ``params`` holds DecompositionParameters' fields."""
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(vertices, float), np.asarray(faces, np.int64)),
        threshold=params["threshold"],
        max_convex_hull=params["max_pieces"],
        preprocess_mode="auto",
        preprocess_resolution=params["preprocess_resolution"],
        resolution=params["resolution"],
        mcts_nodes=params["mcts_nodes"],
        mcts_iterations=params["mcts_iterations"],
        mcts_max_depth=params["mcts_max_depth"],
        max_ch_vertex=params["max_piece_vertices"],
        seed=params["seed"],
    )
    pieces = []
    for piece_vertices, _faces in parts:
        v = np.asarray(piece_vertices, float)
        if len(v) >= 4 and np.linalg.matrix_rank(v - v.mean(axis=0), tol=1e-9) == 3:
            pieces.append(v)
    return pieces


def main(argv: list[str]) -> int:
    source, target = argv
    with np.load(source, allow_pickle=False) as data:
        vertices, faces = data["vertices"], data["faces"]
        params = json.loads(bytes(data["params"]).decode("utf-8"))
    pieces = run_coacd(vertices, faces, params)
    offsets = np.cumsum([0] + [len(p) for p in pieces]).astype(np.int64)
    stacked = np.vstack(pieces) if pieces else np.zeros((0, 3))
    with open(target, "wb") as stream:  # the parent renames nothing: it reads, then deletes
        np.savez(stream, vertices=stacked, offsets=offsets)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except KeyboardInterrupt:  # the terminal's Ctrl-C reaches the child too
        sys.exit(130)
