"""The six games as the harness scores them: each game's metric and how to read its outcome.

The harness codes to the public Gymnasium / PettingZoo AEC APIs and the cosplay env contract
only. A game's identity (key, names, env id, seats, extra) is the game table's
(:mod:`cosplay_envs.catalog`); what the harness adds per game is small and lives here: the
headline metric of the paper's Table 1, its possible range (the intervals are clipped to it),
and how to read the outcome fields (Avalon role / side /
win, Diplomacy supply centres) from the final ``info``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

import cosplay_envs
from cosplay_agents.harness.report.stats import Bounds
from cosplay_envs.catalog import DIPLOMACY_POWERS, GameEntry, resolve_game

__all__ = [
    "AVALON_ROLES",
    "DIPLOMACY_CENTRES",
    "DIPLOMACY_POWERS",
    "GAMES",
    "GameSpec",
    "availability",
    "env_constructor",
    "game_spec",
]

#: Avalon roles in the paper's table order, with their side.
AVALON_ROLES: dict[str, str] = {
    "merlin": "good",
    "servant": "good",
    "assassin": "evil",
    "minion": "evil",
}

_INFO_SKIP = frozenset({"valid_actions", "legal_orders", "predicates", "action_mask"})


def _scalars(info: Mapping[str, Any]) -> dict[str, Any]:
    """Top-level scalar fields of an info dict (the JSON-small part worth keeping)."""
    return {
        str(k): v
        for k, v in info.items()
        if k not in _INFO_SKIP and isinstance(v, bool | int | float | str)
    }


def _lookup(info: Mapping[str, Any], *names: str) -> Any:
    """First of ``names`` found in ``info`` or in ``info["predicates"]``."""
    predicates = info.get("predicates")
    for name in names:
        if name in info:
            return info[name]
        if isinstance(predicates, Mapping) and name in predicates:
            return predicates[name]
    return None


def _plain_outcome(info: Mapping[str, Any], seat_return: float) -> dict[str, Any]:
    return _scalars(info)


def _avalon_outcome(info: Mapping[str, Any], seat_return: float) -> dict[str, Any]:
    """Role, side and win of the seat; ``won`` falls back on the +1 win reward."""
    out = _scalars(info)
    role = _lookup(info, "role", "my_role")
    role = str(role).lower() if role is not None else ""
    side = _lookup(info, "side", "team", "my_side")
    side = str(side).lower() if side is not None else AVALON_ROLES.get(role, "")
    won = _lookup(info, "won", "win", "is_winner")
    out.update(role=role, side=side, won=bool(won) if won is not None else seat_return > 0)
    return out


def _diplomacy_outcome(info: Mapping[str, Any], seat_return: float) -> dict[str, Any]:
    """Supply centres held at the end (the paper's Mean SC).

    Read from the ``centres`` predicate, else the native ``score`` (the env contract makes
    Diplomacy's score the centre count).
    """
    out = _scalars(info)
    predicates = info.get("predicates")
    centres = predicates.get("centres") if isinstance(predicates, Mapping) else None
    if not isinstance(centres, int) or isinstance(centres, bool):
        centres = info.get("score", 0)
    out["supply_centers"] = int(centres or 0)
    return out


@dataclass(frozen=True)
class GameSpec:
    """How the harness builds and scores one game.

    Attributes:
        game: the game's row of the game table (key, title, env id, seats, extra).
        metric: the Table-1 metric name.
        bounds: the metric's possible range ``(low, high)``, ``None`` where unbounded; the
            intervals of a table are clipped to it (:mod:`cosplay_agents.harness.report.stats`).
        outcome: reads the outcome fields from the seat's final info and return.
    """

    game: GameEntry
    metric: str = "Reward"
    bounds: Bounds = (None, None)
    outcome: Callable[[Mapping[str, Any], float], dict[str, Any]] = _plain_outcome

    @property
    def key(self) -> str:
        """Short name used in suites and records (``"2048"``, ``"avalon"``)."""
        return self.game.key

    @property
    def title(self) -> str:
        """The paper's column title."""
        return self.game.title

    @property
    def kind(self) -> str:
        """``"gym"`` (single player, ``gymnasium.make``) or ``"aec"`` (PettingZoo AEC)."""
        return self.game.kind

    @property
    def target(self) -> str:
        """What the harness builds: the Gymnasium id, or the AEC ``module:function``."""
        return self.game.env_id if self.kind == "gym" else self.game.entry_point

    @property
    def seats(self) -> tuple[str, ...]:
        """The seats; single-player games have the one seat ``"player"``."""
        return self.game.seats

    @property
    def requires(self) -> tuple[str, ...]:
        """Modules that must import (the optional extra), checked before running."""
        return self.game.requires

    @property
    def extra(self) -> str:
        """The pip extra that provides them, for the skip message."""
        return self.game.extra

    @property
    def multiplayer(self) -> bool:
        """Whether the game seats several policies (the agent under test rotates seats)."""
        return self.game.multiplayer

    def metric_value(self, record: Mapping[str, Any]) -> float:
        """The Table-1 value of one episode record: reward, win (as %) or supply centres."""
        outcome = record.get("outcome", {})
        if self.metric == "Win Rate":
            return 100.0 * float(bool(outcome.get("won", False)))
        if self.metric == "Mean SC":
            return float(outcome.get("supply_centers", 0))
        return float(record["return"])


#: Supply centres on the standard Diplomacy map: no power can hold more.
DIPLOMACY_CENTRES = 34

#: What scoring differs from the default (reward, unbounded, plain outcome) per game key. The
#: bounds are the metric's possible range under the env's default options: 2048's merge score,
#: Tetris's pieces and lines and Candy's cleared candies never go below 0 (a suite that turns
#: on an illegal-move penalty breaks that, and a range some value breaks is then ignored);
#: Mario's reward has the clock's negative term, so it has no lower bound.
_SCORING: dict[str, dict[str, Any]] = {
    "2048": {"bounds": (0.0, None)},
    "tetris": {"bounds": (0.0, None)},
    "candy": {"bounds": (0.0, None)},
    "avalon": {"metric": "Win Rate", "bounds": (0.0, 100.0), "outcome": _avalon_outcome},
    "diplomacy": {
        "metric": "Mean SC",
        "bounds": (0.0, float(DIPLOMACY_CENTRES)),
        "outcome": _diplomacy_outcome,
    },
}

#: The harness's view of every game of the table, in the table's order.
GAMES: dict[str, GameSpec] = {
    key: GameSpec(entry, **_SCORING.get(key, {})) for key, entry in cosplay_envs.GAMES.items()
}


def game_spec(game: str) -> GameSpec:
    """Look a game up by any name the game table accepts; the error lists them."""
    return GAMES[resolve_game(game).key]


def availability(spec: GameSpec) -> str | None:
    """Return ``None`` when the game can run here, else the reason it cannot (for skip notes).

    Checks the optional extra's modules and that the env's own module imports, so a game
    whose adapter or extra is missing is skipped with a message naming what to install
    instead of failing every episode.
    """
    for module in spec.requires:
        try:
            importlib.import_module(module)
        except Exception as exc:  # an extra may fail on import for reasons other than absence
            hint = f"pip install 'cosplay[{spec.extra}]'" if spec.extra else "install it"
            return f"needs module {module!r} ({type(exc).__name__}: {exc}); {hint}"
    if spec.kind == "gym":
        try:
            entry = gym.spec(spec.target).entry_point
        except Exception as exc:
            return f"{spec.target} is not registered ({exc})"
        module = entry.split(":")[0] if isinstance(entry, str) else None
    else:
        module = spec.target.split(":")[0]
    if module:
        try:
            importlib.import_module(module)
        except Exception as exc:
            return f"env module {module!r} does not import ({type(exc).__name__}: {exc})"
    return None


def env_constructor(spec: GameSpec) -> Callable[..., Any] | None:
    """What the game's ``env_kwargs`` are passed to, for checking them at suite load.

    The Gymnasium entry point's class, or for an AEC game the ``raw_env`` class behind its
    ``env(**kwargs)`` factory (the factory itself only forwards). ``None`` when the game's
    package cannot be imported here (the game is then skipped, its keywords unused).
    """
    entry = gym.spec(spec.target).entry_point if spec.kind == "gym" else spec.target
    if callable(entry):
        return entry
    module_name, _, attr = str(entry).partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError:
        return None
    if spec.kind == "aec" and callable(getattr(module, "raw_env", None)):
        return module.raw_env
    built = getattr(module, attr, None)
    return built if callable(built) else None
