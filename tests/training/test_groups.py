"""Same-prompt groups with per-decision credit, the format penalty and the bank's replay window."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.trajectory import Step, Trajectory, write_mcap
from cosplay_agents.decision.parsing import parse_choice
from cosplay_agents.training.credit.groups import format_penalised
from cosplay_agents.training.loop import replay_window, rollout_dir


def test_unusable_replies_sit_one_spread_below_the_worst_usable_one() -> None:
    assert format_penalised([3.0, None, 1.0]) == [3.0, 0.0, 1.0]  # spread max(1, std 1) = 1
    assert format_penalised([10.0, None, 2.0]) == [10.0, -2.0, 2.0]  # std 4
    assert format_penalised([5.0, 5.0, None]) == [5.0, 5.0, 4.0]  # a tie still ranks above
    assert format_penalised([None, None]) == [0.0, 0.0]  # no usable reply: no signal


def _traj(episode_id: str) -> Trajectory:
    return Trajectory(
        episode_id, "2048", 0, {"player": "m"}, [Step(0, "player", "", 0, "up", 0.0, {})]
    )


def test_the_bank_update_rereads_the_earlier_iterations_of_its_window(tmp_path: Path) -> None:
    for it in range(4):
        write_mcap(rollout_dir(tmp_path, it) / f"e{it}.mcap", _traj(f"e{it}"))
    assert [t.episode_id for t in replay_window(tmp_path, 3, 3)] == ["e1", "e2"]
    assert [t.episode_id for t in replay_window(tmp_path, 1, 3)] == ["e0"]  # the cold start
    assert replay_window(tmp_path, 3, 1) == []  # a window of one: this iteration only


@pytest.mark.local
def test_each_group_is_one_decision_and_each_reply_earns_its_own_step(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    import gymnasium as gym

    from cosplay_agents.decision.agent import SkillAgent
    from cosplay_agents.training.credit.groups import (
        GroupConfig,
        RecordedEpisode,
        SnapshotRecorder,
        state_groups,
    )
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.grpo import GRPOTrainer
    from cosplay_agents.training.optim.grpo_config import GRPOConfig
    from cosplay_agents.training.rollout.chat import TrainerChatBackend
    from cosplay_agents.training.rollout.episodes import play_episodes
    from cosplay_envs.core import restore_env

    model = AdapterModel.from_pretrained("tiny", settings=LoraSettings(r=4, alpha=8))
    trainer = GRPOTrainer(model, GRPOConfig(group_size=4, max_new_tokens=24), seed=0)

    def agent(seed: int, k: int) -> SkillAgent:
        backend = TrainerChatBackend(trainer, max_prompt_tokens=2048)
        return SkillAgent(backend, "2048", skills="none", use_adapters=True, seed=seed,
                          max_tokens=24, history=0)  # fmt: skip

    (ep,) = play_episodes("2048", agent, [7], 6, wrap=SnapshotRecorder)
    assert len(ep.snapshots) == len(ep.result.steps) == 6
    env = gym.make("cosplay/2048-v0", max_episode_steps=6)
    env.reset(seed=7)
    recorded = [RecordedEpisode(7, ep.result.steps, ep.snapshots)]
    samples, report = state_groups(
        trainer, "action_taking", recorded, env, {}, GroupConfig(states=6, lookahead=0), seed=1
    )
    assert report.groups == 6 and report.samples == len(samples) == 24
    groups: dict[str, list] = {}
    for s in samples:
        groups.setdefault(s.group, []).append(s)
    assert sorted(groups) == sorted(f"state-7-{t}" for t in range(6))
    check = gym.make("cosplay/2048-v0", max_episode_steps=6)
    check.reset(seed=7)
    tok = model.tokenizer
    for key, members in groups.items():
        t = int(key.rsplit("-", 1)[1])
        assert len({tuple(m.prompt_ids) for m in members}) == 1  # one prompt per group
        record = DecisionRecord.from_extras(ep.result.steps[t].extras)
        expected: list[float | None] = []
        for m in members:
            parsed = parse_choice(tok.decode(m.completion_ids, skip_special_tokens=True),
                                  record.options)  # fmt: skip
            if not parsed.ok:
                expected.append(None)
                continue
            restore_env(check, ep.snapshots[t])
            action = record.option_actions[int(parsed.index)]
            expected.append(float(check.step(action)[1]))  # this decision's own merge score
        assert [m.reward for m in members] == format_penalised(expected)
    # within a group the better step gets the larger advantage: credit is per decision
    advantages = {}
    for key, members in groups.items():
        r = np.array([m.reward for m in members])
        if r.std() > 0:
            advantages[key] = (r - r.mean()) / r.std()
            assert np.argmax(advantages[key]) == np.argmax(r)
