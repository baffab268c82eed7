"""Same-prompt GRPO groups for the skill-retrieval adapter.

The action adapter's groups (:mod:`cosplay_agents.training.credit.groups`) replay a decision's state
and score every sampled move by what it earns. A skill choice cannot be scored that cheaply: a
skill plays out over several decisions of the action adapter, so scoring each alternative by
playing it would cost ``G x duration`` extra decisions per group. Instead each group is one
recorded skill-selection prompt (the exact messages the agent sent, with its ranked
candidates), sampled ``G`` times with the retrieval adapter, and each completion is rewarded
by :func:`~cosplay_agents.training.credit.rewards.skill_retrieval_reward` of the skill it names:

* the skill the agent actually followed from that state gets its *measured* reward (its
  return while active, contract completion, abort), as the episode-grouped version did;
* any other candidate gets the same reward *estimated from the bank*: its instances' mean
  return per step over its expected duration, contract completion taken as how well the skill
  fits the state now (:func:`~cosplay_agents.decision.retrieval.applicability`, clipped to
  ``[0, 1]``), an abort when the state contradicts it, and its retrieval confidence.

So members of a group differ only by their choice, as GRPO assumes, and the comparison is
what happened against what the bank's evidence predicts. A reply that names no candidate gets
the format penalty (:func:`~cosplay_agents.training.credit.groups.format_penalised`); one that names
a skill the bank has since removed earns 0 (no evidence either way).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosplay_agents.core.records import CallRecord, DecisionRecord
from cosplay_agents.decision.parsing import parse_choice
from cosplay_agents.decision.retrieval import applicability
from cosplay_agents.training.credit.groups import GroupReport, RecordedEpisode
from cosplay_agents.training.credit.rewards import skill_retrieval_reward
from cosplay_agents.training.optim.grpo import GRPOTrainer, Sample
from cosplay_agents.training.rollout.chat import prompt_ids
from cosplay_agents.training.rollout.episodes import retrieval_reward_at

__all__ = ["estimated_retrieval_reward", "selection_groups"]


def estimated_retrieval_reward(
    skill: Any, predicates: Mapping[str, Any], confidence: float
) -> float:
    """The bank's estimate of choosing ``skill`` in a state with ``predicates``."""
    duration = max(1, int(skill.protocol.expected_duration))
    per_step = [i.ret / max(1, i.end - i.start) for i in skill.instances]
    fit = applicability(skill, predicates)
    return skill_retrieval_reward(
        float(np.mean(per_step)) * duration if per_step else 0.0,
        duration,
        duration,
        min(1.0, max(0.0, fit)),
        aborted_precondition=fit < 0,
        confidence=min(1.0, max(0.0, confidence)),
    ).total


def _selection_call(record: DecisionRecord) -> CallRecord | None:
    return next((c for c in record.calls if c.purpose == "skill_selection"), None)


def selection_groups(
    trainer: GRPOTrainer,
    adapter: str,
    episodes: Sequence[RecordedEpisode],
    bank: Any,
    states: int,
    *,
    seed: int,
    final: Sequence[Mapping[str, Any]] | None = None,
) -> tuple[list[Sample], GroupReport]:
    """GRPO samples of ``adapter``: ``G`` completions at each of ``states`` skill selections.

    Selections are drawn (seeded by ``seed``) from the steps whose record holds a
    skill-selection call over two or more candidates of ``bank``. ``final[e]`` is episode
    ``e``'s final predicates (what the last skill's effects are checked against).
    """
    candidates = [
        (e, t)
        for e, ep in enumerate(episodes)
        for t, step in enumerate(ep.steps)
        if (record := DecisionRecord.from_extras(step.extras)) is not None
        and len(record.candidates) >= 2
        and _selection_call(record) is not None
    ]
    picks = np.random.default_rng(seed).permutation(len(candidates))[:states]
    tokenizer = trainer.model.tokenizer
    samples: list[Sample] = []
    report = GroupReport()
    for i in sorted(int(p) for p in picks):
        e, t = candidates[i]
        episode = episodes[e]
        step = episode.steps[t]
        record = DecisionRecord.from_extras(step.extras)
        call = _selection_call(record) if record is not None else None
        assert record is not None and call is not None  # filtered above
        names = [str(c["name"]) for c in record.candidates]
        ids = prompt_ids(tokenizer, call.messages, 0)
        group = trainer.sample(adapter, ids, group=f"select-{episode.seed}-{t}")
        ends = final[e] if final is not None else {}
        rewards: list[float | None] = []
        for sample in group:
            text = tokenizer.decode(sample.completion_ids, skip_special_tokens=True)
            parsed = parse_choice(text, names, label="SKILL", prompt=call.messages)
            if not parsed.ok:
                rewards.append(None)
                report.unusable += 1
                continue
            chosen = record.candidates[int(parsed.index)]  # type: ignore[arg-type]
            skill = bank.skills.get(str(chosen["skill"])) if bank is not None else None
            if str(chosen["skill"]) == record.skill:
                rewards.append(retrieval_reward_at(episode.steps, t, bank, ends))
            elif skill is None:
                rewards.append(0.0)  # no longer in the bank: no evidence either way
            else:
                confidence = float(chosen.get("confidence", 0.0))
                rewards.append(estimated_retrieval_reward(skill, step.predicates, confidence))
        samples += report.credit(group, rewards)
    return samples, report
