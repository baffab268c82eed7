"""The chat-backend protocol the skill-bank agent's optional LLM steps talk through.

DESIGN.md fixes one ``ChatBackend`` for the project: messages in, text out, an optional LoRA
adapter name, an optional constrained choice among strings, and usage accounting. The real
backends (OpenAI-compatible HTTP, local transformers) live in :mod:`cosplay_agents.llm`; this
module only states the tiny structural protocol the skills stages need, so ``skills`` does not
depend on ``llm`` and any object with a matching ``chat`` method plugs in.

The helpers :func:`choose` and :func:`ask_json` turn replies into decisions defensively: a reply
that is not one of the offered choices, or not a JSON object, yields ``None`` and the calling
stage keeps its deterministic answer. An LLM can refine the statistics; it can never corrupt
the bank with an unparseable answer.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

__all__ = ["ChatBackend", "Message", "ask_json", "choose"]

#: One chat message: ``{"role": "system" | "user" | "assistant", "content": "..."}``.
Message = Mapping[str, str]


@runtime_checkable
class ChatBackend(Protocol):
    """Anything that answers a chat.

    ``usage`` maps counter names (``"prompt_tokens"``, ``"completion_tokens"``, ``"calls"``) to
    running totals, so a pipeline run can report what its LLM steps cost.
    """

    usage: Mapping[str, int]

    def chat(
        self,
        messages: Sequence[Message],
        *,
        adapter: str | None = None,
        choices: Sequence[str] | None = None,
    ) -> str:
        """Return the assistant's reply; with ``choices``, the reply should be one of them."""
        ...


def choose(
    backend: ChatBackend,
    messages: Sequence[Message],
    options: Sequence[str],
    *,
    adapter: str | None = None,
) -> str | None:
    """Ask for one of ``options``; return it, or ``None`` if the reply names none of them.

    Accepts the exact option, or a reply whose first line is the option once stripped of
    whitespace, quotes and a trailing period (what small models add around a constrained
    answer).
    """
    reply = backend.chat(messages, adapter=adapter, choices=list(options))
    first = reply.strip().splitlines()[0] if reply.strip() else ""
    cleaned = first.strip().strip("\"'`. ")
    for option in options:
        if reply == option or cleaned == option:
            return option
    return None


def ask_json(
    backend: ChatBackend, messages: Sequence[Message], *, adapter: str | None = None
) -> dict[str, Any] | None:
    """Ask for a JSON object; return it, or ``None`` if the reply holds no JSON object.

    The first ``{`` to the last ``}`` of the reply is parsed, which tolerates the prose and code
    fences models put around JSON.
    """
    reply = backend.chat(messages, adapter=adapter)
    lo, hi = reply.find("{"), reply.rfind("}")
    if lo < 0 or hi <= lo:
        return None
    try:
        value = json.loads(reply[lo : hi + 1])
    except json.JSONDecodeError:
        return None
    return value if isinstance(value, dict) else None
