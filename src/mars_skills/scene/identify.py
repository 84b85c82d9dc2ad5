"""Which declared free object a point cluster is: colour, size and track, Hungarian assignment.

The scene file declares each free object's colour (rgba) and shape (its model extents): what a
lab with CAD models and a colour swatch knows. A cluster's cost for an object is
- colour: for a declared colour with saturation ≥ 0.3, the hue distance (circular mean hue of
  the cluster's chromatic points vs the declared hue) over `HUE_SCALE_DEG` 30°, impossible
  above `COLOR_GATE` (1.5 scales, 45°) or when under half the cluster is chromatic (hue
  survives shading, ambient light and highlights; raw rgb does not); for an achromatic
  declared colour, impossible when over half the cluster is chromatic, else 0; plus the
  saturation difference (cluster median vs declared) over `SAT_SCALE` 0.3 (orange vs brown);
- size: how far the cluster's sorted extents exceed the model's sorted extents (+ 1.5 cm for
  noise), summed, over 2 cm; above `SIZE_GATE` (2) impossible. Smaller costs little (a
  partial view): `DEFICIT_WEIGHT` 0.5 × (1 - cube root of the volume ratio), so of two
  clusters of the right colour the one the size of the model wins;
- track: distance to where the object was last identified, over 0.5 m (identical objects are
  told apart by where they were).
Clusters and objects are paired by `scipy.optimize.linear_sum_assignment` on the summed cost;
a further cluster of an object's colour within `MERGE_REACH_M` (5 cm, nearest points) of its
assigned cluster, and not beyond its size, joins it (an object split by an occluding arm).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from mars_skills.scene.colors import ACHROMATIC_S, DARK_V, hsv
from mars_skills.scene.lifting import median_rows, quantile_rows

HUE_SCALE_DEG = 30.0
COLOR_GATE = 1.5
CHROMATIC_S = 0.3
SAT_SCALE = 0.3
DEFICIT_WEIGHT = 0.5
SIZE_TOL_M = 0.015
SIZE_SCALE_M = 0.02
SIZE_GATE = 2.0
TRACK_SCALE_M = 0.5
MERGE_REACH_M = 0.05
IMPOSSIBLE = 1e6


@dataclass(frozen=True)
class ObjectModel:
    """A declared free object: `hue_deg` its declared colour's hue (None: achromatic, i.e.
    saturation under 0.3), `extents_m` (3,) its model's side lengths sorted largest first."""

    name: str
    hue_deg: float | None
    extents_m: np.ndarray
    saturation: float = 0.0

    @classmethod
    def of(cls, name: str, rgb: np.ndarray, extents_m: np.ndarray) -> ObjectModel:
        """From the declared rgb (3,) in 0 … 1 and the model extents (3,)."""
        h, s, _ = hsv(np.round(np.asarray(rgb, dtype=float).reshape(1, 3) * 255))
        hue = float(h[0]) if s[0] >= CHROMATIC_S else None
        ext = np.sort(np.asarray(extents_m, dtype=float))[::-1]
        return cls(name, hue, ext, float(s[0]))


@dataclass(frozen=True)
class Cluster:
    """Points of one candidate object: `members` (M,) indices, `hue_deg` circular mean hue of
    its chromatic points (None without any), `chromatic` their share, `extents_m` (3,) its
    axis-aligned side lengths sorted largest first (2 % trimmed: an upper bound of its box),
    `p_world_m` (M, 3) its points."""

    members: np.ndarray
    hue_deg: float | None
    chromatic: float
    extents_m: np.ndarray
    p_world_m: np.ndarray
    saturation: float = 0.0

    @classmethod
    def of(
        cls, members: np.ndarray, p: np.ndarray, h: np.ndarray, s: np.ndarray, v: np.ndarray
    ) -> Cluster:
        """From point indices (M,) into world points p (N, 3) and their hsv (N,) each."""
        pts = np.take(p, members, axis=0)
        lo, hi = quantile_rows(pts, (0.02, 0.98))  # np.quantile's numbers, cheaper
        ext = np.sort(hi - lo)[::-1]
        chroma = (s[members] >= ACHROMATIC_S) & (v[members] >= DARK_V)
        hue = None
        if chroma.any():
            a = np.radians(h[members][chroma])
            hue = float(np.degrees(np.arctan2(np.sin(a).sum(), np.cos(a).sum())) % 360.0)
        sat = float(median_rows(s[members]))  # np.median's number, without its checks
        return cls(members, hue, float(chroma.mean()), ext, pts, sat)


def cost_matrix(
    clusters: Sequence[Cluster],
    models: Sequence[ObjectModel],
    last_m: Mapping[str, np.ndarray],
) -> np.ndarray:
    """(C, M) pairing costs (see the module docstring); `IMPOSSIBLE` where gated out."""
    cost = np.full((len(clusters), len(models)), IMPOSSIBLE)
    for i, c in enumerate(clusters):
        centre = c.p_world_m.mean(axis=0)
        for j, m in enumerate(models):
            col = _colour_cost(c, m)
            size = float(np.maximum(c.extents_m - m.extents_m - SIZE_TOL_M, 0.0).sum())
            size /= SIZE_SCALE_M
            if col > COLOR_GATE or size > SIZE_GATE:
                continue
            col += abs(c.saturation - m.saturation) / SAT_SCALE
            ratio = float(np.prod(np.minimum(c.extents_m / m.extents_m, 1.0))) ** (1 / 3)
            size += DEFICIT_WEIGHT * (1.0 - ratio)
            last = last_m.get(m.name)
            track = 0.0 if last is None else float(np.linalg.norm(centre - last)) / TRACK_SCALE_M
            cost[i, j] = col + size + track
    return cost


def identify(
    clusters: Sequence[Cluster],
    models: Sequence[ObjectModel],
    last_m: Mapping[str, np.ndarray] | None = None,
) -> list[str | None]:
    """The declared object each cluster is (same order), None for an unknown one; an object
    takes one cluster plus nearby fragments of its colour (see the module docstring)."""
    out: list[str | None] = [None] * len(clusters)
    if not clusters or not models:
        return out
    cost = cost_matrix(clusters, models, last_m or {})
    rows, cols = linear_sum_assignment(cost)
    owner: dict[int, int] = {}
    for r, c in zip(rows, cols, strict=True):
        if cost[r, c] < IMPOSSIBLE:
            out[r] = models[c].name
            owner[c] = r
    for i, c in enumerate(clusters):
        if out[i] is not None:
            continue
        for j, r in owner.items():
            if cost[i, j] >= IMPOSSIBLE:
                continue
            if _gap(c.p_world_m, clusters[r].p_world_m) > MERGE_REACH_M:
                continue
            both = np.vstack([c.p_world_m, clusters[r].p_world_m])
            ext = np.sort(both.max(axis=0) - both.min(axis=0))[::-1]
            if np.all(ext <= models[j].extents_m * 1.5 + SIZE_TOL_M):
                out[i] = models[j].name
                break
    return out


def _colour_cost(c: Cluster, m: ObjectModel) -> float:
    """Colour term of the pairing cost (see the module docstring); inf when impossible."""
    if m.hue_deg is None:
        return 0.0 if c.chromatic <= 0.5 else np.inf
    if c.hue_deg is None or c.chromatic < 0.5:
        return np.inf
    d = abs(c.hue_deg - m.hue_deg) % 360.0
    return min(d, 360.0 - d) / HUE_SCALE_DEG


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between two point sets (strided to ≤ 300 points each)."""
    a = a[:: max(1, len(a) // 300)]
    b = b[:: max(1, len(b) // 300)]
    d = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    return float(np.sqrt(d.min()))
