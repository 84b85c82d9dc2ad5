"""Setting a taken-off object down beside the stack it came from (the end of an unstack).

An unstack is done when the upper object stands on the support again, clear of the one it was
on, and the gripper is free for the next instruction. Where to put it comes from the perceived
graph only: beside the lower object along the robot's left/right, at the spot of the support
farthest from anything else standing on it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mars_skills.agents.intent import Intent
from mars_skills.agents.templates import build_skill
from mars_skills.scene.graph import ObjectNode, SceneGraph
from mars_skills.skill import Skill

SIDE_SHIFTS_M = (0.1, -0.1, 0.13, -0.13, 0.16, -0.16)  # along the robot's left, from the base
EDGE_MARGIN_M = 0.05  # the spot stays this far inside the support's footprint
BAND_M = 0.15  # things whose box reaches this high above the support stand in the way
DROP_M = 0.008  # the object's bottom is let go this far above the support


def lower_of(graph: SceneGraph, target: str) -> ObjectNode | None:
    """The node `target` stands on (the lower object of its stack), or None."""
    below = next(
        (r.object for r in graph.relations if r.subject == target and r.predicate == "on_top_of"),
        None,
    )
    return graph.node(below) if below is not None else None


def _gap_m(x: float, y: float, n: ObjectNode) -> float:
    """Horizontal distance from (x, y) to the node's box footprint (its yaw ignored: boxes
    here are small)."""
    dx = max(0.0, abs(x - n.centroid_m[0]) - n.extents_m[0] / 2)
    dy = max(0.0, abs(y - n.centroid_m[1]) - n.extents_m[1] / 2)
    return float(np.hypot(dx, dy))


def free_spot(graph: SceneGraph, held: str, lower: ObjectNode) -> tuple[float, float] | None:
    """A world (dx, dy) from `lower`'s centre, along the robot's left or right, to the spot of
    the support under `lower` farthest from everything standing on it (None if the graph does
    not say where the robot is, or nothing is known to stand under `lower`)."""
    support = lower_of(graph, lower.id)  # what the stack stands on
    if support is None or graph.robot is None or graph.robot.left is None:
        return None
    top = support.centroid_m[2] + support.extents_m[2] / 2
    if lower.centroid_m[2] - lower.extents_m[2] / 2 < top - 0.02:  # the support's box is
        top = lower.centroid_m[2] - lower.extents_m[2] / 2  # taller than the board it offers
    left = np.asarray(graph.robot.left[:2], float)
    others = [
        n
        for n in graph.nodes
        if n.id not in (held, support.id)
        and n.centroid_m[2] - n.extents_m[2] / 2 < top + BAND_M
        and n.centroid_m[2] + n.extents_m[2] / 2 > top + 0.005
    ]
    lo = np.asarray(support.centroid_m[:2]) - np.asarray(support.extents_m[:2]) / 2
    hi = np.asarray(support.centroid_m[:2]) + np.asarray(support.extents_m[:2]) / 2
    best: tuple[float, tuple[float, float]] | None = None
    for s in SIDE_SHIFTS_M:
        d = s * left
        x, y = lower.centroid_m[0] + d[0], lower.centroid_m[1] + d[1]
        if np.any(np.array([x, y]) < lo + EDGE_MARGIN_M) or np.any(
            np.array([x, y]) > hi - EDGE_MARGIN_M
        ):
            continue
        room = min((_gap_m(x, y, n) for n in others), default=1.0)
        if best is None or room > best[0] + 1e-3:
            best = (room, (round(float(d[0]), 4), round(float(d[1]), 4)))
    return None if best is None else best[1]


def set_down(
    intent: Intent, graph: SceneGraph, robot: str, grasp: dict[str, Any] | None, lower: ObjectNode
) -> Skill | None:
    """Carry the held target beside `lower`, lower it until its bottom is `DROP_M` above the
    support, let go and rise; None when no free spot is known."""
    t = intent.target
    node = graph.node(t)
    spot = free_spot(graph, t, lower)
    if node is None or graph.robot is None or spot is None:
        return None
    hang = graph.robot.tcp_m[2] - (node.centroid_m[2] - node.extents_m[2] / 2)
    lower_top = lower.centroid_m[2] + lower.extents_m[2] / 2
    floor = lower.centroid_m[2] - lower.extents_m[2] / 2
    down = round(floor + DROP_M + hang - lower_top, 4)
    dx, dy = spot
    grasp = grasp or {"candidate": "top", "offset_m": [0, 0, 0]}

    def wp(offset: tuple[float, float, float]) -> dict[str, Any]:
        return {"reference": "object", "object": lower.id, "frame": "world", "offset_m": offset}

    return build_skill(
        f"set_down_{t}_beside_{lower.id}",
        f"Carry the held {t} beside the {lower.id}, lower it onto the support it stands on, "
        "let go and rise.",
        intent,
        grasp["candidate"],
        [
            wp((dx, dy, max(down, 0.0) + 0.12)),
            {**wp((dx, dy, down)), "tolerance_m": 0.01},
            {"reference": "previous", "frame": "world", "offset_m": [0, 0, 0.12]},
        ],
        {"mode": "open_when_near", "reference": "place", "tau_m": 0.012},
        robot,
        offset=tuple(grasp.get("offset_m", (0, 0, 0))),
        pitch_deg=float(grasp.get("pitch_deg", 0.0)),
        target=t,
    )
