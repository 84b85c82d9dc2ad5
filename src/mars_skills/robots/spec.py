"""Robot descriptions as plain data: a standard-DH chain plus limits, masses and a gripper.

A `RobotSpec` holds only facts (or documented assumptions) about one embodiment. The MuJoCo
builder (`build.py`) and the numpy kinematics (`dh.py`) are functions of it.

Frames: "base" is our robot base frame (z up, +x = robot forward, origin on the mounting face).
The DH base frame sits inside it, rotated about base z by `dh_base_yaw_rad` (UR: π, because UR's
DH base has x pointing backwards). DH frame 6 is the flange frame, z out of the tool; the TCP is
the flange frame translated by `tcp_offset_m` along flange z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

Joint6 = tuple[float, float, float, float, float, float]
"""Six per-joint values, joint 1 (base) first."""

Vec3 = tuple[float, float, float]
Rgba = tuple[float, float, float, float]
GripperKind = Literal["vacuum", "parallel"]

N_JOINTS = 6


@dataclass(frozen=True)
class DHRow:
    """One standard-DH row: `Rz(θ + theta_offset_rad) · Tz(d_m) · Tx(a_m) · Rx(alpha_rad)`."""

    a_m: float
    d_m: float
    alpha_rad: float
    theta_offset_rad: float = 0.0


@dataclass(frozen=True)
class RobotSpec:
    """One 6-DOF arm with its gripper; tuples are per joint (joint 1 first).

    `link_com_dh_m[i]` is the centre of mass of link i+1 expressed in DH frame i+1 (the frame at
    the distal end of that link, UR's convention). `link_radii_m` size the collision capsules.
    """

    name: str
    description: str
    dh: tuple[DHRow, ...]
    dh_base_yaw_rad: float
    q_min_rad: Joint6
    q_max_rad: Joint6
    qd_max_rad_s: Joint6
    torque_max_nm: Joint6
    armature_kg_m2: Joint6
    damping_nm_s_rad: Joint6
    link_masses_kg: Joint6
    link_com_dh_m: tuple[Vec3, Vec3, Vec3, Vec3, Vec3, Vec3]
    link_radii_m: Joint6
    base_mass_kg: float
    base_radius_m: float
    base_height_m: float
    q_home_rad: Joint6
    gripper: GripperKind
    tcp_offset_m: float
    reach_m: float
    payload_kg: float
    rgba_link: Rgba
    rgba_joint: Rgba

    def __post_init__(self) -> None:
        per_joint = {
            "dh": self.dh,
            "q_min_rad": self.q_min_rad,
            "q_max_rad": self.q_max_rad,
            "qd_max_rad_s": self.qd_max_rad_s,
            "torque_max_nm": self.torque_max_nm,
            "armature_kg_m2": self.armature_kg_m2,
            "damping_nm_s_rad": self.damping_nm_s_rad,
            "link_masses_kg": self.link_masses_kg,
            "link_com_dh_m": self.link_com_dh_m,
            "link_radii_m": self.link_radii_m,
            "q_home_rad": self.q_home_rad,
        }
        for field, values in per_joint.items():
            if len(values) != N_JOINTS:
                raise ValueError(f"{self.name}: {field} has {len(values)} entries, need 6")
        for i, (lo, hi, home) in enumerate(
            zip(self.q_min_rad, self.q_max_rad, self.q_home_rad, strict=True)
        ):
            if not lo < home < hi:
                raise ValueError(f"{self.name}: q_home_rad[{i}]={home} outside ({lo}, {hi})")

    @property
    def T_base_dh(self) -> np.ndarray:
        """(4, 4) pose of the DH base frame in our base frame (a pure yaw)."""
        c, s = math.cos(self.dh_base_yaw_rad), math.sin(self.dh_base_yaw_rad)
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        return T

    @property
    def total_arm_mass_kg(self) -> float:
        """Base plus the six links, without the gripper."""
        return self.base_mass_kg + sum(self.link_masses_kg)
