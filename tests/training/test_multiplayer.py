"""Avalon and Diplomacy co-evolution: self-play groups, seat rewards, fixed validation opponents."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from cosplay_agents.baselines import make_baseline
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.harness.games import game_spec
from cosplay_agents.training.credit.seat_groups import AECSnapshotRecorder, continuation_reward
from cosplay_agents.training.rollout.episodes import Episode, play_episodes
from cosplay_agents.training.run_config import CoevolveConfig
from cosplay_envs.core import restore_env


def _scripted(game: str, seed: int, env_kwargs: dict[str, Any] | None = None) -> Episode:
    (ep,) = play_episodes(
        game,
        lambda s, k: make_baseline("scripted", game, s),
        [seed],
        None,
        wrap=AECSnapshotRecorder,
        env_kwargs=env_kwargs,
    )
    return ep


def _fresh(game: str, env_kwargs: dict[str, Any] | None = None) -> Any:
    from cosplay_agents.harness.run.episode import make_env

    env = make_env(game_spec(game), None, env_kwargs or {})
    env.reset(seed=0)
    return env


def test_the_recorder_keeps_one_state_per_decision_and_replays_it() -> None:
    ep = _scripted("avalon", 3)
    steps = ep.result.steps
    assert len(ep.snapshots) == len(steps) and ep.trained == tuple(game_spec("avalon").seats)
    env = _fresh("avalon")
    for t in (0, len(steps) // 2, len(steps) - 1):
        restore_env(env, ep.snapshots[t])
        assert env.agent_selection == steps[t].agent  # the seat that decided there


@pytest.mark.parametrize(
    ("game", "env_kwargs"), [("avalon", None), ("diplomacy", {"max_phases": 1})]
)
def test_a_seats_continuation_reward_is_its_outcome(game: str, env_kwargs: Any) -> None:
    """From the last decision, the recorded action and the bots pay each seat what the game
    paid it: Avalon pays only the winning side at the end (1 each), and a one-phase
    Diplomacy pays each power its supply-centre share when the phase is adjudicated."""
    ep = _scripted(game, 5, env_kwargs)
    t = len(ep.result.steps) - 1
    last = ep.result.steps[t]
    env = _fresh(game, env_kwargs)
    for seat in game_spec(game).seats:
        restore_env(env, ep.snapshots[t])
        earned, _ = continuation_reward(env, game, seat, last.action, 200, 0)
        assert earned == pytest.approx(ep.result.returns[seat])
    if game == "avalon":
        assert sorted(ep.result.returns.values()) in ([0, 0, 0, 1, 1], [0, 0, 1, 1, 1])
    else:
        assert ep.result.returns["austria"] == pytest.approx(3 / 18)  # its 3 home centres


@pytest.mark.local
def test_self_play_groups_hold_each_seats_own_decisions() -> None:
    pytest.importorskip("torch")
    from cosplay_agents.decision.agent import SkillAgent
    from cosplay_agents.training.credit.seat_groups import SeatGroupConfig, seat_groups
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.grpo import GRPOTrainer
    from cosplay_agents.training.optim.grpo_config import GRPOConfig
    from cosplay_agents.training.rollout.chat import TrainerChatBackend, prompt_ids

    model = AdapterModel.from_pretrained("tiny", settings=LoraSettings(r=4, alpha=8))
    trainer = GRPOTrainer(model, GRPOConfig(group_size=2, max_new_tokens=12), seed=0)

    def agent(seed: int, k: int) -> SkillAgent:
        backend = TrainerChatBackend(trainer, max_prompt_tokens=4096)
        return SkillAgent(backend, "avalon", skills="none", use_adapters=True, seed=seed,
                          max_tokens=12, history=0)  # fmt: skip

    seats = game_spec("avalon").seats

    def against_bots(seed: int, k: int) -> tuple[dict[str, Any], list[str]]:
        mine = seats[2]
        policies = {s: agent(seed, k) if s == mine else
                    make_baseline("scripted", "avalon", derive_seed(seed, s))
                    for s in seats}  # fmt: skip
        return policies, [mine]

    self_play = play_episodes("avalon", agent, [11], 24, wrap=AECSnapshotRecorder)
    fixed = play_episodes("avalon", agent, [11], 24, wrap=AECSnapshotRecorder,
                          seats_for=against_bots)  # fmt: skip
    env = _fresh("avalon")
    config = SeatGroupConfig(states=40, lookahead=200)
    for eps, trained in ((self_play, set(seats)), (fixed, {seats[2]})):
        samples, report = seat_groups(trainer, "action_taking", "avalon", eps, env, {}, config,
                                      seed=0)  # fmt: skip
        steps = eps[0].result.steps
        candidates = [s for s in steps if s.agent in trained]
        assert report.groups == len(candidates) and len(samples) == 2 * len(candidates)
        seen = set()
        for sample in samples:
            _, seed, t, seat = sample.group.split("-")
            step = steps[int(t)]
            assert step.agent == seat and seat in trained
            record = DecisionRecord.from_extras(step.extras)
            assert sample.prompt_ids == prompt_ids(model.tokenizer, record.prompt, 0)
            seen.add(seat)
        assert seen == trained  # in self-play every seat's decisions train the one policy


@pytest.mark.local
def test_validation_plays_one_trained_seat_against_the_fixed_bots(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from cosplay_agents.decision.agent import SkillAgent
    from cosplay_agents.training.loop import _Run

    cfg = CoevolveConfig("avalon", tmp_path, model="tiny", max_steps=6)
    run = _Run(cfg, log=lambda line: None)
    seats = game_spec("avalon").seats
    episodes = run.evaluation_episodes([100_000, 100_001, 100_002], bank=None)
    for k, ep in enumerate(episodes):
        assert ep.trained == (seats[k % len(seats)],)
        policies = ep.seat_policies()
        learners = {s for s, p in policies.items() if isinstance(p, SkillAgent)}
        assert learners == set(ep.trained)  # every other seat is a scripted bot
        assert all(type(p).__module__.startswith("cosplay_agents.baselines")
                   for s, p in policies.items() if s not in learners)  # fmt: skip


def test_multiplayer_settings_are_checked_and_defaulted(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="single-player"):
        CoevolveConfig("2048", tmp_path, train_opponents="scripted")
    with pytest.raises(ValueError, match="need train_opponents"):
        CoevolveConfig("avalon", tmp_path, train_opponent_options={"llm": "fake"})
    avalon = CoevolveConfig("avalon", tmp_path)
    assert (avalon.lookahead, avalon.max_prompt_tokens) == (200, 3072)
    assert CoevolveConfig("diplomacy", tmp_path).max_prompt_tokens == 8192
    assert CoevolveConfig("2048", tmp_path).lookahead == 2
