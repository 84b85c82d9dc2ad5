"""Differential inverse kinematics of the TCP with mink: one velocity-limited QP per tick.

Each step solves mink's QP (solver "daqp") over Δq: a `FrameTask` on `robot/tcp` (dead-beat
gain, Levenberg-Marquardt damping against unreachable targets), a `PostureTask` toward a rest
posture with a small cost (chooses among IK branches, keeps away from singularities), under a
`ConfigurationLimit` (joint range) and a `VelocityLimit` (|Δq| ≤ velocity_scale·qd_max·dt).
`step` is one control tick of a streaming controller; `solve` iterates ticks until the pose is
within tolerance, so its q path is itself executable at `dt_s`.

The QP is assembled here (`ArmIK._solve_qp`) with mink's arithmetic in mink's order, so its
solution is the one `mink.solve_ik` returns, bit for bit (tests/test_control_ik.py checks): mink's
general plumbing (problem objects, limit checks, constant rows rebuilt every call) cost more
than the QP itself at 50 ticks per second.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import daqp
import mink
import mujoco
import numpy as np

from mars_skills.control.arm_model import N_ARM, ArmModel
from mars_skills.control.se3 import rotation_angle
from mars_skills.robots import JOINT_NAMES, TCP_SITE

_QP_SOLVER = "daqp"
_DAQP_NO_LOWER_BOUND = -1e30  # what qpsolvers passes daqp for a row with an upper bound only


class IKStatus(enum.Enum):
    CONVERGED = "converged"
    """The TCP is within both tolerances at `q_rad`."""
    MAX_ITERATIONS = "max_iterations"
    """Not (yet) within tolerance: after one `step` this means "keep streaming"; after `solve`
    the target is unreachable or further away than max_iters ticks allow."""
    SOLVER_FAILED = "solver_failed"
    """The QP had no solution (e.g. q_now further outside the joint range than one step can
    recover) or an input was not finite; `q_rad` is q_now (non-finite entries: 0, clipped to
    the range), so a streaming caller holds still."""


@dataclass(frozen=True)
class IKConfig:
    """dt_s: control tick (s), sets the per-step joint motion bound qd_max·velocity_scale·dt;
    max_iters: ticks `solve` may take; tolerances in m and rad; posture_cost: weight of the
    rest-posture task (the frame task has weight 1 per m and per rad); damping: Levenberg-
    Marquardt damping of the QP; velocity_scale in (0, 1]: share of the robot's qd_max used."""

    dt_s: float = 0.01
    max_iters: int = 500
    position_tolerance_m: float = 1e-3
    orientation_tolerance_rad: float = 1e-2
    posture_cost: float = 1e-3
    damping: float = 1e-6
    velocity_scale: float = 1.0

    def __post_init__(self) -> None:
        checks = {
            "dt_s": self.dt_s > 0,
            "max_iters": self.max_iters >= 1,
            "position_tolerance_m": self.position_tolerance_m > 0,
            "orientation_tolerance_rad": self.orientation_tolerance_rad > 0,
            "posture_cost": self.posture_cost >= 0,
            "damping": self.damping >= 0,
            "velocity_scale": 0 < self.velocity_scale <= 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"IKConfig.{name}={getattr(self, name)!r} is out of range")


@dataclass(frozen=True)
class IKResult:
    """q_rad (6,) the new joint angles; errors of the TCP at q_rad vs the target (m, rad);
    iterations: QP steps taken."""

    status: IKStatus
    q_rad: np.ndarray
    position_error_m: float
    orientation_error_rad: float
    iterations: int


class ArmIK:
    """Velocity-limited differential IK for one arm; not thread-safe (one mink configuration).

    `q_rest_rad` (6,) is the posture the PostureTask pulls toward (default: robot home).
    """

    def __init__(
        self, arm: ArmModel, config: IKConfig, q_rest_rad: np.ndarray | None = None
    ) -> None:
        self.arm = arm
        self.config = config
        model = arm.model
        self._configuration = mink.Configuration(model)
        self._frame_task = mink.FrameTask(
            TCP_SITE, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1.0
        )
        self._posture_task = mink.PostureTask(model, cost=config.posture_cost)
        q_rest = arm.robot.q_home_rad if q_rest_rad is None else q_rest_rad
        self._posture_task.set_target(np.asarray(q_rest, dtype=float))
        self._qd_max = arm.qd_max_rad_s * config.velocity_scale
        self._limits = [
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(model, dict(zip(JOINT_NAMES, self._qd_max, strict=True))),
        ]
        self._tasks = [self._frame_task, self._posture_task]
        self._step_max = self._qd_max * config.dt_s
        self._site = arm.tcp_site_id
        self._init_qp()

    def _init_qp(self) -> None:
        """What `_solve_qp` reuses every tick: the constant rows of the QP (the posture task's
        weighted Jacobian, the limits' G and the velocity bounds), as mink builds them."""
        limit, velocity = self._limits
        assert isinstance(limit, mink.ConfigurationLimit)
        assert isinstance(velocity, mink.VelocityLimit)
        model = self.arm.model
        if limit.projection_matrix is None or velocity.projection_matrix is None:
            raise ValueError("ArmIK: every arm joint needs a position range and a speed limit")
        simple = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        if model.neq > 0 or not all(int(t) in simple for t in model.jnt_type):
            raise ValueError("ArmIK: the arm model must have hinge or slide joints only")
        self._limit, self._velocity = limit, velocity
        posture_jacobian = np.eye(model.nv)  # PostureTask.compute_jacobian
        self._posture_weighted_jacobian = self._posture_task.cost[:, None] * posture_jacobian
        self._G = np.vstack(
            [
                limit.projection_matrix,
                -limit.projection_matrix,
                velocity.projection_matrix,
                -velocity.projection_matrix,
            ]
        )
        dt = self.config.dt_s
        self._h_velocity = [dt * velocity.limit, dt * velocity.limit]
        self._n_rows = self._G.shape[0]

    def _solve_qp(self) -> np.ndarray | None:
        """`mink.solve_ik(configuration, tasks, dt, "daqp", damping, limits=limits)` at the
        configuration's q (the tangent velocity v, (6,) rad/s), or None when the QP fails."""
        c, cfg = self._configuration, self.config
        model, q = c.model, c.q
        # FrameTask.compute_qp_residual
        wj_frame, we_frame, mu_frame = self._frame_task.compute_qp_residual(c)
        # PostureTask: error q ⊖ q_rest; Jacobian I (Task._weighted_residual)
        posture = self._posture_task
        error = np.empty(model.nv)
        mujoco.mj_differentiatePos(model, error, 1.0, posture.target_q, q)
        we_posture = posture.cost * (-posture.gain * error)
        mu_posture = posture.lm_damping * float(we_posture @ we_posture)
        # solve_ik._compute_qp_objective
        mu_total = 0.0
        mu_total += mu_frame
        mu_total += mu_posture
        W = np.vstack([wj_frame, self._posture_weighted_jacobian])
        H = W.T @ W
        f = -(np.concatenate([we_frame, we_posture]) @ W)
        H.flat[:: model.nv + 1] += cfg.damping + mu_total
        # ConfigurationLimit.compute_qp_inequalities, then VelocityLimit's constant bounds
        limit = self._limit
        to_upper, from_lower = np.empty(model.nv), np.empty(model.nv)
        mujoco.mj_differentiatePos(model, to_upper, 1.0, q, limit.upper)
        mujoco.mj_differentiatePos(model, from_lower, 1.0, limit.lower, q)
        p_min = limit.gain * from_lower[limit.indices]
        p_max = limit.gain * to_upper[limit.indices]
        h = np.hstack([p_max, p_min, *self._h_velocity])
        # qpsolvers.solvers.daqp_.daqp_solve_problem
        blower = np.full(self._n_rows, _DAQP_NO_LOWER_BOUND)
        sense = np.zeros(self._n_rows, dtype=np.intc)
        x, _, exitflag, _ = daqp.solve(H, f, self._G, h, blower, sense, primal_start=None)
        if exitflag <= 0:
            return None
        v: np.ndarray = x / cfg.dt_s
        return v

    def _errors(self, T_world_target: np.ndarray) -> tuple[float, float]:
        d = self._configuration.data
        p = d.site_xpos[self._site]
        R = d.site_xmat[self._site].reshape(3, 3)
        pos_err = float(np.linalg.norm(T_world_target[:3, 3] - p))
        return pos_err, rotation_angle(R, T_world_target[:3, :3])

    def _within(self, errors: tuple[float, float]) -> bool:
        return (
            errors[0] <= self.config.position_tolerance_m
            and errors[1] <= self.config.orientation_tolerance_rad
        )

    def _tick(self, q: np.ndarray) -> np.ndarray | None:
        """One QP step from q (configuration already at q); None when the QP fails."""
        v = self._solve_qp()
        if v is None:
            return None
        dq = np.clip(v * self.config.dt_s, -self._step_max, self._step_max)
        q_new = np.clip(q + dq, self.arm.q_min_rad, self.arm.q_max_rad)
        if not np.isfinite(q_new).all():
            return None
        return q_new

    def _run(self, q_now: np.ndarray, T_world_target: np.ndarray, max_iters: int) -> IKResult:
        q = np.asarray(q_now, dtype=float)
        T = np.asarray(T_world_target, dtype=float)
        if q.shape != (N_ARM,) or T.shape != (4, 4):
            raise ValueError(f"q_now {q.shape} must be (6,), T_world_target {T.shape} (4, 4)")
        finite_q = bool(np.isfinite(q).all())
        q_safe = (
            q.copy()
            if finite_q
            else np.clip(np.nan_to_num(q), self.arm.q_min_rad, self.arm.q_max_rad)
        )
        if not (finite_q and np.isfinite(T).all()):
            return IKResult(IKStatus.SOLVER_FAILED, q_safe, np.inf, np.inf, 0)
        self._frame_task.set_target(mink.SE3.from_matrix(T))
        self._configuration.update(q)
        errors = self._errors(T)
        iterations = 0
        while iterations < max_iters and not self._within(errors):
            q_new = self._tick(q)
            iterations += 1
            if q_new is None:
                pos, rot = errors
                return IKResult(IKStatus.SOLVER_FAILED, q_safe, pos, rot, iterations)
            q = q_new
            self._configuration.update(q)
            errors = self._errors(T)
        status = IKStatus.CONVERGED if self._within(errors) else IKStatus.MAX_ITERATIONS
        return IKResult(status, q.copy(), errors[0], errors[1], iterations)

    def step(self, q_now_rad: np.ndarray, T_world_target: np.ndarray) -> IKResult:
        """One tick toward `T_world_target` (4, 4): the new q (6,) is inside the joint range
        and within qd_max·velocity_scale·dt_s of `q_now_rad` per joint. Already within
        tolerance → q_now, CONVERGED, 0 iterations."""
        return self._run(q_now_rad, T_world_target, 1)

    def solve(self, q_now_rad: np.ndarray, T_world_target: np.ndarray) -> IKResult:
        """Ticks from `q_now_rad` until within tolerance (CONVERGED) or `max_iters`
        (MAX_ITERATIONS, e.g. an unreachable target: q_rad is the closest pose reached)."""
        return self._run(q_now_rad, T_world_target, self.config.max_iters)
