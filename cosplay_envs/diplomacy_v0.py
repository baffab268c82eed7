"""Diplomacy, version 0: the versioned entry point, as PettingZoo names its environments.

``from cosplay_envs import diplomacy_v0; env = diplomacy_v0.env()`` (AEC) or
``diplomacy_v0.parallel_env()`` (the same game as a ``ParallelEnv``: each round of press and
each phase's orders is one step); both need the ``diplomacy`` extra. The adapter lives in
:mod:`cosplay_envs.diplomacy.env`, the engine-facing rules in
:mod:`cosplay_envs.diplomacy.rules`; a future incompatible change gets a
``diplomacy_v1`` beside this module instead of changing it.
"""

from cosplay_envs.diplomacy.env import env, load_engine, parallel_env, raw_env

__all__ = ["env", "load_engine", "parallel_env", "raw_env"]
