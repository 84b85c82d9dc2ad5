"""PoseMPC invariants: zero error gives zero effort, bounds hold, failures are statuses."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mars_skills.control import MPCConfig, MPCResult, MPCSolver, MPCStatus, PoseMPC

WORKSPACE_MIN_M = (-0.6, -0.5, 0.40)  # z min = table height
WORKSPACE_MAX_M = (0.6, 0.5, 1.20)
LO, HI = np.array(WORKSPACE_MIN_M), np.array(WORKSPACE_MAX_M)
SLACK = 1e-6  # interior-point solutions sit within the solver tolerance of a bound


@functools.cache
def mpc_for(solver: MPCSolver = "fatrop") -> PoseMPC:
    config = MPCConfig(
        workspace_min_m=WORKSPACE_MIN_M, workspace_max_m=WORKSPACE_MAX_M, solver=solver
    )
    return PoseMPC(config)


def fresh(solver: MPCSolver = "fatrop") -> PoseMPC:
    mpc = mpc_for(solver)
    mpc.reset()
    return mpc


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    return float(np.linalg.norm(Rotation.from_matrix(R_a.T @ R_b).as_rotvec()))


def assert_within_bounds(res: MPCResult, config: MPCConfig) -> None:
    p = res.waypoints[:, :3, 3]
    assert np.all(p >= np.array(config.workspace_min_m) - SLACK)
    assert np.all(p <= np.array(config.workspace_max_m) + SLACK)
    assert np.all(np.abs(res.velocities_m_s) <= config.max_speed_m_s + SLACK)
    assert np.all(np.abs(res.accels_m_s2) <= config.max_accel_m_s2 + SLACK)
    assert np.all(np.abs(res.angular_velocities_rad_s) <= config.max_angular_speed_rad_s + SLACK)
    R = res.waypoints[:, :3, :3]
    np.testing.assert_allclose(
        R @ R.transpose(0, 2, 1), np.tile(np.eye(3), (len(R), 1, 1)), atol=1e-9
    )


def rollout(
    mpc: PoseMPC, p: np.ndarray, v: np.ndarray, R: np.ndarray, p_goal: np.ndarray,
    R_goal: np.ndarray, steps: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[MPCResult]]:  # fmt: skip
    """Closed loop on the true double integrator and exact rotation: apply the first input."""
    dt = mpc.config.dt_s
    results = []
    for _ in range(steps):
        res = mpc.solve(p, v, R, p_goal, R_goal)
        results.append(res)
        a, w = res.accel_m_s2, res.angular_velocity_rad_s
        p = p + v * dt + 0.5 * a * dt**2
        v = v + a * dt
        R = Rotation.from_rotvec(w * dt).as_matrix() @ R
    return p, v, R, results


@pytest.mark.parametrize("solver", ["fatrop", "ipopt"])
def test_zero_error_gives_zero_effort_and_waypoints_at_the_goal(solver: MPCSolver) -> None:
    mpc = fresh(solver)
    p = np.array([0.1, -0.2, 0.7])
    R = Rotation.from_euler("xyz", [180.0, 10.0, 30.0], degrees=True).as_matrix()
    res = mpc.solve(p, np.zeros(3), R, p, R)
    assert res.status == MPCStatus.SOLVED
    assert np.abs(res.accels_m_s2).max() <= 1e-6
    assert np.abs(res.angular_velocities_rad_s).max() <= 1e-6
    assert res.waypoints.shape == (mpc.config.horizon, 4, 4)
    np.testing.assert_allclose(
        res.waypoints[:, :3, 3], np.tile(p, (mpc.config.horizon, 1)), atol=1e-6
    )
    for T in res.waypoints:
        assert rotation_angle(T[:3, :3], R) <= 1e-6
    assert res.cost == pytest.approx(0.0, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), goal_outside=st.booleans())
def test_bounds_hold_on_every_solution(seed: int, goal_outside: bool) -> None:
    rng = np.random.default_rng(seed)
    mpc = fresh()
    p = rng.uniform(LO + 0.05, HI - 0.05)
    v = rng.uniform(-0.3, 0.3, 3)
    R = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    p_goal = rng.uniform(LO - 1.0, HI + 1.0) if goal_outside else rng.uniform(LO, HI)
    R_goal = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    for _ in range(3):  # cold, then warm-started
        res = mpc.solve(p, v, R, p_goal, R_goal)
        assert res.status == MPCStatus.SOLVED
        assert_within_bounds(res, mpc.config)
        p, v, R = res.waypoints[0, :3, 3], res.velocity_m_s, res.waypoints[0, :3, :3]


def test_goal_outside_the_workspace_keeps_the_trajectory_inside() -> None:
    mpc = fresh()
    p = np.array([0.0, 0.0, 0.6])
    R = np.diag([1.0, -1.0, -1.0])
    p_goal = np.array([0.0, 0.9, 0.1])  # beyond the +y face and below the table
    p, _, _, results = rollout(mpc, p, np.zeros(3), R, p_goal, R, steps=60)
    for res in results:
        assert res.status == MPCStatus.SOLVED
        assert_within_bounds(res, mpc.config)
    # it settles at the workspace point nearest the goal
    np.testing.assert_allclose(p, np.clip(p_goal, LO, HI), atol=5e-3)


@pytest.mark.parametrize("seed", range(3))
def test_receding_horizon_closed_loop_reaches_the_goal(seed: int) -> None:
    rng = np.random.default_rng(seed)
    mpc = fresh()
    p = rng.uniform(LO + 0.1, HI - 0.1)
    R = Rotation.random(random_state=seed).as_matrix()
    p_goal = rng.uniform(LO + 0.1, HI - 0.1)
    R_goal = Rotation.random(random_state=seed + 100).as_matrix()
    p, v, R, results = rollout(mpc, p, np.zeros(3), R, p_goal, R_goal, steps=80)  # 4 s
    assert all(r.status == MPCStatus.SOLVED for r in results)
    assert np.linalg.norm(p - p_goal) < 5e-3
    assert rotation_angle(R, R_goal) < 1e-2
    assert np.linalg.norm(v) < 1e-2


def test_half_turn_goal_converges() -> None:
    mpc = fresh()
    p = np.array([0.0, 0.0, 0.8])
    R = np.eye(3)
    R_goal = Rotation.from_rotvec([0.0, 0.0, np.radians(175.0)]).as_matrix()
    _, _, R, results = rollout(mpc, p, np.zeros(3), R, p, R_goal, steps=80)
    assert all(r.status == MPCStatus.SOLVED for r in results)
    assert rotation_angle(R, R_goal) < 1e-2


def test_first_step_velocity_matches_the_dynamics() -> None:
    mpc = fresh()
    p, v = np.array([0.0, 0.0, 0.8]), np.array([0.1, 0.0, 0.0])
    res = mpc.solve(p, v, np.eye(3), np.array([0.3, 0.2, 0.9]), np.eye(3))
    dt = mpc.config.dt_s
    np.testing.assert_allclose(res.velocity_m_s, v + res.accel_m_s2 * dt, atol=1e-7)
    np.testing.assert_allclose(
        res.waypoints[0, :3, 3], p + v * dt + 0.5 * res.accel_m_s2 * dt**2, atol=1e-7
    )


def test_infeasible_start_is_reported() -> None:
    mpc = fresh()
    p = np.array([0.0, 0.0, 0.10])  # 30 cm below the table: cannot get inside in one step
    res = mpc.solve(p, np.zeros(3), np.eye(3), np.array([0.0, 0.0, 0.8]), np.eye(3))
    assert res.status == MPCStatus.INFEASIBLE
    np.testing.assert_allclose(res.waypoints[:, :3, 3], np.tile(p, (mpc.config.horizon, 1)))
    assert np.all(res.accels_m_s2 == 0.0)
    # and the next feasible problem solves again
    ok = mpc.solve(np.array([0.0, 0.0, 0.8]), np.zeros(3), np.eye(3), np.zeros(3) + 0.5, np.eye(3))
    assert ok.status == MPCStatus.SOLVED


@pytest.mark.parametrize("which", range(5))
def test_non_finite_input_is_invalid(which: int) -> None:
    args = [np.array([0.0, 0.0, 0.8]), np.zeros(3), np.eye(3), np.array([0.2, 0.0, 0.8]), np.eye(3)]
    args[which] = args[which].copy()
    args[which].flat[0] = np.nan if which % 2 else np.inf
    res = fresh().solve(*args)
    assert res.status == MPCStatus.INVALID_INPUT
    assert res.waypoints.shape == (0, 4, 4)
    np.testing.assert_array_equal(res.accel_m_s2, np.zeros(3))


def test_iteration_limit_is_a_status() -> None:
    config = MPCConfig(
        workspace_min_m=WORKSPACE_MIN_M, workspace_max_m=WORKSPACE_MAX_M, max_iterations=2
    )
    mpc = PoseMPC(config)
    R_goal = Rotation.from_rotvec([0.0, 2.0, 0.0]).as_matrix()
    res = mpc.solve(
        np.array([0.0, 0.0, 0.6]), np.zeros(3), np.eye(3), np.array([0.5, 0.4, 1.1]), R_goal
    )
    assert res.status == MPCStatus.MAX_ITERATIONS
    assert res.iterations >= 2  # Fatrop also counts its initial iterate
    assert res.waypoints.shape == (config.horizon, 4, 4)
    assert_within_bounds(res, config)


def test_wrong_shapes_raise() -> None:
    with pytest.raises(ValueError, match="shapes"):
        fresh().solve(np.zeros(2), np.zeros(3), np.eye(3), np.zeros(3), np.eye(3))


def test_bad_config_raises() -> None:
    with pytest.raises(ValueError, match="workspace"):
        MPCConfig(workspace_min_m=(0.0, 0.0, 1.0), workspace_max_m=(1.0, 1.0, 0.5))
    with pytest.raises(ValueError, match="solver"):
        MPCConfig(solver="osqp")  # type: ignore[arg-type]


@pytest.mark.slow
def test_compiled_mpc_gives_the_interpreters_numbers_to_the_bit() -> None:
    """MPCConfig.jit (the NLP compiled to C, ~10 CPU-s) changes the speed, not the plans."""
    base = MPCConfig(workspace_min_m=WORKSPACE_MIN_M, workspace_max_m=WORKSPACE_MAX_M)
    interpreted = PoseMPC(base)
    compiled = PoseMPC(MPCConfig(**{**base.__dict__, "jit": True}))
    rng = np.random.default_rng(7)
    for _ in range(4):
        p = rng.uniform(LO + 0.1, HI - 0.1)
        R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        p_goal = rng.uniform(LO + 0.1, HI - 0.1)
        R_goal = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        v = np.zeros(3)
        interpreted.reset()
        compiled.reset()
        for _ in range(15):  # a receding-horizon run: warm starts included
            a = interpreted.solve(p, v, R, p_goal, R_goal)
            b = compiled.solve(p, v, R, p_goal, R_goal)
            assert a.status == b.status and a.iterations == b.iterations
            assert np.array_equal(a.waypoints, b.waypoints)
            assert np.array_equal(a.velocities_m_s, b.velocities_m_s)
            assert np.array_equal(a.accels_m_s2, b.accels_m_s2)
            p, R, v = a.waypoints[0, :3, 3], a.waypoints[0, :3, :3], a.velocities_m_s[0]
