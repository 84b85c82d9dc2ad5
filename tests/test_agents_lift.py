"""Lifting blocks on the calvin desk with the offline planner alone (no monitor), in MuJoCo and
scored by the task oracle: a cube under the back structure's roof is slid out with the wrist
leaning back toward the robot, then picked; a cube pushed against another block is picked with
its fingers across the side where they have room."""

from __future__ import annotations

import numpy as np
import pytest

from mars_skills.agents.offline import OfflinePlanner
from mars_skills.eval import lh_mtlc
from mars_skills.eval.calvin_chains import start_scene
from mars_skills.loop import LoopConfig, run_loop

STATE = {
    "led": 1,
    "lightbulb": 1,
    "slider": "right",
    "drawer": "closed",
    "red_block": "table",
    "blue_block": "slider_left",
    "pink_block": "slider_right",
    "grasped": 0,
}


@pytest.fixture(scope="module")
def session():
    from mars_skills.backends.sim import SimSession

    with SimSession("calvin", robot="ur10e") as s:
        yield s


def _lift(session, text: str, task_name: str, seed: int) -> tuple[bool | None, int, str]:
    """One trial of `text` from the scene as it is: (oracle success, skills run, stop)."""
    from mars_skills.sim.tasks import tasks_for

    task = {t.name: t for t in tasks_for(session.scene, "ur10e")}[task_name]
    config = LoopConfig(trials=1, max_skills=3, seed=seed, reset=False, images=False)
    result = run_loop(session, text, OfflinePlanner(), None, config, task=task)
    (trial,) = result.trials
    return trial.success, trial.skills_executed, trial.stop_reason


def test_a_cube_under_the_roof_is_slid_out_and_lifted(session):
    """LH-MTLC chain 25's start: the 4 cm cube stands in the open compartment, 1.5 cm in
    front of the roof's edge; an upright wrist gripping its near end hits that edge."""
    session.reset(25)
    lh_mtlc.set_start_scene(session.world, start_scene(STATE))
    text = "lift the blue block from the sliding cabinet"
    ok, skills, stop = _lift(session, text, "lift_blue_block_slider", 25)
    assert ok and skills == 2, (skills, stop)  # the slide-out, then the pick


def test_a_cube_pushed_against_another_block_is_lifted(session):
    """The pink block 1.8 cm off the blue cube's side: fingers opened across that side would
    come down on it."""
    session.reset(68)
    lh_mtlc.set_start_scene(session.world, start_scene({**STATE, "blue_block": "table"}))
    w = session.world
    p_blue, _ = w.object_pose("blue_block")
    w.set_object_pose("blue_block", p_blue, np.array([1.0, 0.0, 0.0, 0.0]))
    quarter = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # 8 cm side along y
    w.set_object_pose("pink_block", p_blue + [0.058, 0.0, 0.0], quarter)
    session.settle(0.3)
    text = "lift the blue block from the table"
    ok, skills, stop = _lift(session, text, "lift_blue_block_table", 68)
    assert ok and skills == 1, (skills, stop)
