"""Checking a hand-written Diplomacy scenario (the env card's Scenario format).

Split from :mod:`cosplay_envs.diplomacy.board`, which re-exports both names. Engine-free
like it: the map's unit check comes in as a callable, so the checks are testable alone.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from cosplay_envs.core import ScenarioError, require_field
from cosplay_envs.diplomacy.text import POWERS, unit_location
from cosplay_envs.scenario import check_fields, scenario_int, shown, unique_folded

__all__ = ["SCENARIO_FIELDS", "validate_scenario"]

_SCENARIO_PHASE = re.compile(r"^[SF][0-9]{4}M$|^W[0-9]{4}A$")

#: The scenario's fields (the env card's Scenario format); any other key is refused.
SCENARIO_FIELDS = ("phase", "units", "centers", "phases_processed")


def validate_scenario(
    state: Any,
    is_valid_unit: Callable[[str], Any],
    supply_centres: Sequence[str],
    max_phases: int,
) -> tuple[str, dict[str, dict[str, list[str]]], int]:
    """Check a hand-written scenario; return ``(phase, {"units", "centers"}, processed)``.

    Powers may be named in any case; those not listed get no units or centres. Raises
    :class:`~cosplay_envs.core.ScenarioError` naming the field that is wrong.
    """
    check_fields(state, SCENARIO_FIELDS)
    phase = require_field(state, "phase", "a phase such as 'S1901M', 'F1905M' or 'W1901A'")
    if not isinstance(phase, str) or not _SCENARIO_PHASE.match(phase.upper()):
        raise ScenarioError(
            f"field 'phase' must be a movement or adjustment phase like 'S1901M', 'F1901M' "
            f"or 'W1901A', got {shown(phase)}"
        )
    tables: dict[str, dict[str, list[str]]] = {}
    fields = (("units", "power -> ['A PAR', 'F STP/SC', ...]"), ("centers", "power -> ['PAR']"))
    for field, accepted in fields:
        raw = require_field(state, field, f"a dict {accepted}")
        if not isinstance(raw, Mapping):
            raise ScenarioError(f"field {field!r} must be a dict {accepted}")
        table: dict[str, list[str]] = {p: [] for p in POWERS}
        for power, items in unique_folded(raw, field).items():
            if power not in table or not isinstance(items, list | tuple):
                raise ScenarioError(f"field {field!r} has a bad entry {shown(power)}: {accepted}")
            if not all(isinstance(x, str) for x in items):
                raise ScenarioError(f"field {field!r}.{power} must list strings: {accepted}")
            # One space between words: the engine's own spelling ("a  par" -> "A PAR").
            table[power] = sorted(" ".join(x.upper().split()) for x in items)
        tables[field] = table
    seen: set[str] = set()
    for unit in (u for us in tables["units"].values() for u in us):
        if not _is_unit(is_valid_unit, unit) or unit_location(unit) in seen:
            raise ScenarioError(f"field 'units' has an invalid or doubled unit {shown(unit)}")
        seen.add(unit_location(unit))
    owned = [c for cs in tables["centers"].values() for c in cs]
    bad = sorted({c for c in owned if c not in supply_centres or owned.count(c) > 1})
    if bad:
        raise ScenarioError(f"field 'centers' has unknown or doubled supply centres {bad}")
    processed = scenario_int(
        state.get("phases_processed", 0), "phases_processed", 0, max_phases - 1
    )
    return phase.upper(), tables, processed


def _is_unit(is_valid_unit: Callable[[str], Any], unit: str) -> bool:
    """The map's unit check, counting a string its parser raises on (``"A"``) as invalid."""
    try:
        return bool(is_valid_unit(unit))
    except (ValueError, KeyError, IndexError, AttributeError):
        return False
