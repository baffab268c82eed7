"""The two kinds of entry in a suite file, agents and games, and how each is read.

An agent entry is an agent under test with its row label and optional budget; a game entry
is a game's seeds, step cap and (multi-player) seat plan and opponents, an
:class:`~cosplay_agents.harness.opponents.OpponentSpec` read like an agent entry (same option
checks). Their tables are validated first as pydantic models
(:mod:`~cosplay_agents.harness.suite.schema`: unknown keys, missing names, types and bounds);
the checks a schema cannot make (registered names, each agent's own option check, game names,
env keywords against the env's constructor, secrets) follow here, with errors of the same
``key: message`` form (``agents[2].options.llm: ...``).
:mod:`cosplay_agents.harness.suite.load` combines the entries into a
:class:`~cosplay_agents.harness.suite.load.Suite`.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import gymnasium as gym

from cosplay_agents.harness.agents import (
    OptionError,
    agent_games,
    check_agent_name,
    check_agent_options,
)
from cosplay_agents.harness.games import GameSpec, env_constructor, game_spec
from cosplay_agents.harness.opponents import DEFAULT_OPPONENT, OpponentSpec
from cosplay_agents.harness.secrets import find_secret, looks_secret
from cosplay_agents.harness.suite.fields import (
    fail,
    read_game,
    read_seed_range,
    read_str,
    read_table,
    validate,
)
from cosplay_agents.harness.suite.schema import (
    GAME_KEYS,
    AgentItem,
    AgentTable,
    GameTable,
    OpponentItem,
    OpponentTable,
)

__all__ = [
    "GAME_KEYS",
    "AgentEntry",
    "GameEntry",
    "agent_entry",
    "agent_label",
    "default_cap",
    "game_entry",
    "opponent_spec",
    "parse_agent",
    "parse_game",
    "parse_opponent",
    "read_agent_name",
    "read_agent_options",
    "read_env_kwargs",
    "read_label",
]

#: Why a key is refused anywhere in a suite: suites are shared and options are recorded.
NO_KEYS = (
    "keys are never taken from a suite or the command line (options are written into every "
    "record); set api_key_env to the name of the environment variable holding it"
)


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
    return agent_entry(validate(AgentItem, raw, key), key)


def agent_entry(item: str | AgentTable, key: str) -> AgentEntry:
    """The :class:`AgentEntry` of a validated ``agents`` item: names, options, label checked."""
    if isinstance(item, str):
        name = read_agent_name(item, key)
        return AgentEntry(name=name, label=agent_label(name))
    name = read_agent_name(item.name, f"{key}.name")
    games = None
    if item.games is not None:
        games = tuple(read_game(g, f"{key}.games[{i}]") for i, g in enumerate(item.games))
    options = read_agent_options(name, item.options, f"{key}.options")
    if item.label is not None:
        label = read_label(item.label, f"{key}.label")
    else:
        label = agent_label(name, episodes=item.episodes, max_steps=item.max_steps)
    entry = AgentEntry(
        name=name,
        label=label,
        options=options,
        episodes=item.episodes,
        games=games,
        max_steps=item.max_steps,
    )
    return playable_games(entry, f"{key}.games")


def playable_games(entry: AgentEntry, key: str) -> AgentEntry:
    """``entry`` restricted to the games its options can play (``agent_games``), if any.

    An entry without ``games`` gets those games; one that lists another game is refused at
    ``key``, since its episodes there could only fail.
    """
    only = agent_games(entry.name, entry.options)
    if only is None:
        return entry
    if entry.games is None:
        return dataclasses.replace(entry, games=tuple(only))
    others = [g for g in entry.games if g not in only]
    if others:
        raise fail(
            key,
            f"agent {entry.label!r} can play only {', '.join(only)} with these options "
            f"(not {', '.join(others)})",
        )
    return entry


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
    return opponent_spec(validate(OpponentItem, raw, key), key)


def opponent_spec(item: str | OpponentTable, key: str) -> OpponentSpec:
    """The :class:`OpponentSpec` of a validated ``opponents`` value found at ``key``."""
    if isinstance(item, str):
        return OpponentSpec(read_agent_name(item, key))
    name = read_agent_name(item.name, f"{key}.name")
    options = read_agent_options(name, item.options, f"{key}.options")
    label = read_label(item.label, f"{key}.label") if item.label is not None else ""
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
    return game_entry(raw_key, validate(GameTable, raw, where), default_opponents)


def game_entry(
    raw_key: str, table: GameTable, default_opponents: OpponentSpec = DEFAULT_OPPONENT
) -> GameEntry:
    """The :class:`GameEntry` of a validated ``[games.KEY]`` table."""
    where = f"games.{raw_key}"
    key = read_game(raw_key, where)
    spec = game_spec(key)
    if table.seeds is not None and (table.seed_start is not None or table.episodes is not None):
        raise fail(f"{where}.seeds", "give either seeds or episodes/seed_start, not both")
    if table.seeds is not None:
        seeds = tuple(table.seeds)
    else:
        start, episodes = table.seed_start or 0, table.episodes or 1
        seeds = read_seed_range(start, episodes, f"{where}.seed_start", f"{where}.episodes")
    seats = None
    if table.seats is not None:
        if not spec.multiplayer:
            raise fail(f"{where}.seats", f"{key} is single-player; seats apply to avalon/diplomacy")
        if any(s not in spec.seats for s in table.seats):
            raise fail(f"{where}.seats", f"must be a non-empty list of {list(spec.seats)}")
        seats = tuple(table.seats)
    if table.opponents is not None and not spec.multiplayer:
        raise fail(f"{where}.opponents", f"{key} is single-player; it has no opponents")
    opponents = default_opponents if spec.multiplayer else DEFAULT_OPPONENT
    if table.opponents is not None:
        opponents = opponent_spec(table.opponents, f"{where}.opponents")
    return GameEntry(
        game=key,
        seeds=seeds,
        max_steps=table.max_steps,
        opponents=opponents,
        seats=seats,
        env_kwargs=read_env_kwargs(spec, table.env_kwargs, f"{where}.env_kwargs"),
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


def agent_label(
    name: str, *, llm: str | None = None, episodes: int | None = None, max_steps: int | None = None
) -> str:
    """The row label of agent ``name``, built from its fields.

    ``name`` alone, or with its notes in brackets: the backend ``--llm`` moved it to and its
    reduced budget (``"cosplay (openai:m; reduced: 1 episode, 10 steps)"``). Every label the
    suite composes comes from here, so no code has to cut a field back out of a label: a row
    run on another model, or on a smaller budget, must never pass for the suite's own or a
    full-budget one in the tables.
    """
    notes = [] if llm is None else [llm]
    budget = _budget_note(episodes, max_steps)
    if budget:
        notes.append(budget)
    return f"{name} ({'; '.join(notes)})" if notes else name


def _budget_note(episodes: int | None, max_steps: int | None) -> str:
    """``"reduced: 1 episode, 10 steps"`` for an agent's own budget; ``""`` for the full one."""
    parts = []
    if episodes is not None:
        parts.append(f"{episodes} episode{'s' if episodes != 1 else ''}")
    if max_steps is not None:
        parts.append(f"{max_steps} steps")
    return f"reduced: {', '.join(parts)}" if parts else ""


@cache
def default_cap(env_id: str) -> int | None:
    """The registered ``max_episode_steps`` of a Gymnasium id (the paper's step cap)."""
    try:
        return gym.spec(env_id).max_episode_steps
    except Exception:  # an id whose extra is missing: the game is skipped anyway
        return None
