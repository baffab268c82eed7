"""Settings derived from the task instead of guessed: the reply budget and the horizon.

Two defaults of the first version made the method fail while every test passed: a reply
budget of 8 tokens, which cuts every reply in the required format (``INTENTION: ...`` then
``ACTION: n``, about 20 tokens) before the model can name its action, and a 20-step horizon,
at which the scripted teacher scores below random, so SFT's target and GRPO's reward
disagree. Here the reply budget is measured on the teacher's own rendered replies (they must
fit with a margin, and an explicit budget that cannot hold them is refused at start-up), and
the horizon is the env's registered step cap (the paper's protocol) unless the user names a
shorter one, which the run then labels as reduced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from cosplay_agents.baselines import make_baseline
from cosplay_agents.core.adapters import AdapterMap
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.harness.games import game_spec
from cosplay_agents.harness.suite.entries import default_cap
from cosplay_agents.training.rollout.agent import training_agent
from cosplay_agents.training.rollout.episodes import TeacherAgent, TeacherBackend, play_episodes

__all__ = ["Horizon", "ReplyBudget", "horizon", "reply_budget"]

#: Decisions per probe episode when measuring the teacher's replies (enough to see every
#: intention the rules give in the opening and middle game; replies do not grow later).
_PROBE_STEPS = 60


@dataclass(frozen=True)
class Horizon:
    """An episode horizon and how it compares with the env's step cap.

    In Avalon and Diplomacy ``steps`` counts decisions of all seats, and ``None`` (with no
    ``env_cap``) means the game's own end: the rules end Avalon, ``max_phases`` Diplomacy.
    """

    steps: int | None
    env_cap: int | None
    reduced: bool

    def as_dict(self) -> dict[str, Any]:
        """JSON form for the run's config and metrics."""
        return {"steps": self.steps, "env_cap": self.env_cap, "reduced": self.reduced}


def horizon(game: str, requested: int | None) -> Horizon:
    """The env's step cap, or ``requested`` (labelled reduced when it is shorter).

    ``game`` is any name the game table accepts.

    Raises:
        ValueError: ``requested`` < 1, or no cap is registered and none was given.
    """
    spec = game_spec(game)
    if spec.kind != "gym":
        if requested is not None and requested < 1:
            raise ValueError(f"the horizon must be at least 1 decision, got {requested}")
        return Horizon(requested, None, requested is not None)
    target = spec.target
    # Candy Crush ends by itself after its move budget (a registration kwarg), not a TimeLimit.
    cap = default_cap(target) or gym.spec(target).kwargs.get("moves")
    if requested is not None:
        if requested < 1:
            raise ValueError(f"the horizon must be at least 1 step, got {requested}")
        return Horizon(requested, cap, cap is not None and requested < cap)
    if cap is None:
        raise ValueError(f"{game} registers no step cap; give the horizon (max_steps)")
    return Horizon(cap, cap, False)


@dataclass(frozen=True)
class ReplyBudget:
    """The completion budget and the teacher reply it was measured on."""

    tokens: int
    needed: int
    longest_reply: str

    def as_dict(self) -> dict[str, Any]:
        """JSON form for the run's config."""
        return {"tokens": self.tokens, "needed": self.needed, "longest_reply": self.longest_reply}


def reply_budget(
    game: str,
    tokenizer: Any,
    adapters: AdapterMap,
    *,
    requested: int | None = None,
    seeds: tuple[int, ...] = (2**31 - 11, 2**31 - 12),
) -> ReplyBudget:
    """The reply budget: the teacher's longest rendered reply plus a margin.

    The scripted teacher plays a few short episodes through the real agent (no model is called;
    :class:`~cosplay_agents.training.rollout.episodes.TeacherAgent` renders the reply the agent
    should have given), and each reply's tokens (end-of-turn included) are counted. The budget is
    that maximum plus a quarter (at least 8 tokens), since a sampled reply phrases its intention in
    its own words. ``game`` is any name the game table accepts.

    Raises:
        ValueError: ``requested`` is set but cannot hold the longest teacher reply; the
            message names the number needed.
    """
    key = game_spec(game).key  # resolved here, the public entry; the probe takes the key
    replies = _teacher_replies(key, adapters, seeds)
    if not replies:
        raise ValueError(f"the {game} teacher gave no reply to measure the reply budget on")
    counted = [(len(tokenizer(r, add_special_tokens=False).input_ids) + 1, r) for r in replies]
    needed, longest = max(counted)
    budget = needed + max(8, math.ceil(needed / 4))
    if requested is not None:
        if requested < needed:
            raise ValueError(
                f"a reply budget of {requested} tokens cannot hold a reply in the required "
                f"format: the teacher's replies need up to {needed} ({longest!r}); use at "
                f"least {needed}, or leave it unset to use {budget}"
            )
        budget = requested
    return ReplyBudget(budget, needed, longest)


def _teacher_replies(game: str, adapters: AdapterMap, seeds: tuple[int, ...]) -> set[str]:
    """Every distinct reply the scripted teacher renders in a few probe episodes of ``game``."""

    def teacher(seed: int, k: int) -> TeacherAgent:
        # Only replies are measured, so the prompts carry no history and default sizes.
        agent = training_agent(TeacherBackend(adapters), game, adapters, name="teacher", history=0)
        return TeacherAgent(make_baseline("scripted", game, seed), agent)

    episodes = play_episodes(game, teacher, seeds, _PROBE_STEPS)
    return {
        call.completion
        for ep in episodes
        for step in ep.result.steps
        if (record := DecisionRecord.from_extras(step.extras)) is not None
        for call in record.calls
        if call.completion
    }
