"""`CRIClient` against a real loopback TCP server: a small fake CRI controller in a thread."""

from __future__ import annotations

import contextlib
import itertools
import socket
import threading
import time
from collections.abc import Callable, Iterator

import pytest

from mars_skills.backends.cri import (
    AxisConfig,
    CartPose,
    ConfigAxes,
    CRIArgumentError,
    CRIClient,
    CRIConnectionError,
    Frame,
    FrameSplitter,
    RunState,
    Status,
    encode_frame,
    next_counter,
)
from mars_skills.backends.cri import replies as r

LINK_TIMEOUT_S = 0.3


class FakeController:
    """One-client CRI controller on 127.0.0.1:<ephemeral>, built from our own codecs.

    Streams STATUS (and RUNSTATE) every `status_period_s`, answers CMD with CMDACK (CMDERROR for
    words in `reject`, nothing for words in `mute`), SetActive with `CMD Active`, GetAxes with
    `CONFIG Axes`, and sends EXECEND `exec_delay_s` after a move (EXECERROR when `exec_error` is
    set; never when `exec_delay_s` is None). `hold_acks` collects that many acks and sends them
    in reverse order. `drop()` closes the link; `streaming = False` goes silent.
    """

    def __init__(self, status_period_s: float = 0.02) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.server.settimeout(2.0)
        self.port = self.server.getsockname()[1]
        self.status_period_s = status_period_s
        self.streaming = True
        self.reject: set[str] = set()
        self.mute: set[str] = set()
        self.exec_delay_s: float | None = 0.05
        self.exec_error = ""
        self.hold_acks = 0
        self.garbage = b""
        self.frames: list[tuple[float, Frame]] = []
        self.dout = 0
        self.enabled = False
        self.enable_works = True
        self._held: list[str] = []
        self._exec_at: float | None = None
        self._counter = 1
        self._drop = threading.Event()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def received(self, message_type: str) -> list[tuple[float, Frame]]:
        with self._lock:
            return [(t, f) for t, f in self.frames if f.message_type == message_type]

    def drop(self) -> None:
        self._drop.set()

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)
        self.server.close()

    def _send(self, conn: socket.socket, body: str) -> None:
        conn.sendall(encode_frame(self._counter, body))
        self._counter = next_counter(self._counter)

    def _status(self) -> Status:
        return Status(
            mode="joint",
            joints_setpoint_deg=(0.0, -20.0, 110.0, 0.0, 90.0, 0.0) + (0.0,) * 10,
            joints_actual_deg=(0.0, -20.0, 110.0, 0.0, 90.0, 0.0) + (0.0,) * 10,
            pose_robot=CartPose(217.395, 0.0, 350.155, 180.0, 0.0, 180.0),
            dout=self.dout,
            error_summary="NoError" if self.enabled else "MotorNotEnabled",
            joint_errors=(0 if self.enabled else 4,) * 16,
            kinstate=0 if self.enabled else 99,
            opmode=0 if self.enabled else -1,
        )

    def _handle(self, conn: socket.socket, frame: Frame) -> None:
        words = frame.tokens
        counter = frame.counter or 0
        if frame.message_type == "QUIT":
            self._drop.set()
        elif frame.message_type == "CONFIG" and words == ("GetAxes",):
            axes = [AxisConfig(f"A{i}", i, -179.0, 179.0, 45.0) for i in range(1, 7)]
            self._send(conn, r.encode_config_axes(axes))
        elif frame.message_type == "CMD" and words:
            key = " ".join(words[:2]) if words[0] == "Move" else words[0]
            if key in self.mute:
                return
            if key in self.reject:
                self._send(conn, r.encode_cmderror(counter, f"{key} not allowed"))
                return
            if key == "SetActive":
                self._send(conn, r.encode_cmdack(counter))
                self._send(conn, r.encode_active(words[1] == "true"))
                return
            if key in ("Enable", "Disable"):
                self.enabled = key == "Enable" and self.enable_works
            if key == "DOUT":
                bit = 1 << int(words[1])
                self.dout = self.dout | bit if words[2] == "true" else self.dout & ~bit
            if key == "Move Stop":
                self._exec_at = None
            elif key.startswith("Move") and self.exec_delay_s is not None:
                self._exec_at = time.monotonic() + self.exec_delay_s
            self._held.append(r.encode_cmdack(counter))
            if len(self._held) >= self.hold_acks:
                for body in reversed(self._held):
                    self._send(conn, body)
                self._held.clear()

    def _serve(self, conn: socket.socket) -> None:
        splitter = FrameSplitter()
        conn.settimeout(0.005)
        next_status = time.monotonic()
        while not (self._stop.is_set() or self._drop.is_set()):
            try:
                data = conn.recv(65536)
            except TimeoutError:
                data = None
            if data == b"":
                return
            now = time.monotonic()
            for frame in splitter.feed(data or b""):
                with self._lock:
                    self.frames.append((now, frame))
                self._handle(conn, frame)
            if self._exec_at is not None and now >= self._exec_at:
                self._exec_at = None
                if self.exec_error:
                    self._send(conn, r.encode_execerror(self.exec_error))
                else:
                    self._send(conn, r.encode_execend())
            if self.streaming and now >= next_status:
                next_status = now + self.status_period_s
                if self.garbage:
                    conn.sendall(self.garbage)
                self._send(conn, r.encode_status(self._status()))
                self._send(conn, r.encode_runstate(RunState("MAIN", "a.xml", "a.xml", 0, 0, 0, 0)))

    def _run(self) -> None:
        try:
            conn, _ = self.server.accept()
        except OSError:
            return
        with conn, contextlib.suppress(OSError):
            self._serve(conn)


@pytest.fixture
def fake() -> Iterator[FakeController]:
    controller = FakeController()
    yield controller
    controller.close()


@pytest.fixture
def client(fake: FakeController) -> Iterator[CRIClient]:
    with CRIClient(
        "127.0.0.1", fake.port, timeout_s=1.0, status_timeout_s=LINK_TIMEOUT_S
    ) as cri_client:
        yield cri_client


def wait_until(predicate: Callable[[], bool], timeout_s: float = 1.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


# ----- link, status, keep-alive -------------------------------------------------------------


def test_status_arrives_with_its_receive_time(client: CRIClient) -> None:
    sample = client.wait_status(1.0)
    assert sample is not None
    assert sample.status.joints_setpoint_deg[:6] == (0.0, -20.0, 110.0, 0.0, 90.0, 0.0)
    assert not sample.status.ready  # a fresh controller is disabled (KINSTATE 99)
    assert sample.status.kinstate == 99 and sample.status.joint_error_names(0) == (
        "motor not enabled",
    )
    assert 0 <= sample.age_s() < 0.5
    assert client.status is not None
    assert client.link.state == "connected"
    assert wait_until(lambda: client.latest(RunState) is not None)


def test_keepalive_runs_at_least_10_hz_with_9_values(
    fake: FakeController, client: CRIClient
) -> None:
    time.sleep(0.6)
    times = [t for t, _ in fake.received("ALIVEJOG")]
    assert len(times) >= 5, times
    rate_hz = (len(times) - 1) / (times[-1] - times[0])
    assert rate_hz >= 10.0, times  # default 20 Hz: a factor 2 of margin for a loaded machine
    assert all(len(f.tokens) == 9 for _, f in fake.received("ALIVEJOG"))
    assert client.stats.alive_sent >= len(times)


def test_counters_increase_by_one_across_all_messages(
    fake: FakeController, client: CRIClient
) -> None:
    assert client.reset().ok
    time.sleep(0.1)
    with fake._lock:
        counters = [f.counter or 0 for _, f in fake.frames]
    assert counters[0] == 1
    assert all(b == next_counter(a) for a, b in itertools.pairwise(counters))


def test_jog_values_ride_on_the_keepalive(fake: FakeController, client: CRIClient) -> None:
    client.jog([10, 0, 0, 0, 0, -5])
    assert client.jog_pct == (10.0, 0.0, 0.0, 0.0, 0.0, -5.0, 0.0, 0.0, 0.0)

    def jogging() -> bool:
        return any(f.tokens[0] == "10.0" for _, f in fake.received("ALIVEJOG"))

    assert wait_until(jogging)
    (_, frame) = next((t, f) for t, f in fake.received("ALIVEJOG") if f.tokens[0] == "10.0")
    assert frame.tokens == ("10.0", "0.0", "0.0", "0.0", "0.0", "-5.0", "0.0", "0.0", "0.0")
    with pytest.raises(CRIArgumentError):
        client.jog([200, 0, 0, 0, 0, 0])


def test_garbage_from_the_controller_is_skipped(fake: FakeController) -> None:
    fake.garbage = b"@@noise@@ "
    with CRIClient("127.0.0.1", fake.port, status_timeout_s=LINK_TIMEOUT_S) as cri:
        assert cri.wait_status(1.0) is not None
        assert wait_until(lambda: cri.stats.skipped_bytes > 0)
        assert cri.link.state == "connected"


# ----- commands and acks ------------------------------------------------------------------


def test_session_commands_are_acknowledged(fake: FakeController, client: CRIClient) -> None:
    hello = client.hello()
    assert hello.ok and hello.command.startswith('INFO Hello "mars-skills"')
    axes = client.get_axes()
    assert axes.ok and isinstance(axes.reply, ConfigAxes)
    assert [a.name for a in axes.reply.axes] == ["A1", "A2", "A3", "A4", "A5", "A6"]
    assert client.latest(ConfigAxes) == axes.reply
    active = client.set_active(True)
    assert active.ok, active
    assert client.active is True
    for result in (client.reset(), client.enable(), client.disable()):
        assert result.ok and result.counter is not None
    assert client.set_active(False).ok and client.active is False
    types = [f.tokens[0] for _, f in fake.received("CMD")]
    assert types == ["SetActive", "Reset", "Enable", "Disable", "SetActive"]


def test_take_control_runs_the_start_up_order(fake: FakeController, client: CRIClient) -> None:
    result = client.take_control(ready_timeout_s=1.0)
    assert result.ok, result
    assert client.active is True
    sample = client.status
    assert sample is not None and sample.status.ready
    sent = [" ".join(f.tokens[:1]) for _, f in fake.received("CMD")]
    assert sent == ["SetActive", "Reset", "Enable"]
    assert fake.received("INFO") and fake.received("CONFIG")


def test_take_control_reports_an_arm_that_stays_disabled(
    fake: FakeController, client: CRIClient
) -> None:
    fake.enable_works = False
    result = client.take_control(ready_timeout_s=0.2)
    assert result.status == "timeout"
    assert "KINSTATE 99" in result.reason and "MotorNotEnabled" in result.reason


def test_dout_reaches_the_status(client: CRIClient) -> None:
    assert client.set_dout(21, True).ok
    sample = client.wait_status(1.0, until=lambda s: s.dout_on(21))
    assert sample is not None
    assert client.set_dout(21, False).ok
    assert client.wait_status(1.0, until=lambda s: not s.dout_on(21)) is not None


def test_cmderror_is_a_result_with_the_reason(fake: FakeController, client: CRIClient) -> None:
    fake.reject = {"Enable"}
    result = client.enable()
    assert result.status == "error" and result.reason == "Enable not allowed"
    assert client.reset().ok


def test_set_active_refused_is_an_error(fake: FakeController, client: CRIClient) -> None:
    fake.reject = {"SetActive"}
    assert client.set_active(True).status == "error"


def test_unanswered_command_times_out(fake: FakeController, client: CRIClient) -> None:
    fake.mute = {"Reset"}
    start = time.monotonic()
    result = client.reset(timeout_s=0.1)
    assert result.status == "timeout"
    assert time.monotonic() - start < 0.5
    assert client.enable().ok


def test_acks_are_matched_by_counter_out_of_order(fake: FakeController, client: CRIClient) -> None:
    fake.hold_acks = 3
    results: dict[int, object] = {}

    def send(index: int) -> None:
        results[index] = client.set_dout(index, True)

    threads = [threading.Thread(target=send, args=(i,)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=2.0)
    assert len(results) == 3
    for index, result in results.items():
        assert getattr(result, "ok", False), result
        assert getattr(result, "command", "") == f"CMD DOUT {index} true"
    assert client.stats.unmatched_replies == 0


# ----- motions ----------------------------------------------------------------------------


def test_move_joint_then_exec_end(fake: FakeController, client: CRIClient) -> None:
    result = client.move_joint((0, -20, 110, 0, 90, 0), 50)
    assert result.ok
    assert client.wait_exec_end(1.0).status == "done"
    assert client.wait_exec_end(0.1).status == "no_motion"
    (_, frame) = fake.received("CMD")[-1]
    assert frame.body == "Move Joint 0.0 -20.0 110.0 0.0 90.0 0.0 0.0 0.0 0.0 50.0"


def test_other_moves_are_sent_and_finish(fake: FakeController, client: CRIClient) -> None:
    pose = CartPose(217.4, 0, 350.2, 180, 0, 180)
    assert client.move_cart(pose, 100).ok and client.wait_exec_end(1.0).ok
    assert client.move_cart_relative(CartPose(0, 0, -5, 0, 0, 0), 20).ok
    assert client.wait_exec_end(1.0).ok
    assert client.move_joint_relative((5, 0, 0, 0, 0, 0), 10).ok
    assert client.wait_exec_end(1.0).ok
    kinds = [" ".join(f.tokens[:2]) for _, f in fake.received("CMD")]
    assert kinds == ["Move Cart", "Move RelativeBase", "Move RelativeJoint"]


def test_second_move_while_one_runs_is_busy(fake: FakeController, client: CRIClient) -> None:
    fake.exec_delay_s = 0.2
    assert client.move_joint((0,) * 6, 10).ok
    busy = client.move_joint((1,) * 6, 10)
    assert busy.status == "busy" and "wait_exec_end" in busy.reason
    assert client.wait_exec_end(1.0).ok


def test_exec_error_carries_the_text(fake: FakeController, client: CRIClient) -> None:
    fake.exec_error = "PGLinear exception: 'Out of reach'"
    assert client.move_cart(CartPose(900, 0, 0, 180, 0, 180), 50).ok
    result = client.wait_exec_end(1.0)
    assert result.status == "exec_error" and "Out of reach" in result.reason


def test_rejected_move_leaves_no_motion(fake: FakeController, client: CRIClient) -> None:
    fake.reject = {"Move Joint"}
    assert client.move_joint((0,) * 6, 10).status == "error"
    assert client.wait_exec_end(0.1).status == "no_motion"


def test_exec_end_timeout_then_stop(fake: FakeController, client: CRIClient) -> None:
    fake.exec_delay_s = None
    assert client.move_joint((0,) * 6, 10).ok
    assert client.wait_exec_end(0.1).status == "timeout"
    assert client.stop().ok
    assert client.wait_exec_end(0.1).status == "stopped"
    assert client.move_joint((0,) * 6, 10).ok  # not busy any more


# ----- link loss, close -------------------------------------------------------------------


def test_dropped_link_is_detected_and_waits_return(fake: FakeController, client: CRIClient) -> None:
    fake.exec_delay_s = None
    assert client.move_joint((0,) * 6, 10).ok
    start = time.monotonic()
    fake.drop()
    result = client.wait_exec_end(5.0)
    assert result.status == "link_lost"
    assert time.monotonic() - start < LINK_TIMEOUT_S + 0.3
    assert client.link.state == "lost" and "closed the connection" in client.link.reason
    assert client.reset().status == "link_lost"
    assert client.wait_status(0.5) is None


def test_silent_controller_is_a_lost_link(fake: FakeController, client: CRIClient) -> None:
    assert client.wait_status(1.0) is not None
    start = time.monotonic()
    fake.streaming = False
    assert wait_until(lambda: client.link.state == "lost", timeout_s=LINK_TIMEOUT_S + 0.5)
    assert time.monotonic() - start >= LINK_TIMEOUT_S - 0.05
    assert "no STATUS for" in client.link.reason


def test_controller_that_never_speaks_is_reported(fake: FakeController) -> None:
    fake.streaming = False
    with CRIClient("127.0.0.1", fake.port, status_timeout_s=0.2) as cri:
        assert wait_until(lambda: cri.link.state == "lost")
        assert "of connecting" in cri.link.reason


def test_close_sends_quit_and_stops_threads(fake: FakeController) -> None:
    cri = CRIClient("127.0.0.1", fake.port, status_timeout_s=LINK_TIMEOUT_S)
    assert cri.link.state == "disconnected"
    cri.connect()
    assert cri.wait_status(1.0) is not None
    cri.close()
    cri.close()
    assert cri.link.state == "closed"
    assert wait_until(lambda: bool(fake.received("QUIT")))
    assert not any(t.name.startswith("cri-") and t.is_alive() for t in threading.enumerate())
    assert cri.enable().status == "link_lost"


def test_unreachable_controller_raises_with_the_fix() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(CRIConnectionError, match="check the address"):
        CRIClient("127.0.0.1", port, timeout_s=0.5).connect()


def test_too_slow_keepalive_is_refused() -> None:
    with pytest.raises(CRIArgumentError, match="10 Hz"):
        CRIClient("127.0.0.1", 3921, alive_rate_hz=5)


# ----- hostile controllers ------------------------------------------------------------------


class RawController:
    """Accepts one client and sends `payload` (bytes), then keeps the socket open for
    `hold_s` (or closes it at once with `close=True`)."""

    def __init__(self, payload: bytes, *, close: bool = False, hold_s: float = 2.0) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.payload, self.close_after, self.hold_s = payload, close, hold_s
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        conn, _ = self.server.accept()
        with conn, contextlib.suppress(OSError):
            conn.sendall(self.payload)
            if not self.close_after:
                time.sleep(self.hold_s)

    def stop(self) -> None:
        self.thread.join(timeout=5.0)
        self.server.close()


def _status_frame(counter: int) -> bytes:
    q = (0.0, -20.0, 110.0, 0.0, 90.0, 0.0) + (0.0,) * 10
    status = Status(mode="joint", joints_setpoint_deg=q, joints_actual_deg=q, kinstate=0)
    return encode_frame(counter, r.encode_status(status))


def test_a_burst_of_10000_status_messages_is_parsed_without_loss() -> None:
    raw = RawController(b"".join(_status_frame(1 + i % 9999) for i in range(10_000)))
    with CRIClient("127.0.0.1", raw.port, timeout_s=1.0, status_timeout_s=2.0) as c:
        assert wait_until(lambda: c.stats.messages >= 10_000, timeout_s=20.0)
        stats = c.stats
    raw.stop()
    assert stats.messages == 10_000 and stats.malformed == 0 and stats.skipped_bytes == 0


def test_a_1_mb_line_and_wrong_counters_do_not_hang_or_lose_what_follows() -> None:
    payload = (
        b"CRISTART 1 STATUS " + b"x" * (1 << 20)  # never ends: a runaway frame
        + b"CRISTART 0" + _status_frame(1)[len(b"CRISTART 1") :]  # counter 0
        + _status_frame(77) + _status_frame(77) + _status_frame(5)  # repeated, backwards
        + b"\x00\xff garbage" + _status_frame(9999)
    )  # fmt: skip
    raw = RawController(payload)
    t0 = time.monotonic()
    with CRIClient("127.0.0.1", raw.port, timeout_s=1.0, status_timeout_s=2.0) as c:
        assert wait_until(lambda: c.stats.messages >= 4, timeout_s=5.0)
        assert c.status is not None and c.link.state == "connected"
        stats = c.stats
    raw.stop()
    assert time.monotonic() - t0 < 5.0
    assert stats.skipped_bytes > 0  # the runaway line and the garbage, skipped and counted


def test_a_socket_closed_mid_message_is_a_lost_link_with_its_reason() -> None:
    frame = _status_frame(1)
    raw = RawController(frame + _status_frame(2)[:25], close=True)
    with CRIClient("127.0.0.1", raw.port, timeout_s=1.0, status_timeout_s=2.0) as c:
        assert wait_until(lambda: c.link.state == "lost", timeout_s=3.0)
        assert c.link.reason
        t0 = time.monotonic()
        result = c.set_dout(0, True)  # answers at once: no hang on a dead link
        assert result.status == "link_lost" and time.monotonic() - t0 < 0.5
        assert c.stats.messages == 1  # the whole frame before the cut was delivered
    raw.stop()
