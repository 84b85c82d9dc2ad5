"""Whether an object's perceived surface has a spot flat enough for a suction cup's lip.

A vacuum cup seals only where its lip circle (radius `SUCTION_CUP_RADIUS_M`) lies on one
plane within `SUCTION_FLATNESS_M` (`sim/suction.py` tests this on the true geometry). A round
can or a ball has no such spot on its curved faces: seen in depth, the points across a lip's
width bend away from any plane. Each test fits, over windows one lip wide, the surface's
deviation from a plane as `a + b·t + c·t²` along the window (t, m) and calls a window flat when
the bend it predicts at the lip (`|c|·r²/2`, the largest distance from the best plane) is
within the flatness: a least-squares curvature, which depth noise averages out where a
residual's range would not.

`side_flat_spot` looks along a horizontal slab of the sides at mid-height (where side grasps
land), `top_flat_spot` across the top. Each answers None when too few points cover a window
(a side no camera sees, a top seen edge-on): unknown, so nothing is ruled out. Only False
rules a face out, so each says False only on clear evidence, and `FlatSpots.of` asks neither
on depth noisier than `MAX_NOISE_M`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mars_skills.robots.grippers import SUCTION_CUP_RADIUS_M, SUCTION_FLATNESS_M
from mars_skills.scene.boxes import YawBox

MIN_WINDOW_POINTS = 12
COVER_SHARE = 0.7  # a window counts when its points span this share of the lip's diameter
WINDOWS = 32  # windows per side slab, centred on points spread over its bearings
# a round side: under this share of its windows clearly flat (a many-sided prism whose faces
# are a lip wide has a third; depth noise gives a round can's windows a fifth, so a noisy
# view of a round side reads as flat, and nothing is ruled out on noise)
ROUND_SHARE = 0.05
# depth scatter (σ, m) past which neither test answers: a bend of a millimetre is then within
# the noise (a thin wall's two faces read as a curve), so nothing is ruled out
MAX_NOISE_M = 0.0005
SLAB_M = 0.01  # half-height of the side slab, and depth of the top slab


def side_flat_spot(
    points_m: np.ndarray, box: YawBox, radius_m: float = SUCTION_CUP_RADIUS_M
) -> bool | None:
    """False when the sides' mid-height slab is round: under `ROUND_SHARE` of the covered
    windows one lip wide are clearly flat (bend within half the flatness) and the median
    window bends past the flatness; True otherwise (a flat face, or depth too noisy to tell a
    round side from a many-sided one); None when no window is covered. `points_m` (N, 3)
    world points of the object, `box` its fitted box."""
    mid = box.top_m - box.extents_m[2] / 2
    slab = np.compress(np.abs(points_m[:, 2] - mid) <= SLAB_M, points_m, axis=0)
    if len(slab) < MIN_WINDOW_POINTS:
        return None
    xy = slab[:, :2] - np.asarray(box.center_m[:2])
    xy = xy[np.argsort(np.arctan2(xy[:, 1], xy[:, 0]))]
    centres = xy[:: -(-len(xy) // WINDOWS)]  # windows on points spread over the bearings
    inside = (  # (W, N): which points each window holds
        np.linalg.norm(xy[None, :, :] - centres[:, None, :], axis=2) <= radius_m
    )
    n = inside.sum(axis=1)
    keep = n >= MIN_WINDOW_POINTS
    inside, n = inside[keep], n[keep]
    if not len(n):
        return None
    weight = inside / n[:, None]
    mean = weight @ xy  # (W, 2)
    # each window's tangent: the principal direction of its points (2 x 2 covariance)
    dx = xy[None, :, 0] - mean[:, 0:1]
    dy = xy[None, :, 1] - mean[:, 1:2]
    sxx, syy, sxy = ((weight * a * b).sum(axis=1) for a, b in ((dx, dx), (dy, dy), (dx, dy)))
    angle = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    c, s_ = np.cos(angle)[:, None], np.sin(angle)[:, None]
    t, d = c * dx + s_ * dy, -s_ * dx + c * dy  # (W, N) along and across each window
    t_in = np.where(inside, t, np.nan)
    covered = np.nanmax(t_in, axis=1) - np.nanmin(t_in, axis=1) >= COVER_SHARE * 2 * radius_m
    if not covered.any():
        return None
    bends = _bends_m(t[covered], d[covered], inside[covered], radius_m)
    clearly_flat = float(np.mean(bends <= SUCTION_FLATNESS_M / 2))
    return not (clearly_flat < ROUND_SHARE and float(np.median(bends)) > SUCTION_FLATNESS_M)


def _bends_m(t: np.ndarray, d: np.ndarray, inside: np.ndarray, radius_m: float) -> np.ndarray:
    """(W,) per row of (W, N) positions `t` and deviations `d` (the points `inside` each
    row): |c|·r²/2 of the least-squares `d = a + b t + c t²`, the largest distance from the
    best plane the lip would see."""
    m = inside.astype(float)
    tk = [m]  # masked powers of t
    for _ in range(4):
        tk.append(tk[-1] * t)
    S = [x.sum(axis=1) for x in tk]  # (W,) moments
    A = np.stack(
        [np.stack([S[i + j] for j in range(3)], axis=-1) for i in range(3)], axis=-2
    )  # (W, 3, 3)
    b = np.stack([(tk[k] * d).sum(axis=1) for k in range(3)], axis=-1)  # (W, 3)
    coef = np.linalg.solve(A, b[..., None])[..., 0]
    return np.abs(coef[:, 2]) * radius_m * radius_m / 2


def top_flat_spot(
    points_m: np.ndarray, box: YawBox, radius_m: float = SUCTION_CUP_RADIUS_M
) -> bool | None:
    """True when the top, around its centre, is flat across a lip in both horizontal
    directions; False when it bends; None when too few top points cover a lip's width."""
    top = np.compress(points_m[:, 2] >= box.top_m - SLAB_M, points_m, axis=0)
    q = (top - np.asarray(box.center_m)) @ box.R_world_box
    near = np.hypot(q[:, 0], q[:, 1]) <= radius_m
    q = q[near]
    if len(q) < MIN_WINDOW_POINTS:
        return None
    t = q[:, :2].T  # (2, N): across the top along box x, and along box y
    if (t.max(axis=1) - t.min(axis=1) < COVER_SHARE * 2 * radius_m).any():
        return None
    d = np.broadcast_to(q[:, 2], t.shape)
    bends = _bends_m(t, d, np.ones(t.shape, dtype=bool), radius_m)
    return bool(bends.max() <= SUCTION_FLATNESS_M)


@dataclass(frozen=True)
class FlatSpots:
    """Whether a suction lip finds a flat spot on the sides (`side`) and the top (`top`):
    True, False, or None (not seen well enough to say)."""

    side: bool | None = None
    top: bool | None = None

    @classmethod
    def of(cls, points_m: np.ndarray, box: YawBox, noise_m: float = 0.0) -> FlatSpots:
        """Both tests on an object's points; unknown for both when the depth scatter
        `noise_m` (σ, m) passes `MAX_NOISE_M`."""
        if noise_m > MAX_NOISE_M:
            return cls()
        return cls(side_flat_spot(points_m, box), top_flat_spot(points_m, box))
