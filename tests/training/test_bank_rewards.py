"""Scoring the skill-bank agent's sampled groups (exact values from the reward functions)."""

from __future__ import annotations

import pytest

from cosplay_agents.core.replies import match_choice
from cosplay_agents.training.credit.bank_rewards import (
    INVALID_REWARD,
    score_contract,
    score_curator,
    score_segmentation,
)
from cosplay_agents.training.credit.reward_parts import CuratorDecision, SegmentAssignment
from cosplay_agents.training.credit.rewards import (
    ContractInstance,
    contract_reward,
    curator_reward,
    segmentation_reward,
)


def test_parse_option_follows_the_stage_rule() -> None:
    assert match_choice(' "S2". \nbecause', ["S1", "S2"]) == "S2"
    assert match_choice("S1 or S2", ["S1", "S2"]) is None


def test_segmentation_group_scores_each_label_and_invalid_replies() -> None:
    ctx = {
        "options": [{"label": "new", "score": 2.0}, {"label": "S9", "score": 1.5}],
        "reward": 4.0,
        "length": 2,
    }
    got = score_segmentation(["new", "S9", "??"], ctx, bank=None)
    new = segmentation_reward([SegmentAssignment(4.0, 2, None)], 2.0, 0.5).total
    other = segmentation_reward([SegmentAssignment(4.0, 2, None)], 1.5, 0.0).total
    assert got == [pytest.approx(new), pytest.approx(other), INVALID_REWARD]
    assert got[0] > got[1] > got[2]


def test_contract_group_holds_out_a_quarter_of_four_instances() -> None:
    inst = [{"effects": ["+a", "-b"], "reward": 1.0}] * 3 + [{"effects": ["+a"], "reward": 0.0}]
    got = score_contract(['{"add": ["a"], "delete": ["b"]}', "no json"], {"instances": inst})
    pool = [ContractInstance(frozenset(i["effects"]), i["reward"]) for i in inst]
    want = contract_reward({"+a", "-b"}, pool[:3], holdout=pool[3:]).total
    assert got == [pytest.approx(want), INVALID_REWARD]


def test_curator_group_rewards_approving_a_supported_new_skill() -> None:
    ctx = {"op": "materialise", "evidence": {"support": 6, "pass_rate": 0.9}, "skills": []}
    got = score_curator(["approve\npass rate 0.9, support 6", "veto", "hmm"], ctx, bank=None)
    ev = {"support": 6.0, "pass_rate": 0.9}
    approve = CuratorDecision(
        "materialize", "approve", 0.9, 6, 0.9, "approve\npass rate 0.9, support 6", ev
    )
    veto = CuratorDecision("materialize", "veto", 0.9, 6, 0.9, "veto", ev)
    assert got == [
        pytest.approx(curator_reward(approve).total),
        pytest.approx(curator_reward(veto).total),
        INVALID_REWARD,
    ]
    assert got[0] > got[1]
