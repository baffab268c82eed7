"""Avalon scenarios: ``reset(options={"state": ...})`` of :mod:`cosplay_envs.avalon.env`.

Kept apart from the adapter so that it stays a thin map of the rules onto the AEC API.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosplay_envs.avalon import rules
from cosplay_envs.core import ScenarioError, require_field
from cosplay_envs.scenario import check_fields, scenario_int, shown

__all__ = ["FIELDS", "load_scenario"]

#: The scenario's fields (see the env card's Scenario format); any other key is refused.
FIELDS = ("roles", "leader", "fails", "rejections")


def load_scenario(state: Any, rounds: int) -> rules.AvalonGame:
    """Build a game from a scenario state, raising :class:`ScenarioError` naming bad fields.

    The format is the env card's (``raw_env``, Scenario format); every field is checked here
    so that a hand-written scenario fails with the field's name, not deep in the rules.
    """
    check_fields(state, FIELDS)
    roles = require_field(state, "roles", f"a list of 5 role names: {list(rules.DEFAULT_ROLES)}")
    if (
        not isinstance(roles, list | tuple)
        or not all(isinstance(role, str) for role in roles)
        or sorted(roles) != sorted(rules.DEFAULT_ROLES)
    ):
        raise ScenarioError(
            f"field 'roles' must be a permutation of {list(rules.DEFAULT_ROLES)}, "
            f"got {shown(roles)}"
        )
    leader = require_field(state, "leader", "a seat 0-4")
    if isinstance(leader, bool) or not isinstance(leader, int | np.integer) or not 0 <= leader < 5:
        raise ScenarioError(f"field 'leader' must be a seat 0-4, got {shown(leader)}")
    fails = state.get("fails", [])
    if not isinstance(fails, list | tuple) or not all(
        # At most one Fail card per evil player on the team: 0..min(team size, 2).
        isinstance(count, int)
        and not isinstance(count, bool)
        and 0 <= count <= min(size, len(rules.EVIL_ROLES))
        for count, size in zip(fails, rules.TEAM_SIZES, strict=False)
    ):
        raise ScenarioError(
            "field 'fails' must list Fail counts (0..2, at most the team size) of played "
            f"quests, got {shown(fails)}"
        )
    decided = sum(c == 0 for c in fails) >= 3 or sum(c > 0 for c in fails) >= 3
    if len(fails) > 4 or decided:
        raise ScenarioError(f"field 'fails' {list(fails)!r} describes a game already decided")
    rejections = scenario_int(state.get("rejections", 0), "rejections", 0, 4)
    return rules.AvalonGame(
        roles, int(leader), rounds=rounds, fails=list(fails), rejections=rejections
    )
