"""Pure rules of 2048 on a 4x4 board: slides, merges, spawns and game over.

A board is a tuple of 16 tile *exponents* in row-major order (0 = empty, ``k`` = tile
``2**k``). Exponents rather than values keep the state small and make a row of four tiles
fit in 16 bits, which is what makes the game fast: every slide is done on whole lines
through one precomputed table of all 65536 four-nibble lines (built once at import, about a
fifth of a second), so scoring all four directions of a board is 16 list look-ups instead of
16 little merge loops. Each direction reads its lines in the order that makes the slide go
toward index 0 of the line, so one table serves all four directions.

Lines holding an exponent of 16 or more (a 65536 tile, reachable only from a hand-written
scenario or an astronomically long game) do not fit in four bits and take the slower direct
path; both paths use :func:`slide_line`, and the tests check the table against it.

Exponent 17 (131072, the largest tile a 4x4 board can build in real play) is the cap: two
such tiles do not merge, so every tile stays inside the observation space ``[0, 17]``.
Randomness comes only from the ``numpy.random.Generator`` passed to :func:`spawn`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

__all__ = [
    "DIRECTIONS",
    "LINES",
    "DOWN",
    "FOUR_PROBABILITY",
    "LEFT",
    "MAX_EXPONENT",
    "RIGHT",
    "SIZE",
    "UP",
    "Board",
    "Effect",
    "Outcome",
    "Shape",
    "board_shape",
    "empty_cells",
    "from_values",
    "is_game_over",
    "line_key",
    "move",
    "new_game",
    "outcomes",
    "outcomes_small",
    "place",
    "result_board",
    "slide_effects",
    "slide_line",
    "spawn",
    "to_values",
]

SIZE = 4
N_CELLS = SIZE * SIZE
UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
#: Action names in action-id order (the Gymnasium-2048 / lmgame-bench numbering).
DIRECTIONS: tuple[str, str, str, str] = ("up", "right", "down", "left")
#: Largest exponent a tile may have; two tiles at the cap do not merge.
MAX_EXPONENT = 17
#: Probability that a spawned tile is a 4 rather than a 2.
FOUR_PROBABILITY = 0.1

Board = tuple[int, ...]
Line = tuple[int, int, int, int]
#: One direction's result: (board changes?, merge score, empty cells after the slide,
#: the four result lines in that direction's reading order). A plain tuple because
#: :func:`outcomes` builds four of them per board and speed is the point of this module.
Outcome = tuple[bool, int, int, tuple[Line, Line, Line, Line]]
#: What one legal slide does before the new tile spawns: (tiles merged, points gained,
#: empty cells after the slide), then the :data:`Shape` of the board it leaves (corner,
#: ordered, pairs). See :func:`slide_effects`.
Effect = tuple[int, int, int, int, int, int]
#: How a board is arranged for the moves after it: (a largest tile sits in a corner, 0 or 1;
#: rows and columns in order, of 8; equal neighbours). See :func:`board_shape`.
Shape = tuple[int, int, int]


class _Generator(Protocol):
    """The one method of ``numpy.random.Generator`` the rules need."""

    def random(self) -> float:
        """A float uniform in ``[0, 1)``."""
        ...


#: Cell indices of each direction's four lines, read so the slide moves toward index 0.
LINES: tuple[tuple[Line, ...], ...] = (
    tuple((c, c + 4, c + 8, c + 12) for c in range(4)),  # up: columns top to bottom
    tuple((4 * r + 3, 4 * r + 2, 4 * r + 1, 4 * r) for r in range(4)),  # right
    tuple((c + 12, c + 8, c + 4, c) for c in range(4)),  # down: columns bottom to top
    tuple((4 * r, 4 * r + 1, 4 * r + 2, 4 * r + 3) for r in range(4)),  # left
)


def slide_line(line: Sequence[int]) -> tuple[Line, int]:
    """Slide one line of exponents toward index 0 and merge equal neighbours once.

    Returns the new line and the merge score: the sum of the values of the tiles formed.
    A tile formed by a merge does not merge again in the same move (``[1, 1, 2, 0]``, i.e.
    2 2 4 -, gives 4 4 - -, not 8), and merges pair from the leading edge (2 2 2 gives 4 2).
    """
    tiles = [e for e in line if e]
    out: list[int] = []
    score = 0
    i = 0
    while i < len(tiles):
        e = tiles[i]
        if i + 1 < len(tiles) and tiles[i + 1] == e and e < MAX_EXPONENT:
            out.append(e + 1)
            score += 1 << (e + 1)
            i += 2
        else:
            out.append(e)
            i += 1
    out.extend([0] * (SIZE - len(out)))
    return (out[0], out[1], out[2], out[3]), score


def line_key(a: int, b: int, c: int, d: int) -> int:
    """Pack four exponents (each below 16) into the 16-bit key of the slide table."""
    return (a << 12) | (b << 8) | (c << 4) | d


def _build_table() -> list[tuple[Line, int, int, bool]]:
    """Slide every four-nibble line once: (result, score, empties after, changed).

    Equal scores share one int object, which keeps the table near 12 MB.
    """
    table = []
    scores: dict[int, int] = {}
    for key in range(1 << 16):
        line = ((key >> 12) & 15, (key >> 8) & 15, (key >> 4) & 15, key & 15)
        result, score = slide_line(line)
        table.append((result, scores.setdefault(score, score), result.count(0), result != line))
    return table


#: Slide result of every line whose exponents are all below 16, indexed by :func:`line_key`.
_TABLE = _build_table()
#: ``_REVERSE[line_key(a, b, c, d)] == line_key(d, c, b, a)``: the right and down moves read
#: the same keys backwards, so the table is looked up through this instead of being doubled.
_REVERSE = [
    ((k & 15) << 12) | (((k >> 4) & 15) << 8) | (((k >> 8) & 15) << 4) | (k >> 12)
    for k in range(1 << 16)
]


def _direction(k0: int, k1: int, k2: int, k3: int) -> Outcome:
    """Combine the table entries of a direction's four lines into its :data:`Outcome`."""
    table = _TABLE
    a, sa, ea, xa = table[k0]
    b, sb, eb, xb = table[k1]
    c, sc, ec, xc = table[k2]
    d, sd, ed, xd = table[k3]
    return (xa or xb or xc or xd, sa + sb + sc + sd, ea + eb + ec + ed, (a, b, c, d))


def _outcome_slow(board: Board, lines: tuple[Line, ...]) -> Outcome:
    """One direction without the table, for boards holding a 65536 tile or larger."""
    score = empty = 0
    changed = False
    results = []
    for i, j, k, m in lines:
        line = (board[i], board[j], board[k], board[m])
        result, s = slide_line(line)
        results.append(result)
        score += s
        empty += result.count(0)
        changed = changed or result != line
    return changed, score, empty, (results[0], results[1], results[2], results[3])


def outcomes(board: Board) -> tuple[Outcome, Outcome, Outcome, Outcome]:
    """What each of the four moves (up, right, down, left) would do to ``board``.

    The env computes this once per step: it gives the action mask, the text's move preview
    and, for the action then taken, the next board without sliding again. Written out line
    by line because it is the inner loop of both the env and the expectimax baseline.
    """
    if max(board) > 15:
        return tuple(_outcome_slow(board, lines) for lines in LINES)  # type: ignore[return-value]
    return outcomes_small(board)


def outcomes_small(board: Board) -> tuple[Outcome, Outcome, Outcome, Outcome]:
    """:func:`outcomes` for a board whose exponents are all below 16 (tiles below 65536).

    The table path on its own, for a caller that already knows the largest exponent (the
    env keeps it for the text and predicates) and so need not scan the board twice.
    """
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11, b12, b13, b14, b15 = board
    r0 = (b0 << 12) | (b1 << 8) | (b2 << 4) | b3
    r1 = (b4 << 12) | (b5 << 8) | (b6 << 4) | b7
    r2 = (b8 << 12) | (b9 << 8) | (b10 << 4) | b11
    r3 = (b12 << 12) | (b13 << 8) | (b14 << 4) | b15
    c0 = (b0 << 12) | (b4 << 8) | (b8 << 4) | b12
    c1 = (b1 << 12) | (b5 << 8) | (b9 << 4) | b13
    c2 = (b2 << 12) | (b6 << 8) | (b10 << 4) | b14
    c3 = (b3 << 12) | (b7 << 8) | (b11 << 4) | b15
    rev = _REVERSE
    return (
        _direction(c0, c1, c2, c3),
        _direction(rev[r0], rev[r1], rev[r2], rev[r3]),
        _direction(rev[c0], rev[c1], rev[c2], rev[c3]),
        _direction(r0, r1, r2, r3),
    )


def result_board(direction: int, lines: tuple[Line, Line, Line, Line]) -> Board:
    """Assemble the board after a move from the result lines of its :data:`Outcome`."""
    a, b, c, d = lines
    if direction == LEFT:
        return a + b + c + d
    if direction == RIGHT:
        return a[::-1] + b[::-1] + c[::-1] + d[::-1]
    if direction == DOWN:
        a, b, c, d = a[::-1], b[::-1], c[::-1], d[::-1]
    return (
        a[0], b[0], c[0], d[0],
        a[1], b[1], c[1], d[1],
        a[2], b[2], c[2], d[2],
        a[3], b[3], c[3], d[3],
    )  # fmt: skip


def move(board: Board, direction: int) -> tuple[Board, int, bool]:
    """Slide ``board`` in ``direction``: (new board, merge score, whether it changed)."""
    if direction not in (UP, RIGHT, DOWN, LEFT):
        raise ValueError(
            f"direction must be 0 (up), 1 (right), 2 (down) or 3 (left), got {direction}"
        )
    changed, score, _, results = outcomes(board)[direction]
    return result_board(direction, results), score, changed


def _line_shape(line: Sequence[int]) -> tuple[int, int]:
    """One line's (in order, equal neighbours): see :func:`board_shape`."""
    a, b, c, d = line
    ordered = int(a <= b <= c <= d or a >= b >= c >= d)
    tiles = [e for e in line if e]
    pairs = sum(1 for x, y in zip(tiles, tiles[1:], strict=False) if x == y and x < MAX_EXPONENT)
    return ordered, pairs


#: ``in order + 16 * equal neighbours`` of every four-nibble line: a board's eight lines sum
#: without carrying (at most 8 in order), so :func:`board_shape` is eight look-ups and a sum.
_SHAPE = [
    ordered | (pairs << 4)
    for ordered, pairs in map(_line_shape, (
        ((k >> 12) & 15, (k >> 8) & 15, (k >> 4) & 15, k & 15) for k in range(1 << 16)
    ))
]  # fmt: skip


def _after(key: int) -> tuple[int, int, int, int]:
    """What sliding line ``key`` leaves: its result's shape, spread, top and larger end.

    The spread puts the result's tile ``j`` in the low nibble of 16-bit word ``j``, so the
    spreads of a direction's four result lines, shifted by 12, 8, 4 and 0 and or-ed, hold the
    keys of the four lines across them (:func:`_effect`); the ends of a direction's first and
    last result lines are the board's corners. A line of two 15s slides to a 16, which
    overflows its nibble: :func:`slide_effects` takes the direct path for such boards.
    """
    result = a, b, c, d = _TABLE[key][0]
    ordered, pairs = _line_shape(result)
    spread = a | (b << 16) | (c << 32) | (d << 48)
    return ordered | (pairs << 4), spread, max(result), max(a, d)


_AFTER = [_after(key) for key in range(1 << 16)]


def _effect(merges: int, points: int, empty: int, k0: int, k1: int, k2: int, k3: int) -> Effect:
    """One legal slide's :data:`Effect` from its four input line keys, in reading order.

    The board after the slide is never built: the lines along the slide are read from
    :data:`_AFTER`, the lines across it from the or-ed spreads, and the corners are the ends
    of the first and last result lines, whichever the direction.
    """
    after, table = _AFTER, _SHAPE
    s0, w0, m0, e0 = after[k0]
    s1, w1, m1, _ = after[k1]
    s2, w2, m2, _ = after[k2]
    s3, w3, m3, e3 = after[k3]
    across = (w0 << 12) | (w1 << 8) | (w2 << 4) | w3
    total = (
        s0 + s1 + s2 + s3
        + table[across & 0xFFFF] + table[(across >> 16) & 0xFFFF]
        + table[(across >> 32) & 0xFFFF] + table[across >> 48]
    )  # fmt: skip
    top = max(m0, m1, m2, m3)
    return merges, points, empty, int(e0 == top or e3 == top), total & 15, total >> 4


def slide_effects(
    board: Board, moves: tuple[Outcome, Outcome, Outcome, Outcome] | None = None
) -> tuple[Effect | None, Effect | None, Effect | None, Effect | None]:
    """The :data:`Effect` of each move (up, right, down, left); ``None`` where it is illegal.

    ``moves`` is ``outcomes(board)`` when the caller already has it (the env does, every
    step), so this slides nothing: the points and the empty count are the outcome's, the
    merges follow from the empty count because every merge turns two tiles into one and
    nothing else changes the number of tiles (two capped tiles do not merge, so they count
    as no merge), and the shape comes from per-line tables. The result is what :func:`move`
    and :func:`board_shape` would give (the tests check it), at about the cost of
    :func:`outcomes` itself.
    """
    o0, o1, o2, o3 = outcomes(board) if moves is None else moves
    n = board.count(0)
    if max(board) > 14:  # the tables' keys hold exponents below 16, before and after
        return tuple(  # type: ignore[return-value]
            (o[2] - n, o[1], o[2], *board_shape(result_board(d, o[3]))) if o[0] else None
            for d, o in enumerate((o0, o1, o2, o3))
        )
    # outcomes_small's eight line keys, written out again: a helper both call would add ~0.3 us
    # to outcomes_small, the inner loop of the env and of the expectimax baseline.
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11, b12, b13, b14, b15 = board
    r0 = (b0 << 12) | (b1 << 8) | (b2 << 4) | b3
    r1 = (b4 << 12) | (b5 << 8) | (b6 << 4) | b7
    r2 = (b8 << 12) | (b9 << 8) | (b10 << 4) | b11
    r3 = (b12 << 12) | (b13 << 8) | (b14 << 4) | b15
    c0 = (b0 << 12) | (b4 << 8) | (b8 << 4) | b12
    c1 = (b1 << 12) | (b5 << 8) | (b9 << 4) | b13
    c2 = (b2 << 12) | (b6 << 8) | (b10 << 4) | b14
    c3 = (b3 << 12) | (b7 << 8) | (b11 << 4) | b15
    rev = _REVERSE
    # Written out, not a loop over the four: the env calls this on every step.
    return (
        _effect(o0[2] - n, o0[1], o0[2], c0, c1, c2, c3) if o0[0] else None,
        _effect(o1[2] - n, o1[1], o1[2], rev[r0], rev[r1], rev[r2], rev[r3]) if o1[0] else None,
        _effect(o2[2] - n, o2[1], o2[2], rev[c0], rev[c1], rev[c2], rev[c3]) if o2[0] else None,
        _effect(o3[2] - n, o3[1], o3[2], r0, r1, r2, r3) if o3[0] else None,
    )  # fmt: skip


def board_shape(board: Board) -> Shape:
    """How ``board`` is arranged for the moves after it: the :data:`Shape`.

    What the usual 2048 heuristics (the expectimax baseline's among them) reward beyond empty
    cells, as three small counts a reader can compare between moves:

    - **corner**: 1 when a largest tile sits in one of the four corners, else 0;
    - **ordered**: how many of the 4 rows and 4 columns are in order, their exponents never
      falling (or never rising) along the line, an empty cell counting as the smallest;
    - **pairs**: equal neighbours along rows and columns with empty cells skipped (the merges
      a next slide could make; two capped tiles are no pair). A tile equal to the one right of
      it and the one below it counts twice, and ``2 2 2`` in a line counts two.
    """
    top = max(board)
    corner = int(board[0] == top or board[3] == top or board[12] == top or board[15] == top)
    if top > 15:
        lines = [board[i : i + 4] for i in (0, 4, 8, 12)] + [board[c::4] for c in range(4)]
        shapes = [_line_shape(line) for line in lines]
        return corner, sum(o for o, _ in shapes), sum(p for _, p in shapes)
    t = _SHAPE
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11, b12, b13, b14, b15 = board
    total = (
        t[(b0 << 12) | (b1 << 8) | (b2 << 4) | b3]
        + t[(b4 << 12) | (b5 << 8) | (b6 << 4) | b7]
        + t[(b8 << 12) | (b9 << 8) | (b10 << 4) | b11]
        + t[(b12 << 12) | (b13 << 8) | (b14 << 4) | b15]
        + t[(b0 << 12) | (b4 << 8) | (b8 << 4) | b12]
        + t[(b1 << 12) | (b5 << 8) | (b9 << 4) | b13]
        + t[(b2 << 12) | (b6 << 8) | (b10 << 4) | b14]
        + t[(b3 << 12) | (b7 << 8) | (b11 << 4) | b15]
    )
    return corner, total & 15, total >> 4


def empty_cells(board: Board) -> list[int]:
    """Indices (row-major) of the empty cells."""
    return [i for i, e in enumerate(board) if not e]


def place(board: Board, cell: int, exponent: int) -> Board:
    """Return ``board`` with tile ``2**exponent`` put on ``cell``."""
    return board[:cell] + (exponent,) + board[cell + 1 :]


def spawn(board: Board, rng: _Generator) -> tuple[Board, int, int]:
    """Put a new tile on a uniformly chosen empty cell: a 2 with p 0.9, else a 4.

    Draws exactly one float ``u`` from ``rng``: with ``n`` empty cells, the integer part of
    ``u * n`` picks the cell and its fractional part (uniform on [0, 1) and independent of
    the cell) picks the value, so a seed fixes the whole game at half the cost of two draws.
    Returns (new board, cell index, exponent placed).
    """
    empty = [i for i in range(N_CELLS) if not board[i]]
    if not empty:
        raise ValueError("cannot spawn a tile on a full board")
    x = rng.random() * len(empty)
    i = int(x)
    cell = empty[i]
    exponent = 2 if x - i < FOUR_PROBABILITY else 1
    return board[:cell] + (exponent,) + board[cell + 1 :], cell, exponent


def new_game(rng: _Generator) -> Board:
    """An empty board with two spawned tiles, the standard 2048 start."""
    board: Board = (0,) * N_CELLS
    board, _, _ = spawn(board, rng)
    board, _, _ = spawn(board, rng)
    return board


def is_game_over(board: Board) -> bool:
    """True when no move changes the board (full and no equal neighbours)."""
    return not any(o[0] for o in outcomes(board))


def from_values(values: Sequence[Sequence[int]]) -> Board:
    """Convert a 4x4 grid of tile values (0 = empty) into a board of exponents.

    Raises ``ValueError`` for a value that is not 0 or a power of two from 2 to 2**17.
    """
    board = []
    for r, row in enumerate(values):
        for c, value in enumerate(row):
            v = int(value)
            if v == 0:
                board.append(0)
                continue
            e = v.bit_length() - 1
            if v < 2 or v != 1 << e or e > MAX_EXPONENT:
                raise ValueError(
                    f"tile {value} at row {r}, column {c} is not 0 or a power of two "
                    f"from 2 to {1 << MAX_EXPONENT}"
                )
            board.append(e)
    if len(board) != N_CELLS:
        raise ValueError(f"a board has {N_CELLS} cells, got {len(board)}")
    return tuple(board)


def to_values(board: Board) -> list[list[int]]:
    """The board as a 4x4 list of tile values (0 = empty)."""
    return [[(1 << e) if e else 0 for e in board[r * 4 : r * 4 + 4]] for r in range(SIZE)]
