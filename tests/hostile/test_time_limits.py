"""The time budget covers the whole plan (convex decomposition included) and Ctrl-C stops a
plan during the decomposition at once, leaving no cache entry behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from hostile_corpus import MUG, REPO, THREE_FINGER, use_private_cache

import drake_grasp as dg
from drake_grasp import decomposition

#: What the budget may be overrun by: one IK program (SNOPT's 60 major iterations or IPOPT's
#: 0.25 s cap) or one contact-pipeline stage, on a loaded two-core machine.
OVERRUN = 1.5


@pytest.fixture
def private_cache(tmp_path, monkeypatch) -> Iterator[Path]:
    # The bundled mug's convex pieces ship with the package: these tests need CoACD to run.
    monkeypatch.setattr(decomposition, "SHIPPED_DIR", tmp_path / "no-shipped-pieces")
    decomposition._memory.clear()
    yield from use_private_cache(tmp_path, monkeypatch)


@pytest.mark.slow  # wall-clock budgets of 1-2 s: needs an idle machine
def test_the_budget_covers_the_convex_decomposition(private_cache):
    obj = dg.load_object(MUG)  # CoACD takes several seconds on it
    planner = dg.GraspPlanner(THREE_FINGER, dg.PlannerParameters(time_budget=1.0))
    start = time.perf_counter()
    result = planner.plan(obj, n_fingers=3, num_grasps=1)
    wall = time.perf_counter() - start
    assert wall < 1.0 + OVERRUN, wall
    assert not result.grasps and result.refinement.budget_exhausted
    assert "ran out during the object's convex decomposition" in result.refinement.message
    assert not any((private_cache / "convex").iterdir())  # nothing half-written


@pytest.mark.slow  # wall-clock budgets of 1-2 s: needs an idle machine
def test_the_budget_bounds_refinement(private_cache):
    obj = dg.load_object(MUG)
    decomposition.convex_pieces(obj.mesh, obj.mesh_hash)  # cached: refinement is what is cut
    for budget in (0.5, 2.0):
        planner = dg.GraspPlanner(dg.bundled_hand(), dg.PlannerParameters(time_budget=budget))
        start = time.perf_counter()
        result = planner.plan(obj, n_fingers=3, num_grasps=50)  # more than the budget allows
        wall = time.perf_counter() - start
        assert wall < budget + OVERRUN, (budget, wall)
        assert result.refinement.budget_exhausted
        assert "ran out" in result.refinement.message


def test_the_ik_starts_no_program_after_its_deadline(private_cache):
    """What bounds the overrun: past HandIK.deadline a solve returns at once, saying why."""
    obj = dg.load_object(MUG)
    decomposition.convex_pieces(obj.mesh, obj.mesh_hash)
    planner = dg.GraspPlanner(THREE_FINGER)
    ik = planner.inverse_kinematics(obj)
    candidate = dg.plan_contacts(obj, 3, planner.hand_parameters(3)).grasps[0]
    ik.deadline = time.perf_counter() - 1.0
    try:
        start = time.perf_counter()
        solution = ik.solve(candidate)
        took = time.perf_counter() - start
    finally:
        ik.deadline = None
    assert not solution.success and "time budget ran out" in solution.reason
    assert took < 0.2, took
    again = ik.solve(candidate)  # without the deadline the same candidate is solved for
    assert again.success or "time budget" not in again.reason


def test_ctrl_c_during_the_decomposition_stops_at_once(tmp_path):
    cache = tmp_path / "cache"
    # A mug the package ships no convex pieces for (0.1 % larger: another mesh hash), so the
    # plan runs CoACD; --verify makes the command wait for the pieces (the simulation collides
    # with them) even when the plan's hull-first pass needs none.
    import trimesh

    variant = tmp_path / "mug_variant.obj"
    trimesh.load(MUG, force="mesh").apply_scale(1.001).export(variant)
    env = {**os.environ, "PYTHONPATH": str(REPO), "DRAKE_GRASP_CACHE": str(cache)}
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "drake_grasp.cli",
            "plan",
            str(variant),
            "--hand",
            str(THREE_FINGER),
            "--no-progress",
            "-k",
            "1",
            "--verify",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # A test run started in the background (`cmd &` in a script) ignores SIGINT, and a
        # child inherits that, so Python would install no KeyboardInterrupt handler: the
        # child gets the default disposition, as a command typed at a terminal has.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        convex = cache / "convex"
        wait_until = time.monotonic() + 60
        while not (convex.is_dir() and any(p.name.startswith(".coacd-") for p in convex.iterdir())):
            if child.poll() is not None or time.monotonic() > wait_until:
                pytest.fail("the decomposition did not start in a child process")
            time.sleep(0.05)
        time.sleep(0.5)  # well inside CoACD
        sent = time.monotonic()
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=10)
        took = time.monotonic() - sent
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == 130, err
    assert took < 2.0, took
    assert err.strip().splitlines() == ["drake-grasp: interrupted"], err
    assert [p.name for p in convex.iterdir()] == []  # no entry, no temporary files
