"""What success looks like in the perceived scene graph, per action family and per skill step.

Both offline agents use these checks; they read only the perceived graph (never the oracle).
"""

from __future__ import annotations

import math

import numpy as np

from mars_skills.agents.intent import Intent
from mars_skills.agents.slide_out import is_slide_out, slid_out
from mars_skills.agents.templates import is_release
from mars_skills.scene.graph import ObjectNode, SceneGraph
from mars_skills.scene.relation import Relation
from mars_skills.skill import Skill

PUSH_M = 0.1
# An instruction names a direction, not an angle ("rotate the block to the left"), so a
# rotation counts from this default turn on: well above the yaw noise of a fitted box (a few
# degrees) and below the 45° that a square footprint can show at all (see `yaw_turn_rad`).
ROTATE_MIN_DEG = 30.0
ROTATE_MAX_SHIFT_M = 0.1  # a rotation turns the object in place: its centre moves at most this
ROTATE_MAX_TILT = 0.25  # relative change of the box height that means it tipped over
# A footprint whose shorter side is at least this share of its longer one is treated as
# square: its box looks the same every quarter turn.
SQUARE_FOOTPRINT = 0.85
# A square box's reading (modulo 90°) matches a commanded turn when within this: above the
# yaw noise of a fitted box, below the 20° a commanded 70° turn reads away from no turn.
ROTATE_MATCH_DEG = 12.0


def _held(graph: SceneGraph, node: str) -> bool:
    return graph.holds(Relation(subject="robot", predicate="gripping", object=node))


def _resting(graph: SceneGraph, node: str) -> bool:
    return any(
        r.subject == node and r.predicate in ("on_top_of", "inside") for r in graph.relations
    )


def _wrap(angle_rad: float, period_rad: float) -> float:
    """`angle_rad` folded into [-period/2, period/2)."""
    return (angle_rad + period_rad / 2) % period_rad - period_rad / 2


def yaw_turn_rad(before: ObjectNode, after: ObjectNode) -> tuple[float, float] | None:
    """(turn, period): how far the object turned about world z from `before` to `after` (rad;
    + = counter-clockwise seen from above, i.e. to the left), folded into [-period/2,
    period/2), and the period of its footprint's symmetry (π oblong, π/2 square). None when
    its box tipped (its height changed), so that its yaw compares nothing.

    A node carries only its box: a yaw folded into [-π/4, π/4) with the x and y sides swapped
    to match, so the box repeats every quarter turn. For an oblong footprint the longer side
    tells the two quarter positions apart, which leaves a half-turn symmetry; for a square
    one nothing does. The turn is therefore known only modulo that period, and honest only
    below half of it: a square block turned 60° to the left reads as 30° to the right, an
    oblong one turned a quarter turn reads as either way, and the yaw of a round object (its
    box's orientation is arbitrary) says nothing at all.
    """
    hb, ha = before.extents_m[2], after.extents_m[2]
    if abs(ha - hb) > ROTATE_MAX_TILT * hb:
        return None

    def oblong(n: ObjectNode) -> bool:
        lo, hi = sorted(n.extents_m[:2])
        return lo < SQUARE_FOOTPRINT * hi

    if not (oblong(before) and oblong(after)):
        return _wrap(after.yaw_rad - before.yaw_rad, math.pi / 2), math.pi / 2

    def heading(n: ObjectNode) -> float:  # direction of the longer side, modulo π
        return n.yaw_rad + (math.pi / 2 if n.extents_m[0] < n.extents_m[1] else 0.0)

    return _wrap(heading(after) - heading(before), math.pi), math.pi


def turn_commanded_deg(skill: Skill) -> float:
    """The turn about world z a skill commands its target (deg, + = left): its last
    waypoint's yaw, which every waypoint's orientation is relative to the grasp by."""
    wps = skill.controller.inputs.waypoints
    return float(wps[-1].yaw_deg) if wps else 0.0


def _rotated(
    intent: Intent,
    before: SceneGraph,
    after: SceneGraph,
    min_deg: float = ROTATE_MIN_DEG,
    commanded_deg: float | None = None,
) -> tuple[bool, str]:
    """Whether `intent.target` turned at least `min_deg` in `intent.direction` ("right":
    clockwise seen from above, anything else: counter-clockwise) between the two graphs, in
    place, and was set down (resting on something; still held is fine: one skill's gripper
    cannot let go after closing). (ok, what the graph shows).

    A square footprint shows a turn only modulo 90° (`yaw_turn_rad`): there a reading that
    matches the turn the skills commanded (`commanded_deg`) modulo 90° within
    `ROTATE_MATCH_DEG` also counts, when the commanded turn goes far enough the asked way
    (a commanded 70° to the right reads as 20° to the left)."""
    t = intent.target
    a, b = before.node(t), after.node(t)
    if a is None or b is None:
        return False, f"the {t} is not visible"
    moved = float(np.linalg.norm(np.subtract(b.centroid_m, a.centroid_m)))
    turn = yaw_turn_rad(a, b)
    if turn is None:
        return False, f"the {t} tipped over"
    turn_deg, period_deg = math.degrees(turn[0]), math.degrees(turn[1])
    sign = -1.0 if intent.direction == "right" else 1.0
    seen = f"the {t} turned {turn_deg:+.0f} deg (modulo {period_deg:.0f}) and moved {moved:.3f} m"
    if moved > ROTATE_MAX_SHIFT_M:
        return False, f"{seen}: carried away, not turned in place"
    matched = False
    if commanded_deg is not None and period_deg < 180.0:
        off = math.degrees(_wrap(math.radians(turn_deg - commanded_deg), turn[1]))
        matched = sign * commanded_deg >= min_deg and abs(off) <= ROTATE_MATCH_DEG
        seen += f" (commanded {commanded_deg:+.0f} deg)"
    if sign * turn_deg < min_deg and not matched:
        way = "left" if sign > 0 else "right"
        return False, f"{seen}: not turned {min_deg:g} deg or more to the {way}"
    if not _resting(after, t):
        return False, f"{seen} but is not set down"
    return True, f"{seen} and is set down"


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


def goal_reached(
    intent: Intent,
    graph: SceneGraph,
    first: SceneGraph | None,
    turned_deg: float | None = None,
) -> bool:
    """Whether the whole instruction is done, as far as the perceived graph shows;
    `turned_deg`: what the trial's skills commanded a rotation to turn (see `_rotated`)."""
    f = intent.family
    if f in ("open_drawer", "close_drawer", "slide_door") and intent.part is not None:
        want = {
            "open_drawer": "is_open",
            "close_drawer": "is_closed",
            "slide_door": "is_left" if intent.direction == "left" else "is_right",
        }[f]
        return graph.holds(Relation(subject=intent.part, predicate=want))
    if f in ("press_button", "switch_light"):
        if intent.indicator is None:  # it drives no light: nothing in the graph tells
            return False
        want = "is_off" if intent.direction == "off" else "is_on"
        return graph.holds(Relation(subject=intent.indicator, predicate=want))
    if f == "lift":
        return _held(graph, intent.target) and not _resting(graph, intent.target)
    if f == "unstack":  # taken off and set down on something else, the gripper free
        below = {
            r.object
            for r in (first.relations if first is not None else ())
            if r.subject == intent.target and r.predicate == "on_top_of"
        }
        on = {
            r.object
            for r in graph.relations
            if r.subject == intent.target and r.predicate in ("on_top_of", "inside")
        }
        return not _held(graph, intent.target) and bool(on) and not on & below
    if f in ("place", "stack"):
        dest = intent.destination or ""
        rel = any(
            r.subject == intent.target
            and r.object == dest
            and r.predicate in ("inside", "on_top_of")
            for r in graph.relations
        )
        return rel and not _held(graph, intent.target)
    if f == "rotate" and first is not None:
        return _rotated(intent, first, graph, commanded_deg=turned_deg)[0]
    if f == "push" and first is not None:
        moved = pushed_m(intent, first, graph)
        return (
            moved is not None
            and moved > PUSH_M
            and _resting(graph, intent.target)
            and not _held(graph, intent.target)
        )
    return False


def pushed_m(intent: Intent, before: SceneGraph, after: SceneGraph) -> float | None:
    """How far the target moved in the asked direction (the robot's left or right), m; None
    when it is not seen in both graphs or the graph does not say where the robot stands."""
    a, b = before.node(intent.target), after.node(intent.target)
    robot = after.robot or before.robot
    if a is None or b is None or robot is None or robot.left is None:
        return None
    toward = np.asarray(robot.left) * (1.0 if intent.direction == "left" else -1.0)
    return float(np.subtract(b.centroid_m, a.centroid_m) @ toward)


def step_succeeded(
    skill: Skill, before: SceneGraph, after: SceneGraph, intent: Intent | None
) -> tuple[bool, str]:
    """Did this skill do its part? (ok, what the graph shows)."""
    t = skill.target_object
    kind = step_kind(skill)
    rule = skill.termination
    if is_release(skill):
        if _held(after, t):
            return False, f"the {t} is still in the gripper: it was not let go"
        return True, f"the gripper let go of the {t}"
    if is_slide_out(skill):
        return slid_out(skill, before, after)
    if kind == "place" and _held(after, t):  # whatever the rule says, a place lets go
        return False, f"the {t} is still in the gripper: it was not released"
    if rule.required or rule.forbidden:
        missing = [r for r in rule.required if not after.holds(r)]
        violated = [r for r in rule.forbidden if after.holds(r)]
        if missing or violated:
            return False, "; ".join(
                [f"missing: {r}" for r in missing] + [f"still: {r}" for r in violated]
            )
        return True, "the termination rule holds in the new scene graph"
    if intent is not None and intent.family == "rotate" and t == intent.target and kind != "place":
        # the turn, whether it grips or pushes
        return _rotated(intent, before, after, commanded_deg=turn_commanded_deg(skill))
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
    if intent is not None:
        ok = goal_reached(intent, after, before)
        return ok, "the instruction's goal holds" if ok else "the goal does not hold yet"
    return True, "motion completed"
