"""How the decision agent asks for an action and reads the reply, per action shape.

Kept apart from :mod:`cosplay_agents.decision.agent` (which owns the episode state) because
this is the part that differs per game: Discrete ids, Avalon / Diplomacy text actions and
free-form messages, and Diplomacy's one-order-per-unit turns.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cosplay_agents.core.chat import ChatResult
from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.core.records import CallRecord, SampledTokens
from cosplay_agents.decision.budget import PromptBudget, Truncation
from cosplay_agents.decision.parsing import (
    Parsed,
    parse_choice,
    parse_diplomacy_orders,
    parse_message_action,
)
from cosplay_agents.decision.prompts import action_messages, orders_messages

__all__ = [
    "ActionChoice",
    "ChatRequest",
    "call_record",
    "choose_action",
    "complete_orders",
    "reply_action",
    "served_adapters",
]


@dataclass(frozen=True)
class ChatRequest:
    """One chat call the decision generator needs answered."""

    purpose: str
    messages: list[dict[str, str]]
    adapter: str | None
    choices: list[str] | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    #: With options > 0 the request is a choice among that many lettered options, answered by
    #: the backend's ``choose_option`` (one forward pass), not by a generated reply.
    options: int = 0
    #: Where ``choose_option`` reads the options' scores (``cosplay_agents.llm.READOUTS``).
    readout: str = "letter"


@dataclass(frozen=True)
class ActionChoice:
    """What one action request decided.

    Attributes:
        action: the env action to play.
        name: its name (for history and records).
        parse: how the reply was read (a parse rule, ``constrained:...``, ``fallback``).
        fallback: 1 when a rule replaced the model's reply, else 0.
        result: the model's reply (None when there was nothing to ask).
        options: the option names the prompt numbered 1..K (what a reply is parsed against).
        option_actions: the env action of each option, in the same order.
        truncation: how the prompt was shrunk to fit its budget.
    """

    action: Any
    name: str
    parse: str
    fallback: int
    result: ChatResult | None
    options: list[str] = field(default_factory=list)
    option_actions: list[Any] = field(default_factory=list)
    truncation: Truncation = field(default_factory=Truncation)


def _build(
    budget: PromptBudget | None, build: Callable[[dict[str, Any]], Any], context: dict[str, Any]
) -> tuple[Any, Truncation]:
    """Messages from ``build(context)``, fitted to ``budget`` when there is one."""
    if budget is None:
        return build(context), Truncation()
    return budget.fit(build, context)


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
    budget: PromptBudget | None = None,
) -> Generator[ChatRequest, ChatResult, ActionChoice]:
    """Ask for and parse the action.

    Three shapes: Diplomacy orders (``info["legal_orders"]``: one order per unit, units the
    reply left out hold), Discrete games (``action_mask``: an id among the legal ids, named by
    ``valid_actions``), and text actions (Avalon, Diplomacy press: an option or a free form).
    With a ``budget``, the prompt is fitted to it (see :mod:`cosplay_agents.decision.budget`).
    """
    legal_orders = info.get("legal_orders")
    if isinstance(legal_orders, Mapping) and legal_orders:
        flat: list[str] = []

        def build_orders(ctx: dict[str, Any]) -> list[dict[str, str]]:
            messages, numbered = orders_messages(game, legal_orders=legal_orders, **ctx)
            flat[:] = numbered
            return messages

        messages, cut = _build(budget, build_orders, context)
        request = ChatRequest("action", messages, adapter)
        result = yield request
        calls.append(call_record(request, result))
        chosen, method = parse_diplomacy_orders(result.text, legal_orders, flat, prompt=messages)
        text, defaulted = complete_orders(chosen, legal_orders)
        counts["units_defaulted"] += defaulted
        return ActionChoice(text, text, method, int(not chosen), result, flat, flat, cut)
    if isinstance(observation, Mapping) and "action_mask" in observation:
        ids = [int(i) for i in legal_action_ids(observation)]
        valid = [str(v) for v in info.get("valid_actions") or []]
        names = valid if len(valid) == len(ids) else [str(i) for i in ids]
        choices = names if constrained else None
        messages, cut = _build(
            budget, lambda ctx: action_messages(game, options=names, **ctx), context
        )
        request = ChatRequest("action", messages, adapter, choices)
        result = yield request
        calls.append(call_record(request, result))
        parsed = _parse_constrained(result, names) if choices else None
        if parsed is None:
            parsed = parse_choice(result.text, names, prompt=messages)
        if parsed.ok:
            k = int(parsed.index)  # type: ignore[arg-type]
            return ActionChoice(ids[k], names[k], parsed.method, 0, result, names, ids, cut)
        return ActionChoice(ids[0], names[0], "fallback", 1, result, names, ids, cut)
    valid = [str(v) for v in info.get("valid_actions") or []]
    templates = [str(t) for t in info.get("action_templates") or []]
    templates += [v for v in valid if "<" in v and v not in templates]
    concrete = [v for v in valid if "<" not in v]
    if not concrete and not templates:
        return ActionChoice("", "", "no_options", 1, None)
    use_choices = constrained and concrete and not templates
    messages, cut = _build(
        budget,
        lambda ctx: action_messages(game, options=concrete, templates=templates, **ctx),
        context,
    )
    request = ChatRequest("action", messages, adapter, concrete if use_choices else None)
    result = yield request
    calls.append(call_record(request, result))
    parsed = _parse_constrained(result, concrete) if use_choices else None
    if parsed is not None and parsed.ok:
        pick = concrete[int(parsed.index)]  # type: ignore[arg-type]
        return ActionChoice(pick, pick, parsed.method, 0, result, concrete, concrete, cut)
    action, method = parse_message_action(result.text, concrete, templates, prompt=messages)
    if action is not None:
        return ActionChoice(action, action, method, 0, result, concrete, concrete, cut)
    default = concrete[0] if concrete else ""
    return ActionChoice(default, default, "fallback", 1, result, concrete, concrete, cut)


def complete_orders(chosen: Mapping[str, str], legal_orders: Mapping[str, Any]) -> tuple[str, int]:
    """One order per unit (the reply's, else hold), as the env's text; and how many defaulted."""
    orders, defaulted = [], 0
    for unit in sorted(legal_orders):
        legal = sorted(legal_orders[unit])
        if unit in chosen:
            orders.append(chosen[unit])
        elif legal:
            hold = f"{unit} H"
            orders.append(hold if hold in legal else legal[0])
            defaulted += 1
    return "\n".join(orders), defaulted


def reply_action(
    text: str,
    observation: Any,
    info: Mapping[str, Any],
    options: list[str],
    prompt: Sequence[Mapping[str, str]] | None = None,
) -> Any | None:
    """The env action a reply asks for, read as :func:`choose_action` reads it.

    ``None`` when the agent would have fallen back. ``options`` are the decision record's
    (what the prompt numbered), ``prompt`` the messages the reply answered (what it echoes
    of them is ignored, as the agent ignores it). Training uses this to play a sampled
    completion of a recorded prompt from the restored state, so a completion is credited
    with exactly the action the agent would have taken.
    """
    legal_orders = info.get("legal_orders")
    if isinstance(legal_orders, Mapping) and legal_orders:
        chosen, _ = parse_diplomacy_orders(text, legal_orders, options, prompt=prompt)
        return complete_orders(chosen, legal_orders)[0] if chosen else None
    if isinstance(observation, Mapping) and "action_mask" in observation:
        ids = [int(i) for i in legal_action_ids(observation)]
        parsed = parse_choice(text, options, prompt=prompt)
        return ids[int(parsed.index)] if parsed.ok else None  # type: ignore[arg-type]
    valid = [str(v) for v in info.get("valid_actions") or []]
    templates = [str(t) for t in info.get("action_templates") or []]
    templates += [v for v in valid if "<" in v and v not in templates]
    return parse_message_action(text, options, templates, prompt=prompt)[0]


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
    """The backend's enforced choice, as a parse result (None: the reply is read as free text).

    A ``"parsed"`` reply (the server did not enforce the constraint) goes through the agent's
    own reader instead, which knows the prompt and so ignores what the reply echoes of it.
    """
    if result.constraint == "parsed":
        return None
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
