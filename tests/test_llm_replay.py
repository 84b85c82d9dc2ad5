"""Record model exchanges against a loopback chat-completions server, then replay offline."""

from __future__ import annotations

import json
import socket
import threading
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from pydantic import BaseModel, ValidationError

from mars_skills.errors import MarsError
from mars_skills.llm import (
    AssistantMessage,
    Backoff,
    Budget,
    Completion,
    ImagePart,
    LLMBudgetExceeded,
    LLMError,
    LLMHTTPError,
    Message,
    OpenAICompatClient,
    RecordingClient,
    ReplayClient,
    ResponseFormat,
    SystemMessage,
    Usage,
    UserMessage,
    complete_json,
    dump_messages,
    forbid_model_requests,
    load_messages,
    make_client,
)

KEY = "sk-proj-replay-test-SECRET-42424242"
FAST = Backoff(first_s=0.001, max_s=0.005, seed=0)


class Server:
    """Answers chat completions from a script of (status, body) pairs, on 127.0.0.1."""

    def __init__(self, *replies: tuple[int, Any]) -> None:
        self.replies = deque(replies)
        self.seen: list[dict[str, Any]] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                raw = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                outer.seen.append(json.loads(raw))
                status, body = outer.replies.popleft() if outer.replies else (500, {})
                data = json.dumps(body).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args: Any) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(
            target=self.httpd.serve_forever, kwargs={"poll_interval": 0.01}, daemon=True
        )
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(5)


def chat(text: str, n: int = 1) -> tuple[int, Any]:
    return 200, {
        "id": f"chatcmpl-{n}",
        "model": "gpt-test",
        "choices": [{"message": {"role": "assistant", "content": text}, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": 10 * n, "completion_tokens": n},
    }


@pytest.fixture(autouse=True)
def no_real_requests(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with forbid_model_requests():
        yield


@contextmanager
def no_sockets() -> Iterator[None]:
    """Within the block any attempt to resolve a name or open a connection fails the test."""

    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("replay opened a socket")

    with pytest.MonkeyPatch.context() as m:
        m.setattr(socket, "create_connection", refuse)
        m.setattr(socket, "getaddrinfo", refuse)
        yield


def openai(server: Server, model: str = "gpt-test") -> OpenAICompatClient:
    return OpenAICompatClient(model, server.url, api_key=KEY, backoff=FAST, timeout_s=5.0)


class Plan(BaseModel):
    skill: str
    steps: int


RGB = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)


def conversation(question: str = "Open the drawer.") -> list[Message]:
    return [
        SystemMessage(text="You plan robot skills."),
        UserMessage.of(question, ImagePart.from_array(RGB)),
    ]


def run(client: Any, question: str = "Open the drawer.") -> list[Completion]:
    return [
        client.complete([UserMessage.of("ping")]),
        client.complete(conversation(question), ResponseFormat.from_model(Plan), max_tokens=99),
        client.complete(conversation(question), temperature=0.7),
    ]


def record(path: Path) -> list[Completion]:
    server = Server(chat("pong", 1), chat('{"skill": "open", "steps": 3}', 2), chat("a drawer", 3))
    try:
        return run(RecordingClient(openai(server), path))
    finally:
        server.close()


def test_record_then_replay_is_identical_and_offline(tmp_path: Path) -> None:
    path = tmp_path / "run.cassette.jsonl"
    recorded = record(path)
    assert recorded[1].parsed_json == {"skill": "open", "steps": 3}
    with no_sockets():
        replay = ReplayClient(path)
        assert run(replay) == recorded
    assert replay.remaining == 0


def test_the_cassette_holds_hashes_not_images_or_keys(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    record(path)
    text = path.read_text()
    image = ImagePart.from_array(RGB)
    assert KEY not in text
    assert image.base64 not in text
    assert image.sha256 in text
    lines = [json.loads(line) for line in text.splitlines()]
    assert [line["index"] for line in lines] == [0, 1, 2]
    assert {line["kind"] for line in lines} == {"llm_exchange"}
    part = lines[1]["request"]["messages"][1]["parts"][1]
    assert part == {
        "kind": "image",
        "media_type": "image/png",
        "sha256": image.sha256,
        "size": len(image.png),
    }


def test_a_changed_request_is_refused_with_the_fix(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    record(path)
    replay = ReplayClient(path)
    replay.complete([UserMessage.of("ping")])
    with pytest.raises(LLMError) as caught:
        replay.complete(
            conversation("Close the drawer."), ResponseFormat.from_model(Plan), max_tokens=99
        )
    message = str(caught.value)
    assert "model call #2 differs" in message
    assert "request.messages[1].parts[0].text" in message
    assert "'Open the drawer.'" in message and "'Close the drawer.'" in message
    assert message.endswith(f"re-record with --record {path}")


def test_an_exhausted_cassette_says_so(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    record(path)
    replay = ReplayClient(path)
    run(replay)
    with pytest.raises(LLMError, match=r"exhausted: the run made model call #4 but 3 were"):
        replay.complete([UserMessage.of("ping")])


def test_the_feedback_loop_replays(tmp_path: Path) -> None:
    path = tmp_path / "json.jsonl"
    server = Server(chat('{"skill": "open"}', 1), chat('{"skill": "open", "steps": 2}', 2))
    try:
        recorded = complete_json(RecordingClient(openai(server), path), conversation(), Plan)
    finally:
        server.close()
    assert recorded[0] == Plan(skill="open", steps=2)
    assert [a.ok for a in recorded[1]] == [False, True]
    with no_sockets():
        assert complete_json(ReplayClient(path), conversation(), Plan) == recorded


def test_recorded_errors_are_raised_again(tmp_path: Path) -> None:
    path = tmp_path / "err.jsonl"
    server = Server((400, {"error": {"message": f"bad request with key {KEY}"}}))
    try:
        with pytest.raises(LLMHTTPError) as original:
            RecordingClient(openai(server), path).complete([UserMessage.of("ping")])
    finally:
        server.close()
    assert KEY not in path.read_text()
    with pytest.raises(LLMHTTPError) as replayed:
        ReplayClient(path).complete([UserMessage.of("ping")])
    assert (replayed.value.status, str(replayed.value)) == (400, str(original.value))


def test_planner_and_monitor_share_one_cassette_in_order(tmp_path: Path) -> None:
    path = tmp_path / "both.jsonl"
    server = Server(chat("plan A", 1), chat("verdict A", 2), chat("plan B", 3))
    try:
        planner = RecordingClient(openai(server, "planner-model"), path)
        monitor = RecordingClient(openai(server, "monitor-model"), path)
        plan = [UserMessage.of("plan")]
        judge = [UserMessage.of("judge")]
        recorded = [planner.complete(plan), monitor.complete(judge), planner.complete(plan)]
    finally:
        server.close()
    planner_replay, monitor_replay = ReplayClient(path), ReplayClient(path)
    replayed = [
        planner_replay.complete(plan),
        monitor_replay.complete(judge),
        planner_replay.complete(plan),
    ]
    assert replayed == recorded
    assert [c.text for c in replayed] == ["plan A", "verdict A", "plan B"]


def test_make_client_records_and_replays_without_a_key(tmp_path: Path) -> None:
    path = tmp_path / "cli.jsonl"
    server = Server(chat("recorded", 1))
    try:
        recorder = make_client("openai:gpt-test", base_url=server.url, record=path)
        assert isinstance(recorder, RecordingClient)
        first = recorder.complete([UserMessage.of("ping")])
    finally:
        server.close()
    budget = Budget(max_calls=1)
    replay = make_client("openai:gpt-4o", replay=path, budget=budget)  # no OPENAI_API_KEY set
    assert isinstance(replay, ReplayClient)
    assert replay.complete([UserMessage.of("ping")]) == first
    with pytest.raises(LLMBudgetExceeded):
        replay.complete([UserMessage.of("ping")])
    with pytest.raises(MarsError, match="not both"):
        make_client("openai:gpt-4o", record=path, replay=path)


def test_missing_and_corrupt_cassettes_name_the_fix(tmp_path: Path) -> None:
    missing = tmp_path / "none.jsonl"
    with pytest.raises(LLMError, match="does not exist; record one with --record"):
        ReplayClient(missing)
    corrupt = tmp_path / "corrupt.jsonl"
    corrupt.write_text('{"kind": "llm_exchange"}\n')
    with pytest.raises(LLMError, match=r"line 1 is not an exchange \(index: Field required\)"):
        ReplayClient(corrupt)


def test_messages_round_trip_through_json() -> None:
    messages: list[Message] = [
        SystemMessage(text="sys"),
        UserMessage.of("look", ImagePart.from_array(RGB)),
        AssistantMessage(text="a drawer"),
    ]
    assert load_messages(json.loads(json.dumps(dump_messages(messages)))) == messages
    completion = Completion(
        text="{}",
        parsed_json={},
        usage=Usage(input_tokens=3, output_tokens=1),
        model="m",
        provider="openai",
        latency_s=0.5,
        raw_id="x",
    )
    assert Completion.model_validate_json(completion.model_dump_json()) == completion
    assert "sha256" in repr(messages[1]) and "\\x89PNG" not in repr(messages[1])


def test_images_come_from_arrays_and_files(tmp_path: Path) -> None:
    Image.fromarray(RGB).save(tmp_path / "a.png")
    Image.fromarray(RGB).save(tmp_path / "a.bmp")
    from_png = ImagePart.from_file(tmp_path / "a.png")
    assert from_png.png == (tmp_path / "a.png").read_bytes()
    assert ImagePart.from_file(tmp_path / "a.bmp") == ImagePart.from_array(RGB)
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        ImagePart.from_array(RGB.astype(np.float32))
    with pytest.raises(ValidationError, match="not a PNG"):
        ImagePart(png=b"GIF89a")
