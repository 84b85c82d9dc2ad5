"""Perception's fast paths give numpy's reference numbers to the bit (they only cut overhead)."""

from __future__ import annotations

import numpy as np
import pytest

from mars_skills.robots import ROBOTS, RobotSpec
from mars_skills.scene.boxes import aabb_distance_m, clip_convex, polygon_area
from mars_skills.scene.colors import hsv
from mars_skills.scene.geometry import GeomShapes, pose
from mars_skills.scene.lifting import median_rows, quantile_rows
from mars_skills.scene.memo import input_key
from mars_skills.scene.robot_filter import arm_capsules, robot_points
from mars_skills.scene.segmenters import _any_of


@pytest.mark.parametrize("n", [1, 2, 3, 4, 9, 64, 65, 1000])
def test_median_rows_is_numpy_median(n: int) -> None:
    rng = np.random.default_rng(n)
    for a in (rng.normal(size=n), rng.normal(size=(n, 3)), rng.integers(0, 255, (n, 3)) * 1.0):
        assert np.array_equal(median_rows(a), np.median(a, axis=0))


def test_aabb_distance_is_the_linalg_norm() -> None:
    rng = np.random.default_rng(0)
    for p_count, b_count in ((1, 1), (1, 5), (24, 34), (7, 200)):
        p = rng.normal(size=(p_count, 3))
        lo = rng.normal(size=(b_count, 3))
        aabbs = np.stack([lo, lo + rng.random((b_count, 3))], axis=1)
        d = np.maximum(aabbs[None, :, 0] - p[:, None], 0.0) + np.maximum(
            p[:, None] - aabbs[None, :, 1], 0.0
        )
        assert np.array_equal(aabb_distance_m(p, aabbs), np.linalg.norm(d, axis=2))


def _clip_reference(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman on numpy 2-vectors (the implementation the float one replaced)."""
    out = list(subject)
    for i in range(len(clip)):
        a, b = clip[i], clip[(i + 1) % len(clip)]
        edge = b - a
        inp, out = out, []
        if not inp:
            break
        side = [edge[0] * (p[1] - a[1]) - edge[1] * (p[0] - a[0]) for p in inp]
        for j, p in enumerate(inp):
            q, sp, sq = inp[j - 1], side[j], side[j - 1]
            if sp >= 0:
                if sq < 0:
                    out.append(q + (p - q) * (sq / (sq - sp)))
                out.append(p)
            elif sq >= 0:
                out.append(q + (p - q) * (sq / (sq - sp)))
    return np.array(out) if out else np.zeros((0, 2))


def _square(center: np.ndarray, half: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    return local @ np.array([[c, s], [-s, c]]) + center


def test_clip_convex_matches_the_numpy_reference() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        a = _square(rng.normal(size=2), rng.uniform(0.1, 1.0), rng.uniform(-1, 1))
        b = _square(rng.normal(size=2), rng.uniform(0.1, 1.0), rng.uniform(-1, 1))
        got, want = clip_convex(a, b), _clip_reference(a, b)
        assert got.shape == want.shape and np.array_equal(got, want)
        assert polygon_area(got) == polygon_area(want)


def test_clip_convex_of_overlapping_squares() -> None:
    a = _square(np.zeros(2), 1.0, 0.0)
    b = _square(np.array([1.0, 1.0]), 1.0, 0.0)
    assert polygon_area(clip_convex(a, b)) == pytest.approx(1.0)


def _one_box(yaw_rad: float) -> GeomShapes:
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return GeomShapes(
        T_object_geom=pose((0.1, -0.2, 0.3), R)[None],
        half_m=np.array([[0.2, 0.1, 0.05]]),
        shape=np.array([0]),
        radius_m=np.zeros(1),
        half_h_m=np.zeros(1),
        collide=np.ones(1, dtype=bool),
    )


def test_one_box_surface_normal_is_the_nearest_face() -> None:
    box = _one_box(0.3)
    rng = np.random.default_rng(2)
    p = np.array([0.1, -0.2, 0.3]) + rng.uniform(-0.3, 0.3, size=(500, 3))
    d, normal = box.surface(p)
    R, t, half = box.T_object_geom[0, :3, :3], box.T_object_geom[0, :3, 3], box.half_m[0]
    q = (p - t) @ R
    k = (np.abs(q) - half).argmax(axis=1)
    sign = np.where(q[np.arange(len(q)), k] >= 0, 1.0, -1.0)
    assert np.array_equal(normal, R.T[k] * sign[:, None])
    assert np.array_equal(d, box.distance(p))
    d_near, normal_near = box.surface(p, within_m=0.02)
    assert np.array_equal(d_near, d)
    far = d >= 0.02
    assert not normal_near[far].any() and np.array_equal(normal_near[~far], normal[~far])


def test_input_key_tells_layouts_and_values_apart() -> None:
    a = np.arange(6.0).reshape(2, 3)
    assert input_key((a,)) == input_key((np.ascontiguousarray(a.T).T,))
    assert input_key((a,)) != input_key((a.reshape(3, 2),))
    assert input_key((a, 1.0)) != input_key((a, 1.0 + 1e-16 * 2))
    assert input_key(("x", a)) != input_key(("y", a))


def _hsv_reference(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`colors.hsv` as it was: axis-1 reductions on (N, 3) floats."""
    c = np.asarray(rgb, dtype=float) / 255.0
    mx, mn = c.max(axis=1), c.min(axis=1)
    delta = mx - mn
    safe = np.where(delta > 1e-9, delta, 1.0)
    r, g, b = c[:, 0], c[:, 1], c[:, 2]
    h = np.where(
        mx == r,
        ((g - b) / safe) % 6.0,
        np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0),
    )
    h = np.where(delta > 1e-9, 60.0 * h, 0.0)
    s = np.where(mx > 1e-9, delta / np.where(mx > 1e-9, mx, 1.0), 0.0)
    return h, s, mx


def test_hsv_is_the_reference() -> None:
    rng = np.random.default_rng(3)
    ties = rng.integers(0, 4, (4000, 3)) * 85  # equal channels: greys, black, white, ties
    for rgb in (rng.integers(0, 256, (5000, 3)), ties, np.zeros((0, 3), dtype=int)):
        rgb = rgb.astype(np.uint8)
        for got, want in zip(hsv(rgb), _hsv_reference(rgb), strict=True):
            assert got.shape == want.shape and np.array_equal(got, want)
    rounded = np.round(rng.random((50, 3)) * 255)  # declared colours: floats
    for got, want in zip(hsv(rounded), _hsv_reference(rounded), strict=True):
        assert np.array_equal(got, want)


def _robot_points_reference(
    p: np.ndarray, robot: RobotSpec, q_rad: np.ndarray, opening_m: float, margin_m: float
) -> np.ndarray:
    """`robot_points` as it was: every capsule's box test on (N, 3) rows, `np.linalg.norm`."""
    out = np.zeros(len(p), dtype=bool)
    for c in arm_capsules(robot, np.eye(4), q_rad, opening_m, margin_m):
        lo, hi = np.minimum(c.a, c.b) - c.radius_m, np.maximum(c.a, c.b) + c.radius_m
        near = np.flatnonzero(np.all((p >= lo) & (p <= hi), axis=1))
        if len(near) == 0:
            continue
        pc = p[near]
        ab = c.b - c.a
        t = (pc - c.a) @ ab / max(float(ab @ ab), 1e-12)
        on = np.ones(len(pc), dtype=bool) if not c.flat or ab @ ab < 1e-12 else (t >= 0) & (t <= 1)
        d = np.linalg.norm(pc - (c.a + np.clip(t, 0.0, 1.0)[:, None] * ab), axis=1)
        out[near[on & (d <= c.radius_m)]] = True
    return out


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_robot_points_is_the_reference(name: str) -> None:
    rng = np.random.default_rng(4)
    robot = ROBOTS[name]
    for _ in range(5):
        q_rad = rng.uniform(-np.pi, np.pi, 6)
        p = rng.uniform(-1.0, 1.0, (4000, 3)) + [0.0, 0.0, 0.5]
        got = robot_points(p, robot, np.eye(4), q_rad, 0.04, 0.02)
        want = _robot_points_reference(p, robot, q_rad, 0.04, 0.02)
        assert got.any() and np.array_equal(got, want)


def test_any_of_is_isin() -> None:
    rng = np.random.default_rng(5)
    ids = rng.integers(-1, 40, (60, 80)).astype(np.int32)
    for values in ([14], [3, 14], list(range(0, 40, 5)), list(range(0, 40, 3)), [99]):
        assert np.array_equal(_any_of(ids, values), np.isin(ids, values))


def test_input_key_tells_dtypes_apart() -> None:
    a = np.zeros(3)
    assert input_key((a,)) != input_key((a.astype(np.float32),))
    assert input_key((a,)) == input_key((np.zeros(3),))
    assert input_key((a, a[:2])) != input_key((a[:2], a))


@pytest.mark.parametrize("n", [1, 2, 3, 49, 50, 51, 997, 4096])
def test_quantile_rows_is_numpy_quantile(n: int) -> None:
    rng = np.random.default_rng(n)
    for a in (rng.normal(size=(n, 3)), rng.integers(0, 5, (n, 3)) * 0.01, rng.normal(size=n)):
        for q in ((0.02, 0.98), (0.005, 0.995), (0.0, 1.0), (0.5,)):
            got, want = quantile_rows(a, q), np.quantile(a, list(q), axis=0)
            assert got.shape == want.shape and np.array_equal(got, want)
