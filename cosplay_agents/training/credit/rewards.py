"""The five adapter rewards of the paper's Appendix D, as pure functions on plain data.

Every function takes numbers, strings and sets of literals (never another package's classes),
returns a :class:`Reward` whose ``terms`` record each weighted contribution (so a training log
shows *why* a completion scored what it did), and needs no LLM call. Weights are frozen
dataclasses with documented defaults; pass another instance to change them.

Literals follow :mod:`cosplay_agents.skills.effects`: ``"key"`` for a true boolean predicate,
``"key=value"`` otherwise, ``"key:up"`` / ``"key:down"`` for an integer trend; a *signed*
literal is ``"+lit"`` (added by a skill) or ``"-lit"`` (deleted by it), as in
``EffectContract.literals()``.

What was fixed relative to the reference code (see the project's reference notes): no constant
format bonus and no hash "fingerprint" term (both add reward without information), and the
retrieval confidence is the retriever's real score, not a constant 0.5.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass

from cosplay_agents.training.credit.contract_reward import (
    ContractInstance,
    ContractWeights,
    contract_reward,
)
from cosplay_agents.training.credit.reward_parts import (
    CuratorDecision,
    Reward,
    SegmentAssignment,
    literal_holds,
    number_citations,
    squash,
)

__all__ = [
    "ActionTakingWeights",
    "ContractInstance",
    "ContractWeights",
    "CuratorDecision",
    "CuratorWeights",
    "Reward",
    "SegmentAssignment",
    "SegmentationWeights",
    "SkillRetrievalWeights",
    "action_taking_reward",
    "contract_reward",
    "curator_reward",
    "literal_holds",
    "segmentation_reward",
    "skill_retrieval_reward",
]


# --------------------------------------------------------------------------- action taking


@dataclass(frozen=True)
class ActionTakingWeights:
    """Weights of the per-step action-taking reward ``r_env + follow_coef * r_follow + r_cost``.

    Attributes:
        follow_coef: ``lambda_f`` of equation (D.1); 0.1 in all the paper's experiments.
        new_effect_bonus: ``r_follow`` per contract literal satisfied for the first time.
        all_effects_bonus: extra ``r_follow`` on the step the whole contract becomes satisfied
            (paid once per skill activation).
        no_progress_penalty: ``r_follow`` of a step that satisfies nothing new while a skill
            with a non-empty contract is active.
        switch_cost: added (it is negative) on a step where the agent switched skill; frequent
            switching is the common early-training failure the paper names.
    """

    follow_coef: float = 0.1
    new_effect_bonus: float = 1.0
    all_effects_bonus: float = 3.0
    no_progress_penalty: float = -0.2
    switch_cost: float = -0.05


def action_taking_reward(
    env_reward: float,
    contract: Collection[str],
    satisfied_before: Collection[str],
    satisfied_after: Collection[str],
    *,
    switched: bool = False,
    weights: ActionTakingWeights = ActionTakingWeights(),  # noqa: B008 (frozen, shared)
) -> Reward:
    """Reward of one decision step of the action-taking adapter (Appendix D, eq. D.1).

    Args:
        env_reward: the environment's reward for the step.
        contract: the active skill's signed effect literals (empty: no active skill, so no
            shaping at all; the env reward alone then trains the adapter).
        satisfied_before: contract literals already satisfied before the step (since the
            skill started).
        satisfied_after: contract literals satisfied after the step.
        switched: the agent changed its active skill on this step.
        weights: the reward weights.
    """
    goal = set(contract)
    before, after = set(satisfied_before) & goal, set(satisfied_after) & goal
    follow = 0.0
    if goal:
        new = after - before
        follow += weights.new_effect_bonus * len(new)
        if after == goal and before != goal:
            follow += weights.all_effects_bonus
        if not new:
            follow += weights.no_progress_penalty
    return Reward.of(
        env=env_reward,
        follow=weights.follow_coef * follow,
        switch=weights.switch_cost if switched else 0.0,
    )


# --------------------------------------------------------------------------- skill retrieval


@dataclass(frozen=True)
class SkillRetrievalWeights:
    """Weights of the delayed skill-retrieval reward, paid when the chosen skill ends.

    Attributes:
        reward: weight of the per-step env reward during the skill, ``clip(R / (steps *
            reward_scale), -1, 1)``.
        efficiency: weight of ``min(1, expected_duration / steps)`` (finishing in the time
            the protocol expects, not dragging on).
        completion: weight of the fraction of the contract satisfied when the skill ended.
        abort: penalty weight when the skill was abandoned because a precondition was violated
            (the retriever chose a skill that did not apply).
        confidence: low weight on the retriever's own confidence in ``[0, 1]`` (a prior that
            keeps early, reward-free choices from being arbitrary).
        reward_scale: typical per-step reward magnitude of the game (2048 merges are worth
            tens of points, Tetris lines one), so the normalised reward is comparable.
    """

    reward: float = 0.40
    efficiency: float = 0.20
    completion: float = 0.25
    abort: float = 0.10
    confidence: float = 0.05
    reward_scale: float = 1.0


def skill_retrieval_reward(
    skill_return: float,
    steps: int,
    expected_duration: int,
    contract_fraction: float,
    *,
    aborted_precondition: bool = False,
    confidence: float = 0.0,
    weights: SkillRetrievalWeights = SkillRetrievalWeights(),  # noqa: B008
) -> Reward:
    """Reward of one skill choice, evaluated at the switch that ends it.

    Raises:
        ValueError: ``steps`` < 1, or a fraction outside ``[0, 1]``.
    """
    if steps < 1:
        raise ValueError(f"a skill lasts at least one step, got steps={steps}")
    for name, value in (("contract_fraction", contract_fraction), ("confidence", confidence)):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {value}")
    per_step = skill_return / (steps * weights.reward_scale)
    return Reward.of(
        reward=weights.reward * max(-1.0, min(1.0, per_step)),
        efficiency=weights.efficiency * min(1.0, max(expected_duration, 1) / steps),
        completion=weights.completion * contract_fraction,
        abort=-weights.abort if aborted_precondition else 0.0,
        confidence=weights.confidence * confidence,
    )


# --------------------------------------------------------------------------- segmentation


@dataclass(frozen=True)
class SegmentationWeights:
    """Weights of the segmentation reward (one decoded episode).

    Attributes:
        coverage: weight of the share of the episode's positive reward that falls in segments
            assigned to existing skills.
        value_match: weight of ``1 - mean |skill quality - segment importance|``.
        decode: weight of the squashed per-step Viterbi score (global consistency).
        margin: weight of the squashed per-step margin between the best and the runner-up
            decode (confident assignments).
        new_credit: share of coverage credit a segment labelled "new" earns (partial, so new
            behaviour is not forced onto existing skills, nor preferred to a real match).
    """

    coverage: float = 0.35
    value_match: float = 0.25
    decode: float = 0.20
    margin: float = 0.20
    new_credit: float = 0.5


def segmentation_reward(
    segments: Sequence[SegmentAssignment],
    decode_score: float,
    margin: float,
    *,
    weights: SegmentationWeights = SegmentationWeights(),  # noqa: B008
) -> Reward:
    """Reward of one segmentation of one episode.

    Args:
        segments: the decoded segments in order.
        decode_score: total Viterbi score of the decode (any scale; divided by the number of
            steps and squashed into ``(-1, 1)``).
        margin: score of the best decode minus the runner-up's (``>= 0``).
        weights: the reward weights.

    Raises:
        ValueError: no segments, or a negative margin.
    """
    if not segments:
        raise ValueError("a segmentation has at least one segment")
    if margin < 0:
        raise ValueError(f"margin is best minus runner-up, so >= 0; got {margin}")
    steps = sum(max(s.length, 1) for s in segments)
    positive = sum(max(s.reward, 0.0) for s in segments)
    if positive > 0:
        credit = sum(
            max(s.reward, 0.0) * (weights.new_credit if s.is_new else 1.0) for s in segments
        )
        coverage = credit / positive
    else:  # nothing to cover: score the share of steps explained by known skills instead
        coverage = sum(
            max(s.length, 1) * (weights.new_credit if s.is_new else 1.0) for s in segments
        )
        coverage /= steps
    top = max(max(s.reward, 0.0) for s in segments)
    gaps = [
        abs(s.quality - (max(s.reward, 0.0) / top if top > 0 else 0.0))
        for s in segments
        if not s.is_new
    ]
    value = 1.0 - sum(gaps) / len(gaps) if gaps else weights.new_credit
    return Reward.of(
        coverage=weights.coverage * coverage,
        value_match=weights.value_match * value,
        decode=weights.decode * squash(decode_score / steps),
        margin=weights.margin * squash(margin / steps),
    )


# --------------------------------------------------------------------------- curator


@dataclass(frozen=True)
class CuratorWeights:
    """Weights of the curator reward (one verdict on one proposed bank operation).

    Attributes:
        quality: weight of the quality-alignment term: ``+(2v - 1)`` for approving an operation
            of value ``v`` in ``[0, 1]``, ``-(2v - 1)`` for vetoing it, 0 for deferring (``v``
            is the resulting skill quality; for ``retire`` it is ``1 - quality``).
        exploration: weight of approving a *new* skill (``materialize``) with adequate evidence
            (+1) or vetoing one (-0.5): without it the curator learns to reject everything new.
        reasons: weight of the evidence term: share of the verdict's cited numbers that match
            the evidence shown (pass rate, quality, instance counts), minus fabricated ones.
        min_support: instances a new skill needs to count as well supported.
        min_pass_rate: contract pass rate a new skill needs to count as well supported.
        cite_target: matching citations for full evidence credit.
    """

    quality: float = 0.40
    exploration: float = 0.25
    reasons: float = 0.35
    min_support: int = 5
    min_pass_rate: float = 0.6
    cite_target: int = 2


def curator_reward(
    decision: CuratorDecision,
    *,
    weights: CuratorWeights = CuratorWeights(),  # noqa: B008
) -> Reward:
    """Reward of one curator verdict (approve / veto / defer) on one bank operation."""
    value = 1.0 - decision.quality if decision.operation == "retire" else decision.quality
    sign = {"approve": 1.0, "veto": -1.0, "defer": 0.0}[decision.verdict]
    explore = 0.0
    if decision.operation == "materialize":
        supported = (
            decision.support >= weights.min_support and decision.pass_rate >= weights.min_pass_rate
        )
        if supported and decision.verdict == "approve":
            explore = 1.0
        elif supported and decision.verdict == "veto":
            explore = -0.5
    matched, fabricated = number_citations(decision.reason, decision.evidence.values())
    cited = matched + fabricated
    evidence = min(1.0, matched / weights.cite_target) - (fabricated / cited if cited else 0.0)
    return Reward.of(
        quality=weights.quality * sign * (2.0 * value - 1.0),
        exploration=weights.exploration * explore,
        reasons=weights.reasons * evidence,
    )
