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

Training hook: a backend that also has ``sample_group(messages, *, adapter, choices,
context) -> list[str]`` (a :class:`GroupSampler`) is asked for a whole group of completions
of the prompt instead of one reply. The stage acts on the first completion, exactly as on a
``chat`` reply; the sampler keeps all of them, with the ``context`` the stage passes (the
numbers a reward needs: segment label scores, contract instances, curator evidence), so a
trainer can score every completion of the group and run GRPO on it. Without such a backend
nothing changes.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

__all__ = ["ChatBackend", "GroupSampler", "Message", "ask_json", "choose", "parse_json_object"]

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


@runtime_checkable
class GroupSampler(Protocol):
    """A backend that answers with a group of completions and keeps them for training."""

    def sample_group(
        self,
        messages: Sequence[Message],
        *,
        adapter: str | None,
        choices: Sequence[str] | None,
        context: Mapping[str, Any],
    ) -> list[str]:
        """Sample completions of ``messages``; the first one is the reply the stage uses."""
        ...


def _reply(
    backend: ChatBackend,
    messages: Sequence[Message],
    adapter: str | None,
    choices: Sequence[str] | None,
    context: Mapping[str, Any] | None,
) -> str:
    """One reply: the first of a sampled group when the backend samples groups."""
    sampler = getattr(backend, "sample_group", None)
    if callable(sampler):
        replies = sampler(messages, adapter=adapter, choices=choices, context=dict(context or {}))
        return str(replies[0]) if replies else ""
    if choices is None:
        return backend.chat(messages, adapter=adapter)
    return backend.chat(messages, adapter=adapter, choices=list(choices))


def choose(
    backend: ChatBackend,
    messages: Sequence[Message],
    options: Sequence[str],
    *,
    adapter: str | None = None,
    context: Mapping[str, Any] | None = None,
) -> str | None:
    """Ask for one of ``options``; return it, or ``None`` if the reply names none of them.

    Accepts the exact option, or a reply whose first line is the option once stripped of
    whitespace, quotes and a trailing period (what small models add around a constrained
    answer).
    """
    reply = _reply(backend, messages, adapter, options, context)
    first = reply.strip().splitlines()[0] if reply.strip() else ""
    cleaned = first.strip().strip("\"'`. ")
    for option in options:
        if reply == option or cleaned == option:
            return option
    return None


def ask_json(
    backend: ChatBackend,
    messages: Sequence[Message],
    *,
    adapter: str | None = None,
    context: Mapping[str, Any] | None = None,
) -> dict[str, Any] | None:
    """Ask for a JSON object; return it, or ``None`` if the reply holds no JSON object.

    The first ``{`` to the last ``}`` of the reply is parsed, which tolerates the prose and code
    fences models put around JSON.
    """
    return parse_json_object(_reply(backend, messages, adapter, None, context))


def parse_json_object(reply: str) -> dict[str, Any] | None:
    """The JSON object spanning the first ``{`` to the last ``}`` of ``reply``, or ``None``.

    Shared by the hooks and by training's reward functions, so a reply scores exactly as the
    stage that would act on it reads it.
    """
    lo, hi = reply.find("{"), reply.rfind("}")
    if lo < 0 or hi <= lo:
        return None
    try:
        value = json.loads(reply[lo : hi + 1])
    except json.JSONDecodeError:
        return None
    return value if isinstance(value, dict) else None
