"""A scripted Diplomacy bot: grab unowned supply centres, cover threatened homes, build.

It reads only ``info`` (the env's sorted legal orders, every power's units and centres, the
threatened home centres) and the standard map's adjacency, which it takes from the engine's
``Map`` to measure distances. Each movement phase it greedily assigns every unit its best
legal order: stay on a threatened home centre; move into (or, in Fall, stay on) a supply
centre it does not own, neutral ones first; otherwise step towards the nearest one. Units
left with nothing better support one of those moves. Retreats head for centres, builds fill
free home centres (a fleet when fleets fall below a third of the units), disbands drop the
units farthest from any target. It never sends press.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosplay_envs.diplomacy import board
from cosplay_envs.diplomacy.text import PASS, unit_location
from cosplay_envs.diplomacy_v0 import load_engine

__all__ = ["ScriptedDiplomacyPolicy"]

_MAP: dict[str, Any] = {}  # the standard map's graph and centres, loaded once


def _graph() -> dict[str, list[str]]:
    """The standard map's province graph, from the engine (an optional extra)."""
    if not _MAP:
        standard = load_engine().Map()
        _MAP["graph"] = board.province_graph(standard.loc_abut)
        _MAP["centres"] = sorted(standard.scs)
    return _MAP["graph"]


class ScriptedDiplomacyPolicy:
    """Greedy centre-grabbing orders with supports and home defence (see module docstring).

    Args:
        seed: seeds the generator that breaks ties between equally good orders.
    """

    name = "scripted"

    def __init__(self, seed: int | None = None, **keyword_options: Any) -> None:
        if keyword_options:
            raise TypeError(f"unknown options {sorted(keyword_options)}")
        self._seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Re-seed the tie-breaking generator (``None`` keeps its stream)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, observation: Any, info: Mapping[str, Any]) -> str:
        """Orders for every unit in an orders turn; ``PASS`` in negotiation."""
        legal: Mapping[str, Sequence[str]] = info.get("legal_orders") or {}
        if not legal:
            return PASS if PASS in (info.get("valid_actions") or []) else ""
        power, phase = str(info["power"]), str(info["phase"])
        centres: Mapping[str, Sequence[str]] = info["centers"]
        mine = set(centres.get(power, ()))
        owned = {c for cs in centres.values() for c in cs}
        graph = _graph()
        targets = sorted(set(_MAP["centres"]) - mine)
        dist = board.distances(graph, targets) if targets else {}
        if phase.endswith("A"):
            return "\n".join(self._adjust(legal, info, dist))
        if phase.endswith("R"):
            return "\n".join(self._retreat(legal, targets, mine, dist))
        return "\n".join(self._move(legal, info, power, targets, owned, dist))

    def _move(
        self,
        legal: Mapping[str, Sequence[str]],
        info: Mapping[str, Any],
        power: str,
        targets: Sequence[str],
        owned: set[str],
        dist: Mapping[str, int],
    ) -> list[str]:
        """Greedy assignment of the movement orders, then supports for idle units."""
        fall = str(info["phase"]).startswith("F")
        threatened = set(info.get("threatened_homes") or ())
        my_homes_held = set(info["centers"].get(power, ()))
        occupied = {unit_location(u) for u in info["units"].get(power, ())}
        candidates: list[tuple[float, float, str, str, str]] = []
        for unit, orders in sorted(legal.items()):
            here = unit_location(unit)
            for order in orders:
                parts = order.split()
                if parts[2] == "H":
                    dest = here
                    score = 0.5
                    if here in targets and fall:
                        score = 12.0  # stay to take the centre at the end of Fall
                    elif here in my_homes_held and self._enemy_near(here, info, power):
                        score = 11.0
                elif parts[2] == "-":
                    dest = parts[3][:3]
                    if dest in occupied:
                        continue  # never bounce off our own units
                    if dest in targets:
                        score = 10.0 + (2.0 if dest not in owned else 0.0)
                    elif dest in threatened:
                        score = 9.0
                    else:
                        score = 1.0 + dist.get(here, 99) - dist.get(dest, 99)
                else:
                    continue
                candidates.append((-score, float(self.rng.random()), unit, order, dest))
        chosen: dict[str, str] = {}
        used: set[str] = set()
        scores: dict[str, float] = {}
        for neg, _, unit, order, dest in sorted(candidates):
            if unit in chosen or dest in used:
                continue
            chosen[unit], scores[unit] = order, -neg
            used.add(dest)
        attacks = [o for u, o in chosen.items() if " - " in o and scores[u] >= 9.0]
        for unit in sorted(legal):
            if unit in chosen and scores[unit] >= 9.0:
                continue
            helping = [f"{unit} S {a}" for a in attacks if f"{unit} S {a}" in legal[unit]]
            if helping:
                chosen[unit] = helping[0]
            elif unit not in chosen:
                chosen[unit] = f"{unit} H"
        return [chosen[u] for u in sorted(chosen)]

    @staticmethod
    def _enemy_near(province: str, info: Mapping[str, Any], power: str) -> bool:
        """Whether a foreign unit stands next to ``province``."""
        near = set(_graph().get(province, ()))
        return any(
            unit_location(u) in near for p, us in info["units"].items() if p != power for u in us
        )

    @staticmethod
    def _retreat(
        legal: Mapping[str, Sequence[str]],
        targets: Sequence[str],
        mine: set[str],
        dist: Mapping[str, int],
    ) -> list[str]:
        """Retreat into a centre we want (or hold), else the closest to one; else disband."""

        def value(order: str) -> tuple[int, int, str]:
            dest = order.split()[-1][:3] if " R " in order else ""
            if not dest:
                return (3, 0, order)
            return (0 if dest in targets else 1 if dest in mine else 2, dist.get(dest, 99), order)

        return [min(orders, key=value) for _, orders in sorted(legal.items())]

    @staticmethod
    def _adjust(
        legal: Mapping[str, Sequence[str]], info: Mapping[str, Any], dist: Mapping[str, int]
    ) -> list[str]:
        """Builds on free home centres, or disbands of the units farthest from any target."""
        facts = info["predicates"]
        builds, disbands = int(facts["builds_pending"]), int(facts["disbands_pending"])
        orders: list[str] = []
        if builds:
            fleets, units = int(facts["fleets"]), int(facts["units"])
            for site in sorted(legal)[:builds]:
                options = legal[site]
                fleet = next((o for o in options if o.startswith("F ") and o.endswith(" B")), "")
                army = next((o for o in options if o.startswith("A ") and o.endswith(" B")), "")
                want_fleet = fleet and (not army or 3 * fleets < units)
                orders.append(fleet if want_fleet else army)  # one of them always exists
                fleets, units = fleets + bool(want_fleet), units + 1
        elif disbands:
            ranked = sorted(legal, key=lambda u: (-dist.get(unit_location(u), 99), u))
            orders = [f"{u} D" for u in ranked[:disbands] if f"{u} D" in legal[u]]
        return orders
