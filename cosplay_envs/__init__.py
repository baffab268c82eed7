"""cosplay_envs: six long-horizon games with text observations for LLM agents.

Importing this package registers the single-player games with Gymnasium::

    import gymnasium as gym
    import cosplay_envs  # noqa: F401  (or: gym.register_envs(cosplay_envs))

    env = gym.make("cosplay/2048-v0")

The multi-player games are PettingZoo AEC environments: ``cosplay_envs.avalon_v0.env()`` and
``cosplay_envs.diplomacy_v0.env()``. Step caps follow the COS-PLAY paper and live in the
registration, so ``gym.make(..., max_episode_steps=N)`` overrides them.
"""

from __future__ import annotations

from gymnasium.envs.registration import register
from pettingzoo import register as register_aec

__all__ = ["MULTI_PLAYER_IDS", "SINGLE_PLAYER_IDS", "__version__"]

__version__ = "0.1.0"

#: Every registered single-player id, in the paper's order.
SINGLE_PLAYER_IDS: tuple[str, ...] = (
    "cosplay/2048-v0",
    "cosplay/Candy-v0",
    "cosplay/Tetris-v0",
    "cosplay/SuperMario-v0",
)

#: The multi-player games in PettingZoo's registry: ``pettingzoo.make("aec", id, **kwargs)``.
MULTI_PLAYER_IDS: tuple[str, ...] = ("cosplay/Avalon-v0", "cosplay/Diplomacy-v0")

register(
    id="cosplay/2048-v0",
    entry_point="cosplay_envs.twenty48_env:TwentyFortyEightEnv",
    max_episode_steps=200,
)
register(
    id="cosplay/Candy-v0",
    entry_point="cosplay_envs.candy_env:CandyCrushEnv",
    kwargs={"moves": 50},
)
register(
    id="cosplay/Tetris-v0",
    entry_point="cosplay_envs.tetris_env:TetrisEnv",
    max_episode_steps=200,
)
register(
    id="cosplay/SuperMario-v0",
    entry_point="cosplay_envs.mario_env:SuperMarioEnv",
    max_episode_steps=200,
)
register_aec("aec", "cosplay/Avalon-v0", entry_point="cosplay_envs.avalon_v0:env")
register_aec("aec", "cosplay/Diplomacy-v0", entry_point="cosplay_envs.diplomacy_v0:env")
