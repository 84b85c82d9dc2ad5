"""The OpenAI-compatible client against a loopback server that speaks chat completions."""

from __future__ import annotations

import base64
import io
import json
import logging
import random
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
from pydantic import BaseModel, Field

from mars_skills.errors import MarsError, UnknownNameError
from mars_skills.llm import (
    Backoff,
    Budget,
    ImagePart,
    LLMBadResponse,
    LLMBudgetExceeded,
    LLMConnectionError,
    LLMHTTPError,
    LLMKeyMissing,
    LLMRateLimited,
    LLMRequestsForbidden,
    LLMTimeout,
    Message,
    OpenAICompatClient,
    ResponseFormat,
    SystemMessage,
    UserMessage,
    complete_json,
    forbid_model_requests,
    make_client,
    protocol,
)

KEY = "sk-test-0123456789abcdefSECRET"
FAST = Backoff(first_s=0.001, max_s=0.005, seed=0)
PATH = "/v1/chat/completions"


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


class Server:
    """A scripted chat-completions server on 127.0.0.1; answers 500 when its script runs out."""

    def __init__(self) -> None:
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
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def script(self, *replies: Reply) -> Server:
        self.replies.extend(replies)
        return self

    def handle(self, h: BaseHTTPRequestHandler) -> None:
        raw = h.rfile.read(int(h.headers.get("Content-Length", 0)))
        self.seen.append(
            Seen(h.path, {k.lower(): v for k, v in h.headers.items()}, json.loads(raw))
        )
        if h.path != PATH:
            reply = Reply({"error": {"message": f"no route {h.path}"}}, 404)
        elif self.replies:
            reply = self.replies.popleft()
        else:
            reply = Reply({"error": {"message": "script exhausted"}}, 500)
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


def chat(text: str, prompt_tokens: int = 12, completion_tokens: int = 5) -> Reply:
    return Reply(
        {
            "id": "chatcmpl-1",
            "object": "chat.completion",
            "model": "gpt-test-2025",
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": text},
                    "finish_reason": "stop",
                }
            ],
            "usage": {
                "prompt_tokens": prompt_tokens,
                "completion_tokens": completion_tokens,
                "total_tokens": prompt_tokens + completion_tokens,
            },
        }
    )


@pytest.fixture(autouse=True)
def no_real_requests(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    with forbid_model_requests():
        yield


@pytest.fixture
def server() -> Iterator[Server]:
    s = Server()
    yield s
    s.close()


def client(server: Server, **kwargs: Any) -> OpenAICompatClient:
    options: dict[str, Any] = {"api_key": KEY, "backoff": FAST, "timeout_s": 5.0, **kwargs}
    return OpenAICompatClient("gpt-test", server.url, **options)


HELLO: list[Message] = [SystemMessage(text="You are terse."), UserMessage.of("Say hi.")]


class Pick(BaseModel):
    object: str
    count: int = Field(ge=1)


def test_a_plain_answer_carries_text_usage_and_ids(server: Server) -> None:
    server.script(chat("hi"))
    c = client(server).complete(HELLO, temperature=0.3, max_tokens=50)
    assert (c.text, c.parsed_json, c.provider, c.model, c.raw_id) == (
        "hi",
        None,
        "openai",
        "gpt-test-2025",
        "chatcmpl-1",
    )
    assert (c.usage.input_tokens, c.usage.output_tokens, c.finish_reason) == (12, 5, "stop")
    assert c.latency_s > 0
    (seen,) = server.seen
    assert seen.path == PATH
    assert seen.headers["authorization"] == f"Bearer {KEY}"
    assert seen.headers["content-type"] == "application/json"
    assert seen.json == {
        "model": "gpt-test",
        "messages": [
            {"role": "system", "content": "You are terse."},
            {"role": "user", "content": "Say hi."},
        ],
        "temperature": 0.3,
        "max_tokens": 50,
    }


def test_images_arrive_as_png_data_urls(server: Server) -> None:
    rgb = np.random.default_rng(0).integers(0, 256, size=(6, 8, 3), dtype=np.uint8)
    server.script(chat("a noisy picture"))
    client(server).complete([UserMessage.of("What is this?", ImagePart.from_array(rgb))])
    text, image = server.seen[0].json["messages"][0]["content"]
    assert text == {"type": "text", "text": "What is this?"}
    assert image["type"] == "image_url"
    prefix = "data:image/png;base64,"
    assert image["image_url"]["url"].startswith(prefix)
    png = base64.b64decode(image["image_url"]["url"][len(prefix) :])
    np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(png))), rgb)


def test_json_schema_format_is_sent_and_fenced_answers_parse(server: Server) -> None:
    server.script(chat('```json\n{"object": "cube", "count": 2}\n```'))
    rf = ResponseFormat.from_model(Pick)
    c = client(server).complete(HELLO, rf)
    assert c.parsed_json == {"object": "cube", "count": 2}
    sent = server.seen[0].json
    assert sent["response_format"] == {
        "type": "json_schema",
        "json_schema": {"name": "Pick", "schema": Pick.model_json_schema(), "strict": False},
    }
    assert len(sent["messages"]) == 2  # the server enforces the schema; no extra prompt


def test_json_object_fallback_puts_the_schema_in_a_system_message(server: Server) -> None:
    server.script(chat('Sure! {"object": "cup", "count": 1}'))
    c = client(server, json_mode="json_object").complete(HELLO, ResponseFormat.from_model(Pick))
    assert c.parsed_json == {"object": "cup", "count": 1}
    sent = server.seen[0].json
    assert sent["response_format"] == {"type": "json_object"}
    assert sent["messages"][0]["role"] == "system"
    assert "JSON" in sent["messages"][0]["content"]
    assert '"count"' in sent["messages"][0]["content"]


def test_429_waits_as_retry_after_asks_then_succeeds(
    server: Server, caplog: pytest.LogCaptureFixture
) -> None:
    server.script(
        Reply({"error": {"message": "slow down"}}, 429, {"retry-after-ms": "200"}), chat("ok")
    )
    started = time.monotonic()
    with caplog.at_level(logging.WARNING, logger="mars_skills.llm.http"):
        c = client(server).complete(HELLO)
    assert c.text == "ok"
    assert time.monotonic() - started >= 0.2
    assert len(server.seen) == 2
    assert "rate limited (HTTP 429)" in caplog.text
    assert "in 0.20 s" in caplog.text
    assert KEY not in caplog.text


def test_500_is_retried_then_succeeds(server: Server) -> None:
    server.script(Reply({"error": {"message": "boom"}}, 500), Reply(b"oops", 503), chat("ok"))
    assert client(server).complete(HELLO).text == "ok"
    assert len(server.seen) == 3


def test_5xx_on_every_attempt_raises_the_last_http_error(server: Server) -> None:
    server.script(Reply({"error": {"message": "down"}}, 502), Reply({}, 500))
    with pytest.raises(LLMHTTPError, match=r"HTTP 500 from .* after 2 attempt\(s\)"):
        client(server, max_retries=1).complete(HELLO)
    assert len(server.seen) == 2


def test_429_on_every_attempt_raises_rate_limited(server: Server) -> None:
    busy = Reply({"error": {"message": "quota"}}, 429, {"retry-after": "0"})
    server.script(busy, busy, busy)
    with pytest.raises(LLMRateLimited) as caught:
        client(server, max_retries=2).complete(HELLO)
    assert caught.value.status == 429
    assert "after 3 attempt(s)" in str(caught.value)
    assert len(server.seen) == 3


def test_other_4xx_fail_at_once_with_the_server_reason(server: Server) -> None:
    server.script(Reply({"error": {"message": "model 'gpt-test' does not exist"}}, 400))
    with pytest.raises(LLMHTTPError) as caught:
        client(server).complete(HELLO)
    assert caught.value.status == 400
    assert "does not exist" in str(caught.value)
    assert "\n" not in str(caught.value)
    assert len(server.seen) == 1


def test_a_hanging_server_times_out_after_the_retries(server: Server) -> None:
    server.script(Reply(hang=True), Reply(hang=True))
    started = time.monotonic()
    with pytest.raises(LLMTimeout, match=r"within 0.2 s after 2 attempt"):
        client(server, timeout_s=0.2, max_retries=1).complete(HELLO)
    assert time.monotonic() - started < 3.0
    assert len(server.seen) == 2


def test_a_closed_port_is_a_connection_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    c = OpenAICompatClient("m", f"http://127.0.0.1:{port}/v1", backoff=FAST, max_retries=1)
    with pytest.raises(LLMConnectionError, match="after 2 attempt"):
        c.complete(HELLO)


@pytest.mark.parametrize(
    ("reply", "reason"),
    [
        (Reply(b"<html>bad gateway</html>"), "not JSON"),
        (Reply({"choices": []}), "no choices[0]"),
        (Reply([1, 2]), "JSON list"),
        (Reply({"choices": [{"message": {"content": 7}}]}), "content is a int"),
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
    assert len(server.seen) == 1


def test_an_invalid_answer_goes_back_with_the_errors_then_validates(server: Server) -> None:
    server.script(chat('{"object": "cube", "count": 0}'), chat('{"object": "cube", "count": 3}'))
    value, attempts = complete_json(client(server), HELLO, Pick)
    assert value == Pick(object="cube", count=3)
    assert [a.ok for a in attempts] == [False, True]
    assert attempts[0].errors == ("count: Input should be greater than or equal to 1 (got 0)",)
    second = server.seen[1].json["messages"]
    assert second[-2] == {"role": "assistant", "content": '{"object": "cube", "count": 0}'}
    assert second[-1]["role"] == "user"
    assert "count: Input should be greater than or equal to 1" in second[-1]["content"]


def test_complete_json_gives_up_after_max_attempts(server: Server) -> None:
    server.script(chat("I cannot."), chat('{"count": "many"}'))
    value, attempts = complete_json(client(server), HELLO, Pick, max_attempts=2)
    assert value is None
    assert attempts[0].errors[0].startswith("the answer is not JSON")
    assert attempts[1].errors == (
        "object: Field required",
        "count: Input should be a valid integer, unable to parse string as an integer (got 'many')",
    )
    assert len(server.seen) == 2


def test_the_key_never_shows_in_repr_or_errors(server: Server) -> None:
    echoed = {"error": {"message": f"Incorrect API key provided: {KEY}. Bearer {KEY}"}}
    server.script(Reply(echoed, 401))
    c = client(server)
    assert KEY not in repr(c)
    assert KEY not in repr(vars(c))
    with pytest.raises(LLMHTTPError) as caught:
        c.complete(HELLO)
    assert server.seen[0].headers["authorization"] == f"Bearer {KEY}"
    for text in (str(caught.value), repr(caught.value), caught.value.body):
        assert KEY not in text
    assert "check OPENAI_API_KEY" in str(caught.value)


def test_a_call_budget_stops_before_sending(server: Server) -> None:
    budget = Budget(max_calls=2)
    server.script(chat("1"), chat("2"), chat("3"))
    c = client(server, budget=budget)
    c.complete(HELLO)
    c.complete(HELLO)
    with pytest.raises(LLMBudgetExceeded, match=r"2 of 2 calls used; raise max_calls"):
        c.complete(HELLO)
    assert len(server.seen) == 2
    assert (budget.calls, budget.usage.total_tokens) == (2, 34)


def test_a_token_budget_stops_when_spent(server: Server) -> None:
    budget = Budget(max_tokens=20)
    server.script(chat("1"), chat("2"))
    c = client(server, budget=budget)
    c.complete(HELLO)  # 17 tokens
    with pytest.raises(LLMBudgetExceeded, match="34 of 20 tokens"):
        c.complete(HELLO)
    with pytest.raises(LLMBudgetExceeded):
        c.complete(HELLO)
    assert len(server.seen) == 2


def test_forbidden_requests_fail_before_any_socket(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_socket(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("a socket was opened")

    monkeypatch.setattr(socket, "create_connection", no_socket)
    monkeypatch.setattr(socket, "getaddrinfo", no_socket)
    c = OpenAICompatClient("gpt-4o", "http://unroutable.invalid/v1", api_key=KEY)
    with pytest.raises(LLMRequestsForbidden, match=r"unroutable\.invalid"):
        c.complete(HELLO)
    with forbid_model_requests():
        pass  # nesting restores the outer state
    assert not protocol.model_requests_allowed()


def test_the_environment_variable_forbids_too(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(protocol, "ALLOW_MODEL_REQUESTS", True)
    assert protocol.model_requests_allowed()
    monkeypatch.setenv("MARS_ALLOW_MODEL_REQUESTS", "0")
    c = OpenAICompatClient("gpt-4o", api_key=KEY)
    with pytest.raises(LLMRequestsForbidden, match=r"api\.openai\.com"):
        c.complete(HELLO)


def test_loopback_is_allowed_while_forbidden_and_needs_no_key(server: Server) -> None:
    server.script(chat("local"))
    c = OpenAICompatClient("llama3.2:latest", server.url, backoff=FAST)
    assert c.complete(HELLO).text == "local"
    assert "authorization" not in server.seen[0].headers


def test_openai_itself_needs_a_key() -> None:
    with pytest.raises(LLMKeyMissing, match="set OPENAI_API_KEY"):
        OpenAICompatClient("gpt-4o")


def test_backoff_is_exponential_capped_and_seeded() -> None:
    b = Backoff(first_s=1.0, max_s=5.0, jitter=0.5, seed=3)
    waits = [b.wait_s(n, random.Random(3)) for n in (1, 2, 3, 4)]
    assert [b.wait_s(n, random.Random(3)) for n in (1, 2, 3, 4)] == waits
    for n, wait in zip((1, 2, 3, 4), waits, strict=True):
        full = min(5.0, 2.0 ** (n - 1))
        assert full * 0.5 <= wait <= full
    assert b.wait_s(1, random.Random(0), retry_after_s=99.0) == 60.0


def test_make_client_builds_openai_clients_and_names_providers(server: Server) -> None:
    server.script(chat("made"))
    made = make_client("openai:gpt-test", base_url=server.url)
    assert isinstance(made, OpenAICompatClient)
    assert made.complete(HELLO).text == "made"
    assert make_client("offline") is None
    with pytest.raises(UnknownNameError, match="valid: anthropic, offline, openai"):
        make_client("gemini:pro")
    with pytest.raises(MarsError, match="names no model; write openai:MODEL"):
        make_client("openai:")
    with pytest.raises(LLMKeyMissing, match="set OPENAI_API_KEY"):
        make_client("openai:gpt-4o")
    with pytest.raises(LLMKeyMissing, match="set ANTHROPIC_API_KEY"):
        make_client("anthropic:claude-sonnet-4-5")
