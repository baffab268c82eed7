"""Building the decision agent from plain options, as the harness and suite files name them.

The harness builds one policy per seat per episode from a name and an options table (see
:mod:`cosplay_agents.harness.agents`). :func:`make_cosplay_agent` is that factory for
``"cosplay"``: ``llm`` is a backend spec of :func:`cosplay_agents.llm.make_backend`
(``"smollm2"``, ``"openai:MODEL"`` with ``base_url``, ``"local:PATH"``), the other options are
:class:`~cosplay_agents.decision.agent.SkillAgent` keywords.

Backends are shared: loading a local model takes seconds and hundreds of MB, and an HTTP
client holds a connection pool, so every agent built with the same ``(llm, base_url,
backend_options)`` in one process uses one backend. That is safe because each agent keeps its
own usage meter and records, and the backends themselves are thread-safe.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Mapping
from typing import Any

from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.decision.switching import SwitchConfig
from cosplay_agents.llm.protocol import ChatBackend

__all__ = ["close_shared_backends", "make_cosplay_agent", "shared_backend"]

_BACKENDS: dict[str, ChatBackend] = {}
_LOCK = threading.Lock()


def shared_backend(
    llm: str,
    *,
    base_url: str | None = None,
    api_key: str | None = None,
    backend_options: Mapping[str, Any] | None = None,
) -> ChatBackend:
    """The process-wide backend for ``llm`` (built on first use)."""
    from cosplay_agents.llm.factory import make_backend

    kwargs = dict(backend_options or {})
    if base_url is not None:
        kwargs["base_url"] = base_url
    if api_key is not None:
        kwargs["api_key"] = api_key
    key = json.dumps([llm, kwargs], sort_keys=True, default=str)
    with _LOCK:
        backend = _BACKENDS.get(key)
        if backend is None:
            backend = make_backend(llm, **kwargs)
            _BACKENDS[key] = backend
        return backend


def close_shared_backends() -> None:
    """Close and forget every shared backend (end of a run, or between tests)."""
    with _LOCK:
        backends = list(_BACKENDS.values())
        _BACKENDS.clear()
    for backend in backends:
        backend.close()


def make_cosplay_agent(
    game: str,
    seed: int | None = None,
    *,
    llm: str = "smollm2",
    base_url: str | None = None,
    api_key: str | None = None,
    backend_options: Mapping[str, Any] | None = None,
    switch: Mapping[str, Any] | SwitchConfig | None = None,
    **options: Any,
) -> SkillAgent:
    """A :class:`SkillAgent` for one seat of ``game`` (the harness's ``"cosplay"`` factory).

    Args:
        game: the harness game key.
        seed: the seat's policy seed (sampling seeds derive from it).
        llm: backend spec (see the module docstring).
        base_url: server URL for ``openai:MODEL`` (else the environment variables).
        api_key: key for the server (else the environment variables).
        backend_options: more keywords for the backend (timeouts, concurrency...).
        switch: switching thresholds, as a table of :class:`SwitchConfig` fields.
        **options: :class:`SkillAgent` keywords (``bank``, ``skills``, ``use_adapters``,
            ``intention``, ``constrained``, ``top_k``, ``temperature``, ``max_tokens``...).
    """
    backend = shared_backend(
        llm, base_url=base_url, api_key=api_key, backend_options=backend_options
    )
    config = (
        switch
        if isinstance(switch, SwitchConfig) or switch is None
        else SwitchConfig(**dict(switch))
    )
    return SkillAgent(backend, game, seed=seed, switch=config, **options)
