"""Tests of the 2048 expectimax baseline: search correctness, heuristic tables, strength."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_agents.baselines import twenty48 as baseline
from cosplay_agents.baselines.twenty48 import ExpectimaxPolicy
from cosplay_agents.core.policy import Policy, RandomPolicy
from cosplay_envs.twenty48 import rules


def test_policy_protocol_and_name() -> None:
    policy = ExpectimaxPolicy(seed=3)
    assert isinstance(policy, Policy)
    assert ExpectimaxPolicy.name == "scripted"
    with pytest.raises(ValueError, match="depth"):
        ExpectimaxPolicy(depth=0)


def test_heuristic_table_matches_the_line_function() -> None:
    table = baseline._heuristic_table()
    for key in (0, 1, 0x1234, 0x4321, 0xFFFF, 0x1100, 0xABCD):
        line = ((key >> 12) & 15, (key >> 8) & 15, (key >> 4) & 15, key & 15)
        assert table[key] == baseline._line_heuristic(line)


def test_heuristic_prefers_order_and_space() -> None:
    h = baseline._line_heuristic
    assert h((4, 3, 2, 1)) > h((3, 4, 1, 2))  # monotone beats zig-zag
    assert h((2, 1, 0, 0)) > h((2, 1, 3, 1))  # empty cells are worth keeping
    assert h((3, 3, 0, 0)) > h((3, 2, 0, 0))  # a merge in hand is worth something


def test_evaluate_direct_path_for_huge_tiles_matches_lines() -> None:
    board = rules.from_values([[65536, 2, 0, 0], [4, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    rows = [board[i : i + 4] for i in (0, 4, 8, 12)]
    cols = [board[c::4] for c in range(4)]
    expected = sum(baseline._line_heuristic(line) for line in rows + cols)
    assert baseline.evaluate(board) == expected + baseline._CORNER_WEIGHT * 16
    assert ExpectimaxPolicy().best_move(board) in (1, 2)  # the only legal moves


def test_picks_the_only_legal_move_and_handles_a_dead_board() -> None:
    policy = ExpectimaxPolicy()
    only_down = rules.from_values([[2, 4, 8, 16], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    assert policy.best_move(only_down) == rules.DOWN
    dead = rules.from_values([[2, 4, 2, 4], [4, 2, 4, 2], [2, 4, 2, 4], [4, 2, 4, 2]])
    assert policy.best_move(dead) == 0


def test_avoids_the_move_that_loses() -> None:
    # Both legal moves merge the 2s. Left leaves a dead board whatever spawns; right leaves
    # [_, 4, 8, 16] on top, alive if the spawn is a 4 (p 0.1): the search must prefer it.
    board = rules.from_values(
        [[2, 2, 8, 16], [8, 16, 64, 32], [16, 64, 128, 256], [64, 128, 512, 1024]]
    )
    left, _, _ = rules.move(board, rules.LEFT)
    assert all(
        rules.is_game_over(rules.place(left, cell, e))
        for cell in rules.empty_cells(left)
        for e in (1, 2)
    )
    assert ExpectimaxPolicy().best_move(board) == rules.RIGHT


def test_act_reads_the_observation_and_is_deterministic() -> None:
    env = gym.make("cosplay/2048-v0")
    obs, info = env.reset(seed=21)
    a, b = ExpectimaxPolicy(seed=1), ExpectimaxPolicy(seed=2)
    for _ in range(20):
        action = a.act(obs, info)
        assert action == b.act(obs, info)
        assert obs["action_mask"][action] == 1
        obs, _, terminated, _, info = env.step(action)
        assert not terminated


def play(policy: Policy, seed: int) -> tuple[int, int]:
    env = gym.make("cosplay/2048-v0", text=False)
    obs, info = env.reset(seed=seed)
    policy.reset(seed=seed)
    while True:
        obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
        if terminated or truncated:
            return info["score"], info["max_tile"]


def test_scripted_clearly_beats_random() -> None:
    seeds = [0, 1, 2]
    scripted = [play(ExpectimaxPolicy(), s) for s in seeds]
    random = [play(RandomPolicy(seed=s), s) for s in seeds]
    scripted_mean = np.mean([score for score, _ in scripted])
    random_mean = np.mean([score for score, _ in random])
    assert min(score for score, _ in scripted) > max(score for score, _ in random)
    assert scripted_mean > 1.8 * random_mean
    assert all(tile >= 256 for _, tile in scripted)
