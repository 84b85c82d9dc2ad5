"""The offline agents and the MARS loop: grounding, a full run, memory reuse, clear failures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mars_skills.agents.intent import GroundingError, ground
from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner
from mars_skills.backends.sim import SimSession
from mars_skills.cli import app
from mars_skills.loop import LoopConfig, run_loop
from mars_skills.memory import SkillMemory
from mars_skills.sim.tasks import get_task
from mars_skills.trace import Trace, read_events


@pytest.fixture(scope="module")
def tabletop_graph():
    s = SimSession("tabletop", "ur10")
    s.reset(0)
    g = s.graph()
    s.close()
    return g


@pytest.fixture(scope="module")
def calvin_graph():
    s = SimSession("calvin", "ur10e")
    s.reset(0)
    g = s.graph()
    s.close()
    return g


@pytest.mark.parametrize(
    ("text", "family", "target", "dest"),
    [
        ("put the cup into the basket", "place", "cup", "basket"),
        ("Could you please drop the cup in the basket?", "place", "cup", "basket"),
        ("into the basket with the cup, please", "place", "cup", "basket"),
        ("place the red cube onto the green target pad", "place", "cube", "pad"),
        ("kindly pick up the open box", "lift", "concave_box", None),
        ("shove the cube to the left", "push", "cube", None),
        ("raise the blue cup", "lift", "cup", None),
    ],
)
def test_tabletop_phrasings_are_grounded(tabletop_graph, text, family, target, dest):
    intent = ground(text, tabletop_graph)
    assert (intent.family, intent.target, intent.destination) == (family, target, dest)


@pytest.mark.parametrize(
    ("text", "family", "direction"),
    [
        ("open the drawer", "open_drawer", ""),
        ("pull the drawer out please", "open_drawer", ""),
        ("shut the drawer", "close_drawer", ""),
        ("slide the sliding door to the left", "slide_door", "left"),
        ("move the door right", "slide_door", "right"),
        ("press the button to turn on the green light", "press_button", "on"),
        ("switch off the LED", "press_button", "off"),
        ("turn on the light bulb", "switch_light", "on"),
        ("flip the lever to switch the lamp off", "switch_light", "off"),
        ("rotate the red block clockwise", "rotate", "right"),
        ("push the pink block right", "push", "right"),
    ],
)
def test_calvin_phrasings_are_grounded(calvin_graph, text, family, direction):
    intent = ground(text, calvin_graph)
    assert intent.family == family
    assert intent.direction == direction


def test_an_instruction_naming_nothing_in_the_scene_fails_clearly(tabletop_graph):
    with pytest.raises(GroundingError, match=r"I can't find 'banana'; the scene has: .*cup"):
        ground("put the banana in the fridge", tabletop_graph)
    r = CliRunner().invoke(
        app,
        [
            "run",
            "put the banana in the fridge",
            "--scene",
            "tabletop",
            "--trials",
            "1",
            "--no-memory",
            "--json",
        ],
    )
    assert r.exit_code == 0, r.stderr
    summary = json.loads(r.stdout)
    assert "I can't find 'banana'" in summary["per_trial"][0]["stop"]
    assert summary["skills_executed"] == 0


def test_full_offline_run_learns_stores_and_reuses(tmp_path: Path):
    """Two trials of pick-and-place: the first learns and stores, the second retrieves."""
    session = SimSession("tabletop", "ur10")
    memory = SkillMemory(tmp_path / "memory")
    trace = Trace(tmp_path / "run")
    result = run_loop(
        session,
        "put the cube on the green pad",
        OfflinePlanner(),
        OfflineMonitor(seed=0),
        LoopConfig(trials=2, max_skills=6, seed=0),
        task=get_task("tabletop", "pick_place_cube"),
        memory=memory,
        trace=trace,
    )
    session.close()
    assert result.success_rate == 1.0 and result.trials_to_success == 0
    assert len(memory.list().records) >= 2
    events = read_events(tmp_path / "run")
    kinds = {e["kind"] for e in events}
    assert {"trial_start", "proposal", "execution", "verdict", "memory_write", "oracle"} <= kinds
    second = [e for e in events if e["trial"] == 1 and e["kind"] == "proposal"]
    assert second[0]["retrieved"], "the second trial retrieves what the first stored"
    assert (tmp_path / "run" / "trial_0" / "step_0_before.png").exists()
    assert (tmp_path / "run" / "summary.json").exists()


def test_report_is_one_self_contained_page(tmp_path: Path):
    r = CliRunner().invoke(
        app,
        [
            "run",
            "put the cube on the pad",
            "--scene",
            "tabletop",
            "--task",
            "pick_place_cube",
            "--trials",
            "1",
            "--no-memory",
            "--out",
            str(tmp_path / "run"),
            "--json",
        ],
    )
    assert r.exit_code == 0, r.stderr
    r = CliRunner().invoke(app, ["report", str(tmp_path / "run")])
    assert r.exit_code == 0
    page = (tmp_path / "run" / "report.html").read_text()
    assert page.startswith("<!doctype html>") and "data:image/png;base64," in page
    assert "http://" not in page and "https://" not in page


def test_a_skill_learned_on_the_concave_box_transfers_to_the_cup(tmp_path: Path):
    """The paper's transfer: with the memory kept, the cup succeeds on its first trial using
    the (depth-scaled) skills learned on the open box."""
    session = SimSession("tabletop", "ur10")
    memory = SkillMemory(tmp_path / "memory")
    run_loop(
        session,
        "put the concave box into the basket",
        OfflinePlanner(),
        OfflineMonitor(seed=0),
        LoopConfig(trials=1, max_skills=8, seed=0),
        task=get_task("tabletop", "concave_box_in_basket"),
        memory=memory,
    )
    trace = Trace(tmp_path / "cup")
    result = run_loop(
        session,
        "put the cup into the basket",
        OfflinePlanner(),
        OfflineMonitor(seed=0),
        LoopConfig(trials=1, max_skills=8, seed=50),
        task=get_task("tabletop", "cup_in_basket"),
        memory=memory,
        trace=trace,
    )
    session.close()
    assert result.trials[0].success
    first = next(e for e in read_events(tmp_path / "cup") if e["kind"] == "proposal")
    assert "concave_box" in first["proposal"]["name"], "the first skill came from memory"
