"""The pieces of a suite file that are not games: validation helpers and agent entries.

Split from :mod:`cosplay_agents.harness.suite` to keep each module readable; everything here
is re-exported there. Errors start with the key (``agents[2].max_steps: ...``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import gymnasium as gym

from cosplay_agents.harness.agents import OptionError, check_agent_options
from cosplay_agents.harness.games import game_spec

__all__ = ["AgentEntry", "SuiteError", "budget_label", "parse_agent"]

AGENT_KEYS = {"name", "label", "episodes", "max_steps", "options", "games"}


class SuiteError(ValueError):
    """A suite file or override is invalid; the message starts with the offending key."""


def _fail(key: str, message: str) -> SuiteError:
    return SuiteError(f"{key}: {message}")


def _check_keys(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    for key in table:
        if key not in allowed:
            path = f"{where}.{key}" if where else key
            raise _fail(path, f"unknown key (accepted: {', '.join(sorted(allowed))})")


def _int(value: Any, key: str, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise _fail(key, f"must be an integer >= {minimum}, got {value!r}")
    return value


def _str(value: Any, key: str) -> str:
    if not isinstance(value, str) or not value:
        raise _fail(key, f"must be a non-empty string, got {value!r}")
    return value


def _table(value: Any, key: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(key, f"must be a table, got {type(value).__name__}")
    return dict(value)


@dataclass(frozen=True)
class AgentEntry:
    """An agent under test: a registered name (or ``module:Class``) plus its row label.

    ``episodes``, ``max_steps`` and ``games`` give the agent a budget of its own (an LLM
    agent on CPU runs fewer, shorter episodes than the baselines); the label says so, since
    its row is then not comparable with full-budget rows.
    """

    name: str
    label: str
    options: dict[str, Any] = field(default_factory=dict)
    episodes: int | None = None
    games: tuple[str, ...] | None = None
    max_steps: int | None = None

    def step_cap(self, game_cap: int | None, default_cap: int | None) -> int | None:
        """Return the agent's step cap in a game: the game's (or the env's), capped by ours.

        ``max_steps`` only ever lowers a cap, so a reduced budget never lengthens a game.
        """
        cap = game_cap if game_cap is not None else default_cap
        if self.max_steps is None:
            return game_cap
        return self.max_steps if cap is None else min(cap, self.max_steps)


def _game_key(raw: str, key: str) -> str:
    try:
        return game_spec(raw).key
    except ValueError as exc:
        raise _fail(key, str(exc)) from None


def parse_agent(raw: Any, key: str) -> AgentEntry:
    """Validate one ``agents`` item (a name or a table) found at ``key``."""
    if isinstance(raw, str):
        return AgentEntry(name=_str(raw, key), label=raw)
    table = _table(raw, key)
    _check_keys(table, AGENT_KEYS, key)
    if "name" not in table:
        raise _fail(f"{key}.name", "is required")
    name = _str(table["name"], f"{key}.name")
    games = table.get("games")
    if games is not None:
        if not isinstance(games, list):
            raise _fail(f"{key}.games", "must be a list of game keys")
        games = tuple(_game_key(g, f"{key}.games") for g in games)
    episodes = table.get("episodes")
    episodes = _int(episodes, f"{key}.episodes", 1) if episodes is not None else None
    max_steps = table.get("max_steps")
    max_steps = _int(max_steps, f"{key}.max_steps", 1) if max_steps is not None else None
    options = _table(table.get("options", {}), f"{key}.options")
    try:
        check_agent_options(name, options)
    except OptionError as exc:
        raise _fail(f"{key}.options.{exc.key}", exc.message) from None
    if "label" in table:
        label = _str(table["label"], f"{key}.label")
    else:
        label = budget_label(name, episodes, max_steps)
    return AgentEntry(
        name=name,
        label=label,
        options=options,
        episodes=episodes,
        games=games,
        max_steps=max_steps,
    )


def budget_label(name: str, episodes: int | None, max_steps: int | None) -> str:
    """``name``, or ``"name (reduced: 1 episode, 10 steps)"`` when the agent has a budget.

    A row run on a smaller budget must never pass for a full-budget one in the tables.
    """
    parts = []
    if episodes is not None:
        parts.append(f"{episodes} episode{'s' if episodes != 1 else ''}")
    if max_steps is not None:
        parts.append(f"{max_steps} steps")
    return f"{name} (reduced: {', '.join(parts)})" if parts else name


@cache
def default_cap(env_id: str) -> int | None:
    """The registered ``max_episode_steps`` of a Gymnasium id (the paper's step cap)."""
    import cosplay_envs  # noqa: F401  (registers the ids)

    try:
        return gym.spec(env_id).max_episode_steps
    except Exception:  # an id whose extra is missing: the game is skipped anyway
        return None
