"""The engine-facing rules of the Diplomacy env: reading phases, checking and listing orders.

Everything here reads a game of the optional ``diplomacy`` engine (AGPLv3, the extra
``cosplay[diplomacy]``; the adapter loads it) and hands the adapter plain, sorted Python
data, so the same seed and actions give the same game whatever the string-hash seed (the
engine keeps sets and dicts whose order follows the hash). The engine is read through its
public ``Power`` attributes (``units``, ``centers``, ``retreats``) rather than the ``get_*``
helpers, which copy and re-split the same lists once per call; the content is the same.
No Gymnasium or PettingZoo here: this is the rules side of the game, like every game's
``rules`` module.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import chain
from typing import Any

from cosplay_envs.diplomacy import text as dt
from cosplay_envs.diplomacy.board import phase_parts

__all__ = [
    "DiplomacySnapshot",
    "PhaseBoard",
    "copy_game",
    "flat_orders",
    "phase_long",
    "previous_phase",
    "read_phase",
    "validate_orders",
]


@dataclass
class PhaseBoard:
    """One phase of the engine, copied out and sorted.

    Attributes:
        phase: the engine's short phase name (``"S1901M"``, ``"COMPLETED"``).
        units: power -> sorted units on the board (dislodged ones excluded).
        centres: power -> sorted supply centres.
        retreats: power -> sorted dislodged units.
        alive: the powers not eliminated, in :data:`~diplomacy_text.POWERS` order.
        builds: power -> centres minus units (adjustments: > 0 builds, < 0 disbands).
        legal: power -> unit or build site -> sorted legal orders (empty if nothing to order).
    """

    phase: str
    units: dict[str, list[str]]
    centres: dict[str, list[str]]
    retreats: dict[str, list[str]]
    alive: list[str]
    builds: dict[str, int]
    legal: dict[str, dict[str, list[str]]] = field(default_factory=dict)
    _keys: dict[str, dict[str, str]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def key_of(self, power: str, order: str) -> str | None:
        """The unit or build site a legal order of ``power`` is for; None if not legal.

        An order names its unit first (``A PAR - BUR`` is for ``A PAR``), so it is found
        in that unit's list. Builds and ``WAIVE`` are listed under their build site; they,
        and any line not in the engine's exact spelling, are looked up in a full order ->
        key map built on first need: agents that write the engine's spelling in movement
        and retreat phases never need it, and it is the largest thing a phase would build.
        """
        legal = self.legal[power]
        space = order.find(" ", 2)
        unit = order[:space] if space > 0 else order
        orders = legal.get(unit)
        if orders is not None and order in orders:
            return unit
        keys = self._keys.get(power)
        if keys is None:
            keys = self._keys[power] = {o: k for k, os in legal.items() for o in os}
        return keys.get(order)


def read_phase(game: Any, with_orders: bool = True) -> PhaseBoard:
    """Copy the current phase out of ``game``, every list sorted.

    ``with_orders=False`` skips the legal orders, the engine's most expensive call, for a
    phase nobody will order in (the phase cap was reached).
    """
    powers = game.powers
    units = {p: sorted(powers[p].units) for p in dt.POWERS}
    centres = {p: sorted(powers[p].centers) for p in dt.POWERS}
    retreats = {p: sorted(powers[p].retreats) for p in dt.POWERS}
    # The engine's Power.is_eliminated() test, on the lists just copied.
    alive = [p for p in dt.POWERS if units[p] or centres[p] or retreats[p]]
    builds = {p: len(centres[p]) - len(units[p]) for p in dt.POWERS}
    board = PhaseBoard(
        game.get_current_phase(),
        units,
        centres,
        retreats,
        alive,
        builds,
        {p: {} for p in dt.POWERS},
    )
    if not with_orders or game.is_game_done:
        return board
    possible = game.get_all_possible_orders()
    for power in alive:
        # Engine unit strings are "A PAR" / "F STP/SC": the province is characters 2..4.
        at = {u[2:5]: u for u in (*units[power], *retreats[power])}
        found = []
        for loc in game.get_orderable_locations(power):
            orders = possible.get(loc)
            if orders:
                found.append((at.get(loc[:3], loc), sorted(orders)))
        # Keyed in sorted order: a unit's orders all start with the unit, so in movement and
        # retreat phases the lists, read in this order, are already one sorted run.
        found.sort()
        board.legal[power] = dict(found)
    return board


def phase_long(game: Any, phase: str, stage: str) -> str:
    """The long name of ``phase`` (``SPRING 1901 MOVEMENT``), or the short one once over.

    ``phase`` is the engine's current short name, read once per phase by :func:`read_phase`
    (asking the engine again rebuilds it); the game is over when ``stage`` is ``"done"``.
    """
    if stage == "done" or not phase_parts(phase)[2]:
        return phase
    return dt.clean_text(game.map.phase_long(phase), 200)


def previous_phase(processed: Any) -> dict[str, Any]:
    """The orders and results of a phase, from what ``game.process()`` returned.

    ``process()`` hands back the phase it resolved (a ``GamePhaseData``); reading it costs
    nothing, while the engine's history lookups compare phase names the slow way. Each
    power's orders and each unit's results are sorted; units whose orders succeeded (an
    empty result list) are left out, and the text shows them as ``ok``.
    """
    orders, results = processed.orders, processed.results
    return {
        "phase": processed.name,
        "orders": {p: sorted(orders.get(p) or []) for p in dt.POWERS},
        "results": {u: sorted(map(str, rs)) for u, rs in results.items() if rs},
    }


def validate_orders(
    game: Any, board: PhaseBoard, power: str, action: str
) -> tuple[list[str], list[dict[str, str]]]:
    """Keep the legal orders of ``action`` (one per unit), with a reason for every drop.

    A line already in the engine's spelling is looked up as it is; others are tidied by
    :func:`~diplomacy_text.normalise_order` and, if still unknown but shaped like an order,
    spelled by the engine (aliases such as ``MID``). Returns the accepted orders sorted by
    unit and the rejected lines as ``{"line", "reason"}``.
    """
    accepted: dict[str, str] = {}
    rejected: list[dict[str, str]] = []
    builds = max(board.builds[power], 0) if board.phase.endswith("A") else None
    for line in dt.order_lines(action):
        if line.upper() == dt.PASS:
            continue
        # An exact legal order is its own normal form: normalising it changes nothing.
        order, key = line, board.key_of(power, line)
        if key is None:
            order = dt.normalise_order(line)
            key = board.key_of(power, order)
        if key is None and dt.plausible_order(order):
            order = _engine_spelling(game, power, order)
            key = board.key_of(power, order)
        if key is None:
            rejected.append({"line": line[:80], "reason": _why_illegal(board, power, order)})
        elif key in accepted:
            rejected.append({"line": line[:80], "reason": f"{key} already has an order"})
        elif (
            builds is not None
            and order.endswith(" B")
            and builds <= sum(o.endswith(" B") for o in accepted.values())
        ):
            rejected.append({"line": line[:80], "reason": f"only {builds} builds allowed"})
        else:
            accepted[key] = order
    return [accepted[k] for k in sorted(accepted)], rejected


def _engine_spelling(game: Any, power: str, order: str) -> str:
    """Ask the engine how it would spell ``order`` (aliases such as ``MID`` -> ``MAO``)."""
    try:
        game.set_orders(power, [order])
        spelled = game.get_orders(power)
    except (IndexError, KeyError, ValueError, AttributeError):
        spelled = []  # the engine's parser chokes on some fragments; those are illegal
    game.clear_orders(power)
    game.error = []
    if isinstance(spelled, dict):
        spelled = list(spelled.values())
    return str(spelled[0]) if len(spelled) == 1 else order


def _why_illegal(board: PhaseBoard, power: str, order: str) -> str:
    """A reason a user can act on, naming the unit when the order has one."""
    unit = " ".join(order.split()[:2])
    if not dt.plausible_order(order):
        return "not an order: write e.g. 'A PAR - BUR'"
    for other in dt.POWERS:
        if other != power and unit in board.units[other]:
            return f"{unit} belongs to {other}"
    if unit in board.legal[power]:
        return f"not a legal order for {unit}"
    return f"{power} has no unit or build site {unit} to order"


def flat_orders(legal: Mapping[str, Sequence[str]]) -> list[str]:
    """Every legal order of one power in one sorted list (its ``valid_actions``).

    With ``legal`` keyed in sorted order (as :func:`read_phase` builds it) the chained lists
    are one sorted run outside adjustments, which ``sorted`` checks in a single pass.
    """
    return sorted(chain.from_iterable(legal.values()))


@dataclass(frozen=True)
class DiplomacySnapshot:
    """A Diplomacy game in progress, from the env's ``snapshot()``.

    Attributes:
        game: a private copy of the engine's ``Game`` (:func:`copy_game`); ``restore`` copies
            it again, so the snapshot itself is never played on.
        state: ``(attribute, deep copy)`` pairs of the env: the AEC bookkeeping (agents,
            ``agent_selection``, rewards, ``_cumulative_rewards``, terminations, truncations,
            infos) and the turn structure with its per-phase data (phase board, legal orders,
            press, orders given, queue, rendered-text cache, phases processed).
        rng: the generator's state, or ``None`` if it was never made (the game draws nothing).
        config: ``(("max_phases", n), ("negotiation_rounds", k))`` of the env it came from.
    """

    game: Any
    state: tuple[tuple[str, Any], ...]
    rng: dict[str, Any] | None
    config: tuple[tuple[str, Any], ...]


#: Engine caches that are rebuilt (as new objects), never edited, once made: a copy may share them.
_SHARED_CACHES = ("convoy_paths_possible", "convoy_paths_dest")


def copy_game(game: Any) -> Any:
    """An independent copy of an engine ``Game``, sharing only what the engine never edits.

    The engine's own ``deepcopy`` copies the map once per history table (0.5-0.8 s): phase
    names in those tables keep a bound method of the map. This copy deep-copies every other
    attribute with the map pre-seeded in the memo (3 ms at the start, 9 ms after 19 phases,
    mostly the history tables), shares the map and the convoy caches (the engine replaces
    those, never edits them) and drops the unit-owner cache, which points at the original's
    ``Power`` objects and is rebuilt on first use.
    """
    memo: dict[int, Any] = {id(game.map): game.map}
    clone = object.__new__(type(game))
    for key in game._slots:
        if key in ("map", "powers", "renderer", "_unit_owner_cache", *_SHARED_CACHES):
            continue
        setattr(clone, key, copy.deepcopy(getattr(game, key), memo))
    for key in _SHARED_CACHES:
        setattr(clone, key, getattr(game, key))
    clone.map, clone.renderer, clone._unit_owner_cache = game.map, None, None
    clone.powers = {}
    for name, power in game.powers.items():
        clone.powers[name] = copy.deepcopy(power)  # the engine's Power copy leaves out game
        clone.powers[name].game = clone
    return clone
