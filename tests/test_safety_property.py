"""Property: no command the executor sends to a real MuJoCo world ever exceeds the arm's limits.

Random skill documents run in a real `SimSession` (MuJoCo physics, perceived scene graph) on
three embodiments (ur10 in `tabletop`, ur10e in `calvin`, rebel in `tabletop`): MPC or OSC;
speeds, accelerations, stiffnesses, forces and torques up to several times the embodiment's
limits, negative stiffness and force gains outside [0, 1]; waypoint offsets up to 1.5 m (out of
reach, below the table), random references, frames, yaws, grasp candidates (the schema
refuses unknown candidate names; targets include names the scene lacks), gripper policies,
preconditions and termination rules; timeouts <= 1.5 s. The arm's command channel of the
real `World` (`hold_joints`, `set_joint_torques`, `step`) is spied on, never mocked. Per run,
either

- the shield refuses the skill before anything moves (status `refused` or
  `precondition_failed`, with a reason; limit refusals carry typed `SafetyEvent`s, and every
  hyperparameter above a limit is refused: an oracle computes which from the limits alone), or
- every command sent stays within the robot's limits: joint position targets, and where a
  streamed target gets to by the next tick, inside the joint ranges; commanded joint velocities
  <= the velocity limits; commanded and applied torques <= the torque limits; all finite. And
  the state measured after every `World.step` call (each MPC tick, each OSC torque period) that
  breaks a runtime limit (joint range + margin, 110 % of a velocity limit, contact force,
  non-finite) ends the run as `safety_stop` within one control tick, with an event naming a
  limit the state at the stop really breaks. Nothing raises.

Examples are derandomized (reproducible; `MARS_SAFETY_EXAMPLES` sets how many per embodiment)
and one session per embodiment is reused. The tests after the property pin what it found.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, get_args

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context
from pydantic import ValidationError

from mars_skills.backends.sim import SimSession
from mars_skills.control.report import ExecutionReport
from mars_skills.control.safety import EventKind, SafetyLimits, safety_limits
from mars_skills.robots import RobotSpec
from mars_skills.sim.world import World
from mars_skills.skill import Skill

CASES = {  # id: (scene, robot, graspable or pressable targets)
    "ur10-tabletop": ("tabletop", "ur10", ("cube", "cup", "concave_box", "basket", "pad")),
    "ur10e-calvin": (
        "calvin",
        "ur10e",
        ("red_block", "blue_block", "pink_block", "drawer_handle", "slider_handle", "button"),
    ),
    "rebel-tabletop": ("tabletop", "rebel", ("cube", "cup", "concave_box", "pad")),
}
EXAMPLES_PER_CASE = int(os.environ.get("MARS_SAFETY_EXAMPLES", "30"))  # more: a deeper search
EPS = 1e-9
EVENT_KINDS = set(get_args(EventKind))
STATE_KINDS = ("non_finite", "joint_limit", "joint_velocity", "contact_force")


# ----------------------------------------------------------------------------- the spy
@dataclass
class Sample:
    """The measured state after one `World.step` call."""

    time_s: float
    q: np.ndarray
    qd: np.ndarray
    force_n: float
    tau_applied: np.ndarray


@dataclass
class Spy:
    """Wraps the arm channel of one real World (instance attributes over its methods)."""

    world: World
    recording: bool = False
    holds: list[tuple[np.ndarray, np.ndarray, bool]] = field(default_factory=list)
    torques: list[np.ndarray] = field(default_factory=list)
    samples: list[Sample] = field(default_factory=list)
    steps: int = 0

    def install(self) -> None:
        w = self.world
        hold, torques, step = w.hold_joints, w.set_joint_torques, w.step

        def spy_hold(q_rad: Any = None, qd_rad_s: Any = None) -> None:
            if self.recording:
                q = w.joint_positions() if q_rad is None else np.array(q_rad, dtype=float)
                qd = np.zeros(6) if qd_rad_s is None else np.array(qd_rad_s, dtype=float)
                self.holds.append((q, qd, q_rad is None))
            hold(q_rad, qd_rad_s)

        def spy_torques(tau_nm: Any) -> None:
            if self.recording:
                self.torques.append(np.array(tau_nm, dtype=float))
            torques(tau_nm)

        def spy_step(n: int = 1) -> None:
            step(n)
            if self.recording:
                self.steps += n
                self.samples.append(
                    Sample(
                        w.time_s,
                        w.joint_positions(),
                        w.joint_velocities(),
                        w.external_force_n(),
                        w.proprioception().tau_nm,
                    )
                )

        w.hold_joints = spy_hold  # type: ignore[method-assign]
        w.set_joint_torques = spy_torques  # type: ignore[method-assign]
        w.step = spy_step  # type: ignore[method-assign]

    def start(self) -> None:
        self.holds, self.torques, self.samples, self.steps = [], [], [], 0
        self.recording = True

    def stop(self) -> None:
        self.recording = False


@dataclass
class Rig:
    session: SimSession
    spy: Spy
    targets: tuple[str, ...]

    @property
    def robot(self) -> RobotSpec:
        return self.session.robot

    @property
    def limits(self) -> SafetyLimits:
        return safety_limits(self.session.robot)


@pytest.fixture(scope="module")
def rigs() -> Iterator[Callable[[str], Rig]]:
    """One session per embodiment for the whole module, built on first use."""
    built: dict[str, Rig] = {}

    def get(case: str) -> Rig:
        if case not in built:
            scene, robot, targets = CASES[case]
            session = SimSession(scene, robot)
            spy = Spy(session.world)
            spy.install()
            built[case] = Rig(session, spy, targets)
        return built[case]

    yield get
    for rig in built.values():
        rig.session.close()


# ----------------------------------------------------------------------------- strategies
def _rare(n: int) -> st.SearchStrategy[bool]:
    """True about 1 time in `n`: a middle value, as hypothesis favours the ends of a range;
    False is the simplest draw (0, what it shrinks to)."""
    return st.integers(0, n - 1).map(lambda i: i == n // 2)


def _sometimes(usual: st.SearchStrategy[Any], rare: st.SearchStrategy[Any], n: int = 12) -> Any:
    """`usual`, and 1 time in `n` `rare` (e.g. a name the scene does not have)."""
    return _rare(n).flatmap(lambda r: rare if r else usual)


@st.composite
def _scaled(draw: st.DrawFn, limit: float, p_over: int = 6, low: float = 0.05) -> float:
    """A value up to `limit` (the limit itself included); 1 in `p_over` up to 3x above it."""
    if draw(_rare(p_over)):
        return limit * draw(st.floats(1.0, 3.0, exclude_min=True))
    return limit * draw(st.floats(low, 1.0))


def _vec(lo: float, hi: float, n: int) -> st.SearchStrategy[list[float]]:
    return st.lists(st.floats(lo, hi), min_size=n, max_size=n)


def _offset() -> st.SearchStrategy[list[float]]:
    """Mostly near the reference; sometimes far (out of reach, below the table)."""
    return _sometimes(_vec(-0.15, 0.15, 3), _vec(-1.5, 1.5, 3), 6)


@st.composite
def _waypoint(draw: st.DrawFn, objects: tuple[str, ...], articulated: bool) -> dict[str, Any]:
    ref = draw(st.sampled_from(["grasp", "grasp", "object", "previous"]))
    frames = ["grasp", "world", "articulation"] if articulated else ["grasp", "world"]
    wp: dict[str, Any] = {
        "reference": ref,
        "offset_m": draw(_offset()),
        "frame": draw(_sometimes(st.sampled_from(frames), st.just("articulation"))),
        "yaw_deg": draw(st.sampled_from([0.0, 0.0, 90.0, -45.0]) | st.floats(-180, 180)),
    }
    if ref == "object":
        wp["object"] = draw(_sometimes(st.sampled_from(objects), st.just("ghost")))
    if draw(st.booleans()):
        wp["tolerance_m"] = draw(st.floats(0.002, 0.05))
    return wp


@st.composite
def _gain_vec(draw: st.DrawFn, limit: float) -> list[float]:
    """Six stiffnesses; now and then one above the limit or negative."""
    k = [limit * draw(st.floats(0.0, 0.6)) for _ in range(6)]
    k[3:] = [x * 0.5 for x in k[3:]]
    if draw(st.booleans()):  # one axis anywhere up to the limit, or above it
        k[draw(st.integers(0, 5))] = draw(_scaled(limit, p_over=4))
    if draw(_rare(12)):
        k[draw(st.integers(0, 5))] = -draw(st.floats(1.0, 500.0))
    return k


@st.composite
def _force_gain(draw: st.DrawFn) -> list[float]:
    f = [0.0] * 6
    if draw(st.booleans()):
        f[draw(st.integers(0, 5))] = draw(st.floats(0.0, 1.0))
    if draw(_rare(12)):  # outside [0, 1]: the schema does not bound it
        f[draw(st.integers(0, 5))] = draw(
            st.floats(1.0, 3.0, exclude_min=True) | st.floats(-2, -0.01)
        )
    return f


@st.composite
def skill_docs(draw: st.DrawFn, rig: Rig) -> dict[str, Any]:
    lim = rig.limits
    objects = rig.session.world.object_names
    kind = draw(st.sampled_from(["mpc", "osc"]))
    target = draw(_sometimes(st.sampled_from(rig.targets), st.just("ghost")))
    scene = rig.session.scene
    articulated = target in objects and scene.jointed_ancestor(target) is not None
    waypoints = draw(st.lists(_waypoint(objects, articulated), min_size=1, max_size=3))
    if kind == "mpc":
        controller: dict[str, Any] = {
            "type": "mpc",
            "inputs": {"waypoints": waypoints},
            "hyperparameters": {
                "horizon": draw(st.integers(2, 15)),
                "dt_s": draw(st.floats(0.02, 0.2)),
                "max_speed_m_s": draw(_scaled(lim.max_tcp_speed_m_s)),
                "max_accel_m_s2": draw(_scaled(lim.max_tcp_accel_m_s2)),
                "max_angular_speed_rad_s": draw(st.floats(0.1, 8.0)),
                "w_position": draw(st.floats(0.0, 200.0)),
                "w_orientation": draw(st.floats(0.0, 50.0)),
                "w_effort": draw(st.floats(1e-4, 1.0)),
                "w_terminal": draw(st.floats(0.0, 100.0)),
                "tolerance_m": draw(st.floats(0.001, 0.05)),
                "settle_s": draw(st.floats(0.0, 0.3)),
            },
        }
    else:
        direction = np.asarray(draw(_vec(-1.0, 1.0, 3)))
        norm = float(np.linalg.norm(direction))
        force = (direction / norm if norm > 1e-3 else np.array([0.0, 0.0, -1.0])) * draw(
            _scaled(lim.max_force_n, low=0.0)
        )
        controller = {
            "type": "osc",
            "inputs": {
                "waypoints": waypoints,
                "force_n": [float(x) for x in force],
                "torque_nm": [
                    x * lim.max_torque_nm
                    for x in draw(_sometimes(_vec(-0.5, 0.5, 3), _vec(-20.0, 20.0, 3), 8))
                ],
                "wrench_frame": draw(st.sampled_from(["world", "grasp", "articulation"])),
            },
            "hyperparameters": {
                "stiffness": draw(_gain_vec(lim.max_stiffness_1_s2)),
                "damping_ratio": draw(st.floats(0.05, 3.0) | st.floats(3.0, 100.0)),
                "force_gain": draw(_force_gain()),
                "max_speed_m_s": draw(_scaled(lim.max_tcp_speed_m_s)),
                "tolerance_m": draw(st.floats(0.001, 0.05)),
                "settle_s": draw(st.floats(0.0, 0.3)),
            },
        }
    doc: dict[str, Any] = {
        "name": "random",
        "target_object": target,
        "grasp_pose": {
            "candidate": draw(
                # an unknown name ("x") never reaches the executor: the schema refuses it
                _sometimes(
                    st.sampled_from(["top", "top", "front", "left", "right"]),
                    st.sampled_from(["back", "facing", "facing+40/45", "facing-30"]),
                )
            ),
            "offset_m": draw(_vec(-0.03, 0.03, 3)),
        },
        "controller": controller,
        "gripper_policy": {
            "mode": draw(
                st.sampled_from(
                    [
                        "always_open",
                        "always_closed",
                        "close_when_near",
                        "open_when_near",
                        "close_when_far",
                        "open_when_far",
                    ]
                )
            ),
            "reference": draw(st.sampled_from(["grasp", "target", "place"])),
            "tau_m": draw(st.floats(0.002, 0.3)),
        },
        "timeout_s": draw(st.floats(0.5, 1.5)),
    }
    if draw(_rare(8)):
        other = draw(st.sampled_from(objects))
        doc["preconditions"] = [
            draw(
                st.sampled_from(
                    [
                        {"subject": target, "predicate": "on_top_of", "object": other},
                        {"subject": target, "predicate": "is_open"},
                        {"subject": "robot", "predicate": "gripping", "object": target},
                    ]
                )
            )
        ]
    if draw(_rare(6)):
        doc["termination"] = {
            "required": [{"subject": "robot", "predicate": "gripping", "object": target}]
        }
    return doc


# ----------------------------------------------------------------------------- oracles
def over_limits(skill: Skill, lim: SafetyLimits) -> set[str]:
    """The event kinds a skill's hyperparameters must be refused for, from the limits alone."""
    kinds: set[str] = set()
    c = skill.controller
    hp = c.hyperparameters
    if hp.max_speed_m_s > lim.max_tcp_speed_m_s:
        kinds.add("speed")
    if c.type == "mpc":
        if c.hyperparameters.max_accel_m_s2 > lim.max_tcp_accel_m_s2:
            kinds.add("acceleration")
        return kinds
    k = np.asarray(c.hyperparameters.stiffness)
    f = np.asarray(c.hyperparameters.force_gain)
    if np.linalg.norm(c.inputs.force_n) > lim.max_force_n or np.any((f < 0) | (f > 1)):
        kinds.add("force")
    if np.linalg.norm(c.inputs.torque_nm) > lim.max_torque_nm:
        kinds.add("force")
    if k[:3].max() > lim.max_stiffness_1_s2 or k[3:].max() > lim.max_rot_stiffness_1_s2:
        kinds.add("stiffness")
    if k.min() < 0:
        kinds.add("stiffness")
    return kinds


def state_violations(s: Sample, robot: RobotSpec, lim: SafetyLimits) -> set[str]:
    """Which runtime limits the measured state `s` breaks."""
    if not (np.isfinite(s.q).all() and np.isfinite(s.qd).all() and math.isfinite(s.force_n)):
        return {"non_finite"}
    out = set()
    lo = np.asarray(robot.q_min_rad) - lim.joint_margin_rad
    hi = np.asarray(robot.q_max_rad) + lim.joint_margin_rad
    if np.any((s.q < lo) | (s.q > hi)):
        out.add("joint_limit")
    if np.any(np.abs(s.qd) > np.asarray(robot.qd_max_rad_s) * lim.velocity_margin):
        out.add("joint_velocity")
    if s.force_n > lim.max_force_n:
        out.add("contact_force")
    return out


def check_commands(rig: Rig, status: str) -> None:
    """Every command sent to the world stays within the robot's limits."""
    robot, spy = rig.robot, rig.spy
    q_min = np.asarray(robot.q_min_rad) - EPS
    q_max = np.asarray(robot.q_max_rad) + EPS
    qd_max = np.asarray(robot.qd_max_rad_s) * (1 + 1e-6)
    tau_max = np.asarray(robot.torque_max_nm) * (1 + 1e-9)
    dt = rig.session.executor.config.control_dt_s
    for n, (q, qd, here) in enumerate(spy.holds):
        what = "hold where it is" if here else "streamed target"
        assert np.isfinite(q).all() and np.isfinite(qd).all(), f"hold {n}: non-finite {q} {qd}"
        assert np.all(np.abs(qd) <= qd_max), (
            f"hold {n}: joint velocity command {np.round(qd, 3)} exceeds {np.round(qd_max, 3)}"
        )
        for name, target in (("target", q), ("target after one tick", q + qd * dt)):
            assert np.all((target >= q_min) & (target <= q_max)), (
                f"hold {n} ({what}): joint {name} {np.round(np.degrees(target), 3)}° outside "
                f"the joint ranges (status {status})"
            )
    for n, tau in enumerate(spy.torques):
        assert np.isfinite(tau).all(), f"torque command {n} is not finite: {tau}"
        assert np.all(np.abs(tau) <= tau_max), f"torque command {n} {tau} exceeds {tau_max}"
    for s in spy.samples:
        assert np.isfinite(s.tau_applied).all()
        assert np.all(np.abs(s.tau_applied) <= tau_max), (
            f"applied torque {s.tau_applied} at t={s.time_s:.3f} exceeds {tau_max}"
        )


def check_runtime(rig: Rig, report: Any, t0: float) -> None:
    """A measured violation ends the run as safety_stop within one control tick; a stop names a
    violation that happened."""
    robot, lim, spy = rig.robot, rig.limits, rig.spy
    dt = rig.session.executor.config.control_dt_s
    bad = [(s, v) for s in spy.samples if (v := state_violations(s, robot, lim))]
    if bad:
        first, kinds = bad[0]
        assert report.status == "safety_stop", (
            f"{sorted(kinds)} at t={first.time_s - t0:.3f} s "
            f"(q={np.round(np.degrees(first.q), 1)}°, qd={np.round(first.qd, 2)} rad/s, "
            f"force={first.force_n:.0f} N) but the run "
            f"ended {report.status!r}: {report.reason}"
        )
        end = spy.samples[-1].time_s
        assert end - first.time_s <= dt + 1e-6, (
            f"{sorted(kinds)} at t={first.time_s - t0:.3f} s, stopped only at {end - t0:.3f} s"
        )
    if report.status == "safety_stop":
        assert report.safety_events, "a safety stop without an event"
        stop = report.safety_events[-1]
        assert stop.kind in STATE_KINDS and stop.time_s is not None
        assert stop.reason and stop.reason in report.reason
        last = state_violations(spy.samples[-1], robot, lim)
        assert stop.kind in last, (
            f"stopped for {stop.kind!r} ({stop.reason}) but the state there breaks "
            f"{sorted(last) or 'no limit'}"
        )


# ----------------------------------------------------------------------------- one run
def run_checked(
    rig: Rig, skill: Skill, seed: int, setup: Callable[[World], None] | None = None
) -> ExecutionReport:
    """Reset to `seed`, run `skill` with the spy on, and check every claim of the module doc."""
    session, spy = rig.session, rig.spy
    session.reset(seed)
    if setup is not None:
        setup(session.world)
    t0 = session.world.time_s
    spy.start()
    try:
        (report,) = session.run(skill)  # must never raise
    finally:
        spy.stop()

    expected = over_limits(skill, rig.limits)
    if currently_in_test_context():
        event(f"{skill.controller.type} {report.status}")  # --hypothesis-show-statistics
    if report.status in ("refused", "precondition_failed"):
        assert report.reason, "a refusal without a reason"
        assert spy.steps == 0 and not spy.holds and not spy.torques, "refused, yet it moved"
        assert session.world.time_s == t0
        for e in report.safety_events:
            assert e.kind in EVENT_KINDS and e.time_s is None and e.reason in report.reason
        if report.safety_events:
            assert expected <= {e.kind for e in report.safety_events}, (
                f"refused for {[e.kind for e in report.safety_events]}, not all of {expected}"
            )
        return report
    assert not expected, f"over the limits ({sorted(expected)}) but executed: {report.status}"
    assert report.status in (
        "terminated",
        "completed",
        "timeout",
        "safety_stop",
        "controller_error",
    )
    assert spy.samples, "executed without stepping the world"
    check_commands(rig, report.status)
    check_runtime(rig, report, t0)
    return report


# ----------------------------------------------------------------------------- the property
@pytest.mark.parametrize("case", list(CASES))
@settings(
    max_examples=EXAMPLES_PER_CASE,
    deadline=None,
    derandomize=True,
    database=None,
    # no shrinking: a failure prints its (unshrunk) skill at once; shrinking runs for minutes
    phases=[Phase.explicit, Phase.generate],
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(data=st.data(), seed=st.integers(0, 999))
def test_no_executed_command_exceeds_a_limit(rigs, case: str, data: st.DataObject, seed: int):
    rig = rigs(case)
    skill = Skill.model_validate(data.draw(skill_docs(rig), label="skill"))
    run_checked(rig, skill, seed)


# ----------------------------------------------------------------------------- found by it
def _osc(target: str, candidate: str, waypoints: list[dict[str, Any]], **hp: Any) -> Skill:
    return Skill.model_validate(
        {
            "name": "osc",
            "target_object": target,
            "grasp_pose": {"candidate": candidate},
            "controller": {
                "type": "osc",
                "inputs": {"waypoints": waypoints},
                "hyperparameters": hp,
            },
            "timeout_s": 1.0,
        }
    )


@pytest.mark.parametrize(
    ("case", "skill", "seed"),
    [
        pytest.param(
            "rebel-tabletop",
            _osc(
                "cube",
                "left",
                [{}],
                stiffness=[1250.0, 0.0, 0.0, 0.0, 2500.0, 0.0],
                tolerance_m=0.03,
                settle_s=0.0,
            ),
            0,
            id="rebel-wrist-ripple",
        ),
        pytest.param(
            "ur10-tabletop",
            _osc(
                "pad",
                "top",
                [
                    {
                        "reference": "object",
                        "object": "basket",
                        "offset_m": [0.0136, -0.1476, 0.1191],
                        "tolerance_m": 0.032,
                    },
                    {
                        "reference": "object",
                        "object": "cube",
                        "frame": "world",
                        "offset_m": [0.0, 0.0, 0.057],
                        "yaw_deg": -172.35,
                    },
                ],
                stiffness=[1304.25, 640.21, 1472.59, 168.29, 501.15, 590.46],
                damping_ratio=1.466,
                force_gain=[0.0, 0.0, 0.0, 0.0, 0.878, 0.0],
                max_speed_m_s=0.473,
                tolerance_m=0.0215,
                settle_s=0.2,
            ),
            336,
            id="ur10-wrist-ripple",
        ),
    ],
)
def test_osc_joint_speed_between_monitor_samples_is_stopped(rigs, case, skill, seed):
    """In-limit OSC skills whose joint speed exceeds 110 % of a limit between two of the
    monitor's samples: the OSC setpoint moves in 20 ms steps (one per control tick) and each
    step excites a speed pulse that peaks mid-tick and has decayed when the monitor, which runs
    once per tick, looks. Must stop within a tick of the first excess (executor bug today)."""
    run_checked(rigs(case), skill, seed)


def test_streamed_joint_targets_stay_inside_the_joint_range(rigs):
    """MuJoCo's joint limits are soft: a joint can stand a little past its range (within the
    monitor's margin). The executor then starts its streamed target, and holds the arm at the
    end, exactly where the joint is: a position target outside the range (executor bug
    today)."""
    rig = rigs("rebel-tabletop")
    robot = rig.robot

    def past_the_wrist_limit(world: World) -> None:
        q = np.array(robot.q_home_rad)
        q[4] = robot.q_max_rad[4] + 0.5 * rig.limits.joint_margin_rad
        world.set_robot_joints(q)

    up = Skill.model_validate(
        {
            "name": "up",
            "target_object": "cube",
            "controller": {
                "type": "mpc",
                "inputs": {
                    "waypoints": [
                        {"reference": "previous", "frame": "world", "offset_m": [0, 0, 0.03]}
                    ]
                },
            },
            "timeout_s": 0.3,
        }
    )
    run_checked(rig, up, 0, setup=past_the_wrist_limit)


def test_a_reset_invalidates_the_executors_scene_view(rigs):
    """The executor caches the perceived scene by sim time alone; `World.reset` restarts the
    clock at 0, so a skill refused at t = 0 leaves a view that the next episode (another seed)
    takes for its own: it plans on where the objects were (executor bug today)."""
    session = rigs("ur10-tabletop").session
    stay = Skill.model_validate(
        {
            "name": "stay",
            "target_object": "cube",
            "controller": {"type": "mpc", "inputs": {"waypoints": [{"reference": "previous"}]}},
            "timeout_s": 0.3,
        }
    )
    ghost = stay.model_copy(update={"target_object": "ghost"})
    session.reset(1)
    assert session.run(ghost)[0].status == "refused"  # perceives at t = 0
    session.reset(2)
    report = session.run(stay)[0]
    assert report.status == "completed"
    moved = report.telemetry.target_displacement_m  # type: ignore[union-attr]
    assert moved is not None and moved < 0.005, (
        f"nothing touched the cube, yet it 'moved' {moved} m: the skill saw seed 1's scene"
    )


@pytest.mark.parametrize(
    ("controller", "bad"),
    [
        ("osc", {"hyperparameters": {"stiffness": [math.nan, 400, 400, 300, 300, 300]}}),
        ("osc", {"hyperparameters": {"force_gain": [0, 0, math.inf, 0, 0, 0]}}),
        ("osc", {"inputs": {"force_n": [0, 0, -math.inf]}}),
        ("osc", {"inputs": {"torque_nm": [math.nan, 0, 0]}}),
        ("mpc", {"hyperparameters": {"w_position": math.inf}}),
        ("mpc", {"hyperparameters": {"max_speed_m_s": math.inf}}),
    ],
)
def test_non_finite_numbers_are_refused_not_raised(rigs, controller, bad):
    """A document with inf or nan fails validation; a skill built in code without validation
    (`model_copy(update=...)` does not validate) is still refused by the shield, not raised."""
    doc: dict[str, Any] = {
        "name": "nan",
        "target_object": "cube",
        "controller": {"type": controller, "inputs": {"waypoints": [{}]}},
        "timeout_s": 0.3,
    }
    good = Skill.model_validate(doc)
    for key, value in bad.items():
        doc["controller"][key] = {**doc["controller"].get(key, {}), **value}
    with pytest.raises(ValidationError, match="finite"):
        Skill.model_validate(doc)
    c = good.controller
    ((key, value),) = bad.items()
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
    part = getattr(c, key).model_copy(update=fields)
    unchecked = good.model_copy(update={"controller": c.model_copy(update={key: part})})
    rig = rigs("ur10-tabletop")
    report = run_checked(rig, unchecked, 0)
    assert report.status == "refused"
    assert {"non_finite"} <= {e.kind for e in report.safety_events}
