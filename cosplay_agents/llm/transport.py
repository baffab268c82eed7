"""Our retry loop around the ``openai`` SDK: which failures are retried, how long to wait, counted.

The SDK does the HTTP, the streaming and the error types; it is built with ``max_retries=0``
so that every attempt passes through :class:`RetryLoop`, where it is counted (a record must
say how many requests a decision cost) and classified once, by kind:

========================  ==============================================================
``timeout``               no answer within ``timeout`` (retried; ``BackendTimeout`` at the end)
``connection``            refused, reset, DNS (retried)
``http_408/429/5xx``      the server is busy or failing (retried; ``Retry-After`` honoured)
``auth``                  401/403 (:class:`AuthenticationError`, never retried)
``model_not_found``       404, or 400/422/500 whose body says the model is not served
                          (:class:`ModelNotFoundError`, never retried)
``structured_rejected``   400/422 about the structured-output fields we sent
``n_rejected``            400/422 about ``n`` when we sent ``n > 1``
``bad_request``           any other 4xx (:class:`BackendError`, never retried)
``bad_response``          a reply the SDK could not read
========================  ==============================================================

The two "rejected" kinds raise :class:`Rejected`, for the backend to resend without the field
it learned the server refuses; nothing else is ever resent, so a 400 for an over-long prompt
fails once, with the server's message.
"""

from __future__ import annotations

import asyncio
import random
import threading
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TypeVar

import openai

from cosplay_agents.core.chat import (
    AuthenticationError,
    BackendError,
    BackendTimeout,
    ModelNotFoundError,
)
from cosplay_agents.llm.stats import CallTally
from cosplay_agents.llm.wire import (
    error_detail,
    mentions_n,
    mentions_structured,
    names_missing_model,
)

__all__ = ["Fault", "Rejected", "Request", "RetryLoop", "classify"]

_T = TypeVar("_T")
_RETRYABLE = ("timeout", "connection", "http_408", "http_429", "http_5xx")


@dataclass(frozen=True)
class Fault:
    """One failed attempt, classified (see the module docstring for the kinds)."""

    kind: str
    message: str
    status: int | None = None
    retry_after: float | None = None

    @property
    def retryable(self) -> bool:
        """Whether another attempt may succeed."""
        return self.kind in _RETRYABLE


@dataclass(frozen=True)
class Request:
    """What a request carried, for classifying its failures and naming it in errors."""

    model: str = ""
    structured: bool = False
    n: int = 1
    route: str = "chat"


class Rejected(BackendError):
    """The server refused a field we can do without (structured output, ``n``)."""

    def __init__(self, fault: Fault) -> None:
        super().__init__(fault.message)
        self.fault = fault


def _retry_after(exc: openai.APIStatusError) -> float | None:
    value = exc.response.headers.get("retry-after")
    try:
        return max(0.0, float(value)) if value is not None else None
    except ValueError:
        return None  # an HTTP date: our own back-off applies


def classify(exc: Exception, *, structured: bool = False, n: int = 1, route: str = "") -> Fault:
    """The :class:`Fault` an SDK exception stands for.

    ``structured`` and ``n`` say what the request carried, so a 400 naming those fields is
    read as a refusal of them and nothing else; ``route`` names the endpoint for messages.
    """
    if isinstance(exc, openai.APITimeoutError):
        return Fault("timeout", f"timed out: {exc}")
    if isinstance(exc, openai.APIConnectionError):
        cause = exc.__cause__ or exc
        return Fault("connection", f"cannot connect: {cause!r}")
    if not isinstance(exc, openai.APIStatusError):
        return Fault("bad_response", f"unreadable reply: {exc!r}")
    status = exc.status_code
    detail = error_detail(exc.body, _text(exc), exc.message)
    message = f"HTTP {status}: {detail}"
    if status in (401, 403):
        return Fault("auth", message, status)
    if route == "models" and status == 404:
        hint = "(no GET /models here: does base_url end in /v1?)"
        return Fault("bad_request", f"{message} {hint}", status)
    if status == 404 or (status in (400, 422, 500) and names_missing_model(detail)):
        return Fault("model_not_found", message, status)
    if status == 408:
        return Fault("http_408", message, status, _retry_after(exc))
    if status == 429:
        return Fault("http_429", message, status, _retry_after(exc))
    if status >= 500:
        return Fault("http_5xx", message, status, _retry_after(exc))
    if status in (400, 422) and structured and mentions_structured(detail):
        return Fault("structured_rejected", message, status)
    if status in (400, 422) and n > 1 and mentions_n(detail):
        return Fault("n_rejected", message, status)
    return Fault("bad_request", message, status)


def _text(exc: openai.APIStatusError) -> str:
    try:
        return exc.response.text
    except Exception:  # a streamed response that was never read
        return ""


class RetryLoop:
    """Attempts, back-off and the error a caller finally sees, for one backend.

    Retry ``k`` (from 0) waits ``min(backoff_max, backoff_base * 2**k)`` times a jitter factor
    drawn uniformly from [0.5, 1) by the loop's own generator (seeded, so a run's waits are
    reproducible), or the server's ``Retry-After`` when that is longer (capped at
    ``backoff_max``). Every wait is kept in ``delays``.
    """

    def __init__(
        self,
        where: str,
        max_retries: int,
        backoff_base: float,
        backoff_max: float,
        seed: int,
    ) -> None:
        if max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {max_retries!r}")
        self.where = where
        self.max_retries = max_retries
        self.backoff_base, self.backoff_max = backoff_base, backoff_max
        self.delays: list[float] = []
        self._rng = random.Random(seed)
        self._lock = threading.Lock()

    def delay(self, attempt: int, fault: Fault) -> float:
        """The wait before retry ``attempt`` (recorded in ``delays``)."""
        base = min(self.backoff_max, self.backoff_base * 2**attempt)
        with self._lock:
            delay = base * (0.5 + 0.5 * self._rng.random())
        if fault.retry_after is not None:
            delay = max(delay, min(fault.retry_after, self.backoff_max))
        self.delays.append(delay)
        return delay

    def run(self, send: Callable[[], _T], tally: CallTally, request: Request) -> _T:
        """``send()`` until it succeeds, a fault is not retryable, or retries run out."""
        for attempt in range(self.max_retries + 1):
            tally.requests += 1
            try:
                return send()
            except openai.OpenAIError as exc:
                fault = self._fault(exc, tally, attempt, request)
            time.sleep(self.delay(attempt, fault))
            tally.retries += 1
        raise AssertionError("unreachable")  # pragma: no cover - the loop returns or raises

    async def arun(
        self, send: Callable[[], Awaitable[_T]], tally: CallTally, request: Request
    ) -> _T:
        """Awaitable :meth:`run`."""
        for attempt in range(self.max_retries + 1):
            tally.requests += 1
            try:
                return await send()
            except openai.OpenAIError as exc:
                fault = self._fault(exc, tally, attempt, request)
            await asyncio.sleep(self.delay(attempt, fault))
            tally.retries += 1
        raise AssertionError("unreachable")  # pragma: no cover - the loop returns or raises

    def _fault(self, exc: Exception, tally: CallTally, attempt: int, request: Request) -> Fault:
        """Classify and count ``exc``; raise unless another attempt is due."""
        fault = classify(exc, structured=request.structured, n=request.n, route=request.route)
        tally.fault(fault.kind)
        if not fault.retryable:
            raise self.error(fault, request.model) from exc
        if attempt >= self.max_retries:
            raise self.give_up(fault, attempt + 1) from exc
        return fault

    def error(self, fault: Fault, model: str = "") -> BackendError:
        """The error for a fault that is not retried (``model``: the name asked for)."""
        if fault.kind == "auth":
            return AuthenticationError(
                f"{self.where} refused the credentials ({fault.message}); check api_key / "
                "api_key_env"
            )
        if fault.kind == "model_not_found":
            return ModelNotFoundError(
                f"{self.where} does not serve model {model!r} ({fault.message}); "
                f"GET {self.where}/models lists what it serves"
            )
        if fault.kind in ("structured_rejected", "n_rejected"):
            return Rejected(fault)
        return BackendError(f"{self.where} rejected the request ({fault.message})")

    def give_up(self, fault: Fault, attempts: int) -> BackendError:
        """The error after the last attempt of a retryable fault."""
        kind = BackendTimeout if fault.kind == "timeout" else BackendError
        tries = f"{attempts} attempt{'s' if attempts != 1 else ''}"
        return kind(f"{self.where}: gave up after {tries}; last: {fault.message}")
