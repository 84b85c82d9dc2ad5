"""The place template carries a side-held object round the robot's base, and lets go in a
cabinet where the tool gets in; the monitor moves a place that hit something on its way down
(built on hand-made scene graphs, no simulator)."""

from __future__ import annotations

import math

import pytest

from mars_skills.agents.grasp_search import DESCENT_HIT
from mars_skills.agents.intent import Intent
from mars_skills.agents.offline import OfflineMonitor, _fits
from mars_skills.agents.protocol import MonitorContext, Verdict
from mars_skills.agents.reference import BOARD_MARGIN_M
from mars_skills.agents.templates import place
from mars_skills.control.report import ExecutionReport, Telemetry
from mars_skills.robots.grippers import FINGER_PAD_HALF_SIZE_M, GRIPPER_OPENING_MAX_M
from mars_skills.scene.graph import (
    ArticulationState,
    GraphDiff,
    ObjectNode,
    RobotSummary,
    SceneGraph,
)
from mars_skills.scene.relation import Relation
from mars_skills.skill import Skill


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


REBEL_HOLDING = RobotSummary(
    name="rebel",
    gripper="vacuum",
    tcp_m=(0.35, 0.0, 0.6),
    holding=True,
    base_m=(0.0, 0.0, 0.4),
    forward=(1.0, 0.0, 0.0),
    left=(0.0, 1.0, 0.0),
)


@pytest.mark.parametrize("candidate", ["facing/45", "top"])
def test_a_side_grasp_is_carried_round_the_base(candidate: str) -> None:
    """Held at bearing 0° from the base, placed at bearing 90°: a side grasp's tool turns 90°
    with the arm's base joint; a top grasp keeps its yaw."""
    robot = REBEL_HOLDING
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


def _box(
    name: str,
    xyz: tuple[float, float, float],
    size: tuple[float, float, float],
    source: str = "map",
    articulation: ArticulationState | None = None,
) -> ObjectNode:
    return ObjectNode(
        id=name,
        label=name,
        caption=f"the {name}",
        centroid_m=xyz,
        extents_m=size,
        yaw_rad=0.0,
        point_count=500,
        visible_fraction=1.0,
        last_seen_s=0.0,
        source=source,  # type: ignore[arg-type]
        articulation=articulation,
    )


BOARD = ((0.0, 0.09, 0.43), (0.56, 0.14, 0.02))  # a cabinet's floor, its top at z 0.44
DOOR = ArticulationState(kind="side_slide", value=0.0, range=(0.0, 0.28), axis_world=(-1, 0, 0))


def _cabinet(cube_x_m: float | None) -> SceneGraph:
    """A board whose right half a sliding door covers (open x -0.28 … 0.005), the robot in
    front of it (-y), holding a 4 × 8 cm block long side across the board; a cube stands on
    the open half at `cube_x_m` (None: no cube)."""
    robot = RobotSummary(
        name="ur10e",
        gripper="parallel",
        tcp_m=(0.0, -0.15, 0.80),
        holding=True,
        base_m=(0.0, -0.65, 0.44),
        forward=(0.0, 1.0, 0.0),
        left=(-1.0, 0.0, 0.0),
    )
    nodes = [
        _box("board", *BOARD),
        _box("door", (0.14, 0.075, 0.535), (0.27, 0.1, 0.17), articulation=DOOR),
        _box("block", (0.0, -0.15, 0.78), (0.04, 0.08, 0.04), "observed"),
    ]
    relations = [Relation(subject="robot", predicate="gripping", object="block")]
    if cube_x_m is not None:
        nodes.append(_box("cube", (cube_x_m, 0.09, 0.46), (0.04, 0.04, 0.04), "observed"))
        relations.append(Relation(subject="cube", predicate="on_top_of", object="board"))
    return SceneGraph(time_s=0.0, nodes=tuple(nodes), relations=tuple(relations), robot=robot)


def _release_xy(skill: Skill) -> tuple[float, float]:
    """World (x, y) of the place's release point (its last waypoint at an object)."""
    w = [w for w in skill.controller.inputs.waypoints if w.reference == "object"][-1]
    assert w.object == "board" and w.frame == "world"
    return BOARD[0][0] + w.offset_m[0], BOARD[0][1] + w.offset_m[1]


PLACE = Intent(family="place", target="block", destination="board", text="put it in the cabinet")


def test_a_cabinet_place_lets_go_near_the_front_on_the_open_side_beside_what_stands_there():
    """The tool comes down in front of what hangs over the board's back (the held block
    `BOARD_MARGIN_M` inside the board's front edge), over the part the door leaves open, its
    open fingers clear of the cube already standing there."""
    x, y = _release_xy(place(PLACE, _cabinet(cube_x_m=-0.14), "ur10e"))
    front_m = BOARD[0][1] - BOARD[1][1] / 2
    assert math.isclose(y - 0.04, front_m + BOARD_MARGIN_M, abs_tol=1e-3), y
    assert x - 0.02 > -0.28 and x + 0.02 < 0.005, x  # on the open part
    fingers_m = GRIPPER_OPENING_MAX_M / 2 + 2 * FINGER_PAD_HALF_SIZE_M[1]
    assert abs(x - -0.14) >= fingers_m + 0.02, x  # the cube's half width


def test_a_cabinet_place_goes_to_the_middle_of_the_open_side_when_it_is_free():
    x, _ = _release_xy(place(PLACE, _cabinet(cube_x_m=None), "ur10e"))
    assert math.isclose(x, (-0.28 + 0.005) / 2, abs_tol=1e-3), x


def _stopped_descending(skill: Skill) -> ExecutionReport:
    """A safety stop after the approach over the destination, on the way down."""
    tel = Telemetry(
        tcp_start_m=(0.0, -0.15, 0.8),
        tcp_end_m=(0.0, 0.09, 0.52),
        tcp_path_length_m=0.6,
        tcp_min_z_m=0.52,
        tcp_max_speed_m_s=0.2,
        peak_contact_force_n=226.0,
        gripper_events=(),
        gripper_holding_at_end=True,
        waypoints_reached=1,
        waypoints_total=3,
        target_displacement_m=0.2,
        controller_failures=0,
        solve_time_ms_median=1.0,
    )
    return ExecutionReport(
        skill=skill.name,
        status="safety_stop",
        duration_s=2.0,
        wall_time_s=1.0,
        reason="contact force 226 N exceeds 197 N",
        telemetry=tel,
    )


def _judge_stopped_descending(
    instruction: str, skill: Skill, graph: SceneGraph, robot: str, gripper: str
) -> Verdict:
    """The offline monitor's verdict on `skill` stopped on its way down, the scene unchanged."""
    ctx = MonitorContext(
        instruction=instruction,
        skill=skill,
        report=_stopped_descending(skill),
        graph_before=graph,
        graph_after=graph,
        diff=GraphDiff(),
        image_before=None,
        image_after=None,
        robot=robot,
        gripper=gripper,
    )
    return OfflineMonitor(seed=0).evaluate(ctx)


def test_a_place_that_hits_something_on_its_way_down_is_let_go_nearer_the_robot():
    """On a table (no door), a place stopped by a collision on its descent is moved toward
    the robot's base next, not only slowed down: what it hit hangs over the release point."""
    graph = _cabinet(cube_x_m=None)
    graph = graph.model_copy(update={"nodes": tuple(n for n in graph.nodes if n.id != "door")})
    skill = place(PLACE, graph, "ur10e")
    verdict = _judge_stopped_descending(PLACE.text, skill, graph, "ur10e", "parallel")
    assert verdict.outcome == "failure" and DESCENT_HIT in verdict.feedback
    assert verdict.refined is not None and verdict.refined.name.endswith("__nearer")
    (_, y0), (_, y1) = _release_xy(skill), _release_xy(verdict.refined)
    assert y1 < y0 - 0.005, (y0, y1)


def test_a_remembered_cabinet_place_is_not_reused_where_the_door_is_now():
    """Learned with the door on the other side, its release point now lies under the door."""
    graph = _cabinet(cube_x_m=None)
    learned = place(PLACE, graph, "ur10e")
    assert _fits(learned, PLACE, graph, None)
    moved = DOOR.model_copy(update={"value": 0.28})
    nodes = tuple(
        n.model_copy(update={"centroid_m": (-0.14, 0.075, 0.535), "articulation": moved})
        if n.id == "door"
        else n
        for n in graph.nodes
    )
    assert not _fits(learned, PLACE, graph.model_copy(update={"nodes": nodes}), None)


def test_a_side_held_place_that_hits_the_wall_on_its_way_down_is_let_go_over_the_top():
    """Held from the side (the tool and wrist beside the object, at its height), a place
    stopped on its way down into the bin is next let go with the object's bottom just over
    the bin's top, the approach above it, x and y unchanged."""
    robot = REBEL_HOLDING
    thing, bin_ = _node("thing", (0.4, 0.0, 0.55)), _node("bin", (0.0, 0.4, 0.45))
    graph = SceneGraph(time_s=0.0, nodes=(thing, bin_), robot=robot)
    intent = Intent(family="place", target="thing", destination="bin", into=True)
    grasp = {"candidate": "facing/45", "offset_m": [0, 0, 0], "pitch_deg": 7.0}
    skill = place(intent, graph, "rebel", grasp)
    verdict = _judge_stopped_descending(
        "put the thing into the bin", skill, graph, "rebel", "vacuum"
    )
    assert verdict.outcome == "failure" and DESCENT_HIT in verdict.feedback
    refined = verdict.refined
    assert refined is not None and refined.name.endswith("__over_top"), refined
    wps, old = refined.controller.inputs.waypoints, skill.controller.inputs.waypoints
    hang = robot.tcp_m[2] - (thing.centroid_m[2] - thing.extents_m[2] / 2)
    # offsets are from the bin's top: the object's bottom 2 cm over it at the release
    assert math.isclose(wps[1].offset_m[2], hang + 0.02, abs_tol=1e-3), wps[1].offset_m
    assert wps[0].offset_m[2] >= wps[1].offset_m[2] + 0.05 - 1e-9
    assert wps[1].offset_m[:2] == old[1].offset_m[:2]
    assert refined.grasp_pose == skill.grasp_pose


@pytest.mark.parametrize(("robot", "candidate"), [("rebel", "facing/45"), ("ur10e", "left")])
def test_a_side_held_place_keeps_the_wrist_over_the_container_top(robot: str, candidate: str):
    """Held from the side, the tool and the wrist behind it are at the TCP's height: the
    release keeps the TCP over the bin's top by the wrist's radius (the robot's declaration)
    and 2 cm, and the object drops the rest; held from the top it goes down into the bin."""
    from mars_skills.robots import get_robot

    thing, bin_ = _node("thing", (0.4, 0.0, 0.55)), _node("bin", (0.0, 0.4, 0.45))
    graph = SceneGraph(time_s=0.0, nodes=(thing, bin_), robot=REBEL_HOLDING)
    intent = Intent(family="place", target="thing", destination="bin", into=True)
    side = place(intent, graph, robot, {"candidate": candidate, "offset_m": [0, 0, 0]})
    top = place(intent, graph, robot, {"candidate": "top", "offset_m": [0, 0, 0]})
    # offsets are the TCP's from the bin's top; the bin's floor goal puts a top-held TCP at
    # 3 cm over it (10 cm of object hanging below the TCP, 3 cm over the floor)
    wrist_m = max(get_robot(robot).link_radii_m[3:])
    assert math.isclose(side.controller.inputs.waypoints[1].offset_m[2], wrist_m + 0.02)
    assert math.isclose(top.controller.inputs.waypoints[1].offset_m[2], 0.03, abs_tol=1e-9)
    assert side.controller.inputs.waypoints[0].offset_m[2] >= wrist_m + 0.02 + 0.12 - 1e-9
