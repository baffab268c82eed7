"""Real episodes with the embedded SmolLM2-135M model: a few steps of each single-player game."""

from __future__ import annotations

import asyncio
import importlib.util

import gymnasium as gym
import pytest

import cosplay_envs  # noqa: F401  (registers the ids)
from benchmarks.skill_banks import tetris_bank
from cosplay_agents.decision import SkillAgent
from cosplay_agents.harness.run.episode import play_gym

pytestmark = [pytest.mark.slow, pytest.mark.local]

GAMES = [
    ("2048", "cosplay/2048-v0"),
    ("candy", "cosplay/Candy-v0"),
    ("tetris", "cosplay/Tetris-v0"),
    pytest.param(
        "mario",
        "cosplay/SuperMario-v0",
        marks=[
            pytest.mark.mario,
            pytest.mark.skipif(
                importlib.util.find_spec("gym_super_mario_bros") is None,
                reason="needs the mario extra",
            ),
        ],
    ),
]


@pytest.fixture(scope="module")
def backend():
    pytest.importorskip("torch")
    pytest.importorskip("transformers")
    from cosplay_agents.llm import make_backend

    model = make_backend("smollm2")
    yield model
    model.close()


@pytest.mark.parametrize(("game", "env_id"), GAMES)
def test_embedded_model_plays_legal_moves(backend, game: str, env_id: str) -> None:
    bank = tetris_bank() if game == "tetris" else None
    agent = SkillAgent(backend, game, bank=bank, seed=0, top_k=2, max_tokens=16, max_view_chars=800)
    env = gym.make(env_id, max_episode_steps=2)
    try:
        result = asyncio.run(play_gym(env, agent, seed=0))
    finally:
        env.close()
    assert result.decisions["player"] == 2
    assert result.illegal["player"] == 0  # every action was legal, fallback or not
    for step in result.steps:
        extras = step.extras
        assert extras["prompt"] and isinstance(extras["completion"], str)
        assert extras["intention"].startswith("[")
        assert extras["parse"] in ("label", "exact", "words", "number", "fuzzy", "fallback")
        assert extras["calls"][-1]["prompt_tokens"] > 0
    if bank is not None:
        assert result.steps[0].extras["skill"] in bank.skills
    usage = agent.drain_usage()
    assert usage["counts"]["decisions"] == 2
    assert usage["calls"] == sum(len(s.extras["calls"]) for s in result.steps)
    assert usage["prompt_tokens"] > 100
