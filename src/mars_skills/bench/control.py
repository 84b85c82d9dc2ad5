"""`mars bench control`: solve times of the pose MPC, one OSC step and one IK step, per robot.

The MPC runs receding-horizon on its own double-integrator model (the first input applied,
then re-solved, warm-started) toward a new random goal every `goal_every` steps, inside a
workspace box around the robot's reach. OSC and IK are timed at changing joint states, so the
arm model recomputes every call, as in a control loop. Times are wall clock on one thread.
"""

from __future__ import annotations

import platform
import time
from importlib.metadata import version
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.control import (
    ArmIK,
    ArmModel,
    IKConfig,
    MPCConfig,
    MPCSolver,
    MPCStatus,
    OSCGains,
    PoseMPC,
    osc_torques,
)
from mars_skills.robots import ROBOTS, RobotSpec

MPC_SOLVERS: tuple[MPCSolver, ...] = ("fatrop", "ipopt")


def _stats_ms(samples_s: list[float]) -> dict[str, float]:
    ms = 1000.0 * np.asarray(samples_s)
    return {
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "max_ms": float(ms.max()),
        "n": len(ms),
    }


def _mpc(
    robot: RobotSpec, solver: MPCSolver, steps: int, goal_every: int, rng: np.random.Generator
) -> dict[str, Any]:
    reach = robot.reach_m
    lo, hi = (-reach, -reach, 0.0), (reach, reach, reach + robot.dh[0].d_m)
    config = MPCConfig(horizon=10, workspace_min_m=lo, workspace_max_m=hi, solver=solver)
    t0 = time.perf_counter()
    mpc = PoseMPC(config)
    build_s = time.perf_counter() - t0
    dt = config.dt_s
    p, v, R = np.array([0.5 * reach, 0.0, 0.5 * reach]), np.zeros(3), np.eye(3)
    cold_s: list[float] = []
    warm_s: list[float] = []
    call_s: list[float] = []
    iterations: list[int] = []
    solved = 0
    p_goal, R_goal = p, R
    for k in range(steps):
        if k % goal_every == 0:
            p_goal = rng.uniform(np.array(lo) * 0.6, np.array(hi) * 0.8)
            R_goal = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
        t_call = time.perf_counter()
        res = mpc.solve(p, v, R, p_goal, R_goal)
        call_s.append(time.perf_counter() - t_call)
        (cold_s if k == 0 else warm_s).append(res.solve_time_s)
        iterations.append(res.iterations)
        if res.status != MPCStatus.SOLVED:
            mpc.reset()
            continue
        solved += 1
        p = p + v * dt + 0.5 * res.accel_m_s2 * dt**2
        v = v + res.accel_m_s2 * dt
        R = res.waypoints[0, :3, :3]
    return {
        "solver": solver,
        "horizon": config.horizon,
        "build_s": build_s,
        "cold_solve_ms": 1000.0 * cold_s[0],
        "warm_solve": _stats_ms(warm_s),
        "solve_call": _stats_ms(call_s),
        "iterations_median": float(np.median(iterations)),
        "solved_fraction": solved / steps,
    }


def _osc(arm: ArmModel, calls: int, rng: np.random.Generator) -> dict[str, Any]:
    home = np.asarray(arm.robot.q_home_rad)
    T_target = arm.fk(home)
    T_target[:3, 3] += (0.05, -0.05, 0.05)
    gains = OSCGains()
    wrench = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    qs = home + rng.uniform(-0.3, 0.3, (calls, 6))
    qds = rng.normal(size=(calls, 6)) * 0.1
    samples = []
    for q, qd in zip(qs, qds, strict=True):
        t0 = time.perf_counter()
        osc_torques(arm, q, qd, T_target, wrench, gains)
        samples.append(time.perf_counter() - t0)
    return _stats_ms(samples[10:])


def _ik(arm: ArmModel, calls: int, rng: np.random.Generator) -> dict[str, Any]:
    """Times of steps that solved a QP (a step already within tolerance returns at once)."""
    ik = ArmIK(arm, IKConfig(dt_s=0.01))
    home = np.asarray(arm.robot.q_home_rad)
    q = home.copy()
    samples = []
    T_target = arm.fk(home)
    for k in range(calls):
        if k % 20 == 0:  # a new reachable target now and then; stream toward it meanwhile
            q_goal = np.clip(home + rng.uniform(-0.5, 0.5, 6), arm.q_min_rad, arm.q_max_rad)
            T_target = arm.fk(q_goal)
        t0 = time.perf_counter()
        res = ik.step(q, T_target)
        if res.iterations == 1:
            samples.append(time.perf_counter() - t0)
        q = res.q_rad
    return _stats_ms(samples)


def run(
    mpc_steps: int = 300,
    goal_every: int = 40,
    osc_calls: int = 2000,
    ik_calls: int = 1000,
    robots: list[str] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Benchmark MPC (each solver), OSC and IK for every robot; returns a JSON-ready dict."""
    results = []
    for name in robots or list(ROBOTS):
        robot = ROBOTS[name]
        rng = np.random.default_rng(seed)
        arm = ArmModel(robot)
        results.append(
            {
                "robot": name,
                "mpc": [_mpc(robot, s, mpc_steps, goal_every, rng) for s in MPC_SOLVERS],
                "osc_step": _osc(arm, osc_calls, rng),
                "ik_step": _ik(arm, ik_calls, rng),
            }
        )
    return {
        "benchmark": "control",
        "threads": 1,
        "machine": platform.processor() or platform.machine(),
        "versions": {pkg: version(pkg) for pkg in ("numpy", "mujoco", "casadi", "mink")},
        "results": results,
    }
