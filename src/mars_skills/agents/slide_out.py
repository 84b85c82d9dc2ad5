"""Taking an object from under a roof: slide it out toward the robot first, then pick it.

An object standing on the board a sliding door runs over (a cabinet's shelf) can have a roof
or a back wall so near above that the wrist cannot come down over it: its top grasp's free
corridor is short. The offline planner then grips it from above near the end that faces the
robot, coming in low from that side, slides it toward the robot along the board, and picks it
from above where it is clear. Which board a door covers, which way the robot stands and how
free a grasp is all come from the perceived scene graph (`reference.covered_surface`, the
robot summary, the grasp candidates).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.agents.intent import Intent
from mars_skills.agents.reference import covered_surface
from mars_skills.agents.templates import build_skill
from mars_skills.scene.graph import SceneGraph
from mars_skills.skill import Skill

# A top grasp with less free corridor than this (m) has something hanging over it; blocks
# standing free on a desk read about 6 cm (scene/grasps.py caps the corridor at 20 cm).
ROOFED_CLEARANCE_M = 0.04
SLIDE_M = 0.07  # how far the object is slid toward the robot
END_MARGIN_M = 0.004  # the grip point stays this far inside the object's end facing the robot
COME_IN_M = 0.06  # the tool comes down this far short of the grip point, then moves in level
SLIDE_MIN_M = 0.03  # a horizontal pull of at least this is a slide-out (not a lift)


def roofed(graph: SceneGraph, target: str) -> bool:
    """Whether `target` stands on the board a sliding part covers and its top grasp has a
    short free corridor (something hangs over it): it must be slid out before a top pick."""
    node = graph.node(target)
    if node is None or graph.robot is None or graph.robot.base_m is None:
        return False
    top = node.grasp("top")
    if top is None or top.clearance_m >= ROOFED_CLEARANCE_M:
        return False
    boards = {
        b
        for n in graph.nodes
        if n.articulation is not None and n.articulation.kind == "side_slide"
        if (b := covered_surface(graph, n.id)) is not None
    }
    return any(
        r.subject == target and r.predicate == "on_top_of" and r.object in boards
        for r in graph.relations
    )


def slide_out(intent: Intent, graph: SceneGraph, robot: str) -> Skill:
    """Grip the target from above near its end facing the robot (along the tool's x, across
    which the fingers do not close), coming in low from that side so the wrist stays clear of
    the roof, and pull it `SLIDE_M` toward the robot. It stays in the gripper, resting on the
    board: the next pick opens first."""
    t = intent.target
    node = graph.node(t)
    robot_summary = graph.robot
    top = node.grasp("top") if node is not None else None
    if node is None or top is None or robot_summary is None or robot_summary.base_m is None:
        raise ValueError(f"{t} has no top grasp or the graph does not say where the robot is")
    to_base = np.subtract(robot_summary.base_m[:2], node.centroid_m[:2])
    u = to_base / max(float(np.linalg.norm(to_base)), 1e-9)
    R = Rotation.from_quat(top.quat_wxyz, scalar_first=True).as_matrix()
    # the executor's convention for a top grasp (control/targets.canonical_grasp): tool y
    # points to the robot's left seen from the base, so x may be the perceived one reversed
    forward = np.subtract(top.position_m[:2], robot_summary.base_m[:2])
    left = np.array([-forward[1], forward[0]])
    x_tool = R[:2, 0] * (-1.0 if float(R[:2, 1] @ left) < 0 else 1.0)
    # half the object's length along the tool's x: how far its end is from the centre
    R_box = node.R_world_box
    half = 0.5 * sum(abs(float(R_box[:2, i] @ x_tool)) * node.extents_m[i] for i in range(2))
    along = float(x_tool @ u)
    shift = float(np.sign(along)) * max(0.0, half - END_MARGIN_M) if abs(along) > 0.7 else 0.0
    bx, by = (round(float(v), 4) for v in COME_IN_M * u)
    sx, sy = (round(float(v), 4) for v in SLIDE_M * u)
    return build_skill(
        f"slide_out_{t}",
        f"Grip the {t} from above at its end facing the robot, coming in low from that side, "
        f"and slide it {100 * SLIDE_M:.0f} cm toward the robot, out from under what hangs "
        "over it.",
        intent,
        "top",
        [
            {"reference": "grasp", "frame": "world", "offset_m": [bx, by, 0.1]},
            {
                "reference": "grasp",
                "frame": "world",
                "offset_m": [bx, by, 0.0],
                "tolerance_m": 0.006,
            },
            {"reference": "grasp", "offset_m": [0, 0, 0], "tolerance_m": 0.006},
            {"reference": "grasp", "offset_m": [0, 0, 0.012], "tolerance_m": 0.006},
            {
                "reference": "previous",
                "frame": "world",
                "offset_m": [sx, sy, 0.004],
                "tolerance_m": 0.008,
            },
        ],
        {"mode": "close_when_near", "reference": "grasp", "tau_m": 0.008},
        robot,
        hyper={"max_speed_m_s": 0.3, "max_accel_m_s2": 1.5},
        offset=(round(shift, 4), 0.0, -0.006),
        target=t,
        timeout_s=12.0,
    )


def is_slide_out(skill: Skill) -> bool:
    """A skill that closes on its target and ends pulling it level (`slide_out`'s shape,
    whoever wrote it): it leaves the target on its support, not lifted."""
    wps = skill.controller.inputs.waypoints
    if skill.gripper_policy.mode not in ("close_when_near", "close_when_far") or not wps:
        return False
    last = wps[-1]
    return (
        last.reference == "previous"
        and last.frame == "world"
        and float(np.hypot(last.offset_m[0], last.offset_m[1])) >= SLIDE_MIN_M
        and abs(last.offset_m[2]) < 0.02
    )


def slid_out(skill: Skill, before: SceneGraph, after: SceneGraph) -> tuple[bool, str]:
    """Whether a slide-out left its target upright and clear for a top pick (ok, what the
    graph shows)."""
    t = skill.target_object
    a, b = before.node(t), after.node(t)
    if a is None or b is None:
        return False, f"the {t} is not visible"
    moved = float(np.linalg.norm(np.subtract(b.centroid_m, a.centroid_m)))
    if abs(b.extents_m[2] - a.extents_m[2]) > 0.25 * a.extents_m[2]:
        return False, f"the {t} tipped over"
    if roofed(after, t):
        return False, f"the {t} moved {moved:.3f} m but is still under what hangs over it"
    return True, f"the {t} slid {moved:.3f} m, clear for a top grasp"
