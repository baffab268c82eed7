"""How the fake server behaves: one profile per kind of real server the client must survive.

A fake that honours everything (``n``, forced JSON, ``[DONE]``, tidy 404s, any field) cannot
catch a client that trusts those things. Each :class:`ServerProfile` copies what one real
server does with the parts of the API that differ between servers:

=================  =========================================================================
``ideal``          everything honoured, words as tokens: for tests of the *agent*, whose
                   replies must be exactly the script's
``vllm``           honours ``response_format`` json_schema, ``guided_choice`` and ``n``;
                   ignores unknown fields; errors as top-level ``{"message", "type",
                   "code"}``; 404 for an unknown model; cuts replies at ``max_tokens``
``transformers``   like ``transformers serve`` 5.x: ignores ``n`` and ``response_format``
                   (200 with free text), rejects unknown fields (``guided_choice``...) with
                   422, errors as ``{"detail"}``, pinned to one model (400 for another),
                   lists only that model, streams end without ``[DONE]``, replies cut at
                   ``max_tokens`` say ``finish_reason: length``
``ollama``         honours json_schema but ignores ``guided_choice`` silently and ignores
                   ``n``; 404 ``model "x" not found``
=================  =========================================================================

Realistic profiles count tokens as a tokenizer would more than as words do: every word and
every punctuation mark is one, and each message costs a few template tokens.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["PROFILES", "ServerProfile", "profile_named"]

#: Top-level fields of an OpenAI chat request (plus transformers serve's own extras).
OPENAI_FIELDS = frozenset(
    {
        "messages", "model", "audio", "frequency_penalty", "function_call", "functions",
        "logit_bias", "logprobs", "max_completion_tokens", "max_tokens", "metadata",
        "modalities", "n", "parallel_tool_calls", "prediction", "presence_penalty",
        "reasoning_effort", "response_format", "seed", "service_tier", "stop", "store",
        "stream", "stream_options", "temperature", "tool_choice", "tools", "top_logprobs",
        "top_p", "user", "web_search_options", "generation_config", "chat_template_kwargs",
    }
)  # fmt: skip
_PIECE = re.compile(r"\w+|[^\w\s]")


@dataclass(frozen=True)
class ServerProfile:
    """What one kind of server does with the parts of the API that differ between servers.

    Attributes:
        name: the profile's name.
        honours: constraint kinds enforced (``"json_schema"``, ``"guided_choice"``).
        n: whether ``n > 1`` gives ``n`` samples (else one).
        done: whether a stream ends with ``data: [DONE]``.
        strict_fields: reject a request with a field outside :data:`OPENAI_FIELDS` (422).
        errors: error body shape: ``"openai"`` (``{"error": {...}}``), ``"vllm"`` (top-level
            ``message``) or ``"detail"`` (FastAPI's).
        missing_model: status and message for a model it does not serve (``{model}`` and
            ``{served}`` are filled in).
        pinned: serves (and lists) only its first model.
        pieces: count tokens as words and punctuation marks (else whitespace words).
        template_tokens: prompt tokens added per message (a chat template's).
        truncate: cut replies at ``max_tokens`` and say ``finish_reason: length``.
    """

    name: str
    honours: frozenset[str]
    n: bool
    done: bool
    strict_fields: bool
    errors: str
    missing_model: tuple[int, str]
    pinned: bool = False
    pieces: bool = True
    template_tokens: int = 4
    truncate: bool = True

    def count(self, text: str) -> int:
        """Tokens in ``text`` by this profile's rule."""
        return len(_PIECE.findall(text)) if self.pieces else len(text.split())

    def prompt_tokens(self, messages: list[Any]) -> int:
        """Tokens of a request's messages, template included."""
        contents = [str(m.get("content", "")) if isinstance(m, Mapping) else "" for m in messages]
        return sum(self.count(c) + self.template_tokens for c in contents)

    def cut(self, text: str, max_tokens: int | None) -> tuple[str, str]:
        """``(text, finish_reason)``: the reply cut at ``max_tokens`` when the profile does."""
        if not self.truncate or not max_tokens or self.count(text) <= max_tokens:
            return text, "stop"
        if self.pieces:
            end = list(_PIECE.finditer(text))[max_tokens - 1].end()
            return text[:end], "length"
        return " ".join(text.split()[:max_tokens]), "length"

    def error(self, message: str, status: int) -> dict[str, Any]:
        """An error body in this profile's shape."""
        if self.errors == "detail":
            return {"detail": message}
        kind = {400: "BadRequestError", 404: "NotFoundError", 422: "BadRequestError"}.get(
            status, "fake_server_error"
        )
        if self.errors == "vllm":
            return {"object": "error", "message": message, "type": kind, "param": None,
                    "code": status}  # fmt: skip
        return {"error": {"message": message, "type": kind, "code": status}}

    def unexpected(self, body: Mapping[str, Any]) -> list[str]:
        """Fields of ``body`` this profile refuses (empty unless ``strict_fields``)."""
        if not self.strict_fields:
            return []
        return sorted(k for k in body if k not in OPENAI_FIELDS)


PROFILES: dict[str, ServerProfile] = {
    "ideal": ServerProfile(
        "ideal", frozenset({"json_schema", "guided_choice"}), n=True, done=True,
        strict_fields=False, errors="openai",
        missing_model=(404, "The model `{model}` does not exist."),
        pieces=False, template_tokens=0, truncate=False,
    ),
    "vllm": ServerProfile(
        "vllm", frozenset({"json_schema", "guided_choice"}), n=True, done=True,
        strict_fields=False, errors="vllm",
        missing_model=(404, "The model `{model}` does not exist."),
    ),
    "transformers": ServerProfile(
        "transformers", frozenset(), n=False, done=False, strict_fields=True, errors="detail",
        missing_model=(400, "Server is pinned to '{served}'; requested '{model}'."),
        pinned=True,
    ),
    "ollama": ServerProfile(
        "ollama", frozenset({"json_schema"}), n=False, done=True, strict_fields=False,
        errors="openai",
        missing_model=(404, 'model "{model}" not found, try pulling it first'),
    ),
}  # fmt: skip


def profile_named(profile: str | ServerProfile) -> ServerProfile:
    """The profile ``profile`` names (or ``profile`` itself); a ValueError lists the names."""
    if isinstance(profile, ServerProfile):
        return profile
    if profile not in PROFILES:
        raise ValueError(f"unknown server profile {profile!r}; profiles: {', '.join(PROFILES)}")
    return PROFILES[profile]
