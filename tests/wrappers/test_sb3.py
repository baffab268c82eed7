"""MaskablePPO (sb3-contrib) trains on every Discrete cosplay game through the numeric wrapper."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cosplay_envs  # noqa: F401
from cosplay_envs.wrappers import NumericMaskedObservation

sb3_contrib = pytest.importorskip("sb3_contrib", reason="the sb3 extra is not installed")
pytestmark = [pytest.mark.sb3, pytest.mark.slow]


def test_wrapper_exposes_numeric_observation_and_masks() -> None:
    env = NumericMaskedObservation(gym.make("cosplay/2048-v0", text=False))
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    masks = env.action_masks()
    assert masks.dtype == np.bool_ and masks.shape == (4,)


def test_wrapper_rejects_envs_without_a_mask() -> None:
    with pytest.raises(ValueError, match="action_mask"):
        NumericMaskedObservation(gym.make("CartPole-v1"))


@pytest.mark.parametrize("env_id", ["cosplay/2048-v0", "cosplay/Candy-v0", "cosplay/Tetris-v0"])
def test_maskable_ppo_trains_a_few_hundred_steps(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = NumericMaskedObservation(gym.make(env_id, text=False))
    sb3_check_env(env, warn=True)
    model = sb3_contrib.MaskablePPO(
        "MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu", verbose=0
    )
    model.learn(total_timesteps=256)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, action_masks=env.action_masks(), deterministic=True)
    assert env.action_masks()[int(action)]
