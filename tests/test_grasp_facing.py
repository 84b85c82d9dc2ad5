"""`facing` grasp candidates and pitched side grasps (control/targets.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mars_skills.control.scene_view import Box
from mars_skills.control.targets import TargetError, grasp_frame, resolve_waypoints
from mars_skills.skill import GraspChoice, Waypoint

BASE = np.array([0.0, -1.0, 0.4])  # the robot looks along +y: its left is -x
CUP = Box(centroid_m=np.array([0.0, 0.0, 0.45]), extents_m=np.array([0.08, 0.08, 0.1]))


def _heading_deg(v: np.ndarray) -> float:
    return math.degrees(math.atan2(v[1], v[0]))


def test_facing_is_the_side_facing_the_base_whatever_the_box_yaw():
    for yaw in (0.0, 0.3, -0.7):
        box = Box(CUP.centroid_m, CUP.extents_m, yaw)
        T = grasp_frame(box, "facing", BASE)
        assert np.allclose(T[:3, 3], [0.0, -0.04, 0.45]), "on the inscribed circle, mid-height"
        assert np.allclose(T[:3, 2], [0.0, 1.0, 0.0]), "horizontal, toward the axis"
        assert T[2, 1] == pytest.approx(1.0), "side grasp convention: y up"


def test_turn_goes_around_toward_the_robots_left():
    T = grasp_frame(CUP, "facing+90", BASE)
    assert np.allclose(T[:3, 3], [-0.04, 0.0, 0.45]), "90 degrees: the side on the robot's left"
    assert np.allclose(grasp_frame(CUP, "left", BASE)[:3, 3], T[:3, 3])
    T = grasp_frame(CUP, "facing-40", BASE)
    assert _heading_deg(-T[:3, 2]) == pytest.approx(-90.0 + 40.0)


def test_step_snaps_to_the_faces_of_the_perceived_box():
    box = Box(CUP.centroid_m, CUP.extents_m, math.radians(10.0))
    T = grasp_frame(box, "facing+40/45", BASE)
    # wanted normal at -130 deg; faces every 45 deg from the box yaw 10: ..., -125, -80, ...
    assert _heading_deg(-T[:3, 2]) == pytest.approx(-125.0)
    assert np.linalg.norm(T[:2, 3] - box.centroid_m[:2]) == pytest.approx(0.04)
    T90 = grasp_frame(box, "facing/90", BASE)
    assert _heading_deg(-T90[:3, 2]) == pytest.approx(-80.0), "step 90: box faces only"


def test_a_box_face_centre_is_at_its_half_extent():
    box = Box(np.array([0.0, 0.0, 0.45]), np.array([0.2, 0.1, 0.1]), 0.0)
    assert np.allclose(grasp_frame(box, "facing", BASE)[:3, 3], [0.0, -0.05, 0.45])
    assert np.allclose(grasp_frame(box, "facing+90/90", BASE)[:3, 3], [-0.1, 0.0, 0.45])


def test_malformed_facing_is_a_target_error():
    with pytest.raises(TargetError, match="facing"):
        grasp_frame(CUP, "facing+x", BASE)


def test_pitch_tilts_the_approach_down_about_the_grasp_point():
    T = grasp_frame(CUP, "facing", BASE)
    grasp = GraspChoice(candidate="facing", offset_m=(0.0, -0.01, 0.004), pitch_deg=7.0)
    wps = [Waypoint(), Waypoint(offset_m=(0.0, 0.0, -0.02)), Waypoint(yaw_deg=90.0)]
    out = resolve_waypoints(wps, grasp, T, {}, np.zeros(3), None)
    # the offset is taken in the level grasp frame: 1 cm down, 4 mm in
    assert np.allclose(out[0][:3, 3], [0.0, -0.036, 0.44])
    z = out[0][:3, 2]
    assert math.degrees(math.asin(-z[2])) == pytest.approx(7.0)
    assert z[1] > 0 and abs(z[0]) < 1e-12, "still toward the object, only tilted"
    # 2 cm back along the tilted approach
    assert np.allclose(out[1][:3, 3], out[0][:3, 3] - 0.02 * z)
    z2 = out[2][:3, 2]
    assert math.degrees(math.asin(-z2[2])) == pytest.approx(7.0), "yaw keeps the tilt"
    assert _heading_deg(z2) == pytest.approx(180.0)
    for Tk in out:
        R = Tk[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_pitch_leans_a_top_grasps_wrist_back_toward_its_x_about_the_finger_axis():
    T = grasp_frame(CUP, "top", BASE)  # fingers across the direction to the robot: x to it
    assert T[:3, 0] @ (BASE - CUP.centroid_m) > 0
    (out,) = resolve_waypoints([Waypoint()], GraspChoice(pitch_deg=20.0), T, {}, np.zeros(3), None)
    assert np.allclose(out[:3, 3], T[:3, 3]), "turned about the grasp point"
    assert np.allclose(out[:3, 1], T[:3, 1]), "the fingers close across the same faces"
    z = out[:3, 2]
    assert math.degrees(math.acos(-z[2])) == pytest.approx(20.0)
    assert z @ T[:3, 0] < 0, "the approach tilts away from the robot, the wrist toward it"


def test_pitch_on_a_grasp_from_below_is_refused():
    T = grasp_frame(CUP, "top", BASE)
    T[:3, 1:] *= -1.0  # approach up
    with pytest.raises(TargetError, match="side grasps"):
        resolve_waypoints([Waypoint()], GraspChoice(pitch_deg=5.0), T, {}, np.zeros(3), None)
