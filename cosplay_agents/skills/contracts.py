"""Stage 3 of the skill-bank agent: learn and verify effect contracts.

For a skill, the *consensus* contract keeps every added / deleted literal observed in at least
``min_frequency`` of its instances (infrequent effects are noise), at most ``max_literals`` of
them, most frequent first. *Verification* replays the contract against every instance: an
instance passes when at least ``literal_pass_fraction`` of the contract's literals were
observed in it, and the pass rate is the fraction of instances that pass. Only a contract whose
pass rate reaches ``pass_threshold`` is written to the bank; otherwise the old contract stays
and maintenance may split the skill.

An optional LLM summariser may propose extra literals; each is kept only if the statistics
support it (observed in at least ``llm_min_frequency`` of the instances) and the enriched
contract still verifies, so a hallucinated effect can never enter the bank.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

from cosplay_agents.skills.bank import EffectContract, Instance, Skill, SkillBank, VersionRecord
from cosplay_agents.skills.llm_hooks import StageLLM, ask_json, counts_of

__all__ = [
    "ContractConfig",
    "consensus",
    "instance_passes",
    "learn_contracts",
    "pass_rate",
    "set_contract",
]


@dataclass(frozen=True)
class ContractConfig:
    """Thresholds of contract learning and verification.

    Attributes:
        min_frequency: a literal enters the consensus if observed in at least this fraction of
            instances (0.6: most instances, between the reference's co-evolution 0.5 and its
            stricter 0.8 default, so one noisy instance in three does not erase an effect).
        min_support: instances needed before a contract is learned (3: two could agree by luck).
        max_literals: cap on the contract size (the reference's 50).
        literal_pass_fraction: share of the contract an instance must show to pass (0.7).
        pass_threshold: pass rate a contract needs to be written (0.7, the reference's bar).
        window: contracts are learned from the most recent ``window`` instances, so a skill can
            follow a drifting policy without being held to its oldest evidence.
        llm_min_frequency: observed frequency an LLM-proposed literal needs to be accepted.
    """

    min_frequency: float = 0.6
    min_support: int = 3
    max_literals: int = 50
    literal_pass_fraction: float = 0.7
    pass_threshold: float = 0.7
    window: int = 400
    llm_min_frequency: float = 0.4


def _recent(instances: Sequence[Instance], window: int) -> Sequence[Instance]:
    return instances[-window:] if window > 0 else instances


def consensus(instances: Sequence[Instance], cfg: ContractConfig) -> EffectContract | None:
    """The consensus contract of ``instances``, or ``None`` below ``min_support``."""
    pool = _recent(instances, cfg.window)
    if len(pool) < cfg.min_support:
        return None
    counts: Counter[str] = Counter()
    for inst in pool:
        counts.update(inst.literals())
    need = cfg.min_frequency * len(pool)
    kept = sorted((lit for lit, c in counts.items() if c >= need), key=lambda x: (-counts[x], x))
    kept = kept[: cfg.max_literals]
    contract = _from_literals(kept, len(pool))
    return replace(contract, pass_rate=pass_rate(contract, pool, cfg.literal_pass_fraction))


def _from_literals(lits: Iterable[str], support: int) -> EffectContract:
    lits = list(lits)
    add = tuple(sorted(x[1:] for x in lits if x.startswith("+")))
    delete = tuple(sorted(x[1:] for x in lits if x.startswith("-")))
    return EffectContract(add=add, delete=delete, support=support)


def instance_passes(contract: frozenset[str], observed: frozenset[str], fraction: float) -> bool:
    """Whether an instance with ``observed`` signed effects satisfies ``contract``."""
    if not contract:
        return True
    return len(contract & observed) >= fraction * len(contract) - 1e-9


def pass_rate(contract: EffectContract, instances: Sequence[Instance], fraction: float) -> float:
    """Fraction of ``instances`` on which ``contract`` verifies (0 for no instances)."""
    if not instances:
        return 0.0
    lits = contract.literals()
    passed = sum(instance_passes(lits, inst.literals(), fraction) for inst in instances)
    return round(passed / len(instances), 9)


def set_contract(skill: Skill, contract: EffectContract, update: int, reason: str) -> bool:
    """Install ``contract`` on ``skill``; bump the version if its literals changed.

    Returns whether the literals changed (a new version).
    """
    changed = contract.literals() != skill.contract.literals()
    if changed:
        skill.history.append(
            VersionRecord(
                version=skill.version,
                update=update,
                reason=reason,
                add=skill.contract.add,
                delete=skill.contract.delete,
                summary=skill.protocol.summary,
            )
        )
        skill.version += 1
    skill.contract = contract
    return changed


def learn_contracts(
    bank: SkillBank,
    skills: Iterable[Skill],
    cfg: ContractConfig,
    summariser: StageLLM | None = None,
) -> list[str]:
    """Relearn the contracts of ``skills``; return the ids whose contract was refined.

    Every refinement is logged in the bank's history with the old and new literals and the
    pass rate that justified it.
    """
    refined = []
    for skill in skills:
        pool = _recent(skill.instances, cfg.window)
        learned = consensus(pool, cfg)
        if learned is None:
            continue
        source = "consensus"
        if summariser is not None:
            enriched = _enrich(summariser, skill, learned, pool, cfg)
            if enriched is not None:
                learned, source = enriched, "consensus+llm"
        if learned.pass_rate < cfg.pass_threshold or not learned.clauses:
            # Keep the old contract but refresh its verification on the current evidence, so
            # maintenance sees a skill whose instances stopped agreeing.
            old = skill.contract
            skill.contract = replace(
                old,
                support=len(pool),
                pass_rate=pass_rate(old, pool, cfg.literal_pass_fraction),
            )
            continue
        before = sorted(skill.contract.literals())
        if set_contract(skill, learned, bank.updates, f"refine ({source})"):
            refined.append(skill.skill_id)
            bank.log(
                "refine",
                (skill.skill_id,),
                f"consensus effects changed ({source})",
                before=before,
                after=sorted(learned.literals()),
                pass_rate=learned.pass_rate,
                support=learned.support,
            )
    return refined


def _enrich(
    backend: StageLLM,
    skill: Skill,
    learned: EffectContract,
    pool: Sequence[Instance],
    cfg: ContractConfig,
) -> EffectContract | None:
    """Add LLM-proposed literals the statistics support; ``None`` if nothing usable came back."""
    counts: Counter[str] = Counter()
    for inst in pool:
        counts.update(inst.literals())
    observed = ", ".join(f"{lit} ({c}/{len(pool)})" for lit, c in counts.most_common(30))
    prompt = (
        f"Skill {skill.name}. Observed effects with frequencies: {observed}.\n"
        f"Current contract: {sorted(learned.literals())}.\n"
        'Reply with JSON {"add": [...], "delete": [...]} listing the effects this skill '
        "reliably produces (literal names without the +/- sign)."
    )
    context = {
        "stage": "contract",
        "skill": skill.skill_id,
        "instances": [{"effects": sorted(i.literals()), "reward": i.ret} for i in pool],
        "current": sorted(learned.literals()),
    }
    messages = [{"role": "user", "content": prompt}]
    reply = ask_json(backend, messages, function="contract", context=context)
    if reply is None:
        return None
    current = learned.literals()
    offered: set[str] = set()  # proposed literals beyond the consensus
    malformed = 0
    proposed = set(current)
    for sign, key in (("+", "add"), ("-", "delete")):
        items = reply.get(key, [])
        if not isinstance(items, list):
            continue
        for item in items:
            if not isinstance(item, str):
                malformed += 1
                continue
            lit = f"{sign}{item}"
            if lit not in current:
                offered.add(lit)
            if counts[lit] >= cfg.llm_min_frequency * len(pool):
                proposed.add(lit)
    enriched: EffectContract | None = None
    if proposed != set(current):
        ranked = sorted(proposed, key=lambda x: (-counts[x], x))[: cfg.max_literals]
        enriched = _from_literals(ranked, len(pool))
        enriched = replace(enriched, pass_rate=pass_rate(enriched, pool, cfg.literal_pass_fraction))
        if enriched.pass_rate < cfg.pass_threshold:
            enriched = None
    tally = counts_of(backend)
    if tally is not None:
        accepted = len(offered & enriched.literals()) if enriched is not None else 0
        tally.literals_accepted += accepted
        tally.literals_rejected += len(offered) - accepted + malformed
    return enriched
