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
from mars_skills.scene.graph import ObjectNode, SceneGraph
from mars_skills.scene.grasps import FINGER_MARGIN_M, FINGER_PAD_M, PARALLEL_OPENING_M
from mars_skills.skill import Skill

# A top grasp with less free corridor than this (m) has something hanging over it; blocks
# standing free on a desk read about 6 cm (scene/grasps.py caps the corridor at 20 cm).
ROOFED_CLEARANCE_M = 0.04
SLIDE_M = 0.07  # how far the object is slid toward the robot
END_MARGIN_M = 0.004  # the grip point stays this far inside the object's end facing the robot
COME_IN_M = 0.06  # the tool comes down this far short of the grip point, then moves in level
# The wrist leans this far back toward the robot at the grip point (a top grasp's pitch,
# control/targets.pitched): held upright there, the wrist of an arm whose tool comes down at
# the object's end reaches over the object and into an overhang's edge.
SLIDE_PITCH_DEG = 20.0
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
    """Grip the target from above near its end facing the robot, the fingers closing across
    the direction to it (the tool turned a quarter turn when the top grasp's fingers close
    along it, the other side fits between them and they come down clear of other objects
    there), the wrist leaning `SLIDE_PITCH_DEG` toward the tool's x (back toward the robot
    when the fingers close across) and coming in low from the robot's side, so it stays clear
    of what hangs over the object, and pull it `SLIDE_M` toward the robot. It stays in the
    gripper, resting on the board: the next pick opens first."""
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
    # points to the robot's left seen from the base, so x and y may be the perceived ones
    # reversed; a pitch leans the wrist toward the tool's x
    forward = np.subtract(top.position_m[:2], robot_summary.base_m[:2])
    left = np.array([-forward[1], forward[0]])
    flip = -1.0 if float(R[:2, 1] @ left) < 0 else 1.0
    x_tool, y_tool = flip * R[:2, 0], flip * R[:2, 1]
    R_box = node.R_world_box

    def length_m(v: np.ndarray) -> float:  # the object's length along the horizontal unit v
        return sum(abs(float(R_box[:2, i] @ v)) * node.extents_m[i] for i in range(2))

    # z down: x turned +90° about z is -y, turned -90° is y
    yaw_deg = 0.0
    fits = length_m(x_tool) <= PARALLEL_OPENING_M - FINGER_MARGIN_M
    if abs(float(x_tool @ u)) <= 0.7 and fits and _fingers_clear(graph, t, x_tool, u):
        yaw_deg = -90.0 if float(y_tool @ u) > 0 else 90.0
    x_turned = y_tool if yaw_deg < 0 else -y_tool if yaw_deg > 0 else x_tool
    along = float(x_turned @ u)
    shift = max(0.0, length_m(x_turned) / 2 - END_MARGIN_M) if abs(along) > 0.7 else 0.0
    shift_world = float(np.sign(along)) * shift * x_turned
    # the grasp offset is taken in the executor's grasp frame, before the turn
    offset = (
        round(float(shift_world @ x_tool), 4),
        round(float(shift_world @ y_tool), 4),
        -0.006,
    )
    bx, by = (round(float(v), 4) for v in COME_IN_M * u)
    sx, sy = (round(float(v), 4) for v in SLIDE_M * u)
    return build_skill(
        f"slide_out_{t}",
        f"Grip the {t} from above at its end facing the robot, the wrist leaning back toward "
        f"the robot and coming in low from that side, and slide it {100 * SLIDE_M:.0f} cm "
        "toward the robot, out from under what hangs over it.",
        intent,
        "top",
        [
            {"reference": "grasp", "frame": "world", "offset_m": [bx, by, 0.1], "yaw_deg": yaw_deg},
            {
                "reference": "grasp",
                "frame": "world",
                "offset_m": [bx, by, 0.0],
                "tolerance_m": 0.006,
                "yaw_deg": yaw_deg,
            },
            {"reference": "grasp", "offset_m": [0, 0, 0], "tolerance_m": 0.006, "yaw_deg": yaw_deg},
            {
                "reference": "grasp",
                "frame": "world",
                "offset_m": [0, 0, -0.012],
                "tolerance_m": 0.006,
                "yaw_deg": yaw_deg,
            },
            {
                "reference": "previous",
                "frame": "world",
                "offset_m": [sx, sy, 0.004],
                "tolerance_m": 0.008,
                "yaw_deg": yaw_deg,
            },
        ],
        {"mode": "close_when_near", "reference": "grasp", "tau_m": 0.008},
        robot,
        hyper={"max_speed_m_s": 0.3, "max_accel_m_s2": 1.5},
        offset=offset,
        target=t,
        pitch_deg=SLIDE_PITCH_DEG,
        timeout_s=12.0,
    )


def _fingers_clear(graph: SceneGraph, target: str, finger: np.ndarray, u: np.ndarray) -> bool:
    """Whether fingers opened fully along the horizontal unit `finger` (2,) beside `target`,
    at its centre and where they come in (`COME_IN_M` toward the robot, along `u`), stay out
    of every other node's box that does not hold the target (a door beside it)."""
    node = graph.node(target)
    if node is None:
        return False
    reach = PARALLEL_OPENING_M / 2 + FINGER_PAD_M
    c = np.asarray(node.centroid_m, float)
    points = [
        c + np.array([*(side * reach * finger + come * u), dz])
        for side in (-1.0, 1.0)
        for come in (0.0, COME_IN_M)
        for dz in (0.0, node.extents_m[2] / 2)
    ]
    return not any(
        other.id != target and not _inside(other, c) and any(_inside(other, p) for p in points)
        for other in graph.nodes
    )


def _inside(node: ObjectNode, p_m: np.ndarray) -> bool:
    """Whether the world point `p_m` (3,) lies in `node`'s box."""
    local = node.R_world_box.T @ (p_m - np.asarray(node.centroid_m, float))
    return bool(np.all(np.abs(local) <= np.asarray(node.extents_m, float) / 2))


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
