"""Gravity-aligned oriented boxes ("yaw boxes"): fitting to points, footprints, IoU, gaps.

A `YawBox` has world-vertical z and is turned about z by `yaw_rad`; `extents_m` are full side
lengths along its own x, y and z. Yaw is kept in [-π/4, π/4) (a box turned by 90° is the same
box with x and y swapped), so equal boxes compare equal. Lengths in metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import ConvexHull, QhullError

_QUARTER = math.pi / 2


@dataclass(frozen=True)
class YawBox:
    """center_m (3,), extents_m (3,) full lengths along box x, y and world z, yaw_rad."""

    center_m: np.ndarray
    extents_m: np.ndarray
    yaw_rad: float

    @property
    def bottom_m(self) -> float:
        return float(self.center_m[2] - self.extents_m[2] / 2)

    @property
    def top_m(self) -> float:
        return float(self.center_m[2] + self.extents_m[2] / 2)

    @property
    def R_world_box(self) -> np.ndarray:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def footprint(self) -> np.ndarray:
        """(4, 2) corners of the box seen from above, counter-clockwise."""
        return self._footprint

    @cached_property
    def _footprint(self) -> np.ndarray:
        hx, hy = self.extents_m[0] / 2, self.extents_m[1] / 2
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        lx = np.array([-hx, hx, hx, -hx])
        ly = np.array([-hy, -hy, hy, hy])
        out = np.empty((4, 2))
        out[:, 0] = c * lx - s * ly + self.center_m[0]
        out[:, 1] = s * lx + c * ly + self.center_m[1]
        return out

    def corners(self) -> np.ndarray:
        """(8, 3) world corners (bottom 0-3, top 4-7; read-only: shared between callers)."""
        return self._corners

    @cached_property
    def _corners(self) -> np.ndarray:
        fp = self.footprint()
        out = np.empty((8, 3))
        out[:4, :2], out[4:, :2] = fp, fp
        out[:4, 2], out[4:, 2] = self.bottom_m, self.top_m
        out.flags.writeable = False
        return out

    def aabb(self) -> np.ndarray:
        """(2, 3) world axis-aligned bounds (min, max)."""
        return self._aabb

    @cached_property
    def _aabb(self) -> np.ndarray:
        fp = self.footprint()
        lo = [fp[:, 0].min(), fp[:, 1].min(), self.bottom_m]
        hi = [fp[:, 0].max(), fp[:, 1].max(), self.top_m]
        return np.array([lo, hi])

    @cached_property
    def footprint_area_m2(self) -> float:
        return float(self.extents_m[0] * self.extents_m[1])

    def contains(self, p_m: np.ndarray, margin_m: float = 0.0) -> bool:
        """Whether the point (3,) lies inside the box grown by `margin_m` on every side."""
        q = self.R_world_box.T @ (np.asarray(p_m) - self.center_m)
        return bool(np.all(np.abs(q) <= self.extents_m / 2 + margin_m))


def canonical(center_m: np.ndarray, extents_m: np.ndarray, yaw_rad: float) -> YawBox:
    """The same box with yaw folded into [-π/4, π/4) (x and y extents swapped as needed)."""
    k = math.floor((yaw_rad + math.pi / 4) / _QUARTER)
    yaw = yaw_rad - k * _QUARTER
    ext = np.array(extents_m, dtype=float)
    if k % 2:
        ext[[0, 1]] = ext[[1, 0]]
    return YawBox(np.asarray(center_m, dtype=float), ext, float(yaw))


def _hull_xy(xy: np.ndarray) -> np.ndarray:
    if len(xy) < 3:
        return xy
    try:
        return xy[ConvexHull(xy).vertices]
    except QhullError:  # all points on a line
        return xy


def min_area_yaw(xy: np.ndarray) -> float:
    """Yaw (rad) of the minimum-area rectangle around 2-D points (N, 2) (rotating calipers
    over the convex hull's edge directions); 0 for fewer than three distinct points."""
    hull = _hull_xy(xy)
    if len(hull) < 3:
        if len(hull) == 2 and np.linalg.norm(hull[1] - hull[0]) > 0:
            d = hull[1] - hull[0]
            return math.atan2(d[1], d[0])
        return 0.0
    edges = _next(hull) - hull
    angles = np.mod(np.arctan2(edges[:, 1], edges[:, 0]), _QUARTER)
    c, s = np.cos(angles), np.sin(angles)
    u = hull[None, :, 0] * c[:, None] + hull[None, :, 1] * s[:, None]
    v = -hull[None, :, 0] * s[:, None] + hull[None, :, 1] * c[:, None]
    area = (u.max(axis=1) - u.min(axis=1)) * (v.max(axis=1) - v.min(axis=1))
    return float(angles[int(np.argmin(area))])


def fit_yaw_box(points_m: np.ndarray, yaw_rad: float | None = None, trim: int = 0) -> YawBox:
    """Tightest yaw box around points (N, 3), N ≥ 1: minimum-area footprint, z from min to
    max. Pass `yaw_rad` to fix the orientation; `trim` > 0 ignores that many extreme points
    on each side along each axis (depth noise), when there are over 20 times as many."""
    pts = np.asarray(points_m, dtype=float)
    yaw = min_area_yaw(pts[:, :2]) if yaw_rad is None else yaw_rad
    c, s = math.cos(yaw), math.sin(yaw)
    uvz = np.stack(
        (pts[:, 0] * c + pts[:, 1] * s, -pts[:, 0] * s + pts[:, 1] * c, pts[:, 2]), axis=1
    )
    if trim > 0 and len(uvz) > 20 * trim:
        part = np.partition(uvz, (trim, len(uvz) - 1 - trim), axis=0)
        lo, hi = part[trim], part[len(uvz) - 1 - trim]
    else:
        lo, hi = uvz.min(axis=0), uvz.max(axis=0)
    mid = (lo + hi) / 2
    center = np.array([mid[0] * c - mid[1] * s, mid[0] * s + mid[1] * c, mid[2]])
    return canonical(center, hi - lo, yaw)


def polygon_area(poly: np.ndarray) -> float:
    """Area (m²) of a simple polygon (K, 2) (shoelace)."""
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return float(abs(np.dot(x, _next(y)) - np.dot(y, _next(x))) / 2)


def _next(a: np.ndarray) -> np.ndarray:
    """Each row's successor, cyclically: `np.roll(a, -1, axis=0)` without its overhead."""
    return np.concatenate((a[1:], a[:1]))


def clip_convex(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Intersection (K, 2) of two convex counter-clockwise polygons (Sutherland-Hodgman).
    In plain floats: the same IEEE operations numpy does on the 2-vectors, without its
    per-call cost."""
    out = [(float(p[0]), float(p[1])) for p in subject.tolist()]
    corners = [(float(c[0]), float(c[1])) for c in clip.tolist()]
    n = len(corners)
    for i in range(n):
        (ax, ay), (bx, by) = corners[i], corners[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        inp, out = out, []
        if not inp:
            break
        side = [ex * (p[1] - ay) - ey * (p[0] - ax) for p in inp]
        for j, p in enumerate(inp):
            q, sp, sq = inp[j - 1], side[j], side[j - 1]
            if sp >= 0:
                if sq < 0:
                    t = sq / (sq - sp)
                    out.append((q[0] + (p[0] - q[0]) * t, q[1] + (p[1] - q[1]) * t))
                out.append(p)
            elif sq >= 0:
                t = sq / (sq - sp)
                out.append((q[0] + (p[0] - q[0]) * t, q[1] + (p[1] - q[1]) * t))
    return np.array(out) if out else np.zeros((0, 2))


def footprint_overlap_m2(a: YawBox, b: YawBox) -> float:
    """Area (m²) where the two boxes' footprints overlap."""
    return polygon_area(clip_convex(a.footprint(), b.footprint()))


def box_iou(a: YawBox, b: YawBox) -> float:
    """3-D intersection over union of two yaw boxes (0 … 1)."""
    dz = min(a.top_m, b.top_m) - max(a.bottom_m, b.bottom_m)
    if dz <= 0:
        return 0.0
    inter = footprint_overlap_m2(a, b) * dz
    union = float(np.prod(a.extents_m) + np.prod(b.extents_m)) - inter
    return inter / union if union > 0 else 0.0


def _point_segment_m(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P, S) distances from points (P, 2) to segments a→b (S, 2)."""
    ab = b - a
    t = np.einsum("psk,sk->ps", p[:, None] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-18)
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.asarray(np.linalg.norm(p[:, None] - closest, axis=2))


def footprint_gap_m(a: YawBox, b: YawBox) -> float:
    """Horizontal distance (m) between the two footprints; 0 where they overlap."""
    pa, pb = a.footprint(), b.footprint()
    if footprint_overlap_m2(a, b) > 0:
        return 0.0
    d1 = _point_segment_m(pa, pb, _next(pb)).min()
    d2 = _point_segment_m(pb, pa, _next(pa)).min()
    return float(min(d1, d2))


def aabb_distance_m(p_m: np.ndarray, aabbs: np.ndarray) -> np.ndarray:
    """(P, B) distances from points (P, 3) to axis-aligned boxes (B, 2, 3); 0 inside.
    The norm by component, as `np.linalg.norm` sums them (a reduction over a size-3 axis
    is slow)."""
    d = np.maximum(aabbs[None, :, 0] - p_m[:, None], 0.0) + np.maximum(
        p_m[:, None] - aabbs[None, :, 1], 0.0
    )
    d *= d
    return np.asarray(np.sqrt(d[..., 0] + d[..., 1] + d[..., 2]))


def union_aabb(aabbs: Sequence[np.ndarray]) -> np.ndarray:
    """(2, 3) bounds of several (B, 2, 3) stacks of bounds."""
    allb = np.concatenate([np.asarray(b).reshape(-1, 2, 3) for b in aabbs])
    return np.stack([allb[:, 0].min(axis=0), allb[:, 1].max(axis=0)])


def fit_model_box(
    points_m: np.ndarray,
    extents_m: np.ndarray,
    view_xy: np.ndarray,
    tol_m: float = 0.01,
    top_m: float | None = None,
) -> YawBox | None:
    """Pose a box of known side lengths (3,) on partial points (N, 3); None if no upright or
    tipped orientation of it covers the points within 2 cm.

    Yaw comes from the points' minimum-area footprint; the model axis pairing (which side is
    up, which lies along the footprint's x) is the one the points' extents violate least. A
    side seen shorter than the model is completed away from the cameras (`view_xy` (2,):
    mean horizontal viewing direction, camera → object); heights hang from the observed top
    (or from `top_m` where the caller has a better estimate, e.g. `robust_top` under noise).
    """
    obs = fit_yaw_box(points_m)
    ext = np.asarray(extents_m, dtype=float).tolist()
    seen = obs.extents_m.tolist()
    best: tuple[float, list[float]] = (math.inf, ext)
    for up, penalty in ((2, 0.0), (0, 0.002), (1, 0.002)):
        a, b = (k for k in (0, 1, 2) if k != up)
        for hx, hy in ((a, b), (b, a)):
            sides = [ext[hx], ext[hy], ext[up]]
            cost = _overshoot_m(seen, sides, tol_m) + penalty
            if cost < best[0]:
                best = (cost, sides)
    cost, L = best[0], np.array(best[1])
    if cost > 0.02:
        return None
    R = obs.R_world_box
    shift = np.zeros(3)
    for k in (0, 1):
        missing = L[k] - obs.extents_m[k]
        if missing <= 0:
            continue
        s = float(np.asarray(view_xy) @ R[:2, k])
        if abs(s) > 0.2:
            shift[k] = np.sign(s) * missing / 2
    center = obs.center_m + R @ shift
    center[2] = (obs.top_m if top_m is None else top_m) - L[2] / 2
    return canonical(center, L, obs.yaw_rad)


def _overshoot_m(seen_m: list[float], model_m: list[float], tol_m: float) -> float:
    """How far (m, summed over the axes) observed side lengths exceed a model's plus `tol_m`:
    `np.maximum(seen - model - tol, 0).sum()` in plain floats (3 sides: numpy's per-call cost
    dominates; the same IEEE operations in the same order)."""
    total = 0.0
    for s, m in zip(seen_m, model_m, strict=True):
        total += max(s - m - tol_m, 0.0)
    return total


def robust_top(z_m: np.ndarray, noise_m: float) -> float:
    """The height (m) of an object's top face from its points' heights (N,) under depth noise
    of σ `noise_m`: the highest points overshoot by about 2.5 σ, so take the median of the
    points within 4 σ under the 99th percentile, then twice the median of those within
    2.5 σ of it (the top face is the densest layer near the top)."""
    z = np.asarray(z_m, dtype=float)
    top = float(np.quantile(z, 0.99))
    band = z[z >= top - 4 * noise_m]
    m = float(np.median(band)) if len(band) else top
    for _ in range(2):
        near = z[np.abs(z - m) <= 2.5 * noise_m]
        if len(near) == 0:
            break
        m = float(np.median(near))
    return m
