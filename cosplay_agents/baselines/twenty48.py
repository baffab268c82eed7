"""Expectimax baseline for 2048: the strong scripted policy CI plays against random.

The policy decodes the board from the numeric observation (log2 exponents) and searches with
the pure rules module: a max node tries every legal move, a chance node averages over every
empty cell receiving a 2 (p 0.9) or a 4 (p 0.1), and the leaves are the positions right after
a move, scored by a hand-weighted heuristic. The heuristic is the usual one for 2048 and is
a sum over the four rows and four columns, so it is precomputed for all 65536 four-tile lines
(once per process, on first use) and a leaf costs eight look-ups:

- empty cells (room to manoeuvre) and available merges, rewarded;
- monotonicity: tiles should rise steadily toward one end of each line; the penalty is the
  smaller of the two directions' violations, on the fourth power of the exponents, so
  disorder among big tiles costs far more than among small ones;
- smoothness: large exponent jumps between neighbours make merges unlikely, penalised;
- a small penalty on the sum of big tiles, which keeps the board compact;
- on the whole board, a bonus when the largest tile sits in a corner.

Depth counts player moves: ``depth=2`` is move, spawn, move, then the heuristic. When the
board is nearly full the branching is small and the danger high, so by default the search
goes one move deeper once at most ``deepen_at`` cells are empty.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from cosplay_envs.twenty48 import rules

__all__ = ["ExpectimaxPolicy", "evaluate"]

_EMPTY_WEIGHT = 270.0
_MERGE_WEIGHT = 700.0
_MONOTONIC_WEIGHT = 47.0
_SMOOTH_WEIGHT = 30.0
_SUM_WEIGHT = 11.0
_CORNER_WEIGHT = 500.0
#: Value of a position with no legal move; below any heuristic value a live board can get.
_LOSS = -1e9
_P_TWO = 1.0 - rules.FOUR_PROBABILITY


def _line_heuristic(line: tuple[int, ...]) -> float:
    """Heuristic value of one row or column of exponents (see the module docstring)."""
    tiles = [e for e in line if e]
    empty = len(line) - len(tiles)
    merges = sum(1 for a, b in zip(tiles, tiles[1:], strict=False) if a == b)
    smooth = sum(abs(a - b) for a, b in zip(tiles, tiles[1:], strict=False))
    rising = falling = 0.0
    for a, b in zip(line, line[1:], strict=False):
        if a > b:
            rising += a**4 - b**4  # breaks a line that should rise left to right
        else:
            falling += b**4 - a**4
    total = sum(e**3.5 for e in tiles)
    return (
        _EMPTY_WEIGHT * empty
        + _MERGE_WEIGHT * merges
        - _MONOTONIC_WEIGHT * min(rising, falling)
        - _SMOOTH_WEIGHT * smooth
        - _SUM_WEIGHT * total
    )


_HEURISTIC: list[float] = []


def _heuristic_table() -> list[float]:
    """The heuristic of every four-nibble line, built on first use."""
    if not _HEURISTIC:
        for key in range(1 << 16):
            line = ((key >> 12) & 15, (key >> 8) & 15, (key >> 4) & 15, key & 15)
            _HEURISTIC.append(_line_heuristic(line))
    return _HEURISTIC


def evaluate(board: rules.Board) -> float:
    """Heuristic value of a board: rows plus columns plus the corner bonus."""
    top = max(board)
    corner = (
        _CORNER_WEIGHT * top
        if board[0] == top or board[3] == top or board[12] == top or board[15] == top
        else 0.0
    )
    if top > 15:  # a 65536 tile does not fit the table's nibbles
        lines = [board[i : i + 4] for i in (0, 4, 8, 12)] + [board[c::4] for c in range(4)]
        return sum(_line_heuristic(line) for line in lines) + corner
    h = _heuristic_table()
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11, b12, b13, b14, b15 = board
    return (
        h[(b0 << 12) | (b1 << 8) | (b2 << 4) | b3]
        + h[(b4 << 12) | (b5 << 8) | (b6 << 4) | b7]
        + h[(b8 << 12) | (b9 << 8) | (b10 << 4) | b11]
        + h[(b12 << 12) | (b13 << 8) | (b14 << 4) | b15]
        + h[(b0 << 12) | (b4 << 8) | (b8 << 4) | b12]
        + h[(b1 << 12) | (b5 << 8) | (b9 << 4) | b13]
        + h[(b2 << 12) | (b6 << 8) | (b10 << 4) | b14]
        + h[(b3 << 12) | (b7 << 8) | (b11 << 4) | b15]
        + corner
    )


class ExpectimaxPolicy:
    """Expectimax search over moves and tile spawns with a line-table heuristic.

    Args:
        seed: accepted for the common policy signature; the search is deterministic (ties go
            to the lowest action id), so the seed changes nothing.
        depth: player moves searched (at least 1; 2 is the default and the documented
            baseline strength).
        deepen_at: search ``depth + 1`` moves when at most this many cells are empty
            (``-1`` never deepens).
    """

    name = "scripted"

    def __init__(self, seed: int | None = None, *, depth: int = 2, deepen_at: int = 3) -> None:
        if depth < 1:
            raise ValueError(f"depth must be at least 1, got {depth}")
        self.seed = seed
        self.depth = depth
        self.deepen_at = deepen_at
        self._cache: dict[tuple[rules.Board, int], float] = {}
        _heuristic_table()

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy keeps no state between moves."""
        if seed is not None:
            self.seed = seed

    def act(self, observation: Any, info: Mapping[str, Any]) -> int:
        """Return the move with the highest expected heuristic value."""
        grid = observation["observation"] if isinstance(observation, Mapping) else observation
        board = tuple(int(e) for e in np.asarray(grid).reshape(-1))
        return self.best_move(board)

    def best_move(self, board: rules.Board) -> int:
        """Search ``board`` (a tuple of 16 exponents); 0 when no move is legal."""
        best_action, best_value = 0, -np.inf
        for action, value in self.move_values(board).items():
            if value > best_value:
                best_action, best_value = action, value
        return best_action

    def move_values(self, board: rules.Board) -> dict[int, float]:
        """The searched value of each legal move of ``board`` (what :meth:`best_move` ranks).

        Also the teacher's judgement of a move made by someone else: training benchmarks
        score a decision by the value its move has here.
        """
        depth = self.depth + (1 if board.count(0) <= self.deepen_at else 0)
        self._cache = {}
        return {
            action: self._chance(rules.result_board(action, lines), depth - 1)
            for action, (changed, _, _, lines) in enumerate(rules.outcomes(board))
            if changed
        }

    def _chance(self, after: rules.Board, depth: int) -> float:
        """Expected value over the spawn that follows a move (``after`` is pre-spawn)."""
        if depth == 0:
            return evaluate(after)
        key = (after, depth)
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        empty = [i for i in range(16) if not after[i]]
        total = 0.0
        for cell in empty:
            head, tail = after[:cell], after[cell + 1 :]
            total += _P_TWO * self._max(head + (1,) + tail, depth)
            total += rules.FOUR_PROBABILITY * self._max(head + (2,) + tail, depth)
        value = total / len(empty)
        self._cache[key] = value
        return value

    def _max(self, board: rules.Board, depth: int) -> float:
        """Best value over the legal moves of ``board``; a dead board is a loss."""
        best = _LOSS
        for action, (changed, _, _, lines) in enumerate(rules.outcomes(board)):
            if changed:
                value = self._chance(rules.result_board(action, lines), depth - 1)
                if value > best:
                    best = value
        return best
