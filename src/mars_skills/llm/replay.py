"""Record every model exchange to a JSON-lines cassette, and replay it with no network.

A cassette line is one exchange: the normalized request (messages with each image replaced by
its sha256 and size, the response format, temperature and max_tokens; never a key), its hash,
and the completion, or the `LLMError` the request ended in. `ReplayClient` answers the requests
of a run in the recorded order and refuses any request whose hash differs.

All recording (replaying) clients of one process that name the same file share it, so a
planner and a monitor can record into one cassette and replay from it in the same interleaved
order. The first recording client on a path truncates the file.
"""

from __future__ import annotations

import hashlib
import json
import threading
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError

from mars_skills.llm.http import redact
from mars_skills.llm.messages import (
    Completion,
    ImagePart,
    Message,
    ResponseFormat,
    UserMessage,
)
from mars_skills.llm.protocol import (
    DEFAULT_MAX_TOKENS,
    Budget,
    LLMBadResponse,
    LLMBudgetExceeded,
    LLMClient,
    LLMConnectionError,
    LLMError,
    LLMHTTPError,
    LLMKeyMissing,
    LLMRateLimited,
    LLMRequestsForbidden,
    LLMTimeout,
)

CASSETTE_VERSION: Literal[1] = 1
_HTTP_ERRORS: dict[str, type[LLMHTTPError]] = {
    c.__name__: c for c in (LLMHTTPError, LLMRateLimited)
}
_ERRORS: dict[str, type[LLMError]] = {
    c.__name__: c
    for c in (
        LLMError,
        LLMTimeout,
        LLMConnectionError,
        LLMBadResponse,
        LLMBudgetExceeded,
        LLMRequestsForbidden,
        LLMKeyMissing,
    )
}


def normalize_request(
    messages: Sequence[Message],
    response_format: ResponseFormat | None,
    temperature: float,
    max_tokens: int,
) -> dict[str, Any]:
    """The JSON form of a request that cassettes store and hash (images by sha256 and size)."""
    normal: list[dict[str, Any]] = []
    for message in messages:
        if isinstance(message, UserMessage):
            parts = [
                {
                    "kind": "image",
                    "media_type": p.media_type,
                    "sha256": p.sha256,
                    "size": len(p.png),
                }
                if isinstance(p, ImagePart)
                else p.model_dump(mode="json")
                for p in message.parts
            ]
            normal.append({"kind": "user", "parts": parts})
        else:
            normal.append(message.model_dump(mode="json"))
    return {
        "messages": normal,
        "response_format": None if response_format is None else response_format.model_dump(),
        "temperature": float(temperature),
        "max_tokens": int(max_tokens),
    }


def request_hash(normalized: dict[str, Any]) -> str:
    """A short content hash of a normalized request (order of keys does not matter)."""
    text = json.dumps(normalized, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


class RecordedError(BaseModel):
    """An `LLMError` a recorded request ended in."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    type: str
    message: str
    status: int | None = None
    body: str | None = None

    @classmethod
    def of(cls, error: LLMError) -> RecordedError:
        if isinstance(error, LLMHTTPError):
            status, body = error.status, redact(error.body)
            return cls(
                type=type(error).__name__, message=redact(str(error)), status=status, body=body
            )
        return cls(type=type(error).__name__, message=redact(str(error)))

    def rebuild(self) -> LLMError:
        if self.type in _HTTP_ERRORS:
            return _HTTP_ERRORS[self.type](self.status or 0, self.body or "", self.message)
        return _ERRORS.get(self.type, LLMError)(self.message)


class Exchange(BaseModel):
    """One cassette line."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    schema_version: Literal[1] = CASSETTE_VERSION
    kind: Literal["llm_exchange"] = "llm_exchange"
    index: int
    request_hash: str
    request: dict[str, Any]
    completion: Completion | None = None
    error: RecordedError | None = None


class _Writer:
    def __init__(self, path: Path) -> None:
        self.path, self.lock, self.count = path, threading.Lock(), 0
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("", encoding="utf-8")

    def append(self, request: dict[str, Any], **outcome: Any) -> None:
        with self.lock:
            exchange = Exchange(
                index=self.count, request_hash=request_hash(request), request=request, **outcome
            )
            with self.path.open("a", encoding="utf-8") as f:
                f.write(exchange.model_dump_json() + "\n")
            self.count += 1


class _Reader:
    def __init__(self, path: Path) -> None:
        self.path, self.lock, self.position = path, threading.Lock(), 0
        if not path.is_file():
            raise LLMError(f"cassette {path} does not exist; record one with --record {path}")
        self.exchanges: list[Exchange] = []
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                self.exchanges.append(Exchange.model_validate_json(line))
            except ValidationError as exc:
                first = exc.errors(include_url=False)[0]
                where = ".".join(str(p) for p in first["loc"]) or "(line)"
                raise LLMError(
                    f"cassette {path} line {number} is not an exchange ({where}: {first['msg']}); "
                    f"re-record with --record {path}"
                ) from None

    def next(self, request: dict[str, Any]) -> Exchange:
        with self.lock:
            n = self.position
            if n >= len(self.exchanges):
                raise LLMError(
                    f"cassette {self.path} is exhausted: the run made model call #{n + 1} but "
                    f"{len(self.exchanges)} were recorded; re-record with --record {self.path}"
                )
            exchange = self.exchanges[n]
            if exchange.request_hash != request_hash(request):
                where, was, now = _first_difference(exchange.request, request) or ("?", "", "")
                raise LLMError(
                    f"cassette {self.path}: model call #{n + 1} differs from the recording at "
                    f"{where} (recorded {_short(was)}, now {_short(now)}); the run diverged, "
                    f"re-record with --record {self.path}"
                )
            self.position += 1
            return exchange


_WRITERS: weakref.WeakValueDictionary[str, _Writer] = weakref.WeakValueDictionary()
_READERS: weakref.WeakValueDictionary[str, _Reader] = weakref.WeakValueDictionary()
_REGISTRY_LOCK = threading.Lock()


def _writer(path: Path) -> _Writer:
    key = str(path.resolve())
    with _REGISTRY_LOCK:
        writer = _WRITERS.get(key)
        if writer is None:
            writer = _WRITERS[key] = _Writer(path)
        return writer


def _reader(path: Path) -> _Reader:
    key = str(path.resolve())
    with _REGISTRY_LOCK:
        reader = _READERS.get(key)
        if reader is None:
            reader = _READERS[key] = _Reader(path)
        return reader


class RecordingClient:
    """Wraps `inner` and appends each exchange (answer or LLMError) to the cassette at `path`."""

    def __init__(self, inner: LLMClient, path: str | Path) -> None:
        self.inner, self.path = inner, Path(path)
        self._writer = _writer(self.path)

    def __repr__(self) -> str:
        return f"RecordingClient({self.inner!r}, path={str(self.path)!r})"

    def complete(
        self,
        messages: Sequence[Message],
        response_format: ResponseFormat | None = None,
        *,
        temperature: float = 0.0,
        max_tokens: int = DEFAULT_MAX_TOKENS,
    ) -> Completion:
        """Ask `inner`, record the exchange, and return (or re-raise) what it gave."""
        request = normalize_request(messages, response_format, temperature, max_tokens)
        try:
            completion = self.inner.complete(
                messages, response_format, temperature=temperature, max_tokens=max_tokens
            )
        except LLMError as error:
            self._writer.append(request, error=RecordedError.of(error))
            raise
        self._writer.append(request, completion=completion)
        return completion


class ReplayClient:
    """Answers from a cassette in order; never touches the network.

    Raises LLMError when a request differs from the recorded one or the cassette is exhausted,
    and re-raises a recorded LLMError. `budget`, if given, is checked and charged with the
    recorded usage, so budgets stop a replayed run where they stopped the recorded one.
    """

    def __init__(self, path: str | Path, *, budget: Budget | None = None) -> None:
        self.path, self.budget = Path(path), budget
        self._reader = _reader(self.path)

    def __repr__(self) -> str:
        return f"ReplayClient(path={str(self.path)!r})"

    @property
    def remaining(self) -> int:
        """Exchanges not yet replayed."""
        return len(self._reader.exchanges) - self._reader.position

    def complete(
        self,
        messages: Sequence[Message],
        response_format: ResponseFormat | None = None,
        *,
        temperature: float = 0.0,
        max_tokens: int = DEFAULT_MAX_TOKENS,
    ) -> Completion:
        """The recorded answer to this request."""
        if self.budget is not None:
            self.budget.check()
        request = normalize_request(messages, response_format, temperature, max_tokens)
        exchange = self._reader.next(request)
        if exchange.error is not None:
            raise exchange.error.rebuild()
        if exchange.completion is None:
            raise LLMError(
                f"cassette {self.path}: exchange #{exchange.index + 1} has neither a completion "
                f"nor an error; re-record with --record {self.path}"
            )
        if self.budget is not None:
            self.budget.charge(exchange.completion.usage)
        return exchange.completion


def _first_difference(was: Any, now: Any, where: str = "request") -> tuple[str, Any, Any] | None:
    if isinstance(was, dict) and isinstance(now, dict):
        for key in sorted(set(was) | set(now)):
            found = _first_difference(was.get(key), now.get(key), f"{where}.{key}")
            if found:
                return found
        return None
    if isinstance(was, list) and isinstance(now, list):
        for i, (a, b) in enumerate(zip(was, now, strict=False)):
            found = _first_difference(a, b, f"{where}[{i}]")
            if found:
                return found
        if len(was) != len(now):
            n = min(len(was), len(now))
            return f"{where}[{n}]", (was[n:] or None), (now[n:] or None)
        return None
    return None if was == now else (where, was, now)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
