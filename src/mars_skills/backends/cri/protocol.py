"""CRI framing without sockets: counters, `CRISTART <cnt> <TYPE> … CRIEND`, a streaming parser.

Facts followed (robots.md §4.2): ASCII, whitespace-separated tokens, payloads may span lines;
each side numbers its own messages 1…9999 and then wraps to 1; every message we send ends with
one separator (`\\n`) because CRI-Python-Lib drops one byte after `CRIEND`. Receivers buffer
bytes, find `CRIEND` and take the message from the last `CRISTART` before it; we resync on the
next `CRISTART` after garbage and count what was skipped.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from mars_skills.backends.cri.decode import IoMaskBase, decode_controller_message
from mars_skills.backends.cri.errors import CRIArgumentError
from mars_skills.backends.cri.messages import ControllerMessage

START = b"CRISTART"
END = b"CRIEND"
MAX_COUNTER = 9999
"""Counters run 1…MAX_COUNTER, then wrap to 1 (§4.2)."""
MAX_CLIENT_MESSAGE_CHARS = 256
"""Longest client message the controller is known to read whole (C# demo, §4.2)."""
MAX_MESSAGE_BYTES = 65536
"""A frame still open after this many bytes is dropped (guards memory against a broken peer)."""
_WHITESPACE = frozenset(b" \t\r\n\f\v")


def next_counter(counter: int) -> int:
    """The counter after `counter`: 1…9999, then 1 again."""
    return 1 if counter >= MAX_COUNTER else counter + 1


class MessageCounter:
    """Thread-safe source of message counters, starting at `first` (default 1)."""

    def __init__(self, first: int = 1) -> None:
        if not 1 <= first <= MAX_COUNTER:
            raise CRIArgumentError(f"counter start {first} outside 1…{MAX_COUNTER}")
        self._next = first
        self._lock = threading.Lock()

    def take(self) -> int:
        """The next counter value (1…9999, wrapping)."""
        with self._lock:
            value = self._next
            self._next = next_counter(value)
            return value


def encode_frame(counter: int, body: str) -> bytes:
    """`b"CRISTART <counter> <body> CRIEND\\n"`; `body` is `<TYPE> <args…>`.

    Raises `CRIArgumentError` for a counter outside 1…9999, a non-ASCII body, or a body that
    contains a frame delimiter (it would split the message on the receiving side).
    """
    if not 1 <= counter <= MAX_COUNTER:
        raise CRIArgumentError(f"counter {counter} outside 1…{MAX_COUNTER}; use MessageCounter")
    if not body.isascii() or "CRISTART" in body or "CRIEND" in body or not body.strip():
        raise CRIArgumentError(
            f"message body {body!r} must be non-empty ASCII without CRISTART/CRIEND"
        )
    return f"CRISTART {counter} {body.strip()} CRIEND\n".encode("ascii")


@dataclass(frozen=True)
class Frame:
    """One framed message: the sender's counter (None if not an integer), its type, the rest.

    `body` is the text after the type with the original inner spacing (free-text fields such as
    a CMDERROR reason keep their spaces); `tokens` splits it on any whitespace.
    """

    counter: int | None
    counter_text: str
    message_type: str
    body: str

    @property
    def tokens(self) -> tuple[str, ...]:
        """`body` split on whitespace."""
        return tuple(self.body.split())


def _frame_from_bytes(payload: bytes) -> Frame:
    text = payload.decode("ascii", errors="replace")
    parts = text.split(None, 2)
    counter_text = parts[0] if parts else ""
    message_type = parts[1] if len(parts) > 1 else ""
    body = parts[2].strip() if len(parts) > 2 else ""
    counter = int(counter_text) if counter_text.isdigit() else None
    return Frame(counter, counter_text, message_type, body)


def _prefix_overlap(buffer: bytearray, marker: bytes) -> int:
    """Length of the longest tail of `buffer` that is a proper prefix of `marker`."""
    for n in range(min(len(marker) - 1, len(buffer)), 0, -1):
        if buffer.endswith(marker[:n]):
            return n
    return 0


class FrameSplitter:
    """Cuts a byte stream into `Frame`s; accepts any chunking (one byte at a time included).

    Bytes outside frames are discarded; `skipped_bytes` counts the discarded ones that are not
    whitespace (whitespace between messages is the normal separator). A frame that never ends
    before the next `CRISTART` (or within `max_message_bytes`) is dropped and counted in
    `dropped_frames`. Both sides of the link can use it: the simulator splits client messages.
    """

    def __init__(self, max_message_bytes: int = MAX_MESSAGE_BYTES) -> None:
        self._buffer = bytearray()
        self._max = max_message_bytes
        self.skipped_bytes = 0
        self.dropped_frames = 0

    def _discard(self, n: int) -> None:
        self.skipped_bytes += sum(1 for b in self._buffer[:n] if b not in _WHITESPACE)
        del self._buffer[:n]

    def feed(self, data: bytes) -> list[Frame]:
        """Add `data` and return the frames it completes, in order."""
        self._buffer += data
        frames: list[Frame] = []
        buf = self._buffer
        while buf:
            start = buf.find(START)
            if start < 0:
                self._discard(len(buf) - _prefix_overlap(buf, START))
                break
            if start:
                self._discard(start)
            end = buf.find(END, len(START))
            restart = buf.find(START, len(START))
            if restart >= 0 and (end < 0 or restart < end):
                self.dropped_frames += 1
                self._discard(restart)
                continue
            if end < 0:
                if len(buf) > self._max:
                    self.dropped_frames += 1
                    self._discard(len(buf) - _prefix_overlap(buf, START))
                break
            frames.append(_frame_from_bytes(bytes(buf[len(START) : end])))
            del buf[: end + len(END)]
        return frames


class Parser:
    """Streaming controller → client parser: bytes in, typed messages (`messages.py`) out.

    Never raises on input: unknown types become `Unknown`, bad content `Malformed`, garbage is
    skipped (`skipped_bytes`). `io_mask_base` is 16 for DIN/DOUT since CRI V17, 10 before (§4.5).
    """

    def __init__(self, io_mask_base: IoMaskBase = 16) -> None:
        self._splitter = FrameSplitter()
        self._io_mask_base: IoMaskBase = io_mask_base

    @property
    def skipped_bytes(self) -> int:
        """Non-whitespace bytes discarded outside frames so far."""
        return self._splitter.skipped_bytes

    @property
    def dropped_frames(self) -> int:
        """Frames started but never ended (resynced past) so far."""
        return self._splitter.dropped_frames

    def feed(self, data: bytes) -> list[ControllerMessage]:
        """Add `data` and return the messages it completes, in order."""
        return [
            decode_controller_message(f.message_type, f.body, io_mask_base=self._io_mask_base)
            for f in self._splitter.feed(data)
        ]
