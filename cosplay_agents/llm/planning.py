"""One chat call as a plan of requests: constraint mode, ``n``, verification, what was learned.

Both drivers of :class:`~cosplay_agents.llm.openai_backend.OpenAIBackend` (``chat`` and
``achat``) follow the same :meth:`CallPlanner.plan`: a generator that yields each request's
parameters, receives its completion and returns the :class:`ChatResult`, so the logic that
decides what to send, what a reply means and what the server was seen to honour exists once,
with no I/O in it.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Generator, Mapping, Sequence
from typing import Any

from cosplay_agents.core.chat import (
    BackendError,
    ChatResult,
    Message,
    Usage,
    UsageMeter,
    check_options,
    resolve_options,
)
from cosplay_agents.core.replies import match_choice
from cosplay_agents.llm.stats import CallTally
from cosplay_agents.llm.transport import Rejected, Request
from cosplay_agents.llm.wire import conformity, model_matches, request_params

__all__ = ["CallPlanner", "ModelMismatchWarning", "Step"]

#: One request: the SDK's ``create`` keywords, and what the retry loop needs to know.
Step = tuple[dict[str, Any], Request]
_CONSTRAINED = ("json_schema", "guided_choice")


class ModelMismatchWarning(UserWarning):
    """A server answered as another model than the one requested."""


class CallPlanner:
    """What one backend knows and decides about its calls (shared by its sync and async paths).

    Attributes:
        capabilities: per request kind (``json_schema``, ``guided_choice``, ``n``), whether the
            server was seen to honour it; absent until known.
    """

    def __init__(
        self,
        model: str,
        where: str,
        structured: str,
        extra_body: Mapping[str, Any],
        meter: UsageMeter,
    ) -> None:
        self.model, self.where, self.structured = model, where, structured
        self.extra_body = dict(extra_body)
        self.meter = meter
        self.capabilities: dict[str, bool] = {}
        self._warned: set[tuple[str, str]] = set()

    def plan(
        self, messages: Sequence[Message], options: Mapping[str, Any], tally: CallTally
    ) -> Generator[Step, Any, ChatResult]:
        """Yield each request of one call, receive its completion; return the result.

        A :class:`Rejected` thrown in (the server refused structured output or ``n``) is
        learned, and the next request goes without that field.
        """
        opts = resolve_options(options)
        check_options(
            messages, opts["n"], opts["temperature"], opts["top_p"], opts["max_tokens"],
            opts["choices"],
        )  # fmt: skip
        start = time.perf_counter()
        model = opts["adapter"] or self.model
        choices = list(opts["choices"]) if opts["choices"] is not None else None
        n, texts, reasons, chosen = opts["n"], [], [], []
        tokens, served, labels, emulated, plain = [0, 0], "", set(), False, False
        while len(texts) < n:
            mode = self.mode() if choices is not None else None
            want = 1 if emulated or self.capabilities.get("n") is False else n - len(texts)
            seed = opts["seed"] if opts["seed"] is None else opts["seed"] + len(texts)
            params = request_params(model, [dict(m) for m in messages], opts, mode, want,
                                    seed, self.extra_body)  # fmt: skip
            try:
                reply = yield params, Request(model, mode in _CONSTRAINED, want)
            except Rejected as exc:
                kind = "n" if exc.fault.kind == "n_rejected" else str(mode)
                self.capabilities[kind] = False
                emulated = emulated or kind == "n"
                continue
            items = _choices(reply, self.where)[: n - len(texts)]
            if want > 1:
                self.capabilities["n"] = len(items) >= want
                emulated = emulated or len(items) < want
            served = str(getattr(reply, "model", "") or "") or served
            usage = getattr(reply, "usage", None)
            tokens[0] += int(getattr(usage, "prompt_tokens", 0) or 0)
            tokens[1] += int(getattr(usage, "completion_tokens", 0) or 0)
            plain = plain or mode == "parsed"
            for text, reason in items:
                texts.append(text)
                reasons.append(reason)
                if choices is None:
                    continue
                label, pick = self.judge(text, reason, mode, choices, tally)
                labels.add(label)
                chosen.append(pick)
        if n > 1:
            tally.n["emulated" if emulated else "native"] = 1
        tally.parsed += int(plain)
        self.check_model(served, model, tally)
        usage = Usage(tokens[0], tokens[1], time.perf_counter() - start)
        self.meter.record(usage, opts["adapter"])
        tally.calls = 1
        constraint = (labels.pop() if len(labels) == 1 else "parsed") if labels else None
        return ChatResult(texts, usage, served or model, opts["adapter"], chosen, reasons,
                          constraint)  # fmt: skip

    def judge(
        self, text: str, reason: str, mode: str | None, choices: list[str], tally: CallTally
    ) -> tuple[str, str | None]:
        """The label and the choice of one reply; a constrained reply is verified first."""
        if mode in _CONSTRAINED:
            verdict = conformity(text, mode, choices, reason)
            if verdict:
                tally.verdict(mode, True)
                self.capabilities[mode] = True
                return mode, verdict
            tally.verdict(mode, False)
            if verdict is None and self.capabilities.get(mode) is not True:
                self.capabilities[mode] = False  # it answered, but ignored the constraint
        return "parsed", match_choice(text, choices)

    def mode(self) -> str:
        """The constraint mode to send now: the configured one unless known not to work."""
        if self.structured == "none" or self.capabilities.get(self.structured) is False:
            return "parsed"
        return self.structured

    def check_model(self, served: str, model: str, tally: CallTally) -> None:
        """Count (and warn once about) a reply from another model than the one asked for."""
        if model_matches(served, model):
            return
        tally.model_mismatches += 1
        if (model, served) not in self._warned:
            self._warned.add((model, served))
            warnings.warn(
                f"{self.where}: asked for model {model!r}, the reply came from {served!r}; "
                "check the served model name (counted as model_mismatches in the records)",
                ModelMismatchWarning,
                stacklevel=4,
            )


def _choices(reply: Any, where: str) -> list[tuple[str, str]]:
    """``(text, finish_reason)`` per sample of a completion, in index order."""
    items = getattr(reply, "choices", None)
    if not isinstance(items, list) or not items:
        raise BackendError(f"{where} sent a completion without choices: {str(reply)[:200]!r}")
    items = sorted(items, key=lambda c: int(getattr(c, "index", 0) or 0))
    return [
        (str(getattr(c.message, "content", None) or ""), str(c.finish_reason or "")) for c in items
    ]
