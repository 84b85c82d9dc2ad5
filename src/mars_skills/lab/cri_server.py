"""`CRIControllerSim`: the MuJoCo world served as an igus ReBeL controller over CRI (TCP).

What robots.md §4.8 asks of a loopback controller: several clients on one port, each greeted with
the controller's MESSAGE/CONFIG lines, STATUS streamed to all at `status_rate_hz` and RUNSTATE
every `RUNSTATE_PERIOD_S`, its own message counter 1…9999 per connection, CMDACK/CMDERROR for
every command (`ArmController`, controller.py), a keep-alive watchdog on the client holding
active control, and injected faults (faults.py). One physics thread steps the world in real time
(simulated time follows the wall clock); one thread accepts connections and one per client reads.
A single lock guards the world and the controller, and replies are sent under it, so each
client sees its messages in the order they happened.

`score(task_name)` is the lab's ground truth for evaluation, not part of CRI.
"""

from __future__ import annotations

import contextlib
import errno
import socket
import threading
import time
from collections.abc import Iterable, Sequence
from types import TracebackType

from mars_skills.backends.cri import replies as r
from mars_skills.backends.cri.client_messages import (
    ClientMessage,
    ConfigRequest,
    Hello,
    OtherRequest,
    Quit,
    SetActive,
    decode_client_message,
)
from mars_skills.backends.cri.joints import q_rad_to_cri_deg
from mars_skills.backends.cri.messages import AxisConfig, RunState
from mars_skills.backends.cri.protocol import Frame, FrameSplitter, MessageCounter, encode_frame
from mars_skills.lab.controller import ArmController, ControllerOptions, Reply
from mars_skills.lab.errors import LabError
from mars_skills.lab.faults import Fault, FaultLike, as_faults, parse_fault
from mars_skills.sim.snapshot import WorldSnapshot
from mars_skills.sim.start_grasp import apply_start
from mars_skills.sim.tasks import get_task
from mars_skills.sim.tasks.task import StartState
from mars_skills.sim.world import World

DEFAULT_LAB_PORT = 3921
"""The first port of the iRC simulation's range 3921…3931 (§4.1)."""
RUNSTATE_PERIOD_S = 0.5
CONTROL_STEPS = 2
"""Physics steps per control tick (2 × 2 ms: set-points at 250 Hz)."""
MAX_LAG_S = 0.25
"""Further behind the wall clock than this, the physics clock skips ahead (counted in `lags`)."""
_IO_TIMEOUT_S = 0.1
_VERSION = "RobotControl Version V14-004-1 (mars lab simulator)"
_CONFIGURATION = (
    'Configuration: "igus REBEL-6DOF" Type: "igus-REBEL/REBEL-6DOF-01" Gripper: "Vacuum"'
)
_RUNSTATE = RunState("MAIN", "none", "none", 0, 0, 0, 0)


class _Session:
    """One client connection: its socket, its own outgoing counter, its frame splitter."""

    def __init__(self, sid: int, sock: socket.socket, peer: str) -> None:
        self.sid, self.sock, self.peer = sid, sock, peer
        self.counter = MessageCounter()
        self.splitter = FrameSplitter()
        self.last_rx_s = time.monotonic()
        self.max_rx_gap_s = 0.0  # the longest silence from this client (keep-alive health)
        self.open = True

    def send(self, body: str) -> bool:
        """Frame and send `body`; False when the socket failed (the caller drops the client)."""
        if not self.open:
            return False
        try:
            self.sock.sendall(encode_frame(self.counter.take(), body))
        except OSError:
            return False
        return True

    def cut(self) -> None:
        """Shut the socket down; the reader thread sees it and closes it."""
        self.open = False
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)


class CRIControllerSim:
    """The lab's CRI controller: `world` (scene + `rebel` arm) behind `host:port`.

    `port=0` picks a free port (see `port` after `start()`). `seed` is the world's reset seed.
    `status_rate_hz`: STATUS messages per second (robots.md §4.8: 10–20 Hz; the real rate is not
    documented). `watchdog_s`: silence from the client holding active control after which its
    motion stops and it loses control (§4.3). `faults`: `Fault`s or `(kind, at_s)` pairs.
    Use as a context manager, or `start()` … `close()`.
    """

    def __init__(
        self,
        world: World,
        host: str = "127.0.0.1",
        port: int = DEFAULT_LAB_PORT,
        *,
        seed: int = 0,
        status_rate_hz: float = 20.0,
        watchdog_s: float = 1.0,
        faults: Iterable[FaultLike] = (),
        options: ControllerOptions | None = None,
    ) -> None:
        if world.robot.name != "rebel":
            raise LabError(
                f"the CRI lab serves the igus ReBeL, not {world.robot.name!r}; use --robot rebel"
            )
        if not 1.0 <= status_rate_hz <= 250.0:
            raise LabError(f"status rate {status_rate_hz} Hz outside 1…250 Hz (use 20)")
        if watchdog_s <= 0:
            raise LabError(f"watchdog {watchdog_s} s must be > 0 seconds (use 1.0)")
        self.world = world
        self.host, self._port = host, port
        self.seed = seed
        self.status_period_s = 1.0 / status_rate_hz
        self.watchdog_s = watchdog_s
        self.faults: tuple[Fault, ...] = as_faults(faults)
        self.controller = ArmController(world, options)
        self.fired: list[tuple[Fault, float]] = []
        """Faults that happened, with the server time (s) they fired at."""
        self.lags = 0
        self.failure: str | None = None
        """Why the physics thread stopped, if it did (a bug; every client is cut)."""
        self._pending = list(self.faults)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._sessions: dict[int, _Session] = {}
        self._next_sid = 1
        self._threads: list[threading.Thread] = []  # physics, accept
        self._readers: list[threading.Thread] = []  # one per client
        self._server: socket.socket | None = None
        self._started_s = 0.0
        self._anchor: tuple[float, float] | None = None  # (wall, sim) seconds
        self._start_snapshot: WorldSnapshot | None = None

    # ------------------------------------------------------------------ lifecycle
    @property
    def port(self) -> int:
        """The TCP port served (the bound one once started, for `port=0`)."""
        return self._port

    @property
    def clock_s(self) -> float:
        """Seconds since `start()` (the time faults are scheduled in)."""
        return time.monotonic() - self._started_s

    def start(self) -> CRIControllerSim:
        """Reset the world, listen, and start the physics and network threads.

        Raises `LabError` naming the port when it cannot listen (in use, bad address)."""
        try:
            server = socket.create_server((self.host, self._port))
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                raise LabError(
                    f"port {self._port} on {self.host} is in use (another `mars lab serve` or "
                    f"the iRC simulation?); pick a free one with --cri-port, e.g. {self._port + 1}"
                ) from None
            why = e.strerror or e
            raise LabError(f"cannot listen on {self.host}:{self._port}: {why}") from None
        server.settimeout(_IO_TIMEOUT_S)
        self._server = server
        self._port = server.getsockname()[1]
        self.reset(self.seed)
        self._started_s = time.monotonic()
        self._stop.clear()
        self._threads = [
            threading.Thread(target=self._physics_loop, name="lab-physics", daemon=True),
            threading.Thread(target=self._accept_loop, name="lab-accept", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        return self

    def close(self) -> None:
        """Stop all threads and close every socket; safe to call more than once."""
        self._stop.set()
        with self._lock:
            sessions = list(self._sessions.values())
        for session in sessions:
            session.cut()
        for thread in self._threads:  # the accept thread first: then no new readers start
            thread.join(timeout=2.0)
        for thread in self._readers:
            thread.join(timeout=2.0)
        self._threads, self._readers = [], []
        if self._server is not None:
            self._server.close()
            self._server = None

    def __enter__(self) -> CRIControllerSim:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def reset(self, seed: int, start: StartState | None = None, task: str | None = None) -> None:
        """Reset the world for `seed`, put it in `start` (a task's declared start; `task` names
        it in errors), power-on controller state (any motion dropped), and take the start
        snapshot that `score` compares with. Active control is kept."""
        with self._lock:
            self._deliver(self.controller.fail_motion("Motion aborted: the lab was reset") or [])
            self.seed = seed
            self.world.reset(seed)
            if start is not None:
                apply_start(self.world, start.joints, start.indicators, start.held, task)
            self.controller.reset_state()
            self._start_snapshot = self.world.snapshot()
            self._anchor = None

    def inject(self, kind: str) -> None:
        """Fire a fault (`link_loss`, `exec_error`, `estop`) at the next physics tick, as
        `--fault KIND@SECONDS` would at its time (tests, demos)."""
        fault = parse_fault(f"{kind}@0")  # LabError naming the valid kinds
        with self._lock:
            self._pending.append(fault)

    def mark(self) -> None:
        """Take the scene now as the start that `score` compares with."""
        with self._lock:
            self._start_snapshot = self.world.snapshot()

    @property
    def lock(self) -> threading.RLock:
        """Held around every physics step: hold it to read the world (a camera render)."""
        return self._lock

    # ------------------------------------------------------------------ queries
    def score(self, task_name: str) -> bool:
        """Whether task `task_name` of the scene is done now, against the last reset's snapshot
        (simulator ground truth; `UnknownNameError` lists the scene's tasks)."""
        task = get_task(self.world.scene, task_name, self.world.robot.name)
        with self._lock:
            if self._start_snapshot is None:
                raise LabError("score() needs a started lab: call start() or reset(seed) first")
            return task.success(self._start_snapshot, self.world.snapshot())

    @property
    def clients(self) -> int:
        """Connected clients."""
        with self._lock:
            return len(self._sessions)

    def rx_gaps_s(self) -> dict[str, float]:
        """Per connected client (`host:port`): the longest time (s) it sent nothing — with a
        healthy keep-alive, about one ALIVEJOG period; the watchdog fires at `watchdog_s`."""
        with self._lock:
            return {s.peer: s.max_rx_gap_s for s in self._sessions.values()}

    @property
    def active_peer(self) -> str | None:
        """`host:port` of the client holding active control, or None."""
        with self._lock:
            s = self._sessions.get(self.controller.active or -1)
            return s.peer if s else None

    # ------------------------------------------------------------------ network
    def _deliver(self, replies: Sequence[Reply]) -> None:
        """Send replies (caller holds the lock); a client whose socket fails is cut."""
        for sid, body in replies:
            session = self._sessions.get(sid)
            if session is not None and not session.send(body):
                session.cut()

    def _broadcast(self, body: str) -> None:
        self._deliver([(sid, body) for sid in self._sessions])

    def _accept_loop(self) -> None:
        assert self._server is not None
        server = self._server
        while not self._stop.is_set():
            try:
                sock, addr = server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.settimeout(_IO_TIMEOUT_S)
            with self._lock:
                session = _Session(self._next_sid, sock, f"{addr[0]}:{addr[1]}")
                self._next_sid += 1
                self._sessions[session.sid] = session
                for body in (
                    r.encode_text_message(_VERSION),
                    r.encode_text_message(_CONFIGURATION),
                    r.encode_config("ProjectFile", ["rebel-lab.prj"]),
                    r.encode_runstate(_RUNSTATE),
                    r.encode_status(self.controller.status()),
                ):
                    self._deliver([(session.sid, body)])
            thread = threading.Thread(
                target=self._read_loop, args=(session,), name=f"lab-client-{session.sid}"
            )
            thread.daemon = True
            thread.start()
            self._readers = [*(t for t in self._readers if t.is_alive()), thread]

    def _read_loop(self, session: _Session) -> None:
        try:
            while session.open and not self._stop.is_set():
                try:
                    data = session.sock.recv(65536)
                except TimeoutError:
                    continue
                except OSError:
                    break
                if not data:
                    break
                now = time.monotonic()
                session.max_rx_gap_s = max(session.max_rx_gap_s, now - session.last_rx_s)
                session.last_rx_s = now
                for frame in session.splitter.feed(data):
                    if not self._handle(session, frame):
                        return
        finally:
            self._drop(session, "the client disconnected")
            session.sock.close()

    def _drop(self, session: _Session, reason: str) -> None:
        with self._lock:
            session.open = False
            if self._sessions.pop(session.sid, None) is not None:
                self._deliver(self.controller.release(session.sid, reason))

    def _handle(self, session: _Session, frame: Frame) -> bool:
        """Answer one client message; False when the client quits."""
        message = decode_client_message(frame)
        counter = frame.counter or 0
        with self._lock:
            try:
                replies = self._answer(session, counter, message)
            except Exception as e:  # a bug: refuse the command, keep serving
                replies = [(session.sid, r.encode_cmderror(counter, f"internal error: {e}"))]
            if replies is None:
                return False
            self._deliver(replies)
        return True

    def _answer(
        self, session: _Session, counter: int, message: ClientMessage
    ) -> list[Reply] | None:
        """The replies to one message; None for QUIT."""
        match message:
            case Quit():
                return None
            case Hello() | OtherRequest():
                return []  # no answer (§4.4); SYSTEM/VAR/… are not simulated
            case ConfigRequest(what="GetAxes"):
                return [(session.sid, r.encode_config_axes(self._axes()))]
            case ConfigRequest():
                limits = [(a.pos_min_deg, a.pos_max_deg) for a in self._axes()]
                return [(session.sid, r.encode_kinematic_limits(limits))]
            case SetActive():
                return self.controller.set_active(session.sid, message.active)
            case _:
                return self.controller.handle(session.sid, counter, message)

    def _axes(self) -> list[AxisConfig]:
        robot = self.world.robot
        lo, hi = q_rad_to_cri_deg(robot.q_min_rad), q_rad_to_cri_deg(robot.q_max_rad)
        vmax = [abs(v) for v in q_rad_to_cri_deg(robot.qd_max_rad_s)]
        return [
            AxisConfig(f"A{i + 1}", i + 1, min(lo[i], hi[i]), max(lo[i], hi[i]), vmax[i])
            for i in range(6)
        ]

    # ------------------------------------------------------------------ physics
    def _physics_loop(self) -> None:
        try:
            self._physics()
        except Exception as e:  # a bug: say so, and leave no client believing the arm is live
            self.failure = f"{type(e).__name__}: {e}"
            with self._lock:
                for session in self._sessions.values():
                    session.cut()

    def _physics(self) -> None:
        dt = self.world.timestep_s * CONTROL_STEPS
        next_status = next_runstate = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                self._advance(now, dt)
                self._run_faults()
                self._run_watchdog(now)
                if now >= next_status:
                    self._broadcast(r.encode_status(self.controller.status()))
                    next_status = max(next_status + self.status_period_s, now)
                if now >= next_runstate:
                    self._broadcast(r.encode_runstate(_RUNSTATE))
                    next_runstate = max(next_runstate + RUNSTATE_PERIOD_S, now)
            self._stop.wait(max(0.0, dt - (time.monotonic() - now)))

    def _advance(self, now_s: float, dt_s: float) -> None:
        """Step the world until simulated time catches up with the wall clock."""
        world = self.world
        if self._anchor is None:
            self._anchor = (now_s, world.time_s)
        target = self._anchor[1] + (now_s - self._anchor[0])
        if target - world.time_s > MAX_LAG_S:
            self.lags += 1
            self._anchor = (now_s, world.time_s)
            target = world.time_s + dt_s
        while world.time_s + 0.5 * dt_s < target:
            self._deliver(self.controller.tick(dt_s))
            world.step(CONTROL_STEPS)

    def _run_faults(self) -> None:
        clock = self.clock_s
        for fault in [f for f in self._pending if f.at_s <= clock]:
            if fault.kind == "link_loss":
                for session in list(self._sessions.values()):
                    self._deliver(self.controller.release(session.sid, "link lost"))
                    session.cut()
            elif fault.kind == "estop":
                self._deliver(self.controller.emergency_stop())
            else:
                replies = self.controller.fail_motion("Motion aborted: injected execution error")
                if replies is None:
                    continue  # fires on the first motion that runs
                self._deliver(replies)
            self._pending.remove(fault)
            self.fired.append((fault, clock))

    def _run_watchdog(self, now_s: float) -> None:
        session = self._sessions.get(self.controller.active or -1)
        if session is not None and now_s - session.last_rx_s > self.watchdog_s:
            reason = f"watchdog: no message for {self.watchdog_s:g} s"
            self._deliver(self.controller.release(session.sid, reason))
