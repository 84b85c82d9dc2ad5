"""The Anthropic client against a loopback server that speaks the messages API."""

from __future__ import annotations

import base64
import io
import json
import socket
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np
import pytest
from PIL import Image
from pydantic import BaseModel

from mars_skills.llm import (
    AnthropicClient,
    AssistantMessage,
    Backoff,
    Budget,
    ImagePart,
    LLMBadResponse,
    LLMBudgetExceeded,
    LLMHTTPError,
    LLMKeyMissing,
    LLMRequestsForbidden,
    LLMTimeout,
    Message,
    ResponseFormat,
    SystemMessage,
    UserMessage,
    complete_json,
    forbid_model_requests,
    make_client,
)

KEY = "sk-ant-api03-test-SECRET-0123456789"
FAST = Backoff(first_s=0.001, max_s=0.005, seed=0)
PATH = "/v1/messages"


@dataclass
class Reply:
    body: Any = None  # JSON-encoded unless bytes
    status: int = 200
    headers: dict[str, str] = field(default_factory=dict)
    hang: bool = False


@dataclass
class Seen:
    path: str
    headers: dict[str, str]
    json: Any


def error(kind: str, message: str, status: int) -> Reply:
    return Reply({"type": "error", "error": {"type": kind, "message": message}}, status)


class Server:
    """A scripted messages-API server on 127.0.0.1 that checks what the API requires."""

    def __init__(self, require_key: bool = True) -> None:
        self.require_key = require_key
        self.replies: deque[Reply] = deque()
        self.seen: list[Seen] = []
        self.release = threading.Event()
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                outer.handle(self)

            def log_message(self, *args: Any) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(
            target=self.httpd.serve_forever, kwargs={"poll_interval": 0.01}, daemon=True
        )
        self.thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}"

    def script(self, *replies: Reply) -> Server:
        self.replies.extend(replies)
        return self

    def _check(self, path: str, headers: dict[str, str], body: Any) -> Reply | None:
        if path != PATH:
            return error("not_found_error", f"no route {path}", 404)
        if self.require_key and "x-api-key" not in headers:
            return error("authentication_error", "x-api-key header is required", 401)
        if headers.get("anthropic-version") != "2023-06-01":
            return error("invalid_request_error", "anthropic-version header is required", 400)
        if not isinstance(body.get("max_tokens"), int):
            return error("invalid_request_error", "max_tokens: Field required", 400)
        if any(m["role"] == "system" for m in body.get("messages", [])):
            return error("invalid_request_error", "system goes top-level, not in messages", 400)
        return None

    def handle(self, h: BaseHTTPRequestHandler) -> None:
        raw = h.rfile.read(int(h.headers.get("Content-Length", 0)))
        headers = {k.lower(): v for k, v in h.headers.items()}
        body = json.loads(raw)
        self.seen.append(Seen(h.path, headers, body))
        reply = self._check(h.path, headers, body)
        if reply is None:
            reply = (
                self.replies.popleft()
                if self.replies
                else error("api_error", "script exhausted", 500)
            )
        if reply.hang:
            self.release.wait(10)
            return
        data = reply.body if isinstance(reply.body, bytes) else json.dumps(reply.body).encode()
        h.send_response(reply.status)
        for name, value in {"Content-Type": "application/json", **reply.headers}.items():
            h.send_header(name, value)
        h.send_header("Content-Length", str(len(data)))
        h.end_headers()
        h.wfile.write(data)

    def close(self) -> None:
        self.release.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(5)


def message(*texts: str, input_tokens: int = 20, output_tokens: int = 7) -> Reply:
    return Reply(
        {
            "id": "msg_01",
            "type": "message",
            "role": "assistant",
            "model": "claude-test-1",
            "content": [{"type": "text", "text": t} for t in texts],
            "stop_reason": "end_turn",
            "usage": {"input_tokens": input_tokens, "output_tokens": output_tokens},
        }
    )


@pytest.fixture(autouse=True)
def no_real_requests(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    with forbid_model_requests():
        yield


@pytest.fixture
def server() -> Iterator[Server]:
    s = Server()
    yield s
    s.close()


def client(server: Server, **kwargs: Any) -> AnthropicClient:
    options: dict[str, Any] = {"api_key": KEY, "backoff": FAST, "timeout_s": 5.0, **kwargs}
    return AnthropicClient("claude-test", server.url, **options)


HELLO: list[Message] = [SystemMessage(text="You are terse."), UserMessage.of("Say hi.")]


class Verdict(BaseModel):
    success: bool
    feedback: str


def test_a_plain_answer_with_the_required_headers_and_fields(server: Server) -> None:
    server.script(message("hel", "lo"))
    c = client(server).complete(HELLO, max_tokens=64)
    assert (c.text, c.provider, c.model, c.raw_id, c.finish_reason) == (
        "hello",
        "anthropic",
        "claude-test-1",
        "msg_01",
        "end_turn",
    )
    assert (c.usage.input_tokens, c.usage.output_tokens) == (20, 7)
    (seen,) = server.seen
    assert seen.headers["x-api-key"] == KEY
    assert seen.headers["anthropic-version"] == "2023-06-01"
    assert seen.headers["content-type"] == "application/json"
    assert seen.json == {
        "model": "claude-test",
        "max_tokens": 64,
        "temperature": 0.0,
        "system": "You are terse.",
        "messages": [{"role": "user", "content": [{"type": "text", "text": "Say hi."}]}],
    }


def test_images_arrive_as_base64_blocks(server: Server) -> None:
    rgb = np.random.default_rng(1).integers(0, 256, size=(5, 4, 3), dtype=np.uint8)
    server.script(message("noise"))
    client(server).complete([UserMessage.of(ImagePart.from_array(rgb), "Describe it.")])
    image, text = server.seen[0].json["messages"][0]["content"]
    assert text == {"type": "text", "text": "Describe it."}
    assert image["type"] == "image"
    assert image["source"]["type"] == "base64"
    assert image["source"]["media_type"] == "image/png"
    png = base64.b64decode(image["source"]["data"])
    np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(png))), rgb)


def test_json_is_asked_in_the_system_prompt_and_parsed_from_text(server: Server) -> None:
    server.script(message('Here you go:\n{"success": true, "feedback": "drawer open"}'))
    c = client(server).complete(HELLO, ResponseFormat.from_model(Verdict))
    assert c.parsed_json == {"success": True, "feedback": "drawer open"}
    system = server.seen[0].json["system"]
    assert system.startswith("You are terse.\n\n")
    assert "exactly one JSON object" in system
    assert '"feedback"' in system
    assert "response_format" not in server.seen[0].json


def test_turns_of_one_role_are_merged(server: Server) -> None:
    server.script(message("ok"))
    turns: list[Message] = [UserMessage.of("a"), UserMessage.of("b"), AssistantMessage(text="c")]
    client(server).complete(turns)
    assert server.seen[0].json["messages"] == [
        {"role": "user", "content": [{"type": "text", "text": "a"}, {"type": "text", "text": "b"}]},
        {"role": "assistant", "content": [{"type": "text", "text": "c"}]},
    ]


def test_429_with_retry_after_seconds_then_success(server: Server) -> None:
    limited = error("rate_limit_error", "Number of requests has exceeded your rate limit", 429)
    limited.headers["retry-after"] = "1"
    server.script(limited, message("ok"))
    started = time.monotonic()
    assert client(server).complete(HELLO).text == "ok"
    assert time.monotonic() - started >= 1.0
    assert len(server.seen) == 2


def test_overloaded_529_is_retried(server: Server) -> None:
    server.script(error("overloaded_error", "Overloaded", 529), message("ok"))
    assert client(server).complete(HELLO).text == "ok"
    assert len(server.seen) == 2


def test_a_hanging_server_times_out(server: Server) -> None:
    server.script(Reply(hang=True))
    with pytest.raises(LLMTimeout, match="after 1 attempt"):
        client(server, timeout_s=0.2, max_retries=0).complete(HELLO)


@pytest.mark.parametrize(
    ("reply", "reason"),
    [
        (Reply(b"{not json"), "not JSON"),
        (Reply({"type": "message"}), "no content list"),
        (Reply({"content": [{"type": "text"}]}), "a text block has no text"),
        (Reply({"content": [], "usage": {"input_tokens": "x"}}), "not counts"),
    ],
)
def test_a_malformed_body_is_one_line_bad_response(
    server: Server, reply: Reply, reason: str
) -> None:
    server.script(reply)
    with pytest.raises(LLMBadResponse) as caught:
        client(server).complete(HELLO)
    assert reason in str(caught.value)
    assert "\n" not in str(caught.value)


def test_an_invalid_verdict_goes_back_as_feedback(server: Server) -> None:
    server.script(
        message('{"success": "maybe"}'), message('{"success": false, "feedback": "slipped"}')
    )
    value, attempts = complete_json(client(server), HELLO, Verdict)
    assert value == Verdict(success=False, feedback="slipped")
    assert len(attempts) == 2
    retry = server.seen[1].json["messages"]
    assert retry[1] == {
        "role": "assistant",
        "content": [{"type": "text", "text": '{"success": "maybe"}'}],
    }
    feedback = retry[2]["content"][0]["text"]
    assert "- success: Input should be a valid boolean" in feedback
    assert "- feedback: Field required" in feedback


def test_the_key_never_shows_in_repr_or_errors(server: Server) -> None:
    server.script(error("authentication_error", f"invalid x-api-key {KEY}", 401))
    c = client(server)
    assert KEY not in repr(c)
    with pytest.raises(LLMHTTPError) as caught:
        c.complete(HELLO)
    assert caught.value.status == 401
    for text in (str(caught.value), repr(caught.value), caught.value.body):
        assert KEY not in text
    assert "check ANTHROPIC_API_KEY" in str(caught.value)


def test_other_4xx_fail_at_once(server: Server) -> None:
    server.script(error("invalid_request_error", "messages: roles must alternate", 400))
    with pytest.raises(LLMHTTPError, match="roles must alternate"):
        client(server).complete(HELLO)
    assert len(server.seen) == 1


def test_budget_is_shared_and_stops_cleanly(server: Server) -> None:
    budget = Budget(max_calls=1)
    server.script(message("one"), message("two"))
    first, second = client(server, budget=budget), client(server, budget=budget)
    first.complete(HELLO)
    with pytest.raises(LLMBudgetExceeded, match="1 of 1 calls"):
        second.complete(HELLO)
    assert len(server.seen) == 1


def test_a_key_is_required_except_on_loopback() -> None:
    with pytest.raises(LLMKeyMissing, match="set ANTHROPIC_API_KEY"):
        AnthropicClient("claude-sonnet-4-5")
    keyless = Server(require_key=False).script(message("local"))
    try:
        c = AnthropicClient("claude-test", keyless.url + "/v1", backoff=FAST)
        assert c.complete(HELLO).text == "local"
        assert "x-api-key" not in keyless.seen[0].headers
        assert keyless.seen[0].path == PATH
    finally:
        keyless.close()


def test_forbidden_requests_fail_before_any_socket(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_socket(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("a socket was opened")

    monkeypatch.setattr(socket, "create_connection", no_socket)
    monkeypatch.setattr(socket, "getaddrinfo", no_socket)
    with pytest.raises(LLMKeyMissing, match="set ANTHROPIC_API_KEY"):
        make_client("anthropic:claude-sonnet-4-5", base_url="https://unroutable.invalid")
    monkeypatch.setenv("ANTHROPIC_API_KEY", KEY)
    c = make_client("anthropic:claude-sonnet-4-5", base_url="https://unroutable.invalid")
    assert isinstance(c, AnthropicClient)
    with pytest.raises(LLMRequestsForbidden, match=r"unroutable\.invalid") as caught:
        c.complete(HELLO)
    assert KEY not in str(caught.value)
