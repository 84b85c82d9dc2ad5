"""The rim-pinch grasp candidate of an open-topped object, for a parallel gripper.

An open top (a bowl, mug, glass) too wide to take across its body can still be pinched across
its wall: the tool comes down onto the rim at the point facing the robot's shoulder, one
finger passes inside the wall and one outside, and they close across the wall (tool y
radial, from the object's centre toward the shoulder). The rim point lies on the ellipse
inscribed in the box footprint, `RIM_INSET_M` in from its edge (the middle of a thin wall),
at the box's top.

It is feasible when the wall fits between the open fingers with the inner finger still inside
the opening (the footprint's narrow side is wider than the inner finger's reach past the wall)
and the object is tall enough for the pads to grip the wall without reaching the support.
Ranked like the other candidates (scene/grasps.py), scaled by `RIM_SCORE_SHARE`: a pinch holds
the object off its centre of mass, a weaker hold than a grasp across its body.
"""

from __future__ import annotations

import math

import numpy as np

from mars_skills.scene.boxes import YawBox
from mars_skills.scene.graph import GraspCandidate

RIM_INSET_M = 0.005
"""ASSUMPTION: the grasp point's distance in from the footprint's edge: half a thin wall (a
ceramic bowl's or mug's 4-8 mm, a glass's 2-4 mm). The fingers open 85 mm around it, so a
wall a few millimetres thicker or thinner only shifts which finger touches first."""
RIM_WALL_MAX_M = 0.02
"""A wall thicker than this is no rim (a closed box's top seen as open would be)."""
RIM_MIN_HEIGHT_M = 0.03
"""An object lower than this leaves the pads nothing to pinch above its support."""
RIM_SCORE_SHARE = 0.8


def _toward(box: YawBox, p_world_shoulder_m: np.ndarray) -> tuple[np.ndarray, float]:
    """Horizontal unit direction (3,) from the box centre toward the shoulder, and the
    distance (m) along it from the centre to the ellipse inscribed in the footprint."""
    d = np.asarray(p_world_shoulder_m, float)[:2] - box.center_m[:2]
    n = math.hypot(float(d[0]), float(d[1]))
    u = np.array([0.0, -1.0, 0.0]) if n < 1e-9 else np.array([d[0] / n, d[1] / n, 0.0])
    rel = math.atan2(float(u[1]), float(u[0])) - box.yaw_rad
    a = math.cos(rel) / max(float(box.extents_m[0]) / 2, 1e-9)
    b = math.sin(rel) / max(float(box.extents_m[1]) / 2, 1e-9)
    return u, 1.0 / math.hypot(a, b)


def rim_pose(
    box: YawBox, p_world_shoulder_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(contact point (3,), approach (3,), finger axis (3,)) of the rim pinch: on the rim
    facing the shoulder, approach straight down, fingers closing radially."""
    u, r = _toward(box, p_world_shoulder_m)
    p = np.array(
        [
            box.center_m[0] + u[0] * (r - RIM_INSET_M),
            box.center_m[1] + u[1] * (r - RIM_INSET_M),
            box.top_m,
        ]
    )
    return p, np.array([0.0, 0.0, -1.0]), u


def rim_infeasible(box: YawBox, opening_m: float) -> str:
    """Why this gripper (fingers opening `opening_m`) cannot pinch the box's rim; "" if it
    can."""
    inner_reach = opening_m / 2 - RIM_INSET_M  # the inner finger's travel past the wall
    narrow = float(min(box.extents_m[0], box.extents_m[1]))
    if opening_m < 2 * RIM_WALL_MAX_M:
        return f"cannot pinch its wall: a {100 * RIM_WALL_MAX_M:.0f} cm wall does not fit"
    if narrow < inner_reach + 2 * RIM_INSET_M:
        return f"cannot pinch its wall: the {100 * narrow:.1f} cm opening is too small"
    if float(box.extents_m[2]) < RIM_MIN_HEIGHT_M:
        return f"cannot pinch its wall: {100 * float(box.extents_m[2]):.1f} cm is too low"
    return ""


def rim_candidate(
    box: YawBox,
    p_world_shoulder_m: np.ndarray,
    reach_m: float,
    opening_m: float,
    clearance_m: float,
    quat_wxyz: tuple[float, float, float, float],
) -> GraspCandidate:
    """The ranked rim candidate; `clearance_m` of its approach corridor and its TCP
    orientation `quat_wxyz` are computed by the caller (scene/grasps.py, as for every
    candidate)."""
    p, approach, _ = rim_pose(box, p_world_shoulder_m)
    pre = p - 0.10 * approach
    dist = max(
        float(np.linalg.norm(p - p_world_shoulder_m)),
        float(np.linalg.norm(pre - p_world_shoulder_m)),
    )
    reachable = dist <= reach_m
    reason = rim_infeasible(box, opening_m)
    if not reason and not reachable:
        reason = f"{dist:.2f} m from the shoulder, reach {reach_m:.2f} m"
    score = 0.0
    if not reason:
        margin = min(max((reach_m - dist) / (0.3 * reach_m), 0.0), 1.0)
        clear = min(max(clearance_m / 0.05, 0.0), 1.0)
        score = RIM_SCORE_SHARE * (0.5 * margin + 0.5 * clear)
    return GraspCandidate(
        name="rim",
        position_m=(float(p[0]), float(p[1]), float(p[2])),
        quat_wxyz=quat_wxyz,
        approach=(0.0, 0.0, -1.0),
        width_m=RIM_INSET_M * 2,
        clearance_m=clearance_m,
        reachable=reachable,
        score=round(score, 4),
        reason=reason,
    )
