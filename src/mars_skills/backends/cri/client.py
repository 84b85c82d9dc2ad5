"""`CRIClient`: our TCP client for a CRI controller (igus ReBeL, iRC simulation, `mars lab serve`).

Protocol facts (robots.md): framing and counters §4.2; an ALIVEJOG keep-alive sent all the time,
carrying jog velocities (§4.3); commands answered by `CMDACK`/`CMDERROR <counter>` and SetActive by
`CMD Active` (§4.4); motions end with `EXECEND`/`EXECERROR`, which carry no counter, so one motion
is awaited at a time and a new move is refused while one runs (§4.5, §4.7).

Threads: one receiver (parses, keeps the latest STATUS, resolves waiters, watches for silence)
and one keep-alive sender. Every public method is thread-safe. Commands return a `CommandResult`
and motions an `ExecResult`; a lost link is a `LinkState`, never an exception or a hang. Only
misuse (bad arguments) and an unreachable controller at `connect()` raise.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from types import TracebackType
from typing import TypeVar

from mars_skills import __version__
from mars_skills.backends.cri import commands as enc
from mars_skills.backends.cri.errors import CRIArgumentError, CRIConnectionError
from mars_skills.backends.cri.messages import (
    ActiveState,
    CartPose,
    CmdAck,
    CmdError,
    ConfigAxes,
    ControllerMessage,
    ExecEnd,
    ExecError,
    Malformed,
    Status,
)
from mars_skills.backends.cri.protocol import (
    MAX_CLIENT_MESSAGE_CHARS,
    MessageCounter,
    Parser,
    encode_frame,
)
from mars_skills.backends.cri.results import (
    ClientStats,
    CommandResult,
    ExecResult,
    LinkState,
    StatusSample,
)

DEFAULT_PORT = 3920
"""Port of the real controller (default IP 192.168.3.11); the iRC simulation uses 3921…3931."""
MIN_ALIVE_RATE_HZ = 10.0

M = TypeVar("M", bound=ControllerMessage)


class _Motion:
    """The one motion being awaited; `result` is set once."""

    def __init__(self) -> None:
        self.result: ExecResult | None = None


class CRIClient:
    """A CRI client; `connect()` (or `with CRIClient(...) as c:`) opens the link.

    `timeout_s` is the default wait for an answer to a command and the connect timeout.
    `alive_rate_hz` (≥ 10) is the ALIVEJOG rate. The link counts as lost when the socket closes
    or no STATUS arrives for `status_timeout_s` (also right after connecting: an occupied
    controller accepts the connection but sends nothing, §4.3).
    """

    def __init__(
        self,
        host: str,
        port: int = DEFAULT_PORT,
        timeout_s: float = 5.0,
        *,
        alive_rate_hz: float = 20.0,
        status_timeout_s: float = 1.0,
        app_name: str = "mars-skills",
    ) -> None:
        if alive_rate_hz < MIN_ALIVE_RATE_HZ:
            raise CRIArgumentError(
                f"alive_rate_hz {alive_rate_hz} too low: the controller needs ALIVEJOG at "
                f">= {MIN_ALIVE_RATE_HZ:g} Hz (use 20)"
            )
        if timeout_s <= 0 or status_timeout_s <= 0:
            raise CRIArgumentError("timeout_s and status_timeout_s must be > 0 seconds")
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self.alive_period_s = 1.0 / alive_rate_hz
        self.status_timeout_s = status_timeout_s
        self.app_name = app_name
        self._cond = threading.Condition()
        self._send_lock = threading.Lock()
        self._sock: socket.socket | None = None
        self._threads: list[threading.Thread] = []
        self._closing = threading.Event()
        self._down = threading.Event()
        self._link = LinkState("disconnected", "not connected yet", time.monotonic())
        self._reset_session_state()

    def _reset_session_state(self) -> None:
        self._counter = MessageCounter()  # each connection numbers its messages from 1
        self._parser = Parser()
        self._status: StatusSample | None = None
        self._status_seq = 0
        self._latest: dict[type, ControllerMessage] = {}
        self._awaiting: set[int] = set()
        self._replies: dict[int, CmdAck | CmdError] = {}
        self._active: bool | None = None
        self._active_seq = 0
        self._axes_seq = 0
        self._motion: _Motion | None = None
        self._jog: tuple[float, ...] = (0.0,) * enc.N_JOG_VALUES
        self._messages = self._malformed = self._unmatched = self._stray = self._alive = 0

    # ----- connection -------------------------------------------------------------------

    def connect(self) -> None:
        """Open the TCP link and start the receiver and keep-alive threads.

        Raises `CRIConnectionError` (with what to check) when the controller cannot be reached.
        Calling it while connected does nothing; after a lost link it reconnects.
        """
        with self._cond:
            if self._link.state == "connected":
                return
        for thread in self._threads:
            thread.join(timeout=2.0)
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except OSError as exc:
            raise CRIConnectionError(
                f"cannot reach the CRI controller at {self.host}:{self.port} ({exc}); check the "
                "address (real ReBeL 192.168.3.11:3920, iRC simulation 127.0.0.1:3921-3931, "
                "`mars lab serve`) and that the controller is running"
            ) from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(min(0.05, self.status_timeout_s / 4))
        with self._cond:
            self._reset_session_state()
            self._sock = sock
            self._closing.clear()
            self._down.clear()
            self._link = LinkState("connected", f"{self.host}:{self.port}", time.monotonic())
        self._threads = [
            threading.Thread(
                target=self._receive_loop, args=(sock,), name="cri-receive", daemon=True
            ),
            threading.Thread(target=self._alive_loop, name="cri-alivejog", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def close(self) -> None:
        """Send `QUIT`, stop both threads and close the socket; safe to call more than once."""
        if self.link.state == "connected":
            self._send(enc.encode_quit())
        self._closing.set()
        self._down.set()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
        with self._cond:
            if self._link.state != "closed":
                self._link = LinkState("closed", "closed by the client", time.monotonic())
            self._cond.notify_all()

    def __enter__(self) -> CRIClient:
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ----- state ------------------------------------------------------------------------

    @property
    def link(self) -> LinkState:
        """The link's state; `lost` carries the reason (socket closed, no STATUS for …)."""
        with self._cond:
            return self._link

    @property
    def status(self) -> StatusSample | None:
        """The latest STATUS with its receive time, or None before the first one."""
        with self._cond:
            return self._status

    @property
    def active(self) -> bool | None:
        """Whether this client holds active control per the last `CMD Active`; None if unknown."""
        with self._cond:
            return self._active

    @property
    def jog_pct(self) -> tuple[float, ...]:
        """The 9 jog velocities (% of max) the keep-alive currently carries."""
        with self._cond:
            return self._jog

    @property
    def stats(self) -> ClientStats:
        """Diagnostic counters for this connection."""
        with self._cond:
            return ClientStats(
                self._messages,
                self._malformed,
                self._parser.skipped_bytes,
                self._unmatched,
                self._stray,
                self._alive,
            )

    def latest(self, message_type: type[M]) -> M | None:
        """The last message of `message_type` received (e.g. `RunState`, `ConfigAxes`)."""
        with self._cond:
            message = self._latest.get(message_type)
            return message if isinstance(message, message_type) else None

    def wait_status(
        self, timeout_s: float, until: Callable[[Status], bool] | None = None
    ) -> StatusSample | None:
        """The next STATUS to arrive (satisfying `until`, if given); None on timeout/link loss."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            seq = self._status_seq
            while self._link.state == "connected":
                if self._status_seq != seq and self._status is not None:
                    seq = self._status_seq
                    if until is None or until(self._status.status):
                        return self._status
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
        return None

    # ----- sending ----------------------------------------------------------------------

    def _send(self, body: str, *, await_reply: bool = False) -> int | None:
        """Frame and send `body`; the counter used, or None when the link is down."""
        with self._send_lock:
            sock = self._sock
            if sock is None or self._down.is_set():
                return None
            counter = self._counter.take()
            data = encode_frame(counter, body)
            size = len(data.rstrip())
            if size > MAX_CLIENT_MESSAGE_CHARS:
                raise CRIArgumentError(
                    f"{body[:40]}… is {size} characters; the controller reads at most "
                    f"{MAX_CLIENT_MESSAGE_CHARS}: shorten names or numbers"
                )
            if await_reply:
                with self._cond:
                    self._awaiting.add(counter)
            try:
                sock.sendall(data)
            except OSError as exc:
                lost = f"send failed: {exc}"
            else:
                return counter
        self._set_lost(lost)
        return None

    def _set_lost(self, reason: str) -> None:
        with self._cond:
            if self._link.state == "connected" and not self._closing.is_set():
                self._link = LinkState("lost", reason, time.monotonic())
                self._jog = (0.0,) * enc.N_JOG_VALUES
            self._down.set()
            self._cond.notify_all()

    def _link_down_reason(self) -> str:
        return self._link.reason if self._link.state != "connected" else ""

    def _command(
        self,
        body: str,
        timeout_s: float | None,
        done: Callable[[int], ControllerMessage | None] | None = None,
    ) -> CommandResult:
        """Send `body` and wait for CMDERROR, or for CMDACK (or `done(counter)` when given)."""
        counter = self._send(body, await_reply=True)
        if counter is None:
            return CommandResult("link_lost", body, None, self.link.reason)
        wait_s = self.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + wait_s
        with self._cond:
            try:
                while True:
                    reply = self._replies.get(counter)
                    if isinstance(reply, CmdError):
                        return CommandResult("error", body, counter, reply.text, reply)
                    answer = done(counter) if done else reply
                    if answer is not None:
                        return CommandResult("ok", body, counter, "", answer)
                    if self._link.state != "connected":
                        return CommandResult("link_lost", body, counter, self._link_down_reason())
                    left = deadline - time.monotonic()
                    if left <= 0:
                        return CommandResult("timeout", body, counter, f"no answer in {wait_s} s")
                    self._cond.wait(left)
            finally:
                self._awaiting.discard(counter)
                self._replies.pop(counter, None)

    # ----- receiving --------------------------------------------------------------------

    def _receive_loop(self, sock: socket.socket) -> None:
        connected_s = time.monotonic()
        reason = ""
        try:
            while not self._closing.is_set():
                try:
                    data = sock.recv(65536)
                except TimeoutError:
                    data = None
                except OSError as exc:
                    reason = f"socket error: {exc}"
                    break
                if data == b"":
                    reason = "the controller closed the connection"
                    break
                now = time.monotonic()
                if data:
                    self._dispatch(self._parser.feed(data), now)
                with self._cond:
                    last = self._status.received_s if self._status else connected_s
                    waiting_first = self._status is None
                if now - last > self.status_timeout_s:
                    reason = (
                        f"no STATUS within {self.status_timeout_s} s of connecting (is the "
                        "controller busy with another client?)"
                        if waiting_first
                        else f"no STATUS for {now - last:.2f} s (limit {self.status_timeout_s} s)"
                    )
                    break
        finally:
            if reason:
                self._set_lost(reason)
            self._down.set()
            with self._send_lock:
                sock.close()
                self._sock = None

    def _dispatch(self, messages: list[ControllerMessage], now_s: float) -> None:
        with self._cond:
            for message in messages:
                self._messages += 1
                self._latest[type(message)] = message
                match message:
                    case Status():
                        self._status = StatusSample(message, now_s)
                        self._status_seq += 1
                    case CmdAck() | CmdError():
                        if message.command_counter in self._awaiting:
                            self._replies[message.command_counter] = message
                        else:
                            self._unmatched += 1
                    case ActiveState():
                        self._active = message.active
                        self._active_seq += 1
                    case ConfigAxes():
                        self._axes_seq += 1
                    case ExecEnd() | ExecError():
                        self._finish_motion(message)
                    case Malformed():
                        self._malformed += 1
            self._cond.notify_all()

    def _finish_motion(self, message: ExecEnd | ExecError) -> None:
        motion = self._motion
        if motion is None or motion.result is not None:
            self._stray += 1
        elif isinstance(message, ExecEnd):
            motion.result = ExecResult("done")
        else:
            motion.result = ExecResult("exec_error", message.text)

    def _alive_loop(self) -> None:
        next_s = time.monotonic()
        while not self._down.is_set():
            with self._cond:
                jog = self._jog
            if self._send(enc.encode_alivejog(jog)) is None:
                return
            with self._cond:
                self._alive += 1
            next_s += self.alive_period_s
            delay = next_s - time.monotonic()
            if delay < 0:
                next_s, delay = time.monotonic(), 0.0
            self._down.wait(delay)

    # ----- commands ---------------------------------------------------------------------

    def hello(self, version: str = __version__) -> CommandResult:
        """`INFO Hello "<app_name>" <version> <now UTC>`; the controller does not answer."""
        body = enc.encode_hello(self.app_name, version, datetime.now(UTC))
        counter = self._send(body)
        if counter is None:
            return CommandResult("link_lost", body, None, self.link.reason)
        return CommandResult("ok", body, counter, "sent; no answer expected")

    def get_axes(self, timeout_s: float | None = None) -> CommandResult:
        """`CONFIG GetAxes`; `reply` is the `ConfigAxes` answer (limits in CRI degrees)."""
        with self._cond:
            seq = self._axes_seq

        def answered(_counter: int) -> ControllerMessage | None:
            return self._latest.get(ConfigAxes) if self._axes_seq != seq else None

        return self._command(enc.encode_get_axes(), timeout_s, answered)

    def set_active(self, active: bool = True, timeout_s: float | None = None) -> CommandResult:
        """`CMD SetActive true|false`; ok once the controller answers `CMD Active <active>`.

        An answer with the other value (another client holds control) is an `error`.
        """
        with self._cond:
            seq = self._active_seq

        def answered(_counter: int) -> ControllerMessage | None:
            return self._latest.get(ActiveState) if self._active_seq != seq else None

        result = self._command(enc.encode_set_active(active), timeout_s, answered)
        if isinstance(result.reply, ActiveState) and result.reply.active != active:
            return CommandResult(
                "error",
                result.command,
                result.counter,
                f"controller answered CMD Active {str(result.reply.active).lower()}"
                " (does another client hold active control?)",
                result.reply,
            )
        return result

    def take_control(self, ready_timeout_s: float = 10.0) -> CommandResult:
        """The start-up order CRI-Python-Lib uses (§4.4): `hello`, `get_axes`, first STATUS,
        `set_active(True)`, `reset`, `enable`, then a STATUS with KINSTATE 0 and no error.

        Returns the first failing step's result (`timeout` with the reason when the arm does not
        become ready within `ready_timeout_s`), else the `enable` result.
        """
        steps: list[Callable[[], CommandResult]] = [self.hello, self.get_axes]
        steps += [self._first_status, lambda: self.set_active(True), self.reset, self.enable]
        for step in steps:
            result = step()
            if not result.ok:
                return result
        if self.wait_status(ready_timeout_s, until=lambda s: s.ready) is None:
            last = self.status
            seen = (
                f" (last KINSTATE {last.status.kinstate}, ERROR {last.status.error_summary})"
                if last
                else ""
            )
            return CommandResult(
                "timeout" if self.link.state == "connected" else "link_lost",
                result.command,
                result.counter,
                f"not ready within {ready_timeout_s} s{seen}",
            )
        return result

    def _first_status(self) -> CommandResult:
        if self.status is not None or self.wait_status(self.timeout_s) is not None:
            return CommandResult("ok", "STATUS")
        return CommandResult("link_lost", "STATUS", None, self.link.reason or "no STATUS")

    def reset(self, timeout_s: float | None = None) -> CommandResult:
        """`CMD Reset`: clear the controller's errors."""
        return self._command(enc.encode_reset(), timeout_s)

    def enable(self, timeout_s: float | None = None) -> CommandResult:
        """`CMD Enable`: enable the motors (then wait for `Status.ready` with `wait_status`)."""
        return self._command(enc.encode_enable(), timeout_s)

    def disable(self, timeout_s: float | None = None) -> CommandResult:
        """`CMD Disable`: disable the motors."""
        return self._command(enc.encode_disable(), timeout_s)

    def set_dout(self, index: int, on: bool, timeout_s: float | None = None) -> CommandResult:
        """`CMD DOUT <index> true|false`: digital output 0…63 (the ReBeL's vacuum valve)."""
        return self._command(enc.encode_dout(index, on), timeout_s)

    def jog(self, velocities_pct: Sequence[float]) -> None:
        """Set the jog velocities (6 or 9 values, % of max, ±100) the keep-alive carries from
        its next message on; how they are read depends on `CMD MotionType…`. Zeros stop."""
        enc.encode_alivejog(velocities_pct)  # validates
        values = tuple(float(v) for v in velocities_pct)
        with self._cond:
            self._jog = values + (0.0,) * (enc.N_JOG_VALUES - len(values))

    def _move(self, body: str, timeout_s: float | None) -> CommandResult:
        with self._cond:
            if self._motion is not None and self._motion.result is None:
                return CommandResult(
                    "busy", body, None, "a motion is still running; wait_exec_end() or stop() first"
                )
            motion = self._motion = _Motion()
        result = self._command(body, timeout_s)
        if result.status in ("error", "link_lost"):
            with self._cond:
                if self._motion is motion:
                    self._motion = None
        return result

    def move_joint(
        self, q_deg: Sequence[float], speed_pct: float, *, acc_pct: float | None = None
    ) -> CommandResult:
        """`CMD Move Joint`: move to CRI joint angles `q_deg` (6,) deg at 1…100 % of max speed.

        Returns once acknowledged; then `wait_exec_end()`. A move is refused (`busy`) while
        another is pending; if its ack times out it stays pending, since it may be running.
        See joints.py for converting our joint angles.
        """
        return self._move(enc.encode_move_joint(q_deg, speed_pct, acc_pct=acc_pct), None)

    def move_joint_relative(
        self, dq_deg: Sequence[float], speed_pct: float, *, acc_pct: float | None = None
    ) -> CommandResult:
        """`CMD Move RelativeJoint`: move by `dq_deg` (6,) deg at 1…100 % of max speed."""
        body = enc.encode_move_joint(dq_deg, speed_pct, acc_pct=acc_pct, relative=True)
        return self._move(body, None)

    def move_cart(
        self,
        pose: CartPose,
        speed_mm_s: float,
        *,
        frame: str = "#base",
        acc_pct: float | None = None,
    ) -> CommandResult:
        """`CMD Move Cart`: linear TCP move to `pose` (mm, deg A-B-C, §4.6) in `frame`."""
        body = enc.encode_move_cart(pose, speed_mm_s, frame=frame, acc_pct=acc_pct)
        return self._move(body, None)

    def move_cart_relative(
        self,
        delta: CartPose,
        speed_mm_s: float,
        *,
        frame: enc.RelativeCartFrame = "base",
        acc_pct: float | None = None,
    ) -> CommandResult:
        """`CMD Move RelativeBase|RelativeTool`: move the TCP by `delta` in the base/tool frame."""
        body = enc.encode_move_relative_cart(delta, speed_mm_s, frame=frame, acc_pct=acc_pct)
        return self._move(body, None)

    def stop(self, timeout_s: float | None = None) -> CommandResult:
        """`CMD Move Stop`; once acknowledged, a pending motion ends as `stopped`.

        Whether the controller also sends EXECEND after a stop is not documented (§7.3); one
        arriving later with no motion pending is ignored (counted in `stats.stray_exec_ends`).
        """
        result = self._command(enc.encode_move_stop(), timeout_s)
        if result.ok:
            with self._cond:
                if self._motion is not None and self._motion.result is None:
                    self._motion.result = ExecResult("stopped", "stopped by the client")
                    self._cond.notify_all()
        return result

    def wait_exec_end(self, timeout_s: float = 300.0) -> ExecResult:
        """Wait for the pending motion's EXECEND/EXECERROR (or its stop); never blocks past
        `timeout_s` or a lost link. On `timeout` the motion stays pending."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            motion = self._motion
            if motion is None:
                return ExecResult("no_motion", "no move was sent since the last result")
            while motion.result is None:
                if self._link.state != "connected":
                    self._motion = None
                    return ExecResult("link_lost", self._link_down_reason())
                left = deadline - time.monotonic()
                if left <= 0:
                    return ExecResult("timeout", f"no EXECEND within {timeout_s} s")
                self._cond.wait(left)
            if self._motion is motion:
                self._motion = None
            return motion.result
