"""The one chat-backend protocol every LLM caller in cosplay uses, and its small value types.

The decision agent, the skill-bank agent's LLM steps and the training loop all talk to models
through :class:`ChatBackend`: messages in, a :class:`ChatResult` out. Keeping the protocol this
narrow is what lets an HTTP server (vLLM, SGLang, Ollama, a hosted API) and a local transformers
model stand in for one another without the callers changing.

Usage accounting is deliberately *outside* the env loop: every result carries a :class:`Usage`
and every backend owns a :class:`UsageMeter`; the harness drains the meter into the episode
record when an episode ends. Env infos must stay deterministic, and latencies are clock
readings, so they never go there.
"""

from __future__ import annotations

import asyncio
import json
import re
import threading
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar, runtime_checkable

_T = TypeVar("_T")

__all__ = [
    "AuthenticationError",
    "BackendError",
    "BackendTimeout",
    "ChatBackend",
    "ChatResult",
    "Message",
    "ModelNotFoundError",
    "Usage",
    "UsageMeter",
    "check_options",
    "close_loop_resources",
    "match_choice",
    "on_loop_close",
    "resolve_options",
    "run_owning_loop",
]

#: A chat message: ``{"role": "system" | "user" | "assistant", "content": str}``.
Message = Mapping[str, str]


_LOOP_CLOSERS: dict[asyncio.AbstractEventLoop, list[Callable[[], Awaitable[None]]]] = {}


def on_loop_close(closer: Callable[[], Awaitable[None]]) -> None:
    """Register ``closer`` to run when the running loop's owner calls close_loop_resources.

    Async HTTP clients are bound to the event loop that made them, while backends are shared
    across runs (one model or connection pool per process); whoever owns the loop (the
    harness's ``arun_suite``) closes its clients before the loop ends, so no socket is left
    for the garbage collector.
    """
    _LOOP_CLOSERS.setdefault(asyncio.get_running_loop(), []).append(closer)


async def close_loop_resources() -> None:
    """Run and forget every closer registered for the running loop."""
    for closer in _LOOP_CLOSERS.pop(asyncio.get_running_loop(), []):
        await closer()


def run_owning_loop(coro: Awaitable[_T]) -> _T:
    """``asyncio.run(coro)``, as the loop's owner: its LLM clients are closed before it ends.

    Use it wherever a fresh loop plays episodes with backends that may speak HTTP (a bare
    ``asyncio.run`` would leave their sockets to the garbage collector, which warns).
    """

    async def owned() -> _T:
        try:
            return await coro
        finally:
            await close_loop_resources()

    return asyncio.run(owned())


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


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", re.sub(r"[^\w\s]", " ", text.casefold())).strip()


def match_choice(reply: str, choices: Sequence[str]) -> str | None:
    """Find which of ``choices`` a free-form reply names, or None if it names none clearly.

    Tried in order, the first rule that gives exactly one answer wins:
    a JSON object ``{"choice": ...}`` (what a ``json_schema`` server returns); the reply equal
    to a choice, ignoring case, punctuation and spacing; the reply's first line equal to one;
    a single choice occurring in the reply as whole words (the longest when one contains
    another, e.g. "move left" in "I would move left now"). Numbers are *not* read as indices:
    only the caller knows whether "2" means the second option or the action named "2".
    """
    text = reply.strip()
    if text.startswith("{"):
        try:
            value = json.loads(text)
        except ValueError:
            value = None
        if isinstance(value, Mapping) and isinstance(value.get("choice"), str):
            text = str(value["choice"])
        if text in choices:
            return text
    normed = {c: _norm(c) for c in choices}
    for candidate in (text, text.splitlines()[0] if text else ""):
        target = _norm(candidate)
        exact = [c for c, v in normed.items() if v == target and v]
        if len(exact) == 1:
            return exact[0]
    haystack = f" {_norm(text)} "
    found = [c for c, v in normed.items() if v and f" {v} " in haystack]
    # Drop choices contained in a longer found choice ("left" inside "move left").
    found = [
        c for c in found if not any(o != c and f" {normed[c]} " in f" {normed[o]} " for o in found)
    ]
    return found[0] if len(found) == 1 else None
