"""The parallel form of Avalon and Diplomacy (cosplay_envs.parallel) against the AEC form.

One parallel step is one group of simultaneous turns (a vote, a quest, a round of press, a
phase's orders) or one single turn; the AEC form is stepped once per actor inside it. These
tests drive both forms with the same seed and actions and require the same game, check the
``acting`` lists against the rules, and run PettingZoo's parallel test suite.
"""

from __future__ import annotations

import contextlib
import io
import json
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from pettingzoo.test import max_cycles_test, parallel_api_test, parallel_seed_test, render_test

from cosplay_envs import avalon_v0
from cosplay_envs.core import ScenarioError

ROLES = ["Merlin", "Servant", "Servant", "Minion", "Assassin"]
SEATS = [f"player_{seat}" for seat in range(5)]
POWERS = ["austria", "england", "france", "germany", "italy", "russia", "turkey"]
#: What the non-acting seats send: if the parallel form passed it on, the AEC form would
#: raise (not their turn) or the games would part.
IGNORED = "propose 0,1 approve fail assassinate 0"


def diplomacy():
    """The diplomacy_v0 module, or a skip when the optional engine is missing."""
    pytest.importorskip("diplomacy")
    from cosplay_envs import diplomacy_v0

    return diplomacy_v0


def avalon_scenario(**state: Any) -> dict[str, Any]:
    return {"state": {"roles": ROLES, "leader": 0, **state}}


def same(a: Any, b: Any) -> bool:
    """Equality of observations (dicts of arrays and text) and of plain values."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b)) and np.asarray(a).dtype == np.asarray(b).dtype
    return a == b


def without_acting(info: dict[str, Any]) -> str:
    """An info as JSON minus ``acting`` (a list in the parallel form, a bool in Diplomacy AEC)."""
    return json.dumps({k: v for k, v in info.items() if k != "acting"}, sort_keys=True)


# ------------------------------------------------------------------ policies


def avalon_policy(rng: np.random.Generator, obs: Any, info: dict[str, Any]) -> str:
    return str(rng.choice(info["valid_actions"]))


def diplomacy_policy(rng: np.random.Generator, obs: Any, info: dict[str, Any]) -> str:
    if info["stage"] == "negotiation":
        choice = str(rng.choice(info["valid_actions"]))
        return choice.replace("<message>", f"hello {int(rng.integers(100))}")
    orders = [str(rng.choice(options)) for _, options in sorted(info["legal_orders"].items())]
    return "\n".join(orders)


Policy = Callable[[np.random.Generator, Any, dict[str, Any]], str]


def play_both(par, aec, seed: int, policy: Policy, max_steps: int = 400) -> int:
    """Play ``par`` with ``policy`` and ``aec`` with the acting seats' actions; compare as we go.

    Every actor's parallel view must be what the AEC form shows it on its turn; after every
    group every agent's observation, the group's summed rewards and the flags must agree.
    Returns the number of parallel steps.
    """
    rng = np.random.default_rng(seed)
    obs, infos = par.reset(seed=seed)
    aec.reset(seed=seed)
    for step in range(max_steps):
        if not par.agents:
            return step
        acting = infos[par.agents[0]]["acting"]
        assert all(infos[agent]["acting"] == acting for agent in par.agents)
        assert acting and acting[0] == aec.agent_selection
        actions = {
            agent: policy(rng, obs[agent], infos[agent]) if agent in acting else IGNORED
            for agent in par.agents
        }
        summed = dict.fromkeys(par.agents, 0.0)
        for agent in acting:
            assert aec.agent_selection == agent
            aec_obs, _, term, trunc, aec_info = aec.last()
            assert not (term or trunc)
            assert same(aec_obs, obs[agent]), f"{agent}'s own-turn view differs at step {step}"
            assert without_acting(aec_info) == without_acting(infos[agent])
            aec.step(actions[agent])
            for other in summed:
                summed[other] += aec.rewards.get(other, 0.0)
        before = list(par.agents)
        obs, rewards, terminations, truncations, infos = par.step(actions)
        assert set(obs) == set(rewards) == set(infos) == set(before)
        assert rewards == summed
        assert terminations == {agent: aec.terminations[agent] for agent in before}
        assert truncations == {agent: aec.truncations[agent] for agent in before}
        next_acting = infos[before[0]]["acting"]
        for agent in before:  # later actors of the next group are checked on their turn
            if agent not in next_acting[1:]:
                assert same(obs[agent], aec.observe(agent)), f"{agent} differs after {step}"
                assert without_acting(infos[agent]) == without_acting(aec.infos[agent])
        while aec.agents and (
            aec.terminations[aec.agent_selection] or aec.truncations[aec.agent_selection]
        ):
            aec.step(None)
        assert par.agents == aec.agents
    raise AssertionError(f"no end within {max_steps} parallel steps")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_avalon_parallel_and_aec_play_the_same_game(seed: int) -> None:
    par, aec = avalon_v0.parallel_env(rounds=1), avalon_v0.env(rounds=1)
    steps = play_both(par, aec, seed, avalon_policy)
    assert steps > 8  # at least one discussion round, a proposal, a vote and more
    assert vars(par.aec_env.game) == vars(aec.unwrapped.game)
    assert par.aec_env.game.is_over and aec.agents == []


@pytest.mark.diplomacy
def test_diplomacy_parallel_and_aec_play_the_same_game() -> None:
    dip = diplomacy()
    par, aec = dip.parallel_env(max_phases=6), dip.env(max_phases=6)
    play_both(par, aec, 3, diplomacy_policy)
    games = par.aec_env._game, aec.unwrapped._game
    states = [{k: v for k, v in g.get_state().items() if k != "timestamp"} for g in games]
    assert states[0] == states[1]
    history = [{str(k): dict(v) for k, v in g.order_history.items()} for g in games]
    assert history[0] == history[1] and len(history[0]) == 6
    assert par.aec_env._messages == aec.unwrapped._messages
    assert par.aec_env.phases_processed == aec.unwrapped.phases_processed == 6


# ------------------------------------------------------------------ who acts


def test_avalon_acting_follows_the_rules() -> None:
    env = avalon_v0.parallel_env(rounds=0)
    obs, infos = env.reset(options=avalon_scenario(leader=2))
    assert all(info["acting"] == ["player_2"] for info in infos.values())  # the leader proposes
    obs, _, _, _, infos = env.step({**dict.fromkeys(SEATS, IGNORED), "player_2": "propose 1,2"})
    vote = ["player_2", "player_3", "player_4", "player_0", "player_1"]  # from the leader
    assert infos["player_0"]["acting"] == vote
    # every voter sees its own turn: asked to vote, with the vote menu
    assert infos["player_4"]["valid_actions"] == ["approve", "reject"]
    assert obs["player_4"]["text"].endswith("Now: Vote on team 1,2: 'approve' or 'reject'.")
    _, _, _, _, infos = env.step(dict.fromkeys(SEATS, "approve"))
    assert infos["player_3"]["acting"] == ["player_2", "player_1"]  # the team, from the leader
    assert infos["player_3"]["votes"][0]["approved"] is True
    _, _, _, _, infos = env.step({"player_1": "success", "player_2": "success"})
    assert infos["player_0"]["quests"] == [{"team": [1, 2], "fails": 0}]
    assert infos["player_0"]["acting"] == ["player_3"]  # the next leader


def test_avalon_discussion_and_assassination_have_one_actor_each() -> None:
    env = avalon_v0.parallel_env(rounds=1)
    _, infos = env.reset(options=avalon_scenario(fails=[0, 0], leader=4))
    assert infos["player_0"]["acting"] == ["player_4"]  # the leader speaks first
    _, _, _, _, infos = env.step({"player_4": "say I am on the good side."})
    assert infos["player_0"]["acting"] == ["player_0"]
    for seat in (0, 1, 2, 3):
        _, _, _, _, infos = env.step({f"player_{seat}": "pass"})
    assert infos["player_0"]["acting"] == ["player_4"] and infos["player_0"]["phase"] == "proposal"
    env.step({"player_4": "propose 0,1"})
    env.step(dict.fromkeys(SEATS, "approve"))
    _, _, _, _, infos = env.step(dict.fromkeys(SEATS, "success"))
    # third success: the Minion (seat 3), then the Assassin (seat 4) speak, then the kill
    assert infos["player_0"]["acting"] == ["player_3"]
    _, _, _, _, infos = env.step({"player_3": "pass"})
    assert infos["player_0"]["acting"] == ["player_4"]
    _, _, _, _, infos = env.step({"player_4": "pass"})
    assert infos["player_0"]["acting"] == ["player_4"] and infos["player_4"]["phase"] == (
        "assassination"
    )
    _, _, _, _, infos = env.step({"player_4": "assassinate 3"})  # evil target: refused
    assert infos["player_4"]["acting"] == ["player_4"]
    _, rewards, terminations, _, infos = env.step({"player_4": "assassinate 0"})
    assert infos["player_0"]["acting"] == [] and infos["player_0"]["winner"] == "evil"
    assert rewards == {"player_0": 0, "player_1": 0, "player_2": 0, "player_3": 1, "player_4": 1}
    assert all(terminations.values()) and env.agents == []


@pytest.mark.diplomacy
def test_diplomacy_acting_follows_the_turns() -> None:
    env = diplomacy().parallel_env(negotiation_rounds=1)
    _, infos = env.reset(seed=0)
    assert infos["england"]["acting"] == POWERS and infos["england"]["stage"] == "negotiation"
    assert infos["turkey"]["valid_actions"][:2] == ["PASS", "to ALL: <message>"]  # its turn
    _, rewards, _, _, infos = env.step(dict.fromkeys(POWERS, "PASS"))
    assert infos["austria"]["acting"] == POWERS and infos["turkey"]["stage"] == "orders"
    assert sorted(infos["france"]["legal_orders"]) == ["A MAR", "A PAR", "F BRE"]
    assert rewards == dict.fromkeys(POWERS, 0.0)
    _, rewards, _, _, infos = env.step(dict.fromkeys(POWERS, ""))
    assert infos["italy"]["phase"] == "F1901M" and infos["italy"]["acting"] == POWERS
    assert rewards["russia"] == 4 / 18 and rewards["france"] == 3 / 18  # paid per phase


@pytest.mark.diplomacy
def test_diplomacy_retreats_ask_only_the_dislodged_power() -> None:
    env = diplomacy().parallel_env(negotiation_rounds=0)
    state = {
        "phase": "F1901M",
        "units": {"FRANCE": ["A BUR", "A PIC", "A GAS"], "GERMANY": ["A PAR"]},
        "centers": {"FRANCE": ["BRE", "MAR"]},
    }
    _, infos = env.reset(seed=0, options={"state": state})
    assert infos["austria"]["acting"] == ["france", "germany"]  # only they have units
    orders = "A BUR - PAR\nA PIC S A BUR - PAR\nA GAS S A BUR - PAR"
    _, _, terminations, _, infos = env.step({"france": orders, "germany": ""})
    assert [agent for agent, done in terminations.items() if done] == [
        "austria", "england", "italy", "russia", "turkey",
    ]  # fmt: skip
    assert env.agents == ["france", "germany"] and set(infos) == set(POWERS)
    assert infos["germany"]["acting"] == ["germany"] and infos["germany"]["phase"] == "F1901R"
    _, rewards, terminations, _, infos = env.step({"germany": "A PAR D", "france": IGNORED})
    assert terminations == {"france": False, "germany": True}
    assert rewards == {"france": 3 / 18, "germany": 0.0}
    assert infos["france"]["acting"] == ["france"] and infos["france"]["phase"] == "S1902M"
    assert env.agents == ["france"]


# ------------------------------------------------------------------ actions and errors


def test_an_actor_without_a_str_action_is_refused_before_anything_is_played() -> None:
    env = avalon_v0.parallel_env(rounds=0)
    env.reset(options=avalon_scenario())
    env.step({"player_0": "propose 0,1"})
    votes = dict.fromkeys(SEATS, "approve")
    with pytest.raises(ValueError, match=r"got \{'player_3': 'NoneType'\}"):
        env.step({**votes, "player_3": None})
    with pytest.raises(ValueError, match=r"got \{'player_4': 'NoneType'\}"):
        env.step({seat: votes[seat] for seat in SEATS[:4]})
    assert env.aec_env.game.votes_cast == 0  # nobody's vote went in
    _, _, _, _, infos = env.step(votes)
    assert infos["player_0"]["acting"] == ["player_0", "player_1"]


def test_max_cycles_is_validated_and_settable() -> None:
    for bad in (0, -1, True, 2.5, "3"):
        with pytest.raises(ValueError, match="max_cycles"):
            avalon_v0.raw_env(max_cycles=bad)
    env = avalon_v0.parallel_env(max_cycles=3)
    assert env.max_cycles == env.aec_env.max_cycles == 3
    env.max_cycles = 9
    assert env.aec_env.max_cycles == 9
    with pytest.raises(ValueError, match="max_cycles"):
        env.max_cycles = 0


# ------------------------------------------------------------------ max_cycles


def aec_turns(env) -> dict[str, int]:
    """Play ``env`` (AEC) to the end with "pass"; count each agent's live turns."""
    turns = dict.fromkeys(env.possible_agents, 0)
    for agent in env.agent_iter(max_iter=1000):
        _, _, term, trunc, _ = env.last()
        turns[agent] += not (term or trunc)
        env.step(None if term or trunc else "pass")
    return turns


def test_avalon_max_cycles_truncates_both_forms_after_the_same_groups() -> None:
    # rounds=1, leader 0: five speakers, the proposal, then the vote: seven groups
    aec = avalon_v0.env(rounds=1, max_cycles=7)
    aec.reset(options=avalon_scenario())
    assert aec_turns(aec) == {
        "player_0": 3,
        "player_1": 2,
        "player_2": 2,
        "player_3": 2,
        "player_4": 2,
    }
    assert aec.unwrapped.game.rejections == 1  # the vote was played and resolved
    par = avalon_v0.parallel_env(rounds=1, max_cycles=7)
    par.reset(options=avalon_scenario())
    for step in range(7):
        assert par.agents == SEATS
        _, _, terminations, truncations, _ = par.step(dict.fromkeys(SEATS, "pass"))
        assert all(truncations.values()) is (step == 6) and not any(terminations.values())
    assert par.agents == [] and par.aec_env.game.rejections == 1


def test_pettingzoo_max_cycles_test_cannot_hold_for_avalons_aec_form() -> None:
    """PettingZoo's max_cycles_test needs most agents to act in every cycle of the AEC form.

    Its parallel half passes (4 steps, then all truncated), but in Avalon's first four cycles
    only four speakers talk, one turn each, so the AEC half's "max turns == max_cycles"
    assertion fails, whatever a cycle is taken to be (the leader's extra proposal turn puts
    the busiest agent ahead of the median). Diplomacy, where everyone acts, passes it.
    """
    with pytest.raises(AssertionError) as caught, contextlib.redirect_stdout(io.StringIO()):
        max_cycles_test(avalon_v0)
    assert "np.max(agent_counts)" in str(caught.traceback[-1].statement)
    aec = avalon_v0.env(max_cycles=4)
    aec.reset(options=avalon_scenario())
    assert aec_turns(aec) == {
        "player_0": 1,
        "player_1": 1,
        "player_2": 1,
        "player_3": 1,
        "player_4": 0,
    }


def test_a_snapshot_keeps_the_cycle_count_and_its_max_cycles() -> None:
    env = avalon_v0.env(rounds=0, max_cycles=2)
    env.reset(options=avalon_scenario())
    env.step("propose 0,1")
    env.step("approve")  # mid-vote: one cycle done, the second half played
    snap = env.unwrapped.snapshot()
    for _ in range(4):
        env.step("approve")
    assert all(env.truncations.values())
    env.unwrapped.restore(snap)
    assert not any(env.truncations.values()) and env.agent_selection == "player_1"
    for _ in range(4):
        env.step("approve")
    assert all(env.truncations.values())
    with pytest.raises(ScenarioError, match="max_cycles"):
        avalon_v0.env(rounds=0, max_cycles=3).unwrapped.restore(snap)


# ------------------------------------------------------------------ PettingZoo's tests


def test_parallel_api_test_passes_without_warnings() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with contextlib.redirect_stdout(io.StringIO()):
            parallel_api_test(avalon_v0.parallel_env(), num_cycles=300)
            parallel_api_test(avalon_v0.parallel_env(rounds=0), num_cycles=300)
    assert [str(w.message) for w in caught] == []


def test_parallel_seed_test_passes_without_warnings() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_seed_test(avalon_v0.parallel_env, num_cycles=300)
        parallel_seed_test(lambda: avalon_v0.parallel_env(rounds=0), num_cycles=300)


@pytest.mark.diplomacy
def test_diplomacy_parallel_api_seed_and_max_cycles_tests_pass_without_warnings() -> None:
    dip = diplomacy()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with contextlib.redirect_stdout(io.StringIO()):
            parallel_api_test(dip.parallel_env(max_phases=4), num_cycles=200)
            parallel_seed_test(lambda: dip.parallel_env(max_phases=3), num_cycles=120)
            max_cycles_test(dip)
    assert [str(w.message) for w in caught] == []


def render_fn(module: Any, **kwargs: Any) -> Callable[..., Any]:
    return lambda render_mode=None: module.env(render_mode=render_mode, **kwargs)


@pytest.mark.parametrize("game", ["avalon", "diplomacy"])
def test_render_test_passes_and_human_mode_prints_the_text(game: str, capsys) -> None:
    module = avalon_v0 if game == "avalon" else diplomacy()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        render_test(render_fn(module))
    printed = capsys.readouterr().out
    first = "Avalon, 5 players." if game == "avalon" else "Diplomacy (standard map)."
    assert printed.count(first) == 5  # five renders in human mode, each printed
    par = module.parallel_env(render_mode="ansi")
    obs, infos = par.reset(seed=0)
    first_actor = infos[par.agents[0]]["acting"][0]
    assert par.render() == obs[first_actor]["text"]
    human = module.parallel_env(render_mode="human")
    human.reset(seed=0)
    assert human.render() is None
    assert capsys.readouterr().out == obs[first_actor]["text"] + "\n"
