"""Grasp families for new shapes: the rim pinch of an open top (scene/rim.py, control/targets.py)
and the flat top grasp of a low object (agents/grasp_search.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mars_skills.agents.grasp_search import PAD_CLEAR_M, PAD_REACH_M, flat_offset_m
from mars_skills.agents.offline import ungraspable
from mars_skills.control.scene_view import Box
from mars_skills.control.targets import grasp_frame
from mars_skills.control.tool_frame import PARALLEL_GRASP_DEPTH_M
from mars_skills.scene.boxes import YawBox
from mars_skills.scene.graph import ObjectNode, RobotSummary, SceneGraph
from mars_skills.scene.grasps import PARALLEL_OPENING_M, Embodiment, grasp_candidates
from mars_skills.scene.rim import RIM_INSET_M, rim_infeasible, rim_pose
from mars_skills.skill import GraspChoice, skill_schema

BASE = np.array([0.0, -1.0, 0.4])  # the robot looks along +y
BOWL = YawBox(np.array([0.1, 0.0, 0.431]), np.array([0.14, 0.14, 0.062]), 0.2)


def _emb(gripper: str) -> Embodiment:
    return Embodiment(
        name="arm",
        gripper=gripper,
        reach_m=1.3,
        p_world_shoulder_m=np.array([0.0, -0.68, 0.58]),
        forward_world=np.array([0.0, 1.0, 0.0]),
        left_world=np.array([-1.0, 0.0, 0.0]),
    )


def test_rim_point_is_on_the_rim_facing_the_shoulder_fingers_radial():
    shoulder = np.array([0.0, -0.68, 0.58])
    p, approach, finger = rim_pose(BOWL, shoulder)
    to = shoulder[:2] - BOWL.center_m[:2]
    u = to / np.linalg.norm(to)
    assert p[2] == pytest.approx(BOWL.top_m), "at the rim's height"
    assert np.allclose(approach, [0.0, 0.0, -1.0])
    assert np.allclose(finger[:2], u), "fingers close across the wall, radially"
    # a round footprint: the inscribed ellipse is the rim circle, the point RIM_INSET_M in
    assert np.linalg.norm(p[:2] - BOWL.center_m[:2]) == pytest.approx(0.07 - RIM_INSET_M)
    assert np.allclose((p[:2] - BOWL.center_m[:2]) / np.linalg.norm(p[:2] - BOWL.center_m[:2]), u)


def test_rim_needs_a_tall_enough_open_top_wide_enough_for_a_finger():
    assert rim_infeasible(BOWL, PARALLEL_OPENING_M) == ""
    low = YawBox(BOWL.center_m, np.array([0.18, 0.18, 0.014]), 0.0)
    assert "too low" in rim_infeasible(low, PARALLEL_OPENING_M)
    narrow = YawBox(BOWL.center_m, np.array([0.04, 0.04, 0.1]), 0.0)
    assert "opening" in rim_infeasible(narrow, PARALLEL_OPENING_M)


def test_perception_offers_a_rim_only_to_fingers_and_only_on_an_open_top():
    fingers = grasp_candidates(BOWL, np.zeros((0, 2, 3)), _emb("parallel"), top_open=True)
    rim = next(g for g in fingers if g.name == "rim")
    assert rim.score > 0 and rim.reason == ""
    assert all(g.score == 0 for g in fingers if g.name != "rim"), "14 cm: too wide across"
    R = np.array(rim.T_world_grasp[:3, :3])
    assert R[:, 2] @ [0, 0, -1] == pytest.approx(1.0), "tool z down"
    assert abs(R[2, 1]) < 1e-9, "fingers close horizontally"
    closed = grasp_candidates(BOWL, np.zeros((0, 2, 3)), _emb("parallel"), top_open=False)
    assert "rim" not in {g.name for g in closed}
    suction = grasp_candidates(BOWL, np.zeros((0, 2, 3)), _emb("vacuum"), top_open=True)
    assert "rim" not in {g.name for g in suction}


def _graph(box: YawBox, top_open: bool) -> SceneGraph:
    grasps = grasp_candidates(box, np.zeros((0, 2, 3)), _emb("parallel"), top_open=top_open)
    node = ObjectNode(
        id="thing",
        label="thing",
        caption="white thing",
        centroid_m=tuple(float(v) for v in box.center_m),
        extents_m=tuple(float(v) for v in box.extents_m),
        yaw_rad=box.yaw_rad,
        point_count=100,
        visible_fraction=1.0,
        last_seen_s=0.0,
        source="observed",
        grasps=grasps,
    )
    robot = RobotSummary(name="ur10e", gripper="parallel", tcp_m=(0.0, -0.3, 0.8), holding=False)
    return SceneGraph(time_s=0.0, nodes=(node,), robot=robot)


def test_a_wide_open_top_is_not_ungraspable_for_fingers_a_wide_closed_one_is():
    assert ungraspable(_graph(BOWL, top_open=True), "thing") is None
    why = ungraspable(_graph(BOWL, top_open=False), "thing")
    assert why is not None and "wider than the gripper opens" in why
    plate = YawBox(BOWL.center_m, np.array([0.18, 0.18, 0.014]), 0.0)
    why = ungraspable(_graph(plate, top_open=True), "thing")
    assert why is not None and "cannot pinch its wall" in why, "too low to pinch: it says so"


def test_targets_resolve_a_rim_from_the_box_when_perception_offers_none():
    box = Box(BOWL.center_m, BOWL.extents_m, BOWL.yaw_rad)
    T = grasp_frame(box, "rim", BASE)
    p, _, finger = rim_pose(BOWL, BASE)
    assert np.allclose(T[:3, 3], p)
    assert np.allclose(T[:3, 2], [0.0, 0.0, -1.0])
    assert abs(T[:3, 1] @ finger) == pytest.approx(1.0), "finger axis radial (either sign)"
    assert GraspChoice(candidate="rim").candidate == "rim", "the schema knows the family"
    grasp = skill_schema()["$defs"]["GraspChoice"]["properties"]  # type: ignore[index]
    assert "rim" in grasp["candidate"]["description"]


@pytest.mark.parametrize("height", [0.004, 0.008, 0.015, 0.02])
def test_flat_grasp_stops_the_pad_tips_just_above_the_support(height: float) -> None:
    dz = flat_offset_m(height)
    assert dz is not None and dz < 0
    depth = min(PARALLEL_GRASP_DEPTH_M, height / 2) + dz  # TCP below the object's top
    tips_above_support = height - depth - PAD_REACH_M
    assert tips_above_support == pytest.approx(PAD_CLEAR_M, abs=1e-4)
    assert tips_above_support < height, "the pads still overlap the object's side"


@pytest.mark.parametrize("height", [0.03, 0.05, 0.2])
def test_objects_as_tall_as_the_pads_keep_the_default_depth(height: float) -> None:
    assert flat_offset_m(height) is None


NOVEL = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "novel"


@pytest.mark.slow
@pytest.mark.parametrize("obj", ["bowl", "phone"])
def test_fingers_lift_a_bowl_by_its_rim_and_a_phone_flat(obj: str) -> None:
    """In MuJoCo: the offline loop lifts each with the ur10e's parallel gripper at the first
    skill (the rim pinch; the flat top grasp)."""
    from mars_skills.eval import novel

    (thing,) = [o for o in novel.discover(NOVEL) if o.name == obj]
    cell = novel.run_cell(
        thing,
        "ur10e",
        "lift",
        "empty",
        seed=0,
        trials=1,
        max_skills=8,
        memory_src=None,
        out_dir=None,
    )
    assert cell["S_R"] == 1.0, cell["trials"]
    assert math.isclose(cell["skills"], 1)


def test_planner_turns_a_top_pick_of_a_flat_object_into_a_waiting_flat_grasp():
    from mars_skills.agents.grasp_search import FLAT_DWELL_TOLERANCE_M, adapt_pick
    from mars_skills.agents.intent import ground
    from mars_skills.agents.templates import pick

    phone = YawBox(np.array([0.0, -0.1, 0.404]), np.array([0.15, 0.072, 0.008]), 0.1)
    graph = _graph(phone, top_open=False)
    skill = pick(ground("lift the thing", graph), graph, "ur10e")
    assert skill.grasp_pose.candidate == "top"
    flat = adapt_pick(skill, graph)
    assert flat.grasp_pose.offset_m[2] == flat_offset_m(0.008)
    grasp_wps = [w for w in flat.controller.inputs.waypoints if w.reference == "grasp"]
    assert grasp_wps[-1].tolerance_m == FLAT_DWELL_TOLERANCE_M, "waits there until it holds"
    assert grasp_wps[-1].offset_m == (0.0, 0.0, 0.0), "no press into the support"
    assert flat.gripper_policy.tau_m < skill.gripper_policy.tau_m
    tall = _graph(BOWL, top_open=False)
    tall_pick = pick(ground("lift the thing", tall), tall, "ur10e")
    assert adapt_pick(tall_pick, tall) == tall_pick, "a tall object keeps the template"


def _top_fingers(box: YawBox, obstacles: np.ndarray) -> np.ndarray:
    """The world axis (3,) the top candidate's fingers close along."""
    top = next(g for g in grasp_candidates(box, obstacles, _emb("parallel")) if g.name == "top")
    return np.array(top.T_world_grasp)[:3, 1]


def test_a_top_grasp_closes_across_the_side_where_the_opened_fingers_have_room():
    """A cube pushed against another block: the fingers, opened to 8.5 cm, would come down on
    the neighbour across one side; they close across the other one, which is as narrow."""
    cube = YawBox(np.array([0.05, -0.12, 0.46]), np.array([0.04, 0.04, 0.04]), 0.0)
    alone = _top_fingers(cube, np.zeros((0, 2, 3)))
    assert abs(alone[0]) == pytest.approx(1.0), "nothing near: across the box's x side"
    beside = np.array([[[0.088, -0.16, 0.44], [0.128, -0.08, 0.48]]])  # 1.8 cm off its +x face
    crowded = _top_fingers(cube, beside)
    assert abs(crowded[1]) == pytest.approx(1.0), "across the free y side instead"
    # an oblong block whose long side the gripper cannot span keeps its short side
    long = YawBox(cube.center_m, np.array([0.04, 0.082, 0.04]), 0.0)
    assert abs(_top_fingers(long, beside)[0]) == pytest.approx(1.0)
