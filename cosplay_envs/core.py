"""Pieces of the environment contract shared by every cosplay game.

Every single-player env observes ``Dict(observation=Box, text=Text, action_mask=Box)`` and
acts with ``Discrete(n)``; the multi-player envs observe ``Dict(observation=Box, text=Text)``
and act with text. The helpers here build those spaces one way, validate actions and scenario
states with errors that name what was wrong and what is accepted, and keep ``info`` JSON-safe,
so the six adapters do not each reinvent (and subtly vary) the contract.
"""

from __future__ import annotations

import re
import string
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = [
    "TEXT_CHARSET",
    "TEXT_MAX_LENGTH",
    "ScenarioError",
    "action_index",
    "discrete_observation_space",
    "json_safe",
    "printable",
    "require_field",
    "require_grid",
    "text_observation_space",
    "text_space",
]

#: Characters a text observation may contain: what an LLM prompt needs and nothing a
#: terminal would interpret. Renderers replace anything else with ``?`` via :func:`printable`.
TEXT_CHARSET = string.printable

#: Upper bound on a text observation. Generous on purpose: the text is a prompt, and the
#: space exists to document and check it, not to truncate it.
TEXT_MAX_LENGTH = 16384

_OUTSIDE_CHARSET = re.compile(f"[^{re.escape(TEXT_CHARSET)}]")


class ScenarioError(ValueError):
    """A scenario state given to ``reset(options={"state": ...})`` is malformed.

    The message always names the offending field and what would have been accepted, because
    scenarios are written by hand and a bare ``KeyError`` deep in the rules helps nobody.
    """


def text_space(max_length: int = TEXT_MAX_LENGTH) -> spaces.Text:
    """The ``Text`` space used for every text observation and text action."""
    return spaces.Text(max_length=max_length, min_length=0, charset=TEXT_CHARSET)


def discrete_observation_space(numeric: spaces.Box, n_actions: int) -> spaces.Dict:
    """Observation space of a Discrete-action game: numeric state, text view, action mask."""
    return spaces.Dict(
        {
            "observation": numeric,
            "text": text_space(),
            "action_mask": spaces.Box(0, 1, (n_actions,), np.int8),
        }
    )


def text_observation_space(numeric: spaces.Box) -> spaces.Dict:
    """Observation space of a text-action (multi-player) game: numeric state and text view."""
    return spaces.Dict({"observation": numeric, "text": text_space()})


def printable(text: str, max_length: int = TEXT_MAX_LENGTH) -> str:
    """Coerce ``text`` into the text space: unknown characters become ``?``, long text is cut."""
    if len(text) <= max_length and _OUTSIDE_CHARSET.search(text) is None:
        return text  # the common case, checked in C: renderers emit printable ASCII
    return _OUTSIDE_CHARSET.sub("?", text)[:max_length]


def action_index(action: Any, n_actions: int) -> int:
    """Validate a Discrete action and return it as a plain ``int``.

    Accepts Python and numpy integers (and 0-d integer arrays, as vectorised code produces).
    Anything else, or an id outside ``[0, n_actions)``, raises a ``ValueError`` naming the
    value and the accepted range: an out-of-space id is a caller bug, not a game outcome.
    Masked-but-in-range ids are handled by each env as documented no-ops.
    """
    if isinstance(action, np.ndarray) and action.shape == () and action.dtype.kind in "iu":
        action = action.item()
    if isinstance(action, bool) or not isinstance(action, int | np.integer):
        raise ValueError(
            f"action must be an integer in [0, {n_actions}), got {action!r} "
            f"of type {type(action).__name__}"
        )
    index = int(action)
    if not 0 <= index < n_actions:
        raise ValueError(f"action {index} is outside the action space: accepted 0..{n_actions - 1}")
    return index


def require_field(state: Mapping[str, Any], name: str, accepted: str) -> Any:
    """Return ``state[name]`` or raise :class:`ScenarioError` naming the field."""
    if not isinstance(state, Mapping):
        raise ScenarioError(f"scenario state must be a dict, got {type(state).__name__}")
    if name not in state:
        raise ScenarioError(f"scenario state is missing field {name!r} (expected {accepted})")
    return state[name]


def require_grid(
    value: Any,
    name: str,
    shape: tuple[int, int],
    allowed: Sequence[int] | None = None,
    accepted: str = "",
) -> np.ndarray:
    """Validate a 2-D integer grid from a scenario and return it as an ``int64`` array.

    Args:
        value: the nested list (or array) from the scenario.
        name: the field name, used in error messages.
        shape: required ``(rows, cols)``.
        allowed: the permitted cell values, or ``None`` for any non-negative integer.
        accepted: a human description of valid cells, added to the error message.
    """
    try:
        grid = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged lists
        raise ScenarioError(f"field {name!r} must be a {shape[0]}x{shape[1]} grid: {exc}") from exc
    if grid.shape != shape:
        raise ScenarioError(
            f"field {name!r} must be a {shape[0]}x{shape[1]} grid of integers, "
            f"got shape {grid.shape}"
        )
    if grid.dtype.kind not in "iu":
        if grid.dtype.kind == "f" and np.all(np.isfinite(grid)) and np.all(grid == np.round(grid)):
            grid = grid.astype(np.int64)
        else:
            raise ScenarioError(f"field {name!r} must contain integers, got dtype {grid.dtype}")
    grid = grid.astype(np.int64)
    if allowed is not None:
        bad = ~np.isin(grid, np.asarray(list(allowed)))
        if bad.any():
            r, c = (int(v) for v in np.argwhere(bad)[0])
            raise ScenarioError(
                f"field {name!r} has invalid value {int(grid[r, c])} at row {r}, column {c}"
                + (f"; accepted: {accepted}" if accepted else f"; accepted: {sorted(allowed)}")
            )
    elif (grid < 0).any():
        raise ScenarioError(f"field {name!r} must not contain negative values")
    return grid


def json_safe(value: Any) -> Any:
    """Convert numpy scalars and arrays (recursively) into plain JSON types.

    Infos are compared by seed checkers and written into episode records, so they must hold
    only ``dict``/``list``/``str``/``int``/``float``/``bool``/``None``.
    """
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value
