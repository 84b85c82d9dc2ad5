"""Sensor noise (`mars_skills.sim.noise`) in the real simulator: depth σ(z) on a flat floor,
holes at depth edges, colour noise, reproducibility per seed, `none` exact, camera
miscalibration with nominal poses reported, and fixtures moved within their bounds while the
task oracles still judge the true state."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mars_skills.errors import SceneFileError, UnknownNameError
from mars_skills.observation import CameraFrame
from mars_skills.sim.noise import (
    NOISE_PRESETS,
    NONE,
    REALSENSE,
    SensorNoise,
    depth_edges,
    noise_preset,
    resolve_noise,
)
from mars_skills.sim.render import Cameras
from mars_skills.sim.scene_loader import load_scene, parse_scene
from mars_skills.sim.tasks import get_task
from mars_skills.sim.world import World

# A floor seen straight down from 0.5 m and 1.5 m (every floor pixel has exactly that depth), and
# a 10 cm box on the floor seen from 1 m; the arm stands far out of view.
PLANE_SCENE = """
name = "noise-plane"
cameras = [
  { name = "near", pos = [0.0, 0.0, 0.5], target = [0.0, 0.0, 0.0], up = [0.0, 1.0, 0.0] },
  { name = "far", pos = [0.0, 0.0, 1.5], target = [0.0, 0.0, 0.0], up = [0.0, 1.0, 0.0] },
  { name = "edge", pos = [2.0, 0.0, 1.0], target = [2.0, 0.0, 0.0], up = [0.0, 1.0, 0.0] },
]

[robot]
default = "ur10"
base = { pos = [-4.0, 0.0, 0.0] }

[[objects]]
name = "box"
pos = [2.0, 0.0, 0.0]
geoms = [{ shape = "box", size = [0.1, 0.1, 0.05], pos = [0.0, 0.0, 0.05] }]
"""
# image noise only: no miscalibration, fixtures where the file says
IMAGE_ONLY = replace(
    REALSENSE,
    name="image-only",
    calibration_sigma_m=0.0,
    calibration_sigma_deg=0.0,
    fixture_shift_m=0.0,
    fixture_yaw_deg=0.0,
)
OPENCV_FROM_MJ = np.diag([1.0, -1.0, -1.0])


def frames(world: World, cams: Cameras, seed: int) -> dict[str, CameraFrame]:
    world.reset(seed)
    return {n: cams.render(n) for n in cams.names}


@pytest.fixture(scope="module")
def plane() -> tuple[Cameras, Cameras]:
    """(exact, image-noise) cameras of two worlds of the plane scene, reset to seed 0."""
    spec = parse_scene(PLANE_SCENE, "noise-plane.toml")
    exact, noisy = World(spec), World(spec, noise=IMAGE_ONLY)
    exact.reset(0)
    noisy.reset(0)
    with Cameras(exact) as a, Cameras(noisy) as b:
        yield a, b


@pytest.fixture(scope="module")
def tabletop() -> Cameras:
    world = World("tabletop", noise="realsense")
    with Cameras(world) as cams:
        yield cams


@pytest.fixture(scope="module")
def calvin() -> World:
    return World("calvin", robot="ur10e", noise="realsense")


# --------------------------------------------------------------------------- presets


def test_presets_and_unknown_names():
    assert set(NOISE_PRESETS) == {"none", "realsense"}
    assert noise_preset("none").is_exact
    assert not noise_preset("realsense").is_exact
    with pytest.raises(UnknownNameError, match="valid: none, realsense"):
        noise_preset("kinect")
    with pytest.raises(UnknownNameError, match="sensor noise field"):
        REALSENSE.with_overrides({"depth_sigma": 1.0})


def test_realsense_depth_sigma_figures():
    assert float(REALSENSE.depth_sigma_at(0.5)) == pytest.approx(0.001)
    assert float(REALSENSE.depth_sigma_at(1.5)) == pytest.approx(0.005)


def test_scene_sensors_table_is_the_default_and_a_caller_choice_replaces_it():
    assert World("tabletop").noise is NONE
    toml = PLANE_SCENE + '\n[sensors]\nnoise = "realsense"\nfixture_shift_m = 0.01\n'
    spec = parse_scene(toml, "s.toml")
    assert World(spec).noise.name == "realsense"
    assert World(spec).noise.fixture_shift_m == 0.01
    assert World(spec, noise="realsense").noise.fixture_shift_m == 0.01  # overrides refine it
    assert World(spec, noise="none").noise is NONE  # none is always exact
    assert resolve_noise(IMAGE_ONLY, "realsense", {"rgb_sigma": 9.0}) is IMAGE_ONLY
    with pytest.raises(SceneFileError, match=r"sensors\.noise: .*valid: none, realsense"):
        parse_scene(PLANE_SCENE + '\n[sensors]\nnoise = "kinect"\n', "s.toml")
    with pytest.raises(SceneFileError, match=r"sensors\.dropout_prob"):
        parse_scene(PLANE_SCENE + "\n[sensors]\ndropout_prob = 2.0\n", "s.toml")


def test_a_bad_spec_names_the_field():
    with pytest.raises(Exception, match="rgb_sigma must be ≥ 0"):
        SensorNoise(name="x", rgb_sigma=-1.0)


# --------------------------------------------------------------------------- images


@pytest.mark.parametrize("camera, z_m", [("near", 0.5), ("far", 1.5)])
def test_depth_noise_on_a_plane_has_the_model_sigma(plane, camera, z_m):
    exact, noisy = plane
    clean = exact.render(camera, ("depth",)).depth_m
    depth = noisy.render(camera, ("depth",)).depth_m
    assert np.allclose(clean, z_m, atol=1e-4)  # the floor, straight down
    ok = np.isfinite(depth)
    sigma = float(np.std(depth[ok] - clean[ok]))
    assert sigma == pytest.approx(float(IMAGE_ONLY.depth_sigma_at(z_m)), rel=0.05)
    assert abs(float(np.mean(depth[ok] - clean[ok]))) < 0.1 * sigma  # unbiased
    # a flat interior has no edges: only the random dropouts
    assert not depth_edges(clean, IMAGE_ONLY.edge_jump_per_m, IMAGE_ONLY.edge_min_step_m).any()
    assert 0.0005 < float(np.mean(~ok)) < 0.005


def test_holes_appear_at_depth_edges_on_the_far_side(plane):
    exact, noisy = plane
    clean = exact.render("edge", ("depth",)).depth_m
    depth = noisy.render("edge", ("depth",)).depth_m
    edges = depth_edges(clean, IMAGE_ONLY.edge_jump_per_m, IMAGE_ONLY.edge_min_step_m)
    assert 200 < edges.sum() < 2000  # the box's outline, one pixel wide
    assert np.allclose(clean[edges], 1.0, atol=1e-3)  # on the floor beside the box top (0.9 m)
    holes = np.isnan(depth)
    assert float(holes[edges].mean()) == pytest.approx(IMAGE_ONLY.edge_hole_prob, abs=0.1)
    assert float(holes[~edges].mean()) < 0.005  # elsewhere only the dropouts


def test_colour_noise_has_its_sigma(plane):
    exact, noisy = plane
    clean = exact.render("edge", ("rgb",)).rgb.astype(float)
    rgb = noisy.render("edge", ("rgb",)).rgb
    assert rgb.dtype == np.uint8
    unclipped = (clean > 20) & (clean < 235)  # the lit floor is white: clipping hides noise
    assert unclipped.sum() > 10_000
    diff = rgb.astype(float)[unclipped] - clean[unclipped]
    assert float(np.std(diff)) == pytest.approx(IMAGE_ONLY.rgb_sigma, rel=0.1)
    assert abs(float(np.mean(diff))) < 0.1


def test_same_seed_same_frames_other_seed_other_frames(tabletop):
    world = tabletop.world
    a, b, c = frames(world, tabletop, 3), frames(world, tabletop, 3), frames(world, tabletop, 4)
    for name in tabletop.names:
        assert np.array_equal(a[name].depth_m, b[name].depth_m, equal_nan=True)
        assert np.array_equal(a[name].rgb, b[name].rgb)
        assert np.array_equal(a[name].T_world_camera, b[name].T_world_camera)
        assert not np.array_equal(a[name].depth_m, c[name].depth_m, equal_nan=True)
        assert not np.array_equal(a[name].rgb, c[name].rgb)
    world.step(1)  # the next exposure has noise of its own
    later = tabletop.render("front", ("depth",)).depth_m
    assert not np.array_equal(later, c["front"].depth_m, equal_nan=True)


def test_none_is_bit_identical_to_no_noise():
    plain, none = World("tabletop"), World("tabletop", noise="none")
    zeros = World("tabletop", noise=SensorNoise(name="zeros"))
    worlds = (plain, none, zeros)
    with Cameras(plain) as c0, Cameras(none) as c1, Cameras(zeros) as c2:
        ref = frames(plain, c0, 5)
        for w, cams in ((none, c1), (zeros, c2)):
            got = frames(w, cams, 5)
            for name, f in ref.items():
                assert np.array_equal(f.rgb, got[name].rgb)
                assert np.array_equal(f.depth_m, got[name].depth_m, equal_nan=True)
                assert np.array_equal(f.segmentation, got[name].segmentation)
                assert np.array_equal(f.T_world_camera, got[name].T_world_camera)
            assert np.array_equal(plain.data.qpos, w.data.qpos)
    for w in worlds:
        assert w.fixture_shift is None
        assert np.array_equal(w.model.cam_pos, plain.model.cam_pos)
        assert np.array_equal(w.model.body_pos, plain.model.body_pos)


# --------------------------------------------------------------------------- poses


def test_calibration_error_is_bounded_and_frames_report_the_nominal_pose(tabletop):
    world, m, d = tabletop.world, tabletop.world.model, tabletop.world.data
    scene = world.scene
    offsets = []
    for seed in range(4):
        fr = frames(world, tabletop, seed)
        for cam in scene.cameras:
            T = fr[cam.name].T_world_camera
            forward = np.subtract(cam.target, cam.pos) / np.linalg.norm(
                np.subtract(cam.target, cam.pos)
            )
            assert np.allclose(T[:3, 3], cam.pos, atol=1e-9)  # the file's pose
            assert np.allclose(T[:3, 2], forward, atol=1e-9)
        for name, f in fr.items():
            cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "robot/wrist_camera")
            if name != "wrist":
                cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, name)
            dp = float(np.linalg.norm(d.cam_xpos[cid] - f.T_world_camera[:3, 3]))
            R_true = d.cam_xmat[cid].reshape(3, 3) @ OPENCV_FROM_MJ
            angle = np.degrees(
                np.linalg.norm(
                    Rotation.from_matrix(f.T_world_camera[:3, :3].T @ R_true).as_rotvec()
                )
            )
            assert 0.0 < dp <= REALSENSE.calibration_max_m + 1e-9
            assert 0.0 < angle <= REALSENSE.calibration_max_deg + 1e-6
            offsets.append(dp)
    assert len(set(offsets)) == len(offsets)  # per camera and per seed


def test_fixtures_move_within_bounds_and_differently_per_seed(calvin):
    world = calvin
    fixtures = [o for o in world.scene.objects if o.parent is None and not o.free]
    shifts = set()
    for seed in range(4):
        world.reset(seed)
        shift = world.fixture_shift
        assert shift is not None
        assert abs(shift.dx_m) <= 0.02 and abs(shift.dy_m) <= 0.02
        assert abs(shift.dyaw_deg) <= 1.0
        shifts.add((shift.dx_m, shift.dy_m, shift.dyaw_deg))
        for o in fixtures:
            pos, quat = world.object_pose(o.name)
            moved = float(np.linalg.norm(pos - np.array(o.pos)))
            assert moved <= shift.bound_m(np.array(o.pos), world.noise) + 1e-9
            assert moved <= math.hypot(0.02, 0.02) + 1.0 * math.pi / 180 + 1e-9  # within 1 m
            turned = (
                Rotation.from_quat(quat[[1, 2, 3, 0]])
                * Rotation.from_euler("xyz", o.euler_deg, degrees=True).inv()
            )
            assert np.degrees(turned.magnitude()) == pytest.approx(abs(shift.dyaw_deg), abs=1e-6)
        # perception's map reads the file: it keeps the nominal poses
        assert world.scene.object("desk").pos == load_scene("calvin").object("desk").pos
        # the free objects came along and rest on their supports (pink block: on the shelf)
        snap = world.snapshot()
        for o in world.scene.objects:
            if o.free:
                st = snap.objects[o.name]
                assert float(np.linalg.norm(st.linvel_m_s)) < 0.02, o.name
                assert abs(float(st.pos_m[2]) - o.pos[2]) < 0.005, o.name
    assert len(shifts) == 4


def test_oracles_judge_the_true_state(calvin, tabletop):
    calvin.reset(2)
    task = get_task("calvin", "open_drawer")
    start = calvin.snapshot()
    assert not task.success(start, start)
    calvin.set_articulation("drawer", calvin.articulation_range("drawer")[1])
    assert task.success(start, calvin.snapshot())
    world = tabletop.world  # the cup set into the basket where it truly stands
    world.reset(2)
    start = world.snapshot()
    basket, _ = world.object_pose("basket")
    world.set_object_pose(
        "cup", np.array([basket[0] - 0.02, basket[1] + 0.04, 0.4105]), np.array([1.0, 0, 0, 0])
    )
    world.step(300)
    assert get_task("tabletop", "cup_in_basket").success(start, world.snapshot())


def test_session_and_benchmark_record_the_preset():
    from mars_skills.backends.sim import SimSession
    from mars_skills.bench.graph_accuracy import run_scene

    with SimSession("tabletop", "ur10", noise="realsense") as session:
        assert session.noise is REALSENSE
        session.reset(0)
        obs = session.observe()
        assert all(np.isnan(f.depth_m).any() for f in obs.frames.values())
    with SimSession("tabletop", "ur10") as session:
        assert session.noise is NONE
    result = run_scene("tabletop", seeds=1, noise="realsense")
    assert result["noise"] == "realsense"
