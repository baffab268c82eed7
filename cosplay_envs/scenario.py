"""What every game's scenario loader checks the same way: fields, integers, case clashes.

``reset(options={"state": ...})`` takes a hand-written scenario in all six games. Each loader
knows its own fields; these helpers make the common checks identical across them, so an
unknown key, a number out of bounds or two keys differing only in case are refused by every
game with the same kind of message (a :class:`~cosplay_envs.core.ScenarioError` naming the
field and what is accepted), never dropped silently or left to fail deep in the rules.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosplay_envs.core import ScenarioError

__all__ = ["SCENARIO_INT_MAX", "check_fields", "scenario_int", "shown", "unique_folded"]


#: Largest count a scenario may start from (score, lines, moves left): far above any real
#: game, and small enough that every number prints and fits the int64 observation arrays.
SCENARIO_INT_MAX = 10**9


def shown(value: Any, limit: int = 80) -> str:
    """``repr(value)`` for an error message, shortened and safe for any value.

    A 5,000-digit integer's ``repr`` itself raises; reporting bad input must never fail in
    its turn.
    """
    try:
        text = repr(value)
    except ValueError:
        return "an integer too long to print"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_fields(state: Any, accepted: Sequence[str]) -> Mapping[str, Any]:
    """``state`` if it is a dict whose keys are all in ``accepted``, else ScenarioError.

    Every game's loader calls it first, so all six refuse the same things the same way: a
    misspelt optional field (``phase_procesed``) would otherwise be dropped without a word.
    """
    if not isinstance(state, Mapping):
        raise ScenarioError(f"scenario state must be a dict, got {type(state).__name__}")
    unknown = sorted(shown(k) for k in state if k not in accepted)
    if unknown:
        raise ScenarioError(
            f"unknown scenario field(s) {', '.join(unknown)}; accepted: {', '.join(accepted)}"
        )
    return state


def scenario_int(value: Any, name: str, minimum: int = 0, maximum: int = SCENARIO_INT_MAX) -> int:
    """``value`` as an integer in ``[minimum, maximum]``, else ScenarioError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ScenarioError(f"field {name!r} must be an integer, got {shown(value)}")
    if not minimum <= value <= maximum:
        raise ScenarioError(
            f"field {name!r} must be an integer from {minimum} to {maximum}, got {shown(value)}"
        )
    return int(value)


def unique_folded(table: Mapping[Any, Any], name: str) -> dict[str, Any]:
    """``table`` keyed by upper-cased name; two keys equal but for case are ScenarioError.

    ``{"FRANCE": [...], "france": [...]}`` names one power twice; keeping either silently
    would lose the other's units.
    """
    out: dict[str, Any] = {}
    for key, value in table.items():
        folded = str(key).upper()
        if folded in out:
            raise ScenarioError(f"field {name!r} names {folded!r} twice (keys differ only in case)")
        out[folded] = value
    return out
