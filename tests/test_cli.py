"""The drake-grasp command line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import trimesh

import drake_grasp as dg
from drake_grasp.cli import main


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
    assert data["hand"]["fingertip_radius"] == dg.HandParameters().fingertip_radius


def test_cog_override_reaches_the_object(tmp_path):
    out = tmp_path / "result.json"
    main(["contacts", str(dg.bundled_object("mug")), "-n", "2", "--cog", "0", "0", "0.03",
          "--json", str(out)])
    data = json.loads(out.read_text())
    assert data["object"]["com"] == [0.0, 0.0, 0.03]
    assert data["object"]["com_is_override"] is True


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
    result = subprocess.run([sys.executable, "-m", "drake_grasp.cli", "contacts", "--help"],
                            capture_output=True, text=True, check=True)
    for option in ("--fingers", "--cog", "--json", "--scale", "--grasps", "--friction"):
        assert option in result.stdout


def test_no_grasp_gives_status_1(tmp_path, capsys):
    ball = tmp_path / "ball.stl"
    trimesh.creation.icosphere(3, radius=0.12).export(ball)
    assert main(["contacts", str(ball), "-n", "3"]) == 1
    assert "aperture" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["--version"], ["contacts", "--help"]])
def test_help_and_version_exit_cleanly(argv):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 0
