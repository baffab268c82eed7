"""Teacher labels: every legal action valued by the scripted baselines, collected and stored."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from cosplay_agents.baselines.tetris import EL_TETRIS_WEIGHTS, DellacheriePolicy, placement_features
from cosplay_agents.baselines.twenty48 import ExpectimaxPolicy
from cosplay_agents.core.policy import Policy, RandomPolicy
from cosplay_agents.training.rollout.teacher_values import (
    LabelledState,
    action_values,
    collect_states,
    read_states,
    write_states,
)
from cosplay_envs.tetris import rules as tetris_rules
from cosplay_envs.twenty48 import rules as twenty48_rules

#: A ragged stack with a two-deep gap at column 2 and a well at column 9.
TETRIS_BOARD = [[0] * 10 for _ in range(16)] + [
    [0, 0, 0, 1, 0, 0, 0, 0, 0, 0],
    [1, 1, 0, 1, 1, 0, 0, 1, 1, 0],
    [1, 1, 0, 1, 1, 1, 0, 1, 1, 0],
    [1, 1, 1, 1, 1, 1, 0, 1, 1, 0],
]

TWENTY48_BOARDS = [
    [[2, 2, 4, 8], [0, 4, 0, 2], [0, 0, 2, 0], [0, 0, 0, 0]],
    [[128, 64, 32, 16], [8, 16, 4, 2], [2, 0, 2, 4], [0, 0, 0, 2]],
    [[2, 4, 8, 16], [4, 8, 16, 32], [8, 16, 32, 64], [16, 32, 64, 0]],
    [[1024, 512, 256, 4], [2, 8, 16, 4], [4, 2, 4, 8], [2, 4, 2, 4]],
]
#: No move changes it: the game is over.
DEAD_BOARD = [[1024, 512, 256, 4], [2, 8, 16, 2], [4, 2, 4, 8], [2, 4, 2, 4]]


def _best(values: dict[str, float]) -> str:
    """The first of the best-valued names, the teacher's choice."""
    names = list(values)
    return names[max(range(len(names)), key=lambda i: (values[names[i]], -i))]


def test_tetris_values_rank_like_the_scripted_policy() -> None:
    env = gym.make("cosplay/Tetris-v0")
    for current in tetris_rules.PIECES:
        state = {"board": TETRIS_BOARD, "current": current, "queue": list("IOTS")}
        obs, info = env.reset(seed=0, options={"state": state})
        values = action_values("tetris", env)
        assert list(values) == info["valid_actions"]
        chosen = tetris_rules.ACTION_NAMES[DellacheriePolicy().act(obs, info)]
        assert _best(values) == chosen


def test_tetris_values_of_a_lost_game_are_empty() -> None:
    env = gym.make("cosplay/Tetris-v0", text=False)
    policy = RandomPolicy(seed=0)
    obs, info = env.reset(seed=0)
    terminated = False
    while not terminated:
        assert list(action_values("tetris", env)) == info["valid_actions"]
        obs, _, terminated, _, info = env.step(policy.act(obs, info))
    assert info["valid_actions"] == [] and action_values("tetris", env) == {}


def test_tetris_value_is_the_weighted_feature_sum() -> None:
    env = gym.make("cosplay/Tetris-v0")
    state = {"board": TETRIS_BOARD, "current": "L", "queue": list("IOTS")}
    env.reset(seed=0, options={"state": state})
    board = np.array(TETRIS_BOARD, dtype=np.uint8)
    action = tetris_rules.action_id(1, 2)
    features = placement_features(
        board, tetris_rules.column_heights(board), tetris_rules.piece_index("L"), action
    )
    assert features is not None
    expected = float(features.as_array() @ EL_TETRIS_WEIGHTS)
    assert action_values("cosplay/Tetris-v0", env)["rot1_col2"] == expected


def test_twenty48_argmax_is_the_expectimax_move() -> None:
    env = gym.make("cosplay/2048-v0")
    for board in TWENTY48_BOARDS:
        obs, info = env.reset(seed=0, options={"state": {"board": board}})
        values = action_values("2048", env)
        assert list(values) == info["valid_actions"]
        move = ExpectimaxPolicy().act(obs, info)
        assert _best(values) == twenty48_rules.DIRECTIONS[move]
        assert action_values("2048", env) == values  # deterministic
    obs, info = env.reset(seed=0, options={"state": {"board": DEAD_BOARD}})
    assert info["valid_actions"] == [] and action_values("2048", env) == {}


def test_other_games_are_refused_by_name() -> None:
    env = gym.make("cosplay/Candy-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="supported: tetris, 2048"):
        action_values("candy", env)
    with pytest.raises(ValueError, match="supported: tetris, 2048"):
        collect_states("candy", {"random": RandomPolicy()}, seeds=[0], max_steps=5)


def _collect(game: str) -> list[LabelledState]:
    scripted: Policy = DellacheriePolicy() if game == "tetris" else ExpectimaxPolicy()
    policies: dict[str, Policy] = {"random": RandomPolicy(), "scripted": scripted}
    return collect_states(game, policies, seeds=[3, 4], max_steps=12, every=3)


@pytest.mark.parametrize("game", ["tetris", "2048"])
def test_collect_states_is_deterministic_and_matches_the_env(game: str) -> None:
    states = _collect(game)
    assert states == _collect(game)
    keys = [(s.source, s.seed, s.step) for s in states]
    assert keys == [(p, seed, step) for p in ("random", "scripted") for seed in (3, 4)
                    for step in (0, 3, 6, 9)]  # fmt: skip
    # Replay the random episodes: the recorded states are the ones the env showed.
    env_id = "cosplay/Tetris-v0" if game == "tetris" else "cosplay/2048-v0"
    env = gym.make(env_id)
    for seed in (3, 4):
        policy = RandomPolicy(seed=seed)
        obs, info = env.reset(seed=seed)
        recorded = {s.step: s for s in states if s.source == "random" and s.seed == seed}
        for step in range(10):
            if step in recorded:
                state = recorded[step]
                assert state.valid_actions == tuple(info["valid_actions"])
                assert state.text == obs["text"] and state.game == game
                assert state.values == tuple(action_values(game, env).values())
                assert state.action_effects == info.get("action_effects")
                assert state.teacher_action == _best(action_values(game, env))
            obs, *_, info = env.step(policy.act(obs, info))


def test_json_round_trip_is_exact(tmp_path: Path) -> None:
    states = _collect("2048")[:3] + _collect("tetris")[-3:]
    for state in states:
        assert LabelledState.from_json(state.to_json()) == state
    plain = LabelledState("2048", 0, 0, "random", "t", ("up", "left"), None, (0.1, 1e-9), 1)
    assert LabelledState.from_json(plain.to_json()) == plain
    path = write_states(tmp_path / "sub" / "states.jsonl", [*states, plain])
    assert read_states(path) == [*states, plain]
    assert len(path.read_text().splitlines()) == len(states) + 1


def test_a_corrupt_line_names_its_number(tmp_path: Path) -> None:
    good = LabelledState("tetris", 1, 2, "scripted", "t", ("rot0_col0",), None, (-3.5,), 0)
    path = tmp_path / "states.jsonl"
    path.write_text(good.to_json() + "\n" + good.to_json()[:-5] + "\n")
    with pytest.raises(ValueError, match=r"states\.jsonl, line 2: not a labelled state"):
        read_states(path)
    wrong = json.loads(good.to_json()) | {"teacher": 4}
    path.write_text(good.to_json() + "\n" + good.to_json() + "\n" + json.dumps(wrong) + "\n")
    with pytest.raises(ValueError, match="line 3: .*teacher index 4"):
        read_states(path)
    with pytest.raises(ValueError, match="values for"):
        LabelledState("tetris", 1, 2, "scripted", "t", ("rot0_col0",), None, (1.0, 2.0), 0)
