"""The game table: every cosplay game's key, names, env id, seats and extra, in one place.

Everything that turns a game *name* into a game (``gymnasium.make`` ids, the PettingZoo
registry, the baselines, the benchmark harness, training schedules, suite files and the CLI)
resolves it here with :func:`resolve_game`, so a name accepted by one entry point is accepted
by all of them, and a wrong one gets the same error everywhere, listing what is accepted.
:func:`register_games` makes the Gymnasium and PettingZoo registrations from the same rows.

What is game-specific for *scoring* (the paper's metric, how to read a seat's outcome) is
not here: it belongs to the benchmark harness.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from typing import Any

import pettingzoo
from gymnasium.envs.registration import register, registry

__all__ = [
    "DIPLOMACY_POWERS",
    "GAMES",
    "GameEntry",
    "game_names",
    "register_aec",
    "register_games",
    "resolve_game",
]

#: The seven Diplomacy powers: the env's agent names, in the paper's table order.
DIPLOMACY_POWERS: tuple[str, ...] = (
    "austria",
    "england",
    "france",
    "germany",
    "italy",
    "russia",
    "turkey",
)


@dataclass(frozen=True)
class GameEntry:
    """One game's identity.

    Attributes:
        key: the short name used in suites, records and commands (``"2048"``, ``"avalon"``).
        title: the paper's column title.
        env_id: the registered id (Gymnasium for single-player games, PettingZoo for the rest).
        entry_point: ``"module:attr"`` that builds the env (a Gymnasium class, or a PettingZoo
            ``env`` factory).
        kind: ``"gym"`` (single player, ``gymnasium.make``) or ``"aec"`` (PettingZoo AEC).
        seats: the seats; single-player games have the one seat ``"player"``.
        aliases: other accepted names (matched ignoring case, spaces, ``_`` and ``-``).
        extra: the pip extra the game needs (``""``: the core install).
        requires: modules that extra provides, checked before a game is run.
        licence: what a user should know about a third-party licence the game pulls in.
        register_kwargs: ``max_episode_steps`` / ``kwargs`` of the Gymnasium registration.
    """

    key: str
    title: str
    env_id: str
    entry_point: str
    kind: str
    seats: tuple[str, ...]
    aliases: tuple[str, ...] = ()
    extra: str = ""
    requires: tuple[str, ...] = ()
    licence: str = ""
    register_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def multiplayer(self) -> bool:
        """Whether several policies share the game (PettingZoo)."""
        return self.kind == "aec"

    def names(self) -> tuple[str, ...]:
        """Every name this entry answers to: key, title, env id, entry point and aliases."""
        return (self.key, self.title, self.env_id, self.entry_point, *self.aliases)


GAMES: dict[str, GameEntry] = {
    entry.key: entry
    for entry in (
        GameEntry(
            "2048",
            "2048",
            "cosplay/2048-v0",
            "cosplay_envs.twenty48.env:TwentyFortyEightEnv",
            "gym",
            ("player",),
            aliases=("twenty48", "twenty_forty_eight"),
            register_kwargs={"max_episode_steps": 200},
        ),
        GameEntry(
            "tetris",
            "Tetris",
            "cosplay/Tetris-v0",
            "cosplay_envs.tetris.env:TetrisEnv",
            "gym",
            ("player",),
            register_kwargs={"max_episode_steps": 200},
        ),
        GameEntry(
            "candy",
            "CandyCrush",
            "cosplay/Candy-v0",
            "cosplay_envs.candy.env:CandyCrushEnv",
            "gym",
            ("player",),
            aliases=("candy_crush",),
            register_kwargs={"kwargs": {"moves": 50}},
        ),
        GameEntry(
            "mario",
            "Super Mario Bros",
            "cosplay/SuperMario-v0",
            "cosplay_envs.mario.env:SuperMarioEnv",
            "gym",
            ("player",),
            aliases=("supermario", "super_mario", "smb"),
            extra="mario",
            requires=("gym_super_mario_bros", "nes_py"),
            licence="gym-super-mario-bros ships the ROM under its own terms (educational use)",
            register_kwargs={"max_episode_steps": 200},
        ),
        GameEntry(
            "avalon",
            "Avalon",
            "cosplay/Avalon-v0",
            "cosplay_envs.avalon_v0:env",
            "aec",
            tuple(f"player_{i}" for i in range(5)),
            aliases=("avalon_v0", "resistance_avalon"),
        ),
        GameEntry(
            "diplomacy",
            "Diplomacy",
            "cosplay/Diplomacy-v0",
            "cosplay_envs.diplomacy_v0:env",
            "aec",
            DIPLOMACY_POWERS,
            aliases=("diplomacy_v0",),
            extra="diplomacy",
            requires=("diplomacy",),
            licence="the diplomacy engine is AGPLv3, so it is an optional extra",
        ),
    )
}


def _fold(name: str) -> str:
    """Case, spaces, ``_`` and ``-`` ignored: ``Super_Mario`` and ``supermario`` are one name."""
    return re.sub(r"[\s_\-]+", "", name.casefold())


_BY_NAME: dict[str, str] = {_fold(n): e.key for e in GAMES.values() for n in e.names()}


def game_names() -> str:
    """The accepted names, for help texts and errors: ``2048 (twenty48), tetris, ...``."""
    parts = []
    for entry in GAMES.values():
        others = ", ".join((*entry.aliases, entry.env_id))
        parts.append(f"{entry.key} ({others})")
    return "; ".join(parts)


def resolve_game(name: str) -> GameEntry:
    """The game ``name`` stands for: its key, title, env id, entry point or an alias.

    Raises:
        ValueError: no game answers to ``name``; the message lists every accepted name.
    """
    if not isinstance(name, str):
        raise TypeError(f"a game name must be a string, got {type(name).__name__}")
    key = _BY_NAME.get(_fold(name))
    if key is None:
        raise ValueError(f"unknown game {name!r}; accepted: {game_names()}")
    return GAMES[key]


def register_games() -> None:
    """Register the single-player games with Gymnasium and the others with PettingZoo.

    Step caps live in the registration (``register_kwargs``), so ``gym.make(...,
    max_episode_steps=N)`` overrides them.
    """
    for entry in GAMES.values():
        if entry.kind == "gym" and entry.env_id not in registry:
            register(id=entry.env_id, entry_point=entry.entry_point, **entry.register_kwargs)
        elif entry.kind == "aec":
            register_aec(entry.env_id, entry.entry_point)


def register_aec(env_id: str, entry_point: str) -> bool:
    """Add an AEC game to PettingZoo's registry (``pettingzoo.make("aec", env_id)``).

    The one use of ``pettingzoo.register``, a young API: should a release move it, the
    Gymnasium games must still register and the AEC games still build through their own
    modules (``avalon_v0.env()``), so a missing ``register`` is a warning naming the version,
    not an ``ImportError`` of the whole package. Returns whether the game was registered.
    """
    register_fn = getattr(pettingzoo, "register", None)
    if not callable(register_fn):
        version = getattr(pettingzoo, "__version__", "unknown")
        warnings.warn(
            f"pettingzoo {version} has no register(); {env_id} is not in pettingzoo.make's "
            f"registry (build it with {entry_point.replace(':', '.')}() instead)",
            RuntimeWarning,
            stacklevel=2,
        )
        return False
    register_fn("aec", env_id, entry_point=entry_point)
    return True
