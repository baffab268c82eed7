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
    "MAX_CONCURRENCY",
    "MAX_EPISODES",
    "MAX_SEED",
    "MAX_STEPS",
    "SuiteError",
    "check_keys",
    "fail",
    "read_game",
    "read_int",
    "read_str",
    "read_seed_range",
    "read_seeds",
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


#: Upper bounds of a suite's numbers. Far above any real protocol (the paper runs 16 episodes
#: per game), they turn a typo such as ``episodes = 100000000000`` into an error naming the key
#: instead of a ``MemoryError`` or a run that never ends.
MAX_EPISODES = 100_000
#: Seeds are 32-bit, the range every env's generator and the harness's derivation accept.
MAX_SEED = 2**32 - 1
#: The harness's hard ceiling on decisions per episode (``episode.MAX_DECISIONS``).
MAX_STEPS = 100_000
#: Episodes in flight.
MAX_CONCURRENCY = 4096


def read_int(value: Any, key: str, minimum: int = 0, maximum: int | None = None) -> int:
    """``value`` as an integer in ``[minimum, maximum]`` (a bool is not an integer here)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        bound = f"an integer >= {minimum}" if maximum is None else _range(minimum, maximum)
        raise fail(key, f"must be {bound}, got {_show(value)}")
    if maximum is not None and value > maximum:
        raise fail(key, f"must be {_range(minimum, maximum)}, got {_show(value)}")
    return value


def _range(minimum: int, maximum: int) -> str:
    return f"an integer from {minimum} to {maximum:_}"


def _show(value: Any) -> str:
    """``repr(value)``, shortened: a 5,000-digit number is not worth echoing in full."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**30 else "a huge integer"
    return text if len(text) <= 80 else text[:77] + "..."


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


def read_seeds(values: Any, key: str) -> tuple[int, ...]:
    """A non-empty list of distinct seeds (each from 0 to :data:`MAX_SEED`), in order."""
    if not isinstance(values, list | tuple) or not values:
        raise fail(key, "must be a non-empty list of integers")
    if len(values) > MAX_EPISODES:
        raise fail(key, f"at most {MAX_EPISODES:_} seeds, got {len(values):_}")
    seeds = tuple(read_int(s, key, 0, MAX_SEED) for s in values)
    seen: set[int] = set()
    for seed in seeds:
        if seed in seen:
            raise fail(key, f"seeds must be distinct; {seed} appears twice")
        seen.add(seed)
    return seeds


def read_seed_range(
    start: Any, episodes: Any, start_key: str, episodes_key: str
) -> tuple[int, ...]:
    """``range(start, start + episodes)`` after checking both (each error names its key)."""
    n = read_int(episodes, episodes_key, 1, MAX_EPISODES)
    first = read_int(start, start_key, 0, MAX_SEED)
    if first + n - 1 > MAX_SEED:
        raise fail(start_key, f"the last seed ({first} + {n} - 1) must be <= {MAX_SEED}")
    return tuple(range(first, first + n))
