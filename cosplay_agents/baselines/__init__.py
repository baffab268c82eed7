"""Baseline policies: uniform random over legal actions and a strong scripted policy per game.

Scripted policies live one module per game and are imported lazily, so using the 2048 one
never imports the Diplomacy engine. ``make_baseline("scripted", "tetris", seed=0)`` is the
one entry point the harness and the tests use.
"""

from __future__ import annotations

from importlib import import_module

from cosplay_agents.core.policy import Policy, RandomPolicy
from cosplay_envs.catalog import resolve_game

__all__ = ["BASELINE_NAMES", "SCRIPTED", "canonical_game", "make_baseline"]

#: The scripted policy of each game, as ``module:Class`` under this package.
SCRIPTED: dict[str, str] = {
    "2048": "twenty48:ExpectimaxPolicy",
    "candy": "candy:GreedyCascadePolicy",
    "tetris": "tetris:DellacheriePolicy",
    "mario": "mario:ScriptedMarioPolicy",
    "avalon": "avalon:ScriptedAvalonPolicy",
    "diplomacy": "diplomacy:ScriptedDiplomacyPolicy",
}

BASELINE_NAMES = ("random", "scripted")


def canonical_game(game: str) -> str:
    """The game table's key of any accepted name (``cosplay/Tetris-v0``, ``Tetris``)."""
    return resolve_game(game).key


def make_baseline(name: str, game: str, seed: int | None = None) -> Policy:
    """Build the baseline ``name`` ("random" or "scripted") for ``game``."""
    if name == "random":
        canonical_game(game)
        return RandomPolicy(seed=seed)
    if name != "scripted":
        raise ValueError(f"unknown baseline {name!r}; accepted: {', '.join(BASELINE_NAMES)}")
    module_name, class_name = SCRIPTED[canonical_game(game)].split(":")
    cls = getattr(import_module(f"{__name__}.{module_name}"), class_name)
    return cls(seed=seed)
