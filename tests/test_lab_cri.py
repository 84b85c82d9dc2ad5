"""`mars lab serve`: our `CRIClient` against `CRIControllerSim` over loopback TCP, with the real
MuJoCo world (tabletop scene, igus ReBeL) stepping in real time."""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from mars_skills.backends.cri import (
    ActiveState,
    CartPose,
    CmdAck,
    CmdError,
    ConfigKinematicLimits,
    ControllerMessage,
    CRIClient,
    ExecError,
    Parser,
    RunState,
    Status,
    TextMessage,
    cart_pose_to_matrix,
    cri_deg_to_q_rad,
    encode_frame,
)
from mars_skills.cli import app
from mars_skills.errors import UnknownNameError
from mars_skills.lab import (
    CRIControllerSim,
    Fault,
    LabError,
    Trapezoid,
    parse_fault,
    plan_joint_move,
    solve_flange_pose,
)
from mars_skills.lab.ik import flange_frames
from mars_skills.robots import REBEL
from mars_skills.sim.world import World

MAX_SPEED_DEG_S = 45.0


@pytest.fixture
def world(make_world: Callable[..., World]) -> World:
    return make_world("tabletop", "rebel")


@pytest.fixture
def serve(world: World) -> Iterator[Callable[..., CRIControllerSim]]:
    """`serve(faults=[...])` starts a lab on an ephemeral port; all are closed after the test."""
    started: list[CRIControllerSim] = []

    def start(**kwargs: object) -> CRIControllerSim:
        sim = CRIControllerSim(world, "127.0.0.1", 0, status_rate_hz=50.0, **kwargs)  # type: ignore[arg-type]
        started.append(sim.start())
        return sim

    yield start
    for sim in started:
        sim.close()


@pytest.fixture
def connect() -> Iterator[Callable[[CRIControllerSim], CRIClient]]:
    clients: list[CRIClient] = []

    def make(sim: CRIControllerSim) -> CRIClient:
        client = CRIClient("127.0.0.1", sim.port, timeout_s=2.0)
        client.connect()
        clients.append(client)
        return client

    yield make
    for client in clients:
        client.close()


def ready(client: CRIClient) -> Status:
    result = client.take_control(ready_timeout_s=2.0)
    assert result.ok, result
    status = client.wait_status(1.0)
    assert status is not None
    return status.status


def joints(status: Status) -> np.ndarray:
    return np.array(status.joints_setpoint_deg[:6])


class RawLink:
    """A bare CRI connection whose keep-alive is whatever the test sends."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.sock.settimeout(0.05)
        self.parser = Parser()
        self.messages: list[tuple[float, ControllerMessage]] = []
        self.counter = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                return
            now = time.monotonic()
            with self._lock:
                self.messages += [(now, m) for m in self.parser.feed(data)]

    def send(self, body: str) -> None:
        self.counter += 1
        self.sock.sendall(encode_frame(self.counter, body))

    def of(self, kind: type) -> list[tuple[float, ControllerMessage]]:
        with self._lock:
            return [(t, m) for t, m in self.messages if isinstance(m, kind)]

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)
        self.sock.close()


def wait_until(check: Callable[[], object], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(0.01)
    return bool(check())


# ---------------------------------------------------------------- session


def test_greeting_hello_and_axes(serve, connect) -> None:
    client = connect(serve())
    assert client.hello().ok
    axes = client.get_axes()
    assert axes.ok
    names = [a.name for a in axes.reply.axes]
    assert names == ["A1", "A2", "A3", "A4", "A5", "A6"]
    for a, lo, hi in zip(axes.reply.axes, REBEL.q_min_rad, REBEL.q_max_rad, strict=True):
        assert (a.pos_min_deg, a.pos_max_deg) == pytest.approx((math.degrees(lo), math.degrees(hi)))
        assert a.vel_max_deg_s == pytest.approx(MAX_SPEED_DEG_S)
    assert client.wait_status(1.0) is not None
    assert client.latest(RunState) is not None
    assert "igus-REBEL/REBEL-6DOF" in client.latest(TextMessage).text


def test_power_on_state_is_disabled_until_enable(serve, connect) -> None:
    client = connect(serve())
    status = client.wait_status(1.0).status
    assert (status.kinstate, status.opmode, status.error_summary) == (99, -1, "MotorNotEnabled")
    assert all(e & 4 for e in status.joint_errors[:6])
    status = ready(client)
    assert (status.kinstate, status.opmode, status.joint_errors[:6]) == (0, 0, (0,) * 6)
    assert status.ready and status.estop == 3


def test_moving_requires_active_control(serve, connect) -> None:
    sim = serve()
    first, second = connect(sim), connect(sim)
    refused = first.move_joint([0, 0, 90, 0, 80, 0], 50)
    assert refused.status == "error" and "SetActive" in refused.reason
    assert first.set_dout(0, True).status == "error"
    ready(first)
    assert second.set_active(True).ok  # the newest asker takes control …
    assert wait_until(lambda: first.active is False, 1.0)  # … and the other is told
    status = first.wait_status(1.0).status
    assert first.move_joint(joints(status) + [5, 0, 0, 0, 0, 0], 50).status == "error"


def test_status_joints_match_the_world(serve, connect, world) -> None:
    client = connect(serve())
    status = ready(client)
    time.sleep(0.1)
    status = client.wait_status(1.0).status
    q_world = world.joint_positions()
    assert cri_deg_to_q_rad(status.joints_actual_deg[:6]) == pytest.approx(q_world, abs=2e-3)
    assert cri_deg_to_q_rad(status.joints_setpoint_deg[:6]) == pytest.approx(q_world, abs=2e-3)
    # POSCARTROBOT is the flange in the robot base frame (mm, deg)
    T_tcp = world.T_world_base @ cart_pose_to_matrix(status.pose_robot)
    T_tcp[:3, 3] += T_tcp[:3, 2] * REBEL.tcp_offset_m
    assert T_tcp[:3, 3] == pytest.approx(world.tcp_pose()[0], abs=3e-3)


# ---------------------------------------------------------------- motion


def test_joint_move_reaches_its_target_at_most_45_deg_s(serve, connect, world) -> None:
    client = connect(serve())
    start = joints(ready(client))
    delta = np.array([20.0, -10.0, 10.0, 0.0, -10.0, 30.0])
    t0 = time.monotonic()
    assert client.move_joint(start + delta, 100).ok
    samples: list[tuple[float, np.ndarray]] = []
    while (s := client.wait_status(1.0)) is not None and time.monotonic() - t0 < 3.0:
        samples.append((s.received_s, joints(s.status)))
        if np.allclose(samples[-1][1], start + delta):
            break
    result = client.wait_exec_end(3.0)
    elapsed = time.monotonic() - t0
    assert result.ok, result
    assert elapsed >= 30.0 / MAX_SPEED_DEG_S  # the longest joint travel at 45°/s
    t, q = np.array([t for t, _ in samples]), np.stack([q for _, q in samples])
    w = 5  # 0.1 s windows smooth out the STATUS arrival jitter
    speeds = np.abs(q[w:] - q[:-w]) / (t[w:] - t[:-w])[:, None]
    assert speeds.max() <= MAX_SPEED_DEG_S * 1.15
    assert speeds.max() >= MAX_SPEED_DEG_S * 0.7  # and it did run at the speed asked
    time.sleep(0.3)
    actual = np.degrees(world.joint_positions())
    assert actual == pytest.approx(start + delta, abs=0.5)
    assert client.move_joint_relative(-delta, 100).ok and client.wait_exec_end(3.0).ok
    assert joints(client.wait_status(1.0).status) == pytest.approx(start, abs=1e-6)


def test_out_of_limit_target_is_an_exec_error_without_motion(serve, connect) -> None:
    client = connect(serve())
    start = joints(ready(client))
    target = start.copy()
    target[1] = 150.0  # A2 stops at 140°
    assert client.move_joint(target, 50).ok
    result = client.wait_exec_end(1.0)
    assert result.status == "exec_error" and "A2" in result.reason
    time.sleep(0.2)
    assert joints(client.wait_status(1.0).status) == pytest.approx(start, abs=1e-9)


def test_cartesian_move_and_an_unreachable_one(serve, connect) -> None:
    client = connect(serve())
    ready(client)
    pose = client.wait_status(1.0).status.pose_robot
    up = replace(pose, z_mm=pose.z_mm + 30.0, y_mm=pose.y_mm + 20.0)
    assert client.move_cart(up, 100.0).ok
    assert client.wait_exec_end(3.0).ok
    now = client.wait_status(1.0).status.pose_robot
    assert (now.x_mm, now.y_mm, now.z_mm) == pytest.approx((up.x_mm, up.y_mm, up.z_mm), abs=0.5)
    before = joints(client.wait_status(1.0).status)
    far = CartPose(1000.0, 0.0, 300.0, 180.0, 0.0, 180.0)
    assert client.move_cart(far, 100.0).ok
    result = client.wait_exec_end(3.0)
    assert result.status == "exec_error" and "Out of reach" in result.reason
    assert joints(client.wait_status(1.0).status) == pytest.approx(before, abs=1e-9)


def test_move_stop_halts_the_arm(serve, connect) -> None:
    client = connect(serve())
    start = joints(ready(client))
    assert client.move_joint(start + [60, 0, 0, 0, 0, 0], 50).ok
    time.sleep(0.5)
    assert client.stop().ok
    assert client.wait_exec_end(1.0).status == "stopped"
    held = joints(client.wait_status(1.0).status)
    time.sleep(0.2)
    assert joints(client.wait_status(1.0).status) == pytest.approx(held, abs=1e-9)
    assert 1.0 < held[0] - start[0] < 30.0
    assert client.move_joint(start, 100).ok  # a new move is accepted after the stop


def test_alivejog_values_jog_the_joints(serve, connect) -> None:
    client = connect(serve())
    start = joints(ready(client))
    client.jog([50, 0, 0, 0, 0, 0])  # 50 % of 45°/s on A1
    time.sleep(0.6)
    client.jog([0] * 6)
    time.sleep(0.15)
    moved = joints(client.wait_status(1.0).status) - start
    assert 0.6 * 22.5 * 0.4 < moved[0] < 22.5 * 0.8
    assert np.abs(moved[1:]).max() < 1e-9


def test_dout_switches_the_vacuum(serve, connect, world) -> None:
    client = connect(serve())
    ready(client)
    assert client.set_dout(0, True).ok
    assert client.wait_status(1.0, until=lambda s: s.dout_on(0)) is not None
    assert world.gripper_state().vacuum_on
    assert client.set_dout(5, True).ok and client.set_dout(0, False).ok
    status = client.wait_status(1.0, until=lambda s: not s.dout_on(0)).status
    assert status.dout == 1 << 5
    assert not world.gripper_state().vacuum_on


# ---------------------------------------------------------------- watchdog and faults


def test_watchdog_stops_motion_and_drops_control(serve, connect) -> None:
    sim = serve()
    observer = connect(sim)
    start = joints(observer.wait_status(1.0).status)
    raw = RawLink(sim.port)
    try:
        for body in ("CMD SetActive true", "CMD Reset", "CMD Enable"):
            raw.send(body)
        assert wait_until(lambda: raw.of(ActiveState), 1.0)
        q = " ".join(f"{v:.4f}" for v in start + [90, 0, 0, 0, 0, 0])
        raw.send(f"CMD Move Joint {q} 0.0 0.0 0.0 20.0")
        for _ in range(6):
            time.sleep(0.05)
            raw.send("ALIVEJOG 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0")
        silent_from = time.monotonic()  # the keep-alive stops here
        assert wait_until(lambda: raw.of(ExecError), 2.0)
        stopped_at, error = raw.of(ExecError)[0]
        assert 0.9 <= stopped_at - silent_from <= 1.5
        assert "watchdog" in error.text  # type: ignore[attr-defined]
        assert [m.active for _, m in raw.of(ActiveState)] == [True, False]  # type: ignore[attr-defined]
        held = joints(observer.wait_status(1.0).status)
        time.sleep(0.2)
        assert joints(observer.wait_status(1.0).status) == pytest.approx(held, abs=1e-9)
        assert 1.0 < held[0] - start[0] < 20.0  # it had moved, and stopped short of the target
        assert sim.active_peer is None
    finally:
        raw.close()


def test_link_loss_closes_the_connection_and_the_lab_keeps_serving(serve, connect) -> None:
    sim = serve(faults=[("link_loss", 0.4)])
    client = connect(sim)
    ready(client)
    assert wait_until(lambda: client.link.state == "lost", 2.0)
    assert "closed" in client.link.reason
    again = connect(sim)
    assert again.wait_status(1.0) is not None
    assert sim.fired[0][0] == Fault("link_loss", 0.4)


def test_exec_error_fault_aborts_the_running_motion(serve, connect) -> None:
    client = connect(serve(faults=[("exec_error", 0.2)]))
    start = joints(ready(client))
    time.sleep(0.2)
    assert client.move_joint(start + [40, 0, 0, 0, 0, 0], 30).ok
    result = client.wait_exec_end(2.0)
    assert result.status == "exec_error" and "injected" in result.reason
    held = joints(client.wait_status(1.0).status)
    time.sleep(0.2)
    assert joints(client.wait_status(1.0).status) == pytest.approx(held, abs=1e-9)


def test_estop_refuses_motion_until_reset(serve, connect) -> None:
    client = connect(serve(faults=[("estop", 0.6)]))
    start = joints(ready(client))
    assert client.move_joint(start + [40, 0, 0, 0, 0, 0], 30).ok
    result = client.wait_exec_end(2.0)
    assert result.status == "exec_error" and "E-Stop" in result.reason
    status = client.wait_status(1.0).status
    assert status.estop == 0 and not status.ready and status.error_summary == "EStop"
    assert all(e & 2 for e in status.joint_errors[:6])
    here = joints(status)
    assert client.move_joint(here + [5, 0, 0, 0, 0, 0], 50).status == "error"
    assert client.enable().status == "error"
    assert client.reset().ok and client.enable().ok
    assert client.wait_status(1.0, until=lambda s: s.ready and s.estop == 3) is not None
    assert client.move_joint(here + [5, 0, 0, 0, 0, 0], 100).ok
    assert client.wait_exec_end(2.0).ok


# ---------------------------------------------------------------- scoring, CLI, parts


def test_score_uses_the_reset_snapshot(serve) -> None:
    sim = serve()
    assert sim.score("lift_cube") is False
    with pytest.raises(UnknownNameError, match="lift_cube"):
        sim.score("fly")


def test_cli_port_in_use_is_one_line() -> None:
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        r = CliRunner().invoke(app, ["lab", "serve", "--cri-port", str(port)])
    assert r.exit_code == 2
    assert f"port {port}" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_cli_serves_for_a_duration_and_reports_faults() -> None:
    r = CliRunner().invoke(
        app, ["lab", "serve", "--cri-port", "0", "--duration", "0.5", "--fault", "estop@0.2"]
    )
    assert r.exit_code == 0, r.stderr
    assert "fault estop at" in r.stdout and "stopped" in r.stdout
    bad = CliRunner().invoke(app, ["lab", "serve", "--fault", "boom"])
    assert bad.exit_code == 2 and "KIND@SECONDS" in bad.stderr


def test_parse_fault_and_refused_robot(make_world) -> None:
    assert parse_fault("exec_error@2.5") == Fault("exec_error", 2.5)
    for text in ("estop", "estop@-1", "melt@3"):
        with pytest.raises(LabError):
            parse_fault(text)
    with pytest.raises(LabError, match="rebel"):
        CRIControllerSim(make_world("tabletop", "ur10e"))


def test_trapezoid_rests_at_both_ends_and_respects_its_limits() -> None:
    for length in (0.01, 1.0, 5.0):
        p = Trapezoid(length, v_max=0.8, a_max=2.0)
        ts = np.linspace(0.0, p.duration_s, 400)
        s, v = np.array([p.at(t) for t in ts]).T
        assert (s[0], v[0]) == (0.0, 0.0) and (s[-1], v[-1]) == (length, 0.0)
        assert v.max() <= 0.8 + 1e-12 and np.all(np.diff(s) >= -1e-12)
        assert np.abs(np.diff(v) / np.diff(ts)).max() <= 2.0 + 1e-6


def test_joint_plan_never_exceeds_the_joint_speed_limit() -> None:
    rng = np.random.default_rng(0)
    lo, hi = np.array(REBEL.q_min_rad), np.array(REBEL.q_max_rad)
    for _ in range(20):
        q0, q1 = rng.uniform(lo, hi), rng.uniform(lo, hi)
        path = plan_joint_move(REBEL, q0, q1, 1.0, math.radians(120.0))
        qd = np.array([path.at(t)[1] for t in np.linspace(0, path.duration_s, 200)])
        assert np.abs(qd).max() <= math.radians(MAX_SPEED_DEG_S) + 1e-9
        assert path.at(path.duration_s)[0] == pytest.approx(q1)


def test_ik_recovers_poses_of_random_joint_angles() -> None:
    rng = np.random.default_rng(1)
    lo, hi = np.array(REBEL.q_min_rad), np.array(REBEL.q_max_rad)
    for _ in range(20):
        q = rng.uniform(0.8 * lo, 0.8 * hi)
        T = flange_frames(REBEL, q)[-1]
        result = solve_flange_pose(REBEL, T, q + rng.normal(0.0, 0.05, 6))
        assert result.ok, result
        assert flange_frames(REBEL, result.q_rad)[-1] == pytest.approx(T, abs=1e-3)


def test_raw_requests_limits_legacy_unknown_and_quit(serve) -> None:
    sim = serve()
    raw = RawLink(sim.port)
    try:
        raw.send("CONFIG GetKinematicLimits")
        raw.send("CMD Connect")  # legacy: accepted (§4.1)
        raw.send("CMD LoadProgram x.xml")  # not simulated: refused
        raw.send("CMD DOUT 99 true")  # malformed: refused with the reason
        assert wait_until(lambda: len(raw.of(CmdAck)) + len(raw.of(CmdError)) >= 3, 1.0)
        (_, limits), *_ = raw.of(ConfigKinematicLimits)
        assert limits.limits_deg[1] == pytest.approx((-80.0, 140.0))  # type: ignore[attr-defined]
        assert [m.command_counter for _, m in raw.of(CmdAck)] == [2]  # type: ignore[attr-defined]
        errors = {m.command_counter: m.text for _, m in raw.of(CmdError)}  # type: ignore[attr-defined]
        assert set(errors) == {3, 4} and "0..63" in errors[4]
        raw.send("QUIT")
        assert wait_until(lambda: sim.clients == 0, 1.0)
    finally:
        raw.close()
