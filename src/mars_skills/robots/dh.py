"""Standard Denavit-Hartenberg forward kinematics in numpy.

Each row gives `T_{i-1,i}(q) = Rz(q + θ_off) · Tz(d) · Tx(a) · Rx(α)`; the product over the six
rows is the flange pose in the DH base frame. `flange_pose`/`tcp_pose` add the robot's fixed
`T_base_dh` and TCP offset so they give poses in our robot base frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mars_skills.robots.spec import DHRow, RobotSpec


def rot_z(theta_rad: float) -> np.ndarray:
    """(4, 4) rotation about z."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def dh_fixed_transform(row: DHRow) -> np.ndarray:
    """(4, 4) joint-independent part `Tz(d) · Tx(a) · Rx(α)` of a DH row."""
    c, s = math.cos(row.alpha_rad), math.sin(row.alpha_rad)
    return np.array(
        [
            [1.0, 0.0, 0.0, row.a_m],
            [0.0, c, -s, 0.0],
            [0.0, s, c, row.d_m],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_transform(row: DHRow, q_rad: float) -> np.ndarray:
    """(4, 4) transform from DH frame i-1 to frame i for joint angle `q_rad`."""
    return rot_z(q_rad + row.theta_offset_rad) @ dh_fixed_transform(row)


def forward_kinematics(dh: Sequence[DHRow], q_rad: Sequence[float]) -> np.ndarray:
    """(4, 4) flange pose in the DH base frame (`T_dh_flange`) for joint angles `q_rad` (n,)."""
    if len(dh) != len(q_rad):
        raise ValueError(f"{len(dh)} DH rows but {len(q_rad)} joint angles")
    T = np.eye(4)
    for row, q in zip(dh, q_rad, strict=True):
        T = T @ dh_transform(row, float(q))
    return T


def flange_pose(robot: RobotSpec, q_rad: Sequence[float]) -> np.ndarray:
    """(4, 4) `T_base_flange`: flange pose in our robot base frame."""
    return robot.T_base_dh @ forward_kinematics(robot.dh, q_rad)


def tcp_pose(robot: RobotSpec, q_rad: Sequence[float]) -> np.ndarray:
    """(4, 4) `T_base_tcp`: the flange pose moved `tcp_offset_m` along flange z."""
    T_flange_tcp = np.eye(4)
    T_flange_tcp[2, 3] = robot.tcp_offset_m
    return flange_pose(robot, q_rad) @ T_flange_tcp
