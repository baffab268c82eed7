"""``rgb_array`` frames of 2048: tiles in the original game's colours, with values."""

from __future__ import annotations

import numpy as np

from cosplay_envs.render import RGB, grid_frame, stamp_number

__all__ = ["TILE_COLOURS", "twenty48_frame"]

#: 2048 tile colours by log2 exponent (0 empty .. 11 = 2048; larger tiles reuse the last one),
#: the original game's palette.
TILE_COLOURS: tuple[RGB, ...] = (
    (205, 193, 180),
    (238, 228, 218),
    (237, 224, 200),
    (242, 177, 121),
    (245, 149, 99),
    (246, 124, 95),
    (246, 94, 59),
    (237, 207, 114),
    (237, 204, 97),
    (237, 200, 80),
    (237, 197, 63),
    (237, 194, 46),
    (60, 58, 50),
)
_BOARD_2048: RGB = (187, 173, 160)
_DARK_DIGITS: RGB = (119, 110, 101)
_LIGHT_DIGITS: RGB = (249, 246, 242)


def twenty48_frame(exponents: np.ndarray) -> np.ndarray:
    """The 2048 board (log2 exponents, 0 empty) as tiles in the game's colours, with values."""
    grid = np.asarray(exponents, dtype=np.int64)
    frame = grid_frame(grid, TILE_COLOURS, _BOARD_2048)
    for (r, c), k in np.ndenumerate(grid):
        if k:
            stamp_number(frame, r, c, 2 ** int(k), _DARK_DIGITS if k <= 2 else _LIGHT_DIGITS)
    return frame
