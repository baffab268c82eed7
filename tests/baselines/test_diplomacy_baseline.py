"""The scripted Diplomacy bot: legal orders only, deterministic, and better than random."""

from __future__ import annotations

import statistics

import pytest

pytest.importorskip("diplomacy")

from cosplay_agents.baselines.diplomacy import ScriptedDiplomacyPolicy  # noqa: E402
from cosplay_agents.core.policy import Policy, RandomPolicy  # noqa: E402
from cosplay_envs import diplomacy_v0  # noqa: E402

pytestmark = pytest.mark.diplomacy


def play(seat: str | None, seed: int, phases: int = 20) -> tuple[dict[str, int], int]:
    """One game, ``seat`` scripted (None: all random); final centres and rejected orders."""
    env = diplomacy_v0.env(max_phases=phases, negotiation_rounds=1)
    policies = {
        a: ScriptedDiplomacyPolicy(seed) if a == seat else RandomPolicy(seed * 10 + i)
        for i, a in enumerate(env.possible_agents)
    }
    env.reset(seed=seed)
    final, rejected = {}, 0
    for agent in env.agent_iter():
        obs, _, term, trunc, info = env.last()
        if agent == seat:
            rejected += len(info["rejected"])
        if term or trunc:
            final[agent] = info["score"]
        env.step(None if term or trunc else policies[agent].act(obs, info))
    return final, rejected


def test_protocol_and_name() -> None:
    policy = ScriptedDiplomacyPolicy(seed=0)
    assert isinstance(policy, Policy) and policy.name == "scripted"
    with pytest.raises(TypeError, match="unknown options"):
        ScriptedDiplomacyPolicy(depth=3)


def test_passes_press_and_builds_on_free_homes() -> None:
    policy = ScriptedDiplomacyPolicy(seed=0)
    assert (
        policy.act({}, {"legal_orders": {}, "valid_actions": ["PASS", "to ALL: <message>"]})
        == "PASS"
    )
    env = diplomacy_v0.env()
    state = {
        "phase": "W1901A",
        "units": {"FRANCE": ["A PIC"], "GERMANY": ["A MUN"]},
        "centers": {"FRANCE": ["PAR", "BRE", "MAR", "SPA"], "GERMANY": ["MUN"]},
    }
    env.reset(seed=0, options={"state": state})
    obs, _, _, _, info = env.last()
    orders = policy.act(obs, info).splitlines()
    assert orders == ["F BRE B", "A MAR B", "A PAR B"]  # one fleet for three armies
    env.step("\n".join(orders))
    assert env.infos["france"]["rejected"] == []


def test_deterministic_and_always_legal() -> None:
    first, rejected = play("italy", 3, phases=8)
    second, _ = play("italy", 3, phases=8)
    assert first == second
    assert rejected == 0


@pytest.mark.slow
def test_scripted_ends_with_more_centres_than_random() -> None:
    seeds = range(2)
    scripted, random_ = [], []
    for seat in ("austria", "england", "france", "germany", "italy", "russia", "turkey"):
        scripted += [play(seat, s)[0][seat] for s in seeds]
        random_ += [play(None, s)[0][seat] for s in seeds]
    assert statistics.fmean(scripted) > statistics.fmean(random_) + 2.0
