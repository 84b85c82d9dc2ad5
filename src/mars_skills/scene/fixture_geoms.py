"""The fixture map as boxes in the world, to tell which observed points lie on which fixture.

Every geom of every fixture (object that is not free), visual ones included (cameras see
them), becomes one box (a cylinder keeps its radius) posed by the scene map. A geom of a
jointed part, or of a part carried by one (a drawer's handle), is one box *swept* along its
slide axis over the declared joint range: a point lies on it if some joint value in the range
puts it inside. Hinged parts are approximated by copies at 4° steps of their range.

`label_points` gives each point the fixture it lies on, with two margins:
- core (`CORE_M`, 4 mm): inside the box grown by 4 mm → that fixture, whatever its colour
  (moving parts win over static ones here: a pressed button cap sinks into its housing);
- band (`BAND_M`, 15 mm): within 15 mm of the box → that fixture only if coloured like the
  box: like its core points in this frame (`observed_hue`, from 20 of them on) or else its
  declared colour (`like_declared`: a chromatic colour wants a chromatic point within
  `SAME_HUE_DEG` 20° of its hue; an achromatic one an achromatic or dark point; lights take
  any colour), so the bottom of a blue block on a desk stays with the block.
Depth noise of a few millimetres stays inside the band. Lengths in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mars_skills.scene.colors import ACHROMATIC_S, DARK_V, hsv
from mars_skills.scene.geometry import euler_matrix, pose
from mars_skills.scene.scene_map import SceneMap
from mars_skills.sim.scene_spec import SceneSpec

CORE_M = 0.004
BAND_M = 0.015
SAME_HUE_DEG = 20.0
CHROMATIC_S = 0.3
HINGE_STEP_RAD = math.radians(4.0)
MIN_SEEN_POINTS = 20
HUE_SAMPLE = 200  # core points (evenly strided) that give a box's observed hue


def declared_hue(rgb: np.ndarray) -> float:
    """Hue (deg) of a declared rgb (3,) in 0 … 1; NaN when achromatic (saturation < 0.3)."""
    h, s, _ = hsv(np.round(np.asarray(rgb, dtype=float).reshape(1, 3) * 255))
    return float(h[0]) if s[0] >= CHROMATIC_S else math.nan


def like_declared(hue_deg: float, h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N,) bool: points (hsv, (N,) each) coloured like a declared colour of hue `hue_deg`
    (NaN: achromatic), see the module docstring."""
    chroma = (s >= ACHROMATIC_S) & (v >= DARK_V)
    if math.isnan(hue_deg):
        return np.asarray(~chroma)
    d = np.abs(h - hue_deg) % 360.0
    return np.asarray(chroma & (np.minimum(d, 360.0 - d) <= SAME_HUE_DEG))


@dataclass(frozen=True)
class FixtureGeoms:
    """K boxes: `names` the fixtures, `owner` (K,) index into them; `R_world_geom` (K, 3, 3)
    and `t_world_geom` (K, 3) the box poses at joint 0; `half_m` (K, 3); `radius_m` (K,) > 0
    for a cylinder (radial test about its z); `axis_geom` (K, 3) the slide direction in the
    box frame (zero for a static box) and `travel` (K, 2) its value range (m); `hue_deg` (K,)
    declared hue (deg, NaN: achromatic); `any_colour` (K,) True for lights; `lo_m`, `hi_m`
    (K, 3) world bounds of each (swept) box grown by the band."""

    names: tuple[str, ...]
    owner: np.ndarray
    R_world_geom: np.ndarray
    t_world_geom: np.ndarray
    half_m: np.ndarray
    radius_m: np.ndarray
    axis_geom: np.ndarray
    travel: np.ndarray
    hue_deg: np.ndarray
    any_colour: np.ndarray
    lo_m: np.ndarray
    hi_m: np.ndarray

    @cached_property
    def moving(self) -> np.ndarray:
        """(K,) bool: the box moves with a joint (swept)."""
        return np.asarray(np.abs(self.axis_geom).sum(axis=1) > 0)

    @classmethod
    def of(cls, scene: SceneSpec, smap: SceneMap) -> FixtureGeoms:
        names: list[str] = []
        rows: list[tuple[int, np.ndarray, np.ndarray, float, np.ndarray, tuple[float, float]]] = []
        hues: list[float] = []
        light: list[bool] = []
        for obj in scene.objects:
            mo = smap.objects[obj.name]
            if mo.free:
                continue
            carrier = mo.articulation or (
                smap.objects[mo.carrier].articulation if mo.carrier else None
            )
            oi = len(names)
            names.append(obj.name)
            for g in obj.geoms:
                T_obj_geom = pose(g.pos, euler_matrix(g.euler_deg))
                half, radius = _half(g.shape, g.size)
                rgba = g.rgba if g.rgba is not None else obj.rgba
                poses: list[tuple[np.ndarray, np.ndarray, tuple[float, float]]] = []
                T = mo.T_rest @ T_obj_geom
                if carrier is None:
                    poses.append((T, np.zeros(3), (0.0, 0.0)))
                elif carrier.joint.type == "slide":
                    axis_g = T[:3, :3].T @ carrier.axis_world
                    poses.append((T, axis_g, carrier.range))
                else:
                    v_lo, v_hi = carrier.range
                    n = max(2, math.ceil((v_hi - v_lo) / HINGE_STEP_RAD) + 1)
                    inv_rest = np.linalg.inv(carrier.T_world_rest)
                    for v in np.linspace(v_lo, v_hi, n):
                        Tv = carrier.T_world_part(float(v)) @ inv_rest @ T
                        poses.append((Tv, np.zeros(3), (0.0, 0.0)))
                for Tg, axis_g, span in poses:
                    rows.append((oi, Tg, half, radius, axis_g, span))
                    hues.append(declared_hue(np.array(rgba[:3])))
                    light.append(mo.light is not None)
        K = len(rows)
        R = np.array([r[1][:3, :3] for r in rows]).reshape(K, 3, 3)
        t = np.array([r[1][:3, 3] for r in rows]).reshape(K, 3)
        half = np.array([r[2] for r in rows]).reshape(K, 3)
        axis = np.array([r[4] for r in rows]).reshape(K, 3)
        travel = np.array([r[5] for r in rows]).reshape(K, 2)
        lo, hi = _swept_bounds(R, t, half, axis, travel)
        return cls(
            names=tuple(names),
            owner=np.array([r[0] for r in rows], dtype=int),
            R_world_geom=R,
            t_world_geom=t,
            half_m=half,
            radius_m=np.array([r[3] for r in rows], dtype=float),
            axis_geom=axis,
            travel=travel,
            hue_deg=np.array(hues, dtype=float),
            any_colour=np.array(light, dtype=bool),
            lo_m=lo - BAND_M,
            hi_m=hi + BAND_M,
        )

    def margins(self, k: int, p_world_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((N,) in the core, (N,) in the band) of box `k` for points (N, 3)."""
        q = (p_world_m - self.t_world_geom[k]) @ self.R_world_geom[k]
        if self.moving[k]:
            return self._inside_q(k, q, CORE_M), self._inside_q(k, q, BAND_M)
        o = np.abs(q) - self.half_m[k]
        r = self.radius_m[k]
        if r > 0:
            e = np.maximum(np.sqrt(q[:, 0] ** 2 + q[:, 1] ** 2) - r, o[:, 2])
        else:
            e = np.maximum(np.maximum(o[:, 0], o[:, 1]), o[:, 2])
        return e <= CORE_M, e <= BAND_M

    def inside(self, k: int, p_world_m: np.ndarray, margin_m: float) -> np.ndarray:
        """(N,) bool: points (N, 3) inside box `k` grown by `margin_m`, at some joint value
        of its travel for a swept box."""
        return self._inside_q(
            k, (p_world_m - self.t_world_geom[k]) @ self.R_world_geom[k], margin_m
        )

    def _inside_q(self, k: int, q: np.ndarray, margin_m: float) -> np.ndarray:
        """`inside` of points already in box `k`'s frame, q (N, 3)."""
        h = self.half_m[k] + margin_m
        a, (v_lo, v_hi) = self.axis_geom[k], self.travel[k]
        r = self.radius_m[k]
        radial = r > 0 and abs(a[0]) < 1e-9 and abs(a[1]) < 1e-9
        ok = np.ones(len(q), dtype=bool)
        if radial:
            ok &= q[:, 0] ** 2 + q[:, 1] ** 2 <= (r + margin_m) ** 2
        lo = np.full(len(q), v_lo)
        hi = np.full(len(q), v_hi)
        for i in (2,) if radial else (0, 1, 2):
            if abs(a[i]) < 1e-9:
                ok &= np.abs(q[:, i]) <= h[i]
                continue
            e1, e2 = (q[:, i] - h[i]) / a[i], (q[:, i] + h[i]) / a[i]
            lo = np.maximum(lo, np.minimum(e1, e2))
            hi = np.minimum(hi, np.maximum(e1, e2))
        return np.asarray(ok & (lo <= hi))


def _half(shape: str, size: tuple[float, ...]) -> tuple[np.ndarray, float]:
    if shape == "box":
        return np.array(size[:3], dtype=float), 0.0
    if shape == "sphere":
        return np.full(3, size[0]), 0.0
    half_h = size[1] + (size[0] if shape == "capsule" else 0.0)
    return np.array([size[0], size[0], half_h]), float(size[0])


def _swept_bounds(
    R: np.ndarray, t: np.ndarray, half: np.ndarray, axis: np.ndarray, travel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) world min and max of each box over its travel."""
    ext = np.einsum("kij,kj->ki", np.abs(R), half)
    move = np.einsum("kij,kj->ki", R, axis)
    a, b = t + move * travel[:, :1], t + move * travel[:, 1:]
    return np.minimum(a, b) - ext, np.maximum(a, b) + ext


def label_points(geoms: FixtureGeoms, p_world_m: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """(N,) index into `geoms.names` of the fixture each point (N, 3) lies on, -1 for none
    (see the module docstring); `rgb` (N, 3) uint8 the points' colours.

    A box's candidates are one slice of the x-sorted points, cut to its grown y and z bounds.
    """
    n = len(p_world_m)
    if n == 0:
        return np.full(0, -1)
    order = np.argsort(p_world_m[:, 0])
    # sorted by x: each box's candidates are one contiguous slice (np.take: fast row gathers)
    ps = np.take(p_world_m, order, axis=0)
    xs, ys, zs = (np.ascontiguousarray(ps[:, i]) for i in range(3))  # contiguous: fast compares
    core = np.full(n, -1)  # in sorted order until the end
    band = np.full(n, -1)
    pending: list[tuple[int, np.ndarray, np.ndarray]] = []
    moving = geoms.moving
    # moving boxes last so that they overwrite static ones in the core
    starts = np.searchsorted(xs, geoms.lo_m[:, 0]).tolist()  # all boxes in one call
    ends = np.searchsorted(xs, geoms.hi_m[:, 0]).tolist()
    for k in sorted(range(len(geoms.owner)), key=lambda k: bool(moving[k])):
        i0, i1 = starts[k], ends[k]
        y, z = ys[i0:i1], zs[i0:i1]
        lo, hi = geoms.lo_m[k], geoms.hi_m[k]
        sel = (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])
        cand = np.flatnonzero(sel) + i0
        if len(cand) == 0:
            continue
        in_core, in_band = geoms.margins(k, np.take(ps, cand, axis=0))
        own = cand[in_core]
        core[own] = geoms.owner[k]
        pending.append((k, own[:: max(1, len(own) // HUE_SAMPLE)], cand[in_band & ~in_core]))
    out = np.full(n, -1)
    if not pending:
        return out
    rgb_s = np.take(rgb, order, axis=0)
    h, s, v = (np.zeros(n) for _ in range(3))
    todo = np.concatenate([np.concatenate([c, b]) for _, c, b in pending])
    h[todo], s[todo], v[todo] = hsv(np.take(rgb_s, todo, axis=0))
    for k, own, near in pending:
        near = near[(core[near] < 0) & (band[near] < 0)]
        if len(near) == 0:
            continue
        if not geoms.any_colour[k]:
            hue = observed_hue(h[own], s[own], v[own], float(geoms.hue_deg[k]))
            near = near[like_declared(hue, h[near], s[near], v[near])]
        band[near] = geoms.owner[k]
    out[order] = np.where(core >= 0, core, band)
    return out


def observed_hue(h: np.ndarray, s: np.ndarray, v: np.ndarray, declared_deg: float) -> float:
    """The hue (deg, NaN: achromatic) a fixture's box shows in this frame: that of its core
    points when there are at least `MIN_SEEN_POINTS` of them (rendering and lighting shift hue
    from the declared rgba: a tan table renders 20° yellower), else the declared one."""
    if len(h) < MIN_SEEN_POINTS:
        return declared_deg
    chroma = (s >= ACHROMATIC_S) & (v >= DARK_V)
    if chroma.mean() < 0.5:
        return math.nan
    a = np.radians(h[chroma])
    return float(np.degrees(np.arctan2(np.sin(a).sum(), np.cos(a).sum())) % 360.0)
