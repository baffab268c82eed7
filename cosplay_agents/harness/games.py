"""The six games as the harness sees them: how to build each env and read its outcome.

The harness codes to the public Gymnasium / PettingZoo AEC APIs and the cosplay env contract
only. What differs per game is small and lives here: the env id or factory, the seats, the
optional extra a game needs, the headline metric of the paper's Table 1, and how to read the
outcome fields (Avalon role / side / win, Diplomacy supply centres) from the final ``info``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "AVALON_ROLES",
    "DIPLOMACY_POWERS",
    "GAMES",
    "GameSpec",
    "availability",
    "game_spec",
]

#: Avalon roles in the paper's table order, with their side.
AVALON_ROLES: dict[str, str] = {
    "merlin": "good",
    "servant": "good",
    "assassin": "evil",
    "minion": "evil",
}

#: Diplomacy powers in the paper's table order (and the env's agent names).
DIPLOMACY_POWERS: tuple[str, ...] = (
    "austria",
    "england",
    "france",
    "germany",
    "italy",
    "russia",
    "turkey",
)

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
        key: short name used in suites and records (``"2048"``, ``"avalon"``).
        title: the paper's column title.
        kind: ``"gym"`` (single player, ``gymnasium.make``) or ``"aec"`` (PettingZoo AEC).
        target: a Gymnasium id, or ``"module:function"`` building the AEC env.
        seats: the seats; single-player games have the one seat ``"player"``.
        requires: modules that must import (optional extras), checked before running.
        extra: the pip extra that provides them, for the skip message.
        metric: the Table-1 metric name.
        outcome: reads the outcome fields from the seat's final info and return.
    """

    key: str
    title: str
    kind: str
    target: str
    seats: tuple[str, ...]
    requires: tuple[str, ...] = ()
    extra: str = ""
    metric: str = "Reward"
    outcome: Callable[[Mapping[str, Any], float], dict[str, Any]] = _plain_outcome

    @property
    def multiplayer(self) -> bool:
        """Whether the game seats several policies (the agent under test rotates seats)."""
        return self.kind == "aec"

    def metric_value(self, record: Mapping[str, Any]) -> float:
        """The Table-1 value of one episode record: reward, win (as %) or supply centres."""
        outcome = record.get("outcome", {})
        if self.metric == "Win Rate":
            return 100.0 * float(bool(outcome.get("won", False)))
        if self.metric == "Mean SC":
            return float(outcome.get("supply_centers", 0))
        return float(record["return"])


GAMES: dict[str, GameSpec] = {
    spec.key: spec
    for spec in (
        GameSpec("2048", "2048", "gym", "cosplay/2048-v0", ("player",)),
        GameSpec("tetris", "Tetris", "gym", "cosplay/Tetris-v0", ("player",)),
        GameSpec("candy", "CandyCrush", "gym", "cosplay/Candy-v0", ("player",)),
        GameSpec(
            "mario",
            "Super Mario Bros",
            "gym",
            "cosplay/SuperMario-v0",
            ("player",),
            requires=("gym_super_mario_bros", "nes_py"),
            extra="mario",
        ),
        GameSpec(
            "avalon",
            "Avalon",
            "aec",
            "cosplay_envs.avalon_v0:env",
            tuple(f"player_{i}" for i in range(5)),
            metric="Win Rate",
            outcome=_avalon_outcome,
        ),
        GameSpec(
            "diplomacy",
            "Diplomacy",
            "aec",
            "cosplay_envs.diplomacy_v0:env",
            DIPLOMACY_POWERS,
            requires=("diplomacy",),
            extra="diplomacy",
            metric="Mean SC",
            outcome=_diplomacy_outcome,
        ),
    )
}


def game_spec(game: str) -> GameSpec:
    """Look a game up by key or env id; the error lists the accepted keys."""
    if game in GAMES:
        return GAMES[game]
    for spec in GAMES.values():
        if game in (spec.target, spec.title) or game.lower() == spec.key:
            return spec
    raise ValueError(f"unknown game {game!r}; accepted: {', '.join(GAMES)}")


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
        import gymnasium as gym

        import cosplay_envs  # noqa: F401  (registers the ids)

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
