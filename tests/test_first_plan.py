"""The first plan on a new object (issue 15): the convex decomposition runs in the background,
candidates whose contacts lie on the convex hull are refined against the hull without waiting
for it, and the result does not depend on what is cached."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import MODELS, ycb_object

import drake_grasp as dg
from drake_grasp import decomposition
from drake_grasp import planner as planner_module
from drake_grasp.errors import InvalidParameterError


def _l_shape() -> trimesh.Trimesh:
    """An L-shaped prism (metres): the square [0, 0.04]^2 minus [0.02, 0.04]^2, 0.06 deep.
    Its hull cuts the inner corner (0.02, 0.02) off along the plane x + y = 0.06."""
    outline = np.array([(0, 0), (0.04, 0), (0.04, 0.02), (0.02, 0.02), (0.02, 0.04), (0, 0.04)])
    fan = np.array([(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)])  # counter-clockwise
    return trimesh.creation.extrude_triangulation(outline, fan, 0.06)


def test_hull_gaps_known_answer():
    """On the L: zero on the outer faces; at the inner corner the hull's facet
    x + y = 0.06 is (0.06 - 0.04) / sqrt(2) away; elsewhere on the inner faces the distance
    to that facet, by hand."""
    mesh = _l_shape()
    points = np.array(
        [
            [0.0, 0.01, 0.03],  # outer face x = 0
            [0.03, 0.0, 0.03],  # outer face y = 0
            [0.02, 0.02, 0.03],  # the inner corner
            [0.03, 0.02, 0.03],  # inner face y = 0.02, halfway
        ]
    )
    gaps = decomposition.hull_gaps(mesh, points)
    expected = [0.0, 0.0, 0.02 / np.sqrt(2), 0.01 / np.sqrt(2)]
    np.testing.assert_allclose(gaps, expected, atol=1e-9)


def test_hull_gaps_refuses_bad_points():
    with pytest.raises(InvalidParameterError, match=r"\(n, 3\)"):
        decomposition.hull_gaps(_l_shape(), np.zeros((2, 2)))
    with pytest.raises(InvalidParameterError, match="finite"):
        decomposition.hull_gaps(_l_shape(), np.array([[np.nan, 0.0, 0.0]]))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty $DRAKE_GRASP_CACHE and decomposition memory cache."""
    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    monkeypatch.setattr(decomposition, "_memory", {})
    return tmp_path


def test_background_decomposition_is_collected_not_run_twice(cache, monkeypatch):
    """start_decomposition runs CoACD in a child while the caller goes on; convex_pieces
    then takes that child's pieces (it does not start CoACD itself), caches them on disk,
    and a second start finds the cache and starts nothing."""
    mesh = _l_shape()
    job = decomposition.start_decomposition(mesh)
    assert job is not None
    assert decomposition.start_decomposition(mesh) is None  # already running

    def no_second_run(*args, **kwargs):
        raise AssertionError("convex_pieces ran CoACD although a child was running")

    monkeypatch.setattr(decomposition, "_run_coacd", no_second_run)
    got = decomposition.convex_pieces(mesh)
    assert got.method == "coacd" and not got.from_cache and len(got.pieces) >= 2
    assert job.done()
    name = decomposition.cache_name(decomposition.mesh_hash(mesh))
    assert (cache / "convex" / f"{name}.npz").is_file()
    assert not list((cache / "convex").glob(".coacd-*"))  # the child's files are gone
    decomposition._memory.clear()
    assert decomposition.start_decomposition(mesh) is None  # cached
    again = decomposition.convex_pieces(mesh)
    assert again.from_cache
    for a, b in zip(got.pieces, again.pieces, strict=True):
        np.testing.assert_array_equal(a, b)


def test_background_wait_times_out_and_leaves_it_running(cache):
    mesh = _l_shape()
    job = decomposition.start_decomposition(mesh)
    assert job is not None
    try:
        with pytest.raises(decomposition.DecompositionTimeoutError):
            decomposition.convex_pieces(mesh, timeout=1e-3)
        assert decomposition._running_job(decomposition.cache_name(decomposition.mesh_hash(mesh)))
        assert len(decomposition.convex_pieces(mesh).pieces) >= 2  # and it still finishes
    finally:
        job.cancel()


def test_finished_background_decompositions_are_cached_without_being_asked(cache):
    mesh = _l_shape()
    job = decomposition.start_decomposition(mesh)
    assert job is not None
    assert decomposition.collect_finished() == 0 or job.done()  # running: nothing to cache
    while not job.done():
        time.sleep(0.05)
    assert decomposition.collect_finished() == 1
    name = decomposition.cache_name(decomposition.mesh_hash(mesh))
    assert (cache / "convex" / f"{name}.npz").is_file()
    assert decomposition._running_job(name) is None


def test_no_child_outlives_the_process(tmp_path):
    """A process that exits while its background decomposition runs stops the child and
    caches nothing."""
    import os
    import subprocess
    import sys

    script = (
        "import numpy as np, trimesh\n"
        "from drake_grasp import decomposition\n"
        "mesh = trimesh.creation.torus(0.05, 0.02)\n"
        "job = decomposition.start_decomposition(mesh)\n"
        "print(job._child.pid, flush=True)\n"
    )
    package_root = str(Path(dg.__file__).resolve().parents[1])  # the drake_grasp under test
    path = os.pathsep.join(filter(None, [package_root, os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "DRAKE_GRASP_CACHE": str(tmp_path), "PYTHONPATH": path}
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
    )
    pid = int(out.stdout.split()[0])
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert not list((tmp_path / "convex").glob("*.npz"))
    assert not list((tmp_path / "convex").glob(".coacd-*"))


def test_a_failed_background_decomposition_is_reported_then_started_anew(cache, monkeypatch):
    """A child that fails (here: not Python at all) is a RuntimeError with its exit status
    for the caller that collects it, and is forgotten: the next call decomposes anew."""
    import sys

    mesh = _l_shape()
    with monkeypatch.context() as patch:
        patch.setattr(sys, "executable", "false")
        assert decomposition.start_decomposition(mesh) is not None
    with pytest.raises(RuntimeError, match="exit status 1"):
        decomposition.convex_pieces(mesh)
    assert not list((cache / "convex").glob(".coacd-*"))
    runs = []

    def stand_in(mesh, params, *args):
        runs.append(1)
        return (np.asarray(mesh.convex_hull.vertices),)

    monkeypatch.setattr(decomposition, "_run_coacd", stand_in)
    assert len(decomposition.convex_pieces(mesh).pieces) == 1 and runs == [1]


@pytest.fixture
def apple():
    # The apple's contact-pipeline candidates 2 and 3 (four-finger hand, n = 4, seed 0) lie
    # on its convex hull (within 0.1 mm); candidate 0 is in the stem's dimple, 8 mm inside.
    return ycb_object("013")


def _planner(**kwargs) -> dg.GraspPlanner:
    return dg.GraspPlanner(MODELS / "four_finger_hand.sdf", dg.PlannerParameters(**kwargs))


def test_first_plan_does_not_wait_for_a_decomposition_it_does_not_need(
    apple, tmp_path, monkeypatch
):
    """A cold first plan whose grasps all come from hull candidates never asks for the
    pieces: convex_pieces (which would wait for CoACD) is not called, and the plan
    returns the same grasps as a warm one whose pieces are cached (here: stand-ins)."""
    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    started, asked = [], []
    monkeypatch.setattr(
        planner_module, "start_decomposition", lambda mesh, key: started.append(key)
    )

    def pieces_asked(mesh, *args, **kwargs):
        asked.append(kwargs.get("timeout"))
        return decomposition.hull_pieces(mesh)

    monkeypatch.setattr(planner_module, "convex_pieces", pieces_asked)
    planner = _planner()
    hand = planner.hand
    cold = planner.plan(apple, n_fingers=4, num_grasps=2)
    assert started == [apple.mesh_hash]  # the decomposition was started, in the background
    assert cold.grasps, cold.refinement.message
    assert asked == [], "the first plan waited for the convex pieces"
    assert cold.refinement.hull_refined >= len(cold.grasps)
    assert cold.refinement.seconds["decomposition_wait"] == 0.0
    for grasp in cold.grasps:
        # Against the hull, which contains the apple: within the IK's tolerances of the
        # true surface and no deeper into it.
        assert grasp.max_penetration <= 1e-3 and grasp.contact_residuals.max() <= 1e-3
        residual = np.abs(
            trimesh.proximity.signed_distance(apple.mesh, grasp.sphere_centers)
        )  # |distance| of the sphere centres from the true surface
        radii = np.array([hand.finger(f).radius for f in grasp.fingers])
        assert np.abs(residual - radii).max() <= 1e-3

    # Warm: same input and seed, a new planner, the pieces "cached": the same grasps.
    warm = _planner().plan(apple, n_fingers=4, num_grasps=2)
    assert [g.contact.rank for g in warm.grasps] == [g.contact.rank for g in cold.grasps]
    for a, b in zip(cold.grasps, warm.grasps, strict=True):
        np.testing.assert_allclose(a.joint_positions, b.joint_positions, atol=1e-9)


def test_candidates_off_the_hull_wait_for_the_pieces(apple, tmp_path, monkeypatch):
    """With ``hull_first=False`` every candidate waits for the pieces, before the first IK;
    with it, a plan that needs more grasps than the hull's candidates give asks for them
    once, after the hull's candidates."""
    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    monkeypatch.setattr(planner_module, "start_decomposition", lambda mesh, key: None)
    asked = []

    def pieces_asked(mesh, *args, **kwargs):
        asked.append(1)
        return decomposition.hull_pieces(mesh)

    monkeypatch.setattr(planner_module, "convex_pieces", pieces_asked)
    off = _planner(hull_first=False).plan(apple, n_fingers=4, num_grasps=1)
    assert asked == [1] and off.refinement.hull_refined == 0 and off.grasps
    asked.clear()
    many = _planner(candidates_per_grasp=1, max_candidates=6).plan(apple, n_fingers=4, num_grasps=6)
    assert asked == [1]
    assert many.refinement.hull_refined > 0
    assert many.refinement.refined > many.refinement.hull_refined  # pieces' candidates too


def test_a_convex_object_has_one_system(box_object, tmp_path, monkeypatch):
    """A convex mesh is its own hull: no hull-first pass, no background decomposition."""
    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    assert decomposition.start_decomposition(box_object.mesh) is None
    systems = planner_module._ObjectSystems(_planner(), box_object, None)
    assert not systems.hull_first


def test_the_fast_no_stops_where_it_stops_without_the_hull_pass(tmp_path, monkeypatch):
    """The stop rule of the fast "no" judges the candidates in the pipeline's order, so the
    hull-first pass (which refines some later candidates first) stops at the same candidate
    with the same sentence (the bleach bottle, 1.1 kg, is too heavy for this hand's
    fingertips). The pieces are the hull here, so both orders see the same outcomes. (With
    hull_tips_on_surface the rule judges every decided candidate instead: the next test.)"""
    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    monkeypatch.setattr(planner_module, "start_decomposition", lambda mesh, key: None)
    monkeypatch.setattr(
        planner_module, "convex_pieces", lambda mesh, *a, **k: decomposition.hull_pieces(mesh)
    )
    bleach = ycb_object("021")
    reports = [
        _planner(hull_first=flag, hull_tips_on_surface=False)
        .plan(bleach, n_fingers=4, num_grasps=2)
        .refinement
        for flag in (False, True)
    ]
    assert reports[0].stopped and reports[1].stopped == reports[0].stopped
    assert reports[1].hull_refined > 0  # the hull pass ran


def test_inside_depth_known_answers():
    """The tips-on-surface measure of a tip body's other shapes (HandIK._tip_penetration):
    how deep a point lies inside a box, sphere, cylinder or capsule (Drake's frames: centred,
    axis z), by hand."""
    from drake_grasp.ik import _inside_depth

    p = np.array([[0.0, 0.0, 0.0], [0.009, 0.0, 0.0], [0.0, 0.0, 0.024], [0.02, 0.0, 0.0]])
    box = _inside_depth("box", np.array([0.01, 0.02, 0.03]), p)
    np.testing.assert_allclose(box, [0.01, 0.001, 0.006, -0.01], atol=1e-12)
    sphere = _inside_depth("sphere", np.array([0.01]), p)
    np.testing.assert_allclose(sphere, [0.01, 0.001, -0.014, -0.01], atol=1e-12)
    # radius 0.01, half-length 0.02: the capsule's caps reach z = 0.03, the cylinder's 0.02.
    size = np.array([0.01, 0.02])
    cylinder = _inside_depth("cylinder", size, p)
    np.testing.assert_allclose(cylinder, [0.01, 0.001, -0.004, -0.01], atol=1e-12)
    capsule = _inside_depth("capsule", size, p)
    np.testing.assert_allclose(capsule, [0.01, 0.001, 0.006, -0.01], atol=1e-12)


def _pieces_never_asked(monkeypatch) -> list:
    """Record every call of the planner's convex_pieces (answered with the hull, so that a
    test that wrongly waits still finishes) and start no background decomposition."""
    asked = []

    def pieces_asked(mesh, *args, **kwargs):
        asked.append(1)
        return decomposition.hull_pieces(mesh)

    monkeypatch.setattr(planner_module, "start_decomposition", lambda mesh, key: None)
    monkeypatch.setattr(planner_module, "convex_pieces", pieces_asked)
    return asked


def test_off_hull_contacts_are_planned_on_the_hull_with_the_tips_on_the_true_surface(
    tmp_path, monkeypatch
):
    """The potted meat can's first candidates all have a contact 2 to 5 mm inside the convex
    hull (its scan's bumps and rims), so hull-first alone waits for the pieces. With
    hull_tips_on_surface they are refined against the hull with the fingertips on the true
    surface: the grasps come without asking for the pieces, their contacts lie off the hull,
    each sphere touches the true mesh within the IK's contact tolerance and enters it by at
    most the penetration tolerance, and a warm plan returns the same grasps."""
    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    can = ycb_object("010")
    asked = _pieces_never_asked(monkeypatch)
    planner = _planner(hull_tips_on_surface=True)
    cold = planner.plan(can, n_fingers=4, num_grasps=2)
    assert cold.grasps, cold.refinement.message
    assert asked == [], "the plan waited for the convex pieces"
    assert cold.refinement.hull_tips_refined >= 1
    tolerance = planner_module._ObjectSystems(planner, can, None).hull_tolerance
    gaps = [decomposition.hull_gaps(can.mesh, g.contact.points).max() for g in cold.grasps]
    assert max(gaps) > tolerance  # a grasp hull-first alone could not plan without the pieces
    ik = planner.config.ik
    for grasp in cold.grasps:
        radii = np.array([planner.hand.finger(f).radius for f in grasp.fingers])
        outside = -trimesh.proximity.signed_distance(can.mesh, grasp.sphere_centers)
        assert np.abs(outside - radii).max() <= ik.contact_tolerance + 1e-9
        assert (radii - outside).max() <= ik.penetration_tolerance + 1e-9
        assert grasp.max_penetration <= ik.penetration_tolerance
    warm = _planner(hull_tips_on_surface=True).plan(can, n_fingers=4, num_grasps=2)
    assert [g.contact.rank for g in warm.grasps] == [g.contact.rank for g in cold.grasps]
    for a, b in zip(cold.grasps, warm.grasps, strict=True):
        np.testing.assert_allclose(a.joint_positions, b.joint_positions, atol=1e-9)
    # Without the tips pass the same plan needs the pieces.
    _planner(hull_tips_on_surface=False).plan(can, n_fingers=4, num_grasps=2)
    assert asked, "hull-first alone planned the can without the pieces"


def _l_block() -> trimesh.Trimesh:
    """An L-shaped prism the size of a hand-held object: the square [0, 0.06]^2 minus
    [0.03, 0.06]^2, 0.06 deep, subdivided (5120 faces) so that the contact pipeline finds
    regions on its inner faces; the hull cuts the inner corner off 21 mm deep."""
    outline = np.array([(0, 0), (0.06, 0), (0.06, 0.03), (0.03, 0.03), (0.03, 0.06), (0, 0.06)])
    fan = np.array([(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)])
    mesh = trimesh.creation.extrude_triangulation(outline, fan, 0.06)
    for _ in range(4):
        mesh = mesh.subdivide()
    return mesh


def test_tips_on_the_true_surface_of_a_concave_corner(tmp_path, monkeypatch):
    """On the L block's first candidate with a contact deep in the inner corner (at least
    10 mm inside the hull; the four-finger hand, n = 3): against the hull alone, the sphere
    of that contact is pushed out to the hull, millimetres off the true surface; with the tips
    on the true surface every sphere touches the true mesh within the contact tolerance,
    nothing enters the object by more than the penetration tolerance, and the spheres are
    where the IK against the L's exact pieces (two boxes) puts them, within 1 mm."""
    from drake_grasp.pipeline import ContactPlanner

    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    obj = dg.load_object(_l_block(), mass=0.1, name="L block")
    planner = _planner(hull_tips_on_surface=True)
    systems = planner_module._ObjectSystems(planner, obj, None)
    contacts = ContactPlanner(obj, planner.hand_parameters(3), planner.config.pipeline)
    candidates = contacts.plan(3, seed=0, num_grasps=12).grasps
    deep = next(c for c in candidates if decomposition.hull_gaps(obj.mesh, c.points).max() > 0.01)
    gaps = decomposition.hull_gaps(obj.mesh, deep.points)
    ik = systems.hull()[1]
    params = planner.config.ik

    def sphere_offsets(result) -> np.ndarray:
        radii = np.array([planner.hand.finger(f).radius for f in result.fingers])
        outside = -trimesh.proximity.signed_distance(obj.mesh, result.sphere_centers)
        return outside - radii  # 0: touching the true surface

    on_hull = ik.solve(deep)
    if on_hull.success:  # it "touches" the hull, and misses the object
        k = int(np.argmax(gaps))  # the result lists contacts in the candidate's order
        assert sphere_offsets(on_hull)[k] > 5 * params.contact_tolerance
    tips = ik.solve(deep, tips_on_surface=True)
    assert tips.success, tips.reason
    assert np.abs(sphere_offsets(tips)).max() <= params.contact_tolerance + 1e-9
    assert tips.max_penetration <= params.penetration_tolerance
    # The independent check: the L's exact convex pieces (its two boxes), what a perfect
    # decomposition gives; the IK against them puts the fingertips where the tips pass did.
    boxes = (
        trimesh.creation.box(bounds=[[0, 0, 0], [0.06, 0.03, 0.06]]).vertices,
        trimesh.creation.box(bounds=[[0, 0.03, 0], [0.03, 0.06, 0.06]]).vertices,
    )
    exact = systems._build(decomposition.ConvexDecomposition(boxes, False, 0.0, "exact"))[1]
    truth = exact.solve(deep)
    assert truth.success, truth.reason
    assert tips.fingers == truth.fingers
    np.testing.assert_allclose(tips.sphere_centers, truth.sphere_centers, atol=1e-3)


def test_a_too_heavy_object_gets_its_no_without_the_pieces(tmp_path, monkeypatch):
    """The bleach bottle (1.1 kg) is too heavy for the four-finger hand's fingertips at
    n = 4. Hull-first alone decides one of its first candidates against the hull and waits
    for the pieces for the others; with the tips pass the candidates are decided against the
    hull, the stop rule fires on them, and the "no" comes with the same reason without asking
    for the pieces."""
    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    bleach = ycb_object("021")
    asked = _pieces_never_asked(monkeypatch)
    fast = _planner(hull_tips_on_surface=True).plan(bleach, n_fingers=4, num_grasps=2)
    assert asked == [], "the no waited for the convex pieces"
    assert not fast.grasps and fast.refinement.hull_tips_refined > 0
    too_heavy = "is too heavy for 4-finger fingertip grasps of this hand"
    assert too_heavy in fast.refinement.stopped
    slow = _planner(hull_tips_on_surface=False).plan(bleach, n_fingers=4, num_grasps=2)
    assert asked and not slow.grasps and too_heavy in slow.refinement.stopped

    # The same sentence up to its numbers (the two IKs reach different candidates: the tips
    # on the true surface reach one that the hull's spheres do not).
    def shape(text):
        return re.sub(r"\d+(\.\d+)?", "#", text).split(": ")[:2]

    assert shape(fast.refinement.stopped) == shape(slow.refinement.stopped)
