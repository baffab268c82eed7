"""PettingZoo api_test / seed_test and cross-process determinism for the Diplomacy env."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import warnings

import pytest

pytest.importorskip("diplomacy")

from pettingzoo import AECEnv  # noqa: E402
from pettingzoo.test import api_test, seed_test  # noqa: E402
from pettingzoo.utils.wrappers import OrderEnforcingWrapper  # noqa: E402

from cosplay_envs import diplomacy_v0  # noqa: E402

pytestmark = pytest.mark.diplomacy

# api_test's advice on text spaces and on agent names (the issue names agents after the
# powers), nothing else.
ALLOWED = {
    'We recommend agents to be named in the format <descriptor>_<number>, like "player_0"',
    "Observation is not a NumPy array",
    "Action space for each agent probably should be gymnasium.spaces.box or "
    "gymnasium.spaces.discrete",
    "Observation space for each agent probably should be gymnasium.spaces.box or "
    "gymnasium.spaces.discrete",
}


def test_api_test_passes_without_unexpected_warnings() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api_test(diplomacy_v0.env(max_phases=4), num_cycles=200)
    unexpected = [str(w.message) for w in caught if str(w.message) not in ALLOWED]
    assert unexpected == []


def test_seed_test_passes() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        seed_test(lambda: diplomacy_v0.env(max_phases=3), num_cycles=120)


GAME = """
import hashlib, json
from cosplay_agents.core.policy import RandomPolicy
from cosplay_envs import diplomacy_v0
env = diplomacy_v0.env(max_phases=12, negotiation_rounds=1)
env.reset(seed=7)
policies = {a: RandomPolicy(i) for i, a in enumerate(env.possible_agents)}
digest = hashlib.sha256()
for agent in env.agent_iter():
    obs, reward, term, trunc, info = env.last()
    digest.update(obs["text"].encode() + obs["observation"].tobytes())
    digest.update(json.dumps([agent, reward, term, trunc, info], sort_keys=True).encode())
    env.step(None if term or trunc else policies[agent].act(obs, info))
print(digest.hexdigest())
"""


@pytest.mark.slow
def test_same_game_in_processes_with_different_hash_seeds() -> None:
    digests = []
    for hash_seed in ("1", "2"):
        result = subprocess.run(
            [sys.executable, "-c", GAME],
            env={**os.environ, "PYTHONHASHSEED": hash_seed},
            capture_output=True,
            text=True,
            check=True,
        )
        digests.append(result.stdout.strip())
    assert len(digests[0]) == 64
    assert digests[0] == digests[1]


def test_infos_are_json_safe_and_deterministic() -> None:
    a, b = diplomacy_v0.env(), diplomacy_v0.env()
    a.reset(seed=1)
    b.reset(seed=1)
    for _ in range(20):
        for env in (a, b):
            env.step("to ALL: hi" if env.unwrapped._stage == "negotiation" else "A PAR - BUR")
    assert json.dumps(a.infos, sort_keys=True) == json.dumps(b.infos, sort_keys=True)
    assert (
        hashlib.sha256(a.observe("france")["text"].encode()).hexdigest()
        == hashlib.sha256(b.observe("france")["text"].encode()).hexdigest()
    )


def test_wrapper_last_matches_pettingzoo_and_checks_reset() -> None:
    """``env()``'s one-call ``last()`` returns what PettingZoo's inherited one does."""
    wrapped = diplomacy_v0.env(max_phases=2)
    assert isinstance(wrapped, OrderEnforcingWrapper)
    assert str(wrapped) == "diplomacy_v0"
    with pytest.raises(AttributeError, match="agent_selection cannot be accessed before reset"):
        wrapped.last()
    wrapped.reset(seed=3)
    for _agent in wrapped.agent_iter():
        mine, theirs = wrapped.last(), AECEnv.last(wrapped)
        assert mine[0]["text"] == theirs[0]["text"]
        assert (mine[0]["observation"] == theirs[0]["observation"]).all()
        assert mine[1:] == theirs[1:]
        assert wrapped.last(observe=False)[0] is None
        wrapped.step(None if mine[2] or mine[3] else "PASS")
