"""Which object an instruction means when its words fit several, or name it by what it is
doing: "the grasped block", "the block you are holding", "the block" next to "into the
drawer", "in the sliding cabinet" (the board behind a sliding door).

Geometry of the perceived graph only — what the gripper holds, distances between boxes, which
fixture a sliding part covers — never object names: the offline planner's grounding
(`intent.py`) asks these once the words leave a choice. The place template asks where on
such a board a held object goes in (`open_spot`).
"""

from __future__ import annotations

import numpy as np

from mars_skills.robots.grippers import FINGER_PAD_HALF_SIZE_M, GRIPPER_OPENING_MAX_M
from mars_skills.scene.graph import ObjectNode, SceneGraph

# words that make a noun phrase mean the object in the gripper ("the grasped block")
HELD_WORDS = frozenset(
    {
        "grasped",
        "held",
        "holding",
        "gripped",
        "grabbed",
        "carrying",
        "carried",
        "grasping",
        "gripping",
        "picked",
        "lifted",
        "raised",
    }
)
# nouns for the gripper itself: "the block in your hand" names the held block, not a hand
HAND_WORDS = frozenset({"hand", "gripper", "grip", "finger", "claw", "grasp", "fist"})
CLEAR_TOP_M = 0.1  # a top grasp with this much free approach: nothing hangs low above it
# How far (m) a held object's footprint stays inside the edge of a board it is let go on, on
# the side facing the robot (a board has no wall there: the arm's tracking error, a margin)
BOARD_MARGIN_M = 0.01


def held_object(graph: SceneGraph) -> str | None:
    """The node the gripper holds now, or None."""
    return next(
        (r.object for r in graph.relations if r.subject == "robot" and r.predicate == "gripping"),
        None,
    )


def _xy(node: ObjectNode) -> np.ndarray:
    return np.asarray(node.centroid_m[:2], dtype=float)


def nearest(graph: SceneGraph, candidates: list[str], to: str) -> str:
    """Of `candidates` (non-empty), the one whose centre is nearest the node `to`'s (the
    first when `to` is not seen)."""
    there = graph.node(to)
    if there is None:
        return candidates[0]
    p = np.asarray(there.centroid_m, dtype=float)

    def dist(oid: str) -> float:
        n = graph.node(oid)
        return float(np.linalg.norm(np.asarray(n.centroid_m) - p)) if n else float("inf")

    return min(candidates, key=dist)


def _top_clear(node: ObjectNode) -> bool:
    top = next((g for g in node.grasps if g.name == "top"), None)
    return top is not None and top.score > 0 and top.clearance_m >= CLEAR_TOP_M


def stack_base(graph: SceneGraph, candidates: list[str], held: str | None) -> str | None:
    """What to stack the held object on when the words leave a choice: of `candidates` other
    than `held`, one with a clear top (nothing hangs low above it: not under a shelf or
    roof) and nothing on it, nearest the gripper."""
    on_top = {r.object for r in graph.relations if r.predicate == "on_top_of"}
    options = [c for c in candidates if c != held and c not in on_top and graph.node(c)]
    if not options:
        return None
    tcp = np.asarray(graph.robot.tcp_m if graph.robot else (0.0, 0.0, 0.0), dtype=float)

    def key(oid: str) -> tuple[bool, float]:
        n = graph.node(oid)
        assert n is not None
        return (not _top_clear(n), float(np.linalg.norm(np.asarray(n.centroid_m) - tcp)))

    return min(options, key=key)


def covered_surface(graph: SceneGraph, part: str) -> str | None:
    """The board a sliding part (a cabinet's door) slides in front of or over: of the fixed
    nodes (no joint, not carried by one, not free) whose top lies below the part's centre and
    whose footprint its travel overlaps, the smallest. None if there is none. "Put it in the
    sliding cabinet" means onto that board."""
    door = graph.node(part)
    if door is None or door.articulation is None:
        return None
    a = door.articulation
    axis = np.asarray(a.axis_world[:2], dtype=float)
    lo, hi = _footprint(door)
    if float(np.linalg.norm(axis)) > 0:  # the whole travel, both ways from here
        travel = abs(a.range[1] - a.range[0]) * np.abs(axis) / np.linalg.norm(axis)
        lo, hi = lo - travel, hi + travel
    best: tuple[float, str] | None = None
    for n in graph.nodes:
        if n.source != "map" or n.articulation is not None or n.part_of is not None:
            continue
        if n.id == part or n.centroid_m[2] + n.extents_m[2] / 2 > door.centroid_m[2]:
            continue
        nlo, nhi = _footprint(n)
        overlap = np.minimum(hi, nhi) - np.maximum(lo, nlo)
        if np.all(overlap > 0):
            area = float(np.prod(nhi - nlo))
            if best is None or area < best[0]:
                best = (area, n.id)
    return None if best is None else best[1]


def _footprint(node: ObjectNode) -> tuple[np.ndarray, np.ndarray]:
    """World-aligned (x, y) bounds of the node's box."""
    c, s = abs(np.cos(node.yaw_rad)), abs(np.sin(node.yaw_rad))
    ex, ey = node.extents_m[0] / 2, node.extents_m[1] / 2
    half = np.array([c * ex + s * ey, s * ex + c * ey])
    return _xy(node) - half, _xy(node) + half


def _covering_door(graph: SceneGraph, node: ObjectNode) -> tuple[ObjectNode, int] | None:
    """The first sliding part (side_slide, its centre above the node's) whose footprint
    overlaps the node's, with the world axis (0: x, 1: y) it slides along; None if none."""
    slo, shi = _footprint(node)
    for door in graph.nodes:
        a = door.articulation
        if a is None or a.kind != "side_slide" or door.centroid_m[2] < node.centroid_m[2]:
            continue
        dlo, dhi = _footprint(door)
        if np.any(np.minimum(shi, dhi) - np.maximum(slo, dlo) <= 0):
            continue
        return door, int(np.argmax(np.abs(a.axis_world[:2])))
    return None


def covered_now(graph: SceneGraph, surface: str, offset_xy_m: tuple[float, float]) -> bool:
    """Whether the point `offset_xy_m` (world, m, from the `surface` node's centre) lies under
    a sliding part that covers part of that board now (a cabinet door's closed side)."""
    node = graph.node(surface)
    covering = _covering_door(graph, node) if node is not None else None
    if node is None or covering is None:
        return False
    lo, hi = _footprint(covering[0])
    p = _xy(node) + np.asarray(offset_xy_m, dtype=float)
    return bool(np.all(p > lo) and np.all(p < hi))


def open_spot(
    graph: SceneGraph, surface: str, held: str, turn_rad: float = 0.0
) -> tuple[float, float]:
    """A world (dx, dy) (m) from the `surface` node's centre to where the `held` node (turned
    by `turn_rad` about world z from how it is perceived now) is let go on it, when a sliding
    part covers part of that board (a cabinet whose door covers one side); (0, 0) when
    nothing covers it.

    Along the slide: in the longest part the door leaves open, clear of the door, the
    board's ends and what already stands on the board (`_free_spot`).
    Across it: the board's side facing the robot, the held object's footprint
    `BOARD_MARGIN_M` inside that edge: whatever carries the door (a roof, a rail) hangs over
    the back, and the tool above the held object comes down in front of it."""
    node, obj = graph.node(surface), graph.node(held)
    covering = _covering_door(graph, node) if node is not None else None
    if node is None or obj is None or covering is None:
        return 0.0, 0.0
    door, k = covering
    olo, ohi = _footprint(obj.model_copy(update={"yaw_rad": obj.yaw_rad + turn_rad}))
    half = (ohi - olo) / 2  # the held object's half extents on the world axes
    slo, shi = _footprint(node)
    dlo, dhi = _footprint(door)
    pieces = [(slo[k], min(shi[k], dlo[k])), (max(slo[k], dhi[k]), shi[k])]
    start, end = max(pieces, key=lambda p: p[1] - p[0])
    if end <= start:
        return 0.0, 0.0
    standing = [
        _footprint(n)
        for r in graph.relations
        if r.predicate == "on_top_of" and r.object == surface and r.subject != held
        if (n := graph.node(r.subject)) is not None
    ]
    shift = np.zeros(2)
    shift[k] = _free_spot(start, end, float(half[k]), _tool_half_m(graph), standing, k)
    shift[k] -= _xy(node)[k]
    robot = graph.robot
    if robot is not None and robot.base_m is not None:
        j = 1 - k  # the axis across the slide
        toward = float(np.sign(robot.base_m[j] - node.centroid_m[j]))
        shift[j] = toward * max((shi[j] - slo[j]) / 2 - half[j] - BOARD_MARGIN_M, 0.0)
    return float(shift[0]), float(shift[1])


SPOT_STEP_M = 0.002  # the spacing of the places along a stretch that `_free_spot` weighs


def _free_spot(
    start_m: float,
    end_m: float,
    half_m: float,
    tool_half_m: float,
    standing: list[tuple[np.ndarray, np.ndarray]],
    k: int,
) -> float:
    """Where along world axis `k` (m) an object `half_m` wide each side goes in the stretch
    `start_m` … `end_m`: the tool (reaching `tool_half_m` out, at least the object) kept
    `BOARD_MARGIN_M` from its ends (the door, a wall), and as far from the footprints
    `standing` ((lo, hi) world bounds each) as the open tool needs, else as far as there is;
    of equally good places the one nearest the middle. The middle when the tool does not fit."""
    reach = max(half_m, tool_half_m) + BOARD_MARGIN_M
    lo, hi = start_m + reach, end_m - reach
    if hi <= lo:
        return (start_m + end_m) / 2
    x = np.linspace(lo, hi, 2 * int((hi - lo) / (2 * SPOT_STEP_M)) + 3)  # the middle too
    room = np.full(len(x), reach - half_m)  # beside the object: what the open tool needs
    for blo, bhi in standing:
        gap = np.maximum(blo[k] - (x + half_m), (x - half_m) - bhi[k])  # < 0: they overlap
        room = np.minimum(room, gap)
    best = x[room >= room.max() - 1e-9]
    return float(best[np.argmin(np.abs(best - (lo + hi) / 2))])


def _tool_half_m(graph: SceneGraph) -> float:
    """How far (m) the open tool reaches out from the TCP across its fingers: the fingers
    opened fully, pads included; 0 for a suction cup (narrower than what it holds)."""
    if graph.robot is None or graph.robot.gripper == "vacuum":
        return 0.0
    return GRIPPER_OPENING_MAX_M / 2 + 2 * FINGER_PAD_HALF_SIZE_M[1]
