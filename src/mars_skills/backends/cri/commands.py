"""Encoders for client → controller message bodies (robots.md §4.3, §4.4).

Each returns the body (`CMD Move Joint …`); `protocol.encode_frame(counter, body)` frames it.
Units are the wire's: joints in degrees (CRI coordinates, see joints.py), Cartesian positions in
mm and A, B, C in degrees (§4.6), joint speed and accelerations in percent of the maximum,
Cartesian speed in mm/s. Numbers are written fixed-point with up to 4 decimals (no exponent:
the controller's number parsing is not documented). Arguments outside the protocol's ranges
raise `CRIArgumentError` naming the valid range.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from datetime import datetime
from typing import Literal

from mars_skills.backends.cri.errors import CRIArgumentError
from mars_skills.backends.cri.messages import CartPose

N_ROBOT_AXES = 6
N_EXTERNAL_AXES = 3
N_JOG_VALUES = 9
"""ALIVEJOG always carries 9 values: A1…A6, E1…E3 (§4.3)."""
DOUT_CHANNELS = 64
MotionType = Literal["joint", "cartbase", "carttool", "platform"]
RelativeCartFrame = Literal["base", "tool"]

_MOTION_TYPE_WORDS: dict[MotionType, str] = {
    "joint": "MotionTypeJoint",
    "cartbase": "MotionTypeCartBase",
    "carttool": "MotionTypeCartTool",
    "platform": "MotionTypePlatform",
}


def format_number(x: float) -> str:
    """Fixed-point text with up to 4 decimals and at least one: 12.5 → "12.5", 0 → "0.0"."""
    if not math.isfinite(x):
        raise CRIArgumentError(f"{x!r} cannot be sent to the controller; pass a finite number")
    text = f"{x:.4f}".rstrip("0")
    text = text + "0" if text.endswith(".") else text
    return "0.0" if text == "-0.0" else text


def _values(xs: Sequence[float], n: int, what: str) -> str:
    if len(xs) != n:
        raise CRIArgumentError(f"{what} needs {n} values, got {len(xs)}")
    return " ".join(format_number(float(x)) for x in xs)


def _check_range(x: float, lo: float, hi: float, what: str) -> None:
    if not (math.isfinite(x) and lo <= x <= hi):
        raise CRIArgumentError(f"{what} {x!r} outside {lo:g}…{hi:g}")


def _acc_suffix(acc_pct: float | None) -> str:
    if acc_pct is None:
        return ""
    _check_range(acc_pct, 1.0, 100.0, "acceleration [%]")
    return f" {format_number(acc_pct)}"


def encode_hello(app: str, version: str, time_utc: datetime) -> str:
    """`INFO Hello "<app>" <version> <YYYY-MM-DDTHH:MM:SS>` (no answer expected)."""
    if '"' in app or not app.isascii() or not version or any(c.isspace() for c in version):
        raise CRIArgumentError(
            f"hello app {app!r} / version {version!r}: ASCII app without quotes, "
            "version without spaces"
        )
    return f'INFO Hello "{app}" {version} {time_utc.strftime("%Y-%m-%dT%H:%M:%S")}'


def encode_get_axes() -> str:
    """`CONFIG GetAxes`; answered by `CONFIG Axes …`."""
    return "CONFIG GetAxes"


def encode_get_kinematic_limits() -> str:
    """`CONFIG GetKinematicLimits`; answered by `CONFIG KinematicLimits …`."""
    return "CONFIG GetKinematicLimits"


def encode_set_active(active: bool) -> str:
    """`CMD SetActive true|false`; answered by `CMD Active true|false`."""
    return f"CMD SetActive {'true' if active else 'false'}"


def encode_reset() -> str:
    """`CMD Reset`: clear errors."""
    return "CMD Reset"


def encode_enable() -> str:
    """`CMD Enable`: enable the motors."""
    return "CMD Enable"


def encode_disable() -> str:
    """`CMD Disable`: disable the motors."""
    return "CMD Disable"


def encode_override(override_pct: float) -> str:
    """`CMD Override <pct>`: global speed override, 0…100 %."""
    _check_range(override_pct, 0.0, 100.0, "override [%]")
    return f"CMD Override {format_number(override_pct)}"


def encode_motion_type(motion_type: MotionType) -> str:
    """`CMD MotionTypeJoint|CartBase|CartTool|Platform`: how ALIVEJOG values are interpreted."""
    return f"CMD {_MOTION_TYPE_WORDS[motion_type]}"


def encode_alivejog(jog_pct: Sequence[float]) -> str:
    """`ALIVEJOG j1 … j6 e1 e2 e3`: the keep-alive, carrying jog velocities in % of max (±100).

    Pass 9 values, or 6 (the external axes are then 0). All zeros when not jogging.
    """
    values = [*jog_pct, 0.0, 0.0, 0.0] if len(jog_pct) == N_ROBOT_AXES else list(jog_pct)
    for v in values:
        _check_range(float(v), -100.0, 100.0, "jog velocity [%]")
    return f"ALIVEJOG {_values(values, N_JOG_VALUES, 'ALIVEJOG')}"


def encode_move_joint(
    q_deg: Sequence[float],
    speed_pct: float,
    *,
    external_deg: Sequence[float] = (0.0, 0.0, 0.0),
    acc_pct: float | None = None,
    relative: bool = False,
) -> str:
    """`CMD Move Joint a1…a6 e1 e2 e3 <vel%> [<acc%>]`, or `Move RelativeJoint` with deltas.

    `q_deg` (6,) in CRI joint coordinates; `speed_pct` 1…100 % of the maximum joint speed;
    `acc_pct` 1…100 % (controller default 40 % when omitted).
    """
    _check_range(speed_pct, 1.0, 100.0, "joint speed [%]")
    word = "RelativeJoint" if relative else "Joint"
    joints = _values(q_deg, N_ROBOT_AXES, f"Move {word} joints")
    ext = _values(external_deg, N_EXTERNAL_AXES, f"Move {word} external axes")
    return f"CMD Move {word} {joints} {ext} {format_number(speed_pct)}{_acc_suffix(acc_pct)}"


def _cart_values(pose: CartPose, external_deg: Sequence[float], what: str) -> str:
    xyzabc = (pose.x_mm, pose.y_mm, pose.z_mm, pose.a_deg, pose.b_deg, pose.c_deg)
    return f"{_values(xyzabc, 6, what)} {_values(external_deg, N_EXTERNAL_AXES, what)}"


def encode_move_cart(
    pose: CartPose,
    speed_mm_s: float,
    *,
    frame: str = "#base",
    external_deg: Sequence[float] = (0.0, 0.0, 0.0),
    acc_pct: float | None = None,
) -> str:
    """`CMD Move Cart X Y Z A B C E1 E2 E3 <vel mm/s> <frame> [<acc%>]` (controller IK, §4.4).

    `pose` is the TCP target in `frame` (default `#base`); `speed_mm_s` > 0.
    """
    if not math.isfinite(speed_mm_s) or speed_mm_s <= 0:
        raise CRIArgumentError(f"Cartesian speed {speed_mm_s!r} mm/s must be > 0")
    if not frame or any(c.isspace() for c in frame) or not frame.isascii():
        raise CRIArgumentError(f"frame name {frame!r} must be ASCII without spaces, e.g. '#base'")
    values = _cart_values(pose, external_deg, "Move Cart")
    return f"CMD Move Cart {values} {format_number(speed_mm_s)} {frame}{_acc_suffix(acc_pct)}"


def encode_move_relative_cart(
    delta: CartPose,
    speed_mm_s: float,
    *,
    frame: RelativeCartFrame = "base",
    external_deg: Sequence[float] = (0.0, 0.0, 0.0),
    acc_pct: float | None = None,
) -> str:
    """`CMD Move RelativeBase|RelativeTool dX dY dZ dA dB dC E1 E2 E3 <vel mm/s> [<acc%>]`.

    The delta is in the base or the tool frame; no frame token is sent (the public clients send
    none). The controller limits the orientation part of RelativeTool moves (§4.4).
    """
    if not math.isfinite(speed_mm_s) or speed_mm_s <= 0:
        raise CRIArgumentError(f"Cartesian speed {speed_mm_s!r} mm/s must be > 0")
    word = {"base": "RelativeBase", "tool": "RelativeTool"}[frame]
    values = _cart_values(delta, external_deg, f"Move {word}")
    return f"CMD Move {word} {values} {format_number(speed_mm_s)}{_acc_suffix(acc_pct)}"


def encode_move_stop() -> str:
    """`CMD Move Stop`: halt the running motion."""
    return "CMD Move Stop"


def encode_dout(index: int, on: bool) -> str:
    """`CMD DOUT <0..63> true|false`: set a digital output (the vacuum valve on the ReBeL)."""
    if not 0 <= index < DOUT_CHANNELS:
        raise CRIArgumentError(f"digital output {index} outside 0…{DOUT_CHANNELS - 1}")
    return f"CMD DOUT {index} {'true' if on else 'false'}"


def encode_quit() -> str:
    """`QUIT`: the controller closes the connection."""
    return "QUIT"
