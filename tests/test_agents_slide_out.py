"""A block under a roof is slid out toward the robot before it is picked; a rotation turns
slowly; repeated failures that left the scene as it was ask for no reset. Built on hand-made
scene graphs (no simulator): the cabinet is known only by its declarations (a side-sliding
part over a fixed board), never by name."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mars_skills.agents.goals import step_kind, step_succeeded
from mars_skills.agents.intent import Intent
from mars_skills.agents.offline import RESET_AFTER, OfflineMonitor, OfflinePlanner
from mars_skills.agents.protocol import HistoryEntry, MonitorContext, PlannerContext
from mars_skills.agents.slide_out import is_slide_out, roofed, slide_out
from mars_skills.agents.templates import pick, rotate
from mars_skills.control.report import ExecutionReport
from mars_skills.scene.graph import (
    ArticulationState,
    GraphDiff,
    GraspCandidate,
    ObjectNode,
    RobotSummary,
    SceneGraph,
)
from mars_skills.scene.relation import Relation
from mars_skills.skill import Skill

ROBOT = RobotSummary(
    name="ur10e",
    gripper="parallel",
    tcp_m=(0.0, -0.2, 0.8),
    holding=False,
    base_m=(0.0, -0.6, 0.44),
    forward=(0.0, 1.0, 0.0),
    left=(-1.0, 0.0, 0.0),
)
# tool z down, fingers closing along world -x (across the block's 4 cm side), tool x to -y
TOP_QUAT = (0.0, 0.7071068, -0.7071068, 0.0)


def _node(oid: str, xyz, ext, *, clearance: float = 0.2, **kw) -> ObjectNode:
    top = GraspCandidate(
        name="top",
        position_m=(xyz[0], xyz[1], xyz[2] + ext[2] / 2),
        quat_wxyz=TOP_QUAT,
        approach=(0.0, 0.0, -1.0),
        width_m=0.04,
        clearance_m=clearance,
        reachable=True,
        score=0.6,
    )
    return ObjectNode(
        id=oid,
        label=kw.pop("label", oid),
        caption=kw.pop("caption", oid),
        centroid_m=xyz,
        extents_m=ext,
        yaw_rad=0.0,
        point_count=300,
        visible_fraction=1.0,
        last_seen_s=0.0,
        source=kw.pop("source", "model"),
        grasps=(top,) if kw.pop("graspable", True) else (),
        **kw,
    )


def _scene(block_y: float = 0.1, clearance: float = 0.016) -> SceneGraph:
    """A board (a fixture) with a door that slides along x over it, and a block on the board
    whose top grasp has `clearance` free corridor."""
    board = _node("plank", (-0.1, 0.09, 0.43), (0.55, 0.14, 0.02), source="map", graspable=False)
    door = _node(
        "panel",
        (0.02, 0.075, 0.535),
        (0.265, 0.1, 0.17),
        source="map",
        graspable=False,
        articulation=ArticulationState(
            kind="side_slide", value=0.0, range=(0.0, 0.28), axis_world=(-1.0, 0.0, 0.0)
        ),
    )
    block = _node(
        "cube_a",
        (-0.2, block_y, 0.46),
        (0.04, 0.056, 0.04),
        clearance=clearance,
        label="block",
        caption="red block",
    )
    return SceneGraph(
        time_s=0.0,
        nodes=(block, door, board),
        relations=(Relation(subject="cube_a", predicate="on_top_of", object="plank"),),
        robot=ROBOT,
    )


def test_a_block_on_the_board_a_door_covers_with_a_short_top_corridor_is_roofed():
    assert roofed(_scene(), "cube_a")
    assert not roofed(_scene(clearance=0.06), "cube_a")  # free above: a top pick goes


def test_the_slide_out_grips_the_end_facing_the_robot_and_pulls_toward_it():
    graph = _scene()
    skill = slide_out(Intent("lift", "cube_a", text="lift the red block"), graph, "ur10e")
    assert is_slide_out(skill) and step_kind(skill) == "pick"
    # tool x points to the robot (-y): the grip point is 4 mm inside the 5.6 cm block's end
    assert skill.grasp_pose.offset_m[0] == pytest.approx(0.024, abs=1e-4)
    pull = skill.controller.inputs.waypoints[-1].offset_m
    toward = (0.2, -0.7)
    cos = (pull[0] * toward[0] + pull[1] * toward[1]) / math.hypot(*pull[:2]) / math.hypot(*toward)
    assert cos > 0.999 and math.hypot(*pull[:2]) == pytest.approx(0.07, abs=1e-3)
    # a plain pick is no slide-out
    assert not is_slide_out(pick(Intent("lift", "cube_a"), graph, "ur10e"))


def _sideways(graph: SceneGraph) -> SceneGraph:
    """The block of `graph` turned a quarter turn: its 5.6 cm side across the direction to
    the robot, so the top grasp's fingers close along that direction."""
    block = graph.node("cube_a")
    assert block is not None
    top = block.grasps[0].model_copy(update={"quat_wxyz": (0.0, 1.0, 0.0, 0.0)})  # y along y
    turned = block.model_copy(update={"extents_m": (0.056, 0.04, 0.04), "grasps": (top,)})
    return graph.model_copy(update={"nodes": (turned, *graph.nodes[1:])})


def test_the_slide_out_leans_the_wrist_back_and_turns_fingers_that_would_close_along_the_pull():
    intent = Intent("lift", "cube_a", text="lift the red block")
    upright = slide_out(intent, _scene(), "ur10e")
    assert upright.grasp_pose.pitch_deg > 0  # the wrist leans toward the tool's x: the robot
    assert {w.yaw_deg for w in upright.controller.inputs.waypoints} == {0.0}
    skill = slide_out(intent, _sideways(_scene()), "ur10e")
    assert {w.yaw_deg for w in skill.controller.inputs.waypoints} in ({90.0}, {-90.0})
    # the grip point moves 1.6 cm (4 mm inside the 4 cm side's end) toward the robot (-y)
    R = Rotation.from_quat((0.0, 1.0, 0.0, 0.0), scalar_first=True).as_matrix()
    shift = R @ np.asarray(skill.grasp_pose.offset_m)
    assert shift[:2] == pytest.approx((0.0, -0.016), abs=1e-4)
    # a door right beside it: the turned fingers would come down on it, so they are not turned
    graph = _sideways(_scene())
    door = graph.nodes[1].model_copy(update={"centroid_m": (-0.03, 0.075, 0.535)})
    beside = graph.model_copy(update={"nodes": (graph.nodes[0], door, graph.nodes[2])})
    kept = slide_out(intent, beside, "ur10e")
    assert {w.yaw_deg for w in kept.controller.inputs.waypoints} == {0.0}


def test_the_planner_slides_a_roofed_block_out_before_it_picks_it():
    planner = OfflinePlanner()
    graph = _scene()
    first = planner.propose(PlannerContext("lift the red block", graph, None, "ur10e", "parallel"))
    assert isinstance(first, Skill)
    assert is_slide_out(first) and first.target_object == "cube_a"
    slid = _scene(block_y=0.03, clearance=0.08)
    ok, seen = step_succeeded(first, graph, slid, None)
    assert ok, seen
    history = (HistoryEntry(first, "completed", "success", seen, None),)
    nxt = planner.propose(
        PlannerContext("lift the red block", slid, None, "ur10e", "parallel", history=history)
    )
    assert not is_slide_out(nxt) and step_kind(nxt) == "pick"  # type: ignore[arg-type]


def test_a_slide_out_that_left_the_block_under_the_roof_failed():
    graph = _scene()
    skill = slide_out(Intent("lift", "cube_a"), graph, "ur10e")
    ok, seen = step_succeeded(skill, graph, graph, None)
    assert not ok and "still under" in seen


def test_a_rotation_turns_slowly_and_the_asked_way():
    graph = _scene(clearance=0.2)
    for direction, sign in (("left", 1.0), ("right", -1.0)):
        skill = rotate(Intent("rotate", "cube_a", direction=direction), graph, "ur10e")
        hp = skill.controller.hyperparameters
        assert hp.max_angular_speed_rad_s <= 0.5  # type: ignore[union-attr]
        yaws = [w.yaw_deg for w in skill.controller.inputs.waypoints]
        assert sign * yaws[-1] > 60.0 and yaws[:2] == [0.0, 0.0]


def _failed(skill_name: str) -> ExecutionReport:
    return ExecutionReport(
        skill=skill_name,
        status="safety_stop",
        duration_s=1.0,
        wall_time_s=1.0,
        reason="contact force 260 N exceeds 197 N",
    )


def _failed_lift(skill, before, after, history, reset_allowed: bool = True) -> MonitorContext:
    """The monitor's view of a lift of the red block stopped by contact force."""
    return MonitorContext(
        "lift the red block",
        skill,
        _failed(skill.name),
        before,
        after,
        GraphDiff(),
        None,
        None,
        "ur10e",
        "parallel",
        history=history,
        reset_allowed=reset_allowed,
    )


@pytest.mark.parametrize(("moved_m", "reset"), [(0.0, False), (0.03, True)])
def test_repeated_failures_ask_for_a_reset_only_when_they_disturbed_the_scene(moved_m, reset):
    before = _scene(clearance=0.2)
    after = _scene(block_y=0.1 - moved_m, clearance=0.2)
    skill = pick(Intent("lift", "cube_a", text="lift the red block"), before, "ur10e")
    history = tuple(
        HistoryEntry(skill, "safety_stop", "failure", "safety stop", None)
        for _ in range(RESET_AFTER)
    )
    verdict = OfflineMonitor(seed=0).evaluate(_failed_lift(skill, before, after, history))
    assert verdict.outcome == "failure" and verdict.reset is reset


def test_a_run_that_allows_no_reset_gets_a_refinement_instead():
    """An LH-MTLC subtask allows no reset: the monitor that would ask for one (the failures
    disturbed the scene) keeps refining instead, and says so in no verdict's reset."""
    before = _scene(clearance=0.2)
    after = _scene(block_y=0.07, clearance=0.2)
    skill = pick(Intent("lift", "cube_a", text="lift the red block"), before, "ur10e")
    history = tuple(
        HistoryEntry(skill, "safety_stop", "failure", "safety stop", None)
        for _ in range(RESET_AFTER)
    )

    def verdict(allowed: bool):
        ctx = _failed_lift(skill, before, after, history, reset_allowed=allowed)
        return OfflineMonitor(seed=0).evaluate(ctx)

    assert verdict(True).reset is True
    held_back = verdict(False)
    assert held_back.outcome == "failure" and held_back.reset is False
    assert held_back.refined is not None
