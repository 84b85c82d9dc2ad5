"""Small SE(3) helpers the controllers share: comparing and interpolating orientations and poses.

Rotations are (3, 3) matrices in the world frame; quaternion work goes through MuJoCo's own
functions (`mju_*`), which are exact and fast for single rotations.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (rad, 0 … π) of the rotation between two (3, 3) rotation matrices."""
    c = (float(np.trace(R_a.T @ R_b)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def rotation_vector(R_from: np.ndarray, R_to: np.ndarray) -> np.ndarray:
    """(3,) rotation vector (rad, world frame) of R_to R_fromᵀ, along the shorter arc (|·| ≤ π)."""
    q_from, q_err = _quat(R_from), np.empty(4)
    mujoco.mju_negQuat(q_from, q_from)
    mujoco.mju_mulQuat(q_err, _quat(R_to), q_from)
    rotvec = np.empty(3)
    mujoco.mju_quat2Vel(rotvec, q_err, 1.0)
    return rotvec


def slerp(R_a: np.ndarray, R_b: np.ndarray, s: float) -> np.ndarray:
    """The rotation a fraction `s` (0 … 1) of the way from R_a to R_b along the shorter arc."""
    rotvec = rotation_vector(R_a, R_b)
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.array(R_a, dtype=float)
    q_step, q = np.empty(4), np.empty(4)
    mujoco.mju_axisAngle2Quat(q_step, rotvec / angle, s * angle)
    mujoco.mju_mulQuat(q, q_step, _quat(R_a))
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


def pose_at(poses: np.ndarray, dt_s: float, t_s: float) -> np.ndarray:
    """The pose (4, 4) at time `t_s` along knots `poses` (K, 4, 4) spaced `dt_s` apart (0 =
    first): linear in position, normalized quaternion interpolation in rotation (the knots are
    close); held at the last knot."""
    x = min(max(t_s / dt_s, 0.0), len(poses) - 1.0)
    j = min(int(x), len(poses) - 2)
    a = x - j
    T = np.eye(4)
    T[:3, 3] = (1 - a) * poses[j, :3, 3] + a * poses[j + 1, :3, 3]
    q0, q1, r = _quat(poses[j, :3, :3]), _quat(poses[j + 1, :3, :3]), np.zeros(9)
    q = (1 - a) * q0 + a * (q1 if q0 @ q1 >= 0 else -q1)
    mujoco.mju_quat2Mat(r, q / np.linalg.norm(q))
    T[:3, :3] = r.reshape(3, 3)
    return T
