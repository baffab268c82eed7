"""The skill and its parts: protocol, effect contract, instances, versions, bank log entries.

A skill is a reusable, temporally extended behaviour found in trajectories (COS-PLAY, section
4.2). What the decision agent queries is its *protocol* (summary, preconditions, plan, success
and abort criteria, expected duration) and its *effect contract* (the predicate literals the
skill reliably adds and deletes). What keeps it honest is its *instances*: the trajectory
segments it was learned from, each with the effects actually observed, so every statistic can
be recomputed from evidence rather than trusted.

Predicate literals are strings: ``"key"`` for a boolean predicate that is true, ``"key=value"``
for a string or integer predicate, and ``"key:up"`` / ``"key:down"`` for the trend of an
integer predicate over a segment (see :mod:`cosplay_agents.skills.effects`).

These value types are defined apart from :class:`~cosplay_agents.skills.bank.SkillBank` so
the bank's validating decoder (:mod:`cosplay_agents.skills.schema`) can build them without
importing the bank; :mod:`cosplay_agents.skills.bank` re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "SCHEMA_VERSION",
    "STATUSES",
    "BankFormatError",
    "EffectContract",
    "GrowthPoint",
    "Instance",
    "Mutation",
    "Skill",
    "SkillProtocol",
    "VersionRecord",
]

#: Version of the bank's JSON layout. Bump it on any incompatible change; :meth:`SkillBank.load`
#: refuses files with a larger number rather than guessing at fields it does not know.
SCHEMA_VERSION = 1


class BankFormatError(ValueError):
    """A bank file is corrupt, from a newer schema, or has a malformed field (named in the text)."""


@dataclass(frozen=True)
class SkillProtocol:
    """The externally queryable how-to of a skill (the paper's skill protocol).

    Attributes:
        summary: one sentence on what the skill achieves.
        preconditions: conditions that usually hold when the skill starts.
        plan: ordered plan steps.
        success_criteria: conditions that mean the skill has done its job.
        abort_criteria: conditions under which to give the skill up.
        expected_duration: typical number of steps.
        source: ``"template"`` (built from statistics) or ``"llm"``.
    """

    summary: str = ""
    preconditions: tuple[str, ...] = ()
    plan: tuple[str, ...] = ()
    success_criteria: tuple[str, ...] = ()
    abort_criteria: tuple[str, ...] = ()
    expected_duration: int = 1
    source: str = "template"


@dataclass(frozen=True)
class EffectContract:
    """The state changes a skill reliably produces.

    Attributes:
        add: literals that hold at the end of an instance but not at its start.
        delete: literals that held at the start but no longer at the end.
        support: number of instances the contract was learned from.
        pass_rate: fraction of those instances the contract verifies on.
    """

    add: tuple[str, ...] = ()
    delete: tuple[str, ...] = ()
    support: int = 0
    pass_rate: float = 0.0

    @property
    def clauses(self) -> int:
        """Number of literals in the contract (the paper's "clauses")."""
        return len(self.add) + len(self.delete)

    def literals(self) -> frozenset[str]:
        """Signed literals (``+x`` / ``-x``), the form used for overlap and indexing."""
        return frozenset([f"+{a}" for a in self.add] + [f"-{d}" for d in self.delete])


@dataclass(frozen=True)
class Instance:
    """One segment of one trajectory that was labelled with the skill.

    Attributes:
        episode_id: trajectory the segment came from (``episode_id`` or ``episode_id/seat``).
        start: index of the first step of the segment in that seat's step list.
        end: index one past the last step.
        ret: sum of the rewards over the segment.
        add: literals the segment added.
        delete: literals the segment deleted.
        pre: literals holding at the segment's start.
        actions: action name -> count within the segment.
        intention: most common intention tag in the segment (``""`` if none was recorded).
        update: the bank update that recorded the instance.
    """

    episode_id: str
    start: int
    end: int
    ret: float
    add: tuple[str, ...] = ()
    delete: tuple[str, ...] = ()
    pre: tuple[str, ...] = ()
    actions: dict[str, int] = field(default_factory=dict)
    intention: str = ""
    update: int = 0

    @property
    def length(self) -> int:
        """Number of steps in the segment."""
        return self.end - self.start

    def literals(self) -> frozenset[str]:
        """Signed observed effects, comparable with :meth:`EffectContract.literals`."""
        return frozenset([f"+{a}" for a in self.add] + [f"-{d}" for d in self.delete])

    def key(self) -> tuple[str, int, int]:
        """Identity of the segment; the same segment is never stored twice."""
        return (self.episode_id, self.start, self.end)


@dataclass(frozen=True)
class VersionRecord:
    """One past version of a skill's contract and protocol summary."""

    version: int
    update: int
    reason: str
    add: tuple[str, ...]
    delete: tuple[str, ...]
    summary: str


@dataclass
class Skill:
    """A skill of the bank; mutable because maintenance refines it in place.

    Attributes:
        skill_id: stable identifier (``"S0001"``), never reused.
        name: readable name derived from the contract (or written by an LLM).
        category: coarse class (the dominant intention tag, else the main predicate key).
        version: incremented whenever the contract or protocol changes.
        protocol: the skill protocol.
        contract: the verified effect contract.
        instances: supporting segments.
        history: earlier versions, oldest first.
        status: ``"active"``, ``"retired"``, ``"merged"`` or ``"split"``.
        created: update that materialised the skill.
        last_used: last update that added an instance.
        parent: skill this one was split from or merged into, if any.
    """

    skill_id: str
    name: str
    category: str
    version: int = 1
    protocol: SkillProtocol = field(default_factory=SkillProtocol)
    contract: EffectContract = field(default_factory=EffectContract)
    instances: list[Instance] = field(default_factory=list)
    history: list[VersionRecord] = field(default_factory=list)
    status: str = "active"
    created: int = 0
    last_used: int = 0
    parent: str = ""

    @property
    def active(self) -> bool:
        """Whether the skill can still label segments."""
        return self.status == "active"

    def episodes(self) -> set[str]:
        """Distinct trajectories (episodes) that contain an instance of the skill."""
        return {inst.episode_id.split("/")[0] for inst in self.instances}


@dataclass(frozen=True)
class Mutation:
    """One logged change to the bank: what, to which skills, why, and on what evidence."""

    update: int
    op: str
    skills: tuple[str, ...]
    reason: str
    evidence: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class GrowthPoint:
    """Bank size after one update (the paper's Figure 4c series)."""

    update: int
    discovered: int
    active: int
    merged: int
    split: int
    retired: int


STATUSES = ("active", "retired", "merged", "split")
