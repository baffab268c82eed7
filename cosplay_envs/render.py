"""What every ``rgb_array`` frame of the board games is drawn with: cells, digits, numpy alone.

Why here and why numpy: ``gymnasium.utils.play``, ``RecordVideo`` and any video logger want
``render_mode="rgb_array"`` frames (``(H, W, 3)`` ``uint8``), but the text view is all the
games had. The frames are pure functions of the numeric board (no fonts, no PIL, no pygame),
so they are deterministic to the pixel and a test can check exact colours. Each game's
``render.py`` (e.g. :mod:`cosplay_envs.tetris.render`) holds its palette and frame function;
this module holds the shared pieces.

Layout: square cells of :data:`CELL` pixels separated (and framed) by :data:`GAP`-pixel lines
of the background colour, so cell ``(r, c)`` covers rows ``GAP + r * (CELL + GAP)`` to
``+ CELL`` and the same for columns (:func:`cell_origin`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "CELL",
    "GAP",
    "RGB",
    "cell_origin",
    "check_render_mode",
    "grid_frame",
    "stamp_number",
]

#: Cell side in pixels.
CELL = 32
#: Width of the lines between (and around) the cells.
GAP = 2

RGB = tuple[int, int, int]

# 3x5 digit glyphs, one string of 15 bits per digit (rows top to bottom).
_GLYPHS = {
    "0": "111101101101111",
    "1": "010110010010111",
    "2": "111001111100111",
    "3": "111001111001111",
    "4": "101101111001001",
    "5": "111100111001111",
    "6": "111100111101111",
    "7": "111001001001001",
    "8": "111101111101111",
    "9": "111101111001111",
}
_GLYPH_MASKS = {d: np.array([b == "1" for b in bits]).reshape(5, 3) for d, bits in _GLYPHS.items()}


def check_render_mode(mode: str | None, modes: Sequence[str]) -> str | None:
    """Return ``mode`` if it is ``None`` or one of ``modes``; else a ``ValueError`` naming them."""
    if mode is not None and mode not in modes:
        accepted = " or ".join(repr(m) for m in modes)
        raise ValueError(f"render_mode must be None or {accepted}, got {mode!r}")
    return mode


def cell_origin(r: int, c: int) -> tuple[int, int]:
    """Pixel (row, column) of the top-left corner of cell ``(r, c)``."""
    return GAP + r * (CELL + GAP), GAP + c * (CELL + GAP)


def grid_frame(cells: np.ndarray, palette: Sequence[RGB], background: RGB) -> np.ndarray:
    """A ``(H, W, 3)`` ``uint8`` image of a 2-D grid of palette indices.

    Indices past the palette take its last colour (2048's tiles beyond 2048).
    """
    grid = np.asarray(cells)
    rows, cols = grid.shape
    colours = np.asarray(palette, dtype=np.uint8)[np.minimum(grid, len(palette) - 1)]
    frame = np.empty((GAP + rows * (CELL + GAP), GAP + cols * (CELL + GAP), 3), dtype=np.uint8)
    frame[:] = background
    for (r, c), colour in zip(np.ndindex(rows, cols), colours.reshape(-1, 3), strict=True):
        y, x = cell_origin(r, c)
        frame[y : y + CELL, x : x + CELL] = colour
    return frame


def stamp_number(frame: np.ndarray, r: int, c: int, value: int, colour: RGB) -> None:
    """Write ``value`` centred in cell ``(r, c)`` with the 3x5 glyphs (scale 2, else 1)."""
    digits = str(value)
    scale = 2 if len(digits) <= 3 else 1
    width = len(digits) * 4 * scale - scale  # 3 columns per glyph + 1 spacing column
    height = 5 * scale
    y0, x0 = cell_origin(r, c)
    y = y0 + (CELL - height) // 2
    x = x0 + (CELL - width) // 2
    for digit in digits:
        mask = np.kron(_GLYPH_MASKS[digit], np.ones((scale, scale), dtype=bool))
        frame[y : y + height, x : x + 3 * scale][mask] = colour
        x += 4 * scale
