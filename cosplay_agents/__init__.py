"""cosplay_agents: policies that play the cosplay games, from baselines to the COS-PLAY agents."""

from cosplay_agents.core.policy import Policy, RandomPolicy

__all__ = ["Policy", "RandomPolicy"]
