"""Stage 4 of the skill-bank agent: maintain the bank.

Operations (COS-PLAY section 4.2, "Skill Bank Maintenance"):

* **materialise**: segments labelled "new" wait in the bank's buffer; similar ones are grouped
  (Jaccard similarity of their signed effects) and a group becomes a skill once it has enough
  support, spans enough episodes, is consistent, and yields a verified, non-empty contract
  that does not duplicate an existing skill;
* **refine**: done by contract learning (:mod:`cosplay_agents.skills.contracts`);
* **merge**: two active skills whose contracts are near-duplicates (Jaccard >= ``merge_jaccard``)
  become one; the better-supported skill keeps its id and absorbs the other's instances;
* **split**: a skill whose contract no longer verifies on its instances is divided into up to
  two children along its two largest consistent groups of instances;
* **retire**: a skill unused for ``retire_after`` updates, or whose contract fails on most of
  its instances and could not be split, stops labelling.

Every proposed mutation may be shown to a curator (an LLM through the chat-backend protocol),
which answers ``approve`` or ``veto``; a veto is logged and the bank left unchanged. A reply
that is neither (empty, or unparseable) counts as a veto too, logged as such. Every applied
mutation is logged with its evidence.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from cosplay_agents.skills.bank import Instance, Skill, SkillBank
from cosplay_agents.skills.contracts import ContractConfig, consensus, pass_rate, set_contract
from cosplay_agents.skills.llm_hooks import StageLLM, choose
from cosplay_agents.skills.protocol_text import skill_category, skill_name

__all__ = ["MaintenanceConfig", "Proposal", "cluster", "jaccard", "maintain"]


@dataclass(frozen=True)
class MaintenanceConfig:
    """Thresholds of bank maintenance.

    Attributes:
        cluster_similarity: Jaccard similarity for two new-skill segments to be grouped (0.5:
            they share most of their effects).
        min_support: segments a group needs to materialise (3, as for contracts).
        min_episodes: distinct episodes a group must span (2: a skill is reusable by
            definition; one episode's repetition may be a quirk of that board).
        min_consistency: mean similarity of a group's members to its contract (the reference's
            promotion bar 0.5).
        merge_jaccard: contract similarity at which two skills are duplicates (the reference's
            0.85).
        split_min_child: instances each child of a split needs (the reference's 3).
        split_child_pass: pass rate each child's contract needs (the reference's 0.8).
        retire_after: updates without a new instance after which a skill retires (3).
        retire_pass_rate: a skill whose contract verifies on fewer of its instances than this,
            and that could not be split, retires as unsupported (0.5: it is wrong more often
            than right).
        buffer_ttl: updates a buffered segment waits before it is dropped (5).
        max_buffer: cap on buffered segments, oldest dropped first.
    """

    cluster_similarity: float = 0.5
    min_support: int = 3
    min_episodes: int = 2
    min_consistency: float = 0.5
    merge_jaccard: float = 0.85
    split_min_child: int = 3
    split_child_pass: float = 0.8
    retire_after: int = 3
    retire_pass_rate: float = 0.5
    buffer_ttl: int = 5
    max_buffer: int = 5000


@dataclass
class Proposal:
    """A mutation awaiting the curator: operation, skills involved, why, and evidence."""

    op: str
    skills: tuple[str, ...]
    reason: str
    evidence: dict[str, Any] = field(default_factory=dict)


def jaccard(a: frozenset[str], b: frozenset[str]) -> float:
    """Jaccard similarity, 1 for two empty sets."""
    if not a and not b:
        return 1.0
    return len(a & b) / len(a | b)


def cluster(instances: Sequence[Instance], similarity: float) -> list[list[Instance]]:
    """Group instances by effect similarity, deterministically (largest groups first).

    Identical effect signatures are pooled first; then each signature, most frequent first
    (ties: the smaller, more general one first), joins the existing group whose seed signature
    is most similar (at least ``similarity``) or seeds a new group. Cost is
    O(signatures * groups), not O(instances^2).
    """
    by_sig: dict[frozenset[str], list[Instance]] = {}
    for inst in instances:
        by_sig.setdefault(inst.literals(), []).append(inst)
    order = sorted(by_sig, key=lambda s: (-len(by_sig[s]), len(s), sorted(s)))
    seeds: list[frozenset[str]] = []
    groups: list[list[Instance]] = []
    for sig in order:
        best, best_sim = -1, similarity
        for g, seed in enumerate(seeds):
            sim = jaccard(sig, seed)
            if sim >= best_sim and (best < 0 or sim > best_sim):
                best, best_sim = g, sim
        if best < 0:
            seeds.append(sig)
            groups.append(list(by_sig[sig]))
        else:
            groups[best].extend(by_sig[sig])
    for group in groups:
        group.sort(key=lambda i: i.key())
    groups.sort(key=lambda g: (-len(g), g[0].key()))
    return groups


def _approved(curator: StageLLM | None, bank: SkillBank, prop: Proposal) -> bool:
    """Whether ``prop`` may be applied: always without a curator, else only on ``approve``.

    A reply that is neither verdict (empty, declined by a group sampler, or unparseable) is
    a veto: the curator exists to stop mutations, so an answer it did not give must not let
    one through. It is logged as a veto saying the reply was unusable, and the ask is
    counted as a fallback in the curator's counts.
    """
    if curator is None:
        return True
    prompt = (
        f"Proposed skill-bank mutation: {prop.op} {list(prop.skills)}. Reason: {prop.reason}. "
        f"Evidence: {prop.evidence}. Answer approve or veto."
    )
    context = {
        "stage": "curator",
        "op": prop.op,
        "skills": list(prop.skills),
        "evidence": dict(prop.evidence),
    }
    messages = [{"role": "user", "content": prompt}]
    verdict = choose(curator, messages, ["approve", "veto"], function="curator", context=context)
    if verdict == "approve":
        return True
    if verdict == "veto":
        why = f"curator vetoed {prop.op}: {prop.reason}"
    else:
        why = f"curator reply unusable, treated as a veto of {prop.op}: {prop.reason}"
    bank.log("veto", prop.skills, why, **prop.evidence)
    return False


def _new_skill(bank: SkillBank, instances: list[Instance], ccfg: ContractConfig) -> Skill | None:
    contract = consensus(instances, ccfg)
    if contract is None or not contract.clauses or contract.pass_rate < ccfg.pass_threshold:
        return None
    skill = Skill(skill_id="", name=skill_name(contract), category="", contract=contract)
    skill.instances = sorted(instances, key=lambda i: i.key())
    skill.category = skill_category(skill)
    skill.created = skill.last_used = bank.updates
    return skill


def _register(bank: SkillBank, skill: Skill) -> Skill:
    skill.skill_id = bank.new_skill_id()
    bank.skills[skill.skill_id] = skill
    return skill


def maintain(
    bank: SkillBank,
    cfg: MaintenanceConfig,
    ccfg: ContractConfig,
    curator: StageLLM | None = None,
) -> dict[str, list[str]]:
    """Run materialise, merge, split and retire once; return op -> skill ids touched."""
    done: dict[str, list[str]] = {"materialise": [], "merge": [], "split": [], "retire": []}
    _materialise(bank, cfg, ccfg, curator, done)
    _merge(bank, cfg, ccfg, curator, done)
    _split(bank, cfg, ccfg, curator, done)
    _retire(bank, cfg, ccfg, curator, done)
    return done


def _materialise(
    bank: SkillBank,
    cfg: MaintenanceConfig,
    ccfg: ContractConfig,
    curator: StageLLM | None,
    done: dict[str, list[str]],
) -> None:
    """Turn consistent, well-supported groups of buffered segments into skills."""
    horizon = bank.updates - cfg.buffer_ttl
    bank.buffer = [i for i in bank.buffer if i.update > horizon][-cfg.max_buffer :]
    used: set[tuple[str, int, int]] = set()
    for group in cluster(bank.buffer, cfg.cluster_similarity):
        episodes = {i.episode_id.split("/")[0] for i in group}
        if len(group) < cfg.min_support or len(episodes) < cfg.min_episodes:
            continue
        skill = _new_skill(bank, group, ccfg)
        if skill is None:
            continue
        lits = skill.contract.literals()
        consistency = sum(jaccard(i.literals(), lits) for i in group) / len(group)
        if consistency < cfg.min_consistency:
            continue
        twin = next(
            (
                s
                for s in bank.active_skills()
                if jaccard(s.contract.literals(), lits) >= cfg.merge_jaccard
            ),
            None,
        )
        evidence = {
            "support": len(group),
            "episodes": len(episodes),
            "consistency": round(consistency, 6),
            "pass_rate": skill.contract.pass_rate,
            "contract": sorted(lits),
        }
        if twin is not None:
            prop = Proposal(
                "absorb", (twin.skill_id,), "new segments match an existing skill", evidence
            )
            if _approved(curator, bank, prop):
                twin.instances.extend(group)
                twin.last_used = bank.updates
                bank.log(prop.op, prop.skills, prop.reason, **evidence)
                used.update(i.key() for i in group)
            continue
        prop = Proposal("materialise", (), "buffered segments agree on their effects", evidence)
        if not _approved(curator, bank, prop):
            continue
        _register(bank, skill)
        bank.log("materialise", (skill.skill_id,), prop.reason, **evidence)
        done["materialise"].append(skill.skill_id)
        used.update(i.key() for i in group)
    bank.buffer = [i for i in bank.buffer if i.key() not in used]


def _merge(
    bank: SkillBank,
    cfg: MaintenanceConfig,
    ccfg: ContractConfig,
    curator: StageLLM | None,
    done: dict[str, list[str]],
) -> None:
    """Fold near-duplicate skills into the better-supported one."""
    active = bank.active_skills()
    index: dict[str, list[Skill]] = {}
    for s in active:
        for lit in s.contract.literals():
            index.setdefault(lit, []).append(s)
    for a in active:
        if not a.active:
            continue
        seen: set[str] = set()
        for lit in sorted(a.contract.literals()):
            for b in index.get(lit, []):
                if b.skill_id <= a.skill_id or b.skill_id in seen or not b.active:
                    continue
                seen.add(b.skill_id)
                sim = jaccard(a.contract.literals(), b.contract.literals())
                if sim < cfg.merge_jaccard:
                    continue
                keep, drop = (a, b) if len(a.instances) >= len(b.instances) else (b, a)
                evidence = {"jaccard": round(sim, 6), "absorbed": len(drop.instances)}
                prop = Proposal(
                    "merge", (keep.skill_id, drop.skill_id), "near-duplicate contracts", evidence
                )
                if not _approved(curator, bank, prop):
                    continue
                keep.instances.extend(drop.instances)
                keep.last_used = max(keep.last_used, drop.last_used)
                drop.instances = []
                drop.status, drop.parent = "merged", keep.skill_id
                learned = consensus(keep.instances, ccfg)
                if learned is not None and learned.pass_rate >= ccfg.pass_threshold:
                    set_contract(keep, learned, bank.updates, f"merged {drop.skill_id}")
                bank.log("merge", prop.skills, prop.reason, **evidence)
                done["merge"].append(drop.skill_id)
                if not a.active:
                    break
            if not a.active:
                break


def _split(
    bank: SkillBank,
    cfg: MaintenanceConfig,
    ccfg: ContractConfig,
    curator: StageLLM | None,
    done: dict[str, list[str]],
) -> None:
    """Divide skills whose contract no longer verifies on their own instances."""
    for skill in list(bank.active_skills()):
        rate = pass_rate(skill.contract, skill.instances, ccfg.literal_pass_fraction)
        if rate >= ccfg.pass_threshold or len(skill.instances) < 2 * cfg.split_min_child:
            continue
        children = []
        for group in cluster(skill.instances, cfg.cluster_similarity)[:2]:
            child = _new_skill(bank, group, ccfg) if len(group) >= cfg.split_min_child else None
            if child is not None and child.contract.pass_rate >= cfg.split_child_pass:
                children.append(child)
        if len(children) < 2:
            continue
        evidence = {
            "pass_rate": rate,
            "children": [sorted(c.contract.literals()) for c in children],
            "sizes": [len(c.instances) for c in children],
        }
        prop = Proposal("split", (skill.skill_id,), "contract fails on its instances", evidence)
        if not _approved(curator, bank, prop):
            continue
        kept = {i.key() for c in children for i in c.instances}
        bank.buffer.extend(i for i in skill.instances if i.key() not in kept)
        skill.status = "split"
        skill.instances = []
        ids = []
        for child in children:
            child.parent = skill.skill_id
            ids.append(_register(bank, child).skill_id)
        bank.log("split", (skill.skill_id, *ids), prop.reason, **evidence)
        done["split"].append(skill.skill_id)


def _retire(
    bank: SkillBank,
    cfg: MaintenanceConfig,
    ccfg: ContractConfig,
    curator: StageLLM | None,
    done: dict[str, list[str]],
) -> None:
    """Stop using skills that recent trajectories no longer exhibit or support."""
    for skill in list(bank.active_skills()):
        idle = bank.updates - skill.last_used
        rate = pass_rate(skill.contract, skill.instances, ccfg.literal_pass_fraction)
        if idle >= cfg.retire_after:
            reason = f"unused for {idle} updates"
        elif not skill.instances:
            reason = "no supporting instances"
        elif rate < cfg.retire_pass_rate and len(skill.instances) >= ccfg.min_support:
            reason = f"unsupported: contract verifies on {rate:.2f} of its instances"
        else:
            continue
        prop = Proposal("retire", (skill.skill_id,), reason, {"idle": idle})
        if _approved(curator, bank, prop):
            skill.status = "retired"
            bank.log("retire", prop.skills, reason, idle=idle, instances=len(skill.instances))
            done["retire"].append(skill.skill_id)
