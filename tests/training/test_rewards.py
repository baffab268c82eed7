"""The five Appendix-D rewards on crafted inputs, with the values the documented weights imply."""

from __future__ import annotations

import pytest

from cosplay_agents.training.credit.reward_parts import (
    f1_score,
    literal_holds,
    number_citations,
    satisfied_effects,
    squash,
)
from cosplay_agents.training.credit.rewards import (
    ActionTakingWeights,
    ContractInstance,
    CuratorDecision,
    SegmentAssignment,
    action_taking_reward,
    contract_reward,
    curator_reward,
    segmentation_reward,
    skill_retrieval_reward,
)

CONTRACT = {"+merged", "+score:up", "-board_full"}


# ---------------------------------------------------------------- literals


def test_literal_holds_covers_every_form() -> None:
    start = {"merged": False, "score": 4, "board_full": True, "phase": "a"}
    now = {"merged": True, "score": 8, "board_full": False, "phase": "b"}
    assert literal_holds("+merged", start, now)
    assert literal_holds("+score:up", start, now)
    assert not literal_holds("+score:down", start, now)
    assert literal_holds("-board_full", start, now)
    assert literal_holds("+phase=b", start, now)
    assert literal_holds("-phase=a", start, now)
    assert not literal_holds("+phase=a", start, now)
    assert not literal_holds("+merged", now, now)  # already true at the start: not an effect
    with pytest.raises(ValueError, match="starts with"):
        literal_holds("merged", start, now)
    assert satisfied_effects(CONTRACT, start, now) == CONTRACT


def test_helpers() -> None:
    assert f1_score(set(), set()) == 1.0
    assert f1_score({"+a", "+b"}, {"+a"}) == pytest.approx(2 / 3)
    assert squash(0.0) == 0.0
    assert number_citations("pass 85% over 12 instances, quality 0.3", [0.85, 12, 0.7]) == (2, 1)
    assert number_citations("12 and 12 again", [12]) == (1, 1)  # credited once


# ---------------------------------------------------------------- action taking


def test_action_taking_new_predicate_bonus() -> None:
    r = action_taking_reward(2.0, CONTRACT, set(), {"+merged"})
    assert r.terms == {"env": 2.0, "follow": pytest.approx(0.1), "switch": 0.0}
    assert r.total == pytest.approx(2.1)


def test_action_taking_all_satisfied_is_larger() -> None:
    r = action_taking_reward(0.0, CONTRACT, {"+merged", "+score:up"}, CONTRACT)
    assert r.terms["follow"] == pytest.approx(0.1 * (1.0 + 3.0))
    once = action_taking_reward(0.0, CONTRACT, CONTRACT, CONTRACT)  # paid only once
    assert once.terms["follow"] == pytest.approx(0.1 * -0.2)


def test_action_taking_no_progress_penalty_and_switch_cost() -> None:
    r = action_taking_reward(0.0, CONTRACT, {"+merged"}, {"+merged"}, switched=True)
    assert r.terms == {"env": 0.0, "follow": pytest.approx(-0.02), "switch": -0.05}
    assert r.total == pytest.approx(-0.07)


def test_action_taking_without_skill_is_env_reward() -> None:
    r = action_taking_reward(4.0, (), set(), set())
    assert r.total == 4.0
    custom = action_taking_reward(
        0.0, CONTRACT, set(), {"+merged"}, weights=ActionTakingWeights(follow_coef=1.0)
    )
    assert custom.total == pytest.approx(1.0)


def test_action_taking_ignores_literals_outside_contract() -> None:
    r = action_taking_reward(0.0, CONTRACT, set(), {"+unrelated"})
    assert r.terms["follow"] == pytest.approx(-0.02)


# ---------------------------------------------------------------- skill retrieval


def test_skill_retrieval_terms() -> None:
    r = skill_retrieval_reward(3.0, 6, 4, 0.5, confidence=0.8)
    assert r.terms == pytest.approx(
        {
            "reward": 0.40 * 0.5,
            "efficiency": 0.20 * 4 / 6,
            "completion": 0.25 * 0.5,
            "abort": 0.0,
            "confidence": 0.05 * 0.8,
        }
    )


def test_skill_retrieval_clips_and_aborts() -> None:
    fast = skill_retrieval_reward(100.0, 2, 10, 1.0, aborted_precondition=True)
    assert fast.terms["reward"] == pytest.approx(0.40)  # clipped to 1
    assert fast.terms["efficiency"] == pytest.approx(0.20)  # min(1, ...)
    assert fast.terms["abort"] == pytest.approx(-0.10)
    bad = skill_retrieval_reward(-50.0, 5, 5, 0.0)
    assert bad.terms["reward"] == pytest.approx(-0.40)
    with pytest.raises(ValueError, match="at least one step"):
        skill_retrieval_reward(0.0, 0, 1, 0.0)
    with pytest.raises(ValueError, match="contract_fraction"):
        skill_retrieval_reward(0.0, 1, 1, 1.5)


def test_skill_retrieval_prefers_successful_efficient_skills() -> None:
    good = skill_retrieval_reward(4.0, 4, 4, 1.0, confidence=0.5)
    slow = skill_retrieval_reward(4.0, 16, 4, 0.25, confidence=0.5)
    assert good.total > slow.total


# ---------------------------------------------------------------- segmentation


def test_segmentation_coverage_and_new_partial_credit() -> None:
    known = [SegmentAssignment(6.0, 3, "s1", 1.0), SegmentAssignment(2.0, 1, "s2", 0.25)]
    r = segmentation_reward(known, decode_score=0.0, margin=0.0)
    assert r.terms["coverage"] == pytest.approx(0.35)
    # importance: 6/6 = 1 and 2/6 = 1/3; gaps 0 and |0.25 - 1/3|
    assert r.terms["value_match"] == pytest.approx(0.25 * (1 - (1 / 3 - 0.25) / 2))
    assert r.terms["decode"] == 0.0 and r.terms["margin"] == 0.0
    with_new = [SegmentAssignment(6.0, 3, "s1", 1.0), SegmentAssignment(2.0, 1, None)]
    r2 = segmentation_reward(with_new, decode_score=4.0, margin=2.0)
    assert r2.terms["coverage"] == pytest.approx(0.35 * (6 + 0.5 * 2) / 8)
    assert r2.terms["value_match"] == pytest.approx(0.25)
    assert r2.terms["decode"] == pytest.approx(0.20 * squash(1.0))
    assert r2.terms["margin"] == pytest.approx(0.20 * squash(0.5))


def test_segmentation_all_new_beats_nothing_but_not_a_match() -> None:
    new = segmentation_reward([SegmentAssignment(5.0, 4, None)], 0.0, 0.0)
    match = segmentation_reward([SegmentAssignment(5.0, 4, "s", 1.0)], 0.0, 0.0)
    assert 0 < new.total < match.total
    zero = segmentation_reward([SegmentAssignment(0.0, 4, "s", 0.0)], 0.0, 0.0)
    assert zero.terms["coverage"] == pytest.approx(0.35)  # no positive reward: step share
    with pytest.raises(ValueError, match="at least one segment"):
        segmentation_reward([], 0.0, 0.0)
    with pytest.raises(ValueError, match="margin"):
        segmentation_reward(new_segments := [SegmentAssignment(1.0, 1, None)], 0.0, -1.0)
    assert new_segments


# ---------------------------------------------------------------- contract


INSTANCES = [
    ContractInstance(frozenset({"+merged", "+score:up"}), 4.0),
    ContractInstance(frozenset({"+merged", "+score:up", "-board_full"}), 8.0),
    ContractInstance(frozenset({"+merged"}), 0.0),
]


def test_contract_without_holdout_exact_terms() -> None:
    r = contract_reward({"+merged", "+score:up"}, INSTANCES)
    f1 = (1.0 + 2 * 2 / 5 + 2 * 1 / 3) / 3
    assert r.terms["f1"] == pytest.approx(0.40 * f1)
    # consensus (>= 0.5): +merged, +score:up; no delete side in consensus -> only the add side
    assert r.terms["coverage"] == pytest.approx(0.20)
    assert r.terms["sparsity"] == pytest.approx(0.20)
    assert r.terms["specificity"] == pytest.approx(0.20)


def test_contract_penalises_generic_and_long_contracts() -> None:
    generic = contract_reward({"+merged"}, INSTANCES, background={"+merged": 0.9})
    assert generic.terms["specificity"] == pytest.approx(0.20 * 0.1)
    long = {f"+x{i}" for i in range(10)} | {"+merged"}
    assert contract_reward(long, INSTANCES).terms["sparsity"] == pytest.approx(0.20 / 4)
    assert contract_reward(set(), INSTANCES).total == pytest.approx(0.0)
    with pytest.raises(ValueError, match="at least one instance"):
        contract_reward({"+a"}, [])


def test_contract_with_holdout_is_reward_weighted() -> None:
    holdout = [
        ContractInstance(frozenset({"+merged", "+score:up"}), 9.0),  # passes, weight 10
        ContractInstance(frozenset({"+merged"}), 0.0),  # 1/2 < 0.7: fails, weight 1
    ]
    r = contract_reward({"+merged", "+score:up"}, INSTANCES, holdout=holdout)
    assert r.terms["holdout"] == pytest.approx(0.35 * 10 / 11)
    assert r.terms["precision"] == pytest.approx(0.15)
    assert r.terms["recall"] == pytest.approx(0.15)
    assert r.terms["alignment"] == pytest.approx(0.15 * 12 / 12)  # both rewarded ones pass
    narrow = contract_reward({"+merged"}, INSTANCES, holdout=holdout)
    assert narrow.terms["holdout"] == pytest.approx(0.35)
    assert narrow.terms["recall"] == pytest.approx(0.15 / 2)


# ---------------------------------------------------------------- curator


def test_curator_quality_alignment_signs() -> None:
    good = CuratorDecision("merge", "approve", quality=0.9)
    assert curator_reward(good).terms["quality"] == pytest.approx(0.40 * 0.8)
    veto = CuratorDecision("merge", "veto", quality=0.9)
    assert curator_reward(veto).terms["quality"] == pytest.approx(-0.40 * 0.8)
    retire_bad = CuratorDecision("retire", "approve", quality=0.1)
    assert curator_reward(retire_bad).terms["quality"] == pytest.approx(0.40 * 0.8)
    assert curator_reward(CuratorDecision("split", "defer", quality=0.9)).terms["quality"] == 0.0


def test_curator_exploration_for_supported_new_skills() -> None:
    ok = CuratorDecision("materialize", "approve", 0.5, support=6, pass_rate=0.8)
    assert curator_reward(ok).terms["exploration"] == pytest.approx(0.25)
    veto = CuratorDecision("materialize", "veto", 0.5, support=6, pass_rate=0.8)
    assert curator_reward(veto).terms["exploration"] == pytest.approx(-0.125)
    thin = CuratorDecision("materialize", "approve", 0.5, support=2, pass_rate=0.8)
    assert curator_reward(thin).terms["exploration"] == 0.0


def test_curator_rewards_cited_evidence_and_punishes_made_up_numbers() -> None:
    evidence = {"pass_rate": 0.82, "quality": 0.7, "instances": 9}
    cited = CuratorDecision(
        "merge", "approve", 0.7, reason="pass rate 82% on 9 instances", evidence=evidence
    )
    assert curator_reward(cited).terms["reasons"] == pytest.approx(0.35)
    made_up = CuratorDecision(
        "merge", "approve", 0.7, reason="pass rate 95% on 40 instances", evidence=evidence
    )
    assert curator_reward(made_up).terms["reasons"] == pytest.approx(-0.35)
    vague = CuratorDecision("merge", "approve", 0.7, reason="looks good", evidence=evidence)
    assert curator_reward(vague).terms["reasons"] == 0.0
    with pytest.raises(ValueError, match="verdict"):
        CuratorDecision("merge", "maybe", 0.5)
    with pytest.raises(ValueError, match="operation"):
        CuratorDecision("delete", "approve", 0.5)
