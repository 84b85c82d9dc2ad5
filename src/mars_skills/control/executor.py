"""The executor: runs one skill on its model-based controller until termination or timeout.

Per control tick (`control_dt_s`, 50 Hz by default) it reads proprioception, updates the
controller, applies the gripper policy, and asks the runtime safety monitor. MPC replans a
horizon of SE(3) waypoints every `mpc_period_s`; IK turns the reference pose into joint targets
the arm's joint controller tracks. OSC computes joint torques every `osc_period_s`. The
termination rule is checked on the perceived scene graph every `check_period_s` and when the
motion completes; and shortly after each waypoint is reached or the gripper switches, when
the scene is most likely to have changed (perceiving costs more than controlling). Nothing
here reads simulator ground truth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.backends.protocol import Arm
from mars_skills.control.arm_model import ArmModel
from mars_skills.control.gripper import GripperLatch
from mars_skills.control.ik import ArmIK, IKConfig
from mars_skills.control.mpc import MPCConfig, MPCStatus, PoseMPC
from mars_skills.control.osc import OSCGains, OSCStatus, osc_torques
from mars_skills.control.report import (
    SAMPLE_PERIOD_S,
    ExecutionReport,
    ExecutionStatus,
    GripperEvent,
    Telemetry,
    TelemetrySample,
    TerminationCheck,
)
from mars_skills.control.safety import (
    EventKind,
    RuntimeMonitor,
    SafetyEvent,
    check_skill_limits,
    check_targets,
    safety_limits,
)
from mars_skills.control.scene_view import Box, SceneView
from mars_skills.control.se3 import pose_at, rotation_angle, slerp
from mars_skills.control.targets import (
    TargetError,
    articulation_frame,
    canonical_grasp,
    grasp_frame,
    resolve_waypoints,
)
from mars_skills.control.termination import check_termination
from mars_skills.control.tool_frame import ToolFrameAdapter
from mars_skills.errors import LinkLost
from mars_skills.scene.relation import Relation
from mars_skills.sim.scene_spec import SceneSpec
from mars_skills.skill import MPCController, OSCController, Skill

Observe = Callable[[bool], SceneView]
"""observe(colour) → the perceived scene now; with colour=False the source may skip colour
images, so the view has no light states (is_on / is_off) but is cheaper to perceive."""

LIGHT_PREDICATES = frozenset({"is_on", "is_off"})


def _needs_colour(relations: Sequence[Relation]) -> bool:
    return any(r.predicate in LIGHT_PREDICATES for r in relations)


@dataclass(frozen=True)
class ExecutorConfig:
    control_dt_s: float = 0.02
    mpc_period_s: float = 0.1
    osc_period_s: float = 0.004
    check_period_s: float = 2.0
    event_check_delay_s: float = 0.3  # check again this long after a waypoint or gripper event
    max_controller_failures: int = 10
    orientation_tolerance_rad: float = math.radians(5.0)
    mpc_jit: bool = False  # MPCConfig.jit: compile the MPC to C (~10 CPU-s once per process)


@dataclass
class _Trace:
    """Running telemetry of one execution."""

    p_start: np.ndarray
    p_last: np.ndarray
    path_m: float = 0.0
    min_z_m: float = math.inf
    max_speed_m_s: float = 0.0
    peak_force_n: float = 0.0
    failures: int = 0

    def add(self, p: np.ndarray, speed: float, force: float) -> None:
        self.path_m += float(np.linalg.norm(p - self.p_last))
        self.p_last = p
        self.min_z_m = min(self.min_z_m, float(p[2]))
        self.max_speed_m_s = max(self.max_speed_m_s, speed)
        self.peak_force_n = max(self.peak_force_n, force)


@dataclass
class _Outcome:
    """How the control loop ended."""

    status: ExecutionStatus
    reason: str
    trace: _Trace
    reached: int
    gripper_events: list[GripperEvent]
    missing: tuple[Relation, ...] = ()
    violated: tuple[Relation, ...] = ()
    events: list[SafetyEvent] = field(default_factory=list)
    solve_ms: list[float] = field(default_factory=list)
    checks: list[TerminationCheck] = field(default_factory=list)
    samples: list[TelemetrySample] = field(default_factory=list)


@dataclass
class _Plan:
    """The latest plan: MPC's horizon of poses, or OSC's segment start pose (`poses`)."""

    t: float = -math.inf
    poses: np.ndarray | None = None
    i: int = -1


Tick = Callable[[int, np.ndarray, np.ndarray, np.ndarray], bool]


def _vec3(p: np.ndarray) -> tuple[float, float, float]:
    return (round(float(p[0]), 4), round(float(p[1]), 4), round(float(p[2]), 4))


class Executor:
    """Runs skills on one arm (`backend`: any `backends.protocol.Arm`, a simulated world or a
    lab arm). `observe()` returns the perceived scene view; `scene` is the scene file's
    declarations (the joint axes of its jointed parts)."""

    def __init__(
        self,
        backend: Arm,
        observe: Observe,
        config: ExecutorConfig | None = None,
        scene: SceneSpec | None = None,
    ) -> None:
        self.backend = backend
        self.scene = scene
        self.observe = observe
        self.config = config or ExecutorConfig()
        T_base = backend.T_world_base
        self.arm = ArmModel.from_pose(backend.robot, T_base)
        # commands at 80 % of the joint speed limits leave room for the joint controller's
        # transients under the safety monitor's 110 % stop
        # (streaming: tolerances far below the waypoint tolerance, or a reference a few mm away
        # counts as reached and the arm stalls short of it)
        self.ik = ArmIK(
            self.arm,
            IKConfig(
                dt_s=self.config.control_dt_s,
                velocity_scale=0.8,
                position_tolerance_m=1e-5,
                orientation_tolerance_rad=1e-4,
            ),
        )
        self.limits = safety_limits(backend.robot)
        self.monitor = RuntimeMonitor(backend.robot, self.limits)
        self.adapter = ToolFrameAdapter.for_robot(backend.robot)
        self.p_world_shoulder = (
            T_base[:3, :3] @ np.array([0.0, 0.0, backend.robot.dh[0].d_m]) + T_base[:3, 3]
        )
        self._n_phys = max(1, round(self.config.control_dt_s / backend.timestep_s))
        self._on_tick: Callable[[], None] | None = None
        self._cached: tuple[Hashable, bool, SceneView] | None = None

    # ------------------------------------------------------------------ public
    def run(self, skill: Skill, on_tick: Callable[[], None] | None = None) -> ExecutionReport:
        """Execute `skill`; never raises for what the skill or the scene does wrong.

        `on_tick` is called after every control tick (e.g. to record video frames). A link that
        goes down (`LinkLost` from a lab arm or camera) ends the skill with status `link_lost`
        and a `link_lost` safety event; the controller's own watchdog stops the arm."""
        wall0 = time.perf_counter()
        t0 = self.backend.time_s
        try:
            return self._run(skill, on_tick, wall0, t0)
        except LinkLost as e:
            event = SafetyEvent("link_lost", str(e), round(time.perf_counter() - wall0, 4))
            return ExecutionReport(
                skill=skill.name,
                status="link_lost",
                reason=f"the link went down mid-skill: {e}",
                duration_s=round(time.perf_counter() - wall0, 4),
                wall_time_s=round(time.perf_counter() - wall0, 4),
                safety_events=(event,),
            )

    def _run(
        self, skill: Skill, on_tick: Callable[[], None] | None, wall0: float, t0: float
    ) -> ExecutionReport:
        self._on_tick = on_tick
        if isinstance(skill.controller, OSCController) and not self.backend.torque_mode:
            return self._refuse(
                skill,
                "refused",
                f"the {self.backend.robot.name} backend has no torque mode, which operational-"
                "space control needs; use an mpc controller (joint targets) instead",
            )
        view0 = self._view(colour=_needs_colour(skill.preconditions))
        pre = self._prepare(skill, view0)
        if isinstance(pre, ExecutionReport):
            return pre
        targets, p_grasp, target_centroid0 = pre
        if isinstance(skill.controller, MPCController):
            out = self._run_mpc(skill, targets, p_grasp, t0)
        else:
            out = self._run_osc(skill, targets, p_grasp, t0)
        self.backend.hold_joints(self._q_in_range())
        # the target's displacement needs boxes only; with colour this view is also the
        # scene graph the caller perceives next (a simulated session perceives once per state)
        view1 = self._view(colour=True)
        displacement = None
        if skill.target_object in view1.boxes:
            moved = view1.boxes[skill.target_object].centroid_m - target_centroid0
            displacement = round(float(np.linalg.norm(moved)), 4)
        tr = out.trace
        telemetry = Telemetry(
            tcp_start_m=_vec3(tr.p_start),
            tcp_end_m=_vec3(tr.p_last),
            tcp_path_length_m=round(tr.path_m, 4),
            tcp_min_z_m=round(tr.min_z_m, 4),
            tcp_max_speed_m_s=round(tr.max_speed_m_s, 4),
            peak_contact_force_n=round(tr.peak_force_n, 2),
            gripper_events=tuple(out.gripper_events),
            gripper_holding_at_end=self.backend.gripper_state().holding,
            waypoints_reached=out.reached,
            waypoints_total=len(targets),
            target_displacement_m=displacement,
            controller_failures=tr.failures,
            solve_time_ms_median=round(float(np.median(out.solve_ms)), 3) if out.solve_ms else 0.0,
            termination_checks=tuple(out.checks),
            samples=tuple(out.samples),
        )
        return ExecutionReport(
            skill=skill.name,
            status=out.status,
            reason=out.reason,
            duration_s=round(self.backend.time_s - t0, 4),
            wall_time_s=round(time.perf_counter() - wall0, 4),
            telemetry=telemetry,
            safety_events=tuple(out.events),
            termination_missing=out.missing,
            termination_violated=out.violated,
        )

    def home(self, speed_rad_s: float = 0.6, timeout_s: float = 10.0) -> bool:
        """Move the arm back to its home posture along a straight joint-space path (what an
        operator does after a stop); True once there. The runtime monitor still watches."""
        w = self.backend
        q0 = w.joint_positions()
        q1 = np.asarray(w.robot.q_home_rad, float)
        duration = max(float(np.max(np.abs(q1 - q0))) / speed_rad_s, self.config.control_dt_s)
        t0 = w.time_s
        while w.time_s - t0 < min(duration, timeout_s):
            s = min(1.0, (w.time_s - t0 + self.config.control_dt_s) / duration)
            q_now = self._q_in_range()
            target = q0 + s * (q1 - q0)
            w.hold_joints(q_now, (target - q_now) / self.config.control_dt_s)
            w.step(self._n_phys)
        w.hold_joints(q1)
        w.step(round(0.3 / w.timestep_s))
        return bool(np.max(np.abs(w.joint_positions() - q1)) < 0.05)

    def _q_in_range(self) -> np.ndarray:
        """The measured joints clipped into their range: MuJoCo's limits are soft, so a joint
        can sit a hair outside, and a target there would command past the limit."""
        return np.clip(self.backend.joint_positions(), self.arm.q_min_rad, self.arm.q_max_rad)

    def _view(self, colour: bool = True) -> SceneView:
        """The perceived scene now, perceived once per instant and state of the world (and
        again only if colour is asked for and the last view had none). Colour costs a render
        pass per camera and is needed only for light states."""
        key = self.backend.state_key()  # time alone repeats: a clock restarts after a reset
        c = self._cached
        if c is None or c[0] != key or (colour and not c[1]):
            self._cached = c = (key, colour, self.observe(colour))
        return c[2]

    # ------------------------------------------------------------------ shield
    def _refuse(
        self,
        skill: Skill,
        status: ExecutionStatus,
        reason: str,
        events: list[SafetyEvent] | None = None,
    ) -> ExecutionReport:
        return ExecutionReport(
            skill=skill.name,
            status=status,
            reason=reason,
            duration_s=0.0,
            wall_time_s=0.0,
            safety_events=tuple(events or ()),
        )

    def _prepare(
        self, skill: Skill, view: SceneView
    ) -> ExecutionReport | tuple[list[np.ndarray], np.ndarray, np.ndarray]:
        target = skill.target_object
        if target not in view.boxes:
            return self._refuse(
                skill,
                "refused",
                f"target object {target!r} is not in the scene "
                f"graph; seen: {', '.join(sorted(view.boxes)) or '(nothing)'}",
            )
        missing = [r for r in skill.preconditions if r not in view.relations]
        if missing:
            return self._refuse(
                skill,
                "precondition_failed",
                "preconditions do not hold: " + "; ".join(str(r) for r in missing),
            )
        events = check_skill_limits(skill, self.limits)
        node = view.boxes[target]
        cand = skill.grasp_pose.candidate
        p_base = self.backend.T_world_base[:3, 3]
        try:
            T_grasp = view.grasps.get((target, cand))
            if T_grasp is None:
                T_grasp = grasp_frame(node, cand, p_base)
            T_grasp = canonical_grasp(T_grasp, p_base)
            T_grasp = self._deepen(T_grasp, node)
            p_tcp, _ = self.backend.tcp_pose()
            axis = self._articulation_axis(target)
            targets = resolve_waypoints(
                skill.controller.inputs.waypoints,
                skill.grasp_pose,
                T_grasp,
                dict(view.boxes),
                p_tcp,
                axis,
            )
        except TargetError as e:
            return self._refuse(skill, "refused", str(e))
        refs = [target] + [w.object for w in skill.controller.inputs.waypoints if w.object]
        z_min = (
            min(
                float(view.boxes[n].centroid_m[2] - view.boxes[n].extents_m[2] / 2)
                for n in refs
                if n in view.boxes
            )
            - 0.02
        )
        events += check_targets(targets, self.p_world_shoulder, z_min, self.limits)
        if events:
            return self._refuse(skill, "refused", "; ".join(e.reason for e in events), events)
        p_now, R_now = self.backend.tcp_pose()
        targets = self.adapter.to_tcp(targets, R_now, self._base_turn(p_now, targets[0][:3, 3]))
        p_grasp = T_grasp[:3, 3] + T_grasp[:3, :3] @ np.asarray(skill.grasp_pose.offset_m)
        return targets, p_grasp, np.asarray(node.centroid_m, float).copy()

    def _base_turn(self, p_from: np.ndarray, p_to: np.ndarray) -> float:
        """How far (rad, about world z) the bearing from the arm's base turns from `p_from`
        to `p_to`, in (-pi, pi]."""
        b = self.backend.T_world_base[:3, 3]
        turn = math.atan2(p_to[1] - b[1], p_to[0] - b[0]) - math.atan2(
            p_from[1] - b[1], p_from[0] - b[0]
        )
        return (turn + math.pi) % (2 * math.pi) - math.pi

    def _deepen(self, T_grasp: np.ndarray, node: Box) -> np.ndarray:
        """Move the grasp point into the object by the gripper's grasp depth."""
        approach = T_grasp[:3, 2]
        R_box = Rotation.from_euler("z", node.yaw_rad).as_matrix()
        depth_along = float(np.abs(R_box.T @ approach) @ np.asarray(node.extents_m, float))
        T = T_grasp.copy()
        T[:3, 3] += approach * self.adapter.grasp_depth(depth_along)
        return T

    def _articulation_axis(self, name: str) -> np.ndarray | None:
        """Opening direction of the joint that moves `name` (its own or an ancestor's), from
        the scene file's map; None if nothing moves it or the map does not know it."""
        scene = self.scene
        if scene is None or name not in {o.name for o in scene.objects}:
            return None
        jointed = scene.jointed_ancestor(name)
        return None if jointed is None else np.asarray(scene.joint_axis_world(jointed))

    # ------------------------------------------------------------------ shared per-tick work
    def _reference_point(
        self, skill: Skill, targets: list[np.ndarray], p_grasp: np.ndarray, view: SceneView
    ) -> np.ndarray:
        ref = skill.gripper_policy.reference
        if ref == "grasp":
            return p_grasp
        if ref == "place":  # the place point: the last waypoint placed relative to an object
            wps = skill.controller.inputs.waypoints
            idx = [i for i, w in enumerate(wps) if w.reference == "object"]
            return targets[idx[-1] if idx else -1][:3, 3]
        box = view.boxes.get(skill.target_object)
        return p_grasp if box is None else np.asarray(box.centroid_m, float)

    def _run_loop(
        self,
        skill: Skill,
        targets: list[np.ndarray],
        p_grasp: np.ndarray,
        t0: float,
        tick: Tick,
        tolerance_m: float,
        settle_s: float,
    ) -> _Outcome:
        """The loop both controllers share. `tick(i, p, R, v)` advances physics one control
        period toward waypoint i and returns False on a controller failure."""
        w, cfg = self.backend, self.config
        latch = GripperLatch(skill.gripper_policy)
        closed = latch.initial_closed()
        w.set_gripper_closed(closed)
        ref_point = self._reference_point(skill, targets, p_grasp, self._view(colour=False))
        rule = skill.termination
        rule_colour = _needs_colour((*rule.required, *rule.forbidden))
        p, R = w.tcp_pose()
        out = _Outcome("timeout", "", _Trace(p_start=p.copy(), p_last=p.copy()), 0, [])
        i, settle_since, next_check = 0, None, t0 + cfg.check_period_s
        has_rule = bool(skill.termination.required or skill.termination.forbidden)
        waypoints = skill.controller.inputs.waypoints

        def end(status: ExecutionStatus, reason: str) -> _Outcome:
            out.status, out.reason, out.reached = status, reason, i
            return out

        while True:
            t = w.time_s
            if t - t0 >= skill.timeout_s:
                return end(
                    "timeout",
                    f"timeout after {skill.timeout_s:g} s at waypoint "
                    f"{min(i + 1, len(targets))} of {len(targets)}",
                )
            p, R = w.tcp_pose()
            q, qd = w.joint_positions(), w.joint_velocities()
            v = self.arm.jacobian(q)[:3] @ qd
            d = float(np.linalg.norm(p - ref_point))
            want = latch.closed(d)
            if want != closed:
                closed = want
                w.set_gripper_closed(closed)
                out.gripper_events.append(GripperEvent(round(t - t0, 4), closed, round(d, 4)))
                next_check = min(next_check, t + cfg.event_check_delay_s)
            if not tick(min(i, len(targets) - 1), p, R, v):
                out.trace.failures += 1
                if out.trace.failures > cfg.max_controller_failures:
                    return end(
                        "controller_error", f"the controller failed {out.trace.failures} times"
                    )
            if self._on_tick is not None:
                self._on_tick()
            force = w.external_force_n()
            p2, R2 = w.tcp_pose()
            out.trace.add(p2, float(np.linalg.norm(v)), force)
            if w.time_s - t0 >= len(out.samples) * SAMPLE_PERIOD_S:
                out.samples.append(
                    TelemetrySample(
                        round(w.time_s - t0, 3),
                        round(float(np.linalg.norm(v)), 4),
                        round(force, 2),
                        closed,
                    )
                )
            stop = self.monitor.check(
                w.time_s - t0, w.joint_positions(), w.joint_velocities(), force
            )
            fault = w.fault()
            if stop is None and fault is not None:
                kind: EventKind = "joint_limit" if fault.kind == "joint_limit" else "contact_force"
                stop = SafetyEvent(kind, fault.reason, round(w.time_s - t0, 4))
            if stop is not None:
                out.events.append(stop)
                return end("safety_stop", stop.reason)
            if i < len(targets):
                goal = targets[i]
                tol = waypoints[i].tolerance_m or tolerance_m
                near = (
                    np.linalg.norm(p2 - goal[:3, 3]) < tol
                    and rotation_angle(R2, goal[:3, :3]) < cfg.orientation_tolerance_rad
                )
                # a guarded move: a grasp waypoint is done once the gripper holds something
                if closed and waypoints[i].reference == "grasp" and w.gripper_state().holding:
                    near = True
                last = i == len(targets) - 1
                if near and (not last or w.time_s - (settle_since or w.time_s) >= settle_s):
                    i += 1
                    next_check = min(next_check, w.time_s + cfg.event_check_delay_s)
                elif near:
                    settle_since = w.time_s if settle_since is None else settle_since
                else:
                    settle_since = None
            done = i >= len(targets)
            if has_rule and (done or w.time_s >= next_check):
                next_check = w.time_s + cfg.check_period_s
                wall = time.perf_counter()
                verdict = check_termination(
                    skill.termination, self._view(colour=rule_colour).relations
                )
                out.checks.append(
                    TerminationCheck(
                        round(w.time_s - t0, 4),
                        round(1000 * (time.perf_counter() - wall), 2),
                        verdict.terminate,
                    )
                )
                out.missing, out.violated = verdict.missing, verdict.violated
                if verdict.terminate:
                    return end("terminated", "the termination rule holds")
            if done:
                reason = "motion complete"
                if has_rule:
                    reason += "; termination rule not met: " + "; ".join(
                        [f"missing {r}" for r in out.missing]
                        + [f"violated {r}" for r in out.violated]
                    )
                return end("completed", reason)

    # ------------------------------------------------------------------ MPC
    def _run_mpc(
        self, skill: Skill, targets: list[np.ndarray], p_grasp: np.ndarray, t0: float
    ) -> _Outcome:
        c = skill.controller
        assert isinstance(c, MPCController)
        hp = c.hyperparameters
        lo = self.p_world_shoulder - self.limits.reach_m
        hi = self.p_world_shoulder + self.limits.reach_m
        # floor of the workspace just under the lowest target, on a 5 cm grid (once needed
        # to share compiled solvers; bounds are solver inputs now, the grid is kept because
        # the reference skills were measured with it)
        lo[2] = math.floor((min(T[2, 3] for T in targets) - 0.05) / 0.05) * 0.05
        mpc = PoseMPC(  # its compiled solver is cached per process (see control/mpc.py)
            MPCConfig(
                horizon=hp.horizon,
                dt_s=hp.dt_s,
                max_speed_m_s=hp.max_speed_m_s,
                max_accel_m_s2=hp.max_accel_m_s2,
                max_angular_speed_rad_s=hp.max_angular_speed_rad_s,
                w_position=hp.w_position,
                w_orientation=hp.w_orientation,
                w_effort=hp.w_effort,
                workspace_min_m=tuple(lo),
                workspace_max_m=tuple(hi),
                jit=self.config.mpc_jit,
            )
        )
        cfg, w = self.config, self.backend
        plan = _Plan()
        solve_ms: list[float] = []

        def tick(i: int, p: np.ndarray, R: np.ndarray, v: np.ndarray) -> bool:
            ok = True
            t = w.time_s
            if plan.i != i or t - plan.t >= cfg.mpc_period_s - 1e-9:
                goal = targets[i]
                # the measured TCP speed may exceed the plan's bound for a moment (a fast wrist
                # turn swings the tool): start the plan from the nearest feasible velocity
                v0 = np.clip(v, -hp.max_speed_m_s, hp.max_speed_m_s)
                res = mpc.solve(p, v0, R, goal[:3, 3], goal[:3, :3])
                solve_ms.append(1000 * res.solve_time_s)
                T_now = np.eye(4)
                T_now[:3, :3], T_now[:3, 3] = R, p
                if res.status == MPCStatus.SOLVED:
                    plan.t, plan.i = t, i
                    plan.poses = np.concatenate([T_now[None], np.asarray(res.waypoints)])
                else:
                    ok = False
                    if plan.poses is None or plan.i != i:
                        plan.t, plan.poses, plan.i = t, np.asarray([T_now, goal]), i
            ref = pose_at(np.asarray(plan.poses), hp.dt_s, t - plan.t + cfg.control_dt_s)
            q_now = self._q_in_range()
            step = self.ik.step(q_now, ref)
            # stream the step as a joint trajectory: from here to the IK target in one tick
            w.hold_joints(q_now, (step.q_rad - q_now) / cfg.control_dt_s)
            w.step(self._n_phys)
            return ok

        out = self._run_loop(skill, targets, p_grasp, t0, tick, hp.tolerance_m, hp.settle_s)
        out.solve_ms = solve_ms
        return out

    # ------------------------------------------------------------------ OSC
    def _run_osc(
        self, skill: Skill, targets: list[np.ndarray], p_grasp: np.ndarray, t0: float
    ) -> _Outcome:
        c = skill.controller
        assert isinstance(c, OSCController)
        hp, inp = c.hyperparameters, c.inputs
        gains = OSCGains(
            stiffness=hp.stiffness, damping_ratio=hp.damping_ratio, force_gain=hp.force_gain
        )
        w, cfg = self.backend, self.config
        R_grasp = targets[0][:3, :3]
        frame = {"world": np.eye(3), "grasp": R_grasp}.get(inp.wrench_frame)
        if frame is None:
            axis = self._articulation_axis(skill.target_object)
            frame = np.eye(3) if axis is None else articulation_frame(axis)
        wrench = np.concatenate(
            [frame @ np.asarray(inp.force_n), frame @ np.asarray(inp.torque_nm)]
        )
        n_sub = max(1, round(cfg.osc_period_s / w.timestep_s))
        q_null = np.asarray(w.robot.q_home_rad, float)
        setpoint = _Plan()
        solve_ms: list[float] = []

        def tick(i: int, p: np.ndarray, R: np.ndarray, v: np.ndarray) -> bool:
            t = w.time_s
            if setpoint.i != i:
                T_now = np.eye(4)
                T_now[:3, :3], T_now[:3, 3] = R, p
                setpoint.i, setpoint.poses, setpoint.t = i, T_now, t
            start = np.asarray(setpoint.poses)
            goal = targets[i]
            dist = float(np.linalg.norm(goal[:3, 3] - start[:3, 3]))
            duration = max(
                dist / hp.max_speed_m_s, rotation_angle(start[:3, :3], goal[:3, :3]), 1e-3
            )
            ok = True
            # the setpoint moves once per control tick: moving it every torque period too
            # made the ur10e's grasps of blocks in the drawer end on the contact-force stop
            # (4 of 10 seeds; cause not pinned down). The speed pulses its steps excite are
            # watched every torque period below
            s = min(1.0, (t - setpoint.t) / duration)
            T_set = np.eye(4)
            T_set[:3, 3] = (1 - s) * start[:3, 3] + s * goal[:3, 3]
            T_set[:3, :3] = slerp(start[:3, :3], goal[:3, :3], s)
            for _ in range(max(1, self._n_phys // n_sub)):
                t_solve = time.perf_counter()
                res = osc_torques(
                    self.arm,
                    w.joint_positions(),
                    w.joint_velocities(),
                    T_set,
                    wrench,
                    gains,
                    np.asarray(w.robot.torque_max_nm, dtype=float),
                    q_null,
                )
                solve_ms.append(1000 * (time.perf_counter() - t_solve))
                if res.status == OSCStatus.INVALID_INPUT:
                    ok = False
                    w.hold_joints(self._q_in_range())
                else:
                    w.set_joint_torques(res.tau_nm)
                w.step(n_sub)
                # joint speeds peak between control ticks under torque control: watch every
                # OSC period (the contact force is watched per tick); on a violation leave
                # the tick at once, so the loop's check sees this state and stops the run
                if (
                    self.monitor.check(0.0, w.joint_positions(), w.joint_velocities(), 0.0)
                    is not None
                ):
                    break
            return ok

        out = self._run_loop(skill, targets, p_grasp, t0, tick, hp.tolerance_m, hp.settle_s)
        out.solve_ms = solve_ms
        return out
