"""How well an object is seen: silhouette coverage, viewing direction, an open top.

`visible_fraction` compares an object's pixel count in a camera with the area of its box's
silhouette there (clipped to the image); `view_direction_xy` is where the cameras look from;
`top_is_open` tells a hollow top (a cup) from a solid one (a cube) by its top-slab points.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from mars_skills.observation import CameraFrame
from mars_skills.scene.boxes import YawBox, clip_convex, polygon_area
from mars_skills.scene.lifting import LiftedPoints

TOP_SLAB_M = 0.01
CELL_M = 0.01
OPEN_FILL = 0.5


# the six faces of `YawBox.corners()` (bottom 0-3, top 4-7), each counter-clockwise seen from
# outside the box
_FACES = np.array(
    [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
)
_FACES_NEXT = _FACES[:, [1, 2, 3, 0]]  # each face corner's successor


def silhouette_px(box: YawBox, frame: CameraFrame) -> float:
    """Area (pixels) of the box's projection in `frame`, clipped to the image; 0 when any
    corner is behind the camera. Inside the image it is the summed area of the faces turned
    to the camera (they tile a convex silhouette), else the clipped hull of the corners."""
    return float(silhouettes_px([box], frame)[0])


def silhouettes_px(boxes: Sequence[YawBox], frame: CameraFrame) -> np.ndarray:
    """(B,) `silhouette_px` of each box, the projections of all boxes in one pass (only
    boxes reaching past the image edge take the per-box hull and clip)."""
    if not boxes:
        return np.zeros(0)
    T = frame.T_world_camera
    corners = np.concatenate([b.corners() for b in boxes])
    p = ((corners - T[:3, 3]) @ T[:3, :3]).reshape(len(boxes), 8, 3)
    K = frame.K
    with np.errstate(divide="ignore", invalid="ignore"):  # behind the camera: dropped below
        u = K[0, 0] * p[..., 0] / p[..., 2] + K[0, 2]
        v = K[1, 1] * p[..., 1] / p[..., 2] + K[1, 2]
    h, w = frame.depth_m.shape[:2]
    behind = np.any(p[..., 2] <= 1e-3, axis=1)
    within = (u.min(axis=1) >= 0) & (v.min(axis=1) >= 0) & (u.max(axis=1) <= w)
    within &= v.max(axis=1) <= h
    fu, fv = u[:, _FACES], v[:, _FACES]
    signed = 0.5 * (fu * v[:, _FACES_NEXT] - fv * u[:, _FACES_NEXT]).sum(axis=2)
    # image v points down, so faces turned to the camera have negative signed area here
    out = np.where(within, np.maximum(-signed, 0.0).sum(axis=1), 0.0)
    out[behind] = 0.0
    image = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    for i in np.flatnonzero(~behind & ~within):
        uv = np.stack((u[i], v[i]), axis=1)
        try:
            hull = uv[ConvexHull(uv).vertices]
        except QhullError:
            continue
        out[i] = polygon_area(clip_convex(hull, image))
    return out


AreaFn = Callable[[Sequence[YawBox], CameraFrame], np.ndarray]


def visible_fractions(
    boxes: Sequence[YawBox],
    frames: Sequence[CameraFrame],
    pixels_per_camera: Sequence[dict[int, int]],
    areas: AreaFn = silhouettes_px,
) -> list[float]:
    """Per box: the best share (0 … 1) over cameras of its silhouette covered by the
    object's pixels (`pixels_per_camera`: per box, pixels by camera index); `areas` gives
    the silhouettes (`silhouettes_px`, or a memo of it)."""
    best = np.zeros(len(boxes))
    for ci, frame in enumerate(frames):
        rows = [i for i, per in enumerate(pixels_per_camera) if ci in per]
        if not rows:
            continue
        area = areas([boxes[i] for i in rows], frame)
        for i, a in zip(rows, area, strict=True):
            if a > 0:
                best[i] = max(best[i], min(1.0, pixels_per_camera[i][ci] / a))
    return [round(float(b), 3) for b in best]


def visible_fraction(
    box: YawBox, frames: Sequence[CameraFrame], pixels_per_camera: dict[int, int]
) -> float:
    """Best share (0 … 1) over cameras of the box silhouette covered by the object's pixels."""
    return visible_fractions([box], frames, [pixels_per_camera])[0]


def view_direction_xy(
    points_m: np.ndarray,
    lifted: LiftedPoints,
    idx: np.ndarray | None,
    frames: Sequence[CameraFrame],
) -> np.ndarray:
    """(2,) mean horizontal unit direction camera → object, weighted by each camera's points."""
    if idx is None or len(points_m) == 0:
        return np.zeros(2)
    centre = points_m.mean(axis=0)
    per_camera = np.bincount(lifted.camera[idx])
    cams = np.flatnonzero(per_camera)
    n = per_camera[cams]
    total = np.zeros(2)
    for c, k in zip(cams, n, strict=True):
        d = centre[:2] - frames[int(c)].T_world_camera[:2, 3]
        norm = np.linalg.norm(d)
        if norm > 1e-6:
            total += k * d / norm
    return total / max(float(n.sum()), 1.0)


def top_is_open(points_m: np.ndarray, box: YawBox) -> bool:
    """True when under half of the top's interior 1 cm cells (1 cm in from the edges) hold a
    point within 1 cm of the top: a hollow object seen from above. False if too small."""
    nx, ny = (int(e // CELL_M) - 2 for e in box.extents_m[:2])
    if nx < 1 or ny < 1:
        return False
    top = np.compress(points_m[:, 2] >= box.top_m - TOP_SLAB_M, points_m, axis=0)
    q = (top - box.center_m) @ box.R_world_box
    i = np.floor((q[:, 0] + box.extents_m[0] / 2) / CELL_M).astype(int) - 1
    j = np.floor((q[:, 1] + box.extents_m[1] / 2) / CELL_M).astype(int) - 1
    ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    filled = int(np.count_nonzero(np.bincount(i[ok] * ny + j[ok])))
    return filled < OPEN_FILL * nx * ny
