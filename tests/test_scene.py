"""The scene: resting poses, the resting check, signed distances, the table in the plant."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import drake_grasp as dg
from drake_grasp.scene import BoxObstacle, Scene, resting_scene


@pytest.fixture(scope="module")
def box() -> dg.GraspObject:
    return dg.load_object(trimesh.creation.box((0.06, 0.04, 0.10)), name="box")


def test_a_box_rests_on_its_largest_face(box):
    scene = resting_scene(box, table_height=0.7)
    vertices = box.mesh.vertices @ scene.X_WO[:3, :3].T + scene.X_WO[:3, 3]
    assert vertices[:, 2].min() == pytest.approx(0.7, abs=1e-9)
    assert np.ptp(vertices[:, 2]) == pytest.approx(0.04, abs=1e-9)  # lying on the 6 x 10 face
    com = scene.X_WO[:3, :3] @ box.com + scene.X_WO[:3, 3]
    np.testing.assert_allclose(com[:2], [0.0, 0.0], atol=1e-9)


def test_a_pose_that_floats_sinks_or_tips_is_refused(box):
    up = np.eye(4)
    up[2, 3] = 0.05  # the 10 cm side upright, bottom at z = 0
    Scene(X_WO=up).check_resting(box)
    for dz, word in ((0.01, "floats"), (-0.01, "sinks")):
        X = up.copy()
        X[2, 3] += dz
        with pytest.raises(dg.InvalidParameterError, match=word):
            Scene(X_WO=X).check_resting(box)
    # balanced on an edge, its centre of mass beside the edge it stands on: tips over
    tilt = trimesh.transformations.rotation_matrix(np.radians(30), [0, 1, 0])
    corner = box.mesh.vertices @ tilt[:3, :3].T
    tilt[2, 3] = -corner[:, 2].min()
    with pytest.raises(dg.InvalidParameterError, match="tip over"):
        Scene(X_WO=tilt).check_resting(box)


def test_signed_distance_in_the_object_frame(box):
    scene = resting_scene(box, obstacles=(BoxObstacle([0.02, 0.2, 0.2],
                                                      _translation([0.1, 0.0, 0.1])),))
    geometry = scene.in_object_frame()
    X_OW = np.linalg.inv(scene.X_WO)

    def in_object(p_W):
        return X_OW[:3, :3] @ np.asarray(p_W, float) + X_OW[:3, 3]

    # 3 cm above the table, far from the wall
    assert geometry.signed_distance(in_object([-0.2, 0.0, 0.03])) == pytest.approx(0.03)
    # 1 cm under the table
    assert geometry.signed_distance(in_object([-0.2, 0.0, -0.01])) == pytest.approx(-0.01)
    # 5 mm in front of the wall's face at x = 0.09, 10 cm up
    assert geometry.signed_distance(in_object([0.085, 0.0, 0.1])) == pytest.approx(0.005)
    # inside the wall, 4 mm from its nearest face
    assert geometry.signed_distance(in_object([0.094, 0.0, 0.1])) == pytest.approx(-0.004)
    np.testing.assert_allclose(geometry.up, scene.X_WO[:3, :3].T @ [0, 0, 1])


def test_scene_json_round_trip(box):
    scene = resting_scene(box, obstacles=(BoxObstacle([0.1, 0.2, 0.3], _translation([1, 2, 3])),))
    again = Scene.from_dict(scene.to_dict())
    np.testing.assert_allclose(again.X_WO, scene.X_WO)
    assert again.table_height == scene.table_height
    np.testing.assert_allclose(again.obstacles[0].size, [0.1, 0.2, 0.3])


def test_the_table_is_in_the_plant_and_filtered_against_the_welded_object(box):
    from drake_grasp.plant import build_plant

    scene = resting_scene(box)
    hand = dg.load_hand(dg.bundled_hand("three_finger_hand"))
    system = build_plant(hand, box, scene=scene.in_object_frame())
    assert len(system.scene_geometries) == 1
    context, _ = system.create_context()
    query = system.scene_graph.get_query_output_port().Eval(
        system.scene_graph.GetMyContextFromRoot(context))
    table, pieces = set(system.scene_geometries), set(system.piece_geometries)
    pairs = [{p.id_A, p.id_B} for p in query.ComputeSignedDistancePairwiseClosestPoints(1.0)]
    assert any(ids & table for ids in pairs)  # the hand sees the table
    assert not any(ids & table and ids & pieces for ids in pairs)  # both welded: filtered


def _translation(p) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = p
    return X
