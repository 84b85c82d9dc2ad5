"""Model-based identification on synthetic points with known answers: the fixture-map offset,
fixture labels (static, swept jointed parts), and free objects matched by colour, size and
track through occlusion."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from mars_skills.scene.boxes import robust_top
from mars_skills.scene.fixture_geoms import FixtureGeoms, label_points
from mars_skills.scene.identify import Cluster, ObjectModel, identify
from mars_skills.scene.map_offset import MapOffset, estimate_offset
from mars_skills.scene.scene_map import SceneMap, base_pose
from mars_skills.sim.scene_loader import load_scene, parse_scene


@pytest.fixture(scope="module")
def calvin_map() -> tuple[object, SceneMap, FixtureGeoms]:
    scene = load_scene("calvin")
    smap = SceneMap.of(scene, base_pose(scene, "ur10e"))
    return scene, smap, FixtureGeoms.of(scene, smap)


def surface_points(geoms: FixtureGeoms, n_per: int, rng: np.random.Generator) -> np.ndarray:
    """Points on the faces of the static boxes (uniform on each box's faces)."""
    out = []
    for k in np.flatnonzero(~geoms.moving):
        h = geoms.half_m[k]
        q = rng.uniform(-1, 1, (n_per, 3)) * h
        axis = rng.integers(0, 3, n_per)
        q[np.arange(n_per), axis] = np.sign(rng.uniform(-1, 1, n_per)) * h[axis]
        out.append(q @ geoms.R_world_geom[k].T + geoms.t_world_geom[k])
    return np.concatenate(out)


def turn(dx: float, dy: float, yaw_deg: float, pivot: np.ndarray) -> np.ndarray:
    return MapOffset(dx, dy, math.radians(yaw_deg), (float(pivot[0]), float(pivot[1]))).T_world()


@pytest.mark.parametrize(
    ("dx", "dy", "yaw_deg"), [(0.0, 0.0, 0.0), (0.03, -0.02, 1.5), (-0.02, 0.04, -2.0)]
)
def test_the_fixture_map_offset_is_recovered_from_noisy_points(calvin_map, dx, dy, yaw_deg) -> None:
    _, _, geoms = calvin_map
    rng = np.random.default_rng(0)
    p = surface_points(geoms, 60, rng)
    pivot = geoms.t_world_geom[~geoms.moving, :2].mean(axis=0)
    T = turn(dx, dy, yaw_deg, pivot)
    seen = p @ T[:3, :3].T + T[:3, 3] + rng.normal(0, 0.003, p.shape)
    clutter = rng.uniform([-0.5, -0.3, 0.4], [0.5, 0.3, 0.8], (200, 3))  # free objects, specks
    off = estimate_offset(geoms, np.vstack([seen, clutter]))
    assert off.status == "ok"
    probe = np.array([[0.4, 0.2, 0.5], [-0.4, -0.2, 0.5]])
    moved = probe @ off.T_world()[:3, :3].T + off.T_world()[:3, 3]
    want = probe @ T[:3, :3].T + T[:3, 3]
    assert np.abs(moved - want).max() < 0.004
    assert abs(math.degrees(off.dyaw_rad) - yaw_deg) < 0.3


def test_too_few_points_give_a_status_not_an_error(calvin_map) -> None:
    _, _, geoms = calvin_map
    off = estimate_offset(geoms, np.zeros((3, 3)))
    assert off.status == "too_few_points" and np.allclose(off.T_world(), np.eye(4))


def test_a_shifted_map_moves_fixtures_and_joint_frames_not_free_objects(calvin_map) -> None:
    _, smap, _ = calvin_map
    T = turn(0.02, -0.01, 1.0, np.zeros(2))
    moved = smap.shifted(T)
    desk, desk0 = moved.objects["desk"], smap.objects["desk"]
    assert np.allclose(desk.T_rest, T @ desk0.T_rest)
    art, art0 = moved.objects["drawer"].articulation, smap.objects["drawer"].articulation
    assert art is not None and art0 is not None
    assert np.allclose(art.T_world_rest, T @ art0.T_world_rest)
    assert np.allclose(art.axis_world, T[:3, :3] @ art0.axis_world)
    assert art.kind == art0.kind
    assert moved.objects["red_block"] is smap.objects["red_block"]


def test_points_on_an_open_drawer_go_to_the_drawer_and_a_block_keeps_its_bottom(
    calvin_map,
) -> None:
    _, smap, geoms = calvin_map
    drawer = smap.objects["drawer"].articulation
    assert drawer is not None
    T = drawer.T_world_part(0.15)  # pulled out 15 cm: the front panel's face, in the world
    front = np.array([[x, -0.18, z] for x in (-0.15, 0.0, 0.15) for z in (-0.02, 0.0)])
    p_front = front @ T[:3, :3].T + T[:3, 3]
    block = np.array([[0.05, -0.12, 0.445], [0.05, -0.12, 0.46]])  # 5 mm and 2 cm above the desk
    desk_top = np.array([[-0.3, -0.1, 0.4405]])
    p = np.vstack([p_front, block, desk_top])
    rgb = np.array([[115, 79, 48]] * len(p_front) + [[200, 0, 0]] * 2 + [[92, 61, 38]], np.uint8)
    names = np.array([*geoms.names, "-"])
    got = names[label_points(geoms, p, rgb)]
    assert list(got[: len(p_front)]) == ["drawer"] * len(p_front)
    assert list(got[len(p_front) :]) == ["-", "-", "desk"]


def box_cloud(
    centre: tuple[float, float, float], ext: tuple[float, float, float], n: int, rng
) -> np.ndarray:
    return np.asarray(centre) + rng.uniform(-0.5, 0.5, (n, 3)) * np.asarray(ext)


def clusters_of(clouds: list[np.ndarray], hsv_rows: list[tuple[float, float, float]]):
    p = np.vstack(clouds)
    h = np.concatenate([np.full(len(c), row[0]) for c, row in zip(clouds, hsv_rows, strict=True)])
    s = np.concatenate([np.full(len(c), row[1]) for c, row in zip(clouds, hsv_rows, strict=True)])
    v = np.concatenate([np.full(len(c), row[2]) for c, row in zip(clouds, hsv_rows, strict=True)])
    cuts = np.cumsum([0, *[len(c) for c in clouds]])
    return [Cluster.of(np.arange(a, b), p, h, s, v) for a, b in itertools.pairwise(cuts)]


MODELS = [
    ObjectModel.of("red_block", np.array([1.0, 0.0, 0.0]), np.array([0.056, 0.04, 0.04])),
    ObjectModel.of("blue_block", np.array([0.0, 0.0, 1.0]), np.array([0.04, 0.04, 0.04])),
    ObjectModel.of("pink_block", np.array([1.0, 0.0, 1.0]), np.array([0.08, 0.04, 0.04])),
]


def test_clusters_are_named_by_colour_and_size_in_any_order() -> None:
    rng = np.random.default_rng(1)
    clouds = [
        box_cloud((0.2, 0.0, 0.46), (0.04, 0.04, 0.04), 200, rng),  # blue
        box_cloud((0.0, 0.0, 0.46), (0.056, 0.04, 0.04), 200, rng),  # red
        box_cloud((0.0, 0.3, 0.46), (0.3, 0.2, 0.1), 400, rng),  # a big red thing: too big
        box_cloud((0.4, 0.0, 0.46), (0.04, 0.04, 0.04), 200, rng),  # green: nobody's colour
    ]
    rows = [(240.0, 0.9, 0.7), (2.0, 0.8, 0.6), (0.0, 0.8, 0.6), (120.0, 0.8, 0.6)]
    names = identify(clusters_of(clouds, rows), MODELS)
    assert names == ["blue_block", "red_block", None, None]
    names_rev = identify(clusters_of(clouds[::-1], rows[::-1]), MODELS)
    assert names_rev == names[::-1]


def test_a_partly_occluded_object_keeps_its_name_and_twins_follow_their_tracks() -> None:
    rng = np.random.default_rng(2)
    half = box_cloud((0.0, 0.0, 0.47), (0.028, 0.04, 0.02), 80, rng)  # half the red block
    assert identify(clusters_of([half], [(358.0, 0.8, 0.5)]), MODELS) == ["red_block"]
    twins = [
        ObjectModel.of("left", np.array([0.0, 0.0, 1.0]), np.array([0.04] * 3)),
        ObjectModel.of("right", np.array([0.0, 0.0, 1.0]), np.array([0.04] * 3)),
    ]
    a = box_cloud((-0.1, 0.0, 0.46), (0.04,) * 3, 100, rng)
    b = box_cloud((0.1, 0.0, 0.46), (0.04,) * 3, 100, rng)
    last = {"left": np.array([-0.12, 0.0, 0.46]), "right": np.array([0.12, 0.0, 0.46])}
    got = identify(clusters_of([b, a], [(240.0, 0.9, 0.7)] * 2), twins, last)
    assert got == ["right", "left"]


def test_the_top_of_a_noisy_box_is_its_top_face_not_its_highest_point() -> None:
    rng = np.random.default_rng(3)
    top_face = np.c_[rng.uniform(-0.02, 0.02, (300, 2)), np.full(300, 0.46)]
    side = np.c_[np.full(200, 0.02), rng.uniform(-0.02, 0.02, 200), rng.uniform(0.42, 0.46, 200)]
    pts = np.vstack([top_face, side])
    assert robust_top(pts[:, 2], 0.0) == pytest.approx(0.46)
    noisy = pts[:, 2] + rng.normal(0, 0.005, len(pts))
    assert noisy.max() > 0.47  # what the bare box fit would hang the model from
    assert abs(robust_top(noisy, 0.005) - 0.46) < 0.003


HINGED = """
schema_version = 1
name = "hinged"
[robot]
default = "ur10"
base = { pos = [0.0, -0.6, 0.4], yaw_deg = 90.0 }
[[objects]]
name = "cabinet"
label = "cabinet"
color = "grey"
geoms = [{ shape = "box", size = [0.2, 0.2, 0.2], pos = [0.0, 0.0, 0.2] }]
[[objects]]
name = "door"
label = "door"
color = "blue"
parent = "cabinet"
pos = [-0.2, -0.21, 0.2]
rgba = [0.1, 0.2, 0.9, 1.0]
geoms = [{ shape = "box", size = [0.2, 0.005, 0.2], pos = [0.2, 0.0, 0.0] }]
[objects.joint]
type = "hinge"
axis = [0.0, 0.0, 1.0]
range = [-90.0, 0.0]
[[cameras]]
name = "front"
pos = [0.0, -1.0, 1.0]
target = [0.0, 0.0, 0.2]
"""


def test_a_hinged_door_is_found_wherever_it_swings_within_its_range() -> None:
    scene = parse_scene(HINGED)
    smap = SceneMap.of(scene, base_pose(scene, "ur10"))
    geoms = FixtureGeoms.of(scene, smap)
    door = smap.objects["door"].articulation
    assert door is not None
    on_door = np.array([[0.1, 0.0, 0.05], [0.35, 0.0, -0.1]])  # in the door's own frame
    blue = np.array([[20, 40, 200]] * 2, np.uint8)
    names = np.array([*geoms.names, "-"])
    for deg in (0.0, -45.0, -88.0):
        T = door.T_world_part(math.radians(deg))
        got = names[label_points(geoms, on_door @ T[:3, :3].T + T[:3, 3], blue)]
        assert list(got) == ["door", "door"], deg
    T = door.T_world_part(math.radians(60.0))  # outside its range (it would swing inwards)
    beyond = on_door[1:] @ T[:3, :3].T + T[:3, 3]
    assert names[label_points(geoms, beyond, blue[:1])][0] != "door"
