"""Benchmark suites: agents x games x seeds, loaded from TOML and validated.

A suite file (see the presets in ``cosplay_agents/harness/suite/presets/*.toml`` and
``docs/harness.md``)::

    name = "smoke"
    agents = ["random", "scripted"]          # or [[agents]] tables (see below)
    concurrency = 8

    [games."2048"]
    episodes = 2                             # per seat in multi-player games
    seed_start = 0                           # or: seeds = [3, 5, 8]
    max_steps = 20                           # optional: override the paper's step cap

    [games.avalon]
    episodes = 1
    opponents = "scripted"                   # who fills the other seats (an agent name)
    seats = ["player_0", "player_1"]         # optional: seats the agent under test takes

    [games.diplomacy.opponents]              # or an agent table: name, label, options
    name = "cosplay"
    options = { llm = "openai:MODEL", base_url = "http://127.0.0.1:8000/v1" }

    [opponents]                              # the default of every multi-player game
    name = "random"

    [[agents]]                               # an agent under test with its own budget
    name = "cosplay"
    label = "cosplay (reduced: 1 episode, 10 steps)"   # the table row
    episodes = 1                             # at most this many seeds per game
    max_steps = 10                           # caps every game's step cap for this agent
    games = ["2048", "tetris"]               # only these games
    options = { llm = "smollm2", constrained = true }

Every error names the offending key (``games.avalon.opponents``), because suites are edited
by hand and a ``KeyError`` from deep in a run helps nobody. The document's layout is the
pydantic model :class:`~cosplay_agents.harness.suite.schema.SuiteFile`; a file that breaks it
fails with every violation, each as ``key: message``, before the entries' own checks run.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.harness.games import game_spec
from cosplay_agents.harness.opponents import DEFAULT_OPPONENT, OpponentSpec
from cosplay_agents.harness.suite.entries import (
    AgentEntry,
    GameEntry,
    agent_entry,
    agent_label,
    default_cap,
    game_entry,
    opponent_spec,
    playable_games,
    read_agent_name,
)
from cosplay_agents.harness.suite.fields import (
    MAX_CONCURRENCY,
    MAX_STEPS,
    SuiteError,
    fail,
    read_game,
    read_int,
    read_seed_range,
    read_seeds,
    validate,
)
from cosplay_agents.harness.suite.overrides import (
    merge_options,
    option_flag,
    override_opponents,
)
from cosplay_agents.harness.suite.schema import SuiteFile, SuiteName

__all__ = [
    "SUITES_DIR",
    "AgentEntry",
    "EpisodeSpec",
    "GameEntry",
    "OpponentSpec",
    "Suite",
    "SuiteError",
    "SuiteFile",
    "load_suite",
    "parse_suite",
]

#: Where the named presets (smoke, default, paper) live: package data, so an installed wheel
#: finds them as a source checkout does (they once lived in ``benchmarks/``, outside the wheel).
SUITES_DIR = Path(__file__).resolve().parent / "presets"

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that determines one episode; its id and fingerprint derive from it.

    ``opponents`` maps each other seat to its :class:`OpponentSpec` (a bare agent name is
    accepted and converted, as code written before opponents had options passes one).
    """

    suite: str
    agent: str
    agent_name: str
    agent_options: dict[str, Any]
    game: str
    seat: str
    seed: int
    opponents: dict[str, OpponentSpec]
    max_steps: int | None
    env_kwargs: dict[str, Any]

    def __post_init__(self) -> None:
        opponents = {seat: OpponentSpec.of(o) for seat, o in self.opponents.items()}
        object.__setattr__(self, "opponents", opponents)

    @property
    def episode_id(self) -> str:
        """Deterministic from (suite, agent, game, seat, seed): the resume key and file stem."""
        parts = (self.suite, self.agent, self.game, self.seat, f"s{self.seed}")
        return "--".join(id_part(p) for p in parts)

    @property
    def policy_seed(self) -> int:
        """Seed of the seat's policy, derived from the episode seed and the seat."""
        return derive_seed(self.seed, self.seat)

    def fingerprint(self) -> str:
        """Hash of every field that changes the episode; a record with another one is stale.

        An opponent without options hashes as its bare name, the payload of the days when
        opponents were strings, so those suites' run folders still resume.
        """
        payload = {
            "agent_name": self.agent_name,
            "agent_options": self.agent_options,
            "opponents": {s: o.fingerprint_value() for s, o in self.opponents.items()},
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
    """A validated suite: agents x games x seeds plus run options.

    ``opponents`` is the suite's default opponent (top-level ``opponents``): each game entry
    already carries its own, and a game added by ``--games`` gets this one.
    """

    name: str
    agents: tuple[AgentEntry, ...]
    games: tuple[GameEntry, ...]
    description: str = ""
    concurrency: int = 8
    trajectories: bool = True
    opponents: OpponentSpec = DEFAULT_OPPONENT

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
                env_cap = default_cap(spec.target) if spec.kind == "gym" else None
                max_steps = agent.step_cap(entry.max_steps, env_cap)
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
                            max_steps=max_steps,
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
        opponents: str | OpponentSpec | None = None,
        max_steps: int | None = None,
        trajectories: bool | None = None,
        agent_options: Mapping[str, Mapping[str, Any]] | None = None,
        opponent_options: Mapping[str, Any] | None = None,
    ) -> Suite:
        """Apply command-line overrides; validated like the file, errors name the flag.

        ``agents`` keeps the suite's own entry (label, budget, options) for a name it has, so
        ``--agents cosplay`` on the default preset runs its reduced, labelled cosplay row.
        ``agent_options`` maps an agent name to options merged into every entry of that name
        (``--llm`` / ``--base-url`` set the ``cosplay`` entries'); an ``llm`` naming another
        backend first drops the entry's backend settings (``base_url``, ``api_key_env``,
        ``backend_options``), which belong to the old one. An option error names the flag
        (``--llm: ...``).

        ``opponents`` replaces every multi-player game's opponent; a name equal to the one the
        game has keeps its options. ``opponent_options`` (``--opponent-llm``,
        ``--opponent-base-url``) then merge into every multi-player game's opponent by the
        same rules, and its label is recomputed from the new options; an opponent agent that
        does not take them is an error naming the flag.
        """
        suite = self if agents is None else _with_agents(self, agents)
        for name, extra in (agent_options or {}).items():
            suite = _with_agent_options(suite, name, extra)
        if games is not None:
            suite = _with_games(suite, games)
        if opponents is not None or opponent_options:
            suite = _with_opponents(suite, opponents, opponent_options or {})
        chosen_seeds = _chosen_seeds(seeds, episodes, seed_start)
        if max_steps is not None:
            max_steps = read_int(max_steps, "--max-steps", 1, MAX_STEPS)
        budget = _GameBudget(chosen_seeds, episodes, seed_start, max_steps)
        suite = replace(suite, games=tuple(budget.apply(entry) for entry in suite.games))
        if concurrency is not None:
            suite = replace(
                suite, concurrency=read_int(concurrency, "--concurrency", 1, MAX_CONCURRENCY)
            )
        if trajectories is not None:
            suite = replace(suite, trajectories=trajectories)
        return suite


def _with_agents(suite: Suite, agents: list[str]) -> Suite:
    """``suite`` running ``agents`` (``--agents``): its own entry for a name it has."""
    known: dict[str, AgentEntry] = {}
    for agent in suite.agents:  # the suite's first entry of a name (its plain one)
        known.setdefault(agent.name, agent)
    entries = tuple(known.get(name) or _named_agent(name) for name in agents)
    return replace(suite, agents=_unique_labels(entries, "--agents"))


def _named_agent(raw: str) -> AgentEntry:
    """The entry of an agent ``--agents`` names that the suite lacks: no options, no budget."""
    name = read_agent_name(raw, "--agents")
    return AgentEntry(name=name, label=agent_label(name))


def _with_agent_options(suite: Suite, name: str, extra: Mapping[str, Any]) -> Suite:
    """``suite`` with ``extra`` (``--llm``, ``--base-url``...) merged into each ``name`` entry."""
    flags = ", ".join(option_flag("", k) for k in extra)
    if not any(a.name == name for a in suite.agents):
        raise fail(flags, f"no {name!r} agent in the suite; add --agents {name}")
    entries = []
    for agent in suite.agents:
        if agent.name == name:
            options = merge_options(name, agent.options, extra, "", agent.label)
            agent = playable_games(replace(agent, options=options), flags)
        entries.append(agent)
    return replace(suite, agents=tuple(entries))


def _with_games(suite: Suite, games: list[str]) -> Suite:
    """``suite`` playing ``games`` (``--games``): its own entry for a game it has."""
    known = {g.game: g for g in suite.games}
    chosen = []
    for raw in games:
        key = read_game(raw, "--games")
        new = GameEntry(game=key, seeds=(0,), opponents=suite.opponents)
        chosen.append(known.get(key) or new)
    return replace(suite, games=tuple(chosen))


def _with_opponents(
    suite: Suite, opponents: str | OpponentSpec | None, extra: Mapping[str, Any]
) -> Suite:
    """``suite`` with ``--opponents`` and the ``--opponent-*`` flags applied to its games."""
    if opponents is not None and not isinstance(opponents, OpponentSpec):
        opponents = OpponentSpec(read_agent_name(opponents, "--opponents"))
    entries = override_opponents(suite.games, opponents, extra)
    return replace(suite, games=entries, opponents=opponents or suite.opponents)


def _chosen_seeds(
    seeds: list[int] | None, episodes: int | None, seed_start: int | None
) -> tuple[int, ...] | None:
    """The seeds ``--seeds`` chose, if given; refused beside ``--episodes``/``--seed-start``."""
    if seeds is not None and (episodes is not None or seed_start is not None):
        # --seeds 3,5,8 --episodes 2 used to run 3,4: neither what --seeds nor what
        # --episodes said. Each flag means exactly what it says, so they are exclusive.
        flag = "--episodes" if episodes is not None else "--seed-start"
        raise fail(f"--seeds, {flag}", "give either --seeds or --episodes/--seed-start")
    return read_seeds(list(seeds), "--seeds") if seeds is not None else None


@dataclass(frozen=True)
class _GameBudget:
    """The seed and step-cap flags, as they change every game of the suite."""

    seeds: tuple[int, ...] | None
    episodes: int | None
    seed_start: int | None
    max_steps: int | None

    def apply(self, entry: GameEntry) -> GameEntry:
        """``entry`` with the flags' seeds (or seed range) and step cap."""
        if self.seeds is not None:
            entry = replace(entry, seeds=self.seeds)
        if self.episodes is not None or self.seed_start is not None:
            start = self.seed_start if self.seed_start is not None else entry.seeds[0]
            count = self.episodes if self.episodes is not None else len(entry.seeds)
            seeds = read_seed_range(start, count, "--seed-start", "--episodes")
            entry = replace(entry, seeds=seeds)
        if self.max_steps is not None:
            entry = replace(entry, max_steps=self.max_steps)
        return entry


def id_part(text: str) -> str:
    """``text`` as it appears in an episode id and file name (``"my agent"`` -> ``my_agent``)."""
    return _SAFE.sub("_", text)


def _unique_labels(entries: tuple[AgentEntry, ...], key: str) -> tuple[AgentEntry, ...]:
    """``entries``, if no two of their labels give the same episode ids.

    Episode ids are file names and resume keys: two labels that map to the same id part
    (``"my agent"`` and ``"my_agent"``) would overwrite each other's records and make every
    rerun repeat both, so the pair is refused here, by name.
    """
    seen: dict[str, tuple[int, str]] = {}
    for i, entry in enumerate(entries):
        part = id_part(entry.label)
        if part in seen:
            j, other = seen[part]
            if other == entry.label:
                raise fail(key, f"agent label {entry.label!r} appears twice; give each a label")
            raise fail(
                key,
                f"agents {other!r} ({key}[{j}]) and {entry.label!r} ({key}[{i}]) map to the "
                f"same episode ids ({part!r}: characters other than A-Z a-z 0-9 . _ - become "
                "_); give one another label",
            )
        seen[part] = (i, entry.label)
    return entries


def parse_suite(data: Mapping[str, Any], default_name: str = "suite") -> Suite:
    """Validate a parsed TOML document and build the :class:`Suite`."""
    doc = validate(SuiteFile, dict(data) if isinstance(data, Mapping) else data, "")
    name = doc.name if doc.name is not None else validate(SuiteName, default_name, "name")
    agents = tuple(agent_entry(a, f"agents[{i}]") for i, a in enumerate(doc.agents))
    opponents = DEFAULT_OPPONENT
    if doc.opponents is not None:
        opponents = opponent_spec(doc.opponents, "opponents")
    games = tuple(game_entry(k, v, opponents) for k, v in doc.games.items())
    return Suite(
        name=name,
        agents=_unique_labels(agents, "agents"),
        games=games,
        description=doc.description,
        concurrency=doc.concurrency,
        trajectories=doc.trajectories,
        opponents=opponents,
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
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SuiteError(
            f"suite: {path} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
            f"{exc.start}); TOML files are UTF-8"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SuiteError(f"suite: {path.name} is not valid TOML: {exc}") from exc
    return parse_suite(data, default_name=path.stem)
