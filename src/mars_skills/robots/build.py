"""Add a `RobotSpec` arm (with gripper, TCP site and wrist camera) to a `mujoco.MjSpec`.

Kinematic tree: body `robot/linkI` has its origin on joint I with the hinge about local z, so
`robot/linkI` = DH frame I-1 rotated by q_I + θ_off_I. Its pose in the parent is the fixed part
`Tz(d)·Tx(a)·Rx(α)` of the previous DH row followed by `Rz(θ_off_I)`; `robot/link1` sits at
`T_base_dh · Rz(θ_off_1)` in `robot/base`. Hence the `robot/flange` site reproduces
`T_base_dh @ forward_kinematics(dh, q)` exactly.

Collision: every robot geom gets `contype=2, conaffinity=1`, so robot geoms touch default
(1/1) world geoms but never each other (no self-collision).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import mujoco
import numpy as np

from mars_skills.robots.dh import dh_fixed_transform, rot_z
from mars_skills.robots.grippers import (
    ADHESION_GAIN_N,
    add_parallel_gripper,
    add_vacuum_gripper,
)
from mars_skills.robots.spec import N_JOINTS, RobotSpec

ROBOT_PREFIX = "robot/"
BASE_BODY = "robot/base"
LINK_BODIES = tuple(f"robot/link{i}" for i in range(1, N_JOINTS + 1))
JOINT_NAMES = tuple(f"robot/joint{i}" for i in range(1, N_JOINTS + 1))
MOTOR_NAMES = tuple(f"{name}_motor" for name in JOINT_NAMES)
FLANGE_SITE = "robot/flange"
TCP_SITE = "robot/tcp"
WRIST_CAMERA = "robot/wrist_camera"

ROBOT_CONTYPE = 2
ROBOT_CONAFFINITY = 1

WRIST_CAMERA_FOVY_DEG = 70.0
WRIST_CAMERA_OFFSET_FLANGE_M = (0.075, 0.0, 0.03)
"""Camera position in the flange frame: beside the gripper, so the tool does not fill the view."""

VacuumMode = Literal["adhesion", "weld"]


def _pose_of(T: np.ndarray) -> dict[str, list[float]]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).ravel())
    return {"pos": T[:3, 3].tolist(), "quat": quat.tolist()}


def _translate_z(z_m: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = z_m
    return T


def _rod_inertia(mass_kg: float, r_m: float, axis: np.ndarray, length_m: float) -> list[float]:
    """Solid-cylinder inertia about its centre, axis `axis` (3,), as MuJoCo `fullinertia`."""
    i_axis = mass_kg * r_m**2 / 2
    i_perp = mass_kg * (3 * r_m**2 + length_m**2) / 12
    inertia = i_perp * np.eye(3) + (i_axis - i_perp) * np.outer(axis, axis)
    return [inertia[i, j] for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))]


def _set_inertial(
    body: mujoco.MjsBody, mass_kg: float, com_m: np.ndarray, r_m: float, seg_m: np.ndarray
) -> None:
    """Explicit mass at `com_m`, inertia of a rod of radius `r_m` along segment `seg_m` (3,)."""
    length_m = float(np.linalg.norm(seg_m))
    axis = seg_m / length_m if length_m > 1e-9 else np.array([0.0, 0.0, 1.0])
    body.explicitinertial = True
    body.mass = mass_kg
    body.ipos = com_m.tolist()
    body.fullinertia = _rod_inertia(mass_kg, r_m, axis, max(length_m, 2 * r_m))


def _add_link_geoms(body: mujoco.MjsBody, robot: RobotSpec, i: int) -> None:
    """Joint housing along local z (joints 2-6) and a segment to the next joint origin."""
    r_m = robot.link_radii_m[i]
    row = robot.dh[i]
    end = [row.a_m, 0.0, row.d_m]
    n = i + 1
    if i > 0:
        body.add_geom(
            name=f"robot/link{n}_housing",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[r_m, r_m, 0.0],
            rgba=list(robot.rgba_joint),
        )
    # link 1 starts on top of the base; links 1 and 6 end flat (base top, flange)
    start = [0.0, 0.0, robot.base_height_m] if i == 0 else [0.0, 0.0, 0.0]
    if np.linalg.norm(np.subtract(end, start)) < 1e-6:
        return
    flat = i in (0, N_JOINTS - 1)
    body.add_geom(
        name=f"robot/link{n}_segment",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER if flat else mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[*start, *end],
        size=[r_m * (0.9 if i > 0 else 1.0), 0.0, 0.0],
        rgba=list(robot.rgba_link),
    )


def _add_joint_and_motor(
    spec: mujoco.MjSpec, body: mujoco.MjsBody, robot: RobotSpec, i: int
) -> None:
    angle_scale = 180.0 / math.pi if spec.compiler.degree else 1.0
    torque_nm = robot.torque_max_nm[i]
    body.add_joint(
        name=JOINT_NAMES[i],
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=[0.0, 0.0, 1.0],
        range=[robot.q_min_rad[i] * angle_scale, robot.q_max_rad[i] * angle_scale],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=robot.armature_kg_m2[i],
        damping=robot.damping_nm_s_rad[i],
        actfrcrange=[-torque_nm, torque_nm],
        actfrclimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )
    motor = spec.add_actuator(
        name=MOTOR_NAMES[i], target=JOINT_NAMES[i], trntype=mujoco.mjtTrn.mjTRN_JOINT
    )
    motor.set_to_motor()
    motor.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    motor.ctrlrange = [-torque_nm, torque_nm]
    motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE


def add_robot(
    spec: mujoco.MjSpec,
    robot: RobotSpec,
    *,
    base_pos_m: Sequence[float] = (0.0, 0.0, 0.0),
    base_quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    vacuum_mode: VacuumMode = "adhesion",
) -> None:
    """Add `robot` to `spec.worldbody`, `robot/base` at `base_pos_m` (3,), `base_quat_wxyz` (4,).

    Builds bodies `robot/base`, `robot/link1..6`, hinges `robot/joint1..6` with torque motors
    `robot/joint1..6_motor` (ctrl in N·m), sites `robot/flange`/`robot/tcp`, camera
    `robot/wrist_camera` and the gripper. `vacuum_mode="weld"` keeps the `robot/vacuum` actuator
    but with zero gain: the world then attaches objects with weld equalities.
    """
    if vacuum_mode not in ("adhesion", "weld"):
        raise ValueError(f"vacuum_mode={vacuum_mode!r}; valid: adhesion, weld")
    base = spec.worldbody.add_body(name=BASE_BODY, pos=list(base_pos_m), quat=list(base_quat_wxyz))
    base.add_geom(
        name="robot/base_geom",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        fromto=[0.0, 0.0, 0.0, 0.0, 0.0, robot.base_height_m],
        size=[robot.base_radius_m, 0.0, 0.0],
        rgba=list(robot.rgba_joint),
    )
    _set_inertial(
        base,
        robot.base_mass_kg,
        np.array([0.0, 0.0, robot.base_height_m / 2]),
        robot.base_radius_m,
        np.array([0.0, 0.0, robot.base_height_m]),
    )

    parent, T_parent_body = base, robot.T_base_dh
    for i, row in enumerate(robot.dh):
        body = parent.add_body(
            name=LINK_BODIES[i], **_pose_of(T_parent_body @ rot_z(row.theta_offset_rad))
        )
        _add_joint_and_motor(spec, body, robot, i)
        _add_link_geoms(body, robot, i)
        T_body_frame = dh_fixed_transform(row)
        com_m = (T_body_frame @ np.array([*robot.link_com_dh_m[i], 1.0]))[:3]
        _set_inertial(
            body, robot.link_masses_kg[i], com_m, robot.link_radii_m[i], T_body_frame[:3, 3]
        )
        parent, T_parent_body = body, T_body_frame

    link6, T_link6_flange = parent, T_parent_body
    link6.add_site(name=FLANGE_SITE, size=[0.01, 0.0, 0.0], **_pose_of(T_link6_flange))
    T_link6_tcp = T_link6_flange @ _translate_z(robot.tcp_offset_m)
    link6.add_site(name=TCP_SITE, size=[0.008, 0.0, 0.0], **_pose_of(T_link6_tcp))

    T_flange_camera = np.eye(4)
    T_flange_camera[:3, 3] = WRIST_CAMERA_OFFSET_FLANGE_M
    T_flange_camera[:3, :3] = np.diag([1.0, -1.0, -1.0])  # camera -z (view) = flange +z
    link6.add_camera(
        name=WRIST_CAMERA, fovy=WRIST_CAMERA_FOVY_DEG, **_pose_of(T_link6_flange @ T_flange_camera)
    )

    if robot.gripper == "vacuum":
        gain_n = ADHESION_GAIN_N if vacuum_mode == "adhesion" else 0.0
        add_vacuum_gripper(spec, link6, T_link6_flange, robot.tcp_offset_m, adhesion_gain_n=gain_n)
    else:
        add_parallel_gripper(spec, link6, T_link6_flange, robot.tcp_offset_m)

    for geom in base.find_all(mujoco.mjtObj.mjOBJ_GEOM):
        geom.contype = ROBOT_CONTYPE
        geom.conaffinity = ROBOT_CONAFFINITY
