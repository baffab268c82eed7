"""Agent names the harness understands, and how a policy is built for one seat of one episode.

A suite names agents by string (``"random"``, ``"scripted"``, later ``"cosplay"``). Each name
maps to a factory ``factory(game, seed, **options) -> Policy``; other packages add theirs with
:func:`register_agent` (the LLM decision agent registers ``"cosplay"`` that way), so the harness
never grows an if/elif chain. A ``"package.module:Class"`` string also works as an agent name:
the class is built as ``Class(seed=seed, **options)``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping
from importlib import import_module
from typing import Any

from cosplay_agents.policy import Policy

__all__ = [
    "AgentFactory",
    "agent_names",
    "derive_seed",
    "make_agent",
    "register_agent",
]

#: ``factory(game, seed, **options) -> Policy``; ``game`` is a harness game key.
AgentFactory = Callable[..., Policy]

_REGISTRY: dict[str, AgentFactory] = {}


def register_agent(name: str, factory: AgentFactory, *, replace: bool = False) -> None:
    """Make ``name`` usable in suites and on the command line.

    Raises:
        ValueError: ``name`` is taken and ``replace`` is false (two packages silently
            fighting over a name would make results unattributable).
    """
    if not name or ":" in name:
        raise ValueError(f"agent name {name!r} must be non-empty and contain no ':'")
    if name in _REGISTRY and not replace:
        raise ValueError(f"agent {name!r} is already registered; pass replace=True to override")
    _REGISTRY[name] = factory


def agent_names() -> list[str]:
    """Registered agent names, sorted."""
    return sorted(_REGISTRY)


def _baseline(name: str) -> AgentFactory:
    def factory(game: str, seed: int | None = None, **options: Any) -> Policy:
        from cosplay_agents.baselines import make_baseline

        if options:
            raise ValueError(f"agent {name!r} takes no options, got {sorted(options)}")
        return make_baseline(name, game, seed)

    return factory


register_agent("random", _baseline("random"))
register_agent("scripted", _baseline("scripted"))


def make_agent(
    name: str, game: str, seed: int | None, options: Mapping[str, Any] | None = None
) -> Policy:
    """Build a fresh policy for one seat of one episode.

    Raises:
        ValueError: the name is neither registered nor an importable ``module:Class``.
    """
    kwargs = dict(options or {})
    if name in _REGISTRY:
        return _REGISTRY[name](game, seed, **kwargs)
    if ":" in name:
        module_name, _, attr = name.partition(":")
        try:
            cls = getattr(import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(
                f"agent {name!r}: cannot import {attr!r} from {module_name!r}"
            ) from exc
        return cls(seed=seed, **kwargs)
    accepted = ", ".join(agent_names())
    raise ValueError(f"unknown agent {name!r}; accepted: {accepted}, or 'package.module:Class'")


def derive_seed(*parts: object) -> int:
    """A 31-bit seed derived from ``parts`` (stable across processes, unlike ``hash``).

    Used for policy seeds (episode seed + seat), so two seats of one game and one seat of two
    games never share a random stream.
    """
    digest = hashlib.sha256("\x1f".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(digest[:4], "big") & 0x7FFFFFFF
