"""The policy protocol every agent in cosplay implements, and the uniform random baseline.

A policy is anything with ``act(observation, info) -> action`` and ``reset(seed=None)``. That
one method is the whole contract between the harness and an agent, so baselines, the
skill-augmented decision agent and LLM opponents are interchangeable seat by seat. Learning
policies may also implement ``observe(reward, terminated, truncated, info)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Policy", "RandomPolicy", "legal_action_ids"]


@runtime_checkable
class Policy(Protocol):
    """Chooses an action from what the env shows one player."""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; ``seed`` re-seeds the policy's own generator."""

    def act(self, observation: Any, info: Mapping[str, Any]) -> Any:
        """Return an action for the env's action space (an int or a text action)."""


def legal_action_ids(observation: Any) -> np.ndarray:
    """Indices allowed by a Discrete env's ``action_mask`` (all of them if there is none)."""
    mask = observation.get("action_mask") if isinstance(observation, Mapping) else None
    if mask is None:
        raise ValueError("observation has no 'action_mask'; pass a cosplay Discrete-action obs")
    legal = np.flatnonzero(np.asarray(mask))
    return legal if legal.size else np.arange(len(mask))


class RandomPolicy:
    """Uniform over the legal actions, from its own seeded generator.

    Discrete games: uniform over the ids the ``action_mask`` allows. Text-action games
    (Avalon, Diplomacy): uniform over ``info["valid_actions"]``; a Diplomacy orders turn gets
    one legal order per unit (see :meth:`act`).
    """

    name = "random"

    def __init__(self, seed: int | None = None) -> None:
        self._seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Re-seed; with ``seed=None`` the generator keeps its stream."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, observation: Any, info: Mapping[str, Any]) -> Any:
        """Pick uniformly among the legal actions."""
        if isinstance(observation, Mapping) and "action_mask" in observation:
            return int(self.rng.choice(legal_action_ids(observation)))
        unit_orders = info.get("legal_orders")
        if isinstance(unit_orders, Mapping) and unit_orders:
            # Diplomacy: the whole power's orders, one legal order for every unit.
            picks = [
                str(self.rng.choice(sorted(orders)))
                for _, orders in sorted(unit_orders.items())
                if orders
            ]
            return "\n".join(picks)
        valid = list(info.get("valid_actions") or [])
        if not valid:
            return ""
        return str(valid[int(self.rng.integers(len(valid)))])
