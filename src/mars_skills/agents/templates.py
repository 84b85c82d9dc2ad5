"""Generic skill templates: one per action family, filled in from the scene graph with default
controller parameters. The offline planner starts from these when memory has nothing; the
monitor then explores their inputs and hyperparameters.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mars_skills.agents.intent import Intent
from mars_skills.agents.reference import open_spot
from mars_skills.errors import UnknownNameError
from mars_skills.robots import get_robot
from mars_skills.scene.graph import ObjectNode, SceneGraph
from mars_skills.skill import Provenance, Skill

LIFT_M = 0.15
APPROACH_M = 0.10
PUSH_M = 0.15  # how far a push moves the object
# Where along its travel a template drives a jointed part (share of the joint's range from
# the end it moves away from): far enough to pass any state threshold at mid-travel, short of
# the end stop, which a gripping tool would otherwise press against.
OPEN_SHARE = 0.8
SLIDE_SHARE = 0.75
SWITCH_SHARE = 0.85
PRESS_EXTRA_M = 0.005  # a button is pressed this far past its full stroke
CLOSE_EXTRA_M = 0.01  # a drawer is pushed this far past closed
# A rotation's turn: short of a quarter turn, because an oblong box looks the same after a
# half turn, so the scene graph could not tell a quarter turn left from one right
# (goals.yaw_turn_rad); well past the monitor's minimum turn (goals.ROTATE_MIN_DEG).
TURN_DEG = 75.0
# A square box reads a turn only modulo 90° (goals.yaw_turn_rad): 70° reads as 20° the other
# way, far enough from no turn at all for the monitor to tell them apart, and past CALVIN's 60°.
TURN_SQUARE_DEG = 70.0
SQUARE_SHARE = 0.85  # goals.SQUARE_FOOTPRINT (not imported: goals imports this module)
TOP_DOWN_GRASPS = ("top", "rim")  # the tool comes down over the object; any other: beside it
WALL_CLEAR_M = 0.02  # a side-held place keeps the wrist this far over a container's top
WRIST_RADIUS_M = 0.05  # for an arm the robot catalogue does not know


def _grasp_choice(graph: SceneGraph, node_id: str, prefer: tuple[str, ...]) -> str:
    """The best-ranked feasible candidate of the node, else the first preferred name."""
    node = graph.node(node_id)
    if node is not None:
        ranked = [g for g in node.grasps if g.score > 0]
        for g in ranked:
            if g.name in prefer:
                return str(g.name)
        if ranked:
            return str(ranked[0].name)
    return prefer[0]


def _wp(
    reference: str = "grasp",
    offset: tuple[float, float, float] = (0, 0, 0),
    frame: str = "grasp",
    **kw: Any,
) -> dict[str, Any]:
    return {"reference": reference, "offset_m": list(offset), "frame": frame, **kw}


def build_skill(
    name: str,
    description: str,
    intent: Intent,
    candidate: str,
    waypoints: list[dict[str, Any]],
    gripper: dict[str, Any],
    robot: str,
    termination: dict[str, Any] | None = None,
    preconditions: list[Any] | None = None,
    controller: str = "mpc",
    hyper: dict[str, Any] | None = None,
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    target: str | None = None,
    inputs_extra: dict[str, Any] | None = None,
    pitch_deg: float = 0.0,
    timeout_s: float = 15.0,
) -> Skill:
    """The offline planner's skill document from its parts (one place for the fields every
    template fills the same way); raises pydantic's ValidationError on a bad part."""
    doc = {
        "name": name,
        "description": description,
        "target_object": target or intent.target,
        "target_object_description": "",
        "grasp_pose": {"candidate": candidate, "offset_m": list(offset), "pitch_deg": pitch_deg},
        "controller": {
            "type": controller,
            "inputs": {"waypoints": waypoints, **(inputs_extra or {})},
            "hyperparameters": hyper or {"max_speed_m_s": 0.2, "max_accel_m_s2": 1.0},
        },
        "gripper_policy": gripper,
        "preconditions": preconditions or [],
        "termination": termination or {},
        "timeout_s": timeout_s,
        "provenance": Provenance(
            created_by="offline-planner", instruction=intent.text, embodiment=robot
        ).model_dump(),
    }
    return Skill.model_validate(doc)


def pick(intent: Intent, graph: SceneGraph, robot: str, target: str | None = None) -> Skill:
    t = target or intent.target
    cand = _grasp_choice(graph, t, ("top", "front", "left", "right"))
    return build_skill(
        f"pick_{t}_{cand}",
        f"Approach the {t} ({cand} grasp), grip it, lift it {LIFT_M:g} m.",
        intent,
        cand,
        [
            _wp(offset=(0, 0, -APPROACH_M), tolerance_m=0.004),
            _wp(offset=(0, 0, 0.006), tolerance_m=0.004),
            _wp("previous", (0, 0, LIFT_M), "world"),
        ],
        {"mode": "close_when_near", "reference": "grasp", "tau_m": 0.012},
        robot,
        target=t,
    )


def place(
    intent: Intent, graph: SceneGraph, robot: str, grasp: dict[str, Any] | None = None
) -> Skill:
    """Lower the held object until its bottom is just above the destination's floor (a
    container) or top (a surface), measured from how far it hangs below the TCP now."""
    dest = intent.destination or ""
    node, target = graph.node(intent.target), graph.node(dest)
    into = intent.into
    grasp = grasp or {
        "candidate": _grasp_choice(graph, intent.target, ("top",)),
        "offset_m": [0, 0, 0],
    }
    hang = 0.05
    if node is not None and graph.robot is not None:
        hang = graph.robot.tcp_m[2] - (node.centroid_m[2] - node.extents_m[2] / 2)
    down = 0.04
    if target is not None:
        top = target.centroid_m[2] + target.extents_m[2] / 2
        bottom_goal = (top - target.extents_m[2] + 0.03) if into else (top + 0.01)
        down = bottom_goal + hang - top
        if into and grasp["candidate"] not in TOP_DOWN_GRASPS:
            # held from the side, the tool and the wrist behind it point sideways at the TCP's
            # height: lowered into a container they would meet its wall, so the TCP stays over
            # the top by the wrist's radius and a margin, and the object drops the rest
            down = max(down, _wrist_radius_m(robot) + WALL_CLEAR_M)
    # a side grasp's tool points sideways: carry it round the base, turned as the bearing of
    # the held object from the base turns from here to the destination, so the arm arrives in
    # about the posture it picked in
    yaw = 0.0 if grasp["candidate"] == "top" else _turn_about_base_deg(graph, node, target)
    # on a board a sliding door half covers (a cabinet): its open part, near its front edge,
    # clear of what hangs over its back; else the destination's centre
    spot = open_spot(graph, dest, intent.target, math.radians(yaw))
    dx, dy = (round(v, 4) for v in spot)
    return build_skill(
        f"place_{intent.target}_{'in' if into else 'on'}_{dest}",
        f"Carry the held {intent.target} over the {dest}, lower it, release, retreat.",
        intent,
        grasp["candidate"],
        [
            _wp("object", (dx, dy, max(down, 0.0) + 0.12), "world", object=dest, yaw_deg=yaw),
            _wp("object", (dx, dy, down), "world", object=dest, tolerance_m=0.01, yaw_deg=yaw),
            _wp("previous", (0, 0, 0.12), "world", yaw_deg=yaw),
        ],
        {"mode": "open_when_near", "reference": "place", "tau_m": 0.012},
        robot,
        # no termination rule: "X inside Y" holds while X is still lowered, or released with
        # the tool still in it (an inside grasp), and a rule would end the skill before the
        # tool is out; the motion ends with the retreat and the monitor judges the graph
        offset=tuple(grasp.get("offset_m", (0, 0, 0))),
        pitch_deg=float(grasp.get("pitch_deg", 0.0)),  # carried the way it was picked
    )


def _wrist_radius_m(robot: str) -> float:
    """The radius (m) of the arm's wrist links, from its declaration; `WRIST_RADIUS_M` for an
    arm the catalogue does not know."""
    try:
        spec = get_robot(robot)
    except UnknownNameError:
        return WRIST_RADIUS_M
    return max(spec.link_radii_m[3:])


def _turn_about_base_deg(
    graph: SceneGraph, held: ObjectNode | None, dest: ObjectNode | None
) -> float:
    """How far (deg, counter-clockwise seen from above, in (-180, 180]) the bearing from the
    robot's base turns from the held object to `dest`; 0 when anything is unknown."""
    r = graph.robot
    if r is None or r.base_m is None or held is None or dest is None:
        return 0.0
    b = np.asarray(r.base_m)
    now, there = np.asarray(held.centroid_m) - b, np.asarray(dest.centroid_m) - b
    turn = math.degrees(math.atan2(there[1], there[0]) - math.atan2(now[1], now[0]))
    return round((turn + 180.0) % 360.0 - 180.0, 1)


def _joint(graph: SceneGraph, intent: Intent) -> tuple[float, float, float, float]:
    """(value, low, high, left_sign) of the intent's jointed part as perceived; the part's
    declared range, so distances come from the joint itself."""
    part = graph.node(intent.part or intent.target)
    a = part.articulation if part is not None else None
    if a is None:
        raise ValueError(f"{intent.part or intent.target} has no joint in the scene graph")
    lo, hi = a.range
    return a.value, lo, hi, a.left_sign or 1.0


def articulate(intent: Intent, graph: SceneGraph, robot: str) -> Skill:
    """A drawer or a sliding door: grip its handle and move it along the joint (the
    articulation frame's x is the joint's increasing direction) to `OPEN_SHARE` /
    `SLIDE_SHARE` of its travel; a drawer is closed by pushing its handle with the open tool."""
    slow = {"max_speed_m_s": 0.15, "max_accel_m_s2": 0.5}
    part = intent.part or intent.target
    value, lo, hi, left_sign = _joint(graph, intent)
    if intent.family == "close_drawer":
        push_in = round(lo - value + CLOSE_EXTRA_M, 4)
        return build_skill(
            "close_drawer_push",
            f"Stand off in front of the {intent.target} and push the {part} in along its "
            "joint with the open tool, then back off.",
            intent,
            "front",
            [
                # over the edge of whatever the part sits in, then down in front of the handle
                _wp("grasp", (0.04, 0, 0.12), "articulation", tolerance_m=0.02),
                _wp(offset=(0, 0, -0.04), tolerance_m=0.006),
                _wp(tolerance_m=0.004),
                _wp("previous", (push_in, 0, 0), "articulation", tolerance_m=0.01),
                _wp("previous", (0.06, 0, 0), "articulation", tolerance_m=0.01),
            ],
            {"mode": "always_open"},
            robot,
            hyper={"max_speed_m_s": 0.2, "max_accel_m_s2": 1.0},
            offset=(0.0, 0.0, -0.045),
            termination={"required": [{"subject": part, "predicate": "is_closed"}]},
        )
    if intent.family == "open_drawer":
        dist, state, cand = lo + OPEN_SHARE * (hi - lo) - value, "is_open", "front"
    else:
        left = intent.direction == "left"
        share = SLIDE_SHARE if (left == (left_sign > 0)) else 1.0 - SLIDE_SHARE
        dist, state = lo + share * (hi - lo) - value, ("is_left" if left else "is_right")
        cand = "top"
    return build_skill(
        f"{intent.family}_{intent.direction}".rstrip("_"),
        f"Grip the {intent.target} ({cand} grasp) and move it {abs(dist):.3g} m along its joint.",
        intent,
        cand,
        [
            _wp(offset=(0, 0, -0.08), tolerance_m=0.005),
            _wp(tolerance_m=0.003),
            _wp("previous", (round(dist, 4), 0, 0), "articulation", tolerance_m=0.01),
        ],
        {"mode": "close_when_near", "reference": "grasp", "tau_m": 0.006},
        robot,
        hyper=slow,
        termination={"required": [{"subject": part, "predicate": state}]},
    )


def _light_rule(intent: Intent) -> dict[str, Any] | None:
    if intent.indicator is None:
        return None
    want = "is_on" if intent.direction != "off" else "is_off"
    return {"required": [{"subject": intent.indicator, "predicate": want}]}


def press(intent: Intent, graph: SceneGraph, robot: str) -> Skill:
    """A button: press it from above past its full stroke (its declared range) and let go; a
    switch: grip its lever from above and slide it to `SWITCH_SHARE` of its travel toward the
    end that turns its light on (the high end) or off (the low end)."""
    value, lo, hi, _ = _joint(graph, intent)
    light = intent.indicator or "its light"
    state = intent.direction or "on"
    if intent.family == "press_button":
        wps = [
            _wp(offset=(0, 0, -0.06), tolerance_m=0.004),
            _wp(offset=(0, 0, round(hi - lo + PRESS_EXTRA_M, 4))),
            _wp("previous", (0, 0, 0.08), "world"),
        ]
        return build_skill(
            f"press_button_{state}",
            f"Press the {intent.target} from above so {light} turns {state}.",
            intent,
            "top",
            wps,
            {"mode": "always_closed"},
            robot,
            termination=_light_rule(intent),
        )
    share = SWITCH_SHARE if state == "on" else 1.0 - SWITCH_SHARE
    dist = round(lo + share * (hi - lo) - value, 4)
    return build_skill(
        f"switch_light_{state}",
        f"Grip the {intent.target} from above and slide it {dist:+g} m along its joint so "
        f"{light} turns {state}.",
        intent,
        "top",
        [
            _wp(offset=(0, 0, -0.12), tolerance_m=0.006),
            _wp(tolerance_m=0.004),
            _wp("previous", (dist, 0, 0), "articulation", tolerance_m=0.008),
        ],
        {"mode": "close_when_near", "reference": "grasp", "tau_m": 0.007},
        robot,
        hyper={"max_speed_m_s": 0.1, "max_accel_m_s2": 0.5},
        termination=_light_rule(intent),
    )


PUSH_BEHIND_M = 0.03  # the tool comes down this far behind the object's back face
PUSH_DEPTH_M = 0.02  # and this far below its top: about half a block's height


def push(intent: Intent, graph: SceneGraph, robot: str) -> Skill:
    """Come down behind the target (the side away from where it should go, in the robot's
    left/right), tool pointing down and closed, push it `PUSH_M` the asked way, lift off. A
    tool lowered from above clears the table, where one coming in level beside a low block
    would meet it."""
    node = graph.node(intent.target)
    r = graph.robot
    left = np.asarray(r.left[:2] if r is not None and r.left is not None else (0.0, 1.0))
    way = left * (1.0 if intent.direction == "left" else -1.0)
    half = 0.5 * max(node.extents_m[:2]) if node is not None else 0.03
    bx, by = (float(v) for v in np.round(-way * (half + PUSH_BEHIND_M), 4))
    px, py = (float(v) for v in np.round(way * PUSH_M, 4))
    return build_skill(
        f"push_{intent.target}_{intent.direction}",
        f"Come down behind the {intent.target} and push it {100 * PUSH_M:.0f} cm to the "
        f"{intent.direction}.",
        intent,
        "top",
        [
            _wp("object", (bx, by, 0.06), "world", object=intent.target, tolerance_m=0.005),
            _wp("object", (bx, by, -PUSH_DEPTH_M), "world", object=intent.target),
            _wp("previous", (px, py, 0), "world"),
            _wp("previous", (0, 0, 0.08), "world"),
        ],
        {"mode": "always_closed"},
        robot,
    )


ROTATE_LIFT_M = 0.03  # a turned block is raised this far, clear of the table's friction


def rotate(intent: Intent, graph: SceneGraph, robot: str) -> Skill:
    """Grip the target from the top, raise it a little, turn it `TURN_DEG` about world z (left
    = counter-clockwise seen from above) and set it back down where it was. It stays in the
    gripper: a latched gripper policy cannot open again in the same skill."""
    node = graph.node(intent.target)
    lo, hi = sorted(node.extents_m[:2]) if node is not None else (0.0, 1.0)
    turn = TURN_SQUARE_DEG if lo >= SQUARE_SHARE * hi else TURN_DEG
    yaw = turn if intent.direction != "right" else -turn
    return build_skill(
        f"rotate_{intent.target}_{intent.direction}",
        f"Grip the {intent.target} from the top, lift it {100 * ROTATE_LIFT_M:g} cm, turn it "
        f"{yaw:+g} deg and set it back down where it was, still held.",
        intent,
        "top",
        [
            _wp(offset=(0, 0, -0.1), tolerance_m=0.01),
            _wp(offset=(0, 0, 0.012), tolerance_m=0.006),
            # raised over where its top was, turned there, and set down where it stood
            _wp("object", (0, 0, ROTATE_LIFT_M), "world", tolerance_m=0.008),
            _wp("object", (0, 0, ROTATE_LIFT_M), "world", yaw_deg=yaw, tolerance_m=0.008),
            _wp("object", (0, 0, 0), "world", yaw_deg=yaw, tolerance_m=0.006),
        ],
        {"mode": "close_when_near", "reference": "grasp", "tau_m": 0.008},
        robot,
        # a slow turn: a fast one swings the wrist through a flip that flings the block
        hyper={"max_speed_m_s": 0.3, "max_accel_m_s2": 1.5, "max_angular_speed_rad_s": 0.5},
        offset=(0.0, 0.0, -0.006),  # closes 6 mm below its top: the fingers clear the table
    )


RELEASE_BACK_M = 0.06  # a release backs out this far along the grasp's approach, then rises
RELEASE_UP_M = 0.08


def release(gripping: Skill, robot: str) -> Skill:
    """Let go of what `gripping` (the skill that closed the gripper on it) holds: open where
    the tool is, back out along the approach it came in on, rise. A chain's next task starts
    from the arm free (a drawer handle, a door, a switch, a turned block let go)."""
    doc = gripping.model_dump(mode="json")
    t = gripping.target_object
    doc.update(
        {
            "name": f"release_{t}",
            "description": f"Open the gripper on the {t}, back out along the approach, rise.",
            "gripper_policy": {"mode": "always_open"},
            "preconditions": [],
            "termination": {},
            "timeout_s": 8.0,
        }
    )
    doc["controller"] = {
        **doc["controller"],
        "inputs": {
            **doc["controller"]["inputs"],
            "waypoints": [
                _wp("previous", (0, 0, -RELEASE_BACK_M), "grasp", tolerance_m=0.01),
                _wp("previous", (0, 0, RELEASE_UP_M), "world", tolerance_m=0.01),
            ],
        },
    }
    doc["provenance"] = {**doc["provenance"], "created_by": "offline-planner", "parent": None}
    doc["provenance"]["embodiment"] = robot
    return Skill.model_validate(doc)


def is_release(skill: Skill) -> bool:
    """A skill that only lets go and moves away: open gripper, no waypoint at a grasp or an
    object (`release`'s shape, whoever wrote it)."""
    wps = skill.controller.inputs.waypoints
    return skill.gripper_policy.mode == "always_open" and all(
        w.reference == "previous" for w in wps
    )


def first_skill(
    intent: Intent,
    graph: SceneGraph,
    robot: str,
    holding: str | None,
    grasp: dict[str, Any] | None = None,
) -> Skill:
    """The next template skill for `intent` given what the gripper holds (None: nothing) and
    how it was grasped (`grasp`: the picking skill's grasp_pose)."""
    fam = intent.family
    if fam in ("open_drawer", "close_drawer", "slide_door"):
        return articulate(intent, graph, robot)
    if fam in ("press_button", "switch_light"):
        return press(intent, graph, robot)
    if fam == "push":
        return push(intent, graph, robot)
    if fam == "rotate":
        return rotate(intent, graph, robot)
    if fam in ("place", "stack"):
        if holding == intent.target:
            return place(intent, graph, robot, grasp)
        return pick(intent, graph, robot)
    return pick(intent, graph, robot)
