"""Exact-input memos (`scene/memo.py`) and the batched geometry perception uses: a remembered
value must be exactly what a fresh computation gives, and any change of input recomputes."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pytest

from mars_skills.bench import graph as bench
from mars_skills.robots import get_robot
from mars_skills.scene import Perception
from mars_skills.scene import relations as rel
from mars_skills.scene.boxes import YawBox
from mars_skills.scene.grasps import Embodiment, grasp_candidates, relevant_obstacles
from mars_skills.scene.memo import LastValues, RecentValues, input_key
from mars_skills.scene.perception import PerceptionConfig
from mars_skills.scene.relations import NodeShape, _candidates, infer_relations
from mars_skills.scene.segmenters import make_segmenter
from mars_skills.scene.visibility import silhouette_px, silhouettes_px
from mars_skills.sim.render import Cameras
from mars_skills.sim.world import World

CAMERAS = ("front", "side")


def test_memo_returns_the_remembered_value_only_for_identical_inputs() -> None:
    memo: LastValues[float] = LastValues()
    calls: list[float] = []

    def f(x: np.ndarray) -> float:
        calls.append(float(x.sum()))
        return float(x.sum())

    a = np.arange(6.0)
    assert memo.get("a", (a,), f, a) == 15.0
    assert memo.get("a", (a.copy(),), f, a) == 15.0 and len(calls) == 1  # same numbers
    b = a.copy()
    b[3] = np.nextafter(b[3], 10.0)  # one ulp off: a different input
    memo.get("a", (b,), f, b)
    assert len(calls) == 2
    memo.get("b", (b,), f, b)  # slots are separate
    assert len(calls) == 3
    memo.keep({"b"})
    memo.get("a", (b,), f, b)
    assert len(calls) == 4
    memo.clear()
    memo.get("b", (b,), f, b)
    assert len(calls) == 5 and (memo.hits, memo.misses) == (1, 5)


def test_input_key_tells_shapes_dtypes_and_scalars_apart() -> None:
    a = np.arange(6.0)
    assert input_key((a,)) != input_key((a.reshape(2, 3),))
    assert input_key((a,)) != input_key((a.astype(np.float32),))
    assert input_key((a, 0.1)) != input_key((a, 0.1 + 1e-17 + 2e-17))
    assert input_key((a, True)) != input_key((a, False))
    assert input_key((a[::2],)) == input_key((np.array([0.0, 2.0, 4.0]),))


def test_recent_values_compute_only_what_the_last_two_updates_lack() -> None:
    memo: RecentValues[int] = RecentValues()
    asked: list[list[bytes]] = []

    def compute(keys: list[bytes]) -> Callable[[list[int]], list[int]]:
        def f(rows: list[int]) -> list[int]:
            asked.append([keys[i] for i in rows])
            return [len(keys[i]) for i in rows]

        return f

    keys = [b"a", b"bb", b"a"]
    assert memo.get_many(keys, compute(keys)) == [1, 2, 1]
    assert asked == [[b"a", b"bb"]]  # a repeated key is computed once
    memo.advance()
    keys = [b"bb", b"ccc"]
    assert memo.get_many(keys, compute(keys)) == [2, 3]
    assert asked[-1] == [b"ccc"]  # remembered from the last update
    memo.advance()
    memo.advance()  # two updates without "bb": forgotten
    assert memo.get_many([b"bb"], compute([b"bb"])) == [2] and asked[-1] == [b"bb"]
    memo.clear()
    assert memo.get_many([b"bb"], compute([b"bb"])) == [2] and len(asked) == 4


@pytest.fixture(scope="module")
def calvin(make_world: Callable[..., World]) -> Iterator[tuple[World, Cameras]]:
    world = make_world("calvin", "ur10e")
    cams = Cameras(world)
    yield world, cams
    cams.close()


@pytest.mark.parametrize("segmenter", ["sim", "geometric"])
def test_a_warm_pipeline_gives_the_graph_of_a_fresh_one(calvin, segmenter: str) -> None:
    """Memoized fits and grasps never go stale: after the drawer, the slider and a block
    move, the warm pipeline's graph equals a fresh pipeline's on the same frame."""
    world, cams = calvin
    world.reset(1)

    def fresh(memo: bool = True) -> Perception:
        seg = make_segmenter(
            segmenter, robot=world.robot, T_world_base=world.T_world_base, scene=world.scene
        )
        config = PerceptionConfig(memo=memo)
        return Perception(world.scene, world.robot, world.T_world_base, seg, config)

    warm, cold = fresh(), fresh(memo=False)
    first = warm.update(cams.observe(cameras=CAMERAS))
    again = warm.update(cams.observe(cameras=CAMERAS))
    assert warm._fits.hits > 0 and warm._grasps.hits > 0  # the same frame: remembered
    assert warm._boxes.hits > 0
    assert again.nodes == first.nodes
    cold.update(cams.observe(cameras=CAMERAS))
    assert cold.update(cams.observe(cameras=CAMERAS)) == again  # memos change nothing
    assert cold._fits.hits == cold._grasps.hits == cold._boxes.hits == 0
    world.set_articulation("drawer", 0.15)
    world.set_articulation("slider", 0.2)
    p, q = world.object_pose("red_block")
    world.set_object_pose("red_block", p + np.array([0.03, -0.02, 0.0]), q)
    world.step(5)
    obs = cams.observe(cameras=CAMERAS)
    moved = warm.update(obs)
    want = fresh().update(obs)
    drawer = {n.id: n for n in moved.nodes}["drawer"]
    assert drawer.articulation is not None and abs(drawer.articulation.value - 0.15) < 0.01
    assert moved.nodes == want.nodes
    assert moved.relations == want.relations


def _boxes(rng: np.random.Generator, n: int) -> list[YawBox]:
    return [
        YawBox(
            rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.0]),
            rng.uniform(0.01, 0.8, 3),
            float(rng.uniform(-np.pi / 4, np.pi / 4)),
        )
        for _ in range(n)
    ]


def test_batched_silhouettes_equal_the_per_box_ones(calvin) -> None:
    """In the image, past its edges and behind the camera: the same pixels, to the bit."""
    world, cams = calvin
    world.reset(0)
    obs = cams.observe(cameras=CAMERAS)
    rng = np.random.default_rng(0)
    boxes = _boxes(rng, 200)
    for frame in obs.frames.values():
        batched = silhouettes_px(boxes, frame)
        single = [silhouette_px(b, frame) for b in boxes]
        assert batched.tolist() == single
        assert (batched == 0).any() and (batched > 0).any()


def test_relation_prefilters_never_drop_a_relation() -> None:
    """The pairwise first tests only skip pairs that cannot relate: the relations equal those
    found testing every pair in full."""
    rng = np.random.default_rng(3)
    for _ in range(30):
        boxes = _boxes(rng, 12)
        for b in boxes[:6]:  # stack half of them on the others
            b.center_m[2] = boxes[6].top_m + b.extents_m[2] / 2
        shapes = [
            NodeShape(f"n{i}", b, b.aabb()[None], True, bool(rng.integers(2)) or i < 6)
            for i, b in enumerate(boxes)
        ]
        inside, support, near = _candidates(shapes)
        assert inside.shape == support.shape == near.shape == (12, 12)
        everything = _all_pairs(shapes)
        assert infer_relations(shapes, None) == everything


def _all_pairs(shapes: list[NodeShape]) -> set:
    """`infer_relations` without the prefilters (every pair tested in full)."""
    out = set()
    for a in shapes:
        if not a.subject:
            continue
        tops = {}
        for b in shapes:
            if b.id == a.id:
                continue
            if rel.is_inside(a, b):
                out.add(rel.Relation(subject=a.id, predicate="inside", object=b.id))
                continue
            top = rel._support_top(a, b)
            if top is not None:
                tops[b.id] = top
        if tops:
            best = max(tops.values())
            out.update(
                rel.Relation(subject=a.id, predicate="on_top_of", object=k)
                for k, t in tops.items()
                if t >= best - rel.STACK_TOL_M
            )
    subjects = [s for s in shapes if s.subject]
    for i, a in enumerate(subjects):
        for b in subjects[i + 1 :]:
            if rel._next_to(a, b):
                out.add(rel.Relation(subject=a.id, predicate="next_to", object=b.id))
                out.add(rel.Relation(subject=b.id, predicate="next_to", object=a.id))
    return out


def test_bench_graph_times_fresh_frames_too() -> None:
    result = bench.run(repeats=1, scenes=["tabletop"], segmenters=["sim"], pin=False)
    (row,) = result["results"]
    fresh = row["fresh_frames"]
    assert fresh["total_ms_median"] > 0 and set(fresh["stages_ms_median"]) == set(
        row["stages_ms_median"]
    )


def test_dropping_far_obstacles_changes_no_grasp() -> None:

    rng = np.random.default_rng(5)
    emb = Embodiment.of(get_robot("ur10"), np.eye(4))
    bounded = 0  # candidates whose clearance an obstacle limits
    for _ in range(40):
        (box,) = _boxes(rng, 1)
        box = YawBox(box.center_m, np.minimum(box.extents_m, 0.3), box.yaw_rad)
        lo = rng.uniform(-1.5, 1.5, (60, 3))
        obstacles = np.stack([lo, lo + rng.uniform(0.01, 0.3, (60, 3))], axis=1)
        near = relevant_obstacles(box, obstacles)
        assert len(near) < len(obstacles)
        grasps = grasp_candidates(box, obstacles, emb)
        assert grasp_candidates(box, near, emb) == grasps
        bounded += sum(g.clearance_m < 0.2 for g in grasps)
    assert bounded > 20


def test_remembered_pair_tests_give_the_same_relations() -> None:
    """With a pair memo, relations equal those without, over updates where some nodes move
    (their pairs are tested afresh) and others stay (their pairs are remembered)."""
    rng = np.random.default_rng(11)
    memo: RecentValues[tuple[bool, float | None] | bool] = RecentValues()
    boxes = _boxes(rng, 10)
    for b in boxes[:5]:
        b.center_m[2] = boxes[5].top_m + b.extents_m[2] / 2
    for step in range(6):
        if step:
            i = int(rng.integers(10))
            b = boxes[i]
            boxes[i] = YawBox(b.center_m + rng.normal(0, 0.05, 3), b.extents_m, b.yaw_rad)
        shapes = [NodeShape(f"n{i}", b, b.aabb()[None], True, True) for i, b in enumerate(boxes)]
        memo.advance()
        assert infer_relations(shapes, None, memo) == infer_relations(shapes, None)
