"""``rgb_array`` frames of Candy Crush: a coloured cell per candy (:mod:`cosplay_envs.render`)."""

from __future__ import annotations

import numpy as np

from cosplay_envs.render import RGB, grid_frame

__all__ = ["CANDY_COLOURS", "candy_frame"]

#: Candy colours by index: red, green, blue, yellow (the text view's R G B Y).
CANDY_COLOURS: tuple[RGB, ...] = ((220, 50, 47), (60, 180, 75), (38, 110, 220), (240, 200, 30))
_BOARD_CANDY: RGB = (40, 40, 48)


def candy_frame(colours: np.ndarray) -> np.ndarray:
    """The Candy board (colour indices 0-3) as coloured cells."""
    return grid_frame(np.asarray(colours, dtype=np.int64), CANDY_COLOURS, _BOARD_CANDY)
