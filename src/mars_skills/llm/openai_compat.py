"""The OpenAI chat-completions API shape, for OpenAI and any compatible server.

Compatible servers include Azure OpenAI (behind a gateway that takes a bearer key), Ollama
(`http://localhost:11434/v1`), vLLM (`http://localhost:8000/v1`) and LM Studio
(`http://localhost:1234/v1`); local ones need no key.

JSON answers, by `json_mode`:
- "json_schema" (default): `response_format: {"type": "json_schema", "json_schema": {"name",
  "schema", "strict": false}}`; the server constrains or guides the answer to the schema.
- "json_object": for servers without json_schema; `response_format: {"type": "json_object"}` plus
  a system message carrying the schema (OpenAI requires the word JSON in the prompt for it).
- "prompt": no `response_format` at all, only the system message; for servers that reject it.
In every mode the text is parsed as JSON (fences tolerated); callers validate it
(`structured.complete_json`), since `strict` is off and servers differ in how well they obey.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal
from urllib.parse import urlsplit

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
from mars_skills.llm.protocol import DEFAULT_MAX_TOKENS, Budget, LLMBadResponse
from mars_skills.llm.structured import parsed_answer, schema_instruction

DEFAULT_BASE_URL = "https://api.openai.com/v1"
ENV_KEY = "OPENAI_API_KEY"
JSONMode = Literal["json_schema", "json_object", "prompt"]


def chat_messages(
    messages: Sequence[Message], response_format: ResponseFormat | None, json_mode: JSONMode
) -> list[dict[str, Any]]:
    """Messages in chat-completions form; images become `image_url` data-URL parts."""
    out: list[dict[str, Any]] = []
    if response_format is not None and json_mode != "json_schema":
        out.append({"role": "system", "content": schema_instruction(response_format)})
    for message in messages:
        if isinstance(message, SystemMessage):
            out.append({"role": "system", "content": message.text})
        elif isinstance(message, AssistantMessage):
            out.append({"role": "assistant", "content": message.text})
        elif len(message.parts) == 1 and isinstance(message.parts[0], TextPart):
            out.append({"role": "user", "content": message.parts[0].text})
        else:
            out.append({"role": "user", "content": [_part(p) for p in message.parts]})
    return out


def _part(part: TextPart | ImagePart) -> dict[str, Any]:
    if isinstance(part, TextPart):
        return {"type": "text", "text": part.text}
    return {"type": "image_url", "image_url": {"url": part.data_url}}


def chat_payload(
    model: str,
    messages: Sequence[Message],
    response_format: ResponseFormat | None = None,
    *,
    temperature: float = 0.0,
    max_tokens: int = DEFAULT_MAX_TOKENS,
    json_mode: JSONMode = "json_schema",
) -> dict[str, Any]:
    """The request body of `POST {base_url}/chat/completions`."""
    payload: dict[str, Any] = {
        "model": model,
        "messages": chat_messages(messages, response_format, json_mode),
        "temperature": temperature,
        "max_tokens": max_tokens,
    }
    if response_format is not None and json_mode == "json_schema":
        payload["response_format"] = {
            "type": "json_schema",
            "json_schema": {
                "name": response_format.name,
                "schema": response_format.json_schema,
                "strict": False,
            },
        }
    elif response_format is not None and json_mode == "json_object":
        payload["response_format"] = {"type": "json_object"}
    return payload


def parse_chat_body(
    body: Any,
    *,
    model: str,
    response_format: ResponseFormat | None = None,
    latency_s: float = 0.0,
    provider: str = "openai",
) -> Completion:
    """The `Completion` in a chat-completions answer (`model` if the body names none).

    Raises LLMBadResponse naming the first missing or mistyped field.
    """

    def bad(what: str) -> LLMBadResponse:
        return LLMBadResponse(f"{provider}: malformed chat-completions answer: {what}")

    if not isinstance(body, dict):
        raise bad(f"the body is a JSON {type(body).__name__}, not an object")
    choices = body.get("choices")
    if not isinstance(choices, list) or not choices or not isinstance(choices[0], dict):
        raise bad("no choices[0]")
    message = choices[0].get("message")
    if not isinstance(message, dict):
        raise bad("no choices[0].message")
    content = message.get("content")
    if content is None:
        text = str(message.get("refusal") or "")
    elif isinstance(content, str):
        text = content
    elif isinstance(content, list):
        text = "".join(str(p.get("text", "")) for p in content if isinstance(p, dict))
    else:
        raise bad(f"choices[0].message.content is a {type(content).__name__}")
    usage = body.get("usage") or {}
    if not isinstance(usage, dict):
        raise bad("usage is not an object")
    try:
        tokens = Usage(
            input_tokens=int(usage.get("prompt_tokens") or 0),
            output_tokens=int(usage.get("completion_tokens") or 0),
        )
    except (TypeError, ValueError):
        raise bad("usage.prompt_tokens/completion_tokens are not counts") from None
    return Completion(
        text=text,
        parsed_json=parsed_answer(text, response_format),
        usage=tokens,
        model=_optional_str(body.get("model")) or model,
        provider=provider,
        latency_s=latency_s,
        raw_id=_optional_str(body.get("id")),
        finish_reason=_optional_str(choices[0].get("finish_reason")),
    )


def _optional_str(value: Any) -> str | None:
    return None if value is None else str(value)


def _key_required(base_url: str) -> bool:
    host = (urlsplit(base_url).hostname or "").lower()
    return host == "openai.com" or host.endswith((".openai.com", ".openai.azure.com"))


class OpenAICompatClient:
    """An `LLMClient` for `POST {base_url}/chat/completions`.

    The API key is `api_key`, else `$OPENAI_API_KEY`; it is required for OpenAI's own hosts
    and optional elsewhere (local servers need none). `budget`, if given, is checked before
    each request and charged after it. Raises LLMKeyMissing here when a required key is absent.
    """

    provider = "openai"

    def __init__(
        self,
        model: str,
        base_url: str = DEFAULT_BASE_URL,
        api_key: str | None = None,
        *,
        timeout_s: float = 60.0,
        max_retries: int = 3,
        budget: Budget | None = None,
        json_mode: JSONMode = "json_schema",
        backoff: Backoff | None = None,
    ) -> None:
        if not model:
            raise ValueError("model must be a non-empty model name, e.g. gpt-4o")
        self.model, self.json_mode, self.budget = model, json_mode, budget
        self.base_url = check_base_url(base_url, self.provider, "http://localhost:11434/v1")
        self._key, self._transport = keyed_transport(
            self.provider,
            self.base_url,
            api_key,
            ENV_KEY,
            required=_key_required(self.base_url),
            timeout_s=timeout_s,
            max_retries=max_retries,
            backoff=backoff,
        )

    def __repr__(self) -> str:
        return f"OpenAICompatClient(model={self.model!r}, base_url={self.base_url!r})"

    def complete(
        self,
        messages: Sequence[Message],
        response_format: ResponseFormat | None = None,
        *,
        temperature: float = 0.0,
        max_tokens: int = DEFAULT_MAX_TOKENS,
    ) -> Completion:
        """Send the conversation; see the module docstring for how JSON is asked for."""
        payload = chat_payload(
            self.model,
            messages,
            response_format,
            temperature=temperature,
            max_tokens=max_tokens,
            json_mode=self.json_mode,
        )
        headers: dict[str, str] = {}
        if self._key is not None:
            headers["Authorization"] = f"Bearer {self._key.get_secret_value()}"
        return post_metered(
            self._transport,
            f"{self.base_url}/chat/completions",
            payload,
            headers,
            self.budget,
            lambda body, latency_s: parse_chat_body(
                body,
                model=self.model,
                response_format=response_format,
                latency_s=latency_s,
                provider=self.provider,
            ),
        )
