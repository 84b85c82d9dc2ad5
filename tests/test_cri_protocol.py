"""CRI wire format without sockets: framing, counters, encoders, the streaming parser, joints."""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest

from mars_skills.backends.cri import (
    CRI_SIGN,
    CRI_ZERO_DEG,
    ActiveState,
    AxisConfig,
    CartPose,
    CmdAck,
    CmdError,
    Config,
    ConfigAxes,
    ConfigKinematicLimits,
    ControllerMessage,
    CRIArgumentError,
    ExecEnd,
    ExecError,
    FrameSplitter,
    Info,
    Malformed,
    MessageCounter,
    Parser,
    PlatformPose,
    RobotFrame,
    RunState,
    Status,
    TextMessage,
    Unknown,
    cart_pose_to_matrix,
    cri_deg_to_q_rad,
    encode_frame,
    matrix_to_cart_pose,
    next_counter,
    q_rad_to_cri_deg,
)
from mars_skills.backends.cri import commands as c
from mars_skills.backends.cri.client_messages import (
    AliveJog,
    BadRequest,
    ClientMessage,
    ConfigRequest,
    Hello,
    MoveCart,
    MoveJoint,
    MoveStop,
    OtherCommand,
    OtherRequest,
    Quit,
    SetActive,
    SetDout,
    SetMotionType,
    SetOverride,
    SimpleCommand,
    decode_client_message,
)
from mars_skills.backends.cri.decode import STATUS_SEGMENT_ARITY
from mars_skills.backends.cri.replies import encode_controller_message
from mars_skills.robots import REBEL, flange_pose

# The STATUS sample of robots.md §4.5 (CRI-Python-Lib's parser test), split over lines as sent.
_SIXTEEN = " ".join(f"{i:.2f}" for i in range(1, 17))  # 1.00 2.00 … 16.00
STATUS_SAMPLE = f"""CRISTART 1234 STATUS MODE joint
POSJOINTSETPOINT {_SIXTEEN}
POSJOINTCURRENT {_SIXTEEN}
POSCARTROBOT 10.0 20.0 30.0 0.00 90.00 0.00
POSCARTPLATFORM 10.0 20.0 180.00
OVERRIDE 80.0
DIN 0000000000000FF00 DOUT 0000000000000FF00
ESTOP 3 SUPPLY 23000 CURRENTALL 2600
CURRENTJOINTS 10 20 30 40 50 60 70 80 90 100 110 120 130 140 150 160
ERROR no_error 255 255 255 255 255 255 255 255 255 255 255 255 255 255 255 255
KINSTATE 30
OPMODE -1
CARTSPEED 123.4
GSIG 00ff00ff00ff
FRAMEROBOT MyFrame 1.0 2.0 3.0 4.0 5.0 6.0
CRIEND
""".encode()

OTHER_SAMPLES = (
    b"CRISTART 1234 RUNSTATE MAIN testmotion.xml pickpart.xml 12 3 0 2 CRIEND\n"
    b"CRISTART 4 CMD Active true CRIEND\n"
    b"CRISTART 1 MESSAGE RobotControl Version V980-14-002-3 CRIEND\n"
    b"CRISTART 1234 CONFIG ProjectFile robotprj.xml CRIEND\n"
    b"CRISTART 1234 CMDACK 123 CRIEND\n"
    b"CRISTART 1234 CMDERROR 123 There was an exception CRIEND\n"
    b"CRISTART 1234 EXECEND 0 0 CRIEND\n"
    b"CRISTART 67 EXECERROR 0 0 PGLinear exception: 'Out of reach' CRIEND\n"
    b"CRISTART 6789 INFO BoardTemp 21.1 22.2 CRIEND\n"
    b"CRISTART 1234 CYCLESTAT 9.5 12.3 CRIEND\n"
)

STREAM = STATUS_SAMPLE + OTHER_SAMPLES


def _parse(data: bytes) -> list[ControllerMessage]:
    return Parser().feed(data)


# ----- framing and counters -----------------------------------------------------------------


def test_frame_text_is_exact() -> None:
    assert encode_frame(17, "CMD Reset") == b"CRISTART 17 CMD Reset CRIEND\n"


@pytest.mark.parametrize("bad", [0, 10000, -1])
def test_frame_rejects_counters_outside_range(bad: int) -> None:
    with pytest.raises(CRIArgumentError, match="1…9999"):
        encode_frame(bad, "CMD Reset")


@pytest.mark.parametrize("body", ["", "CMD CRIEND", "MESSAGE grüß"])
def test_frame_rejects_bodies_that_would_break_framing(body: str) -> None:
    with pytest.raises(CRIArgumentError):
        encode_frame(1, body)


def test_counter_wraps_from_9999_to_1() -> None:
    assert next_counter(1) == 2
    assert next_counter(9998) == 9999
    assert next_counter(9999) == 1
    counter = MessageCounter(first=9998)
    assert [counter.take() for _ in range(4)] == [9998, 9999, 1, 2]


def test_counter_starts_at_1() -> None:
    assert MessageCounter().take() == 1


# ----- client → controller encoders ---------------------------------------------------------

ENCODED = [
    (
        c.encode_hello("mars-skills", "0.1.0", datetime(2026, 12, 18, 9, 5, 7, tzinfo=UTC)),
        'INFO Hello "mars-skills" 0.1.0 2026-12-18T09:05:07',
    ),
    (c.encode_get_axes(), "CONFIG GetAxes"),
    (c.encode_get_kinematic_limits(), "CONFIG GetKinematicLimits"),
    (c.encode_set_active(True), "CMD SetActive true"),
    (c.encode_set_active(False), "CMD SetActive false"),
    (c.encode_reset(), "CMD Reset"),
    (c.encode_enable(), "CMD Enable"),
    (c.encode_disable(), "CMD Disable"),
    (c.encode_override(80), "CMD Override 80.0"),
    (c.encode_motion_type("cartbase"), "CMD MotionTypeCartBase"),
    (c.encode_alivejog([0.0] * 9), "ALIVEJOG 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0"),
    (
        c.encode_alivejog([10, -20.5, 0, 0, 0, 100]),
        "ALIVEJOG 10.0 -20.5 0.0 0.0 0.0 100.0 0.0 0.0 0.0",
    ),
    (
        c.encode_move_joint([0, -20, 110, 0, 90, 0], 50),
        "CMD Move Joint 0.0 -20.0 110.0 0.0 90.0 0.0 0.0 0.0 0.0 50.0",
    ),
    (
        c.encode_move_joint([1.23456, 0, 0, 0, 0, -0.00001], 12.5, acc_pct=40),
        "CMD Move Joint 1.2346 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 12.5 40.0",
    ),
    (
        c.encode_move_joint([5, 0, 0, 0, 0, 0], 10, relative=True),
        "CMD Move RelativeJoint 5.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 10.0",
    ),
    (
        c.encode_move_cart(CartPose(217.395, 0, 350.155, 180, 0, 180), 100),
        "CMD Move Cart 217.395 0.0 350.155 180.0 0.0 180.0 0.0 0.0 0.0 100.0 #base",
    ),
    (
        c.encode_move_cart(CartPose(1, 2, 3, 4, 5, 6), 20, frame="#user", acc_pct=30),
        "CMD Move Cart 1.0 2.0 3.0 4.0 5.0 6.0 0.0 0.0 0.0 20.0 #user 30.0",
    ),
    (
        c.encode_move_relative_cart(CartPose(0, 0, -10, 0, 0, 0), 50),
        "CMD Move RelativeBase 0.0 0.0 -10.0 0.0 0.0 0.0 0.0 0.0 0.0 50.0",
    ),
    (
        c.encode_move_relative_cart(CartPose(0, 0, 5, 0, 0, 0), 25, frame="tool"),
        "CMD Move RelativeTool 0.0 0.0 5.0 0.0 0.0 0.0 0.0 0.0 0.0 25.0",
    ),
    (c.encode_move_stop(), "CMD Move Stop"),
    (c.encode_dout(21, True), "CMD DOUT 21 true"),
    (c.encode_dout(0, False), "CMD DOUT 0 false"),
    (c.encode_quit(), "QUIT"),
]


@pytest.mark.parametrize(("body", "expected"), ENCODED, ids=[e for _, e in ENCODED])
def test_client_encoders_exact_text(body: str, expected: str) -> None:
    assert body == expected
    assert len(encode_frame(9999, body)) <= 256


@pytest.mark.parametrize(
    "call",
    [
        lambda: c.encode_move_joint([0] * 6, 0),
        lambda: c.encode_move_joint([0] * 6, 101),
        lambda: c.encode_move_joint([0] * 5, 50),
        lambda: c.encode_move_joint([0, 0, 0, 0, 0, math.nan], 50),
        lambda: c.encode_move_joint([0] * 6, 50, acc_pct=0),
        lambda: c.encode_move_cart(CartPose(0, 0, 0, 0, 0, 0), 0),
        lambda: c.encode_move_cart(CartPose(0, 0, 0, 0, 0, 0), 10, frame="my frame"),
        lambda: c.encode_alivejog([101] + [0] * 8),
        lambda: c.encode_alivejog([0] * 7),
        lambda: c.encode_dout(64, True),
        lambda: c.encode_dout(-1, True),
        lambda: c.encode_override(120),
        lambda: c.encode_hello('say "hi"', "1", datetime(2026, 1, 1, tzinfo=UTC)),
    ],
)
def test_client_encoders_reject_bad_arguments_with_the_range(call: object) -> None:
    with pytest.raises(CRIArgumentError):
        call()  # type: ignore[operator]


# ----- the parser on the reference's messages -----------------------------------------------


def test_status_sample_parses_every_field() -> None:
    (status,) = _parse(STATUS_SAMPLE)
    assert isinstance(status, Status)
    assert status.mode == "joint"
    assert status.joints_setpoint_deg == tuple(float(i) for i in range(1, 17))
    assert status.joints_actual_deg == tuple(float(i) for i in range(1, 17))
    assert status.pose_robot == CartPose(10.0, 20.0, 30.0, 0.0, 90.0, 0.0)
    assert status.pose_platform == PlatformPose(10.0, 20.0, 180.0)
    assert status.override_pct == 80.0
    assert status.din == status.dout == 0xFF00
    assert status.estop == 3 and status.estop_circuit_ok and status.main_relay_closed
    assert status.supply_mv == 23000.0 and status.current_all_ma == 2600.0
    assert status.currents_joint_ma == tuple(10.0 * i for i in range(1, 17))
    assert status.error_summary == "no_error" and status.no_error
    assert status.joint_errors == (255,) * 16
    assert "motor not enabled" in status.joint_error_names(0)
    assert status.kinstate == 30 and not status.ready
    assert status.opmode == -1
    assert status.cart_speed_mm_s == 123.4
    assert status.gsig == 0x00FF00FF00FF
    assert status.frame_robot == RobotFrame("MyFrame", CartPose(1, 2, 3, 4, 5, 6))
    assert status.unknown_segments == ()
    assert status.dout_on(8) and status.dout_on(15) and not status.dout_on(7)
    assert status.din_on(8) and not status.din_on(16)


def test_other_reference_messages_parse_to_their_types() -> None:
    messages = _parse(OTHER_SAMPLES)
    assert messages == [
        RunState("MAIN", "testmotion.xml", "pickpart.xml", 12, 3, 0, 2),
        ActiveState(True),
        TextMessage("RobotControl Version V980-14-002-3"),
        Config("ProjectFile", ("robotprj.xml",)),
        CmdAck(123),
        CmdError(123, "There was an exception"),
        ExecEnd(("0", "0")),
        ExecError("PGLinear exception: 'Out of reach'", ("0", "0")),
        Info("BoardTemp", ("21.1", "22.2")),
        Unknown("CYCLESTAT", "9.5 12.3"),
    ]


def test_config_axes_and_limits() -> None:
    axes, limits = _parse(
        b"CRISTART 3 CONFIG Axes A1 1 -179 179 45 A2 2 -90 150 45 CRIEND\n"
        b"CRISTART 4 CONFIG KinematicLimits -179 179 -90 150 CRIEND\n"
    )
    assert axes == ConfigAxes(
        (AxisConfig("A1", 1, -179.0, 179.0, 45.0), AxisConfig("A2", 2, -90.0, 150.0, 45.0))
    )
    assert limits == ConfigKinematicLimits(((-179.0, 179.0), (-90.0, 150.0)))


def test_decimal_io_masks_for_old_controllers() -> None:
    (status,) = Parser(io_mask_base=10).feed(b"CRISTART 1 STATUS DIN 256 DOUT 3 CRIEND")
    assert isinstance(status, Status)
    assert status.din == 256 and status.dout == 3


def test_unknown_status_segments_are_skipped_and_named() -> None:
    (status,) = _parse(b"CRISTART 1 STATUS MODE joint NEWTHING 1 2 3 KINSTATE 0 CRIEND")
    assert isinstance(status, Status)
    assert status.unknown_segments == ("NEWTHING",)
    assert status.kinstate == 0 and status.mode == "joint"


def test_platform_spelling_variant() -> None:
    (status,) = _parse(b"CRISTART 1 STATUS POSCARTPLATTFORM 1 2 3 CRIEND")
    assert isinstance(status, Status)
    assert status.pose_platform == PlatformPose(1.0, 2.0, 3.0)


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"CRISTART 1 STATUS POSCARTROBOT 1 2 3.0.1 4 5 6 CRIEND", "POSCARTROBOT: '3.0.1'"),
        (b"CRISTART 1 STATUS POSCARTROBOT 1 2 3 KINSTATE 0 CRIEND", "expected 6 values, got 3"),
        (b"CRISTART 1 STATUS KINSTATE 1.5 CRIEND", "KINSTATE: '1.5' is not an integer"),
        (b"CRISTART 1 STATUS DOUT xyz CRIEND", "DOUT: 'xyz' is not a hexadecimal"),
        (b"CRISTART 1 STATUS OVERRIDE 1_0 CRIEND", "OVERRIDE: '1_0' is not a number"),
        (b"CRISTART 1 CMDACK abc CRIEND", "CMDACK: 'abc' is not an integer"),
        (b"CRISTART 1 CMDACK CRIEND", "missing the command counter"),
        (b"CRISTART 1 CMDERROR x oops CRIEND", "CMDERROR: 'x'"),
        (b"CRISTART 1 RUNSTATE MAIN a.xml b.xml 1 2 CRIEND", "expected 7 values, got 5"),
        (b"CRISTART 1 CONFIG Axes A1 1 2 3 CRIEND", "not a multiple of 5"),
        (b"CRISTART 1 CONFIG Axes A1 x 2 3 4 CRIEND", "CONFIG Axes A1: 'x'"),
        (b"CRISTART 1 CMD Active maybe CRIEND", "not true|false"),
        (b"CRISTART 1 CRIEND", "empty message"),
    ],
)
def test_bad_content_gives_malformed_with_reason(data: bytes, reason: str) -> None:
    (message,) = _parse(data)
    assert isinstance(message, Malformed)
    assert reason in message.reason


# ----- the parser on awkward byte streams ---------------------------------------------------


def test_byte_at_a_time_equals_whole() -> None:
    whole = _parse(STREAM)
    parser = Parser()
    pieces = [m for i in range(len(STREAM)) for m in parser.feed(STREAM[i : i + 1])]
    assert pieces == whole
    assert len(whole) == 11
    assert parser.skipped_bytes == 0


def test_every_split_point_gives_the_same_messages() -> None:
    data = b"CRISTART 1 CMDACK 5 CRIEND CRISTART 2 EXECEND 0 0 CRIEND\n"
    whole = _parse(data)
    for cut in range(len(data) + 1):
        parser = Parser()
        assert parser.feed(data[:cut]) + parser.feed(data[cut:]) == whole, cut


def test_concatenated_without_separator() -> None:
    data = b"CRISTART 1 CMDACK 5 CRIENDCRISTART 2 CMDACK 6 CRIENDCRISTART 3 EXECEND 0 0 CRIEND"
    assert _parse(data) == [CmdAck(5), CmdAck(6), ExecEnd(("0", "0"))]


def test_garbage_is_skipped_counted_and_the_parser_resyncs() -> None:
    parser = Parser()
    data = b"xx\x00\xffjunk CRISTART 1 CMDACK 5 CRIEND noise\r\nCRISTART 2 CMDACK 6 CRIEND"
    assert parser.feed(data) == [CmdAck(5), CmdAck(6)]
    assert parser.skipped_bytes == len(b"xx\x00\xffjunk") + len(b"noise")


def test_garbage_ending_like_a_start_marker_is_held_back() -> None:
    parser = Parser()
    assert parser.feed(b"zzzCRIST") == []
    assert parser.skipped_bytes == 3
    assert parser.feed(b"ART 1 CMDACK 9 CRIEND") == [CmdAck(9)]


def test_unterminated_frame_is_dropped_at_the_next_start() -> None:
    parser = Parser()
    data = b"CRISTART 1 CONFIG Axes A1 1 2 3 4\nCRISTART 2 CMDACK 7 CRIEND"
    assert parser.feed(data) == [CmdAck(7)]
    assert parser.dropped_frames == 1


def test_runaway_frame_is_dropped() -> None:
    splitter = FrameSplitter(max_message_bytes=100)
    assert splitter.feed(b"CRISTART 1 STATUS " + b"1 " * 100) == []
    assert splitter.dropped_frames == 1
    assert splitter.feed(b"CRISTART 2 CMDACK 1 CRIEND")[0].message_type == "CMDACK"


def test_splitter_reads_client_messages_for_a_simulator() -> None:
    (frame,) = FrameSplitter().feed(encode_frame(42, c.encode_move_joint([0] * 6, 20)))
    assert frame.counter == 42 and frame.message_type == "CMD"
    assert frame.tokens[:2] == ("Move", "Joint") and frame.tokens[-1] == "20.0"


# ----- controller → client encoders round-trip through the parser --------------------------


def _random_status(rng: np.random.Generator) -> Status:
    def floats(n: int) -> tuple[float, ...]:
        return tuple(float(x) for x in rng.uniform(-180, 180, n))

    return Status(
        mode="joint",
        joints_setpoint_deg=floats(16),
        joints_actual_deg=floats(16),
        pose_robot=CartPose(*floats(6)),
        pose_platform=PlatformPose(*floats(3)),
        override_pct=float(rng.uniform(0, 100)),
        din=int(rng.integers(0, 2**63)),
        dout=int(rng.integers(0, 2**63)),
        estop=int(rng.integers(0, 4)),
        supply_mv=24000.0,
        current_all_ma=float(rng.uniform(0, 3000)),
        currents_joint_ma=floats(16),
        error_summary="NoError",
        joint_errors=tuple(int(x) for x in rng.integers(0, 256, 16)),
        kinstate=0,
        opmode=0,
        cart_speed_mm_s=float(rng.uniform(0, 500)),
        gsig=int(rng.integers(0, 2**40)),
        frame_robot=RobotFrame("#base", CartPose(*floats(6))),
    )


def test_controller_messages_round_trip_exactly() -> None:
    rng = np.random.default_rng(7)
    messages: list[ControllerMessage] = [_random_status(rng) for _ in range(5)]
    messages += _parse(STREAM)
    messages += [
        ConfigAxes((AxisConfig("A1", 1, -179.0, 179.0, 45.0),)),
        ConfigKinematicLimits(((-179.0, 179.0),)),
        Status(),
    ]
    data = b"".join(
        encode_frame(i % 9999 + 1, encode_controller_message(m)) for i, m in enumerate(messages)
    )
    assert _parse(data) == messages


def test_ready_needs_kinstate_0_and_no_error() -> None:
    assert Status(kinstate=0, error_summary="NoError").ready
    assert not Status(kinstate=99, error_summary="NoError").ready
    assert not Status(kinstate=0, error_summary="MotorNotEnabled").ready
    assert not Status().estop_circuit_ok


# ----- joints: CRI degrees ↔ our radians ----------------------------------------------------


def test_cri_convention_is_identity_in_degrees() -> None:
    # §3.3: CRI zero = straight up = our REBEL zero (AIRLab chain, offset 0); §3.1 sample: signs +.
    assert CRI_ZERO_DEG == (0.0,) * 6
    assert CRI_SIGN == (1,) * 6


def test_joint_round_trip_is_exact_to_rounding() -> None:
    rng = np.random.default_rng(3)
    for q in rng.uniform(-math.pi, math.pi, (200, 6)):
        back = cri_deg_to_q_rad(q_rad_to_cri_deg(q))
        np.testing.assert_allclose(back, q, rtol=0, atol=1e-14)
    for a in rng.uniform(-179, 179, (200, 6)):
        np.testing.assert_allclose(q_rad_to_cri_deg(cri_deg_to_q_rad(a)), a, rtol=0, atol=1e-12)


def test_home_posture_maps_to_its_cri_angles() -> None:
    np.testing.assert_allclose(q_rad_to_cri_deg(REBEL.q_home_rad), (0, 6, 89, 0, 85, 0), atol=1e-12)


def test_joint_limits_map_to_the_cri_limits() -> None:
    # §3.4, CRI coordinates: A1/A4/A6 ±179, A2/A3 −80…+140 (URDF safety limits), A5 ±95.
    np.testing.assert_allclose(q_rad_to_cri_deg(REBEL.q_min_rad), (-179, -80, -80, -179, -95, -179))
    np.testing.assert_allclose(q_rad_to_cri_deg(REBEL.q_max_rad), (179, 140, 140, 179, 95, 179))


def test_straight_up_zero_puts_the_flange_at_912_mm() -> None:
    T = flange_pose(REBEL, cri_deg_to_q_rad((0, 0, 0, 0, 0, 0)))
    np.testing.assert_allclose(T[:3, 3], (0.0, 0.0, 0.912), atol=1e-9)


def test_cri_sample_posture_gives_the_controller_pose() -> None:
    # §3.1: `#position 217.395 0 350.155 180 3.6e-05 180` at CRI joints (0, −20, 110, 0, 90, 0);
    # our FK gives flange (215.9, 0, 348.7) mm, tool down (A, B, C = 180, 0, 180).
    T = flange_pose(REBEL, cri_deg_to_q_rad((0, -20, 110, 0, 90, 0)))
    np.testing.assert_allclose(T[:3, 3] * 1000, (215.9, 0.0, 348.7), atol=0.1)
    np.testing.assert_allclose(T[:3, 3] * 1000, (217.395, 0.0, 350.155), atol=1.6)
    np.testing.assert_allclose(T[:3, :3], np.diag([-1.0, 1.0, -1.0]), atol=1e-9)


def test_joint_functions_need_six_values() -> None:
    with pytest.raises(CRIArgumentError, match="joints_setpoint_deg"):
        cri_deg_to_q_rad(tuple(range(16)))


# ----- Cartesian poses: mm + A, B, C (Z-Y'-X'') ↔ (4, 4) in metres -------------------------


def test_tool_down_is_a_180_0_180() -> None:
    T = cart_pose_to_matrix(CartPose(217.395, 0.0, 350.155, 180.0, 0.0, 180.0))
    np.testing.assert_allclose(T[:3, :3], np.diag([-1.0, 1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], (0.217395, 0.0, 0.350155))


def test_abc_order_is_z_then_y_then_x() -> None:
    R = cart_pose_to_matrix(CartPose(0, 0, 0, 90, 0, 0))[:3, :3]
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    R = cart_pose_to_matrix(CartPose(0, 0, 0, 90, 90, 0))[:3, :3]
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 0, -1], atol=1e-12)  # Rz(90)·Ry(90)·x


def test_cart_pose_round_trip() -> None:
    rng = np.random.default_rng(11)
    for row in np.column_stack(
        [
            rng.uniform(-600, 600, (100, 3)),
            rng.uniform(-179, 179, (100, 1)),
            rng.uniform(-89, 89, (100, 1)),
            rng.uniform(-179, 179, (100, 1)),
        ]
    ):
        pose = CartPose(*(float(v) for v in row))
        back = matrix_to_cart_pose(cart_pose_to_matrix(pose))
        np.testing.assert_allclose(
            (back.x_mm, back.y_mm, back.z_mm, back.a_deg, back.b_deg, back.c_deg),
            row,
            atol=1e-9,
        )


def test_gimbal_lock_keeps_the_rotation() -> None:
    T = cart_pose_to_matrix(CartPose(1, 2, 3, 30, 90, 20))
    back = matrix_to_cart_pose(T)
    assert back.c_deg == 0.0
    np.testing.assert_allclose(cart_pose_to_matrix(back), T, atol=1e-9)


def test_fk_of_the_sample_posture_matches_the_controller_pose() -> None:
    T = flange_pose(REBEL, cri_deg_to_q_rad((0, -20, 110, 0, 90, 0)))
    reported = cart_pose_to_matrix(CartPose(217.395, 0, 350.155, 180, 3.57994e-05, 180))
    np.testing.assert_allclose(T[:3, :3], reported[:3, :3], atol=1e-6)
    np.testing.assert_allclose(T[:3, 3], reported[:3, 3], atol=0.0016)


# ----- client messages decoded for a simulator (the inverse of commands.py) ----------------

HELLO_TIME = datetime(2026, 12, 18, 9, 5, 7, tzinfo=UTC)
DECODED: list[tuple[str, ClientMessage]] = [
    (c.encode_alivejog([10, 0, 0, 0, 0, -5]), AliveJog((10.0, 0, 0, 0, 0, -5.0, 0, 0, 0))),
    (c.encode_hello("mars", "0.1.0", HELLO_TIME), Hello("mars", "0.1.0", "2026-12-18T09:05:07")),
    (c.encode_get_axes(), ConfigRequest("GetAxes")),
    (c.encode_get_kinematic_limits(), ConfigRequest("GetKinematicLimits")),
    (c.encode_set_active(True), SetActive(True)),
    (c.encode_set_active(False), SetActive(False)),
    (c.encode_reset(), SimpleCommand("Reset")),
    (c.encode_enable(), SimpleCommand("Enable")),
    (c.encode_disable(), SimpleCommand("Disable")),
    (c.encode_override(80), SetOverride(80.0)),
    (c.encode_motion_type("carttool"), SetMotionType("carttool")),
    (
        c.encode_move_joint([0, -20, 110, 0, 90, 0], 50),
        MoveJoint((0, -20, 110, 0, 90, 0), (0, 0, 0), 50.0, None, False),
    ),
    (
        c.encode_move_joint([5, 0, 0, 0, 0, 0], 10, acc_pct=30, relative=True),
        MoveJoint((5, 0, 0, 0, 0, 0), (0, 0, 0), 10.0, 30.0, True),
    ),
    (
        c.encode_move_cart(CartPose(1, 2, 3, 180, 0, 180), 100, acc_pct=20),
        MoveCart(CartPose(1, 2, 3, 180, 0, 180), (0, 0, 0), 100.0, "#base", 20.0, False),
    ),
    (
        c.encode_move_relative_cart(CartPose(0, 0, 5, 0, 0, 0), 25, frame="tool"),
        MoveCart(CartPose(0, 0, 5, 0, 0, 0), (0, 0, 0), 25.0, "tool", None, True),
    ),
    (c.encode_move_stop(), MoveStop()),
    (c.encode_dout(21, True), SetDout(21, True)),
    (c.encode_quit(), Quit()),
    ("CMD Connect", OtherCommand(("Connect",))),
    ("SYSTEM GetBoardTemp", OtherRequest("SYSTEM", "GetBoardTemp")),
]


@pytest.mark.parametrize(("body", "expected"), DECODED, ids=[b for b, _ in DECODED])
def test_client_messages_decode_to_their_values(body: str, expected: ClientMessage) -> None:
    (frame,) = FrameSplitter().feed(encode_frame(7, body))
    assert decode_client_message(frame) == expected


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        ("ALIVEJOG 0 0 0", "expected 9 numbers, got 3"),
        ("CMD Move Joint 0 0 0 0 0 0 0 0 0 fast", "'fast' is not a number"),
        ("CMD Move Cart 1 2 3", "expected X Y Z"),
        ("CMD DOUT 64 true", "<0..63>"),
        ("CMD SetActive yes", "not true|false"),
        ("INFO Hello mars 1 now", 'expected "<app>"'),
    ],
)
def test_bad_client_messages_give_the_reason(body: str, reason: str) -> None:
    (frame,) = FrameSplitter().feed(encode_frame(7, body))
    message = decode_client_message(frame)
    assert isinstance(message, BadRequest) and reason in message.reason


def test_random_input_never_raises_and_valid_frames_survive() -> None:
    rng = np.random.default_rng(5)
    vocab = [*STATUS_SEGMENT_ARITY, "STATUS", "CMDACK", "CRISTART", "CRIEND", "1.5", "-3", "x"]
    for _ in range(200):
        noise = bytes(rng.integers(0, 256, int(rng.integers(0, 60)), dtype=np.uint8))
        words = " ".join(rng.choice(vocab, int(rng.integers(0, 30))))
        types = ["STATUS", "CMDACK", "RUNSTATE", "CONFIG", "EXECERROR", "CMD"]
        fuzz = f"CRISTART 3 {rng.choice(types)} {words} CRIEND".encode()
        parser = Parser()
        parser.feed(noise + fuzz)
        tail = parser.feed(b" garbage CRISTART 9 CMDACK 42 CRIEND")
        assert tail[-1] == CmdAck(42)
