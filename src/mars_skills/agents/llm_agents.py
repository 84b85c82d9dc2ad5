"""Planner and monitor backed by a language model (any `LLMClient`: OpenAI-compatible servers,
Anthropic, or a replayed cassette).

Prompts are package data (`agents/prompts/*.md`). The planner sees the instruction, the image,
the scene graph text, the controller library (from the skill schema), the retrieved skills and
the history; the monitor sees the skill, before/after images and graphs, the diff and the
execution report. Answers are JSON validated against pydantic models; an invalid answer goes
back to the model with its validation errors, and after 3 invalid answers in all (the first
ask and 2 retries; `MAX_ATTEMPTS`) the agent returns a typed failure (a failed Stop, a failure
Verdict). Model errors (timeouts, budget) end the trial cleanly the same way.

With a trace, every call is written to `prompts/<n>.json` as an `llm.ModelCall`: each
attempt's whole conversation as sent (system text, user texts, images as PNG files named by
sha256, earlier answers and the feedback) and each raw answer, so a run can be audited and its
requests sent again.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict

from mars_skills.agents.protocol import MonitorContext, PlannerContext, Stop, Verdict
from mars_skills.llm import (
    Budget,
    CallError,
    ImagePart,
    JSONAttempt,
    LLMClient,
    LLMError,
    Message,
    ModelCall,
    ResponseFormat,
    SystemMessage,
    UserMessage,
    complete_json,
    make_client,
    parse_spec,
)
from mars_skills.llm.protocol import DEFAULT_MAX_TOKENS
from mars_skills.skill import Skill, skill_schema

A = TypeVar("A", bound=BaseModel)

MAX_ATTEMPTS = 3
"""Asks per decision in all, the first included: after this many invalid answers (so
`MAX_ATTEMPTS - 1` rounds of feedback) the agent returns a typed failure."""
TEMPERATURE = 0.0
# rough list prices (USD per million tokens: input, output) for the cost estimate only
PRICES_PER_MTOK = {
    "gpt-4o": (2.5, 10.0),
    "gpt-4o-mini": (0.15, 0.6),
    "claude-sonnet": (3.0, 15.0),
    "claude-haiku": (0.8, 4.0),
}


def _prompt(name: str) -> str:
    return (resources.files("mars_skills") / "agents" / "prompts" / f"{name}.md").read_text(
        encoding="utf-8"
    )


def controller_library() -> str:
    """The controller library as the agents read it: generated from the skill schema."""
    return (
        "Skill JSON Schema (controllers: 'mpc' = receding-horizon MPC over the TCP pose "
        "tracked by IK; 'osc' = operational-space torque control with axis-wise stiffness "
        "and force gains):\n" + json.dumps(skill_schema(), separators=(",", ":"))
    )


class PlannerAnswer(BaseModel):
    model_config = ConfigDict(extra="forbid")
    action: Literal["skill", "stop"]
    skill: Skill | None = None
    reason: str = ""


class MonitorAnswer(BaseModel):
    model_config = ConfigDict(extra="forbid")
    outcome: Literal["success", "failure"]
    feedback: str
    refined: Skill | None = None
    reset: bool = False
    remember: bool = False
    task_complete: bool = False


class Meter:
    """Calls, tokens and an estimated cost across the agents of a run."""

    def __init__(self, budget: Budget, model: str = "") -> None:
        self.budget, self.model = budget, model

    def totals(self) -> tuple[int, int, float]:
        u = self.budget.usage
        price = next(
            (p for k, p in PRICES_PER_MTOK.items() if self.model.startswith(k)), (0.0, 0.0)
        )
        cost = (u.input_tokens * price[0] + u.output_tokens * price[1]) / 1e6
        return self.budget.calls, u.total_tokens, cost


def make_meter(max_calls: int | None, max_tokens: int | None) -> Meter:
    return Meter(Budget(max_calls=max_calls, max_tokens=max_tokens))


def _client(
    spec: str, base_url: str | None, record: Path | None, replay: Path | None, meter: Meter
) -> LLMClient:
    client = make_client(spec, base_url=base_url, budget=meter.budget, record=record, replay=replay)
    if client is None:  # "offline" never reaches here
        raise LLMError(f"{spec!r} names no model")
    meter.model = meter.model or parse_spec(spec).model
    return client


def _report_for_prompt(ctx: MonitorContext) -> dict[str, Any]:
    """The report without wall-clock timings: prompts must be the same on every replay."""
    d = ctx.report.to_dict()
    d.pop("wall_time_s", None)
    if d.get("telemetry"):
        d["telemetry"].pop("solve_time_ms_median", None)
        for check in d["telemetry"].get("termination_checks", ()):
            check.pop("latency_ms", None)
        d["telemetry"].pop("samples", None)  # the time series is for plots, not for prompts
    return d


def _history_text(ctx: PlannerContext) -> str:
    if not ctx.history:
        return "history: (nothing executed yet)"
    lines = ["history:"]
    for i, h in enumerate(ctx.history):
        lines.append(
            f"{i}. {h.skill.name} on {h.skill.target_object}: executor {h.status}, "
            f"monitor {h.outcome}: {h.feedback}"
        )
        if h.refined is not None:
            lines.append(f"   monitor's refined skill: {h.refined.model_dump_json()}")
    return "\n".join(lines)


class _ModelAgent:
    """What both model-backed agents share: a client, the trace, one validated, traced ask."""

    role = "agent"

    def __init__(self, client: LLMClient, trace: Any = None) -> None:
        self.client, self.trace = client, trace

    @classmethod
    def from_spec(
        cls,
        spec: str,
        *,
        base_url: str | None = None,
        record: Path | None = None,
        replay: Path | None = None,
        meter: Meter,
        trace: Any = None,
    ) -> Any:
        return cls(_client(spec, base_url, record, replay, meter), trace)

    def _ask(
        self, msgs: list[Message], model_cls: type[A]
    ) -> tuple[A | None, list[JSONAttempt], LLMError | None]:
        """(validated answer or None, the attempts, the LLMError that ended the ask or None).

        The whole call goes to the trace, attempts before an LLMError included.
        """
        attempts: list[JSONAttempt] = []
        answer: A | None = None
        error: LLMError | None = None
        try:
            answer, _ = complete_json(
                self.client,
                msgs,
                model_cls,
                MAX_ATTEMPTS,
                temperature=TEMPERATURE,
                max_tokens=DEFAULT_MAX_TOKENS,
                on_attempt=attempts.append,
            )
        except LLMError as e:
            error = e
        if self.trace is not None:
            self.trace.prompt(
                ModelCall(
                    agent=self.role,
                    response_format=ResponseFormat.from_model(model_cls),
                    temperature=TEMPERATURE,
                    max_tokens=DEFAULT_MAX_TOKENS,
                    max_attempts=MAX_ATTEMPTS,
                    attempts=tuple(attempts),
                    error=None if error is None else CallError.of(error),
                )
            )
        return answer, attempts, error


class LLMPlanner(_ModelAgent):
    """The planning agent on a language model."""

    role = "planner"

    def messages(self, ctx: PlannerContext) -> list[Message]:
        retrieved = [
            {"score": round(r.score, 3), "why": r.reason, "skill": r.skill.model_dump(mode="json")}
            for r in ctx.retrieved
        ]
        parts: list[Any] = [
            f"instruction: {ctx.instruction}",
            f"robot: {ctx.robot} ({ctx.gripper} gripper)",
            ctx.graph.to_prompt_text(),
            "retrieved skills: " + (json.dumps(retrieved) if retrieved else "(none)"),
            _history_text(ctx),
            "Answer with the JSON object described in the system message.",
        ]
        if ctx.image_rgb is not None and ctx.image_rgb.size:
            parts.insert(1, ImagePart.from_array(ctx.image_rgb))
        system = _prompt("planner") + "\n\n" + (ctx.controller_library or controller_library())
        return [SystemMessage(text=system), UserMessage.of(*parts)]

    def propose(self, ctx: PlannerContext) -> Skill | Stop:
        answer, attempts, error = self._ask(self.messages(ctx), PlannerAnswer)
        if error is not None:
            return Stop(reason=f"planner model error: {error}", failed=True)
        if answer is None:
            errs = "; ".join(attempts[-1].errors) if attempts else "no answer"
            return Stop(
                reason=f"the planner gave {len(attempts)} invalid answers ({errs})", failed=True
            )
        if answer.action == "stop" or answer.skill is None:
            return Stop(reason=answer.reason or "the planner stopped")
        return answer.skill


class LLMMonitor(_ModelAgent):
    """The monitoring agent on a language model."""

    role = "monitor"

    def messages(self, ctx: MonitorContext) -> list[Message]:
        parts: list[Any] = [
            f"instruction: {ctx.instruction}",
            f"robot: {ctx.robot} ({ctx.gripper} gripper)",
            "skill that ran: " + ctx.skill.model_dump_json(),
            "execution report: " + json.dumps(_report_for_prompt(ctx)),
            "scene graph BEFORE:\n" + ctx.graph_before.to_prompt_text(),
            "scene graph AFTER:\n" + ctx.graph_after.to_prompt_text(),
            "difference: " + ctx.diff.model_dump_json(),
        ]
        if not ctx.reset_allowed:
            parts.append(
                "This run allows no reset (a chain's subtask): answer reset false and refine."
            )
        if not ctx.started_at_home and ctx.report.status != "completed":
            parts.append(
                "This skill started where the previous one ended, not at home; the next"
                " attempt starts from home, so the path there may have been the trouble."
            )
        for label, img in (("image before:", ctx.image_before), ("image after:", ctx.image_after)):
            if img is not None and img.size:
                parts += [label, ImagePart.from_array(img)]
        parts.append("Answer with the JSON object described in the system message.")
        return [SystemMessage(text=_prompt("monitor")), UserMessage.of(*parts)]

    def evaluate(self, ctx: MonitorContext) -> Verdict:
        answer, attempts, error = self._ask(self.messages(ctx), MonitorAnswer)
        if error is not None:
            return Verdict(outcome="failure", feedback=f"monitor model error: {error}", reset=False)
        if answer is None:
            return Verdict(
                outcome="failure", feedback=f"the monitor gave {len(attempts)} invalid answers"
            )
        return Verdict(**answer.model_dump())
