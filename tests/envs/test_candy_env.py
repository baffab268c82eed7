"""Env tests for cosplay/Candy-v0: contract, scenarios, bad input, determinism."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_envs.candy import rules as candy
from cosplay_envs.candy.env import CandyCrushEnv
from cosplay_envs.core import ScenarioError

# the planted boards of the rules tests, as scenarios (see tests/envs/test_candy.py)
BASE = [[(r + 2 * c) % 4 for c in range(8)] for r in range(8)]


def board_with(cells: dict[tuple[int, int], int]) -> list[list[int]]:
    board = [row[:] for row in BASE]
    for (r, c), colour in cells.items():
        board[r][c] = colour
    return board


THREE = board_with({(0, 0): 1, (0, 1): 1})
ELL = board_with({(0, 0): 3, (2, 1): 3, (0, 2): 3, (0, 3): 3})


def scenario_env(board: list[list[int]], moves_left: int = 10, **kwargs) -> tuple:
    env = CandyCrushEnv(render_mode="ansi", **kwargs)
    obs, info = env.reset(seed=7, options={"state": {"board": board, "moves_left": moves_left}})
    return env, obs, info


def test_check_env() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("cosplay/Candy-v0", render_mode="ansi").unwrapped)
        check_env(gym.make("cosplay/Candy-v0", scoring="saga", text=False).unwrapped)


def test_made_env_runs_fifty_moves_through_the_passive_checker() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("cosplay/Candy-v0")
        obs, info = env.reset(seed=3)
        steps, done = 0, False
        while not done:
            action = int(np.flatnonzero(obs["action_mask"])[0])
            obs, reward, terminated, truncated, info = env.step(action)
            assert reward == info["last_reward"] >= 3
            steps += 1
            done = terminated or truncated
    assert steps == 50 and terminated and not truncated
    assert info["moves_left"] == 0 and info["moves_used"] == 50
    assert info["predicates"]["moves_left_bucket"] == "none"
    assert info["score"] == info["eliminated"]


def test_spaces() -> None:
    env = CandyCrushEnv()
    assert env.action_space == gym.spaces.Discrete(112)
    box = env.observation_space["observation"]
    assert box.shape == (8, 8) and box.dtype == np.int8
    assert int(box.low.min()) == 0 and int(box.high.max()) == 3
    assert env.observation_space["action_mask"].shape == (112,)


def test_start_board_and_mask_follow_the_rules() -> None:
    env = CandyCrushEnv()
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        board = obs["observation"].astype(np.int64)
        assert not candy.matched_mask(board).any()
        counts = candy.swap_clear_counts(board)
        assert obs["action_mask"].tolist() == (counts > 0).astype(int).tolist()
        ids = np.flatnonzero(counts)
        assert ids.size > 0
        assert info["valid_actions"] == [candy.action_name(int(i)) for i in ids]
        assert info["best_clear"] == int(counts.max())
        assert info["predicates"]["matching_swaps"] == ids.size
        assert info["moves_left"] == 50 and info["score"] == 0 and info["reshuffles"] == 0


def test_three_match_scenario() -> None:
    env, obs, info = scenario_env(THREE)
    assert obs["action_mask"][2] == 1
    assert "  2 ((0,2),(1,2)) -> 3" in obs["text"].splitlines()
    obs, reward, terminated, truncated, info = env.step(2)
    assert info["wave_eliminated"][0] == 3
    assert reward == info["last_eliminated"] == sum(info["wave_eliminated"]) == info["score"]
    assert info["moves_left"] == 9 and info["moves_used"] == 1
    assert not terminated and not truncated
    assert "illegal_reason" not in info
    assert info["predicates"]["last_move_matched"]


def test_saga_scoring_matches_the_rules() -> None:
    env, obs, info = scenario_env(ELL, scoring="saga")
    obs, reward, _, _, info = env.step(56)
    assert info["wave_eliminated"][0] == 5
    # same seed, same generator: replaying the rules gives the env's reward exactly
    rng, _ = seeding.np_random(7)
    expected = candy.play(np.array(ELL), 56, rng, "saga")
    assert expected.cascade.wave_points[0] == 200
    assert reward == expected.cascade.points == info["score"]
    assert info["eliminated"] == expected.cascade.eliminated


def test_non_matching_swap_uses_a_move() -> None:
    env, obs, info = scenario_env(THREE)
    before = obs["observation"].copy()
    assert obs["action_mask"][0] == 0
    obs, reward, terminated, _, info = env.step(0)
    assert reward == 0.0 and info["score"] == 0
    assert info["moves_left"] == 9
    assert np.array_equal(obs["observation"], before)
    assert "no line" in info["illegal_reason"]
    assert not info["predicates"]["last_move_matched"]
    assert "((0,0),(1,0)) made no line" in obs["text"]


def test_last_move_ends_the_game_and_later_steps_are_no_ops() -> None:
    env, obs, info = scenario_env(THREE, moves_left=1)
    obs, reward, terminated, _, info = env.step(2)
    assert terminated and info["moves_left"] == 0
    assert "Game over" in obs["text"]
    obs, reward, terminated, _, info = env.step(2)
    assert terminated and reward == 0.0 and "game over" in info["illegal_reason"]


@pytest.mark.parametrize("bad", [112, -1, 3.0, "2", None])
def test_out_of_space_action_raises(bad: object) -> None:
    env, *_ = scenario_env(THREE)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_deadlocked_scenario_is_reshuffled_unscored() -> None:
    env, obs, info = scenario_env(BASE)
    assert info["reshuffles"] == 1 and info["score"] == 0
    board = obs["observation"].astype(np.int64)
    assert np.bincount(board.reshape(-1), minlength=4).tolist() == [16, 16, 16, 16]
    assert not candy.matched_mask(board).any()
    assert obs["action_mask"].any()
    assert "reshuffled" in obs["text"]


@pytest.mark.parametrize(
    ("state", "field"),
    [
        ({"moves_left": 5}, "board"),
        ({"board": [[0] * 8] * 7, "moves_left": 5}, "board"),
        ({"board": board_with({(4, 4): 4}), "moves_left": 5}, "board"),
        ({"board": board_with({(0, 1): 0, (0, 3): 0}), "moves_left": 5}, "board"),  # a line
        ({"board": THREE}, "moves_left"),
        ({"board": THREE, "moves_left": 0}, "moves_left"),
        ({"board": THREE, "moves_left": True}, "moves_left"),
        ({"board": THREE, "moves_left": 5, "score": -1}, "score"),
        ({"board": THREE, "moves_left": 5, "moves": 9}, "'moves'"),  # unknown, not ignored
    ],
)
def test_malformed_scenario_names_the_field(state: dict, field: str) -> None:
    with pytest.raises(ScenarioError, match=field):
        CandyCrushEnv().reset(seed=0, options={"state": state})


def test_scenario_score_and_moves_are_loaded() -> None:
    env = CandyCrushEnv()
    obs, info = env.reset(options={"state": {"board": THREE, "moves_left": 3, "score": 40}})
    assert info["score"] == 40 and info["moves_left"] == 3
    assert info["predicates"]["moves_left_bucket"] == "few"
    assert obs["observation"].tolist() == THREE


def test_text_has_indices_score_moves_and_swaps() -> None:
    env, obs, info = scenario_env(THREE)
    lines = obs["text"].splitlines()
    assert lines[0] == "Candy Crush 8x8, 4 colours. Score: 0  Moves left: 10  Moves used: 0"
    assert lines[2] == "    0 1 2 3 4 5 6 7"
    assert lines[3] == "  0 G G R B R B R B"
    assert lines[10] == "  7 Y G Y G Y G Y G"
    assert env.render() == obs["text"]
    swaps = [line for line in lines if line.endswith(tuple(f"-> {n}" for n in range(3, 20)))]
    assert len(swaps) == info["matching_swaps"]


def test_text_off_still_renders() -> None:
    env, obs, _ = scenario_env(THREE, text=False)
    assert obs["text"] == ""
    assert env.render().startswith("Candy Crush")


def test_bad_constructor_arguments() -> None:
    with pytest.raises(ValueError, match="scoring"):
        CandyCrushEnv(scoring="points")
    with pytest.raises(ValueError, match="moves"):
        CandyCrushEnv(moves=0)
    with pytest.raises(ValueError, match="render_mode"):
        CandyCrushEnv(render_mode="human")


TRAJECTORY = """
import hashlib, json
import gymnasium as gym
import numpy as np
import cosplay_envs

env = gym.make("cosplay/Candy-v0", render_mode="ansi")
obs, info = env.reset(seed={seed})
record = [obs["observation"].tolist(), obs["text"], info]
for step in range(50):
    legal = np.flatnonzero(obs["action_mask"])
    action = int(legal[(7 * step) % legal.size]) if step % 5 else (13 * step) % 112
    obs, reward, terminated, truncated, info = env.step(action)
    record.append([obs["observation"].tolist(), obs["text"], reward, terminated, info])
print(hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest())
"""


def trajectory_hash(seed: int) -> str:
    namespace: dict = {}
    code = TRAJECTORY.format(seed=seed).replace("print(", "RESULT = (")
    exec(compile(code, "<trajectory>", "exec"), namespace)
    return namespace["RESULT"]


def test_deterministic_across_processes() -> None:
    here = trajectory_hash(2024)
    out = subprocess.run(
        [sys.executable, "-c", TRAJECTORY.format(seed=2024)],
        capture_output=True,
        text=True,
        check=True,
        env={"PYTHONHASHSEED": "123", "PATH": ""},
    )
    assert out.stdout.strip() == here
    assert trajectory_hash(2025) != here


def test_infos_are_json_safe() -> None:
    env, obs, info = scenario_env(THREE)
    json.dumps(info)
    _, _, _, _, info = env.step(0)
    assert json.loads(json.dumps(info)) == info
    assert hashlib.sha256(json.dumps(info).encode()).hexdigest()


def test_env_card_examples_are_what_the_env_prints() -> None:
    obs, _ = gym.make("cosplay/Candy-v0").reset(seed=0)
    indented = "\n".join("    " + line for line in obs["text"].splitlines())
    doc = Path(__file__).parents[2] / "docs" / "envs" / "candy.md"
    assert indented in doc.read_text()
    card = CandyCrushEnv.__doc__ or ""
    for line in obs["text"].splitlines()[:4] + ["  9 ((1,1),(2,1)) -> 3"]:
        assert line in card
