"""Spatial relations from node geometry and the gripper state — one definition for perception
and for the truth graph, so the two can be compared.

Each node is a `NodeShape`: its yaw box and its solid parts (world axis-aligned boxes: one per
geom for a fixture from the map or the truth, or just the box for an object fitted to points).
Only *subjects* (free objects and whole fixtures, not parts such as a drawer of a desk) are
subjects of on_top_of / inside / next_to; any node may be their object.

- `A on_top_of B`: some part of B has its top within `SUPPORT_GAP_M` (2 cm) of A's bottom,
  its footprint overlapping A's by ≥ `SUPPORT_OVERLAP` (20 %) of the smaller footprint, and it
  is the highest such surface under A (within `STACK_TOL_M`, 1 cm, ties give several
  supports). Not stated when A is inside B.
- `A inside B`: A's footprint lies ≥ 80 % within B's, and A's centre lies in B's box grown by
  5 mm (B fitted to points or a free object) or, for a fixture made of parts, above a floor
  part of B with, in each of ±x and ±y, a part of B spanning A's centre height (a wall) — so
  a block in the drawer is inside the drawer, a block on the desk top is not inside the desk.
- `A next_to B` (both subjects, stated both ways): footprints at most `NEXT_TO_M` (5 cm) apart,
  overlapping by less than 10 % of the smaller footprint, vertical ranges overlapping or
  less than `SUPPORT_GAP_M` apart (a flat pad beside a basket).
- `robot gripping A`: the gripper reports holding and A's parts are the closest to the TCP,
  within `GRIP_M` (3 cm).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mars_skills.scene.boxes import (
    YawBox,
    aabb_distance_m,
    clip_convex,
    footprint_gap_m,
    footprint_overlap_m2,
    polygon_area,
)
from mars_skills.scene.graph import RobotSummary
from mars_skills.scene.memo import RecentValues, input_key
from mars_skills.scene.relation import ROBOT_NODE, Relation

SUPPORT_GAP_M = 0.02
SUPPORT_OVERLAP = 0.2
STACK_TOL_M = 0.01
INSIDE_MARGIN_M = 0.005
INSIDE_FOOTPRINT = 0.8
NEXT_TO_M = 0.05
NEXT_TO_MAX_OVERLAP = 0.1
GRIP_M = 0.03


@dataclass(frozen=True)
class NodeShape:
    """Geometry of one node for relations: `box`, `parts` (P, 2, 3) world (min, max) bounds of
    its solid parts, `single` True when `parts` is just the box (use the oriented box),
    `subject` whether it can be the subject of a spatial relation."""

    id: str
    box: YawBox
    parts: np.ndarray
    single: bool
    subject: bool


def _rect(aabb: np.ndarray) -> np.ndarray:
    (x0, y0), (x1, y1) = aabb[0, :2], aabb[1, :2]
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def _xy_overlap(aabb: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """(P,) bool: which parts' (P, 2, 3) footprints overlap the bounds (2, 3) at all."""
    return np.asarray(
        (parts[:, 0, 0] < aabb[1, 0])
        & (parts[:, 1, 0] > aabb[0, 0])
        & (parts[:, 0, 1] < aabb[1, 1])
        & (parts[:, 1, 1] > aabb[0, 1])
    )


def _support_top(a: NodeShape, b: NodeShape) -> float | None:
    """Highest top (m) of B's parts that carry A: within ±`SUPPORT_GAP_M` of A's bottom,
    footprint overlapping A's enough; None if none."""
    bottom = a.box.bottom_m
    tops = b.parts[:, 1, 2]
    cand = np.flatnonzero(
        (np.abs(tops - bottom) <= SUPPORT_GAP_M) & _xy_overlap(a.box.aabb(), b.parts)
    )
    if len(cand) == 0:
        return None
    fa, area_a = a.box.footprint(), a.box.footprint_area_m2
    best = None
    for i in cand:
        if b.single:
            poly, area = b.box.footprint(), b.box.footprint_area_m2
        else:
            poly = _rect(b.parts[i])
            area = polygon_area(poly)
        inter = polygon_area(clip_convex(fa, poly))
        if inter > 0 and inter >= SUPPORT_OVERLAP * min(area_a, area):
            best = float(tops[i]) if best is None else max(best, float(tops[i]))
    return best


def is_inside(a: NodeShape, b: NodeShape) -> bool:
    """Whether A's centre is enclosed by B and A's footprint lies ≥ 80 % within B's (see
    the module docstring)."""
    c = a.box.center_m
    lo, hi = b.box.aabb()
    if np.any(c < lo - INSIDE_MARGIN_M) or np.any(c > hi + INSIDE_MARGIN_M):
        return False
    if not (b.box.contains(c, INSIDE_MARGIN_M) if b.single else _enclosed(c, b.parts)):
        return False
    area_a = a.box.footprint_area_m2
    return area_a > 0 and footprint_overlap_m2(a.box, b.box) >= INSIDE_FOOTPRINT * area_a


def _enclosed(c: np.ndarray, p: np.ndarray) -> bool:
    """A floor part under the point c (3,) and, in each of ±x, ±y, a part spanning its
    height."""
    in_xy = (
        (p[:, 0, 0] <= c[0]) & (c[0] <= p[:, 1, 0]) & (p[:, 0, 1] <= c[1]) & (c[1] <= p[:, 1, 1])
    )
    if not np.any(in_xy & (p[:, 1, 2] <= c[2] + INSIDE_MARGIN_M)):
        return False
    spans = (p[:, 0, 2] <= c[2]) & (c[2] <= p[:, 1, 2])
    on_y = (p[:, 0, 1] <= c[1]) & (c[1] <= p[:, 1, 1])
    on_x = (p[:, 0, 0] <= c[0]) & (c[0] <= p[:, 1, 0])
    walls = (
        spans & on_y & (p[:, 1, 0] >= c[0]),
        spans & on_y & (p[:, 0, 0] <= c[0]),
        spans & on_x & (p[:, 1, 1] >= c[1]),
        spans & on_x & (p[:, 0, 1] <= c[1]),
    )
    return all(bool(np.any(w)) for w in walls)


def _next_to(a: NodeShape, b: NodeShape) -> bool:
    la, ha = a.box.aabb()
    lb, hb = b.box.aabb()
    if max(la[2], lb[2]) - min(ha[2], hb[2]) > SUPPORT_GAP_M:
        return False
    if max(lb[0] - ha[0], la[0] - hb[0], lb[1] - ha[1], la[1] - hb[1]) > NEXT_TO_M:
        return False  # bounds already farther apart than the threshold
    if footprint_gap_m(a.box, b.box) > NEXT_TO_M:
        return False
    small = min(a.box.footprint_area_m2, b.box.footprint_area_m2)
    return footprint_overlap_m2(a.box, b.box) < NEXT_TO_MAX_OVERLAP * small


def distance_to_node_m(p_m: np.ndarray, node: NodeShape) -> float:
    """Distance (m) from a point (3,) to the node's parts (its oriented box when single)."""
    if node.single:
        q = node.box.R_world_box.T @ (np.asarray(p_m) - node.box.center_m)
        return float(np.linalg.norm(np.maximum(np.abs(q) - node.box.extents_m / 2, 0.0)))
    return float(aabb_distance_m(np.asarray(p_m)[None], node.parts).min())


def gripped_node(shapes: Sequence[NodeShape], robot: RobotSummary | None) -> str | None:
    """Id of the node the gripper holds, or None (see `robot gripping A` above)."""
    if robot is None or not robot.holding or not shapes:
        return None
    tcp = np.array(robot.tcp_m)
    d = [distance_to_node_m(tcp, s) for s in shapes]
    i = int(np.argmin(d))
    return shapes[i].id if d[i] <= GRIP_M else None


def _candidates(shapes: Sequence[NodeShape]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, N) bool each, [a, b]: the cheap first tests of `is_inside` (A's centre within B's
    bounds grown by the margin), `_support_top` (some part of B with its top near A's bottom
    and its footprint overlapping A's bounds) and `_next_to` (bounds close enough), for all
    pairs at once; a pair failing one cannot hold that relation, so only the others get the
    full (per-pair) test."""
    aabb = np.array([s.box.aabb() for s in shapes]).reshape(-1, 2, 3)
    lo, hi = aabb[:, 0], aabb[:, 1]
    c = np.array([s.box.center_m for s in shapes]).reshape(-1, 3)
    inside = ~(
        np.any(c[:, None] < lo[None] - INSIDE_MARGIN_M, axis=2)
        | np.any(c[:, None] > hi[None] + INSIDE_MARGIN_M, axis=2)
    )
    parts = np.concatenate([s.parts for s in shapes]).reshape(-1, 2, 3)
    owner = np.concatenate([np.full(len(s.parts), i) for i, s in enumerate(shapes)])
    bottom = np.array([s.box.bottom_m for s in shapes])
    near = (np.abs(parts[None, :, 1, 2] - bottom[:, None]) <= SUPPORT_GAP_M) & (
        (parts[None, :, 0, 0] < hi[:, None, 0])
        & (parts[None, :, 1, 0] > lo[:, None, 0])
        & (parts[None, :, 0, 1] < hi[:, None, 1])
        & (parts[None, :, 1, 1] > lo[:, None, 1])
    )
    support = np.zeros((len(shapes), len(shapes)), dtype=bool)
    a_idx, p_idx = np.nonzero(near)
    support[a_idx, owner[p_idx]] = True
    z_gap = np.maximum(lo[:, None, 2], lo[None, :, 2]) - np.minimum(hi[:, None, 2], hi[None, :, 2])
    xy_gap = np.maximum(
        np.maximum(lo[None, :, 0] - hi[:, None, 0], lo[:, None, 0] - hi[None, :, 0]),
        np.maximum(lo[None, :, 1] - hi[:, None, 1], lo[:, None, 1] - hi[None, :, 1]),
    )
    next_to = (z_gap <= SUPPORT_GAP_M) & (xy_gap <= NEXT_TO_M)
    return inside, support, next_to


def _pair(a: NodeShape, b: NodeShape, maybe_inside: bool, maybe_on: bool) -> _PairResult:
    """(A inside B, the top of B carrying A or None) — inside first, as `infer_relations`
    asks; the prefilters' verdicts say which full tests can hold."""
    if maybe_inside and is_inside(a, b):
        return True, None
    return False, _support_top(a, b) if maybe_on else None


_PairResult = tuple[bool, float | None]


def shape_key(s: NodeShape) -> bytes:
    """The exact geometry of a node (everything a relation depends on but its id)."""
    b = s.box
    return input_key((b.center_m, b.extents_m, b.yaw_rad, s.parts, s.single, s.subject))


def infer_relations(
    shapes: Sequence[NodeShape],
    robot: RobotSummary | None,
    memo: RecentValues[_PairResult | bool] | None = None,
) -> set[Relation]:
    """All binary relations among `shapes` (plus gripping); see the module docstring.
    `memo` remembers each pair's tests by the two nodes' exact geometry (`shape_key`):
    fixtures posed by the map relate the same way every update."""
    out: set[Relation] = set()
    if not shapes:
        return out
    inside, support, near = _candidates(shapes)
    pairs = [
        (i, j)
        for i, a in enumerate(shapes)
        if a.subject
        for j in np.flatnonzero(inside[i] | support[i]).tolist()
        if shapes[j].id != a.id
    ]
    subjects = [i for i, s in enumerate(shapes) if s.subject]
    beside = [(i, j) for k, i in enumerate(subjects) for j in subjects[k + 1 :] if near[i, j]]

    def tests(rows: list[int]) -> list[_PairResult | bool]:
        done: list[_PairResult | bool] = []
        for r in rows:
            if r < len(pairs):
                i, j = pairs[r]
                done.append(_pair(shapes[i], shapes[j], bool(inside[i, j]), bool(support[i, j])))
            else:
                i, j = beside[r - len(pairs)]
                done.append(_next_to(shapes[i], shapes[j]))
        return done

    if memo is None:
        results = tests(list(range(len(pairs) + len(beside))))
    else:
        key = [shape_key(s) for s in shapes]
        keys = [b"in" + key[i] + key[j] for i, j in pairs]
        keys += [b"by" + key[i] + key[j] for i, j in beside]
        results = memo.get_many(keys, tests)
    tops: dict[int, dict[str, float]] = {}
    for (i, j), res in zip(pairs, results[: len(pairs)], strict=True):
        ins, top = res  # type: ignore[misc]
        a, b = shapes[i], shapes[j]
        if ins:
            out.add(Relation(subject=a.id, predicate="inside", object=b.id))
        elif top is not None:
            tops.setdefault(i, {})[b.id] = top
    for i, t in tops.items():
        best = max(t.values())
        out.update(
            Relation(subject=shapes[i].id, predicate="on_top_of", object=bid)
            for bid, top in t.items()
            if top >= best - STACK_TOL_M
        )
    for (i, j), res in zip(beside, results[len(pairs) :], strict=True):
        if res:
            a, b = shapes[i], shapes[j]
            out.add(Relation(subject=a.id, predicate="next_to", object=b.id))
            out.add(Relation(subject=b.id, predicate="next_to", object=a.id))
    held = gripped_node(shapes, robot)
    if held is not None:
        out.add(Relation(subject=ROBOT_NODE, predicate="gripping", object=held))
    return out
