"""Articulation and light states from what the cameras see, against a calibrated map.

A jointed part is known from the scene file: its shape, its pose with the joint at 0 and its
joint axis. Its displacement is the value that best lays the part's shape onto its observed
points (1-D search, mean point-to-surface distance truncated at 1 cm). A light's state is the
declared colour (on or off) closest in direction to the median colour of its pixels. Simulator
joints and indicator flags are never read here.

What kind of mechanism a part is follows from its declaration alone, never from its name or
label (`mechanism_kind`): a part that drives a "toggle" indicator is a button, one that drives a
"level" indicator a switch; otherwise a slide within 30° of horizontal is a drawer when it moves
mostly along the robot base's forward/backward axis (base x), a sliding door when mostly along
its left/right axis (base y); any other joint is a plain slide or hinge.

State predicates (the same functions label the truth graph):
- drawer: `is_open` when pulled out more than half its range, else `is_closed`;
- sliding door: `is_left` when it stands left of the middle of its travel as seen by the robot
  (the base's +y), else `is_right`;
- button: `is_pressed` past its indicator's threshold;
- switch: none of its own (the light it drives says `is_on` / `is_off`);
- light: `is_on` / `is_off`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.scene.geometry import (
    GeomShapes,
    geom_shapes,
    joint_motion,
    joint_range,
    model_box,
    rest_pose,
)
from mars_skills.scene.graph import ArticulationKind, ArticulationState, LightState
from mars_skills.scene.lifting import median_rows
from mars_skills.scene.relation import StatePredicate
from mars_skills.sim.scene_spec import IndicatorSpec, JointSpec, SceneSpec

JointType = Literal["slide", "hinge"]
IndicatorMode = Literal["toggle", "level"]

MAX_POINTS = 64  # points used per fit (evenly strided subsample)
TRUNCATE_M = 0.01
MIN_POINTS = 8
SAME_HUE_RAD = 0.15  # declared on/off colours closer than this differ only in brightness
HORIZONTAL_MAX_SIN = 0.5  # a slide axis within 30° of the horizontal plane moves horizontally
SIDEWAYS_MIN = 1e-6  # |axis · base y| below this: the part moves neither left nor right
HANDLE_MIN_M = 0.005  # a handle's thinnest side: thicker than a label or a sticker
HANDLE_MAX_M = 0.085  # a handle's cross-section (second-smallest side) fits between the fingers


@dataclass(frozen=True)
class ArticulatedPart:
    """A jointed object of the map. `T_world_rest` (4, 4) its pose at joint 0; `axis_world`
    (3,) unit direction of its joint axis in the world (slide: of motion as the value grows);
    `left_sign` +1 when increasing the joint moves it toward the robot's left, -1 right, 0
    neither; `threshold` where its state label flips (m or rad); `handle` the part to take it
    by (one without a joint that moves with it), `drives` the object of the light it drives
    (None without either)."""

    name: str
    kind: ArticulationKind
    joint: JointSpec
    shapes: GeomShapes
    T_world_rest: np.ndarray
    range: tuple[float, float]
    threshold: float
    left_sign: float
    axis_world: np.ndarray
    handle: str | None = None
    drives: str | None = None

    @cached_property
    def joint_axis(self) -> np.ndarray:
        """(3,) unit joint axis in the part's own frame (read-only)."""
        axis = np.asarray(self.joint.axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        axis.flags.writeable = False
        return axis

    def T_world_part(self, value: float) -> np.ndarray:
        return self.T_world_rest @ joint_motion(self.joint, value)

    def state(
        self, value: float, residual_m: float = 0.0, point_count: int = 0
    ) -> ArticulationState:
        """The graph's state of this part at displacement `value` (m or rad): its predicates
        and what the declaration says (kind, axis, handle, the light it drives)."""
        a = self.axis_world
        return ArticulationState(
            kind=self.kind,
            value=value,
            range=self.range,
            labels=self.labels(value),
            residual_m=residual_m,
            point_count=point_count,
            axis_world=(float(a[0]), float(a[1]), float(a[2])),
            left_sign=self.left_sign,
            handle=self.handle,
            drives=self.drives,
        )

    def labels(self, value: float) -> tuple[StatePredicate, ...]:
        """State predicates that hold at displacement `value`."""
        if self.kind == "pull_out":
            return ("is_open",) if value > self.threshold else ("is_closed",)
        if self.kind == "side_slide":
            return ("is_left",) if (value - self.threshold) * self.left_sign > 0 else ("is_right",)
        if self.kind == "push_toggle":
            return ("is_pressed",) if value > self.threshold else ()
        return ()


def mechanism_kind(
    joint_type: JointType,
    axis_world: np.ndarray,
    T_world_base: np.ndarray,
    indicator_mode: IndicatorMode | None = None,
) -> ArticulationKind:
    """The kind of a jointed part from its declaration: the joint's type, its unit axis in
    the world (3,), the robot base pose (4, 4; base x = forward, base y = left) and the mode
    of the indicator it drives, if any (see the module docstring)."""
    if indicator_mode == "toggle":
        return "push_toggle"
    if indicator_mode == "level":
        return "level_toggle"
    if joint_type == "slide" and abs(float(axis_world[2])) < HORIZONTAL_MAX_SIN:
        forward = abs(float(axis_world @ T_world_base[:3, 0]))
        sideways = abs(float(axis_world @ T_world_base[:3, 1]))
        return "pull_out" if forward >= sideways else "side_slide"
    return joint_type


def _handle_rank(extents_m: np.ndarray) -> tuple[bool, float]:
    """How well a part serves as a handle, larger is better. A hand closes around a handle:
    its thinnest side is more than a sticker's and its cross-section fits between the
    fingers (those come first); among those the longest offers the most places to grip."""
    thin, mid, long = sorted(float(e) for e in extents_m)
    return (thin >= HANDLE_MIN_M and mid <= HANDLE_MAX_M, long)


def _handles(scene: SceneSpec) -> dict[str, str]:
    """Jointed part name -> its handle: of the parts without a joint of their own that move
    with it, the best by `_handle_rank` (the first in file order on a tie)."""
    best: dict[str, tuple[tuple[bool, float], str]] = {}
    for obj in scene.objects:
        carrier = None if obj.joint else scene.jointed_ancestor(obj.name)
        if carrier is None:
            continue
        rank = _handle_rank(model_box(geom_shapes(obj))[1])
        if carrier not in best or rank > best[carrier][0]:
            best[carrier] = (rank, obj.name)
    return {k: name for k, (_, name) in best.items()}


def articulated_parts(scene: SceneSpec, T_world_base: np.ndarray) -> dict[str, ArticulatedPart]:
    """Every jointed object of the scene as an `ArticulatedPart`, by name."""
    left_world = T_world_base[:3, 1]
    driven: dict[str, IndicatorSpec] = {}
    for light in scene.indicators:  # a part driving several lights: the first one declared
        driven.setdefault(light.driver, light)
    handles = _handles(scene)
    parts = {}
    for obj in scene.objects:
        if obj.joint is None:
            continue
        lo, hi = joint_range(obj.joint)
        ind = driven.get(obj.name)
        T_rest = rest_pose(scene, obj.name)
        axis = T_rest[:3, :3] @ np.asarray(obj.joint.axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        kind = mechanism_kind(obj.joint.type, axis, T_world_base, ind.mode if ind else None)
        sideways = float(axis @ left_world)
        parts[obj.name] = ArticulatedPart(
            name=obj.name,
            kind=kind,
            joint=obj.joint,
            shapes=geom_shapes(obj),
            T_world_rest=T_rest,
            range=(lo, hi),
            threshold=float(ind.threshold if ind is not None else (lo + hi) / 2),
            left_sign=float(np.sign(sideways)) if abs(sideways) > SIDEWAYS_MIN else 0.0,
            axis_world=axis,
            handle=handles.get(obj.name),
            drives=ind.object if ind is not None else None,
        )
    return parts


def _hinge_rotations(part: ArticulatedPart, values: np.ndarray) -> np.ndarray:
    """(V, 3, 3) rotations of a hinge at each joint value (V,), as `joint_motion` gives
    them one by one (one vectorized `Rotation` call instead of V)."""
    axis = part.joint_axis
    return np.asarray(Rotation.from_rotvec(axis[None] * values[:, None]).as_matrix())


def _points_at(part: ArticulatedPart, p_rest: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(V, N, 3) rest-frame points expressed in the part frame at each joint value."""
    if part.joint.type == "slide":
        return p_rest[None] - values[:, None, None] * part.joint_axis
    return np.stack([p_rest @ R for R in _hinge_rotations(part, values)])


def _cost(
    part: ArticulatedPart, p_rest: np.ndarray, v_rest: np.ndarray | None, values: np.ndarray
) -> np.ndarray:
    """(V,) mean point cost at each joint value (V,): the distance to the part's surface,
    truncated at 1 cm — and, when the camera → point rays `v_rest` (N, 3) are given, the
    full 1 cm where that surface faces away from the camera (a point cannot have been seen
    on a back face; this picks the right basin, e.g. a button cap's top, not its bottom)."""
    n = len(p_rest)
    p_obj = _points_at(part, p_rest, values).reshape(-1, 3)
    if v_rest is None:
        d = np.minimum(part.shapes.distance(p_obj), TRUNCATE_M).reshape(len(values), n)
        return np.asarray(d.mean(axis=1))
    d, normal = part.shapes.surface(p_obj, within_m=TRUNCATE_M)  # farther: cost 1 cm anyway
    d = np.minimum(d, TRUNCATE_M).reshape(len(values), n)
    normal = normal.reshape(len(values), n, 3)
    if part.joint.type == "slide":
        back = np.einsum("vnk,nk->vn", normal, v_rest) > 0
    else:
        v_obj = np.stack([v_rest @ R for R in _hinge_rotations(part, values)])
        back = np.einsum("vnk,vnk->vn", normal, v_obj) > 0
    return np.asarray(np.where(back, TRUNCATE_M, d).mean(axis=1))


@lru_cache(maxsize=64)
def _offsets(step: float) -> np.ndarray:
    """`np.linspace(-step, step, 11)`, the refinement grid about a best value (the same few
    steps every fit; read-only)."""
    out = np.linspace(-step, step, 11)
    out.flags.writeable = False
    return out


def estimate_articulation(
    part: ArticulatedPart, points_m: np.ndarray, p_world_camera_m: np.ndarray | None = None
) -> ArticulationState | None:
    """Displacement of `part` from its observed world points (N, 3) (None below 8 points);
    `p_world_camera_m` (N, 3): the position of the camera that saw each point, which rules
    out fits that put points on faces turned away from their camera.

    Coarse grid (2 cm or 4°) over the range plus a margin refined
    five-fold three times around the best value (to 0.16 mm or 0.03°); clipped to the range.
    """
    if len(points_m) < MIN_POINTS:
        return None
    step = max(1, len(points_m) // MAX_POINTS)
    pts = points_m[::step]
    R_inv = part.T_world_rest[:3, :3].T
    p_rest = (pts - part.T_world_rest[:3, 3]) @ R_inv.T
    v_rest = None
    if p_world_camera_m is not None:
        v_rest = (pts - p_world_camera_m[::step]) @ R_inv.T
    lo, hi = part.range
    step_v = 0.02 if part.joint.type == "slide" else np.radians(4.0)
    grid = np.arange(lo - step_v / 2, hi + step_v, step_v)
    best = float(grid[int(np.argmin(_cost(part, p_rest, v_rest, grid)))])
    for level in range(3):  # refine five-fold thrice: 4, 0.8, 0.16 mm (0.8°, 0.16°, 0.03°)
        grid = best + _offsets(step_v)
        rays = v_rest if level == 0 else None  # the basin is chosen; plain distance is enough
        best = float(grid[int(np.argmin(_cost(part, p_rest, rays, grid)))])
        step_v /= 5
    value = min(max(best, lo), hi)
    p_obj = _points_at(part, p_rest, np.array([value]))[0]
    residual = float(median_rows(part.shapes.distance(p_obj)))
    return part.state(value, residual, len(points_m))


@dataclass(frozen=True)
class LightModel:
    """A light of the map: its object, and the declared on/off colours (rgb 0 … 1)."""

    name: str
    object: str
    on_rgb: np.ndarray
    off_rgb: np.ndarray


def light_models(scene: SceneSpec) -> dict[str, LightModel]:
    """Lights by the name of the object that shows them."""
    return {
        i.object: LightModel(i.name, i.object, np.array(i.on_rgba[:3]), np.array(i.off_rgba[:3]))
        for i in scene.indicators
    }


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na < 1e-9 or nb < 1e-9:
        return float(np.pi / 2)
    return float(np.arccos(np.clip(a @ b / (na * nb), -1.0, 1.0)))


def estimate_light(model: LightModel, rgb: np.ndarray) -> LightState | None:
    """On/off from the light's pixels (N, 3) uint8; None below 8 pixels.

    Chooses the declared colour whose direction in RGB space is closest to the median pixel
    colour (shading scales brightness, not direction). When the two declared colours share a
    direction, brightness decides: on if brighter than the mean of the two declared colours
    at 80 % shading.
    """
    if len(rgb) < MIN_POINTS:
        return None
    obs = median_rows(rgb.astype(float)) / 255.0
    if _angle(model.on_rgb, model.off_rgb) < SAME_HUE_RAD:
        b_on, b_off = float(np.linalg.norm(model.on_rgb)), float(np.linalg.norm(model.off_rgb))
        mid, b_obs = 0.8 * (b_on + b_off) / 2, float(np.linalg.norm(obs))
        on = (b_obs > mid) == (b_on > b_off)
        conf = min(1.0, abs(b_obs - mid) / max(mid, 1e-6))
    else:
        a_on, a_off = _angle(obs, model.on_rgb), _angle(obs, model.off_rgb)
        on = a_on < a_off
        conf = float(abs(a_off - a_on) / max(a_on + a_off, 1e-9))
    return LightState(on=on, rgb=(float(obs[0]), float(obs[1]), float(obs[2])), confidence=conf)
