"""``illegal_action`` / ``illegal_penalty``: what a masked action costs, exactly, on each env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_envs.illegal import ILLEGAL_ACTIONS, IllegalActionRule

#: A 2048 board on which ``left`` (3) and ``up`` (0) change nothing.
CORNER = {"board": [[2, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]}
MASKED_GAMES = ("cosplay/2048-v0", "cosplay/Candy-v0", "cosplay/Tetris-v0")


def _masked_start(env_id: str, **kwargs: object) -> tuple[gym.Env, int, int]:
    """An env at a start with a masked action; (env, that action, a legal action)."""
    env = gym.make(env_id, **kwargs)
    if env_id == "cosplay/2048-v0":
        obs, _ = env.reset(seed=0, options={"state": CORNER})
    else:
        obs, _ = env.reset(seed=0)
    mask = obs["action_mask"]
    return env, int(np.flatnonzero(mask == 0)[0]), int(np.flatnonzero(mask == 1)[0])


@pytest.mark.parametrize("env_id", MASKED_GAMES)
def test_noop_is_the_default_and_scores_zero(env_id: str) -> None:
    """Default: reward 0, not terminated, ``illegal_reason`` set (the paper's rule)."""
    env, bad, _ = _masked_start(env_id)
    assert env.unwrapped.illegal_rule == IllegalActionRule("noop", -1.0)
    _, reward, terminated, truncated, info = env.step(bad)
    assert (reward, terminated, truncated) == (0, False, False)
    assert "illegal_reason" in info


@pytest.mark.parametrize("env_id", MASKED_GAMES)
def test_penalty_rewards_the_penalty_and_goes_on(env_id: str) -> None:
    """``penalty``: the illegal step's reward is exactly ``illegal_penalty``; play continues."""
    env, bad, good = _masked_start(env_id, illegal_action="penalty", illegal_penalty=-2.5)
    _, reward, terminated, _, info = env.step(bad)
    assert (reward, terminated) == (-2.5, False) and "illegal_reason" in info
    _, reward, _, _, info = env.step(good)  # a legal step is untouched by the rule
    assert reward >= 0 and "illegal_reason" not in info


@pytest.mark.parametrize("env_id", MASKED_GAMES)
def test_terminate_ends_the_episode_with_the_penalty(env_id: str) -> None:
    """``terminate``: reward ``illegal_penalty`` and ``terminated=True`` on the first one."""
    env, bad, _ = _masked_start(env_id, illegal_action="terminate")
    _, reward, terminated, truncated, _ = env.step(bad)
    assert (reward, terminated, truncated) == (-1.0, True, False)


def test_twenty48_legal_move_reward_is_unchanged_under_penalty() -> None:
    """A legal move keeps its merge score: the corner 2 moved right scores 0, not -1."""
    env, _, _ = _masked_start("cosplay/2048-v0", illegal_action="penalty")
    _, reward, terminated, _, _ = env.step(1)
    assert (reward, terminated) == (0, False)


def test_mario_accepts_the_keywords() -> None:
    """Mario validates the same keywords (one config for all four games); nothing is illegal."""
    pytest.importorskip("nes_py")
    env = gym.make("cosplay/SuperMario-v0", illegal_action="terminate", illegal_penalty=-3)
    assert env.unwrapped.illegal_rule == IllegalActionRule("terminate", -3.0)
    env.close()


@pytest.mark.parametrize(
    ("mode", "penalty", "message"),
    [
        ("skip", -1.0, r"illegal_action must be one of \('noop', 'penalty', 'terminate'\)"),
        ("penalty", float("nan"), "illegal_penalty must be a finite number, got nan"),
        ("penalty", True, "illegal_penalty must be a finite number, got True"),
    ],
)
def test_bad_options_are_refused(mode: str, penalty: float, message: str) -> None:
    """An unknown mode or a non-finite penalty fails at construction, naming what is accepted."""
    with pytest.raises(ValueError, match=message):
        gym.make("cosplay/Tetris-v0", illegal_action=mode, illegal_penalty=penalty)


def test_rule_apply_exact() -> None:
    """The rule alone: legal steps pass through; illegal ones get the penalty (and the end)."""
    illegal = {"illegal_reason": "x"}
    assert ILLEGAL_ACTIONS == ("noop", "penalty", "terminate")
    assert IllegalActionRule("noop").apply(0, False, illegal) == (0, False)
    assert IllegalActionRule("penalty", -0.5).apply(0, False, illegal) == (-0.5, False)
    assert IllegalActionRule("terminate", -0.5).apply(0, False, illegal) == (-0.5, True)
    assert IllegalActionRule("terminate").apply(7, False, {}) == (7, False)
