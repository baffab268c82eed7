"""The fixed tables of five-player Avalon: roles, team sizes, phases and the observation layout.

Why a module of its own: these numbers are the official five-player setup (stated once, in
the env card: ``docs/envs/avalon.md``, "Rules (5 players)") and the layout of the numeric
observation built from it (the card's "Spaces"). Nothing here changes during a game, and the
rules (:mod:`cosplay_envs.avalon.rules`), the adapter and the baselines all read the same
table; :mod:`cosplay_envs.avalon.rules` re-exports every name.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ASSASSINATION_ATTEMPTS",
    "DEFAULT_ROLES",
    "EVIL_ROLES",
    "GOOD_ROLES",
    "MAX_REJECTIONS",
    "N_PLAYERS",
    "OBS_HIGH",
    "OBS_LAYOUT",
    "PHASES",
    "QUESTS_TO_WIN",
    "ROLE_NAMES",
    "TEAM_SIZES",
]

N_PLAYERS = 5
DEFAULT_ROLES = ("Merlin", "Servant", "Servant", "Minion", "Assassin")
GOOD_ROLES = frozenset({"Merlin", "Servant"})
EVIL_ROLES = frozenset({"Minion", "Assassin"})
TEAM_SIZES = (2, 3, 2, 3, 3)
QUESTS_TO_WIN = 3
MAX_REJECTIONS = 5
#: Refused assassinations (an evil or unreadable target) before the default target applies.
ASSASSINATION_ATTEMPTS = 3
PHASES = (
    "discussion",
    "proposal",
    "vote",
    "quest",
    "evil_discussion",
    "assassination",
    "game_over",
)
ROLE_NAMES = ("Merlin", "Servant", "Minion", "Assassin")

#: ``(name, length, high)`` of each block of the numeric observation, in order (low is 0).
#: quest_result: 0 not played, else 1 + fail cards; last_vote / own_vote: 0 none, 1 approve,
#: 2 reject; winner: 0 none, 1 good, 2 evil; quest_teams: 5 blocks of 5 seats.
OBS_LAYOUT: tuple[tuple[str, int, int], ...] = (
    ("seat", N_PLAYERS, 1),
    ("role", len(ROLE_NAMES), 1),
    ("known_evil", N_PLAYERS, 1),
    ("quest_result", len(TEAM_SIZES), 1 + max(TEAM_SIZES)),
    ("quest_teams", len(TEAM_SIZES) * N_PLAYERS, 1),
    ("quest", len(TEAM_SIZES), 1),
    ("leader", N_PLAYERS, 1),
    ("rejections", 1, MAX_REJECTIONS),
    ("phase", len(PHASES), 1),
    ("proposal", N_PLAYERS, 1),
    ("last_vote", N_PLAYERS, 2),
    ("turn", N_PLAYERS, 1),
    ("own_vote", 1, 2),
    ("winner", 1, 2),
    ("assassination_target", N_PLAYERS, 1),
)

#: Upper bound of every entry of the numeric observation.
OBS_HIGH = np.concatenate([np.full(size, high, np.int8) for _, size, high in OBS_LAYOUT])
