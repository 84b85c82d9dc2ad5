"""The `mars` command: data out as JSON, user mistakes as one clear line with exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from mars_skills.cli import app

runner = CliRunner()


def run(*args: str) -> tuple[int, str, str]:
    r = runner.invoke(app, list(args))
    return r.exit_code, r.stdout, r.stderr


def test_sim_info_json_lists_objects_cameras_joints_and_tasks():
    code, out, _ = run("sim", "info", "--scene", "calvin", "--robot", "ur10e", "--json")
    assert code == 0
    info = json.loads(out)
    names = {o["name"] for o in info["objects"]}
    assert {
        "drawer",
        "slider",
        "button",
        "switch",
        "red_block",
        "blue_block",
        "pink_block",
    } <= names
    assert {a["name"] for a in info["articulations"]} >= {"drawer", "slider", "button", "switch"}
    assert len([c for c in info["cameras"] if c["name"] != "wrist"]) >= 2
    assert len(info["robot"]["joints"]) == 6 and info["robot"]["gripper"] == "parallel"
    assert len(info["tasks"]) == 34


def test_sim_info_table_output(make_world):
    code, out, _ = run("sim", "info", "--scene", "tabletop")
    assert code == 0
    assert "basket" in out and "cup_in_basket" in out


def test_tasks_json():
    code, out, _ = run("tasks", "--scene", "tabletop", "--json")
    assert code == 0
    tasks = json.loads(out)["tasks"]
    assert {"cup_in_basket", "concave_box_in_basket", "pick_place_cube"} <= {
        t["name"] for t in tasks
    }
    assert all(t["description"] for t in tasks)


def test_render_writes_pngs_per_camera(tmp_path: Path):
    code, out, _ = run(
        "sim",
        "render",
        "--scene",
        "tabletop",
        "--robot",
        "rebel",
        "--seed",
        "2",
        "--out",
        str(tmp_path),
        "--json",
    )
    assert code == 0
    files = [Path(f) for f in json.loads(out)["files"]]
    assert {f.name for f in files} >= {
        "front_rgb.png",
        "front_depth_mm.png",
        "front_segmentation.png",
        "wrist_rgb.png",
    }
    depth = np.asarray(Image.open(tmp_path / "front_depth_mm.png"))
    assert depth.dtype == np.uint16 and 300 < np.median(depth[depth > 0]) < 5000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["sim", "info", "--scene", "kitchen"], "unknown scene 'kitchen'; valid: calvin, tabletop"),
        (["sim", "info", "--robot", "panda"], "unknown robot 'panda'; valid: rebel, ur10, ur10e"),
        (["tasks", "--scene", "nowhere.toml"], "nowhere.toml: cannot read"),
    ],
)
def test_user_mistakes_give_one_line_and_exit_2(args, message):
    code, out, err = run(*args)
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err + out


def test_malformed_scene_file_names_file_and_field(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'name = "bad"\ncameras = []\n[robot]\ndefault = "ur10"\nbase = { pos = [0, 0, 0] }\n'
        '[[objects]]\nname = "box"\n[[objects.geoms]]\nshape = "box"\nsize = [0.1, 0.1]\n'
    )
    code, _, err = run("sim", "info", "--scene", str(bad))
    assert code == 2
    assert f"{bad}: objects[box].geoms[0]: a box needs 3 size values, got 2" in err


def test_console_script_is_installed():
    r = subprocess.run(
        [str(Path(sys.executable).parent / "mars"), "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0 and "sim" in r.stdout
