"""Tests of the Gymnasium adapter ``cosplay/Tetris-v0``."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_envs.core import ScenarioError
from cosplay_envs.tetris.env import TetrisEnv

EMPTY = [[0] * 10 for _ in range(20)]


def rows(*bottom: str) -> list[list[int]]:
    """A 20x10 board whose last rows are the given '#'/'.' strings."""
    board = [[0] * 10 for _ in range(20 - len(bottom))]
    return board + [[int(ch == "#") for ch in text] for text in bottom]


def scenario(board: list[list[int]], current: str, queue: str = "IOTS", **extra: int) -> dict:
    return {"state": {"board": board, "current": current, "queue": list(queue), **extra}}


def test_check_env_raw_and_made() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("cosplay/Tetris-v0", render_mode="ansi").unwrapped)
        check_env(gym.make("cosplay/Tetris-v0", scoring="nes", text=False, preview=0).unwrapped)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make("cosplay/Tetris-v0"))
    unexpected = [w for w in caught if "different from the unwrapped" not in str(w.message)]
    assert not unexpected, [str(w.message) for w in unexpected]


def test_spaces_and_registration() -> None:
    env = gym.make("cosplay/Tetris-v0")
    assert env.spec is not None and env.spec.max_episode_steps == 200
    assert env.action_space == gym.spaces.Discrete(40)
    assert env.observation_space["observation"].shape == (235,)
    assert TetrisEnv(preview=2).observation_space["observation"].shape == (221,)
    for bad in ({"scoring": "tgm"}, {"preview": -1}, {"preview": 15}, {"render_mode": "human"}):
        with pytest.raises(ValueError):
            TetrisEnv(**bad)  # type: ignore[arg-type]


def test_numeric_observation_layout() -> None:
    env = TetrisEnv(preview=2)
    obs, info = env.reset(seed=0, options=scenario(rows("#........."), "T", "SZ"))
    numeric = obs["observation"]
    assert numeric.dtype == np.int8 and numeric[:200].sum() == 1 and numeric[190] == 1
    assert np.flatnonzero(numeric[200:]).tolist() == [2, 7 + 3, 14 + 4]  # T, then S, Z
    assert (info["current"], info["queue"]) == ("T", ["S", "Z"])


def test_scenario_info_and_predicates() -> None:
    board = rows("#.........", "#...#....#", "###.######")
    env = TetrisEnv()
    obs, info = env.reset(seed=1, options=scenario(board, "I", lines=12, score=5))
    assert (info["stack_height"], info["holes"], info["bumpiness"]) == (
        3,
        0,
        2 + 0 + 1 + 2 + 1 + 0 + 0 + 0 + 1,
    )
    assert (info["lines"], info["level"], info["score"], info["pieces"]) == (12, 1, 5, 0)
    preds = info["predicates"]
    assert preds["holes"] == 0 and preds["height_bucket"] == "low"
    assert preds["deepest_well"] == 1 and not preds["well_present"]  # column 3: min(1, 2) - 0
    assert preds["can_clear_line"] and preds["best_lines"] == 1  # vertical I in column 3
    assert preds["current_piece"] == "I" and preds["next_piece"] == "I"
    assert info["valid_actions"] == [f"rot0_col{c}" for c in range(7)] + [
        f"rot1_col{c}" for c in range(10)
    ]
    assert obs["action_mask"].tolist() == [1] * 7 + [0] * 3 + [1] * 10 + [0] * 20
    text = obs["text"]
    assert " 17 #........." in text and " 19 ###.######" in text
    assert "Current piece: I   Next: I, O, T, S" in text
    assert "  rot1_col3: lines 1, new holes 0, height 3" in text
    assert "  rot1_col5: lines 0, new holes 0, height 5" in text


def test_action_effects_of_a_line_clear_and_of_new_holes() -> None:
    # Flat-down T (rot2) at column 1 drops its stem into the gap at (19, 2): row 19 clears
    # and row 18 (column 0's cell and the T's top) falls to the floor, one high, no holes.
    # T rot0 at column 0 rests on column 0's two cells and covers (18, 1), (18, 2) and
    # (19, 2): three new holes, stack four high.
    board = rows("#.........", "##.#######")
    obs, info = TetrisEnv().reset(seed=0, options=scenario(board, "T"))
    effects = info["action_effects"]
    assert list(effects) == info["valid_actions"] and len(effects) == 34
    assert effects["rot2_col1"] == {"lines": 1, "new_holes": 0, "height": 1}
    assert effects["rot0_col0"] == {"lines": 0, "new_holes": 3, "height": 4}
    # Only the placements that put a cell into (19, 2) clear; the upright T's keep a cell
    # above the cleared row, so the stack is two high after them.
    assert {name: e for name, e in effects.items() if e["lines"]} == {
        "rot1_col2": {"lines": 1, "new_holes": 0, "height": 2},
        "rot2_col1": {"lines": 1, "new_holes": 0, "height": 1},
        "rot3_col1": {"lines": 1, "new_holes": 0, "height": 2},
    }
    for name, e in effects.items():  # the text prints the same numbers
        line = f"  {name}: lines {e['lines']}, new holes {e['new_holes']}, height {e['height']}"
        assert line in obs["text"].splitlines()
    # A clear that uncovers two holes: vertical I in column 9 clears row 18 only.
    board = rows("#########.", "..#######.")
    _, info = TetrisEnv().reset(seed=0, options=scenario(board, "I"))
    assert info["action_effects"]["rot1_col9"] == {"lines": 1, "new_holes": -2, "height": 3}


def test_action_effects_keys_are_the_valid_actions_on_random_play() -> None:
    env = TetrisEnv(text=False)
    obs, info = env.reset(seed=7)
    rng = np.random.default_rng(7)
    games = 0
    for _ in range(300):
        effects = info["action_effects"]
        assert list(effects) == info["valid_actions"]
        assert all(type(v) is int for e in effects.values() for v in e.values())
        best = max((e["lines"] for e in effects.values()), default=0)
        assert best == info["predicates"]["best_lines"]
        json.dumps(info)
        legal = np.flatnonzero(obs["action_mask"])
        if not legal.size:
            assert effects == {}
            obs, info = env.reset()
            games += 1
            continue
        obs, *_, info = env.step(int(rng.choice(legal)))
    assert games >= 1  # random play tops out, so the game-over info was checked too


def test_single_line_reward_lmgame() -> None:
    env = TetrisEnv()
    env.reset(seed=0, options=scenario(rows("....######"), "I"))
    obs, reward, terminated, truncated, info = env.step(0)
    assert (reward, terminated, truncated) == (11.0, False, False)
    assert info["lines_cleared"] == 1 and info["score"] == 11 and info["nes_score"] == 40
    assert obs["observation"][:200].sum() == 0
    assert (info["current"], info["queue"][:3]) == ("I", ["O", "T", "S"])


@pytest.mark.parametrize(
    ("lines", "bottom", "expected"),
    [
        (0, ["....######"], 40),
        (0, [".#########"] * 2, 100),
        (15, [".#########"] * 3, 600),
        (25, [".#########"] * 4, 3600),
    ],
)
def test_nes_scoring(lines: int, bottom: list[str], expected: int) -> None:
    env = TetrisEnv(scoring="nes")
    env.reset(seed=0, options=scenario(rows(*bottom), "I", lines=lines))
    action = 0 if bottom[0].startswith("....") else 10  # flat I at 0 or vertical I at 0
    _, reward, _, _, info = env.step(action)
    assert reward == expected and info["score"] == expected
    assert info["lmgame_score"] == 1 + 10 * len(bottom)
    assert info["level"] == (lines + len(bottom)) // 10


def test_double_clear_via_env() -> None:
    env = TetrisEnv()
    env.reset(seed=0, options=scenario(rows(".#########", ".#########"), "I"))
    obs, reward, *_, info = env.step(10)
    assert reward == 21.0 and info["lines"] == 2
    assert np.flatnonzero(obs["observation"][:200]).tolist() == [180, 190]


def test_masked_action_is_a_noop() -> None:
    env = TetrisEnv(render_mode="ansi")
    obs, info = env.reset(seed=4, options=scenario(EMPTY, "O"))
    obs2, reward, terminated, truncated, info2 = env.step(10)  # O has no rotation 1
    assert (reward, terminated, truncated) == (0.0, False, False)
    assert info2["illegal_reason"] == "rot1_col0: rotation 1 of O repeats an earlier rotation"
    assert info2["illegal_actions"] == 1 and info2["pieces"] == 0
    assert np.array_equal(obs["observation"], obs2["observation"]) and obs["text"] == obs2["text"]
    _, _, _, _, info3 = env.step(9)
    assert info3["illegal_reason"] == "rot0_col9: O rotation 0 is 2 wide; last column 8"
    assert env.render() == obs2["text"]


def test_out_of_space_actions_raise() -> None:
    env = TetrisEnv()
    env.reset(seed=0)
    for bad in (40, -1, "3", 2.0, True):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    env.step(np.int64(4))


def test_game_over_terminates() -> None:
    board = [[0] * 10 for _ in range(2)] + [[0] + [1] * 9 for _ in range(18)]
    env = TetrisEnv()
    env.reset(seed=0, options=scenario(board, "O", "TIII"))
    obs, reward, terminated, _, info = env.step(4)
    assert terminated and reward == 1.0
    assert info["predicates"]["game_over"] and info["valid_actions"] == []
    assert not obs["action_mask"].any() and "Game over" in obs["text"]
    _, reward, terminated, _, info = env.step(0)
    assert terminated and reward == 0.0 and info["illegal_reason"] == "rot0_col0: the game is over"


@pytest.mark.parametrize(
    ("state", "field"),
    [
        ({"current": "I", "queue": list("IOTS")}, "'board'"),
        ({"board": [[0] * 10] * 19, "current": "I", "queue": list("IOTS")}, "'board'"),
        ({"board": [[2] * 10] * 20, "current": "I", "queue": list("IOTS")}, "'board'"),
        ({"board": rows("##########"), "current": "I", "queue": list("IOTS")}, "'board'"),
        ({"board": EMPTY, "queue": list("IOTS")}, "'current'"),
        ({"board": EMPTY, "current": "X", "queue": list("IOTS")}, "'current'"),
        ({"board": EMPTY, "current": "I", "queue": list("IOT")}, "'queue'"),
        ({"board": EMPTY, "current": "I", "queue": "IOTS"}, "'queue'"),
        ({"board": EMPTY, "current": "I", "queue": ["I", "O", "T", "Q"]}, "'queue'"),
        ({"board": EMPTY, "current": "I", "queue": list("IOTS"), "lines": -1}, "'lines'"),
        ({"board": EMPTY, "current": "I", "queue": list("IOTS"), "score": "0"}, "'score'"),
        ({"board": EMPTY, "current": "I", "queue": list("IOTS"), "level": 2}, "'level'"),
        ({"board": [[1] * 9 + [0]] + EMPTY[1:], "current": "I", "queue": list("IOTS")}, "'board'"),
    ],
)
def test_scenario_errors_name_the_field(state: dict[str, Any], field: str) -> None:
    with pytest.raises(ScenarioError, match=field):
        TetrisEnv().reset(seed=0, options={"state": state})


def test_unknown_reset_option() -> None:
    with pytest.raises(ValueError, match="unknown reset options"):
        TetrisEnv().reset(seed=0, options={"board": EMPTY})


def test_text_off_and_render_none() -> None:
    env = TetrisEnv(text=False)
    obs, _ = env.reset(seed=0)
    assert obs["text"] == "" and env.render() is None


def test_same_seed_same_episode_and_seeds_differ() -> None:
    assert _episode_digest(5) == _episode_digest(5)
    assert _episode_digest(5) != _episode_digest(6)


def test_determinism_across_processes() -> None:
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]);"
        "from test_tetris_env import _episode_digest; print(_episode_digest(11))"
    )
    here = str(Path(__file__).parent)
    outputs = {
        subprocess.run(
            [sys.executable, "-c", code, here],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "PYTHONHASHSEED": str(hash_seed)},
        ).stdout.strip()
        for hash_seed in (1, 2)
    }
    assert outputs == {_episode_digest(11)}


def _episode_digest(seed: int, steps: int = 60) -> str:
    """Hash of every observation, reward and info of a seeded random-action episode."""
    env = gym.make("cosplay/Tetris-v0", scoring="nes")
    rng = np.random.default_rng(seed)
    digest = hashlib.sha256()
    obs, info = env.reset(seed=seed)
    for _ in range(steps):
        legal = np.flatnonzero(obs["action_mask"])
        action = int(rng.choice(legal)) if legal.size else 0
        obs, reward, terminated, truncated, info = env.step(action)
        record = [obs["observation"].tolist(), obs["text"], reward, terminated, truncated, info]
        digest.update(json.dumps(record, sort_keys=True).encode())
        if terminated or truncated:
            obs, info = env.reset()
    return digest.hexdigest()


def test_env_card_example_is_real_output() -> None:
    obs, _ = TetrisEnv().reset(seed=0, options=scenario(EMPTY, "T", "IOSZ"))
    text = [line.strip() for line in obs["text"].splitlines()]
    card = (TetrisEnv.__doc__ or "").split("it begins::", 1)[1].split("See ``docs", 1)[0]
    shown = [line.strip() for line in card.splitlines() if line.strip()]
    assert len(shown) > 10
    position = 0
    for line in shown:  # every line the card shows is real output, in order ("..." elides)
        if line != "...":
            position = text.index(line, position) + 1
    assert text[-1] == "rot3_col8: lines 0, new holes 1, height 3"
    assert len(text) == 31 + 34  # 31 lines of board and piece, then the 34 T placements


def test_docs_text_example_is_real_output() -> None:
    from cosplay_agents.baselines.tetris import DellacheriePolicy

    env = gym.make("cosplay/Tetris-v0")
    obs, info = env.reset(seed=42)
    policy = DellacheriePolicy()
    for _ in range(9):
        obs, _, _, _, info = env.step(policy.act(obs, info))
    page = (Path(__file__).parents[2] / "docs" / "envs" / "tetris.md").read_text()
    block = page.split("```text\n", 1)[1].split("```", 1)[0]
    shown, rest = block.split("  ... (", 1)
    assert obs["text"].startswith(shown)
    hidden = obs["text"][len(shown) :].splitlines()
    assert rest.startswith(f"{len(hidden)} more lines")
    assert info["predicates"]["clean_placements"] == 4 and info["score"] == 29
