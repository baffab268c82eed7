"""How a suite's TOML values are read: each check names the offending key when it fails.

Suites are edited by hand, so every error starts with the key (``games.avalon.opponents:
must be a non-empty string``) and says what is accepted; a ``KeyError`` from deep in a run
helps nobody. The suite and its entries (:mod:`~cosplay_agents.harness.suite`,
:mod:`~cosplay_agents.harness.suite_entries`) read every value through these functions.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from cosplay_agents.harness.games import game_spec

__all__ = [
    "SuiteError",
    "check_keys",
    "fail",
    "read_game",
    "read_int",
    "read_str",
    "read_table",
]


class SuiteError(ValueError):
    """A suite file or override is invalid; the message starts with the offending key."""


def fail(key: str, message: str) -> SuiteError:
    """The error for ``key``: ``"key: message"``."""
    return SuiteError(f"{key}: {message}")


def check_keys(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    """Refuse a key of ``table`` (found at ``where``) that is not in ``allowed``."""
    for key in table:
        if key not in allowed:
            path = f"{where}.{key}" if where else key
            raise fail(path, f"unknown key (accepted: {', '.join(sorted(allowed))})")


def read_int(value: Any, key: str, minimum: int = 0) -> int:
    """``value`` as an integer >= ``minimum`` (a bool is not an integer here)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise fail(key, f"must be an integer >= {minimum}, got {value!r}")
    return value


def read_str(value: Any, key: str) -> str:
    """``value`` as a non-empty string."""
    if not isinstance(value, str) or not value:
        raise fail(key, f"must be a non-empty string, got {value!r}")
    return value


def read_table(value: Any, key: str) -> dict[str, Any]:
    """``value`` as a table (a copy)."""
    if not isinstance(value, Mapping):
        raise fail(key, f"must be a table, got {type(value).__name__}")
    return dict(value)


def read_game(raw: str, key: str) -> str:
    """The game-table key of the game ``raw`` names (any accepted name)."""
    try:
        return game_spec(raw).key
    except ValueError as exc:
        raise fail(key, str(exc)) from None
