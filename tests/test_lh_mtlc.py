"""CALVIN's LH-MTLC protocol on our desk: start states made physical, instruction files, and
a real chain run end to end with the offline agents."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from mars_skills.cli import app
from mars_skills.errors import MarsError
from mars_skills.eval import lh_mtlc
from mars_skills.eval.calvin_chains import chains, initial_states, start_scene


@pytest.fixture(scope="module")
def world():
    from mars_skills.sim.world import World

    return World("calvin", robot="ur10e")


def _state(**over):
    base = dict(initial_states()[0])
    base.update(over)
    return base


@pytest.mark.parametrize(
    "state",
    [
        _state(led=1, lightbulb=0, slider="left", drawer="open"),
        _state(
            led=0,
            lightbulb=1,
            slider="right",
            drawer="closed",
            red_block="slider_left",
            blue_block="table",
            pink_block="slider_right",
        ),
        _state(red_block="table", blue_block="slider_right", pink_block="table"),
    ],
    ids=["lights-door-drawer", "cabinet-blocks", "two-on-the-table"],
)
def test_start_state_is_set_on_the_desk(world, state):
    world.reset(0)
    scene = start_scene(state)
    lh_mtlc.set_start_scene(world, scene)
    assert world.articulation("slider") == pytest.approx(scene.slider_m, abs=0.01)
    assert world.articulation("drawer") == pytest.approx(scene.drawer_m, abs=0.01)
    assert world.indicator("led") is (state["led"] == 1)
    assert world.indicator("lightbulb") is (state["lightbulb"] == 1)
    snap = world.snapshot()
    for block, where in scene.places.items():
        pos, _ = world.object_pose(block)
        x, y = lh_mtlc.DESK_PLACES_M[where]
        assert pos[:2] == pytest.approx((x, y), abs=0.01), block
        support = "shelf" if where.startswith("slider") else "desk"
        assert snap.touching(block) == {support}, block
        assert bool(pos[0] < -0.11) is (where == "slider_left")  # the left compartment


def test_the_first_chains_state_is_calvins():
    c = chains()[0]
    scene = start_scene(c.state)
    assert scene.places["red_block"] == "slider_left"
    assert scene.places["pink_block"] == "slider_right"


def test_instruction_choice_is_deterministic_per_chain():
    phrasings = {"open_drawer": ("open the drawer", "pull the drawer open", "slide it out")}
    picks = [lh_mtlc.instruction_for("open_drawer", i, phrasings) for i in range(30)]
    assert picks == [lh_mtlc.instruction_for("open_drawer", i, phrasings) for i in range(30)]
    assert set(picks) == set(phrasings["open_drawer"])


def test_instructions_file_adds_phrasings(tmp_path):
    path = tmp_path / "i.json"
    path.write_text(
        json.dumps(
            [
                {"task": "open_drawer", "instruction": "pull the drawer out"},
                {"task": "open_drawer", "instruction": "open the drawer please"},
            ]
        )
    )
    got = lh_mtlc.load_instructions(path)
    assert got["open_drawer"] == ("pull the drawer out", "open the drawer please")
    assert got["close_drawer"] == (lh_mtlc.INSTRUCTIONS["close_drawer"],)


@pytest.mark.parametrize(
    ("content", "says"),
    [
        ('[{"task": "open_the_door", "instruction": "x"}]', "entry 0 field 'task'"),
        ('[{"task": "open_drawer", "instruction": ""}]', "entry 0 field 'instruction'"),
        ('[{"task": "open_drawer", "instruction": "a"}, 3]', "entry 1"),
        ("{not json", "is not JSON"),
    ],
)
def test_bad_instructions_file_is_one_line_exit_2(tmp_path, content, says):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(MarsError, match=says):
        lh_mtlc.load_instructions(path)
    r = CliRunner().invoke(
        app, ["eval", "lh-mtlc", "--chains", "1", "--instructions", str(path), "--json"]
    )
    assert r.exit_code == 2
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and says in r.stderr.replace("\n", " ")


def test_a_chain_runs_end_to_end_without_reset_between_subtasks():
    """Chain 4 (open the drawer, lift the pink block, store it in the cabinet, ...) from its
    start scene: the drawer opened and its handle let go, so the lift that follows works."""
    cell = lh_mtlc.run_chains(
        "mars", [(4, chains()[4])], "ur10e", None, lh_mtlc.default_phrasings(), max_skills=3
    )
    (chain,) = cell["chains"]
    assert chain["index"] == 4
    done = chain["subtasks"]
    assert [d["task"] for d in done][:2] == ["open_drawer", "lift_pink_block_table"]
    assert chain["result"] >= 2
    assert chain["result"] == sum(d["success"] for d in done)
    assert all(d["success"] for d in done[:-1])  # a chain ends at its first failure


def test_run_reports_the_documented_keys():
    r = lh_mtlc.run(chains=1, variants=("no_monitor",), learn_tasks=("open_drawer",), max_skills=2)
    assert r["benchmark"] == "lh_mtlc" and r["chains"] == 1 and r["robot"] == "ur10e"
    assert set(r["learning"]) >= {"trials", "tasks", "memory_records", "wall_s"}
    assert r["learning"]["trials"] == 1 and r["learning"]["tasks"] == 1
    v = r["variants"]["no_monitor"]
    assert len(v["success_by_position"]) == 5 and len(v["results"]) == 1
    assert v["avg_len"] == pytest.approx(sum(v["success_by_position"]))
    assert set(v["per_task"]) == set(lh_mtlc.INSTRUCTIONS)
    assert r["perception"]["segmenter"] == "sim"


@pytest.fixture(scope="module")
def holding_pink():
    """The calvin desk with the pink block in the gripper, the drawer open; perceived graph."""
    from mars_skills.backends.sim import SimSession
    from mars_skills.sim.start_grasp import put_in_gripper

    with SimSession("calvin", robot="ur10e") as s:
        s.reset(0)
        s.world.set_articulation("drawer", 0.22)
        put_in_gripper(s.world, "pink_block")
        yield s.graph()


@pytest.mark.parametrize(
    ("text", "family", "destination"),
    [
        ("store the grasped block in the drawer", "place", "drawer"),
        ("put the block you are holding into the drawer", "place", "drawer"),
        ("drop the block in your hand inside the drawer", "place", "drawer"),
        ("store the grasped block in the sliding cabinet", "place", "shelf"),
        ("stack the blocks", "stack", None),
        ("place the held block on top of another block", "stack", None),
    ],
)
def test_chain_phrasings_mean_the_held_block(holding_pink, text, family, destination):
    from mars_skills.agents.intent import ground

    intent = ground(text, holding_pink)
    assert intent.target == "pink_block", text
    if family == "stack":
        assert intent.destination in ("red_block", "blue_block")
    else:
        assert (intent.family, intent.destination) == (family, destination)


class _Done:
    """A planner that finds every task done: the loop's own moves are all that run."""

    def propose(self, ctx):
        from mars_skills.agents.protocol import Stop

        return Stop(reason="done")


def test_a_subtask_without_reset_starts_with_the_arm_at_home():
    """The last subtask left the arm elsewhere: a chain's next subtask moves it home first,
    so its first approach does not start from wherever the last one ended."""
    import numpy as np

    from mars_skills.backends.sim import SimSession
    from mars_skills.loop import LoopConfig, run_loop

    with SimSession("calvin", robot="ur10e") as session:
        session.reset(0)
        q_home = np.asarray(session.world.robot.q_home_rad, float)
        session.world.set_robot_joints(q_home + 0.3)
        config = LoopConfig(trials=1, max_skills=1, reset=False, images=False)
        run_loop(session, "open the drawer", _Done(), None, config)
        assert np.max(np.abs(session.world.joint_positions() - q_home)) < 0.05


def test_a_second_run_with_the_same_cache_runs_no_cell_again(tmp_path):
    """Cells are keyed by content: the learning phase and each chain cell of a second run hit
    the cells the first run kept (a temporary folder's path in a key would miss every one)."""
    kwargs = dict(
        chains=2,
        variants=("no_monitor",),
        learn_tasks=("open_drawer",),
        max_skills=2,
        batch=1,
        cache_dir=tmp_path / "cells",
    )
    first = lh_mtlc.run(**kwargs)
    kept = {p.name: p.read_bytes() for p in (tmp_path / "cells").glob("*.json")}
    assert len(kept) == 3  # the learning phase and two chain cells
    second = lh_mtlc.run(**kwargs)
    assert {p.name: p.read_bytes() for p in (tmp_path / "cells").glob("*.json")} == kept
    assert second["variants"] == first["variants"]
    assert second["learning"] == first["learning"]
