"""Tasks declared in scene files: the goal language, start states, look-up by the loaded scene,
and the commands that use them (`mars tasks`, `run`, `skill run`, `bench skills`, `eval`)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mars_skills.backends.sim import SimSession
from mars_skills.cli import main
from mars_skills.errors import MarsError, SceneFileError, UnknownNameError
from mars_skills.sim.scene_loader import load_scene, parse_scene
from mars_skills.sim.snapshot import ObjectState, WorldSnapshot
from mars_skills.sim.start_grasp import put_in_gripper
from mars_skills.sim.tasks import get_task, tasks_for
from mars_skills.sim.tasks.declared import task_from_spec
from mars_skills.sim.tasks.predicates import GoalContext, GoalSpec, holds

REPO = Path(__file__).resolve().parents[1]
MINIMAL = REPO / "examples" / "scenes" / "minimal.toml"
SHIPPED = REPO / "src" / "mars_skills" / "sim" / "scenes"
SKILLS = REPO / "examples" / "skills"


def without_tasks(path: Path) -> str:
    """A scene file's text up to its first task."""
    return path.read_text(encoding="utf-8").split("[[tasks]]")[0]


def mars(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    captured = capsys.readouterr()
    code = exc.value.code
    return (code if isinstance(code, int) else 1), captured.out, captured.err


def obj(pos: tuple[float, float, float], yaw_deg: float = 0.0, half: float = 0.02) -> ObjectState:
    a = math.radians(yaw_deg) / 2
    p = np.array(pos, dtype=float)
    return ObjectState(
        pos_m=p,
        quat_wxyz=np.array([math.cos(a), 0.0, 0.0, math.sin(a)]),
        linvel_m_s=np.zeros(3),
        angvel_rad_s=np.zeros(3),
        aabb_min_m=p - half,
        aabb_max_m=p + half,
    )


def snap(
    objects: dict[str, ObjectState],
    contacts: list[tuple[str, str]] = (),  # type: ignore[assignment]
    joints: dict[str, float] | None = None,
    lights: dict[str, bool] | None = None,
    roots: dict[str, str] | None = None,
) -> WorldSnapshot:
    return WorldSnapshot(
        time_s=0.0,
        objects=objects,
        joints=joints or {},
        indicators=lights or {},
        contacts=frozenset(frozenset(c) for c in contacts),
        roots={n: n for n in objects} | (roots or {}),
    )


YAW_90 = GoalContext.from_base_yaw(90.0)  # the shipped scenes: forward = +y, right = +x


def judge(goal: dict[str, Any], start: WorldSnapshot, now: WorldSnapshot, ctx=YAW_90) -> bool:
    return holds(GoalSpec.model_validate(goal), start, now, ctx)


# ---------------------------------------------------------------- the format of the issue


ISSUE_TASKS = """
[[tasks]]
name = "close_drawer"
description = "Close the drawer."
start = { drawer = 0.22 }          # applied after every reset
goal = { all = [ { joint = ["drawer", "<=", 0.05] }, { not = { held = "drawer_handle" } } ] }
"""

BOWL_AND_BASKET = """
[[objects]]
name = "basket"
pos = [0.15, 0.10, 0.40]
geoms = [
  { shape = "box", size = [0.08, 0.08, 0.005], pos = [0.0, 0.0, 0.005] },
  { shape = "box", size = [0.005, 0.08, 0.04], pos = [0.075, 0.0, 0.04] },
  { shape = "box", size = [0.005, 0.08, 0.04], pos = [-0.075, 0.0, 0.04] },
]

[[objects]]
name = "bowl"
free = true
pos = [-0.05, 0.10, 0.4205]
geoms = [{ shape = "cylinder", size = [0.04, 0.02] }]

[[tasks]]
name = "bowl_in_basket"
description = "Put the bowl into the basket."
goal = { inside = ["bowl", "basket"] }
"""


def test_the_issue_examples_load_and_judge():
    calvin = parse_scene(without_tasks(SHIPPED / "calvin.toml") + ISSUE_TASKS, "mine.toml")
    (task,) = tasks_for(calvin)
    assert task.start.joints == {"drawer": 0.22} and task.start.held is None
    blocks = {n: obj((0.0, 0.0, 0.5)) for n in ("drawer", "drawer_handle", "desk")}
    roots = {"drawer": "desk", "drawer_handle": "desk"}
    start = snap(blocks, joints={"drawer": 0.22}, roots=roots)
    closed = snap(blocks, joints={"drawer": 0.03}, roots=roots)
    ajar = snap(blocks, joints={"drawer": 0.08}, roots=roots)
    gripped = snap(blocks, [("drawer_handle", "robot")], {"drawer": 0.03}, roots=roots)
    assert task.success(start, closed)
    assert not task.success(start, ajar)
    assert not task.success(start, gripped)

    bowl = parse_scene(without_tasks(MINIMAL) + BOWL_AND_BASKET, "bowl.toml")
    assert [t.name for t in tasks_for(bowl)] == ["bowl_in_basket"]


# ---------------------------------------------------------------- predicates


def test_inside_on_top_of_touching_and_at_rest():
    box = ObjectState(
        pos_m=np.zeros(3),
        quat_wxyz=np.array([1.0, 0, 0, 0]),
        linvel_m_s=np.zeros(3),
        angvel_rad_s=np.zeros(3),
        aabb_min_m=np.array([-0.1, -0.1, 0.0]),
        aabb_max_m=np.array([0.1, 0.1, 0.1]),
    )
    pile = {"box": box, "a": obj((0.0, 0.0, 0.03)), "b": obj((0.0, 0.0, 0.07))}
    now = snap(pile, [("a", "box"), ("b", "a")])
    assert judge({"inside": ["b", "box"]}, now, now)  # on a pile in the box
    assert judge({"on_top_of": ["a", "box"]}, now, now)
    assert not judge({"on_top_of": ["b", "box"]}, now, now)  # not touching it
    assert judge({"touching": ["b", "a"]}, now, now)
    assert judge({"touching_only": ["a", "box", "b"]}, now, now)
    assert not judge({"touching_only": ["a", "box"]}, now, now)
    assert judge({"at_rest": "a"}, now, now)
    outside = snap({"box": box, "a": obj((0.3, 0.0, 0.03))}, [("a", "box")])
    assert not judge({"inside": ["a", "box"]}, outside, outside)
    held = snap({"box": box, "a": obj((0.0, 0.0, 0.03))}, [("a", "box"), ("a", "robot")])
    assert not judge({"inside": ["a", "box"]}, held, held)


def test_lifted_held_and_at_start():
    start = snap({"a": obj((0.0, 0.0, 0.02)), "t": obj((0, 0, 0))}, [("a", "t")])
    up = snap({"a": obj((0.0, 0.0, 0.09)), "t": obj((0, 0, 0))}, [("a", "robot")])
    lift = {"all": [{"lifted": ["a", 0.05]}, {"at_start": {"touching": ["a", "t"]}}]}
    assert judge(lift, start, up)
    assert not judge({"lifted": ["a", 0.08]}, start, up)
    assert not judge(lift, up, up)  # it did not start on t
    assert judge({"held": "a"}, start, up) and not judge({"held": "a"}, start, start)
    both = snap({"a": obj((0, 0, 0.09)), "t": obj((0, 0, 0))}, [("a", "robot"), ("robot", "t")])
    assert not judge({"held": "a"}, start, both)  # the robot also touches the table


@pytest.mark.parametrize(
    ("yaw_deg", "direction", "expected"),
    [
        (90.0, "right", True),  # base x along world +y: its right is world +x
        (90.0, "left", False),
        (0.0, "forward", True),  # base x along world +x
        (0.0, "right", False),
        (180.0, "back", True),
        (-90.0, "left", True),
    ],
)
def test_pushed_is_seen_from_the_robot_base(yaw_deg, direction, expected):
    start = snap({"a": obj((0.0, 0.0, 0.02)), "t": obj((0, 0, 0))}, [("a", "t")])
    now = snap({"a": obj((0.12, 0.0, 0.02)), "t": obj((0, 0, 0))}, [("a", "t"), ("a", "robot")])
    ctx = GoalContext.from_base_yaw(yaw_deg)
    assert judge({"pushed": ["a", direction, 0.1]}, start, now, ctx) is expected


def test_pushed_must_stay_on_its_surface():
    start = snap({"a": obj((0.0, 0.0, 0.02)), "t": obj((0, 0, 0))}, [("a", "t")])
    carried = snap({"a": obj((0.12, 0.0, 0.1)), "t": obj((0, 0, 0))}, [("a", "robot")])
    assert not judge({"pushed": ["a", "right", 0.1]}, start, carried)


@pytest.mark.parametrize(("turn_deg", "left", "right"), [(75, True, False), (-75, False, True)])
def test_rotated_left_is_counter_clockwise_from_above(turn_deg, left, right):
    start = snap({"a": obj((0, 0, 0.02), 10.0), "t": obj((0, 0, 0))}, [("a", "t")])
    now = snap({"a": obj((0, 0, 0.02), 10.0 + turn_deg), "t": obj((0, 0, 0))}, [("a", "t")])
    assert judge({"rotated": ["a", "left", 60]}, start, now) is left
    assert judge({"rotated": ["a", "right", 60]}, start, now) is right


def test_joints_lights_and_combinators():
    o = {"d": obj((0, 0, 0))}
    start = snap(o, joints={"d": 0.2}, lights={"led": False})
    now = snap(o, joints={"d": 0.05}, lights={"led": True})
    assert judge({"joint": ["d", "<=", 0.05]}, start, now)
    assert not judge({"joint": ["d", ">=", 0.06]}, start, now)
    assert judge({"moved_joint": ["d", -0.12]}, start, now)  # closed by 0.15
    assert not judge({"moved_joint": ["d", 0.12]}, start, now)
    assert not judge({"moved_joint": ["d", -0.16]}, start, now)
    turned_on = {"all": [{"at_start": {"light": ["led", "off"]}}, {"light": ["led", "on"]}]}
    assert judge(turned_on, start, now) and not judge(turned_on, now, now)
    assert judge({"any": [{"light": ["led", "off"]}, {"joint": ["d", "<=", 0.1]}]}, start, now)
    assert judge({"not": {"light": ["led", "off"]}}, start, now)


HINGE_DOOR = """
[[objects]]
name = "door"
parent = "table"
pos = [0.3, 0.2, 0.45]
geoms = [{ shape = "box", size = [0.05, 0.005, 0.04] }]
joint = { type = "hinge", axis = [0.0, 0.0, 1.0], range = [0.0, 90.0] }

[[tasks]]
name = "open_door"
goal = { all = [{ joint = ["door", ">=", 60.0] }, { moved_joint = ["door", 30.0] }] }
start = { door = 20.0 }
"""


def test_hinge_values_in_tasks_are_degrees():
    spec = parse_scene(without_tasks(MINIMAL) + HINGE_DOOR, "door.toml")
    task = get_task(spec, "open_door")
    assert task.start.joints["door"] == pytest.approx(math.radians(20.0))
    o = {"door": obj((0, 0, 0))}
    start = snap(o, joints={"door": math.radians(20.0)})
    assert task.success(start, snap(o, joints={"door": math.radians(65.0)}))
    assert not task.success(start, snap(o, joints={"door": math.radians(45.0)}))
    with pytest.raises(SceneFileError, match=r"start.door: 120.0 is outside .*\[0, 90\] deg"):
        parse_scene(without_tasks(MINIMAL) + HINGE_DOOR.replace("20.0 }", "120.0 }"), "d.toml")


def test_per_robot_placement_orients_pushed():
    text = without_tasks(MINIMAL).replace(
        "rebel = { pos = [0.0, -0.38, 0.40], yaw_deg = 90.0 }",
        "rebel = { pos = [0.0, -0.38, 0.40], yaw_deg = 0.0 }",
    )
    task = '[[tasks]]\nname = "push"\ngoal = { pushed = ["block", "right", 0.05] }\n'
    spec = parse_scene(text + task, "yaw.toml")
    start = snap({"block": obj((0.1, -0.1, 0.43)), "table": obj((0, 0, 0))}, [("block", "table")])
    now = snap({"block": obj((0.2, -0.1, 0.43)), "table": obj((0, 0, 0))}, [("block", "table")])
    assert task_from_spec(spec.tasks[0], spec, "ur10").success(start, now)
    assert not task_from_spec(spec.tasks[0], spec, "rebel").success(start, now)


# ---------------------------------------------------------------- errors, one line each

BAD = [
    ('goal = { insde = ["block", "table"] }', "tasks[t].goal", "unknown predicate 'insde'"),
    ('goal = { lifted = ["blok", 0.05] }', "tasks[t].goal.lifted[0]", "valid: block, button"),
    ('goal = { inside = ["block"] }', "tasks[t].goal", "inside takes [object, container]"),
    ('goal = { light = ["lamp2", "on"] }', "tasks[t].goal.light[0]", "indicator 'lamp2'"),
    ('goal = { pushed = ["block", "up", 0.1] }', "tasks[t].goal.pushed[1]", "'forward' or"),
    (
        'goal = { all = [{ joint = ["block", "<=", 0.05] }] }',
        "tasks[t].goal.all[0].joint[0]",
        "unknown jointed object 'block'; valid: button",
    ),
    ('goal = { at_rest = "block" }\nstart = { button = 0.05 }', "tasks[t].start.button", "range"),
    ('goal = { at_rest = "block" }\nstart = { lamp = "dim" }', "tasks[t].start.lamp", "'on' or"),
    ('goal = { at_rest = "block" }\nstart = { held = "table" }', "tasks[t].start.held", "block"),
    (
        'goal = { at_rest = "block" }\nstart = { buton = 0.0 }',
        "tasks[t].start.buton",
        "button, held",
    ),
]


@pytest.mark.parametrize(("body", "field", "words"), BAD, ids=[b[1] for b in BAD])
def test_a_bad_task_is_one_line_naming_file_task_field_and_options(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, body: str, field: str, words: str
):
    path = tmp_path / "bad.toml"
    path.write_text(without_tasks(MINIMAL) + f'[[tasks]]\nname = "t"\n{body}\n', encoding="utf-8")
    code, _, err = mars(capsys, "tasks", "--scene", str(path))
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"error: {path}: {field}: ") and words in lines[0], lines[0]


def test_an_unknown_task_of_a_file_scene_names_the_valid_ones(capsys: pytest.CaptureFixture[str]):
    code, _, err = mars(capsys, "run", "x", "--scene", str(MINIMAL), "--task", "fly", "--no-memory")
    assert code == 2 and "unknown task 'fly'; valid: lift_block, turn_on_lamp" in err


# ---------------------------------------------------------------- look-up by the loaded scene


def test_a_file_that_calls_itself_calvin_gets_only_its_own_tasks(tmp_path: Path):
    text = MINIMAL.read_text(encoding="utf-8").replace('name = "minimal"', 'name = "calvin"')
    spec = parse_scene(text, "calvin.toml")
    assert [t.name for t in tasks_for(spec)] == ["lift_block", "turn_on_lamp"]
    with pytest.raises(UnknownNameError, match="unknown task 'stack_block'"):
        get_task(spec, "stack_block")


def test_a_renamed_copy_of_a_shipped_scene_keeps_its_tasks(tmp_path: Path):
    copy = tmp_path / "my_desk.toml"
    shutil.copy(SHIPPED / "calvin.toml", copy)
    tasks = tasks_for(load_scene(copy))
    assert len(tasks) == 34 and {"stack_block", "unstack_block", "open_drawer"} <= {
        t.name for t in tasks
    }
    edited = copy.read_text(encoding="utf-8").replace('"Open the drawer."', '"Pull it open."')
    assert {t.name for t in tasks_for(parse_scene(edited, "edited.toml"))} == {
        t.name for t in tasks
    } - {"stack_block", "unstack_block"}  # the code-only tasks need the shipped scene


def test_minimal_scene_lists_its_tasks(capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as exc:
        main(["tasks", "--scene", str(MINIMAL), "--json"])
    assert exc.value.code in (0, None)
    rows = json.loads(capsys.readouterr().out)["tasks"]
    assert [(r["name"], r["declared"]) for r in rows] == [
        ("lift_block", True),
        ("turn_on_lamp", True),
    ]


# ---------------------------------------------------------------- start states


def test_put_in_gripper_holds_or_says_why(make_world):
    w = make_world("tabletop", "ur10")
    w.reset(0)
    put_in_gripper(w, "cube")
    assert w.gripper_state().holding and "robot" in w.snapshot().touching("cube")
    w.reset(0)
    with pytest.raises(MarsError, match=r"cannot start with 'cup' held.*does not seal"):
        put_in_gripper(w, "cup")  # an open cup has no face to seal on
    w = make_world("calvin", "ur10e")
    w.reset(0)
    put_in_gripper(w, "red_block")
    assert w.gripper_state().holding


HOLD_TASKS = """
[[tasks]]
name = "hold_cube"
goal = { held = "cube" }
start = { held = "cube" }

[[tasks]]
name = "hold_cup"
goal = { held = "cup" }
start = { held = "cup" }
"""


def test_a_session_applies_a_task_start_after_every_reset():
    spec = parse_scene(without_tasks(SHIPPED / "tabletop.toml") + HOLD_TASKS, "hold.toml")
    with SimSession(spec, robot="ur10") as session:
        task = get_task(spec, "hold_cube", "ur10")
        session.set_start(task)
        for seed in (0, 1):
            session.reset(seed)
            assert session.world.gripper_state().holding
            start = session.world.snapshot()
            assert task.success(start, start)
        session.set_start(get_task(spec, "hold_cup", "ur10"))
        with pytest.raises(MarsError, match=r"^task 'hold_cup': start.held: cannot start"):
            session.reset(0)


def test_run_scores_a_file_scene_task_and_set_overrides_its_start(
    capsys: pytest.CaptureFixture[str],
):
    args = ["run", "press the button", "--scene", str(MINIMAL), "--task", "turn_on_lamp"]
    args += ["--trials", "1", "--no-memory", "--json"]
    code, out, err = mars(capsys, *args)
    assert code in (0, None), err
    summary = json.loads(out)
    assert summary["task"] == "turn_on_lamp" and summary["per_trial"][0]["success"] is not None
    code, out, err = mars(capsys, *args, "--set", "lamp=on")  # no longer off at the start
    assert code in (0, None), err
    assert json.loads(out)["per_trial"][0]["success"] is False


def test_skill_run_scores_a_file_scene_task(capsys: pytest.CaptureFixture[str], tmp_path: Path):
    copy = tmp_path / "my_table.toml"
    shutil.copy(SHIPPED / "tabletop.toml", copy)
    doc = str(SKILLS / "tabletop" / "pick_cube.json")
    args = ["skill", "run", doc, "--scene", str(copy), "--robot", "ur10", "--task", "lift_cube"]
    code, out, err = mars(capsys, *args, "--json")
    assert code in (0, None), err
    assert json.loads(out)["task"] == {"name": "lift_cube", "success": True}


def test_bench_applies_the_task_start_then_the_case_initial(monkeypatch, tmp_path: Path):
    from mars_skills.bench import skills as bench

    seen: list[tuple[dict[str, float], str | None]] = []
    reset = SimSession.reset

    def spy(self: SimSession, seed: int) -> None:
        seen.append((dict(self.initial_articulations), self.initial_held))
        reset(self, seed)

    monkeypatch.setattr(SimSession, "reset", spy)
    monkeypatch.setattr(SimSession, "run", lambda self, doc: [])
    shutil.copy(SKILLS / "tabletop" / "pick_cube.json", tmp_path / "doc.json")
    for initial in ({}, {"articulations": {"drawer": 0.1}}):
        case = bench.Case("close_drawer", "calvin", "doc.json", ("ur10",), initial)
        bench.run_trial(str(tmp_path), case, "ur10", 0)
    bench.run_trial(
        str(tmp_path), bench.Case("place_in_slider", "calvin", "doc.json", ()), "ur10", 0
    )
    assert seen == [({"drawer": 0.22}, None), ({"drawer": 0.1}, None), ({}, "red_block")]


def test_table2_starts_each_row_from_its_task_start(monkeypatch):
    from mars_skills import loop
    from mars_skills.eval import table2

    seen: list[dict[str, float]] = []

    class Result:
        judgements = ()

        def summary(self) -> dict[str, Any]:
            keys = ("S_R", "T_S", "skills_executed", "monitor_accuracy", "perception")
            return {**dict.fromkeys(keys), "per_trial": []}

    def fake_loop(session: SimSession, *args: Any, **kwargs: Any) -> Result:
        seen.append(dict(session.initial_articulations))
        assert kwargs["task"].name == "close_drawer"
        return Result()

    monkeypatch.setattr(loop, "run_loop", fake_loop)
    (row,) = [r for r in table2.TABLE_II if r.task == "close_drawer"]
    table2.run_one(row, "planner_only", 0, 1, 1)
    assert seen == [{"drawer": 0.22}]
