"""The action prompt is fitted to its token budget without losing a protected section."""

from __future__ import annotations

import gymnasium as gym
import pytest

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.decision.budget import PromptBudget, PromptBudgetError, approx_tokens
from cosplay_agents.decision.prompts import action_messages
from cosplay_agents.llm.factory import make_backend

OPTIONS = [f"rot{r}_col{c}" for r in range(4) for c in range(10)]


def _context(view: str, history: int) -> dict:
    return {
        "summary": "stack_height=3 | holes=0",
        "intention": "[BUILD] stack flat",
        "skill_text": "Active skill: Flat stack (S1)\nStrategy: keep it flat",
        "history": [(f"rot0_col{i}", 0.0) for i in range(history)],
        "view": view,
        "max_view_chars": 4000,
    }


def _build(ctx: dict) -> list[dict[str, str]]:
    return action_messages("tetris", options=OPTIONS, **ctx)


def test_a_prompt_that_fits_is_left_alone() -> None:
    ctx = _context("board\n" * 10, 3)
    messages, cut = PromptBudget(100_000).fit(_build, ctx)
    assert messages == _build({**ctx, "max_view_chars": len(ctx["view"])})
    assert not cut.truncated and cut.view_chars == (60, 60) and cut.history == (3, 3)


def test_the_view_then_the_history_shrink_and_the_protected_parts_stay() -> None:
    ctx = _context("row of the board ........\n" * 200, 5)
    bare = approx_tokens(_build({**ctx, "view": "", "max_view_chars": 0, "history": []}))
    messages, cut = PromptBudget(bare + 2).fit(_build, ctx)
    text = messages[0]["content"] + messages[1]["content"]
    for protected in ("Answer with exactly two lines", "State: stack_height=3",
                      "Current intention: [BUILD]", "Active skill: Flat stack",
                      "Legal actions:\n1. rot0_col0", "40. rot3_col9"):  # fmt: skip
        assert protected in text
    assert cut.truncated and cut.view_chars == (4000, 0) and cut.history == (5, 0)
    assert cut.prompt_tokens <= bare + 2 and cut.limit == bare + 2
    # with a little more room some view comes back before any history does
    _, roomier = PromptBudget(bare + 400).fit(_build, ctx)
    assert 0 < roomier.view_chars[1] < 4000 and roomier.history == (5, 5)


def test_protected_parts_over_the_budget_are_an_error_not_a_cut() -> None:
    with pytest.raises(PromptBudgetError, match="without any game view or history, over the"):
        PromptBudget(50).fit(_build, _context("view", 2))
    with pytest.raises(ValueError, match="positive token count"):
        PromptBudget(0)


def test_the_agent_records_and_counts_every_truncation() -> None:
    backend = make_backend("fake", script="INTENTION: [BUILD] flat\nACTION: 1")
    try:
        agent = SkillAgent(backend, "tetris", max_prompt_tokens=820, seed=0)
        env = gym.make("cosplay/Tetris-v0")
        obs, info = env.reset(seed=0)
        for _ in range(3):
            obs, *_, info = env.step(agent.act(obs, info))
    finally:
        backend.close()
    records = agent.records
    truncated = [r.truncation["truncated"] for r in records]
    assert any(truncated) and agent.counts["truncations"] == sum(truncated)
    assert all(r.truncation["prompt_tokens"] <= 820 for r in records)
    assert all("Legal actions:" in r.prompt[1]["content"] for r in records)
    assert records[0].options[:2] == ["rot0_col0", "rot0_col1"]
    assert len(records[0].option_actions) == len(records[0].options)
