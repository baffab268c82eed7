"""Wrappers around cosplay envs: for libraries that read no text, and a faster AEC order check.

stable-baselines3 cannot build a policy for a ``Text`` subspace, and sb3-contrib's
``MaskablePPO`` asks the env for ``action_masks()`` rather than reading the mask from the
observation. :class:`NumericMaskedObservation` bridges both without changing the game: the
observation becomes the numeric ``observation`` array and the mask moves to a method.
:class:`OrderEnforcing` is the PettingZoo wrapper the Diplomacy ``env()`` returns.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

__all__ = ["NumericMaskedObservation", "OrderEnforcing"]


class NumericMaskedObservation(gym.Wrapper):
    """Expose only the numeric observation and provide ``action_masks()`` for MaskablePPO.

    Text rendering is switched off in the wrapped env where it supports ``text=False`` at
    construction (pass ``gym.make(id, text=False)``): a numeric learner never reads it.

    Args:
        env: a cosplay Discrete-action env (``Dict(observation, text, action_mask)``).
        flatten: return the numeric observation as a 1-D vector (a ``Box`` of the same dtype
            and bounds, row-major). The 2048 (4x4) and Candy (8x8) boards are 2-D, which
            stable-baselines3's ``MlpPolicy`` flattens anyway but its env checker warns
            about; ``flatten=True`` gives it the 1-D vector it recommends.

    Example:
        >>> env = NumericMaskedObservation(gym.make("cosplay/2048-v0", text=False), flatten=True)
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, env.action_masks().dtype
        ((16,), dtype('bool'))
    """

    def __init__(self, env: gym.Env, flatten: bool = False) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Dict) or not {"observation", "action_mask"} <= set(
            space.spaces
        ):
            raise ValueError(
                "NumericMaskedObservation needs a cosplay Discrete-action env whose observation "
                f"is Dict(observation, text, action_mask); got {space}"
            )
        numeric = space["observation"]
        if not isinstance(numeric, gym.spaces.Box):
            raise ValueError(f"the numeric observation must be a Box, got {numeric}")
        self.flatten = bool(flatten)
        if self.flatten:
            numeric = gym.spaces.Box(
                numeric.low.reshape(-1), numeric.high.reshape(-1), dtype=numeric.dtype
            )
        self.observation_space = numeric
        self._mask = np.ones(space["action_mask"].shape, dtype=bool)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the game and keep its action mask for :meth:`action_masks`."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._mask = np.asarray(obs["action_mask"], dtype=bool)
        return self._numeric(obs), info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the game and keep its action mask for :meth:`action_masks`."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._mask = np.asarray(obs["action_mask"], dtype=bool)
        return self._numeric(obs), reward, terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """Legal actions now, as the boolean vector MaskablePPO expects."""
        if not self._mask.any():  # a terminal state masks everything; learners need one action
            return np.ones_like(self._mask)
        return self._mask.copy()

    def _numeric(self, obs: dict[str, Any]) -> np.ndarray:
        """The numeric part of a cosplay observation, flattened when asked."""
        numeric = obs["observation"]
        return numeric.reshape(-1) if self.flatten else numeric


class OrderEnforcing(OrderEnforcingWrapper):
    """PettingZoo's order-enforcing wrapper with ``last()`` answered by the env in one call.

    The inherited ``last()`` runs on the wrapper and reaches five env attributes through
    ``__getattr__`` (each a failed lookup first), some 40-60 us of every phase; the checks
    are the same (before ``reset`` it raises the same AttributeError).
    """

    def last(self, observe: bool = True) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """``(observation, cumulative reward, terminated, truncated, info)`` of the mover."""
        if not self._has_reset:
            raise AttributeError("agent_selection cannot be accessed before reset")
        return self.env.last(observe)

    def __str__(self) -> str:
        """The env's name, as PettingZoo prints an order-enforced env."""
        return str(self.env)
