"""The scripted Mario baseline runs much further than random on 1-1."""

from __future__ import annotations

import sys

import pytest

# The extra cannot be installed before Python 3.13; there (only) these tests are skipped. On
# 3.13+ a missing extra is a failure, not a skip: CI installs it and must run them.
if sys.version_info < (3, 13):
    pytest.skip(
        "the mario extra needs Python >= 3.13: pip install 'cosplay[mario]'",
        allow_module_level=True,
    )

import gymnasium as gym  # noqa: E402

import cosplay_envs  # noqa: E402,F401
from cosplay_agents.baselines.mario import ScriptedMarioPolicy  # noqa: E402
from cosplay_agents.core.policy import Policy, RandomPolicy  # noqa: E402

pytestmark = pytest.mark.mario


def distance(env, policy, seed, ends=None):
    """Distance travelled in one episode; ``ends`` collects (terminated, truncated, steps)."""
    policy.reset(seed=seed)
    obs, info = env.reset(seed=seed)
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
    if ends is not None:
        ends.append((terminated, truncated, info["steps"]))
    return info["distance"]


def test_protocol_and_name():
    policy = ScriptedMarioPolicy(seed=0)
    assert isinstance(policy, Policy) and policy.name == "scripted"


@pytest.mark.slow
def test_scripted_beats_random_on_1_1():
    env = gym.make("cosplay/SuperMario-v0")
    ends = []
    scripted = [distance(env, ScriptedMarioPolicy(), seed, ends) for seed in (0, 1)]
    random = [distance(env, RandomPolicy(), seed) for seed in (0, 1)]
    env.close()
    # Past the pipes and the first pit (x ~ 1100) in 200 steps; random stalls at the first pipe.
    assert min(scripted) > 1000
    assert sum(scripted) > 4 * sum(random)
    assert ends == [(False, True, 200)] * 2  # alive at the registered 200-step cap: truncated
