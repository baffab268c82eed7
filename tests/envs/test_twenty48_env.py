"""Tests of the Gymnasium 2048 env (cosplay/2048-v0): contract, scenarios, text, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_envs.core import ScenarioError
from cosplay_envs.twenty48 import rules
from cosplay_envs.twenty48.env import EFFECT_KEYS, TwentyFortyEightEnv

#: The effect keys that describe the board a slide leaves (rules.board_shape's order).
SHAPE = EFFECT_KEYS[3:]

GRID = [[2, 2, 0, 4], [0, 4, 4, 4], [2, 0, 2, 8], [2, 8, 0, 8]]
# Up leaves 4 2 4 8 / 2 4 2 16 / . 8 . . / . . . .: the 16 off the corners, only row 3 and
# columns 0 and 2 in order, no equal neighbours. Right leaves every line in order with the 16
# in the bottom-right corner and four pairs (4 4 in row 0, 4 4 4 in column 2, 8 8 in column 3).
GRID_TEXT = """\
2048 board (tile values, . = empty):
      2      2      .      4
      .      4      4      4
      2      .      2      8
      2      8      .      8
Score: 100
Max tile: 8
Empty cells: 4
Moves (what each slide does and leaves, before the new tile):
  up: merges 3, +28 points, 7 empty, corner 0, 3 ordered, 0 pairs
  right: merges 4, +32 points, 8 empty, corner 1, 8 ordered, 4 pairs
  down: merges 3, +28 points, 7 empty, corner 1, 5 ordered, 1 pairs
  left: merges 4, +32 points, 8 empty, corner 0, 5 ordered, 2 pairs
Legal moves: up, right, down, left"""
# Only "left" (merging the 2s) and "right" are legal; after "left" the board is full and
# dead whichever tile spawns in the top-right corner (its neighbours are 16 and 32).
ONE_FROM_DEATH = [[2, 2, 8, 16], [8, 16, 64, 32], [16, 64, 128, 256], [64, 128, 512, 1024]]
DEAD = [[2, 4, 2, 4], [4, 2, 4, 2], [2, 4, 2, 4], [4, 2, 4, 2]]


def scenario(board: list[list[int]], **extra: object) -> dict[str, object]:
    return {"state": {"board": board, **extra}}


def test_check_env_without_warnings() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("cosplay/2048-v0").unwrapped)
        check_env(gym.make("cosplay/2048-v0", render_mode="ansi", text=False).unwrapped)
        env = gym.make("cosplay/2048-v0")  # passive checker + TimeLimit + order enforcing
        env.reset(seed=0)
        for _ in range(50):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()


def test_registration_caps_at_200_steps() -> None:
    env = gym.make("cosplay/2048-v0")
    assert env.spec is not None and env.spec.max_episode_steps == 200
    env = gym.make("cosplay/2048-v0", max_episode_steps=3)
    obs, _ = env.reset(seed=0)
    flags = []
    for _ in range(3):
        action = int(np.flatnonzero(obs["action_mask"])[0])
        obs, _, terminated, truncated, _ = env.step(action)
        flags.append((terminated, truncated))
    assert flags == [(False, False), (False, False), (False, True)]


def test_reset_observation_and_info() -> None:
    env = TwentyFortyEightEnv()
    obs, info = env.reset(seed=11)
    assert obs in env.observation_space
    grid = obs["observation"]
    assert grid.dtype == np.uint8 and grid.shape == (4, 4) and grid.flags.writeable
    assert np.count_nonzero(grid) == 2 and set(grid[grid > 0].tolist()) <= {1, 2}
    assert info["score"] == 0 and info["moves"] == 0 and info["illegal_moves"] == 0
    assert info["empty_cells"] == 14
    json.dumps(info)  # JSON-safe


def test_scenario_text_and_predicates() -> None:
    env = TwentyFortyEightEnv(render_mode="ansi")
    obs, info = env.reset(options=scenario(GRID, score=100))
    assert obs["text"] == GRID_TEXT
    assert env.render() == GRID_TEXT
    assert obs["observation"].tolist() == [[1, 1, 0, 2], [0, 2, 2, 2], [1, 0, 1, 3], [1, 3, 0, 3]]
    assert obs["action_mask"].tolist() == [1, 1, 1, 1]
    assert info["valid_actions"] == ["up", "right", "down", "left"]
    assert info["score"] == 100
    assert info["predicates"] == {
        "max_tile": 8,
        "max_tile_in_corner": True,
        "empty_cells": 4,
        "empty_bucket": "medium",
        "merges_available": True,
        "legal_moves": 4,
        "can_up": True,
        "can_right": True,
        "can_down": True,
        "can_left": True,
        "game_over": False,
    }


def test_action_effects_of_two_merging_pairs() -> None:
    # Left and right merge 2+2 and 4+4 in row 0 (+4 +8); nothing can move up.
    board = [[2, 2, 4, 4], [8, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]
    env = TwentyFortyEightEnv()
    obs, info = env.reset(options=scenario(board))
    assert info["valid_actions"] == ["right", "down", "left"]
    # The shapes left (corner, ordered, pairs) are worked out in test_twenty48.py.
    shape = {"right": (1, 8, 1), "down": (1, 7, 1), "left": (0, 6, 0)}
    assert info["action_effects"] == {
        name: {"merges": m, "score": s, "empty": e, **dict(zip(SHAPE, shape[name], strict=True))}
        for name, m, s, e in (("right", 2, 12, 13), ("down", 0, 0, 11), ("left", 2, 12, 13))
    }
    assert list(info["action_effects"]) == info["valid_actions"]
    moves = obs["text"].split("before the new tile):\n", 1)[1].splitlines()[:4]
    assert moves == [
        "  up: illegal (the board would not change)",
        "  right: merges 2, +12 points, 13 empty, corner 1, 8 ordered, 1 pairs",
        "  down: merges 0, +0 points, 11 empty, corner 1, 7 ordered, 1 pairs",
        "  left: merges 2, +12 points, 13 empty, corner 0, 6 ordered, 0 pairs",
    ]
    _, reward, _, _, after = env.step(3)
    assert reward == 12 and after["empty_cells"] == 13 - 1  # the spawn fills one of the 13


def test_action_effects_leave_out_illegal_moves() -> None:
    board = [[2, 4, 8, 16], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]
    _, info = TwentyFortyEightEnv().reset(options=scenario(board))
    # Down leaves . . . . (x3) / 2 4 8 16: 16 in a corner, every line in order, no pairs.
    assert info["action_effects"] == {
        "down": {"merges": 0, "score": 0, "empty": 12, "corner": 1, "ordered": 8, "pairs": 0}
    }
    _, info = TwentyFortyEightEnv().reset(options=scenario(DEAD))
    assert info["valid_actions"] == [] and info["action_effects"] == {}


def test_action_effects_follow_the_rules_on_random_play() -> None:
    """Keys are valid_actions in order; values are what rules.move does to the board."""
    env = TwentyFortyEightEnv(text=False)
    obs, info = env.reset(seed=21)
    rng = np.random.default_rng(21)
    for _ in range(400):
        effects = info["action_effects"]
        assert list(effects) == info["valid_actions"]
        board = tuple(obs["observation"].reshape(-1).tolist())
        for name, effect in effects.items():
            after, score, changed = rules.move(board, rules.DIRECTIONS.index(name))
            tiles_merged = after.count(0) - board.count(0)  # a merge makes one tile of two
            shape = dict(zip(SHAPE, rules.board_shape(after), strict=True))
            assert changed and effect == {"merges": tiles_merged, "score": score,
                                          "empty": after.count(0), **shape}  # fmt: skip
            assert tuple(effect) == EFFECT_KEYS
            assert all(type(v) is int for v in effect.values())
        json.dumps(info)
        legal = np.flatnonzero(obs["action_mask"])
        if not legal.size:
            obs, info = env.reset()
            continue
        obs, _, _, _, info = env.step(int(rng.choice(legal)))


def test_legal_move_scores_and_spawns_one_tile() -> None:
    env = TwentyFortyEightEnv()
    env.reset(seed=5, options=scenario(GRID, score=100))
    obs, reward, terminated, truncated, info = env.step(3)  # left: 4 + 8 + 4 + 16
    assert (reward, terminated, truncated) == (32, False, False)
    assert info["score"] == 132 and info["step_score"] == 32 and info["moves"] == 1
    slid = np.array([[2, 2, 0, 0], [3, 2, 0, 0], [2, 3, 0, 0], [1, 4, 0, 0]], dtype=np.uint8)
    new = obs["observation"].astype(int) - slid
    assert np.count_nonzero(new) == 1  # exactly one spawned tile, on a formerly empty cell
    r, c = np.argwhere(new)[0]
    assert slid[r, c] == 0 and new[r, c] in (1, 2)
    assert "illegal_reason" not in info


def test_illegal_move_is_a_counted_noop() -> None:
    env = TwentyFortyEightEnv()
    board = [[2, 4, 8, 16], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]
    obs0, info0 = env.reset(seed=1, options=scenario(board))
    assert obs0["action_mask"].tolist() == [0, 0, 1, 0] and info0["valid_actions"] == ["down"]
    state = env.np_random.bit_generator.state
    obs, reward, terminated, truncated, info = env.step(3)
    assert (reward, terminated, truncated) == (0, False, False)
    assert np.array_equal(obs["observation"], obs0["observation"])
    assert obs["text"] == obs0["text"]
    assert info["illegal_moves"] == 1 and info["moves"] == 0 and info["score"] == 0
    assert info["illegal_reason"] == "moving left would not change the board"
    assert env.np_random.bit_generator.state == state  # nothing was spawned
    _, _, _, _, info = env.step(0)
    assert info["illegal_moves"] == 2


def test_game_over_terminates() -> None:
    env = TwentyFortyEightEnv()
    obs, info = env.reset(seed=0, options=scenario(ONE_FROM_DEATH))
    assert info["valid_actions"] == ["right", "left"]
    obs, reward, terminated, _, info = env.step(3)
    assert reward == 4 and terminated
    assert obs["action_mask"].tolist() == [0, 0, 0, 0]
    assert info["valid_actions"] == [] and info["predicates"]["game_over"]
    assert info["predicates"]["empty_bucket"] == "none"
    assert obs["text"].endswith("Legal moves: none (game over)")
    obs, info = env.reset(options=scenario(DEAD))
    assert info["predicates"]["game_over"] and not info["predicates"]["merges_available"]
    _, reward, terminated, _, info = env.step(0)
    assert reward == 0 and terminated and "illegal_reason" in info


def test_text_off_leaves_text_empty() -> None:
    env = TwentyFortyEightEnv(text=False)
    obs, _ = env.reset(seed=3)
    assert obs["text"] == "" and obs in env.observation_space
    obs, *_ = env.step(int(np.flatnonzero(obs["action_mask"])[0]))
    assert obs["text"] == ""


def test_observations_stay_in_space_over_long_play() -> None:
    env = TwentyFortyEightEnv()
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for _ in range(400):
        action = int(rng.choice(np.flatnonzero(obs["action_mask"])))
        obs, _, terminated, _, info = env.step(action)
        assert obs in env.observation_space
        assert obs["text"].count("\n") == 13
        predicates = info["predicates"]
        assert obs["action_mask"].tolist() == [
            int(predicates[f"can_{d}"]) for d in ("up", "right", "down", "left")
        ]
        if terminated:
            obs, _ = env.reset()


@pytest.mark.parametrize(
    ("state", "field"),
    [
        ({}, "board"),
        ({"board": [[2, 2], [2, 2]]}, "board"),
        ({"board": [[3, 0, 0, 0]] + [[0] * 4] * 3}, "board"),
        ({"board": [[1 << 18, 0, 0, 0]] + [[0] * 4] * 3}, "board"),
        ({"board": [["2", 0, 0, 0]] + [[0] * 4] * 3}, "board"),
        ({"board": [[0] * 4] * 4, "score": -1}, "score"),
        ({"board": [[0] * 4] * 4, "score": True}, "score"),
        ({"board": [[0] * 4] * 4, "score": "5"}, "score"),
        ({"board": [[0] * 4] * 4, "scor": 5}, "scor"),  # a misspelt field is not ignored
    ],
)
def test_malformed_scenarios_name_the_field(state: dict[str, object], field: str) -> None:
    with pytest.raises(ScenarioError, match=f"'{field}'"):
        TwentyFortyEightEnv().reset(options={"state": state})


def test_scenario_state_must_be_a_dict() -> None:
    with pytest.raises(ScenarioError, match="dict"):
        TwentyFortyEightEnv().reset(options={"state": [1, 2]})


@pytest.mark.parametrize("action", [4, -1, 1.5, "up", None, True])
def test_out_of_space_actions_raise(action: object) -> None:
    env = TwentyFortyEightEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_numpy_action_ids_are_accepted() -> None:
    env = TwentyFortyEightEnv()
    env.reset(seed=0, options=scenario(GRID))
    _, reward, *_ = env.step(np.int64(3))
    assert reward == 32


def test_bad_render_mode() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        TwentyFortyEightEnv(render_mode="human")
    assert TwentyFortyEightEnv().render() is None


TRAJECTORY = """
import hashlib, json
import gymnasium as gym
import numpy as np
import cosplay_envs
env = gym.make("cosplay/2048-v0")
obs, info = env.reset(seed=1234)
h = hashlib.sha256()
rng = np.random.default_rng(0)
for _ in range(300):
    a = int(rng.integers(4))
    obs, r, te, tr, info = env.step(a)
    h.update(obs["observation"].tobytes() + obs["text"].encode() + obs["action_mask"].tobytes())
    h.update(json.dumps([r, te, tr, info], sort_keys=True).encode())
    if te or tr:
        obs, info = env.reset()
print(h.hexdigest())
"""


def test_determinism_across_processes() -> None:
    runs = [
        subprocess.run(
            [sys.executable, "-c", TRAJECTORY], capture_output=True, text=True, check=True
        ).stdout
        for _ in range(2)
    ]
    assert runs[0] == runs[1] and len(runs[0].strip()) == 64


def test_same_seed_same_game_different_seed_different_game() -> None:
    def play(seed: int) -> list[object]:
        env = TwentyFortyEightEnv()
        obs, _ = env.reset(seed=seed)
        out: list[object] = [obs["observation"].tolist()]
        for step in range(60):
            obs, reward, terminated, _, _ = env.step(step % 4)
            out.append((obs["observation"].tolist(), reward))
            if terminated:
                break
        return out

    assert play(8) == play(8)
    assert play(8) != play(9)


def test_env_card_text_example_is_real_output() -> None:
    board = [[2, 4, 8, 16], [0, 2, 8, 16], [0, 0, 2, 4], [0, 0, 0, 2]]
    obs, _ = TwentyFortyEightEnv().reset(options=scenario(board, score=60))
    card = TwentyFortyEightEnv.__doc__ or ""
    # Python 3.13 strips the common indentation of docstrings; the example is a 4-space block.
    indent = "    " if sys.version_info >= (3, 13) else "        "
    assert "\n".join(indent + line for line in obs["text"].splitlines()) in card
