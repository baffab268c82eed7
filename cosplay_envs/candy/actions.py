"""Candy Crush action ids: lmgame-bench's numbering of the 112 adjacent swaps on an 8x8 board.

Why a module of its own: the numbering is a fixed table shared by everything that names a move
(the rules, the env's mask and text, the scripted baseline, LLM replies such as
``((3,4),(3,5))``), and it has nothing to do with how a swap plays out. The numbering is stated
once, in the env card (``docs/envs/candy.md``, "Action numbering"); :func:`swap_cells` and
:func:`action_id` are that table in code, and everything else calls them rather than redoing
the arithmetic. :mod:`cosplay_envs.candy.rules` re-exports every public name, so
``candy.action_id`` and the rest keep working through it.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ACTION_NAMES",
    "COLS",
    "N_ACTIONS",
    "N_VERTICAL",
    "ROWS",
    "SWAP_FIRST",
    "SWAP_SECOND",
    "action_id",
    "action_name",
    "swap_cells",
]

ROWS = 8
COLS = 8
#: Vertical swaps come first: (ROWS - 1) * COLS of them.
N_VERTICAL = (ROWS - 1) * COLS
N_ACTIONS = N_VERTICAL + ROWS * (COLS - 1)


def swap_cells(action: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """The two cells ``((r1, c1), (r2, c2))`` action ``action`` swaps (lmgame-bench order)."""
    if not 0 <= action < N_ACTIONS:
        raise ValueError(f"action {action} is outside 0..{N_ACTIONS - 1}")
    if action < N_VERTICAL:
        r, c = divmod(action, COLS)
        return (r, c), (r + 1, c)
    r, c = divmod(action - N_VERTICAL, COLS - 1)
    return (r, c), (r, c + 1)


def action_id(a: tuple[int, int], b: tuple[int, int]) -> int:
    """Action id of swapping cells ``a`` and ``b`` (in either order); they must be adjacent."""
    (r1, c1), (r2, c2) = sorted([tuple(a), tuple(b)])
    if not (0 <= r1 < ROWS and 0 <= c1 < COLS and 0 <= r2 < ROWS and 0 <= c2 < COLS):
        raise ValueError(f"cells {a} and {b} must lie on the {ROWS}x{COLS} board")
    if (r2 - r1, c2 - c1) == (1, 0):
        return r1 * COLS + c1
    if (r2 - r1, c2 - c1) == (0, 1):
        return N_VERTICAL + r1 * (COLS - 1) + c1
    raise ValueError(f"cells {a} and {b} are not orthogonally adjacent")


def action_name(action: int) -> str:
    """Canonical name of an action, ``((r1,c1),(r2,c2))``, the form LLM agents write."""
    (r1, c1), (r2, c2) = swap_cells(action)
    return f"(({r1},{c1}),({r2},{c2}))"


#: :func:`action_name` of every action, in id order (the env lists them after every move).
ACTION_NAMES: tuple[str, ...] = tuple(action_name(i) for i in range(N_ACTIONS))


def _action_table() -> tuple[np.ndarray, np.ndarray]:
    """Flat cell indices of the two cells each action swaps, in action-id order."""
    first, second = [], []
    for i in range(N_ACTIONS):
        (r1, c1), (r2, c2) = swap_cells(i)
        first.append(r1 * COLS + c1)
        second.append(r2 * COLS + c2)
    return np.array(first, dtype=np.intp), np.array(second, dtype=np.intp)


#: Flat (row-major) index of each action's first and second cell, in id order: what lets
#: :func:`cosplay_envs.candy.rules.swap_clear_counts` try all 112 swaps in one numpy pass.
SWAP_FIRST, SWAP_SECOND = _action_table()
