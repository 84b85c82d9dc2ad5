"""Which object an instruction means when its words fit several, or name it by what it is
doing: "the grasped block", "the block you are holding", "the block" next to "into the
drawer", "in the sliding cabinet" (the board behind a sliding door).

Geometry of the perceived graph only — what the gripper holds, distances between boxes, which
fixture a sliding part covers — never object names: the offline planner's grounding
(`intent.py`) asks these once the words leave a choice.
"""

from __future__ import annotations

import numpy as np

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


def open_stretch(graph: SceneGraph, surface: str) -> tuple[float, float]:
    """A world (dx, dy) from the `surface` node's centre to the middle of its longest stretch
    that no sliding part covers now (the open side of a cabinet whose door covers half):
    (0, 0) when nothing covers it."""
    node = graph.node(surface)
    if node is None:
        return 0.0, 0.0
    slo, shi = _footprint(node)
    for door in graph.nodes:
        a = door.articulation
        if a is None or a.kind != "side_slide" or door.centroid_m[2] < node.centroid_m[2]:
            continue
        dlo, dhi = _footprint(door)
        if np.any(np.minimum(shi, dhi) - np.maximum(slo, dlo) <= 0):
            continue
        k = int(np.argmax(np.abs(a.axis_world[:2])))  # the axis it slides along
        pieces = [(slo[k], min(shi[k], dlo[k])), (max(slo[k], dhi[k]), shi[k])]
        start, end = max(pieces, key=lambda p: p[1] - p[0])
        if end <= start:
            return 0.0, 0.0
        shift = np.zeros(2)
        shift[k] = (start + end) / 2 - _xy(node)[k]
        return float(shift[0]), float(shift[1])
    return 0.0, 0.0
