"""``rgb_array`` frames of Tetris: the well's filled cells (:mod:`cosplay_envs.render`)."""

from __future__ import annotations

import numpy as np

from cosplay_envs.render import RGB, grid_frame

__all__ = ["TETRIS_COLOURS", "tetris_frame"]

#: Tetris: 0 empty, any filled cell light grey (the board stores occupancy only).
TETRIS_COLOURS: tuple[RGB, ...] = ((16, 16, 24), (200, 200, 210))
_BOARD_TETRIS: RGB = (60, 60, 72)


def tetris_frame(board: np.ndarray) -> np.ndarray:
    """The Tetris well (rows top to bottom, nonzero filled) as cells."""
    filled = (np.asarray(board) != 0).astype(np.int64)
    return grid_frame(filled, TETRIS_COLOURS, _BOARD_TETRIS)
