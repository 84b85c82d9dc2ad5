"""The scene graph document: object nodes, relations, the robot's state; diff and prompt text.

A `SceneGraph` is what perception (or, for scoring only, the simulator's truth) says about the
scene at one instant. It is a versioned, frozen pydantic document: `to_json` / `from_json`
round-trip exactly, `to_prompt_text` is the compact form for LLM prompts, and `diff(before,
after)` is the monitor's main evidence of what a skill changed. World frame, metres, radians.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from mars_skills.observation import Proprioception
from mars_skills.scene.relation import BINARY_PREDICATES, Relation, StatePredicate

SCHEMA_VERSION: Literal[1] = 1
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
GraspName = Literal["top", "front", "left", "right", "rim"]
NodeSource = Literal["observed", "model", "map", "truth"]
ArticulationKind = Literal[
    "pull_out", "side_slide", "push_toggle", "level_toggle", "slide", "hinge"
]
"""The mechanism of a jointed part, known from its declaration (never from its name):
"push_toggle" drives a toggle indicator (a push button); "level_toggle" drives a level
indicator, on at the joint's high end (a switch); "pull_out" slides horizontally, mostly
toward/away from the robot, open past half its travel (a drawer); "side_slide" slides
horizontally, mostly across the robot's view (a sliding door); "slide" / "hinge" any other."""
MOVED_M = 0.01  # `diff` reports a node as moved when its centroid moved farther than this


class _Doc(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class GraspCandidate(_Doc):
    """One way to take an object, for the current embodiment.

    `position_m`: TCP position at contact; `quat_wxyz`: TCP orientation, tool z along
    `approach` (the direction the tool moves in, unit), finger closing axis = tool y;
    `width_m`: object size across the fingers (or the suction face's smaller side);
    `clearance_m`: free distance around the approach path (capped at 0.2 m); `reachable`:
    grasp and 10 cm pre-grasp within the arm's reach; `score` 0 … 1 (0 = infeasible, see
    `reason`). Candidates are listed best first.
    """

    name: GraspName
    position_m: Vec3
    quat_wxyz: Quat
    approach: Vec3
    width_m: float
    clearance_m: float
    reachable: bool
    score: float
    reason: str = ""

    @property
    def T_world_grasp(self) -> np.ndarray:
        """(4, 4) TCP pose at the grasp."""
        from scipy.spatial.transform import Rotation

        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(self.quat_wxyz, scalar_first=True).as_matrix()
        T[:3, 3] = self.position_m
        return T


class ArticulationState(_Doc):
    """Displacement of a jointed part from its closed pose, estimated from its observed
    points (m for slides, rad for hinges); `labels` the state predicates that hold;
    `residual_m` the median point-to-model distance at the estimate."""

    kind: ArticulationKind
    value: float
    range: tuple[float, float]
    labels: tuple[StatePredicate, ...] = ()
    residual_m: float = 0.0
    point_count: int = 0
    # from the part's declaration (the scene file's map), so agents need no names:
    axis_world: Vec3 = (0.0, 0.0, 0.0)  # unit joint axis: slide motion / hinge rotation
    left_sign: float = 0.0  # +1: increasing the joint moves it to the robot's left; -1 right
    handle: str | None = None  # node id of its handle (a part without a joint of its own)
    drives: str | None = None  # node id of the indicator (light) it drives, if any


class LightState(_Doc):
    """A light's state from the colour of its pixels: `rgb` the observed median colour
    (0 … 1), `confidence` 0 … 1 (how much closer to one declared colour than the other)."""

    on: bool
    rgb: Vec3
    confidence: float


class ObjectNode(_Doc):
    """One object. `centroid_m`: centre of its box; `extents_m`: box side lengths along the
    box's x, y and world z; `yaw_rad`: the box's turn about world z, in [-π/4, π/4).
    `source`: "observed" (box fitted to points), "model" (known shape posed on the points),
    "map" (a fixture from the scene file), "truth". `visible_fraction`: share of the box's
    silhouette covered by the object's pixels in the best camera (0 while hidden, when the
    node is the tracker's memory from `last_seen_s`)."""

    id: str
    label: str
    caption: str
    centroid_m: Vec3
    extents_m: Vec3
    yaw_rad: float
    point_count: int
    visible_fraction: float
    last_seen_s: float
    source: NodeSource
    aliases: tuple[str, ...] = ()  # other names the scene file gives it ("mug", "cabinet")
    part_of: str | None = None  # the jointed part it moves with (a handle's drawer)
    articulation: ArticulationState | None = None
    light: LightState | None = None
    grasps: tuple[GraspCandidate, ...] = ()

    @property
    def R_world_box(self) -> np.ndarray:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def grasp(self, name: GraspName) -> GraspCandidate | None:
        return next((g for g in self.grasps if g.name == name), None)


class RobotSummary(_Doc):
    """The arm as the graph sees it: TCP position, gripper kind and state (proprioception),
    and where its base stands: `base_m` and the unit vectors of its forward (base x) and left
    (base y) directions in the world, so "left" and "right" mean the robot's view."""

    name: str
    gripper: str
    tcp_m: Vec3
    holding: bool
    vacuum_on: bool = False
    opening_m: float = 0.0
    base_m: Vec3 | None = None
    forward: Vec3 | None = None
    left: Vec3 | None = None

    @classmethod
    def of(
        cls, name: str, proprio: Proprioception, T_world_base: np.ndarray | None = None
    ) -> RobotSummary:
        g, p = proprio.gripper, proprio.T_world_tcp[:3, 3]
        base: dict[str, Vec3] = {}
        if T_world_base is not None:
            T = np.asarray(T_world_base, dtype=float)
            base = {"base_m": _vec(T[:3, 3]), "forward": _vec(T[:3, 0]), "left": _vec(T[:3, 1])}
        return cls(
            name=name,
            gripper=g.kind,
            tcp_m=(float(p[0]), float(p[1]), float(p[2])),
            holding=g.holding,
            vacuum_on=g.vacuum_on,
            opening_m=float(g.opening_m),
            **base,
        )


def _vec(v: np.ndarray) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


class UnseenObject(_Doc):
    """An object the scene file declares that perception does not see now and has not seen
    (inside a closed cabinet, out of view): agents can say so instead of acting on another."""

    id: str
    label: str
    caption: str
    aliases: tuple[str, ...] = ()


class SceneGraph(_Doc):
    """Nodes (sorted by id) and relations (sorted) at `time_s`. An empty graph carries a
    `reason` (no frames, no depth, nothing segmented)."""

    schema_version: Literal[1] = SCHEMA_VERSION
    kind: Literal["scene_graph"] = "scene_graph"
    time_s: float
    source: Literal["perception", "truth"] = "perception"
    segmenter: str = ""
    nodes: tuple[ObjectNode, ...] = ()
    relations: tuple[Relation, ...] = ()
    robot: RobotSummary | None = None
    reason: str = ""
    unseen: tuple[UnseenObject, ...] = ()  # declared free objects not in `nodes`

    def node(self, node_id: str) -> ObjectNode | None:
        return next((n for n in self.nodes if n.id == node_id), None)

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(n.id for n in self.nodes)

    def holds(self, relation: Relation) -> bool:
        """Whether the graph states `relation` (next_to in either order)."""
        if relation in self.relations:
            return True
        if relation.predicate == "next_to" and relation.object:
            mirror = Relation(subject=relation.object, predicate="next_to", object=relation.subject)
            return mirror in self.relations
        return False

    def relations_of(self, node_id: str) -> tuple[Relation, ...]:
        return tuple(r for r in self.relations if node_id in (r.subject, r.object))

    def to_json(self, indent: int | None = None) -> str:
        return self.model_dump_json(indent=indent)

    @classmethod
    def from_json(cls, text: str | bytes) -> SceneGraph:
        return cls.model_validate_json(text)

    def to_prompt_text(self, max_grasps: int = 2) -> str:
        """Compact text for prompts: one line per object, relations, robot (cm, degrees)."""
        lines = [f"scene graph at t={self.time_s:.2f}s ({self.source}, {len(self.nodes)} objects)"]
        if self.reason:
            lines.append(f"note: {self.reason}")
        for n in self.nodes:
            c = ", ".join(f"{v:.2f}" for v in n.centroid_m)
            size = "x".join(f"{100 * v:.0f}" for v in n.extents_m)
            parts = [f"- {n.id}: {n.caption}; at ({c}) m; {size} cm"]
            if n.aliases:
                parts.append("also called " + ", ".join(n.aliases))
            if n.part_of is not None:
                parts.append(f"part of {n.part_of}")
            if n.visible_fraction == 0.0:
                parts.append(f"hidden since {n.last_seen_s:.1f}s")
            if n.articulation is not None:
                a = n.articulation
                unit = "m" if a.kind != "hinge" else "rad"
                lo, hi = a.range
                joint = f"{a.kind} joint {a.value:.3f} {unit} (range {lo:g} to {hi:g})"
                if a.handle:
                    joint += f", handle {a.handle}"
                if a.drives:
                    joint += f", lights {a.drives}"
                parts.append(joint)
            good = [g for g in n.grasps if g.score > 0][:max_grasps]
            if good:
                parts.append("grasps " + ", ".join(f"{g.name} {g.score:.2f}" for g in good))
            lines.append("; ".join(parts))
        if self.unseen:
            lines.append(
                "declared but not seen: " + ", ".join(f"{u.id} ({u.caption})" for u in self.unseen)
            )
        if self.relations:
            lines.append("relations: " + "; ".join(str(r) for r in self.relations))
        if self.robot is not None:
            r = self.robot
            grip = "holding" if r.holding else "empty"
            lines.append(
                f"robot {r.name}: {r.gripper} gripper {grip}, tcp at "
                + "("
                + ", ".join(f"{v:.2f}" for v in r.tcp_m)
                + ") m"
            )
        return "\n".join(lines)


class MovedNode(_Doc):
    id: str
    distance_m: float
    before_m: Vec3
    after_m: Vec3


class GraphDiff(_Doc):
    """What changed between two graphs: nodes added/removed (by id), nodes whose centroid
    moved more than the threshold (largest first), relations gained and lost."""

    added: tuple[str, ...] = ()
    removed: tuple[str, ...] = ()
    moved: tuple[MovedNode, ...] = ()
    relations_gained: tuple[Relation, ...] = ()
    relations_lost: tuple[Relation, ...] = ()

    @property
    def empty(self) -> bool:
        return not (
            self.added or self.removed or self.moved or self.relations_gained or self.relations_lost
        )

    def to_text(self) -> str:
        if self.empty:
            return "no change"
        out = []
        if self.added:
            out.append("added: " + ", ".join(self.added))
        if self.removed:
            out.append("removed: " + ", ".join(self.removed))
        if self.moved:
            out.append(
                "moved: " + ", ".join(f"{m.id} {100 * m.distance_m:.1f} cm" for m in self.moved)
            )
        if self.relations_gained:
            out.append("now: " + "; ".join(str(r) for r in self.relations_gained))
        if self.relations_lost:
            out.append("no longer: " + "; ".join(str(r) for r in self.relations_lost))
        return "\n".join(out)


def _canonical_next_to(relations: tuple[Relation, ...]) -> set[Relation]:
    out = set()
    for r in relations:
        if r.predicate == "next_to" and r.object and r.object < r.subject:
            r = Relation(subject=r.object, predicate="next_to", object=r.subject)
        out.add(r)
    return out


def diff(before: SceneGraph, after: SceneGraph, moved_m: float = MOVED_M) -> GraphDiff:
    """Changes from `before` to `after` (ids matched by name; next_to compared unordered)."""
    b, a = {n.id: n for n in before.nodes}, {n.id: n for n in after.nodes}
    moved = []
    for nid in sorted(b.keys() & a.keys()):
        p0, p1 = np.array(b[nid].centroid_m), np.array(a[nid].centroid_m)
        d = float(np.linalg.norm(p1 - p0))
        if d > moved_m:
            moved.append(
                MovedNode(
                    id=nid, distance_m=d, before_m=b[nid].centroid_m, after_m=a[nid].centroid_m
                )
            )
    moved.sort(key=lambda m: -m.distance_m)
    rb, ra = _canonical_next_to(before.relations), _canonical_next_to(after.relations)
    return GraphDiff(
        added=tuple(sorted(a.keys() - b.keys())),
        removed=tuple(sorted(b.keys() - a.keys())),
        moved=tuple(moved),
        relations_gained=tuple(sorted(ra - rb, key=_relation_key)),
        relations_lost=tuple(sorted(rb - ra, key=_relation_key)),
    )


def _relation_key(r: Relation) -> tuple[int, str, str, str]:
    return (0 if r.predicate in BINARY_PREDICATES else 1, r.subject, r.predicate, r.object or "")


def sort_relations(relations: set[Relation] | list[Relation]) -> tuple[Relation, ...]:
    """Relations in the graph's canonical order: binary first, then by subject and predicate."""
    return tuple(sorted(set(relations), key=_relation_key))
