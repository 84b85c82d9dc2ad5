"""Grasp candidates per object — top, front, left, right; rim — ranked for the current embodiment.

"left"/"right"/"front" are the box faces facing the robot's left (base +y), right and the robot
itself (base -x); "top" comes down along -z, its fingers closing across the footprint's shorter
side, or across the other one where the opened fingers would come down on a neighbour
(`top_finger_axis`). A candidate is the TCP pose at contact: tool z
along the approach direction, fingers closing along tool y. It is feasible when the gripper
can take it (parallel: the width across the fingers is at most the opening minus 5 mm; vacuum:
a face at least 3 cm wide and, for "top", a closed top), reachable when the grasp and its
10 cm pre-grasp are within the arm's reach of the shoulder, and its clearance is the free
distance from the approach path (2 … 15 cm out) to every other object's parts.

score = 0 when infeasible or unreachable, else 0.5·reach margin + 0.5·clearance, where reach
margin = clip((reach - distance) / (0.3 reach), 0, 1) and clearance = clip(clearance / 5 cm,
0, 1). An open top also gets a "rim" candidate for fingers (scene/rim.py). Candidates come
best first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mars_skills.robots import RobotSpec
from mars_skills.robots.grippers import FINGER_PAD_HALF_SIZE_M
from mars_skills.scene.boxes import YawBox, aabb_distance_m
from mars_skills.scene.flat_spots import FlatSpots
from mars_skills.scene.graph import GraspCandidate, GraspName
from mars_skills.scene.rim import rim_candidate, rim_pose

PREGRASP_M = 0.10
CORRIDOR_M = np.linspace(0.02, 0.15, 6)
CLEARANCE_CAP_M = 0.2
CLEARANCE_GOOD_M = 0.05
FURNITURE_M = 0.35  # objects wider than this get no grasp candidates
FINGER_MARGIN_M = 0.005
VACUUM_MIN_FACE_M = 0.03
PARALLEL_OPENING_M = 0.085
FINGER_PAD_M = 2 * FINGER_PAD_HALF_SIZE_M[1]  # a finger pad's thickness across the grasp
# A top grasp closes across the other side of a footprint when its opened fingers have less
# free room than this beside the shorter one (a pad sweeps down next to the object)
FINGER_ROOM_M = 0.01
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Embodiment:
    """What ranking needs of the arm: gripper kind, reach (m) from the shoulder (3,) world,
    and the robot's forward (base +x) and left (base +y) directions in the world (3,)."""

    name: str
    gripper: str
    reach_m: float
    p_world_shoulder_m: np.ndarray
    forward_world: np.ndarray
    left_world: np.ndarray

    @classmethod
    def of(cls, robot: RobotSpec, T_world_base: np.ndarray) -> Embodiment:
        shoulder = T_world_base @ np.array([0.0, 0.0, robot.base_height_m + robot.dh[0].d_m, 1])
        return cls(
            name=robot.name,
            gripper=robot.gripper,
            reach_m=robot.reach_m,
            p_world_shoulder_m=shoulder[:3],
            forward_world=T_world_base[:3, 0].copy(),
            left_world=T_world_base[:3, 1].copy(),
        )


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z), w ≥ 0, of a rotation matrix (3, 3)."""
    return _quat(np.asarray(R, dtype=float).tolist())


def _quat(R: list[list[float]]) -> tuple[float, float, float, float]:
    """`quat_from_matrix` of a rotation as nested lists (plain floats: 3×3 is too small for
    numpy's per-call cost; the same IEEE operations, so the same result)."""
    tr = R[0][0] + R[1][1] + R[2][2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (R[2][1] - R[1][2]) / s, (R[0][2] - R[2][0]) / s, (R[1][0] - R[0][1]) / s)
    elif R[0][0] > R[1][1] and R[0][0] > R[2][2]:
        s = 2.0 * math.sqrt(1.0 + R[0][0] - R[1][1] - R[2][2])
        q = ((R[2][1] - R[1][2]) / s, 0.25 * s, (R[0][1] + R[1][0]) / s, (R[0][2] + R[2][0]) / s)
    elif R[1][1] > R[2][2]:
        s = 2.0 * math.sqrt(1.0 + R[1][1] - R[0][0] - R[2][2])
        q = ((R[0][2] - R[2][0]) / s, (R[0][1] + R[1][0]) / s, 0.25 * s, (R[1][2] + R[2][1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + R[2][2] - R[0][0] - R[1][1])
        q = ((R[1][0] - R[0][1]) / s, (R[0][2] + R[2][0]) / s, (R[1][2] + R[2][1]) / s, 0.25 * s)
    sign = -1.0 if q[0] < 0 else 1.0
    return (float(sign * q[0]), float(sign * q[1]), float(sign * q[2]), float(sign * q[3]))


def _unit(x: float) -> float:
    """x clipped to [0, 1] (as `np.clip`, without its per-call cost)."""
    return min(max(x, 0.0), 1.0)


def _norm(v: np.ndarray) -> float:
    """Euclidean length of a vector (3,), as `np.linalg.norm` computes it."""
    return math.sqrt(float(v @ v))


def _frame(approach: np.ndarray, finger: np.ndarray) -> tuple[float, float, float, float]:
    """The TCP orientation: z along `approach`, y along `finger` made orthogonal to it (3,)
    each. In plain floats, the operations numpy would do on these 3-vectors in its order."""
    a, f = approach.tolist(), finger.tolist()
    n = math.sqrt(_dot(a, a))
    z = [a[0] / n, a[1] / n, a[2] / n]
    fz = _dot(f, z)
    y = [f[0] - fz * z[0], f[1] - fz * z[1], f[2] - fz * z[2]]
    m = math.sqrt(_dot(y, y))
    y = [y[0] / m, y[1] / m, y[2] / m]
    x = [y[1] * z[2] - y[2] * z[1], y[2] * z[0] - y[0] * z[2], y[0] * z[1] - y[1] * z[0]]
    return _quat([[x[i], y[i], z[i]] for i in range(3)])


def _dot(a: list[float], b: list[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _clearances(grasps: list[tuple[np.ndarray, np.ndarray]], obstacles: np.ndarray) -> list[float]:
    """Per (contact point (3,), approach (3,)): the free distance (m, capped at 0.2) around
    the approach corridor to the obstacles' bounds (P, 2, 3), all grasps in one pass."""
    if len(obstacles) == 0:
        return [CLEARANCE_CAP_M] * len(grasps)
    p = np.array([p for p, _ in grasps])
    a = np.array([a for _, a in grasps])
    paths = p[:, None] - CORRIDOR_M[None, :, None] * a[:, None]
    d = aabb_distance_m(paths.reshape(-1, 3), obstacles).reshape(len(grasps), -1).min(axis=1)
    return [float(min(x, CLEARANCE_CAP_M)) for x in d]


def _faces(box: YawBox, emb: Embodiment) -> list[tuple[GraspName, np.ndarray, np.ndarray, float]]:
    """(name, contact point, approach, face height) of the side faces facing the robot's
    front, left and right."""
    R = box.R_world_box
    normals = [R[:, 0], -R[:, 0], R[:, 1], -R[:, 1]]
    half = [box.extents_m[0] / 2] * 2 + [box.extents_m[1] / 2] * 2
    out = []
    for name, want in (
        ("front", -emb.forward_world),
        ("left", emb.left_world),
        ("right", -emb.left_world),
    ):
        a, b = float(R[:, 0] @ want), float(R[:, 1] @ want)  # -n · want is exactly -(n · want)
        signed = [a, -a, b, -b]
        k = signed.index(max(signed))  # the first largest, as np.argmax
        p = box.center_m + normals[k] * half[k]
        out.append((name, p, -normals[k], float(box.extents_m[2])))
    return out  # type: ignore[return-value]


def finger_room_m(box: YawBox, axis: np.ndarray, obstacles: np.ndarray) -> float:
    """The free distance (m) around the outer faces of a top grasp's fingers opened fully
    across `box` along the horizontal unit `axis` (3,), at the box's top and mid-height, to
    the obstacles' bounds (P, 2, 3): what the fingers have on their way down beside it."""
    if len(obstacles) == 0:
        return CLEARANCE_CAP_M
    reach = PARALLEL_OPENING_M / 2 + FINGER_PAD_M
    points = [
        np.array([box.center_m[0], box.center_m[1], z]) + side * reach * axis
        for z in (box.top_m, float(box.center_m[2]))
        for side in (-1.0, 1.0)
    ]
    return float(min(aabb_distance_m(np.array(points), obstacles).min(), CLEARANCE_CAP_M))


def top_finger_axis(box: YawBox, obstacles: np.ndarray) -> tuple[np.ndarray, float]:
    """The horizontal box axis (3,) a top grasp's fingers close along, and the object's
    width across it (m): the shorter side, unless the opened fingers would land on something
    there (less than `FINGER_ROOM_M` free) and the other side fits the gripper and leaves
    them more room (a square block pushed against another)."""
    R = box.R_world_box
    sides = sorted(
        ((float(box.extents_m[i]), R[:, i]) for i in (0, 1)), key=lambda s: s[0]
    )  # stable: x first on a tie
    (short_m, short), (long_m, other) = sides
    if long_m > PARALLEL_OPENING_M - FINGER_MARGIN_M:
        return short, short_m
    room = finger_room_m(box, short, obstacles)
    if room >= FINGER_ROOM_M or finger_room_m(box, other, obstacles) <= room:
        return short, short_m
    return other, long_m


def relevant_obstacles(box: YawBox, obstacles: np.ndarray) -> np.ndarray:
    """The obstacles (P, 2, 3) that can bound a clearance of `box`'s grasps: those nearer
    than the clearance cap to the box's bounds grown by the corridor's length (1 cm to
    spare). Every approach path lies in those grown bounds, so an obstacle farther off is at
    least the cap from it: dropping it leaves every clearance (capped) exactly as it was."""
    if len(obstacles) == 0:
        return obstacles
    lo, hi = box.aabb()
    gap = np.maximum(obstacles[:, 0] - hi, 0.0) + np.maximum(lo - obstacles[:, 1], 0.0)
    reach = CLEARANCE_CAP_M + float(CORRIDOR_M.max()) + 0.01
    return obstacles[np.sqrt((gap * gap).sum(axis=1)) < reach]


def grasp_candidates(
    box: YawBox,
    obstacles: np.ndarray,
    emb: Embodiment,
    top_open: bool = False,
    flat: FlatSpots | None = None,
) -> tuple[GraspCandidate, ...]:
    """Ranked candidates for an object with box `box`; `obstacles` (P, 2, 3) the world
    bounds of every other object's parts (for clearance); `top_open` marks a hollow top (no
    suction face), `flat` where a suction lip finds a flat spot (None: not known). Empty
    for furniture."""
    flat = flat or FlatSpots()
    if max(box.extents_m[0], box.extents_m[1]) > FURNITURE_M:
        return ()
    R = box.R_world_box
    top = np.array([box.center_m[0], box.center_m[1], box.top_m])
    fingers = emb.gripper != "vacuum"  # a suction cup's turn about its axis does not matter
    across, across_m = top_finger_axis(box, obstacles if fingers else obstacles[:0])
    specs: list[tuple[GraspName, np.ndarray, np.ndarray, np.ndarray, float, float]] = [
        ("top", top, -_UP, across, across_m, across_m)
    ]
    for name, p, approach, height in _faces(box, emb):
        finger = _cross(_UP, approach)
        width = float(
            abs(finger @ R[:, 0]) * box.extents_m[0] + abs(finger @ R[:, 1]) * box.extents_m[1]
        )
        specs.append((name, p, approach, finger, width, min(width, height)))
    out = []
    clearances = _clearances([(p, a) for _, p, a, *_ in specs], obstacles)
    for (name, p, approach, finger, width, face), clearance in zip(specs, clearances, strict=True):
        reason = ""
        if emb.gripper == "vacuum":
            if face < VACUUM_MIN_FACE_M:
                reason = f"face {100 * face:.1f} cm is narrower than the suction cup needs"
            elif name == "top" and top_open:
                reason = "open top: nothing to seal on"
            elif (flat.top if name == "top" else flat.side) is False:
                where = "top" if name == "top" else "sides"
                reason = f"curved {where}: nothing flat enough to seal on"
        elif width > PARALLEL_OPENING_M - FINGER_MARGIN_M:
            reason = f"{100 * width:.1f} cm is wider than the gripper opens"
        pre = p - PREGRASP_M * approach
        dist = max(_norm(p - emb.p_world_shoulder_m), _norm(pre - emb.p_world_shoulder_m))
        reachable = bool(dist <= emb.reach_m)
        if not reachable and not reason:
            reason = f"{dist:.2f} m from the shoulder, reach {emb.reach_m:.2f} m"
        score = 0.0
        if not reason:
            margin = _unit(float((emb.reach_m - dist) / (0.3 * emb.reach_m)))
            score = 0.5 * margin + 0.5 * _unit(clearance / CLEARANCE_GOOD_M)
        out.append(
            GraspCandidate(
                name=name,
                position_m=(float(p[0]), float(p[1]), float(p[2])),
                quat_wxyz=_frame(approach, finger),
                approach=(float(approach[0]), float(approach[1]), float(approach[2])),
                width_m=width,
                clearance_m=clearance,
                reachable=reachable,
                score=round(score, 4),
                reason=reason,
            )
        )
    if top_open and emb.gripper != "vacuum":  # fingers may pinch the wall (scene/rim.py)
        p, approach, finger = rim_pose(box, emb.p_world_shoulder_m)
        (clear,) = _clearances([(p, approach)], obstacles)
        quat = _frame(approach, finger)
        out.append(
            rim_candidate(box, emb.p_world_shoulder_m, emb.reach_m, PARALLEL_OPENING_M, clear, quat)
        )
    out.sort(key=lambda g: -g.score)
    return tuple(out)
