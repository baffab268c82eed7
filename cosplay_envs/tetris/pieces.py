"""Tetris pieces: the seven tetrominoes, their rotations, the action ids and the 7-bag.

Why a module of its own: everything here is fixed before a game starts (the well's size, the
piece table with each distinct rotation precomputed, how a placement ``(rotation, column)``
maps to an action id, and the randomiser that deals the pieces), so the board rules in
:mod:`cosplay_envs.tetris.rules` and the scripted baseline read one table and never rebuild
it. :mod:`cosplay_envs.tetris.rules` re-exports every name, so ``rules.SHAPES`` and the rest
keep working through it.

What a rotation is, which rotations are distinct and how a placement is numbered are stated
once, in the env card (``docs/envs/tetris.md``, "Spaces" and "Placements"). Here they are
code: :data:`SHAPES` (a repeated rotation is ``None``), :func:`action_id` and its inverse
:func:`action_placement`, which everything else calls rather than redoing the arithmetic.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ACTION_NAMES",
    "COLS",
    "N_ACTIONS",
    "N_ROTATIONS",
    "PIECES",
    "ROWS",
    "SHAPES",
    "SevenBag",
    "Shape",
    "action_id",
    "action_placement",
    "piece_index",
    "shape_picture",
    "spawn_column",
]

ROWS = 20
COLS = 10
N_ROTATIONS = 4
N_ACTIONS = N_ROTATIONS * COLS
#: Piece letters; a piece's index in this string is its id in the numeric observation.
PIECES = "IOTSZJL"


def action_id(rotation: int, column: int) -> int:
    """The action id of a placement: the ids of one rotation are ``COLS`` in a row."""
    return rotation * COLS + column


def action_placement(action: int) -> tuple[int, int]:
    """The ``(rotation, column)`` placement action ``action`` names: :func:`action_id` undone."""
    rotation, column = divmod(action, COLS)
    return rotation, column


#: Name of every action id, ``rot{r}_col{c}``.
ACTION_NAMES: tuple[str, ...] = tuple(
    f"rot{r}_col{c}" for r, c in map(action_placement, range(N_ACTIONS))
)

# Spawn shapes (rotation 0), as in the Tetris Guideline: flat side down for T/J/L, I flat.
_SPAWN = {
    "I": ["####"],
    "O": ["##", "##"],
    "T": [".#.", "###"],
    "S": [".##", "##."],
    "Z": ["##.", ".##"],
    "J": ["#..", "###"],
    "L": ["..#", "###"],
}


@dataclass(frozen=True)
class Shape:
    """One rotation state of one piece, in its tight bounding box.

    Attributes:
        piece: the piece letter.
        rotation: clockwise quarter turns from the spawn shape.
        grid: the ``(height, width)`` 0/1 picture, row 0 at the top.
        cells: ``(row, col)`` of each of the four cells inside the box.
        bottom: per box column, how far its lowest cell sits above the box's bottom row.
        row_cells: per box row (top first), how many cells the piece has there.
        columns: ``(n_positions, width)`` board columns covered at each legal leftmost column.
    """

    piece: str
    rotation: int
    grid: np.ndarray
    cells: tuple[tuple[int, int], ...]
    bottom: np.ndarray
    row_cells: np.ndarray
    columns: np.ndarray

    @property
    def height(self) -> int:
        """Rows spanned by the shape."""
        return int(self.grid.shape[0])

    @property
    def width(self) -> int:
        """Columns spanned by the shape."""
        return int(self.grid.shape[1])


def _build_shapes() -> tuple[tuple[Shape | None, ...], ...]:
    """Every piece's distinct rotations; a rotation equal to an earlier one is ``None``."""
    table = []
    for piece in PIECES:
        spawn = np.array([[ch == "#" for ch in row] for row in _SPAWN[piece]], dtype=np.uint8)
        rotations: list[Shape | None] = []
        seen: list[np.ndarray] = []
        for r in range(N_ROTATIONS):
            grid = np.ascontiguousarray(np.rot90(spawn, -r))
            if any(g.shape == grid.shape and np.array_equal(g, grid) for g in seen):
                rotations.append(None)
                continue
            seen.append(grid)
            h, w = grid.shape
            lowest = [max(i for i in range(h) if grid[i, j]) for j in range(w)]
            rotations.append(
                Shape(
                    piece=piece,
                    rotation=r,
                    grid=grid,
                    cells=tuple((int(i), int(j)) for i, j in np.argwhere(grid)),
                    bottom=np.array([h - 1 - lo for lo in lowest], dtype=np.int64),
                    row_cells=grid.sum(axis=1).astype(np.int64),
                    columns=np.arange(COLS - w + 1)[:, None] + np.arange(w)[None, :],
                )
            )
        table.append(tuple(rotations))
    return tuple(table)


#: ``SHAPES[piece_index][rotation]``: the shape, or ``None`` for a duplicate rotation.
SHAPES = _build_shapes()


def spawn_column(piece: int) -> int:
    """Leftmost column of a newly spawned piece: centred, rounding left (I/T/S/Z/J/L 3, O 4)."""
    return (COLS - SHAPES[piece][0].width) // 2


class SevenBag:
    """The 7-bag randomiser: each consecutive group of seven pieces is a permutation of all 7.

    Draws one permutation per bag from the generator it is given, so the piece sequence is a
    pure function of the generator's state.
    """

    def __init__(self, rng: np.random.Generator, pending: Sequence[int] = ()) -> None:
        """``pending``: pieces left in the current bag (a restored game's), dealt first."""
        self._rng = rng
        self._bag: deque[int] = deque(pending)

    @property
    def pending(self) -> tuple[int, ...]:
        """The pieces left in the current bag, in the order they will come."""
        return tuple(self._bag)

    def next(self) -> int:
        """The next piece index (into :data:`PIECES`)."""
        if not self._bag:
            self._bag.extend(int(p) for p in self._rng.permutation(len(PIECES)))
        return self._bag.popleft()

    def take(self, n: int) -> list[int]:
        """The next ``n`` pieces."""
        return [self.next() for _ in range(n)]


def piece_index(letter: str) -> int:
    """Index of a piece letter; ``ValueError`` for anything that is not one of IOTSZJL."""
    if not isinstance(letter, str) or len(letter) != 1 or letter.upper() not in PIECES:
        raise ValueError(f"unknown piece {letter!r}; accepted: one of {', '.join(PIECES)}")
    return PIECES.index(letter.upper())


def shape_picture(shape: Shape, fill: str = "#") -> Sequence[str]:
    """The rows of a shape drawn with ``fill`` and ``.``, top row first."""
    return ["".join(fill if v else "." for v in row) for row in shape.grid]
