"""Agent names the harness understands, and how a policy is built for one seat of one episode.

A suite names agents by string (``"random"``, ``"scripted"``, ``"cosplay"``). Each name maps
to a factory ``factory(game, seed, **options) -> Policy``; other packages add theirs with
:func:`register_agent`, so the harness never grows an if/elif chain. A
``"package.module:Class"`` string also works as an agent name: the class is built as
``Class(seed=seed, **options)``.

A registration may also bring a ``check(options)`` that validates an options table when the
suite is loaded (raising :class:`OptionError` naming the option), and an
``available(options)`` that says why the agent cannot run here (a missing extra), so a suite
fails on a typo before any episode runs and an agent without its extra is skipped loudly
instead of failing every episode. An awaitable ``preflight(options)`` checks what the agent
depends on outside this process (a model server) before the run's first episode, raising
with one clear message, or returns a line saying what it found. ``games(options)`` names the
only games an agent with those options can play (a trained checkpoint's game), or None: the
suite then plays it on those alone, and refuses an entry that lists another.

``"cosplay"`` is the LLM decision agent (:mod:`cosplay_agents.decision`); it is registered
here lazily: nothing of it (and no torch) is imported until a cosplay agent is checked or built.
"""

from __future__ import annotations

import hashlib
import inspect
from collections.abc import Awaitable, Callable, Iterable, Mapping
from importlib import import_module
from typing import Any

from cosplay_agents.baselines import make_baseline
from cosplay_agents.core.policy import Policy
from cosplay_agents.decision.factory import (
    check_cosplay_options,
    cosplay_availability,
    cosplay_games,
    make_cosplay_agent,
    preflight_cosplay,
)

__all__ = [
    "AgentFactory",
    "OptionError",
    "agent_availability",
    "agent_games",
    "agent_names",
    "agent_preflight",
    "check_agent_name",
    "check_agent_options",
    "derive_seed",
    "install_factories",
    "make_agent",
    "register_agent",
    "registered_factories",
]

#: ``factory(game, seed, **options) -> Policy``; ``game`` is a harness game key.
AgentFactory = Callable[..., Policy]

#: ``check(options)``: raises :class:`OptionError` for an invalid options table.
OptionCheck = Callable[[Mapping[str, Any]], None]
#: ``available(options)``: ``None`` when the agent can run here, else the reason.
Availability = Callable[[Mapping[str, Any]], "str | None"]
#: ``preflight(options)``: raises when a run cannot work; else what it found, or ``None``.
Preflight = Callable[[Mapping[str, Any]], Awaitable["str | None"]]
#: ``games(options)``: the only game keys the agent can play with ``options``, or ``None``.
GamesHook = Callable[[Mapping[str, Any]], "tuple[str, ...] | None"]

_REGISTRY: dict[str, AgentFactory] = {}
_CHECKS: dict[str, OptionCheck] = {}
_AVAILABLE: dict[str, Availability] = {}
_PREFLIGHTS: dict[str, Preflight] = {}
_GAMES: dict[str, GamesHook] = {}


class OptionError(ValueError):
    """An agent option is invalid; ``key`` names it (the suite prefixes its own path)."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}")
        self.key = key
        self.message = message


def register_agent(
    name: str,
    factory: AgentFactory,
    *,
    replace: bool = False,
    check: OptionCheck | None = None,
    available: Availability | None = None,
    preflight: Preflight | None = None,
    games: GamesHook | None = None,
) -> None:
    """Make ``name`` usable in suites and on the command line.

    Args:
        name: the agent name.
        factory: ``factory(game, seed, **options) -> Policy``.
        replace: allow overriding an existing registration.
        check: validates an options table at suite load time (see the module docstring).
        available: why the agent cannot run here, or None (see the module docstring).
        preflight: checks the agent's server before a run (see the module docstring).
        games: the games the agent can play with given options (see the module docstring).

    Raises:
        ValueError: ``name`` is taken and ``replace`` is false (two packages silently
            fighting over a name would make results unattributable).
    """
    if not name or ":" in name:
        raise ValueError(f"agent name {name!r} must be non-empty and contain no ':'")
    if name in _REGISTRY and not replace:
        raise ValueError(f"agent {name!r} is already registered; pass replace=True to override")
    _REGISTRY[name] = factory
    hooks: tuple[tuple[dict[str, Any], Any], ...] = (
        (_CHECKS, check), (_AVAILABLE, available), (_PREFLIGHTS, preflight), (_GAMES, games),
    )  # fmt: skip
    for table, hook in hooks:
        table.pop(name, None)
        if hook is not None:
            table[name] = hook


def registered_factories(names: Iterable[str]) -> dict[str, AgentFactory]:
    """The factories registered under ``names`` (a ``module:Class`` name has none).

    What another process needs to build these agents: an agent registered at run time by the
    caller's own code (a benchmark's latency policy) exists only in this process's registry,
    so the Ray executor ships the factories to its workers (:func:`install_factories`).
    """
    return {name: _REGISTRY[name] for name in dict.fromkeys(names) if name in _REGISTRY}


def install_factories(factories: Mapping[str, AgentFactory]) -> None:
    """Register ``factories`` in this process, replacing any of the same name (a worker's start).

    Only the factory travels: option checks, availability and preflights run where the suite
    is loaded, before any episode is sent anywhere.
    """
    _REGISTRY.update(factories)


def check_agent_name(name: str) -> None:
    """Refuse a name that is neither registered nor an importable ``module:Class``.

    Called at suite load, so a typo fails before any episode runs instead of failing each one.

    Raises:
        ValueError: the message names the agent and lists the accepted names.
    """
    if name not in _REGISTRY:
        _builder(name)


def check_agent_options(name: str, options: Mapping[str, Any]) -> None:
    """Validate ``options`` for agent ``name``: its own check, else its factory's signature.

    An agent registered with a ``check`` is validated by it; any other (a registration
    without one, a ``module:Class``) has its options bound to the signature it will be called
    with (``factory(game, seed, **options)`` / ``Class(seed=seed, **options)``), so an option
    it does not take, or a required one missing, fails at load.

    Raises:
        OptionError: an option is invalid; its ``key`` names the option.
        ValueError: ``name`` is not an agent (see :func:`check_agent_name`).
    """
    check = _CHECKS.get(name)
    if check is not None:
        check(options)
        return
    if name in _REGISTRY:
        _bind(name, _REGISTRY[name], ("2048", 0), {}, options)
    else:
        _bind(name, _builder(name), (), {"seed": 0}, options)


def _bind(
    name: str,
    factory: Callable[..., Any],
    args: tuple[Any, ...],
    fixed: Mapping[str, Any],
    options: Mapping[str, Any],
) -> None:
    """Bind ``options`` to ``factory``'s signature as it will be called; OptionError if not."""
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):  # a builtin without a signature: nothing to check
        return
    params = signature.parameters
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    accepted = [
        n
        for n, p in params.items()
        if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and n not in fixed
    ][len(args) :]
    for key in options:
        if not takes_any and key not in accepted:
            takes = ", ".join(accepted) or "no options"
            raise OptionError(key, f"agent {name!r} does not take this option (it takes: {takes})")
    try:
        signature.bind(*args, **fixed, **options)
    except TypeError as exc:
        raise OptionError("options", f"agent {name!r}: {exc}") from None


def _builder(name: str) -> Callable[..., Any]:
    """The class (or callable) a ``module:Class`` agent name stands for."""
    if ":" not in name:
        accepted = ", ".join(agent_names())
        raise ValueError(f"unknown agent {name!r}; accepted: {accepted}, or 'package.module:Class'")
    module_name, _, attr = name.partition(":")
    try:
        builder = getattr(import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"agent {name!r}: cannot import {attr!r} from {module_name!r}") from exc
    if not callable(builder):
        raise ValueError(f"agent {name!r}: {attr!r} in {module_name!r} is not a class")
    return builder


def agent_availability(name: str, options: Mapping[str, Any]) -> str | None:
    """``None`` when agent ``name`` can run here with ``options``, else the reason."""
    available = _AVAILABLE.get(name)
    return available(options) if available is not None else None


def agent_games(name: str, options: Mapping[str, Any]) -> tuple[str, ...] | None:
    """The only games agent ``name`` can play with ``options`` (checked options), or None."""
    games = _GAMES.get(name)
    return games(options) if games is not None else None


async def agent_preflight(name: str, options: Mapping[str, Any]) -> str | None:
    """Run agent ``name``'s preflight with ``options`` (None: it has none, or found nothing).

    Raises:
        Exception: whatever the preflight raises (cosplay: ``PreflightError``).
    """
    preflight = _PREFLIGHTS.get(name)
    return await preflight(options) if preflight is not None else None


def agent_names() -> list[str]:
    """Registered agent names, sorted."""
    return sorted(_REGISTRY)


def _baseline(name: str) -> AgentFactory:
    def factory(game: str, seed: int | None = None, **options: Any) -> Policy:
        if options:
            raise ValueError(f"agent {name!r} takes no options, got {sorted(options)}")
        return make_baseline(name, game, seed)

    return factory


def _no_options(name: str) -> OptionCheck:
    """The load-time check of an agent that takes no options (the baselines).

    Without it an option given to ``random`` (say ``--opponent-llm`` with the scripted
    opponents) would only fail once per episode, at build time, instead of at load.
    """

    def check(options: Mapping[str, Any]) -> None:
        for key in options:
            raise OptionError(key, f"agent {name!r} takes no options")

    return check


def _cosplay(game: str, seed: int | None = None, **options: Any) -> Policy:
    return make_cosplay_agent(game, seed, **options)


def _cosplay_check(options: Mapping[str, Any]) -> None:
    try:
        check_cosplay_options(options)
    except ValueError as exc:
        key = getattr(exc, "key", None)
        if isinstance(exc, OptionError) or key is None:
            raise
        raise OptionError(key, getattr(exc, "message", str(exc))) from None


def _cosplay_available(options: Mapping[str, Any]) -> str | None:
    return cosplay_availability(options)


register_agent("random", _baseline("random"), check=_no_options("random"))
register_agent("scripted", _baseline("scripted"), check=_no_options("scripted"))


async def _cosplay_preflight(options: Mapping[str, Any]) -> str | None:
    report = await preflight_cosplay(options)
    return report.summary() if report is not None else None


register_agent(
    "cosplay",
    _cosplay,
    check=_cosplay_check,
    available=_cosplay_available,
    preflight=_cosplay_preflight,
    games=cosplay_games,
)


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
    return _builder(name)(seed=seed, **kwargs)


def derive_seed(*parts: object) -> int:
    """A 31-bit seed derived from ``parts`` (stable across processes, unlike ``hash``).

    Used for policy seeds (episode seed + seat), so two seats of one game and one seat of two
    games never share a random stream.
    """
    digest = hashlib.sha256("\x1f".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(digest[:4], "big") & 0x7FFFFFFF
