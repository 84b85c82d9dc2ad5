"""Anthropic's messages API shape (`POST {base_url}/v1/messages`).

System messages go to the top-level `system` field; user turns carry `text` and base64 `image`
blocks; consecutive turns of one role are merged, as the API expects alternating turns.
`max_tokens` is always sent (the API requires it).

JSON answers: this client asks by instruction, not by an API feature. With a response format,
the schema and "answer with exactly one JSON object" are appended to the system prompt, and the
answer text is parsed as JSON (fences and surrounding prose tolerated). Nothing forces the
model to obey, so callers validate (`structured.complete_json` feeds errors back).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mars_skills.llm.http import (
    Backoff,
    check_base_url,
    keyed_transport,
    post_metered,
)
from mars_skills.llm.messages import (
    AssistantMessage,
    Completion,
    ImagePart,
    Message,
    ResponseFormat,
    SystemMessage,
    TextPart,
    Usage,
)
from mars_skills.llm.protocol import DEFAULT_MAX_TOKENS, Budget, LLMBadResponse, is_loopback_url
from mars_skills.llm.structured import parsed_answer, schema_instruction

DEFAULT_BASE_URL = "https://api.anthropic.com"
ENV_KEY = "ANTHROPIC_API_KEY"
API_VERSION = "2023-06-01"


def _block(part: TextPart | ImagePart) -> dict[str, Any]:
    if isinstance(part, TextPart):
        return {"type": "text", "text": part.text}
    return {
        "type": "image",
        "source": {"type": "base64", "media_type": part.media_type, "data": part.base64},
    }


def messages_payload(
    model: str,
    messages: Sequence[Message],
    response_format: ResponseFormat | None = None,
    *,
    temperature: float = 0.0,
    max_tokens: int = DEFAULT_MAX_TOKENS,
) -> dict[str, Any]:
    """The request body of `POST {base_url}/v1/messages`."""
    system = [m.text for m in messages if isinstance(m, SystemMessage)]
    if response_format is not None:
        system.append(schema_instruction(response_format))
    turns: list[dict[str, Any]] = []
    for message in messages:
        if isinstance(message, SystemMessage):
            continue
        if isinstance(message, AssistantMessage):
            role, blocks = "assistant", [{"type": "text", "text": message.text}]
        else:
            role, blocks = "user", [_block(p) for p in message.parts]
        if turns and turns[-1]["role"] == role:
            turns[-1]["content"].extend(blocks)
        else:
            turns.append({"role": role, "content": blocks})
    payload: dict[str, Any] = {
        "model": model,
        "max_tokens": max_tokens,
        "temperature": temperature,
        "messages": turns,
    }
    if system:
        payload["system"] = "\n\n".join(system)
    return payload


def parse_messages_body(
    body: Any,
    *,
    model: str,
    response_format: ResponseFormat | None = None,
    latency_s: float = 0.0,
    provider: str = "anthropic",
) -> Completion:
    """The `Completion` in a messages-API answer; its text blocks joined.

    Input tokens include cache writes and reads. Raises LLMBadResponse naming the first
    missing or mistyped field.
    """

    def bad(what: str) -> LLMBadResponse:
        return LLMBadResponse(f"{provider}: malformed messages answer: {what}")

    if not isinstance(body, dict):
        raise bad(f"the body is a JSON {type(body).__name__}, not an object")
    content = body.get("content")
    if not isinstance(content, list):
        raise bad("no content list")
    texts = []
    for block in content:
        if not isinstance(block, dict):
            raise bad("a content block is not an object")
        if block.get("type") == "text":
            if not isinstance(block.get("text"), str):
                raise bad("a text block has no text")
            texts.append(block["text"])
    usage = body.get("usage") or {}
    if not isinstance(usage, dict):
        raise bad("usage is not an object")
    try:
        input_tokens = sum(
            int(usage.get(k) or 0)
            for k in ("input_tokens", "cache_creation_input_tokens", "cache_read_input_tokens")
        )
        tokens = Usage(
            input_tokens=input_tokens, output_tokens=int(usage.get("output_tokens") or 0)
        )
    except (TypeError, ValueError):
        raise bad("usage.input_tokens/output_tokens are not counts") from None
    text = "".join(texts)
    raw_id, stop, named = body.get("id"), body.get("stop_reason"), body.get("model")
    return Completion(
        text=text,
        parsed_json=parsed_answer(text, response_format),
        usage=tokens,
        model=str(named) if named else model,
        provider=provider,
        latency_s=latency_s,
        raw_id=None if raw_id is None else str(raw_id),
        finish_reason=None if stop is None else str(stop),
    )


class AnthropicClient:
    """An `LLMClient` for Anthropic's messages API.

    The API key is `api_key`, else `$ANTHROPIC_API_KEY`; required unless `base_url` is loopback
    (a test or proxy server). Raises LLMKeyMissing here when it is absent. `budget`, if given,
    is checked before each request and charged after it.
    """

    provider = "anthropic"

    def __init__(
        self,
        model: str,
        base_url: str = DEFAULT_BASE_URL,
        api_key: str | None = None,
        *,
        timeout_s: float = 60.0,
        max_retries: int = 3,
        budget: Budget | None = None,
        backoff: Backoff | None = None,
    ) -> None:
        if not model:
            raise ValueError("model must be a non-empty model name, e.g. claude-sonnet-4-5")
        self.model, self.budget = model, budget
        url = check_base_url(base_url, self.provider, "https://api.anthropic.com")
        self.base_url = url.removesuffix("/v1")  # the path below adds it
        self._key, self._transport = keyed_transport(
            self.provider,
            self.base_url,
            api_key,
            ENV_KEY,
            required=not is_loopback_url(self.base_url),
            timeout_s=timeout_s,
            max_retries=max_retries,
            backoff=backoff,
        )

    def __repr__(self) -> str:
        return f"AnthropicClient(model={self.model!r}, base_url={self.base_url!r})"

    def complete(
        self,
        messages: Sequence[Message],
        response_format: ResponseFormat | None = None,
        *,
        temperature: float = 0.0,
        max_tokens: int = DEFAULT_MAX_TOKENS,
    ) -> Completion:
        """Send the conversation; with a response format, JSON is asked for in the system prompt."""
        payload = messages_payload(
            self.model, messages, response_format, temperature=temperature, max_tokens=max_tokens
        )
        headers = {"anthropic-version": API_VERSION}
        if self._key is not None:
            headers["x-api-key"] = self._key.get_secret_value()
        return post_metered(
            self._transport,
            f"{self.base_url}/v1/messages",
            payload,
            headers,
            self.budget,
            lambda body, latency_s: parse_messages_body(
                body,
                model=self.model,
                response_format=response_format,
                latency_s=latency_s,
                provider=self.provider,
            ),
        )
