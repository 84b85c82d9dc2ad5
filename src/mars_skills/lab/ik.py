"""Pose IK for the controller simulator: damped least squares on the DH model (robots/dh.py).

It stands in for the controller's own IK behind `CMD Move Cart` (robots.md §3.2, §4.8.5). Poses
are `T_base_flange` (4, 4) in metres in our robot base frame, which is the CRI base frame; the
CRI tool frame is the flange (backends/cri/cartesian.py). The solve reports a typed status, never
raises for an unreachable pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import mujoco
import numpy as np

from mars_skills.robots.dh import dh_transform
from mars_skills.robots.spec import RobotSpec

JointVector = Sequence[float] | np.ndarray
"""Six joint angles (rad), joint 1 first."""

POSITION_TOL_M = 1e-4
ROTATION_TOL_RAD = 1e-3


class IKStatus(StrEnum):
    """How a solve ended: `converged`, or `unreachable` (no joint angles within the limits)."""

    converged = "converged"
    unreachable = "unreachable"


@dataclass(frozen=True)
class IKResult:
    """The solve: status, joint angles (6,) rad (the best found), residuals and iterations."""

    status: IKStatus
    q_rad: np.ndarray
    position_error_m: float
    rotation_error_rad: float
    iterations: int

    @property
    def ok(self) -> bool:
        return self.status is IKStatus.converged


def flange_frames(robot: RobotSpec, q_rad: JointVector) -> list[np.ndarray]:
    """The 7 frames `T_base_i` (4, 4): DH base (i = 0) to the flange (i = 6)."""
    T = robot.T_base_dh.copy()
    frames = [T]
    for row, q in zip(robot.dh, q_rad, strict=True):
        T = T @ dh_transform(row, float(q))
        frames.append(T)
    return frames


def flange_jacobian(frames: list[np.ndarray]) -> np.ndarray:
    """(6, 6) geometric Jacobian of the flange [linear; angular] in the base frame."""
    p_e = frames[-1][:3, 3]
    J = np.empty((6, 6))
    for i in range(6):
        z, p = frames[i][:3, 2], frames[i][:3, 3]
        J[:3, i] = np.cross(z, p_e - p)
        J[3:, i] = z
    return J


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(3,) rotation vector (rad, base frame) turning `R` into `R_target`."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, (R_target @ R.T).reshape(-1))
    w, v = quat[0], quat[1:]
    if w < 0:
        w, v = -w, -v
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return 2.0 * v
    return (2.0 * np.arctan2(s, w) / s) * v


def solve_flange_pose(
    robot: RobotSpec,
    T_base_target: np.ndarray,
    q0_rad: JointVector,
    *,
    iters: int = 200,
    damping: float = 1e-3,
) -> IKResult:
    """Joint angles (6,) rad putting the flange at `T_base_target`, starting from `q0_rad` and
    staying within the robot's joint limits; `unreachable` when it does not converge to
    `POSITION_TOL_M` / `ROTATION_TOL_RAD`."""
    lo, hi = np.array(robot.q_min_rad), np.array(robot.q_max_rad)
    q = np.clip(np.array(q0_rad, dtype=float), lo, hi)
    p_t, R_t = T_base_target[:3, 3], T_base_target[:3, :3]
    e_p = e_r = np.inf
    it = 0
    for it in range(1, iters + 1):
        frames = flange_frames(robot, q)
        T = frames[-1]
        e = np.r_[p_t - T[:3, 3], rotation_error(R_t, T[:3, :3])]
        e_p, e_r = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if e_p < POSITION_TOL_M and e_r < ROTATION_TOL_RAD:
            return IKResult(IKStatus.converged, q, e_p, e_r, it)
        J = flange_jacobian(frames)
        step = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), e)
        norm = float(np.linalg.norm(step))
        if norm > 0.2:  # small steps keep the solve on the branch it started on
            step *= 0.2 / norm
        q = np.clip(q + step, lo, hi)
    return IKResult(IKStatus.unreachable, q, e_p, e_r, it)
