"""A skill bank as the bank view reads it: skills, contracts, protocols, evidence, growth.

Each skill carries its protocol and contract, its instances (the trajectory segments it was
learned from) with whether each still verifies the contract, and its version history merged
with the bank log entries that touched it, so a mutation is shown next to the evidence it
was made on. An instance names its episode (``episode`` or ``episode/seat``) and its step range
in that seat's own sequence; :func:`bank_payload` resolves it to the site's episode, when the
site holds it, so the view can open the segment.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import asdict
from typing import Any

from cosplay_agents.skills.bank import Instance, Skill, SkillBank
from cosplay_agents.skills.contracts import ContractConfig, instance_passes
from cosplay_agents.skills.stats import reusability

__all__ = ["bank_payload", "bank_summary", "resolve_instance", "skill_versions"]

#: The share of a contract an instance must show to pass (the bank's own default threshold).
_PASS_FRACTION = ContractConfig().literal_pass_fraction


def resolve_instance(
    episode_id: str, find: Callable[[str], str | None]
) -> tuple[str | None, str | None]:
    """``(site key, seat)`` of an instance's ``episode`` or ``episode/seat`` id.

    ``find(episode_id)`` returns the site key of an episode it holds. A trajectory id may
    itself contain ``/``, so the whole id is tried before splitting off a seat.
    """
    key = find(episode_id)
    if key is not None:
        return key, None
    episode, _, seat = episode_id.rpartition("/")
    key = find(episode) if episode else None
    return (key, seat) if key is not None else (None, None)


def _instance(
    inst: Instance, contract: frozenset[str], find: Callable[[str], str | None]
) -> dict[str, Any]:
    key, seat = resolve_instance(inst.episode_id, find)
    return {
        **asdict(inst),
        "passes": instance_passes(contract, inst.literals(), _PASS_FRACTION),
        "site_key": key,
        "seat": seat,
    }


def _skill(skill: Skill, bank: SkillBank, find: Callable[[str], str | None]) -> dict[str, Any]:
    contract = skill.contract.literals()
    log = [
        asdict(m)
        for m in bank.history
        if skill.skill_id in m.skills or skill.skill_id == m.evidence.get("skill")
    ]
    return {
        "id": skill.skill_id,
        "name": skill.name,
        "category": skill.category,
        "version": skill.version,
        "status": skill.status,
        "created": skill.created,
        "last_used": skill.last_used,
        "parent": skill.parent,
        "protocol": asdict(skill.protocol),
        "contract": asdict(skill.contract),
        "episodes": len(skill.episodes()),
        "instances": [_instance(i, contract, find) for i in skill.instances],
        "versions": [asdict(v) for v in skill.history],
        "log": log,
    }


def bank_summary(bank: SkillBank) -> dict[str, Any]:
    """The small part every page needs (the index lists banks and plots their growth)."""
    active = bank.active_skills()
    return {
        "game": bank.game,
        "updates": bank.updates,
        "skills": len(bank.skills),
        "active": len(active),
        "categories": dict(sorted(Counter(s.category for s in active).items())),
        "reusability": reusability(bank),
        "growth": [asdict(g) for g in bank.growth],
    }


def bank_payload(
    key: str, label: str, bank: SkillBank, find: Callable[[str], str | None]
) -> dict[str, Any]:
    """Everything the bank view shows of one bank (JSON-safe)."""
    return {
        "key": key,
        "label": label,
        **bank_summary(bank),
        "skill_list": [_skill(s, bank, find) for s in bank.skills.values()],
        "history": [asdict(m) for m in bank.history],
        "buffer": len(bank.buffer),
    }


def skill_versions(banks: Mapping[str, SkillBank]) -> dict[str, dict[str, int]]:
    """Skill id -> bank key -> version, across the banks of a run (checkpoint iterations)."""
    out: dict[str, dict[str, int]] = {}
    for key, bank in banks.items():
        for skill in bank.skills.values():
            out.setdefault(skill.skill_id, {})[key] = skill.version
    return out
