"""The simulated world: one scene, one arm, MuJoCo physics, with named accessors.

`World` owns `model` and `data`. It resets per seed (randomizing what the scene file says), steps
physics, runs the scene's indicator logic (a button toggling an LED, a switch lighting a bulb),
and exposes the robot's command channel: joint torques, a joint-hold mode (what a real arm's
controller does when idle), the vacuum, or the parallel gripper's opening.

Ground truth (`snapshot`, `contacts`, object poses) is for task oracles and tests. Agents and
controllers get `Observation`s (`mars_skills.sim.render.Cameras`) and proprioception.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from mars_skills.errors import MarsError, UnknownNameError
from mars_skills.observation import GripperState, Proprioception
from mars_skills.robots import RobotSpec, get_robot
from mars_skills.robots.grippers import FINGER_LEFT_PAD, FINGER_RIGHT_PAD
from mars_skills.sim.builder import build_spec, quat_from_euler_deg
from mars_skills.sim.noise import (
    FixtureShift,
    SensorNoise,
    draw_calibration_error,
    draw_fixture_shift,
    noise_rng,
    resolve_noise,
)
from mars_skills.sim.scene_loader import load_scene
from mars_skills.sim.scene_spec import SceneSpec
from mars_skills.sim.snapshot import ROBOT, ObjectState, WorldSnapshot
from mars_skills.sim.suction import Seal, seal_test
from mars_skills.types import VacuumMode

if TYPE_CHECKING:
    from mars_skills.backends.protocol import ArmFault

FLOOR = "floor"
_N_ARM = 6
_HOLD_KP_PER_NM = 12.0  # joint-hold stiffness: Kp_i = 12 rad⁻¹ × torque limit_i
_HOLD_ZETA = 1.0
SETTLE_S = 0.1  # simulated settling after a reset
CONTACT_DIST_M = 0.002
"""Ground truth's "touching" (m): contacts no deeper apart than this (a suction pad's margin),
and objects this near a finger pad."""
_STREAM_FIXTURES, _STREAM_CALIBRATION = 1, 2  # noise streams of a reset (`noise_rng`)


_SLEEP = int(mujoco.mjtEnableBit.mjENBL_SLEEP)


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive indices (faster to read and write), else the index array."""
    i = np.asarray(index)
    if len(i) and np.array_equal(i, np.arange(i[0], i[0] + len(i))):
        return slice(int(i[0]), int(i[0]) + len(i))
    return i


class World:
    """A scene with an arm. `World("calvin", robot="ur10e")`; call `reset(seed)` before use.

    `noise` (`mars_skills.sim.noise`): a preset name, a SensorNoise, or None for the scene
    file's `[sensors]` choice (default `none`: exact sensors and map). With noise, each reset
    also moves the fixtures (and the free objects' initial poses with them) and miscalibrates
    every camera for the seed; `Cameras` adds the image noise and reports nominal poses.
    """

    def __init__(
        self,
        scene: str | Path | SceneSpec,
        robot: str | RobotSpec | None = None,
        *,
        vacuum_mode: VacuumMode = "adhesion",
        noise: str | SensorNoise | None = None,
    ) -> None:
        self.scene = scene if isinstance(scene, SceneSpec) else load_scene(scene)
        if robot is None:
            robot = self.scene.robot.default
        self.robot = robot if isinstance(robot, RobotSpec) else get_robot(robot)
        self.vacuum_mode: VacuumMode = vacuum_mode
        sensors = self.scene.sensors
        self.noise = resolve_noise(noise, sensors.noise, sensors.overrides())
        self.seed = 0  # the last reset's seed
        try:
            self.model = build_spec(self.scene, self.robot, vacuum_mode).compile()
        except ValueError as e:  # MuJoCo compile errors are about the scene's content
            why = "; ".join(line.strip() for line in str(e).splitlines() if line.strip())
            raise MarsError(f"scene {self.scene.name!r} does not compile: {why}") from None
        self.data = mujoco.MjData(self.model)
        self._index()
        # the joint hold's target and its rate, as floats: `_apply_arm_command` reads them
        self._q_hold: list[float] = [float(q) for q in self.robot.q_home_rad]
        self._qd_hold: list[float] = [0.0] * _N_ARM
        self._tau_cmd = np.zeros(_N_ARM)
        self._torque_mode = False
        self._indicator_on: dict[str, bool] = {}
        self._close_cmd_time_s = 0.0
        self._driver_pressed: dict[str, bool] = {}
        self._vacuum_cmd = False
        self._held = -1  # object index the suction cup is sealed on, -1 for none
        self._scratch: mujoco.MjData | None = None  # for `_all_contacts`
        m = self.model
        # the file's (nominal) poses of cameras and top-level fixtures: noise moves the true ones
        self._cam_pos0, self._cam_quat0 = m.cam_pos.copy(), m.cam_quat.copy()
        self._fixture_bodies = [
            self._body[o.name] for o in self.scene.objects if not o.free and o.parent is None
        ]
        self._body_pos0, self._body_quat0 = m.body_pos.copy(), m.body_quat.copy()
        pivot = m.body_pos[self._fixture_bodies].mean(axis=0) if self._fixture_bodies else None
        self._fixture_pivot_m = np.zeros(3) if pivot is None else np.array([*pivot[:2], 0.0])
        self.fixture_shift: FixtureShift | None = None  # the last reset's, None without noise

    # ------------------------------------------------------------------ indices
    def _index(self) -> None:
        m = self.model
        self.object_names: tuple[str, ...] = tuple(o.name for o in self.scene.objects)
        self._body = {
            n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in self.object_names
        }
        self._free_qadr = {
            o.name: m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{o.name}/free")]
            for o in self.scene.objects
            if o.free
        }
        self._free_vadr = {
            o.name: m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{o.name}/free")]
            for o in self.scene.objects
            if o.free
        }
        self._joint = {
            o.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{o.name}/joint")
            for o in self.scene.objects
            if o.joint
        }
        # geom -> object index (robot = len(objects), floor = -2, other = -1)
        self.robot_index = len(self.object_names)
        geom_obj = np.full(m.ngeom, -1, dtype=np.int32)
        body_obj = np.full(m.nbody, -1, dtype=np.int32)
        for i, name in enumerate(self.object_names):
            body_obj[self._body[name]] = i
        for b in range(m.nbody):
            if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b).startswith("robot/"):
                body_obj[b] = self.robot_index
        geom_obj[:] = body_obj[m.geom_bodyid]
        floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)
        geom_obj[floor] = -2
        self.geom_object = geom_obj
        self._contact_names = (*self.object_names, ROBOT)
        self._driver_qadr = [m.jnt_qposadr[self._joint[i.driver]] for i in self.scene.indicators]
        self._driver_adr = np.array(self._driver_qadr, dtype=np.intp)
        self._driver_threshold = np.array([i.threshold for i in self.scene.indicators], float)
        self._steady: list[bool] | None = None  # see `_sync_indicators`
        self._roots = {n: self.scene.root_of(n) for n in self.object_names}
        self._obj_geoms = {
            n: np.flatnonzero((geom_obj == i) & (m.geom_contype > 0))
            for i, n in enumerate(self.object_names)
        }
        self._vis_geoms = {
            n: np.flatnonzero(geom_obj == i) for i, n in enumerate(self.object_names)
        }
        arm_j = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"robot/joint{i + 1}")
            for i in range(_N_ARM)
        ]
        self._arm_qadr = m.jnt_qposadr[arm_j]
        self._arm_vadr = m.jnt_dofadr[arm_j]
        # d.M is the mass matrix in CSR (lower triangle); each row's last entry is its diagonal
        self._arm_mdiag = (m.M_rowadr + m.M_rownnz - 1)[self._arm_vadr]
        self._arm_act = np.array(
            [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"robot/joint{i + 1}_motor")
                for i in range(_N_ARM)
            ]
        )
        self.torque_max_nm = np.array(self.robot.torque_max_nm, dtype=float)
        self._tcp_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "robot/tcp")
        self._kp = _HOLD_KP_PER_NM * self.torque_max_nm
        self._kd_per_sqrt_m = 2.0 * _HOLD_ZETA * np.sqrt(self._kp)
        self._dt_s = float(m.opt.timestep)
        self._hold_gains = tuple(
            zip(
                self._kp.tolist(),
                self._kd_per_sqrt_m.tolist(),
                self.torque_max_nm.tolist(),
                strict=True,
            )
        )
        self._arm_q, self._arm_v, self._arm_u = (
            _as_slice(self._arm_qadr),
            _as_slice(self._arm_vadr),
            _as_slice(self._arm_act),
        )
        if not all(isinstance(i, slice) for i in (self._arm_q, self._arm_v, self._arm_u)):
            raise MarsError("the arm's joints and motors must be consecutive in the model")
        # the arm's rows of the data arrays the joint hold reads and writes every physics
        # step, as views (MjData's arrays never move; a slice gives a view)
        d = self.data
        self._arm_qpos, self._arm_qvel, self._arm_bias, self._arm_ctrl = (
            d.qpos[self._arm_q],
            d.qvel[self._arm_v],
            d.qfrc_bias[self._arm_v],
            d.ctrl[self._arm_u],
        )
        if self.robot.gripper == "vacuum":
            self._vac_act = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "robot/vacuum")
            self._pad_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "robot/suction_pad")
            self._pad_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot/suction_cup")
            self._free_index = frozenset(self.object_names.index(n) for n in self._free_qadr)
            self._welds = (
                {
                    n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"robot/vacuum_weld/{n}")
                    for n in self._free_qadr
                }
                if self.vacuum_mode == "weld"
                else {}
            )
            self._weld_of = {self.object_names.index(n): eq for n, eq in self._welds.items()}
        else:
            self._grip_act = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "robot/gripper")
            self._finger_pads = [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g)
                for g in (FINGER_LEFT_PAD, FINGER_RIGHT_PAD)
            ]
            self._solid_geoms = np.flatnonzero((geom_obj >= 0) & (m.geom_contype > 0))
            self._solid_geoms = self._solid_geoms[geom_obj[self._solid_geoms] != self.robot_index]
            self._finger_qadr = [
                m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"robot/finger_{s}")]
                for s in ("left", "right")
            ]

    # ------------------------------------------------------------------ lifecycle
    def reset(self, seed: int) -> None:
        """Put the scene in its initial state for `seed`: same seed, same state, bit for bit."""
        rng = np.random.default_rng(seed)
        self.seed = seed
        mujoco.mj_resetData(self.model, self.data)
        shift = self._perturb(seed) if not self.noise.is_exact else None
        for o in self.scene.objects:
            if o.free:
                pos = np.array(o.pos, dtype=float)
                yaw = 0.0
                if o.randomize is not None:
                    pos[0] += rng.uniform(*o.randomize.dx)
                    pos[1] += rng.uniform(*o.randomize.dy)
                    yaw = rng.uniform(*o.randomize.dyaw_deg)
                if shift is not None:
                    pos, yaw = shift.apply(pos), yaw + shift.dyaw_deg
                euler = (o.euler_deg[0], o.euler_deg[1], o.euler_deg[2] + yaw)
                self._write_free(o.name, pos, quat_from_euler_deg(euler))
            elif o.joint is not None:
                value = o.joint.init
                if o.joint.init_choices:
                    value = float(o.joint.init_choices[rng.integers(len(o.joint.init_choices))])
                if o.joint.type == "hinge":  # the file's degrees, the joint's radians
                    value = math.radians(value)
                self._write_joint(o.name, value)
        for ind in self.scene.indicators:
            on = bool(ind.init_choices[rng.integers(len(ind.init_choices))])
            self._indicator_on[ind.name] = on
            if ind.mode == "level":  # a switch's light follows the lever: put the lever there
                self._write_joint(ind.driver, self._level_driver_value(ind.driver, on))
        self.data.qpos[self._arm_qadr] = self.robot.q_home_rad
        self.hold_joints(np.array(self.robot.q_home_rad, dtype=float))
        self._tau_cmd[:] = 0.0
        if self.robot.gripper == "parallel":
            self.set_gripper_opening(0.085)
            self.data.qpos[self._finger_qadr] = 0.0425
        else:
            self.set_vacuum(False)
        self._sync_indicators(initial=True)
        if shift is not None and self.model.opt.enableflags & _SLEEP:
            # a sleeping scene computes its static bodies' poses once, at mj_resetData: the
            # fixtures noise just moved need one pass with sleep off
            with self._sleep_off():
                mujoco.mj_forward(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        # let free objects settle onto their supports (scene files place them a hair above),
        # so contacts exist from the first snapshot on; then restart the clock
        self.step(round(SETTLE_S / self.timestep_s))
        self.data.time = 0.0
        mujoco.mj_forward(self.model, self.data)

    def _perturb(self, seed: int) -> FixtureShift | None:
        """Noise of reset `seed` on the model: the true fixture poses (returned, for the free
        objects to follow) and the true camera poses, from the file's nominal ones."""
        m, noise = self.model, self.noise
        m.cam_pos[:], m.cam_quat[:] = self._cam_pos0, self._cam_quat0
        m.body_pos[:], m.body_quat[:] = self._body_pos0, self._body_quat0
        if noise.calibration_sigma_m or noise.calibration_sigma_deg:
            cal = noise_rng(seed, _STREAM_CALIBRATION)
            for cid in range(m.ncam):
                err = draw_calibration_error(noise, cal)
                flat = np.zeros(9)
                mujoco.mju_quat2Mat(flat, self._cam_quat0[cid])
                R0 = flat.reshape(3, 3)
                # in the camera's own frame: the camera sits dp off and turned by R
                m.cam_pos[cid] = self._cam_pos0[cid] + R0 @ err.dp_m
                q = np.zeros(4)
                mujoco.mju_mat2Quat(q, (R0 @ err.R).reshape(-1))
                m.cam_quat[cid] = q
        self.fixture_shift = None
        if not noise.moves_fixtures:
            return None
        shift = draw_fixture_shift(noise, noise_rng(seed, _STREAM_FIXTURES), self._fixture_pivot_m)
        q_turn = quat_from_euler_deg((0.0, 0.0, shift.dyaw_deg))
        for b in self._fixture_bodies:
            m.body_pos[b] = shift.apply(self._body_pos0[b])
            q = np.zeros(4)
            mujoco.mju_mulQuat(q, q_turn, self._body_quat0[b])
            m.body_quat[b] = q
        self.fixture_shift = shift
        return shift

    def T_world_camera_nominal(self, camera_id: int) -> np.ndarray:
        """(4, 4) pose of MuJoCo camera `camera_id` (MuJoCo camera axes) as calibrated: the
        file's pose of the camera on its body, at the body's true pose. With no calibration
        error it equals the true pose."""
        m, d = self.model, self.data
        b = m.cam_bodyid[camera_id]
        R_body = d.xmat[b].reshape(3, 3)
        R_cam = np.zeros(9)
        mujoco.mju_quat2Mat(R_cam, self._cam_quat0[camera_id])
        T = np.eye(4)
        T[:3, :3] = R_body @ R_cam.reshape(3, 3)
        T[:3, 3] = d.xpos[b] + R_body @ self._cam_pos0[camera_id]
        return T

    def step(self, n: int = 1) -> None:
        """Advance physics `n` timesteps, applying the arm command and the indicator logic."""
        m, d = self.model, self.data
        for _ in range(n):
            self._apply_arm_command()
            if self._vacuum_cmd:
                self._update_seal()
            mujoco.mj_step(m, d)
            if self._indicator_on:
                self._sync_indicators()

    def forward(self) -> None:
        """Recompute kinematics and contacts for the current state, without advancing time."""
        mujoco.mj_forward(self.model, self.data)

    @property
    def torque_mode(self) -> bool:
        """The simulated arm takes joint torques as well as joint targets (OSC needs them)."""
        return True

    def fault(self) -> ArmFault | None:
        """None: the simulated joint controller reports nothing (the executor's runtime
        monitor sees the joints themselves)."""
        return None

    def state_key(self) -> Hashable:
        """Changes whenever the simulated state may have: (time, joint positions of the
        whole model); time alone repeats, as the clock restarts at 0 after a reset."""
        return (self.time_s, self.data.qpos.tobytes())

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    # ------------------------------------------------------------------ arm channel
    def hold_joints(
        self, q_rad: np.ndarray | None = None, qd_rad_s: np.ndarray | None = None
    ) -> None:
        """Joint-position mode: PD + gravity compensation tracking `q_rad` (default: where the
        arm is) moving at `qd_rad_s` (default: at rest); the target advances with that
        velocity between calls, as a streamed joint trajectory does on a real controller."""
        q = self.data.qpos[self._arm_qadr] if q_rad is None else q_rad
        self._q_hold = np.asarray(q, dtype=float).tolist()
        self._qd_hold = [0.0] * _N_ARM if qd_rad_s is None else np.asarray(qd_rad_s, float).tolist()
        self._torque_mode = False

    def set_joint_torques(self, tau_nm: np.ndarray) -> None:
        """Torque mode: command arm joint torques (N·m), clipped to the embodiment's limits."""
        self._tau_cmd = np.clip(
            np.asarray(tau_nm, dtype=float), -self.torque_max_nm, self.torque_max_nm
        )
        self._torque_mode = True

    def set_robot_joints(self, q_rad: np.ndarray) -> None:
        """Teleport the arm to `q_rad` at rest and hold it there (tests, resets)."""
        self.data.qpos[self._arm_qadr] = q_rad
        self.data.qvel[self._arm_vadr] = 0.0
        self.hold_joints(np.asarray(q_rad, dtype=float))
        mujoco.mj_forward(self.model, self.data)

    def _apply_arm_command(self) -> None:
        if self._torque_mode:
            self._arm_ctrl[:] = self._tau_cmd
            return
        # runs every physics step: in Python floats over the six joints (a numpy call costs
        # more than the arithmetic), in the same order of operations, so the same bits, as
        # tau = min(max(kp (q* - q) + kd (qd* - qd) + bias, -tau_max), tau_max), where
        # kd = 2 ζ √(kp m) with m the joint-space inertia each joint sees now
        q, qd = self._arm_qpos.tolist(), self._arm_qvel.tolist()
        m_diag = self.data.M[self._arm_mdiag].tolist()
        bias = self._arm_bias.tolist()
        q_hold, qd_hold, dt_s, sqrt = self._q_hold, self._qd_hold, self._dt_s, math.sqrt
        tau = [0.0] * _N_ARM
        for i, (kp, kd_per_sqrt_m, tau_max) in enumerate(self._hold_gains):
            t = kp * (q_hold[i] - q[i]) + kd_per_sqrt_m * sqrt(m_diag[i]) * (qd_hold[i] - qd[i])
            t += bias[i]
            q_hold[i] += qd_hold[i] * dt_s
            tau[i] = min(max(t, -tau_max), tau_max)
        self._arm_ctrl[:] = tau

    def joint_positions(self) -> np.ndarray:
        return self._arm_qpos.copy()

    def joint_velocities(self) -> np.ndarray:
        return self._arm_qvel.copy()

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_world_tcp (3,) m, R_world_tcp (3, 3)) of the `robot/tcp` site."""
        return (
            self.data.site_xpos[self._tcp_site].copy(),
            self.data.site_xmat[self._tcp_site].reshape(3, 3).copy(),
        )

    def T_world_tcp(self) -> np.ndarray:
        p, R = self.tcp_pose()
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        return T

    # ------------------------------------------------------------------ gripper
    def set_vacuum(self, on: bool) -> None:
        """Switch suction (a digital output on a real arm). The cup holds only once it seals
        (`suction_seal`); weld mode then welds the object, and releases everything when off."""
        if self.robot.gripper != "vacuum":
            raise MarsError(
                f"robot {self.robot.name!r} has a parallel gripper; use set_gripper_opening"
            )
        self._vacuum_cmd = bool(on)
        self._held = -1
        self.data.ctrl[self._vac_act] = 0.0
        for eq in self._welds.values():
            self.data.eq_active[eq] = 0
        if on:
            if self.vacuum_mode == "weld":
                mujoco.mj_forward(self.model, self.data)
            self._update_seal()

    def suction_seal(self) -> Seal:
        """The seal test for the pad's pose now (`mars_skills.sim.suction`), whether or not
        suction is on: would the cup seal, on which object, at what tilt."""
        b = self._pad_body
        return seal_test(
            self.model,
            self.data,
            self.data.xpos[b],
            self.data.xmat[b].reshape(3, 3),
            b,
            self.geom_object,
            self.robot_index,
        )

    def _update_seal(self) -> None:
        """The pressure switch, before every physics step while suction is on. A seal lasts
        while the pad touches the object it sealed on; without one, each step the pad touches
        something runs the seal test. Adhesion pulls (or weld mode welds) only while sealed."""
        d = self.data
        if self._held >= 0 and self.vacuum_mode == "weld":
            return  # a weld does not peel off
        geoms = d.contact.geom[: d.ncon]
        on_pad = (geoms == self._pad_geom).any(axis=1)
        held = self._held
        if held >= 0:
            other = geoms[on_pad].sum(axis=1) - self._pad_geom  # the pad's partner geoms
            if not (self.geom_object[other] == held).any():
                held = -1
        if held < 0 and on_pad.any():
            seal = self.suction_seal()
            weldable = self.vacuum_mode == "adhesion" or seal.object_index in self._weld_of
            if seal.sealed and weldable:  # weld mode holds free objects only
                held = seal.object_index
                if self.vacuum_mode == "weld":
                    self._activate_weld(self.object_names[held])
        self._held = held
        if self.vacuum_mode == "adhesion":
            d.ctrl[self._vac_act] = 1.0 if held >= 0 else 0.0

    def _activate_weld(self, name: str) -> None:
        m, d = self.model, self.data
        eq = self._welds[name]
        b1, b2 = m.eq_obj1id[eq], m.eq_obj2id[eq]
        # relpose = pose of body2 in body1's frame, so activation does not snap the object
        R1 = d.xmat[b1].reshape(3, 3)
        rel_pos = R1.T @ (d.xpos[b2] - d.xpos[b1])
        q1_inv = np.zeros(4)
        mujoco.mju_negQuat(q1_inv, d.xquat[b1])
        rel_quat = np.zeros(4)
        mujoco.mju_mulQuat(rel_quat, q1_inv, d.xquat[b2])
        m.eq_data[eq, 0:3] = 0.0
        m.eq_data[eq, 3:6] = rel_pos
        m.eq_data[eq, 6:10] = rel_quat
        m.eq_data[eq, 10] = 1.0
        d.eq_active[eq] = 1

    def set_gripper_opening(self, opening_m: float) -> None:
        """Command the parallel gripper's finger distance (0 closed … 0.085 m open)."""
        if self.robot.gripper != "parallel":
            raise MarsError(f"robot {self.robot.name!r} has a vacuum gripper; use set_vacuum")
        target = float(np.clip(opening_m, 0.0, 0.085))
        if target < 0.005 <= self.data.ctrl[self._grip_act]:
            self._close_cmd_time_s = self.time_s
        self.data.ctrl[self._grip_act] = target

    def gripper_state(self) -> GripperState:
        """What the gripper's own sensors report (no ground truth about objects)."""
        d = self.data
        if self.robot.gripper == "vacuum":
            return GripperState(kind="vacuum", vacuum_on=self._vacuum_cmd, holding=self._held >= 0)
        opening = float(d.qpos[self._finger_qadr].sum())
        cmd = float(d.ctrl[self._grip_act])
        # told to close long enough ago to have closed (fingers take < 0.3 s), and stopped
        # on something (a velocity test is fooled by the pads' contact chatter)
        closed_for = self.time_s - self._close_cmd_time_s if cmd < 0.005 else -1.0
        return GripperState(
            kind="parallel",
            opening_m=opening,
            holding=bool(closed_for >= 0.3 and opening > 0.002),
        )

    def set_gripper_closed(self, closed: bool) -> None:
        """The binary gripper command skills use: vacuum on/off, or fingers closed/open."""
        if self.robot.gripper == "vacuum":
            if closed != self._vacuum_cmd:
                self.set_vacuum(closed)
        else:
            self.set_gripper_opening(0.0 if closed else 0.085)

    def external_force_n(self) -> float:
        """Magnitude of the net contact force the environment exerts on the arm and gripper (N),
        what a wrist force/torque sensor or a joint-torque estimate reports.

        A free object the suction cup is sealed on counts as part of the arm: its contacts with
        anything but the robot count, the pad's contact with it (the grasp) does not. Other pad
        contacts count net of the adhesion pull on them (the vacuum is internal to the cup)."""
        m, d = self.model, self.data
        geoms = d.contact.geom[: d.ncon]
        if len(geoms) == 0:
            return 0.0
        obj = self.geom_object[geoms]
        on_arm = obj == self.robot_index
        if self.robot.gripper == "vacuum" and self._held in self._free_index:
            on_arm |= obj == self._held
        pick = np.flatnonzero(on_arm[:, 0] != on_arm[:, 1])
        if len(pick) == 0:
            return 0.0
        pull_n, on_pad = 0.0, np.zeros(len(geoms), dtype=bool)
        if self.robot.gripper == "vacuum" and d.ctrl[self._vac_act] > 0.0:
            # MuJoCo's adhesion: actuator force split evenly over the cup body's contacts,
            # each pulling along its normal
            on_pad = (geoms == self._pad_geom).any(axis=1) & (d.contact.exclude[: d.ncon] <= 1)
            if on_pad.any():
                pull_n = float(d.actuator_force[self._vac_act]) / int(on_pad.sum())
        total = np.zeros(3)
        f6 = np.zeros(6)
        frames = d.contact.frame[: d.ncon]
        for i, pad, arm_is_2 in zip(
            pick.tolist(), on_pad[pick].tolist(), on_arm[pick, 1].tolist(), strict=True
        ):
            mujoco.mj_contactForce(m, d, i, f6)
            frame = frames[i].reshape(3, 3)
            f_world = frame.T @ f6[:3]  # on geom 2, contact frame -> world
            if pad:  # normal (frame row 0) points from geom 1 to geom 2
                f_world = f_world - pull_n * frame[0]
            total += f_world if arm_is_2 else -f_world
        return float(np.linalg.norm(total))

    @property
    def T_world_base(self) -> np.ndarray:
        """(4, 4) pose of the arm's base in the world."""
        b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "robot/base")
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, self.model.body_quat[b])  # the base is fixed to the world
        T = np.eye(4)
        T[:3, :3] = R.reshape(3, 3)
        T[:3, 3] = self.model.body_pos[b]
        return T

    def proprioception(self) -> Proprioception:
        return Proprioception(
            q_rad=self.joint_positions(),
            qd_rad_s=self.joint_velocities(),
            T_world_tcp=self.T_world_tcp(),
            tau_nm=self.data.ctrl[self._arm_act].copy(),
            gripper=self.gripper_state(),
        )

    # ------------------------------------------------------------------ objects
    def _check(self, kind: str, name: str, table: dict[str, int]) -> None:
        if name not in table:
            raise UnknownNameError(kind, name, table)

    def _write_free(self, name: str, pos: np.ndarray, quat: np.ndarray) -> None:
        a, v = self._free_qadr[name], self._free_vadr[name]
        self.data.qpos[a : a + 3] = pos
        self.data.qpos[a + 3 : a + 7] = quat / np.linalg.norm(quat)
        self.data.qvel[v : v + 6] = 0.0

    def _write_joint(self, name: str, value: float) -> None:
        j = self._joint[name]
        self.data.qpos[self.model.jnt_qposadr[j]] = value
        self.data.qvel[self.model.jnt_dofadr[j]] = 0.0

    def set_object_pose(self, name: str, pos_m: np.ndarray, quat_wxyz: np.ndarray) -> None:
        """Teleport a free object (velocity zeroed) and recompute kinematics."""
        self._check("free object", name, self._free_qadr)
        self._write_free(name, np.asarray(pos_m, float), np.asarray(quat_wxyz, float))
        mujoco.mj_forward(self.model, self.data)

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(pos_m (3,), quat_wxyz (4,)) of an object's body frame in the world."""
        self._check("object", name, self._body)
        b = self._body[name]
        return self.data.xpos[b].copy(), self.data.xquat[b].copy()

    def set_articulation(self, name: str, value: float) -> None:
        """Set a jointed object's displacement (m or rad), at rest."""
        self._check("jointed object", name, self._joint)
        self._write_joint(name, value)
        mujoco.mj_forward(self.model, self.data)

    def articulation(self, name: str) -> float:
        self._check("jointed object", name, self._joint)
        return float(self.data.qpos[self.model.jnt_qposadr[self._joint[name]]])

    def articulation_names(self) -> list[str]:
        return list(self._joint)

    def articulation_range(self, name: str) -> tuple[float, float]:
        """(low, high) displacement of a jointed object, in m (slide) or rad (hinge)."""
        self._check("jointed object", name, self._joint)
        lo, hi = self.model.jnt_range[self._joint[name]]
        return float(lo), float(hi)

    def articulation_unit(self, name: str) -> str:
        """ "m" for a slide joint, "rad" for a hinge."""
        self._check("jointed object", name, self._joint)
        slide = self.model.jnt_type[self._joint[name]] == mujoco.mjtJoint.mjJNT_SLIDE
        return "m" if slide else "rad"

    # ------------------------------------------------------------------ indicators
    def set_indicator(self, name: str, on: bool) -> None:
        if name not in self._indicator_on:
            raise UnknownNameError("indicator", name, self._indicator_on)
        self._indicator_on[name] = bool(on)
        ind = next(i for i in self.scene.indicators if i.name == name)
        if ind.mode == "level":
            self._write_joint(ind.driver, self._level_driver_value(ind.driver, on))
            mujoco.mj_forward(self.model, self.data)
        self._sync_indicators(initial=True)

    def _level_driver_value(self, driver: str, on: bool) -> float:
        lo, hi = self.model.jnt_range[self._joint[driver]]
        return float(hi if on else lo)

    def indicator(self, name: str) -> bool:
        if name not in self._indicator_on:
            raise UnknownNameError("indicator", name, self._indicator_on)
        return self._indicator_on[name]

    def _sync_indicators(self, initial: bool = False) -> None:
        qpos = self.data.qpos
        # this runs every physics step: while no driver crosses its threshold nothing can
        # change (a level light already shows its driver), so skip the full pass
        steady = self._steady
        if not initial and steady is not None:
            pressed = (qpos[self._driver_adr] > self._driver_threshold).tolist()
            if pressed == steady:
                return
        for ind, adr in zip(self.scene.indicators, self._driver_qadr, strict=True):
            pressed = bool(qpos[adr] > ind.threshold)
            was = self._driver_pressed.get(ind.name, pressed)
            on_before = self._indicator_on[ind.name]
            if ind.mode == "level":
                self._indicator_on[ind.name] = pressed
            elif pressed and not was and not initial:
                self._indicator_on[ind.name] = not on_before
            self._driver_pressed[ind.name] = pressed
            # this runs every physics step: write the colour only when the light changes
            if initial or self._indicator_on[ind.name] != on_before:
                rgba = ind.on_rgba if self._indicator_on[ind.name] else ind.off_rgba
                self.model.geom_rgba[self._vis_geoms[ind.object]] = rgba
        # the drivers' pressed states this pass left, when a pass with the same ones would
        # change nothing (every level light equals its driver's state)
        steady = [self._driver_pressed[ind.name] for ind in self.scene.indicators]
        levels_agree = all(
            self._indicator_on[ind.name] == pressed
            for ind, pressed in zip(self.scene.indicators, steady, strict=True)
            if ind.mode == "level"
        )
        self._steady = steady if levels_agree else None

    # ------------------------------------------------------------------ ground truth
    def contacts(self) -> frozenset[frozenset[str]]:
        """Unordered pairs of object names in contact now ("robot", "floor" included)."""
        d, c = self.data, self._all_contacts()
        pairs: set[frozenset[str]] = set()
        names = (*self._contact_names, FLOOR)
        geoms = c.contact.geom[: c.ncon]
        objs = self.geom_object[geoms] if len(geoms) else np.zeros((0, 2), np.int32)
        keep = (
            (c.contact.dist[: c.ncon] <= CONTACT_DIST_M)
            & (objs != -1).all(axis=1)
            & (objs[:, 0] != objs[:, 1])
        )
        floor = len(names) - 1
        for a, b in objs[keep]:  # the floor's index is -2 in geom_object: name it explicitly
            pairs.add(frozenset((names[floor if a == -2 else a], names[floor if b == -2 else b])))
        if self.robot.gripper != "vacuum":
            pairs |= self._near_pads()
        if self.vacuum_mode == "weld":  # a welded object hangs on the cup even with a gap
            for name, eq in self._welds.items():
                if d.eq_active[eq]:
                    pairs.add(frozenset((name, ROBOT)))
        return frozenset(pairs)

    def _all_contacts(self) -> mujoco.MjData:
        """Data whose contact list holds every contact now: `self.data`, unless an island
        sleeps (MuJoCo skips collisions inside sleeping islands, so a block asleep on the
        table has no contact with it); then a scratch copy of the configuration, with
        collision run over all geoms with sleep off."""
        m, d = self.model, self.data
        if d.ntree_awake == m.ntree or not m.opt.enableflags & _SLEEP:
            return d
        if self._scratch is None:
            self._scratch = mujoco.MjData(m)
        s = self._scratch
        s.qpos[:], s.mocap_pos[:], s.mocap_quat[:] = d.qpos, d.mocap_pos, d.mocap_quat
        with self._sleep_off():
            mujoco.mj_kinematics(m, s)
            mujoco.mj_collision(m, s)
        return s

    @contextmanager
    def _sleep_off(self) -> Iterator[None]:
        """MuJoCo's sleep flag cleared for the block (every body computed), then restored."""
        flags = self.model.opt.enableflags
        self.model.opt.enableflags = flags & ~_SLEEP
        try:
            yield
        finally:
            self.model.opt.enableflags = flags

    def _near_pads(self) -> set[frozenset[str]]:
        """(object, robot) pairs for objects within `CONTACT_DIST_M` of a finger pad. A closed
        grip chatters (its opening swings a few mm every ~20 steps) and on some steps no pad
        contact exists though the object is held, so a held object counts as touched."""
        m, d = self.model, self.data
        out: set[frozenset[str]] = set()
        geoms = self._solid_geoms
        for pad in self._finger_pads:
            gap = np.linalg.norm(d.geom_xpos[geoms] - d.geom_xpos[pad], axis=1)
            near = geoms[gap - m.geom_rbound[geoms] - m.geom_rbound[pad] <= CONTACT_DIST_M]
            for g in near:
                # mj_geomDistance answers distmax itself for anything farther: ask past it
                far_m = 2 * CONTACT_DIST_M
                if mujoco.mj_geomDistance(m, d, pad, int(g), far_m, None) <= CONTACT_DIST_M:
                    out.add(frozenset((self._contact_names[self.geom_object[g]], ROBOT)))
        return out

    def _aabb(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        m, d = self.model, self.data
        geoms = self._obj_geoms[name]
        if len(geoms) == 0:
            geoms = self._vis_geoms[name]
        R = d.geom_xmat[geoms].reshape(-1, 3, 3)
        c = d.geom_xpos[geoms] + np.einsum("nij,nj->ni", R, m.geom_aabb[geoms, :3])
        h = np.einsum("nij,nj->ni", np.abs(R), m.geom_aabb[geoms, 3:])
        return (c - h).min(axis=0), (c + h).max(axis=0)

    def snapshot(self) -> WorldSnapshot:
        """Ground truth for oracles: poses, velocities, bounds, joints, lights, contacts."""
        m, d = self.model, self.data
        objects = {}
        vel = np.zeros(6)
        for name, b in self._body.items():
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)
            lo, hi = self._aabb(name)
            objects[name] = ObjectState(
                pos_m=d.xpos[b].copy(),
                quat_wxyz=d.xquat[b].copy(),
                linvel_m_s=vel[3:].copy(),
                angvel_rad_s=vel[:3].copy(),
                aabb_min_m=lo,
                aabb_max_m=hi,
            )
        return WorldSnapshot(
            time_s=self.time_s,
            objects=objects,
            joints={n: self.articulation(n) for n in self._joint},
            indicators=dict(self._indicator_on),
            contacts=self.contacts(),
            roots=dict(self._roots),
        )
