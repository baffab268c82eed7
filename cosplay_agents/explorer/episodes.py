"""One episode as the episode view reads it: every step, every seat, every model call.

The payload is built from the MCAP trajectory (what each seat saw and did) and the harness
record (how the episode ended). A decision agent's step carries its typed
:class:`~cosplay_agents.core.records.DecisionRecord`, read with ``from_extras`` so the view
and training agree on its fields; a step of another schema version, or another agent's own
extras, is shown raw rather than dropped, because the explorer is where one looks when
something does not parse.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from cosplay_agents.core.records import CallRecord, DecisionRecord, RecordSchemaError
from cosplay_agents.core.trajectory import Trajectory
from cosplay_agents.harness.games import GAMES

__all__ = ["decision_payload", "episode_payload", "episode_summary", "plan_step"]

#: The action prompt marks the current plan step of the active skill with ``>>``.
_PLAN_STEP = re.compile(r"^>> (\d+)\. (.*)$", re.MULTILINE)

#: Record fields shown in the episode header (the rest is per-step or bulky).
_HEADER_FIELDS = (
    "agent",
    "agent_name",
    "game",
    "seat",
    "seed",
    "status",
    "error",
    "return",
    "score",
    "length",
    "terminated",
    "truncated",
    "illegal_actions",
    "outcome",
    "max_steps",
    "suite",
)


def plan_step(messages: list[dict[str, str]]) -> str:
    """The plan step the prompt marked current (``"2. take the corner"``), else ``""``.

    Read from the prompt the model was shown, so the view says what the agent saw, even
    when the bank has since changed the skill's plan.
    """
    for message in messages:
        match = _PLAN_STEP.search(str(message.get("content", "")))
        if match:
            return f"{match.group(1)}. {match.group(2).strip()}"
    return ""


def _call(call: CallRecord) -> dict[str, Any]:
    return {
        "purpose": call.purpose,
        "adapter": call.adapter,
        "model": call.model,
        "constraint": call.constraint,
        "prompt_tokens": call.prompt_tokens,
        "completion_tokens": call.completion_tokens,
        "messages": call.messages,
        "completion": call.completion,
    }


def decision_payload(record: DecisionRecord) -> dict[str, Any]:
    """The decision fields the step panel shows; ``fallbacks`` lists what a rule stood in for."""
    calls = [_call(c) for c in record.calls]
    if not calls and (record.prompt or record.completion):  # a record without its call list
        calls = [_call(CallRecord("action", record.prompt, record.completion, record.adapter, ""))]
    action_prompt = next(
        (c["messages"] for c in reversed(calls) if c["purpose"] == "action"), record.prompt
    )
    fallbacks = [
        name
        for name, fell in (
            ("action", record.fallback),
            ("intention", record.intention_source == "fallback"),
            ("skill", record.skill_parse == "fallback"),
        )
        if fell
    ]
    return {
        "intention": record.intention,
        "intention_source": record.intention_source,
        "skill": record.skill,
        "skill_name": record.skill_name,
        "skill_step": record.skill_step,
        "plan_step": plan_step(action_prompt) if record.skill else "",
        "contract": list(record.skill_contract),
        "switch_reason": record.switch_reason,
        "switched": record.switched,
        "skill_parse": record.skill_parse,
        "confidence": record.retrieval_confidence,
        "candidates": record.candidates,
        "summary": record.summary,
        "parse": record.parse,
        "fallback": record.fallback,
        "fallbacks": fallbacks,
        "adapter": record.adapter,
        "options": record.options,
        "truncation": record.truncation,
        "calls": calls,
    }


def _score(predicates: Mapping[str, Any]) -> float | None:
    value = predicates.get("score")
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def episode_payload(
    key: str,
    trajectory: Trajectory,
    record: Mapping[str, Any] | None,
    frames: Mapping[int, str] | None = None,
) -> dict[str, Any]:
    """Everything the episode view shows of one episode (JSON-safe).

    ``frames`` maps a step index to the site-relative path of the frame the acting seat saw.
    Each step carries ``ret``, its seat's return so far, and ``i``, the step's index in its
    seat's own sequence (what skill-bank instances count in).
    """
    returns: dict[str, float] = {}
    index: dict[str, int] = {}
    steps = []
    for step in trajectory.steps:
        seat = step.agent
        returns[seat] = returns.get(seat, 0.0) + step.reward
        extras = dict(step.extras)
        decision, raw, problem = None, None, ""
        try:
            parsed = DecisionRecord.from_extras(extras)
        except (RecordSchemaError, KeyError, TypeError, ValueError) as exc:
            parsed, raw, problem = None, extras, str(exc)
        if parsed is not None:
            decision = decision_payload(parsed)
        elif extras:
            raw = extras
        steps.append(
            {
                "t": step.t,
                "seat": seat,
                "i": index.get(seat, 0),
                "text": step.text,
                "action": step.action_name,
                "reward": step.reward,
                "ret": round(returns[seat], 9),
                "score": _score(step.predicates),
                "term": step.terminated,
                "trunc": step.truncated,
                "preds": step.predicates,
                "d": decision,
                "x": raw,
                "x_error": problem,
                "frame": (frames or {}).get(step.t),
            }
        )
        index[seat] = index.get(seat, 0) + 1
    header = {k: record.get(k) for k in _HEADER_FIELDS} if record else {}
    if record:
        header["opponents"] = _opponent_labels(record)
    return {
        "key": key,
        "id": trajectory.episode_id,
        "game": trajectory.game,
        "title": GAMES[trajectory.game].title if trajectory.game in GAMES else trajectory.game,
        "seed": trajectory.seed,
        "agents": trajectory.agents,
        "seats": list(dict.fromkeys([*trajectory.agents, *(s["seat"] for s in steps)])),
        "record": header,
        "returns": {seat: round(value, 9) for seat, value in returns.items()},
        "steps": steps,
    }


def _opponent_labels(record: Mapping[str, Any]) -> dict[str, str]:
    """Seat -> opponent label (old records name the opponent agent only)."""
    described = record.get("opponent_agents")
    if isinstance(described, Mapping) and described:
        return {
            str(seat): str(a.get("label") or a.get("name"))
            for seat, a in described.items()
            if isinstance(a, Mapping)
        }
    return {str(s): str(n) for s, n in (record.get("opponents") or {}).items()}


def episode_summary(payload: Mapping[str, Any]) -> dict[str, int]:
    """Counts for the episode list: decision-record steps, fallbacks, switches, model calls.

    ``fallbacks`` counts action fallbacks, as the agent's own ``usage`` counter does, so the
    list and ``cosplay compare`` give the same rate; ``marked`` counts every step with any
    fallback (action, intention or skill choice), as the timeline marks them.
    """
    decisions = [s["d"] for s in payload["steps"] if s["d"] is not None]
    return {
        "decisions": len(decisions),
        "fallbacks": sum(1 for d in decisions if d["fallback"]),
        "marked": sum(1 for d in decisions if d["fallbacks"]),
        "switches": sum(1 for d in decisions if d["switched"]),
        "calls": sum(len(d["calls"]) for d in decisions),
    }
