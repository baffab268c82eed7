"""Defaults derived from the task: a reply budget that holds the teacher's replies, the horizon."""

from __future__ import annotations

import pytest

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS
from cosplay_agents.training.defaults import horizon, reply_budget


def test_the_horizon_is_the_env_cap_unless_a_shorter_one_is_named() -> None:
    assert horizon("2048", None).as_dict() == {"steps": 200, "env_cap": 200, "reduced": False}
    assert horizon("Candy", None).as_dict() == {"steps": 50, "env_cap": 50, "reduced": False}
    assert horizon("tetris", 20).as_dict() == {"steps": 20, "env_cap": 200, "reduced": True}
    assert not horizon("tetris", 500).reduced
    with pytest.raises(ValueError, match="at least 1 step"):
        horizon("2048", 0)


@pytest.mark.local
def test_the_reply_budget_holds_every_teacher_reply_with_a_margin() -> None:
    pytest.importorskip("transformers")
    from cosplay_agents.training.optim.models import tiny_tokenizer

    tok = tiny_tokenizer()
    budget = reply_budget("2048", tok, DEFAULT_ADAPTERS)
    assert budget.longest_reply.startswith("INTENTION: [") and "\nACTION: " in budget.longest_reply
    needed = len(tok(budget.longest_reply, add_special_tokens=False).input_ids) + 1
    assert budget.needed == needed
    assert budget.tokens >= needed + 8  # the old default of 8 could never hold one
    with pytest.raises(ValueError, match=f"need up to {needed} .*use at least {needed}"):
        reply_budget("2048", tok, DEFAULT_ADAPTERS, requested=8)
    assert reply_budget("2048", tok, DEFAULT_ADAPTERS, requested=needed).tokens == needed
