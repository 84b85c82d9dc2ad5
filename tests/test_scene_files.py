"""Scene files: the shipped scenes load and are physically sound; bad files fail in one line."""

from __future__ import annotations

import itertools
import math

import mujoco
import numpy as np
import pytest

from mars_skills.errors import SceneFileError, UnknownNameError
from mars_skills.sim.scene_loader import builtin_scenes, load_scene
from mars_skills.sim.scene_spec import ObjectSpec
from mars_skills.sim.tasks.tabletop import BASKET_WALL_M
from mars_skills.sim.world import World

MINIMAL = """
name = "mini"
cameras = [{ name = "front", pos = [1.0, -1.0, 1.0], target = [0.0, 0.0, 0.0] }]

[robot]
default = "ur10"
base = { pos = [0.0, -0.6, 0.0] }

[[objects]]
name = "desk"
geoms = [{ shape = "box", size = [0.4, 0.3, 0.02], pos = [0.0, 0.0, 0.4] }]

[[objects]]
name = "drawer"
parent = "desk"
geoms = [{ shape = "box", size = [0.2, 0.2, 0.05] }]
joint = { type = "slide", axis = [0.0, -1.0, 0.0], range = [0.0, 0.2] }

[[objects]]
name = "cube"
free = true
geoms = [{ shape = "box", size = [0.02, 0.02, 0.02] }]

[[indicators]]
name = "lamp"
object = "desk"
driver = "drawer"
mode = "level"
threshold = 0.1
on_rgba = [1.0, 1.0, 0.0, 1.0]
off_rgba = [1.0, 1.0, 1.0, 1.0]
"""


def _edit(old: str, new: str) -> str:
    assert old in MINIMAL, old
    return MINIMAL.replace(old, new, 1)


# (label, text, field the message must name, words it must contain)
BAD_FILES = [
    (
        "unknown field",
        _edit("range = [0.0, 0.2]", "range = [0.0, 0.2], rnage = 1"),
        "objects[drawer].joint.rnage",
        "unknown field",
    ),
    (
        "range with one value",
        _edit("range = [0.0, 0.2]", "range = [0.2]"),
        "objects[drawer].joint.range[1]",
        "",
    ),
    (
        "range in the wrong order",
        _edit("range = [0.0, 0.2]", "range = [0.2, 0.0]"),
        "objects[drawer].joint",
        "low < high",
    ),
    (
        "wrong size count",
        _edit("size = [0.02, 0.02, 0.02]", "size = [0.02, 0.02]"),
        "objects[cube].geoms[0]",
        "needs 3 size values",
    ),
    (
        "parent listed after child",
        _edit('name = "drawer"\nparent = "desk"', 'name = "drawer"\nparent = "cube"'),
        "",
        "parent 'cube' must be an object listed before it",
    ),
    (
        "bad indicator driver",
        _edit('driver = "drawer"', 'driver = "cube"'),
        "",
        "driver 'cube' is not a jointed object; jointed objects: drawer",
    ),
    ("invalid TOML", _edit('name = "mini"', 'name = "mini'), "", "invalid TOML"),
    (
        "missing required field",
        _edit(
            'name = "cube"\nfree = true\ngeoms = [{ shape = "box", size = [0.02, 0.02, 0.02] }]',
            'name = "cube"\nfree = true',
        ),
        "objects[cube].geoms",
        "required field is missing",
    ),
    (
        "duplicate names",
        _edit('name = "cube"', 'name = "desk"'),
        "",
        "object names must be unique, repeated: desk",
    ),
]


@pytest.mark.parametrize("name", ["calvin", "tabletop"])
def test_shipped_scene_loads_with_few_geoms_and_labels(name):
    scene = load_scene(name)
    assert scene.name == name
    assert sum(len(o.geoms) for o in scene.objects) <= 80
    assert all(o.label for o in scene.objects)
    assert len(scene.cameras) >= 2
    assert all((c.width, c.height) == (320, 240) for c in scene.cameras)
    assert "rebel" in scene.robot.per_robot


def test_builtin_scenes_are_exactly_the_shipped_ones():
    assert builtin_scenes() == ["calvin", "tabletop"]


def test_minimal_scene_text_is_valid(tmp_path):
    path = tmp_path / "mini.toml"
    path.write_text(MINIMAL, encoding="utf-8")
    assert load_scene(path).name == "mini"


@pytest.mark.parametrize(
    ("label", "text", "field", "words"), BAD_FILES, ids=[b[0] for b in BAD_FILES]
)
def test_bad_scene_file_fails_in_one_line_naming_file_and_field(
    tmp_path, label, text, field, words
):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SceneFileError) as err:
        load_scene(path)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: ")
    assert err.value.field == field
    if field:
        assert msg.startswith(f"{path}: {field}: ")
    assert words in msg


def test_unknown_scene_name_lists_the_shipped_scenes():
    with pytest.raises(
        UnknownNameError, match=r"unknown scene 'kitchen'; valid: .*calvin, tabletop"
    ):
        load_scene("kitchen")


def test_basket_wall_matches_the_oracle_constant():
    basket = load_scene("tabletop").object("basket")
    walls = basket.geoms[1:]
    thickness = {round(2 * min(g.size[0], g.size[1]), 6) for g in walls}
    assert thickness == {BASKET_WALL_M}
    floor = basket.geoms[0]
    inner = (2 * floor.size[0] - 2 * BASKET_WALL_M, 2 * floor.size[1] - 2 * BASKET_WALL_M)
    assert inner == pytest.approx((0.25, 0.20))


# --------------------------------------------------------------------------- physical checks


def _min_distance(w: World, moving: str, others: list[str]) -> float:
    m, d = w.model, w.data
    return min(
        mujoco.mj_geomDistance(m, d, int(g), int(h), 0.05, None)
        for g in w._obj_geoms[moving]
        for o in others
        for h in w._obj_geoms[o]
    )


def test_calvin_moving_parts_clear_the_desk_over_their_whole_travel(make_world):
    """A child of the static desk does collide with it in MuJoCo: keep millimetres of gap."""
    w: World = make_world("calvin", "ur10")
    w.reset(0)
    static = [
        o.name for o in w.scene.objects if not o.free and w.scene.jointed_ancestor(o.name) is None
    ]
    for name in w.articulation_names():
        lo, hi = w.model.jnt_range[w._joint[name]]
        for value in np.linspace(lo, hi, 12):
            w.set_articulation(name, float(value))
            assert _min_distance(w, name, static) > 0.001, f"{name} at {value:.3f}"
        w.set_articulation(name, float(lo))


@pytest.mark.parametrize("scene", ["calvin", "tabletop"])
def test_randomized_objects_never_touch_each_other_or_the_robot(make_world, scene):
    """After a reset (objects settled onto their supports) no two free objects touch, nothing
    touches the robot, and every free object rests on exactly its support."""
    w: World = make_world(scene, "ur10")
    free = {o.name for o in w.scene.objects if o.free}
    for seed in range(40):
        w.reset(seed)
        for pair in w.contacts():
            assert "robot" not in pair, f"seed {seed}: {set(pair)}"
            assert len(pair & free) < 2, f"seed {seed}: {set(pair)}"
        for name in free:
            assert len(w.snapshot().touching(name)) == 1, f"seed {seed}: {name}"


def test_calvin_blocks_stand_on_their_slots(make_world):
    w: World = make_world("calvin", "ur10")
    w.reset(0)
    w.step(200)
    snap = w.snapshot()
    assert snap.touching("red_block") == {"desk"}
    assert snap.touching("blue_block") == {"desk"}
    assert snap.touching("pink_block") == {"shelf"}
    assert snap.bodies_touching("pink_block") == {"desk"}


@pytest.mark.parametrize(("robot", "reach_m"), [("ur10", 1.0), ("rebel", 0.5)])
def test_tabletop_objects_are_within_reach(make_world, robot, reach_m):
    """Horizontal distance base -> object centre; the ReBeL's tool-down reach is ~0.53 m."""
    w: World = make_world("tabletop", robot)
    base = np.array(w.scene.robot.placement(robot).pos)
    for seed in range(20):
        w.reset(seed)
        snap = w.snapshot()
        for name in ("cube", "cup", "concave_box", "basket", "pad"):
            o = snap.objects[name]
            centre = (o.aabb_min_m + o.aabb_max_m) / 2
            assert np.linalg.norm(centre[:2] - base[:2]) < reach_m, (seed, name)


def test_robot_bases_stand_on_the_pedestal():
    for scene in (load_scene("calvin"), load_scene("tabletop")):
        (geom,) = scene.object("pedestal").geoms
        lo = np.subtract(geom.pos, geom.size)
        hi = np.add(geom.pos, geom.size)
        for robot in ("ur10", "ur10e", "rebel"):
            place = scene.robot.placement(robot)
            assert lo[0] < place.pos[0] < hi[0] and lo[1] < place.pos[1] < hi[1]
            assert math.isclose(place.pos[2], hi[2]), (scene.name, robot)
            assert place.yaw_deg == 90.0


def test_calvin_pedestal_leaves_room_for_the_open_drawer(make_world):
    w: World = make_world("calvin", "ur10")
    w.reset(0)
    w.set_articulation("drawer", 0.22)
    assert _min_distance(w, "drawer", ["pedestal"]) > 0.005


def _worst_case_xy_bounds(obj: ObjectSpec) -> tuple[np.ndarray, np.ndarray]:
    """World xy bounds that hold the object at every randomized shift and yaw."""
    assert obj.randomize is not None
    corners = []
    for g in obj.geoms:
        hx, hy = (g.size[0], g.size[1]) if g.shape == "box" else (g.size[0], g.size[0])
        c, s = math.cos(math.radians(g.euler_deg[2])), math.sin(math.radians(g.euler_deg[2]))
        for sx, sy in itertools.product((-hx, hx), (-hy, hy)):
            corners.append((g.pos[0] + c * sx - s * sy, g.pos[1] + s * sx + c * sy))
    pts = np.array(corners)
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for dyaw in np.linspace(*obj.randomize.dyaw_deg, 31):
        a = math.radians(obj.euler_deg[2] + dyaw)
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        xy = pts @ R.T
        lo, hi = np.minimum(lo, xy.min(axis=0)), np.maximum(hi, xy.max(axis=0))
    shift_lo = np.array([obj.randomize.dx[0], obj.randomize.dy[0]])
    shift_hi = np.array([obj.randomize.dx[1], obj.randomize.dy[1]])
    return np.add(obj.pos[:2], lo + shift_lo), np.add(obj.pos[:2], hi + shift_hi)


def test_no_two_free_objects_can_overlap_whatever_the_seed():
    """Worst-case footprints of the randomized objects are disjoint (a proof, not a sample)."""
    for scene in (load_scene("calvin"), load_scene("tabletop")):
        free = [o for o in scene.objects if o.free and o.randomize]
        for a, b in itertools.combinations(free, 2):
            (alo, ahi), (blo, bhi) = _worst_case_xy_bounds(a), _worst_case_xy_bounds(b)
            apart = np.any((ahi < blo) | (bhi < alo))
            assert apart, (scene.name, a.name, b.name)
