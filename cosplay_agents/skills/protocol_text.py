"""Skill names, categories and protocols written from statistics (or, optionally, by an LLM).

The template is deterministic: the same instances always give the same text, byte for byte.
It says what usually holds at the start (preconditions: literals present at the start of at
least ``pre_frequency`` of the instances), what the skill changes (the contract), which actions
it typically takes, and how long it lasts (median length). An LLM writer may replace the prose;
its answer is accepted only if it is a JSON object with the protocol's fields, and the expected
duration always comes from the statistics.
"""

from __future__ import annotations

import statistics
from collections import Counter
from typing import Any

from cosplay_agents.skills.bank import EffectContract, Skill, SkillProtocol
from cosplay_agents.skills.effects import dominant
from cosplay_agents.skills.llm_hooks import StageLLM, ask_json

__all__ = ["skill_category", "skill_name", "template_protocol", "write_protocol"]


def _phrase(lit: str) -> str:
    if lit.endswith(":up"):
        return f"{lit[:-3]} rises"
    if lit.endswith(":down"):
        return f"{lit[:-5]} falls"
    return lit


def skill_name(contract: EffectContract, max_parts: int = 2) -> str:
    """A readable identifier from the contract: ``"gain_line_clear+lose_danger"``."""
    parts = [f"gain_{a}" for a in contract.add] + [f"lose_{d}" for d in contract.delete]
    if not parts:
        return "no_effect"
    name = "+".join(parts[:max_parts])
    if len(parts) > max_parts:
        name += f"+{len(parts) - max_parts}more"
    return name.replace(":", "_").replace("=", "_").replace(" ", "_")


def skill_category(skill: Skill) -> str:
    """The dominant intention tag of the instances, else the contract's main predicate key."""
    tag = dominant([inst.intention for inst in skill.instances])
    if tag:
        return tag
    keys = [lit.split("=")[0].split(":")[0] for lit in skill.contract.add + skill.contract.delete]
    return dominant(keys) or "uncategorised"


def template_protocol(
    skill: Skill, pre_frequency: float = 0.8, top_actions: int = 3
) -> SkillProtocol:
    """The deterministic protocol of ``skill`` from its instances and contract."""
    insts = skill.instances
    n = max(1, len(insts))
    pre_counts: Counter[str] = Counter()
    actions: Counter[str] = Counter()
    for inst in insts:
        pre_counts.update(inst.pre)
        actions.update(inst.actions)
    preconditions = tuple(sorted(lit for lit, c in pre_counts.items() if c >= pre_frequency * n))
    duration = int(round(statistics.median([i.length for i in insts]))) if insts else 1
    total = sum(actions.values()) or 1
    ranked = sorted(actions.items(), key=lambda x: (-x[1], x[0]))[:top_actions]
    plan = [f"Play {a} (about {100 * c // total}% of moves)" for a, c in ranked]
    effects = [_phrase(a) for a in skill.contract.add] + [
        f"{d} no longer holds" for d in skill.contract.delete
    ]
    goal = "; ".join(effects) if effects else "keep the state stable"
    plan.append(f"Continue until {goal}")
    summary = f"Over about {duration} steps: {goal}."
    success = tuple(_phrase(a) for a in skill.contract.add) + tuple(
        f"not {d}" for d in skill.contract.delete
    )
    abort = (
        f"no contract effect after {2 * duration} steps",
        *(f"precondition lost: {p}" for p in preconditions[:3]),
    )
    return SkillProtocol(
        summary=summary,
        preconditions=preconditions,
        plan=tuple(plan),
        success_criteria=success,
        abort_criteria=abort,
        expected_duration=max(1, duration),
        source="template",
    )


def _protocol_fields(reply: dict[str, Any]) -> dict[str, Any] | None:
    """The protocol fields of a writer's reply, or ``None`` if it is not a well-formed protocol.

    Well-formed: a non-empty ``summary`` string, the four list fields as lists of strings (a
    missing one is empty), and a non-empty plan. Anything else is unusable as a whole, since a
    half-written protocol would mix the writer's prose with the template's.
    """
    summary = reply.get("summary")
    if not isinstance(summary, str) or not summary:
        return None
    fields: dict[str, Any] = {"summary": summary}
    for key in ("preconditions", "plan", "success_criteria", "abort_criteria"):
        value = reply.get(key, [])
        if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
            return None
        fields[key] = tuple(value)
    return fields if fields["plan"] else None


def write_protocol(skill: Skill, writer: StageLLM | None = None) -> SkillProtocol:
    """The protocol for ``skill``: the LLM's if it gives a well-formed one, else the template.

    The ask is counted in the ``protocol`` row of the writer's counts (if bound to any): used
    for a well-formed protocol, a fallback when the template stands in.
    """
    base = template_protocol(skill)
    if writer is None:
        return base
    prompt = (
        f"Write a protocol for the skill {skill.name}. Statistics: {base.summary} "
        f"Preconditions: {list(base.preconditions)}. Plan: {list(base.plan)}. "
        'Reply with JSON {"summary": str, "preconditions": [str], "plan": [str], '
        '"success_criteria": [str], "abort_criteria": [str]}.'
    )
    reply = ask_json(
        writer,
        [{"role": "user", "content": prompt}],
        function="contract",
        stage="protocol",
        accept=lambda r: _protocol_fields(r) is not None,
    )
    fields = _protocol_fields(reply) if reply is not None else None
    if fields is None:
        return base
    return SkillProtocol(expected_duration=base.expected_duration, source="llm", **fields)
