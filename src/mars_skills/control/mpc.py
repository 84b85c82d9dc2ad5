"""Receding-horizon MPC of the TCP pose: a nonlinear program in CasADi, solved by Fatrop.

State x = (p (3) m, v (3) m/s, q (4) unit quaternion w, x, y, z), all in the world frame; input
u = (a (3) m/s², ω (3) rad/s, world frame). Discrete dynamics with step dt (zero-order hold):

    p⁺ = p + v dt + a dt²/2,   v⁺ = v + a dt,   q⁺ = δ(ω dt) ⊗ q,
    δ(φ) = (1, φ/2) / √(1 + |φ/2|²)

δ is the Cayley map: a unit quaternion for every ω (so |q| = 1 is kept without a constraint),
smooth at ω = 0 (no sin(|ω|)/|ω|), and a rotation by 2·atan(|ω| dt/2) ≈ |ω| dt about ω.
A quaternion rather than a rotation vector: the orientation never meets a wrap-around or
gimbal singularity, whatever the start and goal; its orientation error is a quadratic form,

    e_R(q)² = 4 |vec(q_goal* ⊗ q)|² = 4 sin²(θ/2)   (≈ θ², θ the angle to the goal)

which is sign-invariant (q and −q) and exact in the decision variables, so the only
nonlinearity of the NLP is the bilinear rotation update. Cost:

    Σ_{k=1}^{N-1} ℓ(x_k) + w_terminal ℓ(x_N) + Σ_{k=0}^{N-1} w_effort (|a_k|² + |ω_k|²)
    ℓ(x) = w_position |p − p_goal|² + w_orientation e_R² + w_velocity |v|²

subject to per-axis |v_k| ≤ max_speed, |a_k| ≤ max_accel, |ω_k| ≤ max_angular_speed and
workspace_min ≤ p_k ≤ workspace_max for k = 1 … N (x_0 is the measured state).

Solver: the NLP is a multiple-shooting optimal control problem; Fatrop (CasADi's structure-
exploiting interior-point plugin, exact Hessian) solves it in ~1.3 ms median (p90 1.7 ms) for
N = 10, against ~3 ms for IPOPT and ~1.9 ms median with 30 ms outliers and 2-4 % iteration-
limit hits for `sqpmethod` + `qrqp` with a Gauss-Newton Hessian (measured on one core; see
`mars_skills.bench.control`). Each solve starts from the previous solution shifted by one step
(warm start: the primal guess; an interior-point method gains little from more); `reset()`
drops it. `solver="ipopt"` is kept as a slower, independent cross-check.

`MPCConfig.jit` compiles the NLP's functions (cost, constraints and their derivatives) to C
with the system's C compiler, once per process and structure (about 10 CPU-s): each solve then
costs about a quarter less, with the same numbers, to the bit (no fused multiply-add; see
tests/test_control_mpc.py). Without a working compiler it falls back to CasADi's interpreter.
"""

from __future__ import annotations

import contextlib
import enum
import functools
import tempfile
import time
import warnings
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import mujoco
import numpy as np

Vec3 = tuple[float, float, float]
MPCSolver = Literal["fatrop", "ipopt"]

_NX, _NU = 10, 6
_FEAS_TOL = 1e-5  # bound / dynamics violation above which a returned iterate is not trusted


class MPCStatus(enum.Enum):
    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    """No trajectory meets the bounds (e.g. the TCP is outside the workspace or faster than
    it can brake); waypoints hold the current pose."""
    MAX_ITERATIONS = "max_iterations"
    """The iteration limit was hit; waypoints are the last iterate if it meets the dynamics
    and bounds, else they hold the current pose."""
    SOLVER_ERROR = "solver_error"
    """The solver failed for another reason; waypoints hold the current pose."""
    INVALID_INPUT = "invalid_input"
    """A non-finite input; waypoints is empty (0, 4, 4)."""


@dataclass(frozen=True)
class MPCConfig:
    """Horizon `horizon` steps of `dt_s` seconds; limits per axis; weights of the cost above;
    workspace box (world frame, m; the z minimum is the floor or table height); solver
    options (`solver`, `max_iterations`, `tolerance`, `jit`: compile the NLP to C, see the
    module docstring)."""

    horizon: int = 10
    dt_s: float = 0.05
    max_speed_m_s: float = 0.5
    max_accel_m_s2: float = 2.0
    max_angular_speed_rad_s: float = 1.5
    w_position: float = 20.0
    w_orientation: float = 2.0
    w_effort: float = 0.01
    w_terminal: float = 10.0
    w_velocity: float = 0.1
    workspace_min_m: Vec3 = (-2.0, -2.0, 0.0)
    workspace_max_m: Vec3 = (2.0, 2.0, 2.5)
    solver: MPCSolver = "fatrop"
    max_iterations: int = 100
    tolerance: float = 1e-7
    jit: bool = False

    def __post_init__(self) -> None:
        positive = ("dt_s", "max_speed_m_s", "max_accel_m_s2", "max_angular_speed_rad_s")
        weights = ("w_position", "w_orientation", "w_effort", "w_terminal", "w_velocity")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"MPCConfig.{name}={getattr(self, name)!r}; must be > 0")
        for name in weights:
            if not getattr(self, name) >= 0:
                raise ValueError(f"MPCConfig.{name}={getattr(self, name)!r}; must be ≥ 0")
        if self.w_effort <= 0:
            raise ValueError(f"MPCConfig.w_effort={self.w_effort!r}; must be > 0")
        if self.horizon < 1 or self.max_iterations < 1 or not self.tolerance > 0:
            raise ValueError(
                f"MPCConfig: horizon={self.horizon}, max_iterations={self.max_iterations}, "
                f"tolerance={self.tolerance}; need ≥ 1, ≥ 1, > 0"
            )
        if len(self.workspace_min_m) != 3 or len(self.workspace_max_m) != 3:
            raise ValueError("MPCConfig.workspace_min_m / workspace_max_m need 3 values")
        if not all(
            lo < hi for lo, hi in zip(self.workspace_min_m, self.workspace_max_m, strict=True)
        ):
            raise ValueError(
                f"MPCConfig: workspace_min_m={self.workspace_min_m} must be < "
                f"workspace_max_m={self.workspace_max_m} on every axis"
            )
        if self.solver not in ("fatrop", "ipopt"):
            raise ValueError(f"MPCConfig.solver={self.solver!r}; valid: fatrop, ipopt")


@dataclass(frozen=True)
class MPCResult:
    """The predicted trajectory over the horizon (N steps, world frame).

    waypoints (N, 4, 4): T_world_tcp after steps 1 … N; velocities_m_s (N, 3): v_1 … v_N;
    accels_m_s2 (N, 3) and angular_velocities_rad_s (N, 3): the inputs u_0 … u_{N-1};
    solve_time_s: wall time of the solver call; iterations; cost (NaN if none). Failed solves
    hold the current pose with zero velocity and inputs; INVALID_INPUT gives empty arrays.
    """

    status: MPCStatus
    waypoints: np.ndarray
    velocities_m_s: np.ndarray
    accels_m_s2: np.ndarray
    angular_velocities_rad_s: np.ndarray
    solve_time_s: float
    iterations: int
    cost: float

    @property
    def velocity_m_s(self) -> np.ndarray:
        """(3,) v_1: the TCP velocity at the end of the first step (zeros if none)."""
        return self.velocities_m_s[0] if len(self.velocities_m_s) else np.zeros(3)

    @property
    def accel_m_s2(self) -> np.ndarray:
        """(3,) a_0: the linear acceleration to apply now (zeros if none)."""
        return self.accels_m_s2[0] if len(self.accels_m_s2) else np.zeros(3)

    @property
    def angular_velocity_rad_s(self) -> np.ndarray:
        """(3,) ω_0: the angular velocity to apply now (zeros if none)."""
        return (
            self.angular_velocities_rad_s[0] if len(self.angular_velocities_rad_s) else np.zeros(3)
        )


def _qmul(a: Any, b: Any) -> Any:
    """Hamilton product of (4,) CasADi quaternions (w, x, y, z)."""
    aw, av, bw, bv = a[0], a[1:4], b[0], b[1:4]
    return ca.vertcat(aw * bw - ca.dot(av, bv), aw * bv + bw * av + ca.cross(av, bv))


def quat_to_mat(quats: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 4) quaternions (w, x, y, z), normalized first."""
    q = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=float).ravel())
    return quat


_N_WEIGHTS = 5  # w_position, w_orientation, w_effort, w_terminal, w_velocity


# C flags of the JIT: optimized, and no contraction of a*b+c into one fused multiply-add
# (rounded once, not twice), so the compiled functions compute what CasADi's interpreter does;
# no cleanup by CasADi: `_solver` builds in a temporary folder and removes it itself
_JIT_OPTIONS: dict[str, Any] = {"flags": ["-O2", "-ffp-contract=off"], "cleanup": False}


@functools.lru_cache(maxsize=32)
def _solver(
    N: int, dt: float, solver: MPCSolver, max_iterations: int, tolerance: float, jit: bool
) -> ca.Function:
    """The NLP and its solver for one structure, built once per process (tens of ms; with
    `jit` about 10 CPU-s, or CasADi's interpreter with a warning if compiling fails).

    The weights, the start state and the goal are parameters and the bounds are inputs, so
    skills that differ only in those share one compiled solver."""
    xs = [ca.SX.sym(f"x{k}", _NX) for k in range(N + 1)]
    us = [ca.SX.sym(f"u{k}", _NU) for k in range(N)]
    par = ca.SX.sym("par", _NX + 3 + 4 + _N_WEIGHTS)  # x_0, p_goal, q_goal, weights
    p_goal, q_goal = par[_NX : _NX + 3], par[_NX + 3 : _NX + 7]
    w_position, w_orientation, w_effort, w_terminal, w_velocity = (
        par[_NX + 7 + i] for i in range(_N_WEIGHTS)
    )
    q_goal_conj = ca.vertcat(q_goal[0], -q_goal[1:4])

    def stage(x: Any) -> Any:
        e_rot = _qmul(q_goal_conj, x[6:10])[1:4]
        return (
            w_position * ca.sumsqr(x[0:3] - p_goal)
            + w_orientation * 4.0 * ca.sumsqr(e_rot)
            + w_velocity * ca.sumsqr(x[3:6])
        )

    cost: Any = 0
    g = [xs[0] - par[:_NX]]
    for k in range(N):
        x, u = xs[k], us[k]
        a, half_phi = u[0:3], u[3:6] * (dt / 2)
        dq = ca.vertcat(1, half_phi) / ca.sqrt(1 + ca.sumsqr(half_phi))
        x_next = ca.vertcat(
            x[0:3] + x[3:6] * dt + a * (dt * dt / 2), x[3:6] + a * dt, _qmul(dq, x[6:10])
        )
        g.append(xs[k + 1] - x_next)
        cost += w_effort * ca.sumsqr(u)
        cost += (w_terminal if k == N - 1 else 1.0) * stage(xs[k + 1])
    z = ca.vertcat(*[ca.vertcat(xs[k], us[k]) for k in range(N)], xs[N])
    nlp = {"x": z, "f": cost, "g": ca.vertcat(*g), "p": par}
    opts: dict[str, Any] = {"expand": True, "print_time": False, "error_on_fail": False}
    if solver == "fatrop":
        opts |= {
            "structure_detection": "auto",
            "equality": [True] * (_NX * (N + 1)),
            "fatrop": {"print_level": 0, "max_iter": max_iterations, "tol": tolerance},
        }
    else:
        opts |= {
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "max_iter": max_iterations,
                "tol": tolerance,
                "warm_start_init_point": "yes",
                "mu_init": 1e-3,
            }
        }
    if jit:
        compiled: dict[str, Any] = {
            "jit": True,
            "compiler": "shell",
            "jit_options": _JIT_OPTIONS,
            "jit_cleanup": False,  # the folder below goes, with the library already loaded
        }
        # CasADi writes its C file and the library into the working directory: build in a
        # temporary one, removed once the library is loaded
        try:
            with (
                tempfile.TemporaryDirectory(
                    prefix="mars_mpc_jit_", ignore_cleanup_errors=True
                ) as d,
                contextlib.chdir(d),
            ):
                return ca.nlpsol("pose_mpc", solver, nlp, opts | compiled)
        except RuntimeError as e:
            why = str(e).strip().splitlines()[-1][:200]
            warnings.warn(
                f"MPC: compiling the NLP failed ({why}); using CasADi's interpreter", stacklevel=2
            )
    return ca.nlpsol("pose_mpc", solver, nlp, opts)


class PoseMPC:
    """The TCP pose MPC. Its solver comes from a per-process cache (see `_solver`); the
    instance holds the bounds and the warm start."""

    def __init__(self, config: MPCConfig) -> None:
        self.config = config
        self._solver = _solver(
            config.horizon,
            config.dt_s,
            config.solver,
            config.max_iterations,
            config.tolerance,
            config.jit,
        )
        self._weights = np.array(
            [
                config.w_position,
                config.w_orientation,
                config.w_effort,
                config.w_terminal,
                config.w_velocity,
            ]
        )
        N = config.horizon
        lb_x = np.full((N + 1, _NX), -np.inf)
        ub_x = np.full((N + 1, _NX), np.inf)
        lb_x[1:, 0:3], ub_x[1:, 0:3] = config.workspace_min_m, config.workspace_max_m
        lb_x[1:, 3:6], ub_x[1:, 3:6] = -config.max_speed_m_s, config.max_speed_m_s
        u_max = np.array([config.max_accel_m_s2] * 3 + [config.max_angular_speed_rad_s] * 3)
        lb_u, ub_u = np.tile(-u_max, (N, 1)), np.tile(u_max, (N, 1))
        self._lbz, self._ubz = self._pack(lb_x, lb_u), self._pack(ub_x, ub_u)
        self._z_prev: np.ndarray | None = None

    def _pack(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Interleave states (N+1, 10) and inputs (N, 6) as x_0, u_0, x_1, …, x_N."""
        N = self.config.horizon
        return np.concatenate([np.hstack([X[:N], U]).ravel(), X[N]])

    def _unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        N = self.config.horizon
        stages = z[: N * (_NX + _NU)].reshape(N, _NX + _NU)
        return np.vstack([stages[:, :_NX], z[N * (_NX + _NU) :]]), stages[:, _NX:]

    # ------------------------------------------------------------------ solving
    def reset(self) -> None:
        """Forget the warm start (call when the task or the arm's state jumps)."""
        self._z_prev = None

    def _initial_guess(self, x0: np.ndarray) -> np.ndarray:
        N = self.config.horizon
        if self._z_prev is None:
            return self._pack(np.tile(x0, (N + 1, 1)), np.zeros((N, _NU)))
        X, U = self._unpack(self._z_prev)
        X = np.vstack([X[1:], X[-1:]])
        U = np.vstack([U[1:], U[-1:]])
        X[0] = x0
        return self._pack(X, U)

    def _hold(
        self, status: MPCStatus, p: np.ndarray, R: np.ndarray, t_s: float, iterations: int
    ) -> MPCResult:
        """The current pose repeated over the horizon, zero velocity and inputs."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        N = self.config.horizon
        zeros = np.zeros((N, 3))
        return MPCResult(
            status,
            np.tile(T, (N, 1, 1)),
            zeros,
            zeros.copy(),
            zeros.copy(),
            t_s,
            iterations,
            np.nan,
        )

    def _violation(self, z: np.ndarray, g: np.ndarray) -> float:
        over = np.maximum(z - self._ubz, 0.0) + np.maximum(self._lbz - z, 0.0)
        return float(max(np.max(over), np.max(np.abs(g))))

    def solve(
        self,
        p_now_m: np.ndarray,
        v_now_m_s: np.ndarray,
        R_now: np.ndarray,
        p_goal_m: np.ndarray,
        R_goal: np.ndarray,
    ) -> MPCResult:
        """Plan from the TCP state (p (3,) m, v (3,) m/s, R (3, 3), world frame) to the goal pose
        (p_goal (3,), R_goal (3, 3)). Never raises on numbers: a non-finite input gives
        INVALID_INPUT, a failed solve a status (see `MPCStatus`); wrong shapes raise ValueError.
        """
        arrays = [np.asarray(a, dtype=float) for a in (p_now_m, v_now_m_s, R_now, p_goal_m, R_goal)]
        p, v, R, p_goal, R_goal_ = arrays
        shapes = tuple(a.shape for a in arrays)
        if shapes != ((3,), (3,), (3, 3), (3,), (3, 3)):
            raise ValueError(
                f"PoseMPC.solve: shapes {shapes}; need (3,), (3,), (3, 3), (3,), (3, 3)"
            )
        if not all(np.isfinite(a).all() for a in arrays):
            e3 = np.zeros((0, 3))
            empty = np.zeros((0, 4, 4))
            return MPCResult(MPCStatus.INVALID_INPUT, empty, e3, e3, e3, 0.0, 0, np.nan)

        q_now, q_goal = _mat_to_quat(R), _mat_to_quat(R_goal_)
        x0 = np.concatenate([p, v, q_now])
        z_init = self._initial_guess(x0)
        q_guess = z_init[_NX + _NU + 6 : _NX + _NU + 10]  # x_1's quaternion
        if self._z_prev is not None and float(q_guess @ q_now) < 0.0:
            x0[6:] = -q_now  # same rotation, on the warm start's side of the double cover
            z_init[6:10] = x0[6:]
        t0 = time.perf_counter()
        try:
            sol = self._solver(
                x0=z_init,
                p=np.concatenate([x0, p_goal, q_goal, self._weights]),
                lbx=self._lbz,
                ubx=self._ubz,
                lbg=0.0,
                ubg=0.0,
            )
            stats = self._solver.stats()
        except RuntimeError:
            self.reset()
            return self._hold(MPCStatus.SOLVER_ERROR, p, R, time.perf_counter() - t0, 0)
        solve_time_s = time.perf_counter() - t0

        z = np.asarray(sol["x"], dtype=float).ravel()
        g = np.asarray(sol["g"], dtype=float).ravel()
        iterations = int(stats.get("iter_count", 0))
        unified = str(stats.get("unified_return_status", ""))
        finite = bool(np.isfinite(z).all())
        feasible = finite and self._violation(z, g) <= _FEAS_TOL
        limited = unified == "SOLVER_RET_LIMITED" or iterations >= self.config.max_iterations
        if feasible and stats.get("success", False):
            status = MPCStatus.SOLVED
        elif limited:
            status = MPCStatus.MAX_ITERATIONS
        elif finite:
            status = MPCStatus.INFEASIBLE
        else:
            status = MPCStatus.SOLVER_ERROR
        if not feasible:
            self.reset()
            return self._hold(status, p, R, solve_time_s, iterations)

        z = np.clip(z, self._lbz, self._ubz)  # interior-point slack (≤ _FEAS_TOL) off the bounds
        self._z_prev = z
        X, U = self._unpack(z)
        waypoints = np.tile(np.eye(4), (self.config.horizon, 1, 1))
        waypoints[:, :3, :3] = quat_to_mat(X[1:, 6:10])
        waypoints[:, :3, 3] = X[1:, 0:3]
        return MPCResult(
            status=status,
            waypoints=waypoints,
            velocities_m_s=X[1:, 3:6].copy(),
            accels_m_s2=U[:, 0:3].copy(),
            angular_velocities_rad_s=U[:, 3:6].copy(),
            solve_time_s=solve_time_s,
            iterations=iterations,
            cost=float(sol["f"]),
        )
