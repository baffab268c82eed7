"""Wire format of the OpenAI chat API: option defaults, schemas, error details, SSE parsing.

Kept apart from :mod:`cosplay_agents.llm.openai_backend` so the client file holds only the
request, retry and concurrency logic; everything here is pure and has no state.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import httpx

from cosplay_agents.core.chat import BackendError

__all__ = [
    "CHOICE_INSTRUCTION",
    "SSEParser",
    "build_body",
    "choice_schema",
    "error_detail",
    "is_structured",
    "parse_json",
    "retry_after",
]

#: Appended to the last user message when choices must be parsed from a free reply.
CHOICE_INSTRUCTION = "\n\nAnswer with exactly one of the following, copied verbatim:\n{options}"


def choice_schema(choices: list[str]) -> dict[str, Any]:
    """The ``response_format`` that restricts the reply to ``{"choice": <one of choices>}``."""
    schema = {
        "type": "object",
        "properties": {"choice": {"type": "string", "enum": choices}},
        "required": ["choice"],
        "additionalProperties": False,
    }
    return {
        "type": "json_schema",
        "json_schema": {"name": "choice", "strict": True, "schema": schema},
    }


def is_structured(body: Mapping[str, Any]) -> bool:
    """Whether a request body carries structured-output fields a server might reject."""
    return "response_format" in body or "guided_choice" in body


def parse_json(response: httpx.Response) -> dict[str, Any]:
    """The response body as a JSON object, or a BackendError quoting what came instead."""
    try:
        data = response.json()
    except ValueError as exc:
        raise BackendError(f"server sent non-JSON: {response.text[:200]!r}") from exc
    if not isinstance(data, dict):
        raise BackendError(f"server sent a non-object completion: {str(data)[:200]!r}")
    return data


def error_detail(response: httpx.Response) -> str:
    """The server's own error message (OpenAI ``{"error": {"message"}}`` shape), or the text."""
    try:
        error = response.json().get("error")
        if isinstance(error, Mapping) and error.get("message"):
            return str(error["message"])
        if isinstance(error, str):
            return error
    except (ValueError, AttributeError):
        pass
    return response.text[:300] or response.reason_phrase


def retry_after(response: httpx.Response) -> float | None:
    """``Retry-After`` in seconds, if the server sent a number (dates are ignored)."""
    value = response.headers.get("Retry-After")
    try:
        return max(0.0, float(value)) if value is not None else None
    except ValueError:
        return None  # an HTTP-date: fall back to our own back-off


class SSEParser:
    """Incremental parser of ``data:`` events: text deltas of sample 0, then the usage."""

    def __init__(self) -> None:
        self.usage: dict[str, Any] = {}
        self.done = False

    def feed(self, line: str) -> list[str]:
        """Consume one line; return the text it carries (possibly none)."""
        if self.done or not line.startswith("data:"):
            return []
        payload = line[5:].strip()
        if payload == "[DONE]":
            self.done = True
            return []
        try:
            chunk = json.loads(payload)
        except ValueError as exc:
            raise BackendError(f"malformed stream event: {payload[:200]!r}") from exc
        self.usage = chunk.get("usage") or self.usage
        texts = []
        for choice in chunk.get("choices") or []:
            if int(choice.get("index", 0)) == 0:
                text = (choice.get("delta") or {}).get("content")
                if text:
                    texts.append(str(text))
        return texts

    def finish(self) -> dict[str, Any]:
        """The usage; raises if the stream was cut off before ``[DONE]``."""
        if not self.done:
            raise BackendError("the stream ended without [DONE]; the reply may be incomplete")
        return self.usage


def build_body(
    model: str,
    messages: list[dict[str, Any]],
    opts: Mapping[str, Any],
    mode: str | None,
    extra_body: Mapping[str, Any],
) -> dict[str, Any]:
    """The ``/chat/completions`` body for resolved options and a constraint ``mode``.

    ``mode`` is ``"json_schema"`` or ``"guided_choice"`` (structured fields added), ``"parsed"``
    (the choices are listed in an instruction appended to the last user message, or in a new
    user message when the last one is not the user's) or None (no choices).
    """
    body: dict[str, Any] = {
        "model": opts["adapter"] or model,
        "messages": messages,
        "n": opts["n"],
        "temperature": opts["temperature"],
        "top_p": opts["top_p"],
        "max_tokens": opts["max_tokens"],
        **extra_body,
    }
    if opts["seed"] is not None:
        body["seed"] = int(opts["seed"])
    if opts["stop"]:
        body["stop"] = list(opts["stop"])
    choices = list(opts["choices"] or [])
    if mode == "json_schema":
        body["response_format"] = choice_schema(choices)
    elif mode == "guided_choice":
        body["guided_choice"] = choices
        body["structured_outputs"] = {"choice": choices}
    elif mode == "parsed":
        note = CHOICE_INSTRUCTION.format(options="\n".join(choices))
        if messages[-1].get("role") == "user":
            messages[-1]["content"] = str(messages[-1]["content"]) + note
        else:
            messages.append({"role": "user", "content": note.strip()})
    return body
