"""The skill-bank agent on real rollouts of the scripted baselines (2048, Candy Crush, Tetris)."""

from __future__ import annotations

import gymnasium as gym
import pytest

import cosplay_envs  # noqa: F401  (registers the games)
from cosplay_agents.baselines.candy import GreedyCascadePolicy
from cosplay_agents.baselines.tetris import DellacheriePolicy
from cosplay_agents.baselines.twenty48 import ExpectimaxPolicy
from cosplay_agents.core.trajectory import Step, Trajectory
from cosplay_agents.skills import SkillBankAgent, reusability, reusability_table

GAMES = {
    "2048": ("cosplay/2048-v0", lambda: ExpectimaxPolicy(seed=0, depth=1), 200),
    "candy": ("cosplay/Candy-v0", lambda: GreedyCascadePolicy(seed=0), 50),
    "tetris": ("cosplay/Tetris-v0", lambda: DellacheriePolicy(seed=0), 120),
}


def rollout(env_id: str, policy, seed: int, max_steps: int, game: str) -> Trajectory:
    """Play one episode and record it the way the harness does (predicates before the action)."""
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed)
    policy.reset(seed=seed)
    steps = []
    for t in range(max_steps):
        action = int(policy.act(obs, info))
        names = list(getattr(env.unwrapped, "action_names", []))
        name = names[action] if action < len(names) else str(action)
        before = dict(info["predicates"])
        obs, reward, terminated, truncated, info = env.step(action)
        steps.append(
            Step(t, "player", "", action, name, float(reward), before, terminated, truncated)
        )
        if terminated or truncated:
            break
    env.close()
    return Trajectory(
        f"{game}-{seed}",
        game,
        seed,
        {"player": "baseline"},
        steps,
        {"final_predicates": dict(info["predicates"])},
    )


@pytest.mark.slow
@pytest.mark.parametrize("game", sorted(GAMES))
def test_bank_from_baseline_rollouts_spans_episodes(game):
    env_id, make_policy, max_steps = GAMES[game]
    policy = make_policy()
    trajs = [rollout(env_id, policy, seed, max_steps, game) for seed in range(8)]
    agent = SkillBankAgent()
    agent.update(trajs[:4])
    agent.update(trajs)
    bank = agent.bank
    row = reusability(bank)
    print("\n" + reusability_table([bank]))
    active = bank.active_skills()
    assert len(active) >= 3, "too few skills discovered"
    assert max(len(s.episodes()) for s in active) >= 5
    assert all(len(s.episodes()) >= 2 for s in active)  # materialisation requires reuse
    # contracts were verified at >= 0.7 when written; unsupported skills (< 0.5 now) retire
    assert all(s.contract.clauses >= 1 and s.contract.pass_rate >= 0.5 for s in active)
    assert row["sub_episodes"] >= 2 * row["skills"]
