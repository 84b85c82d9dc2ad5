"""The RGB-D camera link: camera frames served over a small local TCP protocol.

A `CameraServer` serves any `FrameFeed` (a rendered MuJoCo world through `SimCameraFeed`, a
folder of recorded frames through `FolderFeed`, a real camera's driver); a `CameraClient`
reads them back as `CameraFrame`s. No pickle: the format below is all a client in another
language needs.

Wire format, version 1
----------------------
TCP; one connection carries any number of requests, answered in order. A request is one
line of UTF-8 ending in `\\n` (a `\\r` before it is ignored; at most 1024 bytes):

- `LIST\\n` — the camera names.
- `FRAME <camera>\\n` — the next frame of one camera (the name is the rest of the line).
- `LAB <request>\\n` — the lab extension (optional; `mars lab serve` answers it, a plain
  camera answers status 5 UNSUPPORTED): episodes and scoring for evaluation, the rest of the
  line one of `HELLO` (the scene file's declarations, the robot, the seed), `RESET <json>`
  (`{"seed": int, "task": name or null, "set": {name: value}}`: reset the scene, apply the
  task's declared start and the overrides), `MARK` (the scene now is the start a task is
  scored against) and `SCORE <task>` (`{"task": name, "done": bool}`, simulator ground
  truth). The answer text is JSON; status 4 LAB_ERROR carries a one-line message.

Every reply is a fixed 244-byte header, little-endian, no padding (Python `struct`
format `<4sHHIIId9d16dQQ`):

=======  ==========  ==========================================================
offset   type        field
=======  ==========  ==========================================================
0        4 bytes     magic `b"MRGB"`
4        uint16      version (1)
6        uint16      status: 0 OK, 1 BAD_REQUEST, 2 UNKNOWN_CAMERA, 3 FEED_ERROR,
                     4 LAB_ERROR, 5 UNSUPPORTED
8        uint32      text_len: bytes of UTF-8 text after the header
12       uint32      width W (0 unless a frame)
16       uint32      height H (0 unless a frame)
20       float64     time_s: when the frame was taken, s on the feed's clock
28       9 float64   K, camera intrinsics (3, 3) row-major, pixels
100      16 float64  T_world_camera (4, 4) row-major, m, OpenCV camera axes
228      uint64      rgb_len = H*W*3 (0 unless a frame)
236      uint64      depth_len = H*W*4 (0 unless a frame)
=======  ==========  ==========================================================

followed by `text_len` bytes of text, `rgb_len` bytes of rgb (uint8, row-major (H, W, 3))
and `depth_len` bytes of depth (float32 little-endian, row-major (H, W), metres along the
optical axis, NaN where nothing was seen). The text is, for a frame, the camera's name; for
LIST, the names joined by `\\n`; for an error (status > 0), a one-line message. Errors keep
the connection open except BAD_REQUEST, after which the server closes it. Unused K and T
fields are zeros. Segmentation is not carried (a real camera has none).
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import struct
import threading
import zipfile
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from mars_skills.errors import LinkLost, MarsError, UnknownNameError
from mars_skills.observation import CameraFrame

if TYPE_CHECKING:
    from mars_skills.sim.render import Cameras

MAGIC = b"MRGB"
VERSION = 1
OK, BAD_REQUEST, UNKNOWN_CAMERA, FEED_ERROR, LAB_ERROR, UNSUPPORTED = 0, 1, 2, 3, 4, 5
HEADER = struct.Struct("<4sHHIIId9d16dQQ")  # 244 bytes
MAX_LINE = 1024
MAX_SIDE = 16384  # pixels; a header claiming more is garbage, not a frame


class CameraLinkError(LinkLost):
    """The camera link failed: no server, lost connection, timeout, or a reply that is not
    this protocol. The message names the address and what to check."""


class CameraFeedError(MarsError):
    """A feed could not give a frame (end of a recording, a bad file, a camera fault)."""


class FrameFeed(Protocol):
    """What a `CameraServer` serves: camera names and the next frame of one with its time (s)."""

    @property
    def names(self) -> list[str]: ...

    def frame(self, name: str) -> tuple[CameraFrame, float]: ...


class SimCameraFeed:
    """A `FrameFeed` over a World's `Cameras`: rgb and depth only, at the world's time.

    GL contexts belong to the thread that made them, and a server asks from its client
    threads, so every render (and `close()`, which closes the cameras) runs on this feed's
    own thread. Render those `cameras` through this feed only, and step the world between
    requests rather than during one (a render reads the world's state as it is).
    """

    def __init__(
        self,
        cameras: Cameras,
        names: Iterable[str] | None = None,
        lock: contextlib.AbstractContextManager[Any] | None = None,
    ) -> None:
        """`names`: the cameras served (default: all); `lock`: held during each render (the
        lab's physics lock, so a frame never sees a half-stepped world)."""
        self.cameras = cameras
        self._names = list(cameras.names if names is None else names)
        for n in self._names:
            if n not in cameras.names:
                raise UnknownNameError("camera", n, cameras.names)
        self._lock = lock or contextlib.nullcontext()
        self._gl_thread = ThreadPoolExecutor(1, thread_name_prefix="camera-feed")

    @property
    def names(self) -> list[str]:
        return list(self._names)

    def _render(self, name: str) -> tuple[CameraFrame, float]:
        with self._lock:
            return self.cameras.render(name, ("rgb", "depth")), self.cameras.world.time_s

    def frame(self, name: str) -> tuple[CameraFrame, float]:
        return self._gl_thread.submit(self._render, name).result()

    def close(self) -> None:
        """Release the cameras' GL contexts on the thread that made them (safe twice)."""
        with contextlib.suppress(RuntimeError):  # already shut down
            self._gl_thread.submit(self.cameras.close).result()
        self._gl_thread.shutdown()

    def __enter__(self) -> SimCameraFeed:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_NO_POSE = (0.0,) * 25  # K and T_world_camera of a reply that carries no frame


def _text_reply(status: int, text: str) -> list[bytes]:
    data = text.encode()
    return [HEADER.pack(MAGIC, VERSION, status, len(data), 0, 0, 0.0, *_NO_POSE, 0, 0), data]


def _frame_reply(frame: CameraFrame, time_s: float) -> list[bytes]:
    rgb, depth = np.asarray(frame.rgb), np.asarray(frame.depth_m)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise CameraFeedError(f"camera {frame.name!r}: rgb must be (H, W, 3) uint8")
    if depth.shape != rgb.shape[:2]:
        raise CameraFeedError(
            f"camera {frame.name!r}: depth {depth.shape} does not match rgb {rgb.shape[:2]}"
        )
    h, w = rgb.shape[:2]
    name = frame.name.encode()
    pose = [*np.asarray(frame.K, np.float64).ravel(), *np.asarray(frame.T_world_camera).ravel()]
    if len(pose) != 25:
        raise CameraFeedError(f"camera {frame.name!r}: K must be (3, 3), T_world_camera (4, 4)")
    pose_f = (float(x) for x in pose)
    head = HEADER.pack(
        MAGIC, VERSION, OK, len(name), w, h, float(time_s), *pose_f, w * h * 3, w * h * 4
    )
    depth_le = np.ascontiguousarray(depth, dtype="<f4")
    return [head, name, np.ascontiguousarray(rgb).tobytes(), depth_le.tobytes()]


class LabRequests(Protocol):
    """The server side of the `LAB` extension: `answer(request)` is the JSON reply text to the
    rest of a `LAB` line; a MarsError's message goes back as LAB_ERROR."""

    def answer(self, request: str) -> str: ...


class CameraServer:
    """Serves a `FrameFeed` on `host:port` (port 0: any free port; `port` gives the real one),
    and the `LAB` extension when `lab` is given.

    Each client gets a thread; frames are taken from the feed one at a time (a renderer is not
    thread-safe). `close()` stops accepting, drops every client and joins the threads.
    """

    def __init__(
        self,
        source: FrameFeed,
        host: str = "127.0.0.1",
        port: int = 0,
        lab: LabRequests | None = None,
    ) -> None:
        self.source = source
        self.lab = lab
        self._feed_lock = threading.Lock()
        self._conns: set[socket.socket] = set()
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._listener = socket.create_server((host, port))
        self._listener.settimeout(0.1)
        self.host: str = host
        self.port: int = self._listener.getsockname()[1]
        self._accepting = threading.Thread(target=self._accept_loop, daemon=True)
        self._accepting.start()

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conn.settimeout(None)
            with self._lock:
                if self._stop.is_set():
                    conn.close()
                    return
                self._conns.add(conn)
                self._threads = [t for t in self._threads if t.is_alive()]
                t = threading.Thread(target=self._serve, args=(conn,), daemon=True)
                self._threads.append(t)
            t.start()

    def _serve(self, conn: socket.socket) -> None:
        try:
            with conn.makefile("rb") as rfile:
                while not self._stop.is_set():
                    line = rfile.readline(MAX_LINE + 1)
                    if not line:
                        return
                    parts, keep = self._answer(line)
                    for p in parts:
                        conn.sendall(p)
                    if not keep:
                        return
        except OSError:
            return  # the client went away or the server is closing
        finally:
            with self._lock:
                self._conns.discard(conn)
            conn.close()

    def _answer(self, line: bytes) -> tuple[list[bytes], bool]:
        """The reply to one request line and whether the connection stays open."""
        if len(line) > MAX_LINE or not line.endswith(b"\n"):
            return _text_reply(BAD_REQUEST, f"request line over {MAX_LINE} bytes"), False
        try:
            words = line.decode().rstrip("\r\n").split(" ", 1)
        except UnicodeDecodeError:
            return _text_reply(BAD_REQUEST, "request is not UTF-8"), False
        if words == ["LIST"]:
            return _text_reply(OK, "\n".join(self.source.names)), True
        if words[0] == "LAB":
            return self._answer_lab(words[1] if len(words) == 2 else ""), True
        if words[0] != "FRAME" or len(words) != 2:
            return _text_reply(
                BAD_REQUEST, f"unknown request {line[:80]!r}; valid: LIST, FRAME <camera>, LAB …"
            ), False
        name = words[1]
        try:
            with self._feed_lock:
                if name not in self.source.names:
                    raise UnknownNameError("camera", name, self.source.names)
                frame, time_s = self.source.frame(name)
            return _frame_reply(frame, time_s), True
        except UnknownNameError as e:
            return _text_reply(UNKNOWN_CAMERA, str(e)), True
        except Exception as e:  # the feed's fault, not the link's: tell the client, keep serving
            return _text_reply(FEED_ERROR, f"{type(e).__name__}: {e}"), True

    def _answer_lab(self, request: str) -> list[bytes]:
        if self.lab is None:
            return _text_reply(UNSUPPORTED, "this camera server has no lab extension")
        try:
            return _text_reply(OK, self.lab.answer(request))
        except MarsError as e:
            return _text_reply(LAB_ERROR, str(e))
        except Exception as e:  # the lab's fault: tell the client, keep serving
            return _text_reply(LAB_ERROR, f"{type(e).__name__}: {e}")

    def close(self) -> None:
        """Stop serving and drop every client (safe to call twice)."""
        self._stop.set()
        self._accepting.join()  # wakes within the listener's 0.1 s accept timeout
        self._listener.close()
        with self._lock:
            conns, threads = list(self._conns), list(self._threads)
        for c in conns:
            with contextlib.suppress(OSError):
                c.shutdown(socket.SHUT_RDWR)
        for t in threads:
            t.join()

    def __enter__(self) -> CameraServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class CameraClient:
    """Reads frames from a `CameraServer` at `host:port`.

    Every read either answers within `timeout_s` or raises `CameraLinkError`; the next call
    reconnects. An unknown camera raises `UnknownNameError` naming the served ones; a feed
    fault raises `CameraFeedError`. A camera knows no proprioception, so there is no
    `observe()`: the caller builds the `Observation` from `frames()` and the arm's state.
    Frames come back with `segmentation=None`. Calls are serialised (one socket).
    """

    def __init__(self, host: str, port: int, timeout_s: float = 2.0) -> None:
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()

    def _fail(self, what: str, e: BaseException | None = None) -> CameraLinkError:
        self._drop()
        why = f" ({type(e).__name__}: {e})" if e is not None else ""
        return CameraLinkError(
            f"camera link to {self.host}:{self.port} {what}{why}; check the camera server is "
            f"running at that address and answers within timeout_s={self.timeout_s}"
        )

    def _drop(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _recv(self, n: int) -> bytearray:
        assert self._sock is not None
        buf = bytearray(n)
        view, got = memoryview(buf), 0
        while got < n:
            k = self._sock.recv_into(view[got:])
            if k == 0:
                raise ConnectionResetError("server closed the connection")
            got += k
        return buf

    def _request(self, line: str) -> tuple[tuple[Any, ...], str, bytearray, bytearray]:
        with self._lock:
            try:
                if self._sock is None:
                    self._sock = socket.create_connection(
                        (self.host, self.port), timeout=self.timeout_s
                    )
                self._sock.sendall(line.encode() + b"\n")
                head = HEADER.unpack(self._recv(HEADER.size))
                magic, version, _, text_len, w, h = head[:6]
                rgb_len, depth_len = head[-2:]
                if magic != MAGIC or version != VERSION:
                    raise self._fail(f"answered {magic!r} v{version}, not {MAGIC!r} v{VERSION}")
                if w > MAX_SIDE or h > MAX_SIDE or text_len > 1 << 20:
                    raise self._fail(f"sent an implausible header ({w}x{h}, text {text_len})")
                if (rgb_len, depth_len) != (w * h * 3, w * h * 4):
                    raise self._fail("sent payload lengths that do not match the image size")
                text = self._recv(text_len).decode(errors="replace")
                return head, text, self._recv(rgb_len), self._recv(depth_len)
            except CameraLinkError:
                raise
            except (OSError, struct.error) as e:
                what = "timed out" if isinstance(e, TimeoutError) else "failed"
                raise self._fail(what, e) from None

    def _check(self, status: int, text: str, name: str) -> None:
        if status == UNKNOWN_CAMERA:
            raise UnknownNameError("camera", name, self.names, f"served at {self.host}:{self.port}")
        if status == FEED_ERROR:
            raise CameraFeedError(f"camera {name!r} at {self.host}:{self.port}: {text}")
        if status != OK:
            raise CameraLinkError(f"camera server at {self.host}:{self.port} refused: {text}")

    @property
    def names(self) -> list[str]:
        """The served camera names (one LIST round trip)."""
        head, text, _, _ = self._request("LIST")
        self._check(head[2], text, "")
        return text.split("\n") if text else []

    def frame(self, name: str) -> tuple[CameraFrame, float]:
        """The next frame of camera `name` and its time_s."""
        if "\n" in name or "\r" in name:
            raise UnknownNameError("camera", name, self.names)
        head, text, rgb, depth = self._request(f"FRAME {name}")
        self._check(head[2], text, name)
        w, h, time_s = head[4], head[5], head[6]
        frame = CameraFrame(
            name=text,
            rgb=np.frombuffer(rgb, np.uint8).reshape(h, w, 3),
            depth_m=np.frombuffer(depth, "<f4").reshape(h, w).astype(np.float32, copy=False),
            segmentation=None,
            K=np.array(head[7:16], np.float64).reshape(3, 3),
            T_world_camera=np.array(head[16:32], np.float64).reshape(4, 4),
        )
        return frame, float(time_s)

    def frames(self, cameras: Iterable[str] | None = None) -> dict[str, CameraFrame]:
        """One frame of each of `cameras` (default: all served)."""
        names = self.names if cameras is None else list(cameras)
        return {n: self.frame(n)[0] for n in names}

    def lab(self, request: str) -> dict[str, Any] | None:
        """The `LAB` extension's JSON answer to `request` (e.g. `"SCORE cup_in_basket"`), or
        None when the server has none (a plain camera). MarsError with the lab's message when it
        refuses the request."""
        if "\n" in request or "\r" in request:
            raise MarsError(f"a LAB request is one line, got {request!r}")
        head, text, _, _ = self._request(f"LAB {request}")
        if head[2] == UNSUPPORTED:
            return None
        if head[2] == LAB_ERROR:
            raise MarsError(f"the lab at {self.host}:{self.port}: {text}")
        self._check(head[2], text, "")
        try:
            answer = json.loads(text)
        except json.JSONDecodeError:
            raise self._fail(f"answered LAB {request.split(' ')[0]} with no JSON") from None
        if not isinstance(answer, dict):
            raise self._fail(f"answered LAB {request.split(' ')[0]} with no JSON object")
        return answer

    def close(self) -> None:
        with self._lock:
            self._drop()

    def __enter__(self) -> CameraClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def save_frame(
    folder: str | Path, camera: str, index: int, frame: CameraFrame, time_s: float
) -> Path:
    """Write `folder/<camera>/<index>.npz` (index zero-padded to 6 digits) atomically."""
    path = Path(folder) / camera / f"{index:06d}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {
        "rgb": np.asarray(frame.rgb, np.uint8),
        "depth_m": np.asarray(frame.depth_m, np.float32),
        "K": np.asarray(frame.K, np.float64),
        "T_world_camera": np.asarray(frame.T_world_camera, np.float64),
        "time_s": np.float64(time_s),
    }
    if frame.segmentation is not None:
        arrays["segmentation"] = np.asarray(frame.segmentation, np.int32)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, path)
    return path


class FolderFeed:
    """Recorded frames as a `FrameFeed`: `path/<camera>/<index>.npz` (see `save_frame`).

    Each camera plays its files in index order, one per `frame()`; past the last one
    `frame()` raises `CameraFeedError` (no looping: a replay that silently restarts would
    look like a frozen scene). `rewind()` starts over.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise CameraFeedError(f"recorded frames folder {str(self.path)!r} does not exist")
        self._files: dict[str, list[Path]] = {}
        for d in sorted(p for p in self.path.iterdir() if p.is_dir()):
            files = [f for f in d.glob("*.npz") if f.stem.isdigit()]
            if files:
                self._files[d.name] = sorted(files, key=lambda f: int(f.stem))
        self._next = dict.fromkeys(self._files, 0)

    @property
    def names(self) -> list[str]:
        return list(self._files)

    def rewind(self) -> None:
        self._next = dict.fromkeys(self._files, 0)

    def frame(self, name: str) -> tuple[CameraFrame, float]:
        if name not in self._files:
            raise UnknownNameError("camera", name, self._files, f"recorded in {self.path}")
        files, i = self._files[name], self._next[name]
        if i >= len(files):
            raise CameraFeedError(
                f"recording of camera {name!r} in {self.path} ended after {len(files)} frames "
                "(rewind() to play it again)"
            )
        self._next[name] = i + 1
        try:
            with np.load(files[i], allow_pickle=False) as z:
                seg = z["segmentation"] if "segmentation" in z.files else None
                frame = CameraFrame(name, z["rgb"], z["depth_m"], seg, z["K"], z["T_world_camera"])
                return frame, float(z["time_s"])
        except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as e:
            raise CameraFeedError(f"{files[i]}: not a recorded frame ({e})") from None
