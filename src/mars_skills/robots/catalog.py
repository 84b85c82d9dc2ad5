"""The three embodiments of the paper: UR10 + vacuum, UR10e + parallel gripper, igus ReBeL + vacuum.

Numbers come from shared/reference/robots.md (section noted per value); values marked
ASSUMPTION are not published and were chosen as stated.
"""

from __future__ import annotations

import math

import numpy as np

from mars_skills.errors import UnknownNameError
from mars_skills.robots.dh import dh_fixed_transform
from mars_skills.robots.spec import DHRow, Joint6, RobotSpec, Vec3

_PI = math.pi


def _deg(*values_deg: float) -> Joint6:
    a, b, c, d, e, f = (math.radians(v) for v in values_deg)
    return (a, b, c, d, e, f)


def _midpoint_coms(dh: tuple[DHRow, ...]) -> tuple[Vec3, Vec3, Vec3, Vec3, Vec3, Vec3]:
    """Centre of mass of each link halfway between its joint and the next, in DH frame i."""
    coms = []
    for row in dh:
        T_body_frame = dh_fixed_transform(row)
        midpoint_body = np.array([row.a_m / 2, 0.0, row.d_m / 2, 1.0])
        x, y, z = (np.linalg.inv(T_body_frame) @ midpoint_body)[:3]
        coms.append((float(x), float(y), float(z)))
    a, b, c, d, e, f = coms
    return (a, b, c, d, e, f)


# UR joint ranges: ±2π, elbow ±π (ur_description, §1.2). Speeds 120/120/180/180/180/180 °/s.
_UR_Q_MAX: Joint6 = (2 * _PI, 2 * _PI, _PI, 2 * _PI, 2 * _PI, 2 * _PI)
_UR_Q_MIN: Joint6 = (-2 * _PI, -2 * _PI, -_PI, -2 * _PI, -2 * _PI, -2 * _PI)
_UR_QD_MAX: Joint6 = _deg(120, 120, 180, 180, 180, 180)
# UR10e COMs in the UR DH link frames (§1.2); ASSUMPTION: the UR10 uses the same values.
_UR_COMS: tuple[Vec3, Vec3, Vec3, Vec3, Vec3, Vec3] = (
    (0.021, 0.0, 0.027),
    (0.38, 0.0, 0.158),
    (0.24, 0.0, 0.068),
    (0.0, 0.007, 0.018),
    (0.0, 0.007, 0.018),
    (0.0, 0.0, -0.026),
)
_UR_ARMATURE: Joint6 = (0.1, 0.1, 0.1, 0.02, 0.02, 0.02)
_UR_DAMPING: Joint6 = (5.0, 5.0, 3.0, 1.0, 1.0, 1.0)
_UR_RGBA_LINK = (0.78, 0.80, 0.82, 1.0)
_UR_RGBA_JOINT = (0.50, 0.68, 0.86, 1.0)


def _ur_home(q1: float, q2: float, q3: float) -> Joint6:
    """Tool-down home: wrist 1 cancels shoulder + elbow, wrist 2 at -π/2, wrist 3 aligns x."""
    return (q1, q2, q3, -_PI / 2 - q2 - q3, -_PI / 2, q1 - _PI / 2)


_UR10_DH = (
    DHRow(a_m=0.0, d_m=0.1273, alpha_rad=_PI / 2),
    DHRow(a_m=-0.612, d_m=0.0, alpha_rad=0.0),
    DHRow(a_m=-0.5723, d_m=0.0, alpha_rad=0.0),
    DHRow(a_m=0.0, d_m=0.163941, alpha_rad=_PI / 2),
    DHRow(a_m=0.0, d_m=0.1157, alpha_rad=-_PI / 2),
    DHRow(a_m=0.0, d_m=0.0922, alpha_rad=0.0),
)

UR10 = RobotSpec(
    name="ur10",
    description="Universal Robots UR10 (CB3) with a suction-cup vacuum gripper",
    dh=_UR10_DH,
    dh_base_yaw_rad=_PI,  # UR DH base x points backwards; Rz(π) makes the arm reach along +x
    q_min_rad=_UR_Q_MIN,
    q_max_rad=_UR_Q_MAX,
    qd_max_rad_s=_UR_QD_MAX,
    torque_max_nm=(330.0, 330.0, 150.0, 56.0, 56.0, 56.0),
    armature_kg_m2=_UR_ARMATURE,
    damping_nm_s_rad=_UR_DAMPING,
    link_masses_kg=(7.1, 12.7, 4.27, 2.0, 2.0, 0.365),
    link_com_dh_m=_UR_COMS,
    link_radii_m=(0.075, 0.065, 0.05, 0.045, 0.045, 0.045),
    base_mass_kg=4.0,
    base_radius_m=0.095,
    base_height_m=0.07,
    # TCP at (0.50, 0.00, 0.35) m in the base frame, tool z down (solved numerically)
    q_home_rad=_ur_home(-0.334061, -1.911668, 2.108441),
    gripper="vacuum",
    tcp_offset_m=0.22,  # ASSUMPTION: the paper's vacuum tool is unknown; a 22 cm suction
    # extension keeps the wrist clear of the table in side grasps on low objects
    reach_m=1.3,
    payload_kg=10.0,
    rgba_link=_UR_RGBA_LINK,
    rgba_joint=_UR_RGBA_JOINT,
)

_UR10E_DH = (
    DHRow(a_m=0.0, d_m=0.1807, alpha_rad=_PI / 2),
    DHRow(a_m=-0.6127, d_m=0.0, alpha_rad=0.0),
    DHRow(a_m=-0.57155, d_m=0.0, alpha_rad=0.0),
    DHRow(a_m=0.0, d_m=0.17415, alpha_rad=_PI / 2),
    DHRow(a_m=0.0, d_m=0.11985, alpha_rad=-_PI / 2),
    DHRow(a_m=0.0, d_m=0.11655, alpha_rad=0.0),
)

UR10E = RobotSpec(
    name="ur10e",
    description="Universal Robots UR10e with a Robotiq-2F-85-like parallel gripper",
    dh=_UR10E_DH,
    dh_base_yaw_rad=_PI,
    q_min_rad=_UR_Q_MIN,
    q_max_rad=_UR_Q_MAX,
    qd_max_rad_s=_UR_QD_MAX,
    torque_max_nm=(330.0, 330.0, 150.0, 54.0, 54.0, 54.0),
    armature_kg_m2=_UR_ARMATURE,
    damping_nm_s_rad=_UR_DAMPING,
    link_masses_kg=(7.369, 13.051, 3.989, 2.1, 1.98, 0.615),
    link_com_dh_m=_UR_COMS,
    link_radii_m=(0.075, 0.065, 0.055, 0.045, 0.045, 0.045),
    base_mass_kg=4.0,
    base_radius_m=0.095,
    base_height_m=0.09,
    # TCP at (0.50, 0.00, 0.35) m in the base frame, tool z down, fingers open along base y
    q_home_rad=_ur_home(-0.355757, -1.911782, 2.16209),
    gripper="parallel",
    tcp_offset_m=0.15,  # 2F-85 pad centre below the mounting face (§2.1)
    reach_m=1.3,
    payload_kg=10.0,
    rgba_link=_UR_RGBA_LINK,
    rgba_joint=_UR_RGBA_JOINT,
)

# AIRLab chain as standard DH (§3.2); joint zero = arm straight up (CRI coordinates).
_REBEL_DH = (
    DHRow(a_m=0.0, d_m=0.252, alpha_rad=-_PI / 2),
    DHRow(a_m=0.237, d_m=0.0, alpha_rad=0.0, theta_offset_rad=-_PI / 2),
    DHRow(a_m=0.0, d_m=0.0, alpha_rad=_PI / 2, theta_offset_rad=_PI / 2),
    DHRow(a_m=0.0, d_m=0.297, alpha_rad=-_PI / 2),
    DHRow(a_m=0.0, d_m=0.0, alpha_rad=_PI / 2),
    DHRow(a_m=0.0, d_m=0.126, alpha_rad=0.0),
)

REBEL = RobotSpec(
    name="rebel",
    description="igus ReBeL 6-DOF with a suction-cup vacuum gripper",
    dh=_REBEL_DH,
    dh_base_yaw_rad=0.0,  # CRI sample (§3.1): base x is forward already
    q_min_rad=_deg(-179, -80, -80, -179, -95, -179),
    q_max_rad=_deg(179, 140, 140, 179, 95, 179),
    qd_max_rad_s=_deg(45, 45, 45, 45, 45, 45),
    # ASSUMPTION: torques are not published; sized to hold 2 kg at full reach with margin.
    torque_max_nm=(60.0, 60.0, 30.0, 10.0, 10.0, 5.0),
    armature_kg_m2=(0.05, 0.05, 0.05, 0.01, 0.01, 0.01),
    damping_nm_s_rad=(2.0, 2.0, 1.0, 0.5, 0.5, 0.5),
    # ASSUMPTION: only the 8.2 kg total is published (§3.5); base 1.2 kg + links 7.0 kg,
    # heavier shoulder modules, lighter wrist; COMs halfway between joint origins.
    link_masses_kg=(2.0, 1.6, 1.1, 0.9, 0.8, 0.6),
    link_com_dh_m=_midpoint_coms(_REBEL_DH),
    link_radii_m=(0.06, 0.05, 0.045, 0.04, 0.04, 0.035),
    base_mass_kg=1.2,
    base_radius_m=0.065,
    base_height_m=0.10,  # base → J1 module 0.103 m (§3.1)
    # TCP at (0.321, 0.000, 0.256) m, tool z down; A5 = 85° keeps 10° from its ±95° limit
    q_home_rad=_deg(0, 6, 89, 0, 85, 0),
    gripper="vacuum",
    # ASSUMPTION: compact cup. The iRC Schmalz model's 0.153 m would put every tool-down pose
    # 0.3 m in front of the base below 0.25 m height, because A5 ≤ 95° forces a flat forearm.
    tcp_offset_m=0.08,
    reach_m=0.664,
    payload_kg=2.0,
    rgba_link=(0.45, 0.45, 0.47, 1.0),
    rgba_joint=(0.95, 0.55, 0.15, 1.0),
)

ROBOTS: dict[str, RobotSpec] = {robot.name: robot for robot in (UR10, UR10E, REBEL)}


def get_robot(name: str) -> RobotSpec:
    """The catalogued robot called `name`; raises `UnknownNameError` listing the valid names."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise UnknownNameError("robot", name, ROBOTS) from None
