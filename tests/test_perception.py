"""The perception pipeline on rendered scenes: accuracy, invariance, bad input, tracking."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from mars_skills.observation import BACKGROUND, CameraFrame, Observation
from mars_skills.scene import Perception, Relation, SceneGraph, diff
from mars_skills.scene.geometric import GeometricSegmenter
from mars_skills.scene.metrics import score, summarize
from mars_skills.scene.perception import PerceptionConfig
from mars_skills.scene.truth import truth_of_world
from mars_skills.sim.render import Cameras
from mars_skills.sim.scene_spec import ObjectSpec
from mars_skills.sim.world import World

STATIC = ("front", "side", "top")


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


def perceive(world: World, obs: Observation, **kw: object) -> tuple[Perception, SceneGraph]:
    per = Perception(world.scene, world.robot, world.T_world_base, **kw)  # type: ignore[arg-type]
    return per, per.update(obs)


def R(s: str, p: str, o: str | None = None) -> Relation:
    return Relation.model_validate({"subject": s, "predicate": p, "object": o})


def test_sim_graph_matches_the_truth_on_a_fresh_calvin_scene(calvin) -> None:
    world, cams = calvin
    world.reset(3)
    world.set_articulation("drawer", 0.2)
    world.set_indicator("led", True)
    obs = cams.observe(cameras=STATIC)
    per, g = perceive(world, obs)
    t = truth_of_world(world, per.map)
    s = summarize([score(g, t, ["red_block", "blue_block", "pink_block"])])
    assert s["node_precision"] == 1.0 and s["relation_precision"] == 1.0
    assert s["articulation_accuracy"] == 1.0
    assert s["free_object_centroid_error_median_m"] < 0.01
    assert g.holds(R("drawer", "is_open")) and g.holds(R("led", "is_on"))
    assert g.holds(R("red_block", "on_top_of", "desk"))
    assert g.node("drawer").articulation.value == pytest.approx(0.2, abs=0.003)
    assert {"segment", "lift", "boxes", "relations", "grasps"} <= set(per.timings_ms)
    red = g.node("red_block")
    assert red.grasps and red.grasps[0].score > 0 and 0 < red.visible_fraction <= 1
    assert g.node("led").grasps == ()  # a lamp gets no grasp candidates
    assert SceneGraph.from_json(g.to_json()) == g


def test_without_colour_images_lights_are_unknown_not_off(calvin) -> None:
    world, cams = calvin
    world.reset(3)
    world.set_indicator("led", True)
    world.set_indicator("lightbulb", False)
    full = cams.observe(cameras=STATIC)
    depth_only = cams.observe(cameras=STATIC, modes=("depth", "segmentation"))
    one_colour = dataclasses.replace(
        depth_only, frames={**depth_only.frames, "front": full.frames["front"]}
    )
    _, g_full = perceive(world, full)
    _, g_none = perceive(world, depth_only)
    _, g_one = perceive(world, one_colour)
    assert g_full.holds(R("led", "is_on")) and g_full.holds(R("lightbulb", "is_off"))
    assert g_none.node("led").light is None and g_none.node("lightbulb").light is None
    assert not {r.predicate for r in g_none.relations} & {"is_on", "is_off"}
    # everything else is perceived as with colour
    no_lights = {r for r in g_full.relations if r.predicate not in ("is_on", "is_off")}
    assert set(g_none.relations) == no_lights
    assert g_one.holds(R("led", "is_on")) and g_one.holds(R("lightbulb", "is_off"))


def test_held_object_is_gripped_and_no_longer_on_the_table(tabletop) -> None:
    world, cams = tabletop
    world.reset(0)
    p_tcp, R_tcp = world.tcp_pose()
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R_tcp).as_quat()
    world.set_object_pose("cube", p_tcp + R_tcp[:, 2] * 0.0255, np.array([w, x, y, z]))
    world.set_vacuum(True)
    world.step(200)
    assert world.gripper_state().holding
    _, g = perceive(world, cams.observe(cameras=STATIC))
    assert g.holds(R("robot", "gripping", "cube"))
    assert not g.holds(R("cube", "on_top_of", "table"))
    assert g.robot is not None and g.robot.holding


def reordered(world: World, obs: Observation) -> tuple[World, Observation]:
    """The same scene with its objects listed in another order (parents still first) and
    the observation's segmentation ids renumbered to match."""
    objs = list(world.scene.objects)
    roots = [o for o in objs if o.parent is None][::-1]
    order = []

    def visit(node: ObjectSpec) -> None:  # parents before children, at any depth
        order.append(node)
        for child in [o for o in objs if o.parent == node.name][::-1]:
            visit(child)

    for r in roots:
        visit(r)
    spec = world.scene.model_copy(update={"objects": tuple(order)})
    new_id = {o.name: i for i, o in enumerate(order)}
    new_id["robot"] = len(order)
    old_to_new = {i: new_id[n] for i, n in obs.labels.items()}
    lut = np.full(max(old_to_new) + 2, BACKGROUND, np.int32)
    for old, new in old_to_new.items():
        lut[old] = new
    frames = {
        k: dataclasses.replace(
            f, segmentation=np.where(f.segmentation >= 0, lut[f.segmentation], BACKGROUND)
        )
        for k, f in obs.frames.items()
    }
    labels = {new_id[n]: n for n in obs.labels.values()}
    fake = type("W", (), {"scene": spec, "robot": world.robot, "T_world_base": world.T_world_base})
    return fake, dataclasses.replace(obs, frames=frames, labels=labels)  # type: ignore[return-value]


def test_graph_is_unchanged_when_objects_are_listed_in_another_order(calvin) -> None:
    world, cams = calvin
    world.reset(5)
    obs = cams.observe(cameras=("front", "side"))
    _, g1 = perceive(world, obs)
    other, obs2 = reordered(world, obs)
    assert [o.name for o in other.scene.objects] != list(world.object_names)
    _, g2 = perceive(other, obs2)
    assert g1.to_json() == g2.to_json()


def blank(obs: Observation, change: Callable[[CameraFrame], CameraFrame]) -> Observation:
    return dataclasses.replace(obs, frames={k: change(f) for k, f in obs.frames.items()})


@pytest.mark.parametrize("segmenter", ["sim", "geometric"])
def test_bad_frames_give_an_empty_graph_with_a_reason(tabletop, segmenter: str) -> None:
    world, cams = tabletop
    world.reset(0)
    obs = cams.observe(cameras=("front",))
    seg = GeometricSegmenter(world.robot, world.T_world_base) if segmenter == "geometric" else None
    per = Perception(world.scene, world.robot, world.T_world_base, seg)
    cases = {
        "no frames": dataclasses.replace(obs, frames={}),
        "all NaN": blank(
            obs, lambda f: dataclasses.replace(f, depth_m=np.full_like(f.depth_m, np.nan))
        ),
        "empty arrays": blank(
            obs,
            lambda f: dataclasses.replace(
                f,
                depth_m=np.zeros((0, 0), np.float32),
                rgb=np.zeros((0, 0, 3), np.uint8),
                segmentation=None,
            ),
        ),
        "all background": blank(
            obs,
            lambda f: dataclasses.replace(
                f,
                segmentation=np.full_like(f.segmentation, BACKGROUND),
                depth_m=np.where(f.segmentation >= 0, np.nan, f.depth_m).astype(np.float32),
            ),
        ),
    }
    for name, bad in cases.items():
        g = per.update(bad)
        assert g.nodes == () and g.relations == (), name
        assert g.reason, name
    assert per.update(obs).nodes  # and the pipeline still works afterwards


def test_sim_segmenter_without_ids_says_what_to_use(tabletop) -> None:
    world, cams = tabletop
    world.reset(0)
    obs = blank(
        cams.observe(cameras=("front",)), lambda f: dataclasses.replace(f, segmentation=None)
    )
    _, g = perceive(world, obs)
    assert g.nodes == () and "geometric" in g.reason


def test_geometric_segmentation_finds_the_tabletop_objects(tabletop) -> None:
    world, cams = tabletop
    world.reset(1)
    obs = cams.observe(cameras=STATIC)
    per, g = perceive(world, obs, segmenter=GeometricSegmenter(world.robot, world.T_world_base))
    s = summarize([score(g, truth_of_world(world, per.map))])
    assert s["node_recall"] >= 0.85 and s["relation_f1"] >= 0.7
    labels = " ".join(n.label for n in g.nodes)
    assert "red" in labels and "green" in labels and "blue" in labels
    assert g.segmenter == "geometric"


def hide(obs: Observation, world: World, name: str) -> Observation:
    """The observation with one object's pixels gone (as if occluded: no depth there)."""
    oid = world.object_names.index(name)
    return blank(
        obs,
        lambda f: dataclasses.replace(
            f,
            depth_m=np.where(f.segmentation == oid, np.nan, f.depth_m).astype(np.float32),
            segmentation=np.where(f.segmentation == oid, BACKGROUND, f.segmentation),
        ),
    )


def test_tracking_keeps_ids_while_objects_move_or_hide(tabletop) -> None:
    world, cams = tabletop
    world.reset(2)
    per = Perception(
        world.scene,
        world.robot,
        world.T_world_base,
        GeometricSegmenter(world.robot, world.T_world_base),
        PerceptionConfig(max_hidden_s=1.0),
    )
    first = per.update(cams.observe(cameras=STATIC))
    cube_pos, cube_q = world.object_pose("cube")
    cube_id = min(first.nodes, key=lambda n: np.linalg.norm(np.subtract(n.centroid_m, cube_pos))).id
    ids = set(first.ids)
    for step in range(1, 4):  # slide the cube 3 cm per frame
        world.set_object_pose("cube", cube_pos + np.array([0.03 * step, 0.0, 0.0]), cube_q)
        world.data.time = 0.1 * step
        g = per.update(cams.observe(cameras=STATIC))
        assert set(g.ids) == ids
        assert np.linalg.norm(np.subtract(g.node(cube_id).centroid_m, cube_pos)) > 0.025 * step
    moved = diff(first, g)
    assert [m.id for m in moved.moved] == [cube_id] and not moved.added and not moved.removed
    world.data.time = 0.5
    hidden = per.update(hide(cams.observe(cameras=STATIC), world, "cube"))
    assert cube_id in hidden.ids and hidden.node(cube_id).visible_fraction == 0.0
    world.data.time = 0.7
    back = per.update(cams.observe(cameras=STATIC))
    assert set(back.ids) == ids and back.node(cube_id).visible_fraction > 0
    world.data.time = 2.0
    gone = per.update(hide(cams.observe(cameras=STATIC), world, "cube"))
    world.data.time = 3.5
    gone = per.update(hide(cams.observe(cameras=STATIC), world, "cube"))
    assert cube_id not in gone.ids  # hidden longer than max_hidden_s
