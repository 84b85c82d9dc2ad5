"""CRI Cartesian poses ↔ homogeneous transforms (robots.md §4.6).

CRI gives X, Y, Z in mm and A, B, C in degrees with R = Rz(A)·Ry(B)·Rx(C) (intrinsic Z-Y'-X'',
the vendor's AppAPI convention; "tool pointing down" is A, B, C = 180, 0, 180). Our transforms
are (4, 4) numpy arrays in metres. `POSCARTROBOT` is the pose of the CRI tool frame in the base
frame; with no tool configured on the controller that is our flange frame (z out of the tool).
"""

from __future__ import annotations

import math

import numpy as np

from mars_skills.backends.cri.messages import CartPose


def cart_pose_to_matrix(pose: CartPose) -> np.ndarray:
    """(4, 4) transform in metres for a CRI pose (mm, deg)."""
    a, b, c = (math.radians(v) for v in (pose.a_deg, pose.b_deg, pose.c_deg))
    ca, sa = math.cos(a), math.sin(a)
    cb, sb = math.cos(b), math.sin(b)
    cc, sc = math.cos(c), math.sin(c)
    T = np.eye(4)
    T[:3, :3] = [
        [ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc],
        [sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc],
        [-sb, cb * sc, cb * cc],
    ]
    T[:3, 3] = np.array([pose.x_mm, pose.y_mm, pose.z_mm]) / 1000.0
    return T


def matrix_to_cart_pose(T: np.ndarray) -> CartPose:
    """The CRI pose (mm, deg) of a (4, 4) transform in metres.

    B is in [−90°, 90°]; at B = ±90° (gimbal lock) A and C are not unique and C is set to 0.
    """
    R = np.asarray(T, dtype=float)[:3, :3]
    b = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:
        a, c = math.atan2(-R[0, 1], R[1, 1]), 0.0
    else:
        a, c = math.atan2(R[1, 0], R[0, 0]), math.atan2(R[2, 1], R[2, 2])
    x, y, z = (float(v) * 1000.0 for v in np.asarray(T, dtype=float)[:3, 3])
    return CartPose(x, y, z, math.degrees(a), math.degrees(b), math.degrees(c))
