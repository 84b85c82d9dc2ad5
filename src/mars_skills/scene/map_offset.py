"""Where the fixture map really is: a planar offset (x, y, yaw) estimated from depth points.

The scene file gives the fixtures' pose, but a real lab's furniture (and a camera's
calibration) is off by a few centimetres and a degree or two. `estimate_offset` finds the
rigid motion about the vertical — translation (dx, dy) and yaw about the static fixtures'
centre — that lays the observed points best onto the static fixtures' boxes:
cost = mean point-to-box-surface distance truncated at 2 cm over up to 200 points (evenly
strided) on the coarse grid, 1 cm over up to 600 points when refining. Coarse grid ±6 cm at
2 cm × ±4.5° at 1.5°, then four refinements halving the steps around the best (to 1.25 mm
and 0.09°). Points of free objects and of the arm cost the truncation whatever the offset,
so they do not bias it. A fit that lays fewer than 20 % of the points within 1 cm is reported
as status "poor" (the identity offset is returned then); fewer than 50 points give
"too_few_points". Each camera's own calibration error is not estimated: the offset fits what
the cameras see together (with the realsense preset, up to about 1.5 cm off the true
fixture shift), and free objects seen by the same cameras are off alike. The points'
scatter about the fixtures at the estimate (`noise_m`) tells perception how noisy the depth
is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mars_skills.scene.fixture_geoms import FixtureGeoms

OffsetStatus = Literal["ok", "poor", "too_few_points"]
MAX_POINTS = 600
COARSE_POINTS = 200  # the coarse grid only picks the basin
BATCH = 32
MIN_POINTS = 50
COARSE_M = 0.02
COARSE_RAD = math.radians(1.5)
SPAN_STEPS = 3  # the coarse grid spans ±3 steps: ±6 cm, ±4.5° (a bit more than the ±3° wanted)
REFINES = 4
MIN_NEAR_SHARE = 0.2


@dataclass(frozen=True)
class MapOffset:
    """The fixture map's offset: translation `dx_m`, `dy_m` and turn `dyaw_rad` about
    `pivot_xy_m` (2,); `near_share` the share of the points within 1 cm of a fixture;
    `noise_m` the points' scatter about the fixture surfaces at the estimate (robust σ:
    median distance of the points within 1 cm / 0.674; 0 for exact depth)."""

    dx_m: float = 0.0
    dy_m: float = 0.0
    dyaw_rad: float = 0.0
    pivot_xy_m: tuple[float, float] = (0.0, 0.0)
    near_share: float = 0.0
    status: OffsetStatus = "ok"
    noise_m: float = 0.0

    def T_world(self) -> np.ndarray:
        """(4, 4) the world transform that moves the prior map onto the estimate."""
        return _transform(self.dx_m, self.dy_m, self.dyaw_rad, np.array(self.pivot_xy_m))


def _transform(dx: float, dy: float, yaw: float, pivot: np.ndarray) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = pivot - T[:2, :2] @ pivot + [dx, dy]
    return T


def _box_distance(geoms: FixtureGeoms, static: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N,) unsigned distance of points (N, 3) to the nearest static box surface."""
    R, t, h = geoms.R_world_geom[static], geoms.t_world_geom[static], geoms.half_m[static]
    q = np.abs(np.einsum("nk,gkj->ngj", p, R) - np.einsum("gk,gkj->gj", t, R)[None])
    o = q - h[None]
    inside = np.minimum(o.max(axis=2), 0.0)
    out = np.sqrt((np.maximum(o, 0.0) ** 2).sum(axis=2))
    return np.asarray(np.abs(inside + out).min(axis=1))


def _costs(
    geoms: FixtureGeoms,
    static: np.ndarray,
    p: np.ndarray,
    hyps: np.ndarray,
    pivot: np.ndarray,
    trunc_m: float,
) -> np.ndarray:
    """(H,) mean truncated distance of the points (P, 3) moved back by each hypothesis
    (H, 3) of (dx, dy, yaw), in batches of `BATCH` hypotheses."""
    out = np.empty(len(hyps))
    R, t, h = geoms.R_world_geom[static], geoms.t_world_geom[static], geoms.half_m[static]
    for i0 in range(0, len(hyps), BATCH):
        hb = hyps[i0 : i0 + BATCH]
        c, s = np.cos(hb[:, 2]), np.sin(hb[:, 2])
        # p_prior = Rz(-yaw) (p - pivot - d) + pivot, for every hypothesis at once
        rel = p[None, :, :2] - pivot - hb[:, None, :2]
        x = c[:, None] * rel[..., 0] + s[:, None] * rel[..., 1] + pivot[0]
        y = -s[:, None] * rel[..., 0] + c[:, None] * rel[..., 1] + pivot[1]
        q = np.stack([x, y, np.broadcast_to(p[None, :, 2], x.shape)], axis=-1)
        local = np.abs(np.einsum("hnk,gkj->hngj", q, R) - np.einsum("gk,gkj->gj", t, R))
        o = local - h
        inside = np.minimum(o.max(axis=3), 0.0)
        dist = np.abs(inside + np.sqrt((np.maximum(o, 0.0) ** 2).sum(axis=3))).min(axis=2)
        out[i0 : i0 + BATCH] = np.minimum(dist, trunc_m).mean(axis=1)
    return out


def estimate_offset(geoms: FixtureGeoms, p_world_m: np.ndarray) -> MapOffset:
    """The fixture map's offset from world points (N, 3) that are not the arm's (see the
    module docstring); never raises."""
    static = ~geoms.moving
    pivot = geoms.t_world_geom[static, :2].mean(axis=0) if static.any() else np.zeros(2)
    pivot_t = (float(pivot[0]), float(pivot[1]))
    if len(p_world_m) < MIN_POINTS or not static.any():
        return MapOffset(pivot_xy_m=pivot_t, status="too_few_points")
    p = p_world_m[:: max(1, len(p_world_m) // MAX_POINTS)]
    coarse = p_world_m[:: max(1, len(p_world_m) // COARSE_POINTS)]
    steps = np.arange(-SPAN_STEPS, SPAN_STEPS + 1)
    g = np.stack(np.meshgrid(steps, steps, steps, indexing="ij"), axis=-1).reshape(-1, 3)
    scale = np.array([COARSE_M, COARSE_M, COARSE_RAD])
    hyps = g * scale
    best = hyps[int(np.argmin(_costs(geoms, static, coarse, hyps, pivot, 0.02)))]
    local = np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    for level in range(REFINES):
        hyps = best + local * scale / 2 ** (level + 1)
        best = hyps[int(np.argmin(_costs(geoms, static, p, hyps, pivot, 0.01)))]
    T_inv = np.linalg.inv(_transform(best[0], best[1], best[2], pivot))
    d = _box_distance(geoms, static, p @ T_inv[:3, :3].T + T_inv[:3, 3])
    near = d <= 0.01
    share = float(near.mean())
    if share < MIN_NEAR_SHARE:
        return MapOffset(pivot_xy_m=pivot_t, near_share=share, status="poor")
    noise = float(np.median(d[near]) / 0.674)
    return MapOffset(float(best[0]), float(best[1]), float(best[2]), pivot_t, share, "ok", noise)
