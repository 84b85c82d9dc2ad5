"""The safety shield: refuse unsafe skills before they run, stop unsafe motion while it runs.

Every refusal or stop is a `SafetyEvent` with a reason the monitor can read; none raises.
Limits derive from the embodiment (`safety_limits`), so one skill document is judged against
the arm it is about to run on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mars_skills.robots import RobotSpec
from mars_skills.skill import MPCController, OSCController, Skill

EventKind = Literal[
    "workspace",
    "below_support",
    "speed",
    "acceleration",
    "force",
    "stiffness",
    "joint_limit",
    "joint_velocity",
    "contact_force",
    "non_finite",
    "link_lost",  # the link to the arm or its camera went down; the controller stops the arm
]


@dataclass(frozen=True)
class SafetyEvent:
    """One refusal (before execution) or stop (during it)."""

    kind: EventKind
    reason: str
    time_s: float | None = None  # None: refused before execution

    def __str__(self) -> str:
        when = "refused" if self.time_s is None else f"stopped at t={self.time_s:.2f} s"
        return f"{when}: {self.reason}"


@dataclass(frozen=True)
class SafetyLimits:
    """Per-embodiment limits. TCP speeds in m/s, forces in N, torques in N·m; OSC stiffness in
    1/s² (per unit of task-space inertia, see `OSCHyperparameters`)."""

    max_tcp_speed_m_s: float
    max_tcp_accel_m_s2: float
    max_force_n: float
    max_torque_nm: float
    max_stiffness_1_s2: float
    max_rot_stiffness_1_s2: float
    reach_m: float
    joint_margin_rad: float = math.radians(0.5)
    velocity_margin: float = 1.1


def safety_limits(robot: RobotSpec) -> SafetyLimits:
    """Limits from the arm's facts: speed from joint speeds × reach, force from payload."""
    speed = min(1.0, 0.8 * min(robot.qd_max_rad_s[:3]) * robot.reach_m)
    force = robot.payload_kg * 9.81 * 1.5 + 50.0
    return SafetyLimits(
        max_tcp_speed_m_s=speed,
        max_tcp_accel_m_s2=4.0 * speed,
        max_force_n=force,
        # the force at a 10 cm lever, and no more than half of what the weakest wrist joint has
        max_torque_nm=min(0.1 * force, 0.5 * min(robot.torque_max_nm[3:])),
        max_stiffness_1_s2=2500.0,  # 1/s²: natural frequency up to 50 rad/s
        max_rot_stiffness_1_s2=2500.0,
        reach_m=robot.reach_m,
    )


def check_skill_limits(skill: Skill, limits: SafetyLimits) -> list[SafetyEvent]:
    """Gains, forces and speeds of a skill against the embodiment's limits."""
    events: list[SafetyEvent] = []
    c = skill.controller
    # the schema leaves vectors (gains, wrench) unbounded and accepts inf: a non-finite number
    # would reach the controllers, whose constructors raise on it (or the solver fails)
    numbers = {**c.hyperparameters.model_dump(), **c.inputs.model_dump(exclude={"waypoints"})}
    for name, value in numbers.items():
        values = np.ravel(np.asarray(value))
        if values.dtype.kind == "f" and not np.all(np.isfinite(values)):
            events.append(SafetyEvent("non_finite", f"{name} {values.tolist()} is not finite"))
    if isinstance(c, MPCController):
        hp = c.hyperparameters
        if hp.max_speed_m_s > limits.max_tcp_speed_m_s:
            events.append(
                SafetyEvent(
                    "speed",
                    f"max_speed_m_s {hp.max_speed_m_s:g} exceeds the "
                    f"arm's {limits.max_tcp_speed_m_s:.2f} m/s",
                )
            )
        if hp.max_accel_m_s2 > limits.max_tcp_accel_m_s2:
            events.append(
                SafetyEvent(
                    "acceleration",
                    f"max_accel_m_s2 {hp.max_accel_m_s2:g} "
                    f"exceeds the arm's {limits.max_tcp_accel_m_s2:.2f} m/s²",
                )
            )
    elif isinstance(c, OSCController):
        hp2 = c.hyperparameters
        gain = np.asarray(hp2.force_gain, dtype=float)
        if np.any((gain < 0.0) | (gain > 1.0)):  # OSCGains accepts only [0, 1]
            events.append(
                SafetyEvent(
                    "force", f"force_gain {list(hp2.force_gain)} must lie in [0, 1] on every axis"
                )
            )
        if min(hp2.stiffness) < 0.0:  # negative feedback pushes away from the target
            events.append(
                SafetyEvent("stiffness", f"stiffness {list(hp2.stiffness)} must be ≥ 0 1/s²")
            )
        force = float(np.linalg.norm(c.inputs.force_n))
        if force > limits.max_force_n:
            events.append(
                SafetyEvent(
                    "force",
                    f"force_n magnitude {force:.1f} N exceeds the arm's {limits.max_force_n:.0f} N",
                )
            )
        torque = float(np.linalg.norm(c.inputs.torque_nm))
        if torque > limits.max_torque_nm:
            events.append(
                SafetyEvent(
                    "force",
                    f"torque_nm magnitude {torque:.1f} N·m exceeds the arm's "
                    f"{limits.max_torque_nm:.1f} N·m",
                )
            )
        if max(hp2.stiffness[:3]) > limits.max_stiffness_1_s2:
            events.append(
                SafetyEvent(
                    "stiffness",
                    f"translational stiffness "
                    f"{max(hp2.stiffness[:3]):g} 1/s² exceeds "
                    f"{limits.max_stiffness_1_s2:g} 1/s²",
                )
            )
        if max(hp2.stiffness[3:]) > limits.max_rot_stiffness_1_s2:
            events.append(
                SafetyEvent(
                    "stiffness",
                    f"rotational stiffness "
                    f"{max(hp2.stiffness[3:]):g} 1/s² exceeds "
                    f"{limits.max_rot_stiffness_1_s2:g} 1/s²",
                )
            )
        if hp2.max_speed_m_s > limits.max_tcp_speed_m_s:
            events.append(
                SafetyEvent(
                    "speed",
                    f"max_speed_m_s {hp2.max_speed_m_s:g} exceeds the "
                    f"arm's {limits.max_tcp_speed_m_s:.2f} m/s",
                )
            )
    return events


def check_targets(
    targets: Sequence[np.ndarray],
    p_world_shoulder: np.ndarray,
    z_min_m: float,
    limits: SafetyLimits,
) -> list[SafetyEvent]:
    """Each target TCP pose (4, 4) must be within reach and not below the support surface."""
    events: list[SafetyEvent] = []
    for i, T in enumerate(targets):
        p = T[:3, 3]
        if not np.all(np.isfinite(T)):
            events.append(SafetyEvent("non_finite", f"waypoint {i} is not finite"))
            continue
        dist = float(np.linalg.norm(p - p_world_shoulder))
        if dist > limits.reach_m:
            events.append(
                SafetyEvent(
                    "workspace",
                    f"waypoint {i} at {np.round(p, 3).tolist()} "
                    f"is {dist:.2f} m from the shoulder; reach is "
                    f"{limits.reach_m:.2f} m",
                )
            )
        if p[2] < z_min_m:
            events.append(
                SafetyEvent(
                    "below_support",
                    f"waypoint {i} at z={p[2]:.3f} m is below "
                    f"the support surface (z ≥ {z_min_m:.3f} m)",
                )
            )
    return events


@dataclass
class RuntimeMonitor:
    """Checks the arm's state (each control tick, and each torque period under OSC); returns
    the first violation as a stop event."""

    robot: RobotSpec
    limits: SafetyLimits

    def __post_init__(self) -> None:
        margin = self.limits.joint_margin_rad
        self._lo = np.asarray(self.robot.q_min_rad, dtype=float) - margin
        self._hi = np.asarray(self.robot.q_max_rad, dtype=float) + margin
        self._vmax = np.asarray(self.robot.qd_max_rad_s, dtype=float) * self.limits.velocity_margin

    def check(
        self, time_s: float, q: np.ndarray, qd: np.ndarray, contact_force_n: float
    ) -> SafetyEvent | None:
        # runs every control tick (every torque period under OSC): array methods, which
        # cost less than numpy's module functions on six numbers
        if not (np.isfinite(q).all() and np.isfinite(qd).all() and math.isfinite(contact_force_n)):
            return SafetyEvent("non_finite", "the arm's state is not finite", time_s)
        outside = (q < self._lo) | (q > self._hi)
        if outside.any():
            j = int(np.flatnonzero(outside)[0])
            return SafetyEvent(
                "joint_limit",
                f"joint {j + 1} at {math.degrees(q[j]):.1f}° is outside its limits",
                time_s,
            )
        fast = np.abs(qd) > self._vmax
        if fast.any():
            j = int(np.flatnonzero(fast)[0])
            return SafetyEvent(
                "joint_velocity",
                f"joint {j + 1} moves at "
                f"{math.degrees(abs(qd[j])):.0f}°/s, limit "
                f"{math.degrees(self.robot.qd_max_rad_s[j]):.0f}°/s",
                time_s,
            )
        if contact_force_n > self.limits.max_force_n:
            return SafetyEvent(
                "contact_force",
                f"contact force {contact_force_n:.0f} N exceeds {self.limits.max_force_n:.0f} N",
                time_s,
            )
        return None
