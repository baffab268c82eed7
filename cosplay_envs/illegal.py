"""What a masked (illegal) action costs: the ``illegal_action`` / ``illegal_penalty`` keywords.

Why: in 2048, Candy and Tetris a masked action is a legal call that changes nothing and
scores 0 (the paper's rule, kept as the default). A masking agent never sees it, but plain
PPO/DQN without masks learn nothing from it: an unlucky policy that keeps pushing into a wall
burns the step cap without a signal and scores below random. The two keywords give such agents
a signal, the same way on every single-player env:

- ``illegal_action="noop"`` (default): today's behaviour, reward 0, the episode goes on;
- ``"penalty"``: reward ``illegal_penalty`` instead of 0, the episode goes on;
- ``"terminate"``: reward ``illegal_penalty`` and ``terminated=True`` (PettingZoo's
  ``TerminateIllegalWrapper`` convention); the board is left as it was, call ``reset()``.

An env knows a step was illegal by the ``info["illegal_reason"]`` it already reports, so
every env applies the rule the same way, at the end of ``step``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, SupportsFloat

__all__ = ["ILLEGAL_ACTIONS", "IllegalActionRule"]

#: The accepted values of ``illegal_action``.
ILLEGAL_ACTIONS: tuple[str, ...] = ("noop", "penalty", "terminate")


@dataclass(frozen=True)
class IllegalActionRule:
    """The validated ``illegal_action`` / ``illegal_penalty`` pair an env was built with.

    Attributes:
        mode: one of :data:`ILLEGAL_ACTIONS`.
        penalty: the reward of an illegal step under ``"penalty"`` and ``"terminate"``
            (ignored under ``"noop"``); a finite number, normally negative.
    """

    mode: str = "noop"
    penalty: float = -1.0

    def __post_init__(self) -> None:
        """Refuse an unknown mode or a non-finite penalty, naming what is accepted."""
        if self.mode not in ILLEGAL_ACTIONS:
            raise ValueError(f"illegal_action must be one of {ILLEGAL_ACTIONS}, got {self.mode!r}")
        if (
            isinstance(self.penalty, bool)
            or not isinstance(self.penalty, int | float)
            or not math.isfinite(self.penalty)
        ):
            raise ValueError(f"illegal_penalty must be a finite number, got {self.penalty!r}")
        object.__setattr__(self, "penalty", float(self.penalty))

    def apply(
        self, reward: SupportsFloat, terminated: bool, info: dict[str, Any]
    ) -> tuple[SupportsFloat, bool]:
        """The step's ``(reward, terminated)`` after the rule; unchanged for a legal step."""
        if self.mode == "noop" or "illegal_reason" not in info:
            return reward, terminated
        return self.penalty, terminated or self.mode == "terminate"
