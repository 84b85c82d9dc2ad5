"""The perception pipeline: Observation → SceneGraph, keeping track state between updates.

Stages (`timings_ms` holds the last update's time per stage):
- segment: the `Segmenter` (sim ids by default, or geometric: the scene map located on the
  points and clusters matched to the declared objects, `map_matching.py`);
- lift: masked pixels → fused world points (fixtures without joints or lights are only counted;
  a segmenter that lifted already hands its points over, each standing for
  `pixels_per_point` pixels);
- boxes: a yaw box per object — a free object named by the segmenter gets its known shape from
  the scene file posed on its points ("model"; under depth noise the segmenter measured, over
  1 mm σ, hung from `boxes.robust_top` rather than the highest point), an anonymous cluster a
  box fitted to its points ("observed"), a fixture the map's geometry ("map") — posed where the
  segmenter located the fixture map when it says (`Segmentation.scene_map`);
- articulation: joint values of jointed fixtures from their points, lights from their pixels;
- tracking: stable ids; an object unseen for up to `max_hidden_s` stays, hidden;
- relations: `relations.infer_relations` plus the state predicates;
- grasps: ranked candidates per object for this robot.
A jointed part's fit, a free object's box and an object's grasps are remembered with their
exact inputs, a box's silhouette by the exact box and camera, a pair's spatial tests by the
two nodes' exact geometry (`memo.py`): where an update's inputs are the same numbers as the
last one's, it reuses them — the same graph, without the work (`PerceptionConfig.memo`).
Bad input never raises: no frames, no valid depth or nothing segmented give an empty graph whose
`reason` says so (the tracker is left as it was).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mars_skills.observation import CameraFrame, Observation
from mars_skills.robots import RobotSpec
from mars_skills.scene.articulation import estimate_articulation, estimate_light
from mars_skills.scene.boxes import YawBox, fit_model_box, fit_yaw_box, robust_top
from mars_skills.scene.flat_spots import FlatSpots
from mars_skills.scene.graph import (
    ArticulationState,
    GraspCandidate,
    LightState,
    NodeSource,
    ObjectNode,
    RobotSummary,
    SceneGraph,
    UnseenObject,
    sort_relations,
)
from mars_skills.scene.grasps import Embodiment, grasp_candidates, relevant_obstacles
from mars_skills.scene.lifting import LiftedPoints, group_by_key, inlier_mask, lift_segments
from mars_skills.scene.memo import LastValues, RecentValues, input_key
from mars_skills.scene.relation import Relation
from mars_skills.scene.relations import NodeShape, infer_relations
from mars_skills.scene.scene_map import MapObject, SceneMap, base_pose, caption_words
from mars_skills.scene.segmenters import Segmentation, Segmenter, SegmentInfo, SimSegmenter
from mars_skills.scene.tracking import Detection, Tracker
from mars_skills.scene.visibility import (
    silhouettes_px,
    top_is_open,
    view_direction_xy,
    visible_fractions,
)
from mars_skills.sim.scene_spec import SceneSpec

OBSERVED_TRIM = 3  # boxes fitted to bare points ignore 3 extreme points a side (depth noise)
SUPPORT_SLAB_M = 0.02  # a support surface's part: its top 2 cm
NOISY_DEPTH_M = 0.001  # depth scatter (σ) above which a model's top is found robustly
STAGES = ("segment", "lift", "boxes", "articulation", "tracking", "relations", "grasps", "graph")


@dataclass(frozen=True)
class PerceptionConfig:
    """min_points: fewer (valid) pixels than this and an object counts as not seen;
    max_hidden_s: how long an unseen object stays in the graph; object_models: pose the
    scene file's shape of a named free object on its points instead of fitting a bare box;
    memo: reuse fits, boxes, grasps, silhouettes and pair tests while their inputs stay the
    same to the bit (`memo.py`; the graph is the same either way, only faster on a still scene)."""

    min_points: int = 15
    max_hidden_s: float = 2.0
    object_models: bool = True
    grasps: bool = True
    memo: bool = True


# a free object's fit (`_movable_fit`): shape, source, label, caption, open top, flat spots
_Fit = tuple[NodeShape, NodeSource, str, str, bool, FlatSpots]


@dataclass
class _Seen:
    """One object seen in this update, before it has a track id."""

    name: str | None
    label: str
    caption: str
    shape: NodeShape
    source: NodeSource
    count: int
    per_camera: dict[int, int]
    articulation: ArticulationState | None = None
    light: LightState | None = None
    top_open: bool = False
    support: bool = False
    flat: FlatSpots = field(default_factory=FlatSpots)


class Perception:
    """`Perception(scene, robot)`; `update(obs)` per frame. `T_world_base` defaults to the
    scene's placement of `robot`; `segmenter` to `SimSegmenter()`."""

    def __init__(
        self,
        scene: SceneSpec,
        robot: RobotSpec,
        T_world_base: np.ndarray | None = None,
        segmenter: Segmenter | None = None,
        config: PerceptionConfig | None = None,
    ) -> None:
        self.scene, self.robot = scene, robot
        self.T_world_base = base_pose(scene, robot.name) if T_world_base is None else T_world_base
        self.map = SceneMap.of(scene, self.T_world_base)
        self.scene_objects = {o.name: o for o in scene.objects}
        self.segmenter: Segmenter = segmenter if segmenter is not None else SimSegmenter()
        self.config = config or PerceptionConfig()
        self.embodiment = Embodiment.of(robot, self.T_world_base)
        self.tracker = Tracker(self.config.max_hidden_s)
        self._shapes: dict[str, NodeShape] = {}
        # exact-input memos (memo.py): a part's fit, an object's box and grasps, while unchanged
        self._fits: LastValues[ArticulationState | None] = LastValues()
        self._grasps: LastValues[tuple[GraspCandidate, ...]] = LastValues()
        self._boxes: LastValues[_Fit] = LastValues()
        self._areas: RecentValues[float] = RecentValues()  # silhouettes by box and camera
        self._pairs: RecentValues[tuple[bool, float | None] | bool] = RecentValues()
        self.timings_ms: dict[str, float] = {}
        self._now = self.map  # this update's map: posed where the segmenter found fixtures

    def reset(self) -> None:
        """Forget all tracks (a new episode); resets the segmenter too where it has state."""
        self.tracker.reset()
        self._shapes.clear()
        self._fits.clear()
        self._grasps.clear()
        self._boxes.clear()
        self._areas.clear()
        self._pairs.clear()
        reset = getattr(self.segmenter, "reset", None)
        if callable(reset):
            reset()

    # ------------------------------------------------------------------ pipeline
    def update(self, obs: Observation) -> SceneGraph:
        """The scene graph of `obs` (see the module docstring for the stages)."""
        clock = _Clock()
        if not self.config.memo:
            self._fits.clear()
            self._grasps.clear()
            self._boxes.clear()
            self._areas.clear()
            self._pairs.clear()
        self._areas.advance()
        self._pairs.advance()
        robot = RobotSummary.of(self.robot.name, obs.proprio, self.T_world_base)
        reason = _input_problem(obs)
        if reason:
            return self._empty(obs, robot, reason, clock)
        seg = self.segmenter.segment(obs)
        self._now = seg.scene_map or self.map
        clock.lap("segment")
        if not seg.segments or (not seg.masks and seg.points is None):
            return self._empty(obs, robot, seg.reason or "the segmenter found nothing", clock)
        seen, cams = self._lift_and_box(obs, seg, clock)
        if not seen:
            return self._empty(obs, robot, "no object pixels with depth in any camera", clock)
        ids = self.tracker.assign(
            obs.time_s,
            [Detection(s.name, s.label, s.shape.box.center_m) for s in seen],
        )
        boxes = [s.shape.box for s in seen]
        vis = visible_fractions(boxes, cams, [s.per_camera for s in seen], self._silhouettes)
        nodes = [self._node(*row, obs) for row in zip(seen, ids, vis, strict=True)]
        for node, s in zip(nodes, seen, strict=True):
            self._shapes[node.id] = NodeShape(
                node.id, s.shape.box, s.shape.parts, s.shape.single, s.shape.subject
            )
        hidden = self.tracker.hidden(obs.time_s, set(ids))
        self._shapes = {
            k: v for k, v in self._shapes.items() if k in set(ids) | {n.id for n in hidden}
        }
        clock.lap("tracking")
        shapes = [self._shapes[n.id] for n in nodes + hidden]
        relations = infer_relations(shapes, robot, self._pairs)
        for n in nodes + hidden:
            if n.articulation is not None:
                relations.update(Relation(subject=n.id, predicate=p) for p in n.articulation.labels)
            if n.light is not None:
                relations.add(Relation(subject=n.id, predicate="is_on" if n.light.on else "is_off"))
        clock.lap("relations")
        if self.config.grasps:
            nodes = self._with_grasps(nodes, seen, shapes)
        clock.lap("grasps")
        for n in nodes:
            self.tracker.remember(n)
        graph = SceneGraph(
            time_s=obs.time_s,
            segmenter=self.segmenter.name,
            nodes=tuple(sorted(nodes + hidden, key=lambda n: n.id)),
            relations=sort_relations(relations),
            robot=robot,
            unseen=self._unseen({n.id for n in nodes + hidden}),
        )
        clock.lap("graph")
        self.timings_ms = clock.laps
        return graph

    def _silhouettes(self, boxes: Sequence[YawBox], frame: CameraFrame) -> np.ndarray:
        """`silhouettes_px`, remembered by the exact box and camera: a fixture's box from the
        map and a still camera give the same area every update."""
        h, w = frame.depth_m.shape[:2]
        cam = input_key((frame.T_world_camera, frame.K, h, w))
        keys = [input_key((b.center_m, b.extents_m, b.yaw_rad)) + cam for b in boxes]

        def compute(rows: list[int]) -> list[float]:
            return silhouettes_px([boxes[i] for i in rows], frame).tolist()

        return np.array(self._areas.get_many(keys, compute))

    def _unseen(self, ids: set[str]) -> tuple[UnseenObject, ...]:
        """The scene file's free objects that are not among `ids` (never seen, or lost).
        Empty when no node is named after a scene file's object (a segmenter that
        identifies nothing): then nobody knows what is missing."""
        if not ids & set(self.map.objects):
            return ()
        return tuple(
            UnseenObject(
                id=mo.name,
                label=mo.label,
                caption=caption_words(mo.label, mo.color, mo.model_extents_m),
                aliases=self.scene_objects[mo.name].aliases,
            )
            for mo in sorted(self.map.objects.values(), key=lambda o: o.name)
            if mo.free and mo.name not in ids
        )

    def _empty(
        self, obs: Observation, robot: RobotSummary, reason: str, clock: _Clock
    ) -> SceneGraph:
        self.timings_ms = clock.laps
        return SceneGraph(
            time_s=obs.time_s, segmenter=self.segmenter.name, robot=robot, reason=reason
        )

    # ------------------------------------------------------------------ stages
    def _lift_and_box(
        self, obs: Observation, seg: Segmentation, clock: _Clock
    ) -> tuple[list[_Seen], list[CameraFrame]]:
        counts: dict[int, dict[int, int]] = {}
        weight = seg.pixels_per_point
        if seg.points is not None:
            lifted, counts = seg.points, _counts_from_points(seg.points, weight)
            cam_names = list(seg.points.cameras)
        else:
            cam_names = list(seg.masks)
            n_keys = max(seg.segments) + 1 if seg.segments else 0
            for ci, name in enumerate(cam_names):
                m = seg.masks[name]
                bc = np.bincount(m[m >= 0].ravel(), minlength=n_keys)
                for k in np.flatnonzero(bc):
                    counts.setdefault(int(k), {})[ci] = int(bc[k])
            # fixtures without joints or lights need only their pixel count, not points
            wanted = np.zeros(max(n_keys, 1), dtype=bool)
            for key, info in seg.segments.items():
                mo = self.map.objects.get(info.object_name or "")
                wanted[key] = mo is None or mo.free or bool(mo.articulation or mo.light)
            frames = [obs.frames[c] for c in cam_names]
            lifted = lift_segments(frames, [seg.masks[c] for c in cam_names], wanted)
        groups = group_by_key(lifted.key)
        clock.lap("lift")
        cams = [obs.frames[c] for c in cam_names]
        cam_pos = np.array([f.T_world_camera[:3, 3] for f in cams]).reshape(-1, 3)
        colour = np.array([f.rgb.size > 0 for f in cams], dtype=bool)  # per camera
        seen: list[_Seen] = []
        t_art = 0.0
        for key in sorted(seg.segments):
            info, per_cam, idx = seg.segments[key], counts.get(key, {}), groups.get(key)
            n = round(len(idx) * weight) if idx is not None else sum(per_cam.values())
            if n < self.config.min_points:
                continue
            mo = self._now.objects.get(info.object_name or "")
            if mo is not None and not mo.free:
                t0 = time.perf_counter()
                seen.append(self._fixture(mo, lifted, idx, cam_pos, n, per_cam, colour))
                t_art += time.perf_counter() - t0
            elif idx is not None:
                pts = np.take(lifted.p_world_m, idx, axis=0)
                view = view_direction_xy(pts, lifted, idx, cams)
                seen.append(self._movable(info, mo, pts, view, n, per_cam, seg.depth_noise_m))
        self._carry(seen)
        clock.add("articulation", t_art)
        clock.lap("boxes", minus=t_art)
        return seen, cams

    def _carry(self, seen: list[_Seen]) -> None:
        """Parts without a joint of their own (a drawer's handle) move with their jointed
        ancestor: pose them at the ancestor's estimated displacement."""
        values = {s.name: s.articulation.value for s in seen if s.articulation is not None}
        for s in seen:
            mo = self._now.objects.get(s.name or "")
            if mo is None or mo.free or mo.carrier not in values:
                continue
            carrier = self._now.objects[mo.carrier].articulation  # type: ignore[index]
            if carrier is None:
                continue
            box, parts = mo.geometry_carried(carrier, values[mo.carrier])
            s.shape = NodeShape("", box, parts, False, mo.subject)

    def _movable(
        self,
        info: SegmentInfo,
        mo: MapObject | None,
        pts: np.ndarray,
        view_xy: np.ndarray,
        n: int,
        per_cam: dict[int, int],
        noise_m: float = 0.0,
    ) -> _Seen:
        """A free object (its known shape posed on its points) or an anonymous cluster;
        `noise_m` the depth scatter the segmenter measured (σ, m)."""
        inputs = (pts, view_xy, noise_m, info.label, info.support, mo.name if mo else "")
        fit = self._boxes.get(
            info.object_name or info.label,
            inputs,
            self._movable_fit,
            info,
            mo,
            pts,
            view_xy,
            noise_m,
        )
        shape, source, label, caption, top_open, flat = fit
        return _Seen(
            info.object_name,
            label,
            caption,
            shape,
            source,
            n,
            per_cam,
            top_open=top_open,
            support=info.support,
            flat=flat,
        )

    def _movable_fit(
        self,
        info: SegmentInfo,
        mo: MapObject | None,
        pts: np.ndarray,
        view_xy: np.ndarray,
        noise_m: float,
    ) -> _Fit:
        """(shape, source, label, caption, top open) of `_movable`: all it derives from the
        points."""
        if mo is not None:  # named objects: drop stray pixels; clusters are clean already
            pts = np.compress(inlier_mask(pts), pts, axis=0)  # pts[mask], faster
        box = None
        if mo is not None and self.config.object_models:
            top_m = robust_top(pts[:, 2], noise_m) if noise_m > NOISY_DEPTH_M else None
            box = fit_model_box(pts, mo.model_extents_m, view_xy, top_m=top_m)
        source: NodeSource = "observed" if box is None else "model"
        box = box if box is not None else fit_yaw_box(pts, trim=OBSERVED_TRIM)
        shape = NodeShape("", box, box.aabb()[None], True, mo.subject if mo else True)
        if info.support:  # a plane, not a container: its solid part is its top slab
            slab = pts[pts[:, 2] >= box.top_m - SUPPORT_SLAB_M]
            top = fit_yaw_box(slab, box.yaw_rad, OBSERVED_TRIM).aabb()[None]
            shape = NodeShape("", box, top, False, True)
        if mo is not None:
            label, caption = mo.label, mo.caption(box.extents_m)
        else:
            label, caption = info.label, caption_words(info.label, "", box.extents_m)
        # where a suction cup could seal: asked only for a suction gripper (fingers need no
        # flat spot, and the test costs a few SVDs per object)
        flat = FlatSpots()
        if self.embodiment.gripper == "vacuum":
            flat = FlatSpots.of(pts, box, noise_m)
        return shape, source, label, caption, top_is_open(pts, box), flat

    def _fixture(
        self,
        mo: MapObject,
        lifted: LiftedPoints,
        idx: np.ndarray | None,
        cam_pos: np.ndarray,
        n: int,
        per_cam: dict[int, int],
        colour: np.ndarray,
    ) -> _Seen:
        """A fixture of the map, at its estimated articulation, with its light state (from
        the cameras with colour images, `colour` (n_cameras,) bool; none without any)."""
        box, parts = mo.rest_box, mo.rest_parts
        state = light = None
        art = mo.articulation
        if art is not None and idx is not None:
            pts = np.take(lifted.p_world_m, idx, axis=0)  # row gathers: faster than [idx]
            cam = np.take(cam_pos, lifted.camera[idx], axis=0)
            state = self._fits.get(
                mo.name,
                (art.T_world_rest, pts, cam),
                estimate_articulation,
                art,
                pts,
                cam,
            )
            if state is not None and art.joint.type == "slide":
                box, parts = mo.geometry_slid(art.axis_world * state.value)
            elif state is not None:
                box, parts = mo.geometry_at(art.T_world_part(state.value))
        if mo.light is not None and idx is not None:
            lit = idx[colour[lifted.camera[idx]]]
            light = estimate_light(mo.light, np.take(lifted.rgb, lit, axis=0)) if len(lit) else None
        shape = NodeShape("", box, parts, False, mo.subject)
        return _Seen(
            mo.name,
            mo.label,
            mo.caption(box.extents_m),
            shape,
            "map",
            n,
            per_cam,
            articulation=state,
            light=light,
        )

    def _node(self, s: _Seen, node_id: str, visible: float, obs: Observation) -> ObjectNode:
        b = s.shape.box
        mo = self.map.objects.get(s.name or "")
        return ObjectNode(
            id=node_id,
            label=s.label,
            caption=s.caption,
            centroid_m=_vec(b.center_m),
            extents_m=_vec(b.extents_m),
            yaw_rad=b.yaw_rad,
            point_count=s.count,
            visible_fraction=visible,
            last_seen_s=obs.time_s,
            source=s.source,
            aliases=mo.aliases if mo is not None else (),
            part_of=mo.carrier if mo is not None else None,
            articulation=s.articulation,
            light=s.light,
        )

    def _with_grasps(
        self, nodes: list[ObjectNode], seen: list[_Seen], shapes: list[NodeShape]
    ) -> list[ObjectNode]:
        out = []
        parts = [sh.parts for sh in shapes]
        owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(parts)])
        all_parts = np.concatenate(parts)
        index = {sh.id: i for i, sh in enumerate(shapes)}
        for node, s in zip(nodes, seen, strict=True):
            mo = self.map.objects.get(s.name or "")
            if (mo is not None and mo.light is not None) or s.support:  # lamps, tables
                out.append(node)
                continue
            obstacles = relevant_obstacles(s.shape.box, all_parts[owner != index[node.id]])
            b = s.shape.box
            grasps = self._grasps.get(
                node.id,
                (
                    b.center_m,
                    b.extents_m,
                    b.yaw_rad,
                    obstacles,
                    s.top_open,
                    s.flat.side,
                    s.flat.top,
                ),
                grasp_candidates,
                b,
                obstacles,
                self.embodiment,
                s.top_open,
                s.flat,
            )
            out.append(node.model_copy(update={"grasps": grasps}) if grasps else node)
        self._grasps.keep({n.id for n in nodes})
        return out


class _Clock:
    def __init__(self) -> None:
        self.laps: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, stage: str, minus: float = 0.0) -> None:
        now = time.perf_counter()
        self.laps[stage] = self.laps.get(stage, 0.0) + 1000 * (now - self._t - minus)
        self._t = now

    def add(self, stage: str, seconds: float) -> None:
        self.laps[stage] = self.laps.get(stage, 0.0) + 1000 * seconds


def _input_problem(obs: Observation) -> str:
    if not obs.frames:
        return "no camera frames in the observation"
    if not any(f.depth_m.size for f in obs.frames.values()):
        return "no depth images in the observation"
    if not any(np.isfinite(f.depth_m).any() for f in obs.frames.values() if f.depth_m.size):
        return "no valid depth in any camera (all NaN)"
    return ""


def _counts_from_points(points: LiftedPoints, weight: float = 1.0) -> dict[int, dict[int, int]]:
    """Pixels per segment key per camera index, each point standing for `weight` pixels."""
    counts: dict[int, dict[int, int]] = {}
    if len(points) == 0:
        return counts
    n_cam = max(len(points.cameras), 1)
    bc = np.bincount(points.key * n_cam + points.camera)
    for flat in np.flatnonzero(bc):
        counts.setdefault(int(flat // n_cam), {})[int(flat % n_cam)] = round(bc[flat] * weight)
    return counts


def _vec(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))
