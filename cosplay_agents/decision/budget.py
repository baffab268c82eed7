"""Fitting the action prompt into a token budget without ever dropping what the model needs.

A prompt longer than the model's budget used to be cut from the left, which removed the
system rules, the ``State:`` line and the skill block first and left the model guessing. Here
the prompt is rebuilt smaller instead, shrinking only what can shrink: the env's text view
(halved until it is gone), then the recent-action history (oldest first). The instructions,
the state summary, the intention, the skill block and the legal actions are protected: if they
alone exceed the budget, :class:`PromptBudgetError` says so, naming the sizes, rather than the
run quietly playing on prompts the model cannot read. Every shrink is reported (the decision
record keeps it), so a result played on cut prompts says so.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["PromptBudget", "PromptBudgetError", "Truncation", "approx_tokens"]

#: Chat messages, as the prompt builders return them.
Messages = list[dict[str, str]]


class PromptBudgetError(ValueError):
    """The protected part of a prompt alone is longer than the budget."""


def approx_tokens(messages: Sequence[dict[str, str]]) -> int:
    """A tokenizer-free estimate (a token per 3 characters, plus 4 per message).

    Used where the backend has no tokenizer to ask (a remote server): it errs on the long
    side for English and game text, so a prompt it passes rarely overflows a real one.
    """
    return sum(len(m.get("content", "")) // 3 + 4 for m in messages)


@dataclass(frozen=True)
class Truncation:
    """How a prompt was shrunk to fit (all zeros / equal pairs: it was not).

    Attributes:
        view_chars: (requested, kept) characters of the env's text view.
        history: (requested, kept) recent actions shown.
        prompt_tokens: the prompt's size as finally sent, by the budget's counter.
        limit: the budget (0: none).
    """

    view_chars: tuple[int, int] = (0, 0)
    history: tuple[int, int] = (0, 0)
    prompt_tokens: int = 0
    limit: int = 0

    @property
    def truncated(self) -> bool:
        """Whether anything was cut."""
        return self.view_chars[1] < self.view_chars[0] or self.history[1] < self.history[0]

    def as_dict(self) -> dict[str, Any]:
        """JSON form for the decision record."""
        return {
            "truncated": self.truncated,
            "view_chars": list(self.view_chars),
            "history": list(self.history),
            "prompt_tokens": self.prompt_tokens,
            "limit": self.limit,
        }


@dataclass
class PromptBudget:
    """A token limit and the counter that measures prompts against it.

    Attributes:
        limit: the most prompt tokens (chat template included) a call may send.
        count: messages -> tokens; the backend's tokenizer where it has one.
    """

    limit: int
    count: Callable[[Sequence[dict[str, str]]], int] = field(default=approx_tokens)

    def __post_init__(self) -> None:
        if not isinstance(self.limit, int) or self.limit < 1:
            raise ValueError(f"a prompt budget must be a positive token count, got {self.limit!r}")

    @classmethod
    def for_backend(cls, backend: Any, max_prompt_tokens: int | None) -> PromptBudget | None:
        """The given limit, else the backend's own ``max_prompt_tokens``, else no budget.

        A backend with a tokenizer (``count_tokens``) measures prompts exactly; otherwise the
        tokenizer-free estimate is used.
        """
        limit = max_prompt_tokens or getattr(backend, "max_prompt_tokens", None)
        if not limit:
            return None
        count = getattr(backend, "count_tokens", None)
        return cls(int(limit), count) if callable(count) else cls(int(limit))

    def fit(
        self, build: Callable[[dict[str, Any]], Messages], context: dict[str, Any]
    ) -> tuple[Messages, Truncation]:
        """``build(context)``, with the view and then the history shrunk until it fits.

        ``context`` holds ``view``, ``max_view_chars`` and ``history`` (a list of recent
        actions) among the other prompt parts; only those three change.

        Raises:
            PromptBudgetError: even with no view and no history the prompt is too long.
        """
        view_limit = min(int(context.get("max_view_chars", 0)), len(str(context.get("view", ""))))
        history = list(context.get("history") or [])
        requested = (view_limit, len(history))
        ctx = {**context, "max_view_chars": view_limit}
        messages = build(ctx)
        tokens = self.count(messages)
        while tokens > self.limit and ctx["max_view_chars"] > 0:
            ctx["max_view_chars"] = ctx["max_view_chars"] // 2 if ctx["max_view_chars"] > 64 else 0
            messages = build(ctx)
            tokens = self.count(messages)
        while tokens > self.limit and ctx["history"]:
            ctx["history"] = ctx["history"][1:]
            messages = build(ctx)
            tokens = self.count(messages)
        if tokens > self.limit:
            raise PromptBudgetError(
                f"the action prompt needs {tokens} tokens without any game view or history, "
                f"over the budget of {self.limit}: its instructions, state summary, skill "
                "block and legal actions are never cut, so raise the budget "
                "(max_prompt_tokens) or use a model with a longer context"
            )
        kept = (ctx["max_view_chars"], len(ctx["history"]))
        return messages, Truncation(
            (requested[0], kept[0]), (requested[1], kept[1]), tokens, self.limit
        )
