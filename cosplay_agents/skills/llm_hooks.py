"""How the skill-bank agent's LLM stages ask a model, over the one chat protocol.

Every LLM stage of the pipeline (segment re-ranking, contract literals, protocol prose, curator
approval) goes through :func:`choose` or :func:`ask_json`, which take any
:class:`~cosplay_agents.core.chat.ChatBackend`: the OpenAI-compatible client (vLLM, SGLang,
Ollama, ``transformers serve``, hosted APIs), the local transformers model, the fake server,
or training's group sampler. Replies are read with the project's one matcher
(:func:`~cosplay_agents.core.replies.match_choice`) and JSON reader
(:func:`~cosplay_agents.core.replies.parse_json_object`), so training scores a reply exactly as
the stage acting on it reads it.

The helpers are defensive: a reply that names none of the offered choices, or holds no JSON
object, yields ``None`` and the calling stage keeps its deterministic answer. An LLM can refine
the statistics; it can never corrupt the bank with an unparseable answer.

Training hook: a backend that is a :class:`~cosplay_agents.core.chat.GroupSampler` is asked for
a whole group of completions of the prompt (with the ``context`` the stage passes) instead of
one reply; the stage acts on the first completion, and the sampler keeps them all for GRPO.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.chat import ChatBackend, ChatResult, GroupSampler, Message
from cosplay_agents.core.replies import match_choice, parse_json_object

__all__ = ["StageModel", "ask_json", "choose", "stage_model"]


@dataclass(frozen=True)
class StageModel:
    """A backend bound to the adapter one stage uses (from the pipeline's adapter map)."""

    backend: ChatBackend | GroupSampler
    adapter: str | None


#: What a stage may be given: a bare backend (the default map names its adapter) or a binding.
StageLLM = ChatBackend | GroupSampler | StageModel


def stage_model(
    backend: ChatBackend | GroupSampler | None, adapters: AdapterMap, function: str
) -> StageModel | None:
    """``backend`` bound to ``adapters``' adapter for ``function`` (None stays None)."""
    if backend is None:
        return None
    if isinstance(backend, StageModel):
        return backend
    return StageModel(backend, adapters.adapter_for(function))


def _ask(
    llm: StageLLM,
    function: str,
    messages: Sequence[Message],
    choices: Sequence[str] | None,
    context: Mapping[str, Any] | None,
) -> ChatResult:
    """One reply (the first of a sampled group when the backend samples groups)."""
    if isinstance(llm, StageModel):
        backend, adapter = llm.backend, llm.adapter
    else:
        backend, adapter = llm, DEFAULT_ADAPTERS.adapter_for(function)
    if isinstance(backend, GroupSampler):
        return backend.sample_group(
            messages, adapter=adapter, choices=choices, context=dict(context or {})
        )
    if choices is None:
        return backend.chat(messages, adapter=adapter)
    return backend.chat(messages, adapter=adapter, choices=list(choices))


def choose(
    llm: StageLLM,
    messages: Sequence[Message],
    options: Sequence[str],
    *,
    function: str,
    context: Mapping[str, Any] | None = None,
) -> str | None:
    """Ask for one of ``options``; return it, or ``None`` if the reply names none of them.

    ``function`` is the asking stage (``segmentation``, ``contract``, ``curator``): it picks the
    adapter of a bare backend. The backend's own matched choice wins (constrained decoding,
    log-likelihood scoring); otherwise the reply text is read with
    :func:`~cosplay_agents.core.replies.match_choice`.
    """
    result = _ask(llm, function, messages, options, context)
    if result.choice is not None and result.choice in options:
        return result.choice
    return match_choice(result.text, options)


def ask_json(
    llm: StageLLM,
    messages: Sequence[Message],
    *,
    function: str,
    context: Mapping[str, Any] | None = None,
) -> dict[str, Any] | None:
    """Ask for a JSON object; return it, or ``None`` if the reply holds no JSON object."""
    return parse_json_object(_ask(llm, function, messages, None, context).text)
