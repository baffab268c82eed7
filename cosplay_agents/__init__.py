"""cosplay_agents: policies that play the cosplay games, from baselines to the COS-PLAY agents."""

from cosplay_agents.policy import Policy, RandomPolicy

__all__ = ["Policy", "RandomPolicy"]
