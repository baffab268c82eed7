"""OpenAI-compatible chat backend over raw httpx: vLLM, SGLang, Ollama, llama.cpp, hosted APIs.

Raw httpx rather than the ``openai`` package gives full control of the parts that matter for
many concurrent game episodes: which failures are retried and how long to wait, one
concurrency limit shared by sync and async callers, ``n`` samples, and structured output fields
that only some servers understand.

What is sent (``POST {base_url}/chat/completions``)::

    {"model": <adapter or model>, "messages": [...], "n": n, "temperature": t, "top_p": p,
     "max_tokens": m, "seed": s?, "stop": [...]?}

LoRA adapters are addressed the way vLLM serves them (``--lora-modules name=path``): the
adapter name *is* the ``model`` field. With ``choices`` and ``structured="json_schema"`` (the
default; vLLM, SGLang, llama.cpp and OpenAI accept it) the body also carries::

    "response_format": {"type": "json_schema", "json_schema": {"name": "choice",
        "strict": true, "schema": {"type": "object", "required": ["choice"],
        "additionalProperties": false,
        "properties": {"choice": {"type": "string", "enum": [...choices]}}}}}

``structured="guided_choice"`` sends vLLM's own fields instead, ``"guided_choice": [...]`` and
``"structured_outputs": {"choice": [...]}`` (old and new vLLM spellings). If the server answers
a structured request with HTTP 400/422, the same call is resent without those fields, with an
instruction listing the choices appended to the last user message, and the free reply is
matched with :func:`~cosplay_agents.core.replies.match_choice`; the backend remembers and sends
plain requests from then on. That is parsing, not a fallback: the same server and model answer.

Errors: 401/403 raise :class:`AuthenticationError` and 404 :class:`ModelNotFoundError` at once;
timeouts, transport errors, 408, 429 and 5xx are retried with exponential back-off and jitter
(``Retry-After`` honoured) up to ``max_retries`` times, then raise :class:`BackendTimeout` or
:class:`BackendError`. There is never a fallback to another provider.
"""

from __future__ import annotations

import asyncio
import os
import random
import threading
import time
import weakref
from collections.abc import AsyncIterator, Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any

import httpx

from cosplay_agents.core.chat import (
    AuthenticationError,
    BackendError,
    BackendTimeout,
    ChatResult,
    Message,
    ModelNotFoundError,
    Usage,
    UsageMeter,
    check_options,
    resolve_options,
)
from cosplay_agents.core.loops import on_loop_close
from cosplay_agents.core.replies import match_choice
from cosplay_agents.llm.wire import (
    SSEParser,
    build_body,
    error_detail,
    is_structured,
    parse_json,
    retry_after,
)

__all__ = ["OpenAIBackend"]

STRUCTURED_MODES = ("json_schema", "guided_choice", "none")


class _Retry(Exception):
    """Internal: a failure worth retrying, with the server's Retry-After if it gave one."""

    def __init__(self, reason: str, retry_after: float | None = None, timeout: bool = False):
        super().__init__(reason)
        self.retry_after, self.timeout = retry_after, timeout


class _StructuredRejected(Exception):
    """Internal: the server refused the structured-output fields."""


class OpenAIBackend:
    """A :class:`~cosplay_agents.core.chat.ChatBackend` for any OpenAI-compatible server.

    Args:
        model: the served model name (``--served-model-name`` in vLLM); else
            ``COSPLAY_LLM_MODEL``.
        base_url: e.g. ``http://127.0.0.1:8000/v1``; else ``COSPLAY_LLM_BASE_URL``, else
            ``OPENAI_BASE_URL``. Required: no provider is ever assumed.
        api_key: sent as a bearer token; else ``COSPLAY_LLM_API_KEY``, else ``OPENAI_API_KEY``,
            else none (local servers usually need none).
        timeout: seconds for one request (read and write); ``connect_timeout`` for connecting.
        max_retries: retries after the first attempt, for retryable failures only.
        backoff_base, backoff_max: retry ``k`` (from 0) waits ``min(backoff_max, base * 2**k)``
            times a jitter factor drawn uniformly from [0.5, 1) by the client's own generator
            (seeded by ``seed``, so a run's waits are reproducible), or the server's
            ``Retry-After`` when that is longer (still capped at ``backoff_max``).
        max_concurrency: most requests in flight at once: one limit for all sync threads,
            and one per event loop for async calls.
        structured: ``"json_schema"``, ``"guided_choice"`` or ``"none"`` (always parse).
        headers, extra_body: sent with every request (e.g. vLLM's ``top_k``).
        close_hooks: callables run by :meth:`close` (the factory stops a fake server this way).
        transport: an httpx transport for tests of transport behaviour.
    """

    def __init__(
        self,
        model: str | None = None,
        *,
        base_url: str | None = None,
        api_key: str | None = None,
        timeout: float = 60.0,
        connect_timeout: float = 10.0,
        max_retries: int = 4,
        backoff_base: float = 0.5,
        backoff_max: float = 30.0,
        max_concurrency: int = 8,
        structured: str = "json_schema",
        seed: int = 0,
        headers: Mapping[str, str] | None = None,
        extra_body: Mapping[str, Any] | None = None,
        close_hooks: Iterable[Callable[[], None]] = (),
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        model = model or os.environ.get("COSPLAY_LLM_MODEL")
        base_url = (
            base_url or os.environ.get("COSPLAY_LLM_BASE_URL") or os.environ.get("OPENAI_BASE_URL")
        )
        if not model:
            raise BackendError("no model given: pass model= or set COSPLAY_LLM_MODEL")
        if not base_url:
            raise BackendError(
                "no base URL given: pass base_url= (e.g. http://127.0.0.1:8000/v1) or set "
                "COSPLAY_LLM_BASE_URL / OPENAI_BASE_URL; no provider is assumed"
            )
        if structured not in STRUCTURED_MODES:
            raise ValueError(f"structured must be one of {STRUCTURED_MODES}, got {structured!r}")
        if max_retries < 0 or max_concurrency < 1:
            raise ValueError("max_retries must be >= 0 and max_concurrency >= 1")
        self.model = model
        self.base_url = base_url.rstrip("/")
        self.name = f"openai:{model}"
        self.meter = UsageMeter()
        self.max_retries = max_retries
        self.backoff_base, self.backoff_max = backoff_base, backoff_max
        self.max_concurrency = max_concurrency
        self.structured = structured
        self.extra_body = dict(extra_body or {})
        #: every back-off wait taken, in seconds (for tests and diagnostics).
        self.retry_delays: list[float] = []
        self._structured_ok = structured != "none"
        self._rng = random.Random(seed)
        self._rng_lock = threading.Lock()
        self._closers = list(close_hooks)
        key = api_key or os.environ.get("COSPLAY_LLM_API_KEY") or os.environ.get("OPENAI_API_KEY")
        self._headers = {"Content-Type": "application/json", **(headers or {})}
        if key:
            self._headers["Authorization"] = f"Bearer {key}"
        self._timeout = httpx.Timeout(timeout, connect=connect_timeout)
        self._client = httpx.Client(
            base_url=self.base_url, headers=self._headers, timeout=self._timeout,
            transport=transport,
        )  # fmt: skip
        self._sem = threading.BoundedSemaphore(max_concurrency)
        self._async: weakref.WeakKeyDictionary[
            asyncio.AbstractEventLoop, tuple[httpx.AsyncClient, asyncio.Semaphore]
        ] = weakref.WeakKeyDictionary()

    # -- public API ---------------------------------------------------------------------

    def chat(self, messages: Sequence[Message], **options: Any) -> ChatResult:
        """Answer ``messages`` (options as in :class:`ChatBackend`), retrying transient faults."""
        start = time.perf_counter()
        body, choices, mode = self._body(messages, options)
        try:
            data = self._post(body)
        except _StructuredRejected:
            self._structured_ok = False
            body, choices, mode = self._body(messages, options)
            data = self._post(body)
        return self._result(data, body, choices, mode, options, start)

    async def achat(self, messages: Sequence[Message], **options: Any) -> ChatResult:
        """Awaitable :meth:`chat`; many episodes can wait at once under the concurrency limit."""
        start = time.perf_counter()
        body, choices, mode = self._body(messages, options)
        try:
            data = await self._apost(body)
        except _StructuredRejected:
            self._structured_ok = False
            body, choices, mode = self._body(messages, options)
            data = await self._apost(body)
        return self._result(data, body, choices, mode, options, start)

    def stream(self, messages: Sequence[Message], **options: Any) -> Iterator[str]:
        """Yield the reply's text as it arrives (``n=1``, no ``choices``); usage is metered.

        Failures before the first byte are retried like :meth:`chat`; a stream cut off midway
        raises :class:`BackendError` rather than pretending the text is complete.
        """
        start = time.perf_counter()
        body = self._stream_body(messages, options)
        for attempt in range(self.max_retries + 1):
            try:
                with self._sem, self._client.stream("POST", "/chat/completions", json=body) as r:
                    if r.status_code != 200:
                        r.read()
                        self._check(r, body)
                    events = SSEParser()
                    for line in r.iter_lines():
                        yield from events.feed(line)
                    self._meter_stream(events.finish(), options, start)
                    return
            except httpx.TimeoutException as exc:
                failure = _Retry(f"timed out: {exc!r}", timeout=True)
            except httpx.TransportError as exc:
                failure = _Retry(f"transport error: {exc!r}")
            except _Retry as exc:
                failure = exc
            if attempt < self.max_retries:
                time.sleep(self._delay(attempt, failure))
        raise self._give_up(failure)

    async def astream(self, messages: Sequence[Message], **options: Any) -> AsyncIterator[str]:
        """Async :meth:`stream`."""
        start = time.perf_counter()
        body = self._stream_body(messages, options)
        client, sem = self._loop_state()
        for attempt in range(self.max_retries + 1):
            try:
                async with sem, client.stream("POST", "/chat/completions", json=body) as r:
                    if r.status_code != 200:
                        await r.aread()
                        self._check(r, body)
                    events = SSEParser()
                    async for line in r.aiter_lines():
                        for text in events.feed(line):
                            yield text
                    self._meter_stream(events.finish(), options, start)
                    return
            except httpx.TimeoutException as exc:
                failure = _Retry(f"timed out: {exc!r}", timeout=True)
            except httpx.TransportError as exc:
                failure = _Retry(f"transport error: {exc!r}")
            except _Retry as exc:
                failure = exc
            if attempt < self.max_retries:
                await asyncio.sleep(self._delay(attempt, failure))
        raise self._give_up(failure)

    def list_models(self) -> list[str]:
        """Model and adapter ids the server serves (``GET /models``)."""
        try:
            response = self._client.get("/models")
        except httpx.TransportError as exc:
            raise BackendError(f"cannot reach {self.base_url}: {exc}") from exc
        self._check(response, {})
        return [str(m.get("id")) for m in response.json().get("data", [])]

    def close(self) -> None:
        """Close the HTTP clients and run the close hooks (once)."""
        self._client.close()
        self._async.clear()
        closers, self._closers = self._closers, []
        for close in closers:
            close()

    async def aclose(self) -> None:
        """Close the current event loop's async client, then everything :meth:`close` does."""
        state = self._async.pop(asyncio.get_running_loop(), None)
        if state is not None:
            await state[0].aclose()
        self.close()

    def __enter__(self) -> OpenAIBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- requests and retries -----------------------------------------------------------

    def _post(self, body: dict[str, Any]) -> dict[str, Any]:
        for attempt in range(self.max_retries + 1):
            try:
                with self._sem:
                    response = self._client.post("/chat/completions", json=body)
                self._check(response, body)
                return parse_json(response)
            except httpx.TimeoutException as exc:
                failure = _Retry(f"timed out after {self._timeout.read}s: {exc!r}", timeout=True)
            except httpx.TransportError as exc:
                failure = _Retry(f"transport error: {exc!r}")
            except _Retry as exc:
                failure = exc
            if attempt < self.max_retries:
                time.sleep(self._delay(attempt, failure))
        raise self._give_up(failure)

    async def _apost(self, body: dict[str, Any]) -> dict[str, Any]:
        client, sem = self._loop_state()
        for attempt in range(self.max_retries + 1):
            try:
                async with sem:
                    response = await client.post("/chat/completions", json=body)
                self._check(response, body)
                return parse_json(response)
            except httpx.TimeoutException as exc:
                failure = _Retry(f"timed out after {self._timeout.read}s: {exc!r}", timeout=True)
            except httpx.TransportError as exc:
                failure = _Retry(f"transport error: {exc!r}")
            except _Retry as exc:
                failure = exc
            if attempt < self.max_retries:
                await asyncio.sleep(self._delay(attempt, failure))
        raise self._give_up(failure)

    def _loop_state(self) -> tuple[httpx.AsyncClient, asyncio.Semaphore]:
        """Return the running loop's client and semaphore (both are bound to their loop)."""
        loop = asyncio.get_running_loop()
        state = self._async.get(loop)
        if state is None:
            client = httpx.AsyncClient(
                base_url=self.base_url, headers=self._headers, timeout=self._timeout
            )
            state = self._async[loop] = (client, asyncio.Semaphore(self.max_concurrency))
            on_loop_close(self._close_loop_client)
        return state

    async def _close_loop_client(self) -> None:
        """Close the running loop's async client (registered with :func:`on_loop_close`)."""
        state = self._async.pop(asyncio.get_running_loop(), None)
        if state is not None:
            await state[0].aclose()

    def _check(self, response: httpx.Response, body: Mapping[str, Any]) -> None:
        """Raise the right error for a non-200 response (``_Retry`` for transient ones)."""
        status = response.status_code
        if status == 200:
            return
        detail = error_detail(response)
        if status in (401, 403):
            raise AuthenticationError(
                f"{self.base_url} refused the credentials (HTTP {status}): {detail}; "
                "check api_key / COSPLAY_LLM_API_KEY / OPENAI_API_KEY"
            )
        if status == 404:
            raise ModelNotFoundError(
                f"{self.base_url} has no model {body.get('model', self.model)!r} (HTTP 404): "
                f"{detail}; GET {self.base_url}/models lists what it serves"
            )
        if status in (408, 429) or status >= 500:
            raise _Retry(f"HTTP {status}: {detail}", retry_after(response))
        if status in (400, 422) and is_structured(body):
            raise _StructuredRejected(detail)
        raise BackendError(f"{self.base_url} rejected the request (HTTP {status}): {detail}")

    def _delay(self, attempt: int, failure: _Retry) -> float:
        base = min(self.backoff_max, self.backoff_base * 2**attempt)
        with self._rng_lock:
            delay = base * (0.5 + 0.5 * self._rng.random())
        if failure.retry_after is not None:
            delay = max(delay, min(failure.retry_after, self.backoff_max))
        self.retry_delays.append(delay)
        return delay

    def _give_up(self, failure: _Retry) -> BackendError:
        kind = BackendTimeout if failure.timeout else BackendError
        return kind(
            f"{self.base_url}: gave up after {self.max_retries + 1} attempts; last: {failure}"
        )

    # -- bodies and results ---------------------------------------------------------------

    def _body(
        self, messages: Sequence[Message], options: Mapping[str, Any]
    ) -> tuple[dict[str, Any], list[str] | None, str | None]:
        opts = resolve_options(options)
        check_options(
            messages, opts["n"], opts["temperature"], opts["top_p"], opts["max_tokens"],
            opts["choices"],
        )  # fmt: skip
        choices = list(opts["choices"]) if opts["choices"] is not None else None
        mode = None
        if choices is not None:
            mode = self.structured if self._structured_ok else "parsed"
        body = build_body(self.model, [dict(m) for m in messages], opts, mode, self.extra_body)
        return body, choices, mode

    def _stream_body(self, messages: Sequence[Message], options: Mapping[str, Any]) -> dict:
        if options.get("n", 1) != 1 or options.get("choices") is not None:
            raise ValueError("stream() takes n=1 and no choices; use chat() for those")
        body, _, _ = self._body(messages, options)
        body["stream"] = True
        body["stream_options"] = {"include_usage": True}
        return body

    def _result(
        self,
        data: Mapping[str, Any],
        body: Mapping[str, Any],
        choices: list[str] | None,
        mode: str | None,
        options: Mapping[str, Any],
        start: float,
    ) -> ChatResult:
        try:
            items = sorted(data["choices"], key=lambda c: int(c.get("index", 0)))
            texts = [str((c.get("message") or {}).get("content") or "") for c in items]
            reasons = [str(c.get("finish_reason") or "") for c in items]
        except (KeyError, TypeError, AttributeError) as exc:
            raise BackendError(f"{self.base_url} sent a malformed completion: {exc!r}") from exc
        raw = data.get("usage") or {}
        usage = Usage(
            int(raw.get("prompt_tokens") or 0),
            int(raw.get("completion_tokens") or 0),
            time.perf_counter() - start,
        )
        adapter = options.get("adapter")
        self.meter.record(usage, adapter)
        chosen = [match_choice(t, choices) for t in texts] if choices is not None else []
        model = str(data.get("model") or body["model"])
        return ChatResult(texts, usage, model, adapter, chosen, reasons, mode)

    def _meter_stream(self, usage: Mapping[str, Any], options: Mapping, start: float) -> None:
        self.meter.record(
            Usage(
                int(usage.get("prompt_tokens") or 0),
                int(usage.get("completion_tokens") or 0),
                time.perf_counter() - start,
            ),
            options.get("adapter"),
        )
