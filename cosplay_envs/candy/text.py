"""Views of a Candy Crush game: the predicates and the text an LLM reads.

Why a module of its own: the adapter (:mod:`cosplay_envs.candy.env`) maps the rules of
:mod:`cosplay_envs.candy.rules` onto Gymnasium's API; what a player is *shown* (the board with
row and column indices, the last move and its cascade, every matching swap with what it clears,
the symbolic facts the skill bank learns contracts over) is a separate concern with its own
tests. The functions here only read a board, its :func:`~cosplay_envs.candy.rules.swap_clear_counts`
and the last :class:`~cosplay_envs.candy.rules.Move`; like the rules they are pure
Python/numpy, no Gymnasium.
"""

from __future__ import annotations

import numpy as np

from cosplay_envs.candy import rules as candy

__all__ = ["describe_last", "predicates", "render_text"]


def predicates(
    board: np.ndarray, counts: np.ndarray, last: candy.Move | None, moves_left: int
) -> dict[str, bool | int | str]:
    """The flat symbolic facts of the env card's Predicates section."""
    matching = int(np.count_nonzero(counts))
    best = int(counts.max())
    waves = last.cascade.waves if last else 0
    colours = np.bincount(board.reshape(-1), minlength=candy.N_COLOURS)
    return {
        "matching_swaps_available": matching > 0,
        "matching_swaps": matching,
        "matching_swaps_bucket": _swaps_bucket(matching),
        "best_clear": best,
        "big_match_available": best >= 4,
        "moves_left_bucket": _moves_bucket(moves_left),
        "last_move_matched": bool(last and last.matched),
        "last_move_cascaded": waves >= 2,
        "dominant_colour": candy.COLOUR_LETTERS[int(np.argmax(colours))],
    }


def render_text(
    board: np.ndarray,
    counts: np.ndarray,
    last: candy.Move | None,
    score: int,
    moves_left: int,
    moves_used: int,
    reshuffles: int,
) -> str:
    """The text view of the env card's Text format."""
    lines = [
        f"Candy Crush 8x8, 4 colours. Score: {score}  "
        f"Moves left: {moves_left}  Moves used: {moves_used}",
        "Colours: "
        + " ".join(
            f"{k}={n}" for k, n in zip(candy.COLOUR_LETTERS, candy.COLOUR_NAMES, strict=True)
        ),
        "    " + " ".join(str(c) for c in range(candy.COLS)),
    ]
    for r in range(candy.ROWS):
        row = " ".join(candy.COLOUR_LETTERS[int(v)] for v in board[r])
        lines.append(f"  {r} {row}")
    lines.append("Last move: " + describe_last(last, reshuffles))
    matching = [int(i) for i in np.flatnonzero(counts)]
    if moves_left <= 0:
        lines.append("Game over: no moves left.")
    elif matching:
        lines.append(
            f"Matching swaps ({len(matching)}), as id ((r1,c1),(r2,c2)) -> candies cleared at once:"
        )
        lines.extend(f"  {i} {candy.ACTION_NAMES[i]} -> {int(counts[i])}" for i in matching)
    return "\n".join(lines)


def describe_last(last: candy.Move | None, reshuffles: int) -> str:
    """One line on the last move: what it cleared in which waves, or that it made no line."""
    if last is None:
        return "none yet" + (" (board reshuffled)" if reshuffles else "")
    name = candy.action_name(last.action)
    if not last.matched:
        text = f"{name} made no line (swapped back, move used, reward 0)"
    else:
        waves = last.cascade.wave_eliminated
        detail = "+".join(str(n) for n in waves)
        plural = "wave" if len(waves) == 1 else "waves"
        text = (
            f"{name} cleared {sum(waves)} candies in {len(waves)} {plural} ({detail}), "
            f"reward {last.cascade.points}"
        )
    return text + ("; no matching swap was left, board reshuffled" if last.reshuffled else "")


def _swaps_bucket(count: int) -> str:
    """Coarse size of the move set: what a strategy reacts to, stable across most moves."""
    if count == 0:
        return "none"
    if count <= 3:
        return "few"
    return "some" if count <= 9 else "many"


def _moves_bucket(moves_left: int) -> str:
    """Coarse moves left: ``many`` (> 20), ``some`` (6-20), ``few`` (1-5), ``none``."""
    if moves_left > 20:
        return "many"
    if moves_left > 5:
        return "some"
    return "few" if moves_left else "none"
