"""Every bad input of the corpus (:mod:`hostile_corpus`) through the command line in a
subprocess: the documented exit status, one line on stderr naming the problem, no traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
from hostile_corpus import CASES, MUG, THREE_FINGER, Case, build, run_cli

import drake_grasp as dg


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> dict[str, Path]:
    """The corpus files, with a real one-grasp plan of the mug to derive the bad plans from."""
    directory = tmp_path_factory.mktemp("corpus")
    result = dg.GraspPlanner(THREE_FINGER).plan(dg.load_object(MUG), n_fingers=3, num_grasps=1)
    assert result.grasps, result.refinement.message
    plan = directory / "plan.json"
    result.to_json(plan)
    paths = build(directory, plan)
    paths["dir"] = directory
    return paths


def test_the_corpus_is_large_and_its_ids_unique():
    assert len(CASES) >= 40
    assert len({c.id for c in CASES}) == len(CASES)


#: Every third case runs in the default test run (each costs an interpreter start-up with
#: Drake, 2-10 s); ``-m slow`` runs the rest, so the whole corpus is still checked.
DEFAULT_EVERY = 3


@pytest.mark.parametrize(
    "case",
    [
        pytest.param(c, marks=() if k % DEFAULT_EVERY == 0 else pytest.mark.slow)
        for k, c in enumerate(CASES)
    ],
    ids=[c.id for c in CASES],
)
def test_bad_input(case: Case, corpus):
    argv = [part.format(**corpus) for part in case.argv]
    done = run_cli(argv)
    err = done.stderr.strip()
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == case.status, (done.returncode, done.stdout[-500:], err)
    if case.status == 2:
        lines = err.splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith("drake-grasp: error: "), err
        assert case.message.lower() in lines[0].lower(), err
    else:
        assert case.message.lower() in (done.stdout + err).lower()
