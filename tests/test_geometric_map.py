"""The geometric segmenter with the scene map on rendered frames stripped of renderer ids:
names from matching, articulation from points, identity through occlusion and regrasp."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping

import numpy as np
import pytest

from mars_skills.bench.graph_accuracy import hold_object
from mars_skills.observation import Observation
from mars_skills.scene import Perception
from mars_skills.scene.geometric import GeometricSegmenter
from mars_skills.scene.metrics import score, summarize
from mars_skills.scene.perception import PerceptionConfig
from mars_skills.scene.truth import truth_of_world
from mars_skills.sim.render import Cameras
from mars_skills.sim.world import World

STATIC = ("front", "side", "top")


class NoIds(Mapping[int, str]):
    """`Observation.labels` that fails the test when the geometric path reads it."""

    def __getitem__(self, key: int) -> str:
        raise AssertionError("the geometric path read Observation.labels")

    def __iter__(self) -> Iterator[int]:
        raise AssertionError("the geometric path read Observation.labels")

    def __len__(self) -> int:
        raise AssertionError("the geometric path read Observation.labels")


def id_free(obs: Observation, hide: int | None = None) -> Observation:
    """`obs` without segmentation buffers or labels; object id `hide`'s pixels lose depth."""

    def strip(f):  # type: ignore[no-untyped-def]
        depth = f.depth_m
        if hide is not None:
            depth = np.where(f.segmentation == hide, np.nan, depth).astype(np.float32)
        return dataclasses.replace(f, depth_m=depth, segmentation=None)

    frames = {k: strip(f) for k, f in obs.frames.items()}
    return dataclasses.replace(obs, frames=frames, labels=NoIds())


@pytest.fixture(scope="module")
def calvin(make_world: Callable[..., World]) -> Iterator[tuple[World, Cameras]]:
    world = make_world("calvin", "ur10e")
    cams = Cameras(world)
    yield world, cams
    cams.close()


@pytest.fixture(scope="module")
def tabletop(make_world: Callable[..., World]) -> Iterator[tuple[World, Cameras]]:
    world = make_world("tabletop", "ur10")
    cams = Cameras(world)
    yield world, cams
    cams.close()


def geometric(world: World, **kw: object) -> Perception:
    seg = GeometricSegmenter(world.robot, world.T_world_base, scene=world.scene)
    return Perception(world.scene, world.robot, world.T_world_base, seg, **kw)  # type: ignore[arg-type]


def test_calvin_without_ids_names_objects_and_reads_joint_states(calvin) -> None:
    world, cams = calvin
    world.reset(3)
    world.set_articulation("drawer", 0.18)
    world.set_articulation("slider", 0.25)
    world.set_indicator("led", True)
    obs = cams.observe(cameras=STATIC)
    per = geometric(world)
    g = per.update(id_free(obs))
    assert g.segmenter == "geometric"
    assert {"red_block", "blue_block", "desk", "drawer", "slider", "button"} <= set(g.ids)
    assert g.node("drawer").articulation is not None
    assert abs(g.node("drawer").articulation.value - 0.18) < 0.01  # type: ignore[union-attr]
    s = summarize([score(g, truth_of_world(world, per.map), ["red_block", "blue_block"])])
    assert s["articulation_accuracy"] == 1.0 and s["relation_precision"] == 1.0
    assert s["free_object_centroid_error_median_m"] < 0.01  # type: ignore[operator]


def test_an_occluded_object_stays_hidden_under_its_name_and_comes_back(calvin) -> None:
    world, cams = calvin
    world.reset(5)
    per = geometric(world, config=PerceptionConfig(max_hidden_s=1.0))
    first = per.update(id_free(cams.observe(cameras=STATIC)))
    assert "red_block" in first.ids
    world.data.time = 0.3
    red = world.object_names.index("red_block")
    hidden = per.update(id_free(cams.observe(cameras=STATIC), hide=red))
    assert hidden.node("red_block").visible_fraction == 0.0
    world.data.time = 0.6
    back = per.update(id_free(cams.observe(cameras=STATIC)))
    assert back.node("red_block").visible_fraction > 0
    assert set(back.ids) == set(first.ids)


def test_a_held_object_keeps_its_name_while_carried_and_after_release(tabletop) -> None:
    world, cams = tabletop
    world.reset(0)
    per = geometric(world)
    assert "cube" in per.update(id_free(cams.observe(cameras=STATIC))).ids
    assert hold_object(world, "cube")
    world.data.time = 1.0
    g = per.update(id_free(cams.observe(cameras=STATIC)))
    p_cube, _ = world.object_pose("cube")
    assert np.linalg.norm(np.subtract(g.node("cube").centroid_m, p_cube)) < 0.02
    world.set_vacuum(False)
    world.step(400)
    for t in (2.0, 3.0):  # released, then grasped again
        world.data.time = t
        g = per.update(id_free(cams.observe(cameras=STATIC)))
        p_cube, _ = world.object_pose("cube")
        assert np.linalg.norm(np.subtract(g.node("cube").centroid_m, p_cube)) < 0.02
        assert not [n for n in g.nodes if n.id not in world.object_names]
        assert hold_object(world, "cube")


def test_every_declared_object_is_found_and_an_undeclared_one_is_anonymous(tabletop) -> None:
    world, cams = tabletop
    world.reset(1)
    obs = cams.observe(cameras=STATIC)
    per = geometric(world)
    g = per.update(id_free(obs))
    assert {"cube", "cup", "concave_box", "table", "basket", "pad"} <= set(g.ids)
    assert not g.unseen and all(n.id in world.object_names for n in g.nodes)
    cup = world.object_names.index("cup")  # paint the cup purple: no declared object is

    def paint(f):  # type: ignore[no-untyped-def]
        rgb = np.where((f.segmentation == cup)[..., None], [130, 40, 200], f.rgb)
        return dataclasses.replace(f, rgb=rgb.astype(np.uint8))

    per.reset()
    frames = {k: paint(f) for k, f in obs.frames.items()}
    g = per.update(id_free(dataclasses.replace(obs, frames=frames)))
    assert "cup" not in g.ids and [u.id for u in g.unseen] == ["cup"]
    other = [n for n in g.nodes if n.id not in world.object_names]
    assert len(other) == 1 and other[0].label.startswith("purple")


def test_under_realsense_noise_the_moved_fixture_map_is_found() -> None:
    world = World("calvin", robot="ur10e", noise="realsense")
    cams = Cameras(world)
    try:
        world.reset(5)
        world.set_articulation("drawer", 0.2)
        obs = cams.observe(cameras=STATIC)
        per = geometric(world)
        g = per.update(id_free(obs))
    finally:
        cams.close()
    shift = world.fixture_shift
    assert shift is not None
    seg = per.segmenter
    assert isinstance(seg, GeometricSegmenter) and seg.matcher is not None
    offset = seg.matcher.offset
    assert offset is not None and offset.status == "ok" and offset.noise_m > 0
    for probe in ([0.4, 0.15, 0.5], [-0.4, -0.15, 0.5]):
        T = offset.T_world()
        got = T[:3, :3] @ np.array(probe) + T[:3, 3]
        assert np.linalg.norm(got - shift.apply(np.array(probe))) < 0.008
    assert {"red_block", "blue_block", "desk", "drawer"} <= set(g.ids)
    drawer = g.node("drawer").articulation
    assert drawer is not None and "is_open" in drawer.labels
