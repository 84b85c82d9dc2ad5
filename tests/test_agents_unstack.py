"""An unstack ends with the taken-off block set down beside the stack, the gripper free for the
next instruction of a chain. Built on hand-made scene graphs (no simulator)."""

from __future__ import annotations

from mars_skills.agents.goals import goal_reached, step_kind
from mars_skills.agents.intent import ground
from mars_skills.agents.offline import OfflinePlanner
from mars_skills.agents.protocol import HistoryEntry, PlannerContext
from mars_skills.agents.set_down import free_spot
from mars_skills.agents.templates import pick
from mars_skills.scene.graph import ObjectNode, RobotSummary, SceneGraph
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


def _node(oid: str, xyz, ext, caption: str, source: str = "model") -> ObjectNode:
    return ObjectNode(
        id=oid,
        label=caption.split()[-1],
        caption=caption,
        centroid_m=xyz,
        extents_m=ext,
        yaw_rad=0.0,
        point_count=300,
        visible_fraction=1.0,
        last_seen_s=0.0,
        source=source,  # type: ignore[arg-type]
    )


def _graph(held: bool, robot: RobotSummary = ROBOT) -> SceneGraph:
    table = _node("bench", (0.0, 0.0, 0.22), (0.9, 0.4, 0.44), "wooden bench", "map")
    lower = _node("cube_b", (0.05, -0.1, 0.46), (0.04, 0.04, 0.04), "blue block")
    # something in the way on the robot's right of the stack (+x): set it down on its left
    other = _node("cube_c", (0.15, -0.1, 0.46), (0.04, 0.08, 0.04), "pink block")
    z = 0.7 if held else 0.5
    upper = _node("cube_a", (0.05, -0.1, z), (0.04, 0.056, 0.04), "red block")
    rel = [
        Relation(subject="cube_b", predicate="on_top_of", object="bench"),
        Relation(subject="cube_c", predicate="on_top_of", object="bench"),
    ]
    if held:
        rel.append(Relation(subject="robot", predicate="gripping", object="cube_a"))
        robot = robot.model_copy(update={"holding": True, "tcp_m": (0.05, -0.1, 0.72)})
    else:
        rel.append(Relation(subject="cube_a", predicate="on_top_of", object="cube_b"))
    return SceneGraph(
        time_s=0.0, nodes=(upper, lower, other, table), relations=tuple(rel), robot=robot
    )


TEXT = "take the top block off the stack"


def test_the_free_spot_is_beside_the_stack_away_from_other_things():
    graph = _graph(held=True)
    lower = graph.node("cube_b")
    assert lower is not None
    dx, dy = free_spot(graph, "cube_a", lower) or (0.0, 0.0)
    assert dx < -0.05 and dy == 0.0  # the robot's left (-x here), not toward the pink block


def test_an_unstack_sets_the_taken_block_down_and_is_done_only_then():
    first, held = _graph(held=False), _graph(held=True)
    intent = ground(TEXT, first)
    assert intent.family == "unstack" and intent.target == "cube_a"
    planner = OfflinePlanner()
    took = planner.propose(PlannerContext(TEXT, first, None, "ur10e", "parallel"))
    assert isinstance(took, Skill) and step_kind(took) == "pick"
    assert not goal_reached(intent, held, first)  # held up: not yet done
    history = (HistoryEntry(took, "completed", "success", "held in the air", None),)
    down = planner.propose(
        PlannerContext(TEXT, held, None, "ur10e", "parallel", history=history, first_graph=first)
    )
    assert isinstance(down, Skill) and step_kind(down) == "place"
    assert down.controller.inputs.waypoints[0].object == "cube_b"
    placed = SceneGraph(
        time_s=0.0,
        nodes=first.nodes,
        relations=(
            Relation(subject="cube_a", predicate="on_top_of", object="bench"),
            Relation(subject="cube_b", predicate="on_top_of", object="bench"),
        ),
        robot=ROBOT,
    )
    assert goal_reached(intent, placed, first)
    assert not goal_reached(intent, first, first)  # still on the lower block
    assert pick(intent, first, "ur10e").target_object == "cube_a"
