"""Unit tests of the pure 2048 rules (cosplay_envs.twenty48.rules), no Gymnasium involved."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cosplay_envs.twenty48 import rules


def exps(values: list[int]) -> tuple[int, ...]:
    """Tile values -> exponents."""
    return tuple(v.bit_length() - 1 if v else 0 for v in values)


def vals(line: tuple[int, ...]) -> list[int]:
    return [(1 << e) if e else 0 for e in line]


def slide(values: list[int]) -> tuple[list[int], int]:
    line, score = rules.slide_line(exps(values))
    return vals(line), score


@pytest.mark.parametrize(
    ("line", "expected", "score"),
    [
        ([2, 2, 2, 2], [4, 4, 0, 0], 8),
        ([2, 2, 4, 4], [4, 8, 0, 0], 12),
        ([4, 0, 4, 8], [8, 8, 0, 0], 8),  # the new 8 does not merge with the old 8
        ([2, 2, 4, 0], [4, 4, 0, 0], 4),  # no double merge into 8
        ([2, 2, 2, 0], [4, 2, 0, 0], 4),  # pairs from the leading edge
        ([2, 0, 0, 2], [4, 0, 0, 0], 4),
        ([0, 0, 0, 2], [2, 0, 0, 0], 0),
        ([2, 4, 8, 16], [2, 4, 8, 16], 0),
        ([8, 8, 8, 8], [16, 16, 0, 0], 32),
        ([1024, 1024, 0, 0], [2048, 0, 0, 0], 2048),
        ([0, 0, 0, 0], [0, 0, 0, 0], 0),
    ],
)
def test_slide_line_exact(line: list[int], expected: list[int], score: int) -> None:
    assert slide(line) == (expected, score)


def test_largest_tiles_do_not_merge_beyond_the_cap() -> None:
    cap = rules.MAX_EXPONENT
    assert rules.slide_line((cap, cap, 0, 0)) == ((cap, cap, 0, 0), 0)
    assert rules.slide_line((16, 16, 0, 0)) == ((17, 0, 0, 0), 1 << 17)


def test_table_matches_slide_line_on_every_line() -> None:
    for key in range(1 << 16):
        line = ((key >> 12) & 15, (key >> 8) & 15, (key >> 4) & 15, key & 15)
        result, score = rules.slide_line(line)
        entry = rules._TABLE[rules.line_key(*line)]
        assert entry == (result, score, result.count(0), result != line), line


GRID = [
    [2, 2, 0, 4],
    [0, 4, 4, 4],
    [2, 0, 2, 8],
    [2, 8, 0, 8],
]


def test_all_four_directions_on_a_board() -> None:
    board = rules.from_values(GRID)
    left, score, changed = rules.move(board, rules.LEFT)
    assert rules.to_values(left) == [[4, 4, 0, 0], [8, 4, 0, 0], [4, 8, 0, 0], [2, 16, 0, 0]]
    assert (score, changed) == (4 + 8 + 4 + 16, True)
    right, score, _ = rules.move(board, rules.RIGHT)
    assert rules.to_values(right) == [[0, 0, 4, 4], [0, 0, 4, 8], [0, 0, 4, 8], [0, 0, 2, 16]]
    assert score == 4 + 8 + 4 + 16
    up, score, _ = rules.move(board, rules.UP)
    assert rules.to_values(up) == [[4, 2, 4, 8], [2, 4, 2, 16], [0, 8, 0, 0], [0, 0, 0, 0]]
    assert score == 4 + 8 + 16
    down, score, _ = rules.move(board, rules.DOWN)
    assert rules.to_values(down) == [[0, 0, 0, 0], [0, 2, 0, 0], [2, 4, 4, 8], [4, 8, 2, 16]]
    assert score == 4 + 8 + 16


def test_outcomes_report_score_empties_and_legality() -> None:
    board = rules.from_values([[2, 4, 8, 16], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    out = rules.outcomes(board)
    assert [o[0] for o in out] == [False, False, True, False]  # only down moves anything
    assert [o[1] for o in out] == [0, 0, 0, 0]
    assert [o[2] for o in out] == [12, 12, 12, 12]
    for direction, (changed, score, empty, lines) in enumerate(out):
        assert rules.move(board, direction) == (
            rules.result_board(direction, lines),
            score,
            changed,
        )
        assert rules.result_board(direction, lines).count(0) == empty


def test_fast_and_slow_paths_agree_on_random_boards() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        board = tuple(int(e) for e in rng.integers(0, 16, 16))
        fast = rules.outcomes(board)
        slow = tuple(rules._outcome_slow(board, lines) for lines in rules.LINES)
        assert fast == slow == rules.outcomes_small(board)


def test_huge_tiles_take_the_direct_path() -> None:
    board = rules.from_values([[65536, 65536, 2, 2]] + [[0] * 4] * 3)
    after, score, changed = rules.move(board, rules.LEFT)
    assert rules.to_values(after)[0] == [131072, 4, 0, 0]
    assert (score, changed) == (131072 + 4, True)


def test_game_over_detection() -> None:
    dead = rules.from_values([[2, 4, 2, 4], [4, 2, 4, 2], [2, 4, 2, 4], [4, 2, 4, 2]])
    assert rules.is_game_over(dead)
    assert not any(o[0] for o in rules.outcomes(dead))
    full_with_merge = rules.from_values([[2, 2, 4, 8], [4, 8, 2, 4], [2, 4, 8, 2], [4, 2, 4, 8]])
    assert not rules.is_game_over(full_with_merge)
    assert rules.is_game_over((0,) * 16)  # by definition: nothing on the board can move


def test_spawn_is_the_documented_function_of_one_draw() -> None:
    # default_rng(0).random() = 0.6369...; 16 empty cells: 0.6369 * 16 = 10.19 -> cell 10,
    # fraction 0.19 >= 0.1 -> a 2 (exponent 1).
    board, cell, exponent = rules.spawn((0,) * 16, np.random.default_rng(0))
    assert (cell, exponent) == (10, 1)
    assert board == (0,) * 10 + (1,) + (0,) * 5


def test_spawn_uses_only_empty_cells_and_is_seeded() -> None:
    board = rules.from_values([[2, 0, 4, 0], [0, 8, 0, 0], [16, 0, 0, 32], [0, 0, 64, 0]])
    empty = set(rules.empty_cells(board))
    a = [rules.spawn(board, np.random.default_rng(9))[1:] for _ in range(3)]
    assert a[0] == a[1] == a[2]
    rng = np.random.default_rng(5)
    for _ in range(200):
        new, cell, exponent = rules.spawn(board, rng)
        assert cell in empty and exponent in (1, 2)
        assert new == rules.place(board, cell, exponent)


def test_spawn_distribution() -> None:
    rng = np.random.default_rng(2048)
    n = 40000
    cells = np.zeros(16)
    fours = 0
    for _ in range(n):
        _, cell, exponent = rules.spawn((0,) * 16, rng)
        cells[cell] += 1
        fours += exponent == 2
    assert abs(fours / n - 0.1) < 0.006  # ~4 standard errors
    assert np.all(np.abs(cells / n - 1 / 16) < 0.006)
    # value and cell independent: 4s are spread over the cells too
    rng = np.random.default_rng(1)
    draws = [rules.spawn((0,) * 16, rng)[1:] for _ in range(3000)]
    assert {cell for cell, exponent in draws if exponent == 2} == set(range(16))


def test_spawn_on_full_board_raises() -> None:
    with pytest.raises(ValueError, match="full board"):
        rules.spawn(tuple(range(1, 17)), np.random.default_rng(0))


def test_new_game_has_two_tiles() -> None:
    board = rules.new_game(np.random.default_rng(4))
    assert len(board) == 16
    assert sorted(e for e in board if e) in ([1, 1], [1, 2], [2, 2])
    assert board.count(0) == 14


def test_value_conversion_round_trip_and_errors() -> None:
    assert rules.to_values(rules.from_values(GRID)) == GRID
    for bad in (3, 1, -2, 1 << 18):
        grid = [row[:] for row in GRID]
        grid[2][1] = bad
        with pytest.raises(ValueError, match="row 2, column 1"):
            rules.from_values(grid)
    with pytest.raises(ValueError, match="16 cells"):
        rules.from_values([[2, 2]])
    with pytest.raises(ValueError, match="direction"):
        rules.move(rules.from_values(GRID), 4)


def test_move_is_pure() -> None:
    board = rules.from_values(GRID)
    snapshot = tuple(board)
    for direction in itertools.chain(range(4), range(4)):
        rules.move(board, direction)
    assert board == snapshot


def test_slide_effects_count_merges_points_and_empties() -> None:
    # Left: row 0 merges 2+2 and 4+4 (+4 +8), row 1 cannot move; up cannot move anything.
    board = rules.from_values([[2, 2, 4, 4], [8, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    up, right, down, left = rules.slide_effects(board)
    assert up is None
    # Right leaves . . 4 8 / . . . 8: the 8 in the top-right corner, every line in order,
    # the two 8s one pair.
    assert right == (2, 12, 13, 1, 8, 1)
    # Left leaves 4 8 . . / 8 . . .: no 8 in a corner; row 0 and column 0 (4 8) rise then
    # fall; nothing equal touches.
    assert left == (2, 12, 13, 0, 6, 0)
    # Down: 2 2 4 4 and the 8 fall to the bottom rows, nothing merges; it leaves
    # 2 . . . / 8 2 4 4: the 8 in a corner, row 3 out of order, the two 4s a pair.
    assert down == (0, 0, 11, 1, 7, 1)
    assert rules.slide_effects(board, rules.outcomes(board)) == (up, right, down, left)


def test_board_shape_counts_corner_ordered_lines_and_pairs() -> None:
    # The env card's scenario: 16 in the top-right corner, all 8 lines in order, and two
    # pairs down columns 2 (8 8) and 3 (16 16).
    board = rules.from_values([[2, 4, 8, 16], [0, 2, 8, 16], [0, 0, 2, 4], [0, 0, 0, 2]])
    assert rules.board_shape(board) == (1, 8, 2)
    # Empty cells are skipped for pairs (2 . 2 is a pair) but count as the smallest tile for
    # order (row 2 . 2 . and columns 2 4 . . are out of order; 4 4 4 . is in order); 4 4 4 is
    # two pairs. In order: rows 1-3 and column 3.
    board = rules.from_values([[2, 0, 2, 0], [4, 4, 4, 0], [0, 0, 0, 0], [0, 0, 0, 8]])
    assert rules.board_shape(board) == (1, 4, 3)


def test_capped_tiles_count_as_no_merge() -> None:
    cap = 1 << rules.MAX_EXPONENT
    board = rules.from_values([[cap, cap, 0, 0]] + [[0] * 4] * 3)
    up, right, down, left = rules.slide_effects(board)
    assert (up, left) == (None, None)
    # Either way the two capped tiles end on an edge with a corner, all lines in order, and
    # capped tiles are no pair.
    assert right == (0, 0, 14, 1, 8, 0) and down == (0, 0, 14, 1, 8, 0)


def merges_in(line: tuple[int, ...]) -> int:
    """Merges a slide toward index 0 makes: equal neighbours pair from the front, below the cap."""
    tiles = [e for e in line if e]
    merges = i = 0
    while i + 1 < len(tiles):
        if tiles[i] == tiles[i + 1] and tiles[i] < rules.MAX_EXPONENT:
            merges, i = merges + 1, i + 2
        else:
            i += 1
    return merges


def shape_of(board: tuple[int, ...]) -> tuple[int, int, int]:
    """The board's (corner, ordered, pairs), straight from the definition."""
    top = max(board)
    lines = [board[r * 4 : r * 4 + 4] for r in range(4)] + [board[c::4] for c in range(4)]
    ordered = sum(list(line) in (sorted(line), sorted(line, reverse=True)) for line in lines)
    pairs = 0
    for line in lines:
        tiles = [e for e in line if e]
        pairs += sum(a == b < rules.MAX_EXPONENT for a, b in zip(tiles, tiles[1:], strict=False))
    return int(top in (board[0], board[3], board[12], board[15])), ordered, pairs


def test_slide_effects_agree_with_move_on_random_boards() -> None:
    """Each effect is what ``move`` gives, the merges counted line by line, the shape that of
    the board ``move`` leaves; on both the table path and the direct one."""
    rng = np.random.default_rng(4)
    for n in range(800):
        # Every fourth board takes the direct path (a 65536 tile or more), every fourth a
        # table board that can make a 65536 (two 32768s), which the shape tables can't hold.
        top = (18, 16, 12, 12)[n % 4]
        board = tuple(int(e) for e in rng.integers(0, top, 16) * (rng.random(16) < 0.7))
        for direction, effect in enumerate(rules.slide_effects(board)):
            after, score, changed = rules.move(board, direction)
            if not changed:
                assert effect is None
                continue
            lines = rules.LINES[direction]
            merges = sum(merges_in(tuple(board[i] for i in line)) for line in lines)
            expected = (merges, score, after.count(0), *shape_of(after))
            assert effect == expected, (board, direction)
            assert rules.board_shape(after) == shape_of(after)
