"""Scripted Super Mario Bros baseline: run right, jump over what the symbolic view reports.

The policy reads only ``info["predicates"]`` (the env's RAM-decoded view: distances in pixels
to the next gap, pipe, wall and enemy), the way a careful human reads the text view. It is a
baseline, not a solver: it shows that the symbolic view carries enough to make progress, and
it gives the random baseline and the LLM agents a fixed point to be compared against.

Jumps in Super Mario Bros start on the *press* of A and grow while A is held, so the policy
(1) releases A for one step after landing before it can jump again, (2) holds ``right+A`` for a
number of steps that depends on what it is clearing (tall pipes need the full jump), and
(3) jumps when it has been pushing right without moving, which gets it unstuck from edges the
predicates do not name.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["ScriptedMarioPolicy"]

NOOP, RIGHT, RIGHT_A = 0, 1, 2


class ScriptedMarioPolicy:
    """Run right and jump over gaps, pipes, walls and enemies at the right distance.

    Args:
        seed: seeds the generator behind the occasional random hop (``hop_probability``).
        enemy_px: jump when a hostile enemy at Mario's height is at most this far ahead.
        obstacle_px: jump when a pipe or wall is at most this far ahead.
        gap_px: jump when a pit starts at most this far ahead.
        hop_probability: chance per grounded step of a short hop; a little noise keeps the
            policy from replaying one fatal line on every seed.
        max_wait: most steps spent waiting on a ledge for an enemy below to come closer.
    """

    name = "scripted"

    def __init__(
        self,
        seed: int | None = None,
        enemy_px: int = 40,
        obstacle_px: int = 20,
        gap_px: int = 10,
        hop_probability: float = 0.0,
        max_wait: int = 24,
    ) -> None:
        self.enemy_px = enemy_px
        self.obstacle_px = obstacle_px
        self.gap_px = gap_px
        self.hop_probability = hop_probability
        self.max_wait = max_wait
        self.rng = np.random.default_rng(seed)
        self._hold = 0
        self._last_action = NOOP
        self._last_x: int | None = None
        self._stuck = 0
        self._waited = 0

    def reset(self, seed: int | None = None) -> None:
        """Forget the current jump; re-seed when ``seed`` is given."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._hold = 0
        self._last_action = NOOP
        self._last_x = None
        self._stuck = 0
        self._waited = 0

    def _jump_steps(self, predicates: Mapping[str, Any]) -> int:
        """How many steps to hold A for the obstacle ahead (0 = no jump needed now)."""
        enemy_dx = int(predicates.get("enemy_ahead_px", -1))
        if predicates.get("enemy_close_ahead") and 0 < enemy_dx <= self.enemy_px:
            return 4
        if int(predicates.get("enemy_ahead_dy", 0)) < -24 and 0 < enemy_dx <= 40:
            return 10  # jump off the ledge, over the enemy walking below
        pipe = int(predicates.get("pipe_distance_px", -1))
        if 0 <= pipe <= self.obstacle_px:
            return 2 + 2 * int(predicates.get("pipe_height", 2))
        wall = int(predicates.get("wall_distance_px", -1))
        if 0 <= wall <= self.obstacle_px:
            return 2 + 2 * int(predicates.get("wall_height", 1))
        gap = int(predicates.get("gap_distance_px", -1))
        if 0 <= gap <= self.gap_px:
            return 6
        if self._stuck >= 2:
            return 8
        if self.hop_probability and self.rng.random() < self.hop_probability:
            return 2
        return 0

    def act(self, observation: Any, info: Mapping[str, Any]) -> int:
        """Return ``right`` or ``right+A`` (ids 1 and 2)."""
        predicates = info.get("predicates", {})
        x = int(info.get("x_pos", 0))
        if not predicates.get("on_ground", True):
            self._waited = 0
        if self._last_x is not None and x <= self._last_x and self._last_action == RIGHT:
            self._stuck += 1
        elif self._last_x is not None and x > self._last_x:
            self._stuck = 0
        self._last_x = x
        enemy_dx = int(predicates.get("enemy_ahead_px", -1))
        below = int(predicates.get("enemy_ahead_dy", 0)) < -24
        if predicates.get("on_ground", True):
            if below and 40 < enemy_dx <= 112 and self._waited < self.max_wait:
                # On a ledge with an enemy walking below: let it come closer, then jump over it.
                self._waited += 1
                self._hold = 0
                self._last_action = NOOP
                return NOOP
            if self._last_action == RIGHT_A:
                action = RIGHT  # release A: the next jump needs a fresh press
                self._hold = 0
            else:
                self._hold = self._jump_steps(predicates)
                action = RIGHT_A if self._hold else RIGHT
                self._stuck = 0 if self._hold else self._stuck
        elif self._hold > 0:
            action = RIGHT_A
        else:
            action = RIGHT
        self._hold = max(self._hold - 1, 0)
        self._last_action = action
        return action
