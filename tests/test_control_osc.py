"""ArmModel dynamics and operational-space control, down to a closed loop in a real World."""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mars_skills.control import ArmModel, OSCGains, OSCStatus, osc_torques, pose_error
from mars_skills.robots import ROBOTS, get_robot
from mars_skills.sim.world import World

ROBOT_NAMES = sorted(ROBOTS)


@functools.cache
def arm_for(name: str) -> ArmModel:
    return ArmModel(get_robot(name), base_pos_m=(0.0, -0.5, 0.4), base_quat_wxyz=(1, 0, 0, 0))


def near_home(arm: ArmModel, rng: np.random.Generator, spread_rad: float = 0.6) -> np.ndarray:
    q = np.asarray(arm.robot.q_home_rad) + rng.uniform(-spread_rad, spread_rad, 6)
    return np.clip(q, arm.q_min_rad, arm.q_max_rad)


# ---------------------------------------------------------------------- ArmModel dynamics
@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_mass_matrix_and_bias_equal_the_worlds_arm(make_world, name: str) -> None:
    world = make_world("calvin", name)
    world.reset(0)
    arm = ArmModel.from_model(world.robot, world.model)
    m, d = world.model, world.data
    rng = np.random.default_rng(4)
    M_full = np.zeros((m.nv, m.nv))
    for _ in range(5):
        q = rng.uniform(arm.q_min_rad, arm.q_max_rad)
        qd = rng.normal(size=6)
        world.set_robot_joints(q)
        d.qvel[world._arm_vadr] = qd
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M_full)
        M_world = M_full[np.ix_(world._arm_vadr, world._arm_vadr)]
        np.testing.assert_allclose(arm.mass_matrix(q), M_world, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(arm.bias(q, qd), d.qfrc_bias[world._arm_vadr], atol=1e-10)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_mass_matrix_is_symmetric_positive_definite(name: str) -> None:
    arm = arm_for(name)
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = rng.uniform(arm.q_min_rad, arm.q_max_rad)
        M = arm.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0.0
        x = rng.normal(size=(3, 6))
        np.testing.assert_allclose(arm.solve_mass(q, x), np.linalg.solve(M, x.T).T, rtol=1e-9)


def test_pose_error_is_translation_and_world_rotation_vector() -> None:
    T, T_target = np.eye(4), np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    rotvec = np.array([0.1, -0.2, 0.3])
    T_target[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix() @ T[:3, :3]
    T_target[:3, 3] = (0.1, 0.2, -0.3)
    np.testing.assert_allclose(pose_error(T, T_target), [0.1, 0.2, -0.3, *rotvec], atol=1e-12)


# ---------------------------------------------------------------------- OSC law
@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_zero_error_and_velocity_gives_the_bias_torque(name: str) -> None:
    arm = arm_for(name)
    rng = np.random.default_rng(6)
    for _ in range(5):
        q = near_home(arm, rng)
        res = osc_torques(arm, q, np.zeros(6), arm.fk(q), np.zeros(6), OSCGains(), q_null_rad=q)
        assert res.status == OSCStatus.OK
        np.testing.assert_allclose(res.tau_nm, arm.bias(q, np.zeros(6)), atol=1e-9)
        np.testing.assert_allclose(res.pose_error, 0.0, atol=1e-12)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_feed_forward_wrench_maps_through_the_jacobian_transpose(name: str) -> None:
    arm = arm_for(name)
    gains = OSCGains(stiffness=(0.0,) * 6, force_gain=(1.0,) * 6, nullspace_stiffness=0.0)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = near_home(arm, rng)
        T_target = arm.fk(near_home(arm, rng))  # a pose error, ignored at zero stiffness
        F = rng.uniform(-1.0, 1.0, 6) * np.array([20, 20, 20, 1, 1, 1])
        res = osc_torques(arm, q, np.zeros(6), T_target, F, gains, np.full(6, 1e6))
        assert res.status == OSCStatus.OK
        np.testing.assert_allclose(res.wrench_cmd, F, atol=1e-12)
        tau_ff = res.tau_nm - arm.bias(q, np.zeros(6))
        np.testing.assert_allclose(tau_ff, arm.jacobian(q).T @ F, atol=1e-9)


def test_force_gain_scales_the_wrench_per_axis() -> None:
    arm = arm_for("ur10")
    q = np.asarray(arm.robot.q_home_rad)
    f = (0.0, 0.5, 1.0, 0.0, 0.25, 1.0)
    gains = OSCGains(stiffness=(0.0,) * 6, force_gain=f, nullspace_stiffness=0.0)
    F = np.array([10.0, 10.0, 10.0, 1.0, 1.0, 1.0])
    res = osc_torques(arm, q, np.zeros(6), arm.fk(q), F, gains)
    np.testing.assert_allclose(res.wrench_cmd, np.array(f) * F, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(ROBOT_NAMES), seed=st.integers(0, 2**32 - 1))
def test_torques_never_exceed_the_limits(name: str, seed: int) -> None:
    arm = arm_for(name)
    rng = np.random.default_rng(seed)
    q = rng.uniform(arm.q_min_rad, arm.q_max_rad)
    qd = rng.normal(size=6) * arm.qd_max_rad_s
    T_target = arm.fk(rng.uniform(arm.q_min_rad, arm.q_max_rad))
    F = rng.normal(size=6) * 200.0
    gains = OSCGains(
        stiffness=tuple(rng.uniform(0, 2000, 6)),
        force_gain=tuple(rng.uniform(0, 1, 6)),
        max_wrench=(5000.0,) * 3 + (500.0,) * 3,
    )
    tau_max = arm.torque_max_nm * rng.uniform(0.2, 1.0)
    res = osc_torques(arm, q, qd, T_target, F, gains, tau_max)
    assert np.all(np.abs(res.tau_nm) <= tau_max)
    assert np.all(np.abs(res.wrench_cmd) <= np.array(gains.max_wrench))
    if np.any(np.abs(res.tau_nm) == tau_max):
        assert res.status in (OSCStatus.SATURATED, OSCStatus.SINGULAR)


def test_large_wrench_is_clipped_and_reported_saturated() -> None:
    arm = arm_for("ur10")
    q = np.asarray(arm.robot.q_home_rad)
    gains = OSCGains(force_gain=(1.0,) * 6, max_wrench=(50.0,) * 3 + (5.0,) * 3)
    res = osc_torques(arm, q, np.zeros(6), arm.fk(q), np.full(6, 1e4), gains)
    assert res.status == OSCStatus.SATURATED
    np.testing.assert_allclose(res.wrench_cmd, gains.max_wrench)


def test_singular_pose_is_reported_with_finite_torques() -> None:
    arm = arm_for("ur10")
    q = np.asarray(arm.robot.q_home_rad).copy()
    q[4] = 0.0  # wrist 2 at zero: wrist 1 and wrist 3 axes align
    T_target = arm.fk(q)
    T_target[:3, 3] += 0.05
    res = osc_torques(arm, q, np.zeros(6), T_target, np.zeros(6), OSCGains())
    assert res.status == OSCStatus.SINGULAR
    assert np.isfinite(res.tau_nm).all()
    assert np.all(np.abs(res.tau_nm) <= arm.torque_max_nm)


def test_non_finite_input_is_invalid_and_holds_gravity() -> None:
    arm = arm_for("rebel")
    q = np.asarray(arm.robot.q_home_rad)
    T_bad = arm.fk(q)
    T_bad[1, 3] = np.nan
    res = osc_torques(arm, q, np.zeros(6), T_bad, np.zeros(6), OSCGains())
    assert res.status == OSCStatus.INVALID_INPUT
    np.testing.assert_allclose(res.tau_nm, arm.bias(q, np.zeros(6)))
    q_bad = q.copy()
    q_bad[0] = np.nan
    res = osc_torques(arm, q_bad, np.zeros(6), arm.fk(q), np.zeros(6), OSCGains())
    assert res.status == OSCStatus.INVALID_INPUT
    np.testing.assert_array_equal(res.tau_nm, np.zeros(6))


def test_bad_gains_raise() -> None:
    with pytest.raises(ValueError, match="force_gain"):
        OSCGains(force_gain=(0.0, 0.0, 1.5, 0.0, 0.0, 0.0))


# ---------------------------------------------------------------------- closed loop in a World
def _table_force_n(world: World, table: int) -> float:
    """Vertical force (N) of all robot-table contacts, from MuJoCo's contact solver."""
    m, d = world.model, world.data
    f6 = np.zeros(6)
    total = 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        objects = {int(world.geom_object[c.geom1]), int(world.geom_object[c.geom2])}
        if objects == {world.robot_index, table}:
            mujoco.mj_contactForce(m, d, i, f6)
            total += abs((c.frame.reshape(3, 3).T @ f6[:3])[2])  # contact frame -> world
    return total


def test_closed_loop_moves_10_cm_then_presses_on_the_table() -> None:
    world = World("tabletop", "ur10")
    world.reset(0)
    arm = ArmModel.from_model(world.robot, world.model)
    n_per_s = round(1.0 / world.timestep_s)

    def run(T_target: np.ndarray, wrench: np.ndarray, gains: OSCGains, seconds: float) -> list:
        out = []
        for _ in range(round(seconds * n_per_s)):
            res = osc_torques(
                arm, world.joint_positions(), world.joint_velocities(), T_target, wrench, gains
            )
            assert res.status in (OSCStatus.OK, OSCStatus.SATURATED)
            world.set_joint_torques(res.tau_nm)
            world.step()
            out.append(res)
        return out

    # 1. move 10 cm sideways (toward -x, over free table) within 2 s
    T_goal = world.T_world_tcp()
    T_goal[:3, 3] += (-0.10, 0.0, 0.0)
    run(T_goal, np.zeros(6), OSCGains(), 2.0)
    p, _ = world.tcp_pose()
    assert np.linalg.norm(p - T_goal[:3, 3]) < 2e-3
    assert np.linalg.norm(world.joint_velocities()) < 1e-2

    # 2. hover 1 cm above the table, then press down with 30 N: pure force control along z
    table_top_z_m, force_n = 0.40, 30.0
    T_hover = T_goal.copy()
    T_hover[2, 3] = table_top_z_m + 0.01
    run(T_hover, np.zeros(6), OSCGains(), 1.0)
    T_press = T_goal.copy()
    T_press[2, 3] = table_top_z_m
    press = OSCGains(force_gain=(0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    wrench = np.array([0.0, 0.0, -force_n, 0.0, 0.0, 0.0])
    table = world.object_names.index("table")
    forces = []
    for _ in range(150):  # 1.5 s in 10 ms chunks
        run(T_press, wrench, press, 0.01)
        forces.append(_table_force_n(world, table))
    held = np.array(forces[-50:])  # the last 0.5 s
    assert np.all(np.abs(held - force_n) <= 0.2 * force_n)
    p, _ = world.tcp_pose()
    assert np.linalg.norm(p[:2] - T_goal[:2, 3]) < 5e-3
    assert abs(p[2] - table_top_z_m) < 5e-3
