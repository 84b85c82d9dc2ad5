"""The arm's own points: which world points lie on the robot, from its joint angles.

The arm is modelled as in `mars_skills.robots.build`: a base cylinder, one capsule per link
between consecutive DH frame origins with the link's radius, a sphere around each joint
housing (all grown by `margin_m`), and the gripper: a vacuum tool as a flat-ended cylinder
from the flange to the pad face (TCP), a parallel gripper as its palm plus two fingers at the
current opening (grown by 5 mm only, so an object held at the TCP keeps its points). A real
arm's self-filter does the same with its URDF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mars_skills.robots import GRIPPER_OPENING_MAX_M, RobotSpec
from mars_skills.robots.dh import dh_transform

TOOL_MARGIN_M = 0.005
VACUUM_RADIUS_M = 0.035  # mount disc; the stem and the cup are thinner
PALM_M = 0.10  # flange to palm bottom of the parallel gripper
PALM_RADIUS_M = 0.055
FINGER_RADIUS_M = 0.015
FINGER_OFFSET_M = 0.011  # finger centre beyond its inner face
FINGER_BELOW_TCP_M = 0.02


@dataclass(frozen=True)
class _Capsule:
    a: np.ndarray
    b: np.ndarray
    radius_m: float
    flat: bool = False  # flat ends (a cylinder) instead of round ones


def arm_capsules(
    robot: RobotSpec,
    T_world_base: np.ndarray,
    q_rad: np.ndarray,
    opening_m: float,
    margin_m: float,
) -> list[_Capsule]:
    """The arm's shapes in the world, radii already grown by their margins."""
    T = T_world_base @ robot.T_base_dh
    base, up = T_world_base[:3, 3], T_world_base[:3, 2]
    top = base + up * robot.base_height_m
    out = [_Capsule(base, top, robot.base_radius_m + margin_m, flat=True)]
    start = top
    for i, row in enumerate(robot.dh):
        T = T @ dh_transform(row, float(q_rad[i]))
        end = T[:3, 3]
        r = robot.link_radii_m[i] + margin_m
        out += [
            _Capsule(start, end, r),
            _Capsule(end, end, robot.link_radii_m[i] * math.sqrt(2) + margin_m),
        ]
        start = end
    flange, z, y = T[:3, 3], T[:3, 2], T[:3, 1]
    tcp = flange + z * robot.tcp_offset_m
    if robot.gripper == "vacuum":
        out.append(_Capsule(flange, tcp, VACUUM_RADIUS_M + TOOL_MARGIN_M, flat=True))
        return out
    palm = flange + z * PALM_M
    out.append(_Capsule(flange, palm, PALM_RADIUS_M + TOOL_MARGIN_M, flat=True))
    half = min(max(opening_m, 0.0), GRIPPER_OPENING_MAX_M) / 2 + FINGER_OFFSET_M
    for side in (1.0, -1.0):
        a = palm + side * half * y
        b = tcp + z * FINGER_BELOW_TCP_M + side * half * y
        out.append(_Capsule(a, b, FINGER_RADIUS_M + TOOL_MARGIN_M, flat=True))
    return out


def robot_points(
    p_world_m: np.ndarray,
    robot: RobotSpec,
    T_world_base: np.ndarray,
    q_rad: np.ndarray,
    opening_m: float = GRIPPER_OPENING_MAX_M,
    margin_m: float = 0.02,
) -> np.ndarray:
    """(N,) bool: points (N, 3) on the arm at joint angles `q_rad` (6,) and gripper opening
    `opening_m` (m), within `margin_m` of its links (see the module docstring)."""
    out = np.zeros(len(p_world_m), dtype=bool)
    caps = arm_capsules(robot, T_world_base, q_rad, opening_m, margin_m)
    ends = np.array([e for c in caps for e in (c.a, c.b)])
    reach = max(c.radius_m for c in caps)
    lo_all, hi_all = ends.min(axis=0) - reach, ends.max(axis=0) + reach
    x, y, z = p_world_m[:, 0], p_world_m[:, 1], p_world_m[:, 2]
    cand = np.flatnonzero(
        (x >= lo_all[0])
        & (x <= hi_all[0])
        & (y >= lo_all[1])
        & (y <= hi_all[1])
        & (z >= lo_all[2])
        & (z <= hi_all[2])
    )
    xc, yc, zc = x[cand], y[cand], z[cand]  # contiguous: fast comparisons
    for c in caps:
        lo, hi = np.minimum(c.a, c.b) - c.radius_m, np.maximum(c.a, c.b) + c.radius_m
        inside = (
            (xc >= lo[0])
            & (xc <= hi[0])
            & (yc >= lo[1])
            & (yc <= hi[1])
            & (zc >= lo[2])
            & (zc <= hi[2])
        )
        near = cand[inside]
        if len(near) == 0:
            continue
        p = np.take(p_world_m, near, axis=0)  # p_world_m[near], faster
        ab = c.b - c.a
        t = (p - c.a) @ ab / max(float(ab @ ab), 1e-12)
        on = np.ones(len(p), dtype=bool) if not c.flat or ab @ ab < 1e-12 else ((t >= 0) & (t <= 1))
        e = p - (c.a + np.clip(t, 0.0, 1.0)[:, None] * ab)
        e *= e
        d = np.sqrt(e[:, 0] + e[:, 1] + e[:, 2])  # np.linalg.norm(axis=1)'s numbers, cheaper
        out[near[on & (d <= c.radius_m)]] = True
    return out
