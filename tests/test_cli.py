"""The drake-grasp command line: the commands, their output and the exit-status table."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import trimesh
from conftest import MODELS

import drake_grasp as dg
from drake_grasp import cli, objects, simulate
from drake_grasp.cli import EXIT_STATUS_MEANING, ExitStatus, main
from drake_grasp.parameters import HandParameters
from drake_grasp.planner import PlanResult


def test_contacts_writes_json(tmp_path, capsys):
    out = tmp_path / "result.json"
    status = main(["contacts", str(dg.bundled_object("mug")), "--fingers", "3", "--json", str(out)])
    assert status == 0
    printed = capsys.readouterr().out
    assert "|R_G|" in printed and "epsilon" in printed
    data = json.loads(out.read_text())
    assert len(data["grasps"]) == 5
    assert data["grasps"][0]["fingers"] == ["thumb", "index", "middle"]
    assert data["report"]["n_fingers"] == 3
    assert data["hand"]["fingertip_radius"] == HandParameters().fingertip_radius


def test_cog_override_reaches_the_object(tmp_path):
    out = tmp_path / "result.json"
    main(
        [
            "contacts",
            str(dg.bundled_object("mug")),
            "-n",
            "2",
            "--cog",
            "0",
            "0",
            "0.03",
            "--json",
            str(out),
        ]
    )
    data = json.loads(out.read_text())
    assert data["object"]["com"] == [0.0, 0.0, 0.03]
    assert data["object"]["com_is_override"] is True
    # --com is the same option (the code's name for the centre of mass).
    assert cli._build_parser("plan").parse_args(["plan", "x.obj", "--com", "0", "0", "1"]).com == [
        0.0,
        0.0,
        1.0,
    ]


def test_input_errors_are_one_line_with_status_2(tmp_path, capsys):
    assert main(["contacts", str(tmp_path / "missing.obj")]) == 2
    assert "object file not found" in capsys.readouterr().err
    mm = tmp_path / "box_mm.stl"
    trimesh.creation.box(extents=(60.0, 80.0, 100.0)).export(mm)
    assert main(["contacts", str(mm)]) == 2
    assert "--scale 0.001" in capsys.readouterr().err
    assert main(["contacts", str(mm), "--scale", "0.001", "--fingers", "9"]) == 2
    assert "from 2 to 5" in capsys.readouterr().err


def test_console_script_help_lists_every_option():
    result = subprocess.run(
        [sys.executable, "-m", "drake_grasp.cli", "contacts", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    for option in ("--fingers", "--cog", "--json", "--scale", "--grasps", "--friction"):
        assert option in result.stdout


def test_no_grasp_gives_status_1(tmp_path, capsys):
    ball = tmp_path / "ball.stl"
    trimesh.creation.icosphere(3, radius=0.12).export(ball)
    assert main(["contacts", str(ball), "-n", "3"]) == 1
    assert "aperture" in capsys.readouterr().out


def test_help_is_light_and_the_same_as_the_full_parsers():
    """``--help`` and the light commands' help import neither numpy, trimesh nor Drake,
    and the light top-level help says what the full parser says."""
    code = (
        "import sys, contextlib, io\nfrom drake_grasp.cli import main\n"
        "for argv in (['--help'], ['contacts', '--help'], ['batch', '--help']):\n"
        "    with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):"
        "\n        main(argv)\n"
        "print(sorted(m for m in ('numpy', 'trimesh', 'pydrake', 'scipy', 'dask')"
        " if m in sys.modules))"
    )
    loaded = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert loaded == "[]"
    assert cli._build_parser("").format_help() == cli._build_parser().format_help()


@pytest.mark.parametrize("argv", [["--version"], ["contacts", "--help"]])
def test_help_and_version_exit_cleanly(argv):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 0


# ------------------------------------------------------------------------------------------
# Exit status (drake_grasp.cli.ExitStatus): each code from a real case, and the same table for
# 'plan', 'plan --verify' and 'verify'.

MUG = dg.bundled_object("mug")
THREE_FINGER = MODELS / "three_finger_hand.sdf"


@pytest.fixture(scope="module")
def mug_plan(tmp_path_factory) -> Path:
    """A one-grasp plan of the bundled mug with the shipped three-finger hand, as JSON."""
    result = dg.GraspPlanner(THREE_FINGER).plan(dg.load_object(MUG), n_fingers=3, num_grasps=1)
    assert result.grasps, result.refinement.message
    path = tmp_path_factory.mktemp("plan") / "mug.json"
    result.to_json(path)
    return path


def test_exit_status_table_is_in_every_help():
    codes = {0, 1, 2, 3, 4, 130}
    assert {int(c) for c in ExitStatus} == codes
    assert set(EXIT_STATUS_MEANING) == set(ExitStatus)
    for command in ([], ["plan"], ["verify"], ["contacts"], ["batch"]):
        text = subprocess.run(
            [sys.executable, "-m", "drake_grasp.cli", *command, "--help"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        assert "exit status:" in text
        for code in codes:
            assert f"  {code:>3}  " in text, (command, code)
        assert "internal error" in text and "--debug" in text, command


def test_plan_found_is_0(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert (
        main(
            [
                "plan",
                str(MUG),
                "--hand",
                str(THREE_FINGER),
                "-n",
                "3",
                "-k",
                "1",
                "--no-progress",
                "--out",
                str(out),
            ]
        )
        == ExitStatus.OK
        == 0
    )
    assert dg.PlanResult.load(out).grasps


def test_plan_with_a_hand_too_small_is_1(tmp_path, capsys):
    """A 30 cm ball and a hand that opens 11 cm: no grasp, and the report says why."""
    ball = tmp_path / "ball.stl"
    trimesh.creation.icosphere(3, radius=0.15).export(ball)
    status = main(
        ["plan", str(ball), "--hand", str(THREE_FINGER), "-n", "3", "-k", "1", "--no-progress"]
    )
    captured = capsys.readouterr()
    assert status == ExitStatus.NO_GRASP == 1
    assert "maximum aperture" in captured.out
    assert "no 3-finger grasp found" in captured.err
    assert "Traceback" not in captured.err


def test_plan_out_of_time_is_1(tmp_path, capsys):
    """No time to refine: no grasp (1), also for 'verify' of that plan and for --verify."""
    out = tmp_path / "empty.json"
    status = main(
        [
            "plan",
            str(MUG),
            "--hand",
            str(THREE_FINGER),
            "-n",
            "3",
            "-k",
            "1",
            "--time-budget",
            "1e-6",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert status == ExitStatus.NO_GRASP
    assert "time budget ran out" in capsys.readouterr().out
    assert main(["verify", str(out), "--no-progress"]) == ExitStatus.NO_GRASP
    assert "no grasp to verify" in capsys.readouterr().out
    assert (
        main(
            [
                "plan",
                str(MUG),
                "--hand",
                str(THREE_FINGER),
                "-n",
                "3",
                "-k",
                "1",
                "--time-budget",
                "1e-6",
                "--no-progress",
                "--verify",
            ]
        )
        == ExitStatus.NO_GRASP
    )


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    return err


def test_bad_input_and_environment_is_2(tmp_path, capsys, mug_plan):
    assert main(["plan", str(tmp_path / "missing.obj"), "--no-progress"]) == 2
    assert "object file not found" in _one_error_line(capsys)
    assert (
        main(["plan", str(MUG), "--hand", str(tmp_path / "nohand.sdf"), "--no-progress"])
        == ExitStatus.BAD_INPUT
    )
    _one_error_line(capsys)
    assert main(["plan", str(MUG), "--hand", str(THREE_FINGER), "-n", "9", "--no-progress"]) == 2
    _one_error_line(capsys)
    # An output that cannot be written (its directory is a file): the environment, 2.
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert (
        main(
            [
                "plan",
                str(MUG),
                "--hand",
                str(THREE_FINGER),
                "-n",
                "3",
                "-k",
                "1",
                "--no-progress",
                "--out",
                str(blocker / "plan.json"),
            ]
        )
        == 2
    )
    _one_error_line(capsys)
    # 'verify' on what is not a plan, on a missing plan, and on a grasp index out of range.
    bogus = tmp_path / "bogus.json"
    bogus.write_text('{"hello": 1}')
    assert main(["verify", str(bogus), "--no-progress"]) == 2
    assert "not a drake_grasp plan result" in _one_error_line(capsys)
    bogus.write_text('{"format": "drake_grasp.PlanResult/1", "grasps": []}')  # truncated
    assert main(["verify", str(bogus), "--no-progress"]) == 2
    assert "not a valid drake_grasp PlanResult: version: Field required" in _one_error_line(capsys)
    assert main(["verify", str(tmp_path / "none.json"), "--no-progress"]) == 2
    _one_error_line(capsys)
    assert main(["verify", str(mug_plan), "--grasp", "7", "--no-progress"]) == 2
    assert "out of range" in _one_error_line(capsys)
    # argparse's own usage errors exit with the same code.
    with pytest.raises(SystemExit) as exit_info:
        main(["plan", str(MUG), "--no-such-option"])
    assert exit_info.value.code == ExitStatus.BAD_INPUT


def test_verify_passed_is_0_and_all_failed_is_3(mug_plan, tmp_path, capsys):
    assert main(["verify", str(mug_plan), "--no-progress"]) == ExitStatus.OK
    assert "verified: 1/1 grasps passed" in capsys.readouterr().out
    # Without friction nothing can hold the mug: every grasp fails the verification.
    out = tmp_path / "verify.json"
    assert (
        main(
            [
                "verify",
                str(mug_plan),
                "--sim-friction",
                "0",
                "--no-progress",
                "--verify-out",
                str(out),
            ]
        )
        == ExitStatus.NOT_VERIFIED
        == 3
    )
    assert "verified: 0/1 grasps passed" in capsys.readouterr().out
    assert not simulate.load_verifications(out)[0].passed


def test_plan_verify_all_failed_is_3_and_out_keeps_the_verdicts(tmp_path, capsys):
    out = tmp_path / "plan.json"
    status = main(
        [
            "plan",
            str(MUG),
            "--hand",
            str(THREE_FINGER),
            "-n",
            "3",
            "-k",
            "1",
            "--verify",
            "--sim-friction",
            "0",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert status == ExitStatus.NOT_VERIFIED
    assert "verified: 0/1 grasps passed" in capsys.readouterr().out
    stored = PlanResult.load(out).verifications
    assert stored is not None and len(stored) == 1 and not stored[0]["passed"]
    assert stored[0]["params"]["friction"] == 0.0


def test_an_unexpected_exception_is_4_in_one_line(monkeypatch, capsys):
    """A bug (here: the object loader raising ZeroDivisionError) is neither a traceback nor
    status 1; --debug, before or after the command, prints the traceback."""

    def broken(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(objects, "load_object", broken)  # the CLI imports it when it runs
    argv = ["plan", str(MUG), "--hand", str(THREE_FINGER), "--no-progress"]
    assert main(argv) == ExitStatus.INTERNAL_ERROR == 4
    err = _one_error_line(capsys)
    assert "internal error" in err and "ZeroDivisionError" in err and "--debug" in err
    for debug_argv in ([*argv, "--debug"], ["--debug", *argv]):
        assert main(debug_argv) == 4
        err = capsys.readouterr().err
        assert "Traceback" in err and "internal error" in err
    # The same for 'contacts'.
    assert main(["contacts", str(MUG)]) == 4
    assert "internal error" in _one_error_line(capsys)


def test_keyboard_interrupt_is_130(monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(objects, "load_object", interrupted)
    assert main(["contacts", str(MUG)]) == ExitStatus.INTERRUPTED == 130
    assert "interrupted" in _one_error_line(capsys)


# ------------------------------------------------------------------------------------------
# The verification's command line lives in drake_grasp.cli_verify, the simulation in
# drake_grasp.simulate (issue 11).


def test_the_simulation_module_has_no_command_line():
    """simulate.py holds the simulation only: no argparse, and the functions the command line
    took are still reachable there, with a DeprecationWarning naming their new module."""
    import inspect

    from drake_grasp import cli_verify

    assert "argparse" not in inspect.getsource(simulate)
    for name in (
        "add_verify_arguments",
        "add_verify_command",
        "parameters_from_args",
        "run_verify_command",
        "verify_and_report",
    ):
        with pytest.warns(
            DeprecationWarning, match=f"simulate.{name} moved to drake_grasp.cli_verify"
        ):
            assert getattr(simulate, name) is getattr(cli_verify, name)
    with pytest.raises(AttributeError):
        simulate.no_such_name  # noqa: B018
    args = cli._build_parser("verify").parse_args(["verify", "x.json"])
    assert args.handler is cli_verify.run_verify_command
    assert cli._build_parser("plan").parse_args(["plan", "x.obj", "--verify"]).verify


def test_python_m_simulate_says_where_the_command_is():
    run = subprocess.run(
        [sys.executable, "-m", "drake_grasp.simulate"], capture_output=True, text=True
    )
    assert run.returncode != 0
    assert "drake-grasp verify" in run.stderr


def test_mujoco_options_make_the_mujoco_parameters():
    """``verify --engine mujoco``'s options (the command line's reading of them, not the
    MuJoCo package's); the old name in drake_grasp.mujoco still resolves, with a warning."""
    from drake_grasp import cli_verify, mujoco

    parser = cli._build_parser("verify")
    args = parser.parse_args(
        ["verify", "x.json", "--engine", "mujoco", "--closing", "scaled", "--sim-friction", "0.4"]
    )
    params = cli_verify.mujoco_parameters_from_args(args)
    assert params == mujoco.MujocoParameters(closing="scaled", friction=0.4)
    paper = cli_verify.mujoco_parameters_from_args(
        parser.parse_args(["verify", "x.json", "--engine", "mujoco", "--bodex-paper"])
    )
    assert paper == mujoco.MujocoParameters.bodex_paper(closing="planned")
    with pytest.warns(DeprecationWarning, match="moved to drake_grasp.cli_verify"):
        assert mujoco.mujoco_parameters_from_args is cli_verify.mujoco_parameters_from_args


def test_a_missing_output_directory_is_created_but_not_under_a_file(tmp_path):
    """The README's main command writes out/mug.json on a fresh clone: the missing directory
    is made (as mkdir -p); below a regular file it cannot be, and the error says why."""
    from drake_grasp._files import check_output_path
    from drake_grasp.errors import OutputPathError

    target = tmp_path / "out" / "deeper" / "mug.json"
    assert check_output_path(target, "--out") == target
    assert target.parent.is_dir() and not target.exists()
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(OutputPathError, match="is not a directory"):
        check_output_path(blocker / "out" / "mug.json", "--out")
