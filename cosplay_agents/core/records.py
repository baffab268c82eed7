"""The decision agent's per-step record: typed and versioned, written by one side, read by another.

The decision agent writes one :class:`DecisionRecord` per decision; the harness stores its
JSON form in ``Step.extras`` (and so in the episode's MCAP file); training, cold-start SFT and
the reports read it back with :meth:`DecisionRecord.from_extras`. Both sides use the dataclass
fields, never string keys, so renaming a field breaks loudly in both places at once, and a
file from another schema version is refused with a message instead of being misread.

Records hold no clock readings (latency lives in the usage meter), so they stay reproducible.
Later versions add fields; :data:`DECISION_SCHEMA` says which version a file was written in.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

__all__ = [
    "DECISION_SCHEMA",
    "PURPOSE_FUNCTIONS",
    "SCHEMA_KEY",
    "CallRecord",
    "DecisionRecord",
    "RecordSchemaError",
    "SampledTokens",
]

#: The version of :class:`DecisionRecord` this code writes and reads.
DECISION_SCHEMA = 1
#: The key under which the JSON form carries its version (``Step.extras[SCHEMA_KEY]``).
SCHEMA_KEY = "decision_schema"


#: The adapter function (see :mod:`cosplay_agents.core.adapters`) each call purpose serves;
#: ``"intention"`` calls go to the base model and train nothing.
PURPOSE_FUNCTIONS: dict[str, str] = {"action": "action", "skill_selection": "retrieval"}


class RecordSchemaError(ValueError):
    """A stored decision record of another schema version, or missing fields."""


@dataclass(frozen=True)
class SampledTokens:
    """What GRPO needs of one sampled completion: the exact tokens and their log-probabilities.

    Attributes:
        prompt_ids: chat-template token ids of the prompt as sampled.
        completion_ids: the sampled completion's token ids.
        logprobs: the sampling policy's log-probability of each completion token.
        adapter: the adapter that sampled it.
        version: that adapter's version (number of updates) when it sampled.
    """

    prompt_ids: list[int]
    completion_ids: list[int]
    logprobs: list[float]
    adapter: str
    version: int

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SampledTokens:
        """Read the JSON form back."""
        return cls(
            [int(i) for i in data["prompt_ids"]],
            [int(i) for i in data["completion_ids"]],
            [float(x) for x in data["logprobs"]],
            str(data["adapter"]),
            int(data["version"]),
        )


@dataclass(frozen=True)
class CallRecord:
    """One model call of a decision (tokens, not latency: records stay clock-free).

    Attributes:
        purpose: ``"action"``, ``"skill_selection"`` or ``"intention"``.
        messages: the chat messages sent.
        completion: the reply text the agent read.
        adapter: the adapter requested (``None``: base model).
        model: the model name that served it.
        constraint: how choices were enforced (see ``ChatResult.constraint``), or ``None``.
        prompt_tokens: tokens read.
        completion_tokens: tokens written.
        training: the sampled tokens when the training backend served the call.
    """

    purpose: str
    messages: list[dict[str, str]]
    completion: str
    adapter: str | None
    model: str
    constraint: str | None = None
    prompt_tokens: int = 0
    completion_tokens: int = 0
    training: SampledTokens | None = None

    @property
    def function(self) -> str | None:
        """The adapter function this call served (``None``: a base-model call)."""
        return PURPOSE_FUNCTIONS.get(self.purpose)

    def as_dict(self) -> dict[str, Any]:
        """JSON form; ``training`` only when present (most calls have none)."""
        out = asdict(self)
        if self.training is None:
            del out["training"]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CallRecord:
        """Read the JSON form back."""
        training = data.get("training")
        return cls(
            purpose=str(data["purpose"]),
            messages=[dict(m) for m in data["messages"]],
            completion=str(data["completion"]),
            adapter=data.get("adapter"),
            model=str(data.get("model", "")),
            constraint=data.get("constraint"),
            prompt_tokens=int(data.get("prompt_tokens", 0)),
            completion_tokens=int(data.get("completion_tokens", 0)),
            training=SampledTokens.from_dict(training) if isinstance(training, Mapping) else None,
        )


@dataclass(frozen=True)
class DecisionRecord:
    """Everything one decision of the skill-augmented agent did, for training and reading.

    Attributes:
        agent: the agent's name.
        game: the game key.
        decision: the decision's index in the episode.
        summary: the state summary shown to the model.
        intention: the intention the decision acted under.
        intention_source: where it came from (``reply``, ``rules``, ``llm``, ``fallback``).
        skill: the active skill's id (``""``: none).
        skill_name: its name.
        skill_step: decisions the skill has been active.
        skill_contract: the active skill's contract literals still tracked.
        switch_reason: why the skill was (re)selected here (``""``: no switch check fired).
        switched: whether a different skill became active at this decision.
        skill_parse: how the skill choice was read (``only``, a parse rule, ``fallback``;
            ``""`` without a selection).
        retrieval_confidence: the chosen candidate's retrieval confidence (0 without one).
        candidates: the ranked candidates at a selection (their ``as_dict`` forms).
        prompt: the action call's messages.
        completion: the action call's reply.
        adapter: the action call's adapter.
        parse: how the action was read (a parse rule, ``constrained:...``, ``fallback``).
        fallback: whether a rule replaced the model's reply for the action.
        action_text: the action's name.
        options: the option names the action prompt numbered 1..K (what a reply is read
            against, so training parses a resampled reply exactly as the agent did).
        option_actions: the env action of each option, in the same order.
        truncation: how the action prompt was shrunk to fit its token budget
            (``{"truncated": bool, "view_chars": [asked, kept], "history": [asked, kept],
            "prompt_tokens": n, "limit": n}``; empty without a budget).
        skills_mode: the agent's skills mode (``bank``, ``fixed``, ``none``).
        adapters_mode: its adapter use (``True``, ``False``, ``auto``, as text).
        calls: every model call of the decision, in order.
    """

    agent: str
    game: str
    decision: int
    summary: str = ""
    intention: str = ""
    intention_source: str = ""
    skill: str = ""
    skill_name: str = ""
    skill_step: int = 0
    skill_contract: list[str] = field(default_factory=list)
    switch_reason: str = ""
    switched: bool = False
    skill_parse: str = ""
    retrieval_confidence: float = 0.0
    candidates: list[dict[str, Any]] = field(default_factory=list)
    prompt: list[dict[str, str]] = field(default_factory=list)
    completion: str = ""
    adapter: str | None = None
    parse: str = ""
    fallback: bool = False
    action_text: str = ""
    options: list[str] = field(default_factory=list)
    option_actions: list[Any] = field(default_factory=list)
    truncation: dict[str, Any] = field(default_factory=dict)
    skills_mode: str = ""
    adapters_mode: str = ""
    calls: list[CallRecord] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """The JSON form stored in ``Step.extras``, stamped with :data:`DECISION_SCHEMA`."""
        out: dict[str, Any] = {SCHEMA_KEY: DECISION_SCHEMA}
        for f in fields(self):
            out[f.name] = getattr(self, f.name)
        out["calls"] = [c.as_dict() for c in self.calls]
        out["skill_contract"] = list(self.skill_contract)
        return out

    @classmethod
    def from_extras(cls, extras: Mapping[str, Any]) -> DecisionRecord | None:
        """The record in a step's ``extras``; ``None`` when the step holds none (a baseline's).

        Raises:
            RecordSchemaError: the record was written in another schema version, or lacks a
                field this version requires; the message names which.
        """
        if SCHEMA_KEY not in extras:
            return None
        version = extras[SCHEMA_KEY]
        if version != DECISION_SCHEMA:
            raise RecordSchemaError(
                f"decision record schema {version!r}; this cosplay reads schema {DECISION_SCHEMA}"
            )
        required = ("agent", "game", "decision")
        missing = [name for name in required if name not in extras]
        if missing:
            raise RecordSchemaError(f"decision record lacks required field(s) {missing}")
        known = {f.name for f in fields(cls)}
        values = {k: v for k, v in extras.items() if k in known}
        values["calls"] = [CallRecord.from_dict(c) for c in extras.get("calls", [])]
        return cls(**values)
