"""Phrasings a person would use for CALVIN's 34 tasks, written for this test (not the project's
chain phrasings in eval/lh_mtlc.py): each must ground, on the real perceived desk, to what the
project's own phrasing of the task grounds to.

Covers what held-out sentences do: state words after the noun ("push the drawer shut"),
participles and clauses ("the block lying in the drawer"), "it" for the held object, "the
other one", verbs at the start that are also scene words ("light up the bulb"), shape and
generic nouns ("the blue cube", "the grasped object"), and a block taken off another."""

from __future__ import annotations

import numpy as np
import pytest

from mars_skills.agents.intent import Intent, ground
from mars_skills.eval.lh_mtlc import INSTRUCTIONS

HELD_TASKS = {"place_in_slider", "place_in_drawer", "stack_block"}

PHRASINGS: dict[str, list[str]] = {
    "open_drawer": [
        "pull the handle to open the drawer",
        "pull the drawer out",
        "grab the drawer handle and pull it open",
        "slide the drawer open",
        "could you open the drawer for me",
        "the drawer should be opened",
    ],
    "close_drawer": [
        "push the drawer shut",
        "push the handle to close the drawer",
        "close the drawer completely",
        "push the drawer closed",
        "push the drawer in",
    ],
    "move_slider_left": [
        "push the sliding door to the left",
        "slide the cabinet door leftwards",
        "shift the door of the cabinet to the left side",
        "grab the door handle and slide it left",
    ],
    "move_slider_right": [
        "pull the sliding door to the right side",
        "push the cabinet door towards the right",
        "move the slider right",
    ],
    "turn_on_lightbulb": [
        "toggle the switch to turn on the light bulb",
        "move the switch up to switch on the bulb",
        "switch on the yellow light",
        "flip the switch to turn the bulb on",
        "light up the bulb",
        "push the lever up",
    ],
    "turn_off_lightbulb": [
        "move the switch down to switch off the bulb",
        "turn the lightbulb off",
        "push the lever down",
    ],
    "turn_on_led": [
        "press the button to turn on the led",
        "push the button to switch on the green light",
        "hit the button to light the led",
    ],
    "turn_off_led": [
        "press the button again to turn the led off",
        "push the button to switch off the green light",
        "deactivate the led",
    ],
    "lift_red_block_table": [
        "take the red block off the table",
        "pick the red block up off the table",
        "lift the red one",
    ],
    "lift_blue_block_table": ["lift up the blue cube from the table", "hold the blue block up"],
    "lift_red_block_slider": [
        "grasp the red block in the cupboard and lift it",
        "get the red block out of the cabinet",
    ],
    "lift_pink_block_drawer": [
        "pick up the pink block lying in the drawer",
        "grab the pink block that is in the drawer",
    ],
    "place_in_drawer": [
        "put the block in the drawer",
        "place the grasped object in the drawer",
        "drop the block you are holding into the drawer",
        "put it in the drawer",
        "place the block into the open drawer",
    ],
    "place_in_slider": [
        "put the block you hold into the cupboard",
        "drop the block in the sliding cabinet",
        "place it inside the sliding cabinet",
        "leave the block in the cabinet",
    ],
    "stack_block": [
        "place the block on top of another block",
        "put the grasped block on the other block",
        "stack the block on top of the other one",
        "stack it on another block",
        "put it on top of a block",
    ],
    "rotate_red_block_right": [
        "turn the red block ninety degrees to the right",
        "twist the red block to the right",
    ],
    "rotate_blue_block_left": ["rotate the blue block to the left by 90 degrees"],
    "push_pink_block_left": ["nudge the pink block towards the left", "slide the pink block left"],
}
CASES = [(task, text) for task, texts in PHRASINGS.items() for text in texts]


def _key(i: Intent) -> tuple:
    return (i.family, i.target, i.destination, i.direction, i.part, i.indicator, i.into)


@pytest.fixture(scope="module")
def graphs():
    """The calvin desk as perceived: at its start, and with the pink block held and the
    drawer open; and with the red block stacked on the blue one."""
    from mars_skills.backends.sim import SimSession
    from mars_skills.sim.start_grasp import put_in_gripper

    out = {}
    with SimSession("calvin", robot="ur10e") as s:
        s.reset(0)
        out["plain"] = s.graph()
        s.world.set_articulation("drawer", 0.22)
        put_in_gripper(s.world, "pink_block")
        out["held"] = s.graph()
        s.reset(0)
        p_blue, q = s.world.object_pose("blue_block")
        s.world.set_object_pose("red_block", p_blue + np.array([0.0, 0.0, 0.041]), q)
        s.world.step(250)
        out["stacked"] = s.graph()
    return out


def assert_means_the_same(graphs, task: str, text: str) -> None:
    """`text` grounds as the project's phrasing of `task` does, on the desk state the task
    starts from (a block held, two stacked, else the start)."""
    if task == "unstack_block":
        g = graphs["stacked"]
    else:
        g = graphs["held"] if task in HELD_TASKS else graphs["plain"]
    want, got = ground(INSTRUCTIONS[task], g), ground(text, g)
    if task == "stack_block":  # "on another block": placed on one, whichever has a clear top
        assert got.family in ("stack", "place") and got.target == want.target, text
        assert got.destination in ("red_block", "blue_block"), text
        return
    assert _key(got) == _key(want), text


@pytest.mark.parametrize(("task", "text"), CASES, ids=[t for _, t in CASES])
def test_a_new_phrasing_means_what_the_projects_phrasing_means(graphs, task, text):
    assert_means_the_same(graphs, task, text)


@pytest.mark.parametrize(
    "text",
    [
        "take the top block off the stack",
        "remove the block on top",
        "lift the red block off the blue block",
        "unstack the top block",
    ],
)
def test_taking_a_block_off_another_is_an_unstack(graphs, text):
    intent = ground(text, graphs["stacked"])
    assert (intent.family, intent.target) == ("unstack", "red_block"), text
