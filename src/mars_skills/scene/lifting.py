"""Lift masked depth pixels to world points, fuse views, drop outliers.

A pixel (u, v) with depth d (metres along the optical axis, OpenCV axes) lifts to
`T_world_camera @ [d (u - cx) / fx, d (v - cy) / fy, d, 1]`. Pixels with NaN, non-positive or
infinite depth are skipped. Rays are cached per (K, image size), so lifting is a multiply-add.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mars_skills.observation import CameraFrame

_RAYS: dict[tuple[bytes, int, int], np.ndarray] = {}


def pixel_rays(K: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H·W, 3) camera-frame rays with z = 1, row-major (cached)."""
    key = (np.asarray(K, dtype=float).tobytes(), height, width)
    rays = _RAYS.get(key)
    if rays is None:
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        v, u = np.mgrid[0:height, 0:width].astype(float)
        rays = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
        if len(_RAYS) > 32:
            _RAYS.clear()
        _RAYS[key] = rays
    return rays


@dataclass(frozen=True)
class LiftedPoints:
    """Points of one or more views: p_world_m (N, 3), rgb (N, 3) uint8, key (N,) int segment
    ids, camera (N,) int index into `cameras`, pixel (N,) flat pixel index in that camera."""

    p_world_m: np.ndarray
    rgb: np.ndarray
    key: np.ndarray
    camera: np.ndarray
    pixel: np.ndarray
    cameras: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.key)


def lift_pixels(frame: CameraFrame, pixel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (M, 3) of flat pixel indices (N,) of `frame`, and the kept pixels (M,)
    (those with a finite, positive depth)."""
    depth = frame.depth_m.reshape(-1)[pixel]
    ok = np.isfinite(depth) & (depth > 0)
    pixel, depth = pixel[ok], depth[ok]
    h, w = frame.depth_m.shape
    p_cam = np.take(pixel_rays(frame.K, h, w), pixel, axis=0) * depth[:, None]  # rows, fast
    T = frame.T_world_camera
    return p_cam @ T[:3, :3].T + T[:3, 3], pixel


def lift_segments(
    frames: list[CameraFrame], ids: list[np.ndarray], wanted: np.ndarray | None = None
) -> LiftedPoints:
    """Lift the pixels whose segment id (per-camera (H, W) int image, -1 = none) is ≥ 0 and,
    when `wanted` (bool lookup by id) is given, wanted; fuse all views into one set."""
    parts: list[tuple[np.ndarray, ...]] = []
    # by id + 1: no segment (-1) and ids past `wanted` clip to a False at either end
    lookup = None if wanted is None else np.concatenate(([False], wanted, [False]))
    for ci, (frame, seg) in enumerate(zip(frames, ids, strict=True)):
        flat = seg.reshape(-1)
        sel = flat >= 0 if lookup is None else np.take(lookup, flat + 1, mode="clip")
        pixel = np.flatnonzero(sel)
        p, pixel = lift_pixels(frame, pixel)
        rgb = (
            np.take(frame.rgb.reshape(-1, 3), pixel, axis=0)
            if frame.rgb.size
            else np.zeros((len(p), 3), np.uint8)
        )
        parts.append((p, rgb, flat[pixel], np.full(len(p), ci), pixel))
    if not parts:
        empty = np.zeros(0, dtype=int)
        return LiftedPoints(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), empty, empty, empty, ())
    cols = [np.concatenate(c) for c in zip(*parts, strict=True)]
    return LiftedPoints(cols[0], cols[1], cols[2], cols[3], cols[4], tuple(f.name for f in frames))


def group_by_key(keys: np.ndarray) -> dict[int, np.ndarray]:
    """Index arrays of each distinct key (point order kept within a key)."""
    if len(keys) == 0:
        return {}
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    cuts = np.flatnonzero(np.diff(sorted_keys)) + 1
    starts = np.concatenate(([0], cuts))
    return {
        int(sorted_keys[s]): chunk for s, chunk in zip(starts, np.split(order, cuts), strict=True)
    }


def inlier_mask(points_m: np.ndarray, k: float = 6.0, floor_m: float = 0.02) -> np.ndarray:
    """(N,) bool: points within `k` robust standard deviations (1.4826 · MAD) plus `floor_m`
    of the median on every axis — drops stray pixels (depth edges, mis-labelled specks)."""
    if len(points_m) < 8:
        return np.ones(len(points_m), dtype=bool)
    med = median_rows(points_m)
    dev = np.abs(points_m - med)
    scale = 1.4826 * median_rows(dev)
    return np.asarray(np.all(dev <= k * scale + floor_m, axis=1))


def median_rows(a: np.ndarray) -> np.ndarray:
    """`np.median(a, axis=0)` of finite values (N ≥ 1 rows), without its per-call checks:
    the middle row of a partition, or the mean of the two middle rows."""
    n = len(a)
    lo, hi = (n - 1) // 2, n // 2
    part = np.partition(a, hi if lo == hi else (lo, hi), axis=0)
    return np.asarray(part[hi] if lo == hi else (part[lo] + part[hi]) / 2)


def quantile_rows(a: np.ndarray, q: tuple[float, ...]) -> np.ndarray:
    """`np.quantile(a, q, axis=0)` (its default "linear" method) of finite values (N ≥ 1
    rows) at quantiles `q` in 0 … 1: the same order statistics and interpolation steps,
    without its per-call checks. Shape (len(q),) + a.shape[1:]."""
    n = len(a)
    virtual = (n - 1) * np.asarray(q, dtype=float)
    below = np.floor(virtual)
    above = below + 1
    last = virtual >= n - 1  # at the end: the largest value
    below[last] = -1
    above[last] = -1
    i_below, i_above = below.astype(np.intp), above.astype(np.intp)
    gamma = (virtual - i_below).reshape((-1,) + (1,) * (a.ndim - 1))
    kth = sorted({int(k) % n for k in (*i_below.tolist(), *i_above.tolist())})
    part = np.partition(a, kth, axis=0)
    lo, hi = part[i_below], part[i_above]
    diff = hi - lo
    out = lo + diff * gamma
    np.subtract(hi, diff * (1 - gamma), out=out, where=gamma >= 0.5)
    return np.asarray(out)
