"""The declarative scene format: what a scene file (TOML) may say, validated by pydantic.

A scene is a list of objects (each a rigid body made of primitive geoms, optionally free, or
jointed to a parent object), indicators (lights driven by a button or switch), cameras, the
robot's base placement, and tasks (a goal in the predicate language of
`mars_skills.sim.tasks.predicates`, and the state to start from). Lengths are metres, angles
degrees, masses kilograms. Geom `size` follows MuJoCo's convention (half-extents for boxes,
radius and half-height for cylinders).

A user writes a new scene as a file of this format and passes its path wherever a scene name is
accepted; no library code changes. `mars_skills.sim.scene_loader` loads and reports errors.
Every field is described in docs/scene-format.md (in the mars-skills repository).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from mars_skills.sim.noise import NOISE_PRESETS
from mars_skills.sim.tasks.predicates import GoalSpec

Vec3 = tuple[float, float, float]
Rgba = tuple[float, float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class GeomSpec(_Strict):
    """One primitive shape of an object, in the object's frame."""

    shape: Literal["box", "sphere", "cylinder", "capsule"]
    size: tuple[float, ...] = Field(
        description="MuJoCo size: box half-extents (3), sphere (1), "
        "cylinder/capsule radius and half-height (2)"
    )
    pos: Vec3 = (0.0, 0.0, 0.0)
    euler_deg: Vec3 = (0.0, 0.0, 0.0)
    rgba: Rgba | None = None  # default: the object's rgba
    collide: bool = True
    friction: float | None = None  # sliding friction; default: the object's

    @model_validator(mode="after")
    def _size_matches_shape(self) -> GeomSpec:
        need = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2}[self.shape]
        if len(self.size) != need:
            raise ValueError(f"a {self.shape} needs {need} size values, got {len(self.size)}")
        if any(s <= 0 for s in self.size):
            raise ValueError(f"size values must be positive, got {list(self.size)}")
        return self


class JointSpec(_Strict):
    """The joint that connects an articulated object to its parent (a drawer's slide, a door)."""

    type: Literal["slide", "hinge"]
    axis: Vec3
    range: tuple[float, float]  # metres (slide) or degrees (hinge)
    damping: float = 1.0
    frictionloss: float = 0.0  # dry friction [N or N·m]: keeps a door where it is pushed
    stiffness: float = 0.0  # spring [N/m or N·m/rad] pulling towards `spring_ref`
    spring_ref: float = 0.0
    armature: float = 0.01
    init: float = 0.0  # initial displacement
    init_choices: tuple[float, ...] = ()  # when given, reset draws one of these per seed

    @model_validator(mode="after")
    def _range_ordered(self) -> JointSpec:
        lo, hi = self.range
        if lo >= hi:
            raise ValueError(f"range must be [low, high] with low < high, got {list(self.range)}")
        for v in (self.init, *self.init_choices):
            if not lo <= v <= hi:
                raise ValueError(f"initial displacement {v} is outside range {list(self.range)}")
        return self


class Randomization(_Strict):
    """Uniform ranges added to a free object's initial pose at reset, per seed."""

    dx: tuple[float, float] = (0.0, 0.0)
    dy: tuple[float, float] = (0.0, 0.0)
    dyaw_deg: tuple[float, float] = (0.0, 0.0)


class ObjectSpec(_Strict):
    """A rigid object. `parent` makes it a part of another object (fixed, or jointed by `joint`)."""

    name: str
    label: str = ""  # semantic class ("cup", "drawer"); default: the name
    aliases: tuple[str, ...] = ()  # other English names of this very object ("cabinet door")
    color: str = ""  # colour word for captions ("red"); default: none
    pos: Vec3 = (0.0, 0.0, 0.0)  # in the parent's frame (world when no parent)
    euler_deg: Vec3 = (0.0, 0.0, 0.0)
    free: bool = False  # a free body (6 DOF) that can be picked, pushed, dropped
    parent: str | None = None
    joint: JointSpec | None = None
    mass: float | None = None  # kg; default from geom volumes at density 1000
    rgba: Rgba = (0.6, 0.6, 0.6, 1.0)
    friction: float = 0.8
    geoms: tuple[GeomSpec, ...]
    randomize: Randomization | None = None

    @field_validator("name")
    @classmethod
    def _plain_name(cls, v: str) -> str:
        if not v or not all(c.isalnum() or c in "_-" for c in v):
            raise ValueError(f"object names use letters, digits, '_' and '-', got {v!r}")
        if v == "robot":
            raise ValueError("'robot' is reserved for the arm")
        return v

    @field_validator("aliases")
    @classmethod
    def _plain_aliases(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        """Aliases are matched against words: lower-case, single-spaced, none empty."""
        out = tuple(" ".join(a.split()).lower() for a in v)
        if not all(out):
            raise ValueError(f"aliases must be non-empty words or phrases, got {list(v)}")
        return out

    @model_validator(mode="after")
    def _consistent(self) -> ObjectSpec:
        if not self.geoms:
            raise ValueError("an object needs at least one geom")
        if self.free and (self.parent or self.joint):
            raise ValueError("a free object has no parent and no joint")
        if self.joint and not self.parent:
            raise ValueError("a jointed object needs a parent")
        if self.randomize and not self.free:
            raise ValueError("only free objects can be randomized")
        return self


class IndicatorSpec(_Strict):
    """A light whose on/off state follows an articulated driver, shown by its object's colour.

    mode "toggle": flips on each rising edge of the driver passing `threshold` (a push button);
    mode "level": on exactly while the driver is past `threshold` (a switch lever).
    """

    name: str
    object: str  # the object whose geoms light up
    driver: str  # the jointed object that drives it
    mode: Literal["toggle", "level"]
    threshold: float
    on_rgba: Rgba
    off_rgba: Rgba
    init_choices: tuple[bool, ...] = (False,)


class CameraSpec(_Strict):
    """A static RGB-D camera looking from `pos` at `target`."""

    name: str
    pos: Vec3
    target: Vec3
    up: Vec3 = (0.0, 0.0, 1.0)
    fovy_deg: float = 45.0
    width: int = 320
    height: int = 240


class SensorsSpec(_Strict):
    """How far the scene's sensors and map are from the truth (`mars_skills.sim.noise`): a
    preset, and optional overrides of its figures. A caller's choice (`--noise`) replaces
    `noise`; the overrides refine every preset but `none`."""

    noise: str = "none"
    depth_sigma_m: float | None = Field(None, ge=0)
    depth_sigma_per_m2: float | None = Field(None, ge=0)
    edge_jump_per_m: float | None = Field(None, gt=0)
    edge_min_step_m: float | None = Field(None, ge=0)
    edge_hole_prob: float | None = Field(None, ge=0, le=1)
    dropout_prob: float | None = Field(None, ge=0, le=1)
    rgb_sigma: float | None = Field(None, ge=0)
    calibration_sigma_m: float | None = Field(None, ge=0)
    calibration_max_m: float | None = Field(None, ge=0)
    calibration_sigma_deg: float | None = Field(None, ge=0)
    calibration_max_deg: float | None = Field(None, ge=0, le=10)
    fixture_shift_m: float | None = Field(None, ge=0, le=0.2)
    fixture_yaw_deg: float | None = Field(None, ge=0, le=10)

    @field_validator("noise")
    @classmethod
    def _known_preset(cls, v: str) -> str:
        if v not in NOISE_PRESETS:
            raise ValueError(
                f"unknown noise preset {v!r}; valid: {', '.join(sorted(NOISE_PRESETS))}"
            )
        return v

    def overrides(self) -> dict[str, float]:
        """The figures the file sets, by `SensorNoise` field name."""
        return {k: v for k, v in self.model_dump(exclude={"noise"}).items() if v is not None}


class RobotPlacement(_Strict):
    """Where the arm's base stands; per-robot overrides for arms of different reach."""

    pos: Vec3
    yaw_deg: float = 0.0


class RobotSection(_Strict):
    default: str
    base: RobotPlacement
    per_robot: dict[str, RobotPlacement] = Field(default_factory=dict)

    def placement(self, robot: str) -> RobotPlacement:
        return self.per_robot.get(robot, self.base)


class TaskSpec(_Strict):
    """A task of the scene: what "done" means (`goal`, judged on simulator ground truth) and the
    state set after every reset before it begins (`start`)."""

    name: str
    description: str = ""
    goal: GoalSpec
    start: dict[str, bool | float | str] = Field(default_factory=dict)
    tags: tuple[str, ...] = ()

    @field_validator("name")
    @classmethod
    def _plain_name(cls, v: str) -> str:
        if not v or not all(c.isalnum() or c in "_-" for c in v):
            raise ValueError(f"task names use letters, digits, '_' and '-', got {v!r}")
        return v


class SceneSpec(_Strict):
    """A whole scene file."""

    schema_version: Literal[1] = 1
    name: str
    description: str = ""
    timestep_s: float = Field(0.002, gt=0, le=0.01)
    sleep: bool = False  # MuJoCo's sleeping islands: bodies at rest skip physics until touched
    robot: RobotSection
    objects: tuple[ObjectSpec, ...]
    indicators: tuple[IndicatorSpec, ...] = ()
    cameras: tuple[CameraSpec, ...]
    tasks: tuple[TaskSpec, ...] = ()
    sensors: SensorsSpec = Field(default_factory=SensorsSpec)

    @model_validator(mode="after")
    def _references_resolve(self) -> SceneSpec:
        names = [o.name for o in self.objects]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"object names must be unique, repeated: {', '.join(dupes)}")
        seen: set[str] = set()
        for o in self.objects:
            if o.parent is not None and o.parent not in seen:
                raise ValueError(
                    f"object {o.name!r}: parent {o.parent!r} must be an object listed before it; "
                    f"listed before: {', '.join(sorted(seen)) or '(none)'}"
                )
            seen.add(o.name)
        jointed = {o.name for o in self.objects if o.joint}
        for ind in self.indicators:
            if ind.object not in seen:
                raise ValueError(f"indicator {ind.name!r}: unknown object {ind.object!r}")
            if ind.driver not in jointed:
                raise ValueError(
                    f"indicator {ind.name!r}: driver {ind.driver!r} is not a jointed object; "
                    f"jointed objects: {', '.join(sorted(jointed)) or '(none)'}"
                )
        cams = [c.name for c in self.cameras]
        if len(set(cams)) != len(cams):
            raise ValueError("camera names must be unique")
        if "wrist" in cams:
            raise ValueError("camera name 'wrist' is reserved for the robot's wrist camera")
        tasks = [t.name for t in self.tasks]
        dupes = sorted({n for n in tasks if tasks.count(n) > 1})
        if dupes:
            raise ValueError(f"task names must be unique, repeated: {', '.join(dupes)}")
        from mars_skills.sim.tasks.declared import check_task

        for task in self.tasks:
            check_task(task, self)
        return self

    def object(self, name: str) -> ObjectSpec:
        for o in self.objects:
            if o.name == name:
                return o
        from mars_skills.errors import UnknownNameError

        raise UnknownNameError("object", name, [o.name for o in self.objects])

    def jointed_ancestor(self, name: str) -> str | None:
        """The object itself if it has a joint, else its nearest jointed ancestor (a drawer's
        handle moves with the drawer); None for objects that move with nothing."""
        obj: ObjectSpec | None = self.object(name)
        while obj is not None:
            if obj.joint is not None:
                return obj.name
            obj = self.object(obj.parent) if obj.parent else None
        return None

    def joint_axis_world(self, name: str) -> tuple[float, float, float]:
        """Unit opening direction (joint value increasing) of a jointed object, in the world.

        This is map knowledge from the scene file, like a calibrated articulation model."""
        from scipy.spatial.transform import Rotation

        obj = self.object(name)
        if obj.joint is None:
            raise ValueError(f"object {name!r} has no joint")
        axis = Rotation.from_euler("xyz", obj.euler_deg, degrees=True).apply(obj.joint.axis)
        node = obj
        while node.parent is not None:  # the joint axis lives in the object's own frame
            node = self.object(node.parent)
            axis = Rotation.from_euler("xyz", node.euler_deg, degrees=True).apply(axis)
        axis = axis / (sum(a * a for a in axis) ** 0.5)
        return (float(axis[0]), float(axis[1]), float(axis[2]))

    def root_of(self, name: str) -> str:
        """The top ancestor of an object: CALVIN's 'body' (the desk for a drawer)."""
        obj = self.object(name)
        while obj.parent is not None:
            obj = self.object(obj.parent)
        return obj.name
