"""Geometric segmentation against the scene map: identity by matching, never by renderer ids.

What a lab with CAD models and measurements of its furniture and objects can run on RGB-D.
Per update (`MapMatcher.segment`):
1. lift every `stride`-th pixel (both image axes; default 2, a quarter of the pixels) of
   every camera to world points, vectorized; each point stands for stride² pixels;
2. drop the arm's points (`robot_filter`, 2 cm margin on the links, 5 mm on the fingers, so a
   held object keeps its points) and the floor (z ≤ 1.5 cm);
3. once per episode (`reset` forgets it): estimate the fixture map's planar offset from
   these points (`map_offset.estimate_offset`) and pose the map there (`SceneMap.shifted`);
   a failed estimate keeps the scene file's pose and is tried again on the next frames (3
   tries an episode);
4. label the points on fixtures (`fixture_geoms.label_points`: inside a fixture's box grown
   by 4 mm, or within 15 mm and coloured like the box; a jointed part's boxes swept over its
   declared range, so its points reach `estimate_articulation` whatever its state); the
   points' scatter about the fixtures (`MapOffset.noise_m`) goes out as `depth_noise_m`;
5. the remaining points: 1 cm voxels, 26-connected components; a component of 64 pixels or
   more is split by the declared objects' hues where two of them hold 32 pixels each
   (`MapMatcher._declared_parts`: a red cube held in a blue cup), else by hue mode
   (`geometric._color_parts`); clusters under 32 pixels are dropped;
6. clusters are matched to the declared free objects by colour, size and last position
   (`identify.identify`, Hungarian); an unmatched cluster of at least 300 pixels, 2 cm in
   its smallest extent and of a hue no declared object has (`MapMatcher._anonymous`) becomes
   an anonymous segment ("green cubic object"); the others (fragments of declared objects,
   fringes of fixtures under depth noise, the arm's edges) are dropped. A declared object that
   matches nothing is simply absent (perception keeps its track hidden for `max_hidden_s`).
The segmentation names fixtures and matched objects after the scene file, carries the fused
points (so perception does not lift again) and the shifted map (so fixture boxes and joint
frames are posed at the estimate). `CameraFrame.segmentation` and `Observation.labels` are
never read.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from mars_skills.observation import Observation
from mars_skills.robots import RobotSpec
from mars_skills.scene.colors import ACHROMATIC_S, DARK_V, color_word, hsv
from mars_skills.scene.fixture_geoms import FixtureGeoms, label_points
from mars_skills.scene.geometric import GeometricConfig, _color_parts, _components, _shape_word
from mars_skills.scene.identify import Cluster, ObjectModel, identify
from mars_skills.scene.lifting import LiftedPoints, group_by_key, pixel_rays
from mars_skills.scene.map_offset import MapOffset, estimate_offset
from mars_skills.scene.robot_filter import robot_points
from mars_skills.scene.scene_map import SceneMap
from mars_skills.scene.segmenters import Segmentation, SegmentInfo
from mars_skills.sim.scene_spec import SceneSpec

FLOOR_M = 0.015
DECLARED_HUE_DEG = 25.0
LOCATE_TRIES = 3
DENSE_PER_POINT = 150  # voxels per point up to which components use a dense grid


@dataclass(frozen=True)
class MatchConfig:
    """`stride` pixel step on both image axes; cluster sizes in pixels (divided by
    stride² for the lifted points); `robot_margin_m` the arm filter's margin."""

    stride: int = 2
    min_cluster_px: int = 32
    min_anonymous_px: int = 300
    min_anonymous_height_m: float = 0.02
    robot_margin_m: float = 0.02


class MapMatcher:
    """`MapMatcher(scene, robot, T_world_base)`: segments and identifies (see the module
    docstring). State: the fixture offset of this episode and where each declared object
    was last identified; `reset()` forgets both."""

    def __init__(
        self,
        scene: SceneSpec,
        robot: RobotSpec | None,
        T_world_base: np.ndarray,
        config: MatchConfig | None = None,
        geometric: GeometricConfig | None = None,
    ) -> None:
        self.scene, self.robot, self.T_world_base = scene, robot, T_world_base
        self.config = config or MatchConfig()
        self.geometric = geometric or GeometricConfig()
        self.prior_map = SceneMap.of(scene, T_world_base)
        self.prior_geoms = FixtureGeoms.of(scene, self.prior_map)
        self.models = [
            ObjectModel.of(
                o.name, np.array(o.rgba[:3]), self.prior_map.objects[o.name].model_extents_m
            )
            for o in scene.objects
            if o.free
        ]
        hues = [m.hue_deg for m in self.models if m.hue_deg is not None]
        hues += [float(x) for x in self.prior_geoms.hue_deg if not np.isnan(x)]
        self._declared_hues = np.array(hues, dtype=float)
        self.offset: MapOffset | None = None
        self._tries = 0
        self.map = self.prior_map
        self.geoms = self.prior_geoms
        self._last: dict[str, np.ndarray] = {}

    def reset(self) -> None:
        """A new episode: the fixture offset is estimated again, identities start afresh."""
        self.offset = None
        self._tries = 0
        self.map, self.geoms = self.prior_map, self.prior_geoms
        self._last.clear()

    def _locate_fixtures(self, p: np.ndarray) -> None:
        """Estimate the fixture offset from points (N, 3); a failed estimate (status not
        "ok": the prior map is kept for this frame) is tried again on the next frames, up to
        `LOCATE_TRIES` times per episode."""
        offset = estimate_offset(self.prior_geoms, p)
        self._tries += 1
        self.offset = offset if offset.status == "ok" or self._tries >= LOCATE_TRIES else None
        if offset.status == "ok":
            self.map = self.prior_map.shifted(offset.T_world())
            self.geoms = FixtureGeoms.of(self.scene, self.map)

    def segment(self, obs: Observation) -> Segmentation:
        """Named segments of `obs` (steps 1-6 of the module docstring), with the fused
        points, the located map and per-step times (ms) in `timings_ms`; never raises: no
        valid depth, or nothing but the arm and the floor, gives an empty result with a
        reason."""
        cfg = self.config
        t0 = time.perf_counter()
        laps: dict[str, float] = {}

        def lap(stage: str) -> None:
            nonlocal t0
            now = time.perf_counter()
            laps[stage] = 1000 * (now - t0)
            t0 = now

        cloud = _lift_strided(obs, cfg.stride, FLOOR_M)
        if cloud is None:
            return Segmentation({}, {}, reason="no valid depth in any camera")
        lifted_all, shapes = cloud
        p, rgb = lifted_all.p_world_m, lifted_all.rgb
        idx = np.arange(len(p))
        if self.robot is not None:
            idx = idx[
                ~robot_points(
                    p,
                    self.robot,
                    self.T_world_base,
                    obs.proprio.q_rad,
                    obs.proprio.gripper.opening_m,
                    cfg.robot_margin_m,
                )
            ]
        lap("lift_and_arm")
        if len(idx) == 0:
            return Segmentation({}, {}, reason="nothing above the floor but the arm")
        p_idx = np.take(p, idx, axis=0)  # row gathers: np.take is the indexing, faster
        if self.offset is None:
            self._locate_fixtures(p_idx)
            lap("fixture_offset")
        fixture = label_points(self.geoms, p_idx, np.take(rgb, idx, axis=0))
        key = np.full(len(p), -1)
        segments: dict[int, SegmentInfo] = {}
        on = fixture >= 0
        seen = np.unique(fixture[on])
        key_of = np.full(len(self.geoms.names), -1)  # fixture index -> its key, in index order
        key_of[seen] = np.arange(len(seen))
        for k, f in enumerate(seen.tolist()):
            name = self.geoms.names[f]
            segments[k] = SegmentInfo(k, self.map.objects[name].label, object_name=name)
        key[idx[on]] = key_of[fixture[on]]
        rest = idx[fixture < 0]
        lap("fixtures")
        self._free_objects(p, rgb, rest, key, segments)
        lap("objects")
        has = key >= 0
        lifted = LiftedPoints(
            np.compress(has, p, axis=0),
            np.compress(has, rgb, axis=0),
            key[has],
            lifted_all.camera[has],
            lifted_all.pixel[has],
            lifted_all.cameras,
        )
        masks = {}
        for ci, name in enumerate(lifted_all.cameras):
            m = np.full(shapes[ci][0] * shapes[ci][1], -1, dtype=np.int32)
            sel = lifted.camera == ci
            m[lifted.pixel[sel]] = lifted.key[sel]
            masks[name] = m.reshape(shapes[ci])
        reason = "" if segments else "nothing found above the floor"
        return Segmentation(
            masks,
            segments,
            lifted,
            reason=reason,
            scene_map=self.map,
            pixels_per_point=float(cfg.stride**2),
            depth_noise_m=self.offset.noise_m if self.offset is not None else 0.0,
            timings_ms=laps,
        )

    def _anonymous(self, c: Cluster) -> bool:
        """Whether an unmatched cluster is an object of its own: 300 pixels or more, 2 cm or
        more in every extent, and chromatic in a hue no declared object (free or fixture)
        has within 25° — an unmatched cluster of a declared colour is a fragment (a block
        split by the arm, the noisy fringe of a desk), and an achromatic one most likely the
        arm's or a grey fixture's edge."""
        px = float(self.config.stride**2)
        if len(c.members) * px < self.config.min_anonymous_px:
            return False
        if c.extents_m.min() < self.config.min_anonymous_height_m or c.hue_deg is None:
            return False
        if c.chromatic < 0.5:
            return False
        d = np.abs(self._declared_hues - c.hue_deg) % 360.0
        return bool(np.all(np.minimum(d, 360.0 - d) > DECLARED_HUE_DEG))

    def _declared_parts(
        self,
        members: np.ndarray,
        h: np.ndarray,
        s: np.ndarray,
        v: np.ndarray,
        p: np.ndarray,
        px: float,
    ) -> list[np.ndarray]:
        """Split a component (point indices) by the declared objects' hues: each chromatic
        point goes to the nearest declared hue within 25°; where two or more groups hold
        `min_cluster_px` pixels each (a small red cube held in a blue cup), each group, and
        the rest, becomes its own parts (by connectivity again); else the component whole."""
        hues = sorted({m.hue_deg for m in self.models if m.hue_deg is not None})
        if len(hues) < 2:
            return [members]
        chroma = (s[members] >= ACHROMATIC_S) & (v[members] >= DARK_V)
        d = np.abs(h[members][:, None] - np.array(hues)[None]) % 360.0
        d = np.minimum(d, 360.0 - d)
        group = np.where(chroma & (d.min(axis=1) <= DECLARED_HUE_DEG), d.argmin(axis=1), -1)
        counts = np.bincount(group + 1, minlength=len(hues) + 1)[1:]
        if int((counts * px >= self.config.min_cluster_px).sum()) < 2:
            return [members]
        parts: list[np.ndarray] = []
        for g in np.unique(group):
            parts.extend(_components_of(members[group == g], p, self.geometric.voxel_m))
        return parts

    def _free_objects(
        self,
        p: np.ndarray,
        rgb: np.ndarray,
        rest: np.ndarray,
        key: np.ndarray,
        segments: dict[int, SegmentInfo],
    ) -> None:
        """Cluster the points `rest` (indices) and name them (steps 5 and 6); writes `key`
        and `segments`."""
        cfg, px = self.config, float(self.config.stride**2)
        if len(rest) == 0:
            return
        h, s, v = hsv(np.take(rgb, rest, axis=0))
        hh, ss, vv = (np.zeros(len(p)) for _ in range(3))
        hh[rest], ss[rest], vv[rest] = h, s, v
        gcfg = GeometricConfig(min_object_points=max(2, int(cfg.min_anonymous_px / px)))
        clusters: list[Cluster] = []
        comp = _sparse_components(np.take(p, rest, axis=0), self.geometric.voxel_m)
        big = np.bincount(comp) * px >= cfg.min_cluster_px  # specks of noise go first
        kept = np.flatnonzero(big[comp])
        for sub in group_by_key(comp[kept]).values():
            members = kept[sub]
            split = len(members) * px >= 2 * cfg.min_cluster_px  # two objects need the pixels
            parts = [rest[members]]
            if split:
                parts = self._declared_parts(rest[members], hh, ss, vv, p, px)
                if len(parts) == 1:
                    parts = _color_parts(rest[members], hh, ss, vv, p, gcfg)
            for part in parts:
                if len(part) * px >= cfg.min_cluster_px:
                    clusters.append(Cluster.of(part, p, hh, ss, vv))
        names = identify(clusters, self.models, self._last)
        by_name: dict[str, list[np.ndarray]] = {}
        for c, name in zip(clusters, names, strict=True):
            if name is not None:
                by_name.setdefault(name, []).append(c.members)
            elif self._anonymous(c):
                k = len(segments)
                m = c.members
                word = _shape_word(p[m])
                colour = color_word(hh[m], ss[m], vv[m])
                segments[k] = SegmentInfo(k, f"{colour} {word}".strip())
                key[m] = k
        for name, parts in sorted(by_name.items()):
            k = len(segments)
            members = np.concatenate(parts)
            segments[k] = SegmentInfo(k, self.map.objects[name].label, object_name=name)
            key[members] = k
            self._last[name] = p[members].mean(axis=0)


def _sparse_components(p: np.ndarray, voxel_m: float) -> np.ndarray:
    """(N,) component label (0 …) of each point (N, 3): 26-connected occupied voxels, as
    `geometric._components` but over the occupied voxels only (few points spread over a big
    box would fill a big dense grid)."""
    if len(p) == 0:
        return np.zeros(0, dtype=int)
    idx = np.floor((p - p.min(axis=0)) / voxel_m).astype(np.int64) + 1
    dims = idx.max(axis=0) + 2
    if np.prod(dims) <= DENSE_PER_POINT * len(p):  # compact: the dense grid is faster
        return _components(p, voxel_m)
    flat = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
    cells, inverse = np.unique(flat, return_inverse=True)
    src, dst = [], []
    for dx, dy, dz in _NEIGHBOURS:
        j = np.searchsorted(cells, cells + (dx * dims[1] + dy) * dims[2] + dz)
        j = np.minimum(j, len(cells) - 1)
        hit = cells[j] == cells + (dx * dims[1] + dy) * dims[2] + dz
        src.append(np.flatnonzero(hit))
        dst.append(j[hit])
    n = len(cells)
    graph = coo_matrix(
        (np.ones(sum(len(x) for x in src)), (np.concatenate(src), np.concatenate(dst))),
        shape=(n, n),
    )
    _, labels = connected_components(graph, directed=False)
    return np.asarray(labels[inverse.ravel()])


# half of the 26 neighbour offsets: the graph is undirected
_NEIGHBOURS = [
    (dx, dy, dz)
    for dx in (-1, 0, 1)
    for dy in (-1, 0, 1)
    for dz in (-1, 0, 1)
    if (dx, dy, dz) > (0, 0, 0)
]


def _components_of(members: np.ndarray, p: np.ndarray, voxel_m: float) -> list[np.ndarray]:
    comp = _sparse_components(p[members], voxel_m)
    return [members[idx] for idx in group_by_key(comp).values()]


_GRIDS: dict[tuple[bytes, int, int, int], tuple[np.ndarray, np.ndarray]] = {}


def _grid(K: np.ndarray, height: int, width: int, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices of every `stride`-th pixel on both axes and their camera rays (z = 1)
    (cached per intrinsics and image size)."""
    key = (np.asarray(K, dtype=float).tobytes(), height, width, stride)
    if key not in _GRIDS:
        rows, cols = np.arange(0, height, stride), np.arange(0, width, stride)
        pixel = (rows[:, None] * width + cols).ravel()
        if len(_GRIDS) > 32:
            _GRIDS.clear()
        _GRIDS[key] = (pixel, pixel_rays(K, height, width)[pixel])
    return _GRIDS[key]


def _lift_strided(
    obs: Observation, stride: int, min_z_m: float
) -> tuple[LiftedPoints, list[tuple[int, int]]] | None:
    """Every `stride`-th pixel (rows and columns) with valid depth of every camera, lifted to
    the world, with colours, keeping those above `min_z_m` (the floor is never wanted); and
    each camera's image shape. None when no camera has valid depth."""
    parts: list[tuple[np.ndarray, ...]] = []
    names: list[str] = []
    shapes: list[tuple[int, int]] = []
    valid = 0
    for name, f in obs.frames.items():
        if f.depth_m.size == 0:
            continue
        hgt, wid = f.depth_m.shape
        pixel, rays = _grid(f.K, hgt, wid, stride)
        depth = f.depth_m.reshape(-1)[pixel]
        ok = np.flatnonzero(np.isfinite(depth) & (depth > 0))
        valid += len(ok)
        T = f.T_world_camera
        rays_ok, depth_ok = np.take(rays, ok, axis=0), depth[ok]
        z = (rays_ok @ T[2, :3]) * depth_ok + T[2, 3]  # world height first: drop the floor
        above = z > min_z_m
        p = (np.compress(above, rays_ok, axis=0) * depth_ok[above, None]) @ T[:3, :3].T + T[:3, 3]
        pixel = pixel[ok[above]]
        rgb = (
            np.take(f.rgb.reshape(-1, 3), pixel, axis=0)
            if f.rgb.size
            else np.zeros((len(p), 3), np.uint8)
        )
        parts.append((p, rgb, np.full(len(p), len(names)), pixel))
        names.append(name)
        shapes.append((hgt, wid))
    if valid == 0:
        return None
    p, rgb, cam, pix = (np.concatenate(c) for c in zip(*parts, strict=True))
    key = np.full(len(p), -1)
    return LiftedPoints(p, rgb.astype(np.uint8), key, cam, pix, tuple(names)), shapes
