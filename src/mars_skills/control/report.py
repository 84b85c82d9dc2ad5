"""What an execution reports: status, duration and telemetry — the monitor's evidence."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from mars_skills.control.safety import SafetyEvent
from mars_skills.scene.relation import Relation
from mars_skills.skill import Skill

ExecutionStatus = Literal[
    "terminated",  # the termination rule held on the scene graph
    "completed",  # every waypoint was reached; the rule (if any) did not hold
    "timeout",  # timeout_s elapsed first
    "safety_stop",  # the runtime monitor stopped the arm
    "refused",  # the shield refused the skill before it ran (limits, workspace, unknown target)
    "precondition_failed",  # a precondition did not hold on the scene graph
    "controller_error",  # a solver failed repeatedly; the arm was stopped
    "link_lost",  # the link to the arm or a camera went down mid-skill (a lab backend)
]


@dataclass(frozen=True)
class GripperEvent:
    time_s: float
    closed: bool
    distance_m: float  # d_t to the policy's reference when it switched


@dataclass(frozen=True)
class TerminationCheck:
    """One check of the skill's termination rule: when (sim s since the skill's start), how
    long perceiving the scene and testing the rule took (wall ms), and whether it held. The
    world waits for a check (physics does not advance during it), so the arm cannot drift
    while perception runs; `latency_ms` is what a real-time backend must hide."""

    time_s: float
    latency_ms: float
    holds: bool


@dataclass(frozen=True)
class TelemetrySample:
    """The arm at one instant of a skill, for plots: sim s since the skill's start, TCP speed
    (m/s), contact force (N), gripper commanded closed."""

    time_s: float
    tcp_speed_m_s: float
    contact_force_n: float
    gripper_closed: bool


SAMPLE_PERIOD_S = 0.1
"""`Telemetry.samples` are taken this often (10 Hz: a 15 s skill keeps 150)."""


@dataclass(frozen=True)
class Telemetry:
    """Summary of what the arm did. Positions in metres (world), times in sim seconds."""

    tcp_start_m: tuple[float, float, float]
    tcp_end_m: tuple[float, float, float]
    tcp_path_length_m: float
    tcp_min_z_m: float
    tcp_max_speed_m_s: float
    peak_contact_force_n: float
    gripper_events: tuple[GripperEvent, ...]
    gripper_holding_at_end: bool
    waypoints_reached: int
    waypoints_total: int
    target_displacement_m: float | None  # target centroid moved (perceived), None if unseen
    controller_failures: int
    solve_time_ms_median: float
    termination_checks: tuple[TerminationCheck, ...] = ()
    samples: tuple[TelemetrySample, ...] = ()  # over time, at SAMPLE_PERIOD_S (plots only)


@dataclass(frozen=True)
class ExecutionReport:
    """The result of running one skill."""

    skill: str
    status: ExecutionStatus
    duration_s: float
    wall_time_s: float
    reason: str
    telemetry: Telemetry | None = None
    safety_events: tuple[SafetyEvent, ...] = ()
    termination_missing: tuple[Relation, ...] = ()
    termination_violated: tuple[Relation, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status in ("terminated", "completed")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["safety_events"] = [
            {"kind": e.kind, "reason": e.reason, "time_s": e.time_s} for e in self.safety_events
        ]
        d["termination_missing"] = [str(r) for r in self.termination_missing]
        d["termination_violated"] = [str(r) for r in self.termination_violated]
        return d


def step_succeeded(skill: Skill, report: ExecutionReport) -> bool:
    """As the executor sees it: the rule held, or the motion completed and there was no rule."""
    has_rule = bool(skill.termination.required or skill.termination.forbidden)
    return report.status == "terminated" or (report.status == "completed" and not has_rule)
