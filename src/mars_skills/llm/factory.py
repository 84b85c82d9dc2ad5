"""Build an `LLMClient` from a command-line spec: `openai:MODEL`, `anthropic:MODEL`, `offline`."""

from __future__ import annotations

from pathlib import Path

from mars_skills.errors import MarsError, UnknownNameError
from mars_skills.llm import anthropic, openai_compat
from mars_skills.llm.protocol import Budget, LLMClient
from mars_skills.llm.replay import RecordingClient, ReplayClient

PROVIDERS = ("openai", "anthropic", "offline")


def make_client(
    spec: str,
    *,
    base_url: str | None = None,
    budget: Budget | None = None,
    record: str | Path | None = None,
    replay: str | Path | None = None,
    timeout_s: float = 60.0,
    max_retries: int = 3,
) -> LLMClient | None:
    """The client a spec names; None for `offline` (the offline agents use no model).

    `base_url` overrides the provider's (any OpenAI-compatible server for `openai:`). With
    `replay`, answers come from that cassette and no key or network is needed; with `record`,
    every exchange is saved there. Raises UnknownNameError for an unknown provider and a
    one-line MarsError for a spec without a model, both `record` and `replay`, or a missing key.
    """
    provider, colon, model = spec.strip().partition(":")
    provider = provider.lower()
    if provider not in PROVIDERS:
        raise UnknownNameError(
            "model provider",
            provider,
            PROVIDERS,
            hint="write openai:MODEL, anthropic:MODEL or offline",
        )
    if provider == "offline":
        if colon:
            raise MarsError(f"model spec {spec!r}: offline takes no model; write offline")
        return None
    model = model.strip()
    if not model:
        example = "gpt-4o" if provider == "openai" else "claude-sonnet-4-5"
        raise MarsError(
            f"model spec {spec!r} names no model; write {provider}:MODEL, e.g. {provider}:{example}"
        )
    if record is not None and replay is not None:
        raise MarsError("give --record FILE or --replay FILE, not both")
    if replay is not None:
        return ReplayClient(replay, budget=budget)
    client: LLMClient
    if provider == "openai":
        client = openai_compat.OpenAICompatClient(
            model,
            base_url or openai_compat.DEFAULT_BASE_URL,
            budget=budget,
            timeout_s=timeout_s,
            max_retries=max_retries,
        )
    else:
        client = anthropic.AnthropicClient(
            model,
            base_url or anthropic.DEFAULT_BASE_URL,
            budget=budget,
            timeout_s=timeout_s,
            max_retries=max_retries,
        )
    return client if record is None else RecordingClient(client, record)
