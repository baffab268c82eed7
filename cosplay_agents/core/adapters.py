"""Which LoRA adapter serves which function of the two agents: one map, used everywhere.

COS-PLAY trains one adapter per function: the decision agent's skill retrieval and action
taking, the skill-bank agent's segmentation, contract and curator stages. Agents ask for a
*function*; an :class:`AdapterMap` says which adapter name serves it. The decision agent, the
skill-bank pipeline, cold-start SFT, GRPO and checkpoints all read the same map, so a variant
(a merged single adapter, a model without the bank adapters) is a different map, not new code.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

__all__ = [
    "BANK_FUNCTIONS",
    "DECISION_FUNCTIONS",
    "DEFAULT_ADAPTERS",
    "FUNCTIONS",
    "AdapterMap",
]

#: The decision agent's functions: pick a skill at a switch, then act.
DECISION_FUNCTIONS: tuple[str, ...] = ("retrieval", "action")
#: The skill-bank agent's LLM stages.
BANK_FUNCTIONS: tuple[str, ...] = ("segmentation", "contract", "curator")
#: Every function, in the paper's order (decision agent first).
FUNCTIONS: tuple[str, ...] = DECISION_FUNCTIONS + BANK_FUNCTIONS


@dataclass(frozen=True)
class AdapterMap:
    """Function -> adapter name; ``None`` sends that function to the base model.

    Attributes:
        retrieval: chooses among the retrieved skills (the paper's skill-retrieval adapter).
        action: writes the intention and the action.
        segmentation: re-ranks low-margin segment labels.
        contract: proposes contract literals and writes protocol prose.
        curator: approves or vetoes bank mutations.
    """

    retrieval: str | None = "skill_retrieval"
    action: str | None = "action_taking"
    segmentation: str | None = "segmentation"
    contract: str | None = "contract"
    curator: str | None = "curator"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise ValueError(f"adapter for {f.name!r} must be a non-empty name or None")

    @classmethod
    def merged(cls, name: str = "cosplay") -> AdapterMap:
        """Every function served by one adapter ``name`` (the merged-adapter variant)."""
        return cls(**dict.fromkeys(FUNCTIONS, name))

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, str | None]) -> AdapterMap:
        """A map from ``{function: adapter}``; functions left out keep their defaults.

        Raises:
            ValueError: a key that is not a function; the message lists the functions.
        """
        unknown = sorted(set(mapping) - set(FUNCTIONS))
        if unknown:
            raise ValueError(f"unknown adapter function(s) {unknown}; functions: {FUNCTIONS}")
        return cls(**dict(mapping))

    def adapter_for(self, function: str) -> str | None:
        """The adapter serving ``function`` (``None``: the base model).

        Raises:
            ValueError: ``function`` is not one of :data:`FUNCTIONS`.
        """
        if function not in FUNCTIONS:
            raise ValueError(f"unknown adapter function {function!r}; functions: {FUNCTIONS}")
        return getattr(self, function)

    def names(self, functions: tuple[str, ...] = FUNCTIONS) -> tuple[str, ...]:
        """The distinct adapter names serving ``functions``, in function order."""
        out: list[str] = []
        for function in functions:
            name = self.adapter_for(function)
            if name is not None and name not in out:
                out.append(name)
        return tuple(out)

    def as_dict(self) -> dict[str, str | None]:
        """``{function: adapter}``, JSON-ready (run configs record it)."""
        return asdict(self)


#: The paper's layout: five adapters, one per function.
DEFAULT_ADAPTERS = AdapterMap()
