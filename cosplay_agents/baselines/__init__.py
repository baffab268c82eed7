"""Baseline policies: uniform random over legal actions and a strong scripted policy per game.

Scripted policies live one module per game and are imported lazily, so using the 2048 one
never imports the Diplomacy engine. ``make_baseline("scripted", "tetris", seed=0)`` is the
one entry point the harness and the tests use.
"""

from __future__ import annotations

from importlib import import_module

from cosplay_agents.core.policy import Policy, RandomPolicy

__all__ = ["BASELINE_NAMES", "GAME_ALIASES", "SCRIPTED", "canonical_game", "make_baseline"]

#: Short game names and the ids / modules they stand for.
GAME_ALIASES: dict[str, str] = {
    "2048": "2048",
    "cosplay/2048-v0": "2048",
    "candy": "candy",
    "cosplay/Candy-v0": "candy",
    "tetris": "tetris",
    "cosplay/Tetris-v0": "tetris",
    "mario": "mario",
    "supermario": "mario",
    "cosplay/SuperMario-v0": "mario",
    "avalon": "avalon",
    "avalon_v0": "avalon",
    "diplomacy": "diplomacy",
    "diplomacy_v0": "diplomacy",
}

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
    """Map an env id or alias (``cosplay/Tetris-v0``, ``Tetris``) to its short name."""
    key = GAME_ALIASES.get(game) or GAME_ALIASES.get(game.lower())
    if key is None:
        accepted = ", ".join(sorted(set(GAME_ALIASES.values())))
        raise ValueError(f"unknown game {game!r}; accepted: {accepted} or their env ids")
    return key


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
