"""Grasp families for shapes the pick template was not written for, chosen from what is
perceived and from the gripper's own geometry.

- A flat object under parallel fingers (a phone, a coaster): the template's top grasp puts
  the pad centre `PARALLEL_GRASP_DEPTH_M` (or half the object's height) below the top, so on
  an object lower than the pads are long their tips meet the support before the fingers
  close. The flat grasp (`adapt_pick`) instead stops the pad tips `PAD_CLEAR_M` above the
  support (the pads reach `FINGER_PAD_HALF_SIZE_M[2]` past the TCP), closes only there and
  waits there until the fingers hold, so the pads pinch the object's last few millimetres.
- An open top too wide to take across its body (a bowl): perception offers a "rim"
  candidate (`scene/rim.py`), which the template takes like any other; its place
  (`adapt_place`) puts the object's centre, held off the TCP, over the destination.

A place the arm cannot get to (a tall held object puts the TCP high over a far container):
`place_variants` moves the release point toward the robot's base as far as the held object's
footprint still lies inside the destination's (`PLACE_MARGIN_M` from its edges), and brings
the approach above it down to `PLACE_CLEAR_M` over the destination's top, both chosen from
the perceived boxes after the place was reported blocked. A place stopped by a collision on
its way down from the approach (`DESCENT_HIT`: something hangs over the release point, a
roof over a shelf's back) gets only the nearer release point; an object held from the side
(the tool and wrist beside it, at its height) is let go over the destination's top instead.

`adapt_pick` and `adapt_place` are the planner's steps (its first skill for such a shape);
`family_variants` and `place_variants` add the monitor's variants after a failure.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mars_skills.agents.reference import open_spot
from mars_skills.control.tool_frame import PARALLEL_GRASP_DEPTH_M
from mars_skills.robots.grippers import FINGER_PAD_HALF_SIZE_M
from mars_skills.scene.graph import ObjectNode, SceneGraph
from mars_skills.skill import Skill

PAD_REACH_M = FINGER_PAD_HALF_SIZE_M[2]
"""How far (m) the finger pads reach past the TCP along the approach (their centre is at it)."""
PAD_CLEAR_M = 0.002
"""Gap (m) kept between the pad tips and the support at the grasp point: within the arm's
tracking error, the pads brush the support at worst."""
FLAT_CLOSE_TAU_M = 0.004
"""A flat grasp closes only this close to its grasp point (m): earlier, the pads would still
be above the object's top while they close."""
PLACE_MARGIN_M = 0.02
"""How far (m) the held object's footprint stays inside the destination's box edges when the
release point moves (a container's wall, plus the arm's tracking error)."""
PLACE_CLEAR_M = 0.02
"""How high (m) the held object's bottom passes over the destination's top on a lowered
approach."""
PLACE_MOVE_MIN_M = 0.005
"""A place variant moves a waypoint at least this far (m) from the failed skill's: less is
perception's noise between attempts, the same place again."""
PLACE_APPROACH_M = 0.05
"""A raised release's approach stays at least this far (m) above it: the object comes down
onto the release point, not across it."""
DESCENT_HIT = "on the way down to the release point"
"""What the monitor's diagnosis says of a place stopped by a collision after its approach
above the destination (`place_variants` moves the release point then)."""
FLAT_DWELL_TOLERANCE_M = 1e-5
"""The flat grasp waits at its grasp point: a second grasp waypoint there, whose tolerance the
arm does not meet, so it ends only as a guarded move once the fingers hold (the world reports
holding after 0.3 s closed on something), and the lift starts then; lifting as soon as the
fingers start closing lets a thin object slip out. The template's 6 mm past the grasp point
would press the pad tips into the support."""


def flat_offset_m(height_m: float, clear_m: float = PAD_CLEAR_M) -> float | None:
    """The top grasp's offset along the approach (m, negative = shallower than the default
    grasp depth) that stops the pad tips `clear_m` above the support of an object `height_m`
    tall; None when the default depth leaves them above it (an object at least as tall as
    the pads reach, up to the close distance's slack)."""
    default = min(PARALLEL_GRASP_DEPTH_M, max(height_m, 0.0) / 2)
    tips_above_support = height_m - default - PAD_REACH_M
    if tips_above_support >= -0.006:  # the template's guarded move reaches and closes
        return None
    return round(height_m - PAD_REACH_M - clear_m - default, 4)


def _node(graph: SceneGraph, skill: Skill) -> ObjectNode | None:
    return graph.node(skill.target_object)


def _fingers(graph: SceneGraph) -> bool:
    return graph.robot is not None and graph.robot.gripper != "vacuum"


def _flat(skill: Skill, offset_z_m: float, label: str | None = None) -> Skill:
    """The pick `skill` as a flat top grasp at `offset_z_m` along the approach."""
    doc: dict[str, Any] = skill.model_dump(mode="json")
    off = doc["grasp_pose"]["offset_m"]
    doc["grasp_pose"] = {**doc["grasp_pose"], "offset_m": [off[0], off[1], offset_z_m]}
    wps = [dict(w) for w in doc["controller"]["inputs"]["waypoints"]]
    grasp_wps = [i for i, w in enumerate(wps) if w.get("reference") == "grasp"]
    dwells = [i for i in grasp_wps if wps[i].get("tolerance_m") == FLAT_DWELL_TOLERANCE_M]
    if len(grasp_wps) >= 2 and not dwells:  # once: a flat variant of a flat grasp keeps one
        k = grasp_wps[-1]
        wps[k]["offset_m"] = [0.0, 0.0, 0.0]
        wps.insert(k + 1, {**wps[k], "tolerance_m": FLAT_DWELL_TOLERANCE_M})
    doc["controller"] = {
        **doc["controller"],
        "inputs": {**doc["controller"]["inputs"], "waypoints": wps},
    }
    doc["gripper_policy"] = {**doc["gripper_policy"], "tau_m": FLAT_CLOSE_TAU_M}
    if label is not None:
        doc["name"] = f"{skill.name.split('__')[0]}__{label}"
    return Skill.model_validate(doc)


def adapt_pick(skill: Skill, graph: SceneGraph) -> Skill:
    """The planner's pick template fitted to the perceived shape and the gripper: a top grasp
    of an object lower than the finger pads reach becomes a flat grasp (module docstring);
    anything else is returned unchanged."""
    node = _node(graph, skill)
    if node is None or not _fingers(graph) or skill.grasp_pose.candidate != "top":
        return skill
    if skill.gripper_policy.mode != "close_when_near":
        return skill
    dz = flat_offset_m(float(node.extents_m[2]))
    return skill if dz is None else _flat(skill, dz)


def family_variants(skill: Skill, graph: SceneGraph, why: str) -> list[Skill]:
    """The monitor's variants of the families above for a failed pick, strongest first: a
    flat grasp with its pads a little higher or lower over the support (slipped: they
    pinched too little of the edge or scraped the support)."""
    node = _node(graph, skill)
    if node is None or not _fingers(graph) or skill.grasp_pose.candidate != "top":
        return []
    if skill.gripper_policy.mode != "close_when_near":
        return []
    height = float(node.extents_m[2])
    if flat_offset_m(height) is None:
        return []
    out = []
    for clear in (PAD_CLEAR_M + 0.002, PAD_CLEAR_M - 0.0015, PAD_CLEAR_M + 0.004):
        dz = flat_offset_m(height, clear)
        if dz is not None:
            out.append(_flat(skill, dz, f"flat_clear{1000 * clear:.1f}mm"))
    return out


def _release_shift(
    graph: SceneGraph, held: ObjectNode, dest: ObjectNode, start: tuple[float, float]
) -> tuple[float, float]:
    """World (dx, dy) (m) from the destination's centre to a point moved from `start` (the
    same, from the centre) toward the robot's base, as far as the held object's footprint
    stays `PLACE_MARGIN_M` inside the destination's; `start` itself when it is that far
    already."""
    robot = graph.robot
    if robot is None or robot.base_m is None:
        return start
    to = np.subtract(robot.base_m[:2], np.add(dest.centroid_m[:2], start))
    n = float(np.hypot(*to))
    if n < 1e-6:
        return start
    u_world = to / n
    R = dest.R_world_box[:2, :2]
    u, at = R.T @ u_world, R.T @ np.asarray(start)  # in the destination's box axes
    turn = held.yaw_rad - dest.yaw_rad
    c, s = abs(math.cos(turn)), abs(math.sin(turn))
    hx, hy = held.extents_m[0] / 2, held.extents_m[1] / 2
    proj = np.array([c * hx + s * hy, s * hx + c * hy])  # held half extents on dest axes
    limit = np.maximum(np.asarray(dest.extents_m[:2]) / 2 - proj - PLACE_MARGIN_M, 0.0)
    room = [
        float((math.copysign(limit[k], u[k]) - at[k]) / u[k]) for k in (0, 1) if abs(u[k]) > 1e-6
    ]
    reach = max(min(room, default=0.0), 0.0)
    d = np.asarray(start) + u_world * reach
    return round(float(d[0]), 4), round(float(d[1]), 4)


def place_variants(skill: Skill, graph: SceneGraph, why: str) -> list[Skill]:
    """The monitor's variants of a place that never got to its point (module docstring), for
    an object held from above (a top or rim grasp): released nearer the base with a lower
    approach, only nearer, only lower; after a collision on the way down to the release point
    (`DESCENT_HIT`) only nearer, where the tool clears what hangs over the destination's
    back. Each sets its waypoints from the perceived boxes (not from the failed skill's),
    starting where the template lets go (`reference.open_spot`), so a failed variant
    proposes the same skills again and the search moves on. An object held from the side
    gets, after `DESCENT_HIT` only, its release raised over the destination's top
    (`_over_top`)."""
    descent = DESCENT_HIT in why
    if ("blocked" not in why and not descent) or graph.robot is None:
        return []
    doc: dict[str, Any] = skill.model_dump(mode="json")
    wps = [dict(w) for w in doc["controller"]["inputs"]["waypoints"]]
    at = [i for i, w in enumerate(wps) if w.get("reference") == "object"]
    if len(at) < 2:
        return []
    held, dest = graph.node(skill.target_object), graph.node(wps[at[-1]].get("object") or "")
    if held is None or dest is None:
        return []
    hang = graph.robot.tcp_m[2] - (held.centroid_m[2] - held.extents_m[2] / 2)
    if skill.grasp_pose.candidate not in ("top", "rim"):
        # a side-held object is carried turned about the base (templates.place), with the
        # tool and wrist beside it at its own height: lowered into a container they meet its
        # wall, so after a collision on the way down it is let go over the destination's top
        raised = _over_top(skill, doc, wps, at, hang, graph) if descent else None
        return [raised] if raised is not None else []
    above = wps[at[0]]["offset_m"][2]
    release = wps[at[-1]]["offset_m"]
    low = max(hang + PLACE_CLEAR_M, release[2] + 0.01)  # object-frame z: over the top
    start = open_spot(graph, dest.id, held.id)
    shift = _release_shift(graph, held, dest, start)
    tries = [("nearer_lower", shift, low), ("nearer", shift, above), ("lower", start, low)]
    if descent:  # it got over the destination: only where it comes down was wrong
        tries = [("nearer", shift, above)]
    out = []
    for label, (dx, dy), z in tries:
        new = [dict(w) for w in wps]
        new[at[0]]["offset_m"] = [dx, dy, round(z, 4)]
        new[at[-1]]["offset_m"] = [dx, dy, release[2]]
        for i in range(at[-1] + 1, len(new)):  # retreat back up to the approach's height
            if new[i].get("reference") == "previous":
                new[i]["offset_m"] = [0.0, 0.0, round(max(z - release[2], 0.03), 4)]
                break
        d = {
            **doc,
            "controller": {
                **doc["controller"],
                "inputs": {**doc["controller"]["inputs"], "waypoints": new},
            },
            "name": f"{skill.name.split('__')[0]}__{label}",
        }
        moved_m = max(
            abs(a - b)
            for i in at
            for a, b in zip(new[i]["offset_m"], wps[i]["offset_m"], strict=True)
        )
        if moved_m >= PLACE_MOVE_MIN_M:
            # the offsets are the centre's: held off the TCP, shift them so
            out.append(adapt_place(Skill.model_validate(d), graph))
    return out


def _over_top(
    skill: Skill,
    doc: dict[str, Any],
    wps: list[dict[str, Any]],
    at: list[int],
    hang_m: float,
    graph: SceneGraph,
) -> Skill | None:
    """The place `skill` (its `doc` and waypoints `wps`; `at` those at the destination) with
    its release point raised until the held object's bottom is `PLACE_CLEAR_M` over the
    destination's top (`hang_m`: how far the object hangs below the TCP), the approach above
    it at least `PLACE_APPROACH_M` higher; x and y as they were. None when the release is that
    high already."""
    new = [dict(w) for w in wps]
    z = round(hang_m + PLACE_CLEAR_M, 4)  # object-frame z of the release: over the top
    over, release = new[at[0]]["offset_m"], new[at[-1]]["offset_m"]
    new[at[0]]["offset_m"] = [over[0], over[1], round(max(over[2], z + PLACE_APPROACH_M), 4)]
    if z - release[2] < PLACE_MOVE_MIN_M:
        return None
    new[at[-1]]["offset_m"] = [release[0], release[1], z]
    d = {
        **doc,
        "controller": {
            **doc["controller"],
            "inputs": {**doc["controller"]["inputs"], "waypoints": new},
        },
        "name": f"{skill.name.split('__')[0]}__over_top",
    }
    return adapt_place(Skill.model_validate(d), graph)


def adapt_place(skill: Skill, graph: SceneGraph) -> Skill:
    """The planner's place template for an object held by its rim: the template puts the TCP
    over the destination's centre, but a rim pinch holds the object's centre off the TCP
    (by about its radius), so the place points are shifted by that offset, turned as the
    waypoint turns the tool about world z. Any other grasp is returned unchanged."""
    held, robot = graph.node(skill.target_object), graph.robot
    if skill.grasp_pose.candidate != "rim" or held is None or robot is None:
        return skill
    r = np.subtract(held.centroid_m[:2], robot.tcp_m[:2])
    doc: dict[str, Any] = skill.model_dump(mode="json")
    wps = [dict(w) for w in doc["controller"]["inputs"]["waypoints"]]
    for w in wps:
        if w.get("reference") != "object" or w.get("frame", "grasp") != "world":
            continue
        a = math.radians(w.get("yaw_deg", 0.0))
        rx = math.cos(a) * r[0] - math.sin(a) * r[1]
        ry = math.sin(a) * r[0] + math.cos(a) * r[1]
        off = w["offset_m"]
        w["offset_m"] = [round(off[0] - rx, 4), round(off[1] - ry, 4), off[2]]
    doc["controller"] = {
        **doc["controller"],
        "inputs": {**doc["controller"]["inputs"], "waypoints": wps},
    }
    return Skill.model_validate(doc)
