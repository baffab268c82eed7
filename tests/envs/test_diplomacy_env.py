"""The Diplomacy AEC env on the real engine: turn structure, orders, press, scenarios."""

from __future__ import annotations

import sys

import pytest

pytest.importorskip("diplomacy")

from gymnasium.error import DependencyNotInstalled  # noqa: E402

from cosplay_envs import diplomacy_v0  # noqa: E402
from cosplay_envs.core import ScenarioError  # noqa: E402

pytestmark = pytest.mark.diplomacy


def make(**kwargs):
    env = diplomacy_v0.env(**kwargs)
    return env


def play_turn(env, actions: dict[str, str]) -> None:
    """Step until every power in the current turn has acted (missing powers send "")."""
    start = env.unwrapped.phases_processed, env.unwrapped._stage, env.unwrapped._round
    while env.agents:
        now = env.unwrapped.phases_processed, env.unwrapped._stage, env.unwrapped._round
        if now != start:
            return
        agent = env.agent_selection
        _, _, term, trunc, _ = env.last()
        env.step(None if term or trunc else actions.get(agent, ""))


def scenario(phase: str, units: dict, centers: dict, **kwargs) -> dict:
    return {"state": {"phase": phase, "units": units, "centers": centers, **kwargs}}


def test_missing_engine_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "diplomacy", None)  # makes `import diplomacy` fail
    with pytest.raises(DependencyNotInstalled, match=r'pip install "cosplay\[diplomacy\]".*AGPLv3'):
        diplomacy_v0.raw_env()


def test_orders_are_normalised_validated_and_reported() -> None:
    env = make(negotiation_rounds=0)
    env.reset(seed=0)
    assert env.agent_selection == "austria"
    while env.agent_selection != "france":
        env.step("")
    _, _, _, _, info = env.last()
    assert info["stage"] == "orders" and info["acting"] is True
    assert sorted(info["legal_orders"]) == ["A MAR", "A PAR", "F BRE"]
    assert info["legal_orders"]["A PAR"][:2] == ["A PAR - BRE", "A PAR - BUR"]
    assert info["valid_actions"] == sorted(o for v in info["legal_orders"].values() for o in v)
    env.step(
        "a par - bur\nF BRE->MID\nA MAR S A PAR - BUR\nA PAR H\nA MUN - BUR\n"
        "A MAR - MOS\nF LON - NTH\nhello world\n\x00\x01 - - -"
    )
    info = env.infos["france"]
    assert info["accepted"] == ["A MAR S A PAR - BUR", "A PAR - BUR", "F BRE - MAO"]
    assert [r["reason"] for r in info["rejected"]] == [
        "A PAR already has an order",
        "A MUN belongs to GERMANY",
        "not a legal order for A MAR",
        "F LON belongs to ENGLAND",
        "not an order: write e.g. 'A PAR - BUR'",
        "not an order: write e.g. 'A PAR - BUR'",
    ]
    assert info["illegal_reason"].startswith("'A PAR H': A PAR already has an order")
    assert env.agent_selection == "germany"
    play_turn(env, {})
    units = env.infos["france"]["units"]["FRANCE"]
    assert units == ["A BUR", "A MAR", "F MAO"]  # the supported move went through
    assert env.infos["france"]["phase"] == "F1901M"


def test_orders_from_a_coast_are_accepted_in_any_case() -> None:
    state = scenario("S1901M", {"TURKEY": ["F BUL/EC", "F ANK"]}, {"TURKEY": ["ANK"]})
    env = make(negotiation_rounds=0)
    env.reset(seed=0, options=state)
    assert env.agent_selection == "turkey"
    env.step("f bul/ec s f ank - con\nF ANK - CON")
    assert env.infos["turkey"]["accepted"] == ["F ANK - CON", "F BUL/EC S F ANK - CON"]
    assert env.infos["turkey"]["rejected"] == []
    assert env.infos["turkey"]["units"]["TURKEY"] == ["F BUL/EC", "F CON"]


def test_random_text_never_crashes_and_units_hold() -> None:
    env = make(negotiation_rounds=1, max_phases=2)
    env.reset(seed=3)
    rng = env.unwrapped.action_space("france")
    rng.seed(5)
    for _ in range(30):
        if not env.agents:
            break
        _, _, term, trunc, _ = env.last()
        env.step(None if term or trunc else rng.sample())
    # 2 phases of noise: every unit held, nothing changed hands
    assert env.unwrapped.phases_processed == 2
    assert env.unwrapped._units["FRANCE"] == ["A MAR", "A PAR", "F BRE"]


def test_messages_are_private_and_delivered_at_round_end() -> None:
    env = make(negotiation_rounds=2)
    env.reset(seed=0)
    assert env.infos["austria"]["stage"] == "negotiation"
    assert env.infos["austria"]["legal_orders"] == {}
    assert env.infos["austria"]["valid_actions"][:3] == [
        "PASS",
        "to ALL: <message>",
        "to ENGLAND: <message>",
    ]
    env.step("to FRANCE: secret plan\nto ALL: hello everyone\nto NARNIA: hi")
    assert env.infos["austria"]["accepted"] == ["to FRANCE: secret plan", "to ALL: hello everyone"]
    assert env.infos["austria"]["rejected"] == [
        {"line": "to NARNIA: hi", "reason": "unknown recipient NARNIA"}
    ]
    france_text = env.observe("france")["text"]
    assert "secret plan" not in france_text  # not delivered before the round ends
    play_turn(env, {})
    assert env.unwrapped._round == 2
    texts = {a: env.observe(a)["text"] for a in env.agents}
    assert "AUSTRIA -> FRANCE: secret plan" in texts["france"]
    assert "AUSTRIA -> FRANCE: secret plan" in texts["austria"]
    for agent in ("england", "germany", "italy", "russia", "turkey"):
        assert "secret plan" not in texts[agent]
    assert all("[round 1] AUSTRIA -> ALL: hello everyone" in t for t in texts.values())
    play_turn(env, {})  # round 2
    assert env.infos[env.agent_selection]["stage"] == "orders"
    play_turn(env, {})  # orders: all hold
    assert "secret plan" not in env.observe("france")["text"]  # press is per phase


def test_supply_centres_change_only_after_fall() -> None:
    env = make(negotiation_rounds=0)
    env.reset(seed=0)
    play_turn(env, {"france": "A MAR - SPA"})
    assert env.infos["france"]["phase"] == "F1901M"
    assert env.infos["france"]["supply_centres"]["FRANCE"] == 3
    assert env.infos["france"]["predicates"]["centre_change"] == 0
    assert env.unwrapped.rewards["france"] == pytest.approx(3 / 18)
    play_turn(env, {"france": "A SPA H"})
    info = env.infos["france"]
    assert info["phase"] == "W1901A"
    assert info["supply_centres"]["FRANCE"] == 4
    assert info["centers"]["FRANCE"] == ["BRE", "MAR", "PAR", "SPA"]
    assert info["predicates"]["centre_change"] == 1
    assert env.unwrapped.rewards["france"] == pytest.approx(4 / 18)
    # France acted in F1901M, which restarted its accumulation (AEC semantics)
    assert env.unwrapped._cumulative_rewards["france"] == pytest.approx(4 / 18)
    # adjustments: only France has a build, so only France is asked
    assert env.agent_selection == "france" and env.unwrapped._queue == ["FRANCE"]
    assert info["predicates"]["builds_pending"] == 1
    assert sorted(info["legal_orders"]) == ["MAR"]  # PAR and BRE are occupied
    env.step("build army PAR\nbuild fleet MAR")
    assert env.infos["france"]["accepted"] == ["F MAR B"]
    assert env.infos["france"]["rejected"] == [
        {"line": "build army PAR", "reason": "FRANCE has no unit or build site A PAR to order"}
    ]
    assert env.infos["france"]["units"]["FRANCE"] == ["A PAR", "A SPA", "F BRE", "F MAR"]


def test_adjustment_builds_are_capped() -> None:
    state = scenario(
        "W1901A",
        {"FRANCE": ["A PIC"], "GERMANY": ["A MUN"]},
        {"FRANCE": ["PAR", "BRE", "MAR"], "GERMANY": ["MUN"]},
    )
    env = make()
    env.reset(seed=0, options=state)
    assert env.agent_selection == "france"  # Germany has nothing to do
    info = env.infos["france"]
    assert sorted(info["legal_orders"]) == ["BRE", "MAR", "PAR"]
    env.step("build army PAR\nF BRE B\nA MAR B")
    assert env.infos["france"]["accepted"] == ["F BRE B", "A PAR B"]
    assert env.infos["france"]["rejected"] == [
        {"line": "A MAR B", "reason": "only 2 builds allowed"}
    ]
    assert env.infos["france"]["units"]["FRANCE"] == ["A PAR", "A PIC", "F BRE"]
    assert env.infos["france"]["phase"] == "S1902M"


def test_retreat_phase_asks_only_the_dislodged_power_then_elimination() -> None:
    state = scenario(
        "F1901M",
        {"FRANCE": ["A BUR", "A PIC", "A GAS"], "GERMANY": ["A PAR"]},
        {"FRANCE": ["BRE", "MAR"]},
    )
    env = make(negotiation_rounds=0)
    env.reset(seed=0, options=state)
    assert env.unwrapped._queue == ["FRANCE", "GERMANY"]
    play_turn(env, {"france": "A BUR - PAR\nA PIC S A BUR - PAR\nA GAS S A BUR - PAR"})
    # the five powers without units or centres were eliminated by that first phase
    assert [a for a, done in env.terminations.items() if done] == [
        "austria", "england", "italy", "russia", "turkey",
    ]  # fmt: skip
    while env.agent_selection != "germany":
        env.step(None)
    assert env.agents == ["france", "germany"]
    info = env.infos["germany"]
    assert info["phase"] == "F1901R"
    assert env.unwrapped._queue == ["GERMANY"]
    assert info["legal_orders"] == {"A PAR": ["A PAR D", "A PAR R BRE"]}
    assert info["units"]["GERMANY"] == []
    env.step("A PAR D")
    # France took PAR (3 centres, 3 units: no adjustment phase); Germany is out
    assert env.infos["germany"]["eliminated"] is True
    assert env.terminations["germany"] is True
    assert env.unwrapped.rewards["germany"] == 0.0
    assert env.infos["france"]["supply_centres"]["FRANCE"] == 3
    assert env.infos["france"]["phase"] == "S1902M"
    assert env.agent_selection == "germany"  # the dead agent steps out first
    env.step(None)
    assert "germany" not in env.agents
    assert env.agent_selection == "france"


def test_phase_cap_truncates_everyone() -> None:
    env = make(max_phases=3, negotiation_rounds=1)
    env.reset(seed=0)
    steps = 0
    for _agent in env.agent_iter(max_iter=500):
        _, _, term, trunc, _ = env.last()
        env.step(None if term or trunc else "")
        steps += 1
    # phases S1901M, F1901M (7 messages + 7 orders each), then S1902M: no adjustment needed
    assert env.unwrapped.phases_processed == 3
    assert steps == 3 * 14 + 7
    assert all(env.unwrapped.truncations.values())
    assert not any(env.unwrapped.terminations.values())


def test_scenario_loading_sets_the_exact_position() -> None:
    state = scenario(
        "F1905M",
        {"russia": ["F STP/NC", "A MOS"], "TURKEY": ["F BLA"]},
        {"RUSSIA": ["STP", "MOS", "SEV"], "TURKEY": ["ANK"]},
        phases_processed=18,
    )
    env = make(negotiation_rounds=0, render_mode="ansi")
    env.reset(seed=1, options=state)
    assert env.agent_selection == "russia"
    info = env.infos["russia"]
    assert info["units"]["RUSSIA"] == ["A MOS", "F STP/NC"]
    assert info["units"]["FRANCE"] == [] and info["supply_centres"]["RUSSIA"] == 3
    assert info["threatened_homes"] == ["SEV"]
    assert info["predicates"]["threatened_home_centres"] == 1
    text = env.render()
    assert isinstance(text, str) and "Phase F1905M (FALL 1905 MOVEMENT)" in text
    assert "processed phase 19 of at most 20" in text
    play_turn(env, {})
    play_turn(env, {})
    assert env.unwrapped.phases_processed == 20
    with pytest.raises(ScenarioError, match="'units'"):
        env.reset(options=scenario("S1901M", {"FRANCE": ["F PAR"]}, {}))
    for malformed in ("A", "", "A PAR B"):  # the engine's parser raises on some of these
        with pytest.raises(ScenarioError, match="'units' has an invalid"):
            env.reset(options=scenario("S1901M", {"FRANCE": [malformed]}, {}))
    env.reset(options=scenario("S1901M", {"france": ["a  par"]}, {"france": [" par "]}))
    assert env.infos["france"]["units"]["FRANCE"] == ["A PAR"]
    assert env.infos["france"]["centers"]["FRANCE"] == ["PAR"]


def test_non_text_action_is_a_clear_error() -> None:
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be a str"):
        env.step(3)


def test_observation_in_space() -> None:
    env = make()
    env.reset(seed=0)
    obs = env.observe("italy")
    space = env.observation_space("italy")
    assert space.contains(obs)
    board = obs["observation"]
    assert board[-1].tolist()[:7] == [0, 0, 0, 2, 5, 1, 0]  # S, M, 1901, waiting, ITALY
    plain = diplomacy_v0.raw_env()
    plain.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert plain.render() is None


def test_registered_in_the_pettingzoo_registry() -> None:
    import pettingzoo

    import cosplay_envs  # noqa: F401  (registers on import)

    env = pettingzoo.make("aec", "cosplay/Diplomacy-v0", max_phases=5, negotiation_rounds=0)
    env.reset(seed=0)
    assert env.unwrapped.metadata["name"] == "diplomacy_v0"
    assert (env.unwrapped.max_phases, env.unwrapped.negotiation_rounds) == (5, 0)
    assert env.agent_selection == "austria" and env.infos["austria"]["stage"] == "orders"


def test_messy_spellings_reach_the_engine() -> None:
    env = make(negotiation_rounds=0)
    env.reset(seed=0)
    while env.agent_selection != "france":
        env.step("")
    env.step("A PAR->BUR\n  f bre - mid.\narmy MAR move to SPA")
    assert env.infos["france"]["accepted"] == ["A MAR - SPA", "A PAR - BUR", "F BRE - MAO"]
    assert env.infos["france"]["rejected"] == []
    assert "illegal_reason" not in env.infos["france"]


def test_phase_cap_counts_retreat_and_adjustment_phases() -> None:
    state = scenario(
        "F1901M",
        {"FRANCE": ["A BUR", "A PIC", "A GAS"], "GERMANY": ["A PAR"]},
        {"FRANCE": ["BRE", "MAR", "SPA"], "GERMANY": ["MUN"]},
    )
    env = make(max_phases=3, negotiation_rounds=1)
    env.reset(seed=0, options=state)
    attack = "A BUR - PAR\nA PIC S A BUR - PAR\nA GAS S A BUR - PAR"
    asked, ended = [], {}  # (phase, stage, power) of every live turn; agent -> (term, trunc)
    for agent in env.agent_iter(max_iter=100):
        _, _, term, trunc, info = env.last()
        if term or trunc:
            ended[agent] = (term, trunc)
            env.step(None)
            continue
        asked.append((info["phase"], info["stage"], agent))
        answers = {"F1901R": "A PAR R BRE", "W1901A": "A MUN B"}
        env.step(answers.get(info["phase"], attack if agent == "france" else ""))
    # press only in the movement phase; the retreat and the build ask Germany alone
    assert asked == [
        ("F1901M", "negotiation", "france"),
        ("F1901M", "negotiation", "germany"),
        ("F1901M", "orders", "france"),
        ("F1901M", "orders", "germany"),
        ("F1901R", "orders", "germany"),
        ("W1901A", "orders", "germany"),
    ]
    assert env.unwrapped.phases_processed == 3 and env.unwrapped._phase == "S1902M"
    # the five powers with nothing were eliminated by the first phase; the cap cut the rest
    assert ended == {
        a: (True, False) for a in ("austria", "england", "italy", "russia", "turkey")
    } | {
        "france": (False, True),
        "germany": (False, True),
    }
    assert env.unwrapped._units["GERMANY"] == ["A BRE", "A MUN"]


def test_game_ended_by_the_engine_terminates_everyone() -> None:
    seventeen = ["BEL", "BER", "BRE", "DEN", "EDI", "HOL", "KIE", "LON", "LVP", "MAR"]
    seventeen += ["MUN", "NWY", "PAR", "POR", "SPA", "SWE", "TUN"]
    state = scenario(
        "F1905M",
        {"FRANCE": ["A BUR", "A TYR"], "ITALY": ["A ROM"]},
        {"FRANCE": seventeen, "ITALY": ["NAP", "ROM"]},
    )
    env = make(negotiation_rounds=0)
    env.reset(seed=0, options=state)
    env.step("A TYR - VEN")  # the 18th centre, taken at the end of Fall
    env.step("")
    assert env.unwrapped._game.is_game_done and env.unwrapped.phases_processed == 1
    assert all(env.terminations.values()) and not any(env.truncations.values())
    info = env.infos["france"]
    assert info["supply_centres"]["FRANCE"] == 18 and info["predicates"]["solo_win"] is True
    assert info["stage"] == "done" and info["valid_actions"] == []
    assert env.observe("france")["text"].endswith("The game is over.\n")
    assert env.rewards == {a: 0.0 for a in env.possible_agents} | {
        "france": 1.0,
        "italy": pytest.approx(2 / 18),
    }


def test_loaded_adjustment_with_nothing_to_order_is_resolved_at_reset() -> None:
    state = scenario("W1901A", {"FRANCE": ["A PAR", "F BRE", "A MAR"]}, {"FRANCE": ["PAR", "BRE"]})
    env = make()
    env.reset(seed=0, options=state)  # France must disband: it is asked
    assert env.infos["france"]["legal_orders"] == {
        "A MAR": ["A MAR D"], "A PAR": ["A PAR D"], "F BRE": ["F BRE D"],
    }  # fmt: skip
    state["state"]["centers"]["FRANCE"] += ["MAR", "SPA"]  # a build, but every home is taken
    env.reset(seed=0, options=state)
    assert env.unwrapped.phases_processed == 1 and env.infos["france"]["phase"] == "S1902M"
    assert env.rewards == {a: 0.0 for a in env.possible_agents}
    # that phase eliminated the six empty powers: France is alone, so nobody to talk to
    assert [a for a, done in env.terminations.items() if not done] == ["france"]
    assert env.agent_selection == "france" and env.infos["france"]["stage"] == "orders"


def test_phase_predicates_match_the_per_power_helpers_on_the_real_map() -> None:
    """The env's one-pass predicates (bit masks) agree with the readable per-power helpers
    on every power of every phase of seeded random games, centre changes included."""
    import numpy as np

    from cosplay_envs.diplomacy import board

    env = make(max_phases=14, negotiation_rounds=0)
    raw = env.unwrapped
    graph = board.province_graph(raw._game.map.loc_abut)
    checked = 0
    for seed in range(3):
        rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        seen_phase = None
        for _agent in env.agent_iter():
            _, _, term, trunc, info = env.last()
            if info["phase"] != seen_phase and info["phase"] != "COMPLETED":
                seen_phase = info["phase"]
                for other, other_info in env.infos.items():
                    power = other.upper()
                    homes = raw._homes[power]
                    args = (info["units"], info["centers"], homes)
                    expected = board.power_predicates(
                        power, seen_phase, *args, raw._centre_history[power], graph
                    )
                    assert other_info["predicates"] == expected, (seed, seen_phase, power)
                    assert other_info["threatened_homes"] == board.threatened_homes(
                        power, *args, graph
                    )
                    checked += 1
            legal = info["legal_orders"]
            action = "\n".join(str(rng.choice(o)) for o in legal.values())
            env.step(None if term or trunc else action)
    assert checked > 200
