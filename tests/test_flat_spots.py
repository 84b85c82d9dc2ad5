"""Where a suction lip finds a flat spot, from an object's points (synthetic surfaces, seen
from one side as a camera would, with and without depth noise)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mars_skills.scene.boxes import YawBox
from mars_skills.scene.flat_spots import side_flat_spot, top_flat_spot

RNG = np.random.default_rng(0)


def _noisy(p: np.ndarray, sigma_m: float) -> np.ndarray:
    return p + RNG.normal(0.0, sigma_m, p.shape) if sigma_m else p


def cylinder(radius_m: float, height_m: float, sigma_m: float = 0.0) -> tuple[np.ndarray, YawBox]:
    """The near half of a standing cylinder's side (bearings -90…90° seen from +x) and its
    top disk, 2 mm apart."""
    a = np.linspace(-math.pi / 2, math.pi / 2, int(math.pi * radius_m / 0.002))
    z = np.arange(0.0, height_m, 0.002)
    A, Z = np.meshgrid(a, z)
    side = np.stack([radius_m * np.cos(A), radius_m * np.sin(A), Z], axis=-1).reshape(-1, 3)
    g = np.arange(-radius_m, radius_m, 0.002)
    X, Y = np.meshgrid(g, g)
    inside = radius_m**2 >= X**2 + Y**2
    top = np.stack([X[inside], Y[inside], np.full(inside.sum(), height_m)], axis=1)
    box = YawBox(
        np.array([0, 0, height_m / 2]), np.array([2 * radius_m, 2 * radius_m, height_m]), 0
    )
    return _noisy(np.vstack([side, top]), sigma_m), box


def prism(sides: int, width_m: float, height_m: float, sigma_m: float = 0.0):
    """A standing regular prism (`sides` flat faces, `width_m` across the flats): its near
    faces and its top, 2 mm apart."""
    apothem = width_m / 2
    corner = apothem / math.cos(math.pi / sides)
    pts = []
    z = np.arange(0.0, height_m, 0.002)
    for k in range(sides):
        a0, a1 = (2 * math.pi * (k + 0.5 * j) / sides for j in (-1, 1))
        p0 = corner * np.array([math.cos(a0), math.sin(a0)])
        p1 = corner * np.array([math.cos(a1), math.sin(a1)])
        if (p0 + p1)[0] < 0:  # the far faces: no camera sees them
            continue
        s = np.linspace(0, 1, max(2, int(np.linalg.norm(p1 - p0) / 0.002)))
        xy = p0 + s[:, None] * (p1 - p0)
        for zz in z:
            pts.append(np.column_stack([xy, np.full(len(xy), zz)]))
    g = np.arange(-apothem, apothem, 0.002)
    X, Y = np.meshgrid(g, g)
    pts.append(np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, height_m)]))
    box = YawBox(np.array([0, 0, height_m / 2]), np.array([width_m, width_m, height_m]), 0)
    return _noisy(np.vstack(pts), sigma_m), box


def ball(radius_m: float, sigma_m: float = 0.0) -> tuple[np.ndarray, YawBox]:
    """The upper half of a sphere resting on z = 0 (cameras look from above)."""
    u, v = np.meshgrid(np.linspace(0, math.pi / 2, 60), np.linspace(-math.pi, math.pi, 180))
    p = radius_m * np.stack(
        [np.cos(u) * np.cos(v), np.cos(u) * np.sin(v), np.sin(u)], axis=-1
    ).reshape(-1, 3)
    p[:, 2] += radius_m
    box = YawBox(np.array([0, 0, radius_m]), np.full(3, 2 * radius_m), 0)
    return _noisy(p, sigma_m), box


@pytest.mark.parametrize("sigma_m", [0.0, 0.001])
def test_a_can_and_a_bottle_have_no_flat_side_but_a_flat_top(sigma_m: float) -> None:
    for radius_m in (0.033, 0.04):
        pts, box = cylinder(radius_m, 0.12, sigma_m)
        assert side_flat_spot(pts, box) is False, radius_m
        assert top_flat_spot(pts, box) is True, radius_m


@pytest.mark.parametrize("sigma_m", [0.0, 0.001])
def test_a_box_and_an_octagon_with_faces_wider_than_the_lip_have_flat_sides(sigma_m: float):
    pts, box = prism(4, 0.06, 0.1, sigma_m)
    assert side_flat_spot(pts, box) is True
    assert top_flat_spot(pts, box) is True
    width_m = 0.034 / math.tan(math.pi / 8)  # 34 mm faces, like the tabletop cup's
    pts, box = prism(8, width_m, 0.1, sigma_m)
    assert side_flat_spot(pts, box) is True


def test_a_ball_has_no_flat_spot_anywhere() -> None:
    pts, box = ball(0.033)
    assert side_flat_spot(pts, box) is False
    assert top_flat_spot(pts, box) is False


def test_too_few_points_say_nothing() -> None:
    pts, box = cylinder(0.033, 0.12)
    assert side_flat_spot(pts[:5], box) is None
    assert top_flat_spot(pts[pts[:, 2] < 0.05], box) is None


def test_a_suction_gripper_gets_no_candidate_on_a_round_face_and_fingers_still_do() -> None:
    from mars_skills.robots import get_robot
    from mars_skills.scene.flat_spots import FlatSpots
    from mars_skills.scene.grasps import Embodiment, grasp_candidates

    ball_box = YawBox(np.array([0.45, 0.0, 0.0335]), np.full(3, 0.067), 0.0)
    none = np.zeros((0, 2, 3))
    for robot, ruled_out in (("rebel", True), ("ur10e", False)):
        emb = Embodiment.of(get_robot(robot), np.eye(4))
        grasps = grasp_candidates(ball_box, none, emb, flat=FlatSpots(side=False, top=False))
        reasons = [g.reason for g in grasps]
        assert all("nothing flat enough to seal on" in r for r in reasons) is ruled_out, reasons
    emb = Embodiment.of(get_robot("rebel"), np.eye(4))
    flat_sides = grasp_candidates(ball_box, none, emb, flat=FlatSpots(side=True, top=False))
    assert [g.name for g in flat_sides if not g.reason] != []  # a flat side stays a candidate


def test_the_planner_says_a_suction_cup_cannot_take_a_ball_and_takes_a_cup_from_the_side():
    """On the real perceived scenes: the novel tennis ball gives the ReBeL's suction cup no
    flat spot (the planner says so), the tabletop cup's flat faces do."""
    from mars_skills.agents.offline import ungraspable
    from mars_skills.backends.sim import SimSession

    with SimSession("examples/scenes/novel/tennis_ball.toml", robot="rebel") as s:
        s.reset(0)
        why = ungraspable(s.graph(), "tennis_ball")
    assert why is not None and "nothing flat enough to seal on" in why, why
    with SimSession("tabletop", robot="rebel") as s:
        s.reset(0)
        cup = s.graph().node("cup")
    assert cup is not None
    assert [g.name for g in cup.grasps if g.score > 0 and g.name != "top"] != [], cup.grasps
