"""The skill: the paper's Bauplan of one environment-changing behaviour, as a JSON document.

A skill names its target by scene-graph node and one of the node's grasp candidates, never by
world coordinates, so one skill transfers across object instances, layouts and embodiments.
Motion targets are waypoints relative to the grasp, to another object, or to the previous
waypoint; offsets are in a named frame:

- "grasp": the grasp frame (z = approach direction into the object, x/y across it);
- "world": world axes (z up) — a direction, never an absolute position;
- "articulation": x along the target's joint opening direction (a drawer's pull, a button's
  press), z world-up projected orthogonal to x, y = z × x.

`Skill.model_json_schema()` is the schema (`mars skill schema`); `load_skill` reads a file and
reports every bad field on one line each.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from mars_skills.errors import MarsError
from mars_skills.scene.relation import Relation

SCHEMA_VERSION: Literal[1] = 1
Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]
OffsetFrame = Literal["grasp", "world", "articulation"]


class _Doc(BaseModel):
    # inf/nan are not numbers a skill can mean: refuse them when the document is read
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


MAX_JSON_DEPTH = 64
"""Deepest nesting a skill or plan document may have (a real one is under 10 levels)."""
GRASP_SIDES = ("top", "front", "back", "left", "right", "rim")
"""Grasp candidates taken from the target's perceived box (besides the `facing` forms)."""
FACING = "facing"
_FACING_RE = re.compile(r"^facing(?P<turn>[+-]\d+(?:\.\d+)?)?(?:/(?P<step>\d+(?:\.\d+)?))?$")


@dataclass(frozen=True)
class FacingSide:
    """A side grasp placed relative to the robot rather than to the perceived box yaw.

    turn_deg: how far the grasp point goes around the object's vertical axis from the side
    facing the robot's base, positive toward the robot's left (90 = the side facing the
    robot's left, as seen from the base); step_deg: snap the face normal to the nearest of
    the perceived box's face normals turned in steps of this angle (90: the box faces only;
    45: also the diagonals, i.e. an octagonal object's faces; 0: no snapping, a round object).
    """

    turn_deg: float = 0.0
    step_deg: float = 0.0


def parse_facing(candidate: str) -> FacingSide | None:
    """The `facing[±TURN][/STEP]` form of a grasp candidate ("facing", "facing+40/45");
    None for any other name; ValueError for a malformed or out-of-range `facing` form."""
    if not candidate.startswith(FACING):
        return None
    m = _FACING_RE.match(candidate)
    if m is None:
        raise ValueError(
            f"grasp candidate {candidate!r}: write facing[+|-TURN][/STEP] in degrees, "
            "e.g. 'facing', 'facing+40', 'facing-30/45'"
        )
    turn = float(m["turn"] or 0.0)
    step = float(m["step"] or 0.0)
    if abs(turn) > 180.0:
        raise ValueError(f"grasp candidate {candidate!r}: the turn must be within ±180 degrees")
    if step > 180.0:
        raise ValueError(f"grasp candidate {candidate!r}: the step must be at most 180 degrees")
    return FacingSide(turn, step)


class GraspChoice(_Doc):
    """Which of the target's grasp candidates to use, plus an offset in the grasp frame.

    Besides the perceived candidates (top, front, left, right; back) a side grasp can be
    placed relative to the robot: `facing` is the point of the object's side that faces the
    robot's base (the horizontal line from the object's centre to the base), `facing+40` the
    point 40 degrees further around the object toward the robot's left (`-40`: its right),
    `facing+40/45` the same snapped to the nearest face of an object whose faces repeat every
    45 degrees from the perceived box faces (an octagonal cup). The side's surface is taken
    as the ellipse inscribed in the box footprint (exact for a round or octagonal object and
    at a box's face centres); the approach is horizontal, toward the object's axis.
    `pitch_deg` tilts a side grasp's approach downward (positive) about the grasp point, for
    an arm that cannot hold its tool horizontal there; a suction cup seals only as far as its
    lip follows the tilt, so keep it small. On a top grasp it turns the approach about the
    finger axis, leaning the wrist toward the tool's x (toward the robot when the fingers
    close across the direction to it), for a wrist that must stay clear of an overhang.
    `rim` (perceived only for an open top and a parallel gripper) comes down onto the rim
    facing the robot and pinches the wall, one finger inside it (`scene/rim.py`).
    """

    candidate: str = Field(
        "top",
        description="grasp candidate name: top, front, left, right, back, rim (a pinch "
        "across an open top's wall, one finger inside), or "
        "facing[+|-TURN][/STEP] (degrees around the object from the side facing the robot, "
        "+ toward the robot's left; STEP snaps to faces every STEP degrees from the box faces)",
    )
    offset_m: Vec3 = (0.0, 0.0, 0.0)
    pitch_deg: float = Field(
        0.0,
        ge=-45.0,
        le=45.0,
        description="side grasps: tilt the approach this far downward (degrees) about the "
        "grasp point; 0 = horizontal. Top grasps: lean the wrist this far toward the tool's x "
        "about the finger axis; 0 = vertical",
    )

    @field_validator("candidate")
    @classmethod
    def _known_candidate(cls, v: str) -> str:
        if parse_facing(v) is None and v not in GRASP_SIDES:
            raise ValueError(
                f"unknown grasp candidate {v!r}; valid: {', '.join(GRASP_SIDES)}, "
                "or facing[+|-TURN][/STEP]"
            )
        return v


class Waypoint(_Doc):
    """One motion target of the tool centre point (TCP).

    reference "grasp": the chosen grasp pose on the target; "object": the top centre of node
    `object` (default: the target); "previous": the previous waypoint (or the TCP at start).
    The TCP keeps the grasp orientation, turned by `yaw_deg` about world z.
    """

    reference: Literal["grasp", "object", "previous"] = "grasp"
    object: str | None = None
    offset_m: Vec3 = (0.0, 0.0, 0.0)
    frame: OffsetFrame = "grasp"
    yaw_deg: float = 0.0
    tolerance_m: float | None = Field(None, gt=0, description="default: the controller's")

    @model_validator(mode="after")
    def _object_only_for_object_reference(self) -> Waypoint:
        if self.object is not None and self.reference != "object":
            raise ValueError("'object' is only used with reference 'object'")
        return self


class MPCHyperparameters(_Doc):
    """Receding-horizon MPC over the TCP pose (CasADi), tracked through IK."""

    horizon: int = Field(10, ge=2, le=60)
    dt_s: float = Field(0.05, gt=0.0, le=0.5)
    max_speed_m_s: float = Field(0.25, gt=0.0)
    max_accel_m_s2: float = Field(1.0, gt=0.0)
    max_angular_speed_rad_s: float = Field(1.0, gt=0.0)
    w_position: float = Field(20.0, ge=0.0)
    w_orientation: float = Field(2.0, ge=0.0)
    w_effort: float = Field(0.01, gt=0.0)
    w_terminal: float = Field(10.0, ge=0.0)
    tolerance_m: float = Field(0.005, gt=0.0)
    settle_s: float = Field(0.1, ge=0.0, description="pause at the last waypoint once reached")


class OSCHyperparameters(_Doc):
    """Operational-space control in torques: axis-wise stiffness and force gains.

    Stiffness is per unit of task-space inertia (1/s², world axes x, y, z, rx, ry, rz), so the
    same gains give the same motion on every arm; √stiffness is the axis' natural frequency.
    `force_gain` picks per axis between position (0) and force (1) control of `force_n`.
    """

    stiffness: Vec6 = Field((400.0, 400.0, 400.0, 300.0, 300.0, 300.0))
    damping_ratio: float = Field(1.0, gt=0.0)
    force_gain: Vec6 = Field((0.0,) * 6, description="0 = track the pose, 1 = apply the force")
    max_speed_m_s: float = Field(0.2, gt=0.0, description="the pose setpoint moves this fast")
    tolerance_m: float = Field(0.01, gt=0.0)
    settle_s: float = Field(0.1, ge=0.0)


class MPCInputs(_Doc):
    waypoints: tuple[Waypoint, ...] = Field(min_length=1)


class MPCController(_Doc):
    type: Literal["mpc"] = "mpc"
    inputs: MPCInputs
    hyperparameters: MPCHyperparameters = MPCHyperparameters()


class OSCInputs(_Doc):
    waypoints: tuple[Waypoint, ...] = Field(min_length=1)
    force_n: Vec3 = Field((0.0, 0.0, 0.0), description="target force on the environment")
    torque_nm: Vec3 = (0.0, 0.0, 0.0)
    wrench_frame: OffsetFrame = "world"


class OSCController(_Doc):
    type: Literal["osc"] = "osc"
    inputs: OSCInputs
    hyperparameters: OSCHyperparameters = OSCHyperparameters()


Controller = Annotated[MPCController | OSCController, Field(discriminator="type")]


class GripperPolicy(_Doc):
    """Binary gripper (vacuum or fingers). `*_when_near`: switch, and stay switched, the first
    time the TCP is nearer than `tau_m` to `reference`; `*_when_far`: once farther than `tau_m`.

    reference "grasp": the grasp point; "target": the target's centroid; "place": the place
    point, i.e. the last waypoint given relative to an object (else the last waypoint).
    """

    mode: Literal[
        "always_open",
        "always_closed",
        "close_when_near",
        "open_when_near",
        "close_when_far",
        "open_when_far",
    ] = "always_open"
    reference: Literal["grasp", "target", "place"] = "grasp"
    tau_m: float = Field(0.01, gt=0.0)


class Termination(_Doc):
    """TERMINATE iff every `required` relation holds and no `forbidden` one does (scene graph).

    Both empty: the skill ends when its motion completes (or at the timeout).
    """

    required: tuple[Relation, ...] = ()
    forbidden: tuple[Relation, ...] = ()


class Provenance(_Doc):
    created_by: str = "human"  # "human", "offline-planner", "openai:gpt-4o", ...
    created_at: str = Field(default_factory=lambda: datetime.now(UTC).isoformat(timespec="seconds"))
    instruction: str = ""
    task: str = ""
    scene: str = ""
    embodiment: str = ""
    parent: str | None = None  # the skill this one refines


class Skill(_Doc):
    """The Bauplan: what to do to which object, with which controller, and when it is done."""

    schema_version: Literal[1] = SCHEMA_VERSION
    kind: Literal["skill"] = "skill"
    name: str = Field(min_length=1, max_length=120)
    description: str = ""
    target_object: str = Field(min_length=1)
    target_object_description: str = ""
    grasp_pose: GraspChoice = GraspChoice()
    controller: Controller
    gripper_policy: GripperPolicy = GripperPolicy()
    preconditions: tuple[Relation, ...] = ()
    termination: Termination = Termination()
    timeout_s: float = Field(15.0, gt=0.0, le=600.0)
    provenance: Provenance = Provenance()

    def to_json(self) -> str:
        return self.model_dump_json(indent=2)


class Plan(_Doc):
    """A multi-step task: skills executed in order (stop at the first that fails)."""

    schema_version: Literal[1] = SCHEMA_VERSION
    kind: Literal["plan"] = "plan"
    name: str
    description: str = ""
    steps: tuple[Skill, ...] = Field(min_length=1)


def skill_schema() -> dict[str, object]:
    """The JSON Schema of a skill document."""
    return Skill.model_json_schema()


class SkillFileError(MarsError):
    """A skill or plan document that does not validate; `problems` holds one line per field."""

    def __init__(self, source: str, problems: list[str]) -> None:
        self.source, self.problems = source, problems
        super().__init__("\n".join(f"{source}: {p}" for p in problems))


def _problems(e: ValidationError) -> list[str]:
    lines = []
    for err in e.errors():
        loc = ".".join(str(p) for p in err["loc"] if not str(p).startswith("function-"))
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        elif err["type"] == "missing":
            msg = "required field is missing"
        elif err["type"] == "union_tag_invalid":
            msg = "controller type must be 'mpc' or 'osc'"
        elif err["type"] == "literal_error":
            msg = f"{msg}, got {err.get('input')!r}"
        lines.append(f"{loc or '(document)'}: {msg}")
    return lines


def _json_depth(text: str) -> int:
    """How deep `[` / `{` nest in a JSON text (brackets inside strings not counted)."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def _loads(text: str, source: str) -> object:
    """json.loads with one SkillFileError line for bad JSON or absurd nesting (which would
    exhaust Python's recursion limit in the decoder)."""
    depth = _json_depth(text)
    if depth > MAX_JSON_DEPTH:
        raise SkillFileError(
            source,
            [f"the JSON nests {depth} levels deep; a skill document has at most {MAX_JSON_DEPTH}"],
        )
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise SkillFileError(
            source, [f"invalid JSON at line {e.lineno} column {e.colno}: {e.msg}"]
        ) from None


def parse_document(text: str, source: str = "<string>") -> Skill | Plan:
    """Parse a skill or plan JSON document; raise SkillFileError naming every bad field."""
    raw = _loads(text, source)
    if not isinstance(raw, dict):
        raise SkillFileError(source, ["(document): a skill is a JSON object"])
    model: type[Skill] | type[Plan] = Plan if raw.get("kind") == "plan" else Skill
    try:
        return model.model_validate(raw)
    except ValidationError as e:
        raise SkillFileError(source, _problems(e)) from None


def _read(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except OSError as e:
        raise SkillFileError(str(p), [f"cannot read: {e.strerror or e}"]) from None
    except UnicodeDecodeError:
        raise SkillFileError(str(p), ["not a UTF-8 text file"]) from None


def load_document(path: str | Path) -> Skill | Plan:
    """Read a skill or plan file (JSON).

    A plan's step may be `{"ref": "other_skill.json"}`: a skill file, relative to the plan's
    folder, so a skill used in several plans is written once.
    """
    p = Path(path)
    text = _read(p)
    raw = _loads(text, str(p))
    if isinstance(raw, dict) and raw.get("kind") == "plan" and isinstance(raw.get("steps"), list):
        steps = []
        for i, step in enumerate(raw["steps"]):
            if isinstance(step, dict) and set(step) == {"ref"} and isinstance(step["ref"], str):
                ref = (p.parent / step["ref"]).resolve()
                step = _loads(_read(ref), f"{p}: steps.{i}: {step['ref']}")
            steps.append(step)
        text = json.dumps({**raw, "steps": steps})
    return parse_document(text, str(p))


def load_skill(path: str | Path) -> Skill:
    doc = load_document(path)
    if not isinstance(doc, Skill):
        raise SkillFileError(str(path), ["(document): this is a plan, not a single skill"])
    return doc
