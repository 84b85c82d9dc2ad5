"""The novel-object benchmark: its scene files are sound, and `mars eval novel` runs a cell."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mars_skills.cli import main
from mars_skills.eval import novel
from mars_skills.sim.scene_loader import load_scene
from mars_skills.sim.tasks import get_task
from mars_skills.sim.world import World

SCENES = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "novel"
FILES = sorted(SCENES.glob("*.toml"))
SHIPPED_OBJECTS = {o.name for s in ("tabletop", "calvin") for o in load_scene(s).objects}


def test_there_are_at_least_twelve_novel_objects_none_of_them_shipped():
    objects = novel.discover(SCENES)
    assert len(objects) >= 12
    assert [o.scene for o in objects] == FILES
    assert not {o.name for o in objects} & SHIPPED_OBJECTS
    assert len({o.label for o in objects}) == len(objects)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_novel_scene_builds_and_its_tasks_validate(path: Path) -> None:
    """The file loads, a World builds and resets, the object settles on the table alone (not
    on the robot, the basket or the pad), and its three tasks exist and are not done at start."""
    (obj,) = [o for o in novel.discover(SCENES) if o.scene == path]
    spec = load_scene(str(path))
    assert spec.object(obj.name).mass is not None and spec.object(obj.name).randomize is not None
    world = World(spec, robot="ur10e")
    for seed in (0, 1):
        world.reset(seed)
        snap = world.snapshot()
        assert snap.touching(obj.name) == {"table"}, (seed, snap.touching(obj.name))
        for key in novel.TASKS:
            name, instruction = novel.task_of(obj, key)
            task = get_task(spec, name, "ur10e")
            assert not task.success(snap, snap), name
            assert obj.label in instruction


def mars(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    captured = capsys.readouterr()
    code = exc.value.code
    return (code if isinstance(code, int) else 1), captured.out, captured.err


def test_one_cell_runs_from_the_cli_and_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = mars(
        capsys,
        *("eval", "novel", "--scenes", str(SCENES), "--objects", "tea_box"),
        *("--robots", "ur10e", "--tasks", "lift", "--trials", "1", "--memory", "both", "--json"),
    )
    assert code == 0, err
    result = json.loads(out)
    assert result["benchmark"] == "novel"
    assert result["agents"] == "offline (rule-based, not a language model)"
    assert result["perception"]["label"] == "sim segmenter, no noise"
    assert [t["robot"] for t in result["transfer"]] == ["ur10e"]
    assert {t["task"] for t in result["transfer"][0]["learned"]} == {
        "cup_in_basket",
        "concave_box_in_basket",
    }
    assert [(r["object"], r["robot"], r["task"], r["memory"]) for r in result["table"]] == [
        ("tea_box", "ur10e", "lift", "empty"),
        ("tea_box", "ur10e", "lift", "transfer"),
    ]
    for cell in result["cells"]:
        assert cell["instruction"] == "lift the tea box"
        assert 0.0 <= cell["S_R"] <= 1.0 and cell["T_S"] in (0, 1)
        assert len(cell["trials"]) == 1 and cell["skills"] >= 1
        assert cell["successes"] == 0 or cell["skills_per_success"] == cell["skills"]
        assert set(cell["grasps"]) == {"top", "front", "left", "right"}
    for m in ("empty", "transfer"):
        assert set(result["mean"][m]) == {"S_R", "T_S", "skills_per_success", "cells"}
        assert set(result["mean_by_robot"][m]) == {"ur10e"}


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--objects", "teapot"], ["unknown novel object 'teapot'", "tea_box"]),
        (["--robots", "ur5"], ["unknown robot 'ur5'", "rebel"]),
        (["--tasks", "stack"], ["unknown task 'stack'", "into_basket"]),
        (["--memory", "full"], ["--memory", "both"]),
        (["--seeds", "0,-1"], ["--seeds"]),
    ],
)
def test_bad_options_fail_in_one_line(
    capsys: pytest.CaptureFixture[str], args: list[str], words: list[str]
) -> None:
    code, _, err = mars(capsys, "eval", "novel", "--scenes", str(SCENES), *args)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error:"), err
    for w in words:
        assert w in lines[0], (w, lines[0])
