"""Build a chat backend from a short spec string, as the CLI and suite files name them.

Accepted forms:

- ``"smollm2"``: the embedded SmolLM2-135M-Instruct, run locally (needs the ``local`` extra).
- ``"local:PATH"``: any local Hugging Face model folder, run locally.
- ``"openai:MODEL"``: an OpenAI-compatible server; ``base_url`` and ``api_key`` from the
  keywords (else the ``COSPLAY_LLM_BASE_URL`` / ``COSPLAY_LLM_API_KEY`` pair).
- ``"fake"`` or ``"fake:MODEL"``: a :class:`~cosplay_agents.llm.fake_server.FakeChatServer`
  started on 127.0.0.1 for the caller, behind an OpenAI backend that stops it on ``close()``.
  For the smoke preset and tests; ``script=``, ``profile=`` and the server's other keywords
  pass through.

Anything else is a ValueError listing these forms: a typo must never quietly pick a provider.
"""

from __future__ import annotations

import inspect
from typing import Any

from cosplay_agents.core.chat import ChatBackend
from cosplay_agents.llm.fake_server import FakeChatServer
from cosplay_agents.llm.local_backend import LocalBackend
from cosplay_agents.llm.openai_backend import OpenAIBackend

__all__ = ["SPEC_FORMS", "is_http_spec", "make_backend"]

SPEC_FORMS = ("smollm2", "local:PATH", "openai:MODEL", "fake", "fake:MODEL")


def is_http_spec(spec: str) -> bool:
    """Whether ``spec`` names a backend that talks HTTP (``openai:MODEL``, ``fake``...)."""
    kind, _, rest = spec.partition(":")
    return spec == "fake" or (kind in ("openai", "fake") and bool(rest))


def make_backend(spec: str, **kwargs: Any) -> ChatBackend:
    """Return the backend ``spec`` names, built with ``kwargs`` (see the module docstring)."""
    kind, _, rest = spec.partition(":")
    if spec == "smollm2":
        return LocalBackend.embedded(**kwargs)
    if kind == "local" and rest:
        return LocalBackend(rest, **kwargs)
    if kind == "openai" and rest:
        return OpenAIBackend(rest, **kwargs)
    if kind == "fake" and (rest or spec == "fake"):
        return _fake(rest or "fake-model", kwargs)
    raise ValueError(f"unknown backend spec {spec!r}; accepted forms: {', '.join(SPEC_FORMS)}")


def _fake(model: str, kwargs: dict[str, Any]) -> ChatBackend:
    server_keys = set(inspect.signature(FakeChatServer).parameters)
    server_kw = {k: kwargs.pop(k) for k in list(kwargs) if k in server_keys}
    server_kw.setdefault("models", [model])
    server = FakeChatServer(**server_kw)
    kwargs.setdefault("max_retries", 0)
    try:
        backend = OpenAIBackend(
            model, base_url=server.base_url, close_hooks=[server.close], **kwargs
        )
    except Exception:
        server.close()
        raise
    backend.name = f"fake:{model}"
    backend.server = server  # type: ignore[attr-defined]
    return backend
