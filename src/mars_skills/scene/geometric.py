"""A segmenter with no learned model and no object ids: planes, clusters, colours.

Given the scene file (`GeometricSegmenter(robot, T_world_base, scene=...)`) it delegates to
`map_matching.MapMatcher`: the fixture map is located on the points and the clusters are
matched to the declared objects, so segments carry scene object names. Without one, for an
RGB-D user with a calibrated camera and nothing else:
1. lift every valid pixel of every camera and fuse the views;
2. drop the arm's own points (capsules along its links from proprioception and the DH model);
3. find horizontal planes by RANSAC (3-point hypotheses within 15° of level, 8 mm inliers):
   the lowest is the floor, dropped with everything under it (a lone plane only when nothing
   lies under it; else it is a table seen from close); the others are supports. A support
   keeps the inliers of its dominant colour; off-colour inliers (a thin pad, a box's bottom
   rim) go back to the object points;
4. cluster the object points: 1 cm voxels, 26-connected components (`scipy.ndimage.label`),
   each split by colour where its hue histogram has several modes 40° apart (a mode holds
   15 % of the cluster or 150 points) or it mixes grey and coloured points;
5. a cluster not above a support, coloured like it and under its footprint (a table's legs
   and edges), joins the support; a fragment (under 300 points) joins the nearest cluster of
   its colour within 5 cm (a pedestal's face seen under a table top).
Labels are colour and shape words ("red cubic object", "blue cylinder", "green flat object",
"brown surface"), never a scene's object names. Fragments under 60 points are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from mars_skills.observation import Observation
from mars_skills.robots import RobotSpec
from mars_skills.scene.boxes import fit_yaw_box
from mars_skills.scene.colors import (
    color_word,
    dominant_hue,
    hsv,
    split_by_color,
    support_colored,
)
from mars_skills.scene.lifting import LiftedPoints, group_by_key, lift_pixels
from mars_skills.scene.robot_filter import robot_points
from mars_skills.scene.segmenters import Segmentation, SegmentInfo
from mars_skills.sim.scene_spec import SceneSpec

if TYPE_CHECKING:
    from mars_skills.scene.map_matching import MapMatcher

FLOOR_CLEARANCE_M = 0.02
FLOOR_BELOW_SHARE = 0.01  # a lone plane with (almost) nothing under it is the floor


@dataclass(frozen=True)
class GeometricConfig:
    """Thresholds in metres; `plane_min_share` of the points a plane needs."""

    voxel_m: float = 0.01
    plane_inlier_m: float = 0.008
    plane_max_tilt_deg: float = 15.0
    plane_min_share: float = 0.05
    max_planes: int = 3
    ransac_iters: int = 60
    ransac_sample: int = 4000
    min_cluster_points: int = 60
    min_object_points: int = 300
    fragment_reach_m: float = 0.05
    support_gap_m: float = 0.03
    robot_margin_m: float = 0.02
    seed: int = 0


def _plane_ransac(
    p: np.ndarray, cfg: GeometricConfig, rng: np.random.Generator
) -> tuple[np.ndarray, float] | None:
    """Best near-horizontal plane (unit normal n (3,), offset d with n·x = d) or None."""
    if len(p) < 3:
        return None
    sample = p[rng.choice(len(p), min(len(p), cfg.ransac_sample), replace=False)]
    tri = sample[rng.integers(0, len(sample), (cfg.ransac_iters, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n[ok] /= norm[ok, None]
    n *= np.where(n[:, 2:3] < 0, -1.0, 1.0)
    ok &= n[:, 2] >= np.cos(np.radians(cfg.plane_max_tilt_deg))
    if not ok.any():
        return None
    n, tri = n[ok], tri[ok]
    d = (n * tri[:, 0]).sum(axis=1)
    counts = (np.abs(sample @ n.T - d) <= cfg.plane_inlier_m).sum(axis=0)
    best = int(np.argmax(counts))
    nb, db = n[best], float(d[best])
    inl = p[np.abs(p @ nb - db) <= cfg.plane_inlier_m]
    if len(inl) >= 3:  # least-squares refit z = a x + b y + c on the inliers
        A = np.c_[inl[:, 0], inl[:, 1], np.ones(len(inl))]
        a, b, c = np.linalg.lstsq(A, inl[:, 2], rcond=None)[0]
        nb = np.array([-a, -b, 1.0]) / np.sqrt(a * a + b * b + 1.0)
        db = float(c * nb[2])
    return nb, db


def _components(p: np.ndarray, voxel_m: float) -> np.ndarray:
    """(N,) component label (0 …) of each point: 26-connected occupied voxels."""
    if len(p) == 0:
        return np.zeros(0, dtype=int)
    idx = np.floor((p - p.min(axis=0)) / voxel_m).astype(np.int64)
    grid = np.zeros(tuple(idx.max(axis=0) + 1), dtype=bool)
    grid[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    labels, _ = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    return np.asarray(labels[idx[:, 0], idx[:, 1], idx[:, 2]] - 1)


def _shape_word(p: np.ndarray) -> str:
    p = p[:: max(1, len(p) // 2000)]
    box = fit_yaw_box(p)
    w, d, h = sorted(box.extents_m[:2])[::-1] + [box.extents_m[2]]
    if h < 0.015:
        return "flat object"
    if max(w, d) > 0.4:
        return "surface"
    from scipy.spatial import ConvexHull, QhullError

    try:
        fill = ConvexHull(p[:, :2]).volume / max(w * d, 1e-9)
    except QhullError:
        fill = 1.0
    if fill < 0.88:
        return "cylinder"
    if max(w, d, h) < 1.3 * min(w, d, h):
        return "cubic object"
    return "box"


class GeometricSegmenter:
    """`GeometricSegmenter(robot, T_world_base, scene=None)`; without a robot no
    self-filtering; with a scene, identities from matching the scene map (see above)."""

    name = "geometric"

    def __init__(
        self,
        robot: RobotSpec | None = None,
        T_world_base: np.ndarray | None = None,
        config: GeometricConfig | None = None,
        scene: SceneSpec | None = None,
    ) -> None:
        self.robot = robot
        self.T_world_base = np.eye(4) if T_world_base is None else T_world_base
        self.config = config or GeometricConfig()
        self.matcher: MapMatcher | None = None
        if scene is not None:
            from mars_skills.scene.map_matching import MapMatcher

            self.matcher = MapMatcher(scene, robot, self.T_world_base, geometric=self.config)

    def reset(self) -> None:
        """A new episode: the fixture map is located again, identities start afresh."""
        if self.matcher is not None:
            self.matcher.reset()

    def segment(self, obs: Observation) -> Segmentation:
        if self.matcher is not None:
            return self.matcher.segment(obs)
        cfg = self.config
        cloud = _lift_all(obs)
        if cloud is None:
            return Segmentation({}, {}, reason="no valid depth in any camera")
        p, c, cam_i, pixel, names = cloud
        keep = np.ones(len(p), dtype=bool)
        if self.robot is not None:
            g = obs.proprio.gripper
            keep &= ~robot_points(
                p,
                self.robot,
                self.T_world_base,
                obs.proprio.q_rad,
                g.opening_m,
                cfg.robot_margin_m,
            )
        planes = _horizontal_planes(p, keep, cfg)
        if not planes:
            return Segmentation({}, {}, reason="no horizontal surface found (RANSAC)")
        n_f, d_f, _ = min(planes, key=lambda pl: pl[1] / pl[0][2])
        below = (p[keep] @ n_f - d_f < -FLOOR_CLEARANCE_M).mean()
        if len(planes) > 1 or below < FLOOR_BELOW_SHARE:  # the lowest plane is the floor
            keep &= p @ n_f - d_f > cfg.plane_inlier_m
            planes = [pl for pl in planes if pl[0] is not n_f]
        idx = np.flatnonzero(keep)
        h, s, v = (np.zeros(len(p)) for _ in range(3))
        h[idx], s[idx], v[idx] = hsv(c[idx])
        key = np.full(len(p), -1)
        supports: list[_Support] = []
        for n, d, inl in planes:
            inl = inl[keep[inl]]
            hue = dominant_hue(h[inl], s[inl], v[inl])
            sup = inl[support_colored(h[inl], s[inl], v[inl], hue, on_plane=True)]
            if len(sup) == 0:
                continue
            key[sup] = len(supports)
            lo, hi = np.quantile(p[sup, :2], [0.005, 0.995], axis=0) + [[-0.03], [0.03]]
            supports.append(_Support(len(supports), float(d / n[2]), lo, hi, hue))
            keep[sup] = False
        rest = np.flatnonzero(keep)
        comp = _components(p[rest], cfg.voxel_m)
        next_key = len(supports)
        small: list[np.ndarray] = []
        for members in group_by_key(comp).values():
            for part in _color_parts(rest[members], h, s, v, p, cfg):
                if len(part) < cfg.min_cluster_points:
                    continue
                target = _support_for(part, p, h, s, v, supports, cfg.plane_inlier_m)
                if target is None and len(part) < cfg.min_object_points:
                    small.append(part)
                    continue
                if target is None:
                    target, next_key = next_key, next_key + 1
                key[part] = target
        for part in small:  # a fragment joins a same-coloured cluster nearby, or stands alone
            target = _neighbour_for(part, p, h, s, v, key, cfg.fragment_reach_m)
            if target is None:
                target, next_key = next_key, next_key + 1
            key[part] = target
        segments: dict[int, SegmentInfo] = {}
        out_key = np.full(len(p), -1)
        for new, (k, sel) in enumerate(sorted(group_by_key(key[key >= 0]).items())):
            sel = np.flatnonzero(key >= 0)[sel]
            out_key[sel] = new
            is_support = k < len(supports)
            word = "surface" if is_support else _shape_word(p[sel])
            colour = color_word(h[sel], s[sel], v[sel])
            segments[new] = SegmentInfo(new, f"{colour} {word}".strip(), support=is_support)
        masks = {}
        for ci, name in enumerate(names):
            f = obs.frames[name]
            m = np.full(f.depth_m.size, -1, dtype=np.int32)
            sel = cam_i == ci
            m[pixel[sel]] = out_key[sel]
            masks[name] = m.reshape(f.depth_m.shape)
        has = out_key >= 0
        lifted = LiftedPoints(p[has], c[has], out_key[has], cam_i[has], pixel[has], names)
        if not segments:
            return Segmentation(masks, {}, lifted, reason="nothing found above the floor")
        return Segmentation(masks, segments, lifted)


@dataclass(frozen=True)
class _Support:
    key: int
    height_m: float
    lo_xy: np.ndarray
    hi_xy: np.ndarray
    hue: float | None


def _lift_all(
    obs: Observation,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]] | None:
    """All valid pixels of all cameras as world points, colours, camera and pixel indices."""
    pts: list[np.ndarray] = []
    rgb: list[np.ndarray] = []
    cam: list[np.ndarray] = []
    pix: list[np.ndarray] = []
    names: list[str] = []
    for name, f in obs.frames.items():
        if f.depth_m.size == 0:
            continue
        p, pixel = lift_pixels(f, np.arange(f.depth_m.size))
        pts.append(p)
        rgb.append(f.rgb.reshape(-1, 3)[pixel] if f.rgb.size else np.zeros((len(p), 3)))
        cam.append(np.full(len(p), len(names)))
        pix.append(pixel)
        names.append(name)
    if not pts or sum(len(p) for p in pts) == 0:
        return None
    c = np.concatenate(rgb).astype(np.uint8)
    return np.concatenate(pts), c, np.concatenate(cam), np.concatenate(pix), tuple(names)


def _horizontal_planes(
    p: np.ndarray, keep: np.ndarray, cfg: GeometricConfig
) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Up to `max_planes` RANSAC planes (normal, offset, inlier indices), largest first; a
    plane within `support_gap_m` above an earlier one (a basket's floor) is not kept."""
    rng = np.random.default_rng(cfg.seed)
    planes: list[tuple[np.ndarray, float, np.ndarray]] = []
    free = keep.copy()
    for _ in range(cfg.max_planes):
        idx = np.flatnonzero(free)
        if len(idx) < 100:
            break
        fit = _plane_ransac(p[idx], cfg, rng)
        if fit is None:
            break
        n, d = fit
        inl = idx[np.abs(p[idx] @ n - d) <= cfg.plane_inlier_m]
        if len(inl) < cfg.plane_min_share * keep.sum():
            break
        free[inl] = False
        height = d / n[2]
        if not any(0 < height - dd / nn[2] < cfg.support_gap_m for nn, dd, _ in planes):
            planes.append((n, d, inl))
    return planes


def _color_parts(
    members: np.ndarray,
    h: np.ndarray,
    s: np.ndarray,
    v: np.ndarray,
    p: np.ndarray,
    cfg: GeometricConfig,
) -> list[np.ndarray]:
    """Split one connected cluster by colour mode, then by connectivity again."""
    labels = split_by_color(h[members], s[members], v[members], cfg.min_object_points // 2)
    if labels.max(initial=0) == 0:
        return [members]
    parts: list[np.ndarray] = []
    for lab in np.unique(labels):
        sub = members[labels == lab]
        comp = _components(p[sub], cfg.voxel_m)
        parts.extend(sub[comp == c] for c in np.unique(comp))
    return parts


def _support_for(
    part: np.ndarray,
    p: np.ndarray,
    h: np.ndarray,
    s: np.ndarray,
    v: np.ndarray,
    supports: list[_Support],
    inlier_m: float,
) -> int | None:
    """The support a cluster belongs to: not above its surface, under its footprint (3 cm
    margin), coloured like it (shaded faces count: a table's legs and edges)."""
    top = p[part, 2].max()
    xy = p[part, :2].mean(axis=0)
    for sup in supports:
        if top > sup.height_m + inlier_m:
            continue
        if not (np.all(xy >= sup.lo_xy) and np.all(xy <= sup.hi_xy)):
            continue
        if support_colored(h[part], s[part], v[part], sup.hue, on_plane=False).mean() > 0.5:
            return sup.key
    return None


def _neighbour_for(
    part: np.ndarray,
    p: np.ndarray,
    h: np.ndarray,
    s: np.ndarray,
    v: np.ndarray,
    key: np.ndarray,
    reach_m: float,
) -> int | None:
    """Key of the nearest keyed cluster with the fragment's colour within `reach_m`."""
    word = color_word(h[part], s[part], v[part], hue_only=True)
    centre = p[part].mean(axis=0)
    best, best_d = None, reach_m
    for k, members in group_by_key(key[key >= 0]).items():
        idx = np.flatnonzero(key >= 0)[members]
        sub = idx[:: max(1, len(idx) // 4000)]
        d = float(np.min(np.linalg.norm(p[sub] - centre, axis=1)))
        if d < best_d and color_word(h[idx], s[idx], v[idx], hue_only=True) == word:
            best, best_d = k, d
    return best
