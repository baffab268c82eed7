"""The skill bank: a versioned collection of skills and its JSON storage.

The skill and its parts (protocol, effect contract, instances) are defined in
:mod:`cosplay_agents.skills.skill` and re-exported here, so ``from cosplay_agents.skills.bank
import Skill`` keeps working.

The bank is one JSON document with a schema version. :meth:`SkillBank.save` writes it
atomically (temporary file in the same folder, fsync, ``os.replace``) so a crash never leaves a
half-written bank; :meth:`SkillBank.load` validates the whole document before returning, and
raises :class:`BankFormatError` naming the problem (corrupt JSON, a newer schema, a missing or
mistyped field) instead of returning a half-loaded bank. Every mutation is appended to
:attr:`SkillBank.history` with what was done, why, and the evidence.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from cosplay_agents.core.atomic import write_text_atomic
from cosplay_agents.skills.schema import decode_bank_fields
from cosplay_agents.skills.skill import (
    SCHEMA_VERSION,
    STATUSES,
    BankFormatError,
    EffectContract,
    GrowthPoint,
    Instance,
    Mutation,
    Skill,
    SkillProtocol,
    VersionRecord,
)

__all__ = [
    "SCHEMA_VERSION",
    "STATUSES",
    "BankFormatError",
    "EffectContract",
    "GrowthPoint",
    "Instance",
    "Mutation",
    "Skill",
    "SkillBank",
    "SkillProtocol",
    "VersionRecord",
]


@dataclass
class SkillBank:
    """A versioned collection of skills plus the log of every change made to it.

    Attributes:
        game: the game the bank belongs to (informative; a bank is per game and seat kind).
        skills: skill id -> skill, in creation order (retired skills are kept as evidence).
        history: every mutation, in order.
        growth: one point per completed update.
        updates: number of completed updates.
        next_id: counter behind fresh skill ids.
        buffer: pending "new skill" segments not yet materialised (see maintenance).
    """

    game: str = ""
    skills: dict[str, Skill] = field(default_factory=dict)
    history: list[Mutation] = field(default_factory=list)
    growth: list[GrowthPoint] = field(default_factory=list)
    updates: int = 0
    next_id: int = 1
    buffer: list[Instance] = field(default_factory=list)

    def active_skills(self) -> list[Skill]:
        """Skills that can label segments, in id order."""
        return [s for s in self.skills.values() if s.active]

    def new_skill_id(self) -> str:
        """Reserve and return a fresh id."""
        skill_id = f"S{self.next_id:04d}"
        self.next_id += 1
        return skill_id

    def log(self, op: str, skills: tuple[str, ...], reason: str, **evidence: Any) -> None:
        """Append one mutation to the history (every change to the bank goes through here)."""
        self.history.append(Mutation(self.updates, op, skills, reason, dict(evidence)))

    def count_ops(self, op: str) -> int:
        """How many mutations of kind ``op`` the history holds."""
        return sum(1 for m in self.history if m.op == op)

    # storage ---------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (plain dicts and lists)."""
        return {
            "schema_version": SCHEMA_VERSION,
            "game": self.game,
            "updates": self.updates,
            "next_id": self.next_id,
            "skills": [asdict(s) for s in self.skills.values()],
            "buffer": [asdict(i) for i in self.buffer],
            "history": [asdict(m) for m in self.history],
            "growth": [asdict(g) for g in self.growth],
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the bank atomically to ``path`` and return it."""
        text = json.dumps(self.to_dict(), indent=1, sort_keys=True, allow_nan=False)
        return write_text_atomic(path, text)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SkillBank:
        """Read and validate a bank file; raise :class:`BankFormatError` on any defect."""
        try:
            text = Path(path).read_text(encoding="utf-8")
        except UnicodeDecodeError as err:
            raise BankFormatError(f"{path}: not UTF-8 text ({err})") from err
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise BankFormatError(f"{path}: corrupt JSON at line {err.lineno}: {err.msg}") from err
        except ValueError as err:  # a number too long for int(): Python's integer-size limit
            raise BankFormatError(f"{path}: unreadable number ({err})") from err
        try:
            return cls.from_dict(data)
        except BankFormatError as err:
            raise BankFormatError(f"{path}: {err}") from err

    @classmethod
    def from_dict(cls, data: Any) -> SkillBank:
        """Build a bank from its JSON document, validating every field first."""
        return cls(**decode_bank_fields(data))
