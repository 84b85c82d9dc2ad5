"""Turn a skill's symbolic targets (node, grasp candidate, waypoints) into SE(3) TCP poses.

Grasp frames (the canonical tool frame): z is the approach direction, pointing into the object;
y is the axis a parallel gripper closes along; x = y × z. The sign of y is fixed so offsets in
the grasp frame mean the same on every source of candidates (`canonical_grasp`): for a side
grasp y points up; for a top grasp y points to the robot's left. Candidates are computed from a
node's box, seen from the robot: "top" approaches downward; "front" is the face turned towards
the robot's base, "back" the opposite one; "left"/"right" the faces on the robot's left/right;
"rim" comes down onto an open top's rim facing the robot, fingers closing across the wall.

"facing[±TURN][/STEP]" (`skill.parse_facing`) places a side grasp relative to the robot
instead of the box yaw: the face normal starts at the horizontal direction from the object's
centre to the robot's base, turns TURN degrees around the object toward the robot's left,
then snaps to the nearest box face normal turned in steps of STEP degrees (none when 0). The
point lies on the ellipse inscribed in the box footprint, at the box's mid-height; the approach
is horizontal along the inward normal. A grasp choice's `pitch_deg` then tilts a side grasp's
approach downward about the grasp point, or leans a top grasp's wrist toward its x about the
finger axis (`pitched`, `resolve_waypoints`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.errors import MarsError
from mars_skills.skill import (
    GRASP_SIDES,
    FacingSide,
    GraspChoice,
    OffsetFrame,
    Waypoint,
    parse_facing,
)


class BoxNode(Protocol):
    """What target resolution needs from a scene-graph node: an upright box.

    centroid_m (3,), extents_m (3,) full side lengths along the box axes, yaw_rad about world z.
    """

    @property
    def centroid_m(self) -> np.ndarray: ...
    @property
    def extents_m(self) -> np.ndarray: ...
    @property
    def yaw_rad(self) -> float: ...


class TargetError(MarsError):
    """A skill names something the scene graph does not have (a typed refusal, not a crash)."""


def _frame(z: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    z = z / np.linalg.norm(z)
    y = y_hint - z * float(y_hint @ z)
    if np.linalg.norm(y) < 1e-6:
        y = np.cross(z, [1.0, 0.0, 0.0])
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def canonical_grasp(T_world_grasp: np.ndarray, p_world_base: np.ndarray) -> np.ndarray:
    """The same grasp point and approach with the convention's y axis: for a side grasp y is
    up (fingers close vertically, offsets [.., +y, ..] go up); for a top grasp the sign of y
    is fixed to the robot's left (a half turn about z if needed)."""
    R = T_world_grasp[:3, :3]
    z, y = R[:, 2], R[:, 1]
    if abs(z[2]) < 0.7:  # side grasp: y is world up made orthogonal to the approach
        T = T_world_grasp.copy()
        T[:3, :3] = _frame(z, np.array([0.0, 0.0, 1.0]))
        return T
    else:  # top grasp: y to the robot's left, seen from the base towards the grasp
        forward = T_world_grasp[:3, 3] - np.asarray(p_world_base, float)[:3]
        forward[2] = 0.0
        left = np.cross([0.0, 0.0, 1.0], forward)
        flip = float(y @ left) < 0
    if not flip:
        return T_world_grasp
    T = T_world_grasp.copy()
    T[:3, 0], T[:3, 1] = -R[:, 0], -R[:, 1]
    return T


def _facing_frame(node: BoxNode, facing: FacingSide, p_world_base: np.ndarray) -> np.ndarray:
    """T_world_grasp (4, 4) of a `facing` candidate (see the module docstring)."""
    c = np.asarray(node.centroid_m, float)
    half = np.asarray(node.extents_m, float) / 2.0
    to_robot = np.asarray(p_world_base, float)[:3] - c
    if math.hypot(to_robot[0], to_robot[1]) > 1e-6:
        heading = math.atan2(to_robot[1], to_robot[0])
    else:
        heading = -math.pi / 2
    # toward the robot's left: the robot looks along -to_robot, its left is z x (-to_robot),
    # i.e. clockwise from to_robot seen from above
    heading -= math.radians(facing.turn_deg)
    if facing.step_deg > 0:
        step = math.radians(facing.step_deg)
        heading = node.yaw_rad + step * round((heading - node.yaw_rad) / step)
    n = np.array([math.cos(heading), math.sin(heading), 0.0])
    # distance along n to the ellipse inscribed in the footprint (box half extents hx, hy)
    u = math.cos(heading - node.yaw_rad) / max(float(half[0]), 1e-9)
    v = math.sin(heading - node.yaw_rad) / max(float(half[1]), 1e-9)
    T = np.eye(4)
    T[:3, :3] = _frame(-n, np.array([0.0, 0.0, 1.0]))
    T[:3, 3] = c + n / math.hypot(u, v)
    return canonical_grasp(T, p_world_base)


def _rim_frame(node: BoxNode, p_world_base: np.ndarray) -> np.ndarray:
    """T_world_grasp (4, 4) of a rim pinch when perception offers none (its own candidate,
    `scene/rim.py`, aims at the shoulder): down onto the rim facing the base, `RIM_INSET_M`
    in from the footprint's inscribed ellipse, fingers closing radially."""
    from mars_skills.scene.boxes import YawBox
    from mars_skills.scene.rim import rim_pose

    box = YawBox(
        np.asarray(node.centroid_m, float), np.asarray(node.extents_m, float), node.yaw_rad
    )
    p, approach, finger = rim_pose(box, np.asarray(p_world_base, float)[:3])
    T = np.eye(4)
    T[:3, :3] = _frame(approach, finger)
    T[:3, 3] = p
    return canonical_grasp(T, p_world_base)


def grasp_frame(node: BoxNode, candidate: str, p_world_base: np.ndarray) -> np.ndarray:
    """T_world_grasp (4, 4) of a box-derived candidate; TargetError for an unknown name."""
    try:
        facing = parse_facing(candidate)
    except ValueError as e:
        raise TargetError(str(e)) from None
    if facing is not None:
        return _facing_frame(node, facing, p_world_base)
    if candidate not in GRASP_SIDES:
        raise TargetError(
            f"unknown grasp candidate {candidate!r}; valid: {', '.join(GRASP_SIDES)}, "
            "or facing[+|-TURN][/STEP]"
        )
    c = np.asarray(node.centroid_m, float)
    half = np.asarray(node.extents_m, float) / 2.0
    cy, sy = math.cos(node.yaw_rad), math.sin(node.yaw_rad)
    ax = np.array([cy, sy, 0.0])
    ay = np.array([-sy, cy, 0.0])
    T = np.eye(4)
    if candidate == "top":
        # fingers close across the box's narrower horizontal side
        y_hint = ax if half[0] <= half[1] else ay
        T[:3, :3] = _frame(np.array([0.0, 0.0, -1.0]), y_hint)
        T[:3, 3] = c + [0.0, 0.0, half[2]]
        return canonical_grasp(T, p_world_base)
    if candidate == "rim":
        return _rim_frame(node, p_world_base)
    to_robot = np.asarray(p_world_base, float)[:3] - c
    to_robot[2] = 0.0
    if np.linalg.norm(to_robot) < 1e-6:
        to_robot = np.array([0.0, -1.0, 0.0])
    to_robot /= np.linalg.norm(to_robot)
    # the box face whose outward normal points most towards the robot is the front
    normals = [ax, -ax, ay, -ay]
    extents = [half[0], half[0], half[1], half[1]]
    front = int(np.argmax([n @ to_robot for n in normals]))
    n_front = normals[front]
    left_of_robot = np.cross([0.0, 0.0, 1.0], -n_front)  # robot looks along -n_front
    outward = {"front": n_front, "back": -n_front, "left": left_of_robot, "right": -left_of_robot}
    n = outward[candidate]
    k = int(np.argmax([m @ n for m in normals]))
    T[:3, :3] = _frame(-n, np.array([0.0, 0.0, 1.0]))
    T[:3, 3] = c + n * extents[k]
    return canonical_grasp(T, p_world_base)


@dataclass(frozen=True)
class Frames:
    """What offsets are expressed in, for one skill: grasp, world and articulation axes."""

    R_world_grasp: np.ndarray
    R_world_articulation: np.ndarray | None

    def rotate(self, frame: OffsetFrame, offset_m: Sequence[float]) -> np.ndarray:
        v = np.asarray(offset_m, float)
        if frame == "world":
            return v
        if frame == "grasp":
            return self.R_world_grasp @ v
        if self.R_world_articulation is None:
            raise TargetError("offset frame 'articulation' needs a target with a joint")
        return self.R_world_articulation @ v


def articulation_frame(axis_world: np.ndarray) -> np.ndarray:
    """x along the opening axis, z world-up made orthogonal to x, y = z × x."""
    x = np.asarray(axis_world, float) / np.linalg.norm(axis_world)
    z = np.array([0.0, 0.0, 1.0]) - x * x[2]
    if np.linalg.norm(z) < 1e-6:  # vertical axis (a button): use world y as the second axis
        z = np.array([0.0, 1.0, 0.0]) - x * x[1]
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def pitched(R_world_grasp: np.ndarray, pitch_deg: float) -> np.ndarray:
    """A canonical grasp orientation (3, 3) tilted `pitch_deg`: a side grasp's approach turns
    downward (about its x axis); a top grasp's turns toward its -x about the finger axis y,
    so the wrist leans toward x (toward the robot when the fingers close across the direction
    to it, `canonical_grasp`) and the fingers still close across the same faces. TargetError
    for a nonzero pitch on a grasp that approaches neither from the side (y up) nor from
    above."""
    if pitch_deg == 0.0:
        return R_world_grasp
    if R_world_grasp[2, 2] <= -0.7:
        return R_world_grasp @ Rotation.from_euler("y", -pitch_deg, degrees=True).as_matrix()
    if abs(R_world_grasp[2, 2]) >= 0.7 or R_world_grasp[2, 1] <= 0.0:
        raise TargetError(
            "pitch_deg applies to side grasps (approach horizontal, y up) and top grasps "
            "(approach down)"
        )
    return R_world_grasp @ Rotation.from_euler("x", pitch_deg, degrees=True).as_matrix()


def resolve_waypoints(
    waypoints: Sequence[Waypoint],
    grasp: GraspChoice,
    T_world_grasp: np.ndarray,
    nodes: dict[str, BoxNode],
    p_world_tcp_start: np.ndarray,
    axis_world: np.ndarray | None,
) -> list[np.ndarray]:
    """SE(3) TCP targets (4, 4) for each waypoint, in order.

    The grasp choice's offset moves the grasp point in the grasp frame; its `pitch_deg` then
    tilts the approach about that point (`pitched`), and waypoint offsets in "grasp" use the
    tilted axes.
    Every target keeps that orientation turned by its `yaw_deg` about world z. Raises
    TargetError for a waypoint that names an object the graph does not have, or for a pitch on
    a grasp that approaches neither from the side nor from above.
    """
    # the offset is taken before the pitch (y stays up for a side grasp), so the grasp point
    # is the same one the gripper latch measures from; the pitch only turns the orientation
    p_grasp = T_world_grasp[:3, 3] + T_world_grasp[:3, :3] @ np.asarray(grasp.offset_m, float)
    R_grasp = pitched(T_world_grasp[:3, :3], grasp.pitch_deg)
    frames = Frames(R_grasp, None if axis_world is None else articulation_frame(axis_world))
    out: list[np.ndarray] = []
    previous = np.asarray(p_world_tcp_start, float)
    for i, wp in enumerate(waypoints):
        if wp.reference == "grasp":
            base = p_grasp
        elif wp.reference == "object":
            name = wp.object
            if name is None:
                base = p_grasp
            elif name not in nodes:
                raise TargetError(
                    f"waypoint {i}: no object {name!r} in the scene graph; "
                    f"known: {', '.join(sorted(nodes))}"
                )
            else:
                n = nodes[name]
                base = np.asarray(n.centroid_m, float) + [0.0, 0.0, float(n.extents_m[2]) / 2]
        else:
            base = previous
        p = base + frames.rotate(wp.frame, wp.offset_m)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("z", wp.yaw_deg, degrees=True).as_matrix() @ R_grasp
        T[:3, 3] = p
        out.append(T)
        previous = p
    return out
