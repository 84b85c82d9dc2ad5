"""Tasks of the `tabletop` scene (the MARS paper's cup / basket / box table), as oracles.

Object names are those of `scenes/tabletop.toml`. An object's "centre" is the centre of its
collision bounds (body origins sit at the bottom of the cup and the concave box).
"""

from __future__ import annotations

import numpy as np

from mars_skills.sim.snapshot import ROBOT, ObjectState, WorldSnapshot
from mars_skills.sim.tasks.task import Oracle, Task

SCENE = "tabletop"
TABLE = "table"
BASKET = "basket"
PAD = "pad"
BASKET_WALL_M = 0.01
"""Wall thickness of the basket in tabletop.toml: its inner footprint is its bounds minus this."""
AT_REST_LINVEL_M_S = 0.05
AT_REST_ANGVEL_RAD_S = 0.5
LIFT_DZ_M = 0.05
PUSH_DX_M = 0.1


def _centre(o: ObjectState) -> np.ndarray:
    return (o.aabb_min_m + o.aabb_max_m) / 2.0


def _at_rest(o: ObjectState) -> bool:
    return bool(
        np.linalg.norm(o.linvel_m_s) < AT_REST_LINVEL_M_S
        and np.linalg.norm(o.angvel_rad_s) < AT_REST_ANGVEL_RAD_S
    )


def _inside_basket(now: WorldSnapshot, name: str) -> bool:
    """Centre within the basket's inner xy footprint and bottom below its rim."""
    basket, o = now.objects[BASKET], now.objects[name]
    lo = basket.aabb_min_m[:2] + BASKET_WALL_M
    hi = basket.aabb_max_m[:2] - BASKET_WALL_M
    c = _centre(o)[:2]
    return bool(np.all(lo < c) and np.all(c < hi) and o.aabb_min_m[2] < basket.aabb_max_m[2])


def resting_in_basket(now: WorldSnapshot) -> set[str]:
    """Objects inside the basket that touch it or touch another object that does (a pile)."""
    inside = {n for n in now.objects if n != BASKET and _inside_basket(now, n)}
    held = {n for n in inside if BASKET in now.touching(n)}
    grew = True
    while grew:
        more = {n for n in inside - held if now.touching(n) & held}
        held |= more
        grew = bool(more)
    return held


def in_basket(name: str) -> Oracle:
    """`name` lies in the basket: centre within the inner footprint, bottom below the rim,
    supported by the basket (or by another object in it), not touching the robot, and at rest
    (speed < 0.05 m/s, angular speed < 0.5 rad/s)."""

    def oracle(start: WorldSnapshot, now: WorldSnapshot) -> bool:
        o = now.objects[name]
        return name in resting_in_basket(now) and ROBOT not in now.touching(name) and _at_rest(o)

    return oracle


def on_pad(name: str) -> Oracle:
    """`name` lies on the target pad: centre over the pad's xy bounds, touching the pad, not
    touching the robot, at rest."""

    def oracle(start: WorldSnapshot, now: WorldSnapshot) -> bool:
        pad, o = now.objects[PAD], now.objects[name]
        c = _centre(o)[:2]
        over = bool(np.all(pad.aabb_min_m[:2] < c) and np.all(c < pad.aabb_max_m[:2]))
        touching = now.touching(name)
        return over and PAD in touching and ROBOT not in touching and _at_rest(o)

    return oracle


def lifted(name: str) -> Oracle:
    """`name` raised more than 0.05 m, touching only the robot now, on the table at start."""

    def oracle(start: WorldSnapshot, now: WorldSnapshot) -> bool:
        rise = float(now.objects[name].pos_m[2] - start.objects[name].pos_m[2])
        return (
            rise > LIFT_DZ_M
            and now.bodies_touching(name) == {ROBOT}
            and (TABLE in start.touching(name))
        )

    return oracle


def pushed(name: str, dx_m: float) -> Oracle:
    """`name` moved more than |dx| along world x in the sign of dx (+x = the robot's right),
    touching the table at start and at now (slid, not carried)."""

    def oracle(start: WorldSnapshot, now: WorldSnapshot) -> bool:
        if TABLE not in start.touching(name) or TABLE not in now.touching(name):
            return False
        delta = float(now.objects[name].pos_m[0] - start.objects[name].pos_m[0])
        return delta > dx_m if dx_m > 0 else delta < dx_m

    return oracle


def _task(name: str, family: str, description: str, oracle: Oracle) -> Task:
    return Task(name, SCENE, description, oracle, (family,))


TABLETOP_TASKS: tuple[Task, ...] = (
    _task("cup_in_basket", "basket", "Put the cup into the basket.", in_basket("cup")),
    _task(
        "concave_box_in_basket",
        "basket",
        "Put the concave open box into the basket.",
        in_basket("concave_box"),
    ),
    _task("cube_in_basket", "basket", "Put the cube into the basket.", in_basket("cube")),
    _task(
        "pick_place_cube",
        "pick_place",
        "Pick up the cube and place it on the green target pad.",
        on_pad("cube"),
    ),
    _task("lift_cup", "lift", "Lift the cup off the table.", lifted("cup")),
    _task("lift_cube", "lift", "Lift the cube off the table.", lifted("cube")),
    _task("push_cube_left", "push", "Push the cube to the left.", pushed("cube", -PUSH_DX_M)),
    _task("push_cube_right", "push", "Push the cube to the right.", pushed("cube", PUSH_DX_M)),
)
