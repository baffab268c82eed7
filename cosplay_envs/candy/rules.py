"""Candy Crush rules: an 8x8 match-3 board with four colours and no special candies.

Pure Python/numpy, no Gymnasium: the env adapter (``cosplay_envs.candy.env``) and the scripted
baseline (``cosplay_agents.baselines.candy``) both drive these functions, and the baseline
simulates moves with exactly the code the env scores them with.

Conventions:

* A board is an ``(8, 8)`` integer array, row 0 at the top, of colour indices ``0..3``.
  Two sentinels exist only inside a cascade: :data:`EMPTY` (a cleared cell waiting for
  gravity) and :data:`UNKNOWN` (a refilled cell whose colour a simulation does not know; it
  never matches anything).
* A *line* is a horizontal or vertical run of three or more equal colours.
* Action ids are lmgame-bench's numbering of the 112 adjacent swaps, stated in the env card
  (``docs/envs/candy.md``, "Action numbering") and computed by
  :mod:`cosplay_envs.candy.actions` (:func:`swap_cells`, :func:`action_id`), re-exported here.
* A cascade resolves every line of a wave at once, then applies gravity, then refills the
  empty cells at the top, and repeats until the board is stable (see :func:`resolve`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosplay_envs.candy.actions import (
    ACTION_NAMES,
    COLS,
    N_ACTIONS,
    N_VERTICAL,
    ROWS,
    SWAP_FIRST,
    SWAP_SECOND,
    action_id,
    action_name,
    swap_cells,
)

__all__ = [
    "ACTION_NAMES",
    "COLOUR_LETTERS",
    "COLOUR_NAMES",
    "COLS",
    "EMPTY",
    "N_ACTIONS",
    "N_COLOURS",
    "N_VERTICAL",
    "ROWS",
    "SCORINGS",
    "UNKNOWN",
    "Cascade",
    "Move",
    "action_id",
    "action_name",
    "apply_gravity",
    "has_matching_swap",
    "match_groups",
    "play",
    "matched_mask",
    "random_board",
    "reshuffle",
    "resolve",
    "saga_group_points",
    "swap",
    "swap_cells",
    "swap_clear_counts",
]

N_COLOURS = 4
COLOUR_LETTERS = "RGBY"
COLOUR_NAMES = ("red", "green", "blue", "yellow")
#: Cell cleared by a match, waiting for gravity and refill.
EMPTY = -2
#: Refilled cell of unknown colour in a simulation (``resolve(..., rng=None)``).
UNKNOWN = -1
#: ``"eliminated"``: 1 point per candy cleared (lmgame-bench). ``"saga"``: see
#: :func:`saga_group_points`, times the wave number.
SCORINGS = ("eliminated", "saga")

#: How many shuffles that keep the colour counts are tried before a fresh board is drawn.
_SHUFFLE_ATTEMPTS = 100


def matched_mask(board: np.ndarray) -> np.ndarray:
    """Cells that belong to a line, for one board or a stack of boards ``(..., 8, 8)``.

    Negative cells (:data:`EMPTY`, :data:`UNKNOWN`) never match, so a simulation that does not
    know the refilled colours counts only what is certain.
    """
    b = board
    east = b[..., :, :-1] == b[..., :, 1:]
    south = b[..., :-1, :] == b[..., 1:, :]
    h = east[..., :, :-1] & east[..., :, 1:] & (b[..., :, :-2] >= 0)
    v = south[..., :-1, :] & south[..., 1:, :] & (b[..., :-2, :] >= 0)
    mask = np.zeros(b.shape, dtype=bool)
    mask[..., :, :-2] |= h
    mask[..., :, 1:-1] |= h
    mask[..., :, 2:] |= h
    mask[..., :-2, :] |= v
    mask[..., 1:-1, :] |= v
    mask[..., 2:, :] |= v
    return mask


def swap(board: np.ndarray, action: int) -> np.ndarray:
    """A copy of ``board`` with the two cells of ``action`` exchanged."""
    flat = board.reshape(-1).copy()
    i, j = SWAP_FIRST[action], SWAP_SECOND[action]
    flat[i], flat[j] = flat[j], flat[i]
    return flat.reshape(board.shape)


def swap_clear_counts(board: np.ndarray) -> np.ndarray:
    """For every action, how many candies its swap would clear at once (before any cascade).

    The board must be stable (no line), which every observed board is; then a count above 0
    means the swap is a *matching swap*. All 112 swapped boards are checked in one vectorised
    pass, because this runs after every move (mask, text, deadlock check).
    """
    flat = board.reshape(-1)
    boards = np.repeat(flat[None, :], N_ACTIONS, axis=0)
    rows = np.arange(N_ACTIONS)
    boards[rows, SWAP_FIRST] = flat[SWAP_SECOND]
    boards[rows, SWAP_SECOND] = flat[SWAP_FIRST]
    return matched_mask(boards.reshape(N_ACTIONS, ROWS, COLS)).sum(axis=(1, 2))


def has_matching_swap(board: np.ndarray) -> bool:
    """Whether any swap on this stable board makes a line (False means deadlocked)."""
    return bool(swap_clear_counts(board).any())


def match_groups(board: np.ndarray) -> list[int]:
    """Sizes of the match groups on ``board``, largest first.

    A group is a set of lines that share a cell (an L, T or + shape is one group of 5);
    parallel lines side by side stay separate groups. Only Saga scoring needs groups.
    """
    runs: list[list[int]] = []
    for horizontal in (True, False):
        outer, inner = (ROWS, COLS) if horizontal else (COLS, ROWS)
        for a in range(outer):
            start = 0
            for b in range(1, inner + 1):
                cell = (a, start) if horizontal else (start, a)
                colour = int(board[cell])
                nxt = None if b == inner else int(board[(a, b) if horizontal else (b, a)])
                if nxt == colour:
                    continue
                if colour >= 0 and b - start >= 3:
                    runs.append(
                        [a * COLS + k if horizontal else k * COLS + a for k in range(start, b)]
                    )
                start = b
    parent = list(range(len(runs)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    owner: dict[int, int] = {}
    for i, run in enumerate(runs):
        for cell in run:
            if cell in owner:
                parent[root(i)] = root(owner[cell])
            else:
                owner[cell] = i
    cells: dict[int, set[int]] = {}
    for i, run in enumerate(runs):
        cells.setdefault(root(i), set()).update(run)
    return sorted((len(group) for group in cells.values()), reverse=True)


def saga_group_points(size: int) -> int:
    """Saga-style points for one match group: 3 -> 60, 4 -> 120, 5 -> 200, +60 per extra candy.

    The 60/120/200 table is Candy Crush Saga's (fan documentation, not official); groups
    larger than 5 only arise from overlapping lines, and earn 60 more per extra candy.
    """
    if size < 3:
        raise ValueError(f"a match group has at least 3 candies, got {size}")
    return {3: 60, 4: 120}.get(size, 200 + 60 * (size - 5))


def apply_gravity(board: np.ndarray) -> np.ndarray:
    """Let candies fall into :data:`EMPTY` cells; the empty cells end up at the top.

    A stable sort of "is filled" per column keeps the falling candies in order, so the whole
    board moves in one numpy call.
    """
    order = np.argsort(board != EMPTY, axis=0, kind="stable")
    return np.take_along_axis(board, order, axis=0)


def _refill(board: np.ndarray, rng: np.random.Generator | None) -> None:
    """Fill :data:`EMPTY` cells in place: from ``rng`` in row-major order, or :data:`UNKNOWN`."""
    flat = board.reshape(-1)
    empty = np.flatnonzero(flat == EMPTY)
    if rng is None:
        flat[empty] = UNKNOWN
    else:
        flat[empty] = rng.integers(0, N_COLOURS, size=empty.size)


@dataclass(frozen=True)
class Cascade:
    """The outcome of resolving a board: the stable board and what each wave cleared."""

    board: np.ndarray
    wave_eliminated: tuple[int, ...]
    wave_points: tuple[int, ...]

    @property
    def eliminated(self) -> int:
        """Candies cleared over all waves."""
        return sum(self.wave_eliminated)

    @property
    def points(self) -> int:
        """Points over all waves under the scoring the cascade was resolved with."""
        return sum(self.wave_points)

    @property
    def waves(self) -> int:
        """Number of waves (0 when the board was already stable)."""
        return len(self.wave_eliminated)


def resolve(
    board: np.ndarray, rng: np.random.Generator | None, scoring: str = "eliminated"
) -> Cascade:
    """Resolve every line, wave after wave, until the board is stable.

    One wave clears *all* lines present at once (a candy on two crossing lines is cleared and
    counted once), then gravity, then a refill of the empty cells from ``rng``. We resolve
    simultaneously rather than lmgame-bench's lowest-line-first passes because the result
    then does not depend on a scan order, and it is how the original game plays; with no
    special candies both count the same candies in the first wave.

    Args:
        board: a board, possibly with lines (it is not modified).
        rng: the generator for refills; ``None`` refills with :data:`UNKNOWN` (a simulation
            that counts only the certain part of the cascade).
        scoring: ``"eliminated"`` (points = candies) or ``"saga"`` (group points x wave).
    """
    if scoring not in SCORINGS:
        raise ValueError(f"scoring must be one of {SCORINGS}, got {scoring!r}")
    board = np.array(board, dtype=np.int64)
    eliminated: list[int] = []
    points: list[int] = []
    while True:
        mask = matched_mask(board)
        count = int(mask.sum())
        if count == 0:
            return Cascade(board, tuple(eliminated), tuple(points))
        wave = len(eliminated) + 1
        if scoring == "saga":
            points.append(wave * sum(saga_group_points(s) for s in match_groups(board)))
        else:
            points.append(count)
        eliminated.append(count)
        board[mask] = EMPTY
        board = apply_gravity(board)
        _refill(board, rng)


def _line_free_fill(rng: np.random.Generator, pool: list[int] | None) -> np.ndarray | None:
    """Fill a board cell by cell, never completing a line; ``None`` if the pool runs dry.

    Each cell draws among the colours that do not make three in a row with the two cells to
    its left or above, uniformly, or weighted by the remaining ``pool`` counts (a shuffle).
    """
    grid = [[EMPTY] * COLS for _ in range(ROWS)]
    remaining = list(pool) if pool is not None else None
    for r in range(ROWS):
        for c in range(COLS):
            allowed = [
                k
                for k in range(N_COLOURS)
                if not (c >= 2 and grid[r][c - 1] == k and grid[r][c - 2] == k)
                and not (r >= 2 and grid[r - 1][c] == k and grid[r - 2][c] == k)
                and (remaining is None or remaining[k] > 0)
            ]
            if not allowed:
                return None
            if remaining is None:
                colour = allowed[int(rng.integers(len(allowed)))]
            else:
                pick = int(rng.integers(sum(remaining[k] for k in allowed)))
                for colour in allowed:
                    pick -= remaining[colour]
                    if pick < 0:
                        break
                remaining[colour] -= 1
            grid[r][c] = colour
    return np.array(grid, dtype=np.int64)


def random_board(rng: np.random.Generator) -> np.ndarray:
    """A uniformly coloured start board with no line and at least one matching swap."""
    while True:
        board = _line_free_fill(rng, None)
        if board is not None and has_matching_swap(board):
            return board


def reshuffle(board: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Rearrange the same candies into a board with no line and at least one matching swap.

    Colour counts are kept, as in the original game. If no such arrangement turns up within
    a fixed number of tries (a pathological colour mix), a fresh :func:`random_board` is drawn
    instead, so the call always ends.
    """
    pool = np.bincount(board.reshape(-1), minlength=N_COLOURS).tolist()
    for _ in range(_SHUFFLE_ATTEMPTS):
        shuffled = _line_free_fill(rng, pool)
        if shuffled is not None and has_matching_swap(shuffled):
            return shuffled
    return random_board(rng)


@dataclass(frozen=True)
class Move:
    """One move played with :func:`play`: the board after it and what it earned."""

    action: int
    matched: bool
    cascade: Cascade
    reshuffled: bool
    #: :func:`swap_clear_counts` of the board after the move, computed once for the caller.
    clear_counts: np.ndarray

    @property
    def board(self) -> np.ndarray:
        """The stable board after the move (and after a reshuffle, if one was needed)."""
        return self.cascade.board


def play(
    board: np.ndarray,
    action: int,
    rng: np.random.Generator,
    scoring: str = "eliminated",
    reshuffle_deadlock: bool = True,
) -> Move:
    """Play one swap on a stable board.

    A matching swap is made and resolved (:func:`resolve`). A non-matching swap leaves the
    board as it was (the candies swap back) and earns nothing; the caller still counts the
    move. Afterwards a deadlocked board (no matching swap) is reshuffled, unscored, unless
    ``reshuffle_deadlock`` is False (the env skips it once no moves are left).
    """
    after = swap(board, action)
    matched = bool(matched_mask(after).any())
    cascade = resolve(after, rng, scoring) if matched else Cascade(board.copy(), (), ())
    counts = swap_clear_counts(cascade.board)
    reshuffled = reshuffle_deadlock and not counts.any()
    if reshuffled:
        stable = reshuffle(cascade.board, rng)
        cascade = Cascade(stable, cascade.wave_eliminated, cascade.wave_points)
        counts = swap_clear_counts(stable)
    return Move(action, matched, cascade, reshuffled, counts)
