"""Tests of the Avalon PettingZoo AEC adapter (cosplay_envs.avalon_v0)."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import api_test, seed_test

from cosplay_agents.core.policy import RandomPolicy
from cosplay_envs import avalon_v0
from cosplay_envs.core import ScenarioError

ROLES = ["Merlin", "Servant", "Servant", "Minion", "Assassin"]

# api_test may warn on non-Box/Discrete spaces and on dict observations, by design; which of
# these it emits changes between PettingZoo releases (1.28 dropped two), so this is an
# allow-list: any other warning fails the test.
API_TEST_TEXT_WARNINGS = {
    "Observation is not a NumPy array",
    "Observation space for each agent probably should be gymnasium.spaces.box or "
    "gymnasium.spaces.discrete",
    "Action space for each agent probably should be gymnasium.spaces.box or "
    "gymnasium.spaces.discrete",
}


def scenario_env(rounds: int = 0, **state):
    env = avalon_v0.env(rounds=rounds, render_mode="ansi")
    env.reset(options={"state": {"roles": ROLES, "leader": 0, **state}})
    return env


def act(env, action: str):
    """Step the agent to move and return (agent, its info after the step)."""
    agent = env.agent_selection
    env.step(action)
    return agent, env.infos.get(agent, {})


def test_api_test_passes_with_only_the_text_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api_test(avalon_v0.env(), num_cycles=300)
    unexpected = {str(w.message) for w in caught} - API_TEST_TEXT_WARNINGS
    assert not unexpected, f"api_test warned beyond the allowed text-space notes: {unexpected}"


def test_seed_test_passes_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        seed_test(avalon_v0.env, num_cycles=300)
        seed_test(lambda: avalon_v0.env(rounds=0), num_cycles=300)


def test_parallel_form_is_our_own_not_pettingzoos_generic_conversion():
    """``parallel_env()`` exists (tests/envs/test_parallel_envs.py); ``is_parallelizable``
    stays False because PettingZoo's ``aec_to_parallel`` expects every agent to act once per
    cycle, which Avalon's single-actor turns break, so it must refuse this env."""
    from pettingzoo import ParallelEnv
    from pettingzoo.utils.conversions import aec_to_parallel

    assert avalon_v0.raw_env.metadata["is_parallelizable"] is False
    assert isinstance(avalon_v0.parallel_env(), ParallelEnv)
    with pytest.raises(AssertionError, match="is_parallelizable"):
        aec_to_parallel(avalon_v0.raw_env())


def test_registered_in_the_pettingzoo_registry():
    import pettingzoo

    import cosplay_envs  # noqa: F401  (registers on import)

    env = pettingzoo.make("aec", avalon_v0.PETTINGZOO_ID, rounds=0)
    env.reset(seed=1)
    assert env.unwrapped.metadata["name"] == "avalon_v0" and env.unwrapped.rounds == 0


def test_scenario_loads_roles_and_leader():
    env = scenario_env(leader=3)
    assert env.agent_selection == "player_3"
    info = env.infos["player_3"]
    assert info["phase"] == "proposal" and info["role"] == "Minion" and info["known_evil"] == [3, 4]
    assert (
        env.infos["player_1"]["known_evil"] == [] and env.infos["player_1"]["valid_actions"] == []
    )
    assert "propose 0,1" in info["valid_actions"] and len(info["valid_actions"]) == 10


@pytest.mark.parametrize(
    ("state", "field"),
    [
        ({"leader": 0}, "roles"),
        ({"roles": ["Merlin"] * 5, "leader": 0}, "roles"),
        ({"roles": ROLES}, "leader"),
        ({"roles": ROLES, "leader": 7}, "leader"),
        ({"roles": ROLES, "leader": 0, "fails": [0, 9]}, "fails"),
        ({"roles": ROLES, "leader": 0, "fails": [0, 3]}, "fails"),  # only two evil players
        ({"roles": ROLES, "leader": 0, "fails": [1, 1, 1]}, "fails"),
        ({"roles": ROLES, "leader": 0, "rejections": 5}, "rejections"),
    ],
)
def test_malformed_scenario_names_the_field(state, field):
    env = avalon_v0.env()
    with pytest.raises(ScenarioError, match=field):
        env.reset(options={"state": state})


def test_five_rejections_end_the_game_with_rewards_and_roles():
    env = scenario_env()
    for _ in range(5):
        act(env, "propose 0,1")
        for _ in range(5):
            act(env, "I do not approve")
    assert all(env.terminations.values())
    rewards = {agent: env.rewards[agent] for agent in env.agents}
    assert rewards == {"player_0": 0, "player_1": 0, "player_2": 0, "player_3": 1, "player_4": 1}
    info = env.infos["player_0"]
    assert (info["winner"], info["reason"]) == ("evil", "five team proposals rejected in a row")
    assert info["roles"] == ROLES and env.infos["player_3"]["score"] == 1.0
    assert "Game over: evil wins" in env.observe("player_1")["text"]
    for _agent in env.agent_iter():
        assert env.last()[2] is True
        env.step(None)
    assert env.agents == []


def test_good_player_failing_is_reported_and_played_as_success():
    env = scenario_env()
    act(env, "Team: [1, 2]")
    for _ in range(5):
        act(env, "I approve.")
    agent, info = act(env, "fail")
    assert agent == "player_1" and info["last_action"] == "success"
    assert info["illegal_reason"] == "good players can only play Success; played success"
    act(env, "success")
    assert env.infos["player_0"]["quests"] == [{"team": [1, 2], "fails": 0}]


def test_one_fail_sinks_the_quest():
    env = scenario_env()
    act(env, "propose 0,3")
    for _ in range(5):
        act(env, "approve")
    act(env, "success")
    act(env, "fail")
    info = env.infos["player_2"]
    assert info["quests"] == [{"team": [0, 3], "fails": 1}]
    assert info["predicates"]["quests_lost"] == 1 and info["predicates"]["last_quest_failed"]
    assert "quest 1: FAIL (team 0,3, 1 fail cards)" in env.observe("player_2")["text"]


def test_assassination_refuses_an_evil_target_then_names_merlin():
    env = scenario_env(rounds=1, fails=[0, 0])
    while env.unwrapped.game.phase != "proposal":
        act(env, "pass")
    act(env, "propose 1,2")
    for _ in range(5):
        act(env, "approve")
    act(env, "success")
    act(env, "success")
    assert env.agent_selection == "player_3"  # the Minion speaks first
    assert env.infos["player_3"]["action_templates"] == ["say <message>"]
    act(env, "say player 0 is Merlin")
    act(env, "pass")
    assert env.agent_selection == "player_4"
    agent, info = act(env, "assassinate 3")
    assert agent == "player_4" and env.agent_selection == "player_4"
    assert "player 3 is evil" in info["illegal_reason"] and not any(env.terminations.values())
    act(env, "assassinate player 0")
    info = env.infos["player_1"]
    assert info["winner"] == "evil" and info["assassination_target"] == 0
    assert env.rewards["player_4"] == 1 and env.rewards["player_0"] == 0


def test_text_observation_holds_role_state_discussion_and_request():
    env = avalon_v0.env(rounds=1, render_mode="ansi")
    env.reset(options={"state": {"roles": ROLES, "leader": 2, "fails": [1]}})
    act(env, "say I am on the good side.")
    text = env.observe("player_0")["text"]
    for fragment in (
        "You are Merlin (good side). You see the evil players: player_3, player_4.",
        "quest 1: FAIL (1 fail cards)",
        "Current quest: 2 (team of 3), proposal 1 of 5, rejections in a row: 0.",
        "Leader: player_2.",
        "[q2p1] player_2: I am on the good side.",
        "Now: Waiting for player_3 to speak.",
    ):
        assert fragment in text
    assert env.observe("player_3")["text"].endswith("or 'pass'.")
    assert env.render() == env.observe("player_3")["text"]
    plain = avalon_v0.env()
    plain.reset(seed=0)
    assert plain.render() is None  # render_mode=None renders nothing


def test_random_strings_and_non_strings():
    env = avalon_v0.env()
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    space = env.action_space("player_0")
    space.seed(0)
    for _ in range(400):
        if not env.agents:
            break
        if env.terminations[env.agent_selection]:
            env.step(None)
            continue
        action = space.sample() if rng.random() < 0.5 else "\u2713 I appr\u00f6ve \x00"
        env.step(action)
        assert env.observation_space(env.agent_selection).contains(env.observe(env.agent_selection))
    env.reset(seed=5)
    with pytest.raises(ValueError, match="must be a str"):
        env.step(3)


def play_random_game(seed: int) -> str:
    """Digest of every observation, reward and info of one random-legal game."""
    env = avalon_v0.env()
    env.reset(seed=seed)
    policies = {agent: RandomPolicy(seed + i) for i, agent in enumerate(env.possible_agents)}
    digest = hashlib.sha256()
    for agent in env.agent_iter():
        obs, reward, term, trunc, info = env.last()
        digest.update(
            json.dumps([agent, obs["text"], obs["observation"].tolist(), reward, info]).encode()
        )
        env.step(None if term or trunc else policies[agent].act(obs, info))
    return digest.hexdigest()


def test_deterministic_across_processes():
    here = [play_random_game(seed) for seed in (0, 7)]
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r});"
        "from test_avalon_env import play_random_game;"
        "print(play_random_game(0), play_random_game(7))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONHASHSEED": "123"},
    )
    assert out.stdout.split() == here
    assert here[0] != here[1]
