"""A remembered skill is reused only where it means the same act: never for the other
direction (a push learned to the left for a push to the right, a switch turned on for one
turned off), never across acting families (a block's push for a door's slide), while pick
and place steps still carry over between families. On the real perceived calvin desk."""

from __future__ import annotations

import pytest

from mars_skills.agents.intent import ground
from mars_skills.agents.offline import _fits
from mars_skills.agents.templates import first_skill
from mars_skills.agents.words import direction_said


@pytest.fixture(scope="module")
def desk():
    from mars_skills.backends.sim import SimSession

    with SimSession("calvin", robot="ur10e") as s:
        s.reset(0)
        yield s.graph()


def _learned(text: str, graph):
    return first_skill(ground(text, graph), graph, "ur10e", None, None)


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ("push the red block to the left", "left"),
        ("rotate the blue block clockwise", "right"),
        ("turn off the light bulb", "off"),
        ("switch on the led", "on"),
        ("open the drawer", ""),
        ("move the switch from the left to the right", ""),
    ],
)
def test_the_direction_an_instruction_says(text, said):
    assert direction_said(text) == said


@pytest.mark.parametrize(
    ("learned", "now", "fits"),
    [
        ("push the red block to the left", "push the red block to the left", True),
        ("push the red block to the left", "push the red block to the right", False),
        ("rotate the pink block to the right", "rotate the pink block to the left", False),
        ("slide the door to the left", "slide the door to the right", False),
        ("turn on the light bulb", "turn off the light bulb", False),
        ("push the red block to the left", "slide the door to the left", False),
        ("turn on the led", "turn on the light bulb", False),
        ("lift the red block from the table", "lift the blue block from the table", True),
    ],
)
def test_a_skill_is_reused_only_for_the_same_act(desk, learned, now, fits):
    skill = _learned(learned, desk)
    assert _fits(skill, ground(now, desk), desk, None) is fits, (learned, now)
