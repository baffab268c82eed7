"""How the decision agent asks for an action and reads the reply, per action shape.

Kept apart from :mod:`cosplay_agents.decision.agent` (which owns the episode state) because
this is the part that differs per game: Discrete ids, Avalon / Diplomacy text actions and
free-form messages, and Diplomacy's one-order-per-unit turns.
"""

from __future__ import annotations

from collections.abc import Generator, Mapping
from dataclasses import dataclass, field
from typing import Any

from cosplay_agents.core.chat import ChatResult
from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.core.records import CallRecord, SampledTokens
from cosplay_agents.decision.parsing import (
    Parsed,
    parse_choice,
    parse_diplomacy_orders,
    parse_message_action,
)
from cosplay_agents.decision.prompts import action_messages, orders_messages

__all__ = ["ChatRequest", "call_record", "choose_action", "served_adapters"]


@dataclass(frozen=True)
class ChatRequest:
    """One chat call the decision generator needs answered."""

    purpose: str
    messages: list[dict[str, str]]
    adapter: str | None
    choices: list[str] | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)


def choose_action(
    game: str,
    observation: Any,
    info: Mapping[str, Any],
    context: dict[str, Any],
    calls: list[CallRecord],
    *,
    adapter: str | None,
    constrained: bool,
    counts: dict[str, int],
) -> Generator[ChatRequest, ChatResult, tuple[Any, str, str, int, ChatResult | None]]:
    """Ask for and parse the action; return (action, name, parse rule, fallback?, result).

    Three shapes: Diplomacy orders (``info["legal_orders"]``: one order per unit, units the
    reply left out hold), Discrete games (``action_mask``: an id among the legal ids, named by
    ``valid_actions``), and text actions (Avalon, Diplomacy press: an option or a free form).
    """
    legal_orders = info.get("legal_orders")
    if isinstance(legal_orders, Mapping) and legal_orders:
        messages, flat = orders_messages(game, legal_orders=legal_orders, **context)
        request = ChatRequest("action", messages, adapter)
        result = yield request
        calls.append(call_record(request, result))
        chosen, method = parse_diplomacy_orders(result.text, legal_orders, flat)
        orders = []
        for unit in sorted(legal_orders):
            legal = sorted(legal_orders[unit])
            if unit in chosen:
                orders.append(chosen[unit])
            elif legal:
                hold = f"{unit} H"
                orders.append(hold if hold in legal else legal[0])
                counts["units_defaulted"] += 1
        text = "\n".join(orders)
        return text, text, method, int(not chosen), result
    if isinstance(observation, Mapping) and "action_mask" in observation:
        ids = [int(i) for i in legal_action_ids(observation)]
        valid = [str(v) for v in info.get("valid_actions") or []]
        names = valid if len(valid) == len(ids) else [str(i) for i in ids]
        choices = names if constrained else None
        messages = action_messages(game, options=names, **context)
        request = ChatRequest("action", messages, adapter, choices)
        result = yield request
        calls.append(call_record(request, result))
        parsed = _parse_constrained(result, names) if choices else None
        if parsed is None:
            parsed = parse_choice(result.text, names)
        if parsed.ok:
            k = int(parsed.index)  # type: ignore[arg-type]
            return ids[k], names[k], parsed.method, 0, result
        return ids[0], names[0], "fallback", 1, result
    valid = [str(v) for v in info.get("valid_actions") or []]
    templates = [str(t) for t in info.get("action_templates") or []]
    templates += [v for v in valid if "<" in v and v not in templates]
    concrete = [v for v in valid if "<" not in v]
    if not concrete and not templates:
        return "", "", "no_options", 1, None
    use_choices = constrained and concrete and not templates
    messages = action_messages(game, options=concrete, templates=templates, **context)
    request = ChatRequest("action", messages, adapter, concrete if use_choices else None)
    result = yield request
    calls.append(call_record(request, result))
    parsed = _parse_constrained(result, concrete) if use_choices else None
    if parsed is not None and parsed.ok:
        pick = concrete[int(parsed.index)]  # type: ignore[arg-type]
        return pick, pick, parsed.method, 0, result
    action, method = parse_message_action(result.text, concrete, templates)
    if action is not None:
        return action, action, method, 0, result
    default = concrete[0] if concrete else ""
    return default, default, "fallback", 1, result


def served_adapters(backend: Any) -> set[str]:
    """Adapter (or model) names the backend can serve.

    A local model's loaded adapters, or an OpenAI-compatible server's model list (vLLM lists
    LoRA adapters beside the base model).
    """
    adapters = getattr(backend, "adapters", None)
    if isinstance(adapters, list | tuple | set | frozenset):
        return {str(a) for a in adapters}
    list_models = getattr(backend, "list_models", None)
    if callable(list_models):
        return {str(m) for m in list_models()}
    return set()


def _parse_constrained(result: ChatResult, names: list[str]) -> Parsed | None:
    """The backend's matched choice, as a parse result (None when it matched nothing)."""
    if result.choice is not None and result.choice in names:
        return Parsed(names.index(result.choice), f"constrained:{result.constraint}")
    return None


def call_record(request: ChatRequest, result: ChatResult) -> CallRecord:
    """One call as the decision record keeps it (tokens, not latency: records stay clock-free).

    A result that carries ``training`` (the training backend's sampled token ids, their
    sampling log-probabilities, adapter and adapter version) keeps it, so GRPO trains on
    exactly the completion the agent acted on.
    """
    training = getattr(result, "training", None)
    return CallRecord(
        purpose=request.purpose,
        messages=request.messages,
        completion=result.text,
        adapter=request.adapter,
        model=result.model,
        constraint=result.constraint,
        prompt_tokens=result.usage.prompt_tokens,
        completion_tokens=result.usage.completion_tokens,
        training=training if isinstance(training, SampledTokens) else None,
    )
