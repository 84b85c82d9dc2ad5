"""A tiny JSON-over-HTTP POST on the standard library, with retries and key redaction.

Retries (up to `max_retries` after the first attempt) on timeouts, connection errors, HTTP 429
and 500–599, never on other 4xx. The wait before retry n is `first_s * 2**(n-1)` capped at
`max_s`, shortened by a random fraction up to `jitter` drawn from `random.Random(seed)`, so the
schedule is reproducible; a server's `retry-after-ms` / `retry-after` header wins (capped at
`max_retry_after_s`). Secrets given to the transport never appear in an exception or a log line.
"""

from __future__ import annotations

import email.utils
import http.client
import json
import logging
import os
import random
import re
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, NoReturn
from urllib.parse import urlsplit, urlunsplit

from pydantic import SecretStr

from mars_skills.llm.messages import Completion
from mars_skills.llm.protocol import (
    Budget,
    LLMBadResponse,
    LLMConnectionError,
    LLMError,
    LLMHTTPError,
    LLMKeyMissing,
    LLMRateLimited,
    LLMTimeout,
    ensure_request_allowed,
    is_loopback_url,
)

log = logging.getLogger(__name__)

_KEY_SHAPES = re.compile(r"\b(sk-(?:ant-)?|Bearer\s+)[A-Za-z0-9_\-.]{6,}")
_BODY_CHARS = 300
USER_AGENT = "mars-skills (urllib)"


def redact(text: str, secrets: Sequence[str] = ()) -> str:
    """`text` with each secret (and anything shaped like an API key) replaced by `***`."""
    for secret in secrets:
        if secret and len(secret) >= 4:
            text = text.replace(secret, "***")
    return _KEY_SHAPES.sub(lambda m: m.group(1) + "***", text)


def check_base_url(base_url: str, provider: str, example: str) -> str:
    """`base_url` without a trailing slash; LLMError if it is not an http(s) URL with a host."""
    parts = urlsplit(base_url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise LLMError(
            f"{provider}: base URL {redact(base_url)!r} must be an http:// or https:// URL, "
            f"e.g. {example}"
        )
    return base_url.rstrip("/")


def resolve_api_key(
    api_key: str | None, env_var: str, *, required: bool, provider: str, base_url: str
) -> SecretStr | None:
    """The key given, else `$env_var`; `LLMKeyMissing` if `required` and there is none."""
    key = api_key if api_key is not None else os.environ.get(env_var, "")
    key = key.strip()
    if key:
        return SecretStr(key)
    if required:
        raise LLMKeyMissing(
            f"{provider}: no API key for {urlsplit(base_url).hostname}; set {env_var} in the "
            "environment (or pass api_key)"
        )
    return None


@dataclass(frozen=True)
class Backoff:
    """Waits between attempts, in seconds (see the module docstring)."""

    first_s: float = 0.5
    max_s: float = 20.0
    jitter: float = 0.5
    max_retry_after_s: float = 60.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.jitter <= 1.0:
            raise ValueError(f"jitter must be in [0, 1], got {self.jitter}")
        if self.first_s < 0 or self.max_s < 0 or self.max_retry_after_s < 0:
            raise ValueError("backoff waits must be >= 0 s")

    def wait_s(self, retry: int, rng: random.Random, retry_after_s: float | None = None) -> float:
        """Seconds to wait before retry number `retry` (1-based); `rng` draws the jitter."""
        if retry_after_s is not None:
            return min(max(retry_after_s, 0.0), self.max_retry_after_s)
        wait = min(self.max_s, self.first_s * 2 ** (retry - 1))
        return wait * (1.0 - self.jitter * rng.random())


@dataclass(frozen=True)
class JSONResponse:
    """A 2xx answer: its status, decoded JSON body, attempts made and total seconds spent."""

    status: int
    body: Any
    attempts: int
    elapsed_s: float


class _Retry(Exception):
    """An attempt that failed in a way worth retrying; `error` is raised if none is left."""

    def __init__(self, reason: str, error: LLMError, retry_after_s: float | None = None) -> None:
        super().__init__(reason)
        self.reason, self.error, self.retry_after_s = reason, error, retry_after_s


class JSONTransport:
    """POSTs JSON and returns JSON; one per client, holding its seeded jitter generator.

    `label` prefixes every message (the provider name). `secrets` are redacted from them.
    `auth_hint` is appended to 401/403 errors (e.g. which environment variable holds the key).
    """

    def __init__(
        self,
        *,
        label: str,
        timeout_s: float = 60.0,
        max_retries: int = 3,
        backoff: Backoff | None = None,
        secrets: Sequence[str] = (),
        auth_hint: str = "",
    ) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        if max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {max_retries}")
        self.label, self.timeout_s, self.max_retries = label, timeout_s, max_retries
        self.backoff = backoff or Backoff()
        self._secrets = tuple(s for s in secrets if s)
        self._auth_hint = auth_hint
        self._rng = random.Random(self.backoff.seed)
        self._direct = urllib.request.build_opener(urllib.request.ProxyHandler({}))
        self._proxied = urllib.request.build_opener()

    def __repr__(self) -> str:
        return (
            f"JSONTransport(label={self.label!r}, timeout_s={self.timeout_s}, "
            f"max_retries={self.max_retries})"
        )

    def post(
        self, url: str, payload: Mapping[str, Any], headers: Mapping[str, str]
    ) -> JSONResponse:
        """POST `payload` as JSON to `url`; raise an `LLMError` subclass on failure.

        Raises `LLMRequestsForbidden` before opening any socket when requests are forbidden and
        `url` is not loopback.
        """
        ensure_request_allowed(url)
        data = json.dumps(payload, ensure_ascii=False).encode("utf-8")
        tries = self.max_retries + 1
        started = time.monotonic()
        for attempt in range(1, tries + 1):
            try:
                status, body = self._attempt(url, data, headers, tries)
            except _Retry as failure:
                if attempt == tries:
                    raise failure.error from None
                wait_s = self.backoff.wait_s(attempt, self._rng, failure.retry_after_s)
                log.warning(
                    "%s: %s; retry %d of %d in %.2f s",
                    self.label,
                    failure.reason,
                    attempt,
                    self.max_retries,
                    wait_s,
                )
                time.sleep(wait_s)
                continue
            return JSONResponse(status, body, attempt, time.monotonic() - started)
        raise AssertionError("unreachable")  # pragma: no cover

    def _attempt(
        self, url: str, data: bytes, headers: Mapping[str, str], tries: int
    ) -> tuple[int, Any]:
        where = self._where(url)
        request = urllib.request.Request(
            url,
            data=data,
            method="POST",
            headers={
                "Content-Type": "application/json",
                "Accept": "application/json",
                "User-Agent": USER_AGENT,
                **headers,
            },
        )
        opener = self._direct if is_loopback_url(url) else self._proxied
        try:
            with opener.open(request, timeout=self.timeout_s) as response:
                status, raw = response.status, response.read()
        except urllib.error.HTTPError as exc:
            try:
                raw = exc.read()
            except (OSError, http.client.HTTPException):
                raw = b""
            finally:
                exc.close()
            self._http_failure(exc.code, raw, exc.headers, where, tries)
        except (TimeoutError, urllib.error.URLError, OSError, http.client.HTTPException) as exc:
            reason = exc.reason if isinstance(exc, urllib.error.URLError) else exc
            if isinstance(reason, TimeoutError):
                raise _Retry(
                    f"no answer from {where} within {self.timeout_s:g} s",
                    LLMTimeout(
                        f"{self.label}: no answer from {where} within {self.timeout_s:g} s "
                        f"after {tries} attempt(s); raise timeout_s or check the server"
                    ),
                ) from None
            detail = self._clean(str(reason) or type(reason).__name__)
            raise _Retry(
                f"cannot reach {where} ({detail})",
                LLMConnectionError(
                    f"{self.label}: cannot reach {where} ({detail}) after {tries} attempt(s); "
                    "check the base URL and that the server is running"
                ),
            ) from None
        return status, self._decode(status, raw, where)

    def _decode(self, status: int, raw: bytes, where: str) -> Any:
        try:
            return json.loads(raw)
        except ValueError as exc:
            snippet = self._clean(raw.decode("utf-8", errors="replace"))[:80]
            raise LLMBadResponse(
                f"{self.label}: {where} answered HTTP {status} with a body that is not JSON "
                f"({self._clean(str(exc))}): {snippet!r}"
            ) from None

    def _http_failure(
        self, status: int, raw: bytes, headers: Any, where: str, tries: int
    ) -> NoReturn:
        body = self._clean(raw.decode("utf-8", errors="replace"))[:_BODY_CHARS]
        detail = _error_detail(raw) or body or "(empty body)"
        detail = self._clean(detail)[:_BODY_CHARS]
        if status == 429:
            raise _Retry(
                f"rate limited (HTTP 429) by {where}",
                LLMRateLimited(
                    status,
                    body,
                    f"{self.label}: rate limited (HTTP 429) by {where} after {tries} attempt(s): "
                    f"{detail}; wait, send fewer requests, or raise max_retries",
                ),
                _retry_after_s(headers),
            )
        retryable = 500 <= status <= 599
        tried = f" after {tries} attempt(s)" if retryable else ""
        message = f"{self.label}: HTTP {status} from {where}{tried}: {detail}"
        if status in (401, 403) and self._auth_hint:
            message += f"; {self._auth_hint}"
        elif status == 404:
            message += "; check the base URL and the model name"
        error = LLMHTTPError(status, body, message)
        if retryable:
            raise _Retry(f"HTTP {status} from {where}", error, _retry_after_s(headers)) from None
        raise error from None

    def _where(self, url: str) -> str:
        parts = urlsplit(url)
        return self._clean(urlunsplit((parts.scheme, parts.netloc, parts.path, "", "")))

    def _clean(self, text: str) -> str:
        return redact(" ".join(text.split()), self._secrets)


def _error_detail(raw: bytes) -> str:
    """The `error.message` of an OpenAI- or Anthropic-style error body, if there is one."""
    try:
        body = json.loads(raw)
    except ValueError:
        return ""
    error = body.get("error") if isinstance(body, dict) else None
    if isinstance(error, dict):
        return str(error.get("message") or error.get("type") or "")
    return str(error) if isinstance(error, str) else ""


def _retry_after_s(headers: Any) -> float | None:
    """Seconds a server asked to wait (`retry-after-ms`, or `retry-after` seconds or date)."""
    if headers is None:
        return None
    millis = headers.get("retry-after-ms")
    if millis:
        try:
            return float(millis) / 1000.0
        except ValueError:
            pass
    value = headers.get("retry-after")
    if not value:
        return None
    try:
        return float(value)
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return max(0.0, (when - datetime.now(UTC)).total_seconds())


def keyed_transport(
    provider: str,
    base_url: str,
    api_key: str | None,
    env_var: str,
    *,
    required: bool,
    timeout_s: float,
    max_retries: int,
    backoff: Backoff | None,
) -> tuple[SecretStr | None, JSONTransport]:
    """A client's key (see `resolve_api_key`) and its transport, which redacts that key from
    every message and points 401/403 errors at `env_var`."""
    key = resolve_api_key(api_key, env_var, required=required, provider=provider, base_url=base_url)
    transport = JSONTransport(
        label=provider,
        timeout_s=timeout_s,
        max_retries=max_retries,
        backoff=backoff,
        secrets=(key.get_secret_value() if key else "",),
        auth_hint=f"check {env_var} (or api_key)",
    )
    return key, transport


def post_metered(
    transport: JSONTransport,
    url: str,
    payload: dict[str, Any],
    headers: dict[str, str],
    budget: Budget | None,
    parse: Callable[[Any, float], Completion],
) -> Completion:
    """The round trip both providers share: refuse if the budget is spent (nothing is sent),
    POST, parse the body with `parse(body, latency_s)`, charge the budget."""
    if budget is not None:
        budget.check()
    started = time.monotonic()
    response = transport.post(url, payload, headers)
    completion = parse(response.body, time.monotonic() - started)
    if budget is not None:
        budget.charge(completion.usage)
    return completion
