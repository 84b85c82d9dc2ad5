"""Typed controller → client CRI messages (robots.md §4.5), as small frozen dataclasses.

Each class carries a `kind` discriminator. `Parser` (protocol.py) produces them from bytes and
`replies.py` encodes them back, so a controller simulator and our client share one definition.
Angles are degrees and lengths millimetres, as on the wire (§4.6); joint tuples hold the 16
packed CRI slots (robot axes first, then E, T, P axes; §4.5).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

N_JOINT_SLOTS = 16
"""Joint values per STATUS array (robot, external, tool and platform axes packed, §4.5)."""

NO_ERROR_SUMMARIES = frozenset({"NoError", "no_error"})
"""ERROR summaries meaning none (the lib checks `NoError`; its test fixture has `no_error`)."""

KINSTATE_NAMES: dict[int, str] = {
    -1: "general error",
    0: "no error",
    12: "linkage limited",
    13: "joint min",
    14: "joint max",
    17: "joint diff min",
    18: "joint diff max",
    21: "singularity centre",
    22: "singularity reach",
    23: "singularity wrist",
    24: "out of workspace",
    28: "trilateration",
    30: "virtual box 0",
    31: "virtual box 1",
    32: "virtual box 2",
    33: "virtual box 3",
    34: "virtual box 4",
    35: "virtual box 5",
    50: "joint NaN",
    51: "velocity limit exceeded",
    61: "variable not found",
    98: "brake active",
    99: "motion not allowed",
}
"""KINSTATE codes (§4.5)."""

JOINT_ERROR_BITS: dict[int, str] = {
    0: "over-temperature",
    1: "e-stop or supply too low",
    2: "motor not enabled",
    3: "communication watchdog",
    4: "position lag",
    5: "encoder",
    6: "over-current",
    7: "driver error",
}
"""Meaning of bit i in the per-joint ERROR values (§4.5)."""


@dataclass(frozen=True)
class CartPose:
    """A Cartesian pose as CRI sends it: position in mm, orientation A, B, C in degrees.

    R = Rz(A)·Ry(B)·Rx(C), intrinsic Z-Y'-X'' (§4.6).
    """

    x_mm: float
    y_mm: float
    z_mm: float
    a_deg: float
    b_deg: float
    c_deg: float


@dataclass(frozen=True)
class PlatformPose:
    """A mobile platform pose: x, y in mm and heading in degrees (`POSCARTPLATFORM`)."""

    x_mm: float
    y_mm: float
    rz_deg: float


@dataclass(frozen=True)
class RobotFrame:
    """The active user frame (`FRAMEROBOT <name> X Y Z A B C`)."""

    name: str
    pose: CartPose


@dataclass(frozen=True)
class Status:
    """One cyclic STATUS message; a segment missing from the message is None or empty (§4.5).

    Joint tuples have one value per packed slot (16 on the wire), degrees; `currents_joint_ma`
    in mA; `din`/`dout`/`gsig` are bit masks (bit i = channel i); `joint_errors` holds the
    per-slot error bits (see `JOINT_ERROR_BITS`). `unknown_segments` names segments this parser
    does not know (they are skipped, never an error).
    """

    mode: str | None = None
    joints_setpoint_deg: tuple[float, ...] = ()
    joints_actual_deg: tuple[float, ...] = ()
    pose_robot: CartPose | None = None
    pose_platform: PlatformPose | None = None
    override_pct: float | None = None
    din: int | None = None
    dout: int | None = None
    estop: int | None = None
    supply_mv: float | None = None
    current_all_ma: float | None = None
    currents_joint_ma: tuple[float, ...] = ()
    error_summary: str | None = None
    joint_errors: tuple[int, ...] = ()
    kinstate: int | None = None
    opmode: int | None = None
    cart_speed_mm_s: float | None = None
    gsig: int | None = None
    frame_robot: RobotFrame | None = None
    unknown_segments: tuple[str, ...] = ()
    kind: Literal["status"] = field(default="status", init=False)

    @property
    def estop_circuit_ok(self) -> bool:
        """ESTOP bit 0: the emergency-stop circuit is closed (ESTOP 1 or 3)."""
        return self.estop is not None and bool(self.estop & 1)

    @property
    def main_relay_closed(self) -> bool:
        """ESTOP bit 1: the main relay is closed (ESTOP 2 or 3)."""
        return self.estop is not None and bool(self.estop & 2)

    @property
    def no_error(self) -> bool:
        """The ERROR summary says "no error" (either spelling in `NO_ERROR_SUMMARIES`)."""
        return self.error_summary in NO_ERROR_SUMMARIES

    @property
    def ready(self) -> bool:
        """Enabled and error-free: KINSTATE 0 and an ERROR summary of no error (the lib's test)."""
        return self.kinstate == 0 and self.no_error

    def dout_on(self, index: int) -> bool:
        """Digital output `index` (0…63) is on; False when DOUT was not reported."""
        return self.dout is not None and bool(self.dout >> index & 1)

    def din_on(self, index: int) -> bool:
        """Digital input `index` (0…63) is on; False when DIN was not reported."""
        return self.din is not None and bool(self.din >> index & 1)

    def joint_error_names(self, slot: int) -> tuple[str, ...]:
        """Names of the error bits set for joint slot `slot` (0-based)."""
        bits = self.joint_errors[slot]
        return tuple(name for bit, name in JOINT_ERROR_BITS.items() if bits >> bit & 1)


@dataclass(frozen=True)
class RunState:
    """`RUNSTATE <scope> <main> <current> <ncmds> <curcmd> <runstate> <replay>` (§4.5).

    `run_state`: 0 stopped, 1 paused, 2 running; `replay_mode`: 0 single, 1 repeat, 2 step, 3 fast.
    """

    scope: str
    main_program: str
    current_program: str
    n_commands: int
    current_command: int
    run_state: int
    replay_mode: int
    kind: Literal["runstate"] = field(default="runstate", init=False)


@dataclass(frozen=True)
class CmdAck:
    """`CMDACK <cnt>`: the command sent with client counter `command_counter` was accepted."""

    command_counter: int
    kind: Literal["cmdack"] = field(default="cmdack", init=False)


@dataclass(frozen=True)
class CmdError:
    """`CMDERROR <cnt> <text>`: the command with counter `command_counter` was rejected."""

    command_counter: int
    text: str
    kind: Literal["cmderror"] = field(default="cmderror", init=False)


@dataclass(frozen=True)
class ActiveState:
    """`CMD Active true|false`: the answer to `CMD SetActive` (carries no client counter)."""

    active: bool
    kind: Literal["active"] = field(default="active", init=False)


@dataclass(frozen=True)
class ExecEnd:
    """`EXECEND <a> <b>`: the running motion finished (no client counter, §4.5)."""

    values: tuple[str, ...] = ("0", "0")
    kind: Literal["execend"] = field(default="execend", init=False)


@dataclass(frozen=True)
class ExecError:
    """`EXECERROR <a> <b> <text>`: the running motion failed, e.g. `PGLinear exception: ...`."""

    text: str
    values: tuple[str, ...] = ("0", "0")
    kind: Literal["execerror"] = field(default="execerror", init=False)


@dataclass(frozen=True)
class AxisConfig:
    """One `CONFIG Axes` entry: name (A1…A6, E#, T#, P#), CAN id, limits (deg), speed (deg/s)."""

    name: str
    can_id: int
    pos_min_deg: float
    pos_max_deg: float
    vel_max_deg_s: float


@dataclass(frozen=True)
class ConfigAxes:
    """`CONFIG Axes A1 <canid> <min> <max> <velmax> A2 …`: the controller's axis table."""

    axes: tuple[AxisConfig, ...]
    kind: Literal["config_axes"] = field(default="config_axes", init=False)


@dataclass(frozen=True)
class ConfigKinematicLimits:
    """`CONFIG KinematicLimits <min1> <max1> …`: (min, max) per joint in degrees."""

    limits_deg: tuple[tuple[float, float], ...]
    kind: Literal["config_limits"] = field(default="config_limits", init=False)


@dataclass(frozen=True)
class Config:
    """Any other `CONFIG <topic> …` message (e.g. `ProjectFile robotprj.xml`)."""

    topic: str
    values: tuple[str, ...]
    kind: Literal["config"] = field(default="config", init=False)


@dataclass(frozen=True)
class Info:
    """`INFO <topic> …` (ReferencingInfo, BoardTemp, MotorTemp, FileList, Version): raw tokens."""

    topic: str
    values: tuple[str, ...]
    kind: Literal["info"] = field(default="info", init=False)


@dataclass(frozen=True)
class TextMessage:
    """`MESSAGE <text>`: free text such as `RobotControl Version V980-14-002-3`."""

    text: str
    kind: Literal["message"] = field(default="message", init=False)


@dataclass(frozen=True)
class Unknown:
    """A well-framed message of a type this parser does not decode; `body` is the text after it."""

    message_type: str
    body: str
    kind: Literal["unknown"] = field(default="unknown", init=False)


@dataclass(frozen=True)
class Malformed:
    """A message of a known type whose content did not decode; `reason` says what and where."""

    message_type: str
    reason: str
    body: str
    kind: Literal["malformed"] = field(default="malformed", init=False)


ControllerMessage = (
    Status
    | RunState
    | CmdAck
    | CmdError
    | ActiveState
    | ExecEnd
    | ExecError
    | ConfigAxes
    | ConfigKinematicLimits
    | Config
    | Info
    | TextMessage
    | Unknown
    | Malformed
)
"""Everything `Parser` yields."""
