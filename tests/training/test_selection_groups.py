"""Same-prompt groups for the skill-retrieval adapter: one recorded selection per group."""

from __future__ import annotations

from typing import Any

import pytest

from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.skills.bank import EffectContract, Instance, Skill, SkillBank, SkillProtocol


def _bank() -> SkillBank:
    def make(sid: str, name: str, pre: tuple[str, ...], rets: tuple[float, ...]) -> Skill:
        protocol = SkillProtocol(f"{name} on the board", pre, ("Move",), (), (), 2, "template")
        instances = [Instance("e", 0, 2, r) for r in rets]
        return Skill(sid, name, "test", 1, protocol, EffectContract((), (), 5, 0.5),
                     instances=instances)  # fmt: skip

    skills = [
        make("S0001", "corner_keep", ("max_tile_in_corner",), (4.0, 8.0)),  # 3 per step
        make("S0002", "merge_now", ("merges_available",), (2.0,)),  # 1 per step
    ]
    return SkillBank(game="2048", skills={s.skill_id: s for s in skills}, next_id=3)


def test_the_bank_estimate_prices_return_fit_and_abort() -> None:
    from cosplay_agents.training.credit.rewards import skill_retrieval_reward
    from cosplay_agents.training.credit.selection_groups import estimated_retrieval_reward

    corner, merge = _bank().skills["S0001"], _bank().skills["S0002"]
    fits = {"max_tile_in_corner": True, "merges_available": False}
    # corner_keep: mean return 3 per step over its 2-step duration, precondition holds
    assert estimated_retrieval_reward(corner, fits, 0.4) == pytest.approx(
        skill_retrieval_reward(6.0, 2, 2, 1.0, confidence=0.4).total
    )
    # merge_now: the state contradicts its precondition -> no completion credit and an abort
    assert estimated_retrieval_reward(merge, fits, 0.4) == pytest.approx(
        skill_retrieval_reward(2.0, 2, 2, 0.0, aborted_precondition=True, confidence=0.4).total
    )


@pytest.mark.local
def test_each_selection_group_is_one_prompt_and_each_choice_is_priced() -> None:
    pytest.importorskip("torch")
    from cosplay_agents.decision.agent import SkillAgent
    from cosplay_agents.training.credit.groups import RecordedEpisode, format_penalised
    from cosplay_agents.training.credit.selection_groups import (
        estimated_retrieval_reward,
        selection_groups,
    )
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.grpo import GRPOTrainer, Sample
    from cosplay_agents.training.optim.grpo_config import GRPOConfig
    from cosplay_agents.training.rollout.chat import TrainerChatBackend
    from cosplay_agents.training.rollout.episodes import play_episodes, retrieval_reward_at

    bank = _bank()
    model = AdapterModel.from_pretrained("tiny", settings=LoraSettings(r=4, alpha=8))
    trainer = GRPOTrainer(model, GRPOConfig(group_size=4, max_new_tokens=16), seed=0)

    def agent(seed: int, k: int) -> SkillAgent:
        backend = TrainerChatBackend(trainer, max_prompt_tokens=2048)
        return SkillAgent(backend, "2048", bank=bank, skills="fixed", use_adapters=True,
                          seed=seed, max_tokens=16, history=0)  # fmt: skip

    (ep,) = play_episodes("2048", agent, [7], 6)
    recorded = [RecordedEpisode(7, ep.result.steps, [])]
    selections = [
        t
        for t, s in enumerate(ep.result.steps)
        if len(DecisionRecord.from_extras(s.extras).candidates) >= 2
    ]
    assert selections  # the bank's two skills were ranked at least once

    # The real tiny model's replies: every group is one recorded prompt.
    samples, report = selection_groups(trainer, "skill_retrieval", recorded, bank, 8, seed=0)
    assert report.groups == len(selections) and len(samples) == 4 * len(selections)
    by_group: dict[str, list[Sample]] = {}
    for s in samples:
        by_group.setdefault(s.group, []).append(s)
    assert all(len({tuple(m.prompt_ids) for m in ms}) == 1 for ms in by_group.values())

    # Scripted replies (each names one candidate, or none) price each choice by its rule.
    replies = ["SKILL: 1", "SKILL: 2", "no idea", "SKILL: 1"]

    class Scripted(GRPOTrainer):
        def sample(self, adapter: str, prompt_ids: Any, n: Any = None, group: str = "",
                   **_: Any) -> list[Sample]:  # fmt: skip
            tok = self.model.tokenizer
            return [Sample(list(prompt_ids), tok(r, add_special_tokens=False).input_ids,
                           [0.0] * len(tok(r).input_ids), group, adapter, 0)
                    for r in replies]  # fmt: skip

    scripted = Scripted(model, GRPOConfig(group_size=4, max_new_tokens=16), seed=0)
    samples, report = selection_groups(scripted, "skill_retrieval", recorded, bank, 1, seed=0)
    t = int(samples[0].group.rsplit("-", 1)[1])
    step = ep.result.steps[t]
    record = DecisionRecord.from_extras(step.extras)
    priced = []
    for k in (0, 1, None, 0):
        if k is None:
            priced.append(None)
            continue
        chosen = record.candidates[k]
        if chosen["skill"] == record.skill:
            priced.append(retrieval_reward_at(ep.result.steps, t, bank, {}))
        else:
            skill = bank.skills[str(chosen["skill"])]
            priced.append(
                estimated_retrieval_reward(skill, step.predicates, float(chosen["confidence"]))
            )
    assert report.unusable == 1
    assert [s.reward for s in samples] == pytest.approx(format_penalised(priced))
    assert priced[0] != priced[1]  # the followed choice is measured, the other estimated
