"""Cameras: RGB-D + segmentation that agree with the scene's geometry, and determinism."""

from __future__ import annotations

import numpy as np
import pytest

from mars_skills.errors import UnknownNameError
from mars_skills.observation import BACKGROUND
from mars_skills.sim.render import Cameras, intrinsics
from mars_skills.sim.world import World


@pytest.fixture(scope="module")
def tabletop(make_world):
    w: World = make_world("tabletop", "ur10")
    cams = Cameras(w)
    yield w, cams
    cams.close()


def test_every_camera_renders_rgb_depth_and_segmentation(tabletop):
    w, cams = tabletop
    w.reset(0)
    assert len([n for n in cams.names if n != "wrist"]) >= 2 and "wrist" in cams.names
    obs = cams.observe()
    for name, f in obs.frames.items():
        h, wd = f.rgb.shape[:2]
        assert f.rgb.dtype == np.uint8 and f.rgb.shape == (h, wd, 3)
        assert f.depth_m.shape == (h, wd) and f.depth_m.dtype == np.float32
        assert f.segmentation is not None and f.segmentation.shape == (h, wd)
        assert f.rgb.std() > 5, f"{name} image is blank"
        finite = f.depth_m[np.isfinite(f.depth_m)]
        assert finite.size and finite.min() > 0.01 and finite.max() < 20
        ids = set(np.unique(f.segmentation)) - {BACKGROUND}
        assert ids <= set(obs.labels), "every segmentation id has a label"
    static = [f for n, f in obs.frames.items() if n != "wrist"]
    seen = {obs.labels[i] for f in static for i in np.unique(f.segmentation) if i != BACKGROUND}
    assert {"cup", "basket", "cube", "table"} <= seen


def test_depth_and_pose_lift_pixels_onto_the_object(tabletop):
    """Back-projecting the cube's pixels with K, depth and T_world_camera lands on the cube."""
    w, cams = tabletop
    w.reset(1)
    cube_id = next(i for i, n in cams.labels.items() if n == "cube")
    lo, hi = (w.snapshot().objects["cube"].aabb_min_m, w.snapshot().objects["cube"].aabb_max_m)
    for name in cams.names:
        if name == "wrist":
            continue
        f = cams.render(name)
        v, u = np.nonzero(f.segmentation == cube_id)
        assert u.size > 20, f"cube not visible from {name}"
        d = f.depth_m[v, u]
        K = f.K
        p_cam = np.stack([(u + 0.5 - K[0, 2]) * d / K[0, 0], (v + 0.5 - K[1, 2]) * d / K[1, 1], d])
        p_world = (f.T_world_camera[:3, :3] @ p_cam).T + f.T_world_camera[:3, 3]
        inside = np.all((p_world > lo - 0.01) & (p_world < hi + 0.01), axis=1)
        assert inside.mean() > 0.95, (
            f"{name}: only {inside.mean():.2f} of pixels lift onto the cube"
        )


def test_same_seed_same_frames(tabletop):
    w, cams = tabletop
    w.reset(5)
    a = cams.observe()
    w.reset(6)
    cams.observe()
    w.reset(5)
    b = cams.observe()
    for n in a.frames:
        assert np.array_equal(a.frames[n].rgb, b.frames[n].rgb)
        assert np.array_equal(a.frames[n].depth_m, b.frames[n].depth_m, equal_nan=True)
        assert np.array_equal(a.frames[n].segmentation, b.frames[n].segmentation)


def test_intrinsics_match_field_of_view():
    K = intrinsics(90.0, 320, 240)
    assert K[1, 1] == pytest.approx(120.0)
    assert K[0, 2] == 160 and K[1, 2] == 120


def test_unknown_camera_lists_valid(tabletop):
    _, cams = tabletop
    with pytest.raises(UnknownNameError, match=r"unknown camera 'top_down'; valid: .*wrist"):
        cams.render("top_down")
