"""The simulated igus controller's state, without sockets: what `mars lab serve` answers.

`ArmController` turns decoded CRI client messages (backends/cri/client_messages.py) into replies
and into set-points for the MuJoCo arm (`World.hold_joints`), following robots.md §4.4, §4.5 and
§4.8: active control, Reset/Enable/Disable with the STATUS error fields, time-scaled joint and
linear moves limited to the ReBeL's 45°/s (§3.4), `Move Stop`, jogging on ALIVEJOG, DOUT to the
vacuum, an e-stop. The caller (cri_server.py) holds one lock around every call and the world.

Replies are `(session id, message body)` pairs; the caller frames and sends them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from mars_skills.backends.cri import replies as r
from mars_skills.backends.cri.cartesian import cart_pose_to_matrix, matrix_to_cart_pose
from mars_skills.backends.cri.client_messages import (
    AliveJog,
    BadRequest,
    ClientMessage,
    MoveCart,
    MoveJoint,
    MoveStop,
    OtherCommand,
    SetDout,
    SetMotionType,
    SetOverride,
    SimpleCommand,
)
from mars_skills.backends.cri.commands import MotionType
from mars_skills.backends.cri.joints import cri_deg_to_q_rad, q_rad_to_cri_deg
from mars_skills.backends.cri.messages import N_JOINT_SLOTS, Status
from mars_skills.lab.ik import flange_frames, flange_jacobian
from mars_skills.lab.trajectory import CartPlanFailure, JointPath, plan_joint_move, plan_linear_move
from mars_skills.robots.build import MOTOR_NAMES
from mars_skills.sim.world import World

Reply = tuple[int, str]
"""(session id, message body) to send."""

JOINT_ACC_MAX_DEG_S2 = 300.0
"""The ReBeL's joint acceleration limit (§3.4); `acc %` of a move scales it."""
DEFAULT_ACC_PCT = 40.0
"""Acceleration of a move that names none (§4.4)."""
CART_ACC_MAX_MM_S2 = 2000.0
"""ASSUMPTION (not published): linear acceleration at 100 %."""
CART_JOG_MAX_MM_S = 100.0
"""ASSUMPTION: Cartesian jog speed at 100 % (the 45°/s joint limit still applies)."""
RATED_CURRENT_MA = 3000.0
"""ASSUMPTION: motor current at the joint's full torque, for `CURRENTJOINTS`."""
SUPPLY_MV = 24000.0
_SAFE_COMMANDS = frozenset({"Connect", "Disconnect", "ReferenceAllJoints", "ReferenceSingleJoint"})
_ERR_MOTOR_NOT_ENABLED = 1 << 2
_ERR_ESTOP = 1 << 1
_KIN_OK, _KIN_JOINT_MIN, _KIN_JOINT_MAX, _KIN_NOT_ALLOWED = 0, 13, 14, 99


def _bad_speed(move: MoveJoint | MoveCart) -> str:
    """Why the move's speed is refused, or "" (joint: 1…100 %, Cartesian: > 0 mm/s, §4.4)."""
    if isinstance(move, MoveJoint) and not 0 < move.speed_pct <= 100:
        return f"Joint speed {move.speed_pct:g} % outside 1...100 %"
    if isinstance(move, MoveCart) and not move.speed_mm_s > 0:
        return f"Cartesian speed {move.speed_mm_s:g} mm/s must be > 0"
    return ""


@dataclass
class _Motion:
    path: JointPath
    start_s: float
    owner: int


@dataclass(frozen=True)
class ControllerOptions:
    """Wiring of the simulated controller: the DOUT that switches the vacuum and the DIN that
    reports the cup's pressure switch (ASSUMPTION: the lab's wiring; None = not wired)."""

    vacuum_dout: int = 0
    holding_din: int | None = 0


class ArmController:
    """One simulated ReBeL controller over `world` (a scene with the `rebel` arm)."""

    def __init__(self, world: World, options: ControllerOptions | None = None) -> None:
        self.world = world
        self.robot = world.robot
        self.options = options or ControllerOptions()
        self._q_lo = np.array(self.robot.q_min_rad)
        self._q_hi = np.array(self.robot.q_max_rad)
        self._qd_max = np.array(self.robot.qd_max_rad_s)
        m = world.model
        self._motor_ids = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in MOTOR_NAMES
        ]
        self.active: int | None = None
        self.reset_state()

    def reset_state(self) -> None:
        """Power-on state after a world reset: disabled, no error, arm held where it is."""
        self.enabled = False
        self.estop = False
        self.motion: _Motion | None = None
        self.q_set = self.world.joint_positions()
        self.qd_set = np.zeros(6)
        self.jog_pct = np.zeros(6)
        self.motion_type: MotionType = "joint"
        self.override_pct = 100.0
        self.dout = 0
        self.kinstate = _KIN_OK
        self.world.hold_joints(self.q_set)

    # ----------------------------------------------------------------- control
    def set_active(self, session: int, active: bool) -> list[Reply]:
        """`CMD SetActive`: the newest asker takes control ("takes back", §4.2); the one losing
        it is told `CMD Active false`. Giving it up stops a running motion."""
        replies: list[Reply] = []
        if active:
            if self.active is not None and self.active != session:
                replies += self.release(self.active, "another client took active control")
            self.active = session
        elif self.active == session:
            replies += self._abort_motion("Motion stopped: active control returned")
            self.active = None
        return [*replies, (session, r.encode_active(active and self.active == session))]

    def release(self, session: int, reason: str) -> list[Reply]:
        """Take active control from `session` (watchdog, disconnect): stop its motion with
        EXECERROR and tell it `CMD Active false`. Nothing for a session without control."""
        if self.active != session:
            return []
        replies = self._abort_motion(f"Motion stopped: {reason}")
        self.active = None
        self.jog_pct[:] = 0.0
        return [*replies, (session, r.encode_active(False))]

    def emergency_stop(self) -> list[Reply]:
        """E-stop: motion aborted (EXECERROR), motors off, every move refused until `CMD Reset`
        (and then `CMD Enable`)."""
        replies = self._abort_motion("E-Stop: emergency stop pressed")
        self.estop = True
        self.enabled = False
        self.jog_pct[:] = 0.0
        return replies

    def fail_motion(self, text: str) -> list[Reply] | None:
        """Abort the running motion with EXECERROR `text`; None when no motion runs."""
        if self.motion is None:
            return None
        return self._abort_motion(text)

    def _abort_motion(self, text: str) -> list[Reply]:
        motion = self.motion
        self._stop_motion()
        return [] if motion is None else [(motion.owner, r.encode_execerror(text))]

    def _stop_motion(self) -> None:
        self.motion = None
        self.qd_set = np.zeros(6)

    # ----------------------------------------------------------------- commands
    def handle(self, session: int, counter: int, message: ClientMessage) -> list[Reply]:
        """Replies to one decoded `CMD …` (or ALIVEJOG) message from `session`."""
        ack = [(session, r.encode_cmdack(counter))]

        def refuse(text: str) -> list[Reply]:
            return [(session, r.encode_cmderror(counter, text))]

        match message:
            case AliveJog():
                if session == self.active:
                    self.jog_pct = np.array(message.jog_pct[:6], dtype=float)
                return []
            case MoveStop():  # accepted from any client: stopping is always safe
                self._stop_motion()
                self.jog_pct[:] = 0.0
                return ack
            case BadRequest():
                return refuse(message.reason)
            case OtherCommand() if message.words[0] in _SAFE_COMMANDS:
                return ack  # legacy (§4.1) and referencing, which the ReBeL does not need
            case OtherCommand():
                return refuse(f"command not supported by the lab controller: {message.words[0]}")
        if session != self.active:
            return refuse("Not active: send CMD SetActive true first")
        match message:
            case SimpleCommand(command="Reset"):
                self.estop = False
                self.kinstate = _KIN_OK
                return ack
            case SimpleCommand(command="Enable"):
                if self.estop:
                    return refuse("E-Stop active: send CMD Reset first")
                self.enabled = True
                self.q_set = self.world.joint_positions()
                return ack
            case SimpleCommand(command="Disable"):
                self._stop_motion()
                self.enabled = False
                return ack
            case SetOverride():
                self.override_pct = min(100.0, max(0.0, message.override_pct))
                return ack
            case SetMotionType():
                self.motion_type = message.motion_type
                return ack
            case SetDout():
                self._set_dout(message.index, message.on)
                return ack
            case MoveJoint() | MoveCart():
                why = self._why_no_motion() or _bad_speed(message)
                if why:
                    return refuse(why)
                return [*ack, *self._start_move(session, message)]
        return refuse(f"unexpected message {message.kind}")

    def _why_no_motion(self) -> str:
        if self.estop:
            return "E-Stop active: send CMD Reset, then CMD Enable"
        if not self.enabled:
            return "Motors not enabled: send CMD Enable"
        if self.motion is not None:
            return "A motion is running: wait for EXECEND or send CMD Move Stop"
        return ""

    def _set_dout(self, index: int, on: bool) -> None:
        self.dout = self.dout | (1 << index) if on else self.dout & ~(1 << index)
        if index == self.options.vacuum_dout:
            self.world.set_gripper_closed(on)

    def _speed_frac(self, pct: float) -> float:
        return max(1e-3, pct / 100.0 * self.override_pct / 100.0)

    def _start_move(self, session: int, move: MoveJoint | MoveCart) -> list[Reply]:
        """Plan `move` from the current set-point; EXECERROR (and no motion) when it cannot be
        done, EXECEND at once for a move to where the arm already is."""
        acc_frac = (DEFAULT_ACC_PCT if move.acc_pct is None else move.acc_pct) / 100.0
        if isinstance(move, MoveJoint):
            offset = np.array(cri_deg_to_q_rad([0.0] * 6))
            q_cmd = np.array(cri_deg_to_q_rad(move.q_deg))
            target = self.q_set + (q_cmd - offset) if move.relative else q_cmd
            bad = self._limit_violation(target)
            if bad:
                return [(session, r.encode_execerror(f"PGJoint exception: '{bad}'"))]
            path: JointPath | CartPlanFailure = plan_joint_move(
                self.robot,
                self.q_set,
                target,
                self._speed_frac(move.speed_pct),
                math.radians(JOINT_ACC_MAX_DEG_S2) * acc_frac,
            )
        else:
            T_target = self._cart_target(move)
            if T_target is None:
                text = f"PGLinear exception: 'Unknown frame {move.frame}' (use #base)"
                return [(session, r.encode_execerror(text))]
            speed = move.speed_mm_s * self.override_pct / 100.0 / 1000.0
            path = plan_linear_move(
                self.robot,
                self.q_set,
                T_target,
                max(speed, 1e-4),
                CART_ACC_MAX_MM_S2 / 1000.0 * acc_frac,
                float(self._qd_max.min()) * self._speed_frac(100.0),
            )
        if isinstance(path, CartPlanFailure):
            return [(session, r.encode_execerror(f"PGLinear exception: '{path.reason}'"))]
        if path.duration_s <= 0:
            return [(session, r.encode_execend())]
        self.motion = _Motion(path, self.world.time_s, session)
        return []

    def _limit_violation(self, q_rad: np.ndarray) -> str:
        deg = q_rad_to_cri_deg(q_rad.tolist())
        lo = q_rad_to_cri_deg(self.robot.q_min_rad)
        hi = q_rad_to_cri_deg(self.robot.q_max_rad)
        for i, (d, a, b) in enumerate(zip(deg, lo, hi, strict=True)):
            low, high = min(a, b), max(a, b)
            if not (math.isfinite(d) and low <= d <= high):
                return f"A{i + 1} target {d:.2f} deg outside {low:g}...{high:g}"
        return ""

    def _cart_target(self, move: MoveCart) -> np.ndarray | None:
        """`T_base_flange` (4, 4) the move goes to; None for an unknown frame."""
        T_now = flange_frames(self.robot, self.q_set)[-1]
        T_move = cart_pose_to_matrix(move.pose)
        if not move.relative:
            return T_move if move.frame.lower() in ("#base", "base") else None
        if move.frame == "tool":
            return T_now @ T_move
        T = np.eye(4)
        T[:3, :3] = T_move[:3, :3] @ T_now[:3, :3]
        T[:3, 3] = T_now[:3, 3] + T_move[:3, 3]
        return T

    # ----------------------------------------------------------------- time
    def tick(self, dt_s: float) -> list[Reply]:
        """Set the world's hold target for the next `dt_s` seconds of simulated time; replies
        (EXECEND) for a motion that ends."""
        replies: list[Reply] = []
        now = self.world.time_s
        if self.motion is not None:
            t = now - self.motion.start_s
            if t >= self.motion.path.duration_s:
                self.q_set, self.qd_set = self.motion.path.target_rad.copy(), np.zeros(6)
                replies.append((self.motion.owner, r.encode_execend()))
                self.motion = None
            else:
                self.q_set, self.qd_set = self.motion.path.at(t)
        elif self.enabled and self.active is not None and np.any(self.jog_pct):
            self._jog(dt_s)
        else:
            self.qd_set = np.zeros(6)
            if self.kinstate in (_KIN_JOINT_MIN, _KIN_JOINT_MAX):
                self.kinstate = _KIN_OK
        self.world.hold_joints(self.q_set, self.qd_set)
        return replies

    def _jog(self, dt_s: float) -> None:
        """ALIVEJOG values as velocities: % of each joint's maximum (MotionTypeJoint) or of the
        Cartesian jog speed in the base/tool frame; stops at joint limits (KINSTATE 13/14)."""
        frac = self.jog_pct / 100.0 * self.override_pct / 100.0
        if self.motion_type == "joint":
            qd = frac * self._qd_max
        else:
            frames = flange_frames(self.robot, self.q_set)
            v = np.r_[frac[:3] * CART_JOG_MAX_MM_S / 1000.0, frac[3:] * self._qd_max[3:]]
            if self.motion_type == "carttool":
                R = frames[-1][:3, :3]
                v = np.r_[R @ v[:3], R @ v[3:]]
            J = flange_jacobian(frames)
            qd = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), v)
            peak = float(np.max(np.abs(qd) / self._qd_max))
            if peak > 1.0:
                qd /= peak
        q = self.q_set + qd * dt_s
        clipped = np.clip(q, self._q_lo, self._q_hi)
        hit = np.flatnonzero(clipped != q)
        self.kinstate = _KIN_OK
        if hit.size:
            self.kinstate = _KIN_JOINT_MIN if q[hit[0]] < self._q_lo[hit[0]] else _KIN_JOINT_MAX
            qd[hit] = 0.0
        self.q_set, self.qd_set = clipped, qd

    # ----------------------------------------------------------------- STATUS
    def status(self) -> Status:
        """The STATUS the controller streams now (§4.5): set-points and actual joints in CRI
        degrees, the flange pose of the set-point (mm, deg), currents, errors, I/O."""
        pad = (0.0,) * (N_JOINT_SLOTS - 6)
        T = flange_frames(self.robot, self.q_set)
        J = flange_jacobian(T)
        tau = self.world.data.actuator_force[self._motor_ids]
        currents = tuple(
            float(round(c)) for c in tau / np.array(self.robot.torque_max_nm) * RATED_CURRENT_MA
        )
        disabled = self.estop or not self.enabled
        bits = (_ERR_ESTOP if self.estop else 0) | (_ERR_MOTOR_NOT_ENABLED if disabled else 0)
        summary = "EStop" if self.estop else "MotorNotEnabled" if disabled else "NoError"
        din = 0
        holding = self.options.holding_din
        if holding is not None and self.world.gripper_state().holding:
            din |= 1 << holding
        return Status(
            mode=self.motion_type,
            joints_setpoint_deg=(*q_rad_to_cri_deg(self.q_set.tolist()), *pad),
            joints_actual_deg=(*q_rad_to_cri_deg(self.world.joint_positions().tolist()), *pad),
            pose_robot=matrix_to_cart_pose(T[-1]),
            override_pct=self.override_pct,
            din=din,
            dout=self.dout,
            estop=0 if self.estop else 3,
            supply_mv=SUPPLY_MV,
            current_all_ma=float(sum(abs(c) for c in currents)),
            currents_joint_ma=(*currents, *pad),
            error_summary=summary,
            joint_errors=(*(bits,) * 6, *(0,) * (N_JOINT_SLOTS - 6)),
            kinstate=_KIN_NOT_ALLOWED if disabled else self.kinstate,
            opmode=-1 if disabled else 0,
            cart_speed_mm_s=float(np.linalg.norm(J[:3] @ self.qd_set)) * 1000.0,
        )
