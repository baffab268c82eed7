"""The contract reward of Appendix D: how well a proposed effect contract fits a skill's instances.

Kept apart from :mod:`cosplay_agents.training.credit.rewards` (which re-exports it) because it is
the one reward with two forms: without held-out instances it scores fit, sparsity and specificity;
with them, how the contract generalises to instances it was not written from.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass

from cosplay_agents.training.credit.reward_parts import Reward, f1_score

__all__ = ["ContractInstance", "ContractWeights", "contract_reward"]


@dataclass(frozen=True)
class ContractInstance:
    """One observed instance of a skill: its signed effect literals and its reward."""

    effects: frozenset[str]
    reward: float = 0.0


@dataclass(frozen=True)
class ContractWeights:
    """Weights of the contract reward.

    Without held-out instances: ``f1`` (mean F1 of the predicted literals against each
    instance's observed changes), ``coverage`` (recall of the consensus add *and* delete
    sides, averaged, so a contract that only lists additions loses half), ``sparsity``
    (``1 / (1 + excess)`` over ``target_literals``) and ``specificity`` (``1 - background
    frequency`` of each predicted literal: changes that happen everywhere say nothing).

    With held-out instances: ``holdout`` (reward-weighted pass rate on them), ``precision``
    and ``recall`` against the consensus of the training instances, and ``alignment`` (share
    of the training instances' positive reward earned where the contract passes).

    Attributes:
        consensus: frequency at which a literal counts as consensus (0.5 in co-evolution).
        pass_threshold: share of the contract's literals that must hold for an instance to
            pass (0.7, as the skill bank verifies).
        target_literals: contract length above which sparsity decays.
    """

    f1: float = 0.40
    coverage: float = 0.20
    sparsity: float = 0.20
    specificity: float = 0.20
    holdout: float = 0.35
    precision: float = 0.15
    recall: float = 0.15
    alignment: float = 0.15
    consensus: float = 0.5
    pass_threshold: float = 0.7
    target_literals: int = 8


def _consensus(instances: Sequence[ContractInstance], threshold: float) -> set[str]:
    counts: dict[str, int] = {}
    for inst in instances:
        for lit in inst.effects:
            counts[lit] = counts.get(lit, 0) + 1
    return {lit for lit, c in counts.items() if c / len(instances) >= threshold}


def _passes(predicted: set[str], inst: ContractInstance, threshold: float) -> bool:
    return bool(predicted) and len(predicted & inst.effects) / len(predicted) >= threshold


def contract_reward(
    predicted: Collection[str],
    instances: Sequence[ContractInstance],
    *,
    holdout: Sequence[ContractInstance] = (),
    background: Mapping[str, float] | None = None,
    weights: ContractWeights = ContractWeights(),  # noqa: B008
) -> Reward:
    """Reward of one predicted contract (signed literals) for one skill.

    Args:
        predicted: the contract the adapter wrote, as signed literals.
        instances: the skill's (training) instances.
        holdout: instances held out from contract learning; when given, the generalisation
            form of the reward is used.
        background: signed literal -> frequency of that change over all segments of the bank
            (for specificity; unknown literals count as 0).
        weights: the reward weights.

    Raises:
        ValueError: no instances.
    """
    if not instances:
        raise ValueError("a contract is scored against at least one instance")
    pred = set(predicted)
    consensus = _consensus(instances, weights.consensus)
    if holdout:
        total = sum(1.0 + max(h.reward, 0.0) for h in holdout)
        passed = sum(
            1.0 + max(h.reward, 0.0) for h in holdout if _passes(pred, h, weights.pass_threshold)
        )
        precision = len(pred & consensus) / len(pred) if pred else 0.0
        recall = len(pred & consensus) / len(consensus) if consensus else float(not pred)
        positive = sum(max(i.reward, 0.0) for i in instances)
        held = sum(
            max(i.reward, 0.0) for i in instances if _passes(pred, i, weights.pass_threshold)
        )
        return Reward.of(
            holdout=weights.holdout * passed / total,
            precision=weights.precision * precision,
            recall=weights.recall * recall,
            alignment=weights.alignment * (held / positive if positive > 0 else 0.0),
        )
    f1 = sum(f1_score(pred, i.effects) for i in instances) / len(instances)
    sides = []
    for sign in "+-":
        side = {lit for lit in consensus if lit.startswith(sign)}
        if side:
            sides.append(len(pred & side) / len(side))
    coverage = sum(sides) / len(sides) if sides else float(not pred)
    excess = max(0, len(pred) - weights.target_literals)
    freq = background or {}
    specificity = (
        sum(1.0 - min(1.0, max(0.0, freq.get(lit, 0.0))) for lit in pred) / len(pred)
        if pred
        else 0.0
    )
    return Reward.of(
        f1=weights.f1 * f1,
        coverage=weights.coverage * coverage,
        sparsity=weights.sparsity * (1.0 / (1.0 + excess) if pred else 0.0),
        specificity=weights.specificity * specificity,
    )
