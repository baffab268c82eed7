"""Who fills the other seats of Avalon and Diplomacy: an agent name plus its options.

An opponent is a first-class agent, so "the decision agent against an LLM opponent served at
URL X" is a suite entry (``[games.avalon.opponents]``) or two flags (``--opponents cosplay
--opponent-llm openai:MODEL --opponent-base-url URL``), not user code. The plain string
(``opponents = "random"``) stays valid shorthand for an opponent without options, and keeps
its old fingerprint so existing run folders resume (see :meth:`OpponentSpec.fingerprint_value`).

What a record says about its opponents is built here too (:meth:`OpponentSpec.describe`),
without secrets: options go into every record, so anything that looks like a key is dropped
(:func:`~cosplay_agents.harness.secrets.public_options`, re-exported here).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from cosplay_agents.harness.secrets import public_options, redact_text

__all__ = ["DEFAULT_OPPONENT", "OpponentSpec", "public_options"]


def _default_label(name: str, options: Mapping[str, Any]) -> str:
    """``name``, ``"name (LLM spec)"``, or ``"name (options: a, b)"``.

    The label is what tables print, so an LLM opponent always shows its model, and an
    opponent with other options never passes for the plain one.
    """
    llm = options.get("llm")
    if isinstance(llm, str) and llm:
        return f"{name} ({llm})"
    if options:
        return f"{name} (options: {', '.join(sorted(map(str, options)))})"
    return name


@dataclass(frozen=True)
class OpponentSpec:
    """The agent in the other seats: a registered name (or ``module:Class``) and its options.

    ``label`` defaults to the name and, for an LLM agent, its backend spec
    (``"cosplay (openai:MODEL)"``); a suite may give its own.
    """

    name: str
    options: dict[str, Any] = field(default_factory=dict)
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "options", dict(self.options))
        if not self.label:
            object.__setattr__(self, "label", _default_label(self.name, self.options))

    @classmethod
    def of(cls, value: str | OpponentSpec) -> OpponentSpec:
        """``value`` as an :class:`OpponentSpec` (a string is the shorthand, no options)."""
        return value if isinstance(value, OpponentSpec) else cls(str(value))

    @property
    def model(self) -> str | None:
        """The backend spec named in the options (``llm``), or None (e.g. the baselines)."""
        llm = self.options.get("llm")
        return llm if isinstance(llm, str) and llm else None

    def fingerprint_value(self) -> str | dict[str, Any]:
        """What the episode fingerprint hashes: the bare name for the shorthand.

        A suite written before opponents had options hashed ``{seat: name}``; keeping that
        payload when there are no options keeps its fingerprints, so its run folders resume.
        The label is not part of it: renaming a row does not change an episode.
        """
        if not self.options:
            return self.name
        return {"name": self.name, "options": self.options}

    def describe(self, model: str | None = None) -> dict[str, Any]:
        """The record's view of this opponent: name, label, public options and model.

        ``model`` is what the built policy's backend calls itself (``openai:MODEL``); without
        it the ``llm`` option stands in.
        """
        return {
            "name": self.name,
            "label": redact_text(self.label),
            "options": public_options(self.options),
            "model": model if model is not None else self.model,
        }


#: The opponent of a multi-player game that names none (the paper's protocol).
DEFAULT_OPPONENT = OpponentSpec("scripted")
