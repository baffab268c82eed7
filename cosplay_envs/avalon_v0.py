"""Avalon, version 0: the versioned entry point, as PettingZoo names its environments.

``from cosplay_envs import avalon_v0; env = avalon_v0.env()`` (AEC) or
``avalon_v0.parallel_env()`` (the same game as a ``ParallelEnv``: votes and quests are one
step each). The adapter lives in :mod:`cosplay_envs.avalon.env`, the rules in
:mod:`cosplay_envs.avalon.rules`; a future incompatible change gets an ``avalon_v1`` beside
this module instead of changing it.
"""

from cosplay_envs.avalon.env import ACTION_MAX_LENGTH, PETTINGZOO_ID, env, parallel_env, raw_env

__all__ = ["ACTION_MAX_LENGTH", "PETTINGZOO_ID", "env", "parallel_env", "raw_env"]
