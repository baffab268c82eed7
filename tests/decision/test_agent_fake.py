"""The decision agent against the fake OpenAI-compatible server: scripted replies end to end."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import pytest

import cosplay_envs  # noqa: F401  (registers the ids)
from benchmarks.skill_banks import tetris_bank
from cosplay_agents.core.loops import run_owning_loop
from cosplay_agents.core.policy import RandomPolicy
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.decision import SkillAgent
from cosplay_agents.harness.run.episode import play_aec, play_gym
from cosplay_agents.llm import AuthenticationError, make_backend

RECORD_KEYS = {
    "agent", "game", "decision", "summary", "intention", "intention_source", "skill",
    "skill_name", "skill_step", "skill_contract", "switch_reason", "switched", "prompt",
    "completion", "adapter", "parse", "fallback", "action_text", "skills_mode",
    "adapters_mode", "calls",
}  # fmt: skip


def _system(messages: list[dict]) -> str:
    return str(messages[0].get("content", "")) if messages else ""


def _run_gym(env_id: str, agent: SkillAgent, seed: int, steps: int):
    env = gym.make(env_id, max_episode_steps=steps)
    try:
        return run_owning_loop(play_gym(env, agent, seed))
    finally:
        env.close()


def test_scripted_2048_episode_counts_fallbacks_and_records_everything() -> None:
    replies = ["INTENTION: [MERGE] merge toward the corner\nACTION: 2", "no idea, sorry", "left"]
    backend = make_backend("fake", script=replies)
    try:
        agent = SkillAgent(backend, "2048", seed=3)
        result = _run_gym("cosplay/2048-v0", agent, seed=0, steps=9)
    finally:
        backend.close()
    assert result.decisions["player"] == 9
    assert result.illegal["player"] == 0
    assert agent.counts["fallbacks"] == 3  # every third reply is unusable
    extras = [s.extras for s in result.steps]
    assert extras == [r.as_dict() for r in agent.records]
    assert [DecisionRecord.from_extras(e) for e in extras] == agent.records  # typed round trip
    for t, e in enumerate(extras):
        assert RECORD_KEYS <= set(e), RECORD_KEYS - set(e)
        assert e["decision"] == t
        assert e["completion"] == replies[t % 3]
        assert e["prompt"][0]["role"] == "system" and "Legal actions:" in e["prompt"][1]["content"]
        assert e["fallback"] is (t % 3 == 1)
        assert e["parse"] == ("fallback" if t % 3 == 1 else ("label" if t % 3 == 0 else "exact"))
        assert e["adapter"] is None  # the fake server serves no adapters: auto mode asks base
        assert e["intention"] == "[MERGE] merge toward the corner" if t else True
        json.dumps(e)  # JSON-safe
    # Fallback is the first legal action; "left" is parsed by name.
    assert all(s.action_name == "left" for s in result.steps[2::3])
    usage = agent.drain_usage()
    assert usage["calls"] == 9 and usage["prompt_tokens"] > 0
    assert usage["counts"]["fallbacks"] == 3
    assert agent.drain_usage()["calls"] == 0  # drained


def _tetris_script(messages: list[dict], body: dict) -> str:
    if "next strategy" in _system(messages):
        return "REASONING: holes hurt\nSKILL: 2"
    return "INTENTION: [BUILD] stack flat\nACTION: 1"


def test_bank_retrieval_skill_selection_and_adapters(tmp_path: Path) -> None:
    models = ["fake-model", "action_taking", "skill_retrieval"]
    backend = make_backend("fake", script=_tetris_script, models=models)
    try:
        agent = SkillAgent(backend, "tetris", bank=tetris_bank(), seed=1, top_k=3)
        result = _run_gym("cosplay/Tetris-v0", agent, seed=0, steps=6)
        requests = [r["body"]["model"] for r in backend.server.requests if r["body"]]
    finally:
        backend.close()
    first = result.steps[0].extras
    assert first["switch_reason"] == "none"
    assert len(first["candidates"]) == 3
    assert first["skill"] == first["candidates"][1]["skill"]  # "SKILL: 2"
    assert first["skill_parse"] == "label"
    assert [c["purpose"] for c in first["calls"]] == ["skill_selection", "action"]
    assert first["calls"][0]["adapter"] == "skill_retrieval"
    assert first["adapter"] == "action_taking"
    assert "Active skill:" in first["prompt"][1]["content"]
    assert requests[:2] == ["skill_retrieval", "action_taking"]
    assert result.illegal["player"] == 0
    assert all(s.extras["skill"] for s in result.steps)


def test_adapters_off_and_no_bank_ablations() -> None:
    models = ["fake-model", "action_taking", "skill_retrieval"]
    backend = make_backend("fake", script=_tetris_script, models=models)
    try:
        off = SkillAgent(backend, "tetris", bank=tetris_bank(), use_adapters=False)
        r_off = _run_gym("cosplay/Tetris-v0", off, seed=0, steps=3)
        none = SkillAgent(backend, "tetris", bank=tetris_bank(), skills="none")
        r_none = _run_gym("cosplay/Tetris-v0", none, seed=0, steps=3)
    finally:
        backend.close()
    assert all(c["adapter"] is None for s in r_off.steps for c in s.extras["calls"])
    assert r_off.steps[0].extras["skill"]
    assert all(s.extras["skill"] == "" and len(s.extras["calls"]) == 1 for s in r_none.steps)
    assert "Active skill" not in r_none.steps[0].extras["prompt"][1]["content"]


def test_fixed_bank_is_frozen_but_a_bank_path_is_reloaded(tmp_path: Path) -> None:
    path = tmp_path / "tetris.json"
    bank = tetris_bank()
    bank.save(path)
    backend = make_backend("fake", script=_tetris_script)
    try:
        fixed = SkillAgent(backend, "tetris", bank=path, skills="fixed")
        live = SkillAgent(backend, "tetris", bank=tmp_path / "{game}.json", skills="bank")
        for skill_id in ("S0002", "S0003"):
            bank.skills[skill_id].status = "retired"
        bank.save(path)
        fixed.reset(0)
        live.reset(0)
    finally:
        backend.close()
    assert fixed.retriever is not None and len(fixed.retriever.skills) == 3
    assert live.retriever is not None and [s.skill_id for s in live.retriever.skills] == ["S0001"]


def test_constrained_choice_goes_through_structured_output() -> None:
    backend = make_backend("fake", script="down")
    try:
        agent = SkillAgent(backend, "2048", constrained=True)
        result = _run_gym("cosplay/2048-v0", agent, seed=0, steps=2)
        body = backend.server.requests[-1]["body"]
    finally:
        backend.close()
    assert body["response_format"]["json_schema"]["schema"]["properties"]["choice"]["enum"]
    assert result.steps[0].extras["parse"] == "constrained:json_schema"
    assert result.steps[0].action_name == "down"


def test_llm_intention_mode_and_its_fallback() -> None:
    replies = ["INTENTION: [POSITION] corner", "ACTION: 1", "not a tag at all", "ACTION: 1"]
    backend = make_backend("fake", script=replies)
    try:
        agent = SkillAgent(backend, "2048", intention="llm")
        result = _run_gym("cosplay/2048-v0", agent, seed=0, steps=2)
    finally:
        backend.close()
    a, b = (s.extras for s in result.steps)
    assert [c["purpose"] for c in a["calls"]] == ["intention", "action"]
    assert (a["intention"], a["intention_source"]) == ("[POSITION] corner", "llm")
    assert b["intention_source"] == "fallback" and b["intention"].startswith("[")
    assert agent.counts["intention_fallbacks"] == 1


def test_backend_errors_are_raised_not_papered_over() -> None:
    backend = make_backend("fake", script="ACTION: 1")
    try:
        backend.server.fail_next(401)
        env = gym.make("cosplay/2048-v0")
        obs, info = env.reset(seed=0)
        with pytest.raises(AuthenticationError):
            SkillAgent(backend, "2048").act(obs, info)
    finally:
        backend.close()


def test_avalon_llm_vs_llm() -> None:
    from cosplay_envs import avalon_v0

    backend = make_backend("fake", script=["ACTION: 1", "say player 2 looks evil", "approve"])
    try:
        seats = [f"player_{i}" for i in range(5)]
        agents = {s: SkillAgent(backend, "avalon", seed=i) for i, s in enumerate(seats)}
        env = avalon_v0.env()
        result = run_owning_loop(play_aec(env, agents, seed=4, max_decisions=80))
        env.close()
    finally:
        backend.close()
    assert sum(result.illegal.values()) == 0
    actions = [s.action for s in result.steps]
    assert "say player 2 looks evil" in actions
    assert all(s.extras["game"] == "avalon" and s.extras["prompt"] for s in result.steps)
    total = sum(a.counts["decisions"] for a in agents.values())
    assert total == len(result.steps)


@pytest.mark.diplomacy
def test_diplomacy_orders_every_unit() -> None:
    pytest.importorskip("diplomacy")
    from cosplay_envs import diplomacy_v0

    def script(messages: list[dict], body: dict) -> str:
        user = messages[-1]["content"]
        if "Legal orders, by unit" not in user:
            return "to FRANCE: peace in the west?"
        # Pick the first listed order of every unit, by number.
        block = user.split("Legal orders, by unit")[1]
        firsts, seen = [], False
        for line in block.splitlines():
            if line.endswith(":") and not line.startswith(" "):
                seen = True
            elif seen and line.strip()[:1].isdigit():
                firsts.append(line.strip().split(".")[0])
                seen = False
        return "ACTION: " + ", ".join(firsts[:-1])  # leave the last unit to the default

    backend = make_backend("fake", script=script)
    try:
        env = diplomacy_v0.env(max_phases=1)
        seats = list(env.possible_agents)
        policies = {s: RandomPolicy(seed=i) for i, s in enumerate(seats)}
        agent = SkillAgent(backend, "diplomacy", seed=0)
        policies["austria"] = agent
        result = run_owning_loop(play_aec(env, policies, seed=0))
        env.close()
    finally:
        backend.close()
    mine = [s for s in result.steps if s.agent == "austria"]
    orders = [s for s in mine if "Legal orders" in s.extras["prompt"][1]["content"]]
    assert orders, "austria never gave orders"
    lines = orders[0].action.splitlines()
    assert len(lines) == 3  # every unit ordered
    assert lines[0].startswith("A BUD") and lines[2].startswith("F TRI")
    assert agent.counts["units_defaulted"] >= 1
    assert result.illegal["austria"] == 0
    assert any(s.action == "to FRANCE: peace in the west?" for s in mine)


_SUBPROCESS = textwrap.dedent(
    """
    import json, gymnasium as gym, cosplay_envs
    from cosplay_agents.decision import SkillAgent
    from cosplay_agents.harness.run.episode import play_gym
    from cosplay_agents.llm import make_backend
    from cosplay_agents.core.loops import run_owning_loop
    b = make_backend("fake", script=["ACTION: 3", "ACTION: up", "bad"])
    a = SkillAgent(b, "2048", seed=5)
    r = run_owning_loop(play_gym(gym.make("cosplay/2048-v0", max_episode_steps=6), a, 11))
    b.close()
    print(json.dumps([[s.action, s.reward, s.extras] for s in r.steps], sort_keys=True))
    """
)


def test_records_are_identical_across_processes() -> None:
    runs = [
        subprocess.run(
            [sys.executable, "-c", _SUBPROCESS], capture_output=True, text=True, check=True
        ).stdout
        for _ in range(2)
    ]
    assert runs[0] == runs[1] and json.loads(runs[0])
