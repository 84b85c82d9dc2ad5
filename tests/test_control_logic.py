"""Gripper policy and termination truth tables; grasp frames; the tool-frame adapter; limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mars_skills.control.gripper import GripperLatch
from mars_skills.control.safety import (
    RuntimeMonitor,
    check_skill_limits,
    check_targets,
    safety_limits,
)
from mars_skills.control.scene_view import Box
from mars_skills.control.targets import TargetError, grasp_frame, resolve_waypoints
from mars_skills.control.termination import check_termination
from mars_skills.control.tool_frame import ToolFrameAdapter
from mars_skills.robots import ROBOTS
from mars_skills.scene.relation import Relation
from mars_skills.skill import GraspChoice, GripperPolicy, Skill, Termination, Waypoint


def run_latch(mode: str, distances: list[float], tau: float = 0.05) -> list[bool]:
    latch = GripperLatch(GripperPolicy(mode=mode, tau_m=tau))  # type: ignore[arg-type]
    return [latch.closed(d) for d in distances]


@pytest.mark.parametrize(
    ("mode", "expected"),
    [
        ("always_open", [False, False, False, False]),
        ("always_closed", [True, True, True, True]),
        ("close_when_near", [False, True, True, True]),  # latches closed at d < τ
        ("open_when_near", [True, False, False, False]),  # carries, releases at d < τ
        ("close_when_far", [False, False, False, True]),
        ("open_when_far", [True, True, True, False]),
    ],
)
def test_gripper_policy_truth_table(mode, expected):
    # distances: far, near, far again, then farther than τ... for *_far: only the last is > τ
    d = [0.04, 0.01, 0.03, 0.2] if mode.endswith("_far") else [0.2, 0.01, 0.2, 0.2]
    assert run_latch(mode, d) == expected


R = Relation


@pytest.mark.parametrize(
    ("required", "forbidden", "held", "terminate"),
    [
        ((), (), set(), False),  # an empty rule never terminates by itself
        (
            (R(subject="drawer", predicate="is_open"),),
            (),
            {R(subject="drawer", predicate="is_open")},
            True,
        ),
        ((R(subject="drawer", predicate="is_open"),), (), set(), False),
        ((), (R(subject="cube", predicate="on_top_of", object="table"),), set(), True),
        (
            (),
            (R(subject="cube", predicate="on_top_of", object="table"),),
            {R(subject="cube", predicate="on_top_of", object="table")},
            False,
        ),
        (
            (R(subject="robot", predicate="gripping", object="cube"),),
            (R(subject="cube", predicate="on_top_of", object="table"),),
            {R(subject="robot", predicate="gripping", object="cube")},
            True,
        ),
        (
            (R(subject="robot", predicate="gripping", object="cube"),),
            (R(subject="cube", predicate="on_top_of", object="table"),),
            {
                R(subject="robot", predicate="gripping", object="cube"),
                R(subject="cube", predicate="on_top_of", object="table"),
            },
            False,
        ),
    ],
)
def test_termination_truth_table(required, forbidden, held, terminate):
    check = check_termination(Termination(required=required, forbidden=forbidden), held)
    assert check.terminate is terminate
    assert set(check.missing) == {r for r in required if r not in held}
    assert set(check.violated) == {r for r in forbidden if r in held}


BOX = Box(centroid_m=np.array([0.2, 0.1, 0.5]), extents_m=np.array([0.1, 0.06, 0.04]), yaw_rad=0.3)
BASE = np.array([0.0, -0.6, 0.4])


@pytest.mark.parametrize("cand", ["top", "front", "back", "left", "right"])
def test_grasp_frames_are_rotations_on_the_box_surface_pointing_in(cand):
    T = grasp_frame(BOX, cand, BASE)
    Rm = T[:3, :3]
    assert np.allclose(Rm.T @ Rm, np.eye(3), atol=1e-9) and np.linalg.det(Rm) == pytest.approx(1)
    inward = BOX.centroid_m - T[:3, 3]
    assert inward @ Rm[:, 2] > 0, "z approaches into the object"
    if cand == "top":
        assert Rm[2, 2] == pytest.approx(-1.0)
        assert T[2, 3] == pytest.approx(0.52)
    else:
        assert abs(Rm[2, 2]) < 1e-9, "side grasps approach horizontally"
    if cand == "front":
        assert (BASE - T[:3, 3])[:2] @ -Rm[:2, 2] > 0, "the front faces the robot"


def test_left_and_right_are_the_robots_left_and_right():
    box = Box(centroid_m=np.array([0.0, 0.0, 0.5]), extents_m=np.array([0.1, 0.1, 0.1]))
    base = np.array([0.0, -1.0, 0.5])  # robot looks along +y: its left is −x
    assert grasp_frame(box, "left", base)[0, 3] == pytest.approx(-0.05)
    assert grasp_frame(box, "right", base)[0, 3] == pytest.approx(0.05)
    with pytest.raises(TargetError, match="valid: top, front, back, left, right"):
        grasp_frame(box, "bottom", base)


def test_waypoints_resolve_offsets_in_their_frames():
    T_grasp = grasp_frame(BOX, "top", BASE)
    wps = [
        Waypoint(offset_m=(0, 0, -0.1)),  # 10 cm back along the approach = above
        Waypoint(),
        Waypoint(reference="previous", frame="world", offset_m=(0, 0, 0.2)),
        Waypoint(reference="object", object="basket", offset_m=(0, 0, -0.05), yaw_deg=90),
        Waypoint(reference="previous", frame="articulation", offset_m=(0.1, 0, 0)),
    ]
    basket = Box(centroid_m=np.array([0.3, 0.3, 0.45]), extents_m=np.array([0.2, 0.2, 0.1]))
    out = resolve_waypoints(
        wps, GraspChoice(), T_grasp, {"basket": basket}, np.zeros(3), np.array([0.0, -1.0, 0.0])
    )
    assert np.allclose(out[0][:3, 3], [0.2, 0.1, 0.62])
    assert np.allclose(out[1][:3, 3], [0.2, 0.1, 0.52])
    assert np.allclose(out[2][:3, 3], [0.2, 0.1, 0.72])
    assert np.allclose(out[3][:3, 3], [0.3, 0.3, 0.55])  # grasp z points down: −0.05 along it is up
    assert np.allclose(out[4][:3, 3], [0.3, 0.2, 0.55])  # 0.1 along the drawer's pull (−y)
    turn = out[3][:3, :3] @ out[1][:3, :3].T
    assert math.degrees(math.atan2(turn[1, 0], turn[0, 0])) == pytest.approx(90.0)
    with pytest.raises(TargetError, match="no object 'bin'"):
        resolve_waypoints(
            [Waypoint(reference="object", object="bin")],
            GraspChoice(),
            T_grasp,
            {},
            np.zeros(3),
            None,
        )


@settings(max_examples=50, deadline=None)
@given(yaw=st.floats(-math.pi, math.pi), spin=st.floats(-math.pi, math.pi))
def test_tool_adapter_picks_the_equivalent_rotation_nearest_now(yaw, spin):
    T = grasp_frame(Box(np.array([0.0, 0.0, 0.5]), np.array([0.05, 0.05, 0.05]), yaw), "top", BASE)
    c, s = math.cos(spin), math.sin(spin)
    R_now = T[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    vac = ToolFrameAdapter.for_robot(ROBOTS["ur10"]).to_tcp([T], R_now)[0]
    assert np.allclose(vac[:3, :3], R_now, atol=1e-9), "suction: any spin is equivalent"
    par = ToolFrameAdapter.for_robot(ROBOTS["ur10e"]).to_tcp([T], R_now)[0]
    assert np.allclose(par[:3, 2], T[:3, 2]), "approach axis unchanged"
    angle = math.acos(max(-1, min(1, (np.trace(par[:3, :3].T @ R_now) - 1) / 2)))
    assert angle <= math.pi / 2 + 1e-9, "a half turn is chosen when it is nearer"


def test_shield_refuses_over_speed_over_force_and_out_of_reach():
    limits = safety_limits(ROBOTS["rebel"])
    fast = Skill.model_validate(
        {
            "name": "x",
            "target_object": "cube",
            "controller": {
                "type": "mpc",
                "inputs": {"waypoints": [{}]},
                "hyperparameters": {"max_speed_m_s": 5.0},
            },
        }
    )
    assert [e.kind for e in check_skill_limits(fast, limits)] == ["speed"]
    strong = Skill.model_validate(
        {
            "name": "x",
            "target_object": "cube",
            "controller": {
                "type": "osc",
                "inputs": {"waypoints": [{}], "force_n": [0, 0, -500]},
                "hyperparameters": {"stiffness": [9000, 400, 400, 300, 300, 300]},
            },
        }
    )
    assert sorted(e.kind for e in check_skill_limits(strong, limits)) == ["force", "stiffness"]
    far = np.eye(4)
    far[:3, 3] = [2.0, 0.0, 0.5]
    low = np.eye(4)
    low[:3, 3] = [0.2, 0.0, 0.1]
    kinds = [e.kind for e in check_targets([far, low], np.zeros(3), 0.3, limits)]
    assert kinds == ["workspace", "below_support"]


def test_runtime_monitor_stops_on_each_violation():
    robot = ROBOTS["ur10"]
    mon = RuntimeMonitor(robot, safety_limits(robot))
    q = np.asarray(robot.q_home_rad, float)
    zero = np.zeros(6)
    assert mon.check(0.0, q, zero, 0.0) is None
    assert mon.check(0.0, q, zero, 1e4).kind == "contact_force"  # type: ignore[union-attr]
    fast = zero.copy()
    fast[0] = 10.0
    assert mon.check(0.0, q, fast, 0.0).kind == "joint_velocity"  # type: ignore[union-attr]
    out = q.copy()
    out[2] = robot.q_max_rad[2] + 0.1
    assert mon.check(0.0, out, zero, 0.0).kind == "joint_limit"  # type: ignore[union-attr]
    assert mon.check(0.0, q * np.nan, zero, 0.0).kind == "non_finite"  # type: ignore[union-attr]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.integers(0, 2**31), st.floats(0.0, 1.0))
def test_setpoint_slerp_matches_scipy(seed, s):
    from scipy.spatial.transform import Rotation, Slerp

    from mars_skills.control.se3 import slerp

    R_a, R_b = Rotation.random(2, random_state=seed).as_matrix()
    expected = Slerp([0.0, 1.0], Rotation.from_matrix([R_a, R_b]))([s]).as_matrix()[0]
    np.testing.assert_allclose(slerp(R_a, R_b, s), expected, atol=1e-9)
    np.testing.assert_allclose(slerp(R_a, R_a, s), R_a, atol=1e-12)
