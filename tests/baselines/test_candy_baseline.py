"""The scripted Candy Crush baseline: exact simulated values, determinism, and beating random."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_agents.baselines import make_baseline
from cosplay_agents.baselines.candy import GreedyCascadePolicy
from cosplay_agents.core.policy import Policy, RandomPolicy
from cosplay_envs.candy import rules as candy

BASE = np.array([[(r + 2 * c) % 4 for c in range(8)] for r in range(8)], dtype=np.int64)


def board_with(cells: dict[tuple[int, int], int]) -> np.ndarray:
    board = BASE.copy()
    for (r, c), colour in cells.items():
        board[r, c] = colour
    return board


def observation(board: np.ndarray) -> dict:
    counts = candy.swap_clear_counts(board)
    return {
        "observation": board.astype(np.int8),
        "text": "",
        "action_mask": (counts > 0).astype(np.int8),
    }


def play_episode(policy: Policy, seed: int) -> float:
    env = gym.make("cosplay/Candy-v0", text=False)
    obs, info = env.reset(seed=seed)
    policy.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, info))
        total += reward
        done = terminated or truncated
    assert total == info["score"]
    return total


def test_values_are_the_certain_part_of_the_cascade() -> None:
    policy = GreedyCascadePolicy(seed=0)
    three = board_with({(0, 0): 1, (0, 1): 1})
    cascade = board_with({(2, 3): 1, (1, 0): 0, (1, 1): 0})
    assert policy.value(three, 2) == 3.0
    assert policy.value(three, 0) == 0.0
    assert policy.value(cascade, 11) == 6.0  # 3 at once + 3 from a known candy falling
    assert GreedyCascadePolicy(scoring="saga").value(cascade, 11) == 180.0


def test_act_prefers_the_cascade_over_an_equal_immediate_clear() -> None:
    board = board_with({(2, 3): 1, (1, 0): 0, (1, 1): 0})
    obs = observation(board)
    policy = GreedyCascadePolicy(seed=0)
    legal = np.flatnonzero(obs["action_mask"]).tolist()
    values = {a: policy.value(board, a) for a in legal}
    # every matching swap clears 3 at once; only action 11 sets off a known second wave
    assert {int(candy.swap_clear_counts(board)[a]) for a in legal} == {3}
    assert values.pop(11) == 6.0 and set(values.values()) == {3.0}
    assert policy.act(obs, {}) == 11


def test_deterministic_and_registered() -> None:
    env = gym.make("cosplay/Candy-v0")
    obs, info = env.reset(seed=4)
    assert GreedyCascadePolicy().act(obs, info) == GreedyCascadePolicy(seed=9).act(obs, info)
    policy = make_baseline("scripted", "cosplay/Candy-v0", seed=1)
    assert isinstance(policy, GreedyCascadePolicy) and policy.name == "scripted"
    assert isinstance(policy, Policy)


def test_monte_carlo_values_are_seeded() -> None:
    board = board_with({(2, 3): 1, (1, 0): 0, (1, 1): 0})
    a = GreedyCascadePolicy(seed=3, samples=8).value(board, 11)
    b = GreedyCascadePolicy(seed=3, samples=8).value(board, 11)
    assert a == b >= 6.0


def test_bad_options() -> None:
    with pytest.raises(ValueError, match="samples"):
        GreedyCascadePolicy(samples=-1)
    with pytest.raises(ValueError, match="scoring"):
        GreedyCascadePolicy(scoring="points")


def test_scripted_clearly_beats_random() -> None:
    seeds = range(5)
    scripted = [play_episode(GreedyCascadePolicy(seed=s), s) for s in seeds]
    random = [play_episode(RandomPolicy(seed=s), s) for s in seeds]
    assert all(s > r for s, r in zip(scripted, random, strict=True))
    assert np.mean(scripted) > 2 * np.mean(random)
