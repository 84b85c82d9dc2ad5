"""ArmModel kinematics (vs the world, vs finite differences) and mink differential IK."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mars_skills.control import ArmIK, ArmModel, IKConfig, IKStatus
from mars_skills.robots import ROBOTS, get_robot

ROBOT_NAMES = sorted(ROBOTS)


@functools.cache
def arm_at_origin(name: str) -> ArmModel:
    return ArmModel(get_robot(name), base_pos_m=(0.1, -0.2, 0.3), base_quat_wxyz=(0.6, 0, 0, 0.8))


def random_q(
    arm: ArmModel, rng: np.random.Generator, spread_rad: float | None = None
) -> np.ndarray:
    """Uniform in the joint range, or home ± spread_rad (clipped to the range)."""
    if spread_rad is None:
        return rng.uniform(arm.q_min_rad, arm.q_max_rad)
    q = np.asarray(arm.robot.q_home_rad) + rng.uniform(-spread_rad, spread_rad, 6)
    return np.clip(q, arm.q_min_rad, arm.q_max_rad)


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    return float(np.linalg.norm(Rotation.from_matrix(R_a.T @ R_b).as_rotvec()))


# ---------------------------------------------------------------------- ArmModel kinematics
@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_fk_equals_world_tcp_site(make_world, name: str) -> None:
    world = make_world("tabletop", name)
    world.reset(0)
    arm = ArmModel.from_model(world.robot, world.model)
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = random_q(arm, rng)
        world.set_robot_joints(q)
        np.testing.assert_allclose(arm.fk(q), world.T_world_tcp(), atol=1e-12)


def test_from_pose_equals_explicit_base_pose() -> None:
    arm = arm_at_origin("ur10")
    T_world_base = np.eye(4)
    T_world_base[:3, :3] = Rotation.from_quat([0.0, 0.0, 0.8, 0.6]).as_matrix()  # x, y, z, w
    T_world_base[:3, 3] = (0.1, -0.2, 0.3)
    other = ArmModel.from_pose(arm.robot, T_world_base)
    q = np.asarray(arm.robot.q_home_rad)
    np.testing.assert_allclose(other.fk(q), arm.fk(q), atol=1e-12)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_jacobian_matches_finite_differences_of_fk(name: str) -> None:
    arm = arm_at_origin(name)
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(5):
        q = random_q(arm, rng)
        J = arm.jacobian(q)
        J_fd = np.zeros((6, 6))
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            T_plus, T_minus = arm.fk(q + dq), arm.fk(q - dq)
            J_fd[:3, i] = (T_plus[:3, 3] - T_minus[:3, 3]) / (2 * h)
            # world-frame angular velocity: R⁺ = exp([ω]× 2h) R⁻
            J_fd[3:, i] = Rotation.from_matrix(T_plus[:3, :3] @ T_minus[:3, :3].T).as_rotvec()
            J_fd[3:, i] /= 2 * h
        np.testing.assert_allclose(J, J_fd, atol=1e-7)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_arm_model_has_exactly_the_six_arm_dofs(name: str) -> None:
    arm = arm_at_origin(name)
    assert arm.model.nq == arm.model.nv == 6
    assert arm.model.neq == 0


def test_queries_return_copies() -> None:
    arm = arm_at_origin("ur10")
    q = np.asarray(arm.robot.q_home_rad)
    T = arm.fk(q)
    T[:] = 0.0
    assert arm.fk(q)[3, 3] == 1.0


# ---------------------------------------------------------------------- IK
@functools.cache
def ik_for(name: str, dt_s: float = 0.05) -> ArmIK:
    return ArmIK(arm_at_origin(name), IKConfig(dt_s=dt_s, max_iters=400))


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_ik_converges_to_reachable_targets(name: str) -> None:
    ik = ik_for(name)
    arm = ik.arm
    rng = np.random.default_rng(3)
    home = np.asarray(arm.robot.q_home_rad)
    for _ in range(10):
        T_target = arm.fk(random_q(arm, rng, spread_rad=0.8))
        res = ik.solve(home, T_target)
        assert res.status == IKStatus.CONVERGED
        assert res.position_error_m <= ik.config.position_tolerance_m
        assert res.orientation_error_rad <= ik.config.orientation_tolerance_rad
        T = arm.fk(res.q_rad)
        assert np.linalg.norm(T[:3, 3] - T_target[:3, 3]) == pytest.approx(res.position_error_m)
        assert rotation_angle(T[:3, :3], T_target[:3, :3]) <= ik.config.orientation_tolerance_rad


@settings(max_examples=60, deadline=None)
@given(
    name=st.sampled_from(ROBOT_NAMES),
    seed=st.integers(0, 2**32 - 1),
    near_limit=st.booleans(),
    far=st.booleans(),
)
def test_one_step_respects_velocity_and_position_limits(
    name: str, seed: int, near_limit: bool, far: bool
) -> None:
    ik = ik_for(name, dt_s=0.02)
    arm = ik.arm
    rng = np.random.default_rng(seed)
    q_now = random_q(arm, rng)
    if near_limit:  # start a hair inside a limit, so the step would cross it
        j = rng.integers(6)
        q_now[j] = arm.q_max_rad[j] - 1e-4 if rng.random() < 0.5 else arm.q_min_rad[j] + 1e-4
    T_target = arm.fk(random_q(arm, rng))
    if far:
        T_target[:3, 3] += rng.normal(size=3) * 2.0
    res = ik.step(q_now, T_target)
    assert res.status in (IKStatus.CONVERGED, IKStatus.MAX_ITERATIONS)
    step_max = arm.qd_max_rad_s * ik.config.velocity_scale * ik.config.dt_s
    assert np.all(np.abs(res.q_rad - q_now) <= step_max + 1e-12)
    assert np.all(res.q_rad >= arm.q_min_rad) and np.all(res.q_rad <= arm.q_max_rad)
    assert res.iterations == 1


def test_start_slightly_outside_the_range_steps_back_inside() -> None:
    """MuJoCo's joint limits are soft: the measured q can overshoot a limit by a little."""
    ik = ik_for("rebel", dt_s=0.02)
    arm = ik.arm
    q_now = np.asarray(arm.robot.q_home_rad).copy()
    q_now[4] = arm.q_max_rad[4] + 1e-3
    res = ik.step(q_now, arm.fk(np.asarray(arm.robot.q_home_rad)))
    assert res.status == IKStatus.MAX_ITERATIONS
    assert arm.q_min_rad[4] <= res.q_rad[4] <= arm.q_max_rad[4]
    assert np.all(np.abs(res.q_rad - q_now) <= arm.qd_max_rad_s * 0.02 + 1e-12)


def test_velocity_scale_shrinks_the_step() -> None:
    arm = arm_at_origin("ur10")
    ik = ArmIK(arm, IKConfig(dt_s=0.05, velocity_scale=0.25))
    q_now = np.asarray(arm.robot.q_home_rad)
    T_target = arm.fk(q_now + 0.5)
    res = ik.step(q_now, T_target)
    assert np.max(np.abs(res.q_rad - q_now) / (arm.qd_max_rad_s * 0.05)) <= 0.25 + 1e-9


def test_unreachable_target_reports_max_iterations() -> None:
    ik = ArmIK(arm_at_origin("rebel"), IKConfig(dt_s=0.05, max_iters=100))
    q_now = np.asarray(ik.arm.robot.q_home_rad)
    T_target = ik.arm.fk(q_now)
    T_target[:3, 3] += (3.0, 0.0, 0.0)  # 3 m: beyond the 0.66 m reach
    res = ik.solve(q_now, T_target)
    assert res.status == IKStatus.MAX_ITERATIONS
    assert res.iterations == 100
    assert res.position_error_m > 2.0
    assert np.all(res.q_rad >= ik.arm.q_min_rad) and np.all(res.q_rad <= ik.arm.q_max_rad)


def test_target_at_current_pose_converges_without_moving() -> None:
    ik = ik_for("ur10e")
    q_now = np.asarray(ik.arm.robot.q_home_rad)
    res = ik.step(q_now, ik.arm.fk(q_now))
    assert res.status == IKStatus.CONVERGED and res.iterations == 0
    np.testing.assert_array_equal(res.q_rad, q_now)


def test_non_finite_input_reports_solver_failed() -> None:
    ik = ik_for("ur10")
    q_now = np.asarray(ik.arm.robot.q_home_rad)
    T_bad = ik.arm.fk(q_now)
    T_bad[0, 3] = np.nan
    assert ik.step(q_now, T_bad).status == IKStatus.SOLVER_FAILED
    q_bad = q_now.copy()
    q_bad[2] = np.inf
    res = ik.solve(q_bad, ik.arm.fk(q_now))
    assert res.status == IKStatus.SOLVER_FAILED
    assert np.isfinite(res.q_rad).all()


def test_bad_config_raises() -> None:
    with pytest.raises(ValueError, match="velocity_scale"):
        IKConfig(velocity_scale=1.5)


@settings(max_examples=80, deadline=None)
@given(
    name=st.sampled_from(ROBOT_NAMES),
    seed=st.integers(0, 2**32 - 1),
    near_limit=st.booleans(),
    far=st.booleans(),
)
def test_assembled_qp_is_mink_solve_ik_to_the_bit(
    name: str, seed: int, near_limit: bool, far: bool
) -> None:
    """ArmIK builds mink's QP itself (to skip mink's plumbing): the same v as mink.solve_ik."""
    import mink

    from mars_skills.control.ik import _QP_SOLVER

    ik = ArmIK(arm_at_origin(name), IKConfig(dt_s=0.02, velocity_scale=0.8, damping=1e-6))
    arm = ik.arm
    rng = np.random.default_rng(seed)
    q = random_q(arm, rng)
    if near_limit:  # on or a hair outside a limit: the configuration limit binds
        j = rng.integers(6)
        q[j] = arm.q_max_rad[j] + rng.uniform(-1e-4, 1e-3)
    T_target = arm.fk(random_q(arm, rng, spread_rad=0.3))
    if far:
        T_target[:3, 3] += rng.normal(size=3) * 2.0
    ik._frame_task.set_target(mink.SE3.from_matrix(T_target))
    ik._configuration.update(q)
    try:
        v_mink = mink.solve_ik(
            ik._configuration,
            ik._tasks,
            ik.config.dt_s,
            _QP_SOLVER,
            damping=ik.config.damping,
            limits=ik._limits,
        )
    except mink.NoSolutionFound:
        v_mink = None
    v = ik._solve_qp()
    if v_mink is None:
        assert v is None
    else:
        assert v is not None and np.array_equal(v, v_mink)
