"""Scripted Candy Crush baseline: greedy over matching swaps with cascade simulation.

The policy decodes the board from the numeric observation and simulates every matching swap
with the env's own rules (:mod:`cosplay_envs.candy.rules`). By default the simulation refills
cleared cells with *unknown* candies, which never match, so a swap's value is the part of its
cascade that is certain: the candies it clears at once plus every wave caused by known
candies falling into place. ``samples > 0`` adds the expected value of the random refills
instead, estimated from the policy's own generator (the env's generator is never touched).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from cosplay_agents.core.policy import legal_action_ids
from cosplay_envs.candy import rules as candy

__all__ = ["GreedyCascadePolicy"]


class GreedyCascadePolicy:
    """Pick the matching swap whose simulated cascade scores most.

    Ties (frequent: many swaps clear exactly 3) go to the swap lowest on the board, because
    clearing low shifts more candies and so leaves more chances of free cascades later; then
    to the lowest action id, so the policy is deterministic when ``samples == 0``.

    Args:
        seed: seeds the generator used for Monte Carlo refills (``samples > 0``).
        samples: refill samples per candidate swap; 0 (default) counts only the known part.
        scoring: the env's scoring (``"eliminated"`` or ``"saga"``), so values match rewards.
    """

    name = "scripted"

    def __init__(self, seed: int | None = None, samples: int = 0, scoring: str = "eliminated"):
        if samples < 0:
            raise ValueError(f"samples must be >= 0, got {samples}")
        if scoring not in candy.SCORINGS:
            raise ValueError(f"scoring must be one of {candy.SCORINGS}, got {scoring!r}")
        self.samples = samples
        self.scoring = scoring
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Re-seed the Monte Carlo generator; with ``seed=None`` it keeps its stream."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, observation: Any, info: Mapping[str, Any]) -> int:
        """Return the action id of the best simulated matching swap."""
        board = np.asarray(observation["observation"], dtype=np.int64)
        mask = np.asarray(observation["action_mask"])
        candidates = legal_action_ids(observation) if mask.any() else np.arange(candy.N_ACTIONS)
        best, best_key = int(candidates[0]), None
        for action in candidates:
            action = int(action)
            (r1, _), (r2, _) = candy.swap_cells(action)
            key = (self.value(board, action), max(r1, r2), -action)
            if best_key is None or key > best_key:
                best, best_key = action, key
        return best

    def value(self, board: np.ndarray, action: int) -> float:
        """Simulated points of playing ``action`` on ``board`` (0 for a non-matching swap)."""
        after = candy.swap(board, action)
        if not candy.matched_mask(after).any():
            return 0.0
        if self.samples == 0:
            return float(candy.resolve(after, None, self.scoring).points)
        total = sum(
            candy.resolve(after, self.rng, self.scoring).points for _ in range(self.samples)
        )
        return total / self.samples
