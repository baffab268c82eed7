"""The two kinds of entry in a suite file, agents and games, and how each is read.

An agent entry is an agent under test with its row label and optional budget; a game entry
is a game's seeds, step cap and (multi-player) seat plan and opponents, an
:class:`~cosplay_agents.harness.opponents.OpponentSpec` read like an agent entry (same option
checks). :mod:`cosplay_agents.harness.suite` combines them into a
:class:`~cosplay_agents.harness.suite.Suite`. Every value is read with
:mod:`cosplay_agents.harness.suite_fields`, so errors start with the key
(``agents[2].max_steps: ...``).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import gymnasium as gym

from cosplay_agents.harness.agents import OptionError, check_agent_name, check_agent_options
from cosplay_agents.harness.games import GameSpec, env_constructor, game_spec
from cosplay_agents.harness.opponents import DEFAULT_OPPONENT, OpponentSpec
from cosplay_agents.harness.secrets import find_secret, looks_secret
from cosplay_agents.harness.suite_fields import (
    MAX_EPISODES,
    MAX_STEPS,
    check_keys,
    fail,
    read_game,
    read_int,
    read_seed_range,
    read_seeds,
    read_str,
    read_table,
)

__all__ = [
    "GAME_KEYS",
    "AgentEntry",
    "GameEntry",
    "budget_label",
    "default_cap",
    "parse_agent",
    "parse_game",
    "parse_opponent",
    "read_agent_name",
    "read_agent_options",
    "read_env_kwargs",
    "read_label",
]

AGENT_KEYS = {"name", "label", "episodes", "max_steps", "options", "games"}
OPPONENT_KEYS = {"name", "label", "options"}
#: Why a key is refused anywhere in a suite: suites are shared and options are recorded.
NO_KEYS = (
    "keys are never taken from a suite or the command line (options are written into every "
    "record); set api_key_env to the name of the environment variable holding it"
)
GAME_KEYS = {"episodes", "seeds", "seed_start", "max_steps", "opponents", "seats", "env_kwargs"}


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


def parse_agent(raw: Any, key: str) -> AgentEntry:
    """Validate one ``agents`` item (a name or a table) found at ``key``."""
    if isinstance(raw, str):
        return AgentEntry(name=read_agent_name(raw, key), label=raw)
    table = read_table(raw, key)
    check_keys(table, AGENT_KEYS, key)
    if "name" not in table:
        raise fail(f"{key}.name", "is required")
    name = read_agent_name(table["name"], f"{key}.name")
    games = table.get("games")
    if games is not None:
        if not isinstance(games, list):
            raise fail(f"{key}.games", "must be a list of game keys")
        games = tuple(read_game(g, f"{key}.games") for g in games)
    episodes = table.get("episodes")
    episodes = (
        read_int(episodes, f"{key}.episodes", 1, MAX_EPISODES) if episodes is not None else None
    )
    max_steps = table.get("max_steps")
    if max_steps is not None:
        max_steps = read_int(max_steps, f"{key}.max_steps", 1, MAX_STEPS)
    options = read_agent_options(name, table.get("options", {}), f"{key}.options")
    if "label" in table:
        label = read_label(table["label"], f"{key}.label")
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


def read_agent_options(name: str, raw: Any, key: str) -> dict[str, Any]:
    """Agent ``name``'s options table found at ``key``, checked by the agent's own check.

    Agents under test and opponents share it, so a typo in either fails the suite load with
    the same message, naming the option (``games.avalon.opponents.options.temprature``).
    """
    options = read_table(raw, key)
    try:
        check_agent_options(name, options)
    except OptionError as exc:
        raise fail(f"{key}.{exc.key}", exc.message) from None
    found = find_secret(options)  # after the agent's check, whose own message may be sharper
    if found is not None:
        raise fail(f"{key}.{found[0]}", f"{found[1]}; {NO_KEYS}")
    return options


def read_agent_name(raw: Any, key: str) -> str:
    """An agent name found at ``key``: registered, or an importable ``module:Class``."""
    name = read_str(raw, key)
    try:
        check_agent_name(name)
    except ValueError as exc:
        raise fail(key, str(exc)) from None
    return name


def read_label(raw: Any, key: str) -> str:
    """A row label found at ``key`` (labels are written into records: no key in one)."""
    label = read_str(raw, key)
    why = looks_secret(label)
    if why is not None:
        raise fail(key, f"{why}; labels are written into every record")
    return label


def parse_opponent(raw: Any, key: str) -> OpponentSpec:
    """Validate an ``opponents`` value found at ``key``: an agent name or a table.

    The table has an agent entry's identity keys (``name``, ``label``, ``options``); a budget
    (``episodes``, ``max_steps``, ``games``) belongs to the agent under test, not to the
    seats around it, and is refused.
    """
    if isinstance(raw, str):
        return OpponentSpec(read_agent_name(raw, key))
    table = read_table(raw, key)
    check_keys(table, OPPONENT_KEYS, key)
    if "name" not in table:
        raise fail(f"{key}.name", "is required")
    name = read_agent_name(table["name"], f"{key}.name")
    options = read_agent_options(name, table.get("options", {}), f"{key}.options")
    label = read_label(table["label"], f"{key}.label") if "label" in table else ""
    return OpponentSpec(name, options, label)


@dataclass(frozen=True)
class GameEntry:
    """One game of a suite: seeds, optional step cap, and (multi-player) the seat plan.

    ``opponents`` also takes an agent name (the shorthand), turned into an
    :class:`OpponentSpec`, so code written when it was a string keeps working.
    """

    game: str
    seeds: tuple[int, ...]
    max_steps: int | None = None
    opponents: OpponentSpec = DEFAULT_OPPONENT
    seats: tuple[str, ...] | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "opponents", OpponentSpec.of(self.opponents))


def parse_game(
    raw_key: str, raw: Any, default_opponents: OpponentSpec = DEFAULT_OPPONENT
) -> GameEntry:
    """Validate one ``[games.KEY]`` table (any game name the game table accepts as KEY).

    ``default_opponents`` (the suite's top-level ``opponents``) fills a multi-player game
    that names none.
    """
    where = f"games.{raw_key}"
    key = read_game(raw_key, where)
    spec = game_spec(key)
    table = read_table(raw, where)
    check_keys(table, GAME_KEYS, where)
    if "seeds" in table and ("seed_start" in table or "episodes" in table):
        raise fail(f"{where}.seeds", "give either seeds or episodes/seed_start, not both")
    if "seeds" in table:
        seeds = read_seeds(table["seeds"], f"{where}.seeds")
    else:
        seeds = read_seed_range(
            table.get("seed_start", 0),
            table.get("episodes", 1),
            f"{where}.seed_start",
            f"{where}.episodes",
        )
    seats = table.get("seats")
    if seats is not None:
        if not spec.multiplayer:
            raise fail(f"{where}.seats", f"{key} is single-player; seats apply to avalon/diplomacy")
        if not isinstance(seats, list) or not seats or any(s not in spec.seats for s in seats):
            raise fail(f"{where}.seats", f"must be a non-empty list of {list(spec.seats)}")
        seats = tuple(seats)
    if "opponents" in table and not spec.multiplayer:
        raise fail(f"{where}.opponents", f"{key} is single-player; it has no opponents")
    max_steps = table.get("max_steps")
    opponents = default_opponents if spec.multiplayer else DEFAULT_OPPONENT
    if "opponents" in table:
        opponents = parse_opponent(table["opponents"], f"{where}.opponents")
    return GameEntry(
        game=key,
        seeds=seeds,
        max_steps=read_int(max_steps, f"{where}.max_steps", 1, MAX_STEPS)
        if max_steps is not None
        else None,
        opponents=opponents,
        seats=seats,
        env_kwargs=read_env_kwargs(spec, table.get("env_kwargs", {}), f"{where}.env_kwargs"),
    )


def read_env_kwargs(spec: GameSpec, raw: Any, key: str) -> dict[str, Any]:
    """The ``env_kwargs`` table found at ``key``, bound to the env's constructor.

    A keyword the env does not take fails at load, naming it and listing what the env takes,
    instead of failing every episode of the game at build time. A game whose package is
    missing here is skipped at run time anyway, so its keywords are not checked.
    """
    kwargs = read_table(raw, key)
    found = find_secret(kwargs)
    if found is not None:
        raise fail(f"{key}.{found[0]}", f"{found[1]}; env keywords are written into every record")
    if spec.kind == "gym" and "max_episode_steps" in kwargs:
        raise fail(f"{key}.max_episode_steps", "set the step cap with max_steps")
    constructor = env_constructor(spec)
    if constructor is None:
        return kwargs
    try:
        signature = inspect.signature(constructor)
    except (TypeError, ValueError):
        return kwargs
    params = {
        n: p
        for n, p in signature.parameters.items()
        if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and n != "self"
    }
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in signature.parameters.values()):
        return kwargs
    for name in kwargs:
        if name not in params:
            accepted = ", ".join(params) or "none"
            raise fail(f"{key}.{name}", f"{spec.key} takes no such keyword (accepted: {accepted})")
    return kwargs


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
    try:
        return gym.spec(env_id).max_episode_steps
    except Exception:  # an id whose extra is missing: the game is skipped anyway
        return None
