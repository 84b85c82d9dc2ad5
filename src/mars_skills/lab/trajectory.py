"""Time-scaled motions of the controller simulator (robots.md §4.8.5): joint and straight-line.

A `JointPath` is a polyline in joint space (2 points for a joint move, a fine sampling of the
Cartesian line solved by IK for a linear move) traversed with one trapezoidal speed profile
(`Trapezoid`) along its normalised length, so every joint starts and stops together. Joint
speeds never exceed the robot's `qd_max_rad_s` (45°/s for the ReBeL, §3.4): a path that would is
slowed down as a whole.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mars_skills.lab.ik import JointVector, flange_frames, rotation_error, solve_flange_pose
from mars_skills.robots.spec import RobotSpec

CART_STEP_M = 0.005
"""Spacing of IK points along a linear move (m)."""
CART_STEP_RAD = math.radians(2.0)
"""Spacing of IK points along a linear move's rotation."""
MAX_JOINT_STEP_RAD = math.radians(10.0)
"""A larger jump between neighbouring IK points means a singularity or a branch flip."""


@dataclass(frozen=True)
class Trapezoid:
    """A rest-to-rest speed profile over `length` (any unit) with peak speed `v_max` and
    acceleration `a_max` (that unit per s, per s²); a triangle when the length is too short."""

    length: float
    v_max: float
    a_max: float

    @property
    def _phases(self) -> tuple[float, float, float]:
        """(peak speed, acceleration time, cruise time)."""
        if self.length <= 0:
            return 0.0, 0.0, 0.0
        v, a = self.v_max, self.a_max
        if v * v / a >= self.length:
            v = math.sqrt(self.length * a)
            return v, v / a, 0.0
        return v, v / a, (self.length - v * v / a) / v

    @property
    def duration_s(self) -> float:
        _, t_a, t_c = self._phases
        return 2 * t_a + t_c

    def at(self, t_s: float) -> tuple[float, float]:
        """(distance, speed) at time `t_s` (clamped to the profile)."""
        v, t_a, t_c = self._phases
        a, T = self.a_max, 2 * t_a + t_c
        if t_s <= 0 or T == 0:
            return 0.0, 0.0
        if t_s >= T:
            return self.length, 0.0
        if t_s < t_a:
            return 0.5 * a * t_s * t_s, a * t_s
        if t_s < t_a + t_c:
            return 0.5 * v * t_a + v * (t_s - t_a), v
        left = T - t_s
        return self.length - 0.5 * a * left * left, a * left


@dataclass(frozen=True)
class JointPath:
    """Joint waypoints (K, 6) rad at normalised path positions `knots` (K,) from 0 to 1,
    traversed with `profile` (whose length is 1)."""

    waypoints: np.ndarray
    knots: np.ndarray
    profile: Trapezoid

    @property
    def duration_s(self) -> float:
        return self.profile.duration_s

    @property
    def target_rad(self) -> np.ndarray:
        return self.waypoints[-1]

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(q (6,) rad, qd (6,) rad/s) at `t_s` seconds after the start."""
        s, ds = self.profile.at(t_s)
        k = int(np.clip(np.searchsorted(self.knots, s, side="right") - 1, 0, len(self.knots) - 2))
        s0, s1 = self.knots[k], self.knots[k + 1]
        dq = self.waypoints[k + 1] - self.waypoints[k]
        u = 0.0 if s1 <= s0 else (s - s0) / (s1 - s0)
        rate = 0.0 if s1 <= s0 else ds / (s1 - s0)
        return self.waypoints[k] + u * dq, rate * dq


def _time_scaled(
    waypoints: np.ndarray, knots: np.ndarray, v: float, a: float, qd_max: np.ndarray
) -> JointPath:
    """The path with profile (v, a) per unit normalised length, slowed so that no joint goes
    faster than `qd_max` (speed scales by f, acceleration by f², i.e. time stretches by 1/f)."""
    dk = np.diff(knots)
    dq = np.abs(np.diff(waypoints, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        rates = np.where(dk[:, None] > 0, dq / dk[:, None], 0.0)  # rad per unit length
    need = float(np.max(rates / qd_max)) * v if rates.size else 0.0
    f = min(1.0, 1.0 / need) if need > 0 else 1.0
    return JointPath(waypoints, knots, Trapezoid(1.0, v * f, a * f * f))


def plan_joint_move(
    robot: RobotSpec,
    q0_rad: JointVector,
    q1_rad: JointVector,
    speed_frac: float,
    acc_rad_s2: float,
) -> JointPath:
    """Synchronised joint move q0 → q1 (6,) rad; the joint moving furthest runs at
    `speed_frac` × its maximum speed, accelerating at `acc_rad_s2`."""
    q0, q1 = np.array(q0_rad, dtype=float), np.array(q1_rad, dtype=float)
    qd_max = np.array(robot.qd_max_rad_s)
    span = float(np.max(np.abs(q1 - q0) / qd_max))  # seconds at full speed
    lead = float(np.max(np.abs(q1 - q0)))
    if span <= 0:
        return JointPath(np.stack([q0, q1]), np.array([0.0, 1.0]), Trapezoid(0.0, 1.0, 1.0))
    v = speed_frac / span  # normalised length per second
    a = acc_rad_s2 / lead
    return _time_scaled(np.stack([q0, q1]), np.array([0.0, 1.0]), v, a, qd_max)


@dataclass(frozen=True)
class CartPlanFailure:
    """Why a linear move cannot be planned: the IK point (0…1 along the path) and the reason."""

    at_fraction: float
    reason: str


def plan_linear_move(
    robot: RobotSpec,
    q0_rad: JointVector,
    T_base_target: np.ndarray,
    speed_m_s: float,
    acc_m_s2: float,
    rot_speed_rad_s: float,
) -> JointPath | CartPlanFailure:
    """Straight-line flange move from its pose at `q0_rad` to `T_base_target` (4, 4), position
    linear and orientation along the shortest rotation, at `speed_m_s` (rotation-only moves at
    `rot_speed_rad_s`), slowed where a joint would pass its maximum speed.

    Returns a `CartPlanFailure` when an IK point is out of reach or the path crosses a
    singularity (a joint jump of more than `MAX_JOINT_STEP_RAD` between neighbouring points).
    """
    q0 = np.array(q0_rad, dtype=float)
    T0 = flange_frames(robot, q0)[-1]
    p0, R0 = T0[:3, 3], T0[:3, :3]
    dp = T_base_target[:3, 3] - p0
    w = rotation_error(T_base_target[:3, :3], R0)
    length_m, angle = float(np.linalg.norm(dp)), float(np.linalg.norm(w))
    n = max(1, math.ceil(length_m / CART_STEP_M), math.ceil(angle / CART_STEP_RAD))
    waypoints = [q0]
    q = q0
    for k in range(1, n + 1):
        u = k / n
        T = np.eye(4)
        T[:3, 3] = p0 + u * dp
        T[:3, :3] = _rotvec_matrix(u * w) @ R0
        result = solve_flange_pose(robot, T, q)
        if not result.ok:
            return CartPlanFailure(u, "Out of reach")
        if float(np.max(np.abs(result.q_rad - q))) > MAX_JOINT_STEP_RAD:
            return CartPlanFailure(u, "Singularity")
        q = result.q_rad
        waypoints.append(q)
    knots = np.linspace(0.0, 1.0, n + 1)
    duration_at_speed = max(length_m / speed_m_s, angle / rot_speed_rad_s)
    if duration_at_speed <= 0:
        return JointPath(np.stack(waypoints), knots, Trapezoid(0.0, 1.0, 1.0))
    v = 1.0 / duration_at_speed
    a = acc_m_s2 / length_m if length_m > 0 else v * v * 4.0
    qd_max = np.array(robot.qd_max_rad_s)
    return _time_scaled(np.stack(waypoints), knots, v, a, qd_max)


def _rotvec_matrix(w: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of the rotation vector `w` (rad)."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
