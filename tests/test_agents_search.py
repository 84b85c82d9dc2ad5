"""The offline monitor's skill-space search is seeded: the seed decides the order of the weaker
variants, the stronger ones keep theirs. Built on hand-made scene graphs (no simulator)."""

from __future__ import annotations

import dataclasses

import pytest

from mars_skills.agents.goals import step_kind
from mars_skills.agents.intent import Intent
from mars_skills.agents.offline import OfflineMonitor
from mars_skills.agents.protocol import HistoryEntry, MonitorContext
from mars_skills.agents.templates import pick
from mars_skills.control.report import ExecutionReport, Telemetry
from mars_skills.scene.graph import GraphDiff, GraspCandidate, ObjectNode, SceneGraph
from mars_skills.scene.relation import Relation
from mars_skills.skill import Skill

INSTRUCTION = "lift the block"


def _grasp(name: str, approach: tuple[float, float, float]) -> GraspCandidate:
    return GraspCandidate(
        name=name,  # type: ignore[arg-type]
        position_m=(0.5, 0.0, 0.44),
        quat_wxyz=(1.0, 0.0, 0.0, 0.0),
        approach=approach,
        width_m=0.04,
        clearance_m=0.2,
        reachable=True,
        score=0.8,
    )


def _graph() -> SceneGraph:
    block = ObjectNode(
        id="block",
        label="block",
        caption="a block",
        centroid_m=(0.5, 0.0, 0.42),
        extents_m=(0.04, 0.04, 0.04),
        yaw_rad=0.0,
        point_count=400,
        visible_fraction=1.0,
        last_seen_s=0.0,
        source="observed",
        grasps=(
            _grasp("top", (0.0, 0.0, -1.0)),
            _grasp("front", (0.0, 1.0, 0.0)),
            _grasp("left", (1.0, 0.0, 0.0)),
            _grasp("right", (-1.0, 0.0, 0.0)),
        ),
    )
    table = ObjectNode(
        id="table",
        label="table",
        caption="the table",
        centroid_m=(0.5, 0.0, 0.2),
        extents_m=(1.0, 1.0, 0.4),
        yaw_rad=0.0,
        point_count=4000,
        visible_fraction=1.0,
        last_seen_s=0.0,
        source="map",
    )
    return SceneGraph(
        time_s=0.0,
        nodes=(block, table),
        relations=(Relation(subject="block", predicate="on_top_of", object="table"),),
    )


def _no_contact_report(name: str) -> ExecutionReport:
    """Every waypoint reached, the gripper never closed: the monitor reads "no contact"."""
    tel = Telemetry(
        tcp_start_m=(0.5, 0.0, 0.6),
        tcp_end_m=(0.5, 0.0, 0.6),
        tcp_path_length_m=0.4,
        tcp_min_z_m=0.45,
        tcp_max_speed_m_s=0.2,
        peak_contact_force_n=0.0,
        gripper_events=(),
        gripper_holding_at_end=False,
        waypoints_reached=3,
        waypoints_total=3,
        target_displacement_m=0.0,
        controller_failures=0,
        solve_time_ms_median=1.0,
    )
    return ExecutionReport(
        skill=name, status="completed", duration_s=3.0, wall_time_s=1.0, reason="", telemetry=tel
    )


def _ctx(
    skill: Skill,
    graph: SceneGraph,
    report: ExecutionReport,
    history: tuple[HistoryEntry, ...] = (),
    started_at_home: bool = True,
) -> MonitorContext:
    """The monitor's view of one failed step that changed nothing in the scene."""
    return MonitorContext(
        instruction=INSTRUCTION,
        skill=skill,
        report=report,
        graph_before=graph,
        graph_after=graph,
        diff=GraphDiff(),
        image_before=None,
        image_after=None,
        robot="ur10",
        gripper="vacuum",
        history=history,
        started_at_home=started_at_home,
    )


def search_order(seed: int, steps: int = 10) -> list[str]:
    """The refined skills one monitor proposes, in order, when the same failing pick fails
    again and again (each proposal joins the history as a failure, so the next is new)."""
    graph = _graph()
    skill = pick(Intent("lift", "block", text=INSTRUCTION), graph, "ur10")
    assert step_kind(skill) == "pick"
    monitor = OfflineMonitor(seed=seed)
    history: list[HistoryEntry] = []
    names: list[str] = []
    for _ in range(steps):
        verdict = monitor.evaluate(
            _ctx(skill, graph, _no_contact_report(skill.name), history=tuple(history))
        )
        assert verdict.outcome == "failure" and "no contact" in verdict.feedback
        if verdict.refined is None:
            break
        names.append(verdict.refined.name)
        history.append(
            HistoryEntry(
                skill=verdict.refined,
                status="completed",
                outcome="failure",
                feedback=verdict.feedback,
                refined=None,
            )
        )
    return names


def test_the_same_seed_gives_the_same_search_order():
    first = search_order(seed=3)
    assert len(first) == 9, first  # every variant of a failing top pick
    assert search_order(seed=3) == first


def test_different_seeds_give_different_orders_of_the_weaker_variants():
    orders = {seed: search_order(seed) for seed in range(6)}
    strong = ["grasp_front", "grasp_left", "grasp_right", "depth_+0.005"]
    for order in orders.values():
        # the stronger half keeps its order, whatever the seed
        assert [n.split("__")[1] for n in order[:4]] == strong, order
        assert sorted(order) == sorted(orders[0])  # the same variants, only reordered
    assert len({tuple(o[4:]) for o in orders.values()}) > 1, orders


def _stopped_on_the_way(name: str) -> ExecutionReport:
    """A safety stop before the first waypoint: the approach hit something on its way."""
    base = _no_contact_report(name)
    assert base.telemetry is not None
    tel = dataclasses.replace(base.telemetry, waypoints_reached=0, peak_contact_force_n=240.0)
    return dataclasses.replace(
        base, status="safety_stop", reason="contact force 240 N exceeds 197 N", telemetry=tel
    )


def _verdict_after_stop(started_at_home: bool) -> Skill | None:
    graph = _graph()
    skill = pick(Intent("lift", "block", text=INSTRUCTION), graph, "ur10")
    ctx = _ctx(skill, graph, _stopped_on_the_way(skill.name), started_at_home=started_at_home)
    verdict = OfflineMonitor(seed=0).evaluate(ctx)
    assert verdict.outcome == "failure"
    return verdict.refined


def test_a_skill_stopped_on_its_way_from_elsewhere_is_tried_again_from_home():
    graph = _graph()
    skill = pick(Intent("lift", "block", text=INSTRUCTION), graph, "ur10")
    again = _verdict_after_stop(started_at_home=False)
    assert again is not None and again.name == f"{skill.name}__from_home"
    same = {"provenance", "name"}
    assert again.model_dump(exclude=same) == skill.model_dump(exclude=same)


def test_a_skill_stopped_on_its_way_from_home_is_changed():
    graph = _graph()
    skill = pick(Intent("lift", "block", text=INSTRUCTION), graph, "ur10")
    changed = _verdict_after_stop(started_at_home=True)
    assert changed is not None and not changed.name.endswith("__from_home")
    same = {"provenance", "name"}
    assert changed.model_dump(exclude=same) != skill.model_dump(exclude=same)


def _refused_for_reach(name: str) -> ExecutionReport:
    """The target lies beyond the arm's reach: the executor refuses before moving."""
    from mars_skills.control.safety import SafetyEvent

    reason = "waypoint 0 at [0.26, 1.19, 0.06] is 1.70 m from the shoulder; reach is 0.66 m"
    return ExecutionReport(
        skill=name,
        status="refused",
        duration_s=0.0,
        wall_time_s=0.0,
        reason=reason,
        safety_events=(SafetyEvent("workspace", reason),),
    )


@pytest.mark.parametrize("reset_allowed", [True, False])
def test_a_target_beyond_reach_asks_for_a_reset_where_one_is_allowed(reset_allowed):
    graph = _graph()
    skill = pick(Intent("lift", "block", text=INSTRUCTION), graph, "ur10")
    ctx = dataclasses.replace(
        _ctx(skill, graph, _refused_for_reach(skill.name)), reset_allowed=reset_allowed
    )
    verdict = OfflineMonitor(seed=0).evaluate(ctx)
    assert verdict.outcome == "failure"
    assert verdict.reset is reset_allowed
