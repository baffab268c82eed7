"""From recorded trajectories to the per-seat sequences and predicate literals the stages use.

A :class:`~cosplay_agents.core.trajectory.Step` carries ``info["predicates"]`` as the acting seat
saw them *before* its action, so the state a segment ``[i, j)`` ends in is the predicates of
step ``j`` (the next decision). After the last step there is no next decision; the harness may
record the final predicates in ``meta["final_predicates"]`` (per seat, or flat), and otherwise
the last state is taken to be the last step's own predicates, so the very last action's effect
is simply not observed.

Literals: a boolean predicate gives ``"key"`` while it is true; any other value gives
``"key=value"``. As an *effect*, an integer predicate that rises or falls over a segment gives
only its trend literal ``"key:up"`` / ``"key:down"``: that is what makes numeric facts (score,
holes, empty cells) learnable as contracts, since their exact values rarely repeat.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cosplay_agents.core.trajectory import Step, Trajectory

__all__ = [
    "SeatSequence",
    "dominant",
    "intention_tag",
    "literals",
    "segment_effects",
    "sequences",
]

Predicates = Mapping[str, bool | int | str]


@dataclass(frozen=True)
class SeatSequence:
    """One seat's decisions in one episode, with the states between them.

    Attributes:
        episode_id: ``trajectory.episode_id`` (single seat) or ``episode_id/seat``.
        game: the game key.
        steps: the seat's steps, in order.
        states: ``len(steps) + 1`` predicate dicts; ``states[t]`` is the state before step t.
    """

    episode_id: str
    game: str
    steps: tuple[Step, ...]
    states: tuple[Predicates, ...]

    def __len__(self) -> int:
        return len(self.steps)


def sequences(trajectories: Iterable[Trajectory]) -> list[SeatSequence]:
    """Split trajectories into one :class:`SeatSequence` per seat that acted."""
    out: list[SeatSequence] = []
    for traj in trajectories:
        seats = list(dict.fromkeys(step.agent for step in traj.steps))
        final = traj.meta.get("final_predicates") if isinstance(traj.meta, Mapping) else None
        for seat in seats:
            steps = tuple(step for step in traj.steps if step.agent == seat)
            last: Predicates = steps[-1].predicates
            if isinstance(final, Mapping) and final:
                per_seat = final.get(seat)
                if isinstance(per_seat, Mapping):
                    last = per_seat
                elif all(not isinstance(v, Mapping) for v in final.values()):
                    last = final
            episode = traj.episode_id if len(seats) == 1 else f"{traj.episode_id}/{seat}"
            states = tuple(step.predicates for step in steps) + (last,)
            out.append(SeatSequence(episode, traj.game, steps, states))
    return out


def _value_literal(key: str, value: Any) -> str | None:
    if isinstance(value, bool):
        return key if value else None
    return f"{key}={value}"


def literals(state: Predicates, ignore: frozenset[str] = frozenset()) -> frozenset[str]:
    """Literals that hold in ``state`` (trend literals excluded: they need two states)."""
    out = []
    for key, value in state.items():
        if key in ignore:
            continue
        lit = _value_literal(key, value)
        if lit is not None:
            out.append(lit)
    return frozenset(out)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def segment_effects(
    start: Predicates, end: Predicates, ignore: frozenset[str] = frozenset()
) -> tuple[frozenset[str], frozenset[str]]:
    """Added and deleted literals from ``start`` to ``end`` (keys in ``ignore`` skipped).

    An integer predicate contributes only its trend (``key:up`` / ``key:down``, as an added
    literal): its exact values almost never repeat across instances, so they would only dilute
    the overlap with a contract.
    """
    added: list[str] = []
    deleted: list[str] = []
    for key in start.keys() | end.keys():
        if key in ignore:
            continue
        a, b = start.get(key), end.get(key)
        if a == b and type(a) is type(b):
            continue
        if _is_int(a) and _is_int(b):
            added.append(f"{key}:up" if b > a else f"{key}:down")
            continue
        old = None if a is None else _value_literal(key, a)
        new = None if b is None else _value_literal(key, b)
        if old is not None:
            deleted.append(old)
        if new is not None:
            added.append(new)
    return frozenset(added), frozenset(deleted)


def intention_tag(step: Step) -> str:
    """The intention tag of a step: ``"[MERGE] ..."`` -> ``"MERGE"``, else the raw text."""
    raw = step.extras.get("intention") if step.extras else None
    if not raw:
        return ""
    text = str(raw).strip()
    if text.startswith("[") and "]" in text:
        return text[1 : text.index("]")].strip().upper()
    return text


def dominant(values: Sequence[str]) -> str:
    """Most common non-empty value (ties broken alphabetically), ``""`` if none."""
    counts = Counter(v for v in values if v)
    if not counts:
        return ""
    best = max(counts.values())
    return min(v for v, c in counts.items() if c == best)
