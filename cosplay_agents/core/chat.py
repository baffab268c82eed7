"""The one chat-backend protocol every LLM caller in cosplay uses, and its small value types.

The decision agent, the skill-bank agent's LLM stages and the training loop all talk to models
through :class:`ChatBackend`: messages in, a :class:`ChatResult` out (training's group sampler,
:class:`GroupSampler`, answers with the same result type). Keeping the protocol this
narrow is what lets an HTTP server (vLLM, SGLang, Ollama, a hosted API) and a local transformers
model stand in for one another without the callers changing.

Usage accounting is deliberately *outside* the env loop: every result carries a :class:`Usage`
and every backend owns a :class:`UsageMeter`; the harness drains the meter into the episode
record when an episode ends. Env infos must stay deterministic, and latencies are clock
readings, so they never go there.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

__all__ = [
    "AuthenticationError",
    "BackendError",
    "BackendTimeout",
    "ChatBackend",
    "ChatResult",
    "Message",
    "ModelNotFoundError",
    "OptionChoice",
    "Usage",
    "UsageMeter",
    "GroupSampler",
    "check_options",
    "resolve_options",
]

#: A chat message: ``{"role": "system" | "user" | "assistant", "content": str}``.
Message = Mapping[str, str]


class BackendError(RuntimeError):
    """A chat call failed for a reason the caller should see (never silently papered over)."""


class AuthenticationError(BackendError):
    """The server refused the credentials (HTTP 401/403). Retrying cannot help."""


class ModelNotFoundError(BackendError):
    """The model or adapter name is unknown to the backend (HTTP 404, or not loaded locally)."""


class BackendTimeout(BackendError, TimeoutError):
    """The call did not finish in time, retries included."""


@dataclass(frozen=True)
class Usage:
    """What one call cost: tokens read and written, and wall-clock seconds.

    ``latency_s`` covers the whole call, retries and back-off sleeps included, because that is
    what an episode waits for. ``calls`` is 1 for a single result and the count for a sum.
    """

    prompt_tokens: int = 0
    completion_tokens: int = 0
    latency_s: float = 0.0
    calls: int = 1

    def __add__(self, other: Usage) -> Usage:
        return Usage(
            self.prompt_tokens + other.prompt_tokens,
            self.completion_tokens + other.completion_tokens,
            self.latency_s + other.latency_s,
            self.calls + other.calls,
        )

    def as_dict(self) -> dict[str, int | float]:
        """JSON-ready form, for episode records."""
        return {
            "calls": self.calls,
            "prompt_tokens": self.prompt_tokens,
            "completion_tokens": self.completion_tokens,
            "latency_s": round(self.latency_s, 6),
        }


@dataclass(frozen=True)
class ChatResult:
    """The reply to one chat call.

    Attributes:
        texts: one completion per requested sample (``n`` of them). With ``choices`` these are
            the raw completions (or, for a local backend, the chosen strings themselves).
        usage: tokens and latency of this call.
        model: the model name that served it (the adapter name when one was used over HTTP).
        adapter: the adapter requested, or None for the base model.
        chosen: with ``choices``, the matched choice per sample (None where a reply matched
            none; the caller decides what to do, the backend never guesses); empty otherwise.
        finish_reasons: per sample, as the server or generator reported it.
        constraint: how ``choices`` was enforced: ``"json_schema"``, ``"guided_choice"``,
            ``"parsed"`` (free reply, matched afterwards), ``"loglik"`` (local scoring) or
            None when no choices were given.
        scores: for ``"loglik"``, the log-likelihood of each choice, in the given order.
    """

    texts: list[str]
    usage: Usage
    model: str
    adapter: str | None = None
    chosen: list[str | None] = field(default_factory=list)
    finish_reasons: list[str] = field(default_factory=list)
    constraint: str | None = None
    scores: list[float] = field(default_factory=list)

    @property
    def text(self) -> str:
        """The first sample's text (the common ``n=1`` case)."""
        return self.texts[0] if self.texts else ""

    @property
    def choice(self) -> str | None:
        """The first sample's matched choice, or None."""
        return self.chosen[0] if self.chosen else None


@dataclass(frozen=True)
class OptionChoice:
    """A pick among a prompt's lettered options, read off one next-token distribution.

    Attributes:
        index: the option picked (0 for ``A``), greedy or sampled.
        logprobs: log-probability of each option under the model's next-token distribution
            restricted to the option labels (temperature 1: the policy training acts on).
        prompt_tokens: tokens in the prompt, chat template included.
        cached_tokens: of those, how many came from a kept prefix instead of being run.
    """

    index: int
    logprobs: tuple[float, ...]
    prompt_tokens: int
    cached_tokens: int = 0


class UsageMeter:
    """Thread-safe running total of :class:`Usage`, drained by the harness per episode.

    One backend may serve many concurrent episodes; each episode's agent can hold its own meter
    (pass ``meter=`` to the backend call sites) or share the backend's. ``drain`` returns the
    total since the last drain and resets it, so records never double count.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._total = Usage(calls=0)
        self._by_adapter: dict[str, Usage] = {}

    def record(self, usage: Usage, adapter: str | None = None) -> None:
        """Add one call's usage (``adapter`` None counts under ``"base"``)."""
        key = adapter or "base"
        with self._lock:
            self._total = self._total + usage
            self._by_adapter[key] = self._by_adapter.get(key, Usage(calls=0)) + usage

    @property
    def total(self) -> Usage:
        """Usage since the last drain."""
        with self._lock:
            return self._total

    def drain(self) -> dict[str, Any]:
        """Return the usage since the last drain as a JSON-ready dict, and reset.

        Keys: ``calls``, ``prompt_tokens``, ``completion_tokens``, ``latency_s`` and
        ``by_adapter`` (the same four per adapter name, ``"base"`` for none).
        """
        with self._lock:
            total, by_adapter = self._total, self._by_adapter
            self._total, self._by_adapter = Usage(calls=0), {}
        out: dict[str, Any] = total.as_dict()
        out["by_adapter"] = {k: v.as_dict() for k, v in sorted(by_adapter.items())}
        return out


@runtime_checkable
class ChatBackend(Protocol):
    """Messages in, texts out; sync and async; optional adapter and constrained choice."""

    name: str
    meter: UsageMeter

    def chat(
        self,
        messages: Sequence[Message],
        *,
        adapter: str | None = None,
        n: int = 1,
        temperature: float = 0.0,
        top_p: float = 1.0,
        max_tokens: int = 256,
        seed: int | None = None,
        stop: Sequence[str] | None = None,
        choices: Sequence[str] | None = None,
    ) -> ChatResult:
        """Answer ``messages``; with ``choices``, pick among those strings."""
        ...

    async def achat(
        self,
        messages: Sequence[Message],
        *,
        adapter: str | None = None,
        n: int = 1,
        temperature: float = 0.0,
        top_p: float = 1.0,
        max_tokens: int = 256,
        seed: int | None = None,
        stop: Sequence[str] | None = None,
        choices: Sequence[str] | None = None,
    ) -> ChatResult:
        """The same as :meth:`chat`, awaitable, so many episodes can wait on calls at once."""
        ...

    def close(self) -> None:
        """Release connections, servers or model memory."""
        ...


@runtime_checkable
class GroupSampler(Protocol):
    """A backend that answers one prompt with a group of completions and keeps them.

    Training's skill-bank sampler implements it: each LLM stage of the skill-bank agent gets
    ``G`` completions of its prompt with the stage's adapter, acts on the first (exactly as on
    a :meth:`ChatBackend.chat` reply) and the sampler keeps the whole group with ``context``
    (the numbers a reward needs: segment label scores, contract instances, curator evidence),
    so a trainer can score every completion and run GRPO on them. The reply is an ordinary
    :class:`ChatResult`, with the group in ``texts`` (empty when the sampler declines, which
    every stage reads as "no usable answer"), and its usage goes to the sampler's ``meter``.
    """

    meter: UsageMeter

    def sample_group(
        self,
        messages: Sequence[Message],
        *,
        adapter: str | None,
        choices: Sequence[str] | None,
        context: Mapping[str, Any],
    ) -> ChatResult:
        """Sample completions of ``messages``; ``texts[0]`` is the reply the stage uses."""
        ...


def check_options(
    messages: Sequence[Message],
    n: int,
    temperature: float,
    top_p: float,
    max_tokens: int,
    choices: Sequence[str] | None,
) -> None:
    """Reject bad call options up front with a ValueError naming the option.

    Backends call this first so a typo fails the same way everywhere, before any request is
    sent or any tensor is built.
    """
    if not messages:
        raise ValueError("messages must be a non-empty sequence of {'role', 'content'} dicts")
    for i, message in enumerate(messages):
        if not isinstance(message, Mapping) or "role" not in message or "content" not in message:
            raise ValueError(f"messages[{i}] must be a mapping with 'role' and 'content'")
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive int, got {n!r}")
    if temperature < 0:
        raise ValueError(f"temperature must be >= 0, got {temperature!r}")
    if not 0 < top_p <= 1:
        raise ValueError(f"top_p must be in (0, 1], got {top_p!r}")
    if not isinstance(max_tokens, int) or max_tokens < 1:
        raise ValueError(f"max_tokens must be a positive int, got {max_tokens!r}")
    if choices is not None:
        if isinstance(choices, str) or not choices:
            raise ValueError("choices must be a non-empty sequence of strings (not one string)")
        if not all(isinstance(c, str) and c.strip() for c in choices):
            raise ValueError("every choice must be a non-empty string")
        if len(set(choices)) != len(choices):
            raise ValueError("choices must be distinct")


def resolve_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """Fill in the protocol's defaults; an unknown option is a TypeError, not ignored."""
    allowed = {
        "adapter": None, "n": 1, "temperature": 0.0, "top_p": 1.0, "max_tokens": 256,
        "seed": None, "stop": None, "choices": None,
    }  # fmt: skip
    unknown = set(options) - set(allowed)
    if unknown:
        raise TypeError(f"unknown chat option(s) {sorted(unknown)}; accepted: {sorted(allowed)}")
    return {**allowed, **options}
