"""MaskablePPO (sb3-contrib) trains on every Discrete cosplay game through the numeric wrapper."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import cosplay_envs  # noqa: F401
from cosplay_envs.wrappers import NumericMaskedObservation

sb3_contrib = pytest.importorskip("sb3_contrib", reason="the sb3 extra is not installed")
pytestmark = [pytest.mark.sb3, pytest.mark.slow]

GAMES = ["cosplay/2048-v0", "cosplay/Candy-v0", "cosplay/Tetris-v0"]


def test_wrapper_exposes_numeric_observation_and_masks() -> None:
    env = NumericMaskedObservation(gym.make("cosplay/2048-v0", text=False))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 4) and env.observation_space.contains(obs)
    masks = env.action_masks()
    assert masks.dtype == np.bool_ and masks.shape == (4,)


@pytest.mark.parametrize(
    ("env_id", "size"),
    [("cosplay/2048-v0", 16), ("cosplay/Candy-v0", 64), ("cosplay/Tetris-v0", 235)],
)
def test_flatten_gives_the_row_major_vector(env_id: str, size: int) -> None:
    plain = gym.make(env_id, text=False)
    env = NumericMaskedObservation(gym.make(env_id, text=False), flatten=True)
    assert env.observation_space.shape == (size,)
    assert env.observation_space.dtype == plain.observation_space["observation"].dtype
    obs, _ = env.reset(seed=5)
    expected, _ = plain.reset(seed=5)
    assert obs.shape == (size,) and env.observation_space.contains(obs)
    assert np.array_equal(obs, expected["observation"].reshape(-1))
    action = int(np.flatnonzero(env.action_masks())[0])
    obs, *_ = env.step(action)
    expected, *_ = plain.step(action)
    assert np.array_equal(obs, expected["observation"].reshape(-1))


def test_terminal_mask_still_offers_an_action() -> None:
    full = [[2, 4, 2, 4], [4, 2, 4, 2], [2, 4, 2, 4], [4, 2, 4, 2]]
    env = NumericMaskedObservation(gym.make("cosplay/2048-v0", text=False))
    env.reset(options={"state": {"board": full}})
    assert env.action_masks().tolist() == [True, True, True, True]


def test_wrapper_rejects_envs_without_a_mask() -> None:
    with pytest.raises(ValueError, match="action_mask"):
        NumericMaskedObservation(gym.make("CartPole-v1"))


@pytest.mark.parametrize("env_id", GAMES)
def test_maskable_ppo_trains_a_few_hundred_steps(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = NumericMaskedObservation(gym.make(env_id, text=False), flatten=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the sb3 checker finds nothing to warn about
        sb3_check_env(env, warn=True)
        model = sb3_contrib.MaskablePPO(
            "MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu"
        )
        model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, action_masks=env.action_masks(), deterministic=True)
    assert env.action_masks()[int(action)]
