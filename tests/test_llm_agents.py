"""Model-backed agents through the real client against a loopback OpenAI-protocol server:
a full `mars run`, record then replay with no server (identical trace), keys never traced,
invalid answers fed back, and a typed failure when the model never answers validly."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, ClassVar

import pytest
from typer.testing import CliRunner

from mars_skills.cli import app
from mars_skills.llm.protocol import forbid_model_requests

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "skills" / "tabletop"
SECRET = "sk-test-0123456789abcdefSECRET"


class ScriptedModel(BaseHTTPRequestHandler):
    """Answers chat completions: the planner proposes pick, then place, then stops; the
    monitor says success. The first planner answer is schema-invalid on purpose."""

    answers: ClassVar[list[dict[str, Any]]] = []
    seen: ClassVar[list[dict[str, Any]]] = []

    def do_POST(self) -> None:
        body = json.loads(self.rfile.read(int(self.headers["content-length"])))
        type(self).seen.append({"auth": self.headers.get("authorization"), "body": body})
        system = body["messages"][0]["content"]
        text = (
            json.dumps(self.answers.pop(0))
            if "PLANNING" in str(system)
            else json.dumps({"outcome": "success", "feedback": "looks right", "remember": True})
        )
        out = json.dumps(
            {
                "id": "x",
                "model": body["model"],
                "choices": [
                    {
                        "index": 0,
                        "message": {"role": "assistant", "content": text},
                        "finish_reason": "stop",
                    }
                ],
                "usage": {"prompt_tokens": 100, "completion_tokens": 20},
            }
        ).encode()
        self.send_response(200)
        self.send_header("content-type", "application/json")
        self.send_header("content-length", str(len(out)))
        self.end_headers()
        self.wfile.write(out)

    def log_message(self, *args: Any) -> None:
        pass


def _script() -> list[dict[str, Any]]:
    pick = json.loads((EXAMPLES / "pick_cube.json").read_text())
    place = json.loads((EXAMPLES / "place_cube_on_pad.json").read_text())
    return [
        {"action": "dance"},  # invalid: goes back with the validation error
        {"action": "skill", "skill": pick, "reason": "grip the cube first"},
        {"action": "skill", "skill": place, "reason": "then put it on the pad"},
        {"action": "stop", "reason": "the cube is on the pad"},
    ]


@pytest.fixture
def server():
    ScriptedModel.answers = _script()
    ScriptedModel.seen = []
    srv = ThreadingHTTPServer(("127.0.0.1", 0), ScriptedModel)
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{srv.server_address[1]}/v1"
    srv.shutdown()
    srv.server_close()


def _events(run: Path) -> list[dict[str, Any]]:
    rows = [json.loads(line) for line in (run / "events.jsonl").read_text().splitlines()]
    for r in rows:
        r.pop("t")
        if r["kind"] == "execution":  # wall-clock timings differ between any two runs
            r["report"].pop("wall_time_s")
            if r["report"]["telemetry"]:
                r["report"]["telemetry"].pop("solve_time_ms_median")
                for check in r["report"]["telemetry"]["termination_checks"]:
                    check.pop("latency_ms")
    return rows


def test_llm_agents_run_record_and_replay_identically(server, tmp_path, monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", SECRET)
    args = [
        "run",
        "put the cube on the pad",
        "--scene",
        "tabletop",
        "--robot",
        "ur10",
        "--task",
        "pick_place_cube",
        "--trials",
        "1",
        "--no-memory",
        "--agents",
        "openai:test-model",
        "--json",
    ]
    with forbid_model_requests():  # loopback only
        r = CliRunner().invoke(
            app,
            [
                *args,
                "--base-url",
                server,
                "--out",
                str(tmp_path / "a"),
                "--record",
                str(tmp_path / "cassette.jsonl"),
            ],
        )
    assert r.exit_code == 0, r.stdout + r.stderr
    summary = json.loads(r.stdout)
    assert summary["S_R"] == 1.0 and summary["skills_executed"] == 2
    assert summary["model_calls"] == 6 and summary["tokens"] == 720
    first = ScriptedModel.seen[0]
    assert first["auth"] == f"Bearer {SECRET}"
    user = first["body"]["messages"][1]["content"]
    assert any(
        p.get("type") == "image_url" and p["image_url"]["url"].startswith("data:image/png;base64,")
        for p in user
    ), "the camera image reaches the model"
    feedback = json.dumps(ScriptedModel.seen[1]["body"]["messages"][-1])
    assert "does not match the JSON schema" in feedback and "dance" in feedback
    for f in [*tmp_path.rglob("*.json*")]:
        assert SECRET not in f.read_text(errors="ignore"), f"key leaked into {f}"
    n = len(ScriptedModel.seen)
    with forbid_model_requests():
        r2 = CliRunner().invoke(
            app,
            [
                *args,
                "--base-url",
                "http://192.0.2.1:9/v1",
                "--out",
                str(tmp_path / "b"),
                "--replay",
                str(tmp_path / "cassette.jsonl"),
            ],
        )
    assert r2.exit_code == 0, r2.stdout + r2.stderr
    assert len(ScriptedModel.seen) == n, "replay sends nothing"
    assert _events(tmp_path / "a") == _events(tmp_path / "b")


def test_a_model_that_never_answers_validly_ends_the_trial_with_a_typed_failure(
    server, tmp_path, monkeypatch
):
    ScriptedModel.answers = [{"action": "dance"}] * 3
    with forbid_model_requests():
        r = CliRunner().invoke(
            app,
            [
                "run",
                "put the cube on the pad",
                "--scene",
                "tabletop",
                "--trials",
                "1",
                "--no-memory",
                "--agents",
                "openai:test-model",
                "--base-url",
                server,
                "--json",
            ],
        )
    assert r.exit_code == 0, r.stdout + r.stderr
    stop = json.loads(r.stdout)["per_trial"][0]["stop"]
    assert "3 invalid answers" in stop


def test_budget_stops_a_run_cleanly(server, tmp_path):
    with forbid_model_requests():
        r = CliRunner().invoke(
            app,
            [
                "run",
                "put the cube on the pad",
                "--scene",
                "tabletop",
                "--trials",
                "1",
                "--no-memory",
                "--agents",
                "openai:test-model",
                "--base-url",
                server,
                "--max-calls",
                "1",
                "--json",
            ],
        )
    assert r.exit_code == 0, r.stdout + r.stderr
    assert "budget" in json.loads(r.stdout)["per_trial"][0]["stop"]
