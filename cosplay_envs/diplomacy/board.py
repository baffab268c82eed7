"""Pure board helpers for the Diplomacy environment: predicates, numeric encoding, the graph.

Split from :mod:`cosplay_envs.diplomacy.text` to keep both modules short. Like it, this
module never imports the engine: the adapter passes in plain sorted dicts, so these helpers
are testable alone. Scenario checking is in :mod:`cosplay_envs.diplomacy.scenario`;
``SCENARIO_FIELDS`` and ``validate_scenario`` are still importable from here.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from cosplay_envs.diplomacy.scenario import SCENARIO_FIELDS, validate_scenario
from cosplay_envs.diplomacy.text import POWERS, VICTORY_CENTRES, unit_location

__all__ = [
    "SCENARIO_FIELDS",
    "CHANNELS",
    "ProvinceBits",
    "common_board",
    "distances",
    "phase_facts",
    "phase_parts",
    "player_board",
    "power_predicates",
    "province_bits",
    "province_graph",
    "threatened_homes",
    "unit_owners",
    "validate_scenario",
]

#: Channels of the numeric board: one row per location (coasts included) plus a meta row.
CHANNELS = 8
_INT8 = np.dtype(np.int8)
_PHASE = re.compile(r"^([SFW])([0-9]{4})([MRA])$")


@cache
def phase_parts(phase: str) -> tuple[str, int, str]:
    """``"F1901R"`` -> ``("F", 1901, "R")``; ``("", 0, "")`` once the game is ``COMPLETED``.

    Cached: a game has three phases a year, and every view of a phase asks.
    """
    match = _PHASE.match(phase)
    return (match.group(1), int(match.group(2)), match.group(3)) if match else ("", 0, "")


def unit_owners(units: Mapping[str, Sequence[str]]) -> dict[str, str]:
    """Province -> the power whose unit stands there (coasts folded), for every unit."""
    return {unit_location(u): p for p in POWERS for u in units.get(p, ())}


def threatened_homes(
    power: str,
    units: Mapping[str, Sequence[str]],
    centres: Mapping[str, Sequence[str]],
    homes: Sequence[str],
    neighbours: Mapping[str, Sequence[str]],
    owners: Mapping[str, str] | None = None,
) -> list[str]:
    """Home centres ``power`` holds, has no unit in, and that a foreign unit is adjacent to.

    ``owners`` is :func:`unit_owners` of ``units`` when the caller has it already.
    """
    if owners is None:
        owners = unit_owners(units)
    held = set(centres.get(power, ()))
    return [
        h
        for h in homes
        if h in held
        and owners.get(h) != power
        and any(owners.get(n, power) != power for n in neighbours.get(h, ()))
    ]


@dataclass(frozen=True)
class ProvinceBits:
    """The province graph as bit masks, so a power's neighbourhood is a few integer ops.

    Attributes:
        bit: province -> its own bit (``1 << index`` in sorted province order).
        around: province -> the bits of its adjacent provinces.
    """

    bit: dict[str, int]
    around: dict[str, int]


def province_bits(graph: Mapping[str, Sequence[str]]) -> ProvinceBits:
    """:class:`ProvinceBits` of a :func:`province_graph` (built once per map)."""
    provinces = sorted({*graph, *(n for ns in graph.values() for n in ns)})
    bit = {p: 1 << i for i, p in enumerate(provinces)}
    around = {p: sum(bit[n] for n in set(ns)) for p, ns in graph.items()}
    return ProvinceBits(bit, around)


def phase_facts(
    phase: str,
    units: Mapping[str, Sequence[str]],
    centres: Mapping[str, Sequence[str]],
    homes: Mapping[str, Sequence[str]],
    previous_centres: Mapping[str, int],
    bits: ProvinceBits,
) -> tuple[dict[str, dict[str, bool | int | str]], dict[str, list[str]]]:
    """:func:`power_predicates` and :func:`threatened_homes` of every power at once.

    The same facts, computed the way seven calls would share them: the unit map, the phase
    parts and the centre counts once, and each power's neighbourhood on bit masks
    (:class:`ProvinceBits`: the provinces around its frontier, masked by those foreign units
    stand in) instead of a set lookup per neighbour; this runs for every phase of every
    game. ``test_phase_facts_match_the_per_power_helpers`` holds it to the per-power helpers.
    Returns ``(predicates, threatened)``, keyed by power.
    """
    bit, around = bits.bit, bits.around
    # Each power's unit provinces as bits, and the bits of the provinces around them.
    # Engine unit strings are "A PAR" / "F STP/SC": the province is characters 2..4.
    unit_bits: dict[str, int] = {}
    unit_reach: dict[str, int] = {}
    for p in POWERS:
        here = near = 0
        for u in units.get(p, ()):
            here |= bit.get(u[2:5], 0)
            near |= around.get(u[2:5], 0)
        unit_bits[p], unit_reach[p] = here, near
    occupied = 0
    for here in unit_bits.values():
        occupied |= here
    season, year, kind = phase_parts(phase)
    counts = {p: len(centres.get(p, ())) for p in POWERS}
    top = max(counts.values())
    single_leader = list(counts.values()).count(top) == 1
    facts: dict[str, dict[str, bool | int | str]] = {}
    threatened: dict[str, list[str]] = {}
    for power in POWERS:
        my_centres = centres.get(power, ())
        my_units = units.get(power, ())
        my_home = homes[power]
        held_homes = [h for h in my_home if h in my_centres]
        mine = unit_bits[power]
        foreign = occupied & ~mine
        # Held, not garrisoned by the power itself, and next to a foreign unit.
        threats = [h for h in held_homes if not mine & bit.get(h, 0) and foreign & around.get(h, 0)]
        reach = unit_reach[power]
        for province in my_centres:
            reach |= around.get(province, 0)
        adjacent = foreign & reach
        # POWERS is sorted, so the first power with the most centres wins a tie, as in
        # power_predicates' max over the sorted names.
        strongest, strongest_centres, touching = "", 0, 0
        if adjacent:
            for other in POWERS:
                if unit_bits[other] & adjacent:
                    touching += 1
                    if not strongest or counts[other] > strongest_centres:
                        strongest, strongest_centres = other, counts[other]
        fleets = sum([u[0] == "F" for u in my_units])
        centre_count, unit_count, held = len(my_centres), len(my_units), len(held_homes)
        builds = centre_count - unit_count if kind == "A" else 0
        threatened[power] = threats
        facts[power] = {
            "phase_type": kind,
            "season": season,
            "year": year,
            "centres": centre_count,
            "centre_change": centre_count - previous_centres.get(power, 0),
            "units": unit_count,
            "fleets": fleets,
            "armies": unit_count - fleets,
            "home_centres_held": held,
            "home_centres_lost": len(my_home) - held,
            "threatened_home_centres": len(threats),
            "enemy_units_adjacent": adjacent.bit_count(),
            "neighbour_powers": touching,
            "strongest_neighbour": strongest.lower(),
            "strongest_neighbour_centres": strongest_centres,
            "builds_pending": max(builds, 0),
            "disbands_pending": max(-builds, 0),
            "is_leader": centre_count == top and single_leader,
            "eliminated": not my_centres and not my_units,
            "solo_win": centre_count >= VICTORY_CENTRES,
        }
    return facts, threatened


def power_predicates(
    power: str,
    phase: str,
    units: Mapping[str, Sequence[str]],
    centres: Mapping[str, Sequence[str]],
    homes: Sequence[str],
    previous_centres: int,
    neighbours: Mapping[str, Sequence[str]],
    threatened: Sequence[str] | None = None,
    owners: Mapping[str, str] | None = None,
) -> dict[str, bool | int | str]:
    """Symbolic facts about one power, for the skill bank's contracts.

    Args:
        power: the power described.
        phase: the engine's short phase name (``"S1901M"``, or ``"COMPLETED"``).
        units: every power's units (``"A PAR"``, ``"F STP/SC"``), dislodged ones excluded.
        centres: every power's supply centres.
        homes: ``power``'s home centres.
        previous_centres: ``power``'s centre count before the last processed phase.
        neighbours: province -> adjacent provinces (coasts folded into the province).
        threatened: :func:`threatened_homes` of ``power`` if the caller has it already.
        owners: :func:`unit_owners` of ``units`` if the caller has it already.
    """
    if owners is None:
        owners = unit_owners(units)
    if threatened is None:
        threatened = threatened_homes(power, units, centres, homes, neighbours, owners)
    season, year, kind = phase_parts(phase)
    mine = set(centres.get(power, ()))
    my_units = list(units.get(power, ()))
    frontier = {unit_location(u) for u in my_units} | mine
    adjacent = {n for p in frontier for n in neighbours.get(p, ()) if owners.get(n, power) != power}
    touching = {owners[n] for n in adjacent}
    strengths = {p: len(centres.get(p, ())) for p in touching}
    strongest = max(sorted(strengths), key=lambda p: strengths[p]) if strengths else ""
    counts = [len(centres.get(p, ())) for p in POWERS]
    held_homes = [h for h in homes if h in mine]
    builds = len(mine) - len(my_units) if kind == "A" else 0
    return {
        "phase_type": kind,
        "season": season,
        "year": year,
        "centres": len(mine),
        "centre_change": len(mine) - previous_centres,
        "units": len(my_units),
        "fleets": sum(1 for u in my_units if u.startswith("F")),
        "armies": sum(1 for u in my_units if u.startswith("A")),
        "home_centres_held": len(held_homes),
        "home_centres_lost": len(homes) - len(held_homes),
        "threatened_home_centres": len(threatened),
        "enemy_units_adjacent": len(adjacent),
        "neighbour_powers": len(touching),
        "strongest_neighbour": strongest.lower(),
        "strongest_neighbour_centres": strengths.get(strongest, 0),
        "builds_pending": max(builds, 0),
        "disbands_pending": max(-builds, 0),
        "is_leader": len(mine) == max(counts) and counts.count(len(mine)) == 1,
        "eliminated": not mine and not my_units,
        "solo_win": len(mine) >= VICTORY_CENTRES,
    }


def common_board(
    rows: Mapping[str, int],
    phase: str,
    units: Mapping[str, Sequence[str]],
    retreats: Mapping[str, Sequence[str]],
    centres: Mapping[str, Sequence[str]],
    supply_centres: Sequence[str],
) -> bytes:
    """The numeric board every power shares, as a flat buffer for :func:`player_board`.

    One row per location (``rows``: location -> row, coasts included) plus a meta row,
    stored row-major (``row * CHANNELS + channel``). Channels: unit owner (0 none, 1..7 =
    AUSTRIA..TURKEY), unit type (1 army, 2 fleet), dislodged owner, dislodged type,
    supply-centre owner, is a supply centre, is the observer's home centre, is the
    observer's unit. Meta row: season (0 S, 1 F, 2 W), phase type (0 M, 1 R, 2 A),
    year - 1901, then (filled per observer) stage, observer, round, phases processed.
    """
    # Filled as bytes, not with numpy: one Python store per unit costs less than numpy's
    # per-call overhead on a board of 83 x 8 cells.
    width = CHANNELS
    flat = bytearray((len(rows) + 1) * width)
    for column, table in ((0, units), (2, retreats)):
        for index, power in enumerate(POWERS, start=1):
            for u in table.get(power, ()):
                at = rows[u[2:]] * width + column
                flat[at] = index
                flat[at + 1] = 1 if u[0] == "A" else 2
    for index, power in enumerate(POWERS, start=1):
        for c in centres.get(power, ()):
            flat[rows[c] * width + 4] = index
    for c in supply_centres:
        flat[rows[c] * width + 5] = 1
    season, year, phase_type = phase_parts(phase)
    if phase_type:
        meta = len(rows) * width
        flat[meta] = "SFW".index(season)
        flat[meta + 1] = "MRA".index(phase_type)
        flat[meta + 2] = min(max(year - 1901, 0), 127)
    return bytes(flat)


def player_board(
    common: bytes,
    power: str,
    unit_rows: Sequence[int],
    home_rows: Sequence[int],
    stage: int,
    round_index: int,
    processed: int,
) -> np.ndarray:
    """``power``'s numeric observation: the :func:`common_board` plus its own channels.

    ``unit_rows`` are the rows of ``power``'s units (channel 7), ``home_rows`` those of its
    home centres (channel 6). The array is writable and views a buffer of its own (a new
    ``bytearray``), so changing it changes nothing else.
    """
    width = CHANNELS
    flat = bytearray(common)
    for row in unit_rows:
        flat[row * width + 7] = 1
    for row in home_rows:
        flat[row * width + 6] = 1
    meta = len(flat) - width
    flat[meta + 3] = stage
    flat[meta + 4] = POWERS.index(power) + 1
    flat[meta + 5] = min(round_index, 127)
    flat[meta + 6] = min(processed, 127)
    return np.ndarray((len(flat) // width, width), _INT8, flat)


def province_graph(loc_abut: Mapping[str, Sequence[str]]) -> dict[str, list[str]]:
    """Province -> sorted adjacent provinces, with coasts folded into their province.

    The engine keys multi-coast provinces in lower case (``spa``) beside ``SPA/NC``; all of
    them fold into ``SPA``, so army and fleet adjacencies merge into one province graph.
    """
    graph: dict[str, set[str]] = {}
    for loc, abuts in loc_abut.items():
        province = loc.upper()[:3]
        graph.setdefault(province, set()).update(n.upper()[:3] for n in abuts)
    return {p: sorted(ns - {p}) for p, ns in sorted(graph.items())}


def distances(graph: Mapping[str, Sequence[str]], sources: Sequence[str]) -> dict[str, int]:
    """Breadth-first steps from the nearest of ``sources`` to every reachable province."""
    dist = {s: 0 for s in sources}
    frontier = sorted(dist)
    while frontier:
        nxt = []
        for p in frontier:
            for n in graph.get(p, ()):
                if n not in dist:
                    dist[n] = dist[p] + 1
                    nxt.append(n)
        frontier = nxt
    return dist
