"""Scene-file geometry: each object's geoms as oriented boxes, its rest pose and joint motion.

This is the calibrated map a real lab keeps of its fixed furniture (desk, drawer, button): the
scene file's shapes and joint axes. Perception uses it for fixtures and articulation states;
the truth graph uses it with simulator poses. Every geom is modelled by its bounding box in its
own frame (a sphere by its cube, a cylinder by its square prism); signed distances use the
exact shape. Lengths in metres; transforms are (4, 4) homogeneous matrices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.sim.scene_spec import GeomSpec, JointSpec, ObjectSpec, SceneSpec

_UNIT_CORNERS = np.array(
    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float
)


def pose(pos_m: tuple[float, ...] | np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) transform from a position (3,) and rotation (3, 3) (default identity)."""
    T = np.eye(4)
    T[:3, 3] = pos_m
    if R is not None:
        T[:3, :3] = R
    return T


def euler_matrix(euler_deg: tuple[float, float, float]) -> np.ndarray:
    """(3, 3) rotation of extrinsic x-y-z Euler angles in degrees (the scene-file convention)."""
    return np.asarray(Rotation.from_euler("xyz", euler_deg, degrees=True).as_matrix())


def quat_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion (w, x, y, z)."""
    return np.asarray(Rotation.from_quat(quat_wxyz, scalar_first=True).as_matrix())


@dataclass(frozen=True)
class GeomShapes:
    """All geoms of one object in the object frame, stacked.

    T_object_geom (G, 4, 4); half_m (G, 3) half-extents of each geom's bounding box;
    shape (G,) 0 box, 1 sphere, 2 cylinder (capsules count as cylinders); radius_m, half_h_m
    (G,) for spheres/cylinders; collide (G,) bool.
    """

    T_object_geom: np.ndarray
    half_m: np.ndarray
    shape: np.ndarray
    radius_m: np.ndarray
    half_h_m: np.ndarray
    collide: np.ndarray

    def corners(self, T_world_object: np.ndarray, collide_only: bool = False) -> np.ndarray:
        """(8 G, 3) world corners of the geoms' bounding boxes."""
        keep = self.collide if collide_only and self.collide.any() else np.ones_like(self.collide)
        T = T_world_object @ self.T_object_geom[keep]
        local = _UNIT_CORNERS[None] * self.half_m[keep][:, None, :]
        pts = np.einsum("gij,gkj->gki", T[:, :3, :3], local) + T[:, None, :3, 3]
        return pts.reshape(-1, 3)

    def aabbs(self, T_world_object: np.ndarray, collide_only: bool = True) -> np.ndarray:
        """(G, 2, 3) world axis-aligned bounds (min, max) of each geom's bounding box."""
        keep = self.collide if collide_only and self.collide.any() else np.ones_like(self.collide)
        T = T_world_object @ self.T_object_geom[keep]
        c = T[:, :3, 3]
        h = np.einsum("gij,gj->gi", np.abs(T[:, :3, :3]), self.half_m[keep])
        return np.stack([c - h, c + h], axis=1)

    @cached_property
    def _stacked(self) -> tuple[np.ndarray, np.ndarray]:
        """q_g = R_gᵀ (p - t_g) for all geoms at once: p @ Rcat - bcat, (3, 3G) and (3G,)."""
        R = self.T_object_geom[:, :3, :3]
        Rcat = np.concatenate(list(R), axis=1)
        bcat = np.concatenate([self.T_object_geom[g, :3, 3] @ R[g] for g in range(len(R))])
        return Rcat, bcat

    @cached_property
    def _by_kind(self) -> list[tuple[int, np.ndarray]]:
        return [(int(k), np.flatnonzero(self.shape == k)) for k in np.unique(self.shape)]

    def distance(self, p_object_m: np.ndarray) -> np.ndarray:
        """(N,) unsigned distance of points (N, 3), in the object frame, to the nearest geom
        surface (exact for boxes, spheres and cylinders)."""
        dist = self._per_geom(p_object_m)[0]
        return dist[:, 0] if dist.shape[1] == 1 else np.asarray(dist.min(axis=1))

    def surface(
        self, p_object_m: np.ndarray, within_m: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """((N,) unsigned distance, (N, 3) outward unit normal of the nearest surface), both
        in the object frame, for points (N, 3) in the object frame. With `within_m`, points
        not nearer than that get a zero normal (a caller that truncates distances there does
        not need them; of several geoms, only the nearer points' normals are computed)."""
        dist, q = self._per_geom(p_object_m)
        if len(self.shape) == 1 and self.shape[0] == 0:  # one box: cheap normals for all
            d = dist[:, 0]
            normal = self._normals(q[:, 0], np.zeros(len(d), dtype=np.intp))
            if within_m is not None:
                normal[d >= within_m] = 0.0
            return d, normal
        if len(self.shape) == 1:
            d, best = dist[:, 0], np.zeros(len(dist), dtype=np.intp)
        else:
            best = dist.argmin(axis=1)
            d = dist[np.arange(len(dist)), best]
        if within_m is None:
            return d, self._normals(q[np.arange(len(d)), best], best)
        near = np.flatnonzero(d < within_m)
        normal = np.zeros((len(d), 3))
        if len(near):
            normal[near] = self._normals(q[near, best[near]], best[near])
        return d, normal

    def _per_geom(self, p_object_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((N, G) unsigned distance to each geom, (N, G, 3) points in each geom's frame)."""
        n_pts, G = len(p_object_m), len(self.shape)
        Rcat, bcat = self._stacked
        q = (p_object_m @ Rcat - bcat).reshape(n_pts, G, 3)
        dist = np.empty((n_pts, G))
        whole = len(self._by_kind) == 1  # one kind of geom: no need to gather its columns
        for kind, sel in self._by_kind:
            qs = q if whole else q[:, sel]
            if kind == 0:  # box: reductions over the size-3 axis are slow, so by component
                o = np.abs(qs) - (self.half_m if whole else self.half_m[sel])
                ox, oy, oz = o[..., 0], o[..., 1], o[..., 2]
                inside = np.minimum(np.maximum(np.maximum(ox, oy), oz), 0.0)
                p = np.maximum(o, 0.0)
                p *= p
                sd = inside + np.sqrt(p[..., 0] + p[..., 1] + p[..., 2])
                np.abs(sd, out=sd)
                if whole:
                    dist = sd
                else:
                    dist[:, sel] = sd
                continue
            x, y, z = np.abs(qs[..., 0]), np.abs(qs[..., 1]), np.abs(qs[..., 2])
            if kind == 1:
                sd = np.sqrt(x * x + y * y + z * z) - self.radius_m[sel]
            else:
                dr = np.hypot(x, y) - self.radius_m[sel]
                dz = z - self.half_h_m[sel]
                sd = np.minimum(np.maximum(dr, dz), 0.0) + np.hypot(
                    np.maximum(dr, 0.0), np.maximum(dz, 0.0)
                )
            if whole:
                dist = np.abs(sd)
            else:
                dist[:, sel] = np.abs(sd)
        return dist, q

    @cached_property
    def _face_normals(self) -> np.ndarray:
        """(3 G, 3) row 3 g + k: column k of geom g's rotation, its +k face's normal."""
        return np.ascontiguousarray(self.T_object_geom[:, :3, :3].transpose(0, 2, 1)).reshape(-1, 3)

    def _normals(self, q: np.ndarray, geom: np.ndarray) -> np.ndarray:
        """(N, 3) object-frame outward normals at geom-frame points q (N, 3) of geoms (N,)."""
        single = len(self.shape) == 1  # one geom: broadcast its numbers, no gathers
        kinds = {kind for kind, _ in self._by_kind}
        if kinds == {0}:
            k, sign_k = self._box_faces(q, geom)
            # R (±e_k) is ±(column k of R), the matrix product's numbers without its cost
            return np.asarray(self._face_normals[k if single else 3 * geom + k] * sign_k[:, None])
        rows = np.arange(len(q))
        kind = self.shape[geom][:, None]
        n_local = np.zeros_like(q)
        if 0 in kinds:
            k, sign_k = self._box_faces(q, geom)
            n_box = np.zeros_like(q)
            n_box[rows, k] = sign_k
            n_local = np.where(kind == 0, n_box, n_local)
        if 1 in kinds:
            n_sph = q / np.maximum(np.sqrt((q * q).sum(axis=1)), 1e-12)[:, None]
            n_local = np.where(kind == 1, n_sph, n_local)
        if 2 in kinds:
            rho = np.maximum(np.hypot(q[:, 0], q[:, 1]), 1e-12)
            radial = (rho - self.radius_m[geom]) > (np.abs(q[:, 2]) - self.half_h_m[geom])
            n_cyl = np.zeros_like(q)
            n_cyl[:, 0] = np.where(radial, q[:, 0] / rho, 0.0)
            n_cyl[:, 1] = np.where(radial, q[:, 1] / rho, 0.0)
            n_cyl[:, 2] = np.where(radial, 0.0, np.where(q[:, 2] >= 0, 1.0, -1.0))
            n_local = np.where(kind == 2, n_cyl, n_local)
        return np.einsum("nij,nj->ni", self.T_object_geom[geom, :3, :3], n_local)

    def _box_faces(self, q: np.ndarray, geom: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((N,) axis k of the box face nearest each geom-frame point q (N, 3) of geoms (N,),
        (N,) ±1 the side of q on that axis)."""
        half = self.half_m if len(self.shape) == 1 else self.half_m[geom]
        k = (np.abs(q) - half).argmax(axis=1)
        q_k = np.take_along_axis(q, k[:, None], axis=1)[:, 0]
        return k, np.where(q_k >= 0, 1.0, -1.0)


def _half_extents(g: GeomSpec) -> tuple[tuple[float, float, float], int, float, float]:
    s = g.size
    if g.shape == "box":
        return (s[0], s[1], s[2]), 0, 0.0, 0.0
    if g.shape == "sphere":
        return (s[0], s[0], s[0]), 1, s[0], 0.0
    half_h = s[1] + (s[0] if g.shape == "capsule" else 0.0)
    return (s[0], s[0], half_h), 2, s[0], half_h


def geom_shapes(obj: ObjectSpec) -> GeomShapes:
    """The object's geoms as `GeomShapes` in the object frame."""
    T, half, shape, radius, half_h, collide = [], [], [], [], [], []
    for g in obj.geoms:
        h, kind, r, hh = _half_extents(g)
        T.append(pose(g.pos, euler_matrix(g.euler_deg)))
        half.append(h)
        shape.append(kind)
        radius.append(r)
        half_h.append(hh)
        collide.append(g.collide)
    return GeomShapes(
        T_object_geom=np.array(T),
        half_m=np.array(half, dtype=float),
        shape=np.array(shape),
        radius_m=np.array(radius, dtype=float),
        half_h_m=np.array(half_h, dtype=float),
        collide=np.array(collide, dtype=bool),
    )


def model_box(shapes: GeomShapes) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), extents (3,)) of the object's bounds in its own frame (m)."""
    pts = shapes.corners(np.eye(4), collide_only=True)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, hi - lo


def joint_motion(joint: JointSpec, value: float) -> np.ndarray:
    """(4, 4) `T_rest_moved` in the object frame: slide `value` m along the axis, or turn
    `value` rad about it (MuJoCo's joint convention: axis in the body frame, at its origin)."""
    axis = np.asarray(joint.axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    if joint.type == "slide":
        return pose(axis * value)
    return pose(np.zeros(3), np.asarray(Rotation.from_rotvec(axis * value).as_matrix()))


def joint_range(joint: JointSpec) -> tuple[float, float]:
    """Joint range in metres (slide) or radians (hinge)."""
    lo, hi = joint.range
    if joint.type == "hinge":
        return math.radians(lo), math.radians(hi)
    return float(lo), float(hi)


def rest_pose(scene: SceneSpec, name: str) -> np.ndarray:
    """(4, 4) `T_world_object` of an object with every joint on its chain at 0 (free objects:
    their nominal pose from the file, before randomization)."""
    obj = scene.object(name)
    T = pose(obj.pos, euler_matrix(obj.euler_deg))
    while obj.parent is not None:
        obj = scene.object(obj.parent)
        T = pose(obj.pos, euler_matrix(obj.euler_deg)) @ T
    return T
