"""Scripted Tetris baseline: one-piece placement search with Dellacherie / El-Tetris weights.

The policy reads only the numeric observation (board and current piece) and the action mask,
simulates every legal placement with the env's own rules module, and scores the resulting
board with Pierre Dellacherie's six features, weighted as Islam El-Ashi's El-Tetris tuned them.
That simple one-ply search keeps a clean stack indefinitely, which is what makes it a strong
reference point against random play and LLM agents.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosplay_envs.tetris import rules

__all__ = ["EL_TETRIS_WEIGHTS", "DellacheriePolicy", "Features", "placement_features"]


@dataclass(frozen=True)
class Features:
    """Dellacherie's features of the board after one placement."""

    landing_height: float
    eroded_cells: int
    row_transitions: int
    column_transitions: int
    holes: int
    wells: int

    def as_array(self) -> np.ndarray:
        """The features in :data:`EL_TETRIS_WEIGHTS` order."""
        return np.array(
            [
                self.landing_height,
                self.eroded_cells,
                self.row_transitions,
                self.column_transitions,
                self.holes,
                self.wells,
            ],
            dtype=np.float64,
        )


#: El-Tetris weights for (landing height, eroded cells, row transitions, column transitions,
#: holes, cumulative wells); higher totals are better.
EL_TETRIS_WEIGHTS = np.array(
    [-4.500158825082766, 3.4181268101392694, -3.2178882868487753, -9.348695305445199,
     -7.899265427351652, -3.3855972247263626],
)  # fmt: skip


def placement_features(
    board: np.ndarray, heights: np.ndarray, piece: int, action: int
) -> Features | None:
    """Features of the board after placing ``piece`` by ``action``; ``None`` if illegal.

    Definitions (as Dellacherie's, with the walls and the floor counted as filled):
    landing height = level of the piece's middle row after it lands; eroded cells = lines
    cleared x piece cells removed with them; row / column transitions = filled-empty changes
    along each row (walls included) / each column (floor included); holes = covered empty
    cells; wells = for every column lower than both neighbours by depth d, 1 + 2 + ... + d.
    """
    rotation, column = rules.action_placement(action)
    placed = rules.drop(board, heights, piece, rotation, column)
    if placed is None:
        return None
    after = placed.board
    shape = rules.SHAPES[piece][rotation]
    assert shape is not None
    landing = placed.landing_level + (shape.height - 1) / 2
    # The walls and the floor are filled, so an empty edge cell beside one is a transition;
    # counted directly rather than by padding the board (which doubled the cost of a call).
    row_transitions = int(
        np.count_nonzero(np.diff(after, axis=1))
        + np.count_nonzero(after[:, 0] == 0)
        + np.count_nonzero(after[:, -1] == 0)
    )
    column_transitions = int(
        np.count_nonzero(np.diff(after, axis=0)) + np.count_nonzero(after[-1] == 0)
    )
    new_heights = rules.column_heights(after)
    holes = rules.count_holes(after, new_heights)
    walls = np.concatenate([[rules.ROWS], new_heights, [rules.ROWS]])
    depth = np.maximum(np.minimum(walls[:-2], walls[2:]) - new_heights, 0)
    wells = int((depth * (depth + 1) // 2).sum())
    return Features(
        landing_height=landing,
        eroded_cells=placed.lines * placed.eroded_cells,
        row_transitions=row_transitions,
        column_transitions=column_transitions,
        holes=holes,
        wells=wells,
    )


class DellacheriePolicy:
    """Greedy placement by El-Tetris-weighted Dellacherie features.

    Ties go to the lowest action id, so the policy is deterministic; ``seed`` is accepted for
    the common baseline constructor and does not change play.

    Args:
        seed: accepted for interface compatibility; the policy uses no randomness.
        weights: six feature weights overriding :data:`EL_TETRIS_WEIGHTS`.
    """

    name = "scripted"

    def __init__(self, seed: int | None = None, weights: Any = None) -> None:
        self.seed = seed
        chosen = EL_TETRIS_WEIGHTS if weights is None else np.asarray(weights, dtype=np.float64)
        if chosen.shape != (6,):
            raise ValueError(f"weights must hold 6 numbers, got shape {chosen.shape}")
        self.weights = chosen

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy is stateless and deterministic."""
        if seed is not None:
            self.seed = seed

    def act(self, observation: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        """The legal placement whose resulting board scores highest (the first on ties)."""
        numeric = np.asarray(observation["observation"])
        board = numeric[: rules.ROWS * rules.COLS].reshape(rules.ROWS, rules.COLS)
        piece = int(np.argmax(numeric[rules.ROWS * rules.COLS : rules.ROWS * rules.COLS + 7]))
        legal = np.flatnonzero(np.asarray(observation["action_mask"]))
        if legal.size == 0:
            return 0
        best_action, best_value = int(legal[0]), -np.inf
        for action, value in self.placement_values(board, piece, legal).items():
            if value > best_value:
                best_action, best_value = action, value
        return best_action

    def placement_values(
        self, board: np.ndarray, piece: int, actions: Iterable[int] | None = None
    ) -> dict[int, float]:
        """The weighted feature total of each legal placement (what :meth:`act` ranks).

        Keyed by action id in the order of ``actions`` (default: all 40 ids, ascending);
        illegal placements are left out. Public because the same numbers are the teacher's
        judgement of every option a learner is offered, and they must be the ones the policy
        itself maximises.
        """
        grid = np.asarray(board).reshape(rules.ROWS, rules.COLS).astype(np.uint8)
        heights = rules.column_heights(grid)
        values: dict[int, float] = {}
        for action in range(rules.N_ACTIONS) if actions is None else actions:
            features = placement_features(grid, heights, piece, int(action))
            if features is not None:
                values[int(action)] = float(features.as_array() @ self.weights)
        return values
