"""Seeded scenario mutation for the six games (shared by the fuzz test and docs/reliability.md).

Each game has one valid scenario; a mutation drops a field, adds an unknown or a case-clashing
key, or replaces a value anywhere in the tree with a hostile one (huge and negative numbers,
wrong types, a 5,000-digit integer, deep nesting). The contract: ``reset`` either loads it
(and the env then steps) or raises :class:`~cosplay_envs.core.ScenarioError` (a
``ValueError`` naming the field); anything else is a failure.
"""

from __future__ import annotations

import copy
import random
import time
from collections.abc import Callable
from typing import Any

from cosplay_envs.core import ScenarioError

ROLES = ["Merlin", "Servant", "Servant", "Minion", "Assassin"]

#: One valid scenario per game.
BASES: dict[str, dict[str, Any]] = {
    "2048": {"board": [[2, 0, 0, 0], [0, 4, 0, 0], [0, 0, 0, 0], [0, 0, 0, 2]], "score": 8},
    "tetris": {
        "board": [[0] * 10 for _ in range(19)] + [[1] * 9 + [0]],
        "current": "T",
        "queue": ["I", "O", "S", "Z"],
        "lines": 1,
        "score": 40,
    },
    "candy": {
        "board": [[(r + 2 * c) % 4 for c in range(8)] for r in range(8)],
        "moves_left": 5,
        "score": 10,
    },
    "mario": {"start_noops": 2, "actions": [1, 1, 0]},
    "avalon": {"roles": ROLES, "leader": 1, "fails": [0], "rejections": 1},
    "diplomacy": {
        "phase": "F1901M",
        "units": {"FRANCE": ["A BUR"], "germany": ["F KIE"]},
        "centers": {"FRANCE": ["PAR"], "GERMANY": ["BER"]},
        "phases_processed": 1,
    },
}

HOSTILE: tuple[Any, ...] = (
    None,
    True,
    -1,
    0,
    1.5,
    float("nan"),
    2**63,
    10**5000,
    12000,
    "",
    "x" * 5000,
    "\x00\xff",
    [],
    {},
    [[[]]],
    {"a": {"b": {}}},
    ["A PAR"] * 3,
    "PAR",
)


def _paths(tree: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a node of ``tree`` (dict keys and list indices)."""
    out = [prefix] if prefix else []
    if isinstance(tree, dict):
        for key, value in tree.items():
            out += _paths(value, (*prefix, key))
    elif isinstance(tree, list):
        for i, value in enumerate(tree[:4]):  # the first few items of long lists suffice
            out += _paths(value, (*prefix, i))
    return out


def _parent(tree: Any, path: tuple) -> Any:
    for step in path[:-1]:
        tree = tree[step]
    return tree


def mutate(base: dict[str, Any], rng: random.Random) -> dict[str, Any]:
    """One mutation of ``base`` (a deep copy)."""
    state = copy.deepcopy(base)
    kind = rng.randrange(5)
    if kind == 0 and state:
        del state[rng.choice(sorted(state))]
    elif kind == 1:
        state[rng.choice(["bogus", "Board", "phase_procesed", "SCORE", "start_noop"])] = 1
    elif kind == 2:
        dicts = [p for p in _paths(state) if isinstance(_parent(state, p), dict)]
        path = rng.choice(dicts)
        parent = _parent(state, path)
        key = path[-1]
        if isinstance(key, str):  # the same key in another case, beside the first
            parent[key.swapcase() if key.swapcase() != key else key.upper() + "x"] = parent[key]
    else:
        path = rng.choice(_paths(state))
        _parent(state, path)[path[-1]] = rng.choice(HOSTILE)
    return state


def _show(state: Any) -> str:
    """``repr(state)``, short, even when it holds an integer too long to print."""
    try:
        return repr(state)[:300]
    except ValueError:
        return "<state with a huge integer>"


def run(
    game: str, reset: Callable[[dict[str, Any]], None], tries: int, seed: int = 0
) -> dict[str, Any]:
    """Feed ``tries`` mutations of ``game``'s base to ``reset``; count what happened."""
    rng = random.Random(f"{game}:{seed}")
    counts: dict[str, Any] = {"tries": 0, "loaded": 0, "refused": 0, "failures": []}
    reset(copy.deepcopy(BASES[game]))  # the base itself must load
    started = time.perf_counter()
    for _ in range(tries):
        state = mutate(BASES[game], rng)
        counts["tries"] += 1
        try:
            reset(state)
        except ScenarioError:
            counts["refused"] += 1
        except Exception as exc:  # the failure the fuzz looks for: anything but ScenarioError
            counts["failures"].append(f"{type(exc).__name__}: {str(exc)[:200]} <- {_show(state)}")
        else:
            counts["loaded"] += 1
    counts["seconds"] = round(time.perf_counter() - started, 2)
    return counts
