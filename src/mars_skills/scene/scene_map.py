"""What the scene file tells perception: per object its label, colour, shape and role.

Fixtures (objects that are not free) are the lab's calibrated map: their geometry is known and
only their articulation is estimated. Free objects have a known shape (like a CAD model of each
task object), posed on the observed points. Roots (objects without a parent) are the subjects
of spatial relations; parts (a drawer of the desk) are only their objects.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mars_skills.scene.articulation import (
    ArticulatedPart,
    LightModel,
    articulated_parts,
    light_models,
)
from mars_skills.scene.boxes import YawBox, fit_yaw_box
from mars_skills.scene.geometry import GeomShapes, geom_shapes, model_box, rest_pose
from mars_skills.sim.scene_spec import SceneSpec


def base_pose(scene: SceneSpec, robot: str) -> np.ndarray:
    """(4, 4) `T_world_base` of `robot` in `scene` (its placement: position and yaw)."""
    place = scene.robot.placement(robot)
    yaw = math.radians(place.yaw_deg)
    T = np.eye(4)
    T[:3, 3] = place.pos
    T[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    return T


@dataclass(frozen=True)
class MapObject:
    """One scene object: `model_extents_m` (3,) its bounds in its own frame; `rest_box` and
    `rest_parts` (P, 2, 3) its box and solid-part bounds at its rest pose."""

    name: str
    label: str
    color: str
    free: bool
    subject: bool
    shapes: GeomShapes
    model_extents_m: np.ndarray
    rest_box: YawBox
    rest_parts: np.ndarray
    articulation: ArticulatedPart | None
    light: LightModel | None
    T_rest: np.ndarray  # (4, 4) pose with every joint on its chain at 0
    carrier: str | None = None  # the jointed ancestor it moves with (a drawer's handle)
    aliases: tuple[str, ...] = ()  # the scene file's other names for it

    def geometry_carried(self, carrier: ArticulatedPart, value: float) -> tuple[YawBox, np.ndarray]:
        """Geometry when the jointed ancestor `carrier` is displaced by `value` (m or rad)."""
        if carrier.joint.type == "slide":  # a pure translation: no refit needed
            return self.geometry_slid(carrier.axis_world * value)
        T = carrier.T_world_part(value) @ np.linalg.inv(carrier.T_world_rest) @ self.T_rest
        return self.geometry_at(T)

    def geometry_slid(self, d_world_m: np.ndarray) -> tuple[YawBox, np.ndarray]:
        """(box, parts (P, 2, 3)) of the object at rest translated by `d_world_m` (3,): the
        same as `geometry_at` of the translated pose, without refitting the box."""
        d = np.asarray(d_world_m, dtype=float)
        box = YawBox(self.rest_box.center_m + d, self.rest_box.extents_m, self.rest_box.yaw_rad)
        return box, self.rest_parts + d

    def geometry_at(self, T_world_object: np.ndarray) -> tuple[YawBox, np.ndarray]:
        """(box, parts (P, 2, 3)) of the object at world pose `T_world_object` (4, 4)."""
        return fit_yaw_box(self.shapes.corners(T_world_object, collide_only=True)), (
            self.shapes.aabbs(T_world_object)
        )

    def caption(self, extents_m: np.ndarray | tuple[float, ...]) -> str:
        return caption_words(self.label, self.color, extents_m)

    def moved(self, T_offset: np.ndarray) -> MapObject:
        """This object with its rest pose (and joint frame) moved by the world transform
        `T_offset` (4, 4): `T_rest' = T_offset @ T_rest`."""
        T_rest = T_offset @ self.T_rest
        art = self.articulation
        if art is not None:
            art = dataclasses.replace(
                art,
                T_world_rest=T_offset @ art.T_world_rest,
                axis_world=T_offset[:3, :3] @ art.axis_world,
            )
        return dataclasses.replace(
            self,
            T_rest=T_rest,
            rest_box=fit_yaw_box(self.shapes.corners(T_rest, collide_only=True)),
            rest_parts=self.shapes.aabbs(T_rest),
            articulation=art,
        )


def size_word(extents_m: np.ndarray | tuple[float, ...]) -> str:
    """ "small" under 6 cm, "large" over 30 cm (largest side), else ""."""
    biggest = float(max(extents_m))
    return "small" if biggest < 0.06 else "large" if biggest > 0.3 else ""


def caption_words(label: str, color: str, extents_m: np.ndarray | tuple[float, ...]) -> str:
    """Size, colour and class words: "small red block" (a VLM may replace captions later)."""
    words = [size_word(extents_m), color if color not in label else "", label]
    return " ".join(w for w in words if w)


@dataclass(frozen=True)
class SceneMap:
    """All objects of a scene by name, with the robot base pose `T_world_base` (4, 4)."""

    objects: dict[str, MapObject]
    T_world_base: np.ndarray

    @classmethod
    def of(cls, scene: SceneSpec, T_world_base: np.ndarray) -> SceneMap:
        arts = articulated_parts(scene, T_world_base)
        lights = light_models(scene)
        objects = {}
        for o in scene.objects:
            shapes = geom_shapes(o)
            _, ext = model_box(shapes)
            T_rest = rest_pose(scene, o.name)
            box = fit_yaw_box(shapes.corners(T_rest, collide_only=True))
            objects[o.name] = MapObject(
                name=o.name,
                label=o.label or o.name,
                color=o.color,
                free=o.free,
                subject=o.parent is None,
                shapes=shapes,
                model_extents_m=ext,
                rest_box=box,
                rest_parts=shapes.aabbs(T_rest),
                articulation=arts.get(o.name),
                light=lights.get(o.name),
                T_rest=T_rest,
                carrier=None if o.joint else scene.jointed_ancestor(o.name),
                aliases=o.aliases,
            )
        return cls(objects, T_world_base)

    def shifted(self, T_offset: np.ndarray) -> SceneMap:
        """The map with every fixture (not free) moved by the world transform `T_offset`
        (4, 4): the fixture map posed where perception estimated it (`map_offset.py`). Free
        objects, whose nominal pose nobody uses, and the robot base stay."""
        return SceneMap(
            {k: o if o.free else o.moved(T_offset) for k, o in self.objects.items()},
            self.T_world_base,
        )
