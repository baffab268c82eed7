"""Rules unit tests for cosplay_envs.candy.rules, with hand-derived exact values.

Boards start from the pattern ``(r + 2c) % 4``: every row alternates two colours and every
column cycles through all four, so it has no line and no matching swap. Each test plants a
few cells on top of it; refills use ``rng=None`` (unknown candies, which never match), so
every count below follows from the rules alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosplay_envs.candy import rules as candy


def base() -> np.ndarray:
    return np.array([[(r + 2 * c) % 4 for c in range(8)] for r in range(8)], dtype=np.int64)


def planted(**cells: int) -> np.ndarray:
    """``planted(c0_0=1)`` sets cell (0, 0) to colour 1 on the base board."""
    board = base()
    for key, colour in cells.items():
        r, c = (int(v) for v in key[1:].split("_"))
        board[r, c] = colour
    assert not candy.matched_mask(board).any(), "test board must be stable"
    return board


THREE = {"c0_0": 1, "c0_1": 1}  # action 2 brings colour 1 up to (0, 2): row 0 = 1 1 1 2
FOUR = {"c0_0": 1, "c0_1": 1, "c0_3": 1}  # action 2: row 0 = 1 1 1 1 0
ELL = {"c0_0": 3, "c2_1": 3, "c0_2": 3, "c0_3": 3}  # action 56: (0,1..3) + (0..2,1)
CASCADE = {"c2_3": 1, "c1_0": 0, "c1_1": 0}  # action 11: row-1 line, then a falling 0 lines up


def test_base_board_is_deadlocked() -> None:
    assert not candy.matched_mask(base()).any()
    assert not candy.has_matching_swap(base())


@pytest.mark.parametrize(
    ("action", "cells"),
    [
        (0, ((0, 0), (1, 0))),
        (1, ((0, 1), (1, 1))),
        (8, ((1, 0), (2, 0))),
        (55, ((6, 7), (7, 7))),
        (56, ((0, 0), (0, 1))),
        (62, ((0, 6), (0, 7))),
        (63, ((1, 0), (1, 1))),
        (111, ((7, 6), (7, 7))),
    ],
)
def test_action_numbering(action: int, cells: tuple) -> None:
    assert candy.swap_cells(action) == cells
    assert candy.action_id(*cells) == action
    assert candy.action_id(cells[1], cells[0]) == action


def test_action_numbering_is_a_bijection() -> None:
    assert candy.N_ACTIONS == 112
    pairs = {candy.swap_cells(i) for i in range(candy.N_ACTIONS)}
    assert len(pairs) == 112
    assert all(candy.action_id(*candy.swap_cells(i)) == i for i in range(112))
    assert candy.action_name(56) == "((0,0),(0,1))"


@pytest.mark.parametrize("bad", [-1, 112])
def test_swap_cells_rejects_out_of_range(bad: int) -> None:
    with pytest.raises(ValueError, match="outside"):
        candy.swap_cells(bad)


def test_action_id_rejects_non_adjacent_cells() -> None:
    with pytest.raises(ValueError, match="adjacent"):
        candy.action_id((0, 0), (1, 1))
    with pytest.raises(ValueError, match="board"):
        candy.action_id((7, 7), (8, 7))


def test_three_match_clears_three() -> None:
    board = planted(**THREE)
    assert candy.swap_clear_counts(board)[2] == 3
    cascade = candy.resolve(candy.swap(board, 2), None)
    assert cascade.wave_eliminated == (3,)
    assert cascade.points == 3
    assert candy.resolve(candy.swap(board, 2), None, "saga").points == 60
    # the cleared cells of row 0 are refilled from above: unknown here
    assert list(cascade.board[0, :4]) == [candy.UNKNOWN] * 3 + [2]


def test_four_match_clears_four() -> None:
    board = planted(**FOUR)
    assert candy.swap_clear_counts(board)[2] == 4
    cascade = candy.resolve(candy.swap(board, 2), None)
    assert cascade.wave_eliminated == (4,)
    assert candy.resolve(candy.swap(board, 2), None, "saga").points == 120


def test_l_shape_counts_the_corner_once() -> None:
    board = planted(**ELL)
    after = candy.swap(board, 56)
    mask = candy.matched_mask(after)
    assert sorted(map(tuple, np.argwhere(mask).tolist())) == [
        (0, 1),
        (0, 2),
        (0, 3),
        (1, 1),
        (2, 1),
    ]
    assert candy.match_groups(after) == [5]
    assert candy.swap_clear_counts(board)[56] == 5
    assert candy.resolve(after, None).wave_eliminated == (5,)
    assert candy.resolve(after, None, "saga").points == 200


def test_cascade_wave_is_counted() -> None:
    board = planted(**CASCADE)
    assert candy.swap_clear_counts(board)[11] == 3  # only the first wave is visible at once
    cascade = candy.resolve(candy.swap(board, 11), None)
    assert cascade.wave_eliminated == (3, 3)
    assert cascade.eliminated == 6 and cascade.waves == 2
    # saga: 60 for the first wave's 3-line, 60 x 2 for the cascade's
    assert candy.resolve(candy.swap(board, 11), None, "saga").wave_points == (60, 120)


def test_groups_keep_parallel_lines_apart() -> None:
    board = base()
    board[0, :3] = 1
    board[1, :3] = 1
    assert candy.match_groups(board) == [3, 3]
    board = base()
    board[3, 1:7] = 2
    assert candy.match_groups(board) == [6]
    assert candy.saga_group_points(6) == 260


def test_plus_shape_is_one_group_of_five() -> None:
    board = base()
    board[1:4, 2] = 0  # with (2, 1) and (2, 3), already 0, a plus of five
    board[0, 2] = board[4, 2] = 1  # stop the column line at three
    assert list(board[2, :5]) == [2, 0, 0, 0, 2]
    assert candy.match_groups(board) == [5]
    assert int(candy.matched_mask(board).sum()) == 5


def test_saga_points_table() -> None:
    assert [candy.saga_group_points(n) for n in (3, 4, 5, 7)] == [60, 120, 200, 320]
    with pytest.raises(ValueError):
        candy.saga_group_points(2)


def test_gravity_drops_candies_and_keeps_order() -> None:
    board = base()
    board[5, 0] = candy.EMPTY
    board[7, 0] = candy.EMPTY
    column = list(candy.apply_gravity(board)[:, 0])
    assert column == [candy.EMPTY, candy.EMPTY, 0, 1, 2, 3, 0, 2]


def test_non_matching_swap_leaves_board_unchanged() -> None:
    board = planted(**THREE)
    assert candy.swap_clear_counts(board)[0] == 0
    move = candy.play(board, 0, np.random.default_rng(0))
    assert not move.matched
    assert move.cascade.points == 0 and move.cascade.waves == 0
    assert np.array_equal(move.board, board)


def test_matching_play_resolves_to_a_stable_board() -> None:
    board = planted(**CASCADE)
    move = candy.play(board, 11, np.random.default_rng(3))
    assert move.matched
    assert move.cascade.wave_eliminated[:1] == (3,)
    assert not candy.matched_mask(move.board).any()
    assert move.board.min() >= 0 and move.board.max() <= 3


def test_random_board_has_no_line_and_a_move() -> None:
    for seed in range(20):
        board = candy.random_board(np.random.default_rng(seed))
        assert board.shape == (8, 8)
        assert not candy.matched_mask(board).any()
        assert candy.has_matching_swap(board)
    a = candy.random_board(np.random.default_rng(5))
    b = candy.random_board(np.random.default_rng(5))
    assert np.array_equal(a, b)


def test_reshuffle_keeps_colours_and_unlocks_the_board() -> None:
    rng = np.random.default_rng(1)
    shuffled = candy.reshuffle(base(), rng)
    assert np.bincount(shuffled.reshape(-1), minlength=4).tolist() == [16, 16, 16, 16]
    assert not candy.matched_mask(shuffled).any()
    assert candy.has_matching_swap(shuffled)


def test_swap_clear_counts_match_single_swaps() -> None:
    board = candy.random_board(np.random.default_rng(11))
    counts = candy.swap_clear_counts(board)
    expected = [int(candy.matched_mask(candy.swap(board, i)).sum()) for i in range(112)]
    assert counts.tolist() == expected


def test_unknown_scoring_rejected() -> None:
    with pytest.raises(ValueError, match="scoring"):
        candy.resolve(base(), None, "points")
