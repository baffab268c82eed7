"""The env contract of DESIGN.md, checked the same way on every registered single-player id."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cosplay_envs
from cosplay_agents.core.policy import RandomPolicy

MARIO_ID = "cosplay/SuperMario-v0"


def _make(env_id: str, **kwargs: object) -> gym.Env:
    if env_id == MARIO_ID:
        pytest.importorskip("gym_super_mario_bros", reason="the mario extra is not installed")
    return gym.make(env_id, **kwargs)


IDS = [
    pytest.param(i, marks=pytest.mark.slow) if i == MARIO_ID else i
    for i in cosplay_envs.SINGLE_PLAYER_IDS
]


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_without_warnings(env_id: str) -> None:
    env = _make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_through_make_warns_only_that_it_is_wrapped(env_id: str) -> None:
    """``check_env(gym.make(id))`` runs every check; it may only warn that the env is wrapped.

    Whether that note is emitted is Gymnasium's choice and varies by release, so its absence
    is not a failure; any other warning is.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for render_mode in (None, "ansi"):
            env = _make(env_id, render_mode=render_mode)
            check_env(env, skip_render_check=render_mode is None)
            env.close()
    messages = [str(w.message) for w in caught]
    unexpected = [m for m in messages if "different from the unwrapped version" not in m]
    assert not unexpected, unexpected


@pytest.mark.parametrize("env_id", IDS)
def test_observation_and_info_follow_the_contract(env_id: str) -> None:
    env = _make(env_id, render_mode="ansi")
    obs, info = env.reset(seed=3)
    assert set(obs) == {"observation", "text", "action_mask"}
    assert obs["action_mask"].dtype == np.int8
    assert obs["action_mask"].shape == (env.action_space.n,)
    assert env.observation_space.contains(obs)
    assert env.render() == obs["text"]
    for key in ("valid_actions", "predicates", "score"):
        assert key in info, key
    assert len(info["valid_actions"]) == int(obs["action_mask"].sum())
    assert all(isinstance(v, bool | int | str) for v in info["predicates"].values())
    json.dumps(info)  # infos are JSON-safe
    policy = RandomPolicy(seed=0)
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, info))
        assert isinstance(reward, float | int)
        json.dumps(info)
        if terminated or truncated:
            break
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_out_of_space_action_is_a_clear_error(env_id: str) -> None:
    env = _make(env_id)
    env.reset(seed=0)
    n = env.action_space.n
    with pytest.raises(ValueError, match=str(n)):
        env.step(n)
    with pytest.raises(ValueError, match="integer"):
        env.step("left")
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_reset_with_bad_scenario_names_the_problem(env_id: str) -> None:
    env = _make(env_id)
    with pytest.raises(ValueError, match="state"):
        env.reset(seed=0, options={"state": 42})
    env.close()


_ROLLOUT = """
import hashlib, json, sys
import gymnasium as gym
import cosplay_envs
from cosplay_agents.core.policy import RandomPolicy
env = gym.make(sys.argv[1])
policy = RandomPolicy(seed=7)
obs, info = env.reset(seed=11)
digest = hashlib.sha256()
for _ in range(int(sys.argv[2])):
    action = policy.act(obs, info)
    obs, reward, terminated, truncated, info = env.step(action)
    digest.update(obs["text"].encode())
    digest.update(obs["observation"].tobytes())
    record = [action, float(reward), terminated, truncated, info]
    digest.update(json.dumps(record, sort_keys=True).encode())
    if terminated or truncated:
        obs, info = env.reset(seed=12)
print(digest.hexdigest())
"""


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_episode_across_processes(env_id: str) -> None:
    _make(env_id).close()  # skips Mario where its extra is missing
    steps = "60" if env_id == MARIO_ID else "250"

    def run(hash_seed: str) -> str:
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        out = subprocess.run(
            [sys.executable, "-c", _ROLLOUT, env_id, steps],
            capture_output=True,
            text=True,
            env=env,
            check=True,
            timeout=300,
        )
        return out.stdout.strip()

    assert run("1") == run("2")


@pytest.mark.parametrize(
    ("env_id", "limit"),
    [("cosplay/2048-v0", 200), ("cosplay/Candy-v0", 50), ("cosplay/Tetris-v0", 200)],
)
def test_masked_action_is_a_noop_that_uses_a_step(env_id: str, limit: int) -> None:
    """A masked id never crashes: nothing changes, reward 0, a reason, and the step counts.

    Repeating it exhausts the step cap (2048, Tetris: truncated at 200) or the move budget
    (Candy: terminated after 50 moves) exactly on schedule.
    """
    env = gym.make(env_id)
    for seed in range(20):  # a 2048 start may allow all four moves; take the first that does not
        obs, info = env.reset(seed=seed)
        masked = np.flatnonzero(obs["action_mask"] == 0)
        if masked.size:
            break
    assert masked.size, "some start position masks an action"
    board = obs["observation"].copy()
    for step in range(1, limit + 1):
        obs, reward, terminated, truncated, info = env.step(int(masked[0]))
        assert reward == 0 and isinstance(info["illegal_reason"], str)
        assert np.array_equal(obs["observation"], board)
        assert (terminated or truncated) == (step == limit), step
    env.close()


CARD_HEADINGS = (
    "Description",
    "Observation",
    "Actions",
    "Rewards",
    "Episode end",
    "Info",
    "Predicates",
    "Text format",
    "Scenario format",
    "Arguments",
    "Version history",
)


@pytest.mark.parametrize("env_id", cosplay_envs.SINGLE_PLAYER_IDS)
def test_env_card_has_every_heading_in_order(env_id: str) -> None:
    """The class docstring is the env card (DESIGN.md): every heading, in the standard order."""
    from gymnasium.envs.registration import load_env_creator

    card = load_env_creator(gym.spec(env_id).entry_point).__doc__ or ""
    positions = [card.find(f"## {heading}\n") for heading in CARD_HEADINGS]
    assert -1 not in positions, [h for h, p in zip(CARD_HEADINGS, positions, strict=True) if p < 0]
    assert positions == sorted(positions)
    text_format = card[positions[CARD_HEADINGS.index("Text format")] :]
    assert "::" in text_format.split("## Scenario format")[0], "the text format has an example"
