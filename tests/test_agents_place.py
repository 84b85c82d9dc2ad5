"""The place template carries a side-held object round the robot's base (built on hand-made
scene graphs, no simulator)."""

from __future__ import annotations

import math

import pytest

from mars_skills.agents.intent import Intent
from mars_skills.agents.templates import place
from mars_skills.scene.graph import ObjectNode, RobotSummary, SceneGraph


def _node(name: str, xyz: tuple[float, float, float]) -> ObjectNode:
    return ObjectNode(
        id=name,
        label=name,
        caption=f"a {name}",
        centroid_m=xyz,
        extents_m=(0.08, 0.08, 0.1),
        yaw_rad=0.0,
        point_count=500,
        visible_fraction=1.0,
        last_seen_s=0.0,
        source="observed",
    )


@pytest.mark.parametrize("candidate", ["facing/45", "top"])
def test_a_side_grasp_is_carried_round_the_base(candidate: str) -> None:
    """Held at bearing 0° from the base, placed at bearing 90°: a side grasp's tool turns 90°
    with the arm's base joint; a top grasp keeps its yaw."""
    robot = RobotSummary(
        name="rebel",
        gripper="vacuum",
        tcp_m=(0.35, 0.0, 0.6),
        holding=True,
        base_m=(0.0, 0.0, 0.4),
        forward=(1.0, 0.0, 0.0),
        left=(0.0, 1.0, 0.0),
    )
    graph = SceneGraph(
        time_s=0.0,
        nodes=(_node("thing", (0.4, 0.0, 0.55)), _node("bin", (0.0, 0.4, 0.45))),
        robot=robot,
    )
    intent = Intent(family="place", target="thing", destination="bin", into=True)
    grasp = {"candidate": candidate, "offset_m": [0, 0, 0], "pitch_deg": 7.0}
    skill = place(intent, graph, "rebel", grasp)
    yaws = [w.yaw_deg for w in skill.controller.inputs.waypoints]
    want = 90.0 if candidate != "top" else 0.0
    assert all(math.isclose(y, want, abs_tol=0.2) for y in yaws), yaws
