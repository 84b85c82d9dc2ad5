"""The charts of one run's report: success over trials, and per trial and skill what the
execution reports' telemetry holds.

The telemetry (`control.report.Telemetry`) keeps, per skill, the peak TCP speed and contact
force, samples of both at 10 Hz (`samples`), the gripper's switch times and each termination
check's sim time, wall latency and result; the charts show peaks per skill across a trial,
and per skill the TCP speed and contact force over its sim time and a timeline of gripper
state and checks.
"""

from __future__ import annotations

from mars_skills.report.plots import Axis, Series, chart
from mars_skills.report.run_trace import StepTrace, TrialTrace


def success_chart(trials: tuple[TrialTrace, ...]) -> str | None:
    """Per trial success (bars, 1 = the oracle says success) and the cumulative S_R (line);
    None when no trial was scored."""
    scored = [t for t in trials if t.success is not None]
    if not scored:
        return None
    xs = tuple(float(t.trial) for t in scored)
    ok = tuple(1.0 if t.success else 0.0 for t in scored)
    cumulative = tuple(sum(ok[: i + 1]) / (i + 1) for i in range(len(ok)))
    return chart(
        [
            Series("trial succeeded (1 = yes)", xs, ok, kind="bars", colour="#9ecae1"),
            Series("cumulative S_R", xs, cumulative, kind="line", colour="#d62728"),
        ],
        Axis("trial", integer=True),
        Axis("success / S_R (fraction)", lo=0.0, hi=1.0),
        "Success over trials",
    )


def _executed(trial: TrialTrace) -> list[StepTrace]:
    return [s for s in trial.steps if not s.is_stop and s.telemetry]


def peak_charts(trial: TrialTrace) -> list[str]:
    """Two bar charts over the trial's executed skills (x = step): peak TCP speed (m/s) and
    peak contact force (N). Empty when no skill ran."""
    steps = _executed(trial)
    if not steps:
        return []
    xs = tuple(float(s.step) for s in steps)
    speed = tuple(float(s.telemetry.get("tcp_max_speed_m_s", 0.0)) for s in steps)
    force = tuple(float(s.telemetry.get("peak_contact_force_n", 0.0)) for s in steps)
    return [
        chart(
            [Series("peak TCP speed", xs, speed, kind="bars", colour="#1f77b4")],
            Axis("step", integer=True),
            Axis("peak TCP speed (m/s)"),
            f"Trial {trial.trial}: peak TCP speed per skill",
            width=340,
        ),
        chart(
            [Series("peak contact force", xs, force, kind="bars", colour="#ff7f0e")],
            Axis("step", integer=True),
            Axis("peak contact force (N)"),
            f"Trial {trial.trial}: peak contact force per skill",
            width=340,
        ),
    ]


def gripper_series(step: StepTrace) -> Series | None:
    """The gripper's state over the skill's sim time (1 = closed) from its switch events: the
    state before the first switch is the opposite of that switch; None without a switch."""
    events = step.telemetry.get("gripper_events") or []
    if not events:
        return None
    duration = float(step.report.get("duration_s") or events[-1]["time_s"])
    xs = [0.0]
    ys = [0.0 if events[0]["closed"] else 1.0]
    for e in events:
        xs.append(float(e["time_s"]))
        ys.append(1.0 if e["closed"] else 0.0)
    xs.append(max(duration, xs[-1]))
    ys.append(ys[-1])
    return Series("gripper closed (1) / open (0)", tuple(xs), tuple(ys), kind="step")


def motion_charts(step: StepTrace) -> list[str]:
    """For one executed skill: TCP speed (m/s) and contact force (N) over its sim time, from
    the telemetry's samples; empty for a report without them (older traces)."""
    samples = (step.telemetry or {}).get("samples") or []
    if step.is_stop or len(samples) < 2:
        return []
    ts = tuple(float(x["time_s"]) for x in samples)
    time_axis = Axis("sim time since the skill started (s)", lo=0.0)
    return [
        chart(
            [Series("TCP speed", ts, tuple(float(x["tcp_speed_m_s"]) for x in samples))],
            time_axis,
            Axis("TCP speed (m/s)", lo=0.0),
            f"Step {step.step}: TCP speed",
            width=340,
        ),
        chart(
            [
                Series(
                    "contact force",
                    ts,
                    tuple(float(x["contact_force_n"]) for x in samples),
                    colour="#ff7f0e",
                )
            ],
            time_axis,
            Axis("contact force (N)", lo=0.0),
            f"Step {step.step}: contact force",
            width=340,
        ),
    ]


def timeline_charts(step: StepTrace) -> list[str]:
    """For one executed skill: TCP speed and contact force over time (`motion_charts`), the
    gripper state, each termination check's result (1 = the rule held) and the safety events
    over sim time; and each check's wall latency (ms)."""
    if step.is_stop or not step.telemetry:
        return []
    motion = motion_charts(step)
    checks = step.telemetry.get("termination_checks") or []
    series = []
    gripper = gripper_series(step)
    if gripper is not None:
        series.append(gripper)
    if checks:
        series.append(
            Series(
                "termination check held (1) / not (0)",
                tuple(float(c["time_s"]) for c in checks),
                tuple(1.0 if c["holds"] else 0.0 for c in checks),
                kind="points",
                colour="#2ca02c",
            )
        )
    safety = step.report.get("safety_events") or []
    if safety:
        series.append(
            Series(
                "safety stop",
                tuple(float(e["time_s"]) for e in safety),
                tuple(0.5 for _ in safety),
                kind="points",
                colour="#d62728",
            )
        )
    if not series:
        return motion
    duration = float(step.report.get("duration_s") or 0.0)
    name = step.proposal.get("name", "")
    out = [
        *motion,
        chart(
            series,
            Axis("sim time since the skill started (s)", lo=0.0, hi=duration or None),
            Axis("state (0 / 1)", lo=0.0, hi=1.0),
            f"Step {step.step} ({name}): gripper and termination checks",
            legend=True,
        ),
    ]
    if checks:
        out.append(
            chart(
                [
                    Series(
                        "check latency",
                        tuple(float(c["time_s"]) for c in checks),
                        tuple(float(c["latency_ms"]) for c in checks),
                        kind="points",
                        colour="#9467bd",
                    )
                ],
                Axis("sim time since the skill started (s)", lo=0.0, hi=duration or None),
                Axis("check latency (wall ms)"),
                f"Step {step.step}: termination check latency",
                width=340,
            )
        )
    return out
