"""Typed chat messages, answers and response formats, shared by every LLM client.

Messages are small frozen pydantic models with a `kind` discriminator, so a conversation
round-trips through JSON (`dump_messages` / `load_messages`) and lands in traces and cassettes
unchanged. Images travel as PNG bytes; in JSON they are base64 strings.
"""

from __future__ import annotations

import base64
import hashlib
import io
import re
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    field_serializer,
    field_validator,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_SCHEMA_NAME = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TextPart(_Frozen):
    """A piece of text in a user message."""

    kind: Literal["text"] = "text"
    text: str


class ImagePart(_Frozen):
    """A PNG image in a user message; `png` is the encoded file (base64 in JSON)."""

    kind: Literal["image"] = "image"
    png: bytes
    media_type: Literal["image/png"] = "image/png"

    @field_validator("png", mode="before")
    @classmethod
    def _decode_base64(cls, value: Any) -> Any:
        if isinstance(value, str):
            try:
                return base64.b64decode(value, validate=True)
            except ValueError as exc:
                raise ValueError(f"not base64-encoded PNG data ({exc})") from None
        return value

    @field_validator("png")
    @classmethod
    def _is_png(cls, value: bytes) -> bytes:
        if not value.startswith(PNG_SIGNATURE):
            raise ValueError("not a PNG file; build it with ImagePart.from_array or from_file")
        return value

    @field_serializer("png", when_used="json")
    def _encode_base64(self, value: bytes) -> str:
        return base64.b64encode(value).decode("ascii")

    def __repr_args__(self) -> Iterator[tuple[str, Any]]:
        yield "sha256", self.sha256[:12]
        yield "size", len(self.png)

    @classmethod
    def from_array(cls, rgb: np.ndarray) -> ImagePart:
        """Encode an (H, W, 3) uint8 RGB array as PNG."""
        array = np.asarray(rgb)
        if array.ndim != 3 or array.shape[2] != 3 or array.dtype != np.uint8:
            raise ValueError(
                f"image must be an (H, W, 3) uint8 RGB array, got shape {array.shape} "
                f"dtype {array.dtype}"
            )
        from PIL import Image

        buffer = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(array), mode="RGB").save(buffer, format="PNG")
        return cls(png=buffer.getvalue())

    @classmethod
    def from_file(cls, path: str | Path) -> ImagePart:
        """Read an image file; a PNG is kept byte for byte, other formats are re-encoded."""
        data = Path(path).read_bytes()
        if data.startswith(PNG_SIGNATURE):
            return cls(png=data)
        from PIL import Image

        with Image.open(io.BytesIO(data)) as image:
            return cls.from_array(np.asarray(image.convert("RGB")))

    @property
    def base64(self) -> str:
        """The PNG bytes as a base64 string (no data-URL prefix)."""
        return base64.b64encode(self.png).decode("ascii")

    @property
    def data_url(self) -> str:
        """`data:image/png;base64,...`, the form OpenAI-compatible servers accept."""
        return f"data:{self.media_type};base64,{self.base64}"

    @property
    def sha256(self) -> str:
        """Hex digest of the PNG bytes: how traces and cassettes name the image."""
        return hashlib.sha256(self.png).hexdigest()


Part = Annotated[TextPart | ImagePart, Field(discriminator="kind")]


class SystemMessage(_Frozen):
    """Instructions that frame the whole conversation."""

    kind: Literal["system"] = "system"
    text: str


class UserMessage(_Frozen):
    """What the caller says: text and images, in order."""

    kind: Literal["user"] = "user"
    parts: tuple[Part, ...] = Field(min_length=1)

    @classmethod
    def of(cls, *parts: str | TextPart | ImagePart) -> UserMessage:
        """`UserMessage.of("look:", ImagePart.from_array(rgb))`; strings become text parts."""
        return cls(parts=tuple(TextPart(text=p) if isinstance(p, str) else p for p in parts))

    @property
    def text(self) -> str:
        """The text parts joined by newlines (images left out)."""
        return "\n".join(p.text for p in self.parts if isinstance(p, TextPart))


class AssistantMessage(_Frozen):
    """An earlier answer of the model, sent back as context."""

    kind: Literal["assistant"] = "assistant"
    text: str


Message = Annotated[SystemMessage | UserMessage | AssistantMessage, Field(discriminator="kind")]
_MESSAGES: TypeAdapter[list[Message]] = TypeAdapter(list[Message])


def dump_messages(messages: Sequence[Message]) -> list[dict[str, Any]]:
    """Messages as JSON-ready dicts (images base64)."""
    return _MESSAGES.dump_python(list(messages), mode="json")


def load_messages(data: Any) -> list[Message]:
    """The inverse of `dump_messages`; raises pydantic.ValidationError on a bad document."""
    return _MESSAGES.validate_python(data)


class Usage(_Frozen):
    """Tokens one request consumed, as the provider reports them."""

    input_tokens: int = Field(0, ge=0)
    output_tokens: int = Field(0, ge=0)

    @property
    def total_tokens(self) -> int:
        return self.input_tokens + self.output_tokens

    def __add__(self, other: Usage) -> Usage:
        return Usage(
            input_tokens=self.input_tokens + other.input_tokens,
            output_tokens=self.output_tokens + other.output_tokens,
        )


class Completion(_Frozen):
    """One answer of a model.

    `parsed_json` is the answer decoded as JSON when a response format was asked for and the
    text is JSON (code fences tolerated), else None. `latency_s` is the wall time of the whole
    request, retries included. `raw_id` is the provider's id for the answer, if any.
    """

    text: str
    parsed_json: Any | None = None
    usage: Usage = Usage()
    model: str
    provider: str
    latency_s: float = Field(0.0, ge=0.0)
    raw_id: str | None = None
    finish_reason: str | None = None


class ResponseFormat(_Frozen):
    """A JSON Schema the answer must match, with a name (letters, digits, `_`, `-`; ≤ 64)."""

    name: str
    json_schema: dict[str, Any]

    @field_validator("name")
    @classmethod
    def _valid_name(cls, value: str) -> str:
        if not _SCHEMA_NAME.match(value):
            raise ValueError(f"schema name {value!r} must match {_SCHEMA_NAME.pattern}")
        return value

    @classmethod
    def from_model(cls, model_cls: type[BaseModel], name: str | None = None) -> ResponseFormat:
        """The JSON Schema of a pydantic model, named after the class unless `name` is given."""
        raw = name or model_cls.__name__
        safe = re.sub(r"[^A-Za-z0-9_-]", "_", raw)[:64] or "answer"
        return cls(name=safe, json_schema=model_cls.model_json_schema())
