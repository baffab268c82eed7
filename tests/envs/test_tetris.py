"""Unit tests of the pure Tetris rules module (no Gymnasium involved)."""

from __future__ import annotations

import numpy as np
import pytest

from cosplay_envs.tetris import rules

# Piece indices named by their letters, as in the rules' PIECES order.
I, O, T, S, Z, J, L = range(7)  # noqa: E741


def empty() -> np.ndarray:
    return np.zeros((rules.ROWS, rules.COLS), dtype=np.uint8)


def board_from(rows: list[str]) -> np.ndarray:
    """Bottom-aligned board from strings of '#'/'.' (the last string is row 19)."""
    board = empty()
    for k, text in enumerate(reversed(rows)):
        board[rules.ROWS - 1 - k] = [ch == "#" for ch in text]
    return board


def test_distinct_rotations_and_spawn_columns() -> None:
    counts = {rules.PIECES[p]: sum(s is not None for s in rules.SHAPES[p]) for p in range(7)}
    assert counts == {"I": 2, "O": 1, "T": 4, "S": 2, "Z": 2, "J": 4, "L": 4}
    assert [rules.spawn_column(p) for p in range(7)] == [3, 4, 3, 3, 3, 3, 3]
    assert rules.shape_picture(rules.SHAPES[T][1]) == ["#.", "##", "#."]
    assert rules.shape_picture(rules.SHAPES[J][3]) == [".#", ".#", "##"]
    assert rules.shape_picture(rules.SHAPES[L][2]) == ["###", "#.."]
    assert rules.ACTION_NAMES[23] == "rot2_col3"
    assert rules.action_id(3, 7) == 37


def test_heights_holes_bumpiness() -> None:
    board = board_from(["..#.......", "#.#......#", "##.#.....#"])
    heights = rules.column_heights(board)
    assert heights.tolist() == [2, 1, 3, 1, 0, 0, 0, 0, 0, 2]
    assert rules.count_holes(board) == 1  # column 2, bottom row
    assert rules.bumpiness(heights) == 1 + 2 + 2 + 1 + 0 + 0 + 0 + 0 + 2


def test_empty_board_mask_counts_and_edges() -> None:
    heights = np.zeros(rules.COLS, dtype=np.int64)
    sizes = [int(rules.legal_mask(heights, p).sum()) for p in range(7)]
    assert sizes == [17, 9, 34, 17, 17, 34, 34]
    mask_i = rules.legal_mask(heights, I)
    assert np.flatnonzero(mask_i[:10]).tolist() == list(range(7))  # 4 wide: columns 0-6
    assert mask_i[10:20].all()  # vertical I fits every column
    assert not mask_i[20:].any()  # rotations 2 and 3 repeat 0 and 1
    mask_o = rules.legal_mask(heights, O)
    assert np.flatnonzero(mask_o).tolist() == list(range(9))


def test_mask_blocks_pieces_that_would_stick_out() -> None:
    board = empty()
    board[1:, 0] = 1  # column 0 is 19 tall, no row is full
    heights = rules.column_heights(board)
    mask_i = rules.legal_mask(heights, I)
    assert mask_i[rules.action_id(0, 0)] == 1  # flat I rests on top: row 0 exactly
    assert mask_i[rules.action_id(1, 0)] == 0  # vertical I would need rows -3..0
    assert mask_i[rules.action_id(1, 1)] == 1
    mask_o = rules.legal_mask(heights, O)
    assert mask_o[0] == 0 and mask_o[1] == 1
    assert rules.drop(board, heights, I, 1, 0) is None
    assert rules.drop(board, heights, I, 2, 0) is None  # duplicate rotation
    assert rules.drop(board, heights, I, 0, 7) is None  # off the right edge


def test_drop_rests_on_overhang() -> None:
    board = empty()
    board[10, 5] = 1  # a floating cell: the piece cannot pass it
    heights = rules.column_heights(board)
    placed = rules.drop(board, heights, I, 1, 5)
    assert placed is not None
    assert placed.landing_level == 10 and placed.top_row == 6 and placed.lines == 0
    assert placed.board[6:10, 5].tolist() == [1, 1, 1, 1]
    assert rules.count_holes(placed.board) == 9  # the 9 empty cells under row 10


def test_single_line_clear_shifts_rows_down() -> None:
    board = board_from([".........#", "....######"])
    heights = rules.column_heights(board)
    placed = rules.drop(board, heights, I, 0, 0)
    assert placed is not None
    assert placed.lines == 1 and placed.eroded_cells == 4
    expected = empty()
    expected[19, 9] = 1
    assert np.array_equal(placed.board, expected)
    assert rules.lmgame_points(placed.lines) == 11


def test_double_line_clear() -> None:
    board = board_from([".#########", ".#########"])
    placed = rules.drop(board, rules.column_heights(board), I, 1, 0)
    assert placed is not None
    assert placed.lines == 2 and placed.eroded_cells == 2 and placed.landing_level == 0
    expected = empty()
    expected[18:, 0] = 1  # the upper half of the vertical I drops to the floor
    assert np.array_equal(placed.board, expected)


def test_nes_points_table() -> None:
    assert [rules.nes_points(n, 0) for n in range(5)] == [0, 40, 100, 300, 1200]
    assert [rules.nes_points(n, 2) for n in range(5)] == [0, 120, 300, 900, 3600]
    assert rules.lmgame_points(4) == 41


def test_game_scores_with_level_before_clear() -> None:
    board = board_from([".#########"] * 4)
    game = rules.TetrisGame(np.random.default_rng(0), 4, board, I, [O, T, S, Z], lines=29)
    assert game.level == 2
    result = game.place(rules.action_id(1, 0))
    assert result is not None and result.lines == 4
    assert result.nes_points == 1200 * 3 and result.lmgame_points == 41
    assert (game.lines, game.level, game.nes_score, game.lmgame_score) == (33, 3, 3600, 41)
    assert not game.board.any()


def test_seven_bag_is_a_permutation_every_seven() -> None:
    bag = rules.SevenBag(np.random.default_rng(1234))
    pieces = bag.take(70)
    for k in range(0, 70, 7):
        assert sorted(pieces[k : k + 7]) == list(range(7))
    again = rules.SevenBag(np.random.default_rng(1234)).take(70)
    assert pieces == again
    assert pieces != rules.SevenBag(np.random.default_rng(1235)).take(70)


def test_preview_queue_advances() -> None:
    game = rules.TetrisGame(np.random.default_rng(7), preview=4)
    expected = rules.SevenBag(np.random.default_rng(7)).take(30)
    assert [game.current, *game.queue] == expected[:5]
    for k in range(20):
        previews = rules.preview_placements(game.board, game.heights, game.current)
        height = np.where(previews.mask == 1, previews.height_after, 99)
        assert game.place(int(np.argmin(height))) is not None
        assert [game.current, *game.queue] == expected[k + 1 : k + 6]
    assert game.pieces == 20


def test_scenario_pieces_come_before_fresh_bags() -> None:
    game = rules.TetrisGame(np.random.default_rng(3), 2, empty(), Z, [Z, Z])
    fresh = rules.SevenBag(np.random.default_rng(3)).take(7)
    assert [game.current, *game.queue] == [Z, Z, Z]
    game.place(0)
    game.place(0)
    assert [game.current, *game.queue] == [Z, *fresh[:2]]


def test_game_over_when_next_piece_cannot_spawn() -> None:
    board = empty()
    board[2:, 1:] = 1  # 18 rows of 9 cells: column 0 stays open, no row is full
    game = rules.TetrisGame(np.random.default_rng(0), 4, board, O, [T, I, I, I])
    assert not game.over
    assert game.place(rules.action_id(0, 4)) is not None  # O fills rows 0-1, columns 4-5
    assert game.over and not rules.spawn_fits(game.board, T)
    assert game.place(rules.action_id(0, 0)) is None  # nothing moves after game over


def test_game_over_when_piece_has_no_legal_placement() -> None:
    board = empty()
    board[0, [0, 1, 2, 3, 5, 6, 7, 8, 9]] = 1  # spawn cells of T stay free, columns are full
    assert rules.spawn_fits(board, T)
    assert not rules.legal_mask(rules.column_heights(board), T).any()
    assert rules.TetrisGame(np.random.default_rng(0), 4, board, T, [I, I, I, I]).over


def test_illegal_place_leaves_state_unchanged() -> None:
    game = rules.TetrisGame(np.random.default_rng(0), 4, empty(), O, [I, I, I, I])
    before = game.board.copy()
    assert game.place(rules.action_id(1, 0)) is None  # O has a single rotation
    assert game.place(9) is None  # O is 2 wide: last column is 8
    assert np.array_equal(game.board, before) and game.current == O and game.pieces == 0


@pytest.mark.parametrize("seed", range(6))
def test_previews_match_simulation(seed: int) -> None:
    """The vectorised previews agree with dropping each piece cell by cell."""
    rng = np.random.default_rng(seed)
    for _ in range(15):
        board = (rng.random((rules.ROWS, rules.COLS)) < 0.45).astype(np.uint8)
        board[: int(rng.integers(4, 16))] = 0
        board[board.all(axis=1), int(rng.integers(10))] = 0
        heights = rules.column_heights(board)
        holes = rules.count_holes(board, heights)
        for piece in range(7):
            previews = rules.preview_placements(board, heights, piece)
            assert np.array_equal(previews.mask, rules.legal_mask(heights, piece))
            for action in range(rules.N_ACTIONS):
                placed = rules.drop(board, heights, piece, *divmod(action, rules.COLS))
                assert (placed is not None) == bool(previews.mask[action])
                if placed is None:
                    continue
                after = rules.column_heights(placed.board)
                assert previews.lines[action] == placed.lines
                assert previews.new_holes[action] == rules.count_holes(placed.board) - holes
                assert previews.height_after[action] == after.max()


def test_preview_counts_a_clear_that_uncovers_a_hole() -> None:
    board = board_from(["#########.", "..#######."])  # row 19 has holes under row 18's cells
    heights = rules.column_heights(board)
    previews = rules.preview_placements(board, heights, I)
    action = rules.action_id(1, 9)
    assert previews.lines[action] == 1  # row 18 clears; row 19 still has two gaps
    assert previews.new_holes[action] == -2  # the two covered cells in row 19 become open
    assert previews.height_after[action] == 3  # three cells of the I remain in column 9


def test_piece_index_rejects_unknown_letters() -> None:
    assert rules.piece_index("t") == T
    for bad in ("X", "", "IO", 3):
        with pytest.raises(ValueError, match="unknown piece"):
            rules.piece_index(bad)  # type: ignore[arg-type]
