"""OpenAI-compatible chat backend over the official ``openai`` SDK: vLLM, SGLang, Ollama, more.

The SDK is the transport (its timeouts, streaming and error types are what those servers are
tested with); what stays ours is what the SDK does not know about game agents:

- **Constrained choice, verified.** With ``choices``, the request carries ``response_format``
  (``structured="json_schema"``) or vLLM's ``guided_choice`` fields, and every reply is
  checked (:func:`~cosplay_agents.llm.wire.conformity`): servers such as ``transformers
  serve`` accept ``response_format`` and answer 200 with free text. A reply that does not
  conform is matched as free text and labelled ``"parsed"``, never as the constraint. The
  backend learns per request kind (``json_schema``, ``guided_choice``, ``n``) whether the
  server honours it, from such replies and from 400/422 errors *about that field* (an error
  about anything else, such as an over-long prompt, teaches nothing and is never resent);
  once a kind is known not to work, requests go plain, with the choices listed in an
  instruction.
- **``n`` honoured or emulated**: a server that returns fewer samples than asked is sent the
  rest one request at a time (``seed + i`` for sample ``i``), and the call is counted as
  emulated.
- **Adapters are model names** (vLLM's ``--lora-modules name=path``).
- **Counting**: retries run in our :class:`~cosplay_agents.llm.transport.RetryLoop` (the SDK
  has ``max_retries=0``), and every call's :class:`~cosplay_agents.llm.stats.CallTally`
  goes to ``backend.stats`` and to the episode's ledger. A reply from another model than the
  one asked for is counted and warned about once per name.

The SDK client is built with an explicit ``base_url`` and key, and the organisation and
project headers removed: nothing is picked up from ``OPENAI_BASE_URL`` / ``OPENAI_API_KEY``,
so a key never travels to a host it was not configured for. Our own pair
``COSPLAY_LLM_BASE_URL`` / ``COSPLAY_LLM_API_KEY`` is read only together.
"""

from __future__ import annotations

import asyncio
import os
import threading
import time
import weakref
from collections.abc import AsyncIterator, Callable, Iterable, Iterator, Mapping, Sequence
from functools import partial
from typing import Any

import openai
from openai.types.chat import ChatCompletion

from cosplay_agents.core.chat import (
    BackendError,
    ChatResult,
    Message,
    Usage,
    UsageMeter,
    check_options,
    resolve_options,
)
from cosplay_agents.core.loops import on_loop_close
from cosplay_agents.llm.planning import CallPlanner, ModelMismatchWarning
from cosplay_agents.llm.sdk_clients import (
    REQUESTS_PER_CLIENT,
    LoopClients,
    deltas,
    request_headers,
)
from cosplay_agents.llm.stats import BackendStats, CallTally, current_ledger
from cosplay_agents.llm.transport import Rejected, Request, RetryLoop, classify
from cosplay_agents.llm.wire import STRUCTURED_MODES, request_params, wire_body

__all__ = ["GENERIC_HTTP_OPTIONS", "ModelMismatchWarning", "OpenAIBackend"]

#: Backend options that mean the same for every HTTP backend, so they survive ``--llm``.
GENERIC_HTTP_OPTIONS = ("timeout", "connect_timeout", "max_retries", "headers", "max_concurrency")


class OpenAIBackend:
    """A :class:`~cosplay_agents.core.chat.ChatBackend` for any OpenAI-compatible server.

    Args:
        model: the served model name (``--served-model-name`` in vLLM); else
            ``COSPLAY_LLM_MODEL``.
        base_url: e.g. ``http://127.0.0.1:8000/v1``; else ``COSPLAY_LLM_BASE_URL``. Required:
            no provider is ever assumed.
        api_key: sent as a bearer token. Else ``COSPLAY_LLM_API_KEY``, only when the URL came
            from ``COSPLAY_LLM_BASE_URL`` too; else none (no ``Authorization`` header).
        timeout: seconds for one request (read and write); ``connect_timeout`` for connecting.
        max_retries: retries after the first attempt, for transient faults only.
        backoff_base, backoff_max: the retry waits (see :class:`RetryLoop`).
        max_concurrency: most requests in flight at once: one limit for all sync threads,
            and one per event loop for async calls.
        structured: ``"json_schema"``, ``"guided_choice"`` or ``"none"`` (always parse).
        seed: seed of the retry jitter.
        headers, extra_body: sent with every request (e.g. vLLM's ``top_k`` in extra_body).
        close_hooks: callables run by :meth:`close` (the factory stops a fake server this way).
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
    ) -> None:
        model = model or os.environ.get("COSPLAY_LLM_MODEL")
        if not model:
            raise BackendError("no model given: pass model= or set COSPLAY_LLM_MODEL")
        if base_url is None and os.environ.get("COSPLAY_LLM_BASE_URL"):
            base_url = os.environ["COSPLAY_LLM_BASE_URL"]
            api_key = api_key or os.environ.get("COSPLAY_LLM_API_KEY")
        if not base_url:
            raise BackendError(
                "no base URL given: pass base_url= (e.g. http://127.0.0.1:8000/v1) or set "
                "COSPLAY_LLM_BASE_URL; no provider is assumed"
            )
        if structured not in STRUCTURED_MODES:
            raise ValueError(f"structured must be one of {STRUCTURED_MODES}, got {structured!r}")
        if max_concurrency < 1 or timeout <= 0:
            raise ValueError("max_concurrency must be >= 1 and timeout > 0")
        self.model = model
        self.base_url = base_url.rstrip("/")
        self.name = f"openai:{model}"
        self.meter = UsageMeter()
        #: the run's totals of calls, requests, retries, faults, constraint verdicts.
        self.stats = BackendStats()
        self.structured = structured
        self.extra_body = dict(extra_body or {})
        self.max_concurrency = max_concurrency
        self._planner = CallPlanner(model, self.base_url, structured, extra_body or {}, self.meter)
        self._retry = RetryLoop(self.base_url, max_retries, backoff_base, backoff_max, seed)
        self._models: tuple[str, ...] | None = None
        self._closers = list(close_hooks)
        self._headers = request_headers(api_key, headers or {})
        self._post_options: openai.RequestOptions = {"headers": self._headers}
        self._sdk_args: dict[str, Any] = {
            "base_url": self.base_url,
            "api_key": api_key or "no-key",  # the header itself is removed when there is none
            "max_retries": 0,
            "timeout": openai.Timeout(timeout, connect=connect_timeout),
            "default_headers": dict(headers or {}),
        }
        self._client = openai.OpenAI(**self._sdk_args)
        self._sem = threading.BoundedSemaphore(max_concurrency)
        self._async: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, LoopClients] = (
            weakref.WeakKeyDictionary()
        )

    # -- public API ---------------------------------------------------------------------

    @property
    def max_retries(self) -> int:
        """Retries after the first attempt."""
        return self._retry.max_retries

    @property
    def retry_delays(self) -> list[float]:
        """Every back-off wait taken, in seconds."""
        return self._retry.delays

    @property
    def capabilities(self) -> dict[str, bool]:
        """What the server was seen to honour, per request kind (absent: not yet known)."""
        return self._planner.capabilities

    @property
    def adapters(self) -> tuple[str, ...] | None:
        """The served model and adapter names, once listed (preflight or :meth:`list_models`)."""
        return self._models

    def chat(self, messages: Sequence[Message], **options: Any) -> ChatResult:
        """Answer ``messages`` (options as in :class:`ChatBackend`), retrying transient faults."""
        tally = CallTally()
        plan = self._planner.plan(messages, options, tally)
        try:
            params, request = next(plan)
            while True:
                try:
                    reply = self._retry.run(partial(self._create, params), tally, request)
                except Rejected as exc:
                    params, request = plan.throw(exc)
                    continue
                params, request = plan.send(reply)
        except StopIteration as stop:
            return stop.value
        finally:
            self._account(tally)

    async def achat(self, messages: Sequence[Message], **options: Any) -> ChatResult:
        """Awaitable :meth:`chat`; many episodes can wait at once under the concurrency limit."""
        tally = CallTally()
        plan = self._planner.plan(messages, options, tally)
        try:
            params, request = next(plan)
            while True:
                try:
                    reply = await self._retry.arun(partial(self._acreate, params), tally, request)
                except Rejected as exc:
                    params, request = plan.throw(exc)
                    continue
                params, request = plan.send(reply)
        except StopIteration as stop:
            return stop.value
        finally:
            self._account(tally)

    def stream(self, messages: Sequence[Message], **options: Any) -> Iterator[str]:
        """Yield the reply's text as it arrives (``n=1``, no ``choices``); usage is metered.

        Failures before the first byte are retried like :meth:`chat`; a stream that breaks
        off midway raises :class:`BackendError` rather than pretending the text is complete.
        A stream that simply ends (no ``[DONE]``, as ``transformers serve`` sends) is complete.
        """
        params, request, tally, start = self._stream_start(messages, options)
        try:
            with self._sem:
                chunks = self._retry.run(lambda: self._raw_create(self._client, params), tally,
                                         request)  # fmt: skip
                with chunks:
                    usage = None
                    try:
                        for chunk in chunks:
                            usage = chunk.usage or usage
                            yield from deltas(chunk)
                    except openai.OpenAIError as exc:
                        raise self._broken(exc, tally) from exc
            self._meter(usage, options.get("adapter"), start, tally)
        finally:
            self._account(tally)

    async def astream(self, messages: Sequence[Message], **options: Any) -> AsyncIterator[str]:
        """Async :meth:`stream`."""
        params, request, tally, start = self._stream_start(messages, options)
        client, sem = self._loop_state()
        try:
            async with sem:
                chunks = await self._retry.arun(lambda: self._araw_create(client, params),
                                                tally, request)  # fmt: skip
                async with chunks:
                    usage = None
                    try:
                        async for chunk in chunks:
                            usage = chunk.usage or usage
                            for text in deltas(chunk):
                                yield text
                    except openai.OpenAIError as exc:
                        raise self._broken(exc, tally) from exc
            self._meter(usage, options.get("adapter"), start, tally)
        finally:
            self._account(tally)

    def list_models(self) -> list[str]:
        """Model and adapter ids the server serves (``GET /models``), retried like a chat."""
        tally = CallTally()
        try:
            page = self._retry.run(
                lambda: self._client.models.list(extra_headers=self._headers), tally,
                Request(route="models"),
            )  # fmt: skip
        finally:
            self._account(tally, episode=False)
        return self._keep_models(page)

    async def alist_models(self) -> list[str]:
        """Awaitable :meth:`list_models`, on the running loop's client."""
        client, sem = self._loop_state()

        async def send() -> Any:
            async with sem:
                return await client.models.list(extra_headers=self._headers)

        tally = CallTally()
        try:
            page = await self._retry.arun(send, tally, Request(route="models"))
        finally:
            self._account(tally, episode=False)
        return self._keep_models(page)

    def close(self) -> None:
        """Close the HTTP clients and run the close hooks (once)."""
        self._client.close()
        self._async.clear()
        closers, self._closers = self._closers, []
        for close in closers:
            close()

    async def aclose(self) -> None:
        """Close the current event loop's async client, then everything :meth:`close` does."""
        await self._close_loop_client()
        self.close()

    def __enter__(self) -> OpenAIBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- transport ------------------------------------------------------------------------

    def _create(self, params: dict[str, Any]) -> Any:
        with self._sem:
            return self._raw_create(self._client, params)

    async def _acreate(self, params: dict[str, Any]) -> Any:
        client, sem = self._loop_state()
        async with sem:
            return await self._araw_create(client, params)

    # A plain request goes through ``client.post`` (the SDK README's way to send a request
    # itself; ``openai.RequestOptions`` carries the headers) with the JSON body as built:
    # ``chat.completions.create`` first re-walks every argument against its TypedDicts, which
    # cost a third of the driver's CPU per decision at 32 requests in flight and adds nothing
    # to a body that is already plain JSON (``tests/llm`` checks the bodies on the wire).
    # Streams keep ``create`` for its stream handling.

    def _raw_create(self, client: openai.OpenAI, params: dict[str, Any]) -> Any:
        if params.get("stream"):
            return client.chat.completions.create(**params, extra_headers=self._headers)
        return client.post(
            "/chat/completions", body=wire_body(params), cast_to=ChatCompletion,
            options=self._post_options,
        )  # fmt: skip

    async def _araw_create(self, client: openai.AsyncOpenAI, params: dict[str, Any]) -> Any:
        if params.get("stream"):
            return await client.chat.completions.create(**params, extra_headers=self._headers)
        return await client.post(
            "/chat/completions", body=wire_body(params), cast_to=ChatCompletion,
            options=self._post_options,
        )  # fmt: skip

    def _loop_state(self) -> tuple[openai.AsyncOpenAI, asyncio.Semaphore]:
        """The running loop's next client (round robin) and its semaphore (bound to the loop)."""
        loop = asyncio.get_running_loop()
        state = self._async.get(loop)
        if state is None:
            count = -(-self.max_concurrency // REQUESTS_PER_CLIENT)
            clients = [openai.AsyncOpenAI(**self._sdk_args) for _ in range(count)]
            state = self._async[loop] = LoopClients(
                clients, asyncio.Semaphore(self.max_concurrency)
            )
            on_loop_close(self._close_loop_client)
        return state.next_client(), state.semaphore

    async def _close_loop_client(self) -> None:
        """Close the running loop's async clients (registered with :func:`on_loop_close`)."""
        state = self._async.pop(asyncio.get_running_loop(), None)
        for client in state.clients if state is not None else ():
            await client.close()

    def _stream_start(
        self, messages: Sequence[Message], options: Mapping[str, Any]
    ) -> tuple[dict[str, Any], Request, CallTally, float]:
        if options.get("n", 1) != 1 or options.get("choices") is not None:
            raise ValueError("stream() takes n=1 and no choices; use chat() for those")
        opts = resolve_options(options)
        check_options(
            messages, 1, opts["temperature"], opts["top_p"], opts["max_tokens"], None
        )  # fmt: skip
        model = opts["adapter"] or self.model
        params = request_params(model, [dict(m) for m in messages], opts, None, 1, opts["seed"],
                                self.extra_body)  # fmt: skip
        params.update(stream=True, stream_options={"include_usage": True})
        return params, Request(model), CallTally(), time.perf_counter()

    def _broken(self, exc: Exception, tally: CallTally) -> BackendError:
        fault = classify(exc)
        tally.fault(fault.kind)
        return BackendError(f"{self.base_url}: the stream broke off: {fault.message}")

    def _meter(self, usage: Any, adapter: str | None, start: float, tally: CallTally) -> None:
        self.meter.record(
            Usage(
                int(getattr(usage, "prompt_tokens", 0) or 0),
                int(getattr(usage, "completion_tokens", 0) or 0),
                time.perf_counter() - start,
            ),
            adapter,
        )
        tally.calls = 1

    def _keep_models(self, page: Any) -> list[str]:
        ids = [str(getattr(m, "id", "")) for m in (getattr(page, "data", None) or [])]
        self._models = tuple(ids)
        return ids

    def _account(self, tally: CallTally, episode: bool = True) -> None:
        """Count a call in the run's totals and (but a model listing) in the episode's ledger."""
        if not (tally.requests or tally.calls):
            return
        self.stats.add(tally)
        ledger = current_ledger() if episode else None
        if ledger is not None:
            ledger.add(self.name, tally)
