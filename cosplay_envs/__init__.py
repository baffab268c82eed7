"""cosplay_envs: six long-horizon games with text observations for LLM agents.

Importing this package registers the single-player games with Gymnasium::

    import gymnasium as gym
    import cosplay_envs  # noqa: F401  (or: gym.register_envs(cosplay_envs))

    env = gym.make("cosplay/2048-v0")

The multi-player games are PettingZoo AEC environments: ``cosplay_envs.avalon_v0.env()`` and
``cosplay_envs.diplomacy_v0.env()``; ``parallel_env()`` in the same modules gives each as a
``ParallelEnv`` (:mod:`cosplay_envs.parallel`). Step caps follow the COS-PLAY paper and live in the
registration, so ``gym.make(..., max_episode_steps=N)`` overrides them. The game table
(:mod:`cosplay_envs.catalog`) names every game: ``resolve_game("Super_Mario")`` gives its
key, env id, seats and extra.
"""

from __future__ import annotations

from cosplay_envs.catalog import GAMES, GameEntry, register_games, resolve_game

__all__ = [
    "GAMES",
    "MULTI_PLAYER_IDS",
    "SINGLE_PLAYER_IDS",
    "GameEntry",
    "__version__",
    "resolve_game",
]

__version__ = "0.1.0"

#: Every registered single-player id, in the paper's order.
SINGLE_PLAYER_IDS: tuple[str, ...] = (
    "cosplay/2048-v0",
    "cosplay/Candy-v0",
    "cosplay/Tetris-v0",
    "cosplay/SuperMario-v0",
)

#: The multi-player games in PettingZoo's registry: ``pettingzoo.make("aec", id, **kwargs)``.
MULTI_PLAYER_IDS: tuple[str, ...] = tuple(e.env_id for e in GAMES.values() if e.multiplayer)

register_games()
