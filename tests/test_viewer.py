"""Meshcat inspection (issue 6): scene structure, controls, browsing, verification playback with
a fake verification result, static page, live server on localhost, CLI options."""

from __future__ import annotations

import argparse
import gc
import socket
import threading
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import drake_grasp as dg
from drake_grasp import meshcat_cli
from drake_grasp import viewer as vw
from drake_grasp.regions import CurvatureClass


@pytest.fixture(scope="module")
def planned() -> dict:
    """Two grasps for n = 2 and two for n = 3 of the bundled mug, with the shipped three-finger
    hand (nothing outside the clone)."""
    planner = dg.GraspPlanner(dg.bundled_hand("three_finger_hand"))
    obj = dg.load_object(dg.bundled_object("mug"))
    results = {n: planner.plan(obj, n_fingers=n, num_grasps=2) for n in (2, 3)}
    for n, result in results.items():
        assert len(result.grasps) == 2, f"n = {n}: {result.refinement.message}"
    return {"planner": planner, "obj": obj, "results": results}


@pytest.fixture(autouse=True)
def _release_meshcats():
    """Drop every Meshcat on this (the creating) thread after each test: Drake aborts when a
    Meshcat is destroyed on another thread, e.g. by a garbage collection there."""
    yield
    gc.collect()


@dataclass
class FakeDirection:
    """Duck-typed stand-in for one push direction of a VerificationResult."""

    times: np.ndarray
    object_poses: np.ndarray
    hand_q: np.ndarray
    passed: bool
    reason: str
    name: str


@dataclass
class FakeVerification:
    directions: list
    passed: bool


def fake_verification(
    grasp: dg.RefinedGrasp, *, poses_as_rows: bool = False, joints_only: bool = False
) -> FakeVerification:
    """Two pushes: +x holds (object still), -z slips (the object drops 2 cm)."""
    times = np.linspace(0.0, 0.5, 26)
    directions = []
    for name, drop, passed in (("+x", 0.0, True), ("-z", 0.02, False)):
        poses = np.repeat(np.eye(4)[None], len(times), axis=0)
        poses[:, 2, 3] = -drop * times / times[-1]
        if poses_as_rows:  # position + quaternion (w, x, y, z)
            poses = np.hstack([poses[:, :3, 3], np.tile([1.0, 0.0, 0.0, 0.0], (len(times), 1))])
        q = grasp.joint_positions if joints_only else grasp.q
        hand_q = np.repeat(np.asarray(q)[None], len(times), axis=0)
        directions.append(
            FakeDirection(
                times, poses, hand_q, passed, "" if passed else "object slipped 20 mm", name
            )
        )
    return FakeVerification(directions, passed=False)


def local_meshcat():
    return vw.start_meshcat("localhost")


def test_show_structure_and_controls(planned: dict) -> None:
    result = planned["results"][3]
    viewer = dg.show(result, local_meshcat())
    meshcat = viewer.meshcat
    root = vw.OBJECT_PATH
    for path in (
        f"{root}/mesh",
        f"{root}/cog",
        f"{root}/regions",
        f"{root}/convex_pieces",
        f"{root}/candidates/n3",
        f"{root}/grasps/n3/g0/contacts",
        f"{root}/grasps/n3/g0/normals",
        f"{root}/grasps/n3/g0/friction_cones",
        f"{root}/grasps/n3/g0/forces",
        f"{root}/grasps/n3/g0/force_line",
        f"{root}/grasps/n3/g1/forces",
        vw.HAND_PATH,
    ):
        assert meshcat.HasPath(path), path
    # One mesh per curvature class present among the grasping regions, named with its colour.
    plan = viewer.contact_plans[3]
    assert plan is not None and not viewer.notes, viewer.notes
    classes = {int(plan.regions.curvature_class[i]) for i in plan.regions.grasping_ids}
    for cls in classes:
        name, _ = vw.CLASS_COLORS[CurvatureClass(cls)]
        assert meshcat.HasPath(f"{root}/regions/{CurvatureClass(cls).label} ({name})")
    # The hand's geometry, posed by the MeshcatVisualizer.
    assert viewer._hand_geometry_paths and all(
        meshcat.HasPath(p) for p in viewer._hand_geometry_paths
    )
    assert set(meshcat.GetSliderNames()) >= {"fingers n", "grasp rank"}
    buttons = set(meshcat.GetButtonNames())
    assert {"previous grasp", "next grasp", "play verification", "toggle convex pieces"} <= buttons
    assert any(b.startswith("info: n=3 #0: score") for b in buttons)
    # Force arrows: one per finger, scaled by magnitude.
    assert viewer.force_scale > 0
    for i, finger in enumerate(result.grasps[0].fingers):
        assert meshcat.HasPath(f"{root}/grasps/n3/g0/forces/{i}_{finger}")


def test_candidate_status_matches_feasibility_counts(planned: dict) -> None:
    result = planned["results"][3]
    viewer = vw.build_viewer(result, local_meshcat())
    plan = viewer.contact_plans[3]
    status = vw.candidate_status(plan, result)
    assert (status == "feasible").sum() == plan.feasibility.num_feasible
    for test in ("aperture", "spacing", "palm"):
        assert (status == test).sum() == plan.feasibility.rejected[test]
    # The re-run contact pipeline reproduces the planner's candidate count.
    assert plan.candidates.size == result.contact_report.candidates


def test_browse_with_sliders_and_buttons(planned: dict) -> None:
    results = planned["results"]
    viewer = dg.show(results, local_meshcat())
    meshcat = viewer.meshcat
    assert [(s.n_fingers, s.rank) for s in viewer.states] == [(2, 0), (2, 1), (3, 0), (3, 1)]
    assert viewer.selected == 0
    meshcat.SetSliderValue("fingers n", 3)
    assert viewer.poll()
    state = viewer.states[viewer.selected]
    assert state.n_fingers == 3 and state.rank == 0
    assert any(b.startswith("info: n=3 #0") for b in meshcat.GetButtonNames())
    meshcat.SetSliderValue("grasp rank", 1)
    assert viewer.poll()
    assert viewer.states[viewer.selected].rank == 1
    assert not viewer.poll()  # nothing changed since


def test_verification_fake_animates(planned: dict) -> None:
    result = planned["results"][3]
    verification = [
        fake_verification(result.grasps[0]),
        fake_verification(result.grasps[1], poses_as_rows=True, joints_only=True),
    ]
    viewer = vw.build_viewer(result, local_meshcat(), verification=verification)
    assert "verification failed" in viewer.states[0].label()
    assert "object slipped 20 mm" in viewer.states[0].label()
    waits: list[float] = []
    frames = viewer.play_verification(0, sleep=waits.append)
    assert frames == 2 * 14  # both pushes, 26 samples 20 ms apart kept at most 30 per second
    assert viewer.play_verification(1, rate=100.0, sleep=waits.append) == frames
    segments = viewer.record_animation()
    labels = [s.label for s in segments]
    assert sum("verification +x: passed" in s for s in labels) == 2
    assert sum("verification -z: failed (object slipped 20 mm)" in s for s in labels) == 2
    assert segments[-1].end > len(viewer.states) * vw.STATE_SECONDS
    page = viewer.static_html()
    assert "drake-grasp-overlay" in page and "object slipped 20 mm" in page


def test_verification_length_mismatch_is_an_error(planned: dict) -> None:
    result = planned["results"][3]
    with pytest.raises(dg.InvalidParameterError, match="verification has 1 entries"):
        vw.build_viewer(result, local_meshcat(), verification=[fake_verification(result.grasps[0])])


def test_write_html_standalone(planned: dict, tmp_path: Path) -> None:
    results = planned["results"]
    path = vw.write_html(results, tmp_path / "view.html")
    page = path.read_text()
    assert len(page) > 1_000_000  # Meshcat's viewer JavaScript and the scene inlined
    assert "<script" in page and "drake-grasp-overlay" in page
    assert "ws://" not in page.split("drake-grasp-overlay")[1]
    assert "n=2 #0: score" in page and "n=3 #1: score" in page


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("localhost", port))
        except OSError:
            return False
    return True


def test_start_meshcat_takes_the_next_port_when_busy() -> None:
    with socket.socket() as blocker:
        blocker.bind(("localhost", 0))
        blocker.listen(1)
        busy = blocker.getsockname()[1]
        meshcat = vw.start_meshcat("localhost", busy)
        assert meshcat.port() != busy and meshcat.port() > busy
        assert "localhost" in meshcat.web_url()
        del meshcat


def test_serve_live_on_localhost_and_shut_down(planned: dict) -> None:
    # Drake's Meshcat must be created, used and destroyed on one thread: serve() runs here, and
    # a helper thread fetches the page and then asks it to stop.
    gc.collect()
    result = planned["results"][3]
    stop = threading.Event()
    fetched: dict = {}

    def fetch(url: str) -> None:
        try:
            with urllib.request.urlopen(url, timeout=5) as response:
                fetched["status"] = response.status
                fetched["body"] = response.read()
        except Exception as error:
            fetched["error"] = error
        finally:
            stop.set()

    def on_ready(url: str) -> None:
        fetched["url"] = url
        threading.Thread(target=fetch, args=(url,), daemon=True).start()

    timer = threading.Timer(30.0, stop.set)  # never hang the suite
    timer.start()
    try:
        vw.serve(result, host="localhost", stop=stop, on_ready=on_ready, poll_period=0.02)
    finally:
        timer.cancel()
    assert "error" not in fetched, fetched.get("error")
    url = fetched["url"]
    assert url.startswith("http://localhost:")
    assert fetched["status"] == 200 and b"meshcat" in fetched["body"].lower()
    port = int(url.rsplit(":", 1)[1].strip("/"))
    gc.collect()
    assert _port_free(port), f"port {port} still bound after shutdown"


def test_cli_options_write_html(planned: dict, tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    meshcat_cli.add_arguments(parser)
    args = parser.parse_args(["--html", str(tmp_path / "cli.html")])
    args.grasps, args.seed = 2, 0
    assert meshcat_cli.wants_viewer(args) and not args.meshcat
    assert args.meshcat_host == "localhost"
    result = planned["results"][3]
    meshcat_cli.run_viewers(args, planned["planner"], planned["obj"], result)
    assert (tmp_path / "cli.html").stat().st_size > 1_000_000
    args = parser.parse_args([])
    assert not meshcat_cli.wants_viewer(args)
