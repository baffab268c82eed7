"""A fake OpenAI-compatible chat server (standard library only) for tests and the smoke preset.

It listens on 127.0.0.1 on a free port, in a daemon thread, and speaks the subset of the
OpenAI API every serving engine shares: ``GET /v1/models`` and ``POST /v1/chat/completions``
(``n``, ``stream`` with server-sent events, ``usage``). Replies come from a script, so a test
knows exactly what the "model" says; faults (error statuses, delays long enough to time a
client out) are injected for the next *k* requests; every request is logged, and the number of
requests in flight is tracked so a client's concurrency limit can be measured from outside.

What differs between real servers (``n``, structured output, the end of a stream, error
bodies, unknown fields, ``finish_reason: length``, token counts) follows a ``profile``
(:mod:`cosplay_agents.llm.fake_profiles`: ``ideal``, ``vllm``, ``transformers``, ``ollama``).
Where a profile honours structured output, a ``response_format`` JSON schema with an ``enum``
or a ``guided_choice`` list forces the reply into the allowed set (the script's reply when it
is allowed, else the first option); where it does not, the script's reply comes back as free
text. ``reject_structured=True`` answers such requests with HTTP 400 instead.

vLLM's dynamic LoRA routes (``/v1/load_lora_adapter``, ``/v1/unload_lora_adapter``) work as
in vLLM (:mod:`cosplay_agents.llm.fake_lora`): a loaded adapter is a model name requests may
ask for. :meth:`FakeChatServer.answer_next_as` makes the next replies name another model.

Example:
    >>> with FakeChatServer(["hello"]) as server:
    ...     server.base_url.startswith("http://127.0.0.1:")
    True
"""

from __future__ import annotations

import itertools
import json
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from cosplay_agents.llm.fake_lora import LORA_ROUTES, LoraRegistry
from cosplay_agents.llm.fake_profiles import PROFILES, ServerProfile, profile_named
from cosplay_agents.llm.fake_wire import send_json, send_stream, send_text, structured_options

__all__ = ["PROFILES", "FakeChatServer", "Script", "ServerProfile"]

#: ``script(messages, body) -> reply``; called once per sample.
Script = Callable[[list[dict[str, Any]], dict[str, Any]], str]


def _default_script(messages: list[dict[str, Any]], body: dict[str, Any]) -> str:
    """Echo the last user message; constrained requests get forced to an option anyway."""
    users = [m for m in messages if m.get("role") == "user"]
    return f"echo: {users[-1].get('content', '')}" if users else "ok"


class _Fault:
    def __init__(self, status: int | None, delay_s: float, body: Any, retry_after: float | None):
        self.status, self.delay_s, self.body, self.retry_after = status, delay_s, body, retry_after


class FakeChatServer:
    """Scripted OpenAI-compatible server; use as a context manager or call :meth:`close`.

    Args:
        script: a callable ``(messages, body) -> str``, a list of replies cycled in order
            (one per sample, across requests), a single string, or None to echo the last
            user message.
        models: model ids the server knows; requests naming another get HTTP 404. Add LoRA
            adapter names here, as vLLM lists them beside the base model.
        api_key: when set, requests must carry ``Authorization: Bearer <api_key>`` (else 401).
        latency_s: seconds every request waits before answering (simulated model time).
        reject_structured: answer requests with ``response_format`` or ``guided_choice`` with
            HTTP 400, like a server without structured output.
        profile: how the server treats what real servers differ on (a name of
            :data:`PROFILES` or a :class:`ServerProfile`); ``ideal`` honours everything.
        answer_as: the ``model`` its replies name (default: the one requested), to play a
            server that serves another model under the requested name.
        runtime_lora_updating: serve the dynamic LoRA routes (vLLM does only with
            ``VLLM_ALLOW_RUNTIME_LORA_UPDATING=True``; without, they answer 404).
        max_lora_rank: the largest adapter rank a load accepts (vLLM's ``--max-lora-rank``).
    """

    def __init__(
        self,
        script: Script | Sequence[str] | str | None = None,
        *,
        models: Iterable[str] = ("fake-model",),
        api_key: str | None = None,
        latency_s: float = 0.0,
        reject_structured: bool = False,
        profile: str | ServerProfile = "ideal",
        answer_as: str | None = None,
        runtime_lora_updating: bool = True,
        max_lora_rank: int = 16,
    ) -> None:
        self.profile = profile_named(profile)
        self.answer_as = answer_as
        #: The adapters loaded at run time (``loaded``: name -> path; ``log``: every call).
        self.loras = LoraRegistry(self.profile, runtime_lora_updating, max_lora_rank)
        self._answer_next: list[str | Callable[[str], str]] = []
        self.models = list(models)
        self.api_key = api_key
        self.latency_s = latency_s
        self.reject_structured = reject_structured
        self.requests: list[dict[str, Any]] = []
        self.in_flight = 0
        self.max_in_flight = 0
        #: Requests whose client hung up before the answer was written (e.g. it timed out).
        self.abandoned = 0
        self._lock = threading.Lock()
        self._faults: list[_Fault] = []
        self._stop = threading.Event()
        self._script = self._as_script(script)
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), self._handler_class())
        # the stdlib's backlog of 5 drops SYNs when many clients connect at once (a second
        # each to retry); listen() again only resizes it
        self._httpd.socket.listen(1024)
        self._httpd.daemon_threads = True
        self._httpd.block_on_close = False  # a sleeping fault must not hold up close()
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True
        )
        self._thread.start()

    @staticmethod
    def _as_script(script: Script | Sequence[str] | str | None) -> Script:
        if script is None:
            return _default_script
        if isinstance(script, str):
            reply = script
            return lambda messages, body: reply
        if callable(script):
            return script
        replies = list(script)
        if not replies:
            raise ValueError("a scripted reply list must not be empty")
        cycle = itertools.cycle(replies)
        return lambda messages, body: next(cycle)

    @property
    def port(self) -> int:
        """The port the server bound (chosen by the OS)."""
        return int(self._httpd.server_address[1])

    @property
    def base_url(self) -> str:
        """``http://127.0.0.1:PORT/v1``, what an OpenAI client takes as ``base_url``."""
        return f"http://127.0.0.1:{self.port}/v1"

    def fail_next(
        self, status: int, k: int = 1, *, body: Any = None, retry_after: float | None = None
    ) -> None:
        """Answer the next ``k`` requests with HTTP ``status`` (and ``Retry-After`` if given)."""
        with self._lock:
            self._faults.extend(_Fault(status, 0.0, body, retry_after) for _ in range(k))

    def delay_next(self, seconds: float, k: int = 1) -> None:
        """Make the next ``k`` requests sleep ``seconds`` before answering (client timeouts)."""
        with self._lock:
            self._faults.extend(_Fault(None, seconds, None, None) for _ in range(k))

    def answer_next_as(self, model: str | Callable[[str], str], k: int = 1) -> None:
        """Make the next ``k`` chat replies name ``model`` (or ``model(requested)``).

        For a client that must notice a reply from another adapter than the one it asked
        for, such as an older version left loaded.
        """
        with self._lock:
            self._answer_next.extend([model] * k)

    def reset_log(self) -> None:
        """Forget logged requests and the in-flight maximum."""
        with self._lock:
            self.requests.clear()
            self.max_in_flight = self.in_flight

    def close(self) -> None:
        """Stop serving; sleeping handlers wake up and drop their connections."""
        self._stop.set()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5)

    def __enter__(self) -> FakeChatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- request handling ---------------------------------------------------------------

    def _next_fault(self) -> _Fault | None:
        with self._lock:
            return self._faults.pop(0) if self._faults else None

    def _answer_model(self, requested: str) -> str:
        """A reply's ``model``: the next queued override, else ``answer_as``, else the request's."""
        with self._lock:
            override = self._answer_next.pop(0) if self._answer_next else None
        if override is not None:
            return override(requested) if callable(override) else override
        return self.answer_as or requested

    def _replies(self, body: dict[str, Any]) -> list[tuple[str, str]]:
        """``(text, finish_reason)`` per sample, as the profile would answer."""
        messages = list(body.get("messages") or [])
        options = structured_options(body)
        if options is not None and options[0] not in self.profile.honours:
            options = None  # ignored: the model's own words come back
        samples = int(body.get("n") or 1) if self.profile.n else 1
        limit = body.get("max_completion_tokens") or body.get("max_tokens")
        replies = []
        for _ in range(samples):
            reply = str(self._script(messages, body))
            if options is not None:
                kind, allowed = options
                pick = reply if reply in allowed else allowed[0]
                reply = json.dumps({"choice": pick}) if kind == "json_schema" else pick
            replies.append(self.profile.cut(reply, int(limit) if limit else None))
        return replies

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"
            # headers and body go out in two sends: without TCP_NODELAY each reply waits
            # ~40 ms for the client's delayed ACK, on top of any injected latency
            disable_nagle_algorithm = True

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                """Keep test output quiet; the request log is the record."""

            def do_GET(self) -> None:  # noqa: N802
                server._serve(self, None)

            def do_POST(self) -> None:  # noqa: N802
                length = int(self.headers.get("Content-Length") or 0)
                raw = self.rfile.read(length) if length else b""
                try:
                    body = json.loads(raw or b"{}")
                except ValueError:
                    body = None
                server._serve(self, body if isinstance(body, dict) else {"_invalid": True})

        return Handler

    def _serve(self, handler: BaseHTTPRequestHandler, body: dict[str, Any] | None) -> None:
        with self._lock:
            self.in_flight += 1
            self.max_in_flight = max(self.max_in_flight, self.in_flight)
            self.requests.append(
                {
                    "method": handler.command,
                    "path": handler.path,
                    "body": body,
                    "authorization": handler.headers.get("Authorization"),
                }
            )
        try:
            self._respond(handler, body)
        except (BrokenPipeError, ConnectionResetError):
            # The client gave up (timed out) while we slept: what a delay fault is for.
            with self._lock:
                self.abandoned += 1
        finally:
            with self._lock:
                self.in_flight -= 1

    def _respond(self, handler: BaseHTTPRequestHandler, body: dict[str, Any] | None) -> None:
        fault = self._next_fault()
        wait = self.latency_s + (fault.delay_s if fault else 0.0)
        if wait and self._stop.wait(wait):
            return
        profile = self.profile
        if fault is not None and fault.status is not None:
            headers = {}
            if fault.retry_after is not None:
                headers["Retry-After"] = str(fault.retry_after)
            payload = fault.body or profile.error(f"injected fault {fault.status}", fault.status)
            return send_json(handler, fault.status, payload, headers)
        if self.api_key is not None:
            if handler.headers.get("Authorization") != f"Bearer {self.api_key}":
                return send_json(handler, 401, profile.error("Incorrect API key provided", 401))
        path = handler.path.split("?")[0].rstrip("/")
        served = self.models[:1] if profile.pinned else self.models + self.loras.names()
        if body is None:
            if path == "/v1/models":
                data = [{"id": m, "object": "model", "owned_by": "cosplay"} for m in self.models]
                data = data[:1] if profile.pinned else data + self.loras.cards(self.models[0])
                return send_json(handler, 200, {"object": "list", "data": data})
            return send_json(handler, 404, profile.error(f"no route GET {path}", 404))
        if path in LORA_ROUTES:
            status, answer = self.loras.handle(path, body)
            if isinstance(answer, str):
                return send_text(handler, status, answer)
            return send_json(handler, status, answer)
        if path != "/v1/chat/completions":
            return send_json(handler, 404, profile.error(f"no route POST {path}", 404))
        if body.get("_invalid") or not isinstance(body.get("messages"), list):
            return send_json(handler, 400, profile.error("body must be JSON with 'messages'", 400))
        unexpected = profile.unexpected(body)
        if unexpected:
            message = f"Unexpected fields in the request: {set(unexpected)}"
            return send_json(handler, 422, profile.error(message, 422))
        model = str(body.get("model"))
        if model not in served:
            status, text = profile.missing_model
            message = text.format(model=model, served=served[0] if served else "")
            return send_json(handler, status, profile.error(message, status))
        if self.reject_structured and structured_options(body) is not None:
            message = "structured output is not supported"
            return send_json(handler, 400, profile.error(message, 400))
        replies = self._replies(body)
        prompt = profile.prompt_tokens(body["messages"])
        written = sum(profile.count(text) for text, _ in replies)
        usage = {"prompt_tokens": prompt, "completion_tokens": written,
                 "total_tokens": prompt + written}  # fmt: skip
        model = self._answer_model(model)
        if body.get("stream"):
            return send_stream(handler, model, replies, usage, body, profile.done)
        choices = [
            {"index": i, "message": {"role": "assistant", "content": text}, "finish_reason": why}
            for i, (text, why) in enumerate(replies)
        ]
        completion = {
            "id": f"chatcmpl-fake-{len(self.requests)}",
            "object": "chat.completion",
            "created": int(time.time()),
            "model": model,
            "choices": choices,
            "usage": usage,
        }
        send_json(handler, 200, completion)
