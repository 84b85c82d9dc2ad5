"""The LLM client plug-in point, its errors, a shared call budget, and the request switch.

`LLMClient` has one method, `complete`. Every error a client raises on purpose is an `LLMError`
(a `MarsError`) whose message is one line saying what failed and what to do; none contains an
API key.

Tests and offline runs must never reach a real model: `forbid_model_requests()` (a context
manager) or the environment variable `MARS_ALLOW_MODEL_REQUESTS=0` make every client refuse to
send to a host other than loopback (127.0.0.0/8, ::1, localhost), before any socket is opened.
"""

from __future__ import annotations

import ipaddress
import os
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Protocol, runtime_checkable
from urllib.parse import urlsplit

from mars_skills.errors import MarsError
from mars_skills.llm.messages import Completion, Message, ResponseFormat, Usage

DEFAULT_MAX_TOKENS = 1024

ALLOW_MODEL_REQUESTS = True
"""Module-level switch: False refuses requests to non-loopback hosts (see module docstring)."""

ENV_ALLOW = "MARS_ALLOW_MODEL_REQUESTS"


@runtime_checkable
class LLMClient(Protocol):
    """A chat model behind some API."""

    def complete(
        self,
        messages: Sequence[Message],
        response_format: ResponseFormat | None = None,
        *,
        temperature: float = 0.0,
        max_tokens: int = DEFAULT_MAX_TOKENS,
    ) -> Completion:
        """Answer the conversation; with `response_format`, ask for JSON matching its schema.

        `max_tokens` caps the answer's length. Raises `LLMError` (see its subclasses).
        """
        ...


class LLMError(MarsError):
    """A model request that failed; the message is one line and never holds a key."""


class LLMHTTPError(LLMError):
    """The server answered with an HTTP error status; `body` is the (redacted, cut) answer."""

    def __init__(self, status: int, body: str, message: str | None = None) -> None:
        self.status, self.body = status, body
        super().__init__(message or f"HTTP {status}: {body}")


class LLMRateLimited(LLMHTTPError):
    """HTTP 429 on every attempt."""


class LLMTimeout(LLMError):
    """No complete answer within `timeout_s`, on every attempt."""


class LLMConnectionError(LLMError):
    """The server could not be reached (refused, reset, name not resolved)."""


class LLMBadResponse(LLMError):
    """A 2xx answer that is not the provider's JSON shape."""


class LLMBudgetExceeded(LLMError):
    """The shared `Budget` of calls or tokens is spent."""


class LLMRequestsForbidden(LLMError):
    """A request to a non-loopback host while model requests are forbidden."""


class LLMKeyMissing(LLMError):
    """A provider that needs an API key and none was given or found in the environment."""


class Budget:
    """Calls and tokens that may be spent, shared by every client of a run (thread-safe).

    Clients call `check()` before sending (so a spent budget sends nothing) and `charge(usage)`
    after each answer. `None` limits are unlimited.
    """

    def __init__(self, max_calls: int | None = None, max_tokens: int | None = None) -> None:
        for name, limit in (("max_calls", max_calls), ("max_tokens", max_tokens)):
            if limit is not None and limit < 0:
                raise ValueError(f"{name} must be >= 0 or None, got {limit}")
        self.max_calls, self.max_tokens = max_calls, max_tokens
        self._lock = threading.Lock()
        self._calls = 0
        self._usage = Usage()

    @property
    def calls(self) -> int:
        return self._calls

    @property
    def usage(self) -> Usage:
        return self._usage

    def check(self) -> None:
        """Raise `LLMBudgetExceeded` if no further call may be made."""
        with self._lock:
            if self.max_calls is not None and self._calls >= self.max_calls:
                raise self._calls_spent()
            if self.max_tokens is not None and self._usage.total_tokens >= self.max_tokens:
                raise self._tokens_spent()

    def charge(self, usage: Usage) -> None:
        """Record one answered call; raise `LLMBudgetExceeded` if it took a total over a limit.

        The call is recorded either way, so the totals stay true.
        """
        with self._lock:
            self._calls += 1
            self._usage = self._usage + usage
            if self.max_calls is not None and self._calls > self.max_calls:
                raise self._calls_spent()
            if self.max_tokens is not None and self._usage.total_tokens > self.max_tokens:
                raise self._tokens_spent()

    def _calls_spent(self) -> LLMBudgetExceeded:
        return LLMBudgetExceeded(
            f"model call budget spent: {self._calls} of {self.max_calls} calls used; "
            "raise max_calls (--max-calls) to go on"
        )

    def _tokens_spent(self) -> LLMBudgetExceeded:
        return LLMBudgetExceeded(
            f"model token budget spent: {self._usage.total_tokens} of {self.max_tokens} tokens "
            "used; raise max_tokens (--max-tokens) to go on"
        )

    def __repr__(self) -> str:
        return (
            f"Budget(calls={self._calls}/{self.max_calls}, "
            f"tokens={self._usage.total_tokens}/{self.max_tokens})"
        )


def model_requests_allowed() -> bool:
    """False when `ALLOW_MODEL_REQUESTS` is off or `MARS_ALLOW_MODEL_REQUESTS` is 0/false/no."""
    env = os.environ.get(ENV_ALLOW, "").strip().lower()
    return ALLOW_MODEL_REQUESTS and env not in {"0", "false", "no", "off"}


@contextmanager
def forbid_model_requests() -> Iterator[None]:
    """Within the block, clients refuse to send to any host but loopback."""
    global ALLOW_MODEL_REQUESTS
    previous, ALLOW_MODEL_REQUESTS = ALLOW_MODEL_REQUESTS, False
    try:
        yield
    finally:
        ALLOW_MODEL_REQUESTS = previous


def is_loopback_url(url: str) -> bool:
    """True for http(s) URLs whose host is localhost or a loopback address; no DNS lookup."""
    host = (urlsplit(url).hostname or "").lower()
    if host == "localhost" or host.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def ensure_request_allowed(url: str) -> None:
    """Raise `LLMRequestsForbidden` if requests are forbidden and `url` is not loopback."""
    if not model_requests_allowed() and not is_loopback_url(url):
        host = urlsplit(url).hostname or url
        raise LLMRequestsForbidden(
            f"model requests are forbidden here (forbid_model_requests() or {ENV_ALLOW}=0); "
            f"refused to send to {host}; use a loopback server, --replay FILE, or offline agents"
        )
