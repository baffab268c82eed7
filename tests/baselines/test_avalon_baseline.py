"""Tests of the scripted Avalon players (cosplay_agents.baselines.avalon)."""

from __future__ import annotations

import pytest

from cosplay_agents.baselines.avalon import (
    ScriptedAvalonPolicy,
    merlin_scores,
    play_game,
    suspicion,
    win_rates,
)
from cosplay_agents.core.policy import Policy, RandomPolicy
from cosplay_envs import avalon_v0

ROLES = ["Merlin", "Servant", "Servant", "Minion", "Assassin"]
GOOD = {"Merlin", "Servant"}


def play(seed: int, good: type, evil: type, rounds: int = 1) -> dict:
    """One seeded game with ``good`` policies on the good seats and ``evil`` on the evil ones."""
    env = avalon_v0.env(rounds=rounds)
    env.reset(seed=seed)
    roles = env.unwrapped.game.roles
    policies = {
        f"player_{s}": (good if roles[s] in GOOD else evil)(seed=seed * 10 + s) for s in range(5)
    }
    final = {}
    for agent in env.agent_iter():
        obs, _, term, trunc, info = env.last()
        if term or trunc:
            final = info
            env.step(None)
            continue
        action = policies[agent].act(obs, info)
        if isinstance(policies[agent], ScriptedAvalonPolicy):
            assert action in info["valid_actions"]
        env.step(action)
    return final


def test_is_a_policy_with_the_scripted_name():
    policy = ScriptedAvalonPolicy(seed=0)
    assert isinstance(policy, Policy) and ScriptedAvalonPolicy.name == "scripted"
    with pytest.raises(TypeError, match="unknown options"):
        ScriptedAvalonPolicy(depth=3)


def test_suspicion_follows_quest_results():
    # Seat 0 saw quest {1, 2} fail once and quest {3, 4} succeed.
    probability = suspicion(0, [{"team": [1, 2], "fails": 1}, {"team": [3, 4], "fails": 0}])
    assert probability[0] == 0
    assert probability[1] == probability[2] > probability[3] == probability[4]
    assert probability.sum() == pytest.approx(2.0)
    # Two Fail cards on {1, 2}: both must be evil.
    assert list(suspicion(0, [{"team": [1, 2], "fails": 2}])) == [0, 1, 1, 0, 0]


def test_merlin_scores_favour_the_player_who_vetoes_evil_teams():
    votes = [
        {"leader": 1, "team": [1, 3], "votes": [False, True, True, True, False], "approved": True},
        {"leader": 2, "team": [0, 2], "votes": [True, True, True, False, False], "approved": True},
    ]
    scores = merlin_scores([3, 4], votes)
    assert scores[0] == max(scores) and scores[3] == scores[4] == float("-inf")


def test_roles_play_their_scripts():
    env = avalon_v0.env(rounds=0)
    env.reset(options={"state": {"roles": ROLES, "leader": 0}})
    merlin, minion = ScriptedAvalonPolicy(seed=1), ScriptedAvalonPolicy(seed=2)
    info = env.infos["player_0"]
    team = merlin.act(env.observe("player_0"), info)
    assert team in {"propose 0,1", "propose 0,2"}  # Merlin takes a known-good partner
    env.step("propose 0,3")
    assert merlin.act(None, env.infos["player_0"]) == "reject"  # a known evil player is on it
    env.step("approve")
    for _ in range(4):
        env.step("approve")
    env.step("success")  # Merlin plays first (seat order from the leader)
    assert minion.act(None, env.infos["player_3"]) == "fail"  # alone on the team: fail
    env.reset(options={"state": {"roles": ROLES, "leader": 0}})
    env.step("propose 3,4")
    for _ in range(5):
        env.step("approve")
    cards = []
    for seat in (3, 4):
        cards.append(ScriptedAvalonPolicy().act(None, env.infos[f"player_{seat}"]))
        env.step(cards[-1])
    assert cards == ["success", "fail"]  # both on the team: only the Assassin fails
    assert env.infos["player_0"]["quests"] == [{"team": [3, 4], "fails": 1}]


def test_scripted_players_only_send_valid_actions_and_games_replay():
    ends = [play(seed, ScriptedAvalonPolicy, ScriptedAvalonPolicy) for seed in range(4)]
    finals = [play_game(seed, ScriptedAvalonPolicy, ScriptedAvalonPolicy) for seed in range(4)]
    assert [(f["winner"], f["reason"], f["roles"]) for f in finals] == [
        (f["winner"], f["reason"], f["roles"]) for f in ends
    ]
    assert all(final["seat"] == 0 for final in finals)
    report = win_rates(ScriptedAvalonPolicy, ScriptedAvalonPolicy, 4)
    assert report["good_wins"] == sum(final["winner"] == "good" for final in finals)
    assert sum(report["reasons"].values()) == 4 == report["games"]


@pytest.mark.slow
def test_scripted_good_side_beats_random_good_side(capsys):
    games = 150
    scripted = win_rates(ScriptedAvalonPolicy, ScriptedAvalonPolicy, games)
    random = win_rates(RandomPolicy, ScriptedAvalonPolicy, games)
    against_random = win_rates(ScriptedAvalonPolicy, RandomPolicy, 60)
    with capsys.disabled():  # the figures the docs' table reports, visible in the test log
        for name, report in (
            ("scripted vs scripted evil", scripted),
            ("random vs scripted evil", random),
            ("scripted vs random evil", against_random),
        ):
            print(f"\nAvalon good side {name}: {report['good_win_rate']:.3f} {report['reasons']}")
    assert scripted["good_win_rate"] > random["good_win_rate"] + 0.05, (scripted, random)
    assert against_random["good_win_rate"] > 0.5
