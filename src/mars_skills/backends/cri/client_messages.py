"""Typed client → controller CRI messages and their decoder, for a controller simulator.

The inverse of `commands.py` (robots.md §4.3, §4.4): `decode_client_message(frame)` turns a
`protocol.Frame` split from the client's byte stream into one of the values below. Commands the
simulator need not understand in detail (`Connect`, programs, referencing, …) arrive as
`OtherCommand` with their words, so it can still ACK them (§4.1: legacy Connect/Disconnect must be
accepted). Bad content gives `BadRequest` with the reason; nothing here raises on input.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Literal

from mars_skills.backends.cri.commands import MotionType
from mars_skills.backends.cri.messages import CartPose
from mars_skills.backends.cri.protocol import Frame

_MOTION_TYPES: dict[str, MotionType] = {
    "MotionTypeJoint": "joint",
    "MotionTypeCartBase": "cartbase",
    "MotionTypeCartTool": "carttool",
    "MotionTypePlatform": "platform",
}
SimpleCommandWord = Literal["Reset", "Enable", "Disable"]
_SIMPLE: dict[str, SimpleCommandWord] = {"Reset": "Reset", "Enable": "Enable", "Disable": "Disable"}
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_HELLO = re.compile(r'Hello\s+"([^"]*)"\s+(\S+)\s+(\S+)\s*')


@dataclass(frozen=True)
class AliveJog:
    """`ALIVEJOG`: keep-alive with 9 jog velocities in % of max (A1…A6, E1…E3)."""

    jog_pct: tuple[float, ...]
    kind: Literal["alivejog"] = field(default="alivejog", init=False)


@dataclass(frozen=True)
class Hello:
    """`INFO Hello "<app>" <version> <time>`; the time is kept as sent (UTC, ISO 8601)."""

    app: str
    version: str
    time_utc: str
    kind: Literal["hello"] = field(default="hello", init=False)


@dataclass(frozen=True)
class ConfigRequest:
    """`CONFIG GetAxes` / `CONFIG GetKinematicLimits`."""

    what: Literal["GetAxes", "GetKinematicLimits"]
    kind: Literal["config_request"] = field(default="config_request", init=False)


@dataclass(frozen=True)
class SetActive:
    """`CMD SetActive true|false`."""

    active: bool
    kind: Literal["set_active"] = field(default="set_active", init=False)


@dataclass(frozen=True)
class SimpleCommand:
    """`CMD Reset|Enable|Disable`."""

    command: SimpleCommandWord
    kind: Literal["simple"] = field(default="simple", init=False)


@dataclass(frozen=True)
class SetOverride:
    """`CMD Override <pct>`."""

    override_pct: float
    kind: Literal["override"] = field(default="override", init=False)


@dataclass(frozen=True)
class SetMotionType:
    """`CMD MotionType…`: how ALIVEJOG values are read."""

    motion_type: MotionType
    kind: Literal["motion_type"] = field(default="motion_type", init=False)


@dataclass(frozen=True)
class MoveJoint:
    """`CMD Move Joint|RelativeJoint`: targets (or deltas) in CRI degrees, speed in %."""

    q_deg: tuple[float, ...]
    external_deg: tuple[float, ...]
    speed_pct: float
    acc_pct: float | None
    relative: bool
    kind: Literal["move_joint"] = field(default="move_joint", init=False)


@dataclass(frozen=True)
class MoveCart:
    """`CMD Move Cart|RelativeBase|RelativeTool`: TCP target (or delta), speed in mm/s.

    `frame` is the frame token of an absolute move (`#base` …), or "base"/"tool" for relative
    moves, which carry no frame token.
    """

    pose: CartPose
    external_deg: tuple[float, ...]
    speed_mm_s: float
    frame: str
    acc_pct: float | None
    relative: bool
    kind: Literal["move_cart"] = field(default="move_cart", init=False)


@dataclass(frozen=True)
class MoveStop:
    """`CMD Move Stop`."""

    kind: Literal["move_stop"] = field(default="move_stop", init=False)


@dataclass(frozen=True)
class SetDout:
    """`CMD DOUT <index> true|false`."""

    index: int
    on: bool
    kind: Literal["dout"] = field(default="dout", init=False)


@dataclass(frozen=True)
class Quit:
    """`QUIT`: the client is leaving."""

    kind: Literal["quit"] = field(default="quit", init=False)


@dataclass(frozen=True)
class OtherCommand:
    """Any other `CMD …` (e.g. `Connect`, `ReferenceAllJoints`, `LoadProgram x.xml`)."""

    words: tuple[str, ...]
    kind: Literal["other_command"] = field(default="other_command", init=False)


@dataclass(frozen=True)
class OtherRequest:
    """A message type the simulator does not decode (`SYSTEM`, `VAR`, `CANBridge`, `PROG` …)."""

    message_type: str
    body: str
    kind: Literal["other_request"] = field(default="other_request", init=False)


@dataclass(frozen=True)
class BadRequest:
    """A known request whose content does not decode; the simulator answers it with CMDERROR."""

    message_type: str
    reason: str
    body: str
    kind: Literal["bad_request"] = field(default="bad_request", init=False)


ClientMessage = (
    AliveJog
    | Hello
    | ConfigRequest
    | SetActive
    | SimpleCommand
    | SetOverride
    | SetMotionType
    | MoveJoint
    | MoveCart
    | MoveStop
    | SetDout
    | Quit
    | OtherCommand
    | OtherRequest
    | BadRequest
)
"""Everything `decode_client_message` returns."""


class _Bad(Exception):
    """Internal: content that does not decode; becomes a `BadRequest`."""


def _nums(tokens: tuple[str, ...], n: int, where: str) -> tuple[float, ...]:
    if len(tokens) != n:
        raise _Bad(f"{where}: expected {n} numbers, got {len(tokens)}")
    bad = next((t for t in tokens if not _NUMBER.fullmatch(t)), None)
    if bad is not None:
        raise _Bad(f"{where}: {bad!r} is not a number")
    return tuple(float(t) for t in tokens)


def _bool(token: str, where: str) -> bool:
    if token not in ("true", "false"):
        raise _Bad(f"{where}: {token!r} is not true|false")
    return token == "true"


def _move(words: tuple[str, ...]) -> ClientMessage:
    what, args = words[1] if len(words) > 1 else "", words[2:]
    where = f"CMD Move {what}"
    if what == "Stop" and not args:
        return MoveStop()
    if what in ("Joint", "RelativeJoint"):
        if len(args) not in (10, 11):
            raise _Bad(f"{where}: expected 9 axes, speed and optional acceleration")
        v = _nums(args, len(args), where)
        acc = v[10] if len(v) == 11 else None
        return MoveJoint(v[:6], v[6:9], v[9], acc, what == "RelativeJoint")
    if what == "Cart":
        if len(args) not in (11, 12):
            raise _Bad(f"{where}: expected X Y Z A B C E1 E2 E3 speed frame [acc]")
        v = _nums(args[:10], 10, where)
        acc = _nums(args[11:], 1, where)[0] if len(args) == 12 else None
        return MoveCart(CartPose(*v[:6]), v[6:9], v[9], args[10], acc, False)
    if what in ("RelativeBase", "RelativeTool"):
        if len(args) not in (10, 11):
            raise _Bad(f"{where}: expected dX dY dZ dA dB dC E1 E2 E3 speed [acc]")
        v = _nums(args, len(args), where)
        acc = v[10] if len(v) == 11 else None
        frame = "base" if what == "RelativeBase" else "tool"
        return MoveCart(CartPose(*v[:6]), v[6:9], v[9], frame, acc, True)
    return OtherCommand(words)


def _command(words: tuple[str, ...]) -> ClientMessage:
    head, args = words[0], words[1:]
    if head == "Move":
        return _move(words)
    if head == "SetActive" and len(args) == 1:
        return SetActive(_bool(args[0], "CMD SetActive"))
    if head in _SIMPLE and not args:
        return SimpleCommand(_SIMPLE[head])
    if head == "Override" and len(args) == 1:
        return SetOverride(_nums(args, 1, "CMD Override")[0])
    if head in _MOTION_TYPES and not args:
        return SetMotionType(_MOTION_TYPES[head])
    if head == "DOUT":
        if len(args) != 2 or not args[0].isdigit() or not 0 <= int(args[0]) < 64:
            raise _Bad("CMD DOUT: expected <0..63> true|false")
        return SetDout(int(args[0]), _bool(args[1], "CMD DOUT"))
    return OtherCommand(words)


def _decode(frame: Frame) -> ClientMessage:
    words = frame.tokens
    match frame.message_type:
        case "ALIVEJOG":
            return AliveJog(_nums(words, 9, "ALIVEJOG"))
        case "CMD" if words:
            return _command(words)
        case "CONFIG" if words in (("GetAxes",), ("GetKinematicLimits",)):
            return ConfigRequest("GetAxes" if words[0] == "GetAxes" else "GetKinematicLimits")
        case "INFO" if words and words[0] == "Hello":
            hello = _HELLO.fullmatch(frame.body)
            if hello is None:
                raise _Bad('INFO Hello: expected "<app>" <version> <time>')
            return Hello(hello[1], hello[2], hello[3])
        case "QUIT":
            return Quit()
        case "":
            raise _Bad("empty message: no type after the counter")
        case _:
            return OtherRequest(frame.message_type, frame.body)


def decode_client_message(frame: Frame) -> ClientMessage:
    """The typed client message in `frame`; `BadRequest` (with the reason) when a known request's
    content does not decode. Never raises on input."""
    try:
        return _decode(frame)
    except _Bad as bad:
        return BadRequest(frame.message_type, str(bad), frame.body)
