"""An `Arm` over a CRI controller (the igus ReBeL): what the executor drives in a lab.

The executor streams joint targets with velocity feed-forward every control tick; CRI's
streaming channel is the jog velocity that the keep-alive (`ALIVEJOG`) carries, in % of each
joint's maximum speed (robots.md §4.4). So `hold_joints(q, qd)` sends
`qd + k_p (q - q_now)`, clipped to the joint speed limit; the controller integrates it into its
own set-point. The clock is the wall clock: `step(n)` waits until n control ticks have passed.

STATUS arrives at 10–20 Hz, so what it reports is up to a tick or three old; a controller that
closes its loop on a stale state oscillates (bang-bang jogs at full speed). `joint_positions()`
is therefore the last STATUS's actual joints plus the motion this arm has commanded since that
STATUS was taken (the jog velocities, integrated): a prediction of now that keeps the servo's
own error visible.

What the controller does not report is not invented: STATUS carries no joint velocities (the
commanded velocity stands in), and the ReBeL has no force sensor (`external_force_n` is 0; the
executor's contact-force stop is inactive on this arm). The vacuum is a digital output; the
cup's pressure switch a digital input (ASSUMPTION: the lab's wiring, `vacuum_dout` and
`holding_din`, as `mars lab serve` wires them).

Every call checks the link: a closed socket, STATUS silence, lost active control, an
emergency stop or a controller error raises `LinkLost` (the executor ends the skill with
status `link_lost`; the controller's watchdog has already stopped the arm).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Hashable

import numpy as np

from mars_skills.backends.cri.client import CRIClient
from mars_skills.backends.cri.joints import cri_deg_to_q_rad, q_rad_to_cri_deg
from mars_skills.backends.cri.messages import Status
from mars_skills.backends.protocol import ArmFault
from mars_skills.control.arm_model import ArmModel
from mars_skills.errors import LinkLost
from mars_skills.observation import GripperState, Proprioception
from mars_skills.robots import RobotSpec

STATUS_LATENCY_S = 0.01
"""How long before its arrival a STATUS reflects the controller's state (ASSUMPTION: loopback
or a lab LAN; the keep-alive carries a jog value up to one keep-alive period late)."""
FOLLOWING_ERROR_RAD = np.radians(2.0)
"""Set-point minus actual joint beyond which the arm counts as held back (contact)."""
LIMIT_MARGIN_RAD = np.radians(1.5)
BRAKE_GAIN_PER_S = 10.0
"""Near a joint limit the commanded speed is at most 10/s × (distance to limit − 1.5°): the
arm slows to a stop 1.5° inside it: the servo overshoots by up to ~1° while the other joints
move at full speed, and the runtime monitor stops at 0.5° beyond the limit. (Tried: a 0.2°
margin with a fault after a joint was held at its limit for 1 s while the motion asked past
it: the lab's ReBeL cup went from 7 to 0 of 10 — the simulated arm's IK leans on limits
briefly and goes on.)"""
CONTACT_HOLD_S = 0.1
"""A following error beyond FOLLOWING_ERROR_RAD this long is a contact `fault()`."""
TRACKING_GAIN_PER_S = 8.0
"""k_p of the set-point tracking (1/s): a 1 mm lag adds 8 mm/s to the feed-forward."""


class CRIArm:
    """`client` (connected, holding active control, enabled) as an `Arm` for `robot` with its
    base at `T_world_base` (4, 4) (the scene file's placement); ticks of `control_dt_s`."""

    torque_mode = False  # CRI streams positions/velocities only: no OSC on this arm

    def __init__(
        self,
        client: CRIClient,
        robot: RobotSpec,
        T_world_base: np.ndarray,
        *,
        control_dt_s: float = 0.02,
        vacuum_dout: int = 0,
        holding_din: int = 0,
    ) -> None:
        self.client, self.robot = client, robot
        self._T_world_base = np.asarray(T_world_base, float).copy()
        self._dt = control_dt_s
        self.vacuum_dout, self.holding_din = vacuum_dout, holding_din
        self._model = ArmModel.from_pose(robot, self._T_world_base)
        self._qd_max = np.abs(np.asarray(robot.qd_max_rad_s, float))
        self._q_lo = np.asarray(robot.q_min_rad, float)
        self._q_hi = np.asarray(robot.q_max_rad, float)
        self._qd_cmd = np.zeros(6)
        self._sent: deque[tuple[float, np.ndarray]] = deque(maxlen=256)  # (monotonic s, qd)
        self._vacuum_on = False
        self._held_back_since: float | None = None
        self._t0 = time.monotonic()
        self._next_tick = self._t0

    # ------------------------------------------------------------------ the Arm protocol
    @property
    def T_world_base(self) -> np.ndarray:
        return self._T_world_base

    @property
    def time_s(self) -> float:
        """Wall-clock seconds since this arm was made."""
        return time.monotonic() - self._t0

    @property
    def timestep_s(self) -> float:
        return self._dt

    def step(self, n: int = 1) -> None:
        """Wait until `n` control ticks have passed since the last tick (never catching up
        more than one tick late: a slow caller gets a slower clock, not a burst)."""
        self._status()
        now = time.monotonic()
        self._next_tick = max(self._next_tick + n * self._dt, now)
        time.sleep(max(0.0, self._next_tick - now))
        self._status()

    def joint_positions(self) -> np.ndarray:
        """The joints now (rad): the last STATUS's actual joints plus the commanded motion
        since then (see the module docstring)."""
        status = self._status()
        sample = self.client.status
        assert sample is not None  # _status
        q = np.array(cri_deg_to_q_rad(status.joints_actual_deg[:6]))
        q_set = np.array(cri_deg_to_q_rad(status.joints_setpoint_deg[:6]))
        # the jog integrates into the set-point: predict from it where the servo follows (a
        # following error beyond FOLLOWING_ERROR_RAD, a blocked arm, shows the actual joints)
        following = np.abs(q - q_set) <= FOLLOWING_ERROR_RAD
        base = np.where(following, q_set, q)
        predicted = base + self._commanded_since(sample.received_s - STATUS_LATENCY_S)
        # the controller stops a jog at the joint limits: a prediction never passes them
        # (a measured position outside them stays visible to the runtime monitor)
        inside = (q >= self._q_lo) & (q <= self._q_hi)
        return np.where(inside, np.clip(predicted, self._q_lo, self._q_hi), q)

    def joint_velocities(self) -> np.ndarray:
        """The commanded joint velocity (rad/s): STATUS reports none."""
        return self._qd_cmd.copy()

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        T = self._model.fk(self.joint_positions())
        return T[:3, 3].copy(), T[:3, :3].copy()

    def external_force_n(self) -> float:
        return 0.0  # no force sensor on the ReBeL (see the module docstring)

    def hold_joints(
        self, q_rad: np.ndarray | None = None, qd_rad_s: np.ndarray | None = None
    ) -> None:
        """Jog toward `q_rad` with feed-forward `qd_rad_s` (None: stop where the arm is)."""
        if q_rad is None:
            self._status()
            qd = np.zeros(6)
        else:
            ff = np.zeros(6) if qd_rad_s is None else np.asarray(qd_rad_s, float)
            q_now = self.joint_positions()
            qd = ff + TRACKING_GAIN_PER_S * (np.asarray(q_rad, float) - q_now)
            # brake toward a joint limit so the servo's overshoot stays inside it
            room_lo = np.maximum(q_now - (self._q_lo + LIMIT_MARGIN_RAD), 0.0)
            room_hi = np.maximum((self._q_hi - LIMIT_MARGIN_RAD) - q_now, 0.0)
            qd = np.clip(qd, -BRAKE_GAIN_PER_S * room_lo, BRAKE_GAIN_PER_S * room_hi)
            qd = np.clip(qd, -self._qd_max, self._qd_max)
        self._qd_cmd = qd
        self._sent.append((time.monotonic(), qd.copy()))
        # velocities through the one joint mapping (linear: differences of angles)
        zero = np.array(q_rad_to_cri_deg([0.0] * 6), float)
        v_cri = np.array(q_rad_to_cri_deg(qd.tolist()), float) - zero
        vmax_cri = np.abs(np.array(q_rad_to_cri_deg(self._qd_max.tolist()), float) - zero)
        self.client.jog(np.clip(100.0 * v_cri / vmax_cri, -100.0, 100.0).tolist())

    def set_joint_torques(self, tau_nm: np.ndarray) -> None:
        raise LinkLost("a CRI arm takes no joint torques (torque_mode is False)")

    def set_gripper_closed(self, closed: bool) -> None:
        """The vacuum valve on `vacuum_dout` (the ReBeL's gripper is a suction cup)."""
        if closed == self._vacuum_on:
            return
        result = self.client.set_dout(self.vacuum_dout, closed)
        if not result.ok:
            raise LinkLost(f"CMD DOUT {self.vacuum_dout} {closed}: {result.status} {result.reason}")
        self._vacuum_on = closed

    def gripper_state(self) -> GripperState:
        status = self._status()
        return GripperState(
            kind="vacuum", vacuum_on=self._vacuum_on, holding=status.din_on(self.holding_din)
        )

    def state_key(self) -> Hashable:
        """Changes with every STATUS (the arm's state is known no finer)."""
        sample = self.client.status
        return None if sample is None else sample.received_s

    # ------------------------------------------------------------------ beyond the protocol
    def proprioception(self) -> Proprioception:
        q = self.joint_positions()
        return Proprioception(
            q_rad=q,
            qd_rad_s=self.joint_velocities(),
            T_world_tcp=self._model.fk(q),
            tau_nm=np.zeros(6),
            gripper=self.gripper_state(),
        )

    def fault(self) -> ArmFault | None:
        """The arm held back from its set-point by more than FOLLOWING_ERROR_RAD for
        CONTACT_HOLD_S: a contact (the ReBeL has no force sensor; its following error is the
        evidence); else None."""
        status = self._status()
        q = np.array(cri_deg_to_q_rad(status.joints_actual_deg[:6]))
        q_set = np.array(cri_deg_to_q_rad(status.joints_setpoint_deg[:6]))
        lag = np.abs(q_set - q)
        now = time.monotonic()
        if float(lag.max()) <= FOLLOWING_ERROR_RAD:
            self._held_back_since = None
            return None
        self._held_back_since = self._held_back_since or now
        if now - self._held_back_since < CONTACT_HOLD_S:
            return None
        axis = int(np.argmax(lag))
        return ArmFault(
            "contact",
            f"contact: the arm is held back {np.degrees(lag[axis]):.1f}° from its set-point "
            f"(axis A{axis + 1}), pushing against something",
        )

    def _commanded_since(self, t0: float) -> np.ndarray:
        """∫ commanded joint velocity dt from monotonic time `t0` to now (rad)."""
        now = time.monotonic()
        moved = np.zeros(6)
        sent = list(self._sent)
        for i, (t, qd) in enumerate(sent):
            t_end = sent[i + 1][0] if i + 1 < len(sent) else now
            lo, hi = max(t, t0), min(t_end, now)
            if hi > lo:
                moved += qd * (hi - lo)
        return moved

    def stop(self) -> None:
        """Stop jogging (best effort: nothing to do when the link is already down)."""
        self._qd_cmd = np.zeros(6)
        self._sent.append((time.monotonic(), self._qd_cmd.copy()))
        self.client.jog([0.0] * 6)

    def _status(self) -> Status:
        """The latest STATUS; LinkLost when the arm is not ours to move any more."""
        link = self.client.link
        if link.state != "connected":
            where = f"{self.client.host}:{self.client.port}"
            raise LinkLost(f"the CRI link to {where} is {link.state}: {link.reason}")
        if self.client.active is False:
            raise LinkLost("the controller dropped this client's active control (watchdog?)")
        sample = self.client.status
        if sample is None:
            raise LinkLost("no STATUS from the controller yet")
        status = sample.status
        if status.estop is not None and not status.main_relay_closed:
            raise LinkLost("the controller reports an emergency stop (E-Stop)")
        if not status.no_error:
            raise LinkLost(f"the controller reports an error: {status.error_summary}")
        return status
