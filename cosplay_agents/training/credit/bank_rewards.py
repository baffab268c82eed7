"""Scoring the skill-bank agent's sampled groups with the Appendix D reward functions.

Each :class:`~cosplay_agents.training.rollout.chat.SampledGroup` holds ``G`` completions of one
stage prompt and the numbers the stage passed (:mod:`cosplay_agents.skills.llm_hooks`'s
``context``). Every completion is parsed the way the stage parses its reply and scored with the
tested reward of :mod:`cosplay_agents.training.credit.rewards`:

* ``segmentation`` (segment label re-ranking): the chosen label becomes a
  :class:`~cosplay_agents.training.credit.reward_parts.SegmentAssignment` (``NEW`` -> new skill);
  the decode score is the chosen label's segment score and the margin its lead over the best
  other label (0 when it is not the best).
* ``contract`` (contract proposal): the JSON ``add`` / ``delete`` lists become signed literals
  scored against the skill's instances; with four or more instances the last quarter is held
  out and the held-out form of the reward is used.
* ``curator`` (approve / veto): the verdict and the reply as its reason, against the quality of
  the operation's result (see :func:`operation_quality`).

A reply the stage could not use scores :data:`INVALID_REWARD`, below every valid reward (each
reward is a weighted sum of terms in ``[-1, 1]`` with weights summing to at most 1).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from cosplay_agents.core.replies import match_choice, parse_json_object
from cosplay_agents.skills.segmentation import NEW
from cosplay_agents.training.credit.reward_parts import CuratorDecision, SegmentAssignment
from cosplay_agents.training.credit.rewards import (
    ContractInstance,
    contract_reward,
    curator_reward,
    segmentation_reward,
)

__all__ = [
    "INVALID_REWARD",
    "operation_quality",
    "score_contract",
    "score_curator",
    "score_group",
    "score_segmentation",
    "skill_quality",
]

#: Reward of a reply the stage cannot use (no option named, no JSON object).
INVALID_REWARD = -1.0

NEW_LABEL = NEW

_OPS = {"materialise": "materialize", "absorb": "merge"}


def skill_quality(pass_rate: float, support: int, min_support: int = 5) -> float:
    """Quality in ``[0, 1]``: the contract pass rate, discounted while support is thin."""
    return max(0.0, min(1.0, float(pass_rate))) * min(1.0, support / max(min_support, 1))


def score_segmentation(texts: Sequence[str], context: Mapping[str, Any], bank: Any) -> list[float]:
    """Rewards of re-ranking replies for one segment (see the module docstring)."""
    options = [(str(o["label"]), float(o["score"])) for o in context["options"]]
    labels = [label for label, _ in options]
    out = []
    for text in texts:
        label = match_choice(text, labels)
        if label is None:
            out.append(INVALID_REWARD)
            continue
        score = dict(options)[label]
        others = [s for lab, s in options if lab != label]
        margin = max(0.0, score - max(others)) if others else 0.0
        skill = bank.skills.get(label) if bank is not None and label != NEW_LABEL else None
        quality = skill_quality(skill.contract.pass_rate, len(skill.instances)) if skill else 0.0
        segment = SegmentAssignment(
            reward=float(context["reward"]),
            length=max(1, int(context["length"])),
            skill_id=None if label == NEW_LABEL or skill is None else label,
            quality=quality,
        )
        out.append(segmentation_reward([segment], score, margin).total)
    return out


def score_contract(texts: Sequence[str], context: Mapping[str, Any]) -> list[float]:
    """Rewards of contract proposals for one skill (see the module docstring)."""
    pool = [
        ContractInstance(frozenset(i["effects"]), float(i["reward"])) for i in context["instances"]
    ]
    if not pool:
        return [INVALID_REWARD] * len(texts)
    k = len(pool) // 4 if len(pool) >= 4 else 0
    train, held = (pool[:-k], pool[-k:]) if k else (pool, [])
    out = []
    for text in texts:
        reply = parse_json_object(text)
        if reply is None:
            out.append(INVALID_REWARD)
            continue
        predicted: set[str] = set()
        for sign, key in (("+", "add"), ("-", "delete")):
            items = reply.get(key, [])
            if isinstance(items, list):
                predicted |= {f"{sign}{x}" for x in items if isinstance(x, str) and x}
        out.append(contract_reward(predicted, train, holdout=held).total)
    return out


def operation_quality(
    op: str, evidence: Mapping[str, Any], bank: Any, skills: Sequence[str]
) -> tuple[float, int, float]:
    """``(quality, support, pass_rate)`` of what a bank operation yields.

    Materialise / split: the new skill's pass rate and support (split: the children's sizes);
    absorb / merge: the contract similarity that motivated it, with the instances involved;
    retire: the retired skill's own quality (the curator reward inverts it).
    """
    existing = [bank.skills[s] for s in skills if bank is not None and s in bank.skills]
    support = int(evidence.get("support", evidence.get("absorbed", 0)) or 0)
    if "sizes" in evidence:
        support = int(sum(evidence["sizes"]))
    pass_rate = float(
        evidence.get("pass_rate", existing[0].contract.pass_rate if existing else 0.0)
    )
    if op in ("merge", "absorb") and "jaccard" in evidence:
        return max(0.0, min(1.0, float(evidence["jaccard"]))), support, pass_rate
    if op == "retire" and existing:
        s = existing[0]
        return (
            skill_quality(s.contract.pass_rate, len(s.instances)),
            len(s.instances),
            s.contract.pass_rate,
        )
    return skill_quality(pass_rate, support), support, pass_rate


def score_curator(texts: Sequence[str], context: Mapping[str, Any], bank: Any) -> list[float]:
    """Rewards of approve / veto replies on one proposed operation."""
    raw_op = str(context["op"])
    op = _OPS.get(raw_op, raw_op)
    evidence = dict(context.get("evidence", {}))
    quality, support, pass_rate = operation_quality(op, evidence, bank, context.get("skills", []))
    numbers = {
        k: float(v)
        for k, v in evidence.items()
        if isinstance(v, int | float) and not isinstance(v, bool)
    }
    out = []
    for text in texts:
        verdict = match_choice(text, ["approve", "veto"])
        if verdict is None:
            out.append(INVALID_REWARD)
            continue
        decision = CuratorDecision(op, verdict, quality, support, pass_rate, text, numbers)
        out.append(curator_reward(decision).total)
    return out


def score_group(
    stage: str, texts: Sequence[str], context: Mapping[str, Any], bank: Any
) -> list[float]:
    """Dispatch on the stage (``segmentation``, ``contract``, ``curator``).

    Raises:
        KeyError: a stage with no reward function.
    """
    if stage == "segmentation":
        return score_segmentation(texts, context, bank)
    if stage == "contract":
        return score_contract(texts, context)
    if stage == "curator":
        return score_curator(texts, context, bank)
    raise KeyError(f"no reward for skill-bank stage {stage!r}")
