"""Encoders for controller → client message bodies (robots.md §4.5), for a controller simulator.

Each returns the body `<TYPE> <args…>`; frame it with `protocol.encode_frame(counter, body)`
using the controller's own counter. Numbers use the shortest text that reads back to the same
float, so `Parser` round-trips every message encoded here exactly (STATUS `unknown_segments`
carry no values and are not re-emitted).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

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
    RunState,
    Status,
    TextMessage,
    Unknown,
)


def _num(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(float(x))


def _nums(xs: Iterable[float]) -> str:
    return " ".join(_num(x) for x in xs)


def _pose(p: CartPose) -> str:
    return _nums((p.x_mm, p.y_mm, p.z_mm, p.a_deg, p.b_deg, p.c_deg))


def encode_status(status: Status) -> str:
    """`STATUS MODE … FRAMEROBOT …` with the segments present in `status`, in §4.5 order.

    DIN/DOUT/GSIG are written as hexadecimal (CRI ≥ V17), 16 digits for DIN/DOUT.
    """
    s = status
    parts = ["STATUS"]
    if s.mode is not None:
        parts.append(f"MODE {s.mode}")
    if s.joints_setpoint_deg:
        parts.append(f"POSJOINTSETPOINT {_nums(s.joints_setpoint_deg)}")
    if s.joints_actual_deg:
        parts.append(f"POSJOINTCURRENT {_nums(s.joints_actual_deg)}")
    if s.pose_robot is not None:
        parts.append(f"POSCARTROBOT {_pose(s.pose_robot)}")
    if s.pose_platform is not None:
        pp = s.pose_platform
        parts.append(f"POSCARTPLATFORM {_nums((pp.x_mm, pp.y_mm, pp.rz_deg))}")
    if s.override_pct is not None:
        parts.append(f"OVERRIDE {_num(s.override_pct)}")
    if s.din is not None:
        parts.append(f"DIN {s.din:016X}")
    if s.dout is not None:
        parts.append(f"DOUT {s.dout:016X}")
    if s.estop is not None:
        parts.append(f"ESTOP {s.estop}")
    if s.supply_mv is not None:
        parts.append(f"SUPPLY {_num(s.supply_mv)}")
    if s.current_all_ma is not None:
        parts.append(f"CURRENTALL {_num(s.current_all_ma)}")
    if s.currents_joint_ma:
        parts.append(f"CURRENTJOINTS {_nums(s.currents_joint_ma)}")
    if s.error_summary is not None:
        parts.append(" ".join(["ERROR", s.error_summary, *map(str, s.joint_errors)]))
    if s.kinstate is not None:
        parts.append(f"KINSTATE {s.kinstate}")
    if s.opmode is not None:
        parts.append(f"OPMODE {s.opmode}")
    if s.cart_speed_mm_s is not None:
        parts.append(f"CARTSPEED {_num(s.cart_speed_mm_s)}")
    if s.gsig is not None:
        parts.append(f"GSIG {s.gsig:X}")
    if s.frame_robot is not None:
        parts.append(f"FRAMEROBOT {s.frame_robot.name} {_pose(s.frame_robot.pose)}")
    return " ".join(parts)


def encode_runstate(rs: RunState) -> str:
    """`RUNSTATE MAIN <main> <current> <ncmds> <curcmd> <runstate> <replaymode>`."""
    return (
        f"RUNSTATE {rs.scope} {rs.main_program} {rs.current_program} {rs.n_commands} "
        f"{rs.current_command} {rs.run_state} {rs.replay_mode}"
    )


def encode_cmdack(command_counter: int) -> str:
    """`CMDACK <client counter>`."""
    return f"CMDACK {command_counter}"


def encode_cmderror(command_counter: int, text: str) -> str:
    """`CMDERROR <client counter> <free text>`."""
    return f"CMDERROR {command_counter} {text}".rstrip()


def encode_active(active: bool) -> str:
    """`CMD Active true|false`, the answer to `CMD SetActive`."""
    return f"CMD Active {'true' if active else 'false'}"


def encode_execend(values: Iterable[str] = ("0", "0")) -> str:
    """`EXECEND 0 0`: the motion finished."""
    return " ".join(["EXECEND", *values])


def encode_execerror(text: str, values: Iterable[str] = ("0", "0")) -> str:
    """`EXECERROR 0 0 <text>`, e.g. text `PGLinear exception: 'Out of reach'`."""
    return " ".join(["EXECERROR", *values, text]).rstrip()


def encode_config_axes(axes: Iterable[AxisConfig]) -> str:
    """`CONFIG Axes A1 <canid> <posmin> <posmax> <velmax> A2 …` (deg, deg/s)."""
    groups = [
        f"{a.name} {a.can_id} {_nums((a.pos_min_deg, a.pos_max_deg, a.vel_max_deg_s))}"
        for a in axes
    ]
    return " ".join(["CONFIG Axes", *groups])


def encode_kinematic_limits(limits_deg: Iterable[tuple[float, float]]) -> str:
    """`CONFIG KinematicLimits <min1> <max1> <min2> <max2> …` (deg)."""
    return " ".join(["CONFIG KinematicLimits", *(_nums(pair) for pair in limits_deg)])


def encode_config(topic: str, values: Iterable[str]) -> str:
    """`CONFIG <topic> <values…>`, e.g. `CONFIG ProjectFile robotprj.xml`."""
    return " ".join(["CONFIG", topic, *values])


def encode_info(topic: str, values: Iterable[str]) -> str:
    """`INFO <topic> <values…>`, e.g. `INFO BoardTemp 21.1 …`."""
    return " ".join(["INFO", topic, *values])


def encode_text_message(text: str) -> str:
    """`MESSAGE <text>`, e.g. `MESSAGE RobotControl Version V980-14-002-3`."""
    return f"MESSAGE {text}"


def encode_controller_message(message: ControllerMessage) -> str:
    """The body for any typed controller message; `Unknown`/`Malformed` re-emit their raw text."""
    match message:
        case Status():
            return encode_status(message)
        case RunState():
            return encode_runstate(message)
        case CmdAck():
            return encode_cmdack(message.command_counter)
        case CmdError():
            return encode_cmderror(message.command_counter, message.text)
        case ActiveState():
            return encode_active(message.active)
        case ExecEnd():
            return encode_execend(message.values)
        case ExecError():
            return encode_execerror(message.text, message.values)
        case ConfigAxes():
            return encode_config_axes(message.axes)
        case ConfigKinematicLimits():
            return encode_kinematic_limits(message.limits_deg)
        case Config():
            return encode_config(message.topic, message.values)
        case Info():
            return encode_info(message.topic, message.values)
        case TextMessage():
            return encode_text_message(message.text)
        case Unknown() | Malformed():
            return f"{message.message_type} {message.body}".strip()
