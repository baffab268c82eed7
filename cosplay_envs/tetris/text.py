"""Views of a Tetris game: the numeric observation, the predicates and the text an LLM reads.

Why a module of its own: the adapter (:mod:`cosplay_envs.tetris.env`) maps the rules onto
Gymnasium's API; what a player is *shown* (the board drawn in characters, the rotations of the
current piece, every legal placement with what it would do, the symbolic facts the skill bank
learns contracts over) is a separate concern with its own tests, and the bulk of the code. The
functions here only read a :class:`~cosplay_envs.tetris.rules.TetrisGame` and its
:class:`~cosplay_envs.tetris.rules.Previews`; like the rules they are pure Python/numpy, no
Gymnasium, so the adapter stays a thin map.
"""

from __future__ import annotations

from io import StringIO

import numpy as np

from cosplay_envs.tetris import rules

__all__ = ["action_effects", "encode", "predicates", "render_text"]


def encode(game: rules.TetrisGame, size: int) -> np.ndarray:
    """The numeric observation: the board row-major, then one-hot current and queued pieces.

    ``size`` is the observation's length, ``20 * 10 + 7 * (1 + preview)``.
    """
    numeric = np.zeros(size, dtype=np.int8)
    base = rules.ROWS * rules.COLS
    numeric[:base] = game.board.reshape(-1)
    for slot, piece in enumerate([game.current, *game.queue]):
        numeric[base + slot * len(rules.PIECES) + piece] = 1
    return numeric


def action_effects(previews: rules.Previews) -> dict[str, dict[str, int]]:
    """``info["action_effects"]``: each legal placement's preview, keyed by its name.

    The same numbers the text's placement lines print (``lines`` cleared, ``new_holes``,
    stack ``height`` after), read off the previews the env computes anyway, in action-id
    order like ``valid_actions``, as plain ints so the info stays JSON-safe.
    """
    legal = np.flatnonzero(previews.mask).tolist()
    lines = previews.lines.tolist()
    new_holes = previews.new_holes.tolist()
    heights = previews.height_after.tolist()
    return {
        rules.ACTION_NAMES[a]: {"lines": lines[a], "new_holes": new_holes[a], "height": heights[a]}
        for a in legal
    }


def predicates(game: rules.TetrisGame, previews: rules.Previews) -> dict[str, bool | int | str]:
    """The flat symbolic facts of the env card's Predicates section."""
    heights = game.heights
    holes = rules.count_holes(game.board, heights)
    bump = rules.bumpiness(heights)
    stack = int(heights.max())
    walls = np.concatenate([[rules.ROWS], heights, [rules.ROWS]])
    wells = np.minimum(walls[:-2], walls[2:]) - heights
    deepest = int(max(0, wells.max()))
    legal = np.flatnonzero(previews.mask)
    best = int(previews.lines[legal].max()) if legal.size else 0
    return {
        "holes": holes,
        "has_holes": holes > 0,
        "stack_height": stack,
        "height_bucket": _bucket(stack, ((5, "low"), (10, "medium"), (15, "high")), "critical"),
        "surface": _bucket(bump, ((5, "flat"), (12, "rough")), "jagged"),
        "well_present": deepest >= 3,
        "deepest_well": deepest,
        "can_clear_line": best > 0,
        "best_lines": best,
        "tetris_ready": best == 4,
        "clean_placements": int((previews.new_holes[legal] <= 0).sum()),
        "current_piece": rules.PIECES[game.current],
        "next_piece": rules.PIECES[game.queue[0]] if game.queue else "",
        "game_over": game.over,
    }


def render_text(game: rules.TetrisGame, previews: rules.Previews, score: int, scoring: str) -> str:
    """The text view of the env card's Text format (``score`` under ``scoring``)."""
    out = StringIO()
    letter = rules.PIECES[game.current]
    out.write(
        f"Tetris | score {score} ({scoring}) | lines {game.lines} | "
        f"level {game.level} | pieces {game.pieces}\n"
    )
    out.write("Board (row 0 at the top; '#' filled, '.' empty):\n")
    out.write("    " + "".join(str(c) for c in range(rules.COLS)) + "\n")
    for r, row in enumerate(game.board):
        out.write(f"{r:>3} " + "".join("#" if v else "." for v in row) + "\n")
    queue = ", ".join(rules.PIECES[p] for p in game.queue) or "(none)"
    out.write(f"Current piece: {letter}   Next: {queue}\n")
    shapes = [s for s in rules.SHAPES[game.current] if s is not None]
    out.write(f"Rotations of {letter} (leftmost cell = the column you name):\n")
    pictures = [rules.shape_picture(s) for s in shapes]
    out.write("  " + "".join(f"rot{s.rotation}".ljust(6) for s in shapes).rstrip() + "\n")
    for i in range(max(len(p) for p in pictures)):
        cells = "".join((p[i] if i < len(p) else "").ljust(6) for p in pictures)
        out.write("  " + cells.rstrip() + "\n")
    holes = rules.count_holes(game.board, game.heights)
    out.write(
        f"Stack height {int(game.heights.max())} | holes {holes} | "
        f"bumpiness {rules.bumpiness(game.heights)}\n"
    )
    legal = np.flatnonzero(previews.mask)
    if game.over or not legal.size:
        out.write("Game over: no legal placement.\n")
        return out.getvalue()
    out.write("Legal placements (action: lines cleared, new holes, stack height after):\n")
    for a in legal:
        out.write(
            f"  {rules.ACTION_NAMES[a]}: lines {int(previews.lines[a])}, "
            f"new holes {int(previews.new_holes[a])}, height {int(previews.height_after[a])}\n"
        )
    return out.getvalue()


def _bucket(value: int, bounds: tuple[tuple[int, str], ...], above: str) -> str:
    """Name of the first ``(upper, name)`` bound that ``value`` does not exceed."""
    for upper, name in bounds:
        if value <= upper:
            return name
    return above
