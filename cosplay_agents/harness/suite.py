"""Benchmark suites: agents x games x seeds, loaded from TOML and validated.

A suite file (see ``benchmarks/suites/*.toml`` and ``docs/harness.md``)::

    name = "smoke"
    agents = ["random", "scripted"]          # or [[agents]] tables: name, label, episodes, options
    concurrency = 8

    [games."2048"]
    episodes = 2                             # per seat in multi-player games
    seed_start = 0                           # or: seeds = [3, 5, 8]
    max_steps = 20                           # optional: override the paper's step cap

    [games.avalon]
    episodes = 1
    opponents = "scripted"                   # who fills the other seats
    seats = ["player_0", "player_1"]         # optional: seats the agent under test takes

Every error names the offending key (``games.avalon.opponents``), because suites are edited
by hand and a ``KeyError`` from deep in a run helps nobody.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cosplay_agents.harness.agents import derive_seed
from cosplay_agents.harness.games import game_spec

__all__ = [
    "SUITES_DIR",
    "AgentEntry",
    "EpisodeSpec",
    "GameEntry",
    "Suite",
    "SuiteError",
    "load_suite",
    "parse_suite",
]

#: Where the named presets (smoke, default, paper) live in a source checkout.
SUITES_DIR = Path(__file__).resolve().parents[2] / "benchmarks" / "suites"

_TOP_KEYS = {"name", "description", "agents", "games", "concurrency", "trajectories"}
_AGENT_KEYS = {"name", "label", "episodes", "options", "games"}
_GAME_KEYS = {"episodes", "seeds", "seed_start", "max_steps", "opponents", "seats", "env_kwargs"}
_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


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
    """An agent under test: a registered name (or ``module:Class``) plus its row label."""

    name: str
    label: str
    options: dict[str, Any] = field(default_factory=dict)
    episodes: int | None = None
    games: tuple[str, ...] | None = None


@dataclass(frozen=True)
class GameEntry:
    """One game of a suite: seeds, optional step cap, and (multi-player) the seat plan."""

    game: str
    seeds: tuple[int, ...]
    max_steps: int | None = None
    opponents: str = "scripted"
    seats: tuple[str, ...] | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that determines one episode; its id and fingerprint derive from it."""

    suite: str
    agent: str
    agent_name: str
    agent_options: dict[str, Any]
    game: str
    seat: str
    seed: int
    opponents: dict[str, str]
    max_steps: int | None
    env_kwargs: dict[str, Any]

    @property
    def episode_id(self) -> str:
        """Deterministic from (suite, agent, game, seat, seed): the resume key and file stem."""
        parts = (self.suite, self.agent, self.game, self.seat, f"s{self.seed}")
        return "--".join(_SAFE.sub("_", p) for p in parts)

    @property
    def policy_seed(self) -> int:
        """Seed of the seat's policy, derived from the episode seed and the seat."""
        return derive_seed(self.seed, self.seat)

    def fingerprint(self) -> str:
        """Hash of every field that changes the episode; a record with another one is stale."""
        payload = {
            "agent_name": self.agent_name,
            "agent_options": self.agent_options,
            "opponents": self.opponents,
            "max_steps": self.max_steps,
            "env_kwargs": self.env_kwargs,
            "seed": self.seed,
            "seat": self.seat,
            "game": self.game,
        }
        blob = json.dumps(payload, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


@dataclass(frozen=True)
class Suite:
    """A validated suite: agents x games x seeds plus run options."""

    name: str
    agents: tuple[AgentEntry, ...]
    games: tuple[GameEntry, ...]
    description: str = ""
    concurrency: int = 8
    trajectories: bool = True

    def episodes(self) -> Iterator[EpisodeSpec]:
        """Yield the episodes lazily, agent by agent, game by game, seat by seat, seed by seed.

        In multi-player games the agent under test takes each listed seat in turn and the
        other seats are filled by the game's ``opponents``.
        """
        for agent in self.agents:
            for entry in self.games:
                if agent.games is not None and entry.game not in agent.games:
                    continue
                spec = game_spec(entry.game)
                seeds = entry.seeds[: agent.episodes] if agent.episodes else entry.seeds
                seats = entry.seats or spec.seats
                for seat in seats:
                    others = {s: entry.opponents for s in spec.seats if s != seat}
                    for seed in seeds:
                        yield EpisodeSpec(
                            suite=self.name,
                            agent=agent.label,
                            agent_name=agent.name,
                            agent_options=agent.options,
                            game=entry.game,
                            seat=seat,
                            seed=seed,
                            opponents=others,
                            max_steps=entry.max_steps,
                            env_kwargs=entry.env_kwargs,
                        )

    def count(self) -> int:
        """Number of episodes, without materialising them."""
        return sum(1 for _ in self.episodes())

    def override(
        self,
        *,
        agents: list[str] | None = None,
        games: list[str] | None = None,
        episodes: int | None = None,
        seeds: list[int] | None = None,
        seed_start: int | None = None,
        concurrency: int | None = None,
        opponents: str | None = None,
        max_steps: int | None = None,
        trajectories: bool | None = None,
    ) -> Suite:
        """Apply command-line overrides; validated like the file, errors name the flag."""
        suite = self
        if agents is not None:
            entries = tuple(AgentEntry(name=_str(a, "--agents"), label=a) for a in agents)
            suite = replace(suite, agents=_unique_labels(entries, "--agents"))
        if games is not None:
            known = {g.game: g for g in suite.games}
            chosen = []
            for raw in games:
                key = _game_key(raw, "--games")
                chosen.append(known.get(key) or GameEntry(game=key, seeds=(0,)))
            suite = replace(suite, games=tuple(chosen))
        new_games = []
        for entry in suite.games:
            if seeds is not None:
                entry = replace(entry, seeds=tuple(_int(s, "--seeds") for s in seeds))
            if episodes is not None or seed_start is not None:
                n = _int(episodes, "--episodes", 1) if episodes is not None else len(entry.seeds)
                start = (
                    _int(seed_start, "--seed-start")
                    if seed_start is not None
                    else (entry.seeds[0] if entry.seeds else 0)
                )
                entry = replace(entry, seeds=tuple(range(start, start + n)))
            if opponents is not None:
                entry = replace(entry, opponents=_str(opponents, "--opponents"))
            if max_steps is not None:
                entry = replace(entry, max_steps=_int(max_steps, "--max-steps", 1))
            new_games.append(entry)
        suite = replace(suite, games=tuple(new_games))
        if concurrency is not None:
            suite = replace(suite, concurrency=_int(concurrency, "--concurrency", 1))
        if trajectories is not None:
            suite = replace(suite, trajectories=trajectories)
        return suite


def _game_key(raw: str, key: str) -> str:
    try:
        return game_spec(raw).key
    except ValueError as exc:
        raise _fail(key, str(exc)) from None


def _unique_labels(entries: tuple[AgentEntry, ...], key: str) -> tuple[AgentEntry, ...]:
    seen: set[str] = set()
    for entry in entries:
        if entry.label in seen:
            raise _fail(key, f"agent label {entry.label!r} appears twice; give each a label")
        seen.add(entry.label)
    return entries


def _parse_agent(raw: Any, key: str) -> AgentEntry:
    if isinstance(raw, str):
        return AgentEntry(name=_str(raw, key), label=raw)
    table = _table(raw, key)
    _check_keys(table, _AGENT_KEYS, key)
    if "name" not in table:
        raise _fail(f"{key}.name", "is required")
    name = _str(table["name"], f"{key}.name")
    games = table.get("games")
    if games is not None:
        if not isinstance(games, list):
            raise _fail(f"{key}.games", "must be a list of game keys")
        games = tuple(_game_key(g, f"{key}.games") for g in games)
    episodes = table.get("episodes")
    return AgentEntry(
        name=name,
        label=_str(table.get("label", name), f"{key}.label"),
        options=_table(table.get("options", {}), f"{key}.options"),
        episodes=_int(episodes, f"{key}.episodes", 1) if episodes is not None else None,
        games=games,
    )


def _parse_game(raw_key: str, raw: Any) -> GameEntry:
    where = f"games.{raw_key}"
    key = _game_key(raw_key, where)
    spec = game_spec(key)
    table = _table(raw, where)
    _check_keys(table, _GAME_KEYS, where)
    if "seeds" in table and ("seed_start" in table or "episodes" in table):
        raise _fail(f"{where}.seeds", "give either seeds or episodes/seed_start, not both")
    if "seeds" in table:
        if not isinstance(table["seeds"], list) or not table["seeds"]:
            raise _fail(f"{where}.seeds", "must be a non-empty list of integers")
        seeds = tuple(_int(s, f"{where}.seeds") for s in table["seeds"])
        if len(set(seeds)) != len(seeds):
            raise _fail(f"{where}.seeds", "seeds must be distinct")
    else:
        n = _int(table.get("episodes", 1), f"{where}.episodes", 1)
        start = _int(table.get("seed_start", 0), f"{where}.seed_start")
        seeds = tuple(range(start, start + n))
    seats = table.get("seats")
    if seats is not None:
        if not spec.multiplayer:
            raise _fail(
                f"{where}.seats", f"{key} is single-player; seats apply to avalon/diplomacy"
            )
        if not isinstance(seats, list) or not seats or any(s not in spec.seats for s in seats):
            raise _fail(f"{where}.seats", f"must be a non-empty list of {list(spec.seats)}")
        seats = tuple(seats)
    if "opponents" in table and not spec.multiplayer:
        raise _fail(f"{where}.opponents", f"{key} is single-player; it has no opponents")
    max_steps = table.get("max_steps")
    return GameEntry(
        game=key,
        seeds=seeds,
        max_steps=_int(max_steps, f"{where}.max_steps", 1) if max_steps is not None else None,
        opponents=_str(table.get("opponents", "scripted"), f"{where}.opponents"),
        seats=seats,
        env_kwargs=_table(table.get("env_kwargs", {}), f"{where}.env_kwargs"),
    )


def parse_suite(data: Mapping[str, Any], default_name: str = "suite") -> Suite:
    """Validate a parsed TOML document and build the :class:`Suite`."""
    _check_keys(data, _TOP_KEYS, "")
    name = _str(data.get("name", default_name), "name")
    if _SAFE.search(name):
        raise _fail("name", f"must match [A-Za-z0-9._-]+, got {name!r}")
    raw_agents = data.get("agents")
    if not isinstance(raw_agents, list) or not raw_agents:
        raise _fail("agents", "must be a non-empty list of agent names or tables")
    agents = tuple(_parse_agent(a, f"agents[{i}]") for i, a in enumerate(raw_agents))
    games_table = _table(data.get("games", {}), "games")
    if not games_table:
        raise _fail("games", "must list at least one game table, e.g. [games.tetris]")
    games = tuple(_parse_game(k, v) for k, v in games_table.items())
    trajectories = data.get("trajectories", True)
    if not isinstance(trajectories, bool):
        raise _fail("trajectories", f"must be true or false, got {trajectories!r}")
    return Suite(
        name=name,
        agents=_unique_labels(agents, "agents"),
        games=games,
        description=str(data.get("description", "")),
        concurrency=_int(data.get("concurrency", 8), "concurrency", 1),
        trajectories=trajectories,
    )


def load_suite(name_or_path: str | Path) -> Suite:
    """Load a suite by preset name (``smoke``, ``default``, ``paper``) or TOML path."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = SUITES_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        presets = sorted(p.stem for p in SUITES_DIR.glob("*.toml"))
        raise SuiteError(
            f"suite: no such file or preset {str(name_or_path)!r} (presets: {presets})"
        )
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SuiteError(f"suite: {path.name} is not valid TOML: {exc}") from exc
    return parse_suite(data, default_name=path.stem)
