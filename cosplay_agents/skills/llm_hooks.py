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
object, yields ``None`` and the calling stage falls back to its rule (the deterministic answer;
for the curator, a veto). An LLM can refine the statistics; it can never corrupt the bank with
an unparseable answer.

A fallback is not a decision, so it is never silent: a :class:`StageModel` bound to an
:class:`LLMCounts` (the pipeline binds one per update) records every ask as *used* or as a
fallback with its cause, ``no_reply`` (no text came back: an empty reply, or a group sampler
that declined) or ``unparseable`` (text that names no option or holds no usable JSON object).
A bare backend, or a binding without counts, asks without counting.

Training hook: a backend that is a :class:`~cosplay_agents.core.chat.GroupSampler` is asked for
a whole group of completions of the prompt (with the ``context`` the stage passes) instead of
one reply; the stage acts on the first completion, and the sampler keeps them all for GRPO.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.chat import ChatBackend, ChatResult, GroupSampler, Message
from cosplay_agents.core.replies import match_choice, parse_json_object

__all__ = [
    "LLM_STAGES",
    "LLMCounts",
    "Outcome",
    "StageCounts",
    "StageModel",
    "ask_json",
    "choose",
    "counts_of",
    "stage_model",
]

#: The skill-bank stages that may ask a model, in pipeline order (the rows of :class:`LLMCounts`).
LLM_STAGES = ("segmentation", "contract", "protocol", "curator")

#: What became of one ask: the reply was acted on, or the stage fell back, and why.
Outcome = Literal["used", "no_reply", "unparseable"]


@dataclass
class StageCounts:
    """How one stage's asks ended.

    Attributes:
        asked: replies requested.
        used: replies the stage acted on (a named option, a usable JSON object), even when
            they agree with the deterministic answer: agreeing is still the model's decision.
        no_reply: fallbacks because no text came back (empty, or the sampler declined).
        unparseable: fallbacks because the text named no option or held no usable JSON.
    """

    asked: int = 0
    used: int = 0
    no_reply: int = 0
    unparseable: int = 0

    @property
    def fallbacks(self) -> int:
        """Asks whose reply a rule replaced (``asked - used``)."""
        return self.no_reply + self.unparseable

    def record(self, outcome: Outcome) -> None:
        """Count one ask that ended in ``outcome``."""
        self.asked += 1
        setattr(self, outcome, getattr(self, outcome) + 1)

    def __add__(self, other: StageCounts) -> StageCounts:
        """Both rows summed."""
        return StageCounts(
            self.asked + other.asked,
            self.used + other.used,
            self.no_reply + other.no_reply,
            self.unparseable + other.unparseable,
        )

    def as_dict(self) -> dict[str, int | float | None]:
        """JSON-safe counts with the fallback rate beside them (``None`` when never asked)."""
        rate = round(self.fallbacks / self.asked, 6) if self.asked else None
        return {
            "asked": self.asked,
            "used": self.used,
            "fallbacks": self.fallbacks,
            "fallback_rate": rate,
            "no_reply": self.no_reply,
            "unparseable": self.unparseable,
        }


@dataclass
class LLMCounts:
    """Outcomes of the LLM stages' asks, per stage; summed over one bank update by the pipeline.

    Attributes:
        stages: stage name -> its counts; every name in :data:`LLM_STAGES` is present, so
            reports keep the same keys whether or not a stage was asked.
        literals_accepted: literals the contract summariser proposed beyond the consensus
            that entered the learned contract.
        literals_rejected: proposed literals the statistics did not support (too rare, or the
            enriched contract failed verification), or entries that were not literal names.
    """

    stages: dict[str, StageCounts] = field(
        default_factory=lambda: {name: StageCounts() for name in LLM_STAGES}
    )
    literals_accepted: int = 0
    literals_rejected: int = 0

    def __getitem__(self, stage: str) -> StageCounts:
        """The counts of ``stage`` (an empty row is added for a stage outside LLM_STAGES)."""
        return self.stages.setdefault(stage, StageCounts())

    def record(self, stage: str, outcome: Outcome) -> None:
        """Count one ask of ``stage`` that ended in ``outcome``."""
        self[stage].record(outcome)

    def __add__(self, other: LLMCounts) -> LLMCounts:
        """Both counts summed (e.g. over the updates of a run); neither is changed."""
        none = StageCounts()
        names = dict.fromkeys([*self.stages, *other.stages])
        return LLMCounts(
            {n: self.stages.get(n, none) + other.stages.get(n, none) for n in names},
            self.literals_accepted + other.literals_accepted,
            self.literals_rejected + other.literals_rejected,
        )

    def as_dict(self) -> dict[str, Any]:
        """JSON-safe: one row per stage, then the contract summariser's literal verdicts."""
        return {
            **{name: counts.as_dict() for name, counts in self.stages.items()},
            "contract_literals": {
                "accepted": self.literals_accepted,
                "rejected": self.literals_rejected,
            },
        }


@dataclass(frozen=True)
class StageModel:
    """A backend bound to the adapter one stage uses, and to the counts its asks go to.

    Attributes:
        backend: the chat backend or group sampler asked.
        adapter: the adapter requested (from the pipeline's adapter map).
        counts: where each ask's outcome is recorded; ``None`` asks without counting.
    """

    backend: ChatBackend | GroupSampler
    adapter: str | None
    counts: LLMCounts | None = None

    def counting(self, counts: LLMCounts) -> StageModel:
        """The same binding, recording into ``counts`` (the pipeline's per-update counter)."""
        return replace(self, counts=counts)


#: What a stage may be given: a bare backend (the default map names its adapter) or a binding.
StageLLM = ChatBackend | GroupSampler | StageModel


def stage_model(
    backend: ChatBackend | GroupSampler | StageModel | None,
    adapters: AdapterMap,
    function: str,
    counts: LLMCounts | None = None,
) -> StageModel | None:
    """``backend`` bound to ``adapters``' adapter for ``function`` (None stays None).

    A :class:`StageModel` keeps its adapter; ``counts``, when given, replaces its counter.
    """
    if backend is None:
        return None
    if isinstance(backend, StageModel):
        return backend if counts is None else backend.counting(counts)
    return StageModel(backend, adapters.adapter_for(function), counts)


def counts_of(llm: StageLLM | None) -> LLMCounts | None:
    """The counter ``llm``'s asks are recorded in, if it is a binding that has one."""
    return llm.counts if isinstance(llm, StageModel) else None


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


def _record(llm: StageLLM, stage: str, result: ChatResult, usable: bool) -> None:
    """Count one ask of ``stage`` where ``llm`` carries counts; the cause of a fallback."""
    counts = counts_of(llm)
    if counts is None:
        return
    if usable:
        counts.record(stage, "used")
    elif not result.text.strip():
        counts.record(stage, "no_reply")
    else:
        counts.record(stage, "unparseable")


def choose(
    llm: StageLLM,
    messages: Sequence[Message],
    options: Sequence[str],
    *,
    function: str,
    context: Mapping[str, Any] | None = None,
    stage: str | None = None,
) -> str | None:
    """Ask for one of ``options``; return it, or ``None`` if the reply names none of them.

    ``function`` is the asking stage (``segmentation``, ``contract``, ``curator``): it picks the
    adapter of a bare backend. ``stage`` is the row of :class:`LLMCounts` the ask is counted in
    (default: ``function``). The backend's own matched choice wins (constrained decoding,
    log-likelihood scoring); otherwise the reply text is read with
    :func:`~cosplay_agents.core.replies.match_choice`.
    """
    result = _ask(llm, function, messages, options, context)
    if result.choice is not None and result.choice in options:
        picked: str | None = result.choice
    else:
        picked = match_choice(result.text, options)
    _record(llm, stage or function, result, picked is not None)
    return picked


def ask_json(
    llm: StageLLM,
    messages: Sequence[Message],
    *,
    function: str,
    context: Mapping[str, Any] | None = None,
    stage: str | None = None,
    accept: Callable[[dict[str, Any]], bool] | None = None,
) -> dict[str, Any] | None:
    """Ask for a JSON object; return it, or ``None`` if the reply holds no usable one.

    ``accept``, when given, says whether an object is usable (e.g. has the fields a protocol
    needs); a rejected object counts as ``unparseable``, because the stage cannot act on it.
    ``stage`` is the counted row, as for :func:`choose`.
    """
    result = _ask(llm, function, messages, None, context)
    reply = parse_json_object(result.text)
    if reply is not None and accept is not None and not accept(reply):
        reply = None
    _record(llm, stage or function, result, reply is not None)
    return reply
