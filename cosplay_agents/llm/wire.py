"""What goes over the wire to an OpenAI-compatible server, and how its replies are judged.

Kept apart from :mod:`cosplay_agents.llm.openai_backend` so the client holds only the call
logic; everything here is pure: the request parameters for a constraint mode, the check that a
constrained reply really conforms (servers that ignore ``response_format`` answer 200 with
free text), and reading what an error response says (OpenAI's ``{"error": {"message"}}``,
vLLM's top-level ``message``, FastAPI's ``{"detail"}``), so that "model not found" and "this
server does not take structured output" are recognised from the body, not the status alone.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = [
    "CHOICE_INSTRUCTION",
    "STRUCTURED_MODES",
    "choice_schema",
    "conformity",
    "error_detail",
    "mentions_n",
    "mentions_structured",
    "model_matches",
    "names_missing_model",
    "request_params",
    "wire_body",
]

#: Constraint modes a backend can be configured with (``"none"``: always parse).
STRUCTURED_MODES = ("json_schema", "guided_choice", "none")
#: Appended to the last user message when choices must be parsed from a free reply.
CHOICE_INSTRUCTION = "\n\nAnswer with exactly one of the following, copied verbatim:\n{options}"

_MISSING_MODEL = re.compile(
    r"\bmodel\b[^.;\n]{0,80}?\b(does not exist|not found|not exist|unknown|not served|not loaded)"
    r"|\bpinned to\b|\b(unknown|no such|invalid) model\b",
    re.IGNORECASE,
)
_STRUCTURED_FIELDS = re.compile(
    r"response_format|guided_choice|guided_decoding|structured_outputs|json_schema|"
    r"structured output|grammar",
    re.IGNORECASE,
)
_N_FIELD = re.compile(r"(?<![\w-])['\"`]?n['\"`]?(?![\w-])")


def choice_schema(choices: Sequence[str]) -> dict[str, Any]:
    """The ``response_format`` that restricts the reply to ``{"choice": <one of choices>}``."""
    schema = {
        "type": "object",
        "properties": {"choice": {"type": "string", "enum": list(choices)}},
        "required": ["choice"],
        "additionalProperties": False,
    }
    return {
        "type": "json_schema",
        "json_schema": {"name": "choice", "strict": True, "schema": schema},
    }


def request_params(
    model: str,
    messages: list[dict[str, Any]],
    opts: Mapping[str, Any],
    mode: str | None,
    n: int,
    seed: int | None,
    extra_body: Mapping[str, Any],
) -> dict[str, Any]:
    """Keyword arguments of ``client.chat.completions.create`` for one request.

    ``mode`` is ``"json_schema"`` (``response_format``), ``"guided_choice"`` (vLLM's fields,
    old and new spellings, in ``extra_body``), ``"parsed"`` (the choices listed in an
    instruction appended to the last user message, or in a new user message when the last is
    not the user's; ``messages`` is a copy the caller owns) or None (no choices). ``n`` is sent
    only when above 1, so a server that ignores it is never asked for it needlessly.
    """
    body: dict[str, Any] = {
        "model": model,
        "messages": messages,
        "temperature": opts["temperature"],
        "top_p": opts["top_p"],
        "max_tokens": opts["max_tokens"],
    }
    if n > 1:
        body["n"] = n
    if seed is not None:
        body["seed"] = int(seed)
    if opts["stop"]:
        body["stop"] = list(opts["stop"])
    extra = dict(extra_body)
    choices = list(opts["choices"] or [])
    if mode == "json_schema":
        body["response_format"] = choice_schema(choices)
    elif mode == "guided_choice":
        extra["guided_choice"] = choices
        extra["structured_outputs"] = {"choice": choices}
    elif mode == "parsed":
        note = CHOICE_INSTRUCTION.format(options="\n".join(choices))
        if messages[-1].get("role") == "user":
            messages[-1] = {**messages[-1], "content": str(messages[-1]["content"]) + note}
        else:
            messages.append({"role": "user", "content": note.strip()})
    if extra:
        body["extra_body"] = extra
    return body


def wire_body(params: Mapping[str, Any]) -> dict[str, Any]:
    """The JSON body a request of :func:`request_params` sends: ``extra_body`` merged in.

    What the SDK's ``create`` would put on the wire, for callers that post the body directly.
    """
    body = {k: v for k, v in params.items() if k != "extra_body"}
    body.update(params.get("extra_body") or {})
    return body


def conformity(text: str, mode: str, choices: Sequence[str], finish_reason: str) -> str | None:
    """Whether a reply to a ``mode``-constrained request obeys the constraint.

    Returns:
    - the choice, when the reply is exactly what the constraint allows
      (``{"choice": c}`` for ``json_schema``, ``c`` itself for ``guided_choice``);
    - ``""`` when the reply was cut by ``max_tokens`` while still inside the allowed form
      (a JSON object begun, or a prefix of a choice): no evidence either way;
    - None when the reply breaks the form: the server did not enforce it.
    """
    stripped = text.strip()
    if mode == "json_schema":
        try:
            value = json.loads(stripped)
        except ValueError:
            value = None
        if isinstance(value, Mapping) and value.get("choice") in choices and len(value) == 1:
            return str(value["choice"])
        if finish_reason == "length" and stripped.startswith("{") and value is None:
            return ""
        return None
    if stripped in choices:
        return stripped
    if finish_reason == "length" and stripped and any(c.startswith(stripped) for c in choices):
        return ""
    return None


def error_detail(body: Any, text: str = "", fallback: str = "") -> str:
    """The server's own message in an error body, whatever shape the server gives it."""
    if isinstance(body, Mapping):
        for key in ("message", "detail", "error", "msg"):
            value = body.get(key)
            if isinstance(value, str) and value:
                return value
            if isinstance(value, Mapping) and value.get("message"):
                return str(value["message"])
            if isinstance(value, list) and value:
                return json.dumps(value)[:300]
    if isinstance(body, str) and body:
        return body[:300]
    return text[:300] or fallback


def names_missing_model(detail: str) -> bool:
    """Whether an error message says the requested model (or adapter) is not served."""
    return bool(_MISSING_MODEL.search(detail))


def mentions_structured(detail: str) -> bool:
    """Whether an error message is about the structured-output fields we sent."""
    return bool(_STRUCTURED_FIELDS.search(detail))


def mentions_n(detail: str) -> bool:
    """Whether an error message is about the ``n`` field."""
    return bool(_N_FIELD.search(detail))


def model_matches(served: str, requested: str) -> bool:
    """Whether a reply's ``model`` is the one requested.

    Equal names match, and so does a versioned form of the requested name (``gpt-4o`` ->
    ``gpt-4o-2024-08-06``, Ollama's ``llama3`` -> ``llama3:latest``, ``repo`` ->
    ``repo@main``), since servers report those for the same model.
    """
    if not served or served == requested:
        return True
    return served.startswith(requested) and served[len(requested)] in "-:@"
