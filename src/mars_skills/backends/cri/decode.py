"""Decoding one framed controller → client message into its typed form (robots.md §4.5).

Pure functions of the message type and body text. A bad number inside a known message gives a
`Malformed` with the reason; nothing here raises on input.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Literal

from mars_skills.backends.cri.messages import (
    ActiveState,
    AxisConfig,
    CartPose,
    CmdAck,
    CmdError,
    Config,
    ConfigAxes,
    ConfigKinematicLimits,
    ControllerMessage,
    ExecEnd,
    ExecError,
    Info,
    Malformed,
    PlatformPose,
    RobotFrame,
    RunState,
    Status,
    TextMessage,
    Unknown,
)

IoMaskBase = Literal[10, 16]

STATUS_SEGMENT_ARITY: dict[str, int] = {
    "MODE": 1,
    "POSJOINTSETPOINT": 16,
    "POSJOINTCURRENT": 16,
    "POSCARTROBOT": 6,
    "POSCARTPLATFORM": 3,
    "POSCARTPLATTFORM": 3,  # the controller's own spelling variant (§4.5)
    "OVERRIDE": 1,
    "DIN": 1,
    "DOUT": 1,
    "ESTOP": 1,
    "SUPPLY": 1,
    "CURRENTALL": 1,
    "CURRENTJOINTS": 16,
    "ERROR": 17,
    "KINSTATE": 1,
    "OPMODE": 1,
    "CARTSPEED": 1,
    "GSIG": 1,
    "FRAMEROBOT": 7,
}
"""STATUS segments this parser decodes and the number of values after each keyword."""

_FLOAT = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(nan|inf|infinity)", re.I)
_INT = re.compile(r"[+-]?\d+")
_HEX = re.compile(r"(0[xX])?[0-9a-fA-F]+")


class _Bad(Exception):
    """Internal: a field that does not decode; becomes a `Malformed` message."""


def _float(token: str, where: str) -> float:
    if not _FLOAT.fullmatch(token):
        raise _Bad(f"{where}: {token!r} is not a number")
    return float(token)


def _int(token: str, where: str) -> int:
    if not _INT.fullmatch(token):
        raise _Bad(f"{where}: {token!r} is not an integer")
    return int(token)


def _mask(token: str, where: str, base: IoMaskBase) -> int:
    ok = _HEX.fullmatch(token) if base == 16 else _INT.fullmatch(token)
    if not ok or int(token, base) < 0:
        kind = "hexadecimal" if base == 16 else "decimal"
        raise _Bad(f"{where}: {token!r} is not a {kind} bit mask")
    return int(token, base)


def _floats(values: list[str], where: str) -> tuple[float, ...]:
    return tuple(_float(v, where) for v in values)


def _pose(values: list[str], where: str) -> CartPose:
    x, y, z, a, b, c = _floats(values, where)
    return CartPose(x, y, z, a, b, c)


def _status_segments(tokens: list[str]) -> tuple[dict[str, list[str]], list[str]]:
    """Split STATUS tokens at known keywords; values of unknown segments are skipped."""
    segments: dict[str, list[str]] = {}
    unknown: list[str] = []
    i = 0
    while i < len(tokens):
        keyword = tokens[i]
        i += 1
        if keyword not in STATUS_SEGMENT_ARITY:
            unknown.append(keyword)
            while i < len(tokens) and tokens[i] not in STATUS_SEGMENT_ARITY:
                i += 1
            continue
        n = STATUS_SEGMENT_ARITY[keyword]
        values = tokens[i : i + n]
        hit = next((k for k, v in enumerate(values) if v in STATUS_SEGMENT_ARITY), len(values))
        if hit < n:
            raise _Bad(f"STATUS {keyword}: expected {n} values, got {hit}")
        segments[keyword] = values
        i += n
    return segments, unknown


def _decode_status(body: str, io_mask_base: IoMaskBase) -> Status:
    seg, unknown = _status_segments(body.split())

    def opt(key: str, convert: Callable[[str, str], float | int]) -> float | int | None:
        return convert(seg[key][0], key) if key in seg else None

    def mask(key: str) -> int | None:
        return _mask(seg[key][0], key, io_mask_base) if key in seg else None

    platform = seg.get("POSCARTPLATFORM", seg.get("POSCARTPLATTFORM"))
    error = seg.get("ERROR")
    frame = seg.get("FRAMEROBOT")
    estop, kinstate, opmode = opt("ESTOP", _int), opt("KINSTATE", _int), opt("OPMODE", _int)
    return Status(
        mode=seg["MODE"][0] if "MODE" in seg else None,
        joints_setpoint_deg=_floats(seg.get("POSJOINTSETPOINT", []), "POSJOINTSETPOINT"),
        joints_actual_deg=_floats(seg.get("POSJOINTCURRENT", []), "POSJOINTCURRENT"),
        pose_robot=_pose(seg["POSCARTROBOT"], "POSCARTROBOT") if "POSCARTROBOT" in seg else None,
        pose_platform=PlatformPose(*_floats(platform, "POSCARTPLATFORM")) if platform else None,
        override_pct=opt("OVERRIDE", _float),
        din=mask("DIN"),
        dout=mask("DOUT"),
        estop=None if estop is None else int(estop),
        supply_mv=opt("SUPPLY", _float),
        current_all_ma=opt("CURRENTALL", _float),
        currents_joint_ma=_floats(seg.get("CURRENTJOINTS", []), "CURRENTJOINTS"),
        error_summary=error[0] if error else None,
        joint_errors=tuple(_int(v, "ERROR") for v in error[1:]) if error else (),
        kinstate=None if kinstate is None else int(kinstate),
        opmode=None if opmode is None else int(opmode),
        cart_speed_mm_s=opt("CARTSPEED", _float),
        gsig=_mask(seg["GSIG"][0], "GSIG", 16) if "GSIG" in seg else None,
        frame_robot=RobotFrame(frame[0], _pose(frame[1:], "FRAMEROBOT")) if frame else None,
        unknown_segments=tuple(unknown),
    )


def _decode_runstate(tokens: list[str]) -> RunState:
    if len(tokens) != 7:
        raise _Bad(f"RUNSTATE: expected 7 values, got {len(tokens)}")
    scope, main, current = tokens[:3]
    n, cur, run, replay = (_int(t, "RUNSTATE") for t in tokens[3:])
    return RunState(scope, main, current, n, cur, run, replay)


def _decode_config(body: str) -> ControllerMessage:
    topic, _, rest = body.partition(" ")
    values = rest.split()
    if topic == "Axes":
        if len(values) % 5:
            raise _Bad(f"CONFIG Axes: {len(values)} values is not a multiple of 5")
        axes = []
        for k in range(0, len(values), 5):
            name, can_id, lo, hi, vmax = values[k : k + 5]
            where = f"CONFIG Axes {name}"
            axes.append(
                AxisConfig(
                    name,
                    _int(can_id, where),
                    _float(lo, where),
                    _float(hi, where),
                    _float(vmax, where),
                )
            )
        return ConfigAxes(tuple(axes))
    if topic == "KinematicLimits":
        if len(values) % 2:
            raise _Bad(f"CONFIG KinematicLimits: {len(values)} values is not a multiple of 2")
        nums = _floats(values, "CONFIG KinematicLimits")
        return ConfigKinematicLimits(tuple(zip(nums[::2], nums[1::2], strict=True)))
    return Config(topic, tuple(values))


def _decode(message_type: str, body: str, io_mask_base: IoMaskBase) -> ControllerMessage:
    tokens = body.split()
    match message_type:
        case "STATUS":
            return _decode_status(body, io_mask_base)
        case "RUNSTATE":
            return _decode_runstate(tokens)
        case "CMDACK":
            if len(tokens) < 1:
                raise _Bad("CMDACK: missing the command counter")
            return CmdAck(_int(tokens[0], "CMDACK"))
        case "CMDERROR":
            counter, _, text = body.partition(" ")
            return CmdError(_int(counter, "CMDERROR"), text.strip())
        case "CMD" if len(tokens) == 2 and tokens[0] == "Active":
            if tokens[1] not in ("true", "false"):
                raise _Bad(f"CMD Active: {tokens[1]!r} is not true|false")
            return ActiveState(tokens[1] == "true")
        case "EXECEND":
            return ExecEnd(tuple(tokens))
        case "EXECERROR":
            parts = body.split(None, 2)
            return ExecError(parts[2] if len(parts) > 2 else "", tuple(parts[:2]))
        case "CONFIG" if tokens:
            return _decode_config(body)
        case "INFO" if tokens:
            return Info(tokens[0], tuple(tokens[1:]))
        case "MESSAGE":
            return TextMessage(body)
        case "":
            raise _Bad("empty message: no type after the counter")
        case _:
            return Unknown(message_type, body)


def decode_controller_message(
    message_type: str, body: str, *, io_mask_base: IoMaskBase = 16
) -> ControllerMessage:
    """The typed message for one frame's `message_type` and `body` (text after the type).

    Returns `Unknown` for types not decoded here and `Malformed` (with the reason) when a known
    type's content does not decode; never raises on input.
    """
    try:
        return _decode(message_type, body, io_mask_base)
    except _Bad as bad:
        return Malformed(message_type, str(bad), body)
