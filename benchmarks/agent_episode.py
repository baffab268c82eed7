"""One timed episode of the decision agent, the unit the agent-speed benchmarks measure.

``decision_agent.py`` and ``choice_cost.py`` both time a :class:`~cosplay_agents.decision.
SkillAgent` playing a capped episode through the harness's own ``play_gym`` (so what is timed
is what a suite run pays) and divide by the decisions it made. A script imports this module as
a sibling (``python benchmarks/X.py`` puts ``benchmarks/`` on ``sys.path``).
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

import cosplay_envs  # noqa: F401  (registers the envs)
from cosplay_agents.decision import SkillAgent
from cosplay_agents.harness.run.episode import EpisodeResult, play_gym


@dataclass(frozen=True)
class TimedEpisode:
    """What one episode cost: its result, wall seconds, the agent's usage and its decisions."""

    result: EpisodeResult
    seconds: float
    usage: dict[str, Any]
    #: The player's decisions, at least 1, so the per-decision figures are always defined.
    decisions: int

    @property
    def per_second(self) -> float:
        """Decisions per wall-clock second."""
        return self.decisions / self.seconds

    def per_decision(self, usage_key: str) -> float:
        """``usage[usage_key]`` (``"prompt_tokens"``, ``"calls"``) per decision."""
        return self.usage[usage_key] / self.decisions


def time_episode(agent: SkillAgent, env_id: str, steps: int, seed: int = 0) -> TimedEpisode:
    """Play ``agent`` for at most ``steps`` decisions of ``env_id`` from ``seed``, timed."""
    env = gym.make(env_id, max_episode_steps=steps)
    start = time.perf_counter()
    try:
        result = asyncio.run(play_gym(env, agent, seed=seed))
    finally:
        env.close()
    seconds = time.perf_counter() - start
    usage = agent.drain_usage()
    return TimedEpisode(result, seconds, usage, max(1, result.decisions["player"]))
