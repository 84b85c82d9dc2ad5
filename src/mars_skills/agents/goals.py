"""What success looks like in the perceived scene graph, per action family and per skill step.

Both offline agents use these checks; they read only the perceived graph (never the oracle).
"""

from __future__ import annotations

import numpy as np

from mars_skills.agents.intent import Intent
from mars_skills.scene.graph import SceneGraph
from mars_skills.scene.relation import Relation
from mars_skills.skill import Skill

PUSH_M = 0.1


def _held(graph: SceneGraph, node: str) -> bool:
    return graph.holds(Relation(subject="robot", predicate="gripping", object=node))


def _resting(graph: SceneGraph, node: str) -> bool:
    return any(
        r.subject == node and r.predicate in ("on_top_of", "inside") for r in graph.relations
    )


def step_kind(skill: Skill) -> str:
    """ "pick" (closes on the target), "place" (opens at a place point) or "act" (others)."""
    mode = skill.gripper_policy.mode
    if mode in ("close_when_near", "close_when_far"):
        places = any(
            w.reference == "object" and w.object not in (None, skill.target_object)
            for w in skill.controller.inputs.waypoints
        )
        return "act" if places else "pick"
    if mode in ("open_when_near", "open_when_far"):
        return "place"
    return "act"


def goal_reached(intent: Intent, graph: SceneGraph, first: SceneGraph | None) -> bool:
    """Whether the whole instruction is done, as far as the perceived graph shows."""
    f = intent.family
    state = {
        "open_drawer": ("drawer", "is_open"),
        "close_drawer": ("drawer", "is_closed"),
        "slide_door": ("slider", "is_left" if intent.direction == "left" else "is_right"),
        "press_button": ("led", "is_off" if intent.direction == "off" else "is_on"),
        "switch_light": ("lightbulb", "is_off" if intent.direction == "off" else "is_on"),
    }.get(f)
    if state is not None:
        return graph.holds(Relation(subject=state[0], predicate=state[1]))
    if f == "lift":
        return _held(graph, intent.target) and not _resting(graph, intent.target)
    if f in ("place", "stack"):
        dest = intent.destination or ""
        rel = any(
            r.subject == intent.target
            and r.object == dest
            and r.predicate in ("inside", "on_top_of")
            for r in graph.relations
        )
        return rel and not _held(graph, intent.target)
    if f == "push" and first is not None:
        a, b = first.node(intent.target), graph.node(intent.target)
        if a is None or b is None:
            return False
        dx = b.centroid_m[0] - a.centroid_m[0]
        return (
            (dx < -PUSH_M if intent.direction == "left" else dx > PUSH_M)
            and _resting(graph, intent.target)
            and not _held(graph, intent.target)
        )
    return False


def step_succeeded(
    skill: Skill, before: SceneGraph, after: SceneGraph, intent: Intent | None
) -> tuple[bool, str]:
    """Did this skill do its part? (ok, what the graph shows)."""
    t = skill.target_object
    kind = step_kind(skill)
    rule = skill.termination
    if rule.required or rule.forbidden:
        missing = [r for r in rule.required if not after.holds(r)]
        violated = [r for r in rule.forbidden if after.holds(r)]
        if missing or violated:
            return False, "; ".join(
                [f"missing: {r}" for r in missing] + [f"still: {r}" for r in violated]
            )
        return True, "the termination rule holds in the new scene graph"
    if kind == "pick":
        if not _held(after, t):
            return False, f"the gripper does not hold the {t}"
        if _resting(after, t):
            return False, f"the {t} is held but still rests on something (not lifted)"
        return True, f"the {t} is held in the air"
    if kind == "place":
        if _held(after, t):
            return False, f"the {t} is still in the gripper"
        return (
            _resting(after, t),
            f"the {t} was released" + ("" if _resting(after, t) else " but rests on nothing"),
        )
    if intent is not None and intent.family == "rotate":
        a, b = before.node(t), after.node(t)
        if a is None or b is None:
            return False, f"the {t} is not visible"
        moved = float(np.linalg.norm(np.subtract(b.centroid_m, a.centroid_m)))
        ok = moved <= 0.1 and _resting(after, t) and not _held(after, t)
        return ok, f"the {t} moved {moved:.3f} m and is {'back down' if ok else 'not set down'}"
    if intent is not None:
        ok = goal_reached(intent, after, before)
        return ok, "the instruction's goal holds" if ok else "the goal does not hold yet"
    return True, "motion completed"
