"""Tetris rules: a 20x10 well, the seven tetrominoes from a 7-bag, macro placements.

Pure Python/numpy, no Gymnasium. The env adapter (``cosplay_envs.tetris.env``) and the scripted
baseline both build on this module, so a policy can simulate exactly what the env will do.

Conventions used everywhere here:

* The board is a ``(20, 10)`` ``uint8`` array of 0/1, row 0 at the top.
* A column's *height* is the number of rows from the floor up to and including its highest
  filled cell (0 for an empty column); *levels* count rows upward from the floor (level 0 is
  the bottom row, i.e. board row 19).
* A placement is ``(rotation, column)``. What the rotations are, how a placement is numbered,
  where the piece comes to rest and when that is legal are stated once, in the env card
  (``docs/envs/tetris.md``, "Spaces" and "Placements"); :func:`action_id` and
  :func:`action_placement` convert. Column heights alone decide where a piece rests and
  whether it fits, which is what makes the mask cheap.

The piece table, the action ids and the 7-bag are in :mod:`cosplay_envs.tetris.pieces`
(fixed before a game starts); this module re-exports them, so ``rules.SHAPES`` and the rest work
from here. What stays here is what a placement does: landing, locking, line clears, the
scoring rules and the game in progress.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cosplay_envs.tetris.pieces import (
    ACTION_NAMES,
    COLS,
    N_ACTIONS,
    N_ROTATIONS,
    PIECES,
    ROWS,
    SHAPES,
    SevenBag,
    Shape,
    action_id,
    action_placement,
    piece_index,
    shape_picture,
    spawn_column,
)

__all__ = [
    "ACTION_NAMES",
    "COLS",
    "N_ACTIONS",
    "PIECES",
    "ROWS",
    "SHAPES",
    "LockResult",
    "Placement",
    "Previews",
    "SevenBag",
    "Shape",
    "TetrisGame",
    "TetrisState",
    "action_id",
    "action_placement",
    "bumpiness",
    "column_heights",
    "count_holes",
    "drop",
    "illegal_reason",
    "legal_mask",
    "lmgame_points",
    "nes_points",
    "piece_index",
    "preview_placements",
    "shape_picture",
    "spawn_column",
    "spawn_fits",
]

#: NES points for 1-4 lines at level 0; multiplied by ``level + 1``.
NES_LINE_POINTS = (0, 40, 100, 300, 1200)


def spawn_fits(board: np.ndarray, piece: int) -> bool:
    """Whether ``piece`` can appear in its spawn shape with its box's top row on board row 0."""
    shape = SHAPES[piece][0]
    left = spawn_column(piece)
    return not any(board[i, left + j] for i, j in shape.cells)


def column_heights(board: np.ndarray) -> np.ndarray:
    """Height of each column (0 for an empty column)."""
    filled = board.any(axis=0)
    return np.where(filled, ROWS - board.argmax(axis=0), 0).astype(np.int64)


def count_holes(board: np.ndarray, heights: np.ndarray | None = None) -> int:
    """Empty cells that have a filled cell somewhere above them in their column."""
    if heights is None:
        heights = column_heights(board)
    return int(heights.sum()) - int(board.sum())


def bumpiness(heights: np.ndarray) -> int:
    """Sum of absolute height differences between neighbouring columns."""
    return int(np.abs(np.diff(heights)).sum())


def nes_points(lines: int, level: int) -> int:
    """NES score for clearing ``lines`` rows at once while at ``level``."""
    return NES_LINE_POINTS[lines] * (level + 1)


def lmgame_points(lines: int) -> int:
    """lmgame-bench reward for one locked piece: +1 for the piece, +10 per line."""
    return 1 + 10 * lines


def _landings(heights: np.ndarray, shape: Shape) -> np.ndarray:
    """Resting level of the box's bottom row at each leftmost column of ``shape``."""
    return (heights[shape.columns] - shape.bottom).max(axis=1)


def legal_mask(heights: np.ndarray, piece: int) -> np.ndarray:
    """``int8`` mask over the 40 ids: 1 where the dropped piece lies inside the board."""
    mask = np.zeros(N_ACTIONS, dtype=np.int8)
    for shape in SHAPES[piece]:
        if shape is None:
            continue
        fits = _landings(heights, shape) + shape.height <= ROWS
        base = action_id(shape.rotation, 0)
        mask[base : base + fits.size] = fits
    return mask


@dataclass(frozen=True)
class Placement:
    """The outcome of dropping one piece.

    Attributes:
        board: the board after the piece locked and full rows were removed.
        lines: rows cleared (0-4).
        landing_level: level of the piece box's bottom row where it came to rest.
        top_row: board row of the box's top row before clearing.
        eroded_cells: cells of the piece itself that vanished with the cleared rows.
    """

    board: np.ndarray
    lines: int
    landing_level: int
    top_row: int
    eroded_cells: int


def drop(
    board: np.ndarray,
    heights: np.ndarray,
    piece: int,
    rotation: int,
    column: int,
) -> Placement | None:
    """Drop ``piece`` at ``(rotation, column)``; ``None`` if that placement is not legal.

    ``heights`` must be ``column_heights(board)`` (callers keep it to avoid recomputing).
    The input board is not modified.
    """
    shape = SHAPES[piece][rotation] if 0 <= rotation < N_ROTATIONS else None
    if shape is None or not 0 <= column <= COLS - shape.width:
        return None
    level = int((heights[column : column + shape.width] - shape.bottom).max())
    top = ROWS - level - shape.height
    if top < 0:
        return None
    new = board.copy()
    new[top : top + shape.height, column : column + shape.width] |= shape.grid
    full = new[top : top + shape.height].all(axis=1)
    lines = int(full.sum())
    eroded = 0
    if lines:
        eroded = int(shape.row_cells[full].sum())
        rows = np.arange(top, top + shape.height)[full]
        kept = np.delete(new, rows, axis=0)
        new = np.vstack([np.zeros((lines, COLS), dtype=board.dtype), kept])
    return Placement(new, lines, level, top, eroded)


@dataclass(frozen=True)
class Previews:
    """What every legal placement of the current piece would do (index = action id).

    Entries for illegal ids are 0. ``new_holes`` is holes after minus holes before, so it can
    be negative when a line clear uncovers a hole.
    """

    mask: np.ndarray
    lines: np.ndarray
    new_holes: np.ndarray
    height_after: np.ndarray


def preview_placements(board: np.ndarray, heights: np.ndarray, piece: int) -> Previews:
    """Lines cleared, new holes and stack height after each legal placement.

    Vectorised per rotation from column heights and row fill counts; only the (rare)
    placements that clear lines are simulated cell by cell, because a clear reshapes heights.
    """
    mask = np.zeros(N_ACTIONS, dtype=np.int8)
    lines = np.zeros(N_ACTIONS, dtype=np.int64)
    new_holes = np.zeros(N_ACTIONS, dtype=np.int64)
    height_after = np.zeros(N_ACTIONS, dtype=np.int64)
    row_fill = board.sum(axis=1, dtype=np.int64)
    stack = int(heights.max())
    holes_before = count_holes(board, heights)
    for shape in SHAPES[piece]:
        if shape is None:
            continue
        levels = _landings(heights, shape)
        fits = levels + shape.height <= ROWS
        base = action_id(shape.rotation, 0)
        n = fits.size
        mask[base : base + n] = fits
        tops = np.where(fits, ROWS - levels - shape.height, 0)
        rows = tops[:, None] + np.arange(shape.height)[None, :]
        cleared = ((row_fill[rows] + shape.row_cells) == COLS).sum(axis=1)
        gaps = (levels[:, None] + shape.bottom - heights[shape.columns]).sum(axis=1)
        lines[base : base + n] = np.where(fits, cleared, 0)
        new_holes[base : base + n] = np.where(fits, gaps, 0)
        height_after[base : base + n] = np.where(fits, np.maximum(stack, levels + shape.height), 0)
        for col in np.flatnonzero(fits & (cleared > 0)):
            placed = drop(board, heights, piece, shape.rotation, int(col))
            assert placed is not None
            after = column_heights(placed.board)
            new_holes[base + col] = count_holes(placed.board, after) - holes_before
            height_after[base + col] = int(after.max())
    return Previews(mask, lines, new_holes, height_after)


@dataclass(frozen=True)
class LockResult:
    """What one legal placement did: rows cleared and the points under both scoring rules."""

    lines: int
    nes_points: int
    lmgame_points: int
    placement: Placement


@dataclass(frozen=True, eq=False)
class TetrisState:
    """A :class:`TetrisGame` without its generator, for snapshots (the board is read-only)."""

    board: np.ndarray
    current: int
    queue: tuple[int, ...]
    bag: tuple[int, ...]
    preview: int
    lines: int
    pieces: int
    nes_score: int
    lmgame_score: int


class TetrisGame:
    """A game in progress: board, current piece, preview queue, bag and tallies.

    The queue always holds ``preview`` pieces; after each lock the front of the queue becomes
    the current piece and the bag refills the back. The game is over once the new current
    piece cannot spawn (its spawn cells are taken) or has no legal placement at all.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        preview: int = 4,
        board: np.ndarray | None = None,
        current: int | None = None,
        queue: Sequence[int] | None = None,
        lines: int = 0,
    ) -> None:
        """Start a game; with no board/current/queue the pieces come from a fresh 7-bag.

        A given ``current`` and ``queue`` are played first; the bag then starts a new
        permutation for every piece after them.
        """
        self.bag = SevenBag(rng)
        self.preview = preview
        self.board = (
            np.zeros((ROWS, COLS), dtype=np.uint8) if board is None else board.astype(np.uint8)
        )
        self.current = self.bag.next() if current is None else int(current)
        given = [] if queue is None else [int(p) for p in queue]
        self.queue: deque[int] = deque(given[:preview])
        while len(self.queue) < preview:
            self.queue.append(self.bag.next())
        self.lines = lines
        self.pieces = 0
        self.nes_score = 0
        self.lmgame_score = 0
        self.heights = column_heights(self.board)
        self.mask = legal_mask(self.heights, self.current)
        self.over = not spawn_fits(self.board, self.current) or not self.mask.any()

    def state(self) -> TetrisState:
        """The game as a :class:`TetrisState`; :meth:`from_state` rebuilds it."""
        board = self.board.copy()
        board.flags.writeable = False
        return TetrisState(
            board, self.current, tuple(self.queue), self.bag.pending, self.preview,
            self.lines, self.pieces, self.nes_score, self.lmgame_score,
        )  # fmt: skip

    @classmethod
    def from_state(cls, state: TetrisState, rng: np.random.Generator) -> TetrisGame:
        """The game ``state`` describes, drawing its next bags from ``rng`` (nothing drawn now)."""
        game = cls(rng, state.preview, state.board, state.current, state.queue, state.lines)
        game.bag = SevenBag(rng, state.bag)
        game.pieces = state.pieces
        game.nes_score = state.nes_score
        game.lmgame_score = state.lmgame_score
        return game

    @property
    def level(self) -> int:
        """Level = lines // 10."""
        return self.lines // 10

    def place(self, action: int) -> LockResult | None:
        """Drop the current piece by action id; ``None`` (state unchanged) if it is illegal."""
        if self.over or not self.mask[action]:
            return None
        placed = drop(self.board, self.heights, self.current, *action_placement(action))
        assert placed is not None  # the mask said it fits
        nes = nes_points(placed.lines, self.level)
        lm = lmgame_points(placed.lines)
        self.board = placed.board
        self.lines += placed.lines
        self.pieces += 1
        self.nes_score += nes
        self.lmgame_score += lm
        self.heights = column_heights(self.board)
        self.current = self.queue.popleft() if self.queue else self.bag.next()
        if self.preview:
            self.queue.append(self.bag.next())
        self.mask = legal_mask(self.heights, self.current)
        self.over = not spawn_fits(self.board, self.current) or not self.mask.any()
        return LockResult(placed.lines, nes, lm, placed)


def illegal_reason(game: TetrisGame, action: int) -> str:
    """Why placement ``action`` is not legal for ``game``'s current piece, for ``info``."""
    name = ACTION_NAMES[action]
    letter = PIECES[game.current]
    if game.over:
        return f"{name}: the game is over"
    rotation, column = action_placement(action)
    shape = SHAPES[game.current][rotation]
    if shape is None:
        return f"{name}: rotation {rotation} of {letter} repeats an earlier rotation"
    last = COLS - shape.width
    if column > last:
        return f"{name}: {letter} rotation {rotation} is {shape.width} wide; last column {last}"
    return f"{name}: {letter} would stick out above the board"
