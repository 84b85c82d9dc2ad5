"""Perception maths on synthetic data: lifting, boxes, relation predicates, articulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mars_skills.observation import CameraFrame
from mars_skills.scene.articulation import (
    LightModel,
    articulated_parts,
    estimate_articulation,
    estimate_light,
)
from mars_skills.scene.boxes import (
    YawBox,
    box_iou,
    canonical,
    fit_model_box,
    fit_yaw_box,
    footprint_gap_m,
)
from mars_skills.scene.graph import RobotSummary
from mars_skills.scene.lifting import lift_pixels, lift_segments
from mars_skills.scene.relation import Relation
from mars_skills.scene.relations import NodeShape, infer_relations
from mars_skills.scene.scene_map import base_pose
from mars_skills.sim.render import intrinsics
from mars_skills.sim.scene_loader import load_scene


def look_at(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """T_world_camera (OpenCV axes) of a camera at `pos` looking at `target`."""
    z = (target - pos) / np.linalg.norm(target - pos)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = pos
    return T


def plane_frame(T: np.ndarray, n: np.ndarray, d: float, w: int = 64, h: int = 48) -> CameraFrame:
    """A camera seeing only the plane n·x = d: exact depth per pixel, NaN where it misses."""
    K = intrinsics(50.0, w, h)
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    rays_w = rays @ T[:3, :3].T  # direction of each pixel ray in the world, per unit depth
    t = (d - T[:3, 3] @ n) / (rays_w @ n)
    depth = np.where(t > 0, t, np.nan).astype(np.float64)
    return CameraFrame("cam", np.zeros((h, w, 3), np.uint8), depth, None, K, T)


@pytest.mark.parametrize("tilt_deg", [0.0, 25.0, 60.0])
def test_lifting_is_exact_on_a_plane(tilt_deg: float) -> None:
    n = np.array([0.0, math.sin(math.radians(tilt_deg)), math.cos(math.radians(tilt_deg))])
    T = look_at(np.array([0.4, -0.9, 1.3]), np.array([0.0, 0.1, 0.4]))
    frame = plane_frame(T, n, 0.4)
    p, kept = lift_pixels(frame, np.arange(frame.depth_m.size))
    assert len(kept) > 0.5 * frame.depth_m.size
    assert np.abs(p @ n - 0.4).max() < 1e-9
    # a lifted point projects back onto its own pixel
    q = (p - T[:3, 3]) @ T[:3, :3]
    u = frame.K[0, 0] * q[:, 0] / q[:, 2] + frame.K[0, 2]
    v = frame.K[1, 1] * q[:, 1] / q[:, 2] + frame.K[1, 2]
    assert np.allclose(u, kept % 64) and np.allclose(v, kept // 64)


def test_lifting_skips_invalid_depth_and_unlabelled_pixels() -> None:
    T = look_at(np.array([0.0, -1.0, 1.0]), np.array([0.0, 0.0, 0.4]))
    frame = plane_frame(T, np.array([0.0, 0.0, 1.0]), 0.4)
    depth = frame.depth_m.copy()
    depth[:10] = np.nan
    depth[10:12] = 0.0
    depth[12:14] = np.inf
    frame = CameraFrame("cam", frame.rgb, depth, None, frame.K, T)
    seg = np.full(depth.shape, -1, np.int32)
    seg[:, :32] = 3
    lifted = lift_segments([frame], [seg])
    assert set(lifted.key.tolist()) == {3}
    assert len(lifted) == (depth.shape[0] - 14) * 32
    assert np.all(lifted.pixel // 64 >= 14)


def test_fit_yaw_box_recovers_a_turned_box_and_yaw_is_canonical() -> None:
    rng = np.random.default_rng(0)
    truth = canonical(np.array([0.3, -0.1, 0.5]), np.array([0.12, 0.05, 0.08]), 0.6)
    local = rng.uniform(-0.5, 0.5, (400, 3)) * truth.extents_m
    local[:8] = (
        0.5
        * truth.extents_m
        * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    )
    pts = local @ truth.R_world_box.T + truth.center_m
    box = fit_yaw_box(pts)
    assert np.allclose(box.center_m, truth.center_m, atol=1e-9)
    assert np.allclose(box.extents_m, truth.extents_m, atol=1e-9)
    assert box.yaw_rad == pytest.approx(truth.yaw_rad)
    turned = canonical(truth.center_m, truth.extents_m[[1, 0, 2]], truth.yaw_rad + math.pi / 2)
    assert np.allclose(turned.extents_m, truth.extents_m) and turned.yaw_rad == pytest.approx(
        truth.yaw_rad
    )
    assert -math.pi / 4 <= box.yaw_rad < math.pi / 4


def test_box_iou_and_gap() -> None:
    a = YawBox(np.zeros(3), np.array([0.1, 0.1, 0.1]), 0.0)
    assert box_iou(a, a) == pytest.approx(1.0)
    half = YawBox(np.array([0.05, 0.0, 0.0]), np.array([0.1, 0.1, 0.1]), 0.0)
    assert box_iou(a, half) == pytest.approx(1 / 3)
    far = YawBox(np.array([0.2, 0.0, 0.0]), np.array([0.1, 0.1, 0.1]), 0.0)
    assert box_iou(a, far) == 0.0 and footprint_gap_m(a, far) == pytest.approx(0.1)
    diamond = YawBox(np.array([0.2, 0.0, 0.0]), np.array([0.1, 0.1, 0.1]), math.pi / 4 - 1e-12)
    assert footprint_gap_m(a, diamond) == pytest.approx(0.15 - 0.05 * math.sqrt(2))


def test_model_box_completes_a_box_seen_from_one_side() -> None:
    extents = np.array([0.056, 0.04, 0.04])
    truth = canonical(np.array([0.1, 0.2, 0.46]), extents, 0.3)
    rng = np.random.default_rng(1)
    # top face and the face toward -x only (camera looking toward +x)
    top = np.c_[rng.uniform(-0.5, 0.5, (200, 2)), np.full(200, 0.5)]
    side = np.c_[np.full(100, -0.5), rng.uniform(-0.5, 0.5, (100, 2))]
    local = np.vstack([top, side]) * truth.extents_m
    local = local[local[:, 0] < 0.0]  # and only the half of the top nearest the camera
    pts = local @ truth.R_world_box.T + truth.center_m
    box = fit_model_box(pts, extents, view_xy=truth.R_world_box[:2, 0])
    assert box is not None
    assert np.allclose(box.extents_m, extents) and box.yaw_rad == pytest.approx(0.3)
    assert np.linalg.norm(box.center_m - truth.center_m) < 1e-3  # samples miss the edges
    assert box_iou(box, truth) > 0.95
    assert np.linalg.norm(fit_yaw_box(pts).center_m - truth.center_m) > 0.01  # bare fit


def box_of(parts: np.ndarray) -> YawBox:
    """The yaw box around axis-aligned parts (P, 2, 3)."""
    corners = [
        [(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
        for lo, hi in parts
        for i in (0, 1)
        for j in (0, 1)
        for k in (0, 1)
    ]
    return fit_yaw_box(np.array(corners))


def shape(node_id: str, box: YawBox, subject: bool = True, parts: np.ndarray | None = None):
    return NodeShape(
        node_id, box, box.aabb()[None] if parts is None else parts, parts is None, subject
    )


def yb(x: float, y: float, z0: float, size: tuple[float, float, float]) -> YawBox:
    s = np.array(size)
    return YawBox(np.array([x, y, z0 + s[2] / 2]), s, 0.0)


def R(s: str, p: str, o: str | None = None) -> Relation:
    return Relation.model_validate({"subject": s, "predicate": p, "object": o})


def test_on_top_of_picks_the_immediate_support() -> None:
    table = shape("table", yb(0, 0, 0.0, (0.9, 0.6, 0.4)))
    low = shape("low", yb(0.1, 0.0, 0.4, (0.05, 0.05, 0.05)))
    high = shape("high", yb(0.105, 0.0, 0.452, (0.04, 0.04, 0.04)))  # 2 mm gap: noise
    lifted = shape("lifted", yb(-0.2, 0.0, 0.43, (0.04, 0.04, 0.04)))  # 3 cm up: held
    rels = infer_relations([table, low, high, lifted], None)
    assert R("low", "on_top_of", "table") in rels
    assert R("high", "on_top_of", "low") in rels and R("high", "on_top_of", "table") not in rels
    assert not any(r.subject == "lifted" and r.predicate == "on_top_of" for r in rels)


def test_inside_a_box_and_a_fixture_made_of_walls() -> None:
    basket = shape("basket", yb(0, 0, 0.4, (0.27, 0.22, 0.1)))
    cube = shape("cube", yb(0.02, 0.0, 0.41, (0.05, 0.05, 0.05)))
    walls = np.array(
        [  # a drawer: floor, four walls, each (min, max)
            [[-0.2, -0.15, 0.29], [0.2, 0.15, 0.30]],
            [[-0.21, -0.15, 0.29], [-0.2, 0.15, 0.37]],
            [[0.2, -0.15, 0.29], [0.21, 0.15, 0.37]],
            [[-0.2, 0.15, 0.29], [0.2, 0.16, 0.37]],
            [[-0.2, -0.16, 0.29], [0.2, -0.15, 0.39]],
        ]
    )
    drawer = shape("drawer", box_of(walls), subject=False, parts=walls)
    block = shape("block", yb(0.0, 0.0, 0.30, (0.04, 0.04, 0.04)))
    slab = np.array([[[-0.4, -0.3, 0.42], [0.4, 0.3, 0.44]]])
    desk = shape("desk", box_of(slab), subject=True, parts=slab)
    on_desk = shape("on_desk", yb(0.3, 0.2, 0.44, (0.04, 0.04, 0.04)))
    rels = infer_relations([basket, cube, drawer, block, desk, on_desk], None)
    assert R("cube", "inside", "basket") in rels and R("cube", "on_top_of", "basket") not in rels
    assert R("block", "inside", "drawer") in rels and R("block", "on_top_of", "drawer") not in rels
    assert R("on_desk", "on_top_of", "desk") in rels
    assert not any(r.predicate == "inside" and r.subject in ("on_desk", "desk") for r in rels)
    assert not any(r.subject == "drawer" for r in rels)  # a part is never a subject


@pytest.mark.parametrize(("gap_m", "expected"), [(0.0, True), (0.049, True), (0.051, False)])
def test_next_to_threshold_is_five_cm_both_ways(gap_m: float, expected: bool) -> None:
    a = shape("a", yb(0.0, 0.0, 0.4, (0.05, 0.05, 0.05)))
    b = shape("b", yb(0.05 + gap_m, 0.0, 0.4, (0.05, 0.05, 0.05)))
    rels = infer_relations([a, b], None)
    assert (R("a", "next_to", "b") in rels) is expected
    assert (R("b", "next_to", "a") in rels) is expected


def test_next_to_needs_similar_heights() -> None:
    a = shape("a", yb(0.0, 0.0, 0.4, (0.05, 0.05, 0.05)))
    b = shape("b", yb(0.07, 0.0, 0.5, (0.05, 0.05, 0.05)))  # beside, but 5 cm higher
    assert not infer_relations([a, b], None)


def test_gripping_needs_the_gripper_to_hold_and_the_tcp_at_the_object() -> None:
    cube = shape("cube", yb(0.0, 0.0, 0.6, (0.05, 0.05, 0.05)))
    table = shape("table", yb(0.0, 0.0, 0.0, (0.9, 0.6, 0.4)))

    def robot(holding: bool, z: float) -> RobotSummary:
        return RobotSummary(name="ur10", gripper="vacuum", tcp_m=(0.0, 0.0, z), holding=holding)

    assert R("robot", "gripping", "cube") in infer_relations([cube, table], robot(True, 0.651))
    assert not any(
        r.predicate == "gripping" for r in infer_relations([cube, table], robot(False, 0.651))
    )
    assert not any(
        r.predicate == "gripping" for r in infer_relations([cube, table], robot(True, 0.75))
    )


@pytest.fixture(scope="module")
def calvin_parts():
    scene = load_scene("calvin")
    return articulated_parts(scene, base_pose(scene, "ur10e"))


def sample_surface(part, value: float, rng: np.random.Generator, n: int = 400):
    """Points on the part's geoms' faces that a camera above and in front would see."""
    T = part.T_world_part(value)
    pts = []
    for g in range(len(part.shapes.shape)):
        h = part.shapes.half_m[g]
        for axis, sign in ((2, 1.0), (1, -1.0)):  # top faces and faces toward -y
            local = rng.uniform(-1, 1, (n // 8, 3)) * h
            local[:, axis] = sign * h[axis]
            pts.append(
                local @ part.shapes.T_object_geom[g, :3, :3].T + part.shapes.T_object_geom[g, :3, 3]
            )
    p = np.vstack(pts)
    return p @ T[:3, :3].T + T[:3, 3]


@pytest.mark.parametrize(
    ("name", "value", "tol_m"),
    [
        ("drawer", 0.137, 1e-3),
        ("drawer", 0.0, 1e-3),
        ("slider", 0.21, 4e-3),
        ("button", 0.013, 1e-3),
    ],
)
def test_articulation_is_recovered_from_visible_faces(
    calvin_parts, name: str, value: float, tol_m: float
) -> None:
    part = calvin_parts[name]
    rng = np.random.default_rng(2)
    pts = sample_surface(part, value, rng)
    camera = np.tile([0.9, -1.25, 1.25], (len(pts), 1))
    state = estimate_articulation(part, pts, camera)
    assert state is not None
    assert state.value == pytest.approx(value, abs=tol_m)  # the door slides along its face:
    assert state.labels == part.labels(value)  # only its edges and handle fix it


def test_state_labels_follow_the_documented_thresholds(calvin_parts) -> None:
    assert calvin_parts["drawer"].labels(0.12) == ("is_open",)
    assert calvin_parts["drawer"].labels(0.10) == ("is_closed",)
    assert calvin_parts["slider"].labels(0.2) == ("is_left",)  # joint high = door left (CALVIN)
    assert calvin_parts["slider"].labels(0.05) == ("is_right",)
    assert calvin_parts["button"].labels(0.011) == ("is_pressed",)
    assert calvin_parts["button"].labels(0.009) == ()
    assert estimate_articulation(calvin_parts["drawer"], np.zeros((3, 3))) is None


def test_light_state_from_pixel_colour() -> None:
    led = LightModel("led", "led", np.array([0.0, 1.0, 0.0]), np.array([0.12, 0.12, 0.12]))
    on = np.tile([10, 140, 12], (30, 1)).astype(np.uint8)  # shaded green
    off = np.tile([20, 21, 20], (30, 1)).astype(np.uint8)  # dark grey
    assert estimate_light(led, on).on and not estimate_light(led, off).on
    bulb = LightModel("bulb", "bulb", np.array([1.0, 1.0, 0.0]), np.array([1.0, 1.0, 1.0]))
    assert estimate_light(bulb, np.tile([200, 198, 30], (30, 1)).astype(np.uint8)).on
    assert not estimate_light(bulb, np.tile([230, 230, 228], (30, 1)).astype(np.uint8)).on
    assert estimate_light(led, on[:3]) is None
