"""Pieces of the environment contract shared by every cosplay game.

Every single-player env observes ``Dict(observation=Box, text=Text, action_mask=Box)`` and
acts with ``Discrete(n)``; the multi-player envs observe ``Dict(observation=Box, text=Text)``
and act with text. The helpers here build those spaces one way, validate actions and scenario
states with errors that name what was wrong and what is accepted, and keep ``info`` JSON-safe,
so the six adapters do not each reinvent (and subtly vary) the contract.

Snapshots: every env has ``snapshot()`` and ``restore(snapshot)`` (GRPO samples several
completions from one state). The pieces they share live here: the generator's state
(:func:`rng_state`, :func:`rng_from_state`), deep-copied attribute tables for the AEC envs
(:func:`capture_state`, :func:`apply_state`), the wrong-snapshot check
(:func:`check_snapshot`), and :func:`snapshot_env` / :func:`restore_env`, which also carry the
state wrappers keep outside the env (``TimeLimit``'s step count).
"""

from __future__ import annotations

import copy
import re
import string
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import OrderEnforcing, TimeLimit
from pettingzoo import AECEnv
from pettingzoo.utils.wrappers import BaseWrapper, OrderEnforcingWrapper

from cosplay_envs.text_memory import PromptText

__all__ = [
    "AEC_STATE_FIELDS",
    "TEXT_CHARSET",
    "TEXT_MAX_LENGTH",
    "EnvSnapshot",
    "ScenarioError",
    "action_index",
    "apply_state",
    "capture_state",
    "check_snapshot",
    "discrete_observation_space",
    "frozen_array",
    "json_safe",
    "printable",
    "require_field",
    "require_grid",
    "restore_env",
    "rng_from_state",
    "rng_state",
    "set_np_random",
    "snapshot_env",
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
    """The ``Text`` space used for every text observation and text action.

    A :class:`~cosplay_envs.text_memory.PromptText`: a plain ``spaces.Text`` to every checker,
    whose shared-memory hooks make ``AsyncVectorEnv`` (shared memory on, the default) return
    the real text instead of Gymnasium's once-decoded zeros.
    """
    return PromptText(max_length=max_length, min_length=0, charset=TEXT_CHARSET)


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
    kind = type(value)
    if kind is str or kind is int or kind is float or kind is bool or value is None:
        return value  # exact types first: the ABC check below costs more than the whole walk
    if kind is dict:
        return {str(k): json_safe(v) for k, v in value.items()}
    if kind is list:
        return [json_safe(v) for v in value]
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


# ---------------------------------------------------------------------------------- snapshots

#: The AECEnv bookkeeping that ``step``, ``last()`` and the dead-agent steps read; an AEC env's
#: snapshot holds all of it next to the game's own state. ``_cycles`` is the group count that
#: ``max_cycles`` limits (:class:`cosplay_envs.parallel.CycleCount`).
AEC_STATE_FIELDS: tuple[str, ...] = (
    "agents",
    "agent_selection",
    "rewards",
    "_cumulative_rewards",
    "terminations",
    "truncations",
    "infos",
    "_skip_agent_selection",
    "_cycles",
)


def rng_state(generator: np.random.Generator) -> dict[str, Any]:
    """A deep copy of ``generator``'s bit-generator state: all a snapshot needs to replay it."""
    return copy.deepcopy(generator.bit_generator.state)


def rng_from_state(state: Mapping[str, Any]) -> np.random.Generator:
    """A new generator that continues exactly where the one :func:`rng_state` read stopped.

    The bit generator is built from seed 0 (no OS entropy is drawn) and its state replaced at
    once; a new object rather than the env's old one, so a restored env never shares its
    stream with a generator someone else still holds.
    """
    bit_generator = getattr(np.random, state["bit_generator"])(0)
    bit_generator.state = copy.deepcopy(dict(state))
    return np.random.Generator(bit_generator)


def frozen_array(array: np.ndarray) -> np.ndarray:
    """A read-only copy of ``array``, for snapshots: nothing can change it afterwards."""
    out = np.array(array, copy=True)
    out.flags.writeable = False
    return out


def set_np_random(env: gym.Env, state: Mapping[str, Any], seed: int | None) -> None:
    """Give a Gymnasium env a generator in ``state`` and its ``np_random_seed`` back.

    Gymnasium's ``np_random`` setter marks the seed unknown (-1); the snapshot knows it.
    """
    env.np_random = rng_from_state(state)
    env._np_random_seed = seed


def check_snapshot(snapshot: Any, expected: type, owner: Any, config: Mapping[str, Any]) -> None:
    """Raise :class:`ScenarioError` unless ``snapshot`` is an ``expected`` made with ``config``.

    Args:
        snapshot: what was passed to ``restore``.
        expected: the env's snapshot class; a snapshot of another game fails here.
        owner: the env, named in the message.
        config: the constructor arguments that change the game (scoring, move budget...);
            ``snapshot.config`` must hold the same values, as ``(name, value)`` pairs.
    """
    env = getattr(owner, "metadata", {}).get("name") or type(owner).__name__
    if not isinstance(snapshot, expected):
        raise ScenarioError(
            f"{env}.restore() needs the {expected.__name__} that {env}.snapshot() returns, "
            f"got {type(snapshot).__name__} (a snapshot of another game, or not a snapshot)"
        )
    taken = dict(snapshot.config)
    wrong = [name for name, value in config.items() if taken.get(name) != value]
    if wrong:
        then = ", ".join(f"{name}={taken.get(name)!r}" for name in wrong)
        now = ", ".join(f"{name}={config[name]!r}" for name in wrong)
        raise ScenarioError(
            f"this {expected.__name__} was taken with {then}, but this env has {now}; "
            f"accepted: snapshots of a {env} built with {now}"
        )


def capture_state(obj: Any, names: Sequence[str]) -> tuple[tuple[str, Any], ...]:
    """``(name, deep copy of obj.name)`` pairs, copied in one pass.

    One ``deepcopy`` call for all of them keeps the sharing between attributes (an info that
    holds the same list as the game keeps holding it after :func:`apply_state`), and nothing
    in the result aliases ``obj``. A missing attribute is recorded as ``None``.
    """
    values = copy.deepcopy([getattr(obj, name, None) for name in names])
    return tuple(zip(names, values, strict=True))


def apply_state(obj: Any, state: Sequence[tuple[str, Any]]) -> None:
    """Set the attributes :func:`capture_state` recorded, from a fresh deep copy of them.

    The copy leaves the snapshot untouched, so one snapshot can be restored any number of
    times.
    """
    for name, value in copy.deepcopy(list(state)):
        setattr(obj, name, value)


@dataclass(frozen=True)
class EnvSnapshot:
    """What :func:`snapshot_env` captured: the raw env's snapshot and the wrappers' counts.

    Attributes:
        env: the unwrapped env's ``snapshot()``.
        elapsed_steps: ``_elapsed_steps`` of every ``TimeLimit`` in the wrapper chain,
            outermost first (empty for AEC envs and unwrapped Gymnasium envs).
    """

    env: Any
    elapsed_steps: tuple[int | None, ...] = ()


def _chain(env: Any) -> tuple[list[Any], Any]:
    """The wrappers around ``env`` (outermost first) and the raw env inside them."""
    wrappers: list[Any] = []
    while isinstance(env, gym.Wrapper | BaseWrapper):
        wrappers.append(env)
        env = env.env
    if not isinstance(env, gym.Env | AECEnv):
        raise TypeError(f"expected a Gymnasium or PettingZoo AEC env, got {type(env).__name__}")
    return wrappers, env


def snapshot_env(env: Any) -> EnvSnapshot:
    """Snapshot a wrapped or raw cosplay env, including every ``TimeLimit`` step count.

    ``gym.make`` adds a ``TimeLimit`` that counts steps outside the env, so the raw env's own
    ``snapshot()`` cannot replay truncation; this one can. Other wrappers' state is not
    captured (the chain ``gym.make`` builds has none besides the order check, which
    :func:`restore_env` marks as reset).
    """
    wrappers, raw = _chain(env)
    steps = tuple(w._elapsed_steps for w in wrappers if isinstance(w, TimeLimit))
    return EnvSnapshot(raw.snapshot(), steps)


def restore_env(env: Any, snapshot: EnvSnapshot) -> Any:
    """Put ``env`` (wrapped or raw) back in the state :func:`snapshot_env` captured.

    Returns what the raw env's ``restore`` returns: ``(observation, info)`` for a Gymnasium
    env (the raw env's, not passed through observation wrappers) and ``None`` for an AEC env.
    The env must have as many ``TimeLimit`` wrappers as the one snapshotted.
    """
    if not isinstance(snapshot, EnvSnapshot):
        raise ScenarioError(
            f"restore_env() needs an EnvSnapshot from snapshot_env(), got "
            f"{type(snapshot).__name__}; restore a raw env's own snapshot with env.restore()"
        )
    wrappers, raw = _chain(env)
    limits = [w for w in wrappers if isinstance(w, TimeLimit)]
    if len(limits) != len(snapshot.elapsed_steps):
        raise ScenarioError(
            f"the snapshot was taken through {len(snapshot.elapsed_steps)} TimeLimit "
            f"wrapper(s), this env has {len(limits)}; accepted: an env wrapped the same way"
        )
    result = raw.restore(snapshot.env)
    for limit, steps in zip(limits, snapshot.elapsed_steps, strict=True):
        limit._elapsed_steps = steps
    for wrapper in wrappers:  # the env is in a reset state now: step() must be allowed
        if isinstance(wrapper, OrderEnforcing):
            wrapper._has_reset = True
        elif isinstance(wrapper, OrderEnforcingWrapper):
            wrapper._has_reset = wrapper._has_updated = True
    return result
