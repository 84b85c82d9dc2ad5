"""More phrasings of CALVIN's 34 tasks, written as different people would say them (terse
operators, non-native speakers, CALVIN-style annotators, polite requests, British spellings,
capitals and punctuation), none of them in tests/test_phrasings_calvin.py or
examples/instructions/calvin_other_phrasings.json: each must ground, on the real perceived
desk, to what the project's own phrasing of the task (eval/lh_mtlc.py) grounds to.

Rotation: the project's "rotate left" is counter-clockwise seen from above (positive about
world z, sim/tasks/checks.py `rotated_about_z`), so "clockwise" is right and
"anticlockwise"/"counter-clockwise" is left.

Left out as ambiguous on this desk: "turn the light on" (the bulb and the LED are both
lights), "press the button once more" (a toggle: on or off depends on the state), "turn the
green lamp off" (the scene calls the bulb a lamp), "grab the red brick" (a brick is not a
block)."""

from __future__ import annotations

import pytest

from mars_skills.eval.lh_mtlc import INSTRUCTIONS
from tests.test_phrasings_calvin import assert_means_the_same, graphs  # noqa: F401 (a fixture)

PHRASINGS: dict[str, list[str]] = {
    "open_drawer": [
        "yank the drawer open",
        "Would you kindly open the drawer?",
        "pull open the drawer",
        "pull out the drawer",
        "open drawer",
        "Could you please pull the drawer open?",
        "pull on the drawer handle",
        "make the drawer open",
        "slide out the drawer",
        "the drawer needs to be open",
    ],
    "close_drawer": [
        "Close up the drawer.",
        "shove the drawer closed",
        "push in the drawer",
        "slide the drawer back in",
        "close drawer",
        "kindly shut the drawer",
        "push the drawer back into the desk",
    ],
    "move_slider_left": [
        "Move the sliding door to the left.",
        "slide the cabinet door over to the left",
        "push the slider leftward",
        "pull the door of the cupboard to the left",
        "slide the door left, please",
        "push the sliding door to the left-hand side",
    ],
    "move_slider_right": [
        "Move the sliding door to the right.",
        "slide the cupboard door to the right-hand side",
        "push the slider rightward",
        "shift the cabinet door to the right",
        "slide door right",
    ],
    "turn_on_lightbulb": [
        "Switch on the lamp.",
        "flip the switch up",
        "turn on the yellow lamp",
        "slide the switch up to light the bulb",
        "illuminate the light bulb",
        "Turn the light bulb on, please.",
        "push the switch upwards",
        "toggle the light switch to turn on the yellow light",
        "make the light bulb shine",
    ],
    "turn_off_lightbulb": [
        "flip the switch down",
        "Switch off the lamp.",
        "slide the switch down to turn off the bulb",
        "turn the yellow light off",
        "push the switch down",
        "extinguish the lamp",
        "slide down the switch",
        "move the lever downwards",
        "move the light switch downwards",
        "lower the switch",
        "put out the lamp",
    ],
    "turn_on_led": [
        "Press the button to switch the LED on.",
        "push the button so that the green light turns on",
        "turn the led on",
        "switch on the green led",
        "light up the LED",
        "press the push button",
        "enable the green light",
        "press down the button",
    ],
    "turn_off_led": [
        "turn the LED off.",
        "press the button to switch off the green led",
        "switch the green light off",
        "disable the led",
        "hit the button again so the led goes off",
        "push the button once more to turn off the led",
        "push the button so the green light goes out",
        "make the green light go dark",
        "turn off the led by pressing the button",
    ],
    "lift_red_block_table": [
        "Pick up the red block.",
        "grab the red cube from the table",
        "lift the red block up from the desk",
        "pick the red block up",
        "grasp the crimson block and raise it",
        "RAISE THE RED BLOCK OFF THE TABLE",
        "pick up the red coloured block",
        "lift red block from table",
        "lift the block in red",
        "pick up the block of red colour",
        "lift the red block up in the air",
        "lift the red block off the tabletop",
        "move your arm to the red block and lift it",
        "reach for the red block and pick it up",
    ],
    "lift_blue_block_table": [
        "grab the blue block off the table",
        "pick up the blue block lying on the table",
        "lift the small blue block",
        "take the blue one off the table",
        "raise the blue block from the desk surface",
    ],
    "lift_pink_block_table": [
        "Pick the pink block up from the table.",
        "grab the magenta block on the desk",
        "lift up the pink cube",
    ],
    "lift_red_block_slider": [
        "take the red block from the cupboard",
        "pick up the red block inside the cabinet",
        "lift the red block out of the sliding cupboard",
        "retrieve the red block from the cabinet",
    ],
    "lift_blue_block_slider": [
        "grab the blue block from inside the cabinet",
        "get the blue block from the sliding cabinet",
    ],
    "lift_pink_block_slider": [
        "grasp the pink block in the cupboard and pick it up",
        "lift the pink block up out of the cabinet",
        "in the slider grasp the pink block",
    ],
    "lift_red_block_drawer": [
        "grab the red block from the drawer",
        "pick the red block up out of the drawer",
    ],
    "lift_blue_block_drawer": [
        "lift up the blue block that lies in the drawer",
        "get the blue cube out of the drawer",
        "fetch the blue block from the drawer",
    ],
    "lift_pink_block_drawer": [
        "grab the pink block from the drawer",
        "Pick up the pink block inside the drawer.",
        "lift the pink-coloured block from the drawer",
        "pull the pink block out of the drawer",
    ],
    "place_in_drawer": [
        "put the block you are holding into the drawer",
        "Place the held block in the drawer.",
        "drop the object into the drawer",
        "put the cube in the drawer",
        "deposit it in the drawer",
        "release the block into the drawer",
        "put the grasped block inside the drawer, please",
        "put the block you've got in the drawer",
        "let go of the block in the drawer",
        "put the block you're holding in the drawer",
        "return the block to the drawer",
        "place the block back in the drawer",
    ],
    "place_in_slider": [
        "put the block you are holding into the cabinet",
        "place the held block inside the cupboard",
        "Store the block in the sliding cupboard.",
        "put it in the cupboard",
        "drop the grasped cube into the cabinet",
        "place the block in the sliding cabinet, thanks",
    ],
    "stack_block": [
        "stack the held block onto the other one",
        "put the block on top of the other block",
        "place the grasped block onto another block",
        "stack the block you are holding on top of another one",
        "pile the block on the other block",
        "put it on a different block",
        "place the held block on top of a different one",
        "place the block on the top of the other block",
        "stack it",
        "stack blocks",
    ],
    "unstack_block": [
        "take the top block off",
        "lift the upper block off the stack",
        "remove the block that is on top",
        "unstack the two blocks",
        "take the block off the other block",
        "pick the top block off the pile",
        "Separate the stacked blocks.",
        "remove the stacked block",
        "take the top block off the bottom one",
        "remove the block from the top of the other block",
        "take the block off the top of the stack",
        "take the upper block down",
        "unstack them",
        "move the top block off the other one",
    ],
    "push_into_drawer": [
        "nudge the block into the drawer",
        "push the block inside the drawer",
        "Shove the block into the drawer, please.",
        "push the block so it falls into the drawer",
    ],
    "rotate_red_block_left": [
        "turn the red block anticlockwise",
        "Rotate the red block towards the left.",
        "spin the red block a quarter turn to the left",
    ],
    "rotate_red_block_right": [
        "spin the red block clockwise",
        "rotate red block right",
        "turn the red block sitting on the table to the right",
    ],
    "rotate_blue_block_left": [
        "rotate the blue block 90 degrees counterclockwise",
        "spin the blue block leftward",
        "give the blue block a turn to the left",
        "turn the blue block counter clockwise",
    ],
    "rotate_blue_block_right": [
        "spin the blue block clockwise",
        "turn the blue block rightward",
    ],
    "rotate_pink_block_left": [
        "rotate the pink block counter-clockwise",
        "Turn the pink block to the left, please.",
    ],
    "rotate_pink_block_right": [
        "twist the pink block clockwise",
        "rotate the pink cube to the right by ninety degrees",
        "turn the pink block right",
    ],
    "push_red_block_left": [
        "slide the red block over to the left",
        "Push the red block towards the left side, please.",
        "drag the red block to the left",
        "pull the red block to the left",
    ],
    "push_red_block_right": [
        "nudge the red block rightwards",
        "go push the red block right",
        "move the red block a bit to the right",
        "push the red block a little to the right",
    ],
    "push_blue_block_left": [
        "push the blue block leftward",
        "push the blue cube to the left-hand side",
    ],
    "push_blue_block_right": [
        "go slide the blue block to the right",
        "shove the blue block rightward",
        "slide the blue block along the table to the right",
    ],
    "push_pink_block_left": ["shove the pink block to the left", "Nudge the pink block left."],
    "push_pink_block_right": [
        "shove the pink block to the right",
        "Move the pink block to the right.",
        "push the pink coloured block rightwards",
    ],
}
CASES = [(task, text) for task, texts in PHRASINGS.items() for text in texts]


def test_every_task_has_held_out_phrasings():
    assert set(PHRASINGS) == set(INSTRUCTIONS)


@pytest.mark.parametrize(("task", "text"), CASES, ids=[t for _, t in CASES])
def test_a_held_out_phrasing_means_what_the_projects_phrasing_means(graphs, task, text):  # noqa: F811
    assert_means_the_same(graphs, task, text)
