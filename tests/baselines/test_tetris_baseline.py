"""The scripted Tetris baseline: its features, and that it clearly beats random play."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_agents.baselines.tetris import DellacheriePolicy, placement_features
from cosplay_agents.core.policy import Policy, RandomPolicy
from cosplay_envs.tetris import rules


def test_policy_protocol_and_name() -> None:
    policy = DellacheriePolicy(seed=3)
    assert isinstance(policy, Policy) and DellacheriePolicy.name == "scripted"
    with pytest.raises(ValueError, match="6 numbers"):
        DellacheriePolicy(weights=[1.0, 2.0])


def test_features_of_a_known_placement() -> None:
    board = np.zeros((20, 10), dtype=np.uint8)
    board[19, :8] = 1  # bottom row open at columns 8 and 9
    board[18, 0] = 1
    heights = rules.column_heights(board)
    # O at column 8 fills the gap: one line, two of its cells eroded.
    features = placement_features(board, heights, 1, rules.action_id(0, 8))
    assert features is not None
    assert features.landing_height == 0.5  # box bottom on level 0, 2 rows tall
    assert features.eroded_cells == 1 * 2
    assert features.holes == 0
    # After the clear only row 19 = "#.......##" is left. Row transitions (walls filled): each
    # of the 19 empty rows has wall|empty and empty|wall; row 19 has # -> . and . -> #.
    assert features.row_transitions == 19 * 2 + 2
    # Column transitions (floor filled): every column changes once, from empty cells above to
    # its filled bottom cell (columns 0, 8, 9) or to the floor (columns 1-7).
    assert features.column_transitions == 10
    # Heights 1,0,0,0,0,0,0,0,1,1: no column is lower than both neighbours, so no wells.
    assert features.wells == 0
    assert placement_features(board, heights, 1, rules.action_id(1, 0)) is None


def test_well_and_hole_features() -> None:
    board = np.zeros((20, 10), dtype=np.uint8)
    board[17:, [0, 2]] = 1  # column 1 is a well 3 deep between two 3-tall columns
    heights = rules.column_heights(board)
    flat = placement_features(board, heights, 1, rules.action_id(0, 5))
    assert flat is not None and (flat.wells, flat.holes, flat.eroded_cells) == (1 + 2 + 3, 0, 0)
    # A flat I across columns 0-3 roofs the well (3 holes) and the empty column 3 (3 holes).
    roof = placement_features(board, heights, 0, rules.action_id(0, 0))
    assert roof is not None and roof.holes == 6 and roof.landing_height == 3.0
    assert roof.column_transitions == 10 + 2 + 2  # each roofed column adds two changes


def test_prefers_the_line_clear() -> None:
    env = gym.make("cosplay/Tetris-v0")
    board = [[0] * 10 for _ in range(19)] + [[1] * 6 + [0] * 4]
    state = {"board": board, "current": "I", "queue": list("OOOO")}
    obs, info = env.reset(seed=0, options={"state": state})
    action = DellacheriePolicy().act(obs, info)
    assert action == rules.action_id(0, 6)


def _play(policy: Policy, seed: int) -> tuple[float, int, int]:
    env = gym.make("cosplay/Tetris-v0", text=False)
    policy.reset(seed=seed)
    obs, info = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, info))
        total += reward
        steps += 1
        if terminated or truncated:
            return total, info["lines"], steps


def test_scripted_clearly_beats_random() -> None:
    seeds = (0, 1, 2)
    scripted = [_play(DellacheriePolicy(seed=s), s) for s in seeds]
    random = [_play(RandomPolicy(seed=s), s) for s in seeds]
    # The scripted policy survives the 200-step cap and clears nearly every possible line
    # (200 pieces x 4 cells = 80 rows at most); random play tops out within a few dozen pieces.
    assert all(steps == 200 and lines >= 70 for _, lines, steps in scripted)
    assert all(steps < 200 for *_, steps in random)
    assert min(score for score, *_ in scripted) > 10 * max(score for score, *_ in random)


def test_scripted_is_deterministic() -> None:
    assert _play(DellacheriePolicy(), 9) == _play(DellacheriePolicy(seed=123), 9)


def test_placement_values_are_what_act_ranks() -> None:
    env = gym.make("cosplay/Tetris-v0")
    board = [[0] * 10 for _ in range(17)] + [[1, 1, 0, 1, 1, 1, 0, 1, 1, 0]] * 3
    state = {"board": board, "current": "J", "queue": list("TSZL")}
    obs, info = env.reset(seed=0, options={"state": state})
    policy = DellacheriePolicy()
    piece = rules.piece_index("J")
    values = policy.placement_values(np.array(board, dtype=np.uint8), piece)
    assert [rules.ACTION_NAMES[a] for a in values] == info["valid_actions"]
    best = max(values, key=lambda a: (values[a], -a))
    assert policy.act(obs, info) == best
    heights = rules.column_heights(np.array(board, dtype=np.uint8))
    features = placement_features(np.array(board, dtype=np.uint8), heights, piece, best)
    assert features is not None and values[best] == float(features.as_array() @ policy.weights)
